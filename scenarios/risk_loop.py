"""The online risk loop: at every assessment time, history -> predictor -> FRS -> P_col.

At each assessment time t (every ``EVERY`` = 0.2 s from 0 until the crash) the surrounding
vehicle's and the ego's 2-s histories (5 Hz, t - 2.0 .. t) go through the one feature builder
(``predictor.data.features.build_features``, the code that builds the training samples), the
predictor gives the acceleration mixture, and the engine propagates the FRS from the vehicle's
state at t in its grid frame (anchored at its position at t, road-aligned: the initial state is
(0, 0, vx, vy)), against the ego's planned centres at t + 0.4 .. t + 2.0 expressed in that frame.
The Markov baseline (Althoff 2009) runs on the same engine, starting from the zero-acceleration
input cell ("zero", his default) or from the cell of the measured acceleration ("measured").

One engine call per approach and time; the predictor runs once for all times of an event.
"""
import time
from dataclasses import dataclass, field

import numpy as np

from predictor.constants import DT, HISTORY, HORIZON, STEP
from predictor.data.features import build_features
from warpfrs import Constraints, Engine, Grid, Initial, Inputs, MarkovModel, PredictedModel, propagate
from warpfrs.collision import combine
from warpfrs.realtime import RealtimeFRS

EVERY = 0.2        # s between assessment times
STEPS = HORIZON    # FRS steps of DT (2-s horizon)
THRESHOLD = 0.2    # P_col alarm level
MARKOV_INITS = ("zero", "measured")
HISTORY_OFFSETS = STEP * (np.arange(HISTORY) - (HISTORY - 1))   # (11,) s, -2.0 .. 0


def approach_name(markov_init: str) -> str:
    """Result key of the Markov baseline started from ``markov_init``."""
    return "markov" if markov_init == "zero" else f"markov_{markov_init}"


def assessment_times(crash_time: float) -> np.ndarray:
    """0, 0.2, ... up to (excluding) the crash time, s."""
    n = int(np.ceil(crash_time / EVERY - 1e-9))
    return EVERY * np.arange(max(n, 0))


def make_engine(device: str, grid: Grid = None) -> Engine:
    """The engine of a whole run: paper grid (unless given), inputs and constraints, split mapping."""
    return Engine(grid or Grid.paper(), Inputs.paper(), Constraints(), DT, "split", device)


def features(event, times) -> dict:
    """Stacked predictor inputs (arrays with a leading axis over ``times``) of ``event``'s other car,
    the ego being its one neighbour."""
    rows = []
    for t in times:
        when = t + HISTORY_OFFSETS
        other, ego = event.other(when), event.ego(when)
        rows.append(build_features(other.position, other.velocity, other.acceleration,
                                   ego.position[None], event.bounds))
    return {name: np.stack([r[name] for r in rows]) for name in rows[0]}


def ego_plan(event, t: float) -> np.ndarray:
    """The ego's planned centres at t + 0.4 .. t + 2.0 (K, 2) m in the other car's grid frame at t."""
    return event.ego(t + DT * np.arange(1, STEPS + 1)).position - event.other(t).position


@dataclass
class LoopResult:
    """P_col per assessment time for each approach ("predicted", "markov", "markov_measured").

    ``frs[name]`` (T, K+1, nx, ny) holds the position marginals when kept (else absent); ``origin``
    (T, 2) m is the other car's road-frame position at t (the grid frame's origin); ``seconds`` the
    engine time per approach; NaN marks times skipped after the threshold was crossed."""

    times: np.ndarray
    crash_time: float
    p_col: dict
    p_step: dict
    maneuvers: np.ndarray        # (T, 3) P(keep, left, right)
    origin: np.ndarray
    frs: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    calls: dict = field(default_factory=dict)

    def t20(self, name: str):
        """First assessment time (s) whose P_col exceeds the threshold, None if none does."""
        above = np.flatnonzero(self.p_col[name] > THRESHOLD)
        return float(self.times[above[0]]) if len(above) else None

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
        markov_inits: which Markov baselines to run ("zero", "measured").
        keep_frs: keep the FRS position marginals (for figures and recordings); without it the
            predicted model runs on the ``RealtimeFRS`` fast path.
        stop_above: skip an approach's later times once its P_col exceeded the threshold (sweeps
            need only the first crossing).
        progress: show a progress bar over an event's assessment times.
    """

    def __init__(self, engine: Engine, predictor, markov_inits=("zero",), keep_frs: bool = False,
                 stop_above: bool = False, progress: bool = False):
        self.engine, self.predictor = engine, predictor
        self.markov_inits, self.keep_frs, self.stop_above = tuple(markov_inits), keep_frs, stop_above
        self.progress = progress
        self.realtime = None if keep_frs else RealtimeFRS(engine, STEPS, modes=3)

    def run(self, event) -> LoopResult:
        crash = event.crash_time()
        times = assessment_times(crash)
        prediction = self.predictor.predict(features(event, times))
        names = ["predicted"] + [approach_name(m) for m in self.markov_inits]
        result = LoopResult(times, crash, {n: np.full(len(times), np.nan) for n in names},
                            {n: np.full((len(times), STEPS), np.nan) for n in names}, prediction.probs,
                            event.other(times).position)
        if self.keep_frs:
            g = self.engine.grid
            result.frs = {n: np.zeros((len(times), STEPS + 1, g.x.n, g.y.n), np.float32) for n in names}
        result.seconds = dict.fromkeys(names, 0.0)
        result.calls = dict.fromkeys(names, 0)
        from tqdm import tqdm

        for i, t in enumerate(tqdm(times, desc=event.name, unit="assessment", disable=not self.progress)):
            now = event.other(t)
            state = [0.0, 0.0, now.velocity[0, 0], now.velocity[0, 1]]
            plan = ego_plan(event, t)
            for name, model in self.models(prediction, i, now.acceleration[0]).items():
                if self.stop_above and i and np.nanmax(result.p_col[name][:i]) > THRESHOLD:
                    continue
                start = time.perf_counter()
                p_step, position = self.assess(model, state, plan)
                result.seconds[name] += time.perf_counter() - start
                result.calls[name] += 1
                result.p_step[name][i] = p_step
                result.p_col[name][i] = combine(p_step)
                if self.keep_frs:
                    result.frs[name][i] = position
        return result

    def models(self, prediction, i: int, accel) -> dict:
        """Approach name -> input model for vehicle ``i`` of ``prediction``; ``accel`` (2,) m/s^2 is
        its measured acceleration (the "measured" Markov start)."""
        out = {"predicted": PredictedModel(prediction.weights[i], prediction.mean[i], prediction.std[i],
                                           prediction.rho[i])}
        for init in self.markov_inits:
            start = tuple(np.asarray(accel, dtype=float)) if init == "measured" else (0.0, 0.0)
            out[approach_name(init)] = MarkovModel(accel=start)
        return out

    def assess(self, model, state, plan) -> tuple:
        """One engine call -> (P_k (K,), position marginals (K+1, nx, ny), None on the fast path).

        Args:
            state: (x, y, vx, vy) at t in the grid frame (m, m/s); plan: (K, 2) ego centres, m.
        """
        if isinstance(model, PredictedModel) and self.realtime is not None:
            return self.realtime(model, state, plan), None
        frs = propagate(model, Initial(state=state), plan, steps=STEPS, engine=self.engine)
        return frs.collision_step, frs.position
