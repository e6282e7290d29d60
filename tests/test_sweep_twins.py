"""Near-miss twins of the cut-in sweep: no overlap ever, the aborted return, the warning-time /
false-alarm table on hand-built P_col series, and `warpfrs sweep` with twins on a coarse grid."""
import json

import numpy as np
import pytest

from scenarios import risk_loop, sweep
from scenarios.cutin import AbortedCutIn, CutIn, aborted_twin, wide_gap_twin
from scenarios.risk_loop import DT, STEPS, LoopResult
from warpfrs import Axis, Grid
from warpfrs.cli import main
from warpfrs.errors import InputError

EVENTS = sweep.cutin_events()
COARSE = Grid(Axis(-2.0, 30.0, 4.0, "grid.x"), Axis(-4.0, 4.0, 1.0, "grid.y"),
              Axis(26.0, 30.0, 0.8, "grid.vx"), Axis(-2.4, 2.4, 0.4, "grid.vy"))   # 6,318 states: a fast CLI run


def overlapping(event, t) -> np.ndarray:
    """Where the boxes overlap at the times ``t`` (s), from the motions."""
    d = np.abs(event.other(t).position - event.ego(t).position)
    return (d[:, 0] < event.length) & (d[:, 1] < event.width)


def horizon(crash: CutIn) -> np.ndarray:
    """Every time the loop looks at for a twin of ``crash``: its first history (t = -2 s) to the last
    plan (the last assessment + 2 s), by 1 ms."""
    return np.arange(-2.0, risk_loop.assessment_times(crash.crash_time())[-1] + STEPS * DT, 1e-3)


@pytest.mark.parametrize("event", EVENTS, ids=lambda e: e.name)
def test_twins_never_overlap(event):
    t = horizon(event)
    assert overlapping(event, t).any()                        # the sampling sees the crash ...
    for twin in (aborted_twin(event), wide_gap_twin(event)):
        assert twin.contact_time() is None                    # ... closed form
        assert not overlapping(twin, t).any()                 # ... and sampled densely
        assert not overlapping(twin, np.linspace(-2.0, 60.0, 62001)).any()   # ... long after the event
        with pytest.raises(InputError, match="never overlap"):
            twin.crash_time()


@pytest.mark.parametrize("event", EVENTS[::4], ids=lambda e: e.name)
def test_aborted_twin_returns_to_its_lane_centre(event):
    twin = aborted_twin(event)
    w, W = twin.lane_width, twin.width
    t = np.arange(-2.0, twin.t_settle + 3.0, 1e-3)
    m, crash = twin.other(t), event.other(t)
    y, vy, ay = m.position[:, 1], m.velocity[:, 1], m.acceleration[:, 1]
    before = t <= twin.t_abort
    assert event.t_start < twin.t_abort < twin.t_peak < event.crash_time() and twin.t_peak < twin.t_settle
    assert np.array_equal(m.position[before], crash.position[before])      # the cut-in until the abort
    assert np.array_equal(m.velocity[:, 0], crash.velocity[:, 0])          # the same longitudinal motion
    assert np.array_equal(m.position[:, 0], crash.position[:, 0])
    assert y.max() == pytest.approx(twin.y_peak, abs=1e-6) and twin.y_peak + W / 2 == pytest.approx(w - twin.margin)
    assert np.all(y + W / 2 <= w - twin.margin + 1e-9)                     # never reaches the ego's lane
    assert np.all(y >= 0.5 * w - 1e-12)                                    # no overshoot to the right
    settled = t >= twin.t_settle
    assert np.allclose(y[settled], 0.5 * w, atol=1e-12) and np.allclose(vy[settled], 0, atol=1e-12)
    assert np.allclose(ay[settled], 0, atol=1e-12)
    assert np.all(np.diff(y[t > twin.t_peak]) <= 1e-15)                    # a monotonic return
    # vy and ay are the derivatives of y and vy, away from the kinks; ay jumps only at the onset and the flip
    smooth = (np.abs(t[:, None] - [event.t_start, twin.t_abort, twin.t_settle]).min(axis=1) > 2e-3)[1:-1]
    assert np.abs(np.gradient(y, t) - vy)[1:-1][smooth].max() < 1e-5
    assert np.abs(np.gradient(vy, t) - ay)[1:-1][smooth].max() < 1e-4
    jumps = t[1:][np.abs(np.diff(ay)) > 1e-2]
    assert np.allclose(jumps, [event.t_start, twin.t_abort], atol=1e-3)
    assert ay.min() == pytest.approx(-twin.a_back) and ay.max() <= max(event.a_lat, 0.6875 * twin.a_back) + 1e-9


def test_wide_gap_leaves_the_headway():
    for event in EVENTS:
        twin = wide_gap_twin(event, headway=1.0)
        t_lat = event.lateral_overlap()[0]
        gap_at = twin.other(t_lat).position[0, 0] - twin.ego(t_lat).position[0, 0] - twin.length
        assert gap_at == pytest.approx(twin.v_ego * 1.0)
        assert np.array_equal(twin.other(horizon(event)).position[:, 1], event.other(horizon(event)).position[:, 1])
        assert twin.longitudinal_overlap()[0] > horizon(event)[-1] + 2.0   # the ego reaches it long after


def test_twin_parameters_are_checked():
    with pytest.raises(InputError, match="headway"):
        wide_gap_twin(CutIn(), headway=0.0)
    with pytest.raises(InputError, match="margin"):
        AbortedCutIn(margin=0.875)
    with pytest.raises(InputError, match="a_back"):
        aborted_twin(CutIn(), a_back=0.0)


def test_twins_answer_their_window():
    crash = CutIn(v_ego=31.0, v_diff=2.0)
    twins = sweep.twin_events([crash])
    assert [t.kind for t in twins] == ["aborted", "wide_gap"]
    assert [t.name for t in twins] == ["cutin_v31_d2_aborted", "cutin_v31_d2_wide_gap"]
    for twin in twins:
        assert twin.crash_time() == crash.crash_time() == 6.5
        assert np.array_equal(twin.other([0.0, 3.0]).position, twin.event.other([0.0, 3.0]).position)


def run(crash_time, **p_col) -> LoopResult:
    """A LoopResult of hand-built P_col series at 0, 0.2, ... s."""
    times = risk_loop.EVERY * np.arange(len(next(iter(p_col.values()))))
    return LoopResult(times, crash_time, {n: np.asarray(p, float) for n, p in p_col.items()}, {}, None, None)


# crashes at 1.1 s, assessed at 0 .. 1.0 s; twins over the same times
CRASHES = [run(1.1, predicted=[0, .06, .12, .25, .45, .6], markov=[0, 0, .05, .1, .2, .3]),
           run(1.1, predicted=[0, 0, 0, .05, .1, .2], markov=[0, .5, .5, .5, .5, .5])]
TWINS = [run(1.1, predicted=[0, .06, .12, .08, 0, 0], markov=[0] * 6),
         run(1.1, predicted=[0] * 6, markov=[0, .3, .1, 0, 0, 0])]
# threshold -> (mean warning time s, warned share, false-alarm share)
EXPECT = {"predicted": {.05: (.7, 1, .5), .1: (.5, 1, .5), .15: (.3, 1, 0), .2: (.3, 1, 0), .3: (.3, .5, 0),
                        .4: (.3, .5, 0), .5: (.1, .5, 0), .6: (.1, .5, 0), .7: (None, 0, 0), .8: (None, 0, 0),
                        .9: (None, 0, 0)},
          "markov": {.05: (.8, 1, .5), .1: (.7, 1, .5), .15: (.6, 1, .5), .2: (.6, 1, .5), .3: (.5, 1, .5),
                     .4: (.9, .5, 0), .5: (.9, .5, 0), .6: (None, 0, 0), .7: (None, 0, 0), .8: (None, 0, 0),
                     .9: (None, 0, 0)}}


def test_warning_table_on_hand_built_series():
    table = sweep.warning_table(CRASHES, TWINS)
    for name, rows in table.items():
        assert [r["threshold"] for r in rows] == list(sweep.SWEEP_THRESHOLDS)
        for r in rows:
            mean, warned, false = EXPECT[name][r["threshold"]]
            assert (r["warned_share"], r["false_alarm_share"]) == pytest.approx((warned, false)), (name, r)
            assert r["mean_warning_time"] == (None if mean is None else pytest.approx(mean)), (name, r)
            assert r["warned"] == 2 * warned and r["false_alarms"] == 2 * false
    # P_col = 0.2 alarms at 20% (>=, scenarios.alarm), in t20 as in the table
    assert CRASHES[1].t20("predicted") == pytest.approx(1.0)
    matched = sweep.matched_thresholds(table, len(TWINS))
    assert matched == {"predicted": .15, "markov": .4}
    # at 15% ours warns at 0.6 s and 1.0 s, at 40% the baseline only the second crash, at 0.2 s
    assert sweep.matched_leads(CRASHES, matched) == {"markov": {"lead": pytest.approx(-0.8), "events": 1}}


def test_no_threshold_within_the_budget_is_na():
    twins = [run(1.1, predicted=[1.0] * 6, markov=[0] * 6)]
    record = sweep.twins_record([(CutIn(), c) for c in CRASHES], [(sweep.twin_events([CutIn()])[0], twins[0])])
    assert record["matched_threshold"] == {"predicted": None, "markov": .05}
    assert record["matched_lead"] == {"markov": {"lead": None, "events": 0}}
    text = sweep.format_twins(record)
    assert "predicted n/a, markov 5%" in text and "lead over markov at matched thresholds: n/a" in text


def test_skipped_times_are_refused():
    with pytest.raises(InputError, match="stop_above"):
        sweep.warning_table([run(1.1, predicted=[0, .3, np.nan])], TWINS)


def tiny_sweep(folder) -> list:
    """The arguments of `warpfrs sweep` on two events (its other cars at 27 and 28 m/s) on the coarse
    grid, written into ``folder``; the shipped predictor."""
    path = folder / "grid.json"
    path.write_text(json.dumps(COARSE.as_dict()))
    return ["sweep", "--device", "cpu", "--markov-init", "zero", "--grid", str(path), "--v-egos", "30,31",
            "--v-diffs", "3"]


def test_cli_sweep_writes_the_twins(tmp_path, capsys):
    out = {name: str(tmp_path / name) for name in ("sweep.json", "sweep.png", "twins.png")}
    argv = tiny_sweep(tmp_path) + ["--json", out["sweep.json"], "--plot", out["sweep.png"],
                                   "--plot-twins", out["twins.png"]]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "2 events and 4 twins" in printed and "lead over markov at matched thresholds" in printed
    record = json.loads(open(out["sweep.json"]).read())
    assert len(record["events"]) == 2 and {"t20_predicted", "t20_markov", "lead"} <= set(record["events"][0])
    assert record["mean_lead"] is not None
    assert [t["kind"] for t in record["twins"]] == ["aborted", "wide_gap"] * 2
    assert all(t["window"] == pytest.approx(e["crash_time"]) for t, e in zip(record["twins"][::2], record["events"]))
    table = record["warning_vs_false_alarm"]
    assert set(table) == {"predicted", "markov"}
    assert all(len(rows) == len(sweep.SWEEP_THRESHOLDS) for rows in table.values())
    assert record["false_alarm_budget"] == sweep.FALSE_ALARM_BUDGET
    assert set(record["matched_threshold"]) == {"predicted", "markov"} and set(record["matched_lead"]) == {"markov"}
    for name in ("sweep.png", "twins.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name


def test_cli_plot_twins_needs_the_twins(tmp_path, capsys):
    assert main(["sweep", "--no-twins", "--plot-twins", str(tmp_path / "t.png")]) == 2
    assert "--plot-twins: needs the twins" in capsys.readouterr().err
