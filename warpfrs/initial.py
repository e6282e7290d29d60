"""The distribution at time t, p[0] (docs/engine.md, "The case file": `initial`).

Either a known state (x, y, vx, vy), mapped onto the grid with the run's mapping, or an independent
normal per axis whose cell masses are CDF differences over each cell's extent, normalised to 1.
"""
import functools
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from warpfrs.errors import InputError
from warpfrs.grid import Grid
from warpfrs.values import numbers

AXIS_NAMES = ("x", "y", "vx", "vy")


def point_cells(grid: Grid, mapping: str, states) -> tuple:
    """The grid cells that known states (B, 4) reach under the run's mapping, for B at once.

    Returns (index (B, 16, 4) int, weight (B, 16)): per state the 2 x 2 x 2 x 2 combinations of
    each axis' two candidate cells; entries of weight 0 are padding. On the velocity axes an index
    beyond the axis is clamped to the edge cell and the two shares of one cell are merged, so no
    cell appears twice with weight. Raises InputError for a position off the grid or a velocity
    outside the admissible range.
    """
    states = np.asarray(states, dtype=float).reshape(-1, 4)
    lo, step, top, low, high = _axis_table(grid)
    bad = ~((states >= low) & (states <= high))
    if bad.any():
        b, a = np.argwhere(bad)[0]
        where = "the admissible range" if a >= 2 else "the grid"
        raise InputError(f"initial.state: {AXIS_NAMES[a]} = {states[b, a]:g} outside {where} [{low[a]:g}, {high[a]:g}]")
    f = (states - lo) / step
    j0 = np.floor(f + 0.5) if mapping == "nearest" else np.floor(f)
    w1 = np.zeros_like(f) if mapping == "nearest" else f - j0
    j1 = j0 + 1
    j0, j1 = np.clip(j0, 0, top), np.clip(j1, 0, top)  # clamps the velocity axes only (positions lie on the grid)
    w0 = 1.0 - w1
    same = (j1 == j0) | (w1 == 0)  # one cell: merge the shares (j1 may lie past the axis with weight 0)
    w0, w1, j1 = np.where(same, w0 + w1, w0), np.where(same, 0.0, w1), np.where(same, j0, j1)
    index = np.where(_BITS[None], j1[:, None, :], j0[:, None, :]).astype(int)    # (B, 16, 4)
    weight = np.where(_BITS[None], w1[:, None, :], w0[:, None, :]).prod(axis=2)
    return index, weight / weight.sum(axis=1, keepdims=True)


_BITS = ((np.arange(16)[:, None] >> np.arange(4)[None, :]) & 1).astype(bool)   # (16, 4): corner c, axis


@functools.lru_cache(maxsize=16)
def _axis_table(grid: Grid) -> tuple:
    """Per axis (4,): lowest centre, step, top index, and the range a known state may take (the
    grid for positions, the admissible range for velocities)."""
    lo = np.array([a.lo for a in grid.axes])
    step = np.array([a.step for a in grid.axes])
    half = np.where(np.arange(4) >= 2, step / 2, 0.0)
    table = (lo, step, np.array(grid.shape) - 1, lo - half, np.array([a.hi for a in grid.axes]) + half)
    for column in table:
        column.flags.writeable = False  # cached: shared by every call
    return table


@dataclass(frozen=True)
class Initial:
    """A known initial state, or a per-axis normal (mean, std), both in (x, y, vx, vy)."""

    state: Optional[tuple] = None
    mean: Optional[tuple] = None
    std: Optional[tuple] = None

    def __post_init__(self):
        if (self.state is None) == (self.mean is None):
            raise InputError("initial: give either 'state' or 'mean' and 'std'")
        if self.state is not None:
            object.__setattr__(self, "state", tuple(numbers(self.state, "initial.state", (4,))))
        else:
            if self.std is None:
                raise InputError("initial.std: missing (required with 'mean')")
            object.__setattr__(self, "mean", tuple(numbers(self.mean, "initial.mean", (4,))))
            std = numbers(self.std, "initial.std", (4,))
            if np.any(std <= 0):
                raise InputError(f"initial.std: must be > 0, got {list(std)}")
            object.__setattr__(self, "std", tuple(std))

    @classmethod
    def parse(cls, value) -> "Initial":
        if not isinstance(value, dict):
            raise InputError(f"initial: expected an object, got {value!r}")
        unknown = set(value) - {"state", "mean", "std"}
        if unknown:
            raise InputError(f"initial: unknown key {sorted(unknown)[0]!r}")
        return cls(**value)

    @property
    def velocity(self) -> tuple:
        """(vx, vy) m/s: the known state's velocity, or the normal's mean velocity."""
        return tuple((self.state if self.state is not None else self.mean)[2:])

    def distribution(self, grid: Grid, mapping: str) -> np.ndarray:
        """p[0] over the grid, float64, shape grid.shape, summing to 1."""
        if self.state is not None:
            return self._point(grid, mapping)
        return self._normal(grid)

    def cells(self, grid: Grid, mapping: str) -> tuple:
        """A known state's cells and weights: (flat indices (n,), weights (n,), grid indices (n, 4))."""
        index, weight = point_cells(grid, mapping, [self.state])
        keep = weight[0] > 0
        index = index[0][keep]
        return np.ravel_multi_index(index.T, grid.shape), weight[0][keep], index

    def _point(self, grid: Grid, mapping: str) -> np.ndarray:
        flat, weight, _ = self.cells(grid, mapping)
        p = np.zeros(grid.size)
        np.add.at(p, flat, weight)
        return p.reshape(grid.shape)

    def _normal(self, grid: Grid) -> np.ndarray:
        masses = []
        for name, axis, mu, sigma in zip(AXIS_NAMES, grid.axes, self.mean, self.std):
            c = axis.centres
            cdf = np.vectorize(lambda v, mu=mu, sigma=sigma: 0.5 * math.erfc(-(v - mu) / (sigma * math.sqrt(2.0))))
            m = cdf(c + axis.step / 2) - cdf(c - axis.step / 2)
            if m.sum() <= 0:
                raise InputError(f"initial.mean: {name} = {mu} puts no mass on the grid")
            masses.append(m)
        p = np.einsum("a,b,c,d->abcd", *masses)
        return p / p.sum()
