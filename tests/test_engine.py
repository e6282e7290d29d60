"""The Warp FRS against the float64 reference on random small problems (CPU, and CUDA if present)."""
import numpy as np
import pytest
import random_cases
import reference

from warpfrs import support
from warpfrs.collision import Vehicle
from warpfrs.constraints import Constraints
from warpfrs.engine import Engine
from warpfrs.frs import propagate
from warpfrs.grid import Axis, Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.models import PredictedModel

CASES = 24


def run(problem, device, kernel):
    return propagate(problem.model, problem.initial, problem.ego_positions, grid=problem.grid,
                     inputs=problem.inputs, dt=problem.dt, mapping=problem.mapping,
                     constraints=problem.constraints, device=device, kernel=kernel)


def rel_l2(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("case", range(CASES))
def test_matches_reference(device, case):
    rng = np.random.default_rng(1000 + case)
    # Cover both mappings x constraints on/off x both initial kinds across the case numbers.
    problem, (p_ref, outside_ref, stuck_ref, q_ref) = random_cases.draw(
        rng, mapping=["split", "nearest"][case % 2], constrained=case % 4 < 2,
        initial=["state", "normal"][(case // 4) % 2])
    for kernel in ("scatter", "gather"):
        check_against_reference(run(problem, device, kernel), problem, p_ref, outside_ref, stuck_ref, q_ref)


def check_against_reference(result, problem, p_ref, outside_ref, stuck_ref, q_ref):
    steps = len(q_ref)
    np.testing.assert_allclose(result.q, q_ref, atol=1e-12, rtol=1e-5)
    p = result.p.reshape(steps + 1, -1)
    assert p[-1].sum() > 0.2, "the problem should keep mass on the grid"
    np.testing.assert_allclose(p, p_ref, atol=2e-6)
    assert rel_l2(p[1:], p_ref[1:]) < 1e-5
    np.testing.assert_allclose(result.outside, outside_ref, atol=2e-6)
    np.testing.assert_allclose(result.stuck, stuck_ref, atol=2e-6)
    pk_ref, pcol_ref = reference.collision(problem.grid, p_ref, Vehicle(), Vehicle(), problem.ego_positions)
    np.testing.assert_allclose(result.collision_step, pk_ref, atol=2e-6)
    assert abs(result.collision - pcol_ref) < 5e-6


@pytest.mark.parametrize("case", range(8))
def test_mass_is_accounted_for(device, case):
    rng = np.random.default_rng(2000 + case)
    problem, _ = random_cases.draw(rng)
    for kernel in ("scatter", "gather"):
        result = run(problem, device, kernel)
        total = result.p.reshape(result.p.shape[0], -1).sum(axis=1, dtype=np.float64) + result.outside
        np.testing.assert_allclose(total, 1.0, atol=3e-6)
        assert np.all(np.diff(result.outside) >= -1e-7), "outside is cumulative"


@pytest.mark.parametrize("case", range(6))
def test_scatter_equals_gather(device, case):
    problem, _ = random_cases.draw(np.random.default_rng(3000 + case))
    a = run(problem, device, "scatter")
    b = run(problem, device, "gather")
    np.testing.assert_allclose(a.p, b.p, atol=1e-6)
    np.testing.assert_allclose(a.outside, b.outside, atol=1e-6)


def test_gather_is_bitwise_deterministic(device):
    problem, _ = random_cases.draw(np.random.default_rng(4000), mapping="split")
    first = run(problem, device, "gather")
    second = run(problem, device, "gather")
    assert np.array_equal(first.p, second.p)
    assert np.array_equal(first.outside, second.outside)
    assert first.collision == second.collision


def test_states_without_admissible_input_keep_their_mass(device):
    """Every input drives vx below the axis: all mass is stuck and stays in place."""
    grid = Grid(Axis(0, 10, 1, "x"), Axis(-1, 1, 1, "y"), Axis(2, 3, 0.5, "vx"), Axis(-0.2, 0.2, 0.2, "vy"))
    inputs = Inputs(Axis(-5, -3, 1, "ax"), Axis(-0.5, 0.5, 0.5, "ay"))
    rng = np.random.default_rng(5)
    model = random_cases.random_model(rng, 2, 2)
    result = propagate(model, Initial(state=[3.3, 0.2, 2.4, 0.05]), np.zeros((2, 2)), grid=grid, inputs=inputs,
                       dt=0.5, mapping="split", constraints=Constraints.none(), device=device)
    np.testing.assert_allclose(result.p[1], result.p[0], atol=1e-7)
    np.testing.assert_allclose(result.p[2], result.p[0], atol=1e-7)
    np.testing.assert_allclose(result.stuck, [0, 1, 1], atol=1e-6)


def test_zero_probability_inputs_count_as_stuck(device):
    """The mixture sits far above the top ax box; where that box is inadmissible, mass is stuck."""
    grid = Grid(Axis(0, 6, 1, "x"), Axis(-1, 1, 1, "y"), Axis(4, 6, 1, "vx"), Axis(-0.2, 0.2, 0.2, "vy"))
    inputs = Inputs(Axis(-1, 1, 1, "ax"), Axis(-0.5, 0.5, 0.5, "ay"))
    model = PredictedModel(weights=[[1.0]], mean=[[[60.0, 0.0]]], std=[[[0.5, 0.3]]], rho=[[0.2]])
    initial = Initial(mean=[2.0, 0.0, 5.2, 0.0], std=[1.0, 0.6, 0.5, 0.1])
    result = propagate(model, initial, np.zeros((1, 2)), grid=grid, inputs=inputs, dt=0.5, mapping="nearest",
                       constraints=Constraints.none(), device=device)
    # vx = 6 (top cell) cannot accelerate by +1 m/s^2 * 0.5 s (6.5 is the admissible edge: allowed),
    # so use the reference as the arbiter of which cells are stuck.
    p0 = initial.distribution(grid, "nearest")
    q = reference.box_probabilities(inputs, model.weights, model.mean, model.std, model.rho)
    p_ref, _, stuck_ref, _ = reference.propagate(grid, inputs, Constraints.none(), 0.5, "nearest", p0, q)
    np.testing.assert_allclose(result.stuck, stuck_ref, atol=1e-6)
    np.testing.assert_allclose(result.p.reshape(2, -1), p_ref, atol=1e-6)


def test_paper_grid_one_step(device):
    """The paper's 501,228-state grid, one step from a cell centre, scatter kernel."""
    grid = Grid.paper()
    assert grid.size == 501_228
    model = random_cases.random_model(np.random.default_rng(6), 1, 3)
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)
    result = propagate(model, Initial(state=[0.0, 0.0, 28.0, 0.1]), [[10.0, 3.0]], engine=engine)
    assert result.p.shape == (2, 42, 9, 51, 26)
    # From a cell centre every input lands on velocity centres; positions split over 2 x 2 cells.
    assert 63 <= np.count_nonzero(result.p[1]) <= 4 * 63
    assert abs(result.p[1].sum(dtype=np.float64) + result.outside[1] - 1) < 1e-6
    # The mean velocity after one step follows the box probabilities of the admissible inputs.
    vx = grid.vx.centres[None, None, :, None]
    mean_vx = (result.p[1] * vx).sum() / result.p[1].sum()
    q = result.q[0]
    expected = 28.0 + 0.4 * (q.sum(axis=1) @ Inputs.paper().ax.centres) / q.sum()
    assert abs(mean_vx - expected) < 1e-3
    text = repr(result)  # the scalars and shapes, not half a million numbers
    assert len(text) < 300 and "(2, 42, 9, 51, 26)" in text and f"{result.collision:.6g}" in text


@pytest.mark.parametrize("mapping", ["split", "nearest"])
def test_support_boxes_lose_nothing(device, mapping):
    """A grid much larger than the support, four steps: launching only over the support boxes
    gives the reference everywhere (mass cannot land outside its box)."""
    grid = Grid(Axis(-2, 56, 2, "x"), Axis(-4, 4, 1, "y"), Axis(20, 32, 0.4, "vx"), Axis(-1.5, 1.5, 0.2, "vy"))
    inputs = Inputs.paper()
    model = random_cases.random_model(np.random.default_rng(8), 4, 3)
    initial = Initial(state=[1.3, 0.4, 25.9, -0.3])
    engine = Engine(grid, inputs, Constraints(), 0.4, mapping, device)
    p0 = initial.distribution(grid, mapping)
    q = model.box_probabilities(inputs, device)
    boxes = engine.boxes(p0, q.numpy())
    sizes = [int(np.prod(hi - lo + 1)) for lo, hi in boxes]
    assert sizes[:3] == sorted(sizes[:3]) and sizes[2] < grid.size / 3 and sizes[-1] < grid.size, sizes
    q_ref = reference.box_probabilities(inputs, model.weights, model.mean, model.std, model.rho)
    p_ref, outside_ref, _, _ = reference.propagate(grid, inputs, Constraints(), 0.4, mapping, p0, q_ref)
    for kernel in ("scatter", "gather"):
        p, outside, _, _ = engine.run(q, p0, kernel)
        np.testing.assert_allclose(p.numpy(), p_ref, atol=2e-6)
        np.testing.assert_allclose(outside, outside_ref, atol=2e-6)


@pytest.mark.parametrize("case", range(8))
def test_sheared_regions_hold_the_support(case):
    """Every cell the float64 reference gives mass lies in its step's sheared region, which is no
    larger than the box (random grids and known states, both mappings)."""
    rng = np.random.default_rng(5000 + case)
    problem, (p_ref, _, _, _) = random_cases.draw(rng, mapping=["split", "nearest"][case % 2], initial="state")
    grid = problem.grid
    p0 = p_ref[0].reshape(grid.shape)
    first = tuple(b[None] for b in support.initial_box(p0))
    steps = len(p_ref) - 1
    z = reference.admissible_mass(grid, problem.inputs, problem.constraints, problem.dt, np.ones(problem.inputs.shape))
    stuck = [z.reshape(grid.shape)[0, 0] <= 0] * steps  # cells without an admissible input
    regions = support.sheared(grid, problem.inputs, problem.dt, first, stuck)
    boxes = support.boxes(grid, problem.inputs, problem.dt, first, stuck)
    for k, (lo, n, x_start, y_start, _) in enumerate(regions):
        ix, iy, ivx, ivy = np.nonzero(p_ref[k].reshape(grid.shape) > 0)
        lo, n, x_start, y_start = lo[0], n[0], x_start[0], y_start[0]
        assert np.all((ivx >= lo[2]) & (ivx < lo[2] + n[2]) & (ivy >= lo[3]) & (ivy < lo[3] + n[3])), k
        assert np.all((ix >= x_start[ivx]) & (ix < x_start[ivx] + n[0])), k
        assert np.all((iy >= y_start[ivy]) & (iy < y_start[ivy] + n[1])), k
        assert np.prod(n) <= support.box_size((boxes[k][0][0], boxes[k][1][0])), k
