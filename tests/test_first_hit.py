"""The first-hit collision mode: overlapping mass absorbed after every move, on every path, against
the float64 reference (random small grids, both mappings, constraints on and off, predicted and
Markov models), with the mass accounted for and the real-time path equal to the engine."""
import numpy as np
import pytest
import random_cases
import reference
from test_markov import random_markov
from test_realtime import forms

from warpfrs.collision import Vehicle, half_extents
from warpfrs.engine import Engine
from warpfrs.errors import InputError
from warpfrs.frs import propagate
from warpfrs.realtime import LaunchForm, RealtimeFRS

HALF = half_extents(Vehicle(), Vehicle())


def plan_on_the_mass(rng, problem, p_ref):
    """Ego centres near the FRS's mean position at each step, so that part of the mass overlaps."""
    x, y, _, _ = reference.states(problem.grid)
    plan = []
    for p_k in p_ref[1:]:
        w = p_k / p_k.sum()
        plan.append([w @ x + rng.uniform(-1.5, 1.5) * problem.grid.x.step,
                     w @ y + rng.uniform(-1.0, 1.0) * problem.grid.y.step])
    return np.array(plan)


def draw(rng, case, initial=None):
    problem, (p_ref, _, _, q_ref) = random_cases.draw(rng, mapping=["split", "nearest"][case % 2],
                                                      constrained=case % 4 < 2, initial=initial)
    plan = plan_on_the_mass(rng, problem, p_ref)
    p0 = problem.initial.distribution(problem.grid, problem.mapping)
    solution = reference.propagate(problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping,
                                   p0, q_ref, absorb=(plan, HALF))
    return problem, plan, solution


def run(problem, plan, device, kernel="scatter", model=None):
    return propagate(model or problem.model, problem.initial, plan, steps=problem.model.steps, grid=problem.grid,
                     inputs=problem.inputs, dt=problem.dt, mapping=problem.mapping, constraints=problem.constraints,
                     device=device, kernel=kernel, collision="first_hit")


@pytest.mark.parametrize("case", range(12))
def test_predicted_model_matches_reference(device, case):
    rng = np.random.default_rng(9100 + case)
    problem, plan, (p_ref, outside_ref, stuck_ref, hit_ref) = draw(rng, case)
    assert hit_ref[-1] > 0.01, "the plan should absorb some mass"
    for kernel in ("scatter", "gather"):
        result = run(problem, plan, device, kernel)
        steps = problem.model.steps
        np.testing.assert_allclose(result.p.reshape(steps + 1, -1), p_ref, atol=2e-6)
        np.testing.assert_allclose(result.hit, hit_ref, atol=2e-6)
        np.testing.assert_allclose(result.collision_step, np.diff(hit_ref), atol=2e-6)
        np.testing.assert_allclose(result.outside, outside_ref, atol=2e-6)
        np.testing.assert_allclose(result.stuck, stuck_ref, atol=2e-6)
        assert abs(result.collision - hit_ref[-1]) < 5e-6
        total = result.p.reshape(steps + 1, -1).sum(axis=1, dtype=np.float64) + result.outside + result.hit
        np.testing.assert_allclose(total, 1.0, atol=3e-6)


@pytest.mark.parametrize("case", range(6))
def test_markov_model_matches_reference(device, case):
    rng = np.random.default_rng(9200 + case)
    problem, plan, _ = draw(rng, case)
    model = random_markov(rng, problem.inputs)
    result = run(problem, plan, device, model=model)
    steps = problem.model.steps
    p0 = problem.initial.distribution(problem.grid, problem.mapping)
    p_ref, outside_ref, stuck_ref, _, hit_ref = reference.markov_propagate(
        problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, p0,
        model.initial_input(problem.inputs), model.priorities(problem.inputs), model.gamma, steps,
        absorb=(plan, HALF))
    np.testing.assert_allclose(result.p.reshape(steps + 1, -1), p_ref, atol=3e-6)
    np.testing.assert_allclose(result.hit, hit_ref, atol=3e-6)
    np.testing.assert_allclose(result.outside, outside_ref, atol=3e-6)
    np.testing.assert_allclose(result.stuck, stuck_ref, atol=3e-6)
    total = result.p.reshape(steps + 1, -1).sum(axis=1, dtype=np.float64) + result.outside + result.hit
    np.testing.assert_allclose(total, 1.0, atol=3e-6)


def test_product_mode_absorbs_nothing(device):
    problem, plan, _ = draw(np.random.default_rng(9300), 0)
    result = propagate(problem.model, problem.initial, plan, grid=problem.grid, inputs=problem.inputs,
                       dt=problem.dt, mapping=problem.mapping, constraints=problem.constraints, device=device)
    assert result.mode == "product" and np.all(result.hit == 0)


@pytest.mark.parametrize("case", range(4))
def test_realtime_forms_equal_the_engine(device, case):
    rng = np.random.default_rng(9400 + case)
    problem, plan, (_, _, _, hit_ref) = draw(rng, case, initial="state")
    engine = Engine(problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, device)
    steps, modes = problem.model.weights.shape
    gpu_form = {"kernel": "factored", "branchless": True, "run": 2, "scatter_moves": 1}  # checked on the CPU too
    for form in forms(device) + [gpu_form]:
        realtime = RealtimeFRS(engine, steps=steps, modes=modes, collision="first_hit",
                               form=LaunchForm.default(device, 1, **form))
        got = realtime(problem.model, problem.initial.state, plan)
        np.testing.assert_allclose(got, np.diff(hit_ref), atol=2e-6, err_msg=str(form))


def test_all_mass_absorbed_leaves_an_empty_distribution(device):
    """A plan that covers the whole grid absorbs all that stays on it at the first step; the later
    moves run on an all-zero distribution, and P_col is all the mass that did not leave."""
    rng = np.random.default_rng(9500)
    problem, _, _ = draw(rng, 0)
    while problem.model.steps < 2:
        problem, _, _ = draw(rng, 0)
    g = problem.grid
    centre = [(g.x.lo + g.x.hi) / 2, (g.y.lo + g.y.hi) / 2]
    big = Vehicle(length=4 * (g.x.hi - g.x.lo) + 10, width=4 * (g.y.hi - g.y.lo) + 10)
    steps = problem.model.steps
    for kernel in ("scatter", "gather"):
        result = propagate(problem.model, problem.initial, [centre] * steps, grid=g, inputs=problem.inputs,
                           dt=problem.dt, mapping=problem.mapping, constraints=problem.constraints, device=device,
                           kernel=kernel, collision="first_hit", ego=big)
        assert abs(result.collision + result.outside[1] - 1.0) < 1e-6
        assert result.collision_step[0] > 0.5 and np.all(result.collision_step[1:] == 0)
        assert np.all(result.p[1:] == 0) and np.all(result.outside[1:] == result.outside[1])


def test_unknown_mode_is_refused():
    problem, plan, _ = draw(np.random.default_rng(9600), 0)
    with pytest.raises(InputError, match="collision: unknown collision mode 'union'"):
        propagate(problem.model, problem.initial, plan, grid=problem.grid, collision="union")
