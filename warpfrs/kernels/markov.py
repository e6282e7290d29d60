"""Warp kernels of the Markov-chain baseline (Althoff et al. 2009; docs/engine.md, "The Markov baseline").

The baseline propagates a joint distribution p(i, u) over states and inputs, stored flat as
i * n_u + u. Each move first mixes the inputs within every state,

    p'(i, u') = adm_i(u') prio(u') sum_u K(u', u) p(i, u) / N(v_i, u),
    K(u', u) = 1 / (((a' - a)^2 + gamma) ((b' - b)^2 + gamma))   (applied one axis at a time),
    N(v, u) = sum over admissible u' of prio(u') K(u', u)   (columns sum to 1),

with (a, b) the input's indices on the ax and ay axes, then moves every (i, u) pair by the same
transitions and mappings as the predicted model, keeping u. A state with no admissible input of
positive priority (N = 0) keeps its mass in place. Admissibility depends on the velocity cell v
only, so N is a small (velocity cells, n_u) table. The kernels launch over the support box of the
step (see `warpfrs.support`); N = 0 is static, so the boxes are exact without knowing the mass.
Buffers are only written and read inside the current box, so only the box a move fills is cleared.
"""
import warp as wp

from warpfrs.kernels.lattice import (
    Absorb,
    Lattice,
    Sources,
    absorbs,
    admissible,
    box_cell,
    centre,
    deposit,
    flat,
    input_accel,
    source,
    targets,
)

wp.set_module_options({"enable_backward": False})


@wp.func
def axis_affinity(d: int, gamma: float) -> float:
    """Althoff's one-axis rule 1/((i - j)^2 + gamma) for an index difference d."""
    return 1.0 / (float(d * d) + gamma)


@wp.func
def affinity(L: Lattice, u_to: int, u_from: int, gamma: float) -> float:
    """Althoff's input transition weight 1/((i - j)^2 + gamma), applied on each input axis."""
    return (axis_affinity(u_to / L.n_a[1] - u_from / L.n_a[1], gamma)
            * axis_affinity(u_to % L.n_a[1] - u_from % L.n_a[1], gamma))


@wp.kernel
def mixing_normaliser(L: Lattice, prio: wp.array(dtype=float), gamma: float, norm: wp.array2d(dtype=float)):
    """norm[v, u] = sum over inputs u' admissible in velocity cell v of prio(u') K(u', u)."""
    ivx, ivy, u = wp.tid()
    vx = centre(L, 2, ivx)
    vy = centre(L, 3, ivy)
    total = float(0.0)
    for u2 in range(prio.shape[0]):
        ax, ay = input_accel(L, u2)
        if admissible(L, vx, vy, ax, ay):
            total += prio[u2] * affinity(L, u2, u, gamma)
    norm[ivx * L.n[3] + ivy, u] = total


@wp.kernel
def mix_ay(L: Lattice, joint: wp.array(dtype=float), p_state: wp.array(dtype=float),
           norm: wp.array2d(dtype=float), gamma: float, half: wp.array(dtype=float), S: Sources):
    """First half of the mixing, over the ay axis: half[i, (a, b')] = sum over b of
    K_ay(b', b) joint[i, (a, b)] / N(v_i, (a, b)). K factorises over the two input axes, so two
    passes of 7 and 9 terms replace one of 63. One thread per (source state, (a, b'))."""
    t, u = wp.tid()
    _, bx, by, bvx, bvy, i = source(L, S, t)
    n_ay = L.n_a[1]
    n_u = L.n_a[0] * n_ay
    total = float(0.0)
    v = bvx * L.n[3] + bvy
    if p_state[i] > 0.0 and norm[v, 0] > 0.0:
        a = u / n_ay
        b2 = u - a * n_ay
        for b in range(n_ay):
            mass = joint[i * n_u + a * n_ay + b]
            if mass > 0.0:
                total += axis_affinity(b2 - b, gamma) * mass / norm[v, a * n_ay + b]
    half[i * n_u + u] = total


@wp.kernel
def mix_ax(L: Lattice, joint: wp.array(dtype=float), p_state: wp.array(dtype=float),
           norm: wp.array2d(dtype=float), prio: wp.array(dtype=float), gamma: float,
           half: wp.array(dtype=float), mixed: wp.array(dtype=float), S: Sources):
    """Second half, over the ax axis: mixed[i, u'] = adm(u') prio(u') sum over a of
    K_ax(a', a) half[i, (a, b')]. A state with nothing admissible keeps its inputs."""
    t, u2 = wp.tid()
    _, bx, by, bvx, bvy, i = source(L, S, t)
    n_ay = L.n_a[1]
    n_u = L.n_a[0] * n_ay
    total = float(0.0)
    if p_state[i] > 0.0:
        if norm[bvx * L.n[3] + bvy, 0] <= 0.0:
            total = joint[i * n_u + u2]
        else:
            ax, ay = input_accel(L, u2)
            if prio[u2] > 0.0 and admissible(L, centre(L, 2, bvx), centre(L, 3, bvy), ax, ay):
                a2 = u2 / n_ay
                b2 = u2 - a2 * n_ay
                for a in range(L.n_a[0]):
                    total += axis_affinity(a2 - a, gamma) * half[i * n_u + a * n_ay + b2]
                total *= prio[u2]
    mixed[i * n_u + u2] = total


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
    if norm[ivx * L.n[3] + ivy, 0] <= 0.0:
        if absorbs(L, A, 0, k, ix, iy):
            wp.atomic_add(hit, k, bucket, wp.float64(mass))
        else:
            wp.atomic_add(joint_next, i * n_u + u, mass)
        wp.atomic_add(stuck, k, bucket, wp.float64(mass))
        return
    vx = centre(L, 2, ivx)
    vy = centre(L, 3, ivy)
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
