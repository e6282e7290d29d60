"""A float64 NumPy reference of the engine (docs/engine.md), written independently of the kernels.

It defines "correct" for the tests: slow, vectorised over states, one input at a time.
"""
import numpy as np
from scipy.integrate import quad
from scipy.special import ndtr, owens_t

SNAP = 1e-4  # split mapping: fractional indices this close to a whole number land on it


def bvn_cdf(h, k, r):
    """P(X < h, Y < k) of a standard bivariate normal with correlation r, via Owen's T."""
    h, k, r = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (h, k, r)))
    s = np.sqrt((1 - r) * (1 + r))
    with np.errstate(divide="ignore", invalid="ignore"):
        a_h = np.where(h == 0, np.copysign(np.inf, k - r * h), (k - r * h) / (h * s))
        a_k = np.where(k == 0, np.copysign(np.inf, h - r * k), (h - r * k) / (k * s))
    t_h = np.where(np.isinf(a_h), np.copysign(0.25, a_h) * (h == 0), owens_t(h, a_h))
    t_k = np.where(np.isinf(a_k), np.copysign(0.25, a_k) * (k == 0), owens_t(k, a_k))
    both = (h * k < 0) | ((h * k == 0) & (h + k < 0))
    return 0.5 * (ndtr(h) + ndtr(k)) - t_h - t_k - 0.5 * both


def box_mass(x0, x1, y0, y1, r) -> float:
    """P(x0 < X < x1, y0 < Y < y1) for a standard bivariate normal, by adaptive quadrature over x
    of phi(x) P(y0 < Y < y1 | x); each factor is computed on its tail side, so the result keeps
    its relative accuracy far in the tails (where differences of CDFs near 1 would not)."""
    s = np.sqrt((1 - r) * (1 + r))

    def integrand(x):
        lo, hi = (y0 - r * x) / s, (y1 - r * x) / s
        band = ndtr(-lo) - ndtr(-hi) if lo > 0 else ndtr(hi) - ndtr(lo)
        return np.exp(-x * x / 2) / np.sqrt(2 * np.pi) * band

    a, b = max(x0, -40.0), min(x1, 40.0)
    if a >= b:
        return 0.0
    centre = np.clip(np.clip((y0 + y1) / 2, -40, 40) / r if r != 0 else 0.0, a, b)
    points = sorted({float(np.clip(0.0, a, b)), float(centre)} - {a, b})
    value, _ = quad(integrand, a, b, epsabs=0.0, epsrel=1e-11, limit=400, points=points or None)
    return value


def box_probabilities(inputs, weights, mean, std, rho) -> np.ndarray:
    """q (K, n_ax, n_ay): mixture mass per input box, outermost boxes open."""
    lo_a, hi_a = inputs.edges(inputs.ax)
    lo_b, hi_b = inputs.edges(inputs.ay)
    K, M = weights.shape
    q = np.zeros((K,) + inputs.shape)
    for k in range(K):
        for m in range(M):
            (m1, m2), (s1, s2), r = mean[k, m], std[k, m], rho[k, m]
            for a in range(inputs.ax.n):
                for b in range(inputs.ay.n):
                    q[k, a, b] += weights[k, m] * box_mass((lo_a[a] - m1) / s1, (hi_a[a] - m1) / s1,
                                                           (lo_b[b] - m2) / s2, (hi_b[b] - m2) / s2, r)
    return q


def _admissible(grid, constraints, dt, vx, vy, ax, ay):
    vx2, vy2 = vx + ax * dt, vy + ay * dt
    ok = ((vx2 >= grid.vx.lo - grid.vx.step / 2) & (vx2 <= grid.vx.hi + grid.vx.step / 2)
          & (vy2 >= grid.vy.lo - grid.vy.step / 2) & (vy2 <= grid.vy.hi + grid.vy.step / 2))
    c = constraints
    if c.forward:
        ok &= vx2 > 0
    if c.acceleration:
        ok &= ~((vx > c.v_switch) & (ax > c.a_max * c.v_switch / np.maximum(vx, 1e-300)))
        ok &= np.hypot(ax, ay) <= c.a_max
    if c.heading:
        ok &= np.abs(vy2) <= vx2 * np.tan(c.heading_max)
    return ok


def _targets(axis, value, mapping, velocity):
    """Per axis: list of (index array, weight array); indices out of range mean 'outside'."""
    f = (value - axis.lo) / axis.step
    if mapping == "nearest":
        parts = [(np.floor(f + 0.5).astype(int), np.ones_like(f))]
    else:
        f = np.where(np.abs(f - np.round(f)) < SNAP, np.round(f), f)
        j = np.floor(f).astype(int)
        parts = [(j, 1.0 - (f - j)), (j + 1, f - j)]
    if velocity:
        parts = [(np.clip(j, 0, axis.n - 1), w) for j, w in parts]
    return parts


def states(grid):
    """Cell centres of every state, each (N,), flat order x slowest."""
    mesh = np.meshgrid(*(a.centres for a in grid.axes), indexing="ij")
    return [m.ravel() for m in mesh]


def _accelerations(inputs):
    return [(a, b) for a in inputs.ax.centres for b in inputs.ay.centres]


def _admissibility(grid, inputs, constraints, dt):
    """(U, N) boolean: input u admissible in state i."""
    _, _, vx, vy = states(grid)
    return np.stack([_admissible(grid, constraints, dt, vx, vy, a, b) for a, b in _accelerations(inputs)])


def admissible_mass(grid, inputs, constraints, dt, q_k):
    """Z (N,): total box probability of the inputs admissible in each state."""
    return (_admissibility(grid, inputs, constraints, dt) * q_k.ravel()[:, None]).sum(axis=0)


def step(grid, inputs, constraints, dt, mapping, p, q_k, drift=(0.0, 0.0)):
    """One move of the predicted model in a grid frame moving at `drift` (m/s). Returns
    (p_next (N,), outside_share, stuck_mass)."""
    x, y, vx, vy = states(grid)
    accel = _accelerations(inputs)
    qf = q_k.ravel()
    adm = _admissibility(grid, inputs, constraints, dt)
    z = admissible_mass(grid, inputs, constraints, dt, q_k)
    p_next = np.zeros_like(p)
    outside = 0.0
    frozen = z <= 0
    p_next[frozen] += p[frozen]
    stuck = p[frozen].sum()
    nx, ny, nvx, nvy = grid.shape
    for u, (a, b) in enumerate(accel):
        share = np.where(adm[u] & ~frozen, p * qf[u] / np.where(frozen, 1.0, z), 0.0)
        vx2, vy2 = vx + a * dt, vy + b * dt
        px = _targets(grid.x, x + ((vx + vx2) / 2 - drift[0]) * dt, mapping, False)
        py = _targets(grid.y, y + ((vy + vy2) / 2 - drift[1]) * dt, mapping, False)
        pa = _targets(grid.vx, vx2, mapping, True)
        pb = _targets(grid.vy, vy2, mapping, True)
        for jx, wx in px:
            for jy, wy in py:
                for ja, wa in pa:
                    for jb, wb in pb:
                        mass = share * wx * wy * wa * wb
                        inside = (jx >= 0) & (jx < nx) & (jy >= 0) & (jy < ny)
                        outside += mass[~inside].sum()
                        flat = ((jx * ny + jy) * nvx + ja) * nvy + jb
                        np.add.at(p_next, flat[inside], mass[inside])
    return p_next, outside, stuck


def overlapping(grid, ego_xy, half) -> np.ndarray:
    """(N,) bool: the states whose cell centre overlaps the ego at ego_xy (m), half = the summed
    half extents (m) along x and y."""
    x, y, _, _ = states(grid)
    return (np.abs(x - ego_xy[0]) < half[0]) & (np.abs(y - ego_xy[1]) < half[1])


def propagate(grid, inputs, constraints, dt, mapping, p0, q, absorb=None, drift=(0.0, 0.0)):
    """p (K+1, N), cumulative outside (K+1,), stuck (K+1,) and cumulative hit (K+1,) for box
    probabilities q (K, n_ax, n_ay). absorb: None (the product mode) or (ego positions (K, 2),
    half extents (2,)) for the first-hit mode: after each move the overlapping mass moves to hit
    (the ego positions as the grid frame sees them); drift: the grid frame's velocity (m/s)."""
    K = q.shape[0]
    p = np.zeros((K + 1, grid.size))
    p[0] = p0.ravel()
    outside, stuck, hit = np.zeros(K + 1), np.zeros(K + 1), np.zeros(K + 1)
    for k in range(K):
        p[k + 1], out, stuck[k + 1] = step(grid, inputs, constraints, dt, mapping, p[k], q[k], drift)
        outside[k + 1] = outside[k] + out
        hit[k + 1] = hit[k]
        if absorb is not None:
            mask = overlapping(grid, absorb[0][k], absorb[1])
            hit[k + 1] += p[k + 1][mask].sum()
            p[k + 1][mask] = 0.0
    return p, outside, stuck, hit


def collision(grid, p, vehicle, ego, ego_positions):
    """P_k (K,) and P_col of the product rule (docs/engine.md, "Collision"), on cell centres."""
    x, y, _, _ = states(grid)
    pk = np.array([p[k + 1][(np.abs(x - ex) < (vehicle.length + ego.length) / 2)
                            & (np.abs(y - ey) < (vehicle.width + ego.width) / 2)].sum()
                   for k, (ex, ey) in enumerate(ego_positions)])
    return pk, 1 - np.prod(1 - pk)


def discontinuity_margin(grid, inputs, constraints, dt, mapping, p):
    """Smallest distance (index units or m/s) of any transfer from a state with mass to a point
    where the result jumps (nearest rounding, the split mapping's snap, admissibility bounds).
    Tests redraw a random case whose margin is below float32 rounding, where float32 and float64 may fairly disagree."""
    x, y, vx, vy = states(grid)
    live = p > 0
    vx, vy, x, y = vx[live], vy[live], x[live], y[live]
    margins = [np.inf]
    c = constraints
    for a in inputs.ax.centres:
        for b in inputs.ay.centres:
            vx2, vy2 = vx + a * dt, vy + b * dt
            for axis, v in ((grid.vx, vx2), (grid.vy, vy2)):
                margins.append(np.min(np.abs(np.abs(v - (axis.lo + axis.hi) / 2)
                                             - ((axis.hi - axis.lo) / 2 + axis.step / 2)) / axis.step))
            for axis, v in ((grid.x, x + (vx + vx2) * dt / 2), (grid.y, y + (vy + vy2) * dt / 2),
                            (grid.vx, vx2), (grid.vy, vy2)):
                f = (v - axis.lo) / axis.step
                if mapping == "nearest":
                    margins.append(np.min(np.abs(f - np.floor(f) - 0.5)))
                else:
                    margins.append(np.min(np.abs(np.abs(f - np.round(f)) - SNAP)))
            if c.forward:
                margins.append(np.min(np.abs(vx2)))
            if c.acceleration:
                margins.append(np.min(np.abs(vx * a - c.a_max * c.v_switch)))
                margins.append(abs(np.hypot(a, b) - c.a_max))
            if c.heading:
                margins.append(np.min(np.abs(np.abs(vy2) - vx2 * np.tan(c.heading_max))))
    return float(min(np.min(m) for m in margins))


def markov_propagate(grid, inputs, constraints, dt, mapping, p0, u0, prio, gamma, steps, absorb=None,
                     drift=(0.0, 0.0)):
    """The Markov baseline as a float64 joint chain p (N, U). Returns (state marginal (K+1, N),
    cumulative outside (K+1,), stuck (K+1,), input marginal after mixing (K, U), cumulative hit
    (K+1,)); absorb and drift as in `propagate`."""
    n_ay = inputs.ay.n
    U = inputs.size
    a_idx, b_idx = np.arange(U) // n_ay, np.arange(U) % n_ay
    # kernel[u', u] = 1 / (((a' - a)^2 + gamma) ((b' - b)^2 + gamma))
    kernel = 1.0 / (((a_idx[:, None] - a_idx[None, :]) ** 2 + gamma) * ((b_idx[:, None] - b_idx[None, :]) ** 2 + gamma))
    adm = _admissibility(grid, inputs, constraints, dt).T  # (N, U)
    joint = np.zeros((grid.size, U))
    joint[:, u0] = p0.ravel()
    marg = [joint.sum(axis=1)]
    outside, stuck, hit = np.zeros(steps + 1), np.zeros(steps + 1), np.zeros(steps + 1)
    q = np.zeros((steps, U))
    for k in range(steps):
        mixed = np.empty_like(joint)
        for i in range(grid.size):
            gamma_i = adm[i][:, None] * prio[:, None] * kernel          # (U', U), unnormalised
            col = gamma_i.sum(axis=0)
            if col[0] <= 0:
                mixed[i] = joint[i]                                     # nothing admissible: stays
            else:
                mixed[i] = (gamma_i / col[None, :]) @ joint[i]
        q[k] = mixed.sum(axis=0)
        nxt = np.zeros_like(joint)
        frozen = np.array([not np.any(adm[i] & (prio > 0)) for i in range(grid.size)])
        nxt[frozen] = mixed[frozen]
        stuck[k + 1] = mixed[frozen].sum()
        out = 0.0
        for u in range(U):
            one_hot = np.zeros(inputs.shape)
            one_hot.ravel()[u] = 1.0
            moved, leaked, _ = step(grid, inputs, constraints, dt, mapping, np.where(frozen, 0.0, mixed[:, u]),
                                    one_hot, drift)
            # `step` renormalises over admissible inputs; with a one-hot q that is exactly the move
            # under u for states where u is admissible, and mixing gave the others no mass on u.
            nxt[:, u] += moved
            out += leaked
        outside[k + 1] = outside[k] + out
        hit[k + 1] = hit[k]
        if absorb is not None:
            mask = overlapping(grid, absorb[0][k], absorb[1])
            hit[k + 1] += nxt[mask].sum()
            nxt[mask] = 0.0
        joint = nxt
        marg.append(joint.sum(axis=1))
    return np.array(marg), outside, stuck, q, hit
