"""Plan scoring (`realtime/score.py`): many candidate ego plans against the FRS of many vehicles.

Each vehicle's position marginal of each step becomes a summed-area table (`summed_rows`, then
`summed_columns`, in float64), so that the mass on any rectangle of cells is four reads. The cells
a plan's box overlaps are a rectangle (`collision.overlap_span`, the overlap rule of `assess`), so
one thread scores one (candidate, vehicle, step) in O(1) (`score_steps`); `score_vehicles` and
`score_plans` fold P_k by the product rule on the device, so that less comes back; `score_pairs`
scores each candidate against one vehicle of its own, with a box of its own.
"""
import warp as wp

from warpfrs.kernels.collision import overlap_span
from warpfrs.kernels.lattice import Lattice

wp.set_module_options({"enable_backward": False})


@wp.kernel
def summed_rows(L: Lattice, marginal: wp.array3d(dtype=float), table: wp.array3d(dtype=wp.float64)):
    """table[b, k, (ix + 1) (ny + 1) + iy + 1] = sum of vehicle b's step k + 1 mass over the cells
    (ix, 0..iy) (marginal (B, K + 1, nx ny)); row 0 and column 0 of each table are 0. One thread
    per (vehicle, step, x row)."""
    b, k, ix = wp.tid()
    width = L.n[1] + 1
    row = (ix + 1) * width
    total = wp.float64(0.0)
    table[b, k, row] = total
    if ix == 0:
        for iy in range(width):
            table[b, k, iy] = wp.float64(0.0)
    for iy in range(L.n[1]):
        total += wp.float64(marginal[b, k + 1, ix * L.n[1] + iy])
        table[b, k, row + iy + 1] = total


@wp.kernel
def summed_columns(L: Lattice, table: wp.array3d(dtype=wp.float64), totals: wp.array2d(dtype=wp.float64)):
    """The row sums of `summed_rows` summed down each column: the summed-area table, entry
    (i, j) the mass of the cells x < i, y < j; totals[b, k] the whole table's (non-finite where
    any cell is, which the caller checks once instead of every score). One thread per (vehicle,
    step, column)."""
    b, k, j = wp.tid()
    width = L.n[1] + 1
    total = wp.float64(0.0)
    for i in range(1, L.n[0] + 1):
        total += table[b, k, i * width + j]
        table[b, k, i * width + j] = total
    if j == L.n[1]:
        totals[b, k] = total


@wp.func
def box_mass(L: Lattice, table: wp.array3d(dtype=wp.float64), v: int, k: int, e: wp.vec2, half: wp.vec2):
    """Vehicle v's step k + 1 mass on the cells whose centre overlaps a box centred at e (m, its
    grid frame) with the summed half extents `half`: the four corners of the summed-area table."""
    x_lo, x_hi = overlap_span(L, 0, e[0], half[0], 0, L.n[0])
    y_lo, y_hi = overlap_span(L, 1, e[1], half[1], 0, L.n[1])
    if x_lo >= x_hi or y_lo >= y_hi:
        return wp.float64(0.0)
    width = L.n[1] + 1
    mass = (table[v, k, x_hi * width + y_hi] - table[v, k, x_lo * width + y_hi]
            - table[v, k, x_hi * width + y_lo] + table[v, k, x_lo * width + y_lo])
    return wp.max(mass, wp.float64(0.0))


@wp.func
def step_mass(L: Lattice, table: wp.array3d(dtype=wp.float64), plans: wp.array2d(dtype=wp.vec2d),
              origins: wp.array2d(dtype=wp.vec2d), half: wp.vec2, g: int, v: int, k: int):
    """P_k of candidate g against vehicle v at step k + 1: plans (G, K) the ego's centres in the
    road frame, origins[v, k] where vehicle v's grid frame has its origin at that step in the road
    frame (its position at t plus its frame's drift), `half` the summed half extents. The centre
    is taken to float32 after the subtraction, as `assess` stages it."""
    d = plans[g, k] - origins[v, k]
    return box_mass(L, table, v, k, wp.vec2(float(d[0]), float(d[1])), half)


@wp.kernel
def score_steps(L: Lattice, table: wp.array3d(dtype=wp.float64), plans: wp.array2d(dtype=wp.vec2d),
                origins: wp.array2d(dtype=wp.vec2d), half: wp.array(dtype=wp.vec2),
                p_step: wp.array3d(dtype=wp.float64)):
    """p_step[g, v, k] = `step_mass`. One thread per (candidate, vehicle, step)."""
    g, v, k = wp.tid()
    p_step[g, v, k] = step_mass(L, table, plans, origins, half[v], g, v, k)


@wp.kernel
def score_pairs(L: Lattice, table: wp.array3d(dtype=wp.float64), plans: wp.array2d(dtype=wp.vec2d),
                origins: wp.array2d(dtype=wp.vec2d), against: wp.array(dtype=int), half: wp.array(dtype=wp.vec2),
                p_step: wp.array2d(dtype=wp.float64)):
    """p_step[g, k] = `step_mass` of candidate g against vehicle against[g] only, with the summed
    half extents half[g] of that pair. One thread per (candidate, step)."""
    g, k = wp.tid()
    p_step[g, k] = step_mass(L, table, plans, origins, half[g], g, against[g], k)


@wp.func
def kept(L: Lattice, table: wp.array3d(dtype=wp.float64), plans: wp.array2d(dtype=wp.vec2d),
         origins: wp.array2d(dtype=wp.vec2d), half: wp.array(dtype=wp.vec2), g: int, v: int):
    """prod_k (1 - P_k) of candidate g against vehicle v (the product rule's complement; a P_k
    that float32 sums put a rounding above 1 counts as 1)."""
    keep = wp.float64(1.0)
    for k in range(plans.shape[1]):
        keep *= wp.max(wp.float64(1.0) - step_mass(L, table, plans, origins, half[v], g, v, k), wp.float64(0.0))
    return keep


@wp.kernel
def score_vehicles(L: Lattice, table: wp.array3d(dtype=wp.float64), plans: wp.array2d(dtype=wp.vec2d),
                   origins: wp.array2d(dtype=wp.vec2d), half: wp.array(dtype=wp.vec2),
                   p_col: wp.array2d(dtype=wp.float64)):
    """p_col[g, v] = 1 - prod_k (1 - P_k): P_col of candidate g against vehicle v by the product
    rule. One thread per (candidate, vehicle)."""
    g, v = wp.tid()
    p_col[g, v] = wp.float64(1.0) - kept(L, table, plans, origins, half, g, v)


@wp.kernel
def score_plans(L: Lattice, table: wp.array3d(dtype=wp.float64), plans: wp.array2d(dtype=wp.vec2d),
                origins: wp.array2d(dtype=wp.vec2d), half: wp.array(dtype=wp.vec2),
                log_kept: wp.array(dtype=wp.float64)):
    """log_kept[g] += log prod_k (1 - P_k) of candidate g against vehicle v, so that candidate g's
    combined risk is 1 - exp(log_kept[g]) = 1 - prod_v (1 - P_col,v) (-inf where a vehicle
    surely hits it); log_kept zeroed by the caller. One thread per (vehicle, candidate), candidates
    fastest, so that the threads of a warp add to different candidates."""
    v, g = wp.tid()
    wp.atomic_add(log_kept, g, wp.log(kept(L, table, plans, origins, half, g, v)))
