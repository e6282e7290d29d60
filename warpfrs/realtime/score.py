"""Plan scoring: after one `assess` for V vehicles, G candidate ego plans against all V FRS at once,
the FRS left on the device (`kernels/score.py`).

Each vehicle's position marginal of steps 1..K becomes a summed-area table; a candidate's P_k
against a vehicle is then the mass of one rectangle of cells, the cells whose centre overlaps the
box by the rule of `assess` (|x - xe| < (Ls + Le) / 2, |y - ye| < (Ws + We) / 2), four reads. The
candidates come in one road frame; vehicle v's grid frame has its origin at its position at t
(`origins[v]`) and, on a moving grid, drifts with its frame, so a candidate's centre at step k is
seen there at candidate - origin - drift k dt, as `assess` sees an ego plan.

An optional ego position uncertainty is a bound set (the paper's suggested extension): the ego may
be anywhere within +-(dx, dy) of each planned centre, and a cell counts where it overlaps the box
at any of those positions, which widens the summed half extents by (dx, dy). P_col can only grow
with it; a spread of (0, 0) is the plain rule.
"""
import numpy as np

from warpfrs.collision import Vehicle, half_extents
from warpfrs.errors import InputError, finite
from warpfrs.kernels import score as kernels
from warpfrs.realtime.staging import GROWTH
from warpfrs.values import numbers

REDUCE = ("steps", "vehicles", "plans")
GRAPHS = 16  # call shapes kept graphed at once
SHAPES = {"steps": lambda G, V, K: (G, V, K), "vehicles": lambda G, V, K: (G, V), "plans": lambda G, V, K: (G,),
          "pairs": lambda G, V, K: (G, K)}  # pairs: each candidate against one vehicle (`against`)


class Scorer:
    """The buffers of `Realtime.score` for one real-time object: the summed-area tables of its
    batch and room for G candidates, grown when a call brings more."""

    def __init__(self, engine, batch: int, steps: int):
        g, wp = engine.grid, engine.wp
        self.engine, self.steps, self._wp = engine, steps, wp
        dev, pinned = engine.device, engine.device != "cpu"
        self._tables = wp.zeros((batch, steps, (g.x.n + 1) * (g.y.n + 1)), dtype=wp.float64, device=dev)
        self._totals = wp.zeros((batch, steps), dtype=wp.float64, device=dev)
        # per vehicle: where its frame's origin is at each step, the summed half extents
        self._frames = (wp.zeros((batch, steps), dtype=wp.vec2d, device=dev),
                        wp.zeros(batch, dtype=wp.vec2, device=dev))
        self._staged_frames = tuple(wp.zeros(a.shape, dtype=a.dtype, device="cpu", pinned=pinned)
                                    for a in self._frames)
        self._staged_host = tuple(a.numpy() for a in self._staged_frames)
        self._room = 0  # candidates the buffers below hold
        self._plans = self._out = self._host = None
        self._seen, self._graphs = set(), {}   # call shapes (G, count, reduce) met, and graphed

    def build(self, marginal, count: int) -> None:
        """The summed-area tables of the first `count` vehicles of `marginal` (batch, K + 1, nx ny)
        on the device, steps 1..K; FloatingPointError where the FRS holds a non-finite mass (every
        score of these tables would carry it)."""
        e, K, g = self.engine, self.steps, self.engine.grid
        self._wp.launch(kernels.summed_rows, dim=(count, K, g.x.n), device=e.device,
                        inputs=[e.lattice, marginal, self._tables])
        self._wp.launch(kernels.summed_columns, dim=(count, K, g.y.n + 1), device=e.device,
                        inputs=[e.lattice, self._tables, self._totals])
        finite(self._totals.numpy()[:count])

    def score(self, count: int, candidates, origins, drift, half, reduce: str, against=None) -> np.ndarray:
        """P_k (G, count, K), P_col (G, count) or the combined risk (G,) (`reduce`) of candidates
        (G, K, 2) against the first `count` vehicles of the tables `build` made, whose frames are at
        `origins` (count, 2) and drift at `drift` (count, 2) m/s, with the summed half extents
        `half` (count, 2); with `against` (G,), reduce "pairs": P_k (G, K) of candidate g against
        vehicle against[g] only, with the summed half extents half[g] of that pair. On CUDA a call
        shape seen twice runs as one graph from then on (the copies in, the kernel, the copy out):
        a planner's calls repeat their shape."""
        e, K = self.engine, self.steps
        G = len(candidates)
        self._fit(G)
        self._host["plans"][:G] = candidates
        origin, half_extent = self._staged_host
        t = e.dt * np.arange(1, K + 1)
        origin[:count] = origins[:, None, :] + drift[:, None, :] * t[None, :, None]  # (count, K, 2)
        if reduce == "pairs":
            self._host["against"][:G], self._host["half"][:G] = against, half
        else:
            half_extent[:count] = half
        key = (G, count, reduce)
        if key in self._graphs:
            self._wp.capture_launch(self._graphs[key])
        elif key in self._seen and e.device.startswith("cuda"):
            if len(self._graphs) >= GRAPHS:
                self._graphs.clear()
            with self._wp.ScopedCapture(device=e.device) as capture:
                self._record(*key)
            self._graphs[key] = capture.graph
            self._wp.capture_launch(capture.graph)
        else:
            self._seen = self._seen if len(self._seen) < 4 * GRAPHS else set()
            self._seen.add(key)
            self._record(*key)
        self._wp.synchronize_device(e.device)
        shape = SHAPES[reduce](G, count, K)
        result = self._host["out"][:int(np.prod(shape))].reshape(shape).copy()
        return -np.expm1(result) if reduce == "plans" else result

    def _record(self, G: int, count: int, reduce: str) -> None:
        """The launches of one call on the staged inputs: copies in, the kernel, the copy out."""
        e, wp = self.engine, self._wp
        wp.copy(self._plans, self._staged_plans, count=G * self.steps)
        for device_array, staged in zip(self._frames, self._staged_frames):
            wp.copy(device_array, staged)
        shape = SHAPES[reduce](G, count, self.steps)
        size = int(np.prod(shape))
        out = self._out[:size].reshape(shape)
        if reduce == "plans":
            out.zero_()
        if reduce == "pairs":
            wp.copy(self._pairs[0], self._staged_pairs[0], count=G)
            wp.copy(self._pairs[1], self._staged_pairs[1], count=G)
            wp.launch(kernels.score_pairs, dim=shape, device=e.device,
                      inputs=[e.lattice, self._tables, self._plans[:G], self._frames[0], *self._pairs, out])
        else:
            kernel = {"steps": kernels.score_steps, "vehicles": kernels.score_vehicles, "plans": kernels.score_plans}
            wp.launch(kernel[reduce], dim=shape if reduce != "plans" else (count, G), device=e.device,
                      inputs=[e.lattice, self._tables, self._plans[:G], *self._frames, out])
        wp.copy(self._staged_out, self._out, count=size)

    def _fit(self, G: int) -> None:
        """Room for G candidates against the whole batch (grown by at least `GROWTH`; the graphs
        of the old buffers dropped)."""
        if G <= self._room:
            return
        wp, dev, K = self._wp, self.engine.device, self.steps
        self._room = max(G, int(GROWTH * self._room))
        batch = self._tables.shape[0]
        pinned = dev != "cpu"
        self._plans = wp.zeros((self._room, K), dtype=wp.vec2d, device=dev)
        self._staged_plans = wp.zeros((self._room, K), dtype=wp.vec2d, device="cpu", pinned=pinned)
        # the pairs form's vehicle and summed half extents per candidate
        self._pairs = (wp.zeros(self._room, dtype=wp.int32, device=dev),
                       wp.zeros(self._room, dtype=wp.vec2, device=dev))
        self._staged_pairs = tuple(wp.zeros(a.shape, dtype=a.dtype, device="cpu", pinned=pinned) for a in self._pairs)
        self._out = wp.zeros(self._room * batch * K, dtype=wp.float64, device=dev)
        self._staged_out = wp.zeros(self._room * batch * K, dtype=wp.float64, device="cpu", pinned=pinned)
        self._host = {"plans": self._staged_plans.numpy(), "out": self._staged_out.numpy(),
                      "against": self._staged_pairs[0].numpy(), "half": self._staged_pairs[1].numpy()}
        self._graphs.clear()


def check_score(candidates, origins, count: int, steps: int, vehicles: list, ego, spread, reduce: str,
                against=None) -> tuple:
    """A `score` call's arguments checked against the last call's `count` vehicles: (candidates
    (G, K, 2), origins (count, 2), the summed half extents (count, 2), or (G, 2) per pair with
    `against`, then the vehicle of each candidate (G,) or None), or InputError."""
    if reduce not in REDUCE:
        raise InputError(f"reduce: expected one of {', '.join(REDUCE)}, got {reduce!r}")
    if count == 0:
        raise InputError("score: no vehicles assessed yet; call assess first")
    candidates = np.asarray(candidates, dtype=np.float64)
    if candidates.ndim != 3 or candidates.shape[1:] != (steps, 2) or len(candidates) == 0:
        raise InputError(f"candidates: expected shape (plans, {steps}, 2), got {list(candidates.shape)}")
    candidates = numbers(candidates, "candidates", candidates.shape)
    origins = numbers(origins, "origins", (count, 2))
    G = len(candidates)
    per_candidate = against is not None and isinstance(ego, (list, tuple))
    egos = [ego] * G if isinstance(ego, Vehicle) else list(ego) if per_candidate else []
    if len(egos) != G or not all(isinstance(e, Vehicle) for e in egos):
        raise InputError("ego: expected a Vehicle box (length, width)"
                         + ("" if against is None else f", or one per candidate ({G})"))
    spread = numbers((0.0, 0.0) if spread is None else spread, "ego_spread", (2,))
    if np.any(spread < 0):
        raise InputError(f"ego_spread: half widths of the bound box must be >= 0 m, got {spread.tolist()}")
    if against is None:
        return candidates, origins, np.array([half_extents(v, ego) for v in vehicles]) + spread, None
    if reduce != "steps":
        raise InputError("reduce: the pairs form (against) returns P_k per candidate; fold it with "
                         "warpfrs.collision.combine")
    against = np.asarray(against)
    if against.shape != (G,) or against.dtype.kind not in "iu" or np.any((against < 0) | (against >= count)):
        raise InputError(f"against: expected {G} vehicle numbers of the last call, 0 to {count - 1}")
    half = np.array([half_extents(vehicles[v], e) for v, e in zip(against, egos)]) + spread
    return candidates, origins, half, against.astype(np.int32)
