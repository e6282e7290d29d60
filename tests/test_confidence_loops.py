"""Confidence awareness in the loops: a belief fixed on scale 1 gives the loops' answers without it;
a belief over several scales is fed in time order from the recording (warm-up before a vehicle's
first assessment) and changes P_col."""
import numpy as np
import pytest
from fake_predictor import RecordingPredictor
from test_assess import GRID as EVENT_GRID

from predictor.confidence import Settings, Tracker
from predictor.data.samples import load_scenes
from scenarios import assess, beliefs, calibration, neighbours, risk_loop
from scenarios.cutin import CutIn
from scenarios.event_recording import write_event
from warpfrs import Axis, Grid
from warpfrs.cli import main

FIXTURE = "tests/fixtures/highd"
GRID = Grid(Axis(-2, 56, 2, "grid.x"), Axis(-4, 4, 1, "grid.y"), Axis(20, 32, 0.4, "grid.vx"),
            Axis(-1.5, 1.5, 0.25, "grid.vy"))
FIXED = Settings(scales=(1.0,), prior=(1.0,))
SPREAD = Settings(scales=(0.5, 1.0, 2.0), prior=(0.25, 0.5, 0.25), memory=2.0, weight=1.0)


def forecasts(scenes, engine, confidence):
    rows, drawn = calibration.draw(scenes, 6, 4, 3, 0.5, GRID)
    runner = calibration.make_runner(engine, ("predicted",), "product", confidence)
    return np.array(calibration.score_chunk(scenes, RecordingPredictor(), runner, rows, drawn,
                                            confidence)["forecast"]["predicted"])


def test_calibration_with_a_fixed_belief_is_the_calibration_without():
    scenes = load_scenes([FIXTURE])
    engine = risk_loop.make_engine("cpu", GRID)
    off = forecasts(scenes, engine, None)
    np.testing.assert_allclose(forecasts(scenes, engine, FIXED), off, atol=1e-6)
    assert np.abs(forecasts(scenes, engine, SPREAD) - off).max() > 1e-3


def test_warm_up_feeds_the_predictions_of_the_past_two_seconds():
    scenes = load_scenes([FIXTURE])
    rows, _ = calibration.draw(scenes, 6, 1, 3, 0.5, GRID)
    predictor = RecordingPredictor()
    tracker = Tracker(SPREAD)
    vehicles = rows[:, :3].tolist()
    beliefs.warm_up(tracker, scenes, predictor, range(len(rows)), vehicles)
    fed = 0
    for n, (s, k, i) in enumerate(vehicles):
        past = beliefs.past_times(scenes[s], i)
        times = [beliefs.state(scenes[s], k, j)[0] for j in past]
        t = beliefs.state(scenes[s], k, i)[0]
        assert len(past) == min(5, (i - 50) // 10) if i >= 60 else not past   # 2 s of history each
        assert np.allclose(t - np.array(times), 0.4 * np.arange(len(times), 0, -1))
        assert [p.time for p in tracker.pasts.get(n, [])] == pytest.approx(times)
        fed += len(times)
    assert fed > 0
    assert sum(len(s["hist"]) for s in predictor.seen) == fed   # one prediction per past time


@pytest.fixture(scope="module")
def cutin(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cutin")
    event = CutIn()
    ego = write_event(str(folder), event)
    return event, load_scenes([str(folder)]), ego, risk_loop.make_engine("cpu", EVENT_GRID)


def test_event_loop_and_assess_with_a_fixed_belief_are_the_loops_without(cutin):
    event, scenes, ego, engine = cutin
    selection = neighbours.select(scenes, str(ego))
    for confidence in (None, FIXED):
        loop = risk_loop.RiskLoop(engine, RecordingPredictor(), ("predicted",), confidence=confidence).run(event)
        found = assess.assess(selection, RecordingPredictor(), engine, ("predicted",), confidence=confidence)
        if confidence is None:
            base_loop, base_found = loop.p_col["predicted"], found.p_col["predicted"]
    np.testing.assert_allclose(loop.p_col["predicted"], base_loop, atol=1e-6)
    np.testing.assert_allclose(found.p_col["predicted"], base_found, atol=1e-6)
    assert loop.beliefs.shape == (len(loop.times), 1)


def test_event_loop_keeps_the_other_cars_belief_over_time(cutin):
    event, _, _, engine = cutin
    loop = risk_loop.RiskLoop(engine, RecordingPredictor(), ("predicted",), confidence=SPREAD).run(event)
    np.testing.assert_allclose(loop.beliefs[0], SPREAD.prior)        # nothing observed yet at the first time
    np.testing.assert_allclose(loop.beliefs.sum(1), 1.0)
    # the stub's mixture (sigma 0.3 m/s^2, means 0 or a fixed lateral push) against the scripted
    # cut-in: the belief moves away from the prior once the car's motion is observed
    assert np.abs(loop.beliefs[-1] - SPREAD.prior).max() > 0.05


@pytest.mark.parametrize("content, text", [(None, "--confidence NAME: expected on, off or a JSON file"),
                                           ('{"scales": [1.0, 2.0], "prior": [0.9, 0.9]}', "confidence prior"),
                                           ('{"scale": [1.0]}', "expected keys scales, prior, memory, weight")])
def test_a_bad_confidence_value_gives_one_line(content, text, tmp_path, capsys):
    path = tmp_path / "settings.json"
    if content is not None:
        path.write_text(content)
    value = str(path) if content is not None else "maybe"
    assert main(["calibrate", FIXTURE, "--confidence", value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text.replace("NAME", value) in err[0], err


def test_egos_assessed_together_keep_their_own_beliefs(cutin):
    """`assess_egos` of both cars at once, with confidence: each (ego, neighbour) keeps its own
    belief, so each ego's P_col is what its own assessment gives."""
    _, scenes, _, _ = cutin
    engine = risk_loop.make_engine("cpu")  # (the product's grid holds both cars' speeds)
    selections = [neighbours.select(scenes, str(t.id)) for t in scenes[0].tracks]
    together = assess.assess_egos(selections, RecordingPredictor(), engine, ("predicted",), confidence=SPREAD)
    for selection, found in zip(selections, together):
        alone = assess.assess(selection, RecordingPredictor(), engine, ("predicted",), confidence=SPREAD)
        assert len(found.rows) > 0 and found.p_col["predicted"].max() > 0.05
        np.testing.assert_allclose(found.p_col["predicted"], alone.p_col["predicted"], atol=1e-6)
