"""What the batched real-time paths share (`realtime.RealtimeFRS`, `markov_realtime.RealtimeMarkov`):
one packed staging buffer for a call's inputs, the launch regions of each vehicle's steps planned
once per initial box and frame, and the tables of where each velocity cell gets its mass from."""
import numpy as np

from warpfrs import support
from warpfrs.collision import Vehicle, check_plans
from warpfrs.engine import Engine
from warpfrs.errors import InputError
from warpfrs.values import numbers

CACHED_PLANS = 1 << 14  # initial boxes whose steps' regions are kept (~2 kB each on the paper grid)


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


def initial_boxes(index: np.ndarray, weight: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """The key of each vehicle's plan (`Plans.get`), (count, 10): the lower and upper corners of
    its initial cells `index` (count, cells, 4) that carry weight, and its frame's velocity cells."""
    live = weight[..., None] > 0
    return np.concatenate([np.where(live, index, np.iinfo(int).max).min(axis=1),
                           np.where(live, index, -1).max(axis=1), frame], axis=1)


class Plans:
    """The sheared regions (`support.sheared`) of steps 0..K per initial box, computed once per
    box and kept in row tables, so that a call gathers its vehicles' plans with one index each."""

    def __init__(self, engine: Engine, stuck_cells: list):
        self.engine, self.stuck_cells = engine, stuck_cells
        self.rows = {}  # initial box and frame (10 int32 as bytes) -> row of the tables
        self.tables = None  # lo, n (rows, K + 1, 4), x_start (rows, K + 1, nvx), y_start, foreseen (rows, K)

    def get(self, first: np.ndarray) -> tuple:
        """lo, n, x_start, y_start and foreseen (whether each step allowed for stuck cells) of the
        vehicles with initial boxes and frames `first` (count, 10: lo, hi, the frame's velocity
        cells of `Grid.drift`)."""
        keys = [row.tobytes() for row in first.astype(np.int32)]
        missing = {}  # key -> its first vehicle
        for i, key in enumerate(keys):
            if key not in self.rows:
                missing.setdefault(key, i)
        if missing:
            self._add(first[list(missing.values())], list(missing))
        rows = [self.rows[key] for key in keys]
        return tuple(table[rows] for table in self.tables)

    def _add(self, first: np.ndarray, keys: list) -> None:
        e = self.engine
        g = e.grid
        drift = g.frame_velocity(first[:, 8:])  # the last two entries: the frame's velocity cells
        steps = support.sheared(g, e.inputs, e.dt, (first[:, :4], first[:, 4:8]), self.stuck_cells, drift)
        new = [np.stack([step[i] for step in steps], axis=1).astype(np.int32) for i in range(4)]
        new.append(np.stack([step[4] for step in steps[:-1]], axis=1))
        if self.tables is None or len(self.rows) + len(keys) > CACHED_PLANS:
            self.rows, self.tables = {}, [part[:0] for part in new]
        start, end = len(self.rows), len(self.rows) + len(keys)
        if end > len(self.tables[0]):  # grow the tables by doubling
            size = max(2 * len(self.tables[0]), end, 64)
            self.tables = [np.concatenate([table[:start], np.empty((size - start,) + table.shape[1:], table.dtype)])
                           for table in self.tables]
        for table, part in zip(self.tables, new):
            table[start:end] = part
        self.rows.update((key, start + i) for i, key in enumerate(keys))


def check_call(owner: str, firsts_name: str, firsts, states, ego_positions, vehicles, batch: int, steps: int,
               vehicle: Vehicle) -> tuple:
    """What every real-time call checks: 1 to `batch` states, as many `firsts` (the models or the
    start accelerations, named `firsts_name`) and plans; -> (states (count, 4), plans
    (count, K, 2), the vehicles' boxes, `vehicle` where none are given), or InputError."""
    count = len(states)
    if not 0 < count <= batch:
        raise InputError(f"states: {count} vehicles given; this {owner} takes 1 to {batch} a call")
    if len(firsts) != count or len(ego_positions) != count:
        raise InputError(f"{firsts_name}, ego_positions: {len(firsts)} and {len(ego_positions)} given for {count} "
                         "states")
    states = numbers(states, "states", (count, 4))
    plans = check_plans(ego_positions, count, steps)
    vehicles = vehicles or [vehicle] * count
    if len(vehicles) != count or not all(isinstance(v, Vehicle) for v in vehicles):
        raise InputError(f"vehicles: expected {count} Vehicle boxes")
    return states, plans, vehicles


def velocity_sources(engine: Engine) -> tuple:
    """Where each velocity cell gets its mass from under each input row, per grid frame
    (`factored.velocity_sources`): (vx moves, vx shares, vy moves, vy shares), each (n + 1,
    input rows, n) on the engine's device, row r < n the frame drifting at velocity cell r's
    centre, row n the road frame."""
    from warpfrs.kernels import factored

    wp, dev = engine.wp, engine.device
    overflow = wp.zeros(1, dtype=wp.int32, device=dev)
    tables = []
    for axis, n_a in ((2, engine.inputs.ax.n), (3, engine.inputs.ay.n)):
        n = engine.grid.axes[axis].n
        moves = wp.zeros((n + 1, n_a, n), dtype=wp.vec4i, device=dev)
        shares = wp.zeros((n + 1, n_a, n), dtype=wp.vec4, device=dev)
        wp.launch(factored.velocity_sources, dim=moves.shape, inputs=[engine.lattice, axis, moves, shares, overflow],
                  device=dev)
        tables += [moves, shares]
    if overflow.numpy()[0]:
        raise InputError("grid: a velocity cell receives from more than two cells per input row; use kernel 'scatter'")
    return tuple(tables)
