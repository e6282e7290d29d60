"""The Warp bivariate normal CDF and box probabilities against scipy."""
import numpy as np
import random_cases
import reference
from scipy.stats import multivariate_normal

from warpfrs.device import init_warp
from warpfrs.grid import Inputs
from warpfrs.kernels import bvn

wp = init_warp()


def warp_cdf(h, k, r, device):
    gl_x, gl_w = bvn.gauss_legendre_genz()
    arrays = [wp.array(np.asarray(v, dtype=np.float64), dtype=wp.float64, device=device)
              for v in (h, k, r, gl_x, gl_w)]
    out = wp.zeros(len(h), dtype=wp.float64, device=device)
    wp.launch(bvn.evaluate_cdf, dim=len(h), inputs=arrays + [out], device=device)
    return out.numpy()


def test_cdf_accuracy(device, rng):
    """1e-7 absolute (we reach ~1e-15) over random (h, k, rho), |rho| up to 0.999, far tails."""
    n = 20_000
    h = np.concatenate([rng.normal(0, 2, n), rng.uniform(-9, 9, n)])
    k = np.concatenate([rng.normal(0, 2, n), rng.uniform(-9, 9, n)])
    r = np.concatenate([rng.uniform(-0.999, 0.999, n),
                        rng.choice([-1, 1], n) * rng.uniform(0.9, 0.999, n)])
    got = warp_cdf(h, k, r, device)
    expected = reference.bvn_cdf(h, k, r)
    assert np.max(np.abs(got - expected)) < 1e-12
    # Spot checks against scipy's own integrator on a few points, incl. rho = +-0.999.
    for hi, ki, ri in [(0.3, -0.2, 0.5), (1.0, 2.0, -0.95), (-3.0, -3.0, 0.999), (2.5, -1.0, -0.999)]:
        mvn = multivariate_normal([0, 0], [[1, ri], [ri, 1]])
        assert abs(warp_cdf([hi], [ki], [ri], device)[0] - mvn.cdf([hi, ki])) < 1e-6


def test_cdf_limits(device):
    """Known closed forms: rho = 0 factorises; P(X<0, Y<0) = 1/4 + asin(rho) / (2 pi)."""
    r = np.array([0.0, 0.5, -0.7, 0.95, -0.999])
    got = warp_cdf(np.zeros(5), np.zeros(5), r, device)
    np.testing.assert_allclose(got, 0.25 + np.arcsin(r) / (2 * np.pi), atol=1e-14)
    got = warp_cdf([1.3], [-0.4], [0.0], device)[0]
    assert abs(got - reference.ndtr(1.3) * reference.ndtr(-0.4)) < 1e-15


def test_box_probabilities_match_quadrature(device, rng):
    """q over the paper's 63 inputs for random mixtures: sums to 1, matches quadrature, tails too."""
    model = random_cases.random_model(rng, 3, 3)
    inputs = Inputs.paper()
    q = model.box_probabilities(inputs, device).numpy().reshape((3,) + inputs.shape)
    expected = reference.box_probabilities(inputs, model.weights, model.mean, model.std, model.rho)
    np.testing.assert_allclose(q, expected, rtol=2e-6, atol=1e-12)
    np.testing.assert_allclose(q.sum(axis=(1, 2), dtype=np.float64), 1.0, atol=1e-6)


def test_box_probabilities_use_the_correlation(device):
    """With rho = +0.9 the mass sits on the diagonal boxes; with -0.9 on the anti-diagonal."""
    inputs = Inputs.paper()
    from warpfrs.models import PredictedModel
    q = {}
    for r in (0.9, -0.9):
        model = PredictedModel([[1.0]], [[[-1.0, 0.0]]], [[[1.5, 0.6]]], [[r]])
        q[r] = model.box_probabilities(inputs, device).numpy().reshape(inputs.shape)
    a_hi, b_hi = 6, 5   # ax = +1, ay = +1
    a_lo, b_lo = 2, 1   # ax = -3, ay = -1
    assert q[0.9][a_hi, b_hi] > 5 * q[-0.9][a_hi, b_hi]
    assert q[-0.9][a_hi, b_lo] > 5 * q[0.9][a_hi, b_lo]
    assert q[0.9][a_lo, b_lo] > 5 * q[-0.9][a_lo, b_lo]
