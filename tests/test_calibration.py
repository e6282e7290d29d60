"""Ghost-ego calibration on the hand-made highD fixture: draws seeded, outcomes by the collision
rule, every approach and both collision modes scored, one-line errors for bad arguments."""
import numpy as np
import pytest
from cli_run import run_cli
from fake_predictor import RecordingPredictor

from predictor.data.samples import frames_per_step, load_scenes
from scenarios import calibration, risk_loop
from warpfrs import Axis, Grid
from warpfrs.errors import InputError

FIXTURE = "tests/fixtures/highd"
GRID = Grid(Axis(-2, 56, 2, "grid.x"), Axis(-4, 4, 1, "grid.y"), Axis(20, 32, 0.4, "grid.vx"),
            Axis(-1.5, 1.5, 0.25, "grid.vy"))


@pytest.fixture(scope="module")
def scenes():
    return load_scenes([FIXTURE])


def test_draws_are_seeded_and_follow_the_recipe(scenes):
    def draw(seed):
        rng = np.random.default_rng(seed)
        rows = calibration.draw_vehicle_times(scenes, 12, 0.5, GRID, rng)
        return rows, calibration.draw_ghosts(scenes, rows, 7, rng)

    (rows, ghosts), (rows2, ghosts2) = draw(5), draw(5)
    assert np.array_equal(rows, rows2) and np.array_equal(ghosts.plans, ghosts2.plans)
    assert not np.array_equal(draw(6)[1].plans, ghosts.plans)
    assert (rows[:, 3] != 0).sum() == 6                      # half of them before a lane change
    tau = 0.4 * np.arange(1, 6)
    for n, (s, k, i, _) in enumerate(rows):
        track = scenes[s].tracks[k]
        plan = ghosts.plans[n]                                 # (G, K, 2) in the grid frame
        speed = (plan[:, -1, 0] - plan[:, 0, 0]) / (tau[-1] - tau[0])
        assert np.all(np.abs(speed - track.velocity[i, 0]) <= 4 + 1e-9)
        start = plan[:, 0, 0] - speed * tau[0]
        assert np.all((start >= -14 - 1e-9) & (start <= 22 + 1e-9))
        assert np.all(plan[:, :, 1] == plan[:, :1, 1])       # constant lateral position
        lane_y = plan[:, 0, 1] + track.position[i, 1]
        centres = (scenes[s].bounds[:-1] + scenes[s].bounds[1:]) / 2
        lanes = np.argmin(np.abs(lane_y[:, None] - centres[None]), axis=1)
        assert np.allclose(lane_y, centres[lanes]) and np.all(np.abs(lanes - track.lane[i]) <= 1)
        np.testing.assert_array_equal(ghosts.adjacent[n], lanes != track.lane[i])


def test_outcome_is_the_collision_rule(scenes):
    """Recompute every outcome from the recorded positions, step by step."""
    rng = np.random.default_rng(2)
    rows = calibration.draw_vehicle_times(scenes, 10, 0.3, GRID, rng)
    ghosts = calibration.draw_ghosts(scenes, rows, 30, rng)
    assert 0 < ghosts.outcome.sum() < ghosts.outcome.size
    for n, (s, k, i, _) in enumerate(rows):
        track = scenes[s].tracks[k]
        d = frames_per_step(scenes[s].recording)
        for g in range(30):
            hit = False
            for step in range(5):
                actual = track.position[i + 2 * d * (step + 1)] - track.position[i]
                dx, dy = np.abs(actual - ghosts.plans[n, g, step])
                hit |= dx < (track.length + 4.0) / 2 and dy < (track.width + 2.0) / 2
            assert hit == ghosts.outcome[n, g]


@pytest.mark.parametrize("collision, approaches, samples, ghosts", [
    ("product", ("predicted", "markov", "markov_measured"), 8, 5), ("first_hit", ("predicted", "markov"), 4, 3)])
def test_calibrate_scores_every_approach_the_same_way_twice(scenes, collision, approaches, samples, ghosts):
    engine = risk_loop.make_engine("cpu", GRID)
    args = (scenes, RecordingPredictor(), engine, samples, ghosts, 3, 0.5, approaches, collision)
    first = calibration.calibrate(*args, draws=50, progress=False)
    again = calibration.calibrate(*args, draws=50, progress=False)
    assert first["counts"] == again["counts"] and first["counts"]["ghosts"] == samples * ghosts
    for name in approaches:
        a, b = first["approaches"][name], again["approaches"][name]
        assert a["n"] == samples * ghosts and 0 <= a["brier"] <= 1 and a["brier"] == pytest.approx(b["brier"], abs=1e-9)
        assert a["intervals"]["brier"] == b["intervals"]["brier"]
        assert set(a["strata"]) == {"lane", "maneuver"} and set(a["strata"]["maneuver"]) <= {"keep", "lane_change"}


def test_too_many_samples_is_an_input_error(scenes):
    with pytest.raises(InputError, match="samples: 100000 vehicle-times asked"):
        calibration.draw_vehicle_times(scenes, 100_000, 0.4, GRID, np.random.default_rng(0))


@pytest.mark.parametrize("argv, text", [
    (["calibrate", "EMPTY"], "no NN_recordingMeta.csv files"),
    (["calibrate", "/no/such/folder"], "no such folder"),
    (["calibrate", FIXTURE, "--samples", "0"], "argument --samples: must be an integer from 1 to 100,000, got '0'"),
    (["calibrate", FIXTURE, "--ghosts", "-2"], "argument --ghosts: must be an integer from 1 to 10,000, got '-2'"),
    (["calibrate", FIXTURE, "--approaches", "predicted,psychic"], "--approaches: expected"),
    (["calibrate", FIXTURE, "--plot", "x.pdf"], "--plot x.pdf: expected a .png file"),
])
def test_bad_arguments_give_one_line(argv, text, capsys, tmp_path):
    (tmp_path / "empty").mkdir()
    argv = [str(tmp_path / "empty") if a == "EMPTY" else a for a in argv]
    status, _, err = run_cli(*argv)
    assert status == 2 and len(err) == 1 and text in err[0], err
