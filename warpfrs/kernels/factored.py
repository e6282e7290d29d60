"""One FRS step as two gathers, one per road axis, without atomics (the real-time path).

Under input u = (ax, ay) the longitudinal pair (x, vx) moves with ax alone and the lateral pair
(y, vy) with ay alone; only the share c(u | v) = q(u) / Z(v) of the source's velocity cell v
(0 where u is not admissible) couples them. So the step factorises:
- `lateral`: for every cell (x, y', vx, vy') of the `mid` region (x and vx of the source region,
  y and vy of the target region) and every ax row a, h[a] sums over the ay rows the sources
  (x, y, vx, vy) whose lateral move lands on (y', vy'), each times c and its mapping weights;
- `longitudinal`: every target cell sums over the ax rows the cells of h[a] whose longitudinal
  move lands on it.
Per target cell that is 7 x 2 source reads, each spread over the 9 ax rows by one vector of
shares, then 9 x 2 reads of h, instead of 63 x 4 atomic adds; the result does not depend on
thread order. It is the same step as `steps.scatter`; off-grid shares are not tallied (the
real-time path reads only P_k), stuck mass is. `specialised` builds the step kernels, and the
normaliser that writes the shares, for one input shape; a thread computes a run of cells.

Where a velocity lands comes from the tables of `kernels/landing.py`.
"""
import numpy as np
import warp as wp

from warpfrs.kernels.lattice import (
    Absorb,
    Lattice,
    Sources,
    absorbs,
    batch_member,
    box_cell,
    clear_region,
    flat,
    in_row,
    velocity_rows,
)

wp.set_module_options({"enable_backward": False})

MAX_AX = 31  # ax rows of one bit row of admissible inputs (the paper has 9)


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


def admissible_rows(table: np.ndarray) -> np.ndarray:
    """The admissibility table (n_ax, n_ay, velocity cells) bool as bit rows (n_ay, velocity
    cells) int32: bit a of [ib, v] set where input (a, ib) is admissible in v."""
    n_ax = table.shape[0]
    if n_ax > MAX_AX:
        raise ValueError(f"at most {MAX_AX} ax rows fit the bit rows, got {n_ax}")
    return (table.astype(np.int64) << np.arange(n_ax)[:, None, None]).sum(axis=0).astype(np.int32)


@wp.func
def run_cell(S: Sources, b: int, t: int, axis: int, run: int):
    """(ix, iy, ivx, ivy, rx, ry) of the first cell of the t-th run of vehicle b's sheared
    region, runs of `run` cells along position axis `axis` (0 or 1); rx, ry: its position
    indices within the region's rows."""
    n = S.n[b]
    runs_x = wp.where(axis == 0, (n[0] + run - 1) / run, n[0])
    runs_y = wp.where(axis == 1, (n[1] + run - 1) / run, n[1])
    jx, jy, ivx, ivy = box_cell(S.lo[b], wp.vec4i(runs_x, runs_y, n[2], n[3]), t)
    rx = wp.where(axis == 0, jx * run, jx)
    ry = wp.where(axis == 1, jy * run, jy)
    return rx + S.x_start[b, ivx], ry + S.y_start[b, ivy], ivx, ivy, rx, ry


@wp.func
def run_thread(S: Sources, runs: wp.array(dtype=int), A: Absorb, t: int, axis: int, run: int):
    """Thread t of a launch over runs of `run` cells along position axis `axis` of the regions S
    (runs: their prefix sums over the vehicles): its vehicle b, the table row of b's frame drift
    along that axis' velocity, and `run_cell`'s (ix, iy, ivx, ivy, rx, ry)."""
    b = batch_member(runs, t)
    ix, iy, ivx, ivy, rx, ry = run_cell(S, b, t - runs[b], axis, run)
    return b, A.frame[b][axis], ix, iy, ivx, ivy, rx, ry


def run_counts(n: np.ndarray, run: int, axis: int) -> np.ndarray:
    """Threads per region of the factored step: its cells (n: (..., 4)), in runs of `run` along
    position axis `axis`."""
    m = np.array(n)
    m[..., axis] = -(-m[..., axis] // run)
    return np.prod(m, axis=-1)


_SPECIALISED = {}


def specialised(n_ax: int, n_ay: int, branchless: bool, run: int):
    """(normaliser, lateral, longitudinal) for n_ax x n_ay inputs, built once per shape and form.

    With the row counts compile-time constants every row loop unrolls, and the shares of one
    source are one vector of n_ax. A thread of `lateral` (`longitudinal`) computes a run of `run`
    cells along y (x): the tables and shares it reads serve the whole run, and the run's sources
    overlap (run + 1 loads for 2 run). `branchless` (for GPUs): a source's loads do not wait on
    tests of earlier ones (a source outside the region is masked after its load; only a second
    source of a velocity cell, which the axis ends alone have, is a branch), so a thread issues
    the loads of all its rows together: on a GPU a thread's chain of dependent loads and its
    instruction count, not its arithmetic, set a step's time. On a CPU, where skipped work is
    saved time, sources without mass branch past their loads. With runs of one cell (one vehicle,
    latency-bound) `lateral` takes the second sources after its row loop, which then has no
    branch at all; with longer runs (a batch, throughput-bound) that form measured slower, and so
    did it in `longitudinal` for both."""
    key = (n_ax, n_ay, branchless, run)
    if key in _SPECIALISED:
        return _SPECIALISED[key]
    module = f"{__name__}_{n_ax}x{n_ay}_run{run}" + ("_branchless" if branchless else "")
    wp.set_module_options({"enable_backward": False, "max_unroll": max(n_ax, n_ay, run + 1)}, module=module)
    types = run_types(n_ax, run)
    _SPECIALISED[key] = (_normaliser(module, n_ax, n_ay), _lateral(module, n_ax, n_ay, branchless, run, types),
                         _longitudinal(module, n_ax, branchless, run, types))
    return _SPECIALISED[key]


def run_types(n_ax: int, run: int) -> tuple:
    """The vector types of the factored step's threads: the shares of the ax rows (n_ax), a run's
    sources along its axis (run + 1), a run's totals (run) and a run's h rows (run x n_ax)."""
    return (wp.types.vector(length=n_ax, dtype=float), wp.types.vector(length=run + 1, dtype=float),
            wp.types.vector(length=run, dtype=float), wp.types.matrix(shape=(run, n_ax), dtype=float))


def _normaliser(module: str, n_ax: int, n_ay: int):
    """The kernel that writes Z and the factored step's shares (see `specialised`)."""

    @wp.kernel(module=module)
    def normaliser(bits: wp.array2d(dtype=wp.int32), q: wp.array2d(dtype=float), z: wp.array2d(dtype=float),
                   c: wp.array(dtype=float), L: Lattice, p: wp.array3d(dtype=float), clear: Sources,
                   clear_step: int):
        """z[r, v] = sum of q[r, u] over the inputs admissible in velocity cell v (bit rows from
        `admissible_rows`), every row r (vehicle b, step k: b K + k) in one launch of (rows,
        ay rows, velocity cells); and the shares c[((r n_ay + ib) n_ax + a) V + v] = q[r, (a, ib)]
        / z[r, v] for admissible (a, ib), else 0 (V velocity cells; the step kernels index flat
        arrays in 32 bits, which is cheaper than Warp's multi-dimensional indexing). When the first
        move scatters onto the regions `clear` (`first_moves.scatter_region`; clear_step >= 0), the
        launch has one row more, whose threads zero p[b, clear_step] over them instead, so that
        no thread waits on both jobs."""
        r, ib, v = wp.tid()
        if r == z.shape[0]:
            if clear_step >= 0:
                clear_region(L, p, clear, clear_step, ib * z.shape[1] + v, n_ay * z.shape[1])
            return
        total = float(0.0)
        for jb in range(n_ay):
            admitted = bits[jb, v]
            for a in range(n_ax):
                total += wp.where((admitted >> a) & 1 != 0, q[r, a * n_ay + jb], 0.0)
        if ib == 0:
            z[r, v] = total
        # q / total, not q times 1 / total: a denormal total's reciprocal overflows to inf, and the
        # branchless step multiplies every share, also those of cells without mass
        held = wp.where(total > 0.0, total, 1.0)
        admitted = bits[ib, v]
        for a in range(n_ax):
            c[((r * n_ay + ib) * n_ax + a) * z.shape[1] + v] = wp.where(
                (admitted >> a) & 1 != 0 and total > 0.0, q[r, a * n_ay + ib] / held, 0.0)

    return normaliser


def _lateral_parts(n_ax: int, branchless: bool, run: int, types: tuple) -> tuple:
    """The Warp functions of `lateral`: (lateral_line, spread, second_source)."""
    rows_t, line_t, _, block_t = types

    @wp.func
    def lateral_line(p: wp.array(dtype=float), src: Sources, b: int, lo: wp.vec4i, n: wp.vec4i, row: int,
                     plane: int, top: int, iy: int, sb: int, off: int, held: bool) -> line_t:
        """p at y = iy - off - 1 + i (i = 0..run) of source velocity cell sb on the x row that
        starts at flat index `row` (y stride `plane`); 0 outside vehicle b's source region."""
        y0 = src.y_start[b, sb]
        line = line_t()
        if wp.static(branchless) or held:
            for i in range(run + 1):
                sy = iy - off - 1 + i
                value = p[row + wp.clamp(sy, 0, top) * plane + sb]
                line[i] = wp.where(held and sy >= y0 and sy < y0 + n[1], value, 0.0)
        return line

    @wp.func
    def share_row(c: wp.array(dtype=float), i: int, stride: int) -> rows_t:
        """The ax rows' shares c[i + a stride] of one (step, ay row, velocity cell)."""
        row = rows_t()
        for a in range(n_ax):
            row[a] = c[i + a * stride]
        return row

    @wp.func
    def spread(block: block_t, line: line_t, w0: float, w1: float, c: wp.array(dtype=float), i: int,
               stride: int) -> block_t:
        """Add to each cell j of a run the mass its sources send (line[j + 1] w0 + line[j] w1)
        times the ax rows' shares (`share_row`)."""
        if wp.static(branchless):
            shares = share_row(c, i, stride)
            for j in range(run):
                block[j] = block[j] + shares * (line[j + 1] * w0 + line[j] * w1)
        else:
            for j in range(run):
                mass = line[j + 1] * w0 + line[j] * w1
                if mass != 0.0:
                    block[j] = block[j] + share_row(c, i, stride) * mass
        return block

    @wp.func
    def second_source(p: wp.array(dtype=float), src: Sources, b: int, lo: wp.vec4i, n: wp.vec4i, row: int,
                      plane: int, top: int, iy: int, move: wp.vec4i, share: wp.vec4, c: wp.array(dtype=float),
                      shares: int, block: block_t) -> block_t:
        """`block` plus what an ay row's second source (move[2], at the ends of the vy axis only)
        sends; shares: c's index of that row's first ax row at vy = 0."""
        sb = move[2]
        held = sb >= lo[3] and sb < lo[3] + n[3]
        line = lateral_line(p, src, b, lo, n, row, plane, top, iy, sb, move[3], held)
        return spread(block, line, share[2], share[3], c, shares + sb, plane)

    return lateral_line, spread, second_source


def _lateral(module: str, n_ax: int, n_ay: int, branchless: bool, run: int, types: tuple):
    """The lateral gather of the factored step (see `specialised`)."""
    block_t = types[3]
    lateral_line, spread, second_source = _lateral_parts(n_ax, branchless, run, types)

    @wp.kernel(module=module)
    def lateral(L: Lattice, p: wp.array(dtype=float), c: wp.array(dtype=float), k: int, steps: int,
                src: Sources, mid: Sources, runs: wp.array(dtype=int), vy_moves: wp.array3d(dtype=wp.vec4i),
                vy_shares: wp.array3d(dtype=wp.vec4), h: wp.array(dtype=float), A: Absorb):
        """h[a C + t] (C = h's columns, len(h) / n_ax) for the t-th cell (x, y', vx, vy') of the
        mid regions and every ax row a: the mass that the inputs (a, any ay) move laterally from
        vehicle b's step k (p: (B, K + 1, N) flattened; c: `normaliser`'s shares) onto (y', vy').
        One thread per run of cells along y (runs: the runs' prefix sums over the vehicles).
        Regions are sheared. Threads past the runs (a graph launches a fixed capacity) find
        themselves past their region's x rows: with runs of one cell (latency-bound) they read a
        clamped row and store nothing, so that no branch waits on the prefix sums before the
        loads; with longer runs (a batch, throughput-bound) they return at once."""
        t = wp.tid()
        if wp.static(run > 1):
            if t >= runs[runs.shape[0] - 1]:
                return
        b, fy, ix, iy, ivx, ivy, rx, ry = run_thread(mid, runs, A, t, 1, run)
        ix = wp.min(ix, L.n[0] - 1)
        lo = src.lo[b]  # the source region's bounds (x and vx hold by construction)
        n = src.n[b]
        plane = L.n[2] * L.n[3]
        row = ((b * (steps + 1) + k) * L.n[0] + ix) * L.n[1] * plane + ivx * L.n[3]  # p at (ix, y = 0, ivx, vy = 0)
        shares = (b * steps + k) * n_ay * n_ax * plane + ivx * L.n[3]  # c at (ib = 0, a = 0, vy = 0) of this vx
        top = L.n[1] - 1
        block = block_t()
        second = int(0)  # runs of one cell: bit ib set where ay row ib has a second source
        for ib in range(n_ay):
            move = vy_moves[fy, ib, ivy]
            share = vy_shares[fy, ib, ivy]
            sb = move[0]
            held = share[0] + share[1] > 0.0 and sb >= lo[3] and sb < lo[3] + n[3]
            line = lateral_line(p, src, b, lo, n, row, plane, top, iy, sb, move[1], held)
            block = spread(block, line, share[0], share[1], c, shares + ib * n_ax * plane + sb, plane)
            if wp.static(run == 1):  # no branch in the loop: the loads of all rows issue together
                second |= wp.where(share[2] + share[3] > 0.0, 1 << ib, 0)
            else:
                if share[2] + share[3] > 0.0:
                    block = second_source(p, src, b, lo, n, row, plane, top, iy, move, share, c,
                                          shares + ib * n_ax * plane, block)
        if wp.static(run == 1):
            if second != 0:
                for ib in range(n_ay):
                    if (second >> ib) & 1 != 0:
                        block = second_source(p, src, b, lo, n, row, plane, top, iy, vy_moves[fy, ib, ivy],
                                              vy_shares[fy, ib, ivy], c, shares + ib * n_ax * plane, block)
        m = mid.n[b]
        columns = h.shape[0] / n_ax
        cell = mid.offsets[b] + ((rx * m[1] + ry) * m[2] + ivx - mid.lo[b][2]) * m[3] + ivy - mid.lo[b][3]
        for j in range(run):
            if rx < m[0] and ry + j < m[1]:
                for a in range(n_ax):
                    h[a * columns + cell + j * m[2] * m[3]] = block[j, a]

    return lateral


def _longitudinal(module: str, n_ax: int, branchless: bool, run: int, types: tuple):
    """The longitudinal gather of the factored step (see `specialised`)."""
    _, line_t, runs_t, _ = types

    @wp.func
    def longitudinal_line(h: wp.array(dtype=float), base: int, mid: Sources, b: int, lo: wp.vec4i, n: wp.vec4i,
                          ix: int, ry: int, ivy: int, sa: int, off: int, held: bool) -> line_t:
        """h's row starting at `base` (an ax row, plus the vehicle's first mid column) at mid x =
        ix - off - 1 + i (i = 0..run) of source velocity cell sa; ry: the target's row offset in
        the mid region; 0 outside the mid region."""
        rx = ix - off - 1 - mid.x_start[b, sa]
        cell = base + ((rx * n[1] + ry) * n[2] + sa - lo[2]) * n[3] + ivy - lo[3]  # h at (rx, ...)
        stride = n[1] * n[2] * n[3]
        last = h.shape[0] - 1
        line = line_t()
        if wp.static(branchless) or held:
            for i in range(run + 1):
                value = h[wp.clamp(cell + i * stride, 0, last)]
                line[i] = wp.where(held and rx + i >= 0 and rx + i < n[0], value, 0.0)
        return line

    @wp.func
    def gather(totals: runs_t, line: line_t, w0: float, w1: float) -> runs_t:
        """Add to each cell j of a run what its two sources on the line hold (weights w0, w1)."""
        for j in range(run):
            totals[j] += line[j + 1] * w0 + line[j] * w1
        return totals

    @wp.kernel(module=module)
    def longitudinal(L: Lattice, p: wp.array3d(dtype=float), z: wp.array3d(dtype=float), k: int, src: Sources,
                     mid: Sources, dst: Sources, runs: wp.array(dtype=int), vx_moves: wp.array3d(dtype=wp.vec4i),
                     vx_shares: wp.array3d(dtype=wp.vec4), h: wp.array(dtype=float),
                     summary: wp.array2d(dtype=wp.float64), A: Absorb):
        """p[b, k + 1] over vehicle b's target region: the mass h moves longitudinally onto each
        cell, plus the cell's own mass where it cannot move (z[b, k, its velocity] = 0; added to
        summary[b, K + k], the stuck mass of step k + 1); on cells that `A` absorbs, that mass
        goes to summary[b, k] (P_k) and the cell holds 0. One thread per run of cells along x
        (runs: the runs' prefix sums over the vehicles). Regions are sheared. Threads past the
        runs find themselves past their region's x rows and store nothing (their reads of h are
        clamped); as in `lateral`, only with longer runs do they return at once."""
        t = wp.tid()
        if wp.static(run > 1):
            if t >= runs[runs.shape[0] - 1]:
                return
        b, fx, ix, iy, ivx, ivy, rx, _ = run_thread(dst, runs, A, t, 0, run)
        width = dst.n[b][0]
        totals = runs_t()
        stuck = z[b, k, ivx * L.n[3] + ivy] <= 0.0  # loaded here, tested after the loop's loads
        mid_start = mid.offsets[b]
        columns = h.shape[0] / n_ax
        lo = mid.lo[b]  # the mid region's bounds (y and vy hold by construction)
        n = mid.n[b]
        ry = iy - mid.y_start[b, ivy]
        for a in range(n_ax):
            move = vx_moves[fx, a, ivx]
            share = vx_shares[fx, a, ivx]
            base = a * columns + mid_start
            sa = move[0]
            held = share[0] + share[1] > 0.0 and sa >= lo[2] and sa < lo[2] + n[2]
            totals = gather(totals, longitudinal_line(h, base, mid, b, lo, n, ix, ry, ivy, sa, move[1], held),
                            share[0], share[1])
            if share[2] + share[3] > 0.0:  # a second source: at the ends of the vx axis only
                sa = move[2]
                held = sa >= lo[2] and sa < lo[2] + n[2]
                totals = gather(totals, longitudinal_line(h, base, mid, b, lo, n, ix, ry, ivy, sa, move[3], held),
                                share[2], share[3])
        if stuck:  # cannot move: a cell keeps its own mass
            for j in range(run):
                if rx + j < width and in_row(src, b, 0, ix + j, ivx) and in_row(src, b, 1, iy, ivy):
                    own = p[b, k, flat(L, ix + j, iy, ivx, ivy)]
                    totals[j] += own
                    if own > 0.0:
                        wp.atomic_add(summary, b, z.shape[1] + k, wp.float64(own))
        absorbed = float(0.0)
        for j in range(run):
            if rx + j < width:
                value = totals[j]
                if absorbs(L, A, b, k + 1, ix + j, iy):
                    absorbed += value
                    value = 0.0
                p[b, k + 1, flat(L, ix + j, iy, ivx, ivy)] = value
        if absorbed > 0.0:
            wp.atomic_add(summary, b, k, wp.float64(absorbed))

    return longitudinal
