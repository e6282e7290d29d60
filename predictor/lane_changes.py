"""LC-LSTM on recorded lane changes: how long before the crossing each one is detected.

A lane change is a change of a vehicle's lane number (``road_frame``: its centre crossing a marking),
its crossing frame c the first frame in the new lane, its direction (left / right, as the driver
sees it) the maneuver that LC-LSTM should predict before it. Its assessment times are every frame t
with a full 2-s history whose maneuver label is this change, t_c - 2 s <= t < t_c (and not before a
previous change of the vehicle, which is that frame's label), and the crossing frame itself.

The detection lead is t_c - t*, t* the earliest assessment time such that P(direction | X) >= 0.5 at
t* and at every later assessment time before the crossing; t* = t_c (lead 0) when that holds at the
crossing frame only, and a change where it holds nowhere is not detected. At the crossing frame the
label is keep already (the centre is in the new lane), so a lead of 0 is rare. A lead is at most the
change's window (t_c minus its first assessment time: 2 s, less where a track starts late or a
previous change is near).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
import torch

from predictor.constants import FUTURE_EVERY, HISTORY, HORIZON, LEFT, MANEUVERS, RIGHT
from predictor.data.samples import Scene, candidates, features_many, frames_per_step, vehicle_split
from predictor.models.inputs import Batch

THRESHOLD = 0.5  # P(direction | X) from which a lane change counts as predicted


@dataclass(frozen=True)
class LaneChange:
    recording: int  # recordingMeta id
    vehicle: int  # track id
    direction: int  # LEFT or RIGHT
    crossing: float  # s, time of the crossing frame in the recording
    window: float  # s, from the first assessment time to the crossing
    lead: float | None  # s, the detection lead; None: not detected


def detection_lead(times, p, crossing, threshold: float = THRESHOLD):
    """The detection lead of one lane change, in the unit of `times` (s, frames), or None (see the
    module docstring).

    Args:
        times: (N,) the assessment times, ascending, none after `crossing`.
        p: (N,) P(direction | X) at those times.
        crossing: the crossing time.
    """
    times, ok = np.asarray(times), np.asarray(p) >= threshold
    assert np.all(np.diff(times) > 0) and (len(times) == 0 or times[-1] <= crossing)
    before = int(np.sum(times < crossing))
    misses = np.flatnonzero(~ok[:before])
    first = misses[-1] + 1 if len(misses) else 0  # start of the run of hits that reaches the crossing
    if first < before:
        return crossing - times[first]
    return 0 if ok[before:].any() else None


def lane_changes(scene: Scene):
    """Yield (track index, crossing index, first assessment index, direction) of every lane change
    of `scene` that has at least one assessment time before its crossing."""
    d = frames_per_step(scene.recording)
    back, ahead = (HISTORY - 1) * d, HORIZON * FUTURE_EVERY * d
    for k, track in enumerate(scene.tracks):
        previous = 0
        for c in np.flatnonzero(track.lane[1:] != track.lane[:-1]) + 1:
            start, previous = max(c - ahead, back, previous), c
            if start < c:
                yield k, int(c), int(start), LEFT if track.lane[c] > track.lane[c - 1] else RIGHT


def inputs_at(scene: Scene, k: int, index: np.ndarray) -> dict:
    """Predictor inputs (arrays named as in samples.npz, no targets) of track k at the indices `index`,
    each with its full 2-s history, built as the training samples are."""
    return features_many(scene, np.full(len(index), k), index)


@torch.no_grad()
def detect(scenes: list[Scene], probs_of: Callable[[Batch], torch.Tensor], vehicles=None,
           batch_size: int = 1024, device="cpu") -> list[LaneChange]:
    """The lane changes of `scenes` with their detection leads.

    Args:
        probs_of: batch -> (B, 3) P(keep, left, right | X), e.g. ``LCLSTM.probs``.
        vehicles: a set of (recording id, track id) to assess; None: every vehicle.
        device: where `probs_of`'s model is; the batches go there.
    """
    found = [(scene, *change) for scene in scenes for change in lane_changes(scene)
             if vehicles is None or (scene.recording.id, scene.tracks[change[0]].id) in vehicles]
    if not found:
        return []
    parts = [inputs_at(scene, k, np.arange(start, c + 1)) for scene, k, c, start, _ in found]
    arrays = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}
    batch = Batch.from_arrays(arrays, targets=False)
    starts = range(0, len(batch), batch_size)
    p = torch.cat([probs_of(batch[s:s + batch_size].to(device)).cpu() for s in starts]).numpy()
    out, row = [], 0
    for scene, k, c, start, direction in found:
        track, rate = scene.tracks[k], scene.recording.frame_rate
        frames = track.frame[start:c + 1]
        lead = detection_lead(frames, p[row:row + len(frames), direction], frames[-1])
        out.append(LaneChange(int(scene.recording.id), int(track.id), direction, float(frames[-1] / rate),
                              float((frames[-1] - frames[0]) / rate), None if lead is None else float(lead / rate)))
        row += len(frames)
    return out


def split_vehicles(scenes: list[Scene], split: str, seed: int) -> set:
    """(recording id, track id) of the vehicles that ``samples.extract`` puts in `split` for `seed`."""
    cand = candidates(scenes, 1)
    chosen = cand[vehicle_split(scenes, cand, split, np.random.default_rng(seed))]
    return {(scenes[s].recording.id, scenes[s].tracks[k].id) for s, k in chosen[:, :2]}


def summarise(changes: list[LaneChange]) -> dict:
    """Counts, the share detected before the crossing (lead > 0) and the median lead (s) of the detected."""
    leads = np.array([c.lead for c in changes if c.lead is not None])
    before = int(np.sum(leads > 0))
    return {"lane_changes": len(changes), "left": sum(c.direction == LEFT for c in changes),
            "right": sum(c.direction == RIGHT for c in changes), "detected_before": before,
            "at_crossing": int(np.sum(leads == 0)), "not_detected": len(changes) - len(leads),
            "share_before": before / len(changes) if changes else None,
            "median_lead": float(np.median(leads)) if len(leads) else None,
            "changes": [asdict(c) for c in changes]}


def format_detections(changes: list[LaneChange]) -> str:
    """One line per lane change and the summary, as text."""
    s = summarise(changes)
    lines = [f"LC-LSTM on {s['lane_changes']} lane changes ({s['left']} left, {s['right']} right): detection lead, "
             f"the time before the crossing from which P(direction) >= {THRESHOLD} holds until the crossing",
             f"{'recording':>10}{'vehicle':>9}{'direction':>10}{'crossing (s)':>14}{'window (s)':>12}{'lead (s)':>10}"]
    for c in changes:
        lead = "-" if c.lead is None else f"{c.lead:.2f}"
        lines.append(f"{c.recording:>10}{c.vehicle:>9}{MANEUVERS[c.direction]:>10}{c.crossing:>14.2f}"
                     f"{c.window:>12.2f}{lead:>10}")
    if changes:
        median = "-" if s["median_lead"] is None else f"{s['median_lead']:.2f} s"
        lines.append(f"detected before the crossing: {s['detected_before']} of {s['lane_changes']} "
                     f"({100 * s['share_before']:.0f}%), only at the crossing: {s['at_crossing']}, not detected: "
                     f"{s['not_detected']}; median lead of the detected {median}")
    return "\n".join(lines)
