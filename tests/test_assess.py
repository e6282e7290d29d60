"""`warpfrs assess`: the risk loop on recordings, against the scripted loop on the same event; the
neighbour rule, the overlap flags, the outputs and the one-line errors; `--write-recording`."""
import copy
import json

import numpy as np
import pytest
from fake_predictor import RecordingPredictor
from rerun_rows import at_times, inside, read_rows, road_views, view_frame_points

from predictor.constants import FRAME_RATE
from predictor.data.highd_format import LOWER
from predictor.data.highd_writer import CarriagewayTracks, layout_markings, write_recording
from predictor.data.samples import candidates, load_scenes, sample_arrays
from scenarios import assess, assess_record, neighbours, risk_loop
from scenarios.cutin import CutIn
from scenarios.event_recording import EVENT_INFO, LEAD, event_frames, event_tracks, write_event
from scenarios.plots import assess_figure
from scenarios.rerun_assess import write_assessment
from warpfrs import Axis, Grid
from warpfrs.cli import main

K = risk_loop.STEPS
# x reaches 2 s ahead at 28 m/s. Its centres are odd tenths (-1.5 + 4 j) while the cut-in's overlap
# boundaries in x are multiples of 0.2 m, so no x boundary lies near a centre (checked below).
GRID = Grid(Axis(-1.5, 62.5, 4.0, "grid.x"), Axis(-4.0, 4.0, 1.0, "grid.y"),
            Axis(26.0, 30.0, 0.8, "grid.vx"), Axis(-1.2, 1.2, 0.4, "grid.vy"))
LANE = 3.75   # m


@pytest.fixture(scope="module")
def engine():
    return risk_loop.make_engine("cpu", GRID)


@pytest.fixture(scope="module")
def cutin(engine, tmp_path_factory):
    """The cut-in written by `write_event`, assessed on it, and the scripted loop on the event."""
    folder = tmp_path_factory.mktemp("cutin")
    event = CutIn()
    ego = write_event(str(folder), event)
    scenes = load_scenes([str(folder)])
    stub, scripted = RecordingPredictor(), RecordingPredictor()
    result = assess.assess(neighbours.select(scenes, str(ego)), stub, engine, ("predicted", "markov"), keep_frs=True)
    loop = risk_loop.RiskLoop(engine, scripted, ("predicted", "markov")).run(event)
    return event, folder, scenes, result, loop, stub, scripted


def write_cars(folder, cars, number: int = 1, frames: int = 151) -> None:
    """Recording ``number``: constant-velocity 4 m x 2 m cars on the lower carriageway (three lanes),
    ``cars`` = [(x at frame 0 m, lane, speed m/s, first frame, last frame)], frames 0..frames - 1;
    vehicle ids 1.. by first appearance, then in the order given."""
    parts = []
    for key, (x0, lane, v, first, last) in enumerate(cars):
        f = np.arange(first, min(last, frames - 1) + 1)
        pos = np.stack([x0 + v * f / FRAME_RATE, np.full(len(f), (lane + 0.5) * LANE)], axis=1)
        parts.append((f, np.full(len(f), key), pos, np.tile([v, 0.0], (len(f), 1)), np.full(len(f), lane)))
    f, key, pos, vel, lane = (np.concatenate(p) for p in zip(*parts))
    cw = CarriagewayTracks(LOWER, f, key, pos, vel, np.zeros_like(vel), lane,
                           {k: (4.0, 2.0, False) for k in range(len(cars))}, (-300.0, 500.0))
    write_recording(str(folder), number, [cw], *layout_markings((3, 3), (LANE, LANE)), FRAME_RATE, EVENT_INFO)


def grid_file(tmp_path) -> str:
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(GRID.as_dict()))
    return str(path)


def one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warpfrs {argv[0]}: "), err
    return err[0]


def test_the_event_recording_holds_the_exact_motion(cutin):
    event, folder, scenes, *_ = cutin
    assert len(scenes) == 1 and np.allclose(scenes[0].bounds, event.bounds)
    ego, other = scenes[0].tracks
    assert (ego.id, other.id) == (1, 2) and (ego.length, ego.width) == (event.length, event.width)
    frames = event_frames(event)
    t = frames / FRAME_RATE - LEAD
    assert t[0] == -2.0 and np.isclose(t[-1], risk_loop.assessment_times(event.crash_time())[-1] + 2.0)
    for track, motion in ((ego, event.ego(t)), (other, event.other(t))):
        np.testing.assert_array_equal(track.frame, frames)
        assert np.abs(track.position - motion.position).max() <= 5e-4 + 1e-9        # the CSV's mm
        assert np.abs(track.velocity - motion.velocity).max() <= 5e-4 + 1e-9        # and mm/s
    np.testing.assert_array_equal(other.lane, (other.position[:, 1] >= LANE).astype(int))


def test_recording_gives_the_scripted_p_col(cutin):
    """The test that matters: the same P_col per time as `RiskLoop.run` on the event.

    Why these differences and no others: the CSV rounds positions to 1 mm and velocities to 1 mm/s.
    Positions enter only the ego's plan in the other car's frame (off by <= 1 mm per axis), and no
    cell centre lies within 1 mm of an overlap boundary (asserted), so no overlap test changes. The
    velocity at t enters the initial cells: the split mapping moves |dv| / step of the mass per
    axis to the neighbouring cell (1e-4 more where snapping to a cell may differ), each step is a
    stochastic map that cannot grow that L1 difference, so |dP_k| <= delta and under the product
    rule |dP_col| <= sum_k |dP_k| <= K delta; 1e-5 for float32 sums. The predictor's inputs agree to
    the same rounding (checked below); the stub's mixture does not depend on them."""
    event, _, scenes, result, loop, *_ = cutin
    np.testing.assert_allclose(result.row_times - LEAD, loop.times, atol=1e-9)   # recording time = t + 2 s
    assert set(result.neighbour) == {2} and result.skipped == 0
    assert len(result.selection.times) == len(loop.times) + 10   # the ego alone at t = -2.0 .. -0.2 s
    for axis, column, half in ((GRID.x, 0, 4.0), (GRID.y, 1, 2.0)):
        plans = np.stack([risk_loop.ego_plan(event, t) for t in loop.times])[..., column]
        edges = (np.concatenate([plans - half, plans + half]) - axis.lo) / axis.step
        assert np.min(np.abs(edges - np.round(edges))) * axis.step > 1e-3
    np.testing.assert_allclose(result.plan, np.stack([risk_loop.ego_plan(event, t) for t in loop.times]), atol=1e-3)
    other = scenes[0].tracks[1]
    dv = np.abs(other.velocity[result.rows[:, 2]] - event.other(loop.times).velocity)             # (T, 2)
    steps = np.array([GRID.vx.step, GRID.vy.step])
    delta = (dv / steps + 1e-4 * (dv > 0)).sum(axis=1)
    for name in ("predicted", "markov"):
        gap = np.abs(result.p_col[name] - loop.p_col[name])
        assert np.all(gap <= K * delta + 1e-5), (name, gap.max())
        assert gap[loop.times <= 1.0].max() <= 1e-5        # no lateral motion yet: velocities exact
    assert loop.p_col["predicted"][-1] > 0.5 and loop.p_col["predicted"][0] < 0.05


def test_predictor_inputs_line_up_with_the_scripted_loop(cutin):
    *_, stub, scripted = cutin
    ours = {n: np.concatenate([s[n] for s in stub.seen]) for n in stub.seen[0]}
    theirs = scripted.seen[0]
    assert set(ours) == set(theirs) and len(ours["hist"]) == len(theirs["hist"]) == 24
    for name in ("hist", "hist_vel", "nbrs", "lane_dev"):
        np.testing.assert_allclose(ours[name], theirs[name], atol=1.1e-3, err_msg=name)
    # ay steps from 0 to a_lat at t_start = 1 s; the scripted loop's history times (t - 0.2 j in
    # floating point) land on either side of it, the recording's frame on it
    when = cutin[4].times[:, None] + risk_loop.HISTORY_OFFSETS[None]
    off_step = ~np.isclose(when, cutin[0].t_start, atol=1e-9)
    np.testing.assert_allclose(ours["hist_acc"][off_step], theirs["hist_acc"][off_step], atol=1e-4)
    for name in ("nbrs_mask", "nbrs_valid", "can_left", "can_right"):
        np.testing.assert_array_equal(ours[name], theirs[name], err_msg=name)


def test_predictor_inputs_are_the_training_samples(cutin):
    scenes = cutin[2]
    rows = candidates(scenes, stride=5)
    assert len(rows)
    ours, samples = assess.predictor_inputs(scenes[0], rows[:, :3]), sample_arrays(scenes, rows, progress=False)
    for name, value in ours.items():
        np.testing.assert_array_equal(value, samples[name], err_msg=name)


def test_overlap_flags_follow_the_crash(cutin):
    """The boxes first overlap at the crash (4.671 s event time): within 2 s of t exactly from t = 2.8 s."""
    event, _, _, result, loop, *_ = cutin
    row = assess_record.record(result)["neighbours"]["2"]
    assert row["overlap"] == [bool(t > event.crash_time() - 2.0) for t in loop.times]
    assert row["overlap"].index(True) == 14 and row["times"][14] == 4.8
    assert row["p_k"]["markov"] == np.round(result.p_step["markov"], 6).tolist()


def test_overlap_unknown_where_the_future_is_not_recorded(cutin, engine, tmp_path):
    """The other car's track ends 0.8 s early: its flags are null at the last four times."""
    event = cutin[0]
    tracks = event_tracks(event)
    end = tracks.frame.max() - 20
    keep = (tracks.vehicle == 0) | (tracks.frame <= end)
    short = CarriagewayTracks(tracks.direction, tracks.frame[keep], tracks.vehicle[keep], tracks.position[keep],
                              tracks.velocity[keep], tracks.acceleration[keep], tracks.lane[keep], tracks.sizes,
                              tracks.section)
    write_recording(str(tmp_path), 1, [short], *layout_markings((3, 3), (LANE, LANE)), FRAME_RATE, EVENT_INFO)
    result = assess.assess(neighbours.select(load_scenes([str(tmp_path)]), "1"), RecordingPredictor(), engine,
                           ("predicted",))
    flags = assess_record.record(result)["neighbours"]["2"]["overlap"]
    assert flags[:-4] == assess_record.record(cutin[3])["neighbours"]["2"]["overlap"][:-4] and flags[-4:] == [None] * 4


def test_neighbours_are_within_reach_with_history(engine, tmp_path):
    """Ego (id 1) in the right lane at 30 m/s; t with 2 s of its future: 0 .. 4 s. Ids by first
    appearance: the late entry is vehicle 7."""
    write_cars(tmp_path, [(0.0, 0, 30.0, 0, 150),      # 1: the ego
                          (20.0, 0, 30.0, 0, 120),     # 2: 20 m ahead, its track ends at 4.8 s
                          (-29.0, 1, 30.0, 0, 150),    # 3: 29 m behind, one lane left
                          (5.0, 2, 30.0, 0, 150),      # 4: two lanes left: never
                          (31.0, 0, 30.0, 0, 150),     # 5: 31 m ahead: never
                          (10.0, 1, 30.0, 30, 150),    # 7: enters at 1.2 s: 2 s of history from 3.2 s
                          (-25.0, 1, 40.0, 0, 150)])   # 6: in reach from 2 s, its 40 m/s off the grid
    selection = neighbours.select(load_scenes([str(tmp_path)]), "1")
    np.testing.assert_allclose(selection.times, 0.2 * np.arange(21))
    ids = np.array([selection.scene.tracks[k].id for k in selection.rows[:, 1]])
    at = selection.times[selection.rows[:, 0]]
    expect = {2: 2.0, 3: 2.0, 6: 2.0, 7: 3.2}
    assert set(ids) == set(expect)
    for vid, first in expect.items():
        np.testing.assert_allclose(at[ids == vid], np.arange(first, 4.0 + 1e-9, 0.2))
    result = assess.assess(selection, RecordingPredictor(), engine, ("predicted",))
    assert result.skipped == 11 and set(result.neighbour) == {2, 3, 7}
    record = assess_record.record(result)
    assert record["neighbours"]["2"]["overlap"] == [False] * 5 + [None] * 6       # future unseen after 2.8 s
    assert record["neighbours"]["3"]["overlap"] == [False] * 11
    assert record["summary"]["neighbours"] == 3 and record["summary"]["skipped_off_grid"] == 11
    late = neighbours.select(load_scenes([str(tmp_path)]), "1", start=3.0, stop=3.5)
    np.testing.assert_allclose(late.times, [3.0, 3.2, 3.4])


def test_a_kept_runner_takes_each_egos_box(cutin, engine):
    """One runner kept over egos of different sizes (as each worker keeps one) gives each ego's fresh
    result: a 20 m x 6 m ego, then the cut-in's own."""
    fresh = cutin[3]
    big = copy.deepcopy(fresh.selection)
    ego = big.scene.tracks[big.ego]
    ego.length, ego.width = 20.0, 6.0
    names = ("predicted", "markov")
    runner = assess.make_runner(engine, names, "product")
    first = assess.assess(big, RecordingPredictor(), engine, names, runner=runner)
    alone = assess.assess(big, RecordingPredictor(), engine, names)
    again = assess.assess(fresh.selection, RecordingPredictor(), engine, names, runner=runner)
    for name in names:
        np.testing.assert_array_equal(first.p_step[name], alone.p_step[name])
        np.testing.assert_array_equal(again.p_step[name], fresh.p_step[name])
        assert (first.p_col[name] > fresh.p_col[name] + 0.01).any()   # the boxes matter


def test_time_chunks_hold_whole_times():
    time = np.array([0, 0, 0, 2, 2, 3, 3, 3, 3, 3, 5])
    chunks = list(assess.time_chunks(time, 7, 4))
    assert sum(n for _, n in chunks) == 7
    assert [(s.start, s.stop) for s, _ in chunks] == [(0, 3), (3, 5), (5, 10), (10, 11)]
    assert [n for _, n in chunks] == [2, 1, 1, 3]


def test_outputs_of_the_cutin(cutin, tmp_path):
    import rerun as rr

    result = cutin[3]
    fig = assess_figure(str(tmp_path / "a.png"), result)
    assert len(fig.axes) == 2 and "ego vehicle 1" in fig.texts[0].get_text()
    assert fig.axes[0].get_lines()[0].get_label() == "vehicle 2"
    write_assessment(str(tmp_path / "a.rrd"), result)
    reader = rr.chunk.RrdReader(str(tmp_path / "a.rrd"))
    rows = {}
    for chunk in reader.stream().to_chunks():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    root = "/recording_01_ego_1"
    assert rows[f"{root}/world/assessed"] == rows[f"{root}/world/ego_plan"] == rows[f"{root}/view"] == 34
    # per assessed time the step's shift (its moving frame at t + K dt) and its image
    assert rows[f"{root}/vehicle_2/frs/predicted/step_{K}"] == 2 * 24 and rows[f"{root}/world/lanes"] == 1
    assert rows[f"{root}/vehicle_2/p_col/markov"] == 24 + 1           # and the static series name


def test_the_road_view_holds_the_ego_its_plan_and_the_neighbours_assessed(cutin, tmp_path):
    """At every time the neighbour assessed then is highlighted with its P_col, and the road view's
    default framing holds it, the ego and its plan."""
    result = cutin[3]
    path = str(tmp_path / "a.rrd")
    write_assessment(path, result)
    rows, root = read_rows(path), "/recording_01_ego_1"
    (view,) = road_views(path).values()
    x_range, y_range = view[2], view[3]
    labels = at_times(rows[f"{root}/world/assessed"], "Boxes2D:labels")
    for n, t in enumerate(np.round(result.selection.times, 6)):
        assessed = np.flatnonzero(result.rows[:, 0] == n)
        expect = [f"2: {result.p_col['predicted'][r]:.0%}" for r in assessed]
        assert labels.get(t, []) == expect
        for path in ("world/ego", "world/ego_plan") + (("world/assessed",) if len(assessed) else ()):
            assert inside(view_frame_points(rows, root, path, t), x_range, y_range), (path, t)


def test_assess_command_end_to_end(cutin, tmp_path, capsys):
    folder = str(cutin[1])
    argv = ["assess", "--recording", folder, "--ego", "1", "--device", "cpu", "--grid", grid_file(tmp_path),
            "--from", "4", "--to", "5", "--json", str(tmp_path / "a.json"), "--plot", str(tmp_path / "a.png")]
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("recording 1, ego vehicle 1: 6 assessment times 4.00 .. 5.00 s; 1 neighbour assessed")
    record = json.loads((tmp_path / "a.json").read_text())
    assert record["times"] == [4.0, 4.2, 4.4, 4.6, 4.8, 5.0] and list(record["neighbours"]) == ["2"]
    assert record["grid"] == GRID.as_dict() and set(record["neighbours"]["2"]["p_col"]) == {"predicted", "markov"}


def test_no_neighbour_in_reach_is_an_empty_result(tmp_path, capsys):
    write_cars(tmp_path, [(0.0, 0, 30.0, 0, 150), (0.0, 2, 30.0, 0, 150), (40.0, 0, 30.0, 0, 150)])
    argv = ["assess", "--recording", str(tmp_path), "--ego", "1", "--device", "cpu", "--grid", grid_file(tmp_path),
            "--json", str(tmp_path / "a.json"), "--plot", str(tmp_path / "a.png"), "--rerun", str(tmp_path / "a.rrd")]
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("no neighbours assessed for recording 1, ego vehicle 1: 21 assessment times")
    assert len([line for line in out if not line.startswith("wrote ")]) == 1
    record = json.loads((tmp_path / "a.json").read_text())
    assert record["neighbours"] == {} and record["summary"]["assessments"] == 0 and len(record["times"]) == 21
    assert (tmp_path / "a.png").stat().st_size and (tmp_path / "a.rrd").stat().st_size


def test_unknown_ego_and_empty_folder(cutin, tmp_path, capsys):
    folder = str(cutin[1])
    assert "--ego: no vehicle 7 in recording 1" in one_line_error(capsys, ["assess", "--recording", folder,
                                                                           "--ego", "7"])
    assert "--ego: expected a vehicle id or REC:ID" in one_line_error(capsys, ["assess", "--recording", folder,
                                                                               "--ego", "car"])
    line = one_line_error(capsys, ["assess", "--recording", str(tmp_path), "--ego", "1"])
    assert "--recording " in line and "no NN_recordingMeta.csv" in line
    line = one_line_error(capsys, ["assess", "--recording", folder, "--ego", "1", "--from", "5", "--to", "4"])
    assert "--from: " in line


def test_two_recordings_need_rec_id(tmp_path, capsys):
    write_cars(tmp_path, [(0.0, 0, 30.0, 0, 150), (20.0, 0, 30.0, 0, 150)], number=1)
    write_cars(tmp_path, [(0.0, 1, 30.0, 0, 100), (-20.0, 1, 30.0, 0, 100), (10.0, 2, 30.0, 0, 100)], number=2)
    line = one_line_error(capsys, ["assess", "--recording", str(tmp_path), "--ego", "2"])
    assert "--ego: vehicle 2 is in recordings 1, 2; name one as REC:ID, e.g. 1:2" in line
    assert "--ego: no recording 3" in one_line_error(capsys, ["assess", "--recording", str(tmp_path), "--ego", "3:1"])
    scenes = load_scenes([str(tmp_path)])
    chosen = neighbours.select(scenes, "2:1")
    assert chosen.scene.recording.id == 2 and len(chosen.times) == 11
    assert {chosen.scene.tracks[k].id for k in chosen.rows[:, 1]} == {2, 3}
    assert neighbours.select(scenes, "3").scene.recording.id == 2        # only recording 2 has a vehicle 3


def test_write_recording_refuses_a_folder_with_recordings(cutin, tmp_path, capsys):
    line = one_line_error(capsys, ["cutin", "--device", "cpu", "--write-recording", str(cutin[1])])
    assert "--write-recording " in line and "already holds recordings" in line
    line = one_line_error(capsys, ["rearend", "--device", "cpu", "--write-recording", str(cutin[1])])
    assert "already holds recordings" in line
    fresh = tmp_path / "new"
    line = one_line_error(capsys, ["cutin", "--lane-width", "3.333", "--write-recording", str(fresh)])
    assert "--lane-width: " in line and not fresh.exists()
    with pytest.raises(SystemExit) as stop:
        main(["rearend", "--sweep", "--write-recording", str(fresh)])
    assert stop.value.code == 2 and "not allowed with argument --sweep" in capsys.readouterr().err
