"""Reductions of the engine's arrays: deterministic chunked sums, the position marginal, and the
scatter's bucketed stuck mass folded into the real-time summary."""
import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def chunk_sum(values: wp.array(dtype=float), count: int, chunk: int, out: wp.array(dtype=wp.float64)):
    """out[c] = sum of values[c * chunk : (c + 1) * chunk] (of the first `count`) in index order,
    in float64."""
    c = wp.tid()
    total = wp.float64(0.0)
    for i in range(c * chunk, wp.min((c + 1) * chunk, count)):
        total += wp.float64(values[i])
    out[c] = total

@wp.kernel
def position_marginal(p: wp.array2d(dtype=float), n_vel: int, marginal: wp.array2d(dtype=float)):
    """marginal[k, cell] = sum of p[k] over the velocities of position cell `cell`."""
    k, cell = wp.tid()
    total = float(0.0)
    for v in range(n_vel):
        total += p[k, cell * n_vel + v]
    marginal[k, cell] = total

@wp.kernel
def summarise(stuck: wp.array3d(dtype=wp.float64), hit: wp.array3d(dtype=wp.float64),
              summary: wp.array2d(dtype=wp.float64)):
    """summary[b, K + k - 1] += the scatter's stuck mass of step k and summary[b, k - 1] += its
    absorbed mass (P_k of the first-hit mode), each summed over its buckets: the real-time call
    reads P_k and the stuck mass back in one copy. One thread per (vehicle, step, bucket)."""
    b, k, bucket = wp.tid()
    value = stuck[b, k, bucket]
    if k > 0 and value != wp.float64(0.0):
        wp.atomic_add(summary, b, stuck.shape[1] - 1 + k - 1, value)
    absorbed = hit[b, k, bucket]
    if k > 0 and absorbed != wp.float64(0.0):
        wp.atomic_add(summary, b, k - 1, absorbed)
