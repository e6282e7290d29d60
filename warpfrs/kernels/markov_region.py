"""Warp kernels of the Markov baseline's real-time path (`realtime/markov.py`).

The chain is stored only over each vehicle's sheared region of each step (input major on CUDA, cell
major on the CPU: `at`), and moved by a gather: `lines` tabulates where the cells of each road
pair, (x, vx) and (y, vy), get their mass from under each input row (at most 2 x 2 sources, among
the pairs that hold mass), `step` has one thread per target cell that sums its sources for every
input and scores or absorbs the cell against the ego, and `mix_region` mixes the cells that hold
mass before the next move (the mix of `kernels/markov_mix.py`); no atomics but the collision sums,
every slot written once.
"""
import warp as wp

from warpfrs.kernels.lattice import (
    Absorb,
    Lattice,
    Sources,
    absorbs,
    batch_member,
    covered,
    in_row,
    region_cell,
    row_start,
    velocity_rows,
)
from warpfrs.kernels.markov_mix import per_shape

wp.set_module_options({"enable_backward": False})


@wp.func
def at(u: int, slot: int, layout: wp.vec2i) -> int:
    """Where input u of region slot `slot` lies in the store: u * layout[0] + slot * layout[1]
    (input major, (slots, 1), on CUDA, so that neighbouring threads read neighbouring floats; slot
    major, (1, inputs), on the CPU, so that a thread's inputs share cache lines)."""
    return u * layout[0] + slot * layout[1]


@wp.func
def region_slot(S: Sources, b: int, ix: int, iy: int, ivx: int, ivy: int) -> int:
    """The place of cell (ix, iy, ivx, ivy) among the cells of vehicle b's sheared region S (the
    order of `region_cell`); the cell must lie in the region."""
    lo = S.lo[b]
    n = S.n[b]
    rx = ix - row_start(S, b, 0, ivx)
    ry = iy - row_start(S, b, 1, ivy)
    return ((rx * n[1] + ry) * n[2] + ivx - lo[2]) * n[3] + ivy - lo[3]


@wp.func
def pair_sources(L: Lattice, S: Sources, b: int, pos: int, j: int, move: wp.vec4i, share: wp.vec4,
                 occupied: wp.array2d(dtype=int), stamp: int):
    """Where cell j of position axis pos (0: x, 1: y) gets its mass from along one input row: at
    most two velocity cells (move, share: a row of `landing.velocity_sources`), each from two
    position cells. Returns (count, part, weight, vel) of the sources in vehicle b's region S
    whose road pair holds mass (occupied[b, position cell * velocity cells + velocity cell] =
    stamp), listed first: each one's term of the region slot (`region_slot` is the x term plus
    the y term), weight and velocity cell."""
    n = S.n[b]
    scale = wp.where(pos == 0, n[1] * n[2] * n[3], n[2] * n[3])
    vel_scale = wp.where(pos == 0, n[3], 1)
    first_vel = S.lo[b][pos + 2]
    count = int(0)
    part = wp.vec4i()
    weight = wp.vec4()
    vel = wp.vec4i()
    for slot in range(2):
        sv = move[2 * slot]
        for d in range(2):
            w = share[2 * slot + d]
            src = j - move[2 * slot + 1] - d
            if w > 0.0 and in_row(S, b, pos, src, sv):
                if occupied[b, src * L.n[pos + 2] + sv] == stamp:
                    part[count] = (src - row_start(S, b, pos, sv)) * scale + (sv - first_vel) * vel_scale
                    weight[count] = w
                    vel[count] = sv
                    count += 1
    return count, part, weight, vel


@wp.struct
class Lines:
    """`pair_sources` of every cell of one road pair, (x, vx) or (y, vy), under every input row of
    the paired input axis, for B vehicles: row (input row * pairs + pair) of vehicle b, pair =
    position cell * velocity cells + velocity cell, so that neighbouring cells read neighbouring
    rows. Every cell with that pair shares them."""

    count: wp.array2d(dtype=int)
    part: wp.array2d(dtype=wp.vec4i)
    weight: wp.array2d(dtype=wp.vec4)
    vel: wp.array2d(dtype=wp.vec4i)


@wp.func
def line(L: Lattice, src: Sources, dst: Sources, b: int, pos: int, r: int, moves: wp.array3d(dtype=wp.vec4i),
         shares: wp.array3d(dtype=wp.vec4), occupied: wp.array2d(dtype=int), stamp: int, frame: int, out: Lines):
    """Row r of `out` for vehicle b (`Lines`): the sources in `src` of a pair of position axis pos,
    in the grid frame of table row `frame` (`regions.velocity_sources`); none where the pair lies
    outside the target region `dst`."""
    pairs = L.n[pos] * L.n[pos + 2]
    row = r / pairs
    j = (r - row * pairs) / L.n[pos + 2]
    v = r - row * pairs - j * L.n[pos + 2]
    count = int(0)
    if in_row(dst, b, pos, j, v):
        count, part, weight, vel = pair_sources(L, src, b, pos, j, moves[frame, row, v], shares[frame, row, v],
                                                occupied, stamp)
        out.part[b, r] = part
        out.weight[b, r] = weight
        out.vel[b, r] = vel
    out.count[b, r] = count


@wp.kernel
def lines(L: Lattice, src: Sources, dst: Sources, vx_moves: wp.array3d(dtype=wp.vec4i),
          vx_shares: wp.array3d(dtype=wp.vec4), vy_moves: wp.array3d(dtype=wp.vec4i),
          vy_shares: wp.array3d(dtype=wp.vec4), occupied_x: wp.array2d(dtype=int), occupied_y: wp.array2d(dtype=int),
          stamp: wp.array(dtype=int), A: Absorb, X: Lines, Y: Lines, first: int):
    """The `Lines` X ((x, vx) under ax rows) and Y ((y, vy) under ay rows) of a move from regions
    `src` (whose occupied pairs occupied_x, occupied_y carry stamp[0]) onto regions `dst`: one
    thread per (vehicle first + i, row of X, then of Y)."""
    i, r = wp.tid()
    b = first + i
    if r < X.count.shape[1]:
        line(L, src, dst, b, 0, r, vx_moves, vx_shares, occupied_x, stamp[0], A.frame[b][0], X)
    else:
        line(L, src, dst, b, 1, r - X.count.shape[1], vy_moves, vy_shares, occupied_y, stamp[0], A.frame[b][1], Y)


@wp.func
def load_line(lines: Lines, b: int, r: int, stuck_cells: int):
    """Row r of vehicle b's `lines`: count, parts, weights and (where the grid has stuck cells,
    stuck_cells != 0) the sources' velocity cells, loaded together rather than one after another."""
    vel = wp.vec4i()
    if stuck_cells != 0:
        vel = lines.vel[b, r]
    return lines.count[b, r], lines.part[b, r], lines.weight[b, r], vel


@wp.func
def gather(L: Lattice, store: wp.array(dtype=float), layout: wp.vec2i, cell: int, keep: bool, src: Sources, b: int,
           base: int, ix: int, iy: int, ivx: int, ivy: int, X: Lines, Y: Lines, norm: wp.array2d(dtype=float),
           stuck_cells: int) -> float:
    """Write store[at(u, cell, layout)], for every input u, with the mass that the move brings to
    cell (ix, iy, ivx, ivy) under u from vehicle b's previous region `src` (whose slots start at
    `base`), or 0 where not `keep`; returns the cell's total. The sources come from the move's
    `Lines` X and Y. Sources in velocity cells that cannot move (N = 0; stuck_cells: whether the
    grid has any) keep their mass, so the cell gets its own where it is such a cell."""
    n_ax = L.n_a[0]
    n_ay = L.n_a[1]
    own = int(-1)
    if stuck_cells != 0:
        if norm[0, ivx * L.n[3] + ivy] <= 0.0 and in_row(src, b, 0, ix, ivx) and in_row(src, b, 1, iy, ivy):
            own = base + region_slot(src, b, ix, iy, ivx, ivy)
    x_pairs = L.n[0] * L.n[2]
    y_pairs = L.n[1] * L.n[3]
    x_pair = ix * L.n[2] + ivx
    y_pair = iy * L.n[3] + ivy
    reached = own >= 0
    for a in range(n_ax):
        reached = reached or X.count[b, a * x_pairs + x_pair] > 0
    if not reached:  # (most cells outside the support)
        for u in range(n_ax * n_ay):
            store[at(u, cell, layout)] = 0.0
        return 0.0
    total = float(0.0)
    for a in range(n_ax):
        count_x, part_x, weight_x, vel_x = load_line(X, b, a * x_pairs + x_pair, stuck_cells)
        for ib in range(n_ay):
            u = a * n_ay + ib
            value = float(0.0)
            if count_x > 0:
                count_y, part_y, weight_y, vel_y = load_line(Y, b, ib * y_pairs + y_pair, stuck_cells)
                for i in range(count_x):
                    for j in range(count_y):
                        if stuck_cells == 0 or norm[0, vel_x[i] * L.n[3] + vel_y[j]] > 0.0:
                            value += weight_x[i] * weight_y[j] * store[at(u, base + part_x[i] + part_y[j], layout)]
            if own >= 0:
                value += store[at(u, own, layout)]
            total += value
            store[at(u, cell, layout)] = wp.where(keep, value, 0.0)
    return total


@wp.kernel
def step(L: Lattice, store: wp.array(dtype=float), layout: wp.vec2i, k: int, steps: int, src: Sources, dst: Sources,
         src_base: int, dst_base: int, X: Lines, Y: Lines, norm: wp.array2d(dtype=float), stuck_cells: int,
         start: wp.array(dtype=int), mass: wp.array2d(dtype=float), occupied_x: wp.array3d(dtype=int),
         occupied_y: wp.array3d(dtype=int), stamp: wp.array(dtype=int), A: Absorb, first_hit: int,
         summary: wp.array2d(dtype=wp.float64), first: int):
    """Step k of the real-time path for B vehicles: one thread per cell of the step's regions
    `dst` from cell `first` on (threads past them, of a fixed capacity, do nothing). The chain is
    stored as store[at(u, slot, layout)], each step's regions from slot src_base (k - 1) / dst_base
    (k) on, vehicle b's from there plus the regions' offsets[b].

    k = 0 places the initial mass (mass[b, c]: the c-th cell of b's region) on input start[b];
    k >= 1 gathers the move from step k - 1 (`gather`, from that move's `Lines` X and Y). A
    cell that overlaps the ego at step k (A: plans and boxes) adds its mass to summary[b, k - 1],
    P_k, and with first_hit it is absorbed: it keeps nothing. Before the next move (k < steps)
    a cell that keeps mass marks its road pairs in occupied_x[k, b] ((x, vx)) and
    occupied_y[k, b] ((y, vy)) with this call's stamp[0], for `lines` and `mix_region`, which
    mixes the cells of steps 0..K - 1 in place (step K keeps the chain as moved)."""
    t = first + wp.tid()
    if not covered(dst, t):
        return
    b = batch_member(dst.offsets, t)
    c = t - dst.offsets[b]
    ix, iy, ivx, ivy = region_cell(dst, b, c)
    cell = dst_base + t
    hit = k > 0 and absorbs(L, A, b, k, ix, iy)
    keep = not (hit and first_hit != 0)
    total = float(0.0)
    if k == 0:
        total = mass[b, c]
        for u in range(L.n_a[0] * L.n_a[1]):
            store[at(u, cell, layout)] = wp.where(u == start[b], total, 0.0)
    else:
        total = gather(L, store, layout, cell, keep, src, b, src_base + src.offsets[b], ix, iy, ivx, ivy, X, Y,
                       norm, stuck_cells)
    if hit and total > 0.0:
        wp.atomic_add(summary, b, k - 1, wp.float64(total))
    if keep and k < steps and total > 0.0:
        occupied_x[k, b, ix * L.n[2] + ivx] = stamp[0]
        occupied_y[k, b, iy * L.n[3] + ivy] = stamp[0]


@wp.kernel
def region_marginal(L: Lattice, store: wp.array(dtype=float), layout: wp.vec2i, region: Sources,
                    offsets: wp.array2d(dtype=int), step_starts: wp.array(dtype=int),
                    marginal: wp.array3d(dtype=float)):
    """marginal[b, k, cell] += vehicle b's step-k mass in velocity cell v on each position cell of
    its region, summed over the inputs (the stored chain of `step`; region: every step's regions,
    row k * B + b; offsets, step_starts: where each step's and vehicle's slots start). One thread per
    (vehicle, step, velocity cell); marginal zeroed by the caller."""
    b, k, v = wp.tid()
    r = k * marginal.shape[0] + b
    ivx, ivy, x0, y0, held = velocity_rows(L, region, r, v)
    if not held:
        return
    base = step_starts[k] + offsets[k, b] + region_slot(region, r, x0, y0, ivx, ivy)
    n = region.n[r]
    for rx in range(wp.min(n[0], L.n[0] - x0)):
        for ry in range(wp.min(n[1], L.n[1] - y0)):
            slot = base + (rx * n[1] + ry) * n[2] * n[3]
            total = float(0.0)
            for u in range(L.n_a[0] * L.n_a[1]):
                total += store[at(u, slot, layout)]
            if total != 0.0:
                wp.atomic_add(marginal, b, k, (x0 + rx) * L.n[1] + y0 + ry, total)


@per_shape
def mix_region(mix, module: str, n_ax: int, n_ay: int):
    """The real-time path's mixing kernel for n_ax x n_ay inputs: mix_region(n_ax, n_ay). (A
    launch of its own: fused into the gather, the mix slows that kernel down several times.)"""

    @wp.kernel(module=module)
    def mix_region(L: Lattice, store: wp.array(dtype=float), layout: wp.vec2i, k: int, region: Sources, base: int,
                   norm: wp.array2d(dtype=float), chosen: wp.array2d(dtype=float), aff: wp.array(dtype=float),
                   occupied_x: wp.array3d(dtype=int), occupied_y: wp.array3d(dtype=int), stamp: wp.array(dtype=int),
                   first: int):
        """The real-time path's mixing before move k, in place: one thread per cell of step k's
        regions from cell `first` on (stored from slot `base` on; threads past them do nothing),
        mixing the cells whose road pairs both hold mass (`step` marked them with stamp[0])."""
        t = first + wp.tid()
        if not covered(region, t):
            return
        b = batch_member(region.offsets, t)
        ix, iy, ivx, ivy = region_cell(region, b, t - region.offsets[b])
        if occupied_x[k, b, ix * L.n[2] + ivx] == stamp[0] and occupied_y[k, b, iy * L.n[3] + ivy] == stamp[0]:
            mix(store, at(0, base + t, layout), layout[0], ivx * L.n[3] + ivy, norm, chosen, aff)

    return mix_region
