"""highway-env vehicles tuned toward highD drivers: IDM longitudinal control, MOBIL lane changes.

The library's defaults snap into the next lane (lateral accelerations near 30 m/s^2), keep the
lane centre exactly, and after the first seconds change lanes rarely.
The changes, all class attributes or overrides in subclasses (the library itself is untouched):

- Lateral control: the library chases the target lane centre with a proportional law, so a lane
  change starts with a jolt and ends in a long exponential tail. Here the lateral offset follows a
  minimum-jerk reference from the old lane to the new one over the driver's ``lane_change_time``
  T: offset ``d (1 - s(u)) + w s(u)`` with ``s = 10u^3 - 15u^4 + 6u^5``, ``u = tau / T``, d the
  offset at the start and w the lane-keeping wander below; peak lateral acceleration
  ``5.77 d / T^2`` (1.35 m/s^2 for d = 3.75 m in 4 s, 0.6 in 6 s). The library's cascade
  (lateral speed -> heading -> steering angle) tracks it; an abort restarts the reference from
  where the vehicle is.
- Lane keeping wanders like a human's: the lateral target is the lane centre plus an
  Ornstein-Uhlenbeck offset (``WANDER_STD`` m, correlation time ``WANDER_TIME`` s, smoothed)
  driven by noise the caller draws, so keep samples carry small lateral motion, not exact zeros.
- A finished lane change is followed by ``LANE_CHANGE_REST`` seconds without a new decision.
- Speeds stop at 0: in a queue IDM alone would roll a vehicle backward behind a stopped leader.
- IDM: human time gaps and comfortable accelerations, a bumper-to-bumper jam gap (the library
  measures centre to centre and assumes 5 m cars, wrong for 16 m trucks).
- MOBIL: politeness; safety checks with each driver's own IDM; a keep-right bias (Treiber's
  asymmetric MOBIL): a move to the right needs ``LANE_CHANGE_MIN_ACC_GAIN - KEEP_RIGHT_BIAS`` of
  incentive, a move to the left ``LANE_CHANGE_MIN_ACC_GAIN + KEEP_RIGHT_BIAS``, so drivers return
  right after overtaking as on German motorways.
- Each vehicle has its own size, desired speed, time gap and lane-change time (``Driver``), drawn
  by the caller from its seeded generator; nothing here uses a global random state.

highway-env frame: x along the road, lane 0 leftmost, y (and lateral offsets) grow to the
driver's right.
"""
import math
from dataclasses import dataclass

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle


@dataclass(frozen=True)
class Driver:
    """One vehicle's individual parameters (SI units)."""

    length: float            # m, along the driving direction
    width: float             # m
    desired_speed: float     # m/s
    time_gap: float          # s, IDM desired time headway
    lane_change_time: float  # s, duration T of the minimum-jerk lateral move
    is_truck: bool


class HighwayCar(IDMVehicle):
    """A car: IDM + MOBIL with human-like lane changes (see the module docstring)."""

    TAU_HEADING = 0.2    # s, heading time constant (the library's)
    TAU_LATERAL = 0.5    # s, correction of deviations from the lateral reference
    MAX_STEERING_ANGLE = np.pi / 8  # rad
    WANDER_STD = 0.15    # m, standard deviation of the lane-keeping offset
    WANDER_TIME = 5.0    # s, its correlation time
    WANDER_SMOOTHING = 1.0  # s, time constant of each of its two smoothing stages

    COMFORT_ACC_MAX = 1.5   # m/s^2, IDM a (library: 3)
    COMFORT_ACC_MIN = -3.0  # m/s^2, IDM -b (library: -5)
    DISTANCE_WANTED = 2.5   # m, IDM jam gap s0, bumper to bumper (see desired_gap)

    POLITENESS = 0.2                       # MOBIL p (library: 0)
    LANE_CHANGE_MIN_ACC_GAIN = 0.3         # m/s^2, MOBIL threshold (library: 0.2)
    LANE_CHANGE_MAX_BRAKING_IMPOSED = 2.0  # m/s^2, MOBIL safety limit b_safe
    LANE_CHANGE_DELAY = 1.0                # s between MOBIL decisions
    KEEP_RIGHT_BIAS = 0.35                 # m/s^2, asymmetric MOBIL bias toward the right
    LANE_CHANGE_REST = 8.0                 # s after a lane change before the next decision

    @classmethod
    def from_driver(cls, road, position, speed: float, driver: Driver,
                    timer: float) -> "HighwayCar":
        """A vehicle at ``position`` (m) heading along +x; ``timer`` (s) phases its MOBIL clock."""
        v = cls(road, position, heading=0.0, speed=speed, target_speed=driver.desired_speed,
                timer=timer)
        v.LENGTH, v.WIDTH = driver.length, driver.width
        v.diagonal = float(np.hypot(driver.length, driver.width))
        v.TIME_WANTED = driver.time_gap
        v.lane_change_time = driver.lane_change_time
        v.since_lane_change = cls.LANE_CHANGE_REST
        v.reference = None  # (target lane index, offset at the start (m), time since then (s))
        v.wander_state = (0.0, 0.0, 0.0)  # m: OU offset and its two low-pass stages
        return v

    @property
    def wander(self) -> float:
        """Lane-keeping offset (m, + to the driver's right)."""
        return self.wander_state[2]

    @property
    def wander_rate(self) -> float:
        """Its rate of change (m/s)."""
        return (self.wander_state[1] - self.wander_state[2]) / self.WANDER_SMOOTHING

    def drift(self, noise: float, dt: float) -> None:
        """Advance the wander by ``dt`` s with a standard normal ``noise``: an Ornstein-Uhlenbeck
        offset smoothed by two first-order stages, so that the lateral acceleration it asks for
        stays small (a raw OU path has no derivative)."""
        ou, first, second = self.wander_state
        decay = dt / self.WANDER_TIME
        ou += -ou * decay + self.WANDER_STD * math.sqrt(2.0 * decay) * noise
        first += (ou - first) * dt / self.WANDER_SMOOTHING
        second += (first - second) * dt / self.WANDER_SMOOTHING
        self.wander_state = (ou, first, second)

    def on_state_update(self) -> None:
        """The road's constant-time lane lookup (not the library's search); notes lane changes."""
        lane_index = self.road.lane_index_at(self.position)
        if lane_index != self.lane_index:
            self.since_lane_change = 0.0
        self.lane_index = lane_index
        self.lane = self.road.network.get_lane(lane_index)

    def step(self, dt: float) -> None:
        """Advance the lane-change rest and the lateral reference clocks, then move (dt in s)."""
        self.since_lane_change += dt
        if self.reference is not None:
            lane, offset, age = self.reference
            self.reference = (lane, offset, age + dt)
        super().step(dt)
        self.speed = max(self.speed, 0.0)  # IDM brakes a queued vehicle to a stop, not backwards

    def change_lane_policy(self) -> None:
        """The library's MOBIL policy, silent for ``LANE_CHANGE_REST`` s after a lane change."""
        resting = self.since_lane_change < self.LANE_CHANGE_REST
        if self.lane_index == self.target_lane_index and resting:
            return
        super().change_lane_policy()

    def steering_control(self, target_lane_index) -> float:
        """Steering angle (rad) tracking the minimum-jerk lateral reference to the target lane."""
        lane = self.road.network.get_lane(target_lane_index)
        lateral = lane.local_coordinates(self.position)[1]
        if self.reference is None or self.reference[0] != target_lane_index:
            self.reference = (target_lane_index, lateral, 0.0)
        _, offset, age = self.reference
        u = min(age / self.lane_change_time, 1.0)
        blend = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        ref = offset * (1.0 - blend) + self.wander * blend
        ref_rate = ((self.wander - offset) * 30.0 * u * u * (1.0 - u) ** 2 / self.lane_change_time
                    + self.wander_rate * blend)
        speed = max(self.speed, 1.0)
        lateral_speed = ref_rate + (ref - lateral) / self.TAU_LATERAL
        heading_ref = lane.heading + math.asin(max(-1.0, min(1.0, lateral_speed / speed)))
        heading_rate = (heading_ref - self.heading) / self.TAU_HEADING
        slip = math.asin(max(-1.0, min(1.0, self.LENGTH / 2 / speed * heading_rate)))
        steering = math.atan(2.0 * math.tan(slip))
        return max(-self.MAX_STEERING_ANGLE, min(self.MAX_STEERING_ANGLE, steering))

    def desired_gap(self, ego_vehicle, front_vehicle=None, projected: bool = True) -> float:
        """IDM s* centre to centre (m): half lengths plus the library's s0 + v T + v dv term."""
        half_lengths = (ego_vehicle.LENGTH + front_vehicle.LENGTH) / 2
        return half_lengths + super().desired_gap(ego_vehicle, front_vehicle, projected)

    def mobil(self, lane_index) -> bool:
        """MOBIL with a keep-right bias (threshold lowered to the right, raised to the left) and
        safety checks with each driver's own model: neither the changer nor its new follower may
        have to brake harder than ``LANE_CHANGE_MAX_BRAKING_IMPOSED``. (The library judges the
        new follower with the changer's parameters, so a car cutting in front of a truck, whose
        gaps are longer, could make it brake at full force and start a jam.)"""
        front, rear = self.road.neighbour_vehicles(self, lane_index)
        limit = -self.LANE_CHANGE_MAX_BRAKING_IMPOSED
        if self.acceleration(self, front) < limit:
            return False
        if isinstance(rear, IDMVehicle) and rear.acceleration(rear, self) < limit:
            return False
        to_right = lane_index[2] > self.lane_index[2]
        base = self.LANE_CHANGE_MIN_ACC_GAIN
        bias = -self.KEEP_RIGHT_BIAS if to_right else self.KEEP_RIGHT_BIAS
        self.LANE_CHANGE_MIN_ACC_GAIN = base + bias
        try:
            return super().mobil(lane_index)
        finally:
            self.LANE_CHANGE_MIN_ACC_GAIN = base


class HighwayTruck(HighwayCar):
    """A truck: gentler acceleration, a strong preference for the right lane."""

    COMFORT_ACC_MAX = 0.7   # m/s^2
    COMFORT_ACC_MIN = -2.0  # m/s^2
    KEEP_RIGHT_BIAS = 0.7   # m/s^2
    LANE_CHANGE_MIN_ACC_GAIN = 0.5  # m/s^2
