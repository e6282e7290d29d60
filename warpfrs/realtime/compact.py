"""The CPU's real-time steps (`kernels/compact.py`): each vehicle's K moves in one thread, over the
cells with mass, the vehicles of a call spread over the CPU's cores (`cores`).

Transfers of less than `FLOOR` are not made; the kernel returns the mass so left behind per
move, which bounds how much any later step's P_k (and any cell) can differ from the complete
step. A vehicle whose bound exceeds `BUDGET` is moved again with nothing left behind, so a
call's P_k never differ from the complete steps' by more than `BUDGET`: a tenth of the float32
rounding that the engine's own sums carry (~1e-7).
"""
import numpy as np

from warpfrs.kernels import compact
from warpfrs.realtime import cores

FLOOR = 1e-14  # the smallest transfer made (probability mass)
BUDGET = 1e-8  # the most mass a vehicle's moves may leave behind; beyond it they are redone completely


class CompactSteps:
    """The K moves of up to `batch` vehicles per call on the CPU, with per-vehicle scratch.

    threads: how many launches run at once (default: the CPU's cores, at most one per vehicle);
    floor: the smallest transfer made (0: every one)."""

    def __init__(self, engine, steps: int, batch: int, threads: int = None, floor: float = FLOOR):
        wp, g = engine.wp, engine.grid
        self.engine, self.steps, self.batch, self.floor = engine, steps, batch, float(floor)
        self.threads = cores.threads(batch, threads)
        nvel, plane = g.vx.n * g.vy.n, g.x.n * g.y.n
        empty = np.array(compact.EMPTY, dtype=np.int32)
        self._rows = wp.array(np.tile(empty, (batch, steps + 1, nvel, 1)), dtype=wp.vec4i, device="cpu")
        self._span = wp.array(np.tile(empty, (batch, steps + 1, 1)), dtype=wp.vec4i, device="cpu")
        self._at = wp.zeros((batch, plane), dtype=wp.vec2i, device="cpu")  # a velocity cell's cells, heaviest first
        self._mass = wp.zeros((batch, plane), dtype=wp.float32, device="cpu")
        wp.load_module(compact, device="cpu")  # (compiled here, not by two threads at once)

    def launch(self, p, q, cells, cell_mass, ego, absorb, summary, count: int) -> None:
        """Move vehicles 0..count - 1 (see `compact.propagate` for the arguments; p flattened,
        cells and cell_mass INITIAL_CELLS a vehicle), then redo completely those whose moves
        left more than BUDGET behind."""
        args = (p, q, cells, cell_mass, ego, absorb, summary)
        cores.run(lambda first, n: self._launch(args, first, n, self.floor),
                  cores.groups(np.arange(count + 1), self.threads))  # (about as many vehicles each)
        if self.floor > 0:
            left = summary.numpy()[:count, 2 * self.steps:].sum(axis=1)
            for b in np.flatnonzero(left > BUDGET):
                self._launch(args, int(b), 1, 0.0)

    def _launch(self, args, first: int, n: int, floor: float) -> None:
        p, q, cells, cell_mass, ego, absorb, summary = args
        e = self.engine
        e.wp.launch(compact.propagate, dim=n, device="cpu", inputs=[
            e.lattice, first, self.steps, p, e.admissible_device(), q, cells, cell_mass, cells.shape[0] // self.batch,
            ego, absorb, floor, self._rows, self._span, self._at, self._mass, summary])

    def marginals(self, p, marginal) -> None:
        """Add the last call's FRS summed over velocities to marginal (batch, K + 1, nx ny)."""
        e = self.engine
        e.wp.launch(compact.marginals, dim=(self.batch, self.steps + 1), device="cpu",
                    inputs=[e.lattice, self.steps, p, self._rows, self._span, marginal])
