"""highway-env traffic generator: tiny recordings read back by the highD reader, reproducibility,
and the tuned lane-change shape."""
import filecmp
import os

import numpy as np
import pytest
from cli_run import run_cli

from predictor.data.highd import read_folder
from predictor.data.highd_format import TRACKS_COLUMNS
from predictor.data.road_frame import lane_bounds, to_road_frame
from predictor.data.simulation import recording
from predictor.data.simulation.road import FastRoad
from predictor.data.simulation.traffic import EXIT_MARGIN, CarriagewayConfig, CarriagewaySim, QueueHead
from predictor.data.simulation.vehicles import Driver, HighwayCar
from warpfrs.cli import main

MINUTES = 0.12  # 180 frames = 7.2 s of recording


@pytest.fixture(autouse=True)
def short_warmup(monkeypatch):
    monkeypatch.setattr(recording, "WARMUP", 12.0)  # s: enough for vehicles to reach the section


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    mp = pytest.MonkeyPatch()
    mp.setattr(recording, "WARMUP", 12.0)
    try:
        assert main(["data", "generate", "--out", str(out), "--recordings", "2",
                     "--minutes", str(MINUTES), "--seed", "5"]) == 0
    finally:
        mp.undo()
    return out


def test_files_and_meta(generated):
    names = sorted(os.listdir(generated))
    assert names == [f"{n:02d}_{k}.csv" for n in (1, 2) for k in ("recordingMeta", "tracks", "tracksMeta")]
    header = open(generated / "01_tracks.csv").readline().strip().split(",")
    assert tuple(header) == TRACKS_COLUMNS
    recs = read_folder(str(generated))
    assert [r.id for r in recs] == [1, 2] and all(r.frame_rate == 25 for r in recs)
    for rec in recs:
        assert len(rec.upper_markings) == len(rec.lower_markings)
        np.testing.assert_allclose(np.diff(rec.upper_markings), 3.75)
        assert {t.direction for t in rec.tracks} == {1, 2}
        assert {t.vehicle_class for t in rec.tracks} <= {"Car", "Truck"}


def test_tracks_are_physical_in_the_road_frame(generated):
    for rec in read_folder(str(generated)):
        for track in rec.tracks:
            rt = to_road_frame(track, rec)
            assert np.all((rt.velocity[:, 0] > 15) & (rt.velocity[:, 0] <= 40.5))
            lo, hi = (0.0, 420.0) if rt.direction == 2 else (-420.0, 0.0)
            assert np.all((rt.position[:, 0] >= lo - 1e-6) & (rt.position[:, 0] <= hi + 1e-6))
            bounds = lane_bounds(rec, rt.direction)
            assert np.all((rt.position[:, 1] > bounds[0]) & (rt.position[:, 1] < bounds[-1]))
            if len(rt.frame) > 2:  # positions advance by the recorded velocity (25 Hz)
                step = np.diff(rt.position[:, 0])
                mean_v = (rt.velocity[1:, 0] + rt.velocity[:-1, 0]) / 2
                np.testing.assert_allclose(step, mean_v / 25, atol=2e-3)


def test_neighbour_ids_and_lane_ids_agree_with_positions(generated):
    table = np.loadtxt(generated / "01_tracks.csv", delimiter=",", skiprows=1)
    col = {c: i for i, c in enumerate(TRACKS_COLUMNS)}
    rows = {(int(r[0]), int(r[1])): r for r in table}
    checked = 0
    for r in table:
        forward = 1.0 if r[col["xVelocity"]] > 0 else -1.0
        left = -1 if forward > 0 else 1  # laneIds grow downward; lower drivers' left is up
        centre = r[col["x"]] + r[col["width"]] / 2
        for name, dlane, ahead in (("precedingId", 0, 1), ("followingId", 0, -1),
                                   ("leftPrecedingId", left, 1), ("rightFollowingId", -left, -1)):
            other = int(r[col[name]])
            if other:
                o = rows[(int(r[0]), other)]
                assert o[col["laneId"]] - r[col["laneId"]] == dlane
                dx = forward * (o[col["x"]] + o[col["width"]] / 2 - centre)
                assert dx * ahead > 0
                checked += 1
    assert checked > 100


def test_same_seed_gives_identical_files(generated, tmp_path):
    again = tmp_path / "again"
    assert main(["data", "generate", "--out", str(again), "--recordings", "2",
                 "--minutes", str(MINUTES), "--seed", "5", "--jobs", "2"]) == 0
    names = sorted(os.listdir(generated))
    match, mismatch, errors = filecmp.cmpfiles(generated, again, names, shallow=False)
    assert match == names and not mismatch and not errors
    other = tmp_path / "other"
    assert main(["data", "generate", "--out", str(other), "--recordings", "1",
                 "--minutes", str(MINUTES), "--seed", "6"]) == 0
    assert not filecmp.cmp(generated / "01_tracks.csv", other / "01_tracks.csv", shallow=False)


@pytest.mark.parametrize("argv, text", [
    (["--minutes", "0"], "--minutes: must lie in [0.1, 120] minutes, got 0"),
    (["--minutes", "1e-6"], "--minutes: must lie in [0.1, 120] minutes"),
    (["--minutes", "inf"], "--minutes: must be a finite number, got inf"),
    (["--seed", "-1"], "argument --seed: must be an integer from 0 to"),
    (["--jobs", "0"], "argument --jobs: must be an integer from 1 to"),
])
def test_generate_rejects_bad_arguments(argv, text, tmp_path, capsys):
    out = tmp_path / "new"
    status, _, err = run_cli("data", "generate", "--out", out, *argv)
    assert status == 2 and len(err) == 1 and text in err[0], err
    assert not out.exists()


def test_generate_refuses_a_folder_in_use_and_overwrite_keeps_one_run(tmp_path, capsys):
    """An earlier run's recording 02 and a user's note: refused as they are; --overwrite writes 01
    and removes the stale 02 (a mixed-seed data set never arises), the note stays."""
    stale = ["02_recordingMeta.csv", "02_tracks.csv", "02_tracksMeta.csv"]
    for name in stale + ["notes.txt"]:
        (tmp_path / name).write_text("old\n")
    argv = ["data", "generate", "--out", str(tmp_path), "--minutes", str(MINUTES), "--seed", "5", "--jobs", "4"]
    assert main(argv) == 2
    assert "already holds recordings (02_recordingMeta.csv" in capsys.readouterr().err
    assert sorted(os.listdir(tmp_path)) == stale + ["notes.txt"]
    assert main(argv + ["--overwrite"]) == 0
    assert sorted(os.listdir(tmp_path)) == ["01_recordingMeta.csv", "01_tracks.csv", "01_tracksMeta.csv",
                                            "notes.txt"]


def test_lane_change_is_smooth_and_human_paced():
    """One car on an empty road told to move one lane left: minimum-jerk over T = 5 s."""
    road = FastRoad(lanes=3, lane_width=3.75, length=1000.0, np_random=np.random.RandomState(0))
    driver = Driver(length=4.5, width=1.9, desired_speed=30.0, time_gap=1.2, lane_change_time=5.0,
                    is_truck=False)
    car = HighwayCar.from_driver(road, [10.0, 7.5], 30.0, driver, timer=0.5)
    car.enable_lane_change = False
    road.vehicles.append(car)
    car.target_lane_index = ("a", "b", 1)
    y = []
    for _ in range(200):  # 8 s at 25 Hz
        road.act()
        road.step(1 / 25)
        y.append(car.position[1])
    y = np.array(y)
    ay = np.gradient(np.gradient(y, 1 / 25), 1 / 25)
    assert abs(y[-1] - 3.75) < 0.05                          # arrived in the target lane
    assert abs(y[int(2.5 * 25)] - (7.5 + 3.75) / 2) < 0.3    # half way at T / 2
    assert 0.6 < np.abs(ay[3:-3]).max() < 1.6                # 5.77 * 3.75 / 25 = 0.87 m/s^2


def test_queue_head_fills_the_road_at_equilibrium_gaps():
    """A congested carriageway starts full: in every lane, bumper-to-bumper gaps of s0 + v T at
    the head's mean speed, from the exit back to the entry; the head's speed swings per lane."""
    head = QueueHead(start=570.0, speed=15.0, amplitude=4.0, period=120.0, phases=(0.0, np.pi / 2))
    config = CarriagewayConfig(lanes=2, length=670.0, flow=0.0, truck_share=0.0, head=head,
                               car_acceleration=2.5)
    sim = CarriagewaySim(config, np.random.default_rng(0), 1 / 25)
    for lane in (0, 1):
        cars = sorted((v for v in sim.road.vehicles if v.lane_index[2] == lane),
                      key=lambda v: -v.position[0])
        assert len(cars) > 20 and all(v.speed == 15.0 and v.COMFORT_ACC_MAX == 2.5 for v in cars)
        assert cars[0].position[0] + cars[0].LENGTH / 2 < 670.0 - EXIT_MARGIN - 2.5
        for front, rear in zip(cars[:-1], cars[1:]):
            gap = front.position[0] - front.LENGTH / 2 - rear.position[0] - rear.LENGTH / 2
            np.testing.assert_allclose(gap, rear.DISTANCE_WANTED + 15.0 * rear.TIME_WANTED)
        assert cars[-1].position[0] - cars[-1].LENGTH / 2 >= 0.0
    assert head.limit(30.0, 0) == pytest.approx(19.0) and head.limit(30.0, 1) == pytest.approx(15.0)


def test_congested_regime_is_a_slow_queue_of_cars(tmp_path):
    assert set(recording.REGIMES) == {"free", "congested"}
    assert main(["data", "generate", "--out", str(tmp_path), "--minutes", str(MINUTES),
                 "--seed", "5", "--regime", "congested"]) == 0
    (rec,) = read_folder(str(tmp_path))
    assert len(rec.upper_markings) == len(rec.lower_markings) == 6  # 5 lanes per carriageway
    speeds = []
    for track in rec.tracks:
        assert track.vehicle_class == "Car"
        rt = to_road_frame(track, rec)
        speeds.append(rt.velocity[:, 0])
    speeds = np.concatenate(speeds)
    assert speeds.min() >= -0.05 and speeds.max() < 30.0 and np.median(speeds) < 20.0
