"""The persistent hypothesis a guardian weighs against the prediction: every car keeps its measured
longitudinal acceleration and its lateral velocity for the whole horizon.

A-LSTM, trained on ordinary traffic, does not predict an emergency stop: behind a leader measured
at -8 m/s^2 its mean stays near -2 m/s^2 (`docs/guard.md`). A per-step mixture component cannot
stand for "keeps braking" either: the FRS draws each step's input anew, so a component of weight w
holds for all K steps with probability w^K. The hypothesis is therefore a second FRS per vehicle,
and the two are mixed per trajectory, by the law of total probability on P_col:

    P_col,v = (1 - w) P_col,v(prediction) + w P_col,v(persistent)

The persistent input model is, at every step, a normal at (ax measured, 0) with ``STD`` on both
axes (ay = 0 keeps the lateral velocity). It needs inputs down to full braking
(`warpfrs.Inputs.braking`) and a grid that holds a car braking for 2 s (`warpfrs.Grid.braking`);
`warpfrs guard` runs on both.
"""
import numpy as np

from predictor.api import Prediction

WEIGHT = 0.3   # w, chosen on validation episodes (seed 1, docs/guard.md), never on the reported seed 0
STD = 0.5      # m/s^2, the persistent normal's standard deviation on both axes


def with_persistent(prediction: Prediction, accels) -> Prediction:
    """``prediction`` of B vehicles followed by B rows of the persistent hypothesis for the same
    vehicles, measured at ``accels`` (B, 2) m/s^2: each row's M components equal, weights 1 / M."""
    B, K, M = prediction.weights.shape
    mean = np.zeros((B, K, M, 2))
    mean[..., 0] = np.asarray(accels, dtype=np.float64)[:, None, None, 0]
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
