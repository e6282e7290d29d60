"""One episode in closed loop under one safety system.

highway-env steps at ``SIM_DT`` (road.act / road.step directly, not through an environment).
Every ``EVERY`` = 0.2 s from t = 0 the system decides on what it sees (``observe.History``); a
maneuver it returns is executed from the ego's state for the next 0.2 s (``candidates.Plan``),
or the plan under way goes on when the decision ``continues`` it. A system takes the ego at a
decision at or above its threshold (``system.triggered``) and hands it back at the ``HOLD`` + 1-th
decision in a row below it: a single calm decision halfway through a maneuver is not a safe
hand-back (the nominal plan is a model of the driver, not the driver). Then the nominal driver
drives again in the lane it is in (the plan the system assessed, ``candidates.nominal``). The
episode ends at its duration or when the ego crashes (highway-env's collision check).

Per episode (``Outcome``): whether and when the ego crashed; the distance it drove and its mean
speed; the minimum bumper gap to a vehicle ahead whose box overlaps the ego's laterally (0 after a
crash); hard brakes, the times its acceleration fell below -``HARD_BRAKE`` after being above;
interventions, the decisions that took over from the nominal driver after one that did not, and
the seconds under the system's control.
"""
import copy
from dataclasses import asdict, dataclass, field

import numpy as np

from scenarios.guardian.candidates import Plan, start_state
from scenarios.guardian.episodes import LANE_WIDTH, WARM_UP, build
from scenarios.guardian.observe import History
from scenarios.guardian.systems import Decision
from scenarios.risk_loop import EVERY

SIM_DT = 0.1      # s, highway-env's step
HOLD = 2          # decisions below its threshold a system still holds the ego for before it hands back
HARD_BRAKE = 4.0  # m/s^2


@dataclass
class Outcome:
    crashed: bool = False
    crash_time: float = None
    distance: float = 0.0
    duration: float = 0.0
    mean_speed: float = 0.0
    min_gap: float = np.inf
    hard_brakes: int = 0
    interventions: int = 0
    intervened_s: float = 0.0
    frames: list = field(default_factory=list)   # kept only when recording

    def record(self) -> dict:
        """JSON-ready, without the frames."""
        out = asdict(self)
        out.pop("frames")
        out["min_gap"] = None if not np.isfinite(self.min_gap) else round(float(self.min_gap), 3)
        return {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}


def front_gap(ego, others) -> float:
    """The bumper gap (m) to the nearest vehicle ahead whose box overlaps the ego's laterally."""
    best = np.inf
    for other in others:
        dx, dy = other.position - ego.position
        if dx > 0 and abs(dy) < (ego.WIDTH + other.WIDTH) / 2:
            best = min(best, dx - (ego.LENGTH + other.LENGTH) / 2)
    return best


@dataclass
class Branch:
    """One trajectory of an episode, shared by the thresholds in ``members`` (indices) while their
    decisions agree."""

    world: object
    history: History
    members: list
    outcome: Outcome = field(default_factory=Outcome)
    x0: float = None
    braking: bool = False
    guarded: bool = False
    calm: dict = field(default_factory=dict)   # member -> decisions in a row below its threshold


def run_episode(episode, system, thresholds=(None,), keep_frames: bool = False) -> list:
    """The ``Outcome`` of ``episode`` (an ``episodes.Episode``) under ``system`` (``systems.make``) at
    each of ``thresholds``. The thresholds share one simulation while their decisions agree, and
    it forks (a deep copy) at a decision where some would intervene and others not: every outcome
    is the one a run at that threshold alone gives, at the cost of the distinct trajectories."""
    world = build(episode)
    history = History(world.ego, world.others)
    history.sample()
    pending, done = [Branch(world, history, list(range(len(thresholds))))], {}
    ticks = int(round((WARM_UP + episode.duration) / EVERY))
    while pending:
        branch = pending.pop()
        while round((branch.world.time + WARM_UP) / EVERY) < ticks and not branch.world.ego.crashed:
            if branch.world.time > -1e-9:
                value = system.measure(branch.world, branch.history)
                calm = {m: 0 if system.triggered(value, thresholds[m]) else branch.calm.get(m, 0) + 1
                        for m in branch.members}
                acting = [m for m in branch.members if calm[m] == 0 or (branch.guarded and calm[m] <= HOLD)]
                if acting and len(acting) < len(branch.members):
                    fork = copy.deepcopy(branch)   # decides this tick again, from the same state
                    fork.members = acting
                    branch.members = [m for m in branch.members if m not in acting]
                    pending.append(fork)
                    acting = []
                branch.calm.update(calm)
                decision = system.act(branch.world, branch.history, value) if acting else Decision(None, value)
                _apply(branch, decision, keep_frames)
            _advance(branch)
        for m in branch.members:
            done[m] = _finish(branch)
    return [done[m] for m in range(len(thresholds))]


def _apply(branch: Branch, decision: Decision, keep_frames: bool) -> None:
    """Hand the ego to ``decision``'s maneuver for the next 0.2 s, or back to the nominal driver."""
    ego, out = branch.world.ego, branch.outcome
    branch.x0 = ego.position[0] if branch.x0 is None else branch.x0
    if decision.maneuver is None:
        if ego.plan is not None:
            ego.plan, ego.target_lane_index = None, ego.lane_index
    else:
        if not decision.continues:
            ego.plan = Plan(start_state(ego), decision.maneuver, LANE_WIDTH)
        out.interventions += not branch.guarded
        out.intervened_s += EVERY
    branch.guarded = decision.maneuver is not None
    if keep_frames:
        out.frames.append(_frame(branch.world, decision))


def _advance(branch: Branch) -> None:
    """0.2 s of highway-env steps, the gap and braking tallies, then a history sample."""
    world, out = branch.world, branch.outcome
    ego = world.ego
    for _ in range(int(round(EVERY / SIM_DT))):
        speed = ego.speed
        world.step(SIM_DT)
        hard = (ego.speed - speed) / SIM_DT < -HARD_BRAKE
        out.hard_brakes += hard and not branch.braking
        branch.braking = hard
        if world.time > 0:
            out.min_gap = min(out.min_gap, front_gap(ego, world.others))
        if ego.crashed:
            out.crashed, out.crash_time, out.min_gap = True, round(world.time, 3), 0.0
            break
    branch.history.sample()


def _finish(branch: Branch) -> Outcome:
    world, out = branch.world, copy.deepcopy(branch.outcome)
    out.duration = max(world.time, 0.0)
    x0 = world.ego.position[0] if branch.x0 is None else branch.x0
    out.distance = float(world.ego.position[0] - x0)
    out.mean_speed = out.distance / out.duration if out.duration else 0.0
    return out


def _frame(world, decision) -> dict:
    """What a recording draws of one decision: the time, the ego's, the hazard's (None without one)
    and the other vehicles' positions, the decision."""
    hazard = None if world.hazard is None else np.array(world.hazard.position)
    return {"t": world.time, "ego": np.array(world.ego.position), "hazard": hazard,
            "others": np.array([v.position for v in world.others if v is not world.hazard]), "decision": decision}
