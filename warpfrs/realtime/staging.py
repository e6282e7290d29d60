"""A real-time call's way in and out: its inputs packed in one pinned host buffer that the call's
first launch copies to the device, and its results written by the last launch straight into
pinned host memory (`kernels/staging.py`); and how a buffer outgrown by a call grows.
"""
import numpy as np

GROWTH = 1.25  # a buffer (or launch) outgrown by a call is sized for at least this many times its old capacity


class Packed:
    """Named arrays of several dtypes packed in one host buffer (pinned for CUDA) and one device
    buffer: `host` aliases the first for numpy, `staged` for the kernels (on CUDA the device reads
    pinned memory directly), `views` the second. The first launch of a call copies the buffer's
    `words` (staged, device) over, so that staging takes no copy of its own."""

    ALIGN = 16  # bytes

    def __init__(self, wp, device: str, fields: dict):
        layout, total = {}, 0
        for name, (dtype, shape) in fields.items():
            layout[name] = total
            total += -(-int(np.prod(shape)) * wp.types.type_size_in_bytes(dtype) // self.ALIGN) * self.ALIGN
        self.device_buffer = wp.zeros(total, dtype=wp.uint8, device=device)
        self.host_buffer = wp.zeros(total, dtype=wp.uint8, device="cpu", pinned=device != "cpu")
        raw = self.host_buffer.numpy()
        self.words = tuple(wp.array(ptr=buffer.ptr, shape=(total // 4,), dtype=wp.int32, device=device)
                           for buffer in (self.host_buffer, self.device_buffer))
        self.host, self.staged, self.views = {}, {}, {}
        for name, (dtype, shape) in fields.items():
            vector = wp.types.type_is_vector(dtype)
            host_shape = shape + ((dtype._length_,) if vector else ())
            item = np.dtype(wp.dtype_to_numpy(dtype._wp_scalar_type_ if vector else dtype))
            size = int(np.prod(host_shape)) * item.itemsize
            self.host[name] = raw[layout[name]:layout[name] + size].view(item).reshape(host_shape)
            for views, buffer in ((self.staged, self.host_buffer), (self.views, self.device_buffer)):
                views[name] = wp.array(ptr=buffer.ptr + layout[name], shape=shape, dtype=dtype, device=device)


class Summary:
    """A call's results, (batch, columns) float64 on the device (`device`, zeroed by the call's
    first launch, `flat` for it), and their read-back: `host` (numpy over pinned memory) that the
    last launch writes through `out`."""

    def __init__(self, wp, device: str, batch: int, columns: int):
        self.device = wp.zeros((batch, columns), dtype=wp.float64, device=device)
        self.flat = self.device.reshape((batch * columns,))
        self._pinned = wp.zeros((batch, columns), dtype=wp.float64, device="cpu", pinned=device != "cpu")
        self.host = self._pinned.numpy()
        self.out = wp.array(ptr=self._pinned.ptr, shape=(batch * columns,), dtype=wp.float64, device=device)
