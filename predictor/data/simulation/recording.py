"""Simulate one highD-like recording: two carriageways watched over a 420 m section, like the drone.

Each carriageway is simulated on its own road (``ENTRY`` m of road before the section so that
traffic has sorted itself out, ``EXIT`` m after it so that the section's last vehicles still see
their leaders), after ``WARMUP`` s of filling. A vehicle is in view while its centre is inside
the section. Positions are kept in the simulator's frame (x along the road from the road's start,
y to the driver's right, lane i centred at y = i * lane width); ``highd_tables`` maps them to the
image.

Two regimes (``REGIMES``, ``warpfrs data generate --regime``): ``free``, tuned toward highD
(German motorways in free flow), and ``congested``, toward a morning peak on an urban freeway
(NGSIM US-101): five lanes, cars only, more demand than the road can take, and a queue head
beyond the section (``traffic.QueueHead``) whose speed swings slowly in each lane, so that the
section is inside a moving queue from the first frame (the road starts full) to the last.
"""
from dataclasses import dataclass

import numpy as np

from predictor.constants import FRAME_RATE, LANE_WIDTH
from predictor.data.simulation.traffic import CarriagewayConfig, CarriagewaySim, QueueHead

SECTION = 420.0       # m of road in view
ENTRY = 150.0         # m of road upstream of the section
EXIT = 100.0          # m of road downstream of the section
WARMUP = 40.0         # s simulated before the first recorded frame


@dataclass(frozen=True)
class Regime:
    """What a recording's road and traffic are drawn from (uniform ranges, per carriageway)."""

    lanes: int                            # lanes per carriageway ...
    lanes_share: float                    # ... with this probability, else one lane fewer
    flow_per_lane: tuple[float, float]    # vehicles per hour and lane arriving at the entry
    truck_share: tuple[float, float]
    # ranges of the queue head's mean speed (m/s), its swing about the mean (m/s) and the swing's
    # period (s); None: a free road
    head: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None = None
    car_acceleration: float | None = None  # m/s^2, IDM a of the cars (None: HighwayCar's)


REGIMES = {
    "free": Regime(lanes=3, lanes_share=0.75, flow_per_lane=(700.0, 1100.0),
                   truck_share=(0.1, 0.25)),
    # A queue needs more arrivals than the head lets through; IDM's a is raised from 1.5 because
    # with it the queue collapses into a standing jam within two minutes and then dissolves.
    "congested": Regime(lanes=5, lanes_share=1.0, flow_per_lane=(2600.0, 3000.0),
                        truck_share=(0.0, 0.0), head=((14.0, 22.0), (3.0, 6.0), (60.0, 180.0)),
                        car_acceleration=2.5),
}


@dataclass(frozen=True)
class Layout:
    """One recording's road and demand; index 0 is the upper carriageway, 1 the lower."""

    lanes: tuple[int, int]
    flow: tuple[float, float]         # vehicles per hour and carriageway
    truck_share: tuple[float, float]
    heads: tuple = (None, None)       # traffic.QueueHead per carriageway (None: free road)
    car_acceleration: float | None = None


@dataclass
class Observation:
    """What the drone saw on one carriageway: one row per vehicle and frame, plus the vehicles."""

    frame: np.ndarray     # (R,) int, 1-based recording frame
    uid: np.ndarray       # (R,) int, vehicle key within the carriageway
    position: np.ndarray  # (R, 2) m, centre, simulator frame
    drivers: dict         # uid -> traffic.Driver (size, class)


def draw_layout(rng: np.random.Generator, regime: Regime = REGIMES["free"]) -> Layout:
    """A recording's road and demand from ``regime``. Free: 3 lanes per carriageway (2 in a
    quarter of the recordings), 700-1100 veh/h per lane, 10-25 % trucks. Congested: 5 lanes,
    2600-3000 veh/h per lane arriving, cars only, a queue head per carriageway."""
    lanes = regime.lanes if rng.random() < regime.lanes_share else regime.lanes - 1
    flow = tuple(float(lanes * rng.uniform(*regime.flow_per_lane)) for _ in range(2))
    trucks = tuple(float(rng.uniform(*regime.truck_share)) for _ in range(2))
    heads = (None, None)
    if regime.head is not None:
        speed, amplitude, period = regime.head
        heads = tuple(QueueHead(start=ENTRY + SECTION, speed=float(rng.uniform(*speed)),
                                amplitude=float(rng.uniform(*amplitude)),
                                period=float(rng.uniform(*period)),
                                phases=tuple(float(p) for p in rng.uniform(0.0, 2 * np.pi, lanes)))
                      for _ in range(2))
    return Layout(lanes=(lanes, lanes), flow=flow, truck_share=trucks, heads=heads,
                  car_acceleration=regime.car_acceleration)


def simulate(layout: Layout, frames: int, rng: np.random.Generator, tick=None):
    """Simulate both carriageways; returns ([upper, lower] ``Observation``s, crash and drop counts).

    ``tick(n)`` (optional) is called with the number of frames just recorded, for progress bars.
    """
    dt = 1.0 / FRAME_RATE
    configs = [CarriagewayConfig(lanes=layout.lanes[k], lane_width=LANE_WIDTH,
                                 length=ENTRY + SECTION + EXIT, flow=layout.flow[k],
                                 truck_share=layout.truck_share[k], head=layout.heads[k],
                                 car_acceleration=layout.car_acceleration) for k in range(2)]
    sims = [CarriagewaySim(config, rng, dt) for config in configs]
    for _ in range(int(WARMUP * FRAME_RATE)):
        for sim in sims:
            sim.step()
    rows = [[], []]
    for frame in range(1, frames + 1):
        for k, sim in enumerate(sims):
            sim.step()
            uid, pos = sim.snapshot()
            seen = (pos[:, 0] >= ENTRY) & (pos[:, 0] <= ENTRY + SECTION)
            rows[k].append((np.full(seen.sum(), frame), uid[seen], pos[seen]))
        if tick is not None and frame % FRAME_RATE == 0:
            tick(FRAME_RATE)
    if tick is not None:
        tick(frames % FRAME_RATE)
    observations = []
    for k, sim in enumerate(sims):
        f, u, p = (np.concatenate([r[i] for r in rows[k]]) for i in range(3))
        observations.append(Observation(f.astype(np.int64), u.astype(np.int64), p.reshape(-1, 2),
                                        sim.drivers))
    return observations, sum(s.crashes for s in sims), sum(s.dropped for s in sims)
