"""Training samples from highD-format recordings, as the paper builds them.

A sample is one vehicle at one time t (a frame of the recording): 25 Hz downsampled by 5, 2 s of
history (11 points, t - 2.0 .. t), the future at ``FUTURE`` = 0.4 .. 2.0 s. Sample times are every
``stride`` frames (default 1: every 25 Hz frame, with the 5 Hz history and future taken relative
to that frame; lane-change samples are scarce, and the paper's 45,177 per mode from highD's 5,600
lane changes need it). A time qualifies when the vehicle is observed over [t - 2 s, t + 2 s].

Label: 0 keep, 1 left, 2 right: the first lane change of the vehicle in (t, t + 2 s], direction as
the driver sees it (lane numbers from ``road_frame``: its centre crossing a marking).

Splits are by vehicle: the (recording, vehicle) keys of all the folders given, sorted, are
permuted by ``np.random.default_rng(seed)``; the first 80 % are "train", the next 10 % "val", the
rest "test". The same folders and seed therefore give disjoint splits across separate runs.
``balance`` then draws, with the same generator, equal numbers per label (the rarest label's count)
without replacement.

NPZ arrays (N samples; road frame of ``road_frame``: x along the driving direction, y to the
driver's left; metres, seconds):

- ``recording`` (N,) int32 recordingMeta id, ``vehicle_id`` (N,) int32, ``frame`` (N,) int32 (t),
  ``label`` (N,) int64;
- ``hist`` (N, 11, 2) positions relative to the position at t, ``hist_vel`` (N, 11, 2) m/s,
  ``hist_acc`` (N, 11, 2) m/s^2 at t - 2.0 .. t;
- ``fut`` (N, 5, 2) positions relative to the position at t, ``fut_vel`` (N, 5, 2), ``fut_acc``
  (N, 5, 2) at t + 0.4 .. t + 2.0;
- ``can_left``, ``can_right`` (N,) bool, ``lane_dev`` (N,) float32 in [-1, 1];
- ``nbrs`` (N, 13, 3, 11, 2), ``nbrs_mask`` (N, 13, 3), ``nbrs_valid`` (N, 13, 3, 11): the
  neighbour grid of ``features`` (row 6, column 1 is the vehicle itself; columns left, own, right);
- ``length``, ``width`` (N,) float32 m of the vehicle.
"""
import numpy as np

from predictor.constants import CELL, FUTURE_EVERY, GRID_ROWS, HISTORY, HORIZON, LEFT, MANEUVERS, RIGHT, STEP
from predictor.data.features import build_many
from predictor.data.highd import read_folder
from predictor.data.road_frame import lane_bounds, to_road_frame
from warpfrs.errors import InputError

SPLITS = {"train": (0.0, 0.8), "val": (0.8, 0.9), "test": (0.9, 1.0)}
NEIGHBOUR_REACH = (GRID_ROWS / 2 + 1) * CELL  # m, vehicles farther ahead or behind are not gathered


class Scene:
    """All road-frame tracks of one carriageway of one recording, indexed for sample building."""

    def __init__(self, recording, direction: int, tracks: list):
        self.recording = recording
        self.bounds = lane_bounds(recording, direction)
        self.tracks = tracks
        lengths = np.array([len(t.frame) for t in tracks], dtype=np.int64)
        self.start = np.r_[0, np.cumsum(lengths)[:-1]]      # (K,) first row of each track
        self.first_frame = np.array([t.frame[0] for t in tracks], dtype=np.int64)
        self.length = lengths
        self.position = np.concatenate([t.position for t in tracks])     # (R, 2)
        self.velocity = np.concatenate([t.velocity for t in tracks])
        self.acceleration = np.concatenate([t.acceleration for t in tracks])
        frame = np.concatenate([t.frame for t in tracks])
        owner = np.repeat(np.arange(len(tracks)), lengths)
        order = np.argsort(frame, kind="stable")
        self.by_frame, self.frame_sorted, self.owner_sorted = order, frame[order], owner[order]

    def rows_of(self, tracks, index) -> np.ndarray:
        """Rows of the concatenated tracks (`position`, `velocity`, `acceleration`) of track
        tracks[n] at its index index[n] (any shapes that broadcast)."""
        return self.start[np.asarray(tracks)] + np.asarray(index)

    def others_at(self, frame: int, track: int, x: float) -> np.ndarray:
        """Indices of the other tracks observed at ``frame`` within NEIGHBOUR_REACH of ``x`` (m)."""
        lo, hi = np.searchsorted(self.frame_sorted, [frame, frame + 1])
        rows, owners = self.by_frame[lo:hi], self.owner_sorted[lo:hi]
        near = (np.abs(self.position[rows, 0] - x) < NEIGHBOUR_REACH) & (owners != track)
        return owners[near]

    def positions(self, tracks: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """(len(tracks), F, 2) m positions at `frames`, (F,) for every track or (len(tracks), F) one
        row per track; NaN where a track has no such frame."""
        offset = (frames if np.ndim(frames) == 2 else np.asarray(frames)[None, :]) - self.first_frame[tracks, None]
        ok = (offset >= 0) & (offset < self.length[tracks, None])
        rows = self.start[tracks, None] + np.where(ok, offset, 0)
        return np.where(ok[..., None], self.position[rows], np.nan)


def lane_change_labels(lane: np.ndarray, horizon: int) -> np.ndarray:
    """(T,) label of every index i of a lane sequence: the first change in (i, i + horizon]."""
    changes = np.flatnonzero(lane[1:] != lane[:-1]) + 1
    labels = np.zeros(len(lane), dtype=np.int64)
    if len(changes) == 0:
        return labels
    nxt = np.searchsorted(changes, np.arange(len(lane)), side="right")
    has = nxt < len(changes)
    j = changes[np.minimum(nxt, len(changes) - 1)]
    soon = has & (j - np.arange(len(lane)) <= horizon)
    left = lane[j] > lane[j - 1]
    labels[soon & left] = LEFT
    labels[soon & ~left] = RIGHT
    return labels


def frames_per_step(recording) -> int:
    """25 Hz frames per 0.2 s step (5); the frame rate must be a multiple of 5 Hz."""
    d = recording.frame_rate * STEP
    if abs(d - round(d)) > 1e-6 or round(d) < 1:
        raise InputError(f"{recording.path}: frame rate {recording.frame_rate} Hz is not a "
                         f"multiple of {1 / STEP:g} Hz")
    return int(round(d))


def load_scenes(folders) -> list[Scene]:
    """Read every recording of ``folders`` into one Scene per carriageway."""
    scenes, seen = [], {}
    for folder in folders:
        for rec in read_folder(folder):
            if rec.id in seen:
                raise InputError(f"{rec.path}: recording id {rec.id} also in {seen[rec.id]}")
            seen[rec.id] = rec.path
            by_dir = {}
            for track in rec.tracks:
                by_dir.setdefault(track.direction, []).append(to_road_frame(track, rec))
            scenes += [Scene(rec, d, ts) for d, ts in sorted(by_dir.items())]
    return scenes


def candidates(scenes: list[Scene], stride: int):
    """All qualifying sample times: (scene, track, index in track, label) arrays."""
    out = []
    for s, scene in enumerate(scenes):
        d = frames_per_step(scene.recording)
        back, ahead = (HISTORY - 1) * d, HORIZON * FUTURE_EVERY * d
        for k, track in enumerate(scene.tracks):
            i = np.arange(back, len(track.frame) - ahead)
            i = i[track.frame[i] % stride == 0]
            labels = lane_change_labels(track.lane, ahead)[i]
            out.append(np.stack([np.full_like(i, s), np.full_like(i, k), i, labels], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 4), dtype=np.int64)


def vehicle_split(scenes: list[Scene], cand: np.ndarray, split: str, rng) -> np.ndarray:
    """Mask of the candidates whose vehicle falls in ``split`` (see the module docstring)."""
    keys = np.array([(scenes[s].recording.id, scenes[s].tracks[k].id) for s, k in cand[:, :2]],
                    dtype=np.int64).reshape(-1, 2)
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    rank = np.empty(len(unique), dtype=np.int64)
    rank[rng.permutation(len(unique))] = np.arange(len(unique))
    lo, hi = SPLITS[split]
    pos = rank / max(len(unique), 1)
    return ((pos >= lo) & (pos < hi))[inverse.ravel()]


def balanced(labels: np.ndarray, rng) -> np.ndarray:
    """Sorted indices of an equal-size random draw (without replacement) from each label."""
    pools = [np.flatnonzero(labels == c) for c in range(len(MANEUVERS))]
    n = min(len(p) for p in pools)
    if n == 0:
        empty = MANEUVERS[[len(p) for p in pools].index(0)]
        raise InputError(f"cannot balance: no '{empty}' samples")
    return np.sort(np.concatenate([rng.choice(p, n, replace=False) for p in pools]))


def features_many(scene: Scene, tracks, index, chunk: int = 4096) -> dict:
    """Stacked predictor inputs of the vehicle-times (tracks[n], index[n]) of `scene` (track number,
    index in its track): `build_many` of each one's 2-s history and of the carriageway's other
    vehicles observed at t within NEIGHBOUR_REACH of it along the road. What a training sample
    holds besides its future, and what the risk loop on a recording, the confidence tracker and the
    lane-change detection feed the predictor; `chunk` vehicle-times at a time."""
    tracks, index = np.asarray(tracks, dtype=np.int64), np.asarray(index, dtype=np.int64)
    parts = [_features_chunk(scene, tracks[s:s + chunk], index[s:s + chunk])
             for s in range(0, max(len(tracks), 1), chunk)]
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


def _features_chunk(scene: Scene, tracks: np.ndarray, index: np.ndarray) -> dict:
    d = frames_per_step(scene.recording)
    back = np.arange(-(HISTORY - 1) * d, 1, d)                      # (11,) frames before t
    rows = scene.rows_of(tracks[:, None], index[:, None] + back)     # (N, 11)
    frame = scene.first_frame[tracks] + index                       # (N,) t's frame (frames run on per track)
    # the other vehicles observed at t: each vehicle-time's run of the frame-sorted rows
    lo, hi = np.searchsorted(scene.frame_sorted, frame), np.searchsorted(scene.frame_sorted, frame + 1)
    owner = np.repeat(np.arange(len(tracks)), hi - lo)
    at = np.arange(len(owner)) - np.repeat(np.cumsum(hi - lo) - (hi - lo), hi - lo) + np.repeat(lo, hi - lo)
    others = scene.owner_sorted[at]
    x = scene.position[scene.rows_of(tracks, index), 0]
    near = (np.abs(scene.position[scene.by_frame[at], 0] - x[owner]) < NEIGHBOUR_REACH) & (others != tracks[owner])
    owner, others = owner[near], others[near]
    nbr_hist = scene.positions(others, frame[owner, None] + back).reshape(-1, HISTORY, 2)
    return build_many(scene.position[rows], scene.velocity[rows], scene.acceleration[rows], nbr_hist, owner,
                      scene.bounds)


def sample_arrays(scenes: list[Scene], cand: np.ndarray, progress: bool = True, chunk: int = 4096) -> dict:
    """Features, futures and identifiers of the samples ``cand`` (rows of ``candidates``), each
    scene's `chunk` at a time (`features_many`)."""
    from tqdm import tqdm

    n = len(cand)
    out = {"recording": np.zeros(n, np.int32), "vehicle_id": np.zeros(n, np.int32),
           "frame": np.zeros(n, np.int32), "label": cand[:, 3].astype(np.int64),
           "length": np.zeros(n, np.float32), "width": np.zeros(n, np.float32)}
    for name in ("fut", "fut_vel", "fut_acc"):
        out[name] = np.zeros((n, HORIZON, 2), np.float32)
    bar = tqdm(total=n, desc="samples", unit="sample", disable=not progress)
    for s in dict.fromkeys(cand[:, 0].tolist()):
        scene, mine = scenes[s], np.flatnonzero(cand[:, 0] == s)
        ahead = FUTURE_EVERY * frames_per_step(scene.recording) * np.arange(1, HORIZON + 1)
        for first in range(0, len(mine), chunk):
            j = mine[first:first + chunk]
            k, i = cand[j, 1], cand[j, 2]
            for name, value in features_many(scene, k, i, chunk).items():
                if name not in out:
                    out[name] = np.zeros((n,) + value.shape[1:], value.dtype)
                out[name][j] = value
            here = scene.rows_of(k, i)
            future = here[:, None] + ahead
            out["fut"][j] = scene.position[future] - scene.position[here][:, None]
            out["fut_vel"][j], out["fut_acc"][j] = scene.velocity[future], scene.acceleration[future]
            tracks = [scene.tracks[t] for t in k]
            out["recording"][j] = scene.recording.id
            out["vehicle_id"][j] = [t.id for t in tracks]
            out["frame"][j] = scene.first_frame[k] + i
            out["length"][j], out["width"][j] = [t.length for t in tracks], [t.width for t in tracks]
            bar.update(len(j))
    bar.close()
    return out


def extract(folders, split=None, balance=False, seed=0, stride=1, progress=True) -> dict:
    """Samples of the recordings in ``folders`` (NPZ arrays of the module docstring).

    Args:
        folders: folders of highD-format recordings.
        split: "train", "val", "test", or None for all vehicles.
        balance: draw equal numbers of keep / left / right samples.
        seed: seeds the split permutation and the balanced draw.
        stride: frames between sample times (1: every frame).
    """
    if split is not None and split not in SPLITS:
        raise InputError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    if stride < 1:
        raise InputError(f"stride must be at least 1, got {stride}")
    scenes = load_scenes(folders)
    cand = candidates(scenes, stride)
    rng = np.random.default_rng(seed)
    if split is not None:
        cand = cand[vehicle_split(scenes, cand, split, rng)]
    if balance:
        cand = cand[balanced(cand[:, 3], rng)]
    if len(cand) == 0:
        raise InputError(f"no samples in {', '.join(folders)} (tracks shorter than 4 s?)")
    return sample_arrays(scenes, cand, progress)
