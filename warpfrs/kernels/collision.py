"""The collision sums (docs/engine.md, "Collision"): the FRS mass on the position cells whose
centre overlaps the ego's box, |x - xe| < (Ls + Le) / 2 and |y - ye| < (Ws + We) / 2.

`lattice.overlaps` is the one overlap rule: the engine's `collision_sum` (over the position
marginal) and the real-time `collision_direct` (over each step's sheared region) both sum over
its spans (`overlap_span`), and the first-hit mode absorbs by it (`lattice.absorbs`).
"""
import warp as wp

from warpfrs.kernels.lattice import Lattice, Sources, overlaps, velocity_rows

wp.set_module_options({"enable_backward": False})


@wp.func
def overlap_span(L: Lattice, axis: int, e: float, half: float, first: int, count: int):
    """[lo, hi): the cells first .. first + count - 1 of position axis `axis` (0: x, 1: y) that
    overlap the ego centred at e with the summed half extent `half` (m); the span is found from
    the centres' arithmetic, then its ends checked with `overlaps` itself."""
    lo = wp.max(first, int(wp.floor((e - half - L.lo[axis]) / L.step[axis])))
    hi = wp.min(first + count, int(wp.ceil((e + half - L.lo[axis]) / L.step[axis])) + 1)
    lo = wp.min(lo, hi)
    while lo < hi and not overlaps(L, axis, lo, e, half):
        lo += 1
    while hi > lo and not overlaps(L, axis, hi - 1, e, half):
        hi -= 1
    return lo, hi


@wp.kernel
def collision_sum(L: Lattice, marginal: wp.array2d(dtype=float), ego: wp.array2d(dtype=wp.vec2), half: wp.vec2,
                  p_step: wp.array2d(dtype=float)):
    """p_step[g, k] = mass of step k + 1 on position cells overlapping the box of plan g at step
    k + 1: one FRS (marginal (K + 1, nx ny)) scored against G ego plans (ego (G, K), grid frame,
    m); half = ((Ls + Le) / 2, (Ws + We) / 2) in m. One thread per (plan, step)."""
    g, k = wp.tid()
    e = ego[g, k]
    x_lo, x_hi = overlap_span(L, 0, e[0], half[0], 0, L.n[0])
    y_lo, y_hi = overlap_span(L, 1, e[1], half[1], 0, L.n[1])
    total = float(0.0)
    for ix in range(x_lo, x_hi):
        for iy in range(y_lo, y_hi):
            total += marginal[k + 1, ix * L.n[1] + iy]
    p_step[g, k] = total


@wp.kernel
def collision_direct(L: Lattice, p: wp.array3d(dtype=float), ego: wp.array2d(dtype=wp.vec2), region: Sources,
                     half: wp.array(dtype=wp.vec2), summary: wp.array2d(dtype=wp.float64)):
    """summary[b, k] += mass of vehicle b's step k + 1 in velocity cell v on the position cells
    overlapping the ego (half[b]: the summed half extents, m); one thread per (vehicle, step,
    velocity cell), no position marginal needed (the real-time path). Only the step's region is
    read (region: every step's regions, row k * B + b, with x_start / y_start rows alike): the
    rest of p may hold an earlier call's values."""
    b, k, v = wp.tid()
    r = (k + 1) * p.shape[0] + b
    ivx, ivy, x0, y0, held = velocity_rows(L, region, r, v)
    if not held:
        return
    n = region.n[r]
    e = ego[b, k]
    h = half[b]
    n_vel = L.n[2] * L.n[3]
    x_lo, x_hi = overlap_span(L, 0, e[0], h[0], x0, wp.min(n[0], L.n[0] - x0))
    y_lo, y_hi = overlap_span(L, 1, e[1], h[1], y0, wp.min(n[1], L.n[1] - y0))
    total = float(0.0)
    for ix in range(x_lo, x_hi):
        for iy in range(y_lo, y_hi):
            total += p[b, k + 1, (ix * L.n[1] + iy) * n_vel + v]
    if total > 0.0:
        wp.atomic_add(summary, b, k, wp.float64(total))
