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


def displacement_normals(coeff, velocity, mean, std, rho, dt: float = DT) -> tuple:
    """Displacement normals of predictions at every step, batched over leading dims (...):
    velocity (..., 2) m/s and the mixture mean, std (..., K, M, 2), rho (..., K, M) -> means
    (..., K, M, 2) m relative to the position when predicted and covariances (..., K, M, 2, 2) m^2.
    ``coeff`` is ``predictor.propagation.trapezoid_coefficients(K, dt)`` as float64 NumPy."""
    K = coeff.shape[0]
    lead = dt * np.arange(1, K + 1)
    c2 = coeff * coeff
    velocity = np.asarray(velocity, float)[..., None, None, :]
    loc = lead[:, None, None] * velocity + np.einsum("ki,...ima->...kma", coeff, mean)
    var = np.einsum("ki,...ima->...kma", c2, std * std)                 # (..., K, M, 2)
    cov = np.einsum("ki,...im->...km", c2, rho * std[..., 0] * std[..., 1])
    sigma = np.stack([np.stack([var[..., 0], cov], -1), np.stack([cov, var[..., 1]], -1)], -2)
    return loc, sigma


def trapezoid(steps: int, dt: float = DT) -> np.ndarray:
    """``predictor.propagation.trapezoid_coefficients`` as (K, K) float64 NumPy."""
    import torch

    from predictor.propagation import trapezoid_coefficients

    return trapezoid_coefficients(steps, dt, torch.float64).numpy()


def position_normals(velocity, weights, mean, std, rho, k: int, dt: float = DT) -> tuple:
    """Displacement normals at step k (0-based) of one vehicle's prediction, per maneuver (M):
    means (M, 2) m relative to its position when predicted, covariances (M, 2, 2) m^2, weights (M,)."""
    mixture = (np.asarray(a, float)[:k + 1] for a in (mean, std, rho))
    loc, sigma = displacement_normals(trapezoid(k + 1, dt), velocity, *mixture, dt)
    return loc[k], sigma[k], np.asarray(weights[k], float)


def scale_pairs(scales) -> np.ndarray:
    """Scales as (S, 2) factors of the (ax, ay) standard deviations: a number scales both."""
    c = np.asarray(scales, float)
    return np.repeat(c[:, None], 2, axis=1) if c.ndim == 1 else c


def scaled_log_likelihood(displacement, loc, sigma, weights, scales) -> np.ndarray:
    """log sum_m w_m N(displacement; loc_m, D sigma_m D) for each scale, D = diag(c_x, c_y), batched
    over leading dims: displacement (..., 2), loc (..., M, 2), sigma (..., M, 2, 2), weights (..., M)
    -> (..., S)."""
    c = scale_pairs(scales)                                              # (S, 2)
    u = (np.asarray(displacement, float)[..., None, :] - loc)[..., None, :, :] / c[:, None]   # (..., S, M, 2)
    sxx, syy, sxy = (sigma[..., None, :, i, j] for i, j in ((0, 0), (1, 1), (0, 1)))          # (..., 1, M)
    det = sxx * syy - sxy ** 2
    quad = (syy * u[..., 0] ** 2 - 2 * sxy * u[..., 0] * u[..., 1] + sxx * u[..., 1] ** 2) / det   # Mahalanobis^2
    log_n = -LOG_2PI - 0.5 * np.log(det) - np.log(c).sum(1)[:, None] - 0.5 * quad                # (..., S, M)
    with np.errstate(divide="ignore"):
        log_w = np.log(np.asarray(weights, float))[..., None, :]
    top = np.max(log_w + log_n, axis=-1, keepdims=True)
    return (top + np.log(np.exp(log_w + log_n - top).sum(axis=-1, keepdims=True)))[..., 0]


@dataclass
class Past:
    """One stored prediction of a vehicle: when, from where, and its displacement normals per step
    and maneuver (K, M) with their weights, computed once when it is remembered."""

    time: float
    position: np.ndarray   # (2,) m, road frame
    loc: np.ndarray        # (K, M, 2) m
    sigma: np.ndarray      # (K, M, 2, 2) m^2
    weights: np.ndarray    # (K, M)


class Tracker:
    """Per vehicle (any hashable key) the belief over ``settings.scales``, fed in time order.

    ``observe`` updates a vehicle's belief at time t from its observed position against its stored
    predictions; ``remember`` stores the prediction made for it at t; ``step`` does both for a
    batch of vehicles at their times and returns the belief-weighted mixtures. A batch is handled
    as whole arrays (one call per repeat of a key), so a real-time call's vehicles cost one pass."""

    def __init__(self, settings: Settings = None, steps: int = HORIZON, dt: float = DT):
        self.settings, self.steps, self.dt = settings or Settings(), steps, dt
        self.prior = np.asarray(self.settings.prior, float)
        self.coeff = trapezoid(steps, dt)
        self.beliefs: dict = {}     # key -> (time of the last update, belief (S,))
        self.pasts: dict = {}       # key -> list of Past, oldest first

    def belief(self, key) -> np.ndarray:
        """The vehicle's current belief (S,), the prior for a vehicle never seen."""
        return self.beliefs[key][1].copy() if key in self.beliefs else self.prior.copy()

    def evidence(self, keys, times, positions) -> tuple:
        """Per vehicle-time (B) the mean log-likelihood (B, S) over its usable lags, and their number (B,)."""
        rows, disp, loc, sigma, w = [], [], [], [], []
        for b, (key, t) in enumerate(zip(keys, times)):
            for past in self.pasts.get(key, ()):
                lag = (t - past.time) / self.dt
                k = int(round(lag)) - 1
                if abs(lag - (k + 1)) * self.dt <= LAG_TOLERANCE and 0 <= k < self.steps:
                    rows.append(b)
                    disp.append(positions[b] - past.position)
                    loc.append(past.loc[k])
                    sigma.append(past.sigma[k])
                    w.append(past.weights[k])
        total, lags = np.zeros((len(keys), self.settings.size)), np.bincount(rows, minlength=len(keys))
        if rows:
            np.add.at(total, rows, scaled_log_likelihood(np.array(disp), np.array(loc), np.array(sigma),
                                                         np.array(w), self.settings.scales))
        return total / np.maximum(lags, 1)[:, None], lags

    def observe_all(self, keys, times, positions) -> np.ndarray:
        """Update the beliefs of B distinct vehicles at their times (s) from their observed road-frame
        positions (B, 2) m: forgetting toward the prior for the time since each one's last update,
        then Bayes' rule with the tempered likelihood of its stored predictions (module docstring).
        Returns the beliefs (B, S)."""
        positions = np.asarray(positions, float).reshape(len(keys), 2)
        times = np.asarray(times, float)
        last = np.array([self.beliefs[k][0] if k in self.beliefs else np.nan for k in keys], float)
        belief = np.array([self.beliefs[k][1] if k in self.beliefs else self.prior for k in keys], float)
        late = np.flatnonzero(times - last < -LAG_TOLERANCE)
        if len(late):
            b = late[0]
            raise InputError(f"confidence: vehicle {keys[b]!r} fed at t = {times[b]:g} s after t = {last[b]:g} s; "
                             "feed in time order")
        elapsed = np.maximum(np.where(np.isnan(last), self.dt, times - last), 0.0)
        mix = (1.0 - np.exp(-elapsed / self.settings.memory))[:, None]
        belief = (1.0 - mix) * belief + mix * self.prior
        ll, lags = self.evidence(keys, times, positions)
        log_post = np.log(np.maximum(belief, 1e-300)) + (self.settings.weight * elapsed / self.dt)[:, None] * ll
        post = np.exp(log_post - log_post.max(axis=1, keepdims=True))
        belief = np.where(lags[:, None] > 0, post / post.sum(axis=1, keepdims=True), belief)
        for key, t, b in zip(keys, times, belief):
            self.beliefs[key] = (float(t), b)
        return belief.copy()

    def observe(self, key, t: float, position) -> np.ndarray:
        """``observe_all`` for one vehicle: its belief (S,)."""
        return self.observe_all([key], [t], [position])[0]

    def remember_all(self, keys, times, positions, velocities, weights, mean, std, rho) -> None:
        """Store the predictions made for B distinct vehicles at their times (mixtures (B, K, M)),
        dropping those too old to be used."""
        mixture = (np.asarray(a, float) for a in (mean, std, rho))
        loc, sigma = displacement_normals(self.coeff, velocities, *mixture, self.dt)
        positions, weights = np.asarray(positions, float).reshape(len(keys), 2), np.asarray(weights, float)
        for b, (key, t) in enumerate(zip(keys, times)):
            keep = [p for p in self.pasts.get(key, ()) if t - p.time < self.steps * self.dt - LAG_TOLERANCE]
            keep.append(Past(float(t), positions[b], loc[b], sigma[b], weights[b]))
            self.pasts[key] = keep

    def remember(self, key, t: float, position, velocity, weights, mean, std, rho) -> None:
        """``remember_all`` for one vehicle's prediction (mixture (K, M))."""
        self.remember_all([key], [t], [position], np.asarray(velocity, float)[None],
                          *(np.asarray(a, float)[None] for a in (weights, mean, std, rho)))

    def expand(self, belief, weights, mean, std, rho) -> tuple:
        """The belief-weighted mixture, batched over leading dims: beliefs (..., S) and (..., K, M)
        arrays -> (..., K, S M) arrays, component s M + m with weight b_s w_m, mean mu_m, standard
        deviations c_s sigma_m, correlation rho_m."""
        scales = scale_pairs(self.settings.scales)                      # (S, 2)
        b, weights, mean, std, rho = (np.asarray(a, float) for a in (belief, weights, mean, std, rho))
        *lead, K, M = weights.shape
        S = b.shape[-1]
        return ((b[..., None, :, None] * weights[..., None, :]).reshape(*lead, K, S * M),
                np.broadcast_to(mean[..., None, :, :], (*lead, K, S, M, 2)).reshape(*lead, K, S * M, 2),
                (scales[:, None, :] * std[..., None, :, :]).reshape(*lead, K, S * M, 2),
                np.broadcast_to(rho[..., None, :], (*lead, K, S, M)).reshape(*lead, K, S * M))

    def step(self, keys, times, positions, velocities, prediction):
        """Feed B vehicle-times (in time order per vehicle): observe each, remember its row of
        ``prediction`` (a ``predictor.api.Prediction``), and return a ``Prediction`` whose rows are
        the belief-weighted mixtures (S M components per step) and the beliefs (B, S). The rows go
        in waves of distinct vehicles: a key's n-th row in the n-th wave."""
        from predictor.api import Prediction

        positions, velocities = np.asarray(positions, float), np.asarray(velocities, float)
        wave, count = np.zeros(len(keys), int), {}
        for b, key in enumerate(keys):
            wave[b] = count.get(key, 0)
            count[key] = wave[b] + 1
        beliefs = np.empty((len(keys), self.settings.size))
        mixture = (prediction.weights, prediction.mean, prediction.std, prediction.rho)
        for n in range(wave.max() + 1 if len(keys) else 0):
            rows = np.flatnonzero(wave == n)
            ks, ts = [keys[b] for b in rows], [times[b] for b in rows]
            beliefs[rows] = self.observe_all(ks, ts, positions[rows])
            self.remember_all(ks, ts, positions[rows], velocities[rows], *(np.asarray(a)[rows] for a in mixture))
        return Prediction(prediction.probs, *self.expand(beliefs, *mixture)), beliefs
