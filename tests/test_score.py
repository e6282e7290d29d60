"""Plan scoring: `score` of G candidates against the FRS of V vehicles left on the device equals
`assess` with each candidate as the ego plan, on both real-time paths and both frames; the
summed-area query equals a float64 NumPy sum over the overlapping cells."""
import numpy as np
import pytest
import random_cases

from warpfrs import Axis, Constraints, Engine, Grid, Inputs, Vehicle
from warpfrs.errors import InputError
from warpfrs.realtime import RealtimeFRS, RealtimeMarkov
from warpfrs.realtime.score import Scorer

K, V, G = 3, 3, 4


def engine_on(device: str, frame: str) -> Engine:
    grid = Grid(Axis(-6, 30, 1, "x"), Axis(-3, 3, 0.5, "y"), Axis(20, 30, 0.4, "vx"), Axis(-1, 1, 0.2, "vy"), frame)
    return Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)


def scene(rng):
    """V vehicles at random road positions and speeds, G candidates near them (road frame)."""
    states = [[0.0, 0.0, rng.uniform(22, 28), rng.uniform(-0.5, 0.5)] for _ in range(V)]
    origins = rng.uniform(-3, 3, (V, 2))
    candidates = np.stack([np.stack([rng.uniform(0, 30, K), rng.uniform(-2, 2, K)], axis=1) for _ in range(G)])
    return states, origins, candidates


@pytest.mark.parametrize("frame", ["road", "moving"])
@pytest.mark.parametrize("path", ["predicted", "markov"])
def test_score_equals_assess_for_every_candidate(device, frame, path, rng):
    engine = engine_on(device, frame)
    states, origins, candidates = scene(rng)
    boxes = [Vehicle(4.5, 1.9), Vehicle(12.0, 2.5), Vehicle()]
    wide = Vehicle(7.0, 3.0)
    if path == "predicted":
        inputs = [random_cases.random_model(rng, K, 3) for _ in range(V)]
        make = lambda ego: RealtimeFRS(engine, K, batch=V + 1, ego=ego)  # noqa: E731
    else:
        inputs = [tuple(a) for a in rng.uniform(-1, 1, (V, 2))]
        make = lambda ego: RealtimeMarkov(engine, K, batch=V + 1, ego=ego)  # noqa: E731
    realtime, as_wide = make(None), make(wide)
    realtime.assess(inputs, states, [candidates[0] - o for o in origins], vehicles=boxes)
    one = realtime.score(candidates[:1], origins)  # then room grown for all G
    got = realtime.score(candidates, origins)
    np.testing.assert_array_equal(one, got[:1])
    footprint = realtime.score(candidates, origins, ego=wide)
    spread = realtime.score(candidates, origins, ego_spread=(1.5, 0.5))
    p_col = realtime.score(candidates, origins, reduce="vehicles")
    risk = realtime.score(candidates, origins, reduce="plans")
    for g in range(G):
        plans = [candidates[g] - o for o in origins]
        np.testing.assert_allclose(got[g], realtime.assess(inputs, states, plans, vehicles=boxes), atol=1e-6)
        np.testing.assert_allclose(footprint[g], as_wide.assess(inputs, states, plans, vehicles=boxes), atol=1e-6)
    assert got.shape == (G, V, K) and got.max() > 0.05  # the candidates meet real mass
    # the bound set +-(1.5, 0.5) m widens the box as an ego 3 m longer and 1 m wider does: never less
    np.testing.assert_allclose(spread, footprint, atol=1e-6)
    assert np.all(spread >= got - 1e-7) and spread.sum() > got.sum()
    np.testing.assert_allclose(p_col, 1 - np.prod(1 - got, axis=2), atol=1e-12)
    # a new call's vehicles (the same in reverse order) are scored on their own tables
    realtime.assess(inputs[::-1], states[::-1], [candidates[0] - o for o in origins[::-1]], vehicles=boxes[::-1])
    np.testing.assert_allclose(realtime.score(candidates, origins[::-1]), got[:, ::-1], atol=1e-6)
    np.testing.assert_allclose(risk, 1 - np.prod(1 - p_col, axis=1), atol=1e-12)


@pytest.mark.parametrize("frame", ["road", "moving"])
@pytest.mark.parametrize("path", ["predicted", "markov"])
def test_pairs_equal_assess_with_each_plan_and_ego(device, frame, path, rng):
    """The pairs form: candidate g against vehicle against[g] only, with an ego box of its own,
    equals `assess` of that vehicle with that plan and that ego."""
    engine = engine_on(device, frame)
    states, origins, candidates = scene(rng)
    boxes = [Vehicle(4.5, 1.9), Vehicle(12.0, 2.5), Vehicle()]
    egos = [Vehicle(*rng.uniform((3.5, 1.6), (9.0, 2.8))) for _ in range(G)]
    against = rng.integers(0, V, G)
    t = engine.dt * np.arange(1, K + 1)[:, None]
    candidates = np.stack([origins[v] + np.array(states[v][2:]) * t + rng.normal(0, 1.0, (K, 2)) for v in against])
    if path == "predicted":
        inputs = [random_cases.random_model(rng, K, 3) for _ in range(V)]
        make = lambda ego: RealtimeFRS(engine, K, batch=V, ego=ego)  # noqa: E731
    else:
        inputs = [tuple(a) for a in rng.uniform(-1, 1, (V, 2))]
        make = lambda ego: RealtimeMarkov(engine, K, batch=V, ego=ego)  # noqa: E731
    realtime = make(None)
    realtime.assess(inputs, states, [candidates[0] - o for o in origins], vehicles=boxes)
    got = realtime.score(candidates, origins, ego=egos, against=against)
    assert got.shape == (G, K) and got.max() > 0.2
    every = realtime.score(candidates, origins, ego=egos[0])
    np.testing.assert_allclose(realtime.score(candidates, origins, ego=egos[0], against=against),
                               every[np.arange(G), against],
                               atol=1e-12)
    for g in range(G):
        v = against[g]
        alone = make(egos[g]).assess([inputs[v]], [states[v]], [candidates[g] - origins[v]], vehicles=[boxes[v]])
        np.testing.assert_allclose(got[g], alone[0], atol=1e-6)
    with pytest.raises(InputError, match="against: expected 4 vehicle numbers"):
        realtime.score(candidates, origins, against=against + V)
    with pytest.raises(InputError, match="one per candidate"):
        realtime.score(candidates, origins, ego=egos[:2], against=against)
    with pytest.raises(InputError, match="reduce: the pairs form"):
        realtime.score(candidates, origins, against=against, reduce="vehicles")


def test_summed_area_query_matches_numpy(device, rng):
    """The four-corner query over random marginals, frames and boxes against a float64 sum over
    the cells whose centre lies strictly within the summed half extents."""
    engine = engine_on(device, "road")
    g, wp = engine.grid, engine.wp
    marginal = rng.random((V + 1, K + 1, g.x.n, g.y.n)) * (rng.random((V + 1, K + 1, g.x.n, g.y.n)) < 0.3)
    marginal = marginal.astype(np.float32)
    origins, drift = rng.uniform(-3, 3, (V, 2)), rng.uniform(-1, 1, (V, 2))
    half = rng.uniform(0.5, 6.0, (V, 2))
    candidates = np.stack([np.stack([rng.uniform(-8, 32, K), rng.uniform(-4, 4, K)], axis=1) for _ in range(9)])
    device_marginal = wp.array(marginal.reshape(V + 1, K + 1, -1), dtype=wp.float32, device=device)
    scorer = Scorer(engine, V + 1, K)
    scorer.build(device_marginal, V)
    got = scorer.score(V, candidates, origins, drift, half, "steps")
    x = g.x.lo + g.x.step * np.arange(g.x.n)
    y = g.y.lo + g.y.step * np.arange(g.y.n)
    t = engine.dt * np.arange(1, K + 1)
    expected = np.zeros((len(candidates), V, K))
    for c in range(len(candidates)):
        for v in range(V):
            for k in range(K):
                e = candidates[c, k] - origins[v] - drift[v] * t[k]
                inside = (np.abs(x - e[0]) < half[v, 0])[:, None] & (np.abs(y - e[1]) < half[v, 1])[None, :]
                expected[c, v, k] = marginal[v, k + 1].astype(np.float64)[inside].sum()
    assert expected.max() > 1.0 and (expected == 0).any()  # boxes that hold much and boxes that hold nothing
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_first_hit_and_bad_calls_are_refused():
    engine = engine_on("cpu", "road")
    rng = np.random.default_rng(5)
    states, origins, candidates = scene(rng)
    model = random_cases.random_model(rng, K, 3)
    first_hit = RealtimeFRS(engine, K, batch=V, collision="first_hit")
    first_hit.assess([model] * V, states, [candidates[0]] * V)
    with pytest.raises(InputError, match="collision: score needs the product mode"):
        first_hit.score(candidates, origins)
    realtime = RealtimeFRS(engine, K, batch=V)
    with pytest.raises(InputError, match="no vehicles assessed yet"):
        realtime.score(candidates, origins)
    realtime.assess([model] * V, states, [candidates[0]] * V)
    with pytest.raises(InputError, match=r"candidates: expected shape \(plans, 3, 2\)"):
        realtime.score(candidates[:, :2], origins)
    with pytest.raises(InputError, match="origins"):
        realtime.score(candidates, origins[:2])
    with pytest.raises(InputError, match="ego_spread"):
        realtime.score(candidates, origins, ego_spread=(-0.1, 0.0))
    with pytest.raises(InputError, match="reduce"):
        realtime.score(candidates, origins, reduce="sum")


@pytest.mark.parametrize("collision", ["product", "first_hit"])
def test_approach_pairs_equal_one_assessment_per_pair(device, collision, rng):
    """`Approaches.assess_pairs`: pairs of many egos' plans and boxes against shared vehicles give
    each pair what an assessment of its vehicle with its plan and its ego box gives."""
    from types import SimpleNamespace

    from scenarios.approaches import Approaches

    engine = engine_on(device, "moving")
    states, origins, _ = scene(rng)
    models = [random_cases.random_model(rng, K, 3) for _ in range(V)]
    prediction = SimpleNamespace(**{name: np.stack([getattr(m, name) for m in models])
                                    for name in ("weights", "mean", "std", "rho")})
    accels = rng.uniform(-1, 1, (V, 2))
    boxes = [Vehicle(4.5, 1.9), Vehicle(12.0, 2.5), Vehicle()]
    egos = [Vehicle(4.0, 2.0), Vehicle(6.5, 2.4)]
    owner = np.array([2, 0, 0, 1, 2, 0])
    t = engine.dt * np.arange(1, K + 1)[:, None]
    plans = np.stack([np.array(states[v][2:]) * t + rng.normal(0, 1.0, (K, 2)) for v in owner])
    pair_egos = [egos[p % 2] for p in range(len(owner))]
    names = ("predicted", "markov_measured")
    approaches = Approaches(engine, names, collision, batch=2, steps=K)  # (calls of 2: the pairs span calls)
    got = approaches.assess_pairs(prediction, range(V), states, accels, boxes, owner, plans, pair_egos,
                                  keep_frs=True)
    alone = Approaches(engine, names, collision, batch=1, steps=K)
    for p, v in enumerate(owner):
        one = alone.with_ego(pair_egos[p]).assess(prediction, [v], [states[v]], [accels[v]], plans[p][None, None],
                                                  [boxes[v]], keep_frs=True)
        for name in names:
            np.testing.assert_allclose(got[name][0][p], one[name][0][0, 0], atol=1e-6)
            np.testing.assert_allclose(got[name][1][p], one[name][1][0], atol=1e-6)
    assert max(got[name][0].max() for name in names) > 0.2
    assert approaches.calls["predicted"] == (len(owner) if collision == "first_hit" else V)
