"""The paper-literal step, a benchmark peer: every transfer thread integrates its own input box.

The paper's transfer probability p_i^u is the mixture's mass on input box u over the admissible
mass; here each (state, input) thread computes that box mass itself (M maneuvers x 4 bivariate
CDFs) instead of reading the shared box probability q(u), which is computed once per step
elsewhere. Z comes from the normaliser as in the engine. It exists to measure what sharing q saves
(and what inlining the CDF costs to compile); the engine never uses it, so it lives with the
benchmarks.
"""
import warp as wp

from warpfrs.kernels.bvn import input_corner
from warpfrs.kernels.lattice import Absorb, Lattice, Sources, covered, source
from warpfrs.kernels.steps import transfer

wp.set_module_options({"enable_backward": False})


@wp.kernel
def literal_scatter(L: Lattice, p: wp.array3d(dtype=float), weights: wp.array(dtype=wp.float64),
                    mean: wp.array(dtype=wp.vec2d), std: wp.array(dtype=wp.vec2d), rho: wp.array(dtype=wp.float64),
                    a_lo: wp.vec2d, a_step: wp.vec2d, gl_x: wp.array(dtype=wp.float64),
                    gl_w: wp.array(dtype=wp.float64), z: wp.array3d(dtype=float),
                    outside: wp.array3d(dtype=wp.float64), stuck: wp.array3d(dtype=wp.float64), k: int, S: Sources,
                    A: Absorb, hit: wp.array3d(dtype=wp.float64)):
    """`steps.scatter` of one vehicle's step k with q(u) integrated in the thread from the
    step's mixture (weights, mean, std, rho per maneuver)."""
    t, u = wp.tid()
    if covered(S, t):
        b, ix, iy, ivx, ivy, i = source(L, S, t)
        qu = wp.float64(0.0)
        for m in range(weights.shape[0]):
            box = wp.float64(0.0)
            for c in range(4):
                box += input_corner(mean[m], std[m], rho[m], a_lo, a_step, L.n_a[0], L.n_a[1], u, c, gl_x, gl_w)
            qu += weights[m] * wp.max(box, wp.float64(0.0))
        transfer(L, i, ix, iy, ivx, ivy, u, p[b, k], float(qu), z[b, k], p[b, k + 1], outside[b], stuck[b], k + 1,
                 A, b, hit[b])
