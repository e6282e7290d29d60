"""P_SRS (`scenarios.crime`) on a cut of the CommonRoad NGSIM US-101 scenario USA_US101-20
(tests/fixtures/commonroad/README.md): it is `warpfrs assess` on the same scenario imported by
`warpfrs data import-commonroad`, for the recorded ego and for a ghost ego that closes in on a
recorded car; zero where the FRS cannot reach the plan; the CriMe subclass when CriMe is installed."""
import copy
import os

import numpy as np
import pytest

pytest.importorskip("commonroad")

from commonroad.common.file_reader import CommonRoadFileReader  # noqa: E402
from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile  # noqa: E402
from commonroad.common.util import FileFormat  # noqa: E402
from commonroad.prediction.prediction import TrajectoryPrediction  # noqa: E402
from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType  # noqa: E402
from commonroad.scenario.state import InitialState, KSState  # noqa: E402
from commonroad.scenario.trajectory import Trajectory  # noqa: E402

from predictor.api import Predictor  # noqa: E402
from predictor.data.commonroad.reading import read_scenario  # noqa: E402
from predictor.data.samples import load_scenes  # noqa: E402
from scenarios import assess, crime, neighbours, risk_loop  # noqa: E402
from warpfrs import Axis, Grid  # noqa: E402
from warpfrs.cli import main  # noqa: E402
from warpfrs.errors import InputError  # noqa: E402

FIXTURE = os.path.join(os.path.dirname(__file__), "fixtures", "commonroad", "USA_US101-20_2_T-1_cut.xml")
EGO, LEADER, BEHIND, ASIDE = 477, 472, 484, 476   # obstacle ids: the recorded ego, its leader, the car behind
STEP = 21          # time step assessed: recording frame 22, t = 2.2 s, an assessment time of `neighbours.select`
GHOST = 9001       # id of the ghost ego
# coarse, for speed; the US-101 speeds (7-13 m/s here) on the vx axis
GRID = Grid(Axis(-14.0, 10.0, 1.0, "grid.x"), Axis(-4.0, 4.0, 0.5, "grid.y"), Axis(0.0, 20.0, 0.8, "grid.vx"),
            Axis(-1.2, 1.2, 0.4, "grid.vy"), "moving")


@pytest.fixture(scope="module")
def engine():
    return risk_loop.make_engine("cpu", GRID)


@pytest.fixture(scope="module")
def predictor():
    return Predictor.load()


def states(obstacle) -> dict:
    return {s.time_step: s for s in [obstacle.initial_state, *obstacle.prediction.trajectory.state_list]}


def ghost(scenario, oid: int, lead: float, pace: float, first: int = STEP, steps: int = 21) -> DynamicObstacle:
    """A car on the path of obstacle ``oid``: at time step first + n (n = 0..steps - 1) where ``oid``
    is at time step first + lead + pace n (pace < 1: slower), with its shape."""
    other = scenario.obstacle_by_id(oid)
    own = states(other)
    ts = np.array(sorted(own), dtype=float)
    when = first + lead + pace * np.arange(steps)
    pos = np.stack([np.interp(when, ts, [own[t].position[c] for t in sorted(own)]) for c in (0, 1)], axis=1)
    heading = np.interp(when, ts, [own[t].orientation for t in sorted(own)])
    speed = pace * np.interp(when, ts, [own[t].velocity for t in sorted(own)])
    init = InitialState(time_step=first, position=pos[0].round(4), orientation=heading[0], velocity=speed[0],
                        acceleration=0.0, yaw_rate=0.0, slip_angle=0.0)
    rest = [KSState(time_step=first + n, position=pos[n].round(4), orientation=heading[n], velocity=speed[n],
                    steering_angle=0.0) for n in range(1, steps)]
    shape = copy.deepcopy(other.obstacle_shape)
    prediction = TrajectoryPrediction(Trajectory(first + 1, rest), shape)
    return DynamicObstacle(GHOST, ObstacleType.CAR, shape, init, prediction)


def with_ghost(tmp_path, *args) -> str:
    """The fixture with a ``ghost(*args)`` added, written as a CommonRoad file (read by both paths)."""
    scenario, problems = CommonRoadFileReader(FIXTURE).open()
    scenario.add_objects(ghost(scenario, *args))
    path = str(tmp_path / "ghost.xml")
    CommonRoadFileWriter(scenario, problems, "warpfrs tests", "-", "NGSIM US-101", set(),
                         file_format=FileFormat.XML).write_to_file(path, OverwriteExistingFile.ALWAYS)
    return path


def measure(path: str, ego: int, predictor, engine):
    return crime.P_SRS(crime.configuration(read_scenario(path), ego), predictor=predictor, engine=engine)


@pytest.fixture(scope="module")
def closing(tmp_path_factory) -> str:
    """The fixture with a ghost ego on the path of the car behind, 1 s ahead of it at half its pace."""
    return with_ghost(tmp_path_factory.mktemp("closing"), BEHIND, 10, 0.5)


@pytest.fixture(scope="module")
def recorded(predictor, engine):
    """P_SRS of the recorded ego (shared: every test computes before it reads)."""
    return measure(FIXTURE, EGO, predictor, engine)


def project_assess(path: str, ego: int, predictor, engine, tmp_path) -> dict:
    """obstacle id -> P_col at STEP of every neighbour of ``ego``, by `warpfrs data import-commonroad`
    and `scenarios.assess` on the recording it writes (ids matched by size and first frame)."""
    out = tmp_path / "recording"
    assert main(["data", "import-commonroad", path, "-o", str(out)]) == 0
    scenes = load_scenes([str(out)])
    scenario = read_scenario(path)
    key = {(round(o.obstacle_shape.length, 2), round(o.obstacle_shape.width, 2), o.initial_state.time_step + 1):
           o.obstacle_id for o in scenario.dynamic_obstacles}
    assert len(key) == len(scenario.dynamic_obstacles)
    ids = {t.id: key[(round(t.length, 2), round(t.width, 2), int(t.frame[0]))] for t in scenes[0].tracks}
    vid = next(k for k, o in ids.items() if o == ego)
    t = (STEP + 1) / 10
    a = assess.assess(neighbours.select(scenes, f"1:{vid}", t, t), predictor, engine, ("predicted",))
    assert np.all(a.row_times == t)
    return {ids[int(v)]: float(p) for v, p in zip(a.neighbour, a.p_col["predicted"])}


@pytest.mark.parametrize("case", ["recorded ego", "ghost closing in"])
def test_p_srs_is_assess_on_the_imported_scenario(case, predictor, engine, closing, tmp_path):
    path, ego, vehicle = (FIXTURE, EGO, LEADER) if case == "recorded ego" else (closing, GHOST, BEHIND)
    expected = project_assess(path, ego, predictor, engine, tmp_path)
    m = measure(path, ego, predictor, engine)
    everyone = m.compute(None, STEP, verbose=False)
    got = {vehicle: float(p) for vehicle, p in zip(m.assessed(), m.assessment.p_col["predicted"])}
    assert len(got) >= 3 and sorted(got) == sorted(expected)
    assert got == pytest.approx(expected, abs=1e-6)
    assert everyone == pytest.approx(1.0 - np.prod(1.0 - np.array(list(expected.values()))), abs=1e-6)
    assert 0.0 <= everyone <= 1.0
    assert m.compute(vehicle, STEP, verbose=False) == pytest.approx(expected[vehicle], abs=1e-6)
    assert m.compute_criticality(STEP, verbose=False) == pytest.approx(everyone, abs=1e-12)
    if case == "ghost closing in":   # the car behind runs into the slower ghost within 2 s
        assert expected[BEHIND] > 0.5 and everyone >= expected[BEHIND]


def test_zero_where_the_frs_cannot_reach_the_plan(predictor, engine, recorded, tmp_path, capsys):
    path = with_ghost(tmp_path, BEHIND, -20, 1.0)   # 2 s behind the car behind, at its pace
    m = measure(path, GHOST, predictor, engine)
    assert m.compute(LEADER, STEP) == 0.0           # about 60 m ahead
    assert "collision probability via stochastic reachable sets of vehicle 472 with ego 9001" in capsys.readouterr().out
    assert recorded.compute(ASIDE, STEP, verbose=False) == 0.0   # two lanes to the right


def test_the_import_keeps_every_obstacle_with_its_own_track(recorded):
    m = recorded
    scenario = read_scenario(FIXTURE)
    assert sorted(m.tracks) == sorted(o.obstacle_id for o in scenario.dynamic_obstacles)
    for o in scenario.dynamic_obstacles:
        s, k = m.tracks[o.obstacle_id]
        track = m.scenes[s].tracks[k]
        assert (track.length, track.width) == pytest.approx((o.obstacle_shape.length, o.obstacle_shape.width), abs=1e-2)
        assert track.frame[0] == o.initial_state.time_step + 1


def test_errors_name_the_vehicle_and_the_time_step(predictor, engine, closing):
    with pytest.raises(InputError, match="vehicle 9001: not in the scenario at time step 20"):
        measure(closing, EGO, predictor, engine).compute(GHOST, 20)  # the ghost starts at 21
    m = measure(FIXTURE, EGO, predictor, engine)
    for vehicle, step, words in ((LEADER, 30, "ego 477: no state with 2 s of recorded future at time step 30"),
                                 (LEADER, 5, "vehicle 472: no 2 s of recorded history at time step 5"),
                                 (12345, STEP, "vehicle 12345: not in the scenario"),
                                 (EGO, STEP, "vehicle 477: is the ego")):
        with pytest.raises(InputError, match=words):
            m.compute(vehicle, step, verbose=False)
    with pytest.raises(InputError, match="the ego vehicle 12345 is not in the scenario"):
        crime.P_SRS(crime.configuration(read_scenario(FIXTURE), 12345), predictor=predictor, engine=engine)
    config = crime.configuration(read_scenario(FIXTURE), EGO)
    config.scenario = None
    with pytest.raises(InputError, match="configuration: no scenario"):
        crime.P_SRS(config, predictor=predictor, engine=engine)
    for call in (m.visualize, m.assessed):
        with pytest.raises(InputError, match="compute first"):
            call()
    with pytest.raises(InputError, match="not 1 / \\(a multiple of 5 Hz\\)"):
        crime.frame_rate(0.03)


def test_visualize_draws_each_vehicle_frs(predictor, engine, closing, tmp_path):
    m = measure(closing, GHOST, predictor, engine)
    m.compute(None, STEP, verbose=False)
    path = tmp_path / "p_srs.png"
    fig = m.visualize(str(path))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ax = fig.axes[0]
    assert len(ax.collections) == len(m.assessment.rows) >= 3   # one FRS mesh per vehicle in reach
    assert f"P_SRS = {m.value:.4f} at time step {STEP}" in ax.get_title()


def test_crime_subclass(predictor, engine, recorded):
    pytest.importorskip("commonroad_crime", reason="commonroad-crime is not installed (pip install -e '.[crime]')")
    from commonroad_crime.data_structure.base import CriMeBase
    from commonroad_crime.data_structure.configuration import CriMeConfiguration
    from commonroad_crime.data_structure.type import TypeProbability

    config = CriMeConfiguration()
    config.update(ego_id=EGO, sce=CommonRoadFileReader(FIXTURE).open(lanelet_assignment=True)[0])
    m = crime.P_SRS(config, predictor=predictor, engine=engine)
    assert isinstance(m, CriMeBase) and m.measure_name == TypeProbability.P_SRS
    assert m.compute(None, STEP, verbose=False) == recorded.compute(None, STEP, verbose=False)
    with pytest.raises(InputError, match="P_SRS takes a CriMeConfiguration"):
        plain = crime.Configuration()
        plain.update(ego_id=EGO, sce=read_scenario(FIXTURE))
        crime.P_SRS(plain, predictor=predictor, engine=engine)
    with pytest.raises(InputError, match="lanelet_assignment=True"):
        config.update(sce=read_scenario(FIXTURE))
        crime.P_SRS(config, predictor=predictor, engine=engine)
