"""The guardian in closed loop: plans, the TTC rule, the choice of the lowest-risk plan, the
episodes' physics, the thresholds' shared runs and the command's JSON rows."""
import json

import numpy as np
import pytest
from fake_predictor import RecordingPredictor
from rerun_rows import at_times, read_rows

from scenarios.approaches import Approaches
from scenarios.guardian import candidates as plans
from scenarios.guardian import persistence, systems
from scenarios.guardian.episodes import LENGTH, WIDTH, Episode, build
from scenarios.guardian.loop import HOLD, run_episode
from scenarios.guardian.observe import to_road
from scenarios.guardian.run import parse_plan
from scenarios.risk_loop import STEPS, make_engine
from warpfrs import Axis, Grid, Inputs
from warpfrs.cli import main
from warpfrs.collision import Vehicle, combine
from warpfrs.errors import InputError

GRID = Grid(Axis(-14.0, 10.0, 2.0, "grid.x"), Axis(-4.0, 4.0, 1.0, "grid.y"), Axis(0.0, 40.0, 2.0, "grid.vx"),
            Axis(-2.5, 2.5, 0.5, "grid.vy"), "moving")
CRASHING_CUTIN = Episode("cutin", 5, 1)   # a crash-bound cut-in from the right that crashes unguarded


def test_plans_move_as_their_maneuver_says():
    start = np.array([0.0, 4.0, 20.0, 0.0])
    x, y, vx, vy = plans.motion(start, 0.0, 4.0, 2.0, [2.0])
    assert x[0] == pytest.approx(40.0) and vx[0] == pytest.approx(20.0)        # 20 m/s for 2 s is 40 m
    x, _, vx, _ = plans.motion(start, -5.0, 4.0, 2.0, [3.0, 5.0])              # stops after 4 s, 40 m, and stays
    assert x == pytest.approx([20 * 3 - 2.5 * 9, 40.0]) and vx == pytest.approx([5.0, 0.0])
    moving = np.array([0.0, 4.0, 20.0, 1.5])                                    # a lateral move under way
    _, y, _, vy = plans.motion(moving, 0.0, 8.0, 3.0, [1e-6, 3.0, 4.0])
    assert y == pytest.approx([4.0, 8.0, 8.0], abs=1e-5) and vy == pytest.approx([1.5, 0.0, 0.0], abs=1e-5)
    assert len(plans.candidate_set(0, 3)) >= 50 and len(plans.candidate_set(1, 3)) == 81


def test_the_plan_under_way_moves_sideways_where_one_started_afresh_every_decision_barely_does():
    start, change = np.array([0.0, 4.0, 25.0, 0.0]), plans.Maneuver(0.0, 0, 4.0)
    under_way, state = plans.Plan(start, change, 4.0), start
    for _ in range(5):                                            # 1 s of a 4-s lane change, both ways
        under_way.advance(0.2)
        state = np.array(plans.Plan(state, change, 4.0).advance(0.2))   # each start at zero lateral acceleration
    assert under_way.ahead() == pytest.approx(plans.positions(start, [change], 4.0, 1.0 + plans.TIMES)[0])
    moved, afresh = 4.0 - under_way.ahead([0.0])[0, 1], 4.0 - state[1]
    assert moved == pytest.approx(0.414, abs=1e-3) and afresh < moved / 2


def test_a_lane_change_is_drivable_only_within_grip_and_heading():
    maneuvers = [plans.Maneuver(-9.0, 0, 4.0), plans.Maneuver(-3.5, 0, 4.0), plans.Maneuver(-7.0, 0, 2.0),
                 plans.Maneuver(0.0, 0, 2.0), plans.Maneuver(-9.0, 1, 2.0)]
    fast, slow = np.array([0.0, 4.0, 25.0, 0.0]), np.array([0.0, 4.0, 8.0, 0.0])
    # 4 m in 4 s peaks at 1.44 m/s^2 and 1.88 m/s sideways, in 2 s at 5.77 and 3.75
    assert plans.drivable(fast, maneuvers, 1, 4.0).tolist() == [False, True, False, True, True]
    # at 8 m/s braking at 3.5 for 4 s stops; keeping 8 m/s allows 1.62 m/s sideways (0.2 rad), not 3.75
    assert plans.drivable(slow, maneuvers, 1, 4.0).tolist() == [False, False, False, False, True]
    assert plans.drivable(slow, [plans.Maneuver(0.0, 0, 4.0)], 1, 4.0).tolist() == [False]
    assert plans.drivable(slow + [0, 0, 2.0, 0], [plans.Maneuver(0.0, 0, 4.0)], 1, 4.0).tolist() == [True]


def test_the_ttc_rule_brakes_below_its_threshold():
    world = build(Episode("clean", 0, 0))
    ego = world.ego
    ahead, merging = world.others[:2]
    ahead.position, ahead.speed, ahead.heading = ego.position + [25.0, 0.0], ego.speed - 10.0, 0.0
    assert systems.time_to_collision(ego, [ahead]) == pytest.approx((25.0 - LENGTH) / 10.0)   # 2 s
    rule = systems.TTCRule()
    assert rule.triggered(2.0, 2.5) and not rule.triggered(2.0, 2.0)
    decision = rule.act(world, None, 2.0)
    assert decision.maneuver.accel == -systems.AEB_DECEL and decision.maneuver.lane == ego.lane_index[2]
    merging.position, merging.speed = ego.position + [30.0, 4.0], ego.speed - 5.0
    merging.heading = 0.0
    assert systems.time_to_collision(ego, [merging]) == np.inf                  # beside, keeping its lane
    merging.heading = -0.1                                                       # toward the ego's lane
    closing = ego.speed - merging.velocity[0]
    assert systems.time_to_collision(ego, [merging]) == pytest.approx((30.0 - LENGTH) / closing)


def test_an_unguarded_crash_bound_cut_in_crashes_and_the_ttc_rule_acts_at_its_threshold():
    alone = run_episode(CRASHING_CUTIN, systems.Unguarded())[0]
    p = CRASHING_CUTIN.params()
    assert alone.crashed and p["t_start"] < alone.crash_time < p["t_start"] + p["duration"] + 1.0
    ttc = run_episode(CRASHING_CUTIN, systems.TTCRule(), (2.0,), keep_frames=True)[0]
    values = [f["decision"].value for f in ttc.frames]
    acting = [f["decision"].maneuver is not None for f in ttc.frames]
    assert acting == held([v < 2.0 for v in values]) and any(acting) and ttc.interventions >= 1


def held(triggered: list) -> list:
    """Which decisions hold the ego, from which are at or above the threshold: from each one that
    is until the HOLD + 1-th in a row that is not."""
    out, calm = [], HOLD + 1
    for t in triggered:
        calm = 0 if t else calm + 1
        out.append(calm <= HOLD)
    return out


def test_the_nominal_driver_stops_behind_a_car_stopped_too_close_and_does_not_reverse():
    world = build(Episode("clean", 0, 0))
    ego, ahead = world.ego, world.others[0]
    ahead.position, ahead.speed, ahead.heading = ego.position + [LENGTH + 1.0, 0.0], 0.0, 0.0
    ahead.act, ahead.step = (lambda action=None: None), (lambda dt: None)     # it stands
    ego.speed, world.time, x = 2.0, 0.0, ego.position[0]
    for _ in range(20):
        world.step(0.1)
        assert ego.speed >= 0.0 and ego.position[0] >= x - 1e-9     # IDM brakes at its most, then stands
        x = ego.position[0]
    assert ego.speed == 0.0


def test_thresholds_sharing_a_run_give_what_each_gives_alone():
    rule, episode = systems.TTCRule(), CRASHING_CUTIN
    shared = [o.record() for o in run_episode(episode, rule, (0.5, 2.0, 4.0))]
    alone = [run_episode(episode, rule, (t,))[0].record() for t in (0.5, 2.0, 4.0)]
    assert shared == alone and shared[0] != shared[2]


@pytest.fixture(scope="module")
def guardian():
    engine = make_engine("cpu", GRID)
    approaches = Approaches(engine, ("predicted",), "product", batch=8, steps=STEPS, ego=Vehicle(LENGTH, WIDTH))
    return systems.RiskGuardian("predicted", approaches, RecordingPredictor(left_ay=0.8))


def packed(rgb) -> int:
    """A Rerun colour as the recording stores it: 0xRRGGBBAA, opaque."""
    r, g, b = rgb
    return (r << 24) | (g << 16) | (b << 8) | 255


def test_the_guardian_takes_the_lowest_risk_candidate_and_records_them(guardian, tmp_path):
    from scenarios import rerun_log
    from scenarios.guardian.recording import write_episode
    from scenarios.rerun_log import risk_colour

    out = run_episode(CRASHING_CUTIN, guardian, (0.05,), keep_frames=True)[0]
    acting = [f for f in out.frames if f["decision"].plans is not None]
    assert acting
    for d in (f["decision"] for f in acting):
        assert d.drivable[d.chosen] and d.risks[d.chosen] <= d.risks[d.drivable].min() + systems.TIE
    assert [f["decision"].plans is not None for f in out.frames] == held([f["decision"].value >= 0.05
                                                                          for f in out.frames])
    write_episode(str(tmp_path / "g.rrd"), CRASHING_CUTIN, "predicted", 0.05, out.frames)
    rows, root = read_rows(str(tmp_path / "g.rrd")), f"/{CRASHING_CUTIN.key}"
    assert f"{root}/world/ego" in rows and f"{root}/p_col/nominal" in rows
    colours = at_times(rows[f"{root}/world/candidates"], "LineStrips2D:colors")
    thin = at_times(rows[f"{root}/world/candidates"], "LineStrips2D:radii")
    chosen = {name: at_times(rows[f"{root}/world/chosen"], f"LineStrips2D:{name}")
              for name in ("colors", "radii", "labels", "strips")}
    assert len(colours) == len(acting)
    for frame in acting:   # each candidate in its risk's colour; the chosen one thicker, plan-coloured, labelled
        d, t = frame["decision"], round(frame["t"], 6)
        assert colours[t] == [packed(risk_colour(r)) for r in d.risks[d.drivable]]    # the drivable ones
        assert chosen["colors"][t] == [packed(rerun_log.COLOURS["ego_plan"])]
        assert chosen["radii"][t][0] > 2 * thin[t][0] and f"{d.risks[d.chosen]:.0%}" in chosen["labels"][t][0]
        np.testing.assert_allclose(chosen["strips"][t][0][1:], to_road(d.plans[d.chosen]), atol=1e-4)  # (from the ego)
    assert max(len(set(c)) for c in colours.values()) > 1          # risks differ, and so do the colours


def test_candidate_risks_are_the_risk_loop_s_own_per_plan(guardian):
    world = build(CRASHING_CUTIN)
    from scenarios.guardian.observe import History

    history = History(world.ego, world.others)
    history.sample()
    while world.time < 2.0 - 1e-9:
        world.step(0.1)
        world.step(0.1)
        history.sample()
    maneuvers = plans.candidate_set(1, 3)[::20]
    road = to_road(plans.positions(plans.start_state(world.ego), maneuvers, 4.0))

    def one_by_one(ego):   # one assess per candidate, vehicle by vehicle, with the ego box ego
        index = guardian.reachable(history, history.others, road, ego)
        origins, velocities = history.now(index)
        prediction = guardian.predictor.predict(history.features(index))
        out = []
        for plan in road:
            p_col = []
            for b, i in enumerate(index):
                state = [[0.0, 0.0, *velocities[b]]]
                relative = (plan - origins[b])[None, None]
                p_step, _ = guardian.approaches.assess(prediction, [b], state, [[0.0, 0.0]], relative,
                                                       [history.boxes[i]], names=["predicted"], egos=[ego])["predicted"]
                p_col.append(combine(p_step[0, 0]))
            out.append(1 - np.prod(1 - np.array(p_col)))
        return np.array(out)

    ego, wide = guardian.approaches.ego, Vehicle(LENGTH + 4.0, WIDTH + 1.0)
    alone = one_by_one(ego)
    assert np.max(alone) > 0.01
    np.testing.assert_allclose(guardian.risks(history, road), alone, atol=1e-6)
    margins = guardian.risks(history, road, [wide] * len(road))          # the margin box, as a decision scores it
    np.testing.assert_allclose(margins, one_by_one(wide), atol=1e-6)
    assert np.all(margins >= alone - 1e-9) and np.any(margins > alone + 1e-3)


def test_systems_and_thresholds_are_parsed_or_refused():
    assert parse_plan("ttc,none", ["ttc=2,1"]) == {"none": (None,), "ttc": (1.0, 2.0)}
    for names, thresholds in (("ttc,brake", ()), ("ttc", ["predicted=0.2"]), ("ttc", ["ttc=a"]), ("ttc", ["ttc=0"])):
        with pytest.raises(InputError):
            parse_plan(names, thresholds)


def test_the_command_writes_a_row_per_system_and_threshold(tmp_path, capsys):
    out = tmp_path / "guard.json"
    assert main(["guard", "--episodes", "1", "--clean", "1", "--systems", "none,ttc", "--thresholds", "ttc=1,3",
                 "--device", "cpu", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["systems"]
    assert [r["threshold"] for r in rows["none"]] == [None] and [r["threshold"] for r in rows["ttc"]] == [1.0, 3.0]
    for row in rows["none"] + rows["ttc"]:
        assert row["hazard_episodes"] == 1 and row["clean_episodes"] == 1 and row["mean_speed"] > 15.0
        assert row["crashes"] in (0, 1) and row["false_interventions_per_100km"] >= 0.0
    assert main(["guard", "--systems", "ttc", "--rerun", str(tmp_path / "x.rrd"), "--device", "cpu"]) == 2
    assert "--rerun" in capsys.readouterr().err


def test_choose_takes_the_lowest_risk_then_the_widest_margin_then_the_gentlest():
    maneuvers = [plans.Maneuver(-9.0, 1, 2.0), plans.Maneuver(-2.0, 1, 2.0), plans.Maneuver(0.0, 0, 2.0),
                 plans.Maneuver(0.0, 1, 2.0)]
    risks, every = np.array([0.0, 0.0005, 0.0, 0.3]), np.ones(4, bool)
    assert systems.choose(risks, np.zeros(4), maneuvers, 1, every) == 1    # within TIE of the lowest, the least braking
    assert systems.choose(np.array([0.2, 0.1, 0.05, 0.3]), np.zeros(4), maneuvers, 1, every) == 2
    assert systems.choose(risks, np.array([0.05, 0.1, 0.3, 0.0]), maneuvers, 1, every) == 0   # the widest margin
    assert systems.choose(risks, np.zeros(4), maneuvers, 1, np.array([0, 0, 0, 1], bool)) == 3   # the drivable one


def test_the_recorded_episode_is_the_first_hazard_one_the_system_intervenes_in():
    from scenarios.commands.guard import intervened_episode

    episodes = [Episode("cutin", 0, 0), Episode("braking", 0, 0), Episode("clean", 0, 0)]
    plan = {"ttc": (2.0,), "predicted": (0.1, 0.3)}

    def result(calm: bool):
        return {"runs": {"predicted": [{"interventions": 0 if calm else 2}, {"interventions": 0}]}}

    results = {"cutin-0000": result(True), "braking-0000": result(False), "clean-0000": result(False)}
    assert intervened_episode(episodes, results, "predicted", 0.1, plan).key == "braking-0000"
    assert intervened_episode(episodes, results, "predicted", 0.3, plan).key == "cutin-0000"   # none: the first


BRAKING_GRID = Grid(Axis(-22.0, 10.0, 2.0, "grid.x"), Axis(-4.0, 4.0, 1.0, "grid.y"), Axis(0.0, 40.0, 2.0, "grid.vx"),
                    Axis(-2.5, 2.5, 0.5, "grid.vy"), "moving")
BRAKING_LEADER = Episode("braking", 1, 1)   # 3.6 m behind a leader braking at 8.5 m/s^2 from t = 0.03 s


def test_the_persistent_hypothesis_keeps_each_car_s_measured_braking_until_it_stands():
    first = RecordingPredictor(left_ay=0.8).predict({"hist": np.zeros((2, 1))})
    both = persistence.with_persistent(first, [[-7.5, 0.4], [1.0, -0.2]], [5.0, 20.0], 0.4)
    for name in ("weights", "mean", "std", "rho"):
        np.testing.assert_array_equal(getattr(both, name)[:2], getattr(first, name))
    # 5 m/s braking at 7.5: 2 m/s after a move, then the mean input that stops it in 0.4 s, then rest
    expected = np.array([[-7.5, -5.0, 0.0, 0.0, 0.0], [1.0] * 5])
    assert both.mean[2:, ..., 0] == pytest.approx(expected[:, :, None] * np.ones((2, STEPS, 3)))
    assert np.all(both.mean[2:, ..., 1] == 0.0) and np.all(both.std[2:] == persistence.STD)   # lateral speed kept
    assert np.all(both.weights[2:] == pytest.approx(1 / 3)) and np.all(both.rho[2:] == 0.0)
    np.testing.assert_allclose(persistence.mix(np.array([[0.1, 0.2, 0.5, 0.0]]), 0.25), [[0.2, 0.15]])


def braking_history(seconds: float):
    """The braking-leader episode's world and history ``seconds`` into it, the nominal driver driving."""
    from scenarios.guardian.observe import History

    world = build(BRAKING_LEADER)
    history = History(world.ego, world.others)
    history.sample()
    while world.time < seconds - 1e-9:
        world.step(0.1)
        world.step(0.1)
        history.sample()
    return world, history


def test_the_hedged_guardian_mixes_p_col_per_trajectory_and_sees_the_braking_leader():
    engine = make_engine("cpu", BRAKING_GRID, Inputs.braking(), persistence.CONSTRAINTS)
    approaches = Approaches(engine, ("predicted",), "product", batch=8, steps=STEPS, ego=Vehicle(LENGTH, WIDTH))
    predictor = RecordingPredictor(left_ay=0.0)
    hedged, predicted = (systems.RiskGuardian(n, approaches, predictor) for n in ("hedged", "predicted"))
    world, history = braking_history(0.6)
    nominal = to_road(plans.positions(plans.start_state(world.ego), [plans.nominal(world.ego)], 4.0))
    index = hedged.reachable(history, history.others, nominal)
    origins, velocities = history.now(index)
    accels = history.accelerations(index)
    assert accels[:, 0].min() < -5.0                                   # the leader is measured braking
    states = np.concatenate([np.zeros((len(index), 2)), velocities], axis=1)
    boxes = [history.boxes[i] for i in index]
    p_col = {}
    for name, prediction in (("predicted", predictor.predict(history.features(index))),
                             ("persistent", persistence.with_persistent(predictor.predict(history.features(index)),
                                                                        accels, velocities[:, 0], engine.dt))):
        rows = slice(None) if name == "predicted" else slice(len(index), None)
        cut = type(prediction)(*(getattr(prediction, f)[rows] for f in ("probs", "weights", "mean", "std", "rho")))
        p_col[name] = combine(systems.score(approaches, "predicted", cut, states, accels, boxes, origins, nominal))[0]
    w = persistence.WEIGHT
    expected = 1 - np.prod(1 - ((1 - w) * p_col["predicted"] + w * p_col["persistent"]))
    assert hedged.measure(world, history) == pytest.approx(expected, abs=1e-9)
    assert predicted.measure(world, history) == pytest.approx(1 - np.prod(1 - p_col["predicted"]), abs=1e-9)
    assert p_col["persistent"].max() > 0.5 > 0.05 > p_col["predicted"].max()   # keeps braking: a crash; else none


def test_the_guardian_s_grid_and_inputs_hold_a_car_braking_hard_for_the_whole_horizon():
    from scenarios.grids import select_grid

    grid, inputs = select_grid("braking"), Inputs.braking()
    assert grid == Grid.braking() and grid.shape == (33, 17, 101, 25) and grid.frame == "moving"
    assert np.isclose(grid.vy.centres, 0.0).any() and grid.vx.lo == 0.0
    assert grid.x.lo <= -0.5 * plans.HARDEST_BRAKE * (STEPS * 0.4) ** 2 - LENGTH / 2     # 18 m behind, plus a half box
    assert inputs.shape == (13, 7) and inputs.ax.lo == -plans.HARDEST_BRAKE
    assert Inputs.parse(inputs.as_dict()) == inputs


@pytest.mark.parametrize("vy, forward, stands", [((-0.4, 0.4), False, True),    # the guardian's: it stops
                                                ((-0.4, 0.4), True, False),     # forward motion: vx' <= 0 barred
                                                ((-0.3, 0.3), False, False)])   # no vy = 0 cell: heading bars vx < 1
def test_a_car_braking_to_a_standstill_stands_only_with_the_guardian_s_grid_and_constraints(vy, forward, stands):
    from warpfrs import Initial, PredictedModel, propagate
    from warpfrs.constraints import Constraints

    grid = Grid(Axis(-6.0, 4.0, 1.0, "grid.x"), Axis(-2.0, 2.0, 0.5, "grid.y"), Axis(0.0, 8.0, 0.4, "grid.vx"),
                Axis(*vy, 0.2, "grid.vy"), "moving")
    constraints = persistence.CONSTRAINTS if not forward else Constraints()
    engine = make_engine("cpu", grid, Inputs.braking(), constraints)
    a = persistence.persistent_accel([[-8.0, 0.0]], [2.0], STEPS, 0.4)[0]         # -5 stops it in one move
    model = PredictedModel(np.ones((STEPS, 1)), np.stack([a, np.zeros(STEPS)], -1)[:, None],
                           np.full((STEPS, 1, 2), persistence.STD), np.zeros((STEPS, 1)))
    result = propagate(model, Initial(state=[0.0, 0.0, 2.0, 0.0]), np.full((STEPS, 2), 50.0), engine=engine)
    at_rest = result.p[1:, :, :, 0].sum(axis=(1, 2, 3))                              # vx cell 0, per step
    slow = result.p[1:, :, :, grid.vx.centres < 1.0].sum(axis=(1, 2, 3, 4))
    if stands:
        assert at_rest[0] > 0.75 and at_rest.min() > 0.4   # (from rest, ax < 0 is barred: its share creeps on)
    else:
        assert at_rest.max() == 0.0 and (forward or slow.max() == 0.0)
