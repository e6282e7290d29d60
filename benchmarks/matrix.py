"""The transition matrix of one step as triplets, for the sparse peers of `benchmarks.bench`.

The engine never builds this matrix; the benchmark does, so that sparse matrix-vector products
(scipy, torch) can be timed on exactly the transitions the kernels apply. The structure depends
only on admissibility: entry (row = target cell, col = source state) of input u has the value
weight * q(u) / Z(source), so a peer can rebuild the values for each step's q. A state with no
admissible input gets a unit diagonal entry (input -1). Mass that leaves the grid has no entry.
The peer's values assume q > 0 on every admissible input (true for the benchmark's mixture).
"""
import warp as wp

from warpfrs.kernels.lattice import Lattice, admissible, cell, centre, corner, input_accel, targets

wp.set_module_options({"enable_backward": False})


@wp.func
def emit(count: wp.array(dtype=int), write: int, rows: wp.array(dtype=int), cols: wp.array(dtype=int),
         weights: wp.array(dtype=float), inputs: wp.array(dtype=int), row: int, col: int, w: float, u: int):
    slot = wp.atomic_add(count, 0, 1)
    if write != 0:
        rows[slot] = row
        cols[slot] = col
        weights[slot] = w
        inputs[slot] = u


@wp.kernel
def triplets(L: Lattice, n_u: int, count: wp.array(dtype=int), write: int, rows: wp.array(dtype=int),
             cols: wp.array(dtype=int), weights: wp.array(dtype=float), inputs: wp.array(dtype=int)):
    """One thread per state: count (write = 0) or emit (write = 1) its matrix entries."""
    i = wp.tid()
    ix, iy, ivx, ivy = cell(L, i)
    vx = centre(L, 2, ivx)
    vy = centre(L, 3, ivy)
    moves = int(0)
    for u in range(n_u):
        ax, ay = input_accel(L, u)
        if admissible(L, vx, vy, ax, ay):
            moves += 1
            t = targets(L, ix, iy, ivx, ivy, vx, vy, ax, ay)
            for c in range(16):
                j, w = corner(L, t, c)
                if w > 0.0 and j >= 0:
                    emit(count, write, rows, cols, weights, inputs, j, i, w, u)
    if moves == 0:
        emit(count, write, rows, cols, weights, inputs, i, i, 1.0, -1)
