"""Warp kernels of the Markov-chain baseline's engine path (`models/markov.py`; docs/engine.md,
"The Markov baseline").

The chain is stored over the whole grid, state major (i * n_u + u): each move mixes it in place
(`mix_states`, around the mix of `kernels/markov_mix.py`), clears the part of the next buffer it
fills (`clear_box`) and moves every (state, input) pair by a scatter (`move`) over the step's
support box, keeping the input; `state_marginal` and `input_marginal` sum it over inputs and over
states. The real-time path (`kernels/markov_region.py`) stores it over each vehicle's sheared
regions instead.
"""
import warp as wp

from warpfrs.kernels.lattice import (
    Absorb,
    Lattice,
    Sources,
    absorbs,
    box_cell,
    centre,
    deposit,
    flat,
    input_accel,
    source,
    targets,
)
from warpfrs.kernels.markov_mix import per_shape

wp.set_module_options({"enable_backward": False})


@wp.kernel
def clear_box(values: wp.array(dtype=float), n_u: int, L: Lattice, box_lo: wp.vec4i, box_n: wp.vec4i):
    """values[i, :] = 0 for the states i of the box (the part of a buffer the next move fills);
    one thread per state."""
    t = wp.tid()
    bx, by, bvx, bvy = box_cell(box_lo, box_n, t)
    start = flat(L, bx, by, bvx, bvy) * n_u
    for u in range(n_u):
        values[start + u] = 0.0


@wp.kernel
def move(L: Lattice, mixed: wp.array(dtype=float), norm: wp.array2d(dtype=float), n_u: int,
         joint_next: wp.array(dtype=float), outside: wp.array2d(dtype=wp.float64),
         stuck: wp.array2d(dtype=wp.float64), k: int, S: Sources, A: Absorb, hit: wp.array2d(dtype=wp.float64)):
    """One thread per (source state, input): move its mass to step k by its transition, keeping
    the input; mass on cells that `A` absorbs at step k goes to hit[k, :]."""
    t, u = wp.tid()
    _, ix, iy, ivx, ivy, i = source(L, S, t)
    mass = mixed[i * n_u + u]
    if mass == 0.0:
        return
    bucket = (i * 7 + u) % outside.shape[1]
    if norm[0, ivx * L.n[3] + ivy] <= 0.0:
        if absorbs(L, A, 0, k, ix, iy):
            wp.atomic_add(hit, k, bucket, wp.float64(mass))
        else:
            wp.atomic_add(joint_next, i * n_u + u, mass)
        wp.atomic_add(stuck, k, bucket, wp.float64(mass))
        return
    u_0 = A.drift[0]  # positions move in the grid frame of A's vehicle 0
    vx = centre(L, 2, ivx) - u_0[0]
    vy = centre(L, 3, ivy) - u_0[1]
    ax, ay = input_accel(L, u)
    deposit(L, targets(L, ix, iy, ivx, ivy, vx, vy, ax, ay), mass, joint_next, n_u, u, outside, k, bucket,
            A, 0, k, hit, k, bucket)


@wp.kernel
def state_marginal(L: Lattice, joint: wp.array(dtype=float), n_u: int, p: wp.array(dtype=float),
                   box_lo: wp.vec4i, box_n: wp.vec4i):
    """p[i] = sum over u of joint[i, u], for the states i of the support box."""
    t = wp.tid()
    bx, by, bvx, bvy = box_cell(box_lo, box_n, t)
    i = flat(L, bx, by, bvx, bvy)
    total = float(0.0)
    for u in range(n_u):
        total += joint[i * n_u + u]
    p[i] = total


@wp.kernel
def input_marginal(L: Lattice, joint: wp.array(dtype=float), n_u: int, chunk: int, count: int, S: Sources,
                   partial: wp.array2d(dtype=wp.float64)):
    """partial[c, u] = sum of joint[i, u] over chunk c of the `count` source states (float64,
    fixed order)."""
    c, u = wp.tid()
    total = wp.float64(0.0)
    for t in range(c * chunk, wp.min((c + 1) * chunk, count)):
        _, bx, by, bvx, bvy, i = source(L, S, t)
        total += wp.float64(joint[i * n_u + u])
    partial[c, u] = total


@per_shape
def mix_states(mix, module: str, n_ax: int, n_ay: int):
    """The engine path's mixing kernel for n_ax x n_ay inputs: mix_states(n_ax, n_ay)."""

    @wp.kernel(module=module)
    def mix_states(L: Lattice, joint: wp.array(dtype=float), p_state: wp.array(dtype=float),
                   norm: wp.array2d(dtype=float), chosen: wp.array2d(dtype=float), aff: wp.array(dtype=float),
                   S: Sources):
        """The engine path's mixing, in place: one thread per source state with mass."""
        t = wp.tid()
        _, ix, iy, ivx, ivy, i = source(L, S, t)
        if p_state[i] > 0.0:
            mix(joint, i * n_ax * n_ay, 1, ivx * L.n[3] + ivy, norm, chosen, aff)

    return mix_states
