"""Reductions of the engine's arrays: deterministic chunked sums, the position marginal, and the
scatter's bucketed stuck mass folded into the real-time summary, and the real-time path's position
marginals over its regions."""
import warp as wp

from warpfrs.kernels.lattice import Lattice, Sources, velocity_rows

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


@wp.kernel
def region_marginal(L: Lattice, p: wp.array3d(dtype=float), region: Sources, marginal: wp.array3d(dtype=float)):
    """marginal[b, k, cell] += vehicle b's step-k mass in velocity cell v, over the position cells
    of its step-k region (region: every step's regions, row k * B + b): the real-time path's FRS
    summed over velocities, reading only where the call wrote. One thread per (vehicle, step,
    velocity cell); marginal zeroed by the caller."""
    b, k, v = wp.tid()
    r = k * p.shape[0] + b
    ivx, ivy, x0, y0, held = velocity_rows(L, region, r, v)
    if not held:
        return
    n = region.n[r]
    n_vel = L.n[2] * L.n[3]
    for ix in range(x0, wp.min(x0 + n[0], L.n[0])):
        for iy in range(y0, wp.min(y0 + n[1], L.n[1])):
            mass = p[b, k, (ix * L.n[1] + iy) * n_vel + v]
            if mass != 0.0:
                wp.atomic_add(marginal, b, k, ix * L.n[1] + iy, mass)
