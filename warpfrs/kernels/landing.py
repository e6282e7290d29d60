"""Where mass lands along one road pair, (x, vx) or (y, vy), for the real-time paths' gathers.

Where a velocity lands is a table per (input row, target cell) of its at most two source cells
and their position shifts (`velocity_sources`), so clamping at the axis ends follows the scatter
kernel exactly; a position moves by the same whole number of cells plus one fraction for every
cell of its axis (`landing`). Both real-time paths read these tables (`realtime/regions.py`).
"""
import warp as wp

from warpfrs.kernels.lattice import SNAP, Lattice, axis_weight, centre, displacement, first_source, snapped, sped

wp.set_module_options({"enable_backward": False})


@wp.func
def landing(L: Lattice, axis: int, v: float, a: float):
    """How every cell of position axis `axis` (0 or 1) moves with velocity v and acceleration a:
    its mass lands `off` cells further with weight w0 and off + 1 cells further with weight w1."""
    d = displacement(L, axis, v, a)
    if L.split != 0:
        g = snapped(d)
        off = int(wp.floor(g))
        w1 = g - float(off)
        return off, 1.0 - w1, w1
    return int(wp.floor(d + 0.5)), 1.0, 0.0


@wp.kernel
def velocity_sources(L: Lattice, axis: int, moves: wp.array3d(dtype=wp.vec4i), shares: wp.array3d(dtype=wp.vec4),
                     overflow: wp.array(dtype=int)):
    """How mass reaches velocity cell t of axis `axis` (2: vx, 3: vy) under input row a, in a
    grid frame drifting at the centre of velocity cell r of that axis (r = n: the road frame,
    no drift): from at most two source cells s, each with the shift `off` of its paired position
    axis (`landing` of the velocity relative to the frame). moves[r, a, t] = (s0, off0, s1,
    off1); shares[r, a, t] = the two position weights of each slot times the slot's velocity
    weight (unused slot: slot 0 repeated with weights 0, so the step kernels may load it without
    branching).

    Sources that land beyond half a cell off the axis are left out (no input reaching there is
    admissible); at most two remain, `overflow` counts the cells where more would."""
    r, a, t = wp.tid()
    acc = L.a_lo[axis - 2] + L.a_step[axis - 2] * float(a)
    n = L.n[axis]
    drift = wp.where(r < n, centre(L, axis, r), 0.0)
    first = first_source(L, t, acc * L.dt / L.step[axis])
    found = int(0)
    move = wp.vec4i(t, 0, t, 0)
    share = wp.vec4()
    for s in range(wp.max(first, 0), wp.min(first + 4, n)):
        f = sped(L, axis, s, acc)
        if f >= -0.5 - SNAP and f <= float(n) - 0.5 + SNAP:
            w = axis_weight(L, f, n, 1, t)
            if w > 0.0:
                off, w0, w1 = landing(L, axis - 2, centre(L, axis, s) - drift, acc)
                if found < 2:
                    move[2 * found] = s
                    move[2 * found + 1] = off
                    share[2 * found] = w * w0
                    share[2 * found + 1] = w * w1
                found += 1
    if found > 2:
        wp.atomic_add(overflow, 0, 1)
    if found == 1:
        move[2] = move[0]
        move[3] = move[1]
    moves[r, a, t] = move
    shares[r, a, t] = share
