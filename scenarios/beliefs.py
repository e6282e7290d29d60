"""Confidence-aware predictions on recordings: each vehicle's belief (`predictor.confidence`) from
its recorded motion.

A vehicle first assessed at t has no belief yet; `warm_up` gives it one from the recording, as a
tracker would have built it while the vehicle was in view: the predictions made for it at
t - 2.0, t - 1.6, .. t - 0.4 s (those with 2 s of recorded history), each observed and remembered
in time order. `confident` then feeds the vehicle-times at t (observe, remember) and returns the
belief-weighted mixtures. The calibration warms every vehicle-time up on its own tracker key (a
fresh belief each); the assessment loop keeps one tracker over its times (`online`).
"""
import numpy as np

from predictor.constants import FUTURE_EVERY, HISTORY, HORIZON
from predictor.data.samples import features_many, frames_per_step


def inputs_at(scenes, vehicles) -> dict:
    """Stacked predictor inputs of the vehicle-times `vehicles` ((scene, track, index) each), in
    their order (`features_many` per scene)."""
    vehicles = np.asarray(vehicles, dtype=np.int64).reshape(-1, 3)
    out = {}
    for s in dict.fromkeys(vehicles[:, 0].tolist()):
        mine = np.flatnonzero(vehicles[:, 0] == s)
        for name, value in features_many(scenes[s], vehicles[mine, 1], vehicles[mine, 2]).items():
            out.setdefault(name, np.zeros((len(vehicles),) + value.shape[1:], value.dtype))[mine] = value
    return out


def past_times(scene, index: int) -> list:
    """Track indices of the predictions 0.4 .. 2.0 s before `index` with 2 s of history, oldest first."""
    d = frames_per_step(scene.recording)
    back, step = (HISTORY - 1) * d, FUTURE_EVERY * d
    return [index - j * step for j in range(HORIZON, 0, -1) if index - j * step >= back]


def state(scene, k: int, i: int) -> tuple:
    """(time s, position (2,) m, velocity (2,) m/s) of track k at its index i."""
    track = scene.tracks[k]
    return track.frame[i] / scene.recording.frame_rate, track.position[i], track.velocity[i]


def warm_up(tracker, scenes, predictor, keys, vehicles) -> None:
    """Feed `tracker` the recorded past of the vehicle-times `vehicles` ((scene, track, index)) under
    `keys`: the predictions for each at t - 2.0 .. t - 0.4, observed and remembered in time order."""
    jobs = [(key, (s, k, j)) for key, (s, k, i) in zip(keys, vehicles) for j in past_times(scenes[s], i)]
    if not jobs:
        return
    prediction = predictor.predict(inputs_at(scenes, [v for _, v in jobs]))
    for n, (key, (s, k, j)) in enumerate(jobs):
        t, position, velocity = state(scenes[s], k, j)
        tracker.observe(key, t, position)
        tracker.remember(key, t, position, velocity, prediction.weights[n], prediction.mean[n], prediction.std[n],
                         prediction.rho[n])


def confident(tracker, scenes, keys, vehicles, prediction):
    """The belief-weighted `prediction` (rows: the vehicle-times `vehicles`, fed to `tracker` now
    under `keys`) -> (`Prediction` with S x M components per step, beliefs (B, S))."""
    times, positions, velocities = zip(*(state(scenes[s], k, i) for s, k, i in vehicles))
    return tracker.step(keys, times, np.array(positions), np.array(velocities), prediction)


def tracker(confidence):
    """A `predictor.confidence.Tracker` of the settings `confidence`, None for None (off)."""
    if confidence is None:
        return None
    from predictor.confidence import Tracker

    return Tracker(confidence)


def online(tracker, scene, predictor, rows, prediction, keys=None):
    """The belief-weighted `prediction` of the neighbour-times `rows` ((time number, track, index),
    in time order) of one carriageway `scene`, each under its key of `tracker` (`keys`, default its
    track): a key seen for the first time is warmed up on its vehicle's recorded past first."""
    vehicles = [(0, int(k), int(i)) for _, k, i in rows]
    keys = [k for _, k, _ in vehicles] if keys is None else list(keys)
    fresh = {}
    for key, vehicle in zip(keys, vehicles):
        if key not in tracker.beliefs:
            fresh.setdefault(key, vehicle)
    warm_up(tracker, [scene], predictor, list(fresh), list(fresh.values()))
    return confident(tracker, [scene], keys, vehicles, prediction)[0]
