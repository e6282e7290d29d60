"""Simulate one highD-like recording: two carriageways watched over a 420 m section, like the drone.

Each carriageway is simulated on its own road (``ENTRY`` m of road before the section so that
traffic has sorted itself out, ``EXIT`` m after it so that the section's last vehicles still see
their leaders), after ``WARMUP`` s of filling. A vehicle is in view while its centre is inside
the section. Positions are kept in the simulator's frame (x along the road from the road's start,
y to the driver's right, lane i centred at y = i * lane width); ``highd_tables`` maps them to the
image.
"""
from dataclasses import dataclass

import numpy as np

from predictor.data.simulation.traffic import CarriagewayConfig, CarriagewaySim

FRAME_RATE = 25       # Hz, highD's, and the simulation's step
SECTION = 420.0       # m of road in view
ENTRY = 150.0         # m of road upstream of the section
EXIT = 100.0          # m of road downstream of the section
WARMUP = 40.0         # s simulated before the first recorded frame
LANE_WIDTH = 3.75     # m


@dataclass(frozen=True)
class Layout:
    """One recording's road and demand; index 0 is the upper carriageway, 1 the lower."""

    lanes: tuple[int, int]
    flow: tuple[float, float]         # vehicles per hour and carriageway
    truck_share: tuple[float, float]


@dataclass
class Observation:
    """What the drone saw on one carriageway: one row per vehicle and frame, plus the vehicles."""

    frame: np.ndarray     # (R,) int, 1-based recording frame
    uid: np.ndarray       # (R,) int, vehicle key within the carriageway
    position: np.ndarray  # (R, 2) m, centre, simulator frame
    drivers: dict         # uid -> traffic.Driver (size, class)


def draw_layout(rng: np.random.Generator) -> Layout:
    """3 lanes per carriageway (2 in a quarter of the recordings), 700-1100 veh/h per lane,
    10-25 % trucks."""
    lanes = 3 if rng.random() < 0.75 else 2
    flow = tuple(float(lanes * rng.uniform(700.0, 1100.0)) for _ in range(2))
    trucks = tuple(float(rng.uniform(0.1, 0.25)) for _ in range(2))
    return Layout(lanes=(lanes, lanes), flow=flow, truck_share=trucks)


def simulate(layout: Layout, frames: int, rng: np.random.Generator, tick=None):
    """Simulate both carriageways; returns ([upper, lower] ``Observation``s, crash and drop counts).

    ``tick(n)`` (optional) is called with the number of frames just recorded, for progress bars.
    """
    dt = 1.0 / FRAME_RATE
    configs = [CarriagewayConfig(lanes=layout.lanes[k], lane_width=LANE_WIDTH,
                                 length=ENTRY + SECTION + EXIT, flow=layout.flow[k],
                                 truck_share=layout.truck_share[k]) for k in range(2)]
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
