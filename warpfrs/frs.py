"""The Python API of one FRS run: `propagate(...) -> Result`, mirroring `warpfrs propagate`."""
from dataclasses import dataclass, field

import numpy as np

from warpfrs.collision import Vehicle, check_mode, check_plan, combine
from warpfrs.constraints import Constraints
from warpfrs.engine import Engine
from warpfrs.errors import InputError
from warpfrs.grid import Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.models import MarkovModel
from warpfrs.outputs import atomic_write
from warpfrs.values import integer


@dataclass
class Result:
    """One FRS: p (K+1, nx, ny, nvx, nvy) float32 with p[0] the initial distribution; outside,
    stuck and hit (K+1,); q (K, n_ax, n_ay) box probabilities; collision_step (K,) P_k;
    collision P_col, under the collision `mode`. hit is the absorbed mass (cumulative; zeros in
    the product mode), so sum(p[k]) + outside[k] + hit[k] = 1. drift (2,) m/s is the grid
    frame's velocity (zero in the road frame): at step k the cells sit shifted by drift k dt."""

    p: np.ndarray
    outside: np.ndarray
    stuck: np.ndarray
    q: np.ndarray
    collision_step: np.ndarray
    collision: float
    hit: np.ndarray = None
    mode: str = "product"
    drift: np.ndarray = (0.0, 0.0)
    position: np.ndarray = field(repr=False, default=None)  # (K+1, nx, ny) summed over velocities

    def __repr__(self) -> str:
        """The scalars and the shapes, not the 5-D array."""
        steps = ", ".join(f"{v:.4g}" for v in self.collision_step)
        return (f"Result({self.mode}: collision={self.collision:.6g}, collision_step=[{steps}], "
                f"outside={self.outside[-1]:.3g}, stuck={self.stuck.sum():.3g}, "
                f"p: {self.p.dtype} {tuple(self.p.shape)}, q: {tuple(self.q.shape)})")

    def save(self, path: str) -> None:
        """Write the NPZ of docs/engine.md ("The NPZ file") atomically (no partial file on failure)."""
        with atomic_write(path) as fh:
            np.savez(fh, p=self.p, outside=self.outside, stuck=self.stuck, hit=self.hit, q=self.q,
                     collision_step=self.collision_step, collision=np.float64(self.collision),
                     mode=np.str_(self.mode), drift=np.asarray(self.drift, dtype=np.float64))


def propagate(model, initial: Initial, ego_positions, *, steps: int = None, grid: Grid = None,
              inputs: Inputs = None, dt: float = 0.4, mapping: str = "split",
              constraints: Constraints = None, vehicle: Vehicle = None, ego: Vehicle = None,
              device: str = "cpu", kernel: str = "scatter", engine: Engine = None,
              collision: str = "product") -> Result:
    """Run the FRS of one surrounding vehicle and its collision probability with the ego plan.

    Args:
        model: an input model (`PredictedModel`, `MarkovModel`, or another `BoxModel`).
        initial: the distribution at time t.
        ego_positions: (K, 2) planned ego centres at steps 1..K in the grid frame (m).
        steps: K; defaults to the model's number of steps (required for the Markov model).
        grid: defaults to the moving grid (`Grid.moving()`, every command's default); `Grid.paper()`
            is the paper's, fixed on the road.
        inputs, constraints: default to the paper's.
        vehicle, ego: the two boxes (default 4 m x 2 m).
        device: "cpu", "cuda", "cuda:N" or "auto" (`warpfrs.device.resolve_device`).
        kernel: "scatter" (atomic adds) or "gather" (deterministic).
        engine: reuse an `Engine` (its lattice and device win over the arguments above).
        collision: "product" (the paper's P_col = 1 - prod(1 - P_k)) or "first_hit" (overlapping
            mass absorbed after each move, P_col = sum P_k, exact under the chain).
    """
    check_mode(collision)
    if engine is None:
        engine = Engine(grid or Grid.moving(), inputs or Inputs.paper(), constraints or Constraints(),
                        dt, mapping, device)
    steps = _check_steps(model, steps)
    ego_positions = check_plan(ego_positions, steps)
    engine.check_budget(steps, joint=isinstance(model, MarkovModel))
    vehicle, ego = vehicle or Vehicle(), ego or Vehicle()
    p0 = initial.distribution(engine.grid, engine.mapping)
    drift = engine.grid.drift(initial.velocity)[0]
    plans = engine.frame_plans(ego_positions, drift)  # the plan as the grid frame sees it
    absorb = engine.absorber(plans if collision == "first_hit" else None, vehicle, ego, initial.velocity)
    p, outside, stuck, q, hit = model.run(engine, p0, steps, kernel, absorb)
    marginal = engine.position_marginal(p)
    if collision == "first_hit":
        p_step = np.diff(hit)
    else:
        p_step = engine.collision(marginal, vehicle, ego, plans)
    g = engine.grid
    return Result(p=p.numpy().reshape((steps + 1,) + g.shape), outside=outside, stuck=stuck,
                  q=q.reshape((steps,) + engine.inputs.shape), collision_step=p_step,
                  collision=float(combine(p_step, collision)), hit=hit, mode=collision,
                  drift=drift, position=marginal.numpy().reshape(steps + 1, g.x.n, g.y.n))


def _check_steps(model, steps) -> int:
    model_steps = getattr(model, "steps", None)
    if steps is None:
        steps = model_steps
    steps = integer(steps, "steps")
    if model_steps is not None and model_steps != steps:
        raise InputError(f"model: has {model_steps} steps but steps = {steps}")
    return steps
