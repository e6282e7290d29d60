"""Bivariate normal probabilities in Warp: the CDF and the box integrals of the input model.

The CDF follows Genz's method (Drezner and Wesolowsky's integral over the correlation, evaluated
with Gauss-Legendre rules of 6, 12 or 20 points as |rho| grows past 0.3 and 0.75; for |rho| >=
0.925 the singular part is taken out analytically, as in Genz's "Numerical computation of
rectangular bivariate and trivariate normal and t probabilities", 2004). Everything here is
float64: the box probabilities must be right to 1e-7 absolute, even for |rho| close to 1 and far
tails. Box probabilities take two launches: one CDF per thread for each (step, input, maneuver,
corner), then one thread per (step, input) sums them (a thread per box looping over maneuvers and
corners is latency-bound on a GPU; this spreads it: benchmarks/RESULTS.md).
The module holds only these small kernels so that it compiles fast.
"""
import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})

TWO_PI = wp.constant(wp.float64(6.283185307179586))
SQRT_TWO_PI = wp.constant(wp.float64(2.5066282746310002))
INV_SQRT2 = wp.constant(wp.float64(0.7071067811865476))
# Standardised limits beyond this are taken as infinite (Phi(-40) underflows to 0 in float64).
FAR = wp.constant(wp.float64(40.0))


GENZ_POINTS = (6, 12, 20)  # the rules' points, for |rho| < 0.3, < 0.75, and beyond


def gauss_legendre_genz() -> tuple:
    """The positive halves of the 6-, 12- and 20-point Gauss-Legendre rules on [-1, 1], one after
    another: (nodes, weights), (3 + 6 + 10,); `bvn_upper` picks one rule by |rho|."""
    halves = [np.polynomial.legendre.leggauss(n) for n in GENZ_POINTS]
    return tuple(np.concatenate([part[i][len(part[i]) // 2:] for part in halves]) for i in range(2))


@wp.func
def genz_rule(r: wp.float64):
    """(first node, nodes) of the half rule `gauss_legendre_genz` holds for correlation r: fewer
    points where the integrand over the correlation is smooth (Genz's choice, accurate to ~1e-15)."""
    if wp.abs(r) < wp.float64(0.3):
        return 0, 3
    if wp.abs(r) < wp.float64(0.75):
        return 3, 6
    return 9, 10


@wp.func
def normal_cdf(x: wp.float64) -> wp.float64:
    """Standard normal CDF."""
    return wp.float64(0.5) * wp.erfc(-x * INV_SQRT2)


@wp.func
def bvn_upper(h: wp.float64, k: wp.float64, r: wp.float64,
              gl_x: wp.array(dtype=wp.float64), gl_w: wp.array(dtype=wp.float64)) -> wp.float64:
    """P(X > h, Y > k) for a standard bivariate normal with correlation r, |r| <= 1."""
    one = wp.float64(1.0)
    half = wp.float64(0.5)
    hk = h * k
    if wp.abs(r) < wp.float64(0.925):
        # Drezner-Wesolowsky: integrate the density's derivative in r over [0, asin(r)].
        hs = (h * h + k * k) * half
        asr = wp.asin(r) * half
        total = wp.float64(0.0)
        first, nodes = genz_rule(r)
        for i in range(first, first + nodes):
            for sign in range(2):
                sn = wp.sin(asr * (one + (wp.float64(2 * sign) - one) * gl_x[i]))
                total += gl_w[i] * wp.exp((sn * hk - hs) / (one - sn * sn))
        return total * asr / TWO_PI + normal_cdf(-h) * normal_cdf(-k)
    # |r| >= 0.925: subtract the singular part in closed form, integrate the smooth rest.
    kk = k
    if r < wp.float64(0.0):
        kk = -k
        hk = -hk
    bvn = wp.float64(0.0)
    if wp.abs(r) < one:
        a2 = (one - r) * (one + r)
        a = wp.sqrt(a2)
        bs = (h - kk) * (h - kk)
        c = (wp.float64(4.0) - hk) / wp.float64(8.0)
        d = (wp.float64(12.0) - hk) / wp.float64(80.0)
        e = -(bs / a2 + hk) * half
        if e > wp.float64(-100.0):
            bvn = a * wp.exp(e) * (one - c * (bs - a2) * (one - d * bs) / wp.float64(3.0) + c * d * a2 * a2)
        if hk > wp.float64(-100.0):
            b = wp.sqrt(bs)
            bvn -= wp.exp(-hk * half) * SQRT_TWO_PI * normal_cdf(-b / a) * b * (
                one - c * bs * (one - d * bs) / wp.float64(3.0))
        a = a * half
        total = wp.float64(0.0)
        first, nodes = genz_rule(r)  # |rho| >= 0.925: the 20-point rule
        for i in range(first, first + nodes):
            for sign in range(2):
                xs = a * (one + (wp.float64(2 * sign) - one) * gl_x[i])
                xs = xs * xs
                e2 = -(bs / xs + hk) * half
                if e2 > wp.float64(-100.0):
                    rs = wp.sqrt(one - xs)
                    sp = one + c * xs * (one + wp.float64(5.0) * d * xs)
                    ep = wp.exp(-(hk * half) * xs / ((one + rs) * (one + rs))) / rs
                    total += gl_w[i] * wp.exp(e2) * (sp - ep)
        bvn = (a * total - bvn) / TWO_PI
    if r > wp.float64(0.0):
        bvn += normal_cdf(-wp.max(h, kk))
    elif h >= kk:
        bvn = -bvn
    else:
        lower = wp.float64(0.0)
        if h < wp.float64(0.0):
            lower = normal_cdf(kk) - normal_cdf(h)
        else:
            lower = normal_cdf(-h) - normal_cdf(-kk)
        bvn = lower - bvn
    return wp.clamp(bvn, wp.float64(0.0), one)


@wp.func
def bvn_cdf(h: wp.float64, k: wp.float64, r: wp.float64,
            gl_x: wp.array(dtype=wp.float64), gl_w: wp.array(dtype=wp.float64)) -> wp.float64:
    """P(X < h, Y < k) for a standard bivariate normal with correlation r."""
    return bvn_upper(-h, -k, r, gl_x, gl_w)


@wp.func
def standardise(edge: wp.float64, mu: wp.float64, sigma: wp.float64, open_edge: int) -> wp.float64:
    """(edge - mu) / sigma clipped to [-FAR, FAR]; an open edge is +-FAR (open_edge = -1 / +1)."""
    if open_edge != 0:
        return wp.float64(open_edge) * FAR
    return wp.clamp((edge - mu) / sigma, -FAR, FAR)


@wp.func
def tail_side(lo: wp.float64, hi: wp.float64) -> wp.float64:
    """+1 when the interval [lo, hi] (standardised) lies mostly above the mean, else -1."""
    if lo + hi > wp.float64(0.0):
        return wp.float64(1.0)
    return wp.float64(-1.0)


@wp.func
def box_corner(x0: wp.float64, x1: wp.float64, y0: wp.float64, y1: wp.float64, r: wp.float64, c: int,
               gl_x: wp.array(dtype=wp.float64), gl_w: wp.array(dtype=wp.float64)) -> wp.float64:
    """Signed corner term c (0..3) of P(x0 < X < x1, y0 < Y < y1), standardised; the four sum to
    the box's mass, with relative accuracy in the tails.

    Each axis is written with the orthant on the side away from the mean (P(X > x0) - P(X > x1)
    above it, P(X < x1) - P(X < x0) below), so a far box is a difference of small numbers rather
    than of numbers near 1. The per-state normalisation divides by such sums, so this matters.
    """
    sx = tail_side(x0, x1)
    sy = tail_side(y0, y1)
    near_x = x0
    far_x = x1
    if sx < wp.float64(0.0):
        near_x = x1
        far_x = x0
    near_y = y0
    far_y = y1
    if sy < wp.float64(0.0):
        near_y = y1
        far_y = y0
    h = near_x
    sign = wp.float64(1.0)
    if c & 1:
        h = far_x
        sign = -sign
    k = near_y
    if c & 2:
        k = far_y
        sign = -sign
    return sign * bvn_upper(sx * h, sy * k, sx * sy * r, gl_x, gl_w)


@wp.func
def input_corner(mean: wp.vec2d, std: wp.vec2d, rho: wp.float64, a_lo: wp.vec2d, a_step: wp.vec2d, n_ax: int,
                 n_ay: int, u: int, c: int, gl_x: wp.array(dtype=wp.float64),
                 gl_w: wp.array(dtype=wp.float64)) -> wp.float64:
    """Corner term c of input u's box (outermost boxes open) under one normal (mean, std, rho)."""
    a = u / n_ay
    b = u - a * n_ay
    half = wp.float64(0.5)
    c1 = a_lo[0] + a_step[0] * wp.float64(a)
    c2 = a_lo[1] + a_step[1] * wp.float64(b)
    x0 = standardise(c1 - half * a_step[0], mean[0], std[0], wp.where(a == 0, -1, 0))
    x1 = standardise(c1 + half * a_step[0], mean[0], std[0], wp.where(a == n_ax - 1, 1, 0))
    y0 = standardise(c2 - half * a_step[1], mean[1], std[1], wp.where(b == 0, -1, 0))
    y1 = standardise(c2 + half * a_step[1], mean[1], std[1], wp.where(b == n_ay - 1, 1, 0))
    return box_corner(x0, x1, y0, y1, rho, c, gl_x, gl_w)


@wp.kernel
def box_corners(mean: wp.array3d(dtype=wp.float64),      # (K, M, 2) m/s^2
                std: wp.array3d(dtype=wp.float64),       # (K, M, 2) m/s^2
                rho: wp.array2d(dtype=wp.float64),       # (K, M)
                a_lo: wp.vec2d, a_step: wp.vec2d, n_ay: int, n_ax: int,
                gl_x: wp.array(dtype=wp.float64), gl_w: wp.array(dtype=wp.float64),
                corners: wp.array4d(dtype=wp.float64)):  # (K, n_u, M, 4) out
    """One CDF evaluation per thread: corner c of input u's box under maneuver m at step k."""
    k, u, m, c = wp.tid()
    corners[k, u, m, c] = input_corner(wp.vec2d(mean[k, m, 0], mean[k, m, 1]), wp.vec2d(std[k, m, 0], std[k, m, 1]),
                                       rho[k, m], a_lo, a_step, n_ax, n_ay, u, c, gl_x, gl_w)


@wp.kernel
def box_probabilities(weights: wp.array2d(dtype=wp.float64),   # (K, M) maneuver probabilities
                      corners: wp.array4d(dtype=wp.float64),   # (K, n_u, M, 4) from box_corners
                      q: wp.array2d(dtype=wp.float32)):        # (K, n_u) out
    """q[k, u] = sum over maneuvers of weight * box mass; one thread per (step, input)."""
    k, u = wp.tid()
    total = wp.float64(0.0)
    for m in range(weights.shape[1]):
        box = corners[k, u, m, 0] + corners[k, u, m, 1] + corners[k, u, m, 2] + corners[k, u, m, 3]
        total += weights[k, m] * wp.max(box, wp.float64(0.0))
    q[k, u] = wp.float32(total)


@wp.kernel
def evaluate_cdf(h: wp.array(dtype=wp.float64), k: wp.array(dtype=wp.float64),
                 r: wp.array(dtype=wp.float64),
                 gl_x: wp.array(dtype=wp.float64), gl_w: wp.array(dtype=wp.float64),
                 out: wp.array(dtype=wp.float64)):
    """out[i] = P(X < h[i], Y < k[i]; r[i]): exposes the CDF for accuracy checks."""
    i = wp.tid()
    out[i] = bvn_cdf(h[i], k[i], r[i], gl_x, gl_w)
