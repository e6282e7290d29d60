"""Choosing the ego and its neighbours on a recording, for `warpfrs assess` (and `traffic`'s reach).

Frames: each carriageway's road frame (``predictor.data.road_frame``: x along the driving
direction, y to the driver's left, vehicle centres, m, s). Times are recording times
t = frame / frame rate.

- Assessment times: every ``EVERY`` = 0.2 s (frames that are multiples of frame rate x 0.2 s)
  between ``start`` and ``stop`` at which the ego is observed with 2 s of recorded future. Its
  plan at t is that future: its centres at t + 0.4 .. t + 2.0 s.
- Neighbours at t: the other vehicles of the ego's carriageway with 2 s of recorded history
  (t - 2.0 .. t) whose centre is within ``REACH_X`` = 30 m of the ego's along the road and at most
  ``LANES_ASIDE`` = 1 lane aside (lane numbers of ``road_frame``).
"""
from dataclasses import dataclass

import numpy as np

from predictor.constants import FUTURE_EVERY, HISTORY
from predictor.data.samples import Scene, frames_per_step
from scenarios.risk_loop import EVERY, STEPS
from warpfrs.errors import InputError

REACH_X = 30.0   # m, how far ahead or behind the ego a neighbour may be
LANES_ASIDE = 1
REACH = f"centres within {REACH_X:g} m along the road, at most {LANES_ASIDE} lane aside, 2 s of history"


@dataclass
class Selection:
    """The ego and its neighbour-times in one carriageway (module docstring); T times, N rows."""

    scene: Scene
    ego: int                # the ego's index in scene.tracks
    times: np.ndarray       # (T,) s, recording times of the assessments
    ego_index: np.ndarray   # (T,) each time's index in the ego's track
    rows: np.ndarray        # (N, 3) int: time number, neighbour's index in scene.tracks, index in its track

    @property
    def velocity(self) -> np.ndarray:
        """(N, 2) m/s, each neighbour's velocity at its time."""
        return self.scene.velocity[self.scene.rows_of(self.rows[:, 1], self.rows[:, 2])]


def find_ego(scenes, spec: str) -> tuple:
    """(scene number, track number) of the vehicle ``spec``: its id, or REC:ID (recording id, vehicle
    id); InputError for a malformed, unknown or ambiguous ``spec``."""
    rec, sep, vid = str(spec).rpartition(":")
    try:
        vid, rec = int(vid), int(rec) if sep else None
    except ValueError:
        raise InputError(f"ego: expected a vehicle id or REC:ID (integers), got {spec!r}") from None
    recordings = sorted({s.recording.id for s in scenes})
    if rec is not None and rec not in recordings:
        raise InputError(f"ego: no recording {rec} in the folder (recordings {', '.join(map(str, recordings))})")
    hits = [(s, k) for s, scene in enumerate(scenes) for k, track in enumerate(scene.tracks)
            if track.id == vid and rec in (None, scene.recording.id)]
    held = sorted({scenes[s].recording.id for s, _ in hits})
    if not hits:
        only = recordings[0] if rec is None else rec
        where = "any recording" if rec is None and len(recordings) > 1 else f"recording {only}"
        raise InputError(f"ego: no vehicle {vid} in {where}")
    if len(held) > 1:
        raise InputError(f"ego: vehicle {vid} is in recordings {', '.join(map(str, held))}; "
                         f"name one as REC:ID, e.g. {held[0]}:{vid}")
    return hits[0]


def egos(scenes, specs, start: float = -np.inf, stop: float = np.inf) -> list:
    """(scene number, track number) of every ego of ``specs``: vehicle ids or REC:ID (``find_ego``), or
    the one word ``all``: every vehicle with an assessment time between ``start`` and ``stop`` (s);
    InputError for a named one without."""
    specs = list(specs)
    if "all" in specs:
        if len(specs) > 1:
            raise InputError("ego: 'all' stands alone")
        found = [(s, k) for s, scene in enumerate(scenes) for k in range(len(scene.tracks))
                 if len(assessment_index(scene, k, start, stop))]
        if not found:
            raise InputError("ego: no vehicle has an assessment time (2 s of recorded future) in this window")
        return found
    found = list(dict.fromkeys(find_ego(scenes, spec) for spec in specs))
    for s, k in found:
        check_times(scenes[s], k, assessment_index(scenes[s], k, start, stop), start, stop)
    return found


def assessment_index(scene: Scene, k: int, start: float = -np.inf, stop: float = np.inf) -> np.ndarray:
    """Indices into track ``k`` of ``scene`` of its assessment times between ``start`` and ``stop`` (s)."""
    track = scene.tracks[k]
    rate = scene.recording.frame_rate
    index = np.arange(max(len(track.frame) - STEPS * FUTURE_EVERY * frames_per_step(scene.recording), 0))
    t = track.frame[index] / rate
    return index[(track.frame[index] % round(EVERY * rate) == 0) & (t >= start - 1e-9) & (t <= stop + 1e-9)]


def check_times(scene: Scene, k: int, index: np.ndarray, start: float, stop: float) -> None:
    """InputError when track ``k`` has no assessment time (``index`` empty)."""
    if not len(index):
        track, rate = scene.tracks[k], scene.recording.frame_rate
        span = "" if np.isinf(start) and np.isinf(stop) else f" between {start:g} and {stop:g} s"
        raise InputError(f"ego: vehicle {track.id} of recording {scene.recording.id} has no assessment time{span} "
                         f"(it needs 2 s of recorded future; it is observed {track.frame[0] / rate:.2f} .. "
                         f"{track.frame[-1] / rate:.2f} s)")


def select(scenes, ego: str, start: float = -np.inf, stop: float = np.inf) -> Selection:
    """The assessment times of the vehicle ``ego`` (``find_ego``) between ``start`` and ``stop`` (s)
    and its neighbours at each; InputError when it has no such time."""
    s, k = find_ego(scenes, ego)
    scene = scenes[s]
    index = assessment_index(scene, k, start, stop)
    check_times(scene, k, index, start, stop)
    rows = [(n, j, m) for n, i in enumerate(index) for j, m in neighbours(scene, k, i)]
    return Selection(scene, k, scene.tracks[k].frame[index] / scene.recording.frame_rate, index,
                     np.array(rows, dtype=np.int64).reshape(-1, 3))


def neighbours(scene: Scene, k: int, i: int) -> list:
    """(track number, index in its track) of the neighbours (``REACH``) of track ``k`` of ``scene`` at its
    index ``i``."""
    track = scene.tracks[k]
    back = (HISTORY - 1) * frames_per_step(scene.recording)
    frame, here = track.frame[i], track.position[i]
    found = []
    for j in scene.others_at(frame, k, here[0]):
        other, m = scene.tracks[j], frame - scene.first_frame[j]
        if (m >= back and abs(other.position[m, 0] - here[0]) < REACH_X
                and abs(int(other.lane[m]) - int(track.lane[i])) <= LANES_ASIDE):
            found.append((j, m))
    return found
