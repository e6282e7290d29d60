"""`warpfrs data import-commonroad` on small scenarios written with commonroad-io itself.

Each scenario's road-frame truth is known in closed form: a straight three-lane road turned by
30 degrees with one car changing lanes along a minimum-jerk profile and a truck keeping its lane;
a circular two-lane road; a road with one lane per direction. The recordings are read back with
the project's own reader, road-frame conversion and sample extraction.
"""
import os
import sys

import numpy as np
import pytest

pytest.importorskip("commonroad")

from commonroad.common.file_writer import CommonRoadFileWriter  # noqa: E402
from commonroad.common.util import FileFormat  # noqa: E402
from commonroad.common.writer.file_writer_interface import OverwriteExistingFile  # noqa: E402
from commonroad.geometry.obstacle_shapes.rect_obstacle_shape import RectObstacleShape  # noqa: E402
from commonroad.planning.planning_problem import PlanningProblemSet  # noqa: E402
from commonroad.prediction.prediction import TrajectoryPrediction  # noqa: E402
from commonroad.scenario.lanelet import Lanelet, LaneletType  # noqa: E402
from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType, StaticObstacle  # noqa: E402
from commonroad.scenario.scenario import Scenario, ScenarioID  # noqa: E402
from commonroad.scenario.state import InitialState, KSState  # noqa: E402
from commonroad.scenario.trajectory import Trajectory  # noqa: E402

from predictor.data.highd import read_folder  # noqa: E402
from predictor.data.road_frame import lane_bounds, to_road_frame  # noqa: E402
from predictor.data.samples import LEFT, extract  # noqa: E402
from warpfrs.cli import main  # noqa: E402

DT = 0.1           # s, scenario time step
W = 3.5            # m, lane width
HEADING = np.pi / 6  # rad, direction of the straight road in the world
START = np.array([-40.0, 25.0])  # m, world position of the straight road's start (right edge)
CHANGE = (3.02, 7.02)  # s, the car's lane change: minimum-jerk over 4 s, one lane to the left
R_RIGHT = 207.0    # m, radius of the circular road's right edge (it turns left)


# --- scenario building --------------------------------------------------------------------------

def lanelet(lid, right, left, left_id=None, right_id=None, succ=(), pred=(), same=True):
    """A lanelet from its right and left boundaries, (n, 2) m each, vertex by vertex."""
    return Lanelet(left, (left + right) / 2, right, lid, predecessor=list(pred),
                   successor=list(succ), adjacent_left=left_id,
                   adjacent_left_same_direction=None if left_id is None else same,
                   adjacent_right=right_id,
                   adjacent_right_same_direction=None if right_id is None else True,
                   lanelet_type={LaneletType.HIGHWAY})


def vehicle(oid, positions, kind=ObstacleType.CAR, size=(4.5, 1.8), first_step=0):
    """A dynamic obstacle driving through ``positions`` (T, 2) m, one per time step."""
    heading = np.unwrap(np.arctan2(*np.gradient(positions, axis=0).T[::-1]))
    shape = RectObstacleShape(length=size[0], width=size[1])
    init = InitialState(time_step=first_step, position=positions[0], orientation=heading[0],
                        velocity=0.0, acceleration=0.0, yaw_rate=0.0, slip_angle=0.0)
    states = [KSState(time_step=first_step + i, position=p, orientation=h, velocity=0.0,
                      steering_angle=0.0)
              for i, (p, h) in enumerate(zip(positions, heading)) if i > 0]
    return DynamicObstacle(oid, kind, shape, init,
                           TrajectoryPrediction(Trajectory(first_step + 1, states), shape))


def write(path, lanelets, obstacles, version="2020a"):
    """Write a CommonRoad XML file (the format version attribute rewritten when not 2020a)."""
    scenario = Scenario(DT, ScenarioID.from_benchmark_id(f"ZAM_{path.stem}-1_1_T-1", "2020a"))
    scenario.add_objects(lanelets)
    scenario.add_objects(obstacles)
    CommonRoadFileWriter(scenario, PlanningProblemSet(), "warpfrs tests", "-", "hand-made",
                         set(), file_format=FileFormat.XML).write_to_file(
        str(path), OverwriteExistingFile.ALWAYS)
    if version != "2020a":
        path.write_text(path.read_text().replace('commonRoadVersion="2020a"',
                                                 f'commonRoadVersion="{version}"'))
    return str(path)


def straight_world(x, y):
    """World position of road-frame (x along the road, y left of its right edge), m."""
    along = np.array([np.cos(HEADING), np.sin(HEADING)])
    left = np.array([-along[1], along[0]])
    return START + np.multiply.outer(x, along) + np.multiply.outer(y, left)


def minimum_jerk(t, t0, t1, distance):
    """Lateral offset (m) and speed (m/s) of a minimum-jerk move of ``distance`` over [t0, t1]."""
    tau = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return (distance * (10 * tau**3 - 15 * tau**4 + 6 * tau**5),
            distance / (t1 - t0) * (30 * tau**2 - 60 * tau**3 + 30 * tau**4))


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """Three lanes of 3.5 m, each two lanelets of 150 m (successors); car 1 from lane 0 to lane 1
    at 25 m/s, truck 2 in lane 2 at 20 m/s, 10 s each."""
    path = tmp_path_factory.mktemp("cr") / "straight.xml"
    t = np.arange(100) * DT
    lanes = []
    for k in range(3):
        for part in range(2):
            lid = 1 + k + 3 * part
            x = np.linspace(150.0 * part, 150.0 * (part + 1), 16)
            lanes.append(lanelet(lid, straight_world(x, k * W), straight_world(x, (k + 1) * W),
                                 left_id=lid + 1 if k < 2 else None,
                                 right_id=lid - 1 if k > 0 else None,
                                 succ=[lid + 3] if part == 0 else (),
                                 pred=[lid - 3] if part == 1 else ()))
    shift, _ = minimum_jerk(t, *CHANGE, W)
    car = vehicle(101, straight_world(20.0 + 25.0 * t, W / 2 + shift))
    truck = vehicle(102, straight_world(60.0 + 20.0 * t, 2.5 * W), ObstacleType.TRUCK, (12.0, 2.5))
    return write(path, lanes, [car, truck])


@pytest.fixture(scope="module")
def curved(tmp_path_factory):
    """Two lanes of 3.5 m on a left-turning circle (right edge radius 207 m, 1 rad): car 1 in the
    inner lane (centre radius 201.75 m) at 20 m/s, car 2 in the outer lane (205.25 m) at 25 m/s,
    7 s each."""
    path = tmp_path_factory.mktemp("cr") / "curved.xml"
    angle = np.linspace(0.0, 1.0, 101)

    def world(radius, theta):  # circle around the origin, driven counter-clockwise
        return radius * np.stack([np.sin(theta), -np.cos(theta)], axis=-1)

    lanes = [lanelet(1, world(R_RIGHT, angle), world(R_RIGHT - W, angle), left_id=2),
             lanelet(2, world(R_RIGHT - W, angle), world(R_RIGHT - 2 * W, angle), right_id=1)]
    t = np.arange(70) * DT
    inner, outer = R_RIGHT - 1.5 * W, R_RIGHT - 0.5 * W
    cars = [vehicle(101, world(inner, (10.0 + 20.0 * t) / inner)),
            vehicle(102, world(outer, (30.0 + 25.0 * t) / outer))]
    return write(path, lanes, cars)


def import_to(out, *paths, extra=()):
    return main(["data", "import-commonroad", *map(str, paths), "-o", str(out), *extra])


def road_tracks(folder):
    (rec,) = read_folder(str(folder))
    return rec, {t.id: to_road_frame(t, rec) for t in rec.tracks}


# --- tests --------------------------------------------------------------------------------------

@pytest.mark.parametrize("rate", [10, 25])
def test_straight_road_lane_change(straight, tmp_path, rate):
    assert import_to(tmp_path, straight, extra=["--frame-rate", str(rate)]) == 0
    rec, tracks = road_tracks(tmp_path)
    assert rec.frame_rate == rate
    np.testing.assert_allclose(lane_bounds(rec, 2), [0.0, W, 2 * W, 3 * W])
    car, truck = tracks[1], tracks[2]
    assert (car.direction, truck.direction) == (2, 2)
    assert not car.is_truck and truck.is_truck
    assert (car.length, car.width, truck.length, truck.width) == (4.5, 1.8, 12.0, 2.5)
    t = (car.frame - 1) / rate
    np.testing.assert_allclose(t[[0, -1]], [0.0, np.floor(9.9 * rate + 1e-9) / rate], atol=1e-9)
    shift, lateral_speed = minimum_jerk(t, *CHANGE, W)
    np.testing.assert_allclose(car.position[:, 0], 20.0 + 25.0 * t, atol=0.02)
    np.testing.assert_allclose(car.position[:, 1], W / 2 + shift, atol=0.02)
    np.testing.assert_allclose(car.velocity[:, 0], 25.0, atol=0.01)
    np.testing.assert_allclose(car.velocity[:, 1], lateral_speed, atol=0.05)
    np.testing.assert_allclose(truck.position[:, 0], 60.0 + 20.0 * t, atol=0.02)
    np.testing.assert_allclose(truck.position[:, 1], 2.5 * W, atol=0.01)
    np.testing.assert_allclose(truck.velocity, [[20.0, 0.0]] * len(t), atol=0.01)
    # the centre crosses the marking at 5.02 s: lane 0 up to 5.0 s, lane 1 from the next frame
    assert np.array_equal(car.lane, (t > 5.02).astype(int)) and np.all(truck.lane == 2)

    s = extract([str(tmp_path)], progress=False)
    mine = s["vehicle_id"] == 1
    ts = (s["frame"][mine] - 1) / rate
    np.testing.assert_allclose(ts[[0, -1]], [2.0, t[-1] - 2.0], atol=1e-9)  # 2 s either side
    expect_left = (ts > 5.02 - 2.0 - 1e-9) & (ts < 5.02)  # the change within (t, t + 2 s]
    assert np.array_equal(s["label"][mine] == LEFT, expect_left) and expect_left.sum() > 10
    before = mine & (s["frame"] == s["frame"][mine][0])
    assert s["can_left"][before].all() and not s["can_right"][before].any()
    lorry = s["vehicle_id"] == 2
    assert not s["can_left"][lorry].any() and s["can_right"][lorry].all()
    np.testing.assert_allclose(s["lane_dev"][lorry], 0.0, atol=0.01)
    assert (s["label"][lorry] == 0).all()


def test_curved_road_arc_length_and_lanes(curved, tmp_path):
    assert import_to(tmp_path, curved) == 0
    rec, tracks = road_tracks(tmp_path)
    np.testing.assert_allclose(lane_bounds(rec, 2), [0.0, W, 2 * W])
    inner, outer = tracks[1], tracks[2]
    reference = R_RIGHT - 0.5 * W  # the outer lane's centre: the longest chain
    t = (inner.frame - 1) / rec.frame_rate
    # x is arc length on the reference line; the inner lane's vehicle covers it faster
    np.testing.assert_allclose(inner.position[:, 0],
                               (10.0 + 20.0 * t) / (R_RIGHT - 1.5 * W) * reference, atol=0.01)
    np.testing.assert_allclose(inner.velocity[:, 0], 20.0 * reference / (R_RIGHT - 1.5 * W),
                               atol=0.01)
    np.testing.assert_allclose(inner.position[:, 1], 1.5 * W, atol=0.02)
    np.testing.assert_allclose(outer.position[:, 0], 30.0 + 25.0 * t, atol=0.01)
    np.testing.assert_allclose(outer.position[:, 1], 0.5 * W, atol=0.02)
    np.testing.assert_allclose(outer.velocity, [[25.0, 0.0]] * len(t), atol=0.01)
    assert np.all(inner.lane == 1) and np.all(outer.lane == 0)
    s = extract([str(tmp_path)], progress=False)
    assert (s["label"] == 0).all()


def test_both_directions(tmp_path):
    """One lane each way (neighbours of opposite direction): two carriageways, each driven +x
    in its road frame; the eastward lane is the longer one, hence the lower carriageway."""
    x = np.linspace(0.0, 220.0, 12)
    east = lanelet(1, straight_world(x, 0.0), straight_world(x, W), left_id=2, same=False)
    back = x[-2::-1]
    west = lanelet(2, straight_world(back, 2 * W), straight_world(back, W), left_id=1, same=False)
    t = np.arange(60) * DT
    cars = [vehicle(101, straight_world(10.0 + 20.0 * t, W / 2)),
            vehicle(102, straight_world(150.0 - 15.0 * t, 1.5 * W))]
    path = write(tmp_path / "twoways.xml", [east, west], cars)
    assert import_to(tmp_path / "out", path) == 0
    rec, tracks = road_tracks(tmp_path / "out")
    # ids by first appearance, the upper carriageway first on a tie
    westward, eastward = tracks[1], tracks[2]
    assert (westward.direction, eastward.direction) == (1, 2)
    np.testing.assert_allclose(eastward.velocity, [[20.0, 0.0]] * 60, atol=0.01)
    np.testing.assert_allclose(westward.velocity, [[15.0, 0.0]] * 60, atol=0.01)
    np.testing.assert_allclose(eastward.position[:, 0], 10.0 + 20.0 * t, atol=0.02)
    # upper carriageway: x = arc length - reference length (200 m), so image x = 200 - arc length
    np.testing.assert_allclose(westward.position[:, 0], (50.0 + 15.0 * t) - 200.0, atol=0.02)
    np.testing.assert_allclose(westward.position[:, 1], W / 2, atol=0.01)


def test_bad_files_are_reported_and_skipped(straight, tmp_path, capsys):
    x = np.array([0.0, 50.0])
    old = write(tmp_path / "old.xml", [lanelet(1, straight_world(x, 0.0), straight_world(x, W))],
                [], version="2018a")
    other = tmp_path / "other.xml"
    other.write_text("<osm version='0.6'><node id='1'/></osm>\n")
    out = tmp_path / "out"
    assert import_to(out, old, straight, other) == 0
    err = capsys.readouterr().err.splitlines()
    assert any(f"{old}: CommonRoad format version '2018a' is not supported" in e for e in err)
    assert any(f"{other}: not a CommonRoad scenario (root element <osm>)" in e for e in err)
    assert sorted(os.listdir(out)) == ["02_recordingMeta.csv", "02_tracks.csv",
                                       "02_tracksMeta.csv", "sources.csv"]
    assert (out / "sources.csv").read_text().splitlines() == [
        "recording,file,scenario_id", "02,straight.xml,ZAM_straight-1_1_T-1"]


def test_scenario_without_trajectories(tmp_path, capsys):
    x = np.linspace(0.0, 100.0, 5)
    road = [lanelet(1, straight_world(x, 0.0), straight_world(x, W))]
    parked = StaticObstacle(7, ObstacleType.PARKED_VEHICLE,
                            RectObstacleShape(length=4.0, width=2.0),
                            InitialState(time_step=0, position=straight_world(20.0, W / 2),
                                         orientation=HEADING))
    path = write(tmp_path / "empty.xml", road, [parked])
    assert import_to(tmp_path / "out", path) == 2
    err = capsys.readouterr().err
    assert f"{path}: no vehicle with a trajectory" in err
    assert err.strip().splitlines()[-1] == ("warpfrs data: none of the 1 files could be "
                                            "converted")
    assert not os.path.exists(tmp_path / "out" / "sources.csv")


def test_refuses_a_folder_with_recordings(straight, curved, tmp_path, capsys):
    out = tmp_path / "out"
    assert import_to(out, straight, curved) == 0
    capsys.readouterr()
    assert import_to(out, curved) == 2
    assert "already holds recordings" in capsys.readouterr().err
    assert import_to(out, curved, extra=["--overwrite"]) == 0  # replaces: 01 only, 02 removed
    assert sorted(n for n in os.listdir(out) if n.endswith("_recordingMeta.csv")) == [
        "01_recordingMeta.csv"]
    rec, tracks = road_tracks(out)
    assert sorted(tracks) == [1, 2] and len(rec.lower_markings) == 3
    assert import_to(tmp_path / "new", curved, extra=["--frame-rate", "12"]) == 2
    assert "multiple of 5 Hz" in capsys.readouterr().err


def test_missing_package_is_one_line(straight, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "commonroad", None)  # `import commonroad` fails
    assert import_to(tmp_path, straight) == 2
    assert capsys.readouterr().err.strip() == (
        "warpfrs data: CommonRoad files need the commonroad-io package (pip install commonroad-io)")
