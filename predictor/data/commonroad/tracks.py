"""Trajectories -> highD-format tracks: each obstacle's states checked (`plausibility`), mapped
into its carriageway's road frame (``lanes``), smoothed by a local cubic fit in time and checked
again before it is written (docs/data.md, "CommonRoad import": trajectories, vehicles)."""
from dataclasses import dataclass, field

import numpy as np

from predictor.data.commonroad.lanes import carriageways
from predictor.data.commonroad.reading import raw_track
from predictor.data.features import lane_of
from predictor.data.highd_format import LOWER, UPPER
from predictor.data.highd_writer import CarriagewayTracks, layout_markings
from predictor.data.plausibility import motion_problem, position_problem, size_problem, times_problem
from warpfrs.errors import InputError

SMOOTH_WINDOW = 2.0       # s, local cubic fit of the trajectories
SMOOTH_ORDER = 3
MIN_STEPS = SMOOTH_ORDER + 1  # time steps a track needs (a cubic fit)
OFF_ROAD = 1.0            # lane widths: a vehicle's median distance outside the lanes to skip it
CHUNK = 512               # output frames fitted at once (bounds the fit's memory)


@dataclass
class Converted:
    """One scenario as highD-format tracks, and what was left out."""

    scenario_id: str
    carriageways: list     # highd_writer.CarriagewayTracks, upper first
    upper_markings: np.ndarray
    lower_markings: np.ndarray
    vehicles: int
    no_trajectory: int     # obstacles skipped: no trajectory
    too_short: int         # tracks skipped: fewer than MIN_STEPS time steps
    off_road: int          # vehicles skipped: off both carriageways
    implausible: list = field(default_factory=list)  # (obstacle id, reason) of tracks skipped


def convert(scenario, frame_rate: int) -> Converted:
    """``scenario`` (a CommonRoad ``Scenario``) as highD-format tracks at ``frame_rate`` Hz."""
    dt = float(scenario.dt)
    ways = carriageways(scenario.lanelet_network)
    vehicles, implausible = [], []
    no_trajectory, too_short = len(scenario.static_obstacles), 0
    for obstacle in scenario.dynamic_obstacles:
        track = raw_track(obstacle)
        if track is None:
            no_trajectory += 1
        elif len(track[0]) < MIN_STEPS:
            too_short += 1
        elif problem := _raw_problem(track[0] * dt, *track[1:]):
            implausible.append((obstacle.obstacle_id, problem))
        else:
            vehicles.append((obstacle, *track))
    if not vehicles:
        raise InputError(_none_left(too_short, 0, implausible, "with a trajectory"))
    rows, sizes, off_road, short = _road_tracks(ways, vehicles, dt, frame_rate, implausible)
    too_short += short
    if not any(rows.values()):
        raise InputError(_none_left(too_short, off_road, implausible, "left"))
    tracks = [_carriageway_tracks(w, rows[w.direction], sizes[w.direction])
              for w in ways if rows[w.direction]]
    lanes = {w.direction: (w.lanes, w.width) for w in ways}
    lanes.setdefault(UPPER, lanes[LOWER])
    upper, lower = layout_markings((lanes[UPPER][0], lanes[LOWER][0]),
                                   (lanes[UPPER][1], lanes[LOWER][1]))
    return Converted(str(scenario.scenario_id), tracks, upper, lower,
                     sum(len(r) for r in rows.values()), no_trajectory, too_short, off_road,
                     implausible)


def _raw_problem(times, centre, size):
    """Why an obstacle's recorded states are no track to convert, or None."""
    return position_problem(centre) or times_problem(times) or size_problem(*size[:2])


def _none_left(too_short: int, off_road: int, implausible: list, what: str) -> str:
    """The reason a scenario gives no track."""
    parts = [f"{n} {name}" for n, name in ((too_short, f"shorter than {MIN_STEPS} time steps"),
                                           (off_road, "off the road"),
                                           (len(implausible), "implausible")) if n]
    return f"no vehicle {what}" + (f" ({', '.join(parts)})" if parts else "")


def _road_tracks(ways, vehicles, dt, frame_rate, implausible):
    """Per direction the (id, frame, pos, vel, acc, lane) rows and id -> size of the
    ``vehicles`` (obstacle, steps, centres, size) on ``ways``, the counts of those off the road
    and too short at ``frame_rate``; implausible smoothed tracks are added to ``implausible``."""
    starts = np.cumsum([0] + [len(v[1]) for v in vehicles])
    world = np.concatenate([v[2] for v in vehicles])
    mapped = [w.road_frame(world) for w in ways]
    rows = {w.direction: [] for w in ways}
    sizes = {w.direction: {} for w in ways}
    off_road = too_short = 0
    for v, (obstacle, steps, _, size) in enumerate(vehicles):
        part = slice(starts[v], starts[v + 1])
        outside = [np.median(m[1][part]) / w.width for w, m in zip(ways, mapped)]
        k = int(np.argmin(outside))
        if not outside[k] <= OFF_ROAD:
            off_road += 1
            continue
        frame, pos, vel, acc = smooth(steps * dt, mapped[k][0][part], frame_rate)
        if not len(frame):
            too_short += 1
            continue
        if problem := motion_problem(pos, vel, acc):
            implausible.append((obstacle.obstacle_id, problem))
            continue
        way = ways[k]
        rows[way.direction].append((obstacle.obstacle_id, frame, pos, vel, acc,
                                    lane_of(pos[:, 1], way.bounds)))
        sizes[way.direction][obstacle.obstacle_id] = size
    return rows, sizes, off_road, too_short


def smooth(times: np.ndarray, values: np.ndarray, frame_rate: int):
    """Local cubic fit of one track (docs/data.md), evaluated at the output frames.

    Args:
        times: (T,) s, increasing sample times (time step * dt), T >= MIN_STEPS.
        values: (T, C) the samples (road-frame positions, m).
        frame_rate: output rate, Hz; output frame f is at time (f - 1) / frame_rate.

    Returns: frames (F,) int, and the fit's value (F, C), first (F, C) and second (F, C)
    derivatives (m, m/s, m/s^2) at those frames' times within [times[0], times[-1]].
    """
    first = int(np.ceil(times[0] * frame_rate - 1e-6))
    last = int(np.floor(times[-1] * frame_rate + 1e-6))
    frames = np.arange(first, last + 1) + 1
    t_out = (frames - 1) / frame_rate
    step = float(np.median(np.diff(times)))
    n = min(max(2 * int(round(SMOOTH_WINDOW / 2 / step)) + 1, MIN_STEPS), len(times))
    right = np.clip(np.searchsorted(times, t_out), 1, len(times) - 1)
    centre = np.where(t_out - times[right - 1] < times[right] - t_out, right - 1, right)
    start = np.clip(centre - n // 2, 0, len(times) - n)
    scale = SMOOTH_WINDOW / 2
    coef = np.empty((len(frames), SMOOTH_ORDER + 1, values.shape[1]))
    for lo in range(0, len(frames), CHUNK):
        idx = start[lo:lo + CHUNK, None] + np.arange(n)                # (F', n)
        tau = (times[idx] - t_out[lo:lo + CHUNK, None]) / scale         # (F', n), dimensionless
        vander = tau[..., None] ** np.arange(SMOOTH_ORDER + 1)          # (F', n, p + 1)
        vt = np.swapaxes(vander, 1, 2)
        coef[lo:lo + CHUNK] = np.linalg.solve(vt @ vander, vt @ values[idx])  # (F', p + 1, C)
    return frames, coef[:, 0], coef[:, 1] / scale, 2 * coef[:, 2] / scale**2


def _carriageway_tracks(way, rows: list, sizes: dict) -> CarriagewayTracks:
    """The writer's input for one carriageway (``lanes.Carriageway``) from (id, frame, pos, vel,
    acc, lane) per vehicle (at least one)."""
    ids, frame, pos, vel, acc, lane = zip(*rows)
    return CarriagewayTracks(
        direction=way.direction, frame=np.concatenate(frame),
        vehicle=np.repeat(np.array(ids, dtype=np.int64), [len(f) for f in frame]),
        position=np.concatenate(pos), velocity=np.concatenate(vel),
        acceleration=np.concatenate(acc), lane=np.concatenate(lane), sizes=sizes,
        section=(way.begin - way.x_shift, way.end - way.x_shift))
