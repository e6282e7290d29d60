"""JSON records and the CLI's input errors of the event commands; the playback frames."""
import json

import numpy as np
import pytest
from fake_predictor import RecordingPredictor

from scenarios import risk_loop, sweep
from scenarios.cutin import CutIn
from warpfrs import Axis, Grid
from warpfrs.cli import main


@pytest.fixture(scope="module")
def pairs():
    tiny = Grid(Axis(-2.0, 30.0, 2.0, "grid.x"), Axis(-4.0, 4.0, 1.0, "grid.y"),
                Axis(26.0, 30.0, 0.4, "grid.vx"), Axis(-1.4, 1.4, 0.2, "grid.vy"))
    loop = risk_loop.RiskLoop(risk_loop.make_engine("cpu", tiny), RecordingPredictor(),
                              ("predicted", "markov", "markov_measured"), keep_frs=True)
    events = [CutIn(v_ego=31.0, v_diff=3.0), CutIn(v_ego=30.0, v_diff=4.0)]
    return [(e, loop.run(e)) for e in events]


def test_sweep_json(pairs, tmp_path):
    path = tmp_path / "sweep.json"
    sweep.write_json(str(path), sweep.sweep_record(pairs))
    record = json.loads(path.read_text())
    assert len(record["events"]) == 2
    for row, (event, result) in zip(record["events"], pairs):
        for key in ("v_ego", "v_diff", "crash_time", "t20_predicted", "t20_markov", "t20_markov_measured"):
            assert key in row
        assert row["v_ego"] == event.v_ego and abs(row["crash_time"] - event.crash_time()) < 1e-4
        assert row["t20_predicted"] == pytest.approx(result.t20("predicted"))
        assert row["lead"] == pytest.approx(row["t20_markov"] - row["t20_predicted"])
    leads = [r["lead"] for r in record["events"]]
    assert record["mean_lead"] == pytest.approx(np.mean(leads), abs=1e-3)
    assert "mean_lead_measured" in record


def test_event_json_has_series(pairs):
    event, result = pairs[0]
    row = json.loads(json.dumps(sweep.event_record(event, result, series=True)))
    assert len(row["times"]) == len(row["p_col"]["predicted"]) == 24
    assert np.allclose(row["p_col"]["markov"], result.p_col["markov"], atol=1e-6)


@pytest.mark.parametrize("argv", [["cutin", "--plot", "x.jpg"], ["cutin", "--v-diff", "-1"],
                                  ["cutin", "--json", "/no/such/folder/x.json"],
                                  ["rearend", "--sweep", "--gaps", "a,b"]])
def test_cli_input_errors(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warpfrs {argv[0]}:")


def test_event_checks_come_before_the_work(tmp_path, capsys):
    """An existing file as --render, or a speed the grid cannot hold, is one line naming the cause."""
    taken = tmp_path / "taken.mp4"
    taken.write_text("keep me")
    assert main(["cutin", "--device", "cpu", "--render", str(taken)]) == 2
    assert "--render " in capsys.readouterr().err and taken.read_text() == "keep me"
    assert main(["cutin", "--device", "cpu", "--v-ego", "50"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the other car drives at 47 m/s at t = 0.0 s, outside the grid's" in err[0], err


def test_playback_writes_frames(pairs, tmp_path):
    from PIL import Image

    from scenarios.playback import FPS, TAIL, render

    event, result = pairs[0]
    render(str(tmp_path / "cutin.gif"), event, result)
    gif = Image.open(tmp_path / "cutin.gif")
    assert gif.n_frames == len(np.arange(0.0, result.crash_time + TAIL, 1.0 / FPS))
    assert np.asarray(gif.convert("RGB")).std() > 10      # not a blank frame
