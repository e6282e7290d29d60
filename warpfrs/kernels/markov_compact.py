"""The Markov baseline's real-time call on the CPU (`realtime/markov.py`): each vehicle's K moves
in one thread, over the cells with mass, as `kernels/compact.py` does for the predicted model.

The chain is stored as the real-time path stores it (over each vehicle's sheared regions, input
major: store[u * planes + slot]). One thread walks, per step and velocity cell, the bounds of the
position cells it wrote (`rows`, `span`): it mixes each cell with mass in place (the shared mix,
`kernels/markov.py`) and scatters each input's mass to the cells its move reaches, without
atomics. A target cell is zeroed when the bounds first cover it, so nothing is cleared between
calls and only the cells within the bounds hold this call's chain (`marginals` reads those).
Transfers of less than `floor` are not made; their mass, per move, is returned (see
`realtime/compact.py`)."""
import warp as wp

from warpfrs.kernels.compact import FAR, inside, overlap_box
from warpfrs.kernels.landing import landing
from warpfrs.kernels.lattice import Absorb, Lattice, Sources, axis_targets, centre, region_cell, sped
from warpfrs.kernels.markov import per_shape
from warpfrs.kernels.markov_region import region_slot

wp.set_module_options({"enable_backward": False})


@wp.func
def slot_of(S: Sources, offsets: wp.array2d(dtype=int), starts: wp.array(dtype=int), k: int, b: int, ix: int,
            iy: int, ivx: int, ivy: int) -> int:
    """The store slot of vehicle b's cell (ix, iy, ivx, ivy) at step k (S: every step's regions,
    row k B + b)."""
    return starts[k] + offsets[k, b] + region_slot(S, k * (offsets.shape[1] - 1) + b, ix, iy, ivx, ivy)


@wp.func
def cover(store: wp.array(dtype=float), planes: int, S: Sources, offsets: wp.array2d(dtype=int),
          starts: wp.array(dtype=int), rows: wp.array3d(dtype=wp.vec4i), span: wp.array2d(dtype=wp.vec4i), b: int,
          k: int, L: Lattice, ivx: int, ivy: int, x0: int, x1: int, y0: int, y1: int):
    """Widen vehicle b's step-k bounds of velocity cell (ivx, ivy) to hold positions x0..x1, y0..y1
    (clipped to its region, so that the bounds never leave it), zeroing every input of the cells
    they newly cover."""
    row = k * (offsets.shape[1] - 1) + b
    lo = S.lo[row]
    n = S.n[row]
    if ivx < lo[2] or ivx >= lo[2] + n[2] or ivy < lo[3] or ivy >= lo[3] + n[3]:
        return
    x0 = wp.max(x0, S.x_start[row, ivx])
    y0 = wp.max(y0, S.y_start[row, ivy])
    x1 = wp.min(x1, S.x_start[row, ivx] + n[0] - 1)
    y1 = wp.min(y1, S.y_start[row, ivy] + n[1] - 1)
    if x0 > x1 or y0 > y1:
        return
    v = ivx * L.n[3] + ivy
    r = rows[b, k, v]
    new = wp.vec4i(wp.min(r[0], x0), wp.max(r[1], x1), wp.min(r[2], y0), wp.max(r[3], y1))
    if new[0] == r[0] and new[1] == r[1] and new[2] == r[2] and new[3] == r[3]:
        return
    old = wp.vec4i(r[0], r[1] + 1, r[2], r[3] + 1)
    for ix in range(new[0], new[1] + 1):
        for iy in range(new[2], new[3] + 1):
            if not inside(ix, iy, old):
                slot = slot_of(S, offsets, starts, k, b, ix, iy, ivx, ivy)
                for u in range(L.n_a[0] * L.n_a[1]):
                    store[u * planes + slot] = 0.0
    rows[b, k, v] = new
    s = span[b, k]
    span[b, k] = wp.vec4i(wp.min(s[0], ivx), wp.max(s[1], ivx), wp.min(s[2], ivy), wp.max(s[3], ivy))


@wp.func
def cell_mass(store: wp.array(dtype=float), planes: int, slot: int, n_u: int) -> float:
    total = float(0.0)
    for u in range(n_u):
        total += store[u * planes + slot]
    return total


@per_shape
def propagate(mix, module: str, n_ax: int, n_ay: int):
    """The compact Markov kernel for n_ax x n_ay inputs: propagate(n_ax, n_ay)."""
    ax_int = wp.types.vector(length=n_ax, dtype=int)
    ax_float = wp.types.vector(length=n_ax, dtype=float)
    ay_int = wp.types.vector(length=n_ay, dtype=int)
    ay_float = wp.types.vector(length=n_ay, dtype=float)

    @wp.func
    def spread(store: wp.array(dtype=float), planes: int, S: Sources, offsets: wp.array2d(dtype=int),
               starts: wp.array(dtype=int), rows: wp.array3d(dtype=wp.vec4i), b: int, k: int, L: Lattice,
               plane: int, m: float,
               tx0: int, w_x: wp.vec2, ja: wp.vec2i, w_a: wp.vec2, ty0: int, w_y: wp.vec2, jb: wp.vec2i, w_b: wp.vec2,
               absorbs: int, absorbed: wp.vec4i) -> float:
        """Add mass m of input plane `plane` to its up to 16 landing cells at step k + 1 (positions
        tx0 + 0/1, ty0 + 0/1; velocities ja, jb; their weights) that lie within the step's
        bounds (`cover` made them hold every landing; this keeps the writes in the regions);
        -> the mass absorbed."""
        hit = float(0.0)
        for cx in range(2):
            tx = tx0 + cx
            if w_x[cx] > 0.0 and tx >= 0 and tx < L.n[0]:
                for cy in range(2):
                    ty = ty0 + cy
                    w = m * w_x[cx] * w_y[cy]
                    if w_y[cy] > 0.0 and ty >= 0 and ty < L.n[1]:
                        if absorbs != 0 and inside(tx, ty, absorbed):
                            hit += w
                        else:
                            for ca in range(2):
                                for cb in range(2):
                                    held = rows[b, k + 1, ja[ca] * L.n[3] + jb[cb]]
                                    if w_a[ca] * w_b[cb] > 0.0 and tx <= held[1] and ty >= held[2] \
                                            and ty <= held[3] and tx >= held[0]:
                                        slot = slot_of(S, offsets, starts, k + 1, b, tx, ty, ja[ca], jb[cb])
                                        store[plane + slot] += w * w_a[ca] * w_b[cb]
        return hit

    @wp.kernel(module=module)
    def propagate(L: Lattice, first: int, steps: int, store: wp.array(dtype=float), planes: int, S: Sources,
                  offsets: wp.array2d(dtype=int), starts: wp.array(dtype=int), start: wp.array(dtype=int),
                  mass: wp.array2d(dtype=float), norm: wp.array2d(dtype=float), chosen: wp.array2d(dtype=float),
                  aff: wp.array(dtype=float), A: Absorb, first_hit: int, floor: float,
                  rows: wp.array3d(dtype=wp.vec4i), span: wp.array2d(dtype=wp.vec4i),
                  summary: wp.array2d(dtype=wp.float64)):
        """Vehicle b = first + tid's chain: its step-0 region's cells (mass[b, c] of the c-th) on
        input start[b], then K moves, each mixing before it. summary[b] (2 K): P_k of steps 1..K
        (the mass on cells overlapping the ego, A; with first_hit absorbed there) and the mass of
        the transfers below `floor` in each move. rows, span: as in `kernels/compact.py`."""
        b = first + wp.tid()
        n_u = n_ax * n_ay
        for k in range(steps + 1):  # empty the last call's bounds
            s = span[b, k]
            for ivx in range(s[0], s[1] + 1):
                for ivy in range(s[2], s[3] + 1):
                    rows[b, k, ivx * L.n[3] + ivy] = wp.vec4i(FAR, -FAR, FAR, -FAR)
            span[b, k] = wp.vec4i(FAR, -FAR, FAR, -FAR)
        for j in range(2 * steps):
            summary[b, j] = wp.float64(0.0)
        n0 = S.n[b]
        for c in range(n0[0] * n0[1] * n0[2] * n0[3]):  # step 0: the initial cells (a few)
            ix, iy, ivx, ivy = region_cell(S, b, c)
            slot = starts[0] + offsets[0, b] + c
            for u in range(n_u):
                store[u * planes + slot] = wp.where(u == start[b], mass[b, c], 0.0)
            if mass[b, c] > 0.0:
                v = ivx * L.n[3] + ivy
                r = rows[b, 0, v]
                rows[b, 0, v] = wp.vec4i(wp.min(r[0], ix), wp.max(r[1], ix), wp.min(r[2], iy), wp.max(r[3], iy))
                s = span[b, 0]
                span[b, 0] = wp.vec4i(wp.min(s[0], ivx), wp.max(s[1], ivx), wp.min(s[2], ivy), wp.max(s[3], ivy))
        drift = A.drift[b]
        for k in range(steps + 1):
            hit_box = wp.vec4i(0, 0, 0, 0)
            if k > 0:
                hit_box = overlap_box(L, A.ego, A, b, k)
            absorbed = wp.vec4i(0, 0, 0, 0)
            if k < steps:
                absorbed = overlap_box(L, A.ego, A, b, k + 1)
            s = span[b, k]
            for ivx in range(s[0], s[1] + 1):
                for ivy in range(s[2], s[3] + 1):
                    v = ivx * L.n[3] + ivy
                    r = rows[b, k, v]
                    moving = k < steps and r[0] <= r[1] and norm[0, v] > 0.0
                    # where each input row lands (positions tx0 = ix + off, velocities ja / jb)
                    off_x = ax_int()
                    ja0 = ax_int()
                    ja1 = ax_int()
                    wx0 = ax_float()
                    wx1 = ax_float()
                    wa0 = ax_float()
                    wa1 = ax_float()
                    off_y = ay_int()
                    jb0 = ay_int()
                    jb1 = ay_int()
                    wy0 = ay_float()
                    wy1 = ay_float()
                    wb0 = ay_float()
                    wb1 = ay_float()
                    if moving:
                        for a in range(n_ax):
                            acc = L.a_lo[0] + L.a_step[0] * float(a)
                            o, w0, w1 = landing(L, 0, centre(L, 2, ivx) - drift[0], acc)
                            j0, v0, j1, v1 = axis_targets(L, sped(L, 2, ivx, acc), L.n[2], 1)
                            off_x[a] = o
                            wx0[a] = w0
                            wx1[a] = w1
                            ja0[a] = j0
                            wa0[a] = v0
                            ja1[a] = j1
                            wa1[a] = v1
                        for ib in range(n_ay):
                            acc = L.a_lo[1] + L.a_step[1] * float(ib)
                            o, w0, w1 = landing(L, 1, centre(L, 3, ivy) - drift[1], acc)
                            j0, v0, j1, v1 = axis_targets(L, sped(L, 3, ivy, acc), L.n[3], 1)
                            off_y[ib] = o
                            wy0[ib] = w0
                            wy1[ib] = w1
                            jb0[ib] = j0
                            wb0[ib] = v0
                            jb1[ib] = j1
                            wb1[ib] = v1
                        for a in range(n_ax):  # the targets' bounds, zeroed where new
                            for ib in range(n_ay):
                                for ca in range(2):
                                    for cb in range(2):
                                        if wp.where(ca == 0, wa0[a], wa1[a]) * wp.where(cb == 0, wb0[ib], wb1[ib]) \
                                                > 0.0:
                                            cover(store, planes, S, offsets, starts, rows, span, b, k + 1, L,
                                                  wp.where(ca == 0, ja0[a], ja1[a]), wp.where(cb == 0, jb0[ib],
                                                                                             jb1[ib]),
                                                  r[0] + off_x[a], r[1] + off_x[a] + 1, r[2] + off_y[ib],
                                                  r[3] + off_y[ib] + 1)
                    elif k < steps and r[0] <= r[1]:  # cannot move: the cells keep their mass
                        cover(store, planes, S, offsets, starts, rows, span, b, k + 1, L, ivx, ivy, r[0], r[1], r[2],
                              r[3])
                    for ix in range(r[0], r[1] + 1):
                        for iy in range(r[2], r[3] + 1):
                            slot = slot_of(S, offsets, starts, k, b, ix, iy, ivx, ivy)
                            total = cell_mass(store, planes, slot, n_u)
                            if total > 0.0:
                                if k > 0 and first_hit == 0 and inside(ix, iy, hit_box):
                                    summary[b, k - 1] += wp.float64(total)
                                if moving:
                                    mix(store, slot, planes, v, norm, chosen, aff)
                                    hit = float(0.0)
                                    left = float(0.0)
                                    for a in range(n_ax):
                                        for ib in range(n_ay):
                                            plane = (a * n_ay + ib) * planes
                                            m = store[plane + slot]
                                            if m > 0.0 and m < floor:
                                                left += m
                                            elif m > 0.0:
                                                hit += spread(store, planes, S, offsets, starts, rows, b, k, L,
                                                              plane, m, ix + off_x[a], wp.vec2(wx0[a], wx1[a]),
                                                              wp.vec2i(ja0[a], ja1[a]), wp.vec2(wa0[a], wa1[a]),
                                                              iy + off_y[ib], wp.vec2(wy0[ib], wy1[ib]),
                                                              wp.vec2i(jb0[ib], jb1[ib]), wp.vec2(wb0[ib], wb1[ib]),
                                                              first_hit, absorbed)
                                    summary[b, k] += wp.float64(hit)
                                    summary[b, steps + k] += wp.float64(left)
                                elif k < steps:
                                    there = slot_of(S, offsets, starts, k + 1, b, ix, iy, ivx, ivy)
                                    if first_hit != 0 and inside(ix, iy, absorbed):
                                        summary[b, k] += wp.float64(total)
                                    else:
                                        for u in range(n_u):
                                            store[u * planes + there] += store[u * planes + slot]

    return propagate


@wp.kernel
def marginals(L: Lattice, store: wp.array(dtype=float), planes: int, S: Sources, offsets: wp.array2d(dtype=int),
              starts: wp.array(dtype=int), rows: wp.array3d(dtype=wp.vec4i), span: wp.array2d(dtype=wp.vec4i),
              marginal: wp.array3d(dtype=float)):
    """marginal[b, k, ix ny + iy] += vehicle b's step-k mass on (ix, iy), summed over the inputs
    of the cells within its bounds; one thread per (vehicle, step), marginal zeroed by the caller."""
    b, k = wp.tid()
    s = span[b, k]
    for ivx in range(s[0], s[1] + 1):
        for ivy in range(s[2], s[3] + 1):
            r = rows[b, k, ivx * L.n[3] + ivy]
            for ix in range(r[0], r[1] + 1):
                for iy in range(r[2], r[3] + 1):
                    slot = slot_of(S, offsets, starts, k, b, ix, iy, ivx, ivy)
                    marginal[b, k, ix * L.n[1] + iy] += cell_mass(store, planes, slot, L.n_a[0] * L.n_a[1])
