"""Box models: per step one probability q_k(u) per input box, the same in every state.

A `BoxModel` gives per step k the probability q_k(u) of each input box for the move from step k
to k + 1 (`box_probabilities(inputs, device)`, (K, n_u) float32); the engine normalises them per
state over the admissible inputs, so the model knows nothing of the grid. `PredictedModel` is the
paper's: a mixture of bivariate normals per step, one component per maneuver, integrated over
each box with the outermost boxes open (so each step's q sums to 1). Subclass `BoxModel` to plug
in another source of per-step box probabilities.
"""
from dataclasses import dataclass

import numpy as np

from warpfrs.errors import InputError
from warpfrs.grid import Inputs
from warpfrs.values import numbers


class BoxIntegrals:
    """The box kernels with their own buffers: mixtures (K, M) per call -> q (K, n_u) float32.

    One CDF per thread for each (step, input, maneuver, corner) into a scratch array, then one
    thread per (step, input) sums them (`kernels/bvn.py`). Every buffer belongs to this object, so
    objects on different threads never share one, and a CUDA graph may replay its launches."""

    def __init__(self, inputs: Inputs, steps: int, modes: int, device: str):
        from warpfrs.device import init_warp
        from warpfrs.kernels import bvn

        self.wp, self.bvn, self.inputs, self.device = init_warp(), bvn, inputs, device
        wp = self.wp
        self.nodes = [wp.array(v, dtype=wp.float64, device=device) for v in bvn.gauss_legendre_genz()]
        self.corners = wp.zeros((steps, inputs.size, modes, 4), dtype=wp.float64, device=device)

    def launch(self, weights, mean, std, rho, q) -> None:
        """Mixture arrays (Warp float64, (K, M), (K, M, 2), (K, M, 2), (K, M)) -> q (K, n_u)."""
        wp, bvn, inputs = self.wp, self.bvn, self.inputs
        wp.launch(bvn.box_corners, dim=self.corners.shape, device=self.device, inputs=[
            mean, std, rho,
            wp.vec2d(inputs.ax.lo, inputs.ay.lo), wp.vec2d(inputs.ax.step, inputs.ay.step), inputs.ay.n, inputs.ax.n,
            *self.nodes, self.corners])
        wp.launch(bvn.box_probabilities, dim=q.shape, device=self.device, inputs=[weights, self.corners, q])


class BoxModel:
    """A model defined by per-step box probabilities q_k(u), shared by every state."""

    steps: int

    def box_probabilities(self, inputs: Inputs, device):
        raise TypeError(f"{type(self).__name__} must define box_probabilities(inputs, device)")

    def run(self, engine, p0: np.ndarray, steps: int, kernel: str, absorb=None):
        """Propagate p0 with the engine (absorb: `Engine.absorber`, None for the product mode).

        Returns (p, outside, stuck, q, hit), q reported as (K, n_u) NumPy."""
        q = self.box_probabilities(engine.inputs, engine.device)
        assert q.shape == (steps, engine.inputs.size), "one row of box probabilities per step"
        p, outside, stuck, hit = engine.run(q, p0, kernel, absorb)
        return p, outside, stuck, q.numpy(), hit


@dataclass(frozen=True, eq=False)
class PredictedModel(BoxModel):
    """Per step k and maneuver m: weight lambda (K, M), mean and std of (ax, ay) (K, M, 2) in
    m/s^2 (std a true standard deviation), correlation rho (K, M)."""

    weights: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    rho: np.ndarray

    def __post_init__(self):
        for name, arr in zip(("weights", "mean", "std", "rho"),
                             checked_mixture(self.weights, self.mean, self.std, self.rho, "model", 0)):
            object.__setattr__(self, name, arr)

    @classmethod
    def many(cls, weights, mean, std, rho) -> list:
        """The models of B vehicles from stacked arrays (B, K, M), (B, K, M, 2) twice and (B, K, M),
        checked at once (a batch of predictions, one vehicle a row)."""
        arrays = checked_mixture(weights, mean, std, rho, "models", 1)
        out = []
        for b in range(len(arrays[0])):
            model = object.__new__(cls)  # (checked above: the rows need no check of their own)
            for name, arr in zip(("weights", "mean", "std", "rho"), arrays):
                object.__setattr__(model, name, arr[b])
            out.append(model)
        return out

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
        BoxIntegrals(inputs, self.steps, self.weights.shape[1], device).launch(*arrays, q)
        return q


def checked_mixture(weights, mean, std, rho, key: str, batch: int) -> tuple:
    """(weights, mean, std, rho) as float64 arrays with `batch` (0 or 1) leading vehicle axes,
    weights (..., K, M) >= 0 summing to 1 per step (within 1e-6), mean and std (..., K, M, 2),
    std > 0, rho (..., K, M) with |rho| < 1; or InputError under `key`."""
    lead = (None,) * batch
    weights = numbers(weights, f"{key}.weights", lead + (None, None))
    mean = numbers(mean, f"{key}.mean", weights.shape + (2,))
    std = numbers(std, f"{key}.std", weights.shape + (2,))
    rho = numbers(rho, f"{key}.rho", weights.shape)
    if np.any(weights < 0):
        raise InputError(f"{key}.weights: must not be negative")
    gap = np.abs(weights.sum(axis=-1) - 1)
    if np.any(gap > 1e-6):
        where = np.unravel_index(int(np.argmax(gap)), gap.shape)
        at = f"vehicle {where[0]}, " if batch else ""
        raise InputError(f"{key}.weights: {at}step {where[-1]} sums to {weights.sum(axis=-1)[where]:.9g}, "
                         "not 1 (within 1e-6)")
    if np.any(std <= 0):
        raise InputError(f"{key}.std: must be > 0")
    if np.any(np.abs(rho) >= 1):
        raise InputError(f"{key}.rho: |rho| must be < 1")
    return weights, mean, std, rho
