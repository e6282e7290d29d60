"""The real-time call on the CPU: each vehicle's K moves in one thread, over the cells with mass.

A CPU runs a launch's threads one after another, so the cost of a step is the work its threads
do, not their count: the regions that a GPU launches over are mostly cells without mass (a
narrow mixture's support fills a small share of them). Here one thread moves one vehicle
through all K steps and keeps, per step and velocity cell, the bounds of the position cells it
wrote (`rows`, and `span`, the bounds of the velocity cells with any); it walks only those,
reads each velocity cell's shares q(u) / Z(v) and landings once for all of its positions, and
scatters without atomics (no other thread writes the vehicle's cells). Vehicles of one call are
independent threads, so a caller may split a call's vehicles over several launches at once
(Warp's CPU launches release the interpreter lock).

Cells holding less than `floor` are not moved (their mass stays counted at their own step); the
mass so left behind, per step, is returned, so that the caller can bound what it changes (at
most that much at any later step) and rerun with floor 0 where the bound is too loose. The
landings are those of the factored step (`landing.landing`): one position shift and fraction
per velocity and input, as the scatter kernel computes them cell by cell.

A launch begins by clearing what the vehicle's previous launch wrote (its rows), so that p need
not be zeroed between calls: `rows` and `span` must start empty (`EMPTY`)."""
import warp as wp

from warpfrs.kernels.collision import overlap_span
from warpfrs.kernels.landing import landing
from warpfrs.kernels.lattice import Absorb, Lattice, axis_targets, centre, flat, sped

wp.set_module_options({"enable_backward": False})

FAR = 1 << 30  # the bounds (FAR, -FAR) of a row or span without cells
EMPTY = (FAR, -FAR, FAR, -FAR)


@wp.func
def grow(rows: wp.array3d(dtype=wp.vec4i), span: wp.array2d(dtype=wp.vec4i), b: int, k: int, ivx: int, ivy: int,
         L: Lattice, x0: int, x1: int, y0: int, y1: int):
    """Widen the bounds of vehicle b's step k to hold positions x0..x1, y0..y1 of velocity cell
    (ivx, ivy), clipped to the grid (nothing where the clip leaves no cell)."""
    x0 = wp.max(x0, 0)
    y0 = wp.max(y0, 0)
    x1 = wp.min(x1, L.n[0] - 1)
    y1 = wp.min(y1, L.n[1] - 1)
    if x0 > x1 or y0 > y1:
        return
    v = ivx * L.n[3] + ivy
    r = rows[b, k, v]
    rows[b, k, v] = wp.vec4i(wp.min(r[0], x0), wp.max(r[1], x1), wp.min(r[2], y0), wp.max(r[3], y1))
    s = span[b, k]
    span[b, k] = wp.vec4i(wp.min(s[0], ivx), wp.max(s[1], ivx), wp.min(s[2], ivy), wp.max(s[3], ivy))


@wp.func
def clear(p: wp.array(dtype=float), start: int, rows: wp.array3d(dtype=wp.vec4i), span: wp.array2d(dtype=wp.vec4i),
          b: int, k: int, L: Lattice):
    """Zero vehicle b's step k (p[start + i]) over its rows and empty them."""
    s = span[b, k]
    for ivx in range(s[0], s[1] + 1):
        for ivy in range(s[2], s[3] + 1):
            v = ivx * L.n[3] + ivy
            r = rows[b, k, v]
            for ix in range(r[0], r[1] + 1):
                for iy in range(r[2], r[3] + 1):
                    p[start + flat(L, ix, iy, ivx, ivy)] = 0.0
            rows[b, k, v] = wp.vec4i(FAR, -FAR, FAR, -FAR)
    span[b, k] = wp.vec4i(FAR, -FAR, FAR, -FAR)


@wp.func
def inside(ix: int, iy: int, box: wp.vec4i) -> bool:
    """Whether position (ix, iy) lies in box (x lo, x hi + 1, y lo, y hi + 1)."""
    return ix >= box[0] and ix < box[1] and iy >= box[2] and iy < box[3]


@wp.func
def listed(p: wp.array(dtype=float), source: int, L: Lattice, v: int, r: wp.vec4i, hit: wp.vec4i,
           at: wp.array2d(dtype=wp.vec2i), mass: wp.array2d(dtype=float), b: int):
    """List velocity cell v's cells with mass in row r of one step (p[source + i]) as at[b, j]
    (ix, iy) and mass[b, j], heaviest first; -> (their count, their total mass, the mass on the
    positions in `hit`: x lo, x hi + 1, y lo, y hi + 1)."""
    overlap = wp.float64(0.0)
    total = wp.float64(0.0)
    n = int(0)
    plane_y = L.n[2] * L.n[3]
    for ix in range(r[0], r[1] + 1):
        for iy in range(r[2], r[3] + 1):
            m = p[source + (ix * L.n[1] + iy) * plane_y + v]
            if m > 0.0:
                if inside(ix, iy, hit):
                    overlap += wp.float64(m)
                total += wp.float64(m)
                j = n
                while j > 0 and mass[b, j - 1] < m:
                    mass[b, j] = mass[b, j - 1]
                    at[b, j] = at[b, j - 1]
                    j -= 1
                mass[b, j] = m
                at[b, j] = wp.vec2i(ix, iy)
                n += 1
    return n, total, overlap


@wp.func
def overlap_box(L: Lattice, ego: wp.array2d(dtype=wp.vec2), A: Absorb, b: int, step: int) -> wp.vec4i:
    """The position cells overlapping the ego at `step` (1..K): x lo, x hi + 1, y lo, y hi + 1."""
    e = ego[b, step - 1]
    h = A.half[b]
    x_lo, x_hi = overlap_span(L, 0, e[0], h[0], 0, L.n[0])
    y_lo, y_hi = overlap_span(L, 1, e[1], h[1], 0, L.n[1])
    return wp.vec4i(x_lo, x_hi, y_lo, y_hi)


@wp.func
def stay(p: wp.array(dtype=float), target: int, L: Lattice, v: int, at: wp.array2d(dtype=wp.vec2i),
         mass: wp.array2d(dtype=float), b: int, n: int, absorbed: wp.vec4i, on: int) -> float:
    """Velocity cell v admits no input: its n listed cells keep their mass at the next step
    (p[target + i]), or lose it to the ego where `on` and they lie in `absorbed`; -> the mass
    absorbed."""
    hit = float(0.0)
    for j in range(n):
        c = at[b, j]
        if on != 0 and inside(c[0], c[1], absorbed):
            hit += mass[b, j]
        else:
            p[target + (c[0] * L.n[1] + c[1]) * L.n[2] * L.n[3] + v] += mass[b, j]
    return hit


@wp.func
def send(p: wp.array(dtype=float), target: int, L: Lattice, v: int, at: wp.array2d(dtype=wp.vec2i),
         mass: wp.array2d(dtype=float), b: int, n: int, need: float, share: float, off: wp.vec2i, wx: wp.vec2,
         wy: wp.vec2, dv: wp.vec4i, wv: wp.vec4, on: int, absorbed: wp.vec4i, fits: bool):
    """One input's share of velocity cell v's listed cells that hold `need` or more, onto
    p[target + i] (the next step): positions move off cells and one more with weights wx (wy),
    the velocity cell by dv[c] with weights wv[c]; -> (the mass of the cells moved, the mass
    absorbed: first-hit mode (on), cells in `absorbed`). `fits`: the caller found every target
    on the grid, one velocity cell (wv[0]) and nothing absorbed."""
    plane_y = L.n[2] * L.n[3]
    plane_x = L.n[1] * plane_y
    kept = wp.float64(0.0)
    hit = wp.float64(0.0)
    j = int(0)
    if fits:  # every target on the grid, nothing absorbed, one velocity cell: no test per transfer
        i0 = target + off[0] * plane_x + off[1] * plane_y + v + dv[0]
        corner = wp.vec4(wx[0] * wy[0], wx[0] * wy[1], wx[1] * wy[0], wx[1] * wy[1]) * (share * wv[0])
        while j < n and mass[b, j] >= need:
            m = mass[b, j]
            kept += wp.float64(m)
            c = at[b, j]
            i = i0 + c[0] * plane_x + c[1] * plane_y
            p[i] += m * corner[0]
            p[i + plane_y] += m * corner[1]
            p[i + plane_x] += m * corner[2]
            p[i + plane_x + plane_y] += m * corner[3]
            j += 1
        return kept, hit
    while j < n and mass[b, j] >= need:
        m = mass[b, j] * share
        kept += wp.float64(mass[b, j])
        c = at[b, j]
        for cx in range(2):
            tx = c[0] + off[0] + cx
            if wx[cx] > 0.0 and tx >= 0 and tx < L.n[0]:
                for cy in range(2):
                    ty = c[1] + off[1] + cy
                    w = m * wx[cx] * wy[cy]
                    if wy[cy] > 0.0 and ty >= 0 and ty < L.n[1]:
                        if on != 0 and inside(tx, ty, absorbed):
                            hit += wp.float64(w)
                        else:
                            i = target + tx * plane_x + ty * plane_y + v
                            for d in range(4):
                                if wv[d] > 0.0:
                                    p[i + dv[d]] += w * wv[d]
        j += 1
    return kept, hit


@wp.func
def normaliser(table: wp.array2d(dtype=wp.int32), q: wp.array2d(dtype=float), row: int, v: int) -> float:
    """Z(v): the box probability of the inputs admissible in velocity cell v (q's row `row`)."""
    z = float(0.0)
    for u in range(q.shape[1]):
        if table[u, v] != 0:
            z += q[row, u]
    return z


@wp.func
def move(p: wp.array(dtype=float), target: int, rows: wp.array3d(dtype=wp.vec4i), span: wp.array2d(dtype=wp.vec4i),
         b: int, k: int, L: Lattice, ivx: int, ivy: int, r: wp.vec4i, at: wp.array2d(dtype=wp.vec2i),
         mass: wp.array2d(dtype=float), n: int, total: wp.float64, z: float, floor: float,
         table: wp.array2d(dtype=wp.int32), q: wp.array2d(dtype=float), row: int, A: Absorb,
         absorbed: wp.vec4i) -> wp.vec2d:
    """Move k of velocity cell (ivx, ivy)'s n listed cells (in row r, `total` their mass) onto
    p[target + i] under each admissible input u with share s = q[row, u] / z: the transfers of
    s m >= floor; -> (the mass of the others, an upper bound; the mass absorbed)."""
    v = ivx * L.n[3] + ivy
    drift = A.drift[b]
    out = wp.vec2d()
    for a in range(L.n_a[0]):
        ax = L.a_lo[0] + L.a_step[0] * float(a)
        off_x, wx0, wx1 = landing(L, 0, centre(L, 2, ivx) - drift[0], ax)
        ja0, wa0, ja1, wa1 = axis_targets(L, sped(L, 2, ivx, ax), L.n[2], 1)
        for ib in range(L.n_a[1]):
            u = a * L.n_a[1] + ib
            share = q[row, u] / z
            if table[u, v] != 0 and share > 0.0:
                if mass[b, 0] * share < floor:
                    out[0] += total * wp.float64(share)
                else:
                    ay = L.a_lo[1] + L.a_step[1] * float(ib)
                    off_y, wy0, wy1 = landing(L, 1, centre(L, 3, ivy) - drift[1], ay)
                    jb0, wb0, jb1, wb1 = axis_targets(L, sped(L, 3, ivy, ay), L.n[3], 1)
                    ja = wp.vec4i(ja0, ja0, ja1, ja1)
                    jb = wp.vec4i(jb0, jb1, jb0, jb1)
                    wv = wp.vec4(wa0 * wb0, wa0 * wb1, wa1 * wb0, wa1 * wb1)
                    reach = wp.vec4i(r[0] + off_x + wp.where(wx0 > 0.0, 0, 1), r[1] + off_x + wp.where(wx1 > 0.0, 1, 0),
                                     r[2] + off_y + wp.where(wy0 > 0.0, 0, 1), r[3] + off_y + wp.where(wy1 > 0.0, 1, 0))
                    dv = wp.vec4i()
                    for d in range(4):
                        dv[d] = ja[d] * L.n[3] + jb[d] - v
                        if wv[d] > 0.0:
                            grow(rows, span, b, k + 1, ja[d], jb[d], L, reach[0], reach[1], reach[2], reach[3])
                    fits = (A.on == 0 and wv[1] + wv[2] + wv[3] == 0.0 and r[0] + off_x >= 0 and r[2] + off_y >= 0
                            and r[1] + off_x + 1 < L.n[0] and r[3] + off_y + 1 < L.n[1])
                    kept, hit = send(p, target, L, v, at, mass, b, n, floor / share, share, wp.vec2i(off_x, off_y),
                                     wp.vec2(wx0, wx1), wp.vec2(wy0, wy1), dv, wv, A.on, absorbed, fits)
                    out[0] += wp.max(total - kept, wp.float64(0.0)) * wp.float64(share)
                    out[1] += hit
    return out


@wp.kernel
def propagate(L: Lattice, first: int, steps: int, p: wp.array(dtype=float), table: wp.array2d(dtype=wp.int32),
              q: wp.array2d(dtype=float), cells: wp.array(dtype=int), cell_mass: wp.array(dtype=float), per: int,
              ego: wp.array2d(dtype=wp.vec2), A: Absorb, floor: float, rows: wp.array3d(dtype=wp.vec4i),
              span: wp.array2d(dtype=wp.vec4i), at: wp.array2d(dtype=wp.vec2i), mass: wp.array2d(dtype=float),
              summary: wp.array2d(dtype=wp.float64)):
    """Vehicle b = first + tid's K moves: p (B, K + 1, N flattened; the vehicle's steps 0..K)
    from its `per` initial cells (cells[b per + c]: indices into p, -1 unused; cell_mass their
    mass) under q (B K, n_u: row b K + k for the move from step k) and the admissibility table
    (n_u, velocity cells); at, mass (B, nx ny): scratch. summary[b] (3 K): P_k of steps 1..K
    against the ego's centres ego[b] (product mode: the mass overlapping them; first-hit, A.on:
    the mass absorbed there), the stuck mass of each move, and a bound on the mass of the
    transfers below `floor` in each move."""
    b = first + wp.tid()
    size = L.n[0] * L.n[1] * L.n[2] * L.n[3]
    for k in range(steps + 1):
        clear(p, (b * (steps + 1) + k) * size, rows, span, b, k, L)
    for j in range(3 * steps):
        summary[b, j] = wp.float64(0.0)
    for c in range(per):
        i = cells[b * per + c] - b * (steps + 1) * size
        if i >= 0:
            p[b * (steps + 1) * size + i] = cell_mass[b * per + c]
            iy = (i / (L.n[2] * L.n[3])) % L.n[1]
            grow(rows, span, b, 0, (i / L.n[3]) % L.n[2], i % L.n[3], L, i / (size / L.n[0]), i / (size / L.n[0]),
                 iy, iy)
    for k in range(steps + 1):
        source = (b * (steps + 1) + k) * size
        hit = wp.vec4i(0, 0, 0, 0)
        if k > 0 and A.on == 0:
            hit = overlap_box(L, ego, A, b, k)
        absorbed = wp.vec4i(0, 0, 0, 0)
        if k < steps and A.on != 0:
            absorbed = overlap_box(L, ego, A, b, k + 1)
        s = span[b, k]
        for ivx in range(s[0], s[1] + 1):
            for ivy in range(s[2], s[3] + 1):
                v = ivx * L.n[3] + ivy
                r = rows[b, k, v]
                if r[0] <= r[1]:
                    n, total, overlap = listed(p, source, L, v, r, hit, at, mass, b)
                    if k > 0:
                        summary[b, k - 1] += overlap
                    if k < steps and n > 0:
                        z = normaliser(table, q, b * steps + k, v)
                        if z > 0.0:
                            out = move(p, source + size, rows, span, b, k, L, ivx, ivy, r, at, mass, n, total, z,
                                       floor, table, q, b * steps + k, A, absorbed)
                            summary[b, 2 * steps + k] += out[0]
                            summary[b, k] += out[1]
                        else:
                            summary[b, steps + k] += total
                            summary[b, k] += wp.float64(stay(p, source + size, L, v, at, mass, b, n, absorbed, A.on))
                            grow(rows, span, b, k + 1, ivx, ivy, L, r[0], r[1], r[2], r[3])


@wp.kernel
def marginals(L: Lattice, steps: int, p: wp.array(dtype=float), rows: wp.array3d(dtype=wp.vec4i),
              span: wp.array2d(dtype=wp.vec4i), marginal: wp.array3d(dtype=float)):
    """marginal[b, k, ix ny + iy] += vehicle b's step-k mass on (ix, iy), summed over the rows of
    its last launch (p as in `propagate`); one thread per (vehicle, step), marginal zeroed by the
    caller."""
    b, k = wp.tid()
    start = (b * (steps + 1) + k) * L.n[0] * L.n[1] * L.n[2] * L.n[3]
    s = span[b, k]
    for ivx in range(s[0], s[1] + 1):
        for ivy in range(s[2], s[3] + 1):
            r = rows[b, k, ivx * L.n[3] + ivy]
            for ix in range(r[0], r[1] + 1):
                for iy in range(r[2], r[3] + 1):
                    marginal[b, k, ix * L.n[1] + iy] += p[start + flat(L, ix, iy, ivx, ivy)]
