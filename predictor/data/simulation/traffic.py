"""Traffic on one carriageway: arrivals at the upstream end, IDM/MOBIL driving, removal downstream.

Vehicles arrive as a Poisson stream of ``flow`` vehicles per hour. Each arrival draws a ``Driver``
(size, desired speed, time gap, lane-change time) and enters at x = 0 in the first lane, in its
preference order, that has room: a gap of at least the jam gap plus ``ENTRY_GAP`` of its time gap
at its entry speed behind the last vehicle in (or changing into) that lane; it enters no faster
than that vehicle. Arrivals that find no room wait (at most ``MAX_WAITING``; more are dropped and
counted). Vehicles leave ``EXIT_MARGIN`` m before the end of the road; a crashed vehicle is taken
off at once (and counted) so that a rare MOBIL conflict cannot block a lane for the rest of the
recording.

Congested traffic (a ``QueueHead`` in the config): the road starts full, every lane at the head's
mean speed with each driver's equilibrium gap, and past the head's start the drivers' target
speed falls over ``HEAD_RAMP`` m to the head's speed in their lane, which swings slowly about its
mean. The head lets fewer vehicles through than arrive, so the queue reaches back to the entry
and the entry admits them at the queue's pace.

All randomness (arrivals, drivers, lanes, MOBIL clock phases, the lane-keeping wander, and
highway-env's own ``np_random``) comes from the ``np.random.Generator`` passed in.
"""
import math
from dataclasses import dataclass

import numpy as np

from predictor.constants import LANE_WIDTH
from predictor.data.simulation.road import FastRoad
from predictor.data.simulation.vehicles import Driver, HighwayCar, HighwayTruck

MAX_WAITING = 20       # arrivals queued at the entry before new ones are dropped
EXIT_MARGIN = 10.0     # m before the road's end where vehicles leave
ENTRY_GAP = 0.8        # share of its time gap an entering vehicle needs behind the last one
HEAD_RAMP = 30.0       # m over which the target speed falls to the queue head's


@dataclass(frozen=True)
class QueueHead:
    """The downstream end of a queue: from ``start`` (m) on, lane i drives at
    ``speed + amplitude * sin(2 pi t / period + phases[i])`` m/s at time t (s)."""

    start: float
    speed: float
    amplitude: float
    period: float
    phases: tuple[float, ...]

    def limit(self, t: float, lane: int) -> float:
        """Speed (m/s) of the head in ``lane`` (0 leftmost) at ``t`` s."""
        return self.speed + self.amplitude * math.sin(2.0 * math.pi * t / self.period
                                                      + self.phases[lane])


@dataclass(frozen=True)
class CarriagewayConfig:
    """One carriageway's geometry and demand (SI units)."""

    lanes: int = 3
    lane_width: float = LANE_WIDTH     # m
    length: float = 670.0        # m of simulated road
    flow: float = 3000.0         # vehicles per hour
    truck_share: float = 0.2
    head: QueueHead | None = None         # congested traffic behind it; None: free road
    car_acceleration: float | None = None  # m/s^2, IDM a of the cars (None: HighwayCar's)


def draw_driver(rng: np.random.Generator, truck_share: float) -> Driver:
    """A random car or truck with highD-like dimensions and speeds."""
    if rng.random() < truck_share:
        return Driver(length=float(rng.uniform(10.0, 18.0)), width=float(rng.uniform(2.4, 2.6)),
                      desired_speed=float(np.clip(rng.normal(24.5, 1.2), 21.0, 27.5)),
                      time_gap=float(rng.uniform(1.4, 2.2)),
                      lane_change_time=float(rng.uniform(5.0, 7.0)), is_truck=True)
    return Driver(length=float(rng.uniform(4.0, 5.2)), width=float(rng.uniform(1.75, 2.05)),
                  desired_speed=float(np.clip(rng.normal(33.0, 3.5), 24.0, 40.0)),
                  time_gap=float(rng.uniform(0.9, 1.7)),
                  lane_change_time=float(rng.uniform(4.0, 6.0)), is_truck=False)


class CarriagewaySim:
    """One carriageway's traffic, stepped at ``dt``; vehicles carry a ``uid`` unique in this sim."""

    def __init__(self, config: CarriagewayConfig, rng: np.random.Generator, dt: float):
        self.config, self.rng, self.dt = config, rng, dt
        self.road = FastRoad(config.lanes, config.lane_width, config.length,
                             np_random=np.random.RandomState(rng.integers(2**31)))
        self.waiting: list[Driver] = []
        self.drivers: dict[int, Driver] = {}  # uid -> Driver of every vehicle that entered
        self.next_uid = 0
        self.dropped = 0
        self.crashes = 0
        self.time = 0.0  # s since the start
        if config.head is not None:
            self._fill(config.head.speed)

    def step(self) -> None:
        """Admit arrivals, advance the lane-keeping wander, let every vehicle decide and move,
        remove leavers and crashed ones."""
        for _ in range(self.rng.poisson(self.config.flow / 3600.0 * self.dt)):
            if len(self.waiting) < MAX_WAITING:
                self.waiting.append(draw_driver(self.rng, self.config.truck_share))
            else:
                self.dropped += 1
        while self.waiting and self._enter(self.waiting[0]):
            self.waiting.pop(0)
        for v, noise in zip(self.road.vehicles, self.rng.standard_normal(len(self.road.vehicles))):
            v.drift(float(noise), self.dt)
        if self.config.head is not None:
            self._hold_back(self.config.head)
        self.road.act()
        self.road.step(self.dt)
        self.time += self.dt
        keep = []
        for v in self.road.vehicles:
            if v.crashed:
                self.crashes += 1
            elif v.position[0] < self.config.length - EXIT_MARGIN:
                keep.append(v)
        self.road.vehicles = keep

    def snapshot(self):
        """(uid (N,) int, centre position (N, 2) m) of the vehicles on the road."""
        vs = self.road.vehicles
        return (np.array([v.uid for v in vs], dtype=np.int64),
                np.array([v.position for v in vs]).reshape(-1, 2))

    def _lane_order(self, driver: Driver) -> list[int]:
        """Lanes to try, preferred first: trucks from the right, cars in random order."""
        lanes = self.config.lanes
        if driver.is_truck:
            return list(range(lanes - 1, -1, -1))
        return [int(i) for i in self.rng.permutation(lanes)]

    def _enter(self, driver: Driver) -> bool:
        """Place ``driver`` at the entry in the first lane with room; False when none has room."""
        x0 = driver.length / 2
        for lane in self._lane_order(driver):
            last = min((v for v in self.road.vehicles
                        if lane in (v.lane_index[2], v.target_lane_index[2])),
                       key=lambda v: v.position[0], default=None)
            speed = driver.desired_speed
            if last is not None:
                speed = min(speed, last.speed)
                gap = last.position[0] - last.LENGTH / 2 - driver.length
                if gap < HighwayCar.DISTANCE_WANTED + ENTRY_GAP * driver.time_gap * speed:
                    continue
            self._place(driver, x0, lane, speed)
            return True
        return False

    def _place(self, driver: Driver, x: float, lane: int, speed: float) -> None:
        """Put ``driver``'s vehicle on the road, centre at ``x`` m in ``lane``, at ``speed``."""
        cls = HighwayTruck if driver.is_truck else HighwayCar
        v = cls.from_driver(self.road, [x, lane * self.config.lane_width], speed, driver,
                            timer=float(self.rng.uniform(0.0, cls.LANE_CHANGE_DELAY)))
        if self.config.car_acceleration is not None and not driver.is_truck:
            v.COMFORT_ACC_MAX = self.config.car_acceleration
        v.uid = self.next_uid
        self.drivers[v.uid] = driver
        self.next_uid += 1
        self.road.vehicles.append(v)

    def _fill(self, speed: float) -> None:
        """Fill every lane from the exit back to the entry with vehicles at ``speed`` m/s, each
        behind its leader by its own IDM equilibrium gap at that speed."""
        for lane in range(self.config.lanes):
            front = self.config.length - EXIT_MARGIN  # m, rear bumper of the vehicle ahead
            while True:
                driver = draw_driver(self.rng, self.config.truck_share)
                centre = front - HighwayCar.DISTANCE_WANTED - speed * driver.time_gap - driver.length / 2
                if centre < driver.length / 2:
                    break
                self._place(driver, centre, lane, speed)
                front = centre - driver.length / 2

    def _hold_back(self, head: QueueHead) -> None:
        """Target speeds past the queue head's start: the head's speed in the lane (at most the
        driver's own), reached linearly over ``HEAD_RAMP`` m."""
        for v in self.road.vehicles:
            desired = self.drivers[v.uid].desired_speed
            share = min(max((v.position[0] - head.start) / HEAD_RAMP, 0.0), 1.0)
            limit = min(desired, head.limit(self.time, v.lane_index[2]))
            v.target_speed = desired + (limit - desired) * share
