"""False alarms in ordinary traffic: the risk loop over ego/neighbour pairs of a highD-format recording.

A pair is a surrounding vehicle at a time t (a training-sample time of ``predictor.data.samples``,
every ``every`` s) and an ego: another vehicle within ``REACH_X`` = 30 m along the road and at most one lane
away, observed over [t, t + 2 s], whose actual future positions at t + 0.4 .. t + 2.0 serve as the
plan. The surrounding vehicle's inputs are built exactly as its training samples are
(``sample_arrays``). A pair is a conflict when the two 4 m x 2 m boxes (the engine's default) overlap at
any 25 Hz frame of (t, t + 2 s]; the false-alarm share is the share of non-conflict pairs whose
P_col raises an alarm (``scenarios.alarm``: P_col >= 20%). Pairs whose speed at t is off the
grid's velocity axes are skipped and counted.
"""
import numpy as np

from predictor.constants import STEP
from predictor.data.samples import candidates, frames_per_step, sample_arrays
from scenarios.alarm import alarms
from scenarios.neighbours import REACH_X
from scenarios.risk_loop import DT, STEPS
from warpfrs.collision import Vehicle, combine, half_extents

HALF = half_extents(Vehicle(), Vehicle())  # m, how close the centres of two default boxes may come


def pairs_of(scenes, every: float) -> list:
    """[(candidate row, ego track index)] over the scenes; candidate rows as ``candidates`` gives."""
    out = []
    for scene_no, scene in enumerate(scenes):
        stride = max(1, round(every * scene.recording.frame_rate))
        d = frames_per_step(scene.recording)
        cand = candidates([scene], stride)
        cand[:, 0] = scene_no
        horizon = np.arange(0, 2 * STEPS * d + 1)                     # frames t .. t + 2 s
        lane_width = np.diff(scene.bounds).mean()
        for row in cand:
            track = scene.tracks[row[1]]
            frame, here = track.frame[row[2]], track.position[row[2]]
            for j in scene.others_at(frame, row[1], here[0]):
                path = scene.positions(np.array([j]), frame + horizon)[0]
                if np.isnan(path).any():
                    continue
                if abs(path[0, 0] - here[0]) < REACH_X and abs(path[0, 1] - here[1]) < 1.5 * lane_width:
                    out.append((row, int(j)))
    return out


def conflict(scene, row, ego: int) -> bool:
    """Whether the two boxes overlap at any frame in (t, t + 2 s]."""
    track = scene.tracks[row[1]]
    d = frames_per_step(scene.recording)
    frames = track.frame[row[2]] + np.arange(1, 2 * STEPS * d + 1)
    gap = np.abs(scene.positions(np.array([ego]), frames)[0] - track.position[row[2] + np.arange(1, len(frames) + 1)])
    return bool(np.any((gap[:, 0] < HALF[0]) & (gap[:, 1] < HALF[1])))


def run_pairs(loop, scenes, pairs) -> dict:
    """P_col of every pair for each approach; returns a JSON-ready summary."""
    from tqdm import tqdm

    rows = np.array([r for r, _ in pairs])
    unique, index = np.unique(rows, axis=0, return_inverse=True)
    prediction = loop.predictor.predict(sample_arrays(scenes, unique, progress=False))
    grid = loop.engine.grid
    p_col = {n: [] for n in loop.names}
    is_conflict, skipped = [], 0
    for (row, ego), i in tqdm(list(zip(pairs, index.ravel())), desc="pairs", unit="pair"):
        scene = scenes[row[0]]
        track = scene.tracks[row[1]]
        v, a = track.velocity[row[2]], track.acceleration[row[2]]
        if not (grid.vx.admissible(v[0]) and grid.vy.admissible(v[1])):
            skipped += 1
            continue
        d = frames_per_step(scene.recording)
        future = track.frame[row[2]] + round(DT / STEP) * d * np.arange(1, STEPS + 1)
        plan = scene.positions(np.array([ego]), future)[0] - track.position[row[2]]
        scored = loop.approaches.assess(prediction, [i], [[0.0, 0.0, v[0], v[1]]], [a], plan[None, None], [Vehicle()])
        for name, (p_step, _) in scored.items():
            p_col[name].append(combine(p_step[0, 0], loop.collision))
        is_conflict.append(conflict(scene, row, ego))
    is_conflict = np.array(is_conflict, dtype=bool)
    out = {"pairs": int(len(is_conflict)), "conflicts": int(is_conflict.sum()), "skipped_off_grid": skipped,
           "false_alarm_share": {}, "alarms_in_conflicts": {}}
    for name, values in p_col.items():
        alarm = alarms(values)
        calm = ~is_conflict
        out["false_alarm_share"][name] = round(float(alarm[calm].mean()), 4) if calm.any() else None
        out["alarms_in_conflicts"][name] = int(alarm[is_conflict].sum())
    return out
