"""The Markov-chain baseline against a float64 joint-chain reference, and its case validation."""
import numpy as np
import pytest
import random_cases
import reference
from test_cli_propagate import CASE, cli, write_case

from warpfrs.collision import Vehicle
from warpfrs.constraints import Constraints
from warpfrs.frs import propagate
from warpfrs.grid import Axis, Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.models import MarkovModel


def random_markov(rng, inputs):
    accel = [rng.uniform(inputs.ax.lo - 1, inputs.ax.hi + 1), rng.uniform(inputs.ay.lo, inputs.ay.hi)]
    priority = None
    if rng.random() < 0.5:
        priority = {"ax": list(rng.uniform(0.2, 2.0, inputs.ax.n)), "ay": list(rng.uniform(0.2, 2.0, inputs.ay.n))}
        priority["ay"][int(rng.integers(inputs.ay.n))] = 0.0  # an input that is never chosen
    return MarkovModel(accel=accel, gamma=float(rng.uniform(0.1, 1.0)), priority=priority)


@pytest.mark.parametrize("case", range(10))
def test_matches_reference(device, case):
    rng = np.random.default_rng(7000 + case)
    problem, _ = random_cases.draw(rng, mapping=["split", "nearest"][case % 2], constrained=case % 4 < 2)
    model = random_markov(rng, problem.inputs)
    steps = problem.model.steps
    result = propagate(model, problem.initial, problem.ego_positions, steps=steps, grid=problem.grid,
                       inputs=problem.inputs, dt=problem.dt, mapping=problem.mapping,
                       constraints=problem.constraints, device=device)
    p0 = problem.initial.distribution(problem.grid, problem.mapping)
    p_ref, outside_ref, stuck_ref, q_ref, _ = reference.markov_propagate(
        problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, p0,
        model.initial_input(problem.inputs), model.priorities(problem.inputs), model.gamma, steps)
    p = result.p.reshape(steps + 1, -1)
    assert p[-1].sum() > 0.1
    np.testing.assert_allclose(p, p_ref, atol=3e-6)
    np.testing.assert_allclose(result.q.reshape(steps, -1), q_ref, atol=3e-6)
    np.testing.assert_allclose(result.outside, outside_ref, atol=3e-6)
    np.testing.assert_allclose(result.stuck, stuck_ref, atol=3e-6)
    np.testing.assert_allclose(p.sum(axis=1, dtype=np.float64) + result.outside, 1, atol=3e-6)
    pk, _ = reference.collision(problem.grid, p_ref, Vehicle(), Vehicle(), problem.ego_positions)
    np.testing.assert_allclose(result.collision_step, pk, atol=3e-6)


def test_priorities_act_by_their_ratios_only():
    """Priorities of 1e20 (whose products overflow float32) give the same FRS as the same ratios near 1."""
    n_ax, n_ay = Inputs.paper().shape
    rng = np.random.default_rng(11)
    base = {"ax": list(rng.uniform(0.2, 2, n_ax)), "ay": list(rng.uniform(0.2, 2, n_ay))}
    huge = {axis: [1e20 * v for v in values] for axis, values in base.items()}
    runs = [propagate(MarkovModel(accel=[0.5, 0.1], gamma=0.2, priority=prio), Initial(state=[0, 0, 28, 0.1]),
                      np.array([[8.0, 0.0], [15.0, 0.0]]), steps=2, grid=Grid.paper(), device="cpu")
            for prio in (base, huge)]
    assert np.all(np.isfinite(runs[1].p)) and runs[0].collision > 0
    np.testing.assert_allclose(runs[1].p, runs[0].p, atol=1e-7)
    assert runs[1].collision == pytest.approx(runs[0].collision, abs=1e-7)


def test_first_mix_follows_althoffs_rule(device):
    """Unconstrained, every input admissible: after one mix q is column u0 of the normalised rule."""
    grid = Grid(Axis(0, 20, 1, "x"), Axis(-2, 2, 1, "y"), Axis(8, 12, 0.5, "vx"), Axis(-1, 1, 0.5, "vy"))
    inputs = Inputs(Axis(-1, 1, 1, "ax"), Axis(-0.5, 0.5, 0.5, "ay"))
    model = MarkovModel(accel=[0.9, -0.6], gamma=0.2)  # nearest cell: ax = 1, ay = -0.5 -> u0 = 2 * 3 + 0
    assert model.initial_input(inputs) == 6
    result = propagate(model, Initial(state=[2.0, 0.0, 10.0, 0.0]), np.zeros((1, 2)), steps=1, grid=grid,
                       inputs=inputs, dt=0.2, constraints=Constraints.none(), device=device)
    a, b = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    rule = 1 / (((a - 2) ** 2 + 0.2) * ((b - 0) ** 2 + 0.2))
    np.testing.assert_allclose(result.q[0], rule / rule.sum(), atol=1e-6)


def test_gather_is_refused_for_markov():
    from warpfrs.errors import InputError
    with pytest.raises(InputError, match="scatter"):
        propagate(MarkovModel(accel=[0, 0]), Initial(state=[0, 0, 28, 0.1]), np.zeros((1, 2)), steps=1,
                  kernel="gather")


MARKOV = {"kind": "markov", "gamma": 0.2, "accel": [0.5, 0.1],
          "priority": {"ax": [1, 1, 2, 1, 1, 1], "ay": [1, 1, 1, 1, 1]}}


def test_markov_case_runs(tmp_path):
    out = tmp_path / "m.npz"
    run = cli("propagate", str(write_case(tmp_path, {**CASE, "model": MARKOV})), "-o", str(out), "--device", "cpu")
    assert run.returncode == 0, run.stderr
    data = np.load(out)
    assert data["q"].shape == (3, 6, 5)
    np.testing.assert_allclose(data["q"].sum(axis=(1, 2)), 1 - data["outside"][:-1], atol=1e-5)


@pytest.mark.parametrize("name,model,key", [
    ("gamma <= 0", {**MARKOV, "gamma": 0}, "model.gamma"),
    ("gamma below float32", {**MARKOV, "gamma": 1e-40}, "model.gamma: must be at least 1e-06"),
    ("priority ratio lost in float32", {**MARKOV, "priority": {"ax": [1] * 6, "ay": [1e-35, 1, 1, 1, 1]}},
     "model.priority.ay: a positive priority below 1e-30"),
    ("priority wrong length", {**MARKOV, "priority": {"ax": [1, 1], "ay": [1] * 5}}, "model.priority.ax"),
    ("priority negative", {**MARKOV, "priority": {"ax": [1] * 6, "ay": [1, -1, 1, 1, 1]}}, "model.priority.ay"),
    ("priority all zero", {**MARKOV, "priority": {"ax": [0] * 6, "ay": [1] * 5}}, "model.priority.ax"),
    ("accel not two numbers", {**MARKOV, "accel": [0.5]}, "model.accel"),
    ("accel not finite", {**MARKOV, "accel": [0.5, "x"]}, "model.accel"),
    ("accel missing", {k: v for k, v in MARKOV.items() if k != "accel"}, "model.accel"),
])
def test_invalid_markov_case_exits_2(tmp_path, name, model, key):
    out = tmp_path / "m.npz"
    run = cli("propagate", str(write_case(tmp_path, {**CASE, "model": model})), "-o", str(out), "--device", "cpu")
    assert run.returncode == 2, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and key in run.stderr
    assert not out.exists()
