"""One FRS step as two gathers, one per road axis, without atomics (the real-time path).

Under input u = (ax, ay) the longitudinal pair (x, vx) moves with ax alone and the lateral pair
(y, vy) with ay alone; only the share c(u | v) = q(u) / Z(v) of the source's velocity cell v
(0 where u is not admissible) couples them. So the step factorises:
- `lateral`: for every cell (x, y', vx, vy') of the `mid` region (x and vx of the source region,
  y and vy of the target region) and every ax row a, h[a] sums over the ay rows the sources
  (x, y, vx, vy) whose lateral move lands on (y', vy'), each times c and its mapping weights;
- `longitudinal`: every target cell sums over the ax rows the cells of h[a] whose longitudinal
  move lands on it.
Per target cell that is 7 x 2 x 2 source reads and 63 shares q(u) / Z(v), then 9 x 2 x 2 reads of
h, instead of 63 x 4 atomic adds; the result does not depend on thread order. It is the same step as
`transfer.scatter`; off-grid shares are not tallied (the real-time path reads only P_k), stuck
mass is.

Where a velocity lands is a table per (input row, target cell) of its at most two source cells
(`velocity_sources`), so clamping at the axis ends follows the scatter kernel exactly; a position
moves by the same whole number of cells plus one fraction for every cell of its axis (`landing`).
"""
import warp as wp

from warpfrs.kernels.transfer import (Lattice, Sources, SNAP, axis_weight, batch_member, centre, covered, first_source,
                                      flat, in_row, region_cell, row_start, snapped, sped, velocity_rows)

wp.set_module_options({"enable_backward": False})

MAX_AX = 16  # ax rows the lateral pass keeps in registers (the paper has 9)
vec_ax = wp.types.vector(length=MAX_AX, dtype=float)


@wp.kernel
def velocity_sources(L: Lattice, axis: int, index: wp.array2d(dtype=wp.vec2i), weight: wp.array2d(dtype=wp.vec2),
                     overflow: wp.array(dtype=int)):
    """index / weight[a, t]: the source cells of velocity axis `axis` (2: vx, 3: vy) whose move
    under input row a lands on cell t, with their mapping weights (unused slots: weight 0).

    Sources that land beyond half a cell off the axis are left out (no input reaching there is
    admissible); at most two remain, `overflow` counts the cells where more would."""
    a, t = wp.tid()
    acc = L.a_lo[axis - 2] + L.a_step[axis - 2] * float(a)
    n = L.n[axis]
    first = first_source(L, t, acc * L.dt / L.step[axis])
    found = int(0)
    i0 = int(0)
    i1 = int(0)
    w0 = float(0.0)
    w1 = float(0.0)
    for s in range(wp.max(first, 0), wp.min(first + 4, n)):
        f = sped(L, axis, s, acc)
        if f >= -0.5 - SNAP and f <= float(n) - 0.5 + SNAP:
            w = axis_weight(L, f, n, 1, t)
            if w > 0.0:
                if found == 0:
                    i0 = s
                    w0 = w
                elif found == 1:
                    i1 = s
                    w1 = w
                found += 1
    if found > 2:
        wp.atomic_add(overflow, 0, 1)
    index[a, t] = wp.vec2i(i0, i1)
    weight[a, t] = wp.vec2(w0, w1)


@wp.func
def landing(L: Lattice, axis: int, v: float, a: float):
    """How every cell of position axis `axis` (0 or 1) moves with velocity v and acceleration a:
    its mass lands `off` cells further with weight w0 and off + 1 cells further with weight w1."""
    d = (v + v + a * L.dt) * 0.5 * L.dt / L.step[axis]
    if L.split != 0:
        g = snapped(d)
        off = int(wp.floor(g))
        w1 = g - float(off)
        return off, 1.0 - w1, w1
    return int(wp.floor(d + 0.5)), 1.0, 0.0


@wp.kernel
def unforeseen(L: Lattice, p: wp.array3d(dtype=float), z: wp.array2d(dtype=float), region: Sources,
               foreseen: wp.array(dtype=int), steps: int, summary: wp.array2d(dtype=wp.float64)):
    """summary[b, 2 K + k] += 1 where vehicle b holds mass at step k in a velocity cell v that
    cannot move (z[r, v] = 0, r = b * K + k) although its region was planned without stuck cells
    (foreseen[r] = 0): the factored step would not keep that mass (it stays outside the next
    region), so the caller must recompute that vehicle exactly. Run after the steps; region: every
    step's regions, row k * B + b."""
    r, v = wp.tid()
    if z[r, v] > 0.0 or foreseen[r] != 0:
        return
    b = r / steps
    k = r - b * steps
    row = k * p.shape[0] + b
    ivx, ivy, x0, y0, held = velocity_rows(L, region, row, v)
    if not held:
        return
    n = region.n[row]
    for ix in range(x0, wp.min(x0 + n[0], L.n[0])):
        for iy in range(y0, wp.min(y0 + n[1], L.n[1])):
            if p[b, k, flat(L, ix, iy, ivx, ivy)] > 0.0:
                wp.atomic_add(summary, b, 2 * steps + k, wp.float64(1.0))
                return


@wp.kernel
def lateral(L: Lattice, p: wp.array3d(dtype=float), table: wp.array2d(dtype=wp.int32), q: wp.array3d(dtype=float),
            z: wp.array3d(dtype=float), k: int, src: Sources, mid: Sources, vy_index: wp.array2d(dtype=wp.vec2i),
            vy_weight: wp.array2d(dtype=wp.vec2), h: wp.array2d(dtype=float)):
    """h[a, t] for the t-th cell (x, y', vx, vy') of the mid regions and every ax row a: the mass
    that the inputs (a, any ay) move laterally from vehicle b's step k (p (B, K + 1, N), q (B, K,
    n_u), z (B, K, velocity cells), admissibility table[u, v]) onto (y', vy').

    The sources' mass for one ay row does not depend on a, so each is read once, divided by its
    Z and spread over the ax rows (at most MAX_AX, kept in registers); rows without mass skip."""
    t = wp.tid()
    if not covered(mid, t):
        return
    b = batch_member(mid.offsets, t)
    ix, iy, ivx, ivy = region_cell(mid, b, t - mid.offsets[b])
    lo = src.lo[b]  # the source region's bounds, read once (x and vx hold by construction)
    n = src.n[b]
    rows = vec_ax()
    for ib in range(L.n_a[1]):
        ay = L.a_lo[1] + L.a_step[1] * float(ib)
        sources = vy_index[ib, ivy]
        weights = vy_weight[ib, ivy]
        for slot in range(2):
            sb = sources[slot]
            if weights[slot] > 0.0 and sb >= lo[3] and sb < lo[3] + n[3]:
                off, w0, w1 = landing(L, 1, centre(L, 3, sb), ay)
                sy = iy - off
                ry = sy - row_start(src, b, 1, sb)
                mass = float(0.0)
                if w0 > 0.0 and ry >= 0 and ry < n[1]:
                    mass += p[b, k, flat(L, ix, sy, ivx, sb)] * w0
                if w1 > 0.0 and ry >= 1 and ry <= n[1]:
                    mass += p[b, k, flat(L, ix, sy - 1, ivx, sb)] * w1
                v = ivx * L.n[3] + sb
                zv = z[b, k, v]
                if mass > 0.0 and zv > 0.0:
                    scale = mass * weights[slot] / zv
                    for a in range(MAX_AX):
                        if a < L.n_a[0]:
                            u = a * L.n_a[1] + ib
                            if table[u, v] != 0:
                                rows[a] += q[b, k, u] * scale
    for a in range(MAX_AX):
        if a < L.n_a[0]:
            h[a, t] = rows[a]


@wp.kernel
def longitudinal(L: Lattice, p: wp.array3d(dtype=float), z: wp.array3d(dtype=float), k: int, src: Sources,
                 mid: Sources, dst: Sources, vx_index: wp.array2d(dtype=wp.vec2i),
                 vx_weight: wp.array2d(dtype=wp.vec2), h: wp.array2d(dtype=float),
                 stuck: wp.array3d(dtype=wp.float64)):
    """p[b, k + 1] over vehicle b's target region: the mass h moves longitudinally onto each cell,
    plus the cell's own mass where it cannot move (z[b, k, cell's velocity] = 0; tallied in
    stuck[b, k + 1, bucket])."""
    t = wp.tid()
    if not covered(dst, t):
        return
    b = batch_member(dst.offsets, t)
    ix, iy, ivx, ivy = region_cell(dst, b, t - dst.offsets[b])
    j = flat(L, ix, iy, ivx, ivy)
    total = float(0.0)
    if z[b, k, ivx * L.n[3] + ivy] <= 0.0 and in_row(src, b, 0, ix, ivx) and in_row(src, b, 1, iy, ivy):
        total = p[b, k, j]
        if total > 0.0:
            wp.atomic_add(stuck, b, k + 1, t % stuck.shape[2], wp.float64(total))
    base = mid.offsets[b]
    lo = mid.lo[b]  # the mid region's bounds, read once (y and vy hold by construction)
    n = mid.n[b]
    ry = iy - row_start(mid, b, 1, ivy)
    for a in range(L.n_a[0]):
        ax = L.a_lo[0] + L.a_step[0] * float(a)
        sources = vx_index[a, ivx]
        weights = vx_weight[a, ivx]
        for slot in range(2):
            sa = sources[slot]
            wa = weights[slot]
            if wa > 0.0 and sa >= lo[2] and sa < lo[2] + n[2]:
                off, w0, w1 = landing(L, 0, centre(L, 2, sa), ax)
                rx = ix - off - row_start(mid, b, 0, sa)
                cell = base + ((rx * n[1] + ry) * n[2] + sa - lo[2]) * n[3] + ivy - lo[3]  # h column of (rx, ...)
                if w0 > 0.0 and rx >= 0 and rx < n[0]:
                    total += h[a, cell] * wa * w0
                if w1 > 0.0 and rx >= 1 and rx <= n[0]:
                    total += h[a, cell - n[1] * n[2] * n[3]] * wa * w1
    p[b, k + 1, j] = total
