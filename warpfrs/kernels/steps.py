"""The step kernels of the engine: one move of the FRS, k -> k + 1 (docs/engine.md, "Transitions").

The share of a transfer (state i, input u) is p_i q(u) / Z(i), where Z(i), the sum of q over the
inputs admissible in i, depends on the velocity cell only: `admissibility` builds the static
table, `normaliser` the small (steps, velocity cells) table Z. Two formulations of the move:

- `scatter`: one thread per transfer, atomic adds into the target cells (the paper's shape;
  the real-time path's form for its first moves: `kernels/first_moves.py`);
- `gather`: one thread per target cell, summing its sources in a fixed order: no atomics,
  bitwise deterministic. Its `outside` and `stuck` mass come from `leak` (and
  `reductions.chunk_sum`).

Kernels run in float32 (the `outside` and `stuck` sums in float64); the transition matrix is never
stored.
"""
import warp as wp

from warpfrs.kernels.lattice import (
    Absorb,
    Lattice,
    Sources,
    absorbs,
    admissible,
    axis_weight,
    box_cell,
    centre,
    corner,
    covered,
    deposit,
    displacement,
    first_source,
    flat,
    input_accel,
    moved,
    source,
    sped,
    targets,
)

wp.set_module_options({"enable_backward": False})


@wp.kernel
def admissibility(L: Lattice, table: wp.array3d(dtype=wp.int32)):
    """table[u, vx cell, vy cell] = 1 where input u is admissible (the engine's static table)."""
    u, ivx, ivy = wp.tid()
    ax, ay = input_accel(L, u)
    table[u, ivx, ivy] = wp.where(admissible(L, centre(L, 2, ivx), centre(L, 3, ivy), ax, ay), 1, 0)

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

@wp.func
def send(L: Lattice, ix: int, iy: int, ivx: int, ivy: int, u: int, share: float, p_next: wp.array(dtype=float),
         outside: wp.array2d(dtype=wp.float64), out_row: int, bucket: int, A: Absorb, b: int, step: int,
         hit: wp.array2d(dtype=wp.float64), hit_row: int, hit_col: int):
    """Input u's share of state (ix, iy, ivx, ivy) to its landing cells at step `step`, where u
    is admissible (`deposit`: out_row < 0 leaves off-grid shares untallied; `A` absorbs into
    hit)."""
    vx = centre(L, 2, ivx)
    vy = centre(L, 3, ivy)
    ax, ay = input_accel(L, u)
    if not admissible(L, vx, vy, ax, ay):
        return
    if share > 0.0:
        u_b = A.drift[b]
        deposit(L, targets(L, ix, iy, ivx, ivy, vx - u_b[0], vy - u_b[1], ax, ay), share, p_next, 1, 0, outside,
                out_row, bucket, A, b, step, hit, hit_row, hit_col)


@wp.func
def keep(L: Lattice, i: int, ix: int, iy: int, mass: float, p_next: wp.array(dtype=float), A: Absorb, b: int,
         step: int, hit: wp.array2d(dtype=wp.float64), hit_row: int, hit_col: int):
    """The mass of state i that cannot move stays in its cell at `step`, or is absorbed there."""
    if absorbs(L, A, b, step, ix, iy):
        wp.atomic_add(hit, hit_row, hit_col, wp.float64(mass))
    else:
        wp.atomic_add(p_next, i, mass)


@wp.func
def transfer(L: Lattice, i: int, ix: int, iy: int, ivx: int, ivy: int, u: int, p: wp.array(dtype=float),
             qu: float, z: wp.array(dtype=float), p_next: wp.array(dtype=float),
             outside: wp.array2d(dtype=wp.float64), stuck: wp.array2d(dtype=wp.float64), k: int, A: Absorb, b: int,
             hit: wp.array2d(dtype=wp.float64)):
    """State i = (ix, iy, ivx, ivy) sends its share for input u (box probability qu) to its target
    cells at step k atomically.

    `outside[k, :]`, `stuck[k, :]` and `hit[k, :]` receive the mass that leaves the grid, cannot
    move, or is absorbed (`A`), spread over buckets (one float64 address would serialise millions
    of atomics on a GPU).
    """
    bucket = (i * 7 + u) % outside.shape[1]
    mass = p[i]
    if mass == 0.0:
        return
    zi = z[ivx * L.n[3] + ivy]
    if zi <= 0.0:
        if u == 0:
            keep(L, i, ix, iy, mass, p_next, A, b, k, hit, k, bucket)
            wp.atomic_add(stuck, k, bucket, wp.float64(mass))
        return
    send(L, ix, iy, ivx, ivy, u, mass * qu / zi, p_next, outside, k, bucket, A, b, k, hit, k, bucket)


@wp.kernel
def scatter(L: Lattice, p: wp.array3d(dtype=float), q: wp.array3d(dtype=float), z: wp.array3d(dtype=float),
            outside: wp.array3d(dtype=wp.float64), stuck: wp.array3d(dtype=wp.float64), k: int, S: Sources,
            A: Absorb, hit: wp.array3d(dtype=wp.float64)):
    """Step k -> k + 1 of B vehicles, one thread per state transfer (i, u), i among each vehicle's
    sources (its support box on CUDA; on the CPU, where a thread costs more, the list of states
    with mass). p (B, K + 1, N), q (B, K, n_u), z (B, K, velocity cells), outside / stuck / hit
    (B, K + 1, buckets)."""
    t, u = wp.tid()
    if covered(S, t):
        b, ix, iy, ivx, ivy, i = source(L, S, t)
        transfer(L, i, ix, iy, ivx, ivy, u, p[b, k], q[b, k, u], z[b, k], p[b, k + 1], outside[b], stuck[b], k + 1,
                 A, b, hit[b])


@wp.func
def gather_positions(L: Lattice, p: wp.array(dtype=float), tx: int, ty: int, sa: int, sb: int,
                     vx: float, vy: float, ax: float, ay: float, scale: float) -> float:
    """Mass that sources of velocity cell (sa, sb) send to position cell (tx, ty), times scale;
    (vx, vy) the sources' velocity relative to the grid frame."""
    x_first = first_source(L, tx, displacement(L, 0, vx, ax))
    y_first = first_source(L, ty, displacement(L, 1, vy, ay))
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
           z: wp.array(dtype=float), p_next: wp.array(dtype=float), box_lo: wp.vec4i, box_n: wp.vec4i,
           A: Absorb, step: int, absorbed: wp.array(dtype=float)):
    """One thread per target cell of the index box that can receive mass: sum every transfer
    that reaches it, in a fixed order. On a cell that `A` absorbs at `step` the sum goes to
    absorbed[t] (the t-th cell of the box) instead, for a deterministic sum of the hit mass.
    Positions move in the frame of `A`'s vehicle 0."""
    t = wp.tid()
    u_0 = A.drift[0]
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
                            total += gather_positions(L, p, tx, ty, sa, sb, vx - u_0[0], vy - u_0[1], ax, ay,
                                                      qu / zs * wa * wb)
    if A.on != 0:
        hit = absorbs(L, A, 0, step, tx, ty)
        absorbed[t] = wp.where(hit, total, 0.0)
        total = wp.where(hit, 0.0, total)
    p_next[j] = total

@wp.kernel
def leak(L: Lattice, p: wp.array(dtype=float), q: wp.array(dtype=float), z: wp.array(dtype=float),
         box_lo: wp.vec4i, box_n: wp.vec4i, A: Absorb, outside: wp.array(dtype=float), stuck: wp.array(dtype=float)):
    """Per source state of the box (t-th): the mass its move sends off the grid (in the frame of
    `A`'s vehicle 0), and the mass that cannot move."""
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
                    tg = targets(L, ix, iy, ivx, ivy, vx - A.drift[0][0], vy - A.drift[0][1], ax, ay)
                    for c in range(16):
                        j, w = corner(L, tg, c)
                        if j < 0:
                            out_t += mass * q[u] / zi * w
    outside[t] = out_t
    stuck[t] = stuck_t
