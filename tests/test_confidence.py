"""The confidence tracker against float64 references: the displacement normals, the scaled mixture
likelihood, Bayes' rule with forgetting, the belief-weighted mixture's moments, and that mixture
on the real-time path (S x M components) against the engine and the reference box probabilities."""
import numpy as np
import pytest
import random_cases
import reference
import torch
from scipy.stats import multivariate_normal

from predictor.api import Prediction
from predictor.confidence import Settings, Tracker, position_normals, scaled_log_likelihood
from predictor.distributions import BivariateNormal
from predictor.propagation import propagate
from warpfrs.constraints import Constraints
from warpfrs.engine import Engine
from warpfrs.errors import InputError
from warpfrs.frs import propagate as frs_propagate
from warpfrs.grid import Axis, Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.models import PredictedModel
from warpfrs.realtime import RealtimeFRS

K, M, DT = 5, 3, 0.4


def mixture(rng, steps=K):
    """A random (weights, mean, std, rho) of `steps` x M components, weights constant over the steps."""
    w = rng.dirichlet(np.ones(M))
    return (np.tile(w, (steps, 1)), rng.normal(0, 0.8, (steps, M, 2)), rng.uniform(0.2, 1.2, (steps, M, 2)),
            rng.uniform(-0.8, 0.8, (steps, M)))


def reference_log_likelihood(velocity, w, mean, std, rho, k, displacement, c):
    """log sum_m w_m N(displacement; .) at step k under scale c, positions by the torch propagation."""
    accel = BivariateNormal(torch.tensor(mean).movedim(1, 0), torch.tensor(std).movedim(1, 0),
                            torch.tensor(rho).T)                          # batch (M, K)
    pos = propagate(accel, torch.tensor(velocity).expand(M, 2), DT, "accumulate")
    total = 0.0
    for m in range(M):
        s1, s2 = c * pos.scale[m, k].numpy()
        r = float(pos.rho[m, k])
        cov = [[s1 * s1, r * s1 * s2], [r * s1 * s2, s2 * s2]]
        total += w[k, m] * multivariate_normal(pos.loc[m, k].numpy(), cov).pdf(displacement)
    return np.log(total)


def test_displacement_normals_and_scaled_likelihood_match_the_reference():
    rng = np.random.default_rng(3)
    w, mean, std, rho = mixture(rng)
    velocity = np.array([24.0, 0.3])
    scales = (0.5, 1.0, 2.2)
    for k in range(K):
        loc, sigma, weights = position_normals(velocity, w, mean, std, rho, k)
        displacement = loc[0] + rng.normal(0, 0.4, 2)
        got = scaled_log_likelihood(displacement, loc, sigma, weights, scales)
        want = [reference_log_likelihood(velocity, w, mean, std, rho, k, displacement, c) for c in scales]
        np.testing.assert_allclose(got, want, rtol=1e-10)


def feed(tracker, feeds):
    """Observe and remember one vehicle at each (time, position, velocity, mixture); the beliefs."""
    out = []
    for t, y, v, mix in feeds:
        out.append(tracker.observe("v", t, y))
        tracker.remember("v", t, y, v, *mix)
    return out


def test_bayes_update_with_forgetting_matches_a_float64_reference():
    rng = np.random.default_rng(5)
    settings = Settings(scales=(0.5, 1.0, 2.0), prior=(0.2, 0.5, 0.3), memory=3.0, weight=0.7)
    times = [0.0, 0.4, 0.8, 1.0, 1.2]
    feeds = [(t, np.array([25.0 * t, 0.1 * t]) + rng.normal(0, 0.08, 2), np.array([25.0, 0.1]) + rng.normal(0, 0.1, 2),
              mixture(rng)) for t in times]
    got = feed(Tracker(settings), feeds)
    prior = np.array(settings.prior)
    belief, last = prior, None
    for n, (t, y, _, _) in enumerate(feeds):
        elapsed = DT if last is None else t - last
        lam = 1 - np.exp(-elapsed / settings.memory)
        belief = (1 - lam) * belief + lam * prior
        terms = []
        for s_time, s_y, s_v, (w, mean, std, rho) in feeds[:n]:
            lag = round((t - s_time) / DT, 9)
            if lag == int(lag) and 1 <= lag <= K:
                terms.append([reference_log_likelihood(s_v, w, mean, std, rho, int(lag) - 1, y - s_y, c)
                              for c in settings.scales])
        if terms:
            post = belief * np.exp(settings.weight * elapsed / DT * np.mean(terms, axis=0))
            belief = post / post.sum()
        last = t
        np.testing.assert_allclose(got[n], belief, rtol=1e-9, atol=1e-15)
    assert np.abs(got[-1] - prior).max() > 0.05 and got[-1].max() < 0.99  # moved, not to a corner


def test_forgetting_relaxes_toward_the_prior_and_the_belief_recovers():
    settings = Settings(scales=(0.5, 1.0, 2.0), prior=(0.25, 0.5, 0.25), memory=2.0, weight=1.0)
    rng = np.random.default_rng(8)
    w, mean, std, rho = mixture(rng)
    mix = (w, np.zeros_like(mean), std, rho)                # zero mean accelerations: constant speed predicted
    v = np.array([20.0, 0.0])

    def drive(tracker, noise):
        for n, e in enumerate(noise):
            y = v * DT * n + e
            belief = tracker.observe("v", DT * n, y)
            tracker.remember("v", DT * n, y, v, *mix)
        return belief, y

    tracker = Tracker(settings)
    b, y = drive(tracker, np.cumsum(rng.normal(0, 1.5, (8, 2)), axis=0))   # far wider than predicted
    assert b[2] > 0.9
    # no usable lag (0.3 s apart is not a whole step): forgetting alone, b = prior + (b0 - prior) e^{-dt/tau}
    b1 = tracker.observe("v", DT * 7 + 0.3, y)
    np.testing.assert_allclose(b1, settings.prior + (b - settings.prior) * np.exp(-0.3 / 2.0), rtol=1e-12)
    # calm driving afterwards (exactly as predicted) brings it back to the narrow scales
    calm = Tracker(settings)
    calm.beliefs["v"] = (-DT, b.copy())
    bc, _ = drive(calm, np.zeros((12, 2)))
    assert bc[2] < 0.05 and bc[0] > 0.5


def test_the_belief_weighted_mixture_keeps_the_mean_and_scales_the_covariance():
    rng = np.random.default_rng(9)
    w, mean, std, rho = mixture(rng)
    settings = Settings(scales=(0.6, 1.0, 1.8), prior=(0.3, 0.4, 0.3))
    belief = np.array([0.1, 0.3, 0.6])
    W, MU, SD, R = Tracker(settings).expand(belief, w, mean, std, rho)
    assert W.shape == (K, 9) and MU.shape == SD.shape == (K, 9, 2) and R.shape == (K, 9)
    np.testing.assert_allclose(W.sum(1), 1.0, rtol=1e-12)
    c2 = float(belief @ np.square(settings.scales))
    for k in range(K):
        def moments(weights, mu, sd, r):
            cov = np.stack([np.stack([sd[:, 0] ** 2, r * sd[:, 0] * sd[:, 1]], -1),
                            np.stack([r * sd[:, 0] * sd[:, 1], sd[:, 1] ** 2], -1)], -2)
            m1 = weights @ mu
            m2 = np.einsum("m,mab->ab", weights, cov + np.einsum("ma,mb->mab", mu, mu))
            return m1, m2 - np.outer(m1, m1)
        m1, cov = moments(W[k], MU[k], SD[k], R[k])
        b1, bcov = moments(w[k], mean[k], std[k] * np.sqrt(c2), rho[k])   # c^2 enters the covariance linearly
        np.testing.assert_allclose(m1, b1, rtol=1e-12)
        np.testing.assert_allclose(cov, bcov, rtol=1e-10)


def test_step_returns_expanded_predictions_the_engine_accepts():
    rng = np.random.default_rng(10)
    rows = [mixture(rng) for _ in range(2)]
    prediction = Prediction(np.array([r[0][0] for r in rows]), *(np.stack(a) for a in zip(*rows)))
    tracker = Tracker(Settings())
    out, beliefs = tracker.step(["a", "b"], [0.0, 0.0], np.zeros((2, 2)), [[20.0, 0.0], [25.0, 0.1]], prediction)
    assert out.weights.shape == (2, K, 3 * M) and beliefs.shape == (2, 3)
    np.testing.assert_allclose(beliefs, np.tile(Settings().prior, (2, 1)))
    PredictedModel(out.weights[0], out.mean[0], out.std[0], out.rho[0])


def test_the_expanded_mixture_on_the_real_time_path(device):
    """S x M = 9 components a vehicle, two vehicles a call: the engine's P_k, and box probabilities
    equal to the belief-weighted sum of the scaled mixtures' (float64 reference)."""
    grid = Grid(Axis(-2, 56, 2, "x"), Axis(-4, 4, 1, "y"), Axis(20, 32, 0.4, "vx"), Axis(-1.5, 1.5, 0.2, "vy"))
    engine = Engine(grid, Inputs.paper(), Constraints(), 0.4, "split", device)
    rng = np.random.default_rng(13)
    tracker = Tracker(Settings(scales=(0.5, 1.0, 1.6), prior=(0.2, 0.5, 0.3)))
    beliefs = [np.array([0.2, 0.5, 0.3]), np.array([0.05, 0.15, 0.8])]
    bases = [random_cases.random_model(rng, 3, 3) for _ in beliefs]
    models = [PredictedModel(*tracker.expand(b, m.weights, m.mean, m.std, m.rho)) for b, m in zip(beliefs, bases)]
    for b, base, model in zip(beliefs, bases, models):
        want = sum(bs * reference.box_probabilities(engine.inputs, base.weights, base.mean, c * base.std, base.rho)
                   for bs, c in zip(b, tracker.settings.scales))
        got = model.box_probabilities(engine.inputs, device).numpy().reshape(want.shape)
        np.testing.assert_allclose(got, want, atol=2e-6)
    states = [[0.3, 0.1, 25.2, 0.1], [0.6, -0.2, 27.0, -0.3]]
    plans = [np.stack([rng.uniform(5, 40, 3), rng.uniform(-2, 2, 3)], axis=1) for _ in states]
    got = RealtimeFRS(engine, steps=3, modes=9, batch=2).assess(models, states, plans)
    for b in range(2):
        expected = frs_propagate(models[b], Initial(state=states[b]), plans[b], engine=engine).collision_step
        np.testing.assert_allclose(got[b], expected, atol=2e-6)


@pytest.mark.parametrize("bad, match", [({"scales": (0.5, -1.0, 2.0)}, "scales"), ({"prior": (0.5, 0.5, 0.5)}, "prior"),
                                        ({"memory": 0.0}, "memory"), ({"weight": -1.0}, "weight")])
def test_bad_settings_are_input_errors(bad, match):
    with pytest.raises(InputError, match=match):
        Settings(**bad)


def test_feeding_a_vehicle_back_in_time_is_an_input_error():
    tracker = Tracker()
    tracker.observe("v", 1.0, [0.0, 0.0])
    with pytest.raises(InputError, match="time order"):
        tracker.observe("v", 0.4, [0.0, 0.0])
