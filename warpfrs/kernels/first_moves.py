"""The real-time path's first moves by atomics: where a move's sources are few (the first moves
of a call, from a vehicle's small initial regions), one thread per transfer with atomic adds costs
less than the factored step's two gathers (`realtime/form.py` says how many moves, per batch
size). The move is the engine's scatter (`steps.send`, `steps.keep`) over the sheared regions.
"""
import warp as wp

from warpfrs.kernels.lattice import Absorb, Lattice, Sources, clear_region, covered, source
from warpfrs.kernels.steps import keep, send

wp.set_module_options({"enable_backward": False})


@wp.kernel
def scatter_region(L: Lattice, p: wp.array3d(dtype=float), q: wp.array3d(dtype=float), z: wp.array3d(dtype=float),
                   k: int, S: Sources, sources: int, clear: Sources, clear_step: int, threads: int,
                   A: Absorb, summary: wp.array2d(dtype=wp.float64)):
    """Move k of the real-time call as `steps.scatter` does it, one thread per transfer (t, u) from
    step k's sheared regions S (t < sources, the capacity), for the moves whose few sources make
    two gathers slower than atomics. p[b, k + 1] must be zero over the cells the move reaches;
    stuck mass also goes to summary[b, K + k], as in the factored step, absorbed mass (`A`) to
    summary[b, k] (P_k); off-grid mass is not tallied. A transfer's loads (p, Z, q) issue
    together, before any test of their values. The threads t >= sources (threads: the launch's
    first dimension) zero p[b, clear_step] over the regions `clear` instead, the next such move's
    target (clear_step < 0: none), so that no thread waits on both jobs."""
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
            keep(L, i, ix, iy, mass, p[b, k + 1], A, b, k + 1, summary, b, k)
            wp.atomic_add(summary, b, z.shape[1] + k, wp.float64(mass))
        return
    send(L, ix, iy, ivx, ivy, u, mass * qu / zi, p[b, k + 1], summary, -1, 0, A, b, k + 1, summary, b, k)
