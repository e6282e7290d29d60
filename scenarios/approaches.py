"""The approaches that turn a vehicle's state and prediction into P_k against ego plans.

- `predicted`: the predictor's mixture on the batched real-time path (`RealtimeFRS`);
- `markov`: Althoff's baseline started on the zero-acceleration input cell (his default), on
  its batched real-time path (`RealtimeMarkov`);
- `markov_measured`: the same started on the measured acceleration's cell.

A call scores B vehicles, vehicle b against G plans of its own (`assess`), or any number of
(vehicle, plan, ego box) pairs (`assess_pairs`: many egos' plans against shared vehicles). In the
product mode one FRS per vehicle serves all its plans (each plan scored on the FRS left on the
device, `Realtime.score` with `against`); in the first-hit mode the absorbed mass depends on the
plan, so every pair gets its own FRS, batched on the real-time paths. Every FRS is in its
vehicle's grid frame: anchored at its position at t, so `states` are (0, 0, vx, vy) and `plans`
are relative to that position (on a moving grid the paths see them from the moving frame
themselves).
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
    ego: Vehicle

    def assess(self, inputs, states, ego_positions, vehicles=None) -> np.ndarray: ...

    def marginals(self) -> np.ndarray: ...

    def score(self, candidates, origins, ego=None, ego_spread=None, reduce="steps", against=None) -> np.ndarray: ...


def in_batches(realtime: RealtimePath, inputs, states, plans, vehicles, after=None) -> tuple:
    """`realtime.assess` over any number of vehicles, `batch` at a time; a call whose vehicles
    occupy more cells than the kernels can index is split in halves until each part fits.
    inputs, states, plans, vehicles: one entry per vehicle (what `assess` takes); `after(part)`
    runs right after the call of the vehicles `part` (a slice), while their FRS is on the device.
    Returns (P_k (count, K), the list of what `after` returned, in order)."""
    p_step, extra = [], []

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
        if after is not None:
            extra.append(after(part))

    for s in range(0, len(inputs), realtime.batch):
        call(slice(s, min(s + realtime.batch, len(inputs))))
    return np.concatenate(p_step), extra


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

    def assess(self, prediction, index, states, accels, plans, vehicles, names=None, keep_frs=False,
               egos=None) -> dict:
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
            egos: G `Vehicle` ego boxes, plan g's for every vehicle (default the ego of all).

        Returns:
            name -> (P_k (B, G, K) float64, marginals or None).
        """
        plans = np.asarray(plans, dtype=np.float64)
        if plans.ndim != 4 or plans.shape[2:] != (self.steps, 2) or len(plans) != len(states):
            raise InputError(f"plans: expected (vehicles, plans, {self.steps}, 2), got {list(plans.shape)}")
        if keep_frs and self.collision == "first_hit" and plans.shape[1] != 1:
            raise InputError("keep_frs: the first-hit FRS depends on the plan; give one plan per vehicle")
        B, G = plans.shape[:2]
        egos = [self.ego] * G if egos is None else list(egos)
        if len(egos) != G:
            raise InputError(f"egos: expected one box per plan ({G}), got {len(egos)}")
        scored = self.assess_pairs(prediction, index, states, accels, vehicles, np.repeat(np.arange(B), G),
                                   plans.reshape(B * G, self.steps, 2), egos * B, names, keep_frs)
        return {name: (p_step.reshape(B, G, self.steps), None if frs is None else frs[::G])
                for name, (p_step, frs) in scored.items()}

    def assess_pairs(self, prediction, index, states, accels, vehicles, owner, plans, egos, names=None,
                     keep_frs=False) -> dict:
        """P_k of P (vehicle, plan, ego box) pairs, per approach: the B vehicles as in `assess`
        (prediction rows `index`, states, measured accelerations, boxes), pair p the plan plans[p]
        (K, 2) of an ego with box egos[p] against vehicle owner[p], in that vehicle's grid frame.
        In the product mode each vehicle gets one FRS, whatever its number of pairs. Returns
        name -> (P_k (P, K) float64, the position marginals (P, K+1, nx, ny) of each pair's FRS
        with `keep_frs`, else None)."""
        owner, plans = np.asarray(owner, dtype=np.int64), np.asarray(plans, dtype=np.float64)
        if plans.shape != (len(owner), self.steps, 2) or len(egos) != len(owner) or (
                len(owner) and (owner.min() < 0 or owner.max() >= len(states))):
            raise InputError(f"pairs: expected a vehicle number < {len(states)}, a plan ({self.steps}, 2) and an "
                             f"ego box per pair, got {len(owner)} numbers, plans {list(plans.shape)}, "
                             f"{len(egos)} boxes")
        out, pairs = {}, (owner, plans, list(egos), keep_frs)
        for name in self.names if names is None else names:
            start = time.perf_counter()
            if name == "predicted":
                out[name] = self._predicted(prediction, index, states, vehicles, *pairs)
            else:
                out[name] = self._markov(MARKOV_STARTS[name], accels, states, vehicles, *pairs)
            self.seconds[name] += time.perf_counter() - start
            self.calls[name] += len(owner) if self.collision == "first_hit" else len(states)
        return out

    def _predicted(self, prediction, index, states, vehicles, *pairs) -> tuple:
        index = np.asarray(index, dtype=np.int64)
        models = PredictedModel.many(prediction.weights[index], prediction.mean[index], prediction.std[index],
                                     prediction.rho[index])
        return self._run(self.realtime, models, states, vehicles, *pairs)

    def _markov(self, start, accels, states, vehicles, *pairs) -> tuple:
        starts = np.asarray(accels, dtype=float) if start == "measured" else np.zeros((len(states), 2))
        return self._run(self.markov, list(starts), states, vehicles, *pairs)

    def _run(self, realtime: RealtimePath, *args) -> tuple:
        """P_k (P, K) and the marginals (or None) of the pairs on one real-time path (`inputs`: what
        its `assess` takes first per vehicle, models or start accelerations)."""
        return (self._first_hit if self.collision == "first_hit" else self._product)(realtime, *args)

    def _product(self, realtime, inputs, states, vehicles, owner, plans, egos, keep_frs) -> tuple:
        """P_k (P, K) and the marginals (or None) of the pairs from one FRS per vehicle: straight
        from the calls where each vehicle has one pair against the path's ego, else each call's
        pairs scored on its FRS on the device (`Realtime.score` with `against`)."""
        first = np.zeros(len(states), dtype=np.int64)
        first[owner[::-1]] = np.arange(len(owner))[::-1]  # each vehicle's first pair (a vehicle without one: any plan)
        direct = np.array_equal(owner, np.arange(len(states))) and all(e == realtime.ego for e in egos)

        def after(part: slice):
            mine = np.flatnonzero((owner >= part.start) & (owner < part.stop))
            p_step = None
            if not direct and len(mine):
                p_step = realtime.score(plans[mine], np.zeros((part.stop - part.start, 2)),
                                        ego=[egos[p] for p in mine], against=owner[mine] - part.start)
            return mine, p_step, realtime.marginals() if keep_frs else None

        p_call, parts = in_batches(realtime, inputs, states, list(plans[first]), vehicles, after)
        p_step = p_call if direct else np.zeros((len(owner), self.steps))
        for mine, part_p, _ in parts if not direct else ():
            if part_p is not None:
                p_step[mine] = part_p
        frs = np.concatenate([part_frs for _, _, part_frs in parts])[owner] if keep_frs else None
        return p_step, frs

    def _first_hit(self, realtime, inputs, states, vehicles, owner, plans, egos, keep_frs) -> tuple:
        """P_k (P, K) and the marginals (or None) of the pairs, an FRS per pair; the pairs of each
        ego box in calls of their own (a call scores one ego's box)."""
        p_step, frs, ego = np.zeros((len(owner), self.steps)), None, realtime.ego
        by_box = {}
        for p, box in enumerate(egos):
            by_box.setdefault(box, []).append(p)
        try:
            for box, mine in by_box.items():
                mine = np.array(mine)
                realtime.ego = box
                p_step[mine], parts = in_batches(realtime, [inputs[b] for b in owner[mine]],
                                                 [states[b] for b in owner[mine]], list(plans[mine]),
                                                 [vehicles[b] for b in owner[mine]],
                                                 (lambda part: realtime.marginals()) if keep_frs else None)
                if keep_frs:
                    marginals = np.concatenate(parts)
                    frs = np.zeros((len(owner),) + marginals.shape[1:]) if frs is None else frs
                    frs[mine] = marginals
        finally:
            realtime.ego = ego
        return p_step, frs
