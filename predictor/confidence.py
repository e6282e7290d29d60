r"""Confidence-aware prediction: a belief per vehicle over how far to trust the predictor's spread.

After Fridovich-Keil et al. (2020), confidence-aware motion prediction: each vehicle gets its own
discrete belief b over S scales c_1..c_S of A-LSTM's acceleration standard deviations (c Sigma^(1/2):
every normal of every step and maneuver widened or narrowed by c, correlations kept), updated by
Bayes' rule from how well its observed motion matches what was predicted for it earlier.

- Likelihood: a prediction made at s for the vehicle at position y_s with velocity v_s says where
  it is at s + (k + 1) dt (k = 0..K-1): per maneuver m the position normal of
  ``predictor.propagation``'s "accumulate" rule, mean y_s + (k + 1) dt v_s + sum_{i<=k} c_ki mu_im,
  covariance sum_{i<=k} c_ki^2 Sigma_im, the spread the FRS gives the same mixture; under scale c
  the covariance is c^2 times that. When the vehicle is observed at t = s + (k + 1) dt, each scale's
  likelihood is the P(m | X)-weighted mixture density of its observed position. At an assessment t
  every stored prediction 0.4 .. 2.0 s old whose lag is a whole number of steps contributes; their
  windows overlap, so the update uses the mean log-likelihood over those lags, times ``weight``
  per 0.4 s elapsed since the vehicle's last update (a tempered likelihood: ``weight`` = 1 counts one
  independent observation per step).
- Forgetting: before each update the belief mixes toward the prior, b <- (1 - l) b + l prior with
  l = 1 - exp(-elapsed / memory), so a vehicle whose driving changes is believed anew within a few
  ``memory`` seconds, and a long-calm one never becomes certain for good.
- Output: the belief-weighted mixture, S x M components per step: component (s, m) has weight
  b_s P(m | X), the maneuver's mean and c_s times its standard deviations (``Tracker.expand``). The
  engine integrates any mixture over its input boxes, so the FRS propagates it unchanged.

The settings (scales, prior, memory, weight) were chosen on validation data only
(``docs/confidence.md``). A ``Tracker`` is fed in time order per vehicle; it holds numbers only
(NumPy float64), no model.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from predictor.constants import DT, HORIZON
from warpfrs.errors import InputError

LOG_2PI = float(np.log(2.0 * np.pi))
LAG_TOLERANCE = 1e-3  # s: a stored prediction counts at a lag within this of a whole number of steps


@dataclass(frozen=True)
class Settings:
    """What is believed and how fast: scales of the standard deviations, their prior, the
    forgetting time constant ``memory`` (s) and the likelihood's ``weight`` per 0.4 s."""

    scales: tuple = (0.5, 0.75, 1.0)
    prior: tuple = (1 / 3, 1 / 3, 1 / 3)
    memory: float = 4.0
    weight: float = 1.0

    def __post_init__(self):
        scales, prior = np.asarray(self.scales, float), np.asarray(self.prior, float)
        if (scales.ndim not in (1, 2) or not len(scales) or scales.shape[1:] not in ((), (2,))
                or np.any(~np.isfinite(scales)) or np.any(scales <= 0)):
            raise InputError(f"confidence scales: expected positive numbers (or (x, y) pairs), got {self.scales}")
        if prior.shape != scales.shape[:1] or np.any(prior < 0) or abs(prior.sum() - 1) > 1e-9:
            raise InputError(f"confidence prior: expected {len(scales)} probabilities summing to 1, got {self.prior}")
        object.__setattr__(self, "scales", tuple(tuple(c) if scales.ndim == 2 else c for c in scales.tolist()))
        object.__setattr__(self, "prior", tuple(prior.tolist()))
        if not self.memory > 0 or not np.isfinite(self.memory):
            raise InputError(f"confidence memory: expected a positive time in s, got {self.memory}")
        if not self.weight >= 0 or not np.isfinite(self.weight):
            raise InputError(f"confidence weight: expected a number >= 0, got {self.weight}")

    @property
    def size(self) -> int:
        """S, the number of scales."""
        return len(self.scales)

    def as_dict(self) -> dict:
        """The settings as JSON-ready numbers (a run's record)."""
        return {"scales": np.asarray(self.scales, float).tolist(), "prior": [float(p) for p in self.prior],
                "memory": float(self.memory), "weight": float(self.weight)}


def position_normals(velocity, weights, mean, std, rho, k: int, dt: float = DT) -> tuple:
    """Displacement normals at step k (0-based) of one vehicle's prediction, per maneuver (M):
    means (M, 2) m relative to its position when predicted, covariances (M, 2, 2) m^2, weights (M,)."""
    import torch

    from predictor.propagation import trapezoid_coefficients

    c = trapezoid_coefficients(k + 1, dt, torch.float64).numpy()[k]    # (k + 1,) s^2
    loc = (k + 1) * dt * np.asarray(velocity, float) + np.einsum("i,ima->ma", c, mean[:k + 1])
    s = std[:k + 1]
    var = np.einsum("i,ima->ma", c * c, s * s)                          # (M, 2)
    cov = np.einsum("i,im->m", c * c, rho[:k + 1] * s[..., 0] * s[..., 1])
    sigma = np.stack([np.stack([var[:, 0], cov], -1), np.stack([cov, var[:, 1]], -1)], -2)
    return loc, sigma, np.asarray(weights[k], float)


def scale_pairs(scales) -> np.ndarray:
    """Scales as (S, 2) factors of the (ax, ay) standard deviations: a number scales both."""
    c = np.asarray(scales, float)
    return np.repeat(c[:, None], 2, axis=1) if c.ndim == 1 else c


def scaled_log_likelihood(displacement, loc, sigma, weights, scales) -> np.ndarray:
    """log sum_m w_m N(displacement; loc_m, D sigma_m D) for each scale, D = diag(c_x, c_y): (S,)."""
    c = scale_pairs(scales)                                              # (S, 2)
    u = (np.asarray(displacement, float) - loc)[None] / c[:, None]      # (S, M, 2)
    det = sigma[:, 0, 0] * sigma[:, 1, 1] - sigma[:, 0, 1] ** 2         # (M,)
    quad = (sigma[:, 1, 1] * u[..., 0] ** 2 - 2 * sigma[:, 0, 1] * u[..., 0] * u[..., 1]
            + sigma[:, 0, 0] * u[..., 1] ** 2) / det                    # (S, M) Mahalanobis^2
    log_n = -LOG_2PI - 0.5 * np.log(det)[None] - np.log(c).sum(1, keepdims=True) - 0.5 * quad   # (S, M)
    with np.errstate(divide="ignore"):
        log_w = np.log(weights)[None]
    top = np.max(log_w + log_n, axis=1, keepdims=True)
    return (top + np.log(np.exp(log_w + log_n - top).sum(axis=1, keepdims=True)))[:, 0]


@dataclass
class Past:
    """One stored prediction of a vehicle: when, from where, and the mixture (K, M) it gave."""

    time: float
    position: np.ndarray   # (2,) m, road frame
    velocity: np.ndarray   # (2,) m/s
    weights: np.ndarray    # (K, M)
    mean: np.ndarray       # (K, M, 2) m/s^2
    std: np.ndarray        # (K, M, 2)
    rho: np.ndarray        # (K, M)


class Tracker:
    """Per vehicle (any hashable key) the belief over ``settings.scales``, fed in time order.

    ``observe`` updates a vehicle's belief at time t from its observed position against its stored
    predictions; ``remember`` stores the prediction made for it at t; ``step`` does both for a
    batch of vehicles at their times and returns the belief-weighted mixtures."""

    def __init__(self, settings: Settings = None, steps: int = HORIZON, dt: float = DT):
        self.settings, self.steps, self.dt = settings or Settings(), steps, dt
        self.prior = np.asarray(self.settings.prior, float)
        self.log_prior = np.log(np.maximum(self.prior, 1e-300))
        self.beliefs: dict = {}     # key -> (time of the last update, belief (S,))
        self.pasts: dict = {}       # key -> list of Past, oldest first

    def belief(self, key) -> np.ndarray:
        """The vehicle's current belief (S,), the prior for a vehicle never seen."""
        return self.beliefs[key][1].copy() if key in self.beliefs else self.prior.copy()

    def evidence(self, key, t: float, position) -> tuple:
        """(mean log-likelihood (S,) over the usable lags, number of lags) of the vehicle at t."""
        terms = []
        for past in self.pasts.get(key, ()):
            lag = (t - past.time) / self.dt
            k = int(round(lag)) - 1
            if abs(lag - (k + 1)) * self.dt > LAG_TOLERANCE or not 0 <= k < self.steps:
                continue
            loc, sigma, w = position_normals(past.velocity, past.weights, past.mean, past.std, past.rho, k, self.dt)
            terms.append(scaled_log_likelihood(np.asarray(position, float) - past.position, loc, sigma, w,
                                               self.settings.scales))
        return (np.mean(terms, axis=0), len(terms)) if terms else (np.zeros(self.settings.size), 0)

    def observe(self, key, t: float, position) -> np.ndarray:
        """Update the vehicle's belief at time t (s) from its observed road-frame position (2,) m:
        forgetting toward the prior for the time since its last update, then Bayes' rule with the
        tempered likelihood of its stored predictions (module docstring). Returns the belief (S,)."""
        last, belief = self.beliefs.get(key, (None, self.prior))
        elapsed = self.dt if last is None else t - last
        if elapsed < -LAG_TOLERANCE:
            raise InputError(f"confidence: vehicle {key!r} fed at t = {t:g} s after t = {last:g} s; feed in time order")
        mix = 1.0 - np.exp(-max(elapsed, 0.0) / self.settings.memory)
        belief = (1.0 - mix) * belief + mix * self.prior
        ll, lags = self.evidence(key, t, position)
        if lags:
            log_post = np.log(np.maximum(belief, 1e-300)) + self.settings.weight * max(elapsed, 0.0) / self.dt * ll
            log_post -= log_post.max()
            belief = np.exp(log_post) / np.exp(log_post).sum()
        self.beliefs[key] = (t, belief)
        return belief.copy()

    def remember(self, key, t: float, position, velocity, weights, mean, std, rho) -> None:
        """Store the prediction made for the vehicle at t (mixture (K, M)), dropping those too old to be used."""
        keep = [p for p in self.pasts.get(key, ()) if t - p.time < self.steps * self.dt - LAG_TOLERANCE]
        keep.append(Past(float(t), np.asarray(position, float), np.asarray(velocity, float),
                         *(np.asarray(a, float) for a in (weights, mean, std, rho))))
        self.pasts[key] = keep

    def expand(self, belief, weights, mean, std, rho) -> tuple:
        """The belief-weighted mixture of one vehicle: (K, M) arrays -> (K, S M) arrays, component
        s M + m with weight b_s w_m, mean mu_m, standard deviations c_s sigma_m, correlation rho_m."""
        scales = scale_pairs(self.settings.scales)                      # (S, 2)
        b = np.asarray(belief, float)
        K, M = np.shape(weights)
        return ((b[:, None, None] * np.asarray(weights)[None]).transpose(1, 0, 2).reshape(K, -1),
                np.broadcast_to(np.asarray(mean)[:, None], (K, len(b), M, 2)).reshape(K, -1, 2),
                (scales[None, :, None, :] * np.asarray(std)[:, None]).reshape(K, -1, 2),
                np.broadcast_to(np.asarray(rho)[:, None], (K, len(b), M)).reshape(K, -1))

    def step(self, keys, times, positions, velocities, prediction):
        """Feed B vehicle-times (in time order per vehicle): observe each, remember its row of
        ``prediction`` (a ``predictor.api.Prediction``), and return a ``Prediction`` whose rows are
        the belief-weighted mixtures (S M components per step) and the beliefs (B, S)."""
        from predictor.api import Prediction

        out, beliefs = [], []
        for b, (key, t) in enumerate(zip(keys, times)):
            beliefs.append(self.observe(key, t, positions[b]))
            row = (prediction.weights[b], prediction.mean[b], prediction.std[b], prediction.rho[b])
            self.remember(key, t, positions[b], velocities[b], *row)
            out.append(self.expand(beliefs[-1], *row))
        weights, mean, std, rho = (np.stack(a) for a in zip(*out))
        return Prediction(prediction.probs, weights, mean, std, rho), np.array(beliefs)
