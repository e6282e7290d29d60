"""Input models: where the probabilities of the 63 accelerations come from.

An input model has `run(engine, p0, steps, kernel) -> (p, outside, stuck, q)`. Two kinds:

- `BoxModel`s give per step k the probability q_k(u) of each input box for the move from step k
  to k + 1 (`box_probabilities(inputs, device)`, (K, n_u) float32); the engine normalises them per
  state over the admissible inputs, so the model knows nothing of the grid. `PredictedModel` is
  the paper's: a mixture of bivariate normals per step, one component per maneuver, integrated
  over each box with the outermost boxes open (so each step's q sums to 1). Subclass `BoxModel`
  to plug in another source of per-step box probabilities.
- `MarkovModel` is Althoff's baseline: a joint chain over (state, input) with heuristic input
  transitions (see `warpfrs/kernels/markov.py`).
"""
from dataclasses import dataclass
from typing import Optional

import numpy as np

from warpfrs.errors import InputError
from warpfrs.grid import Inputs


def as_array(value, key: str, shape: tuple) -> np.ndarray:
    """A finite float64 array of exactly `shape` (None entries: any length), or InputError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{key}: expected numbers of shape {_shape_text(shape)}, got {value!r:.60}")
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise InputError(f"{key}: expected shape {_shape_text(shape)}, got {list(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{key}: contains NaN or infinity")
    return arr


def _shape_text(shape: tuple) -> str:
    return " x ".join("M" if s is None else str(s) for s in shape)


_GAUSS_LEGENDRE = {}  # device -> [nodes, weights] of the CDF's quadrature, on that device
_CORNERS = {}  # (device, shape) -> the corner-term scratch array, reused (and graph-safe)


def gauss_legendre(device: str) -> list:
    """The bivariate CDF's quadrature nodes and weights on `device`, allocated once per device (so
    CUDA graphs can replay them)."""
    from warpfrs.device import init_warp
    from warpfrs.kernels import bvn

    if device not in _GAUSS_LEGENDRE:
        wp = init_warp()
        _GAUSS_LEGENDRE[device] = [wp.array(v, dtype=wp.float64, device=device) for v in bvn.gauss_legendre_genz()]
    return _GAUSS_LEGENDRE[device]


def launch_box_probabilities(weights, mean, std, rho, inputs: Inputs, q) -> None:
    """Launch the box kernels: mixture arrays (Warp float64, (K, M), (K, M, 2), (K, M, 2), (K, M))
    to q (K, n_u) float32 on q's device."""
    from warpfrs.device import init_warp
    from warpfrs.kernels import bvn

    wp = init_warp()
    device = str(q.device)
    shape = (q.shape[0], q.shape[1], weights.shape[1], 4)
    if (device, shape) not in _CORNERS:
        _CORNERS[device, shape] = wp.zeros(shape, dtype=wp.float64, device=device)
    corners = _CORNERS[device, shape]
    wp.launch(bvn.box_corners, dim=shape, device=device, inputs=[
        mean, std, rho,
        wp.vec2d(inputs.ax.lo, inputs.ay.lo), wp.vec2d(inputs.ax.step, inputs.ay.step), inputs.ay.n, inputs.ax.n,
        *gauss_legendre(device), corners])
    wp.launch(bvn.box_probabilities, dim=q.shape, device=device, inputs=[weights, corners, q])


class BoxModel:
    """A model defined by per-step box probabilities q_k(u), shared by every state."""

    steps: int

    def box_probabilities(self, inputs: Inputs, device):
        raise TypeError(f"{type(self).__name__} must define box_probabilities(inputs, device)")

    def run(self, engine, p0: np.ndarray, steps: int, kernel: str):
        """Propagate p0 with the engine; q is reported as (K, n_u) NumPy."""
        q = self.box_probabilities(engine.inputs, engine.device)
        assert q.shape == (steps, engine.inputs.size), "one row of box probabilities per step"
        p, outside, stuck = engine.run(q, p0, kernel)
        return p, outside, stuck, q.numpy()


@dataclass(frozen=True, eq=False)
class PredictedModel(BoxModel):
    """Per step k and maneuver m: weight lambda (K, M), mean and std of (ax, ay) (K, M, 2) in
    m/s^2 (std a true standard deviation), correlation rho (K, M)."""

    weights: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    rho: np.ndarray

    def __post_init__(self):
        weights = as_array(self.weights, "model.weights", (None, None))
        steps, modes = weights.shape
        mean = as_array(self.mean, "model.mean", (steps, modes, 2))
        std = as_array(self.std, "model.std", (steps, modes, 2))
        rho = as_array(self.rho, "model.rho", (steps, modes))
        if np.any(weights < 0):
            raise InputError("model.weights: must not be negative")
        sums = weights.sum(axis=1)
        if np.any(np.abs(sums - 1) > 1e-6):
            k = int(np.argmax(np.abs(sums - 1)))
            raise InputError(f"model.weights: step {k} sums to {sums[k]:.9g}, not 1 (within 1e-6)")
        if np.any(std <= 0):
            raise InputError("model.std: must be > 0")
        if np.any(np.abs(rho) >= 1):
            raise InputError("model.rho: |rho| must be < 1")
        for name, arr in (("weights", weights), ("mean", mean), ("std", std), ("rho", rho)):
            object.__setattr__(self, name, arr)

    @classmethod
    def parse(cls, value: dict) -> "PredictedModel":
        """From a case file's `model` object (kind "predicted")."""
        keys = {"kind", "weights", "mean", "std", "rho"}
        missing = sorted(keys - set(value))
        if missing:
            raise InputError(f"model.{missing[0]}: missing")
        unknown = set(value) - keys
        if unknown:
            raise InputError(f"model: unknown key {sorted(unknown)[0]!r}")
        return cls(value["weights"], value["mean"], value["std"], value["rho"])

    @property
    def steps(self) -> int:
        return self.weights.shape[0]

    def box_probabilities(self, inputs: Inputs, device):
        """q (K, n_ax * n_ay) float32 on `device`: one Warp thread per (step, input)."""
        from warpfrs.device import init_warp

        wp = init_warp()
        q = wp.zeros((self.steps, inputs.size), dtype=wp.float32, device=device)
        arrays = [wp.array(getattr(self, name), dtype=wp.float64, device=device)
                  for name in ("weights", "mean", "std", "rho")]
        launch_box_probabilities(*arrays, inputs, q)
        return q


@dataclass(frozen=True, eq=False)
class MarkovModel:
    """Althoff et al. (2009): input persistence 1/((i - j)^2 + gamma) per input axis, free-driving
    priority per axis (None: all 1), starting from the input cell nearest to the measured
    acceleration `accel` = (ax, ay) in m/s^2 (clamped to the input grid)."""

    accel: tuple
    gamma: float = 0.2
    priority: Optional[dict] = None

    def __post_init__(self):
        accel = np.asarray(self.accel, dtype=float) if _numbers(self.accel) else None
        if accel is None or accel.shape != (2,) or not np.all(np.isfinite(accel)):
            raise InputError(f"model.accel: expected two finite numbers [ax, ay], got {self.accel!r}")
        object.__setattr__(self, "accel", tuple(accel))
        if not _numbers([self.gamma]) or not np.isfinite(self.gamma) or self.gamma <= 0:
            raise InputError(f"model.gamma: must be a positive number, got {self.gamma!r}")
        if self.priority is not None:
            if not isinstance(self.priority, dict) or set(self.priority) != {"ax", "ay"}:
                raise InputError("model.priority: expected null or an object with keys 'ax' and 'ay'")
            for axis in ("ax", "ay"):
                values = self.priority[axis]
                arr = np.asarray(values, dtype=float) if _numbers(values) else None
                key = f"model.priority.{axis}"
                if arr is None or arr.ndim != 1 or not np.all(np.isfinite(arr)):
                    raise InputError(f"{key}: expected a list of finite numbers")
                if np.any(arr < 0) or not np.any(arr > 0):
                    raise InputError(f"{key}: must be non-negative and not all zero")

    @classmethod
    def parse(cls, value: dict) -> "MarkovModel":
        """From a case file's `model` object (kind "markov")."""
        unknown = sorted(set(value) - {"kind", "gamma", "accel", "priority"})
        if unknown:
            raise InputError(f"model: unknown key {unknown[0]!r}")
        if "accel" not in value:
            raise InputError("model.accel: missing")
        return cls(accel=value["accel"], gamma=value.get("gamma", 0.2), priority=value.get("priority"))

    def priorities(self, inputs: Inputs) -> np.ndarray:
        """prio(u) = prio_ax(a) * prio_ay(b), flat (n_u,)."""
        if self.priority is None:
            return np.ones(inputs.size)
        for axis, n in (("ax", inputs.ax.n), ("ay", inputs.ay.n)):
            if len(self.priority[axis]) != n:
                raise InputError(f"model.priority.{axis}: has {len(self.priority[axis])} values, "
                                 f"the input axis has {n}")
        return np.outer(self.priority["ax"], self.priority["ay"]).ravel()

    def initial_input(self, inputs: Inputs) -> int:
        """Flat index of the input cell nearest to the measured acceleration."""
        a = int(np.clip(np.floor((self.accel[0] - inputs.ax.lo) / inputs.ax.step + 0.5), 0, inputs.ax.n - 1))
        b = int(np.clip(np.floor((self.accel[1] - inputs.ay.lo) / inputs.ay.step + 0.5), 0, inputs.ay.n - 1))
        return a * inputs.ay.n + b

    def run(self, engine, p0: np.ndarray, steps: int, kernel: str):
        if kernel != "scatter":
            raise InputError(f"kernel: the markov model runs with the scatter kernel only, not {kernel!r}")
        return engine.run_markov(p0, self.initial_input(engine.inputs), self.priorities(engine.inputs),
                                 self.gamma, steps)


def _numbers(value) -> bool:
    return isinstance(value, (list, tuple, np.ndarray)) and all(
        isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in value)
