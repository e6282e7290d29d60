"""The moving grid frame (`Grid(..., frame="moving")`): positions move by the velocity relative to
a frame drifting at the vehicle's initial velocity cell, on every path (engine scatter and gather,
Markov, the real-time paths), against the float64 reference, in both collision modes."""
import dataclasses

import numpy as np
import pytest
import random_cases
import reference
from test_first_hit import HALF, plan_on_the_mass
from test_markov import random_markov
from test_realtime import forms

from warpfrs.engine import Engine
from warpfrs.frs import propagate
from warpfrs.grid import Grid
from warpfrs.realtime import LaunchForm, RealtimeFRS, RealtimeMarkov


def moving_problem(rng, case, initial=None):
    """A random small problem on its grid made moving, an ego plan near its mass, and the drift."""
    problem, (p_ref, _, _, _) = random_cases.draw(rng, mapping=["split", "nearest"][case % 2],
                                                  constrained=case % 4 < 2, initial=initial)
    grid = Grid(*problem.grid.axes, frame="moving")
    problem = dataclasses.replace(problem, grid=grid)
    drift = grid.drift(problem.initial.velocity)[0]
    return problem, plan_on_the_mass(rng, problem, p_ref), drift


def solve(problem, plan, drift, collision):
    """The float64 reference in the moving frame: (p, outside, stuck, hit, P_k)."""
    m = problem.model
    q = reference.box_probabilities(problem.inputs, m.weights, m.mean, m.std, m.rho)
    p0 = problem.initial.distribution(problem.grid, problem.mapping)
    seen = plan - drift * problem.dt * np.arange(1, len(plan) + 1)[:, None]
    absorb = (seen, HALF) if collision == "first_hit" else None
    p, outside, stuck, hit = reference.propagate(problem.grid, problem.inputs, problem.constraints, problem.dt,
                                                 problem.mapping, p0, q, absorb=absorb, drift=drift)
    if collision == "first_hit":
        return p, outside, stuck, hit, np.diff(hit)
    from warpfrs.collision import Vehicle
    return p, outside, stuck, hit, reference.collision(problem.grid, p, Vehicle(), Vehicle(), seen)[0]


def run(problem, plan, device, collision, kernel="scatter", model=None):
    return propagate(model or problem.model, problem.initial, plan, steps=problem.model.steps, grid=problem.grid,
                     inputs=problem.inputs, dt=problem.dt, mapping=problem.mapping, constraints=problem.constraints,
                     device=device, kernel=kernel, collision=collision)


@pytest.mark.parametrize("collision", ["product", "first_hit"])
@pytest.mark.parametrize("case", range(8))
def test_engine_matches_reference(device, case, collision):
    rng = np.random.default_rng(9700 + case)
    problem, plan, drift = moving_problem(rng, case)
    assert np.any(drift != 0)
    p_ref, outside_ref, stuck_ref, hit_ref, pk_ref = solve(problem, plan, drift, collision)
    for kernel in ("scatter", "gather"):
        result = run(problem, plan, device, collision, kernel)
        steps = problem.model.steps
        np.testing.assert_allclose(result.p.reshape(steps + 1, -1), p_ref, atol=2e-6)
        np.testing.assert_allclose(result.outside, outside_ref, atol=2e-6)
        np.testing.assert_allclose(result.stuck, stuck_ref, atol=2e-6)
        np.testing.assert_allclose(result.hit, hit_ref, atol=2e-6)
        np.testing.assert_allclose(result.collision_step, pk_ref, atol=2e-6)
        np.testing.assert_allclose(result.drift, drift)
        total = result.p.reshape(steps + 1, -1).sum(axis=1, dtype=np.float64) + result.outside + result.hit
        np.testing.assert_allclose(total, 1.0, atol=3e-6)


def test_a_vehicle_that_keeps_its_speed_stays_on_its_cell(device):
    """All the mass on zero acceleration: in the moving frame it never leaves its initial cell;
    in the road frame 12 m/s x 0.4 s = 4.8 cells of 1 m, so the split mapping smears it over one
    x cell more at every step: 1, 2, 3, 4 cells."""
    from warpfrs import Axis, Constraints, Initial, Inputs, PredictedModel

    inputs = Inputs(Axis(-1.0, 1.0, 1.0, "ax"), Axis(-0.5, 0.5, 0.5, "ay"))
    still = PredictedModel([[1.0]] * 3, [[[0.0, 0.0]]] * 3, [[[1e-3, 1e-3]]] * 3, [[0.0]] * 3)
    axes = (Axis(-4.0, 20.0, 1.0, "x"), Axis(-2.0, 2.0, 1.0, "y"), Axis(10.0, 14.0, 0.5, "vx"),
            Axis(-1.0, 1.0, 0.5, "vy"))
    cells = {}
    for frame in ("moving", "road"):
        result = propagate(still, Initial(state=[0.0, 0.0, 12.0, 0.0]), np.full((3, 2), 100.0),
                           grid=Grid(*axes, frame=frame), inputs=inputs, dt=0.4, constraints=Constraints.none(),
                           device=device)
        cells[frame] = [np.count_nonzero(result.position[k] > 1e-6) for k in range(4)]
    assert cells["moving"] == [1, 1, 1, 1], cells
    assert cells["road"] == [1, 2, 3, 4], cells


@pytest.mark.parametrize("case", range(4))
def test_markov_matches_reference(device, case):
    rng = np.random.default_rng(9800 + case)
    problem, plan, drift = moving_problem(rng, case)
    model = random_markov(rng, problem.inputs)
    steps = problem.model.steps
    seen = plan - drift * problem.dt * np.arange(1, steps + 1)[:, None]
    p0 = problem.initial.distribution(problem.grid, problem.mapping)
    p_ref, outside_ref, _, _, hit_ref = reference.markov_propagate(
        problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, p0,
        model.initial_input(problem.inputs), model.priorities(problem.inputs), model.gamma, steps,
        absorb=(seen, HALF), drift=drift)
    result = run(problem, plan, device, "first_hit", model=model)
    np.testing.assert_allclose(result.p.reshape(steps + 1, -1), p_ref, atol=3e-6)
    np.testing.assert_allclose(result.outside, outside_ref, atol=3e-6)
    np.testing.assert_allclose(result.hit, hit_ref, atol=3e-6)


@pytest.mark.parametrize("collision", ["product", "first_hit"])
@pytest.mark.parametrize("case", range(3))
def test_realtime_paths_equal_the_engine(device, case, collision):
    """Both real-time paths, every launch form, a batch of vehicles with different drifts."""
    rng = np.random.default_rng(9900 + case)
    problem, plan, _ = moving_problem(rng, case, initial="state")
    g = problem.grid
    engine = Engine(g, problem.inputs, problem.constraints, problem.dt, problem.mapping, device)
    steps, modes = problem.model.weights.shape
    states = [problem.initial.state,
              (problem.initial.state[0], problem.initial.state[1], g.vx.lo + 0.3 * (g.vx.hi - g.vx.lo),
               problem.initial.state[3])]
    plans = [plan, plan[::-1].copy()]
    expected = [run(dataclasses.replace(problem, initial=type(problem.initial)(state=s)), p, device, collision)
                for s, p in zip(states, plans)]
    gpu_form = {"kernel": "factored", "branchless": True, "run": 2, "scatter_moves": 1}
    for form in forms(device) + [gpu_form]:
        realtime = RealtimeFRS(engine, steps=steps, modes=modes, batch=2, collision=collision,
                               form=LaunchForm.default(device, 2, **form))
        got = realtime.assess([problem.model] * 2, states, plans)
        for b in range(2):
            np.testing.assert_allclose(got[b], expected[b].collision_step, atol=2e-6, err_msg=str(form))
        np.testing.assert_allclose(realtime.marginals(), [e.position for e in expected], atol=2e-6)
    markov = random_markov(rng, problem.inputs)
    batched = RealtimeMarkov(engine, steps, batch=2, gamma=markov.gamma, priority=markov.priority,
                             collision=collision)
    accels = [markov.accel, (0.0, 0.0)]
    got = batched.assess(accels, states, plans)
    for b in range(2):
        model = dataclasses.replace(markov, accel=accels[b])
        ref = run(dataclasses.replace(problem, initial=type(problem.initial)(state=states[b])), plans[b], device,
                  collision, model=model)
        np.testing.assert_allclose(got[b], ref.collision_step, atol=3e-6)
