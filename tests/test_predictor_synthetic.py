"""A tiny synthetic-sample maker in the layout of samples.npz (docs/data.md), and its own contract test.

Vehicles drive at 20-35 m/s with a constant jerk along x; "left" / "right" samples are in a smooth
4-s, 3.75-m lane change under way around t, "keep" samples weave by a few centimetres. Positions,
velocities and accelerations are exact derivatives of each other (road frame, relative to t).
"""
import numpy as np

from predictor.constants import DT, GRID_COLS, GRID_ROWS, HISTORY, HORIZON, STEP
from predictor.models.inputs import ARRAYS

LANE = 3.75  # m


def _lane_change(t, t0, duration, side):
    """Smoothstep lateral offset side * LANE * S((t - t0) / duration) and its two derivatives."""
    u = np.clip((t - t0) / duration, 0.0, 1.0)
    inside = (t > t0) & (t < t0 + duration)
    y = side * LANE * (3 * u**2 - 2 * u**3)
    vy = np.where(inside, side * LANE * (6 * u - 6 * u**2) / duration, 0.0)
    ay = np.where(inside, side * LANE * (6 - 12 * u) / duration**2, 0.0)
    return y, vy, ay


def make_samples(n: int, seed: int = 0, nbr_rate: float = 0.15) -> dict:
    """n samples as a dict of arrays named as in samples.npz."""
    rng = np.random.default_rng(seed)
    th = (np.arange(HISTORY) - (HISTORY - 1)) * STEP  # (T,) -2.0 .. 0
    tf = (np.arange(HORIZON) + 1) * DT  # (K,) 0.4 .. 2.0
    t = np.concatenate([th, tf])[None]  # (1, T + K)
    label = rng.integers(0, 3, n)
    v0, a0, jerk = rng.uniform(20, 35, (n, 1)), rng.normal(0, 0.6, (n, 1)), rng.normal(0, 0.3, (n, 1))
    x, vx, ax = v0 * t + a0 * t**2 / 2 + jerk * t**3 / 6, v0 + a0 * t + jerk * t**2 / 2, a0 + jerk * t
    side = np.where(label == 1, 1.0, np.where(label == 2, -1.0, 0.0))[:, None]
    t0 = rng.uniform(-2.5, 0.5, (n, 1))
    y, vy, ay = _lane_change(t, t0, 4.0, side)
    amp, w, phase = rng.uniform(0, 0.1, (n, 1)), rng.uniform(0.3, 1.0, (n, 1)), rng.uniform(0, 6.3, (n, 1))
    wave = w * t + phase
    y, vy, ay = y + amp * np.sin(wave), vy + amp * w * np.cos(wave), ay - amp * w**2 * np.sin(wave)
    y0 = y[:, HISTORY - 1:HISTORY]
    pos = np.stack([x, y - y0], -1)  # (n, T + K, 2) relative to t
    vel, acc = np.stack([vx, vy], -1), np.stack([ax, ay], -1)
    mask = rng.random((n, GRID_ROWS, GRID_COLS)) < nbr_rate
    cell_x = (np.arange(GRID_ROWS) - GRID_ROWS // 2) * 4.6  # m, cell centres along x
    lane_y = np.array([LANE, 0.0, -LANE])  # left, own, right
    dv = rng.normal(0, 2, (n, GRID_ROWS, GRID_COLS, 1))
    jitter = rng.uniform(-2, 2, (n, GRID_ROWS, GRID_COLS, 1))
    nx = cell_x[None, :, None, None] + jitter + (v0[:, :, None, None] + dv) * th
    ny = np.broadcast_to(lane_y[None, None, :, None], nx.shape) + rng.normal(0, 0.2, (n, GRID_ROWS, GRID_COLS, 1))
    nbrs = np.where(mask[..., None, None], np.stack([nx, ny], -1), 0.0)
    lane_dev = np.clip((y0[:, 0] % LANE - LANE / 2) / (LANE / 2), -1, 1)
    arrays = {"hist": pos[:, :HISTORY], "fut": pos[:, HISTORY:], "vel": vel[:, :HISTORY],
              "acc": acc[:, :HISTORY], "nbrs": nbrs, "nbrs_mask": mask,
              "can_left": (label == 1) | (rng.random(n) < 0.6), "can_right": (label == 2) | (rng.random(n) < 0.6),
              "lane_dev": lane_dev, "label": label}
    out = {ARRAYS[k]: (v.astype(np.float32) if v.dtype.kind == "f" else v) for k, v in arrays.items()}
    out.update(vehicle_id=np.arange(n), recording=np.zeros(n, np.int64), frame=np.zeros(n, np.int64))
    return out


def test_synthetic_samples_are_consistent():
    s = make_samples(64)
    hist, fut, vel = s[ARRAYS["hist"]], s[ARRAYS["fut"]], s[ARRAYS["vel"]]
    assert hist.shape == (64, HISTORY, 2) and fut.shape == (64, HORIZON, 2)
    np.testing.assert_allclose(hist[:, -1], 0.0, atol=1e-6)
    # finite differences of positions match the velocities to the trapezoid's accuracy
    mid = (vel[:, 1:] + vel[:, :-1]) / 2 * STEP
    np.testing.assert_allclose(np.diff(hist, axis=1), mid, atol=0.02)
    lat_end = fut[:, -1, 1]
    assert (lat_end[s["label"] == 1] > 0.3).all() and (lat_end[s["label"] == 2] < -0.3).all()
