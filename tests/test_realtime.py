"""The real-time path (preallocated buffers, CUDA graphs where present) gives the engine's answer,
with every step kernel, either launch form of the scatter kernel, the factored kernel with its
first moves scattered, and the CPU's compact steps."""
import numpy as np
import pytest
import random_cases
import reference

from warpfrs import support
from warpfrs.collision import Vehicle
from warpfrs.constraints import Constraints
from warpfrs.engine import Engine, box_args
from warpfrs.errors import InputError, finite
from warpfrs.frs import propagate
from warpfrs.grid import Axis, Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.kernels import lattice
from warpfrs.kernels import steps as step_kernels
from warpfrs.models import PredictedModel
from warpfrs.realtime import LaunchForm, RealtimeFRS
from warpfrs.realtime.form import ON_THE_CPU

# RealtimeFRS arguments: the scatter kernel over the states with mass and over support regions (its
# CUDA launch), the factored kernel (always over regions) alone and with its first two moves
# scattered (its CUDA default for one vehicle), the CPU's per-move choice between them, and the
# CPU's one thread per vehicle over the cells with mass (its default; and making every transfer,
# the vehicles split over two threads)
FORMS = [{"kernel": "scatter", "boxes": False}, {"kernel": "scatter", "boxes": True},
         {"kernel": "factored", "scatter_moves": 0}, {"kernel": "factored", "scatter_moves": 2}, {"kernel": "auto"},
         {"kernel": "compact"}, {"kernel": "compact", "floor": 0.0, "threads": 2}]


def forms(device):
    return [form for form in FORMS if form["kernel"] not in ON_THE_CPU or device == "cpu"]


@pytest.fixture(params=FORMS, ids=["-".join(f"{key}={value}" for key, value in form.items()) for form in FORMS])
def form(request, device):
    """RealtimeFRS arguments of one form that runs on `device`."""
    if request.param not in forms(device):
        pytest.skip("this form runs on the CPU only")
    return request.param


def test_matches_propagate_over_repeated_calls(device, form):
    """Each form over calls that reuse and outgrow the launch sizes."""
    grid = Grid(Axis(-2, 56, 2, "x"), Axis(-4, 4, 1, "y"), Axis(20, 32, 0.4, "vx"), Axis(-1.5, 1.5, 0.2, "vy"))
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)
    realtime = RealtimeFRS(engine, steps=4, form=LaunchForm.default(device, 1, **form))
    rng = np.random.default_rng(11)
    for call in range(5):  # new mixtures each call; the state repeats (staged regions reused), moves, comes back
        model = random_cases.random_model(rng, 4, 3)
        state = [0.0, 0.0, 25.2, 0.1] if call in (0, 1, 4) else [rng.uniform(0, 1), rng.uniform(-0.5, 0.5),
                                                         rng.uniform(22, 30), rng.uniform(-0.5, 0.5)]
        ego = np.stack([rng.uniform(5, 40, 4), rng.uniform(-2, 2, 4)], axis=1)
        expected = propagate(model, Initial(state=state), ego, engine=engine).collision_step
        np.testing.assert_allclose(realtime(model, state, ego), expected, atol=2e-6)


def test_unforeseen_stuck_mass_falls_back_to_exact_boxes(device, form):
    """All admissible inputs of the start cell have q = 0 (the mixture sits far above the top box
    and the top box would leave the vx axis), so its mass stays: the shortcut's boxes, which move
    forward, would lose it; the call must notice and give the exact answer."""
    grid = Grid(Axis(0, 30, 1, "x"), Axis(-1, 1, 1, "y"), Axis(4, 6, 1, "vx"), Axis(-0.2, 0.2, 0.2, "vy"))
    inputs = Inputs(Axis(-1, 1, 1, "ax"), Axis(-0.5, 0.5, 0.5, "ay"))
    engine = Engine(grid, inputs, Constraints.none(), 0.6, "nearest", device)
    model = PredictedModel([[1.0]] * 2, [[[60.0, 0.0]]] * 2, [[[0.5, 0.3]]] * 2, [[0.2]] * 2)
    state = [2.0, 0.0, 6.0, 0.0]
    ego = np.array([[2.0, 0.0], [2.0, 0.0]])
    expected = propagate(model, Initial(state=state), ego, engine=engine)
    assert expected.stuck[1] > 0.99
    realtime = RealtimeFRS(engine, steps=2, modes=1, form=LaunchForm.default(device, 1, **form))
    np.testing.assert_allclose(realtime(model, state, ego), expected.collision_step, atol=1e-6)
    assert expected.collision_step[0] > 0.99


def test_batch_matches_one_vehicle_at_a_time(device, form):
    grid = Grid(Axis(-2, 56, 2, "x"), Axis(-4, 4, 1, "y"), Axis(20, 32, 0.4, "vx"), Axis(-1.5, 1.5, 0.2, "vy"))
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)
    rng = np.random.default_rng(12)
    models = [random_cases.random_model(rng, 3, 3) for _ in range(3)]
    states = [[rng.uniform(0, 1), rng.uniform(-0.5, 0.5), rng.uniform(22, 30), rng.uniform(-0.5, 0.5)]
              for _ in range(3)]
    plans = [np.stack([rng.uniform(5, 40, 3), rng.uniform(-2, 2, 3)], axis=1) for _ in range(3)]
    realtime = RealtimeFRS(engine, steps=3, batch=4, form=LaunchForm.default(device, 4, **form))
    got = realtime.assess(models, states, plans)  # three of the four slots
    for b in range(3):
        expected = propagate(models[b], Initial(state=states[b]), plans[b], engine=engine).collision_step
        np.testing.assert_allclose(got[b], expected, atol=2e-6)
    # all four slots; two vehicles share an initial box that no earlier call planned
    fresh = [28.9, 0.0, 23.1, 0.2]
    order = [3, 1, 2, 3]
    states, models, plans = states + [fresh], models + [models[0]], plans + [plans[0]]
    got = realtime.assess([models[i] for i in order], [states[i] for i in order], [plans[i] for i in order])
    for b, i in enumerate(order):
        expected = propagate(models[i], Initial(state=states[i]), plans[i], engine=engine).collision_step
        np.testing.assert_allclose(got[b], expected, atol=2e-6)


def two_vehicles(engine):
    """The kernels' per-vehicle argument for two vehicles in the road frame, nothing absorbed."""
    wp, g = engine.wp, engine.grid
    return engine.batch_absorber(wp.array([[4.0, 2.0]] * 2, dtype=wp.vec2, device=engine.device),
                                 wp.zeros(2, dtype=wp.vec2, device=engine.device),
                                 wp.array([[g.vx.n, g.vy.n]] * 2, dtype=wp.vec2i, device=engine.device))


def test_scatter_over_boxes_of_several_vehicles(device):
    """The box form of the scatter launch (what CUDA runs), here on every device: two vehicles'
    boxes in one launch of more threads than they need give each vehicle's own step."""
    grid = Grid(Axis(-2, 30, 2, "x"), Axis(-3, 3, 1, "y"), Axis(20, 26, 0.5, "vx"), Axis(-1, 1, 0.25, "vy"))
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)
    wp = engine.wp
    rng = np.random.default_rng(13)
    n, n_u = grid.size, engine.inputs.size
    p = np.zeros((2, 2, n), dtype=np.float32)
    boxes, q_rows = [], []
    for b, state in enumerate(([0.3, 0.2, 22.2, 0.1], [1.1, -0.4, 24.6, -0.3])):
        p[b, 0] = Initial(state=state).distribution(grid, "split").ravel()
        boxes.append(engine.boxes(p[b, 0].reshape(grid.shape), np.ones((1, n_u)))[0])
        q_rows.append(random_cases.random_model(rng, 1, 3).box_probabilities(engine.inputs, device).numpy())
    q = wp.array(np.stack(q_rows), dtype=wp.float32, device=device)           # (2, 1, n_u)
    z = wp.zeros((2, 1, grid.vx.n * grid.vy.n), dtype=wp.float32, device=device)
    for b in range(2):
        engine.normalisers(q[b], z[b])
    pw = wp.array(p, dtype=wp.float32, device=device)
    acc = wp.zeros((2, 2, 256), dtype=wp.float64, device=device)
    S = lattice.Sources()
    lo, size = zip(*(box_args(wp, box) for box in boxes))
    S.lo, S.n = wp.array(lo, dtype=wp.vec4i, device=device), wp.array(size, dtype=wp.vec4i, device=device)
    counts = [support.box_size(box) for box in boxes]
    S.offsets = wp.array([0, counts[0], counts[0] + counts[1]], dtype=wp.int32, device=device)
    S.listed, S.list = 0, wp.zeros(1, dtype=wp.int32, device=device)
    no_rows = wp.zeros((1, 1), dtype=wp.int32, device=device)
    S.sheared, S.x_start, S.y_start = 0, no_rows, no_rows
    wp.launch(step_kernels.scatter, dim=(sum(counts) + 37, n_u), device=device,
              inputs=[engine.lattice, pw, q, z, acc, acc, 0, S, two_vehicles(engine), acc])
    for b in range(2):
        expected, _, _, _ = engine.run(q[b], p[b, 0].reshape(grid.shape), "scatter")
        np.testing.assert_allclose(pw.numpy()[b, 1], expected.numpy()[1], atol=1e-7)


def test_start_below_the_lowest_velocity_cell(device):
    """vx within half a cell below the axis: both split shares clamp onto the edge cell, whose mass
    must be their sum (the initial cells are merged, not written twice)."""
    grid = Grid(Axis(-2, 40, 2, "x"), Axis(-4, 4, 1, "y"), Axis(20, 28, 0.4, "vx"), Axis(-1.5, 1.5, 0.2, "vy"))
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)
    model = random_cases.random_model(np.random.default_rng(14), 3, 3)
    state = [0.5, 0.3, 19.9, 0.05]
    plan = np.array([[8.0, 0.5], [16.0, 0.5], [24.0, 0.5]])
    expected = propagate(model, Initial(state=state), plan, engine=engine).collision_step
    assert expected.max() > 0.05
    for form in forms(device):
        got = RealtimeFRS(engine, steps=3, form=LaunchForm.default(device, 1, **form))(model, state, plan)
        np.testing.assert_allclose(got, expected, atol=2e-6)


@pytest.mark.parametrize("case", range(12))
def test_every_form_matches_reference(device, case):
    """Each real-time form (the factored step's two gathers, alone and after scattered first
    moves, the scatter over sheared regions and over the states with mass) against the float64
    reference on random grids, where velocities land between cells, both mappings, constraints
    on and off."""
    rng = np.random.default_rng(3000 + case)
    problem, (p_ref, _, _, _) = random_cases.draw(rng, mapping=["split", "nearest"][case % 2],
                                                  constrained=case % 4 < 2, initial="state")
    engine = Engine(problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, device)
    steps, modes = problem.model.weights.shape
    pk_ref, _ = reference.collision(problem.grid, p_ref, Vehicle(), Vehicle(), problem.ego_positions)
    for form in forms(device):
        realtime = RealtimeFRS(engine, steps=steps, modes=modes, form=LaunchForm.default(device, 1, **form))
        got = realtime(problem.model, problem.initial.state, problem.ego_positions)
        p = realtime.distributions()[0]  # a first call: p holds nothing outside this call's regions
        np.testing.assert_allclose(p, p_ref, atol=2e-6)
        assert np.linalg.norm(p[1:] - p_ref[1:]) < 1e-5 * np.linalg.norm(p_ref[1:])
        np.testing.assert_allclose(got, pk_ref, atol=2e-6)


def test_moves_may_alternate_between_kernels():
    """The CPU's per-move choice may switch kernels from one move to the next: any pattern of
    factored and scatter moves gives the float64 reference."""
    rng = np.random.default_rng(6000)
    problem, (p_ref, _, _, _) = random_cases.draw(rng, mapping="split", initial="state")
    while len(p_ref) < 4:
        problem, (p_ref, _, _, _) = random_cases.draw(rng, mapping="split", initial="state")
    engine = Engine(problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, "cpu")
    steps, modes = problem.model.weights.shape
    for pattern in ((True, False, True), (False, True, False)):
        realtime = RealtimeFRS(engine, steps=steps, modes=modes,
                               form=LaunchForm.default("cpu", kernel="auto", schedule=pattern))
        realtime(problem.model, problem.initial.state, problem.ego_positions)
        np.testing.assert_allclose(realtime.distributions()[0], p_ref, atol=2e-6)


def test_branchless_step_where_a_velocity_cell_admits_almost_nothing():
    """A lane-changing car of US-101 (vy 0.79 m/s) under the shipped weights' mixture, whose narrow
    lateral mode (std 0.024 m/s^2) leaves velocity cells whose admissible inputs sum to a denormal
    float32: a reciprocal of that overflowed, and the GPU form multiplied the infinite shares by the
    zero mass of those cells (NaN from step 2 on, P_k lost). Both forms must agree with the engine."""
    model = PredictedModel(
        weights=[[0.002, 0.998, 0.0]] * 5,
        mean=[[[-1.508, 0.052], [-1.464, 0.265], [-1.432, -0.045]], [[-0.7, -0.041], [-0.646, 0.259], [-0.581, -0.633]],
              [[0.426, -0.091], [0.623, -0.011], [0.236, -0.806]], [[0.704, -0.054], [1.056, -0.233], [-0.286, -0.724]],
              [[0.76, -0.153], [1.033, -0.34], [-0.445, -0.499]]],
        std=[[[0.613, 0.173], [0.381, 0.101], [0.518, 0.222]], [[0.591, 0.088], [0.381, 0.024], [0.266, 0.083]],
             [[1.819, 0.376], [1.365, 0.059], [1.394, 1.591]], [[2.587, 0.359], [2.115, 0.094], [1.758, 0.744]],
             [[1.323, 0.138], [1.522, 0.092], [1.15, 0.215]]],
        rho=[[-0.292, -0.301, -0.375], [-0.239, -0.343, -0.317], [-0.41, -0.375, -0.322], [-0.461, -0.384, -0.163],
             [-0.535, -0.359, -0.177]])
    state = [0.0, 0.0, 18.135, 0.79]
    ego = [[-0.089, 2.541], [8.018, 2.541], [16.125, 2.541], [24.233, 2.541], [32.34, 2.541]]
    engine = Engine(Grid.moving_wide(), Inputs.paper(), Constraints(), 0.4, "split", "cpu")
    exact = propagate(model, Initial(state=state), ego, engine=engine)
    assert exact.collision_step[4] > 0.5  # the case keeps its mass: the lost P_k were large
    for branchless in (False, True):
        form = LaunchForm.default("cpu", kernel="factored", branchless=branchless)
        realtime = RealtimeFRS(engine, steps=5, form=form)
        np.testing.assert_allclose(realtime.assess([model], [state], [ego])[0], exact.collision_step, atol=2e-6)
        assert np.isfinite(realtime.distributions()).all()


@pytest.mark.parametrize("case", range(6))
def test_branchless_kernels_on_the_cpu(case):
    """The GPU form of the factored step (loads masked rather than skipped), with runs of 1 to 4
    cells per thread, run on the CPU so that every CI run checks it against the float64
    reference."""
    rng = np.random.default_rng(7000 + case)
    problem, (p_ref, _, _, _) = random_cases.draw(rng, mapping=["split", "nearest"][case % 2],
                                                  constrained=case % 4 < 2, initial="state")
    engine = Engine(problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, "cpu")
    steps, modes = problem.model.weights.shape
    run = (1, 2, 4)[case % 3]
    realtime = RealtimeFRS(engine, steps=steps, modes=modes,
                           form=LaunchForm.default("cpu", kernel="factored", run=run, branchless=True))
    got = realtime(problem.model, problem.initial.state, problem.ego_positions)
    pk_ref, _ = reference.collision(problem.grid, p_ref, Vehicle(), Vehicle(), problem.ego_positions)
    np.testing.assert_allclose(realtime.distributions()[0], p_ref, atol=2e-6)
    np.testing.assert_allclose(got, pk_ref, atol=2e-6)


def test_a_negative_count_of_scattered_moves_is_refused():
    with pytest.raises(InputError, match="scatter_moves"):
        LaunchForm.default("cpu", kernel="factored", scatter_moves=-1)


def test_a_batch_beyond_32_bit_indexing_is_refused():
    """The step kernels index p and h in 32 bits: a batch that would overflow them is an input
    error (before anything is allocated), not a wrong answer."""
    engine = Engine(Grid.paper(), Inputs.paper(), Constraints(), 0.4, "split", "cpu")
    with pytest.raises(InputError, match="at most 238 a call"):
        RealtimeFRS(engine, steps=5, batch=239)


@pytest.mark.parametrize("make", ["RealtimeFRS", "RealtimeMarkov"])
def test_a_batch_beyond_memory_is_refused_before_allocating(make, monkeypatch):
    """With 8 MiB said to be free, a batch whose buffers need more is one InputError naming batch
    and both sizes, raised before any buffer exists; a single vehicle still fits."""
    import warpfrs.engine
    from warpfrs.realtime import RealtimeMarkov

    monkeypatch.setattr(warpfrs.engine, "available_memory", lambda device: 8 << 20)
    cls = {"RealtimeFRS": RealtimeFRS, "RealtimeMarkov": RealtimeMarkov}[make]
    grid = Grid(Axis(0, 30, 2, "x"), Axis(-2, 2, 1, "y"), Axis(20, 30, 0.5, "vx"), Axis(-1, 1, 0.5, "vy"))
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", "cpu")
    cls(engine, steps=3)
    with pytest.raises(InputError, match=r"batch: a batch of 4000 vehicles x 3 steps needs .* GiB of memory on cpu"):
        cls(engine, steps=3, batch=4000)


@pytest.mark.parametrize("bad, match", [
    ({"count": 3}, "takes 1 to 2 a call"),
    ({"plan": np.zeros((3, 2))}, "ego.positions: expected shape 2 x 2"),
    ({"plan": np.zeros((2, 2)).T.reshape(-1)}, "ego.positions: expected shape 2 x 2"),
    ({"plan": np.array([[1.0, np.nan], [2.0, 0.0]])}, "ego.positions: contains NaN"),
    ({"plan": np.array([[1.0, np.inf], [2.0, 0.0]])}, "ego.positions: contains NaN"),
    ({"state": [0.0, 0.0, 28.0]}, "states: expected shape"),
    ({"modes": 2}, r"models\[0\]: expected a PredictedModel of 2 steps x 3"),
])
def test_bad_calls_are_input_errors(bad, match):
    """A call that does not fit the object, or whose plan is not K finite rows of two, is refused
    with the argument named (never reshaped, never scored as no risk)."""
    engine = Engine(Grid.paper(), Inputs.paper(), Constraints(), 0.4, "split", "cpu")
    realtime = RealtimeFRS(engine, steps=2, batch=2)
    model = random_cases.random_model(np.random.default_rng(1), 2, bad.get("modes", 3))
    count = bad.get("count", 1)
    plan = bad.get("plan", np.zeros((2, 2)))
    with pytest.raises(InputError, match=match):
        realtime.assess([model] * count, [bad.get("state", [0.0, 0.0, 28.0, 0.0])] * count, [plan] * count)


@pytest.mark.parametrize("key", ["steps", "batch", "modes"])
def test_empty_sizes_are_refused_at_construction(key):
    engine = Engine(Grid.paper(), Inputs.paper(), Constraints(), 0.4, "split", "cpu")
    with pytest.raises(InputError, match=key):
        RealtimeFRS(engine, **{"steps": 2, key: 0})


@pytest.mark.parametrize("collision", ["product", "first_hit"])
def test_boxes_per_vehicle_and_marginals(device, form, collision):
    """A batch whose vehicles have boxes of their own (a car and a truck) scores each with its own
    box, and `marginals` gives the engine's position marginals of the same call."""
    grid = Grid(Axis(-2, 56, 2, "x"), Axis(-4, 4, 1, "y"), Axis(20, 32, 0.4, "vx"), Axis(-1.5, 1.5, 0.2, "vy"))
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)
    rng = np.random.default_rng(14)
    models = [random_cases.random_model(rng, 3, 3) for _ in range(2)]
    states = [[0.4, 0.1, 24.4, 0.2], [1.0, -0.3, 26.0, -0.1]]
    plans = [np.stack([8.0 + 9.0 * np.arange(1, 4) + rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3)], axis=1)
             for _ in range(2)]
    boxes = [Vehicle(4.5, 1.9), Vehicle(15.0, 2.5)]
    realtime = RealtimeFRS(engine, steps=3, batch=2, collision=collision, form=LaunchForm.default(device, 2, **form))
    got = realtime.assess(models, states, plans, vehicles=boxes)
    frs = realtime.marginals()
    for b in range(2):
        expected = propagate(models[b], Initial(state=states[b]), plans[b], engine=engine, vehicle=boxes[b],
                             collision=collision)
        np.testing.assert_allclose(got[b], expected.collision_step, atol=2e-6)
        np.testing.assert_allclose(frs[b], expected.position, atol=2e-6)
    as_car = propagate(models[1], Initial(state=states[1]), plans[1], engine=engine, collision=collision)
    assert np.abs(got[1] - as_car.collision_step).max() > 1e-3  # the truck's own box changes the answer


def test_a_non_finite_result_is_withheld():
    p = np.array([[0.1, 0.2], [0.0, 0.3]])
    assert finite(p) is p
    with pytest.raises(FloatingPointError, match="1 non-finite"):
        finite(np.array([[0.1, np.nan]]))
