"""The persistent hypothesis a guardian weighs against the prediction: every car keeps its measured
longitudinal acceleration and its lateral velocity for the whole horizon.

A-LSTM, trained on ordinary traffic, does not predict an emergency stop: behind a leader measured
at -8 m/s^2 its mean stays near -2 m/s^2 (`docs/guard.md`). A per-step mixture component cannot
stand for "keeps braking" either: the FRS draws each step's input anew, so a component of weight w
holds for all K steps with probability w^K. The hypothesis is therefore a second FRS per vehicle,
and the two are mixed per trajectory, by the law of total probability on P_col:

    P_col,v = (1 - w) P_col,v(prediction) + w P_col,v(persistent)

The persistent input model is, at every step, a normal at (a_k, 0) with ``STD`` on both axes
(ay = 0 keeps the lateral velocity). a_k is the measured ax, except that a braking car comes to
rest and stays: with v_k = max(vx + ax k dt, 0) its speed at the start of move k, a_k =
max(ax, -v_k / dt), the mean input that takes it to 0 in that move. Without the stop the
hypothesis would lose the one thing it is for: a leader braking to a standstill ahead, the crash
that follows it. It needs inputs down to full braking (`warpfrs.Inputs.braking`), a grid that
holds a car braking for 2 s (`warpfrs.Grid.braking`) and an engine in which a car may come to
rest (``CONSTRAINTS``); `warpfrs guard` runs on all three.
"""
from dataclasses import asdict

import numpy as np

from predictor.api import Prediction
from warpfrs.constraints import Constraints

WEIGHT = 0.3   # w, chosen on validation episodes (seed 1, docs/guard.md), never on the reported seed 0
STD = 0.5      # m/s^2, the persistent normal's standard deviation on both axes
# The guardian's engine: the paper's constraints without forward motion (vx' <= 0 inadmissible), so
# that a car may come to rest; the braking grid's vx axis (from 0 m/s, lower edge -0.2) still
# forbids reversing. With it on, the inputs that stop a car are inadmissible, their share goes to
# the admissible ones, and the car rolls on at 0.4 m/s or more.
CONSTRAINTS = Constraints(forward=False)


def settings() -> dict:
    """What a run's JSON records of the persistent hypothesis."""
    return {"weight": WEIGHT, "std": STD, "constraints": asdict(CONSTRAINTS)}


def persistent_accel(accels, speeds, steps: int, dt: float) -> np.ndarray:
    """a_k (B, K) m/s^2 of the persistent hypothesis (module docstring) for vehicles measured at
    ``accels`` (B, 2) m/s^2 and driving at ``speeds`` (B,) m/s along the road."""
    ax = np.asarray(accels, dtype=np.float64)[:, 0, None]
    v = np.maximum(np.asarray(speeds, dtype=np.float64)[:, None] + ax * dt * np.arange(steps), 0.0)
    return np.where(ax < 0, np.maximum(ax, -v / dt), ax)


def with_persistent(prediction: Prediction, accels, speeds, dt: float) -> Prediction:
    """``prediction`` of B vehicles followed by B rows of the persistent hypothesis for the same
    vehicles, measured at ``accels`` (B, 2) m/s^2 and ``speeds`` (B,) m/s, moves of ``dt`` s: each
    row's M components equal, weights 1 / M."""
    B, K, M = prediction.weights.shape
    mean = np.zeros((B, K, M, 2))
    mean[..., 0] = persistent_accel(accels, speeds, K, dt)[:, :, None]
    return Prediction(np.concatenate([prediction.probs, np.full((B, M), 1.0 / M)]),
                      np.concatenate([prediction.weights, np.full((B, K, M), 1.0 / M)]),
                      np.concatenate([prediction.mean, mean]),
                      np.concatenate([prediction.std, np.full((B, K, M, 2), STD)]),
                      np.concatenate([prediction.rho, np.zeros((B, K, M))]))


def mix(p_col: np.ndarray, weight: float) -> np.ndarray:
    """P_col (..., 2B) of the vehicles under the prediction, then under the persistent hypothesis ->
    (..., B) mixed per trajectory."""
    B = p_col.shape[-1] // 2
    return (1.0 - weight) * p_col[..., :B] + weight * p_col[..., B:]
