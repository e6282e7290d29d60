"""The input mix of the Markov-chain baseline (Althoff et al. 2009; docs/engine.md, "The Markov
baseline"), which its engine path (`kernels/markov.py`) and its real-time path
(`kernels/markov_region.py`) share.

The baseline propagates a joint distribution p(i, u) over states and inputs. Each move first mixes
the inputs within every state,

    p'(i, u') = adm_i(u') prio(u') sum_u K(u', u) p(i, u) / N(v_i, u),
    K(u', u) = 1 / (((a' - a)^2 + gamma) ((b' - b)^2 + gamma))   (applied one axis at a time),
    N(v, u) = sum over admissible u' of prio(u') K(u', u)   (columns sum to 1),

with (a, b) the input's indices on the ax and ay axes, then moves every (i, u) pair by the same
transitions and mappings as the predicted model, keeping u. A state with no admissible input of
positive priority (N = 0) keeps its mass in place. Admissibility depends on the velocity cell v
only, so N is a small (n_u, velocity cells) table (`mixing_normaliser`); a state's mix is two
passes in place, one per input axis (`mixer`: built per input shape, so that its loops unroll;
`per_shape` builds each path's mixing kernel around it). N = 0 is static, so the support regions
are exact without knowing the mass.
"""
import warp as wp

from warpfrs.kernels.lattice import Lattice, admissible, centre, input_accel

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
    """norm[u, v] = sum over inputs u' admissible in velocity cell v of prio(u') K(u', u) (input
    major, so that threads of neighbouring velocity cells read neighbouring entries)."""
    ivx, ivy, u = wp.tid()
    vx = centre(L, 2, ivx)
    vy = centre(L, 3, ivy)
    total = float(0.0)
    for u2 in range(prio.shape[0]):
        ax, ay = input_accel(L, u2)
        if admissible(L, vx, vy, ax, ay):
            total += prio[u2] * affinity(L, u2, u, gamma)
    norm[u, ivx * L.n[3] + ivy] = total


_MIXERS = {}


def per_shape(build):
    """A mixing kernel built once per input shape: `build(mix, module, n_ax, n_ay)` with the
    shape's `mixer` and a module of build's Python module in which the loops unroll."""
    built = {}

    def kernel(n_ax: int, n_ay: int):
        key = (n_ax, n_ay)
        if key not in built:
            module = f"{build.__module__}_{n_ax}x{n_ay}"
            wp.set_module_options({"enable_backward": False, "max_unroll": max(n_ax, n_ay)}, module=module)
            built[key] = build(mixer(n_ax, n_ay), module, n_ax, n_ay)
        return built[key]

    kernel.__doc__ = build.__doc__
    return kernel


def mixer(n_ax: int, n_ay: int):
    """The mix of one state's n_ax x n_ay inputs in place (a Warp function), built once per shape:
    with the row counts compile-time constants the loops unroll, and a thread holds one ay row,
    then one ax column, of its state's inputs in registers. Both paths' mixing kernels call it."""
    key = (n_ax, n_ay)
    if key in _MIXERS:
        return _MIXERS[key]
    ax_row = wp.types.vector(length=n_ax, dtype=float)
    ay_row = wp.types.vector(length=n_ay, dtype=float)

    @wp.func
    def mix(values: wp.array(dtype=float), base: int, stride: int, v: int, norm: wp.array2d(dtype=float),
            chosen: wp.array2d(dtype=float), aff: wp.array(dtype=float)):
        """Mix the inputs of one state in velocity cell v in place: values[base + u * stride], u
        over the inputs, becomes chosen[u', v] sum over u of K(u', u) values(u) / norm[u, v], with
        chosen[u, v] = adm_v(u) prio(u). K factorises over the input axes, so a pass of n_ay terms
        along each ay row, then one of n_ax terms along each ax column, replace one of n_u (aff[d]:
        the one-axis rule at index distance d). A state with nothing admissible (N = 0) keeps its
        inputs."""
        if norm[0, v] <= 0.0:
            return
        near_ax = ax_row()
        near_ay = ay_row()
        for d in range(n_ax):
            near_ax[d] = aff[d]
        for d in range(n_ay):
            near_ay[d] = aff[d]
        for a in range(n_ax):
            row = ay_row()
            for b in range(n_ay):
                row[b] = values[base + (a * n_ay + b) * stride] / norm[a * n_ay + b, v]
            for b2 in range(n_ay):
                total = float(0.0)
                for b in range(n_ay):
                    total += near_ay[wp.abs(b2 - b)] * row[b]
                values[base + (a * n_ay + b2) * stride] = total
        for b2 in range(n_ay):
            column = ax_row()
            for a in range(n_ax):
                column[a] = values[base + (a * n_ay + b2) * stride]
            for a2 in range(n_ax):
                total = float(0.0)
                for a in range(n_ax):
                    total += near_ax[wp.abs(a2 - a)] * column[a]
                values[base + (a2 * n_ay + b2) * stride] = total * chosen[a2 * n_ay + b2, v]

    _MIXERS[key] = mix
    return mix

