"""The Markov-chain baseline (Althoff, Stursberg and Buss 2009) as an input model on the engine.

A joint chain over (state, input): it starts with all of p0 on the input cell nearest to the
measured acceleration, and each move first mixes the inputs of every state with Althoff's rule
1 / ((i - j)^2 + gamma) on each input axis (normalised over the admissible inputs, weighted by a
free-driving priority), then moves every (state, input) pair by the engine's transitions,
keeping its input (`kernels/markov.py`; the mix in `kernels/markov_mix.py`). The FRS is the state
marginal; `q` the input marginal after each mix. `realtime.markov.RealtimeMarkov` runs the same
chain for many vehicles per call.
"""
from dataclasses import dataclass
from typing import Optional

import numpy as np

from warpfrs import support
from warpfrs.engine import BUCKETS, CHUNK, box_args
from warpfrs.errors import InputError
from warpfrs.grid import Inputs
from warpfrs.kernels import markov as kernels
from warpfrs.kernels import markov_mix, staging
from warpfrs.values import number, numbers

MIN_GAMMA = 1e-6            # below, 1/gamma nears float32's range once summed over cells
MIN_PRIORITY_RATIO = 1e-30  # float32 holds ratios to ~1e-38; products of two axes must stay normal


@dataclass(frozen=True, eq=False)
class MarkovModel:
    """Althoff et al. (2009): input persistence 1/((i - j)^2 + gamma) per input axis, free-driving
    priority per axis (None: all 1), starting from the input cell nearest to the measured
    acceleration `accel` = (ax, ay) in m/s^2 (clamped to the input grid)."""

    accel: tuple
    gamma: float = 0.2
    priority: Optional[dict] = None

    def __post_init__(self):
        object.__setattr__(self, "accel", tuple(numbers(self.accel, "model.accel", (2,))))
        object.__setattr__(self, "gamma", number(self.gamma, "model.gamma", positive=True))
        if self.gamma < MIN_GAMMA:
            raise InputError(f"model.gamma: must be at least {MIN_GAMMA:g} (the float32 mixing weights 1/(d^2 + gamma) "
                             f"overflow below; smaller values keep the input just as surely), got {self.gamma:g}")
        if self.priority is not None:
            if not isinstance(self.priority, dict) or set(self.priority) != {"ax", "ay"}:
                raise InputError("model.priority: expected null or an object with keys 'ax' and 'ay'")
            scaled = {}
            for axis in ("ax", "ay"):
                key = f"model.priority.{axis}"
                arr = numbers(self.priority[axis], key, (None,))
                if np.any(arr < 0) or not np.any(arr > 0):
                    raise InputError(f"{key}: must be non-negative and not all zero")
                arr = arr / arr.max()   # only ratios matter (the mixing normalises); this keeps float32 finite
                if np.any((arr > 0) & (arr < MIN_PRIORITY_RATIO)):
                    raise InputError(f"{key}: a positive priority below {MIN_PRIORITY_RATIO:g} of the largest is "
                                     f"lost in float32; use 0 to forbid an input")
                scaled[axis] = arr
            object.__setattr__(self, "priority", scaled)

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
        return int(initial_inputs(inputs, [self.accel])[0])

    def run(self, engine, p0: np.ndarray, steps: int, kernel: str, absorb=None):
        """Propagate the joint chain (absorb: `Engine.absorber`, None for the product mode)."""
        if kernel != "scatter":
            raise InputError(f"kernel: the markov model runs with the scatter kernel only, not {kernel!r}")
        return propagate_joint(engine, p0, self.initial_input(engine.inputs), self.priorities(engine.inputs),
                               self.gamma, steps, absorb or engine.absorber())


def initial_inputs(inputs: Inputs, accels) -> np.ndarray:
    """Flat indices (B,) of the input cells nearest to measured accelerations (B, 2) (m/s^2),
    clamped to the input grid."""
    accels = np.asarray(accels, dtype=np.float64).reshape(-1, 2)
    return inputs.ax.nearest(accels[:, 0]) * inputs.ay.n + inputs.ay.nearest(accels[:, 1])


def mixing_tables(engine, prio: np.ndarray, gamma: float) -> tuple:
    """(mixing normaliser N (n_u, velocity cells), the chosen inputs adm_v(u) prio(u) (n_u,
    velocity cells), the one-axis rule by index distance, stuck velocity cells (nvx, nvy) bool) on
    the engine's device; they depend on the lattice, gamma and the priorities only, so the engine
    keeps the last set (`Engine.tables`)."""
    wp, dev, g, inputs = engine.wp, engine.device, engine.grid, engine.inputs
    key = ("markov mixing", float(gamma), prio.astype(np.float32).tobytes())
    if key not in engine.tables:
        n_u, nvx, nvy = inputs.size, g.vx.n, g.vy.n
        prio_w = wp.array(prio.astype(np.float32), dtype=wp.float32, device=dev)
        norm = wp.zeros((n_u, nvx * nvy), dtype=wp.float32, device=dev)
        wp.launch(markov_mix.mixing_normaliser, dim=(nvx, nvy, n_u), device=dev,
                  inputs=[engine.lattice, prio_w, float(gamma), norm])
        chosen = (engine.admissible_table() * prio.astype(np.float32)).reshape(nvx * nvy, n_u).T
        d = np.arange(max(inputs.shape), dtype=np.float32)
        engine.tables = {key: (norm, wp.array(np.ascontiguousarray(chosen), dtype=wp.float32, device=dev),
                               wp.array(np.float32(1) / (d * d + np.float32(gamma)), dtype=wp.float32, device=dev),
                               norm.numpy()[0].reshape(nvx, nvy) <= 0)}
    return engine.tables[key]


def propagate_joint(engine, p0: np.ndarray, u0: int, prio: np.ndarray, gamma: float, steps: int, absorb):
    """The Markov baseline: p0 on input u0, then `steps` moves of mixing and transport, each
    absorbing by `absorb` (the first-hit mode, or off).

    Returns (p, outside, stuck, q, hit): p the state marginal (K + 1, n_states) Warp array; q the
    input marginal after each move's mixing, (K, n_u) NumPy; outside and hit cumulative.
    """
    wp, dev, L = engine.wp, engine.device, engine.lattice

    n, n_u = engine.grid.size, engine.inputs.size
    cells = np.flatnonzero(p0)
    joint = wp.zeros(n * n_u, dtype=wp.float32, device=dev)
    unused = [wp.empty(0, dtype=dtype, device=dev) for dtype in (wp.float64, wp.int32, wp.int32)]  # (real-time)
    wp.launch(staging.place, dim=len(cells), device=dev, inputs=[
        joint, wp.array((cells * n_u + u0).astype(np.int32), dtype=wp.int32, device=dev),
        wp.array(p0.ravel()[cells].astype(np.float32), dtype=wp.float32, device=dev), *unused])
    joint_next = wp.empty(n * n_u, dtype=wp.float32, device=dev)
    norm, chosen, aff, stuck_cells = mixing_tables(engine, prio, gamma)
    mix_states = kernels.mix_states(*engine.inputs.shape)
    p = wp.zeros((steps + 1, n), dtype=wp.float32, device=dev)
    outside = wp.zeros((steps + 1, BUCKETS), dtype=wp.float64, device=dev)
    stuck = wp.zeros((steps + 1, BUCKETS), dtype=wp.float64, device=dev)
    hit = wp.zeros((steps + 1, BUCKETS), dtype=wp.float64, device=dev)
    chunks = (n + CHUNK - 1) // CHUNK
    partial = wp.zeros((chunks, n_u), dtype=wp.float64, device=dev)
    q = np.zeros((steps, n_u))
    box = support.boxes(engine.grid, engine.inputs, engine.dt, support.initial_box(p0), [stuck_cells] * steps,
                        absorb.drift.numpy()[0])
    lo, size = box_args(wp, box[0])
    wp.launch(kernels.state_marginal, dim=support.box_size(box[0]), inputs=[L, joint, n_u, p[0], lo, size],
              device=dev)
    for k in range(steps):
        sources, count = engine.sources(p[k].reshape((1, n)), [box[k]])
        wp.launch(mix_states, dim=count, inputs=[L, joint, p[k], norm, chosen, aff, sources], device=dev)
        chunks = (count + CHUNK - 1) // CHUNK
        wp.launch(kernels.input_marginal, dim=(chunks, n_u), device=dev,
                  inputs=[L, joint, n_u, CHUNK, count, sources, partial])
        q[k] = partial.numpy()[:chunks].sum(axis=0)
        next_lo, next_size = box_args(wp, box[k + 1])
        wp.launch(kernels.clear_box, dim=support.box_size(box[k + 1]),
                  inputs=[joint_next, n_u, L, next_lo, next_size], device=dev)
        wp.launch(kernels.move, dim=(count, n_u), device=dev,
                  inputs=[L, joint, norm, n_u, joint_next, outside, stuck, k + 1, sources, absorb, hit])
        joint, joint_next = joint_next, joint
        wp.launch(kernels.state_marginal, dim=support.box_size(box[k + 1]), device=dev,
                  inputs=[L, joint, n_u, p[k + 1], next_lo, next_size])
    return (p, np.cumsum(outside.numpy().sum(axis=1)), stuck.numpy().sum(axis=1), q,
            np.cumsum(hit.numpy().sum(axis=1)))
