"""The online risk loop on a tiny grid, with a test double in place of the trained predictor."""
import numpy as np
import pytest
from fake_predictor import RecordingPredictor

from predictor.data.features import build_features
from scenarios import risk_loop
from scenarios.approaches import fitted, in_batches
from scenarios.cutin import CutIn
from warpfrs import Axis, Grid
from warpfrs.errors import BatchTooLarge

K = risk_loop.STEPS


@pytest.fixture(scope="module")
def engine():
    tiny = Grid(Axis(-2.0, 30.0, 2.0, "grid.x"), Axis(-4.0, 4.0, 1.0, "grid.y"),
                Axis(26.0, 30.0, 0.4, "grid.vx"), Axis(-1.4, 1.4, 0.2, "grid.vy"))
    return risk_loop.make_engine("cpu", tiny)


def test_assessment_times_and_plan():
    c = CutIn()
    times = risk_loop.assessment_times(c.crash_time())
    assert np.allclose(times, 0.2 * np.arange(24)) and times[-1] < c.crash_time()
    plan = risk_loop.ego_plan(c, 2.4)
    expect = c.ego(2.4 + 0.4 * np.arange(1, 6)).position - c.other(2.4).position
    assert plan.shape == (5, 2) and np.allclose(plan, expect)
    assert np.isclose(plan[0, 0], -(15.0 - 3.0 * 1.4) + 31.0 * 0.4)


def test_features_come_from_the_one_builder():
    c = CutIn()
    f = risk_loop.features(c, [0.0, 2.4])
    when = 2.4 + 0.2 * np.arange(-10, 1)
    o, e = c.other(when), c.ego(when)
    one = build_features(o.position, o.velocity, o.acceleration, e.position[None], c.bounds)
    for name, value in one.items():
        assert np.array_equal(f[name][1], value), name
    assert f["nbrs_mask"][1].sum() == 1 and f["can_left"].all() and not f["can_right"].any()


def test_loop_on_a_tiny_grid(engine):
    stub = RecordingPredictor()
    loop = risk_loop.RiskLoop(engine, stub, approaches=("predicted", "markov", "markov_measured"), keep_frs=True)
    r = loop.run(CutIn())
    assert len(stub.seen) == 1 and len(stub.seen[0]["hist"]) == len(r.times) == 24
    assert set(r.p_col) == {"predicted", "markov", "markov_measured"}
    for name, p in r.p_col.items():
        assert np.all((p >= 0) & (p <= 1 + 1e-6)), name
        assert np.allclose(p, 1 - np.prod(1 - r.p_step[name], axis=1))
        assert p[-1] > 0.5 and p[0] < 0.01, name        # far apart at t = 0, about to crash at 4.6 s
        assert r.t20(name) is not None and r.calls[name] == 24
        assert r.frs[name].shape == (24, K + 1, 17, 9)
        assert np.all(r.frs[name][:, 1:].sum(axis=(2, 3)) <= 1 + 1e-5)
    assert np.allclose(r.origin, CutIn().other(r.times).position)
    # the fast path without kept FRS gives the same P_col
    fast = risk_loop.RiskLoop(engine, RecordingPredictor(), approaches=("predicted",)).run(CutIn())
    assert np.allclose(fast.p_col["predicted"], r.p_col["predicted"], atol=1e-5)


def test_stop_above_skips_times_after_the_crossing(engine):
    loop = risk_loop.RiskLoop(engine, RecordingPredictor(), approaches=("predicted", "markov"), stop_above=True)
    r = loop.run(CutIn())
    for name, p in r.p_col.items():
        first = np.flatnonzero(p > risk_loop.THRESHOLD)[0]
        assert np.all(np.isnan(p[first + 1:])) and np.all(np.isfinite(p[:first + 1]))
        per_call = risk_loop.TIMES_PER_CALL  # the alarm's call assesses its later times too, then blanks them
        assert r.calls[name] == min(-(-(first + 1) // per_call) * per_call, len(p))


class _Limited:
    """A stand-in real-time path that refuses calls of more than `fit` vehicles, as a grid too large for
    the kernels' 32-bit indexing does, and answers each vehicle with its own state's first entry."""

    def __init__(self, batch: int, fit: int):
        self.batch, self.fit, self.calls = batch, fit, []

    def assess(self, firsts, states, plans, vehicles):
        self.calls.append(len(states))
        if len(states) > self.fit:
            raise BatchTooLarge("batch: too many occupied cells")
        self._last = np.array([[s[0]] * 2 for s in states])
        return self._last

    def marginals(self):
        return self._last[:, :, None] + 0.5


def test_a_call_too_large_for_the_kernels_is_split_until_it_fits():
    states = [[float(i), 0.0, 0.0, 0.0] for i in range(11)]
    limited = _Limited(batch=8, fit=3)
    parts = []
    p, frs = in_batches(limited, [None] * 11, states, [None] * 11, [None] * 11,
                        lambda part: parts.append(part) or limited.marginals())
    np.testing.assert_array_equal(p[:, 0], np.arange(11))  # every vehicle once, in order
    np.testing.assert_array_equal(np.concatenate(frs)[:, 0, 0], np.arange(11) + 0.5)  # each part's, after its call
    assert [(s.start, s.stop) for s in parts] == [(0, 2), (2, 4), (4, 6), (6, 8), (8, 11)]
    assert limited.calls == [8, 4, 2, 2, 4, 2, 2, 3]  # 8 -> 4 + 4 -> 2 + 2 each; the last 3 fit
    with pytest.raises(BatchTooLarge):
        in_batches(_Limited(batch=8, fit=0), [None], states[:1], [None], [None])


def test_a_batch_the_device_cannot_hold_is_built_smaller():
    sizes = []

    def build(batch):
        sizes.append(batch)
        if batch > 10:
            raise BatchTooLarge("batch: a batch of 64 vehicles x 5 steps needs 5 GiB of memory")
        return batch

    assert fitted(build, 64) == 8 and sizes == [64, 32, 16, 8]
    with pytest.raises(BatchTooLarge):
        fitted(lambda batch: build(100), 4)
