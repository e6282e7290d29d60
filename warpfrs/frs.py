"""The Python API of one FRS run: `propagate(...) -> Result`, mirroring `warpfrs propagate`."""
from dataclasses import dataclass, field

import numpy as np

from warpfrs.constraints import Constraints
from warpfrs.collision import Vehicle
from warpfrs.engine import Engine
from warpfrs.errors import InputError
from warpfrs.grid import Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.outputs import atomic_write


@dataclass
class Result:
    """One FRS: p (K+1, nx, ny, nvx, nvy) float32 with p[0] the initial distribution; outside and
    stuck (K+1,); q (K, n_ax, n_ay) box probabilities; collision_step (K,) P_k; collision P_col."""

    p: np.ndarray
    outside: np.ndarray
    stuck: np.ndarray
    q: np.ndarray
    collision_step: np.ndarray
    collision: float
    position: np.ndarray = field(repr=False, default=None)  # (K+1, nx, ny) summed over velocities

    def save(self, path: str) -> None:
        """Write the NPZ of DESIGN.md section 4 atomically (no partial file on failure)."""
        with atomic_write(path) as fh:
            np.savez(fh, p=self.p, outside=self.outside, stuck=self.stuck, q=self.q,
                     collision_step=self.collision_step, collision=np.float64(self.collision))


def propagate(model, initial: Initial, ego_positions, *, steps: int = None, grid: Grid = None,
              inputs: Inputs = None, dt: float = 0.4, mapping: str = "split",
              constraints: Constraints = None, vehicle: Vehicle = None, ego: Vehicle = None,
              device: str = "cpu", kernel: str = "scatter", engine: Engine = None) -> Result:
    """Run the FRS of one surrounding vehicle and its collision probability with the ego plan.

    Args:
        model: an input model (`PredictedModel`, `MarkovModel`, or another `BoxModel`).
        initial: the distribution at time t.
        ego_positions: (K, 2) planned ego centres at steps 1..K in the grid frame (m).
        steps: K; defaults to the model's number of steps (required for the Markov model).
        grid, inputs, constraints: default to the paper's.
        vehicle, ego: the two boxes (default 4 m x 2 m).
        device: a Warp device string ("cpu", "cuda:0").
        kernel: "scatter" (atomic adds) or "gather" (deterministic).
        engine: reuse an `Engine` (its lattice and device win over the arguments above).
    """
    if engine is None:
        engine = Engine(grid or Grid.paper(), inputs or Inputs.paper(), constraints or Constraints(),
                        dt, mapping, device)
    steps = _check_steps(model, steps)
    ego_positions = np.asarray(ego_positions, dtype=float)
    if ego_positions.shape != (steps, 2) or not np.all(np.isfinite(ego_positions)):
        raise InputError(f"ego.positions: expected {steps} x 2 finite numbers, got shape {list(ego_positions.shape)}")
    p0 = initial.distribution(engine.grid, engine.mapping)
    p, outside, stuck, q = model.run(engine, p0, steps, kernel)
    marginal = engine.position_marginal(p)
    p_step = engine.collision(marginal, vehicle or Vehicle(), ego or Vehicle(), ego_positions)
    g = engine.grid
    return Result(p=p.numpy().reshape((steps + 1,) + g.shape), outside=outside, stuck=stuck,
                  q=q.reshape((steps,) + engine.inputs.shape), collision_step=p_step,
                  collision=float(1.0 - np.prod(1.0 - p_step)),
                  position=marginal.numpy().reshape(steps + 1, g.x.n, g.y.n))


def _check_steps(model, steps) -> int:
    model_steps = getattr(model, "steps", None)
    if steps is None:
        steps = model_steps
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise InputError(f"steps: must be a positive integer, got {steps!r}")
    if model_steps is not None and model_steps != steps:
        raise InputError(f"model: has {model_steps} steps but steps = {steps}")
    return steps
