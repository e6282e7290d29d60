"""The real-time call's input and output kernels: its first launch places the initial cells and
copies the packed inputs from pinned host memory; its last writes the results back there."""
import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def place(p: wp.array(dtype=float), index: wp.array(dtype=int), mass: wp.array(dtype=float),
          summary: wp.array(dtype=wp.float64), staged: wp.array(dtype=wp.int32), inputs: wp.array(dtype=wp.int32)):
    """p[index[t]] = mass[t]: the initial cells of known states (index < 0: unused slot); and,
    for the real-time call, summary[t] = 0 (its read-back) and inputs[t] = staged[t] (its packed
    inputs, read from pinned host memory that the device maps), here rather than in a launch or
    a copy of their own. Launched over the largest of the three."""
    t = wp.tid()
    if t < index.shape[0] and index[t] >= 0:
        p[index[t]] = mass[t]
    if t < summary.shape[0]:
        summary[t] = wp.float64(0.0)
    if t < staged.shape[0]:
        inputs[t] = staged[t]

@wp.kernel
def read_back(summary: wp.array(dtype=wp.float64), host: wp.array(dtype=wp.float64)):
    """host[t] = summary[t]: the real-time call's results written by the last launch straight
    into pinned host memory that the device maps, which ends a GPU's chain sooner than a copy."""
    t = wp.tid()
    host[t] = summary[t]
