"""Lane-change sequences with ghost egos: how early each approach warns of a recorded lane change.

Ghost-ego calibration (`scenarios.calibration`) scores single vehicle-times; here each recorded lane
change is a sequence of assessments, as an ego driving in the target lane would see them:

1. Lane changes: every change of `predictor.lane_changes.lane_changes` (the changer's centre crossing
   a marking at its crossing index c), or `count` of them drawn at random.
2. Ghosts: `ghosts` collision and `ghosts` near-miss egos per lane change on constant-velocity plans,
   centred in the target lane, a `Vehicle()` box. Each is drawn at a reference index r ~ U[c, c +
   EVENT s] at the changer's speed there plus dv ~ U[DV] (at least 0 m/s), dx ahead of its centre:
   dx ~ U(-h_x, h_x) for a collision ghost (h the half summed lengths and widths of the boxes),
   dx = +-(h_x + U[CLEARANCE]) for a near miss. The recording then decides, over the changer's
   track up to EVENT + 2 s after c: a collision ghost is kept when the boxes overlap, its event the
   first overlap; a near miss when they never overlap and the smallest clearance (the gap between
   the boxes, m) lies in CLEARANCE, its event the closest approach. Either event must lie within
   EVENT s of the crossing with 2 s of track after it. Up to TRIES draws per wanted ghost.
3. Assessments: every 0.2 s on a clock through the crossing frame, the ticks in the LEAD s before a
   ghost's event that have 2 s of recorded history and the changer's speed on the grid: each
   approach's P_col for the ghost's plan at t + 0.4 .. t + 2.0 s. `predicted_confidence` weights the
   mixtures by the changer's belief, warmed up on its recorded past at the first tick and updated at
   every tick (`scenarios.beliefs`).
4. Warning time of a collision ghost: its first overlap minus its first alarm (`scenarios.alarm`); a
   near-miss ghost with an alarm at any of its ticks is a false alarm. Per approach and threshold the
   warned share, the mean warning time and the share of near misses alarmed, the matched threshold
   (the smallest with at most `FALSE_ALARM_BUDGET` of the near misses alarmed) and the lead over each
   other approach there: `scenarios.sweep.warning_table`, `matched_thresholds`, `matched_leads`.

All draws come from one generator seeded by `seed`, in the driver (`units`); a unit is one lane
change (`change_unit`), and `summarize` builds the tables from the units in their order.
"""
import time
from dataclasses import dataclass

import numpy as np

from predictor.constants import DT, HISTORY, HORIZON, STEP
from predictor.data.samples import frames_per_step, sample_arrays
from predictor.lane_changes import lane_changes
from scenarios import beliefs, execution, sweep
from scenarios.approaches import APPROACHES, Approaches, modes
from scenarios.calibration import CHUNK, DV, GHOST
from scenarios.grids import on_grid
from warpfrs.collision import Vehicle, combine, half_extents
from warpfrs.errors import InputError

CONFIDENT = "predicted_confidence"   # the predicted approach with confidence awareness
SEQUENCE_APPROACHES = ("predicted", CONFIDENT) + APPROACHES[1:]
LEAD = 4.0               # s of assessments before a ghost's event
EVENT = 2.0              # s, a ghost's event lies within this of the crossing
CLEARANCE = (0.3, 2.0)   # m, a near miss's closest approach
TRIES = 20               # draws per wanted ghost, at most
THRESHOLDS = (0.01, 0.02) + sweep.SWEEP_THRESHOLDS + (0.95, 0.98, 0.99)   # near misses keep P_col high


@dataclass
class Ghosts:
    """G ghost egos of one lane change: x(t) = x_ref + v (t - t_ref), y fixed (road frame, m, s)."""

    t_ref: np.ndarray      # (G,) s
    x_ref: np.ndarray      # (G,) m
    v: np.ndarray          # (G,) m/s
    y: np.ndarray          # (G,) m, the target lane's centre
    collision: np.ndarray  # (G,) bool: collision ghost (else near miss)
    event: np.ndarray      # (G,) track index of the first overlap / closest approach
    clearance: np.ndarray  # (G,) m, the smallest gap between the boxes (0 for a collision)

    def __getitem__(self, rows) -> "Ghosts":
        return Ghosts(*(getattr(self, f)[rows] for f in self.__dataclass_fields__))

    @staticmethod
    def join(parts) -> "Ghosts":
        return Ghosts(*(np.concatenate([getattr(p, f) for p in parts]) for f in Ghosts.__dataclass_fields__))

    def centres(self, t) -> np.ndarray:
        """(G, *shape(t), 2) m, the ghosts' centres at the times `t` (s)."""
        t = np.asarray(t, dtype=float)
        x = self.x_ref.reshape((-1,) + (1,) * t.ndim) + self.v.reshape((-1,) + (1,) * t.ndim) * (
            t[None] - self.t_ref.reshape((-1,) + (1,) * t.ndim))
        return np.stack([x, np.broadcast_to(self.y.reshape((-1,) + (1,) * t.ndim), x.shape)], axis=-1)


def times_of(scene, k: int, index) -> np.ndarray:
    """s of the recording at the indices `index` of track k."""
    return scene.tracks[k].frame[np.asarray(index)] / scene.recording.frame_rate


def gaps(scene, k: int, ghosts: Ghosts, index) -> tuple:
    """(clearance (G, n) m, overlap (G, n) bool) of the ghosts and track k's recorded box at its
    indices `index`: the boxes overlap when |dx| < h_x and |dy| < h_y (calibration's rule); the
    clearance is the Euclidean gap between the boxes, 0 where they touch or overlap."""
    track = scene.tracks[k]
    d = np.abs(ghosts.centres(times_of(scene, k, index)) - track.position[index][None])   # (G, n, 2)
    h = np.array(half_extents(Vehicle(track.length, track.width), GHOST))
    return np.hypot(*np.moveaxis(np.maximum(d - h, 0.0), -1, 0)), np.all(d < h, axis=-1)


def frames(scene, seconds: float) -> int:
    """Track indices spanning `seconds` (a multiple of 0.2 s) of `scene`'s recording."""
    return int(round(seconds / STEP)) * frames_per_step(scene.recording)


def outcomes(scene, k: int, c: int, ghosts: Ghosts) -> tuple:
    """(event index (G,), clearance (G,), collided (G,), usable (G,)) of the ghosts against track k's
    lane change crossing at c: the recording up to c + EVENT + 2 s decides (module docstring)."""
    last = min(len(scene.tracks[k].frame) - 1, c + frames(scene, EVENT + HORIZON * DT))
    clear, over = gaps(scene, k, ghosts, np.arange(last + 1))
    collided = over.any(axis=1)
    event = np.where(collided, np.argmax(over, axis=1), np.argmin(clear, axis=1))
    smallest = np.where(collided, 0.0, clear.min(axis=1))
    usable = (np.abs(event - c) <= frames(scene, EVENT)) & (event + frames(scene, HORIZON * DT) <= last)
    return event, smallest, collided, usable


def candidates(scene, k: int, c: int, n: int, collision: bool, rng) -> Ghosts:
    """n ghost draws of one kind at reference indices in [c, c + EVENT s] (module docstring)."""
    track = scene.tracks[k]
    r = rng.integers(c, min(c + frames(scene, EVENT), len(track.frame) - 1) + 1, n)
    v = np.maximum(track.velocity[r, 0] + rng.uniform(*DV, n), 0.0)
    hx = half_extents(Vehicle(track.length, track.width), GHOST)[0]
    dx = rng.uniform(-hx, hx, n) if collision else rng.choice([-1.0, 1.0], n) * (hx + rng.uniform(*CLEARANCE, n))
    lane = track.lane[c]
    y = np.full(n, (scene.bounds[lane] + scene.bounds[lane + 1]) / 2)
    return Ghosts(times_of(scene, k, r), track.position[r, 0] + dx, v, y, np.full(n, collision),
                  np.zeros(n, np.int64), np.zeros(n))


def draw_ghosts(scene, k: int, c: int, count: int, rng) -> Ghosts:
    """`count` collision and `count` near-miss ghosts of track k's lane change at c (fewer where
    TRIES draws per ghost do not find them), in that order."""
    kept = []
    for collision in (True, False):
        found = []
        for _ in range(TRIES):
            if sum(len(f.v) for f in found) >= count:
                break
            drawn = candidates(scene, k, c, count, collision, rng)
            drawn.event, drawn.clearance, collided, usable = outcomes(scene, k, c, drawn)
            ok = usable & (collided if collision else ~collided & (drawn.clearance >= CLEARANCE[0])
                           & (drawn.clearance <= CLEARANCE[1]))
            found.append(drawn[ok])
        kept.append(Ghosts.join(found)[:count])
    return Ghosts.join(kept)


def ticks(scene, k: int, c: int, events: np.ndarray, grid) -> np.ndarray:
    """Track indices c + m d (d per 0.2 s) in the LEAD s before the latest of `events` and from
    LEAD s before the earliest, with 2 s of recorded history and the speed on `grid`."""
    d = frames_per_step(scene.recording)
    lo = max(int(events.min()) - frames(scene, LEAD), (HISTORY - 1) * d)
    m = np.arange(int(np.ceil((lo - c) / d)), int(np.floor((int(events.max()) - 1 - c) / d)) + 1)
    index = c + d * m
    return index[on_grid(grid, scene.tracks[k].velocity[index])] if len(index) else index


def window(scene, k: int, index: np.ndarray, event: int) -> np.ndarray:
    """(T,) bool: the ticks `index` within the LEAD s before the track index `event`."""
    return (index < event) & (index >= event - frames(scene, LEAD))


@dataclass(frozen=True)
class Change:
    """One lane change to assess: track k of scenes[s] crossing at index c, its ghosts and ticks."""

    s: int
    k: int
    c: int
    direction: int
    ghosts: Ghosts
    ticks: np.ndarray


def draw(scenes, count, ghosts: int, seed: int, grid) -> tuple:
    """(changes with at least one assessable ghost, lane changes drawn): `count` lane changes of
    `scenes` drawn at random (None: all), each with its ghosts; one generator seeded by `seed`."""
    found = [(s, k, c, direction) for s, scene in enumerate(scenes) for k, c, _, direction in lane_changes(scene)]
    if not found:
        raise InputError("no lane change with 2 s of recorded history before its crossing in the recordings")
    rng = np.random.default_rng(seed)
    if count is not None:
        if count > len(found):
            raise InputError(f"lane_changes: {count} asked, the recordings hold {len(found)}")
        found = [found[i] for i in sorted(rng.choice(len(found), count, replace=False))]
    changes = []
    for s, k, c, direction in found:
        drawn = draw_ghosts(scenes[s], k, c, ghosts, rng)
        index = ticks(scenes[s], k, c, drawn.event, grid) if len(drawn.v) else np.zeros(0, np.int64)
        seen = np.array([window(scenes[s], k, index, e).any() for e in drawn.event], dtype=bool)
        if seen.any():
            changes.append(Change(s, k, c, direction, drawn[seen], index))
    return changes, len(found)


def make_runners(engine, approaches: tuple, collision: str, confidence) -> dict:
    """name -> the `Approaches` that scores it: one for predicted and the Markov baselines, one of
    S x 3 components per step for `predicted_confidence` (its results under "predicted")."""
    plain = tuple(a for a in approaches if a != CONFIDENT)
    runner = Approaches(engine, plain, collision, batch=CHUNK, ego=GHOST) if plain else None
    confident = (Approaches(engine, ("predicted",), collision, batch=CHUNK, ego=GHOST, modes=modes(confidence))
                 if CONFIDENT in approaches else None)
    return {name: confident if name == CONFIDENT else runner for name in approaches}


def predictions(scenes, predictor, rows: np.ndarray, approaches: tuple, confidence) -> dict:
    """"plain" and CONFIDENT -> the predictions of the ticks `rows` of one changer (as asked); the
    confident ones with one belief over the ticks, warmed up on the recorded past at the first."""
    if "predicted" not in approaches and CONFIDENT not in approaches:
        return {}
    plain = predictor.predict(sample_arrays(scenes, rows, progress=False))
    out = {"plain": plain}
    if CONFIDENT in approaches:
        tracker, vehicles = beliefs.tracker(confidence), rows[:, :3].tolist()
        beliefs.warm_up(tracker, scenes, predictor, [0], vehicles[:1])
        out[CONFIDENT] = beliefs.confident(tracker, scenes, [0] * len(rows), vehicles, plain)[0]
    return out


def score_change(scenes, predictor, runners: dict, change: Change, confidence) -> dict:
    """P_col of every ghost of `change` at every tick, per approach: the JSON-ready unit result."""
    scene, track = scenes[change.s], scenes[change.s].tracks[change.k]
    index = change.ticks
    rows = np.stack([np.full_like(index, change.s), np.full_like(index, change.k), index, np.zeros_like(index)], 1)
    tau = DT * np.arange(1, HORIZON + 1)
    t = times_of(scene, change.k, index)
    plans = np.moveaxis(change.ghosts.centres(t[:, None] + tau[None]), 0, 1) - track.position[index][:, None, None]
    states = [[0.0, 0.0, *track.velocity[i]] for i in index]
    accels, boxes = track.acceleration[index], [Vehicle(track.length, track.width)] * len(index)
    made = predictions(scenes, predictor, rows, tuple(runners), confidence)
    p_col, seconds = {}, {}
    for name, runner in runners.items():
        inner = "predicted" if name == CONFIDENT else name
        before = runner.seconds[inner]
        prediction = made.get(CONFIDENT if name == CONFIDENT else "plain")
        p_step, _ = runner.assess(prediction, np.arange(len(index)), states, accels, plans, boxes, names=[inner])[inner]
        p_col[name] = np.clip(combine(p_step, runner.collision), 0.0, 1.0).round(6).tolist()
        seconds[name] = round(runner.seconds[inner] - before, 3)
    g = change.ghosts
    return {"recording": int(scene.recording.id), "vehicle": int(track.id), "direction": int(change.direction),
            "crossing": float(times_of(scene, change.k, change.c)), "times": t.tolist(),
            "event": times_of(scene, change.k, g.event).tolist(), "collision": g.collision.tolist(),
            "clearance": g.clearance.round(4).tolist(),
            "speed_diff": (g.v - track.velocity[g.event, 0]).round(3).tolist(),
            "windows": [window(scene, change.k, index, e).tolist() for e in g.event],
            "p_col": p_col, "seconds": seconds}


def change_unit(models, folders: tuple, approaches: tuple, collision: str, change: Change, confidence=None) -> dict:
    """A unit (`scenarios.execution`): `score_change` with this process's recordings of `folders`,
    predictor and engine of `models` (a `risk_loop.Models`), built once per process."""
    scenes = execution.scenes(folders)
    predictor = models.load_predictor() if {"predicted", CONFIDENT} & set(approaches) else None
    runners = execution.memo(make_runners, models.engine(), approaches, collision, confidence)
    return score_change(scenes, predictor, runners, change, confidence)


def units(folders, models, count, ghosts: int, seed: int = 0, approaches=SEQUENCE_APPROACHES,
          collision: str = "product", confidence=None) -> tuple:
    """(units, lane changes drawn): a `change_unit` per lane change of the recordings in `folders`
    (absolute paths) with an assessable ghost, drawn here once."""
    if CONFIDENT in approaches and confidence is None:
        raise InputError(f"confidence: the approach {CONFIDENT} needs settings (on or FILE.json), got off")
    changes, drawn = draw(execution.scenes(folders), count, ghosts, seed, models.grid)
    return [execution.Unit(f"lane-change-{n:04d}", change_unit, (models, tuple(folders), tuple(approaches),
                                                                 collision, change, confidence))
            for n, change in enumerate(changes)], drawn


def ghost_runs(parts: list) -> tuple:
    """(collision runs, near-miss runs): a `risk_loop.LoopResult` per ghost over its window's ticks,
    its event time as the crash time."""
    hits, misses = [], []
    for part in parts:
        times = np.array(part["times"])
        p_col = {n: np.array(v, dtype=np.float64).reshape(len(times), -1) for n, v in part["p_col"].items()}
        for g, (seen, event, collision) in enumerate(zip(part["windows"], part["event"], part["collision"])):
            record = {"times": times[seen].tolist(), "crash_time": event,
                      "p_col": {n: p[seen, g].tolist() for n, p in p_col.items()}, "seconds": {}, "calls": {}}
            (hits if collision else misses).append(sweep.loop_result(record))
    return hits, misses


def summarize(parts: list, config: dict, drawn: int, seconds: float, budget: float = sweep.FALSE_ALARM_BUDGET) -> dict:
    """The record of a run from the unit results `parts`: counts, the warning-time table per
    approach and threshold, the matched thresholds and leads (module docstring)."""
    hits, misses = ghost_runs(parts)
    table = sweep.warning_table(hits, misses, THRESHOLDS)
    matched = sweep.matched_thresholds(table, len(misses), budget)
    windows = [r.crash_time - r.times[0] for r in hits]
    clear = [c for part in parts for c, hit in zip(part["clearance"], part["collision"]) if not hit]
    names = list(table)
    return {"config": config, "seconds": round(seconds, 2),
            "counts": {"lane_changes_drawn": drawn, "lane_changes": len(parts), "collision_ghosts": len(hits),
                       "near_miss_ghosts": len(misses), "ticks": sum(len(p["times"]) for p in parts)},
            "mean_window": round(float(np.mean(windows)), 3),
            "near_miss_clearance": {"min": min(clear), "median": float(np.median(clear)), "max": max(clear)},
            "engine_seconds": {n: round(sum(p["seconds"][n] for p in parts), 2) for n in names},
            "lane_changes": [{k: p[k] for k in ("recording", "vehicle", "direction", "crossing")} for p in parts],
            "warning_vs_false_alarm": table, "false_alarm_budget": budget, "matched_threshold": matched,
            "matched_lead": {ours: sweep.matched_leads(hits, matched, ours) for ours in ("predicted", CONFIDENT)
                             if ours in names}}


def format_record(record: dict) -> str:
    """The printed lines of a sequence record: counts, the table, matched thresholds and leads."""
    n = record["counts"]
    lines = [f"sequences: {n['lane_changes']} of {n['lane_changes_drawn']} lane changes with ghosts, "
             f"{n['collision_ghosts']} collision and {n['near_miss_ghosts']} near-miss ghosts (clearance "
             f"{record['near_miss_clearance']['min']:.2f}-{record['near_miss_clearance']['max']:.2f} m), {n['ticks']} "
             f"assessment times, mean window {record['mean_window']:.2f} s, {record['seconds']:.0f} s",
             "  per approach: mean warning time over the warned collision ghosts, share warned, share of near "
             "misses alarmed (P_col >= threshold)"]
    lines += sweep.format_warning_table(record)
    for ours, leads in record["matched_lead"].items():
        lines += sweep.format_leads(leads, ours)
    return "\n".join(lines)


def settings(count, ghosts: int, seed: int, collision: str, grid, confidence=None) -> dict:
    """The `config` of a sequence record."""
    return {"lane_changes": count, "ghosts": ghosts, "seed": seed, "collision": collision, "grid": grid.as_dict(),
            "lead": LEAD, "event": EVENT, "clearance": CLEARANCE, "dv": DV,
            "confidence": None if confidence is None else confidence.as_dict()}


def run_here(scenes, predictor, engine, count, ghosts: int, seed: int = 0, approaches=SEQUENCE_APPROACHES,
             collision: str = "product", confidence=None) -> dict:
    """The record of `scenes` in this process with these objects (`units` splits the same work)."""
    changes, drawn = draw(scenes, count, ghosts, seed, engine.grid)
    runners = make_runners(engine, tuple(approaches), collision, confidence)
    start = time.perf_counter()
    parts = [score_change(scenes, predictor, runners, change, confidence) for change in changes]
    return summarize(parts, settings(count, ghosts, seed, collision, engine.grid, confidence), drawn,
                     time.perf_counter() - start)
