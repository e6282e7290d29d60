"""The safety systems that supervise the nominal driver, each deciding every 0.2 s.

- ``none``: never intervenes.
- ``ttc``: the AEB baseline. Time-to-collision with the nearest vehicle ahead that is in the ego's
  path (its box overlaps the ego's laterally) or merging (in an adjacent lane, moving toward the
  ego's at more than ``MERGING_SPEED``): bumper gap / closing speed. Below the threshold (s) it
  brakes at ``AEB_DECEL`` in its lane; at or above it hands back.
- ``markov``, ``predicted``: P_col of the nominal plan (``candidates.nominal``) against every
  vehicle whose FRS can reach a plan (``RiskGuardian.reachable``), per vehicle by the product rule
  over the K steps and combined over the vehicles as 1 - prod_v (1 - P_col,v), on the zero-start
  Markov baseline or the predictor's mixture (``scenarios.approaches``). At or above the
  threshold (the alarm rule of ``scenarios.alarm``) it takes a plan of
  ``candidates.candidate_set`` or the plan under way, by ``choose``; the loop hands back after
  calm decisions (``loop.HOLD``).
- ``hedged``: ``predicted`` with each vehicle's P_col mixed per trajectory with that of the
  persistent hypothesis (``persistence``: it keeps braking as measured), weight
  ``persistence.WEIGHT``.
"""
from dataclasses import dataclass

import numpy as np

from scenarios.alarm import alarms
from scenarios.guardian import candidates as plans
from scenarios.guardian import persistence
from scenarios.guardian.episodes import LANE_WIDTH, LANES
from scenarios.guardian.observe import to_road
from warpfrs.collision import Vehicle, combine, half_extents

AEB_DECEL = plans.HARDEST_BRAKE  # m/s^2, the TTC rule's braking
MERGING_SPEED = 0.3              # m/s toward the ego's lane, what makes a car in the next lane a merging one
TIE = 1e-3                       # risks this close to the lowest count as equal
MARGIN = (2.0, 0.5)              # m added to the ego's box ahead and behind, and on each side: the choice's margin
SYSTEMS = ("none", "ttc", "markov", "predicted", "hedged")
APPROACH = {"markov": "markov", "predicted": "predicted", "hedged": "predicted"}   # P_col system -> its approach
RISK_SYSTEMS = tuple(APPROACH)
DEFAULT_THRESHOLDS = {"none": (None,), "ttc": (1.0, 2.0, 3.0), "markov": (0.1, 0.3, 0.6), "predicted": (0.1, 0.3, 0.6),
                      "hedged": (0.03, 0.1, 0.3)}


@dataclass
class Decision:
    """A system's decision at one time: ``maneuver`` to execute (None: the nominal driver drives),
    ``value`` what it was decided on (TTC in s, or the nominal plan's risk), and for a risk-based
    intervention the candidates' ``plans`` (G, K, 2) m in highway-env's frame, ``risks`` (G,),
    which are ``drivable`` (G,), the ``chosen`` index and whether it ``continues`` the plan under
    way (the last candidate, then) rather than starting its maneuver afresh."""

    maneuver: plans.Maneuver = None
    value: float = None
    plans: np.ndarray = None
    risks: np.ndarray = None
    chosen: int = None
    drivable: np.ndarray = None
    continues: bool = False


class Unguarded:
    """No system: the nominal driver alone."""

    name = "none"

    def measure(self, world, history):
        return None

    @staticmethod
    def triggered(value, threshold) -> bool:
        return False


def time_to_collision(ego, others) -> float:
    """The TTC rule's time-to-collision (s, inf when nothing ahead closes in; module docstring)."""
    best = np.inf
    for other in others:
        dx, dy = other.position - ego.position
        closing = ego.velocity[0] - other.velocity[0]
        if dx <= 0 or closing <= 0:
            continue
        lateral_gap = abs(dy) - (ego.WIDTH + other.WIDTH) / 2
        toward = -np.sign(dy) * other.velocity[1]
        if lateral_gap < 0 or (abs(dy) < 1.5 * LANE_WIDTH and toward > MERGING_SPEED):
            best = min(best, max(dx - (ego.LENGTH + other.LENGTH) / 2, 0.0) / closing)
    return best


class TTCRule:
    """The AEB baseline: brakes while the TTC is below the threshold (s)."""

    name = "ttc"

    def measure(self, world, history) -> float:
        return time_to_collision(world.ego, world.others)

    @staticmethod
    def triggered(value, threshold) -> bool:
        return value < threshold

    def act(self, world, history, value) -> Decision:
        return Decision(plans.braking(world.ego, AEB_DECEL), value)


def combined_risk(p_col: np.ndarray) -> np.ndarray:
    """Risk per plan (G,) from P_col (G, V): 1 - prod_v (1 - P_col,v)."""
    return 1.0 - np.prod(1.0 - p_col, axis=-1)


def choose(risks: np.ndarray, margins: np.ndarray, maneuvers: list, lane: int, drivable: np.ndarray,
           keep: int = None) -> int:
    """The index of the chosen plan: of the ``drivable`` ones, those within ``TIE`` of their lowest
    risk, of these those within ``TIE`` of their lowest risk with the ego's box grown by
    ``MARGIN`` (``margins``), and of these ``keep`` (the plan under way) if it is one, else the
    gentlest. Keeping the plan under way is what lets a lateral move finish: started afresh at
    every decision, a 4-s lane change would move the ego a few centimetres per decision."""
    near = np.flatnonzero(drivable)
    near = near[risks[near] <= risks[near].min() + TIE]
    near = near[margins[near] <= margins[near].min() + TIE]
    if keep is not None and keep in near:
        return int(keep)
    return int(near[np.argmin([maneuvers[i].cost(lane) for i in near])])


class RiskGuardian:
    """A P_col-based guardian ``name`` (one of ``RISK_SYSTEMS``) on ``approaches`` (a
    ``scenarios.approaches.Approaches``); ``predictor`` for the predicted ones. It intervenes while
    the nominal plan's risk is at or above the threshold."""

    def __init__(self, name: str, approaches, predictor=None):
        self.name, self.approaches, self.predictor = name, approaches, predictor
        self.engine = approaches.engine
        self.approach = APPROACH[name]
        self.persistence = persistence.WEIGHT if name == "hedged" else 0.0

    def reachable(self, history, index, road_plans: np.ndarray, ego: Vehicle = None) -> list:
        """The vehicles of ``index`` whose FRS can overlap a plan of ``road_plans`` (G, K, 2) (road
        frame) with the ego box ``ego`` (default the approaches' ego): the ego at some step within
        the grid's cells plus the boxes' half extents, as seen from the vehicle's grid frame. The
        others' P_k are exactly 0. A vehicle whose velocity is off the grid's axes is left out
        (none is on the grids the command offers)."""
        grid, ego = self.engine.grid, ego or self.approaches.ego
        origins, velocities = history.now(index)
        out = []
        for i, origin, velocity in zip(index, origins, velocities):
            if not (grid.vx.admissible(velocity[0]) and grid.vy.admissible(velocity[1])):
                continue
            seen = self.engine.frame_plans(road_plans - origin, grid.drift(velocity)[0])
            hx, hy = half_extents(history.boxes[i], ego)
            near = ((seen[..., 0] > grid.x.lo - hx) & (seen[..., 0] < grid.x.hi + hx)
                    & (seen[..., 1] > grid.y.lo - hy) & (seen[..., 1] < grid.y.hi + hy))
            if near.any():
                out.append(i)
        return out

    def risks(self, history, road_plans: np.ndarray, egos: list = None) -> np.ndarray:
        """Combined risk (G,) of ``road_plans`` (G, K, 2), with the ego boxes ``egos`` (G ``Vehicle``;
        default the approaches' ego), against the vehicles that can reach them."""
        largest = None if egos is None else Vehicle(max(e.length for e in egos), max(e.width for e in egos))
        index = self.reachable(history, history.others, road_plans, largest)
        if not index:
            return np.zeros(len(road_plans))
        accels = history.accelerations(index)
        prediction = self.predictor.predict(history.features(index)) if self.approach == "predicted" else None
        if self.persistence:   # the same vehicles again, under the persistent hypothesis
            speeds = history.now(index)[1][:, 0]
            prediction = persistence.with_persistent(prediction, accels, speeds, self.engine.dt)
            index, accels = index * 2, np.concatenate([accels, accels])
        origins, velocities = history.now(index)
        states = np.concatenate([np.zeros((len(index), 2)), velocities], axis=1)
        p_col = combine(score(self.approaches, self.approach, prediction, states, accels,
                              [history.boxes[i] for i in index], origins, road_plans, egos), "product")   # (G, V)
        return combined_risk(persistence.mix(p_col, self.persistence) if self.persistence else p_col)

    def measure(self, world, history) -> float:
        """The nominal plan's risk."""
        nominal = plans.positions(plans.start_state(world.ego), [plans.nominal(world.ego)], LANE_WIDTH)
        return float(self.risks(history, to_road(nominal))[0])

    @staticmethod
    def triggered(value, threshold) -> bool:
        """The alarm rule of ``scenarios.alarm``."""
        return bool(alarms(value, threshold))

    def act(self, world, history, value) -> Decision:
        """The chosen candidate (``choose``); while the system holds the ego, the plan under way is
        the last candidate."""
        lane, under_way = plans.current_lane(world.ego), world.ego.plan
        maneuvers = plans.candidate_set(lane, LANES)
        start = plans.start_state(world.ego)
        candidates = plans.positions(start, maneuvers, LANE_WIDTH)
        drivable = plans.drivable(start, maneuvers, lane, LANE_WIDTH)
        keep = None
        if under_way is not None:
            keep, maneuvers = len(maneuvers), maneuvers + [under_way.maneuver]
            candidates, drivable = np.concatenate([candidates, under_way.ahead()[None]]), np.append(drivable, True)
        ego, G = self.approaches.ego, len(maneuvers)
        wide = Vehicle(ego.length + 2 * MARGIN[0], ego.width + 2 * MARGIN[1])
        both = self.risks(history, to_road(np.concatenate([candidates, candidates])), [ego] * G + [wide] * G)
        chosen = choose(both[:G], both[G:], maneuvers, lane, drivable, keep)
        return Decision(maneuvers[chosen], value, candidates, both[:G], chosen, drivable, chosen == keep)


def score(approaches, name: str, prediction, states, accels, boxes: list, origins, road_plans,
          egos: list = None) -> np.ndarray:
    """P_k (G, V, K) of the plans ``road_plans`` (G, K, 2), with the ego boxes ``egos`` (G; default
    the approaches' ego), against V vehicles at ``origins`` (V, 2) (road frame), each with its
    grid-frame state (V, 4), measured acceleration (V, 2) and box, by the approach ``name`` of
    ``approaches``: one FRS per vehicle scored against every plan."""
    relative = road_plans[None] - np.asarray(origins)[:, None, None]        # (V, G, K, 2), each vehicle's frame
    p_step, _ = approaches.assess(prediction, list(range(len(states))), states, accels, relative, boxes,
                                  names=[name], egos=egos)[name]
    return p_step.transpose(1, 0, 2)


def make(name: str, approaches=None, predictor=None):
    """The system ``name`` (one of ``SYSTEMS``)."""
    if name == "none":
        return Unguarded()
    if name == "ttc":
        return TTCRule()
    return RiskGuardian(name, approaches, predictor)

