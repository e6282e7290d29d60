"""Ghost-ego calibration: is P_col a probability on a recording?

A recorded vehicle cannot react to an ego that was never there, so ghosts give outcomes that the
FRS must predict without interaction:

1. Vehicle-times: (vehicle, t) with 2 s of history and future in the recording and a speed on the
   grid; `lane_change_share` of them within 2 s before a lane change (sample label left/right),
   the rest keeping their lane.
2. Ghosts: per vehicle-time G ego plans at constant velocity, in the vehicle's lane or one lane
   left or right (equal shares among the lanes that exist), starting dx0 ~ U[DX0] m ahead of it
   at its own speed plus dv ~ U[DV] m/s, centred in that lane, a `Vehicle()` box (4 m x 2 m).
3. Outcome: 1 when the vehicle's recorded centre at t + 0.4 .. t + 2.0 s lies within
   |dx| < (L_s + L_e) / 2 and |dy| < (W_s + W_e) / 2 of the ghost's centre at one of those
   steps, L_s, W_s the vehicle's own box: exactly the event P_col estimates.
4. Forecast: each approach's P_col for the ghost (`scenarios.approaches`; with `confidence`, the
   predicted approach's mixture weighted by the vehicle's belief from its recorded 2 s before t,
   `scenarios.beliefs`), scored with
   `scenarios.scores` (Brier, log loss, AUROC, ECE, reliability, alarm rates, bootstrap by vehicle,
   split by lane (same / adjacent) and maneuver (keep / lane change)).

All draws come from one generator seeded by `seed`: the same arguments give the same numbers.

Scale-out (`scenarios.execution`): the draws happen once, in the driver (`units`); a unit
(`chunk_unit`) gets CHUNK vehicle-times with their ghosts and returns the forecasts of every
approach with the outcomes, lanes, maneuvers and vehicles they are scored by, and `summarize`
computes the scores from all units in their order: the same numbers serially and in parallel.
"""
import time
from dataclasses import dataclass
from functools import partial

import numpy as np

from predictor.constants import DT, FUTURE_EVERY, HORIZON, KEEP, MANEUVERS
from predictor.data.samples import candidates, frames_per_step, sample_arrays
from scenarios import beliefs, execution, scores
from scenarios.approaches import BATCH, Approaches, modes
from scenarios.grids import on_grid
from warpfrs.collision import Vehicle, combine, half_extents
from warpfrs.errors import InputError
from warpfrs.values import number, numbers

DX0 = (-14.0, 22.0)   # m, ghost centre ahead of the vehicle's at t
DV = (-4.0, 4.0)      # m/s, ghost speed minus the vehicle's
GHOST = Vehicle()     # the ghost's box
CHUNK = 16            # vehicle-times per batch of FRS calls


@dataclass
class Ghosts:
    """G ghosts of each of N vehicle-times: plans in each vehicle's grid frame and outcomes."""

    plans: np.ndarray     # (N, G, K, 2) m, ghost centres at t + 0.4 .. t + 2.0 relative to the vehicle at t
    outcome: np.ndarray   # (N, G) bool
    adjacent: np.ndarray  # (N, G) bool: the ghost drives in a lane next to the vehicle's

    def __getitem__(self, rows) -> "Ghosts":
        """The ghosts of the vehicle-times `rows` (a slice or an index array)."""
        return Ghosts(self.plans[rows], self.outcome[rows], self.adjacent[rows])


def draw_vehicle_times(scenes, samples: int, lane_change_share: float, grid, rng) -> np.ndarray:
    """Rows of `samples.candidates` (scene, track, index, label): `samples` vehicle-times with a
    speed on `grid`, round(lane_change_share * samples) of them before a lane change."""
    cand = candidates(scenes, stride=1)
    if len(cand) == 0:
        raise InputError("no vehicle has 2 s of history and 2 s of future in the recordings")
    speed = np.array([scenes[s].tracks[k].velocity[i] for s, k, i, _ in cand])
    cand = cand[on_grid(grid, speed)]
    changing = cand[:, 3] != KEEP
    want = int(round(lane_change_share * samples))
    pools = (cand[changing], cand[~changing])
    counts = (min(want, len(pools[0])), min(samples - want, len(pools[1])))
    if sum(counts) < samples:
        raise InputError(f"samples: {samples} vehicle-times asked, the recordings hold {len(pools[0])} before a "
                         f"lane change and {len(pools[1])} keeping their lane on this grid (of {want} and "
                         f"{samples - want} wanted); ask for fewer or a smaller --lane-change-share")
    picked = [pool[rng.choice(len(pool), n, replace=False)] for pool, n in zip(pools, counts)]
    return np.concatenate(picked)


def draw_ghosts(scenes, rows: np.ndarray, ghosts: int, rng) -> Ghosts:
    """`ghosts` ghosts for each vehicle-time of `rows`, and whether the vehicle overlaps each."""
    tau = DT * np.arange(1, HORIZON + 1)                                   # (K,) s
    plans = np.zeros((len(rows), ghosts, HORIZON, 2))
    outcome = np.zeros((len(rows), ghosts), dtype=bool)
    adjacent = np.zeros((len(rows), ghosts), dtype=bool)
    for n, (s, k, i, _) in enumerate(rows):
        scene, track = scenes[s], scenes[s].tracks[k]
        lanes = np.arange(len(scene.bounds) - 1)
        lane = track.lane[i]
        choices = lanes[np.abs(lanes - lane) <= 1]
        ghost_lane = rng.choice(choices, ghosts)
        centre_y = (scene.bounds[ghost_lane] + scene.bounds[ghost_lane + 1]) / 2          # (G,) m
        here = track.position[i]
        dx0, dv = rng.uniform(*DX0, ghosts), rng.uniform(*DV, ghosts)
        plans[n, :, :, 0] = dx0[:, None] + (track.velocity[i, 0] + dv)[:, None] * tau[None]
        plans[n, :, :, 1] = (centre_y - here[1])[:, None]
        future = track.position[i + FUTURE_EVERY * frames_per_step(scene.recording) * np.arange(1, HORIZON + 1)]
        gap = np.abs((future - here)[None] - plans[n])                                     # (G, K, 2)
        half = half_extents(Vehicle(track.length, track.width), GHOST)
        outcome[n] = np.any((gap[..., 0] < half[0]) & (gap[..., 1] < half[1]), axis=1)
        adjacent[n] = ghost_lane != lane
    return Ghosts(plans, outcome, adjacent)


def draw(scenes, samples: int, ghosts: int, seed: int, lane_change_share: float, grid) -> tuple:
    """(rows, Ghosts): the vehicle-times and their ghosts, all drawn from one generator seeded by `seed`."""
    if not 0 <= lane_change_share <= 1:
        raise InputError(f"lane_change_share: must lie in [0, 1], got {lane_change_share}")
    rng = np.random.default_rng(seed)
    rows = draw_vehicle_times(scenes, samples, lane_change_share, grid, rng)
    return rows, draw_ghosts(scenes, rows, ghosts, rng)


def make_runner(engine, approaches: tuple, collision: str, confidence=None) -> Approaches:
    """The approaches of a calibration: the ghost's box, a batch of CHUNK vehicles (product) or BATCH
    ghosts' FRS (first hit: an FRS per ghost), mixtures of S x 3 components with `confidence` (a
    `predictor.confidence.Settings`)."""
    return Approaches(engine, approaches, collision, batch=BATCH if collision == "first_hit" else CHUNK, ego=GHOST,
                      modes=modes(confidence))


def predict(scenes, predictor, rows: np.ndarray, confidence=None):
    """The predictions of the vehicle-times `rows`; with `confidence` each weighted by its own belief,
    warmed up on the vehicle's recorded 2 s before t (`scenarios.beliefs`)."""
    prediction = predictor.predict(sample_arrays(scenes, rows, progress=False))
    if confidence is None:
        return prediction
    tracker, keys, vehicles = beliefs.tracker(confidence), range(len(rows)), rows[:, :3].tolist()
    beliefs.warm_up(tracker, scenes, predictor, keys, vehicles)
    return beliefs.confident(tracker, scenes, keys, vehicles, prediction)[0]


def score_chunk(scenes, predictor, runner: Approaches, rows: np.ndarray, drawn: Ghosts, confidence=None) -> dict:
    """Forecasts of the ghosts `drawn` of the vehicle-times `rows` (at most CHUNK) by every approach of
    `runner`, with what the scores need of them: the JSON-ready result of a calibration unit."""
    before = dict(runner.seconds)
    prediction = None
    if "predicted" in runner.names:
        prediction = predict(scenes, predictor, rows, confidence)
    tracks = [scenes[s].tracks[k] for s, k, _, _ in rows]
    states = [[0.0, 0.0, *t.velocity[i]] for t, (_, _, i, _) in zip(tracks, rows)]
    accels = [t.acceleration[i] for t, (_, _, i, _) in zip(tracks, rows)]
    boxes = [Vehicle(t.length, t.width) for t in tracks]
    scored = runner.assess(prediction, np.arange(len(rows)), states, accels, drawn.plans, boxes)
    return {**drawn_part(scenes, rows, drawn),
            "forecast": {name: np.clip(combine(p_step, runner.collision), 0.0, 1.0).tolist()
                         for name, (p_step, _) in scored.items()},
            "seconds": {name: runner.seconds[name] - before[name] for name in runner.names}}


def drawn_part(scenes, rows: np.ndarray, drawn: Ghosts) -> dict:
    """What the driver knows of a unit's result before it runs: the vehicles (recording, id) and
    labels of the vehicle-times `rows`, the outcomes and lanes of their ghosts `drawn`."""
    tracks = [scenes[s].tracks[k] for s, k, _, _ in rows]
    return {"vehicles": [[int(t.recording), int(t.id)] for t in tracks], "labels": rows[:, 3].tolist(),
            "outcome": drawn.outcome.tolist(), "adjacent": drawn.adjacent.tolist()}


def check_chunk(result, known: dict, approaches: tuple) -> None:
    """InputError unless `result` is a unit's result (`score_chunk`) whose `drawn_part` is `known`,
    with a forecast in [0, 1] per ghost and a time in seconds for each of `approaches`: what a
    resumed run checks of a unit file (`scenarios.unit_files`)."""
    entries = [*known, "forecast", "seconds"]
    if not isinstance(result, dict) or sorted(result) != sorted(entries):
        raise InputError(f"expected the entries {', '.join(entries)}")
    for name, value in known.items():
        if result[name] != value:
            raise InputError(f"{name}: not those the unit's vehicle-times were drawn with")
    for part in ("forecast", "seconds"):
        if not isinstance(result[part], dict) or sorted(result[part]) != sorted(approaches):
            raise InputError(f"{part}: expected an entry for each of {', '.join(approaches)}")
    for name in approaches:
        forecast = numbers(result["forecast"][name], f"forecast.{name}", np.shape(known["outcome"]))
        if not np.all((forecast >= 0) & (forecast <= 1)):
            raise InputError(f"forecast.{name}: a probability outside [0, 1]")
        number(result["seconds"][name], f"seconds.{name}")


def chunk_unit(models, folders: tuple, approaches: tuple, collision: str, rows: np.ndarray, drawn: Ghosts,
               confidence=None) -> dict:
    """A calibration unit (`scenarios.execution`): `score_chunk` with this process's recordings of
    `folders`, predictor and engine of `models` (a `risk_loop.Models`), built once per process."""
    scenes = execution.scenes(folders)
    predictor = models.load_predictor() if "predicted" in approaches else None
    runner = execution.memo(make_runner, models.engine(), approaches, collision, confidence)
    return score_chunk(scenes, predictor, runner, rows, drawn, confidence)


def units(folders, models, samples: int, ghosts: int, seed: int = 0, lane_change_share: float = 0.4,
          approaches=("predicted", "markov"), collision: str = "product", confidence=None) -> list:
    """The units of a calibration of the recordings in `folders` (absolute paths, as every worker
    reads them) on `models.grid`: the draws, once, here; a `chunk_unit` per CHUNK vehicle-times."""
    scenes, approaches = execution.scenes(folders), tuple(approaches)
    rows, drawn = draw(scenes, samples, ghosts, seed, lane_change_share, models.grid)
    parts = [(c, rows[c:c + CHUNK], drawn[c:c + CHUNK]) for c in range(0, len(rows), CHUNK)]
    return [execution.Unit(f"vehicle-times-{c:05d}", chunk_unit,
                           (models, tuple(folders), approaches, collision, part, ghosts_of, confidence),
                           partial(check_chunk, known=drawn_part(scenes, part, ghosts_of), approaches=approaches))
            for c, part, ghosts_of in parts]


def summarize(parts: list, config: dict, approaches, draws: int, seconds: float) -> dict:
    """The calibration record (scores per approach) from the unit results `parts`, in their order;
    `config` the run's settings (its seed also seeds the bootstrap)."""
    labels = np.array([label for part in parts for label in part["labels"]], dtype=np.int64)
    outcome = np.array([row for part in parts for row in part["outcome"]], dtype=bool).reshape(len(labels), -1)
    adjacent = np.array([row for part in parts for row in part["adjacent"]], dtype=bool).reshape(outcome.shape)
    vehicles = np.array([v for part in parts for v in part["vehicles"]], dtype=np.int64).reshape(-1, 2)
    ghosts = outcome.shape[1]
    groups = np.repeat(np.unique(vehicles, axis=0, return_inverse=True)[1].ravel(), ghosts)
    maneuver = np.repeat(np.where(labels == KEEP, "keep", "lane_change"), ghosts)
    strata = {"lane": np.where(adjacent.ravel(), "adjacent", "same"), "maneuver": maneuver}
    y = outcome.ravel().astype(float)
    out = {"config": dict(config, samples=int(len(labels))),
           "counts": {"ghosts": int(y.size), "collisions": int(y.sum()),
                      "lane_changes": {m: int((labels == i).sum()) for i, m in enumerate(MANEUVERS)}},
           "seconds": round(seconds, 2),
           "approaches": {}}
    for name in approaches:
        forecast = np.array([row for part in parts for row in part["forecast"][name]], dtype=np.float64)
        busy = sum(part["seconds"][name] for part in parts)
        summary = scores.summary(forecast.ravel(), y, groups=groups, strata=strata, draws=draws, seed=config["seed"])
        summary["seconds"] = round(busy, 2)
        summary["ghosts_per_second"] = round(y.size / max(busy, 1e-9), 1)
        out["approaches"][name] = summary
    return out


def settings(samples: int, ghosts: int, seed: int, lane_change_share: float, collision: str, grid, device: str,
             confidence=None) -> dict:
    """The `config` of a calibration record (`confidence`: its settings, None when off)."""
    return {"samples": samples, "ghosts": ghosts, "seed": seed, "lane_change_share": lane_change_share,
            "collision": collision, "grid": grid.as_dict(), "device": device, "dx0": DX0, "dv": DV,
            "confidence": None if confidence is None else confidence.as_dict()}


def calibrate(scenes, predictor, engine, samples: int, ghosts: int, seed: int = 0, lane_change_share: float = 0.4,
              approaches=("predicted", "markov"), collision: str = "product", draws: int = 1000,
              progress: bool = True, confidence=None) -> dict:
    """The calibration of each approach on `scenes` (module docstring) in this process, with these
    objects; a JSON-ready dict (`units` splits the same work for `scenarios.execution`). `confidence`:
    a `predictor.confidence.Settings` to weight the predicted approach's mixtures by each vehicle's belief."""
    from tqdm import tqdm

    rows, drawn = draw(scenes, samples, ghosts, seed, lane_change_share, engine.grid)
    runner = make_runner(engine, approaches, collision, confidence)
    start = time.perf_counter()
    parts = [score_chunk(scenes, predictor, runner, rows[c:c + CHUNK], drawn[c:c + CHUNK], confidence)
             for c in tqdm(range(0, len(rows), CHUNK), desc="vehicle-time chunks", unit="chunk", disable=not progress)]
    config = settings(samples, ghosts, seed, lane_change_share, collision, engine.grid, engine.device, confidence)
    return summarize(parts, config, approaches, draws, time.perf_counter() - start)
