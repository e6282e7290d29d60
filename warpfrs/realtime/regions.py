"""The launch regions of the real-time paths: each vehicle's sheared region of every step planned
once per initial box and frame (a region plan, not the ego's plan), and the tables of where each
velocity cell gets its mass from."""
import numpy as np

from warpfrs import support
from warpfrs.engine import Engine
from warpfrs.errors import InputError
from warpfrs.kernels import landing

CACHED_PLANS = 1 << 14  # initial boxes whose region plans are kept (~2 kB each on the paper grid)


def initial_boxes(index: np.ndarray, weight: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """The key of each vehicle's region plan (`RegionPlans.get`), (count, 10): the lower and upper
    corners of its initial cells `index` (count, cells, 4) that carry weight, and its frame's
    velocity cells."""
    live = weight[..., None] > 0
    return np.concatenate([np.where(live, index, np.iinfo(int).max).min(axis=1),
                           np.where(live, index, -1).max(axis=1), frame], axis=1)


class RegionPlans:
    """The sheared regions (`support.sheared`) of steps 0..K per initial box, computed once per
    box and kept in row tables, so that a call gathers its vehicles' region plans with one index
    each."""

    def __init__(self, engine: Engine, stuck_cells: list):
        self.engine, self.stuck_cells = engine, stuck_cells
        self.rows = {}  # initial box and frame (10 int32 as bytes) -> row of the tables
        self.tables = None  # lo, n (rows, K + 1, 4), x_start (rows, K + 1, nvx), y_start, foreseen (rows, K)

    def get(self, boxes: np.ndarray) -> tuple:
        """lo, n, x_start, y_start and foreseen (whether each step allowed for stuck cells) of the
        vehicles with initial boxes and frames `boxes` (count, 10: lo, hi, the frame's velocity
        cells of `Grid.drift`; `initial_boxes`)."""
        keys = [row.tobytes() for row in boxes.astype(np.int32)]
        missing = {}  # key -> its first vehicle
        for i, key in enumerate(keys):
            if key not in self.rows:
                missing.setdefault(key, i)
        if missing:
            self._add(boxes[list(missing.values())], list(missing))
        rows = [self.rows[key] for key in keys]
        return tuple(table[rows] for table in self.tables)

    def _add(self, boxes: np.ndarray, keys: list) -> None:
        e = self.engine
        g = e.grid
        drift = g.frame_velocity(boxes[:, 8:])  # the last two entries: the frame's velocity cells
        steps = support.sheared(g, e.inputs, e.dt, (boxes[:, :4], boxes[:, 4:8]), self.stuck_cells, drift)
        new = [np.stack([step[i] for step in steps], axis=1).astype(np.int32) for i in range(4)]
        new.append(np.stack([step[4] for step in steps[:-1]], axis=1))
        if self.tables is None or len(self.rows) + len(keys) > CACHED_PLANS:
            self.rows, self.tables = {}, [part[:0] for part in new]
        start, end = len(self.rows), len(self.rows) + len(keys)
        if end > len(self.tables[0]):  # grow the tables by doubling
            size = max(2 * len(self.tables[0]), end, 64)
            self.tables = [np.concatenate([table[:start], np.empty((size - start,) + table.shape[1:], table.dtype)])
                           for table in self.tables]
        for table, part in zip(self.tables, new):
            table[start:end] = part
        self.rows.update((key, start + i) for i, key in enumerate(keys))


def velocity_sources(engine: Engine) -> tuple:
    """Where each velocity cell gets its mass from under each input row, per grid frame
    (`landing.velocity_sources`): (vx moves, vx shares, vy moves, vy shares), each (n + 1,
    input rows, n) on the engine's device, row r < n the frame drifting at velocity cell r's
    centre, row n the road frame."""
    wp, dev = engine.wp, engine.device
    overflow = wp.zeros(1, dtype=wp.int32, device=dev)
    tables = []
    for axis, n_a in ((2, engine.inputs.ax.n), (3, engine.inputs.ay.n)):
        n = engine.grid.axes[axis].n
        moves = wp.zeros((n + 1, n_a, n), dtype=wp.vec4i, device=dev)
        shares = wp.zeros((n + 1, n_a, n), dtype=wp.vec4, device=dev)
        wp.launch(landing.velocity_sources, dim=moves.shape, inputs=[engine.lattice, axis, moves, shares, overflow],
                  device=dev)
        tables += [moves, shares]
    if overflow.numpy()[0]:
        raise InputError("grid: a velocity cell receives from more than two cells per input row; use kernel 'scatter'")
    return tuple(tables)
