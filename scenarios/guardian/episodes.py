"""Seeded closed-loop episodes: ordinary highway-env traffic around an ego, with or without a hazard.

Road: three straight lanes of ``LANE_WIDTH`` = 4 m (highway-env's default) on the project's
``FastRoad``, in highway-env's frame (x along the road, lane 0 leftmost at y = 0, y to the
driver's right). The ego starts in the middle lane at ``v_ego`` and passes x = ``EGO_X`` at t = 0.
Every vehicle is 5 m x 2 m (highway-env's). An episode starts at t = -2 s with every vehicle
driving at constant velocity until t = 0 (the predictor's 2-s history); from t = 0 the ego and
the traffic drive by highway-env's own IDM + MOBIL with its defaults (``NominalDriver``,
``IDMVehicle``) and the hazard follows its script (``ScriptedCar``), blind to the others.

Kinds (``Episode.kind``), each drawn from the episode's own seed:

- ``cutin``: a car in an adjacent lane, ``v_diff`` slower than the ego, cuts into the ego's lane
  with the motion of ``scenarios.cutin`` (constant lateral acceleration that puts its centre on
  the marking at ``t_cross``), then (``SettlingCutIn``) the mirror deceleration that leaves it on
  the ego's lane centre. Crash-bound: had the ego kept its speed, its front would be ``headway``
  s (-0.15 .. 0.1; below 0: already beside the car) behind the car's tail when the boxes begin
  to overlap laterally.
  In half of the cut-ins (``boxed_in``) a car drives beside the ego in its other adjacent lane
  at its speed, so that the nominal driver's MOBIL finds no way out to that side.
- ``near_miss``: a cut-in of the same draw that ends well for an ego keeping its speed: aborted
  0.25 m short of the marking (``scenarios.cutin.aborted_twin``) or entering with 0.6 .. 1.2 s of
  headway (the wide-gap geometry).
- ``braking``: a leader in the ego's lane, a short bumper gap ahead at the ego's speed (as just
  after a merge), brakes at 7 .. 10 m/s^2 until it stands (``scenarios.rearend``'s motion).
- ``clean``: the traffic alone (the false interventions' episodes).

Background traffic fills the three lanes from 120 m behind to 200 m ahead of the ego with gaps of
30 .. 55 m at 22 .. 30 m/s, leaving the ego's lane free from 25 m behind to 60 m ahead (250 m
ahead with a hazard, so that the ego keeps its speed) and the cut-in's lane free around the
hazard's path.
"""
import math
from dataclasses import dataclass, replace

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from predictor.data.simulation.road import FastRoad
from scenarios.cutin import CutIn, aborted_twin
from scenarios.rearend import RearEnd
from warpfrs.errors import InputError

LANES = 3
LANE_WIDTH = 4.0      # m, highway-env's default
ROAD_LENGTH = 1500.0  # m
EGO_X = 200.0         # m, the ego's x at t = 0
WARM_UP = 2.0         # s of constant-velocity driving before t = 0
LENGTH, WIDTH = 5.0, 2.0  # m, every vehicle (highway-env's)
HAZARD_SHARE = {"cutin": 0.45, "near_miss": 0.25, "braking": 0.30}  # kinds of the hazard episodes
DURATION = {"cutin": 8.0, "near_miss": 8.0, "braking": 8.0, "clean": 12.0}  # s after t = 0
KINDS = tuple(DURATION)


@dataclass(frozen=True)
class SettlingCutIn(CutIn):
    """A cut-in that ends on the ego's lane centre: ``scenarios.cutin.CutIn``'s lateral motion
    until t_cross, then the same acceleration reversed for as long, which stops the car at
    y = 1.5 w (the lateral speed at t_cross is a_lat (t_cross - t_start))."""

    def lateral(self, t: np.ndarray) -> tuple:
        y, vy, ay = super().lateral(np.minimum(t, self.t_cross))
        s = np.clip(t - self.t_cross, 0.0, self.t_cross - self.t_start)
        y, vy = y + vy * s - self.a_lat * s ** 2 / 2, vy - self.a_lat * s
        return y, vy, np.where(t > self.t_cross, -self.a_lat * (s < self.t_cross - self.t_start), ay)


@dataclass(frozen=True)
class Episode:
    """One seeded episode: ``kind`` (one of ``KINDS``), ``index`` within its kind's family, the run's
    ``seed``. ``params`` (the hazard's draw) and ``build`` follow from these alone."""

    kind: str
    index: int
    seed: int

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InputError(f"episode kind: expected one of {', '.join(KINDS)}, got {self.kind!r}")

    @property
    def key(self) -> str:
        return f"{self.kind}-{self.index:04d}"

    @property
    def hazard(self) -> bool:
        return self.kind != "clean"

    @property
    def duration(self) -> float:
        return DURATION[self.kind]

    def rng(self, stream: int) -> np.random.Generator:
        """The generator of one of the episode's random streams (0: the hazard, 1: the traffic)."""
        return np.random.default_rng([self.seed, KINDS.index(self.kind), self.index, stream])

    def params(self) -> dict:
        """The hazard's parameters (m, m/s, s, m/s^2), JSON-ready."""
        rng = self.rng(0)
        out = {"v_ego": round(float(rng.uniform(24.0, 34.0)), 3)}
        if self.kind in ("cutin", "near_miss"):
            out.update(side=int(rng.choice([-1, 1])), v_diff=float(rng.uniform(2.0, 6.0)),
                       t_start=float(rng.uniform(0.3, 1.5)), duration=float(rng.uniform(1.8, 3.2)),
                       headway=float(rng.uniform(-0.35, 0.0)), boxed_in=bool(rng.random() < 0.5))
            if self.kind == "near_miss":
                aborted = bool(rng.random() < 0.5)
                out.update(twin="aborted" if aborted else "wide_gap",
                           headway=out["headway"] if aborted else float(rng.uniform(0.6, 1.2)))
        elif self.kind == "braking":
            out.update(gap=float(rng.uniform(3.0, 12.0)), decel=float(rng.uniform(7.0, 9.0)),
                       t_brake=float(rng.uniform(0.0, 0.4)))
        return {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}

    def event(self):
        """The hazard's scripted event (``SettlingCutIn``, ``AbortedCutIn`` or ``RearEnd``; road frame
        of ``scenarios.event``, the ego at x = 0 at t = 0), None for a clean episode."""
        p = self.params()
        if self.kind == "braking":
            return RearEnd(v_ego=p["v_ego"], v_lead=p["v_ego"], gap=p["gap"] + LENGTH, decel=p["decel"],
                           t_brake=p["t_brake"], lane_width=LANE_WIDTH, length=LENGTH, width=WIDTH)
        if not self.hazard:
            return None
        base = SettlingCutIn(v_ego=p["v_ego"], v_diff=p["v_diff"], gap=LENGTH + 1.0, t_gap=0.0, t_start=p["t_start"],
                             t_cross=p["t_start"] + p["duration"], lane_width=LANE_WIDTH, length=LENGTH, width=WIDTH)
        t_lat = base.lateral_overlap()[0]
        # the gap at t = 0 that leaves the ego `headway` s behind the car's tail at t_lat
        gap = LENGTH + p["headway"] * p["v_ego"] + p["v_diff"] * t_lat
        event = replace(base, gap=max(gap, LENGTH + 0.5))
        return aborted_twin(event) if p.get("twin") == "aborted" else event


def _locate(vehicle) -> None:
    """The lane of ``vehicle`` by the road's constant-time lookup (straight parallel lanes)."""
    vehicle.lane_index = vehicle.road.lane_index_at(vehicle.position)
    vehicle.lane = vehicle.road.network.get_lane(vehicle.lane_index)


class NominalDriver(IDMVehicle):
    """The ego: highway-env's IDM + MOBIL with the library's defaults. While a safety system holds
    ``plan`` (a ``candidates.Plan``), it moves along that plan instead (the driver keeps deciding,
    so that its nominal plan can be assessed for the hand-back). It never reverses: the library's
    vehicles may (down to -40 m/s), and IDM behind a car stopped closer than its wanted gap
    would back into the traffic behind."""

    plan = None

    def on_state_update(self) -> None:
        _locate(self)

    def step(self, dt: float) -> None:
        if self.plan is None:
            super().step(dt)
            self.speed = max(self.speed, 0.0)   # IDM would reverse behind a car stopped too close
            return
        self.timer += dt
        x, y, vx, vy = self.plan.advance(dt)
        self.position = np.array([x, y])
        self.speed, self.heading = math.hypot(vx, vy), math.atan2(vy, vx)
        self.impact = None
        self.on_state_update()


class ScriptedCar(Vehicle):
    """A hazard that follows ``motion(t) -> (x, y, vx, vy)`` (highway-env frame), whatever the others do."""

    def __init__(self, road, motion, t: float):
        self.motion, self.time = motion, t
        x, y, vx, vy = motion(t)
        super().__init__(road, [x, y], heading=math.atan2(vy, vx), speed=math.hypot(vx, vy))
        self.target_lane_index = self.lane_index

    def on_state_update(self) -> None:
        _locate(self)
        self.target_lane_index = self.lane_index

    def act(self, action=None) -> None:
        """Nothing: the script decides."""

    def step(self, dt: float) -> None:
        self.time += dt
        x, y, vx, vy = self.motion(self.time)
        self.position = np.array([x, y])
        self.speed, self.heading = math.hypot(vx, vy), math.atan2(vy, vx)
        self.impact = None
        self.on_state_update()


def hazard_motion(event, side: int = 1):
    """``motion(t)`` of the event's other car in highway-env's frame: x + EGO_X; a cut-in's car from
    the lane on ``side`` (+1 the right, -1 the left) of the ego's lane toward it."""
    lane_y = LANE_WIDTH * (LANES // 2)

    def motion(t: float) -> tuple:
        m = event.other(t)
        (x, y), (vx, vy) = m.position[0], m.velocity[0]
        return EGO_X + x, lane_y + side * (1.5 * LANE_WIDTH - y), vx, -side * vy

    return motion


@dataclass
class World:
    """An episode's road, ego, hazard (or None) and clock (s)."""

    episode: Episode
    road: FastRoad
    ego: NominalDriver
    hazard: object
    time: float = -WARM_UP

    def step(self, dt: float) -> None:
        """Advance by ``dt`` s: IDM + MOBIL decide from t = 0 on (before: constant velocity)."""
        if self.time >= -1e-9:
            self.road.act()
        self.road.step(dt)
        self.time += dt

    @property
    def others(self) -> list:
        return [v for v in self.road.vehicles if v is not self.ego]


def build(episode: Episode) -> World:
    """The episode's world at t = -WARM_UP."""
    p, event, rng = episode.params(), episode.event(), episode.rng(1)
    road = FastRoad(LANES, LANE_WIDTH, ROAD_LENGTH, np_random=np.random.RandomState(int(rng.integers(2 ** 31))))
    lane = LANES // 2
    v = p["v_ego"]
    ego = NominalDriver(road, [EGO_X - WARM_UP * v, lane * LANE_WIDTH], heading=0.0, speed=v, target_speed=v)
    road.vehicles.append(ego)
    hazard = None
    if event is not None:
        side = p.get("side", 0)
        hazard = ScriptedCar(road, hazard_motion(event, side or 1), -WARM_UP)
        road.vehicles.append(hazard)
    for x, i, speed in _traffic(rng, episode, p, event):
        car = IDMVehicle(road, [x - WARM_UP * speed, i * LANE_WIDTH], heading=0.0, speed=speed,
                         target_speed=speed + float(rng.uniform(0.0, 3.0)))
        road.vehicles.append(car)
    return World(episode, road, ego, hazard)


def _traffic(rng, episode: Episode, p: dict, event) -> list:
    """(x at t = 0, lane, speed) of the background vehicles (module docstring)."""
    lane = LANES // 2
    keep_out = {lane: (-25.0, 250.0 if episode.hazard else 60.0)}    # lane -> (from, to) m about the ego
    out = []
    if episode.kind in ("cutin", "near_miss"):
        keep_out[lane + p["side"]] = (-30.0, event.gap + 60.0)
        keep_out[lane - p["side"]] = (-20.0, 20.0)
        if p["boxed_in"]:   # a car beside the ego in the other lane, at its speed
            out.append((EGO_X + float(rng.uniform(-8.0, 8.0)), lane - p["side"], p["v_ego"]))
    for i in range(LANES):
        x = -120.0 + float(rng.uniform(0.0, 30.0))
        while x < 200.0:
            lo, hi = keep_out.get(i, (-12.0, 12.0))
            if not lo <= x <= hi:
                out.append((EGO_X + x, i, float(rng.uniform(22.0, 30.0))))
            x += float(rng.uniform(30.0, 55.0))
    return out


def draw(hazards: int, clean: int, seed: int) -> list:
    """``hazards`` hazard episodes (kinds in ``HAZARD_SHARE``'s proportions, in a seeded order) and
    ``clean`` hazard-free ones."""
    kinds = np.random.default_rng([seed, 99]).choice(list(HAZARD_SHARE), size=hazards, p=list(HAZARD_SHARE.values()))
    counts = dict.fromkeys(HAZARD_SHARE, 0)
    out = []
    for kind in kinds:
        out.append(Episode(str(kind), counts[kind], seed))
        counts[kind] += 1
    return out + [Episode("clean", i, seed) for i in range(clean)]
