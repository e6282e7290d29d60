"""The ego's plans: a maneuver (a constant acceleration and a lateral move to a lane centre) from the
ego's state, as positions at the FRS steps and as the motion a safety system executes.

A ``Maneuver`` (highway-env frame: lane 0 leftmost, y to the right) is ``accel`` m/s^2 along the
road, the speed held in [0, ``MAX_SPEED``] (a braking plan stops and stays), and a minimum-jerk
lateral move from the ego's lateral position and speed to the centre of ``lane`` in
``lateral_time`` s: with D the lateral distance, v0 the lateral speed and s the time since the
start, y = y0 + v0 s + c3 s^3 + c4 s^4 + c5 s^5, c3 = (10 D - 6 v0 T) / T^3,
c4 = (8 v0 T - 15 D) / T^4, c5 = (6 D - 3 v0 T) / T^5 (position, speed and acceleration match
at both ends, zero lateral speed and acceleration at T), then the lane centre.

The candidate set (``candidate_set``): every acceleration of ``ACCELERATIONS`` (full braking at
``HARDEST_BRAKE`` to a mild acceleration) times keeping the ego's lane (the lane its centre is
in: during a lane change, aborting it or completing it, whichever lane that is) or changing to
an adjacent lane, each over every ``LATERAL_TIMES`` (peak lateral accelerations 5.8, 2.6 and
1.4 m/s^2 for a 4-m lane change): 9 x 9 = 81 maneuvers in the middle lane, 54 in an outer one.
The nominal plan (``nominal``) is the driver's current IDM acceleration and its MOBIL target
lane (the lane it is in while a system holds it) over ``NOMINAL_LATERAL_TIME``.

Not every candidate can be driven from every state (``drivable``): a lane change's peak lateral
acceleration, 10 / sqrt(3) D / T^2 for a lateral distance D, with its acceleration along the
road must stay within the tyres' grip (a circle of radius ``HARDEST_BRAKE``), and its heading
within ``MAX_HEADING`` all along the move (checked at ``HEADING_CHECKS`` times: a car at walking
pace cannot move sideways by a lane). Keeping the lane is always drivable: a guardian can always
brake.
"""
import math
from dataclasses import dataclass

import numpy as np

from scenarios.risk_loop import DT, STEPS

HARDEST_BRAKE = 9.0  # m/s^2, full braking on a dry road (about 0.9 g)
ACCELERATIONS = (-HARDEST_BRAKE, -7.0, -5.0, -3.5, -2.0, -1.0, 0.0, 1.0, 2.0)  # m/s^2
LATERAL_TIMES = (2.0, 3.0, 4.0)  # s, durations of a lateral move
NOMINAL_LATERAL_TIME = 2.0       # s, the nominal driver's lateral moves (the library's snappy controller)
MAX_HEADING = 0.2                # rad, the largest heading of a lane change the ego drives (a 2-s change at 19 m/s)
HEADING_CHECKS = 16              # times along a lateral move at which its heading is checked
MAX_SPEED = 40.0                 # m/s, highway-env's Vehicle.MAX_SPEED
TIMES = DT * np.arange(1, STEPS + 1)  # s, the FRS steps a plan is scored at


@dataclass(frozen=True)
class Maneuver:
    """``accel`` m/s^2 along the road; a lateral move to the centre of ``lane`` in ``lateral_time`` s."""

    accel: float
    lane: int
    lateral_time: float

    def cost(self, lane: int) -> float:
        """Discomfort, the tie-break between plans of equal risk: the acceleration's size, plus 2 per
        lane changed and the quicker lateral move's 4 / T."""
        change = abs(self.lane - lane)
        return abs(self.accel) + change * (2.0 + 4.0 / self.lateral_time)


def start_state(vehicle) -> np.ndarray:
    """(x, y, vx, vy) of a highway-env vehicle (m, m/s)."""
    return np.array([*vehicle.position, vehicle.speed * math.cos(vehicle.heading),
                     vehicle.speed * math.sin(vehicle.heading)], dtype=np.float64)


def motion(start, accel, y_target, lateral_time, tau) -> tuple:
    """(x, y, vx, vy) at the times ``tau`` (..., K) s after ``start`` (4,) of maneuvers given by
    ``accel``, ``y_target`` (m) and ``lateral_time`` (s), each (...,) or scalars."""
    x0, y0, vx0, vy0 = start
    a, y_t, T = (np.asarray(v, dtype=np.float64)[..., None] for v in (accel, y_target, lateral_time))
    tau = np.asarray(tau, dtype=np.float64)
    limit = np.where(a < 0, 0.0, MAX_SPEED)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_limit = np.where(a != 0, (limit - vx0) / np.where(a != 0, a, 1.0), np.inf)
    t_free = np.clip(np.minimum(tau, np.maximum(t_limit, 0.0)), 0.0, None)
    vx = np.where(tau < t_limit, vx0 + a * tau, limit)
    x = x0 + vx0 * t_free + a * t_free ** 2 / 2 + limit * (tau - t_free) * (tau > t_limit)
    D, s = y_t - y0, np.minimum(tau, T)
    c3, c4, c5 = (10 * D - 6 * vy0 * T) / T ** 3, (8 * vy0 * T - 15 * D) / T ** 4, (6 * D - 3 * vy0 * T) / T ** 5
    y = y0 + vy0 * s + c3 * s ** 3 + c4 * s ** 4 + c5 * s ** 5
    vy = np.where(tau < T, vy0 + 3 * c3 * s ** 2 + 4 * c4 * s ** 3 + 5 * c5 * s ** 4, 0.0)
    return x, y, vx, vy


def positions(start, maneuvers: list, lane_width: float, times=TIMES) -> np.ndarray:
    """The planned centres (G, K, 2) m of ``maneuvers`` from ``start`` at ``times`` (K,) s."""
    accel = [m.accel for m in maneuvers]
    x, y, _, _ = motion(start, accel, [m.lane * lane_width for m in maneuvers], [m.lateral_time for m in maneuvers],
                        times)
    return np.stack([x, y], axis=-1)


class Plan:
    """A maneuver being executed from ``start``: ``advance(dt)`` moves its clock and returns the state."""

    def __init__(self, start, maneuver: Maneuver, lane_width: float):
        self.start, self.maneuver, self.lane_width, self.tau = np.asarray(start, dtype=np.float64), maneuver, \
            lane_width, 0.0

    def ahead(self, times=TIMES) -> np.ndarray:
        """The planned centres (K, 2) m at ``times`` (K,) s from now: the plan's continuation."""
        return positions(self.start, [self.maneuver], self.lane_width, self.tau + np.asarray(times))[0]

    def advance(self, dt: float) -> tuple:
        self.tau += dt
        m = self.maneuver
        x, y, vx, vy = motion(self.start, m.accel, m.lane * self.lane_width, m.lateral_time, [self.tau])
        return float(x[0]), float(y[0]), float(vx[0]), float(vy[0])


def current_lane(vehicle) -> int:
    return int(vehicle.lane_index[2])


def candidate_set(lane: int, lanes: int) -> list:
    """The maneuvers of the candidate set from ``lane`` (module docstring)."""
    out = []
    for target in (lane - 1, lane, lane + 1):
        if 0 <= target < lanes:
            out += [Maneuver(a, target, t) for t in LATERAL_TIMES for a in ACCELERATIONS]
    return out


def drivable(start, maneuvers: list, lane: int, lane_width: float) -> np.ndarray:
    """(G,) bool: which ``maneuvers`` the ego can drive from ``start`` (4,) in ``lane`` (module docstring)."""
    accel, target, T = (np.array([getattr(m, f) for m in maneuvers], dtype=np.float64)
                        for f in ("accel", "lane", "lateral_time"))
    y_target = target * lane_width
    grip = np.hypot(accel, 10 / math.sqrt(3) * np.abs(y_target - start[1]) / T ** 2) <= HARDEST_BRAKE
    tau = T[:, None] * np.arange(1, HEADING_CHECKS + 1) / HEADING_CHECKS          # (G, checks)
    _, _, vx, vy = motion(start, accel, y_target, T, tau)
    heading = np.all(np.abs(vy) <= math.tan(MAX_HEADING) * vx + 1e-9, axis=-1)
    return (target == lane) | (grip & heading)


def nominal(ego) -> Maneuver:
    """The nominal driver's plan: its IDM acceleration and MOBIL target lane; while a system holds
    the ego (``ego.plan``), the lane it is in, where the driver takes over on the hand-back."""
    lane = current_lane(ego) if ego.plan is not None else int(ego.target_lane_index[2])
    return Maneuver(float(ego.action["acceleration"]), lane, NOMINAL_LATERAL_TIME)


def braking(ego, decel: float) -> Maneuver:
    """Braking at ``decel`` m/s^2 in the ego's lane (the TTC rule's plan)."""
    return Maneuver(-decel, current_lane(ego), NOMINAL_LATERAL_TIME)
