"""Warp kernels that move probability mass over the state grid (DESIGN.md section 3).

A state transfer is one (state i, input u) pair: the cell centre of i moves under the constant
acceleration u for dt (v' = v + a dt, p' = p + (v + v') dt / 2) and its share
p_i * q(u) / Z(i) lands on the grid through the `nearest` or `split` mapping, where
Z(i) = sum of q over the inputs admissible in i. Admissibility and Z depend on the velocity cell
only, so Z is a small (nvx, nvy) table computed once per step.

Two formulations of the same step:
- `scatter`: one thread per transfer, atomic adds into the target cells (the paper's shape);
- `gather`: one thread per target cell, summing its sources in a fixed order: no atomics,
  bitwise deterministic. Its `outside` and `stuck` mass come from `leak` and `chunk_sum`.
Kernels run in float32 (the `outside` and `stuck` sums in float64); the transition matrix is never
stored. In the split mapping a fractional index within SNAP = 1e-4 of a whole number is taken as
that whole number, so exact landings stay exact despite float32 rounding.
"""
import warp as wp

wp.set_module_options({"enable_backward": False})

# Split mapping: a fractional index this close to a whole number lands on that cell alone. On the
# paper grid velocities land exactly on centres; float32 rounding must not smear them over two.
SNAP = wp.constant(1.0e-4)


@wp.struct
class Lattice:
    """Grid, inputs, time step, mapping and constraints, as one kernel argument."""

    lo: wp.vec4          # lowest cell centre of x, y, vx, vy (m, m, m/s, m/s)
    step: wp.vec4        # cell sizes
    n: wp.vec4i          # cells per axis
    a_lo: wp.vec2        # lowest input centre of ax, ay (m/s^2)
    a_step: wp.vec2
    n_a: wp.vec2i        # inputs per axis
    dt: float            # s
    split: int           # 1: multilinear split, 0: nearest cell
    forward: int         # constraint switches (1 = checked)
    acceleration: int
    heading: int
    a_max: float         # m/s^2
    v_switch: float      # m/s
    tan_heading: float


@wp.func
def centre(L: Lattice, axis: int, i: int) -> float:
    return L.lo[axis] + L.step[axis] * float(i)


@wp.func
def input_accel(L: Lattice, u: int):
    """(ax, ay) of flat input u."""
    a = u / L.n_a[1]
    b = u - a * L.n_a[1]
    return L.a_lo[0] + L.a_step[0] * float(a), L.a_lo[1] + L.a_step[1] * float(b)


@wp.func
def admissible(L: Lattice, vx: float, vy: float, ax: float, ay: float) -> bool:
    """Whether input (ax, ay) may be used in a state of velocity (vx, vy)."""
    vx2 = vx + ax * L.dt
    vy2 = vy + ay * L.dt
    vx_top = L.lo[2] + L.step[2] * float(L.n[2] - 1)
    vy_top = L.lo[3] + L.step[3] * float(L.n[3] - 1)
    if vx2 < L.lo[2] - 0.5 * L.step[2] or vx2 > vx_top + 0.5 * L.step[2]:
        return False
    if vy2 < L.lo[3] - 0.5 * L.step[3] or vy2 > vy_top + 0.5 * L.step[3]:
        return False
    if L.forward != 0 and vx2 <= 0.0:
        return False
    if L.acceleration != 0:
        if vx > L.v_switch and ax > L.a_max * L.v_switch / vx:
            return False
        if ax * ax + ay * ay > L.a_max * L.a_max:
            return False
    if L.heading != 0 and wp.abs(vy2) > vx2 * L.tan_heading:
        return False
    return True


@wp.func
def hat(d: float) -> float:
    """Share of a cell-sized box at fractional offset d that falls on a cell (split mapping)."""
    return wp.max(0.0, 1.0 - wp.abs(d))


@wp.func
def clamp_index(j: int, n: int, clamp: int) -> int:
    """Velocity axes clamp to the edge cell; position axes keep the index (out of range: outside)."""
    if clamp != 0:
        return wp.clamp(j, 0, n - 1)
    return j


@wp.func
def snapped(f: float) -> float:
    """f, or the whole number within SNAP of it (so exact landings stay exact in float32)."""
    w = wp.round(f)
    if wp.abs(f - w) < SNAP:
        return w
    return f


@wp.func
def axis_targets(L: Lattice, f: float, n: int, clamp: int):
    """The (at most two) cells that fractional index f reaches on one axis, with their weights."""
    if L.split != 0:
        g = snapped(f)
        j0 = int(wp.floor(g))
        return (clamp_index(j0, n, clamp), hat(g - float(j0)),
                clamp_index(j0 + 1, n, clamp), hat(g - float(j0 + 1)))
    return clamp_index(int(wp.floor(f + 0.5)), n, clamp), 1.0, 0, 0.0


@wp.func
def axis_weight(L: Lattice, f: float, n: int, clamp: int, t: int) -> float:
    """The weight with which fractional index f reaches cell t on one axis (gather side)."""
    j0, w0, j1, w1 = axis_targets(L, f, n, clamp)
    w = float(0.0)
    if j0 == t:
        w += w0
    if j1 == t:
        w += w1
    return w


@wp.func
def moved(L: Lattice, axis: int, i: int, v: float, a: float) -> float:
    """Fractional index, on position axis 0 or 1, of cell i's centre after dt (trapezoid rule).

    Written as i + displacement / step, which keeps float32 rounding at the displacement's scale.
    """
    v2 = v + a * L.dt
    return float(i) + (v + v2) * 0.5 * L.dt / L.step[axis]


@wp.func
def sped(L: Lattice, axis: int, i: int, a: float) -> float:
    """Fractional index, on velocity axis 2 or 3, of cell i's velocity after dt."""
    return float(i) + a * L.dt / L.step[axis]


@wp.func
def flat(L: Lattice, ix: int, iy: int, ivx: int, ivy: int) -> int:
    return ((ix * L.n[1] + iy) * L.n[2] + ivx) * L.n[3] + ivy


@wp.func
def box_cell(lo: wp.vec4i, n: wp.vec4i, t: int):
    """(ix, iy, ivx, ivy) of the t-th state of the index box starting at lo with n cells per axis."""
    return (lo[0] + t / (n[3] * n[2] * n[1]), lo[1] + (t / (n[3] * n[2])) % n[1], lo[2] + (t / n[3]) % n[2],
            lo[3] + t % n[3])


@wp.func
def cell(L: Lattice, i: int):
    """(ix, iy, ivx, ivy) of flat state index i."""
    return (i / (L.n[3] * L.n[2] * L.n[1]), (i / (L.n[3] * L.n[2])) % L.n[1], (i / L.n[3]) % L.n[2],
            i % L.n[3])


@wp.struct
class Sources:
    """The states a launch covers, for B vehicles: vehicle b owns threads offsets[b] ..
    offsets[b + 1] - 1, which walk its region or, when listed = 1, list[t]. A region is the index
    box (lo[b], n[b]) or, when sheared = 1, sheared rows: velocity box lo[b][2:] + n[b][2:], and per
    velocity cell a position row of n[b][0] (n[b][1]) cells from x_start[b, vx] (y_start[b, vy]).
    Threads past offsets[B] have nothing to do (a CUDA graph launches a fixed capacity)."""

    lo: wp.array(dtype=wp.vec4i)
    n: wp.array(dtype=wp.vec4i)
    offsets: wp.array(dtype=int)
    listed: int
    list: wp.array(dtype=int)
    sheared: int
    x_start: wp.array2d(dtype=int)
    y_start: wp.array2d(dtype=int)


@wp.func
def batch_member(offsets: wp.array(dtype=int), t: int) -> int:
    """The vehicle b whose range [offsets[b], offsets[b + 1]) holds thread t (binary search)."""
    lo = int(0)
    hi = offsets.shape[0] - 1
    while hi - lo > 1:
        mid = (lo + hi) / 2
        if offsets[mid] <= t:
            lo = mid
        else:
            hi = mid
    return lo


@wp.func
def covered(S: Sources, t: int) -> bool:
    return t < S.offsets[S.offsets.shape[0] - 1]


@wp.func
def row_start(S: Sources, b: int, pos: int, vel_cell: int) -> int:
    """First cell of vehicle b's region on position axis pos (0: x, 1: y) in velocity cell vel_cell."""
    if S.sheared != 0:
        if pos == 0:
            return S.x_start[b, vel_cell]
        return S.y_start[b, vel_cell]
    return S.lo[b][pos]


@wp.func
def region_cell(S: Sources, b: int, t: int):
    """(ix, iy, ivx, ivy) of the t-th cell of vehicle b's region."""
    rx, ry, ivx, ivy = box_cell(S.lo[b], S.n[b], t)
    if S.sheared != 0:
        return rx + S.x_start[b, ivx], ry + S.y_start[b, ivy], ivx, ivy
    return rx, ry, ivx, ivy


@wp.func
def in_row(S: Sources, b: int, pos: int, j: int, vel_cell: int) -> bool:
    """Whether cell j of position axis pos, in velocity cell vel_cell of the paired velocity axis,
    lies in vehicle b's region (for the pair alone)."""
    lo = S.lo[b]
    n = S.n[b]
    if vel_cell < lo[pos + 2] or vel_cell >= lo[pos + 2] + n[pos + 2]:
        return False
    r = j - row_start(S, b, pos, vel_cell)
    return r >= 0 and r < n[pos]


@wp.func
def velocity_rows(L: Lattice, S: Sources, b: int, v: int):
    """(ivx, ivy, x0, y0, held) of flat velocity cell v: its indices, the first cells of its x and
    y rows in vehicle b's region, and whether the region holds that velocity cell."""
    ivx = v / L.n[3]
    ivy = v - ivx * L.n[3]
    x0 = row_start(S, b, 0, ivx)
    y0 = row_start(S, b, 1, ivy)
    return ivx, ivy, x0, y0, in_row(S, b, 0, x0, ivx) and in_row(S, b, 1, y0, ivy)


@wp.func
def source(L: Lattice, S: Sources, t: int):
    """(vehicle, ix, iy, ivx, ivy, flat index) of the t-th state a launch covers."""
    b = batch_member(S.offsets, t)
    if S.listed != 0:
        i = S.list[t]
        ix, iy, ivx, ivy = cell(L, i)
        return b, ix, iy, ivx, ivy, i
    ix, iy, ivx, ivy = region_cell(S, b, t - S.offsets[b])
    return b, ix, iy, ivx, ivy, flat(L, ix, iy, ivx, ivy)


@wp.struct
class Targets:
    """Where one transfer lands: per axis (x, y, vx, vy) two cells and their weights."""

    j0: wp.vec4i
    w0: wp.vec4
    j1: wp.vec4i
    w1: wp.vec4


@wp.func
def targets(L: Lattice, ix: int, iy: int, ivx: int, ivy: int, vx: float, vy: float, ax: float, ay: float):
    """The landing cells of state (ix, iy, ivx, ivy) with velocity (vx, vy) under input (ax, ay)."""
    t = Targets()
    x0, wx0, x1, wx1 = axis_targets(L, moved(L, 0, ix, vx, ax), L.n[0], 0)
    y0, wy0, y1, wy1 = axis_targets(L, moved(L, 1, iy, vy, ay), L.n[1], 0)
    a0, wa0, a1, wa1 = axis_targets(L, sped(L, 2, ivx, ax), L.n[2], 1)
    b0, wb0, b1, wb1 = axis_targets(L, sped(L, 3, ivy, ay), L.n[3], 1)
    t.j0 = wp.vec4i(x0, y0, a0, b0)
    t.w0 = wp.vec4(wx0, wy0, wa0, wb0)
    t.j1 = wp.vec4i(x1, y1, a1, b1)
    t.w1 = wp.vec4(wx1, wy1, wa1, wb1)
    return t


@wp.func
def corner(L: Lattice, t: Targets, c: int):
    """Corner c (0..15, one bit per axis) of a transfer's landing box: (flat cell or -1 when the
    position is off the grid, weight)."""
    j = wp.vec4i()
    w = float(1.0)
    for axis in range(4):
        if (c >> axis) & 1 == 0:
            j[axis] = t.j0[axis]
            w *= t.w0[axis]
        else:
            j[axis] = t.j1[axis]
            w *= t.w1[axis]
    if j[0] < 0 or j[0] >= L.n[0] or j[1] < 0 or j[1] >= L.n[1]:
        return -1, w
    return flat(L, j[0], j[1], j[2], j[3]), w


@wp.func
def pick(t: Targets, axis: int, second: int):
    """Cell and weight of a transfer's first (second = 0) or second landing cell on one axis."""
    if second == 0:
        return t.j0[axis], t.w0[axis]
    return t.j1[axis], t.w1[axis]


@wp.func
def deposit(L: Lattice, t: Targets, mass: float, dest: wp.array(dtype=float), stride: int, offset: int,
            outside: wp.array2d(dtype=wp.float64), k: int, bucket: int):
    """Add `mass` over a transfer's landing cells: cell j gets its weight at dest[j * stride +
    offset]; shares off the grid go to outside[k, bucket] (k < 0: they are not tallied). Zero
    weights are pruned axis by axis (on the paper grid only 4 of the 16 corners carry weight)."""
    for cx in range(2):
        jx, wx = pick(t, 0, cx)
        if wx > 0.0:
            for cy in range(2):
                jy, wy = pick(t, 1, cy)
                if wy > 0.0:
                    if jx < 0 or jx >= L.n[0] or jy < 0 or jy >= L.n[1]:
                        if k >= 0:
                            wp.atomic_add(outside, k, bucket, wp.float64(mass * wx * wy))
                    else:
                        for ca in range(2):
                            ja, wa = pick(t, 2, ca)
                            if wa > 0.0:
                                for cb in range(2):
                                    jb, wb = pick(t, 3, cb)
                                    if wb > 0.0:
                                        w = wx * wy * wa * wb
                                        wp.atomic_add(dest, flat(L, jx, jy, ja, jb) * stride + offset, mass * w)


@wp.kernel
def normaliser(table: wp.array2d(dtype=wp.int32), q: wp.array2d(dtype=float), z: wp.array2d(dtype=float)):
    """z[k, v] = sum of q[k, u] over the inputs admissible in velocity cell v (table[u, v] = 1,
    from `admissibility`); one thread per (step, cell), all steps in one launch."""
    k, v = wp.tid()
    total = float(0.0)
    for u in range(q.shape[1]):
        if table[u, v] != 0:
            total += q[k, u]
    z[k, v] = total


@wp.kernel
def admissibility(L: Lattice, table: wp.array3d(dtype=wp.int32)):
    """table[u, vx cell, vy cell] = 1 where input u is admissible (the engine's static table)."""
    u, ivx, ivy = wp.tid()
    ax, ay = input_accel(L, u)
    table[u, ivx, ivy] = wp.where(admissible(L, centre(L, 2, ivx), centre(L, 3, ivy), ax, ay), 1, 0)


@wp.func
def send(L: Lattice, ix: int, iy: int, ivx: int, ivy: int, u: int, share: float, p_next: wp.array(dtype=float),
         outside: wp.array2d(dtype=wp.float64), k: int, bucket: int):
    """Input u's share of state (ix, iy, ivx, ivy) to its landing cells, where u is admissible
    (`deposit`: k < 0 leaves off-grid shares untallied)."""
    vx = centre(L, 2, ivx)
    vy = centre(L, 3, ivy)
    ax, ay = input_accel(L, u)
    if not admissible(L, vx, vy, ax, ay):
        return
    if share > 0.0:
        deposit(L, targets(L, ix, iy, ivx, ivy, vx, vy, ax, ay), share, p_next, 1, 0, outside, k, bucket)


@wp.func
def transfer(L: Lattice, i: int, ix: int, iy: int, ivx: int, ivy: int, u: int, p: wp.array(dtype=float),
             qu: float, z: wp.array(dtype=float), p_next: wp.array(dtype=float),
             outside: wp.array2d(dtype=wp.float64), stuck: wp.array2d(dtype=wp.float64), k: int):
    """State i = (ix, iy, ivx, ivy) sends its share for input u (box probability qu) to its target
    cells atomically.

    `outside[k, :]` and `stuck[k, :]` receive the mass that leaves the grid or cannot move, spread
    over buckets (one float64 address would serialise millions of atomics on a GPU).
    """
    bucket = (i * 7 + u) % outside.shape[1]
    mass = p[i]
    if mass == 0.0:
        return
    zi = z[ivx * L.n[3] + ivy]
    if zi <= 0.0:
        if u == 0:
            wp.atomic_add(p_next, i, mass)
            wp.atomic_add(stuck, k, bucket, wp.float64(mass))
        return
    send(L, ix, iy, ivx, ivy, u, mass * qu / zi, p_next, outside, k, bucket)


@wp.kernel
def scatter(L: Lattice, p: wp.array3d(dtype=float), q: wp.array3d(dtype=float), z: wp.array3d(dtype=float),
            outside: wp.array3d(dtype=wp.float64), stuck: wp.array3d(dtype=wp.float64), k: int, S: Sources):
    """Step k -> k + 1 of B vehicles, one thread per state transfer (i, u), i among each vehicle's
    sources (its support box on CUDA; on the CPU, where a thread costs more, the list of states
    with mass). p (B, K + 1, N), q (B, K, n_u), z (B, K, velocity cells), outside / stuck
    (B, K + 1, buckets)."""
    t, u = wp.tid()
    if covered(S, t):
        b, ix, iy, ivx, ivy, i = source(L, S, t)
        transfer(L, i, ix, iy, ivx, ivy, u, p[b, k], q[b, k, u], z[b, k], p[b, k + 1], outside[b], stuck[b], k + 1)


@wp.func
def clear_region(L: Lattice, p: wp.array3d(dtype=float), S: Sources, step: int, first: int, stride: int):
    """p[b, step] = 0 over every vehicle b's region S, its cells first, first + stride, ... (a
    side job of a launch that runs before a scatter onto that region)."""
    for t in range(first, S.offsets[S.offsets.shape[0] - 1], stride):
        b, ix, iy, ivx, ivy, i = source(L, S, t)
        p[b, step, i] = 0.0


@wp.kernel
def scatter_region(L: Lattice, p: wp.array3d(dtype=float), q: wp.array3d(dtype=float), z: wp.array3d(dtype=float),
                   k: int, S: Sources, sources: int, clear: Sources, clear_step: int, threads: int,
                   summary: wp.array2d(dtype=wp.float64)):
    """Move k of the real-time call as `scatter` does it, one thread per transfer (t, u) from
    step k's sheared regions S (t < sources, the capacity), for the moves whose few sources make
    two gathers slower than atomics. p[b, k + 1] must be zero over the cells the move reaches;
    stuck mass also goes to summary[b, K + k], as in the factored step; off-grid mass is not
    tallied. A transfer's loads (p, Z, q) issue together, before any test of their values. The
    threads t >= sources (threads: the launch's first dimension) zero p[b, clear_step] over the
    regions `clear` instead, the next such move's target (clear_step < 0: none), so that no
    thread waits on both jobs."""
    t, u = wp.tid()
    if t >= sources:
        if clear_step >= 0:
            clear_region(L, p, clear, clear_step, (t - sources) * q.shape[2] + u, (threads - sources) * q.shape[2])
        return
    live = covered(S, t)
    b, ix, iy, ivx, ivy, i = source(L, S, t)  # past the regions (not live): a cell beyond, not read
    mass = p[b, k, wp.where(live, i, 0)]
    zi = z[b, k, ivx * L.n[3] + ivy]
    qu = q[b, k, u]
    if not live or mass == 0.0:
        return
    if zi <= 0.0:
        if u == 0:
            wp.atomic_add(p, b, k + 1, i, mass)
            wp.atomic_add(summary, b, z.shape[1] + k, wp.float64(mass))
        return
    send(L, ix, iy, ivx, ivy, u, mass * qu / zi, p[b, k + 1], summary, -1, 0)


@wp.func
def first_source(L: Lattice, t: int, shift: float) -> int:
    """Lowest source index whose move by `shift` cells could reach cell t (window of four)."""
    return t - int(wp.floor(shift)) - 2


@wp.func
def gather_positions(L: Lattice, p: wp.array(dtype=float), tx: int, ty: int, sa: int, sb: int,
                     vx: float, vy: float, ax: float, ay: float, scale: float) -> float:
    """Mass that sources of velocity cell (sa, sb) send to position cell (tx, ty), times scale."""
    vx2 = vx + ax * L.dt
    vy2 = vy + ay * L.dt
    x_first = first_source(L, tx, (vx + vx2) * 0.5 * L.dt / L.step[0])
    y_first = first_source(L, ty, (vy + vy2) * 0.5 * L.dt / L.step[1])
    total = float(0.0)
    for sx in range(wp.max(x_first, 0), wp.min(x_first + 4, L.n[0])):
        wx = axis_weight(L, moved(L, 0, sx, vx, ax), L.n[0], 0, tx)
        if wx > 0.0:
            for sy in range(wp.max(y_first, 0), wp.min(y_first + 4, L.n[1])):
                wy = axis_weight(L, moved(L, 1, sy, vy, ay), L.n[1], 0, ty)
                if wy > 0.0:
                    mass = p[flat(L, sx, sy, sa, sb)]
                    if mass > 0.0:
                        total += mass * scale * wx * wy
    return total


@wp.kernel
def gather(L: Lattice, p: wp.array(dtype=float), q: wp.array(dtype=float),
           z: wp.array(dtype=float), p_next: wp.array(dtype=float), box_lo: wp.vec4i, box_n: wp.vec4i):
    """One thread per target cell of the index box that can receive mass: sum every transfer
    that reaches it, in a fixed order."""
    t = wp.tid()
    tx, ty, ta, tb = box_cell(box_lo, box_n, t)
    j = flat(L, tx, ty, ta, tb)
    total = float(0.0)
    if z[ta * L.n[3] + tb] <= 0.0:
        total = p[j]  # a state that cannot move keeps its mass
    for u in range(q.shape[0]):
        qu = q[u]
        if qu > 0.0:
            ax, ay = input_accel(L, u)
            a_first = first_source(L, ta, ax * L.dt / L.step[2])
            b_first = first_source(L, tb, ay * L.dt / L.step[3])
            for sa in range(wp.max(a_first, 0), wp.min(a_first + 4, L.n[2])):
                vx = centre(L, 2, sa)
                wa = axis_weight(L, sped(L, 2, sa, ax), L.n[2], 1, ta)
                if wa > 0.0:
                    for sb in range(wp.max(b_first, 0), wp.min(b_first + 4, L.n[3])):
                        vy = centre(L, 3, sb)
                        wb = axis_weight(L, sped(L, 3, sb, ay), L.n[3], 1, tb)
                        zs = z[sa * L.n[3] + sb]
                        if wb > 0.0 and zs > 0.0 and admissible(L, vx, vy, ax, ay):
                            total += gather_positions(L, p, tx, ty, sa, sb, vx, vy, ax, ay,
                                                      qu / zs * wa * wb)
    p_next[j] = total


@wp.kernel
def leak(L: Lattice, p: wp.array(dtype=float), q: wp.array(dtype=float), z: wp.array(dtype=float),
         box_lo: wp.vec4i, box_n: wp.vec4i, outside: wp.array(dtype=float), stuck: wp.array(dtype=float)):
    """Per source state of the box (t-th): the mass its move sends off the grid, and the mass that
    cannot move."""
    t = wp.tid()
    ix, iy, ivx, ivy = box_cell(box_lo, box_n, t)
    mass = p[flat(L, ix, iy, ivx, ivy)]
    out_t = float(0.0)
    stuck_t = float(0.0)
    if mass > 0.0:
        zi = z[ivx * L.n[3] + ivy]
        if zi <= 0.0:
            stuck_t = mass
        else:
            vx = centre(L, 2, ivx)
            vy = centre(L, 3, ivy)
            for u in range(q.shape[0]):
                ax, ay = input_accel(L, u)
                if q[u] > 0.0 and admissible(L, vx, vy, ax, ay):
                    tg = targets(L, ix, iy, ivx, ivy, vx, vy, ax, ay)
                    for c in range(16):
                        j, w = corner(L, tg, c)
                        if j < 0:
                            out_t += mass * q[u] / zi * w
    outside[t] = out_t
    stuck[t] = stuck_t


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
def collision_sum(L: Lattice, marginal: wp.array2d(dtype=float), ego: wp.array(dtype=wp.vec2),
                  half_length: float, half_width: float, p_step: wp.array(dtype=float)):
    """p_step[k] = mass of step k + 1 on position cells whose centre overlaps the ego's box.

    half_length / half_width: (Ls + Le) / 2 and (Ws + We) / 2 in metres.
    """
    k = wp.tid()
    e = ego[k]
    total = float(0.0)
    for ix in range(L.n[0]):
        if wp.abs(centre(L, 0, ix) - e[0]) < half_length:
            for iy in range(L.n[1]):
                if wp.abs(centre(L, 1, iy) - e[1]) < half_width:
                    total += marginal[k + 1, ix * L.n[1] + iy]
    p_step[k] = total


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
def collision_direct(L: Lattice, p: wp.array3d(dtype=float), ego: wp.array2d(dtype=wp.vec2), region: Sources,
                     half_length: float, half_width: float, summary: wp.array2d(dtype=wp.float64)):
    """summary[b, k] += mass of vehicle b's step k + 1 in velocity cell v on the position cells
    overlapping the ego; one thread per (vehicle, step, velocity cell), no position marginal
    needed (the real-time path). Only the step's region is read (region: every step's regions,
    row k * B + b, with x_start / y_start rows alike): the rest of p may hold an earlier call's
    values."""
    b, k, v = wp.tid()
    r = (k + 1) * p.shape[0] + b
    ivx, ivy, x0, y0, held = velocity_rows(L, region, r, v)
    if not held:
        return
    n = region.n[r]
    e = ego[b, k]
    n_vel = L.n[2] * L.n[3]
    x_first = wp.max(x0, int(wp.ceil((e[0] - half_length - L.lo[0]) / L.step[0])))
    y_first = wp.max(y0, int(wp.ceil((e[1] - half_width - L.lo[1]) / L.step[1])))
    total = float(0.0)
    for ix in range(x_first, wp.min(x0 + n[0], L.n[0])):
        if centre(L, 0, ix) - e[0] >= half_length:
            break
        if wp.abs(centre(L, 0, ix) - e[0]) < half_length:
            for iy in range(y_first, wp.min(y0 + n[1], L.n[1])):
                if centre(L, 1, iy) - e[1] >= half_width:
                    break
                if wp.abs(centre(L, 1, iy) - e[1]) < half_width:
                    total += p[b, k + 1, (ix * L.n[1] + iy) * n_vel + v]
    if total > 0.0:
        wp.atomic_add(summary, b, k, wp.float64(total))


@wp.kernel
def read_back(summary: wp.array(dtype=wp.float64), host: wp.array(dtype=wp.float64)):
    """host[t] = summary[t]: the real-time call's results written by the last launch straight
    into pinned host memory that the device maps, which ends a GPU's chain sooner than a copy."""
    t = wp.tid()
    host[t] = summary[t]


@wp.kernel
def summarise(stuck: wp.array3d(dtype=wp.float64), summary: wp.array2d(dtype=wp.float64)):
    """summary[b, K + k - 1] += the scatter's stuck mass of step k, summed over its buckets: the
    real-time call reads P_k and the stuck mass back in one copy. One thread per (vehicle, step,
    bucket)."""
    b, k, bucket = wp.tid()
    value = stuck[b, k, bucket]
    if k > 0 and value != wp.float64(0.0):
        wp.atomic_add(summary, b, stuck.shape[1] - 1 + k - 1, value)
