"""Lane-change sequences on the hand-made highD fixture: ghosts that do overlap or pass by the recorded
box, ticks on the 0.2-s clock, warning times of a hand-made alarm series, the command's outputs."""
import json

import numpy as np
import pytest
from cli_run import run_cli
from fake_predictor import RecordingPredictor

from predictor.confidence import Settings
from predictor.data.samples import load_scenes
from scenarios import risk_loop, sequences
from warpfrs import Axis, Grid
from warpfrs.cli import main

FIXTURE = "tests/fixtures/highd"
GRID = Grid(Axis(-2, 56, 2, "grid.x"), Axis(-4, 4, 1, "grid.y"), Axis(20, 32, 0.4, "grid.vx"),
            Axis(-1.5, 1.5, 0.25, "grid.vy"))
LEFT_CHANGE = (1, 0, 78)   # car 1: scene of the +x carriageway, track 0, crossing at frame 79 (index 78)


@pytest.fixture(scope="module")
def scenes():
    return load_scenes([FIXTURE])


def one_ghost(scene, k, at: int, dx: float, dv: float = 0.0) -> sequences.Ghosts:
    """A ghost in the target lane of car 1, dx ahead of its centre at index `at`, its speed + dv."""
    track = scene.tracks[k]
    lane = track.lane[LEFT_CHANGE[2]]
    y = (scene.bounds[lane] + scene.bounds[lane + 1]) / 2
    return sequences.Ghosts(sequences.times_of(scene, k, [at]), np.array([track.position[at, 0] + dx]),
                            np.array([track.velocity[at, 0] + dv]), np.array([y]), np.array([True]),
                            np.zeros(1, np.int64), np.zeros(1))


def test_a_ghost_beside_the_changer_is_hit_where_the_boxes_first_overlap(scenes):
    """Car 1 moves 0.05 m a frame toward the middle lane from frame 41 (image y 30.625); a ghost at its
    x and speed in that lane (centre 26.875) overlaps once |dy| < (2 + 2) / 2: y < 28.875, frame 77."""
    s, k, c = LEFT_CHANGE
    ghost = one_ghost(scenes[s], k, c, 0.0)
    event, clearance, collided, usable = sequences.outcomes(scenes[s], k, c, ghost)
    assert collided[0] and usable[0] and clearance[0] == 0.0
    assert scenes[s].tracks[k].frame[event[0]] == 77
    gap, over = sequences.gaps(scenes[s], k, ghost, np.arange(event[0] + 1))
    assert over[0, -1] and not over[0, :-1].any()
    np.testing.assert_allclose(gap[0, :40], (30.625 - 26.875) - 2.0, atol=1e-9)   # side by side before frame 41


def test_a_ghost_one_metre_ahead_passes_at_one_metre(scenes):
    s, k, c = LEFT_CHANGE
    hx = (4.5 + 4.0) / 2
    ghost = one_ghost(scenes[s], k, c, hx + 1.0)
    event, clearance, collided, usable = sequences.outcomes(scenes[s], k, c, ghost)
    assert not collided[0] and usable[0] and clearance[0] == pytest.approx(1.0, abs=1e-9)
    assert abs(event[0] - c) <= 50


def test_drawn_ghosts_overlap_or_pass_within_the_clearance(scenes):
    s, k, c = LEFT_CHANGE
    ghosts = sequences.draw_ghosts(scenes[s], k, c, 6, np.random.default_rng(3))
    track = scenes[s].tracks[k]
    assert ghosts.collision.sum() == 6 and (~ghosts.collision).sum() >= 3
    for g in range(len(ghosts.v)):
        t = track.frame / 25.0
        x = ghosts.x_ref[g] + ghosts.v[g] * (t - ghosts.t_ref[g])          # by hand, every frame
        dx, dy = np.abs(x - track.position[:, 0]), np.abs(ghosts.y[g] - track.position[:, 1])
        last = min(len(t) - 1, c + 100)
        over = (dx < 4.25) & (dy < 2.0)
        assert abs(ghosts.event[g] - c) <= 50 and ghosts.event[g] + 50 <= last
        assert abs(ghosts.v[g] - track.velocity[ghosts.event[g], 0]) <= 4 + 1e-9
        if ghosts.collision[g]:
            assert over[ghosts.event[g]] and not over[:ghosts.event[g]].any()
        else:
            gap = np.hypot(np.maximum(dx - 4.25, 0), np.maximum(dy - 2.0, 0))[:last + 1]
            assert not over[:last + 1].any() and 0.3 <= gap.min() <= 2.0
            assert gap[ghosts.event[g]] == pytest.approx(gap.min()) == pytest.approx(ghosts.clearance[g])


def test_ticks_run_on_the_clock_through_the_crossing_within_four_seconds(scenes):
    s, k, c = LEFT_CHANGE
    events = np.array([76, 99])
    index = sequences.ticks(scenes[s], k, c, events, GRID)
    assert np.all((index - c) % 5 == 0) and index.min() == 53 and index.max() == 98   # 2 s of history: >= 50
    assert sequences.window(scenes[s], k, index, 76).tolist() == [i < 76 for i in index]
    assert index[sequences.window(scenes[s], k, index, 99)].min() == 53               # 99 - 100 < 50


def test_warning_times_of_a_hand_made_alarm_series():
    """One collision ghost (first overlap 2.1 s), two near misses, ticks 1.0 .. 2.0 s."""
    times = [1.0, 1.2, 1.4, 1.6, 1.8, 2.0]
    hit = [0.0, 0.05, 0.3, 0.5, 0.9, 0.9]
    miss_low, miss_high = [0.0, 0.12, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.6, 0.0]
    p = np.stack([hit, miss_low, miss_high], axis=1)
    part = {"times": times, "event": [2.1, 2.3, 2.05], "collision": [True, False, False],
            "clearance": [0.0, 1.0, 0.5], "windows": [[True] * 6, [True] * 6, [False, True, True, True, True, True]],
            "p_col": {"predicted": p.tolist(), "markov": (p * 0).tolist()}, "seconds": {"predicted": 1, "markov": 2},
            "recording": 1, "vehicle": 1, "direction": 1, "crossing": 2.0}
    record = sequences.summarize([part], {}, 1, 0.0)
    rows = {r["threshold"]: r for r in record["warning_vs_false_alarm"]["predicted"]}
    assert rows[0.05]["mean_warning_time"] == pytest.approx(2.1 - 1.2)
    assert rows[0.2]["mean_warning_time"] == pytest.approx(2.1 - 1.4)
    assert rows[0.9]["mean_warning_time"] == pytest.approx(2.1 - 1.8)
    assert [rows[t]["false_alarm_share"] for t in (0.1, 0.15, 0.6, 0.7)] == [1.0, 0.5, 0.5, 0.0]
    assert record["matched_threshold"] == {"predicted": 0.7, "markov": 0.01}
    assert record["warning_vs_false_alarm"]["markov"][0]["warned"] == 0
    assert record["counts"]["collision_ghosts"] == 1 and record["counts"]["near_miss_ghosts"] == 2
    assert record["mean_window"] == pytest.approx(1.1)


def test_every_approach_on_the_fixture_the_same_way_twice(scenes):
    engine = risk_loop.make_engine("cpu", GRID)
    args = (scenes, RecordingPredictor(), engine, None, 3, 0, sequences.SEQUENCE_APPROACHES, "product", Settings())
    first, again = sequences.run_here(*args), sequences.run_here(*args)
    assert first["warning_vs_false_alarm"] == again["warning_vs_false_alarm"]
    assert first["counts"]["lane_changes"] == 2 and first["counts"]["collision_ghosts"] == 6
    assert set(first["warning_vs_false_alarm"]) == set(sequences.SEQUENCE_APPROACHES)
    for rows in first["warning_vs_false_alarm"].values():
        shares = [r["false_alarm_share"] for r in rows]
        assert shares == sorted(shares, reverse=True) and rows[-1]["threshold"] == 0.99


def test_the_command_writes_json_and_figure_and_resumes(tmp_path, capsys):
    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps(GRID.as_dict()))
    argv = ["sequences", FIXTURE, "--ghosts", "2", "--device", "cpu", "--grid", str(grid), "--approaches",
            "predicted,markov", "--confidence", "off", "--json", str(tmp_path / "s.json"),
            "--plot", str(tmp_path / "s.png"), "--out", str(tmp_path / "units")]
    assert main(argv) == 0
    record = json.loads((tmp_path / "s.json").read_text())
    assert record["counts"]["lane_changes"] == 2 and (tmp_path / "s.png").stat().st_size > 10_000
    assert "matched threshold" in capsys.readouterr().out
    assert main(argv + ["--resume"]) == 0
    assert json.loads((tmp_path / "s.json").read_text())["warning_vs_false_alarm"] == record["warning_vs_false_alarm"]


@pytest.mark.parametrize("argv, text", [
    (["--ghosts", "0"], "argument --ghosts: must be an integer from 1 to 1,000, got '0'"),
    (["--seed", "-1"], "argument --seed: must be an integer from 0 to"),
    (["--lane-changes", "9"], "--lane-changes: 9 asked, the recordings hold 2"),
    (["--approaches", "predicted,oracle"], "--approaches: expected"),
    (["--confidence", "off"], "--confidence: the approach predicted_confidence needs settings"),
])
def test_bad_arguments_give_one_line(argv, text):
    status, _, err = run_cli("sequences", FIXTURE, "--device", "cpu", *argv)
    assert status == 2 and len(err) == 1 and text in err[0], err
