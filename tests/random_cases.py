"""Random small FRS problems for comparing the kernels with the reference (never zeros or uniform)."""
from dataclasses import dataclass

import numpy as np
import reference

from warpfrs.constraints import Constraints
from warpfrs.grid import Axis, Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.models import PredictedModel


@dataclass
class Problem:
    grid: Grid
    inputs: Inputs
    constraints: Constraints
    dt: float
    mapping: str
    model: PredictedModel
    initial: Initial
    ego_positions: np.ndarray


def _axis(rng, name, lo, step, n):
    return Axis(float(lo), float(lo + step * (n - 1)), float(step), name)


def random_model(rng, steps: int, modes: int) -> PredictedModel:
    return PredictedModel(weights=rng.dirichlet(np.ones(modes), size=steps),
                          mean=np.stack([rng.uniform(-2.5, 2.0, (steps, modes)),
                                         rng.uniform(-1.0, 1.0, (steps, modes))], axis=-1),
                          std=rng.uniform(0.15, 2.0, (steps, modes, 2)),
                          rho=rng.uniform(-0.95, 0.95, (steps, modes)))


def draw(rng, mapping=None, constrained=None, initial=None):
    """One random problem and its float64 solution (p, outside, stuck, q).

    Redrawn while a transfer sits within float32 rounding of a jump (nearest rounding, an
    admissibility bound), while most mass leaves the grid, or while a state with mass has
    admissible inputs of total probability below 1e-9: there the split among those inputs rests
    on box probabilities far in the tails, and float32 results may fairly differ from float64 ones.
    """
    for _ in range(50):
        problem = _draw_once(rng, mapping, constrained, initial)
        solution = solve_reference(problem)
        if _well_posed(problem, solution):
            return problem, solution
    raise AssertionError("could not draw a well-posed problem")


def _draw_once(rng, mapping, constrained, initial) -> Problem:
    mapping = mapping or rng.choice(["split", "nearest"])
    constrained = rng.random() < 0.6 if constrained is None else constrained
    initial = initial or rng.choice(["state", "normal"])
    vx = _axis(rng, "vx", rng.uniform(1.0, 8.0), rng.uniform(0.25, 1.0), rng.integers(4, 8))
    nvy = int(rng.integers(3, 7))
    vy_step = rng.uniform(0.15, 0.6)
    vy = _axis(rng, "vy", -vy_step * (nvy - 1) / 2 + rng.uniform(-0.1, 0.1), vy_step, nvy)
    dt = float(rng.uniform(0.1, 0.5))
    # A cell is about half to one step of travel, so mass crosses cells but mostly stays on the grid.
    x = _axis(rng, "x", rng.uniform(-4.0, 0.0), rng.uniform(0.4, 1.0) * (vx.lo + vx.hi) / 2 * dt,
              rng.integers(7, 11))
    y = _axis(rng, "y", rng.uniform(-2.5, -1.0), rng.uniform(0.2, 0.6), rng.integers(3, 7))
    grid = Grid(x, y, vx, vy)
    inputs = Inputs(_axis(rng, "ax", -rng.uniform(1.0, 4.0), rng.uniform(0.5, 1.5), rng.integers(3, 6)),
                    _axis(rng, "ay", -rng.uniform(0.5, 1.5), rng.uniform(0.3, 0.8), rng.integers(3, 6)))
    constraints = (Constraints(a_max=rng.uniform(2.0, 6.0), v_switch=rng.uniform(1.0, 6.0),
                               heading_max=rng.uniform(0.05, 0.4))
                   if constrained else Constraints.none())
    steps = int(rng.integers(1, 4))
    if initial == "state":
        init = Initial(state=[rng.uniform(x.lo, x.lo + (x.hi - x.lo) / 3), rng.uniform(y.lo, y.hi),
                              rng.uniform(vx.lo, vx.hi), rng.uniform(vy.lo, vy.hi)])
    else:
        init = Initial(mean=[rng.uniform(x.lo, x.lo + (x.hi - x.lo) / 3), rng.uniform(y.lo, y.hi),
                             rng.uniform(vx.lo, vx.hi), rng.uniform(vy.lo, vy.hi)],
                       std=[rng.uniform(0.5, 2.0) * a.step for a in grid.axes])
    ego = np.stack([rng.uniform(x.lo, x.hi, steps), rng.uniform(y.lo, y.hi, steps)], axis=1)
    return Problem(grid, inputs, constraints, dt, str(mapping), random_model(rng, steps, int(rng.integers(1, 4))),
                   init, ego)


def solve_reference(problem: Problem):
    """(p (K+1, N), outside, stuck, q) in float64."""
    m = problem.model
    q = reference.box_probabilities(problem.inputs, m.weights, m.mean, m.std, m.rho)
    p0 = problem.initial.distribution(problem.grid, problem.mapping)
    p, outside, stuck, _ = reference.propagate(problem.grid, problem.inputs, problem.constraints, problem.dt,
                                               problem.mapping, p0, q)
    return p, outside, stuck, q


def _well_posed(problem: Problem, solution) -> bool:
    p, _, _, q = solution
    if p[-1].sum() < 0.2:
        return False  # most mass left the grid: too little left to compare
    args = (problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping)
    for k in range(len(q)):
        if reference.discontinuity_margin(*args, p[k]) < 2e-5:
            return False
        z = reference.admissible_mass(*args[:4], q[k])
        if np.any((p[k] > 0) & (z > 0) & (z < 1e-9)):
            return False
    return True
