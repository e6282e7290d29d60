"""The lattice in Warp: the grid, inputs and constraints as one struct, and the functions every
kernel shares (docs/engine.md, "Grid", "Transitions", "Admissibility").

A state transfer is one (state i, input u) pair: the cell centre of i moves under the constant
acceleration u for dt (v' = v + a dt, p' = p + (v + v') dt / 2) and lands on the grid through
the `nearest` or `split` mapping (`axis_targets`; `deposit` adds a share over the landing
cells). `Sources` names the states a launch covers: index boxes, sheared regions (the real-time
path) or a list. In the split mapping a fractional index within SNAP = 1e-4 of a whole number is
taken as that whole number, so exact landings stay exact despite float32 rounding. No kernels
live here: this module compiles into the kernels that use it.
"""
import warp as wp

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
def displacement(L: Lattice, axis: int, v: float, a: float) -> float:
    """Cells that a point moves along position axis 0 or 1 in dt at velocity v with acceleration
    a: the trapezoid rule (v + v') dt / 2 over the cell size, v' = v + a dt."""
    v2 = v + a * L.dt
    return (v + v2) * 0.5 * L.dt / L.step[axis]


@wp.func
def moved(L: Lattice, axis: int, i: int, v: float, a: float) -> float:
    """Fractional index, on position axis 0 or 1, of cell i's centre after dt.

    Written as i + displacement, which keeps float32 rounding at the displacement's scale.
    """
    return float(i) + displacement(L, axis, v, a)

@wp.func
def sped(L: Lattice, axis: int, i: int, a: float) -> float:
    """Fractional index, on velocity axis 2 or 3, of cell i's velocity after dt."""
    return float(i) + a * L.dt / L.step[axis]

@wp.func
def first_source(L: Lattice, t: int, shift: float) -> int:
    """Lowest source index whose move by `shift` cells could reach cell t (window of four)."""
    return t - int(wp.floor(shift)) - 2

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

@wp.func
def clear_region(L: Lattice, p: wp.array3d(dtype=float), S: Sources, step: int, first: int, stride: int):
    """p[b, step] = 0 over every vehicle b's region S, its cells first, first + stride, ... (a
    side job of a launch that runs before a scatter onto that region)."""
    for t in range(first, S.offsets[S.offsets.shape[0] - 1], stride):
        b, ix, iy, ivx, ivy, i = source(L, S, t)
        p[b, step, i] = 0.0

@wp.struct
class Targets:
    """Where one transfer lands: per axis (x, y, vx, vy) two cells and their weights."""

    j0: wp.vec4i
    w0: wp.vec4
    j1: wp.vec4i
    w1: wp.vec4

@wp.func
def targets(L: Lattice, ix: int, iy: int, ivx: int, ivy: int, vx: float, vy: float, ax: float, ay: float):
    """The landing cells of state (ix, iy, ivx, ivy) under input (ax, ay); (vx, vy) its velocity
    relative to the grid frame (the cell's centre minus the frame's drift), which moves it."""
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
def overlaps(L: Lattice, axis: int, i: int, e: float, half: float) -> bool:
    """The collision rule on one position axis (0: x, 1: y): whether the centre of cell i lies
    strictly within `half` (the summed half extents, m) of the ego's centre coordinate e."""
    return wp.abs(centre(L, axis, i) - e) < half


@wp.struct
class Absorb:
    """Per vehicle of a launch: its grid frame and the first-hit collision mode (docs/engine.md,
    "Frame", "Collision"). In the moving frame positions move by the velocity relative to the
    frame, v - drift[b]. With on = 1, mass that lands on a position cell overlapping the ego's box
    at the target step goes to a `hit` tally instead of the target array; on = 0 (the product
    mode): nothing is absorbed."""

    on: int
    ego: wp.array2d(dtype=wp.vec2)  # (B, K): the ego's centre at steps 1..K, each vehicle's grid frame (m)
    half: wp.array(dtype=wp.vec2)   # (B,): (Ls + Le) / 2, (Ws + We) / 2 of each vehicle and the ego (m)
    drift: wp.array(dtype=wp.vec2)  # (B,): the grid frame's velocity (m/s); 0 in the road frame
    frame: wp.array(dtype=wp.vec2i)  # (B,): drift's velocity cells, (nvx, nvy) for the road frame


@wp.func
def absorbs(L: Lattice, A: Absorb, b: int, step: int, jx: int, jy: int) -> bool:
    """Whether vehicle b's mass on position cell (jx, jy) at step `step` (1..K) is absorbed."""
    if A.on == 0:
        return False
    e = A.ego[b, step - 1]
    h = A.half[b]
    return overlaps(L, 0, jx, e[0], h[0]) and overlaps(L, 1, jy, e[1], h[1])


@wp.func
def deposit(L: Lattice, t: Targets, mass: float, dest: wp.array(dtype=float), stride: int, offset: int,
            outside: wp.array2d(dtype=wp.float64), out_row: int, bucket: int, A: Absorb, b: int, step: int,
            hit: wp.array2d(dtype=wp.float64), hit_row: int, hit_col: int):
    """Add `mass` over a transfer's landing cells: cell j gets its weight at dest[j * stride +
    offset]; shares off the grid go to outside[out_row, bucket] (out_row < 0: they are not tallied); shares
    on a position cell that `A` absorbs at `step` go to hit[hit_row, hit_col]. Zero weights are
    pruned axis by axis (on the paper grid only 4 of the 16 corners carry weight)."""
    for cx in range(2):
        jx, wx = pick(t, 0, cx)
        if wx > 0.0:
            for cy in range(2):
                jy, wy = pick(t, 1, cy)
                if wy > 0.0:
                    if jx < 0 or jx >= L.n[0] or jy < 0 or jy >= L.n[1]:
                        if out_row >= 0:
                            wp.atomic_add(outside, out_row, bucket, wp.float64(mass * wx * wy))
                    elif absorbs(L, A, b, step, jx, jy):
                        wp.atomic_add(hit, hit_row, hit_col, wp.float64(mass * wx * wy))
                    else:
                        for ca in range(2):
                            ja, wa = pick(t, 2, ca)
                            if wa > 0.0:
                                for cb in range(2):
                                    jb, wb = pick(t, 3, cb)
                                    if wb > 0.0:
                                        w = wx * wy * wa * wb
                                        wp.atomic_add(dest, flat(L, jx, jy, ja, jb) * stride + offset, mass * w)
