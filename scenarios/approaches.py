"""The approaches that turn a vehicle's state and prediction into P_k against ego plans.

- `predicted`: the predictor's mixture on the batched real-time path (`RealtimeFRS`);
- `markov`: Althoff's baseline started on the zero-acceleration input cell (his default), on
  its batched real-time path (`RealtimeMarkov`);
- `markov_measured`: the same started on the measured acceleration's cell.

A call scores B vehicles, vehicle b against G plans of its own. In the product mode one FRS per
vehicle serves all its plans (the FRS's position marginals scored once per plan); in the
first-hit mode the absorbed mass depends on the plan, so every (vehicle, plan) pair gets its own
FRS, batched on the real-time paths. Every FRS is in its vehicle's grid frame: anchored at its
position at t, so `states` are (0, 0, vx, vy) and `plans` are relative to that position (on a
moving grid the paths see them from the moving frame themselves).
"""
import time
from typing import Protocol

import numpy as np

from warpfrs import PredictedModel
from warpfrs.collision import Vehicle, check_mode
from warpfrs.errors import BatchTooLarge, InputError
from warpfrs.realtime import RealtimeFRS, RealtimeMarkov

APPROACHES = ("predicted", "markov", "markov_measured")
MARKOV_STARTS = {"markov": "zero", "markov_measured": "measured"}  # approach -> its initial input
BATCH = 64  # vehicles (or ghosts) per real-time call
CPU_MARKOV_BATCH = 8  # the Markov path's on the CPU: more gains its core groups nothing, and its chain
                      # of 64 vehicles on the moving-wide grid would hold about 8 GB


def modes(confidence=None) -> int:
    """Mixture components per step of the predicted approach: the 3 maneuvers, S x 3 with the
    `predictor.confidence.Settings` ``confidence`` (S scales)."""
    return 3 * (confidence.size if confidence else 1)


def parse_approaches(text: str, allowed=APPROACHES) -> tuple:
    """`"predicted,markov"` -> ("predicted", "markov"); InputError for an empty list or a name not in `allowed`."""
    names = tuple(dict.fromkeys(part.strip() for part in text.split(",") if part.strip()))
    unknown = [n for n in names if n not in allowed]
    if not names or unknown:
        raise InputError(f"approaches: expected a comma-separated list of {', '.join(allowed)}, got {text!r}")
    return names


class RealtimePath(Protocol):
    """What the approaches need of a real-time path (`RealtimeFRS`, `RealtimeMarkov`)."""

    batch: int

    def assess(self, inputs, states, ego_positions, vehicles=None) -> np.ndarray: ...

    def marginals(self) -> np.ndarray: ...


def in_batches(realtime: RealtimePath, inputs, states, plans, vehicles, keep_frs: bool) -> tuple:
    """`realtime.assess` over any number of vehicles, `batch` at a time; a call whose vehicles
    occupy more cells than the kernels can index is split in halves until each part fits.
    inputs, states, plans, vehicles: one entry per vehicle (what `assess` takes). Returns (P_k
    (count, K), the marginals (count, K + 1, nx, ny) or None without `keep_frs`)."""
    p_step, frs = [], []

    def call(part: slice):
        try:
            p_step.append(realtime.assess(inputs[part], states[part], plans[part], vehicles[part]))
        except BatchTooLarge:
            if part.stop - part.start == 1:
                raise
            middle = (part.start + part.stop) // 2
            call(slice(part.start, middle))
            call(slice(middle, part.stop))
            return
        if keep_frs:
            frs.append(realtime.marginals())

    for s in range(0, len(inputs), realtime.batch):
        call(slice(s, min(s + realtime.batch, len(inputs))))
    return np.concatenate(p_step), np.concatenate(frs) if keep_frs else None


def fitted(build, batch: int):
    """`build(batch)`, a real-time object, with the batch halved while it raises BatchTooLarge (the
    kernels' indexing or the device's memory); at one vehicle the error stands."""
    while True:
        try:
            return build(batch)
        except BatchTooLarge:
            if batch == 1:
                raise
            batch = max(batch // 2, 1)


class Approaches:
    """The approaches `names` on one engine, with time and call counts per approach.

    Args:
        engine: the `Engine` (grid, inputs, dt, mapping, device) every approach runs on.
        names: which of `APPROACHES` to run.
        collision: "product" or "first_hit".
        batch: vehicles per real-time call, at most (the Markov path's at most
            `CPU_MARKOV_BATCH` on the CPU); halved while the kernels' indexing or the device's memory
            refuse it (`fitted`).
        steps: K, FRS steps per assessment.
        ego: the ego's box (default 4 m x 2 m).
        modes: mixture components per step of the predicted approach's models (3 maneuvers; S x 3
            with confidence awareness, `predictor.confidence`).
    """

    def __init__(self, engine, names=("predicted", "markov"), collision: str = "product", batch: int = BATCH,
                 steps: int = 5, ego: Vehicle = None, modes: int = 3):
        self.engine, self.names, self.steps, self.ego = engine, tuple(names), steps, ego or Vehicle()
        self.collision = check_mode(collision)
        self.realtime = (fitted(lambda b: RealtimeFRS(engine, steps, modes=modes, batch=b, collision=collision,
                                                      ego=self.ego), batch)
                         if "predicted" in self.names else None)
        markov_batch = batch if engine.device.startswith("cuda") else min(batch, CPU_MARKOV_BATCH)
        self.markov = (fitted(lambda b: RealtimeMarkov(engine, steps, batch=b, collision=collision, ego=self.ego),
                              markov_batch)
                       if any(n in MARKOV_STARTS for n in self.names) else None)
        self.seconds = dict.fromkeys(self.names, 0.0)
        self.calls = dict.fromkeys(self.names, 0)

    def with_ego(self, ego: Vehicle) -> "Approaches":
        """These approaches against the ego's box `ego` from the next call on: the real-time
        objects read it per call, so a run over many egos keeps one set of buffers."""
        self.ego = ego
        for realtime in (self.realtime, self.markov):
            if realtime is not None:
                realtime.ego = ego
        return self

    def assess(self, prediction, index, states, accels, plans, vehicles, names=None, keep_frs=False) -> dict:
        """P_k of B vehicles against their plans, per approach.

        Args:
            prediction: a `predictor.api.Prediction`; vehicle b uses its row index[b].
            index: (B,) rows of `prediction`.
            states: (B, 4) initial states (0, 0, vx, vy) in each vehicle's grid frame.
            accels: (B, 2) measured accelerations, m/s^2 (the measured Markov start).
            plans: (B, G, K, 2) ego centres at steps 1..K in each vehicle's grid frame, m.
            vehicles: B `Vehicle` boxes.
            names: a subset of the approaches to run now (default all).
            keep_frs: also return the position marginals (B, K+1, nx, ny) of each vehicle's FRS
                (one plan per vehicle only in the first-hit mode, whose FRS depends on it).

        Returns:
            name -> (P_k (B, G, K) float64, marginals or None).
        """
        plans = np.asarray(plans, dtype=np.float64)
        if plans.ndim != 4 or plans.shape[2:] != (self.steps, 2) or len(plans) != len(states):
            raise InputError(f"plans: expected (vehicles, plans, {self.steps}, 2), got {list(plans.shape)}")
        if keep_frs and self.collision == "first_hit" and plans.shape[1] != 1:
            raise InputError("keep_frs: the first-hit FRS depends on the plan; give one plan per vehicle")
        out = {}
        for name in self.names if names is None else names:
            start = time.perf_counter()
            if name == "predicted":
                out[name] = self._predicted(prediction, index, states, plans, vehicles, keep_frs)
            else:
                out[name] = self._markov(MARKOV_STARTS[name], states, accels, plans, vehicles, keep_frs)
            self.seconds[name] += time.perf_counter() - start
            self.calls[name] += len(states) * (plans.shape[1] if self.collision == "first_hit" else 1)
        return out

    def _predicted(self, prediction, index, states, plans, vehicles, keep_frs):
        models = [PredictedModel(prediction.weights[i], prediction.mean[i], prediction.std[i], prediction.rho[i])
                  for i in index]
        return self._run(self.realtime, models, states, plans, vehicles, keep_frs)

    def _markov(self, start, states, accels, plans, vehicles, keep_frs):
        starts = np.asarray(accels, dtype=float) if start == "measured" else np.zeros((len(states), 2))
        return self._run(self.markov, list(starts), states, plans, vehicles, keep_frs)

    def _run(self, realtime: RealtimePath, inputs, states, plans, vehicles, keep_frs):
        """P_k (B, G, K) and the marginals (or None) of one real-time path: `inputs` are what its
        `assess` takes first per vehicle (models, or start accelerations)."""
        B, G = plans.shape[:2]
        if self.collision == "first_hit":  # a FRS per (vehicle, plan)
            pairs = [(b, g) for b in range(B) for g in range(G)]
            p_step, frs = in_batches(realtime, [inputs[b] for b, _ in pairs], [states[b] for b, _ in pairs],
                                     [plans[b, g] for b, g in pairs], [vehicles[b] for b, _ in pairs], keep_frs)
            return p_step.reshape(B, G, self.steps), frs
        p_step, frs = in_batches(realtime, inputs, states, plans[:, 0], vehicles, keep_frs or G > 1)
        if G == 1:
            return p_step[:, None], frs if keep_frs else None
        drift = self.engine.grid.drift(np.asarray(states, dtype=float)[:, 2:])[0]
        seen = self.engine.frame_plans(plans, drift[:, None])  # as the FRS's frame does
        scored = np.stack([self.engine.collision(self._device(frs[b]), vehicles[b], self.ego, seen[b])
                           for b in range(B)])
        return scored, frs if keep_frs else None

    def _device(self, marginal: np.ndarray):
        """A (K + 1, nx, ny) host marginal as the engine's (K + 1, nx ny) device array."""
        wp = self.engine.wp
        flat = np.ascontiguousarray(marginal.reshape(marginal.shape[0], -1), dtype=np.float32)
        return wp.array(flat, dtype=wp.float32, device=self.engine.device)
