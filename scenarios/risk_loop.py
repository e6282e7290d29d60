"""The online risk loop: at every assessment time, history -> predictor -> FRS -> P_col.

At each assessment time t (every ``EVERY`` = 0.2 s from 0 until the crash) the surrounding
vehicle's and the ego's 2-s histories (5 Hz, t - 2.0 .. t) go through the one feature builder
(``predictor.data.features.build_features``, the code that builds the training samples), the
predictor gives the acceleration mixture, and the engine propagates the FRS from the vehicle's
state at t in its grid frame (anchored at its position at t, road-aligned: the initial state is
(0, 0, vx, vy)), against the ego's planned centres at t + 0.4 .. t + 2.0 expressed in that frame.
The Markov baseline (Althoff 2009) runs on the same engine, starting from the zero-acceleration
input cell ("zero", his default) or from the cell of the measured acceleration ("measured").

The FRS of an event's times are independent of each other, so each approach assesses
``TIMES_PER_CALL`` times per real-time call (their vehicles spread over the CPU's cores, or one
launch each on CUDA); the predictor runs once for all times of an event. With
confidence awareness (`predictor.confidence`) the other car's belief starts at the prior at the
first assessment and is updated at each from its motion against the earlier predictions.
"""
from dataclasses import dataclass, field

import numpy as np

from predictor.constants import DT, HISTORY, HORIZON, STEP
from predictor.data.features import build_many
from scenarios import execution
from scenarios.alarm import THRESHOLD, alarms, first_alarm  # noqa: F401  (THRESHOLD: read here by rerun_log)
from scenarios.approaches import Approaches, modes
from warpfrs import Constraints, Engine, Grid, Inputs
from warpfrs.collision import Vehicle, combine
from warpfrs.errors import InputError

EVERY = 0.2        # s between assessment times
STEPS = HORIZON    # FRS steps of DT (2-s horizon)
HISTORY_OFFSETS = STEP * (np.arange(HISTORY) - (HISTORY - 1))   # (11,) s, -2.0 .. 0
TIMES_PER_CALL = 8  # assessment times of an event per real-time call: their FRS are independent


def assessment_times(crash_time: float) -> np.ndarray:
    """0, 0.2, ... up to (excluding) the crash time, s."""
    n = int(np.ceil(crash_time / EVERY - 1e-9))
    return EVERY * np.arange(max(n, 0))


def check_speeds(event, times, grid: Grid) -> None:
    """InputError, before any work, when the other car's velocity at an assessment time is off the
    grid's velocity axes (an FRS could not start there); names the event and the speed."""
    for t, (vx, vy) in zip(times, event.other(times).velocity):
        for axis, v, what in ((grid.vx, vx, "drives at"), (grid.vy, vy, "moves sideways at")):
            if not axis.admissible(v):
                raise InputError(f"{event.name}: the other car {what} {v:.4g} m/s at t = {t:.1f} s, outside the "
                                 f"grid's [{axis.lo - axis.step / 2:g}, {axis.hi + axis.step / 2:g}] m/s; "
                                 f"another --grid (or event) is needed")


def make_engine(device: str, grid: Grid = None, inputs: Inputs = None, constraints: Constraints = None) -> Engine:
    """The engine of a whole run: the product's moving grid, the paper's inputs and the paper's
    constraints (unless given), the split mapping."""
    return Engine(grid or Grid.moving(), inputs or Inputs.paper(), constraints or Constraints(), DT, "split", device)


@dataclass(frozen=True)
class Models:
    """What the units of a run build once per process (``scenarios.execution.memo``): the engine on
    the `Grid` `grid`, the `Inputs` `inputs` and the `Constraints` `constraints` (None: the
    paper's) on the device `device` as asked
    (auto | cpu | cuda | cuda:N; ``execution.process_device``), and the predictor of the
    `execution.Recipe` `predictor`."""

    device: str
    predictor: execution.Recipe
    grid: Grid
    inputs: Inputs = None
    constraints: Constraints = None

    def engine(self) -> Engine:
        return execution.memo(make_engine, execution.process_device(self.device), self.grid, self.inputs,
                              self.constraints)

    def load_predictor(self):
        return self.predictor.build()


def features(event, times) -> dict:
    """Stacked predictor inputs (arrays with a leading axis over ``times``) of ``event``'s other car,
    the ego being its one neighbour."""
    when = np.asarray(times, dtype=float)[:, None] + HISTORY_OFFSETS       # (T, 11)
    other, ego = event.other(when.ravel()), event.ego(when.ravel())
    shape = when.shape + (2,)
    return build_many(other.position.reshape(shape), other.velocity.reshape(shape),
                      other.acceleration.reshape(shape), ego.position.reshape(shape), np.arange(len(when)),
                      event.bounds)


def ego_plan(event, t: float) -> np.ndarray:
    """The ego's planned centres at t + 0.4 .. t + 2.0 (K, 2) m in the other car's grid frame at t."""
    return event.ego(t + DT * np.arange(1, STEPS + 1)).position - event.other(t).position


def skip_after_alarm(result, name: str, rows: np.ndarray) -> None:
    """Blank the times of ``rows`` after ``name``'s first alarm, as a loop that stops assessing at
    the first alarm leaves them (NaN)."""
    hit = np.flatnonzero(alarms(result.p_col[name][rows]))
    if len(hit):
        later = rows[hit[0] + 1:]
        result.p_col[name][later], result.p_step[name][later] = np.nan, np.nan
        if name in result.frs:
            result.frs[name][later] = 0.0


@dataclass
class LoopResult:
    """P_col per assessment time for each approach ("predicted", "markov", "markov_measured").

    ``frs[name]`` (T, K+1, nx, ny) holds the position marginals when kept (else absent); ``origin``
    (T, 2) m is the other car's road-frame position at t (the grid frame's origin), ``drift`` (T, 2)
    m/s the grid frame's velocity (zero on a road-fixed grid; see ``frame_origin``); ``seconds`` the
    engine time per approach; NaN marks times skipped after the threshold was crossed."""

    times: np.ndarray
    crash_time: float
    p_col: dict
    p_step: dict
    maneuvers: np.ndarray        # (T, 3) P(keep, left, right)
    origin: np.ndarray
    drift: np.ndarray = None
    frs: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    calls: dict = field(default_factory=dict)
    beliefs: np.ndarray = None   # (T, S) the other car's belief over the confidence scales, when on

    def frame_origin(self, index: int, step: int) -> np.ndarray:
        """Where the grid frame of assessment ``index`` is at FRS step ``step``: (2,) m, road frame."""
        return self.origin[index] + (0.0 if self.drift is None else self.drift[index] * step * DT)

    def t20(self, name: str):
        """First assessment time (s) with an alarm (``scenarios.alarm``), None if none has one."""
        return first_alarm(self.times, self.p_col[name])

    def lead(self, markov: str = "markov"):
        """How much earlier (s) the predicted approach crosses 20% than ``markov``; None if one never does."""
        a, b = self.t20("predicted"), self.t20(markov)
        return None if a is None or b is None else b - a

    def ms_per_assessment(self, name: str) -> float:
        return 1e3 * self.seconds[name] / max(self.calls[name], 1)


class RiskLoop:
    """Runs events on one engine with one predictor.

    Args:
        engine: reused for every call (one per device and grid).
        predictor: a ``predictor.api.Predictor``.
        approaches: which of ``scenarios.approaches.APPROACHES`` to run ("predicted" always runs).
        collision: "product" or "first_hit".
        keep_frs: keep the FRS position marginals (for figures and recordings).
        stop_above: skip an approach's later times once its P_col exceeded the threshold (sweeps
            need only the first crossing; the times of the crossing's call after it are assessed,
            ``TIMES_PER_CALL`` at a time, and blanked).
        progress: show a progress bar over an event's assessment times.
        confidence: a `predictor.confidence.Settings` to weight the predicted mixtures by the
            other car's belief (None: off).
    """

    def __init__(self, engine: Engine, predictor, approaches=("predicted", "markov"), collision: str = "product",
                 keep_frs: bool = False, stop_above: bool = False, progress: bool = False, confidence=None):
        self.engine, self.predictor, self.collision = engine, predictor, collision
        self.names = ("predicted",) + tuple(n for n in approaches if n != "predicted")
        self.keep_frs, self.stop_above, self.progress = keep_frs, stop_above, progress
        self.confidence = confidence
        self.approaches = Approaches(engine, self.names, collision, batch=TIMES_PER_CALL, steps=STEPS,
                                     modes=modes(confidence))

    def predict(self, event, times):
        """The predictions of the other car at ``times``; with confidence, belief-weighted (and the beliefs)."""
        prediction = self.predictor.predict(features(event, times))
        if self.confidence is None:
            return prediction, None
        from predictor.confidence import Tracker

        other = event.other(times)
        return Tracker(self.confidence).step(["other"] * len(times), times, other.position, other.velocity,
                                             prediction)

    def run(self, event) -> LoopResult:
        from tqdm import tqdm

        crash = event.crash_time()
        times = assessment_times(crash)
        check_speeds(event, times, self.engine.grid)
        prediction, beliefs = self.predict(event, times)
        names = self.names
        result = LoopResult(times, crash, {n: np.full(len(times), np.nan) for n in names},
                            {n: np.full((len(times), STEPS), np.nan) for n in names}, prediction.probs,
                            event.other(times).position, self.engine.grid.drift(event.other(times).velocity)[0])
        if self.keep_frs:
            g = self.engine.grid
            result.frs = {n: np.zeros((len(times), STEPS + 1, g.x.n, g.y.n), np.float32) for n in names}
        box = Vehicle(event.length, event.width)
        seconds, calls = dict(self.approaches.seconds), dict(self.approaches.calls)
        bar = tqdm(total=len(times), desc=event.name, unit="assessment", disable=not self.progress)
        for start in range(0, len(times), TIMES_PER_CALL):
            rows = np.arange(start, min(start + TIMES_PER_CALL, len(times)))
            now = event.other(times[rows])
            states = np.concatenate([np.zeros((len(rows), 2)), now.velocity], axis=1)
            plans = np.stack([ego_plan(event, t) for t in times[rows]])[:, None]
            due = [n for n in names if not (self.stop_above and alarms(np.nanmax(result.p_col[n][:start],
                                                                               initial=0.0)))]
            scored = self.approaches.assess(prediction, rows, states, now.acceleration, plans, [box] * len(rows),
                                            names=due, keep_frs=self.keep_frs)
            for name, (p_step, frs) in scored.items():
                result.p_step[name][rows] = p_step[:, 0]
                result.p_col[name][rows] = combine(p_step[:, 0], self.collision)
                if self.keep_frs:
                    result.frs[name][rows] = frs
                if self.stop_above:
                    skip_after_alarm(result, name, rows)
            bar.update(len(rows))
        bar.close()
        result.beliefs = beliefs
        result.seconds = {n: self.approaches.seconds[n] - seconds[n] for n in names}
        result.calls = {n: self.approaches.calls[n] - calls[n] for n in names}
        return result
