"""P_col of every neighbour of a recorded ego (``scenarios.neighbours``) at its assessment times.

- Per neighbour-time: predictor inputs built as its training sample's (``build_features`` on its
  5 Hz history and those of the carriageway's other vehicles), the FRS from its recorded velocity
  at t in its grid frame (anchored at its centre at t, road-aligned: state (0, 0, vx, vy)), the
  ego's plan in that frame, each box its recorded length and width. The vehicle-times of
  consecutive times go through the predictor and ``Approaches.assess_pairs`` together, about
  ``CHUNK`` at a time (the real-time paths take ``BATCH`` a call); a vehicle-time that neighbours
  several egos of the call is one vehicle of it, scored against each. A neighbour whose velocity
  at t is off the grid is skipped and counted.
- Outcome: whether the two boxes overlap (``warpfrs.collision``'s rule) at a recorded frame in
  (t, t + 2 s]; unknown when the neighbour's 2 s future is not all recorded.

The run's units: ``scenarios.assess_units``; its JSON record: ``scenarios.assess_record``; its
printed summary: ``scenarios.assess_text``; its figure: ``scenarios.plots.assess_figure``. No
neighbour in reach is a result, not an error: an assessment with no rows.
"""
from dataclasses import dataclass

import numpy as np

from predictor.constants import FUTURE_EVERY
from predictor.data.samples import Scene, features_many, frames_per_step
from scenarios import beliefs
from scenarios.approaches import BATCH, Approaches, modes
from scenarios.grids import on_grid
from scenarios.neighbours import Selection
from scenarios.risk_loop import STEPS
from warpfrs import Grid
from warpfrs.collision import Vehicle, combine, half_extents
from warpfrs.errors import InputError

CHUNK = 4 * BATCH  # vehicle-times per predictor call (fewer, larger calls; the FRS still BATCH a call)


@dataclass
class Assessment:
    """P_col of N assessed neighbour-times (rows of the selection on the grid)."""

    selection: Selection
    names: tuple            # approaches run
    collision: str
    grid: Grid
    device: str
    rows: np.ndarray        # (N, 3) as Selection.rows
    p_step: dict            # approach -> (N, K) P_k
    p_col: dict             # approach -> (N,)
    overlap: np.ndarray     # (N,) bool, the boxes overlapped in (t, t + 2 s] (False where not observed)
    observed: np.ndarray    # (N,) bool, the neighbour's 2 s future is recorded
    origin: np.ndarray      # (N, 2) m, the neighbour at t: its grid frame's origin (road frame)
    plan: np.ndarray        # (N, K, 2) m, the ego's plan in the neighbour's grid frame
    skipped: int            # neighbour-times whose velocity is off the grid
    frs: np.ndarray = None  # (N, K + 1, nx, ny) position marginals of the predicted FRS, when kept

    @property
    def drift(self) -> np.ndarray:
        """(N, 2) m/s, each row's grid frame velocity (`Grid.drift`; zero on a road-fixed grid)."""
        scene = self.selection.scene
        return self.grid.drift(scene.velocity[scene.rows_of(self.rows[:, 1], self.rows[:, 2])])[0]

    @property
    def ego(self):
        """The ego's ``RoadTrack``."""
        return self.selection.scene.tracks[self.selection.ego]

    @property
    def row_times(self) -> np.ndarray:
        """(N,) s, each row's assessment time."""
        return self.selection.times[self.rows[:, 0]]

    @property
    def neighbour(self) -> np.ndarray:
        """(N,) int, each row's vehicle id."""
        return np.array([self.selection.scene.tracks[k].id for k in self.rows[:, 1]], dtype=np.int64)


def predictor_inputs(scene: Scene, rows: np.ndarray) -> dict:
    """Stacked predictor inputs of the neighbour-times ``rows`` (N, 3), each built with the arguments
    ``samples.sample_arrays`` gives ``build_features`` for a training sample (which also needs its
    future)."""
    return features_many(scene, rows[:, 1], rows[:, 2])


def outcomes(selection: Selection, rows: np.ndarray) -> tuple:
    """(overlap, observed), (N,) bool each: whether the boxes overlap at a frame in (t, t + 2 s], and
    whether the neighbour's 2 s future is recorded (overlap False where it is not)."""
    scene, ego = selection.scene, selection.scene.tracks[selection.ego]
    span = np.arange(1, STEPS * FUTURE_EVERY * frames_per_step(scene.recording) + 1)
    i = selection.ego_index[rows[:, 0]][:, None] + span                              # (N, F) the ego's indices
    path = scene.positions(rows[:, 1], ego.frame[i]).reshape(len(rows), len(span), 2)  # (N, F, 2) m, NaN: unseen
    gap = np.abs(path - ego.position[i])
    half = np.array([half_extents(scene.tracks[k], ego) for k in rows[:, 1]]).reshape(-1, 2)  # (tracks are boxes)
    observed = np.isfinite(path).all(axis=(1, 2))
    overlap = observed & np.any((gap[..., 0] < half[:, :1]) & (gap[..., 1] < half[:, 1:]), axis=1)
    return overlap, observed


def time_chunks(time: np.ndarray, count: int, size: int):
    """(row slice, number of times) of consecutive whole times of the rows' time numbers ``time``
    (sorted, values < ``count``), at most ``size`` rows each unless one time holds more."""
    first_row = np.searchsorted(time, np.arange(count + 1))     # (count + 1,) each time's first row
    first = 0
    for last in range(1, count + 1):
        if last == count or first_row[last + 1] - first_row[first] > size:
            yield slice(first_row[first], first_row[last]), last - first
            first = last


def make_runner(engine, names: tuple, collision: str, confidence=None) -> Approaches:
    """The ``Approaches`` an assessment runs on (each pair it scores carries its ego's box)."""
    return Approaches(engine, names, collision, batch=BATCH, steps=STEPS, modes=modes(confidence))


def assess(selection: Selection, predictor, engine, names=("predicted", "markov"), collision: str = "product",
           keep_frs: bool = False, progress: bool = False, confidence=None, runner: Approaches = None) -> Assessment:
    """P_k and P_col of every neighbour-time of ``selection`` on ``engine`` for the approaches
    ``names``: ``assess_egos`` of that one ego."""
    return assess_egos([selection], predictor, engine, names, collision, keep_frs, progress, confidence, runner)[0]


def assess_egos(selections: list, predictor, engine, names=("predicted", "markov"), collision: str = "product",
                keep_frs: bool = False, progress: bool = False, confidence=None, runner: Approaches = None) -> list:
    """An ``Assessment`` per ego of ``selections`` (egos of one carriageway) on ``engine`` for the
    approaches ``names``: P_k and P_col of every neighbour-time.

    A vehicle-time that neighbours several egos is predicted once and, in the product mode,
    propagated once, then scored against each ego's plan with that ego's box
    (``Approaches.assess_pairs``). ``keep_frs`` keeps the predicted approach's position marginals
    (when it runs); ``confidence`` (a ``predictor.confidence.Settings``) weights the predicted
    mixtures by each neighbour's belief, one per (ego, neighbour) kept over the ego's assessment
    times (``scenarios.beliefs.online``), so that a vehicle-time is shared only among egos without
    beliefs. ``runner``: the ``Approaches`` of ``names`` on ``engine`` with ``collision``, K =
    ``STEPS`` and the modes ``confidence`` needs (``make_runner``), kept by a caller that assesses
    many egos (default: built here)."""
    from tqdm import tqdm

    scene = selections[0].scene
    if any(s.scene is not scene for s in selections):
        raise InputError("selections: the egos of one call share one carriageway (scene)")
    parts = [_ego_rows(s, engine.grid) for s in selections]
    runner = (runner or make_runner(engine, names, collision, confidence)).with_ego(parts[0]["ego"])
    # the pairs: (ego, row) of each ego's on-grid rows; each pair's vehicle-time, shared where allowed
    ego_of = np.concatenate([np.full(len(p["rows"]), e) for e, p in enumerate(parts)]).astype(np.int64)
    rows = np.concatenate([p["rows"] for p in parts]).reshape(-1, 3)
    frame = scene.first_frame[rows[:, 1]] + rows[:, 2]
    shared = ego_of if confidence is not None else np.zeros_like(ego_of)  # (with beliefs, one per ego)
    keys = np.column_stack([frame, shared, rows[:, 1], rows[:, 2]]).reshape(-1, 4)
    # the vehicle-times in time order, a pair of each (`first`), each pair's vehicle-time (`owner`)
    unique, first, owner = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    owner = owner.ravel()
    vehicles = unique[:, 2:]                                     # (U, 2) track, index in its track
    states, accels = np.concatenate([p["states"] for p in parts]), np.concatenate([p["accels"] for p in parts])
    boxes = [b for p in parts for b in p["boxes"]]
    plans = np.concatenate([p["plan"] for p in parts]).reshape(-1, STEPS, 2)
    egos = [parts[e]["ego"] for e in ego_of]
    tracker = beliefs.tracker(confidence)
    keep = keep_frs and "predicted" in names
    p_step = {name: np.zeros((len(rows), STEPS)) for name in names}
    frs = np.zeros((len(rows), STEPS + 1, engine.grid.x.n, engine.grid.y.n), np.float32) if keep else None
    distinct, times = np.unique(unique[:, 0], return_inverse=True)  # each vehicle-time's time number
    bar = tqdm(total=len(distinct), desc="assessment times", unit="time", disable=not progress)
    for part, done in time_chunks(times.ravel(), len(distinct), CHUNK):
        if part.stop > part.start:
            u = np.arange(part.start, part.stop)
            at = np.column_stack([np.zeros(len(u), np.int64), vehicles[u]])  # (time number unused, track, index)
            prediction = predictor.predict(predictor_inputs(scene, at)) if "predicted" in names else None
            if tracker is not None and prediction is not None:
                prediction = beliefs.online(tracker, scene, predictor, at, prediction,
                                            [tuple(key) for key in unique[u, 1:3]])
            pairs = np.flatnonzero((owner >= part.start) & (owner < part.stop))
            lead = first[u]
            scored = runner.assess_pairs(prediction, np.arange(len(u)), states[lead], accels[lead],
                                         [boxes[p] for p in lead], owner[pairs] - part.start, plans[pairs],
                                         [egos[p] for p in pairs], keep_frs=keep)
            for name, (p, marginals) in scored.items():
                p_step[name][pairs] = p
                if keep and name == "predicted":
                    frs[pairs] = marginals
        bar.update(done)
    bar.close()
    out = []
    for e, (selection, p) in enumerate(zip(selections, parts)):
        mine = np.flatnonzero(ego_of == e)  # (in the order of its rows)
        overlap, observed = outcomes(selection, p["rows"])
        out.append(Assessment(selection, tuple(names), collision, engine.grid, engine.device, p["rows"],
                              {name: v[mine] for name, v in p_step.items()},
                              {name: np.clip(combine(v[mine], collision), 0.0, 1.0) for name, v in p_step.items()},
                              overlap, observed, p["origin"], p["plan"], p["skipped"],
                              None if frs is None else frs[mine]))
    return out


def _ego_rows(selection: Selection, grid: Grid) -> dict:
    """What the assessment needs of one ego's neighbour-times on ``grid``: the rows whose velocity is
    on it, each neighbour's origin (its position at t), grid-frame state, measured acceleration and
    box, the ego's plan in that frame and its box, and how many rows were skipped."""
    scene, ego = selection.scene, selection.scene.tracks[selection.ego]
    on = on_grid(grid, selection.velocity)
    rows = selection.rows[on]
    at = scene.rows_of(rows[:, 1], rows[:, 2])
    origin = scene.position[at]
    ahead = FUTURE_EVERY * frames_per_step(scene.recording) * np.arange(1, STEPS + 1)
    return {"rows": rows, "origin": origin, "skipped": int((~on).sum()),
            "states": np.concatenate([np.zeros((len(at), 2)), scene.velocity[at]], axis=1),
            "accels": scene.acceleration[at],
            "boxes": [Vehicle(scene.tracks[k].length, scene.tracks[k].width) for k in rows[:, 1]],
            "ego": Vehicle(ego.length, ego.width),
            "plan": ego.position[selection.ego_index[rows[:, 0], None] + ahead] - origin[:, None]}  # (N, K, 2)
