"""The batched real-time path of the Markov baseline (`RealtimeMarkov`) gives the engine's answer
and the float64 joint-chain reference's: random small grids, both mappings, constraints on and
off, random gamma and priorities, batches of vehicles with their own states, starts and plans,
repeated calls, both collision modes, velocity cells that cannot move, per-vehicle boxes."""
import numpy as np
import pytest
import random_cases
import reference
from test_first_hit import plan_on_the_mass
from test_markov import random_markov

from warpfrs.collision import Vehicle, half_extents
from warpfrs.constraints import Constraints
from warpfrs.engine import Engine
from warpfrs.errors import InputError
from warpfrs.frs import propagate
from warpfrs.grid import Axis, Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.models import MarkovModel
from warpfrs.realtime import RealtimeMarkov

ATOL = 3e-6
MODES = ("product", "first_hit")


def chain(problem, model, state, plan=None, vehicle=None):
    """The float64 reference of one vehicle: (state marginal (K + 1, N), cumulative hit), absorbing
    against `plan` when given (first_hit)."""
    p0 = Initial(state=state).distribution(problem.grid, problem.mapping)
    absorb = None if plan is None else (plan, half_extents(vehicle or Vehicle(), Vehicle()))
    p, _, _, _, hit = reference.markov_propagate(
        problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, p0,
        model.initial_input(problem.inputs), model.priorities(problem.inputs), model.gamma, problem.model.steps,
        absorb=absorb)
    return p, hit


def draw_vehicle(rng, problem, model):
    """A known state and a measured acceleration whose chain keeps mass on the grid and stays clear
    of float32 rounding at the jumps of the transitions, with a plan near its mass; and the chain
    (product mode)."""
    g = problem.grid
    args = (problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping)
    for _ in range(50):
        state = [rng.uniform(g.x.lo, g.x.lo + (g.x.hi - g.x.lo) / 3), rng.uniform(g.y.lo, g.y.hi),
                 rng.uniform(g.vx.lo, g.vx.hi), rng.uniform(g.vy.lo, g.vy.hi)]
        accel = [rng.uniform(problem.inputs.ax.lo - 1, problem.inputs.ax.hi + 1),
                 rng.uniform(problem.inputs.ay.lo, problem.inputs.ay.hi)]
        start = MarkovModel(accel=accel, gamma=model.gamma, priority=model.priority)
        p, _ = chain(problem, start, state)
        if p[-1].sum() > 0.2 and min(reference.discontinuity_margin(*args, p_k) for p_k in p[:-1]) > 2e-5:
            return state, accel, plan_on_the_mass(rng, problem, p), p
    raise AssertionError("could not draw a well-posed vehicle")


def position(problem, p) -> np.ndarray:
    """(K + 1, nx, ny) marginals of a reference chain."""
    return p.reshape((len(p),) + problem.grid.shape).sum(axis=(3, 4))


def engine_of(problem, device):
    return Engine(problem.grid, problem.inputs, problem.constraints, problem.dt, problem.mapping, device)


@pytest.mark.parametrize("case", range(8))
def test_batch_matches_reference_and_engine(device, case):
    """Three vehicles of one call, each in both collision modes, against the float64 chain and the
    engine's Markov model; the marginals too."""
    rng = np.random.default_rng(12000 + case)
    problem, _ = random_cases.draw(rng, mapping=["split", "nearest"][case % 2], constrained=case % 4 < 2,
                                   initial="state")
    model = random_markov(rng, problem.inputs)
    vehicles = [draw_vehicle(rng, problem, model) for _ in range(3)]
    engine = engine_of(problem, device)
    K = problem.model.steps
    for collision in MODES:
        realtime = RealtimeMarkov(engine, K, batch=3, gamma=model.gamma, priority=model.priority, collision=collision)
        got = realtime.assess([v[1] for v in vehicles], [v[0] for v in vehicles], [v[2] for v in vehicles])
        frs = realtime.marginals()
        assert got.shape == (3, K) and frs.shape == (3, K + 1) + problem.grid.shape[:2]
        for b, (state, accel, plan, p) in enumerate(vehicles):
            start = MarkovModel(accel=accel, gamma=model.gamma, priority=model.priority)
            if collision == "first_hit":
                p, hit = chain(problem, start, state, plan)
                expected = np.diff(hit)
            else:
                expected, _ = reference.collision(problem.grid, p, Vehicle(), Vehicle(), plan)
            np.testing.assert_allclose(got[b], expected, atol=ATOL, err_msg=f"{collision} vehicle {b}")
            np.testing.assert_allclose(frs[b], position(problem, p), atol=ATOL)
            result = propagate(start, Initial(state=state), plan, steps=K, engine=engine, collision=collision)
            np.testing.assert_allclose(got[b], result.collision_step, atol=ATOL)
        assert np.abs(got).max() > 1e-3, "the plans should overlap some mass"


@pytest.mark.parametrize("collision", MODES)
def test_repeated_calls_with_new_inputs(device, collision):
    """One object over calls with new starts, states and plans: a state repeats (its staged regions
    reused), moves, comes back; fewer vehicles than the batch; regions that outgrow the launch
    sizes of the first call (the store and the graph are resized)."""
    grid = Grid(Axis(-2, 40, 2, "x"), Axis(-3, 3, 1, "y"), Axis(20, 30, 0.4, "vx"), Axis(-1.3, 1.3, 0.2, "vy"))
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)
    realtime = RealtimeMarkov(engine, 3, batch=3, collision=collision)
    rng = np.random.default_rng(21)
    slow = [0.0, 0.0, 20.4, 0.1]  # near the bottom of the vx axis: a region smaller than a mid-speed one
    sizes = []
    for call in range(5):
        count = [1, 3, 2, 3, 1][call]
        states = [slow if call in (0, 1, 4) and b == 0 else
                  [rng.uniform(0, 1), rng.uniform(-0.5, 0.5), rng.uniform(22, 28), rng.uniform(-0.5, 0.5)]
                  for b in range(count)]
        accels = [[rng.uniform(-3, 2), rng.uniform(-1, 1)] for _ in range(count)]
        plans = [np.stack([s[0] + 0.4 * s[2] * np.arange(1, 4) + rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3)], axis=1)
                 for s in states]  # near each vehicle's own path
        got = realtime.assess(accels, states, plans)
        sizes.append(realtime.region_sizes()[:count].sum())
        for b in range(count):
            result = propagate(MarkovModel(accel=accels[b]), Initial(state=states[b]), plans[b], steps=3,
                               engine=engine, collision=collision)
            np.testing.assert_allclose(got[b], result.collision_step, atol=ATOL, err_msg=f"call {call}")
        assert np.abs(got).max() > 1e-3
    assert max(sizes) > 2 * sizes[0]  # the later calls outgrew the first one's launch sizes


def test_cells_that_cannot_move(device):
    """Priorities that leave only accelerating inputs: at the top of the vx axis nothing admissible
    has priority, so the mass that gets there stays (and, in the first-hit mode, may be absorbed
    there). The regions allow for it from the start."""
    grid = Grid(Axis(0, 16, 1, "x"), Axis(-1, 1, 1, "y"), Axis(4, 6, 0.5, "vx"), Axis(-0.2, 0.2, 0.2, "vy"))
    inputs = Inputs(Axis(-1, 1, 1, "ax"), Axis(-0.5, 0.5, 0.5, "ay"))
    priority = {"ax": [0.0, 0.0, 1.0], "ay": [0.3, 1.0, 0.3]}
    engine = Engine(grid, inputs, Constraints.none(), 0.5, "split", device)
    states = [[1.0, 0.0, 5.5, 0.0], [2.0, 0.3, 5.0, 0.1]]
    plans = [np.array([[12.0, 0.0], [4.0, 0.0], [4.0, 0.0], [12.0, 0.0]]),  # on the stuck mass at steps 2, 3
             np.array([[20.0, 0.0], [20.0, 0.0], [7.0, 0.0], [7.0, 0.0]])]
    for collision in MODES:
        realtime = RealtimeMarkov(engine, 4, batch=2, priority=priority, collision=collision)
        got = realtime.assess([[1.0, 0.0], [0.0, 0.0]], states, plans)
        frs = realtime.marginals()
        for b in range(2):
            model = MarkovModel(accel=[[1.0, 0.0], [0.0, 0.0]][b], priority=priority)
            result = propagate(model, Initial(state=states[b]), plans[b], steps=4, engine=engine, collision=collision)
            assert result.stuck[1:].max() > 0.5 and result.collision_step.max() > 0.5  # that mass is scored
            np.testing.assert_allclose(got[b], result.collision_step, atol=ATOL)
            np.testing.assert_allclose(frs[b], result.position, atol=ATOL)


def test_boxes_per_vehicle(device):
    """A car and a truck in one call: each scored with its own box."""
    grid = Grid(Axis(-2, 40, 2, "x"), Axis(-3, 3, 1, "y"), Axis(20, 30, 0.4, "vx"), Axis(-1.3, 1.3, 0.2, "vy"))
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)
    states = [[0.4, 0.1, 24.4, 0.1], [1.0, -0.3, 26.0, -0.1]]
    plans = [np.array([[14.0, 2.5], [24.0, 2.5], [33.0, 2.0]])] * 2
    boxes = [Vehicle(4.5, 1.9), Vehicle(15.0, 2.5)]
    for collision in MODES:
        realtime = RealtimeMarkov(engine, 3, batch=2, collision=collision)
        got = realtime.assess([[0.0, 0.0]] * 2, states, plans, vehicles=boxes)
        for b in range(2):
            result = propagate(MarkovModel(accel=(0.0, 0.0)), Initial(state=states[b]), plans[b], steps=3,
                               engine=engine, vehicle=boxes[b], collision=collision)
            np.testing.assert_allclose(got[b], result.collision_step, atol=ATOL)
        as_car = realtime.assess([[0.0, 0.0]], states[1:], plans[1:])[0]
        assert np.abs(got[1] - as_car).max() > 1e-3  # the truck's own box changes the answer


def test_one_vehicle_on_the_paper_grid(device):
    grid, inputs = Grid.paper(), Inputs.paper()
    engine = Engine(grid, inputs, Constraints(), 0.4, "split", device)
    state, plan = [0.0, 0.0, 28.0, 0.1], np.array([[-8.0 + 31.0 * 0.4 * k, 3.75] for k in range(1, 6)])
    realtime = RealtimeMarkov(engine, 5)
    got = realtime((0.0, 0.0), state, plan)
    result = propagate(MarkovModel(accel=(0.0, 0.0)), Initial(state=state), plan, steps=5, engine=engine)
    np.testing.assert_allclose(got, result.collision_step, atol=ATOL)
    np.testing.assert_allclose(realtime.marginals()[0], result.position, atol=ATOL)
    assert got[-1] > 0.01
    assert realtime.region_sizes()[0].tolist() == [1, 594, 7140, 32550, 77922, 115128]


@pytest.mark.parametrize("bad,match", [
    ({"count": 3}, "states: 3 vehicles given; this RealtimeMarkov takes 1 to 2"),
    ({"accel": [0.0]}, "accels: expected shape"),
    ({"accel": [0.0, np.nan]}, "accels: contains NaN"),
    ({"state": [0.0, 0.0, 28.0]}, "states: expected shape"),
    ({"state": [0.0, 0.0, 45.0, 0.0]}, "initial.state: vx"),
    ({"plan": np.zeros((3, 2))}, "ego.positions: expected shape 2 x 2"),
    ({"plan": np.array([[1.0, np.inf], [2.0, 0.0]])}, "ego.positions: contains NaN"),
    ({"vehicles": ["car"]}, "vehicles: expected 1 Vehicle boxes"),
])
def test_bad_calls_are_input_errors(bad, match):
    engine = Engine(Grid.paper(), Inputs.paper(), Constraints(), 0.4, "split", "cpu")
    realtime = RealtimeMarkov(engine, 2, batch=2)
    count = bad.get("count", 1)
    with pytest.raises(InputError, match=match):
        realtime.assess([bad.get("accel", [0.0, 0.0])] * count, [bad.get("state", [0.0, 0.0, 28.0, 0.0])] * count,
                        [bad.get("plan", np.zeros((2, 2)))] * count, vehicles=bad.get("vehicles"))


@pytest.mark.parametrize("kwargs,key", [({"steps": 0}, "steps"), ({"batch": 0}, "batch"), ({"gamma": 0}, "gamma"),
                                        ({"priority": {"ax": [1.0] * 9, "ay": [1.0]}}, "model.priority.ay"),
                                        ({"collision": "union"}, "collision")])
def test_bad_objects_are_refused_at_construction(kwargs, key):
    engine = Engine(Grid.paper(), Inputs.paper(), Constraints(), 0.4, "split", "cpu")
    with pytest.raises(InputError, match=key):
        RealtimeMarkov(engine, **{"steps": 2, **kwargs})
