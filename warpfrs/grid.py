"""The discrete state and input spaces of the FRS (docs/engine.md, "Grid").

An axis is `(lo, hi, step)` with cell centres lo, lo + step, ..., hi. The state grid is
(x, y, vx, vy) in the surrounding vehicle's road frame at time t (metres, m/s), flattened with x
slowest and vy fastest. The inputs are accelerations (ax, ay) in m/s^2; input u owns the box
[a - step/2, a + step/2] on each axis, and the outermost boxes extend to -inf / +inf.

Sizes are capped where they are built: at most `MAX_CELLS` cells per axis and `MAX_STATES`
states per grid, and an axis' centres must stay apart in float32, the kernels' precision
(|lo| and |hi| at most `RESOLUTION` steps from 0). The memory and work of a run are checked by
`warpfrs.engine.check_budget`.
"""
import math
from dataclasses import dataclass

import numpy as np

from warpfrs.errors import InputError
from warpfrs.values import number, read_json

MAX_CELLS = 100_000          # cells per axis
MAX_STATES = 100_000_000     # states per grid: 400 MB per step in float32
RESOLUTION = 2 ** 20         # largest |lo|, |hi| in steps: float32 centres then err by < 1/16 cell


@dataclass(frozen=True)
class Axis:
    """One regular axis: cell centres lo, lo + step, ..., hi (hi must be reached within 1e-6 step)."""

    lo: float
    hi: float
    step: float
    name: str = "axis"

    def __post_init__(self):
        for key in ("lo", "hi", "step"):
            object.__setattr__(self, key, number(getattr(self, key), f"{self.name}.{key}"))
        if self.step <= 0:
            raise InputError(f"{self.name}: step must be > 0, got {self.step}")
        if self.lo > self.hi:
            raise InputError(f"{self.name}: lo {self.lo} > hi {self.hi}")
        cells = (self.hi - self.lo) / self.step  # inf when hi - lo overflows
        if not cells < MAX_CELLS:
            raise InputError(f"{self.name}: (hi - lo) / step = {cells:.6g} cells; at most {MAX_CELLS:,} per axis")
        if max(abs(self.lo), abs(self.hi)) > RESOLUTION * self.step:
            raise InputError(f"{self.name}: centres up to {max(abs(self.lo), abs(self.hi)):g} with step {self.step:g} "
                             f"cannot be told apart in float32 (at most 2^20 steps from 0)")
        if abs(cells - round(cells)) > 1e-6:
            raise InputError(f"{self.name}: (hi - lo) / step = {cells:g} is not a whole number of cells")

    @classmethod
    def parse(cls, value, name: str) -> "Axis":
        """An axis from a `[lo, hi, step]` list (case files)."""
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise InputError(f"{name}: expected [lo, hi, step], got {value!r}")
        return cls(*value, name=name)

    @property
    def n(self) -> int:
        """Number of cells."""
        return int(round((self.hi - self.lo) / self.step)) + 1

    @property
    def centres(self) -> np.ndarray:
        """Cell centres, float64, shape (n,)."""
        return self.lo + self.step * np.arange(self.n)

    def nearest(self, values) -> np.ndarray:
        """Indices (int, the shape of `values`) of the cells whose centres are nearest, clamped to the axis."""
        cell = np.floor((np.asarray(values, dtype=float) - self.lo) / self.step + 0.5)
        return np.clip(cell, 0, self.n - 1).astype(int)

    def admissible(self, value: float) -> bool:
        """Whether a velocity lies in [lo - step/2, hi + step/2], the range kept by admissibility."""
        return self.lo - self.step / 2 <= value <= self.hi + self.step / 2


FRAMES = ("road", "moving")


@dataclass(frozen=True)
class Grid:
    """The 4-D state grid (x, y, vx, vy); flat index order x slowest, vy fastest.

    frame: where the position cells are (docs/engine.md, "Frame"). "road": fixed on the road,
    anchored at the vehicle's position at t (the paper's). "moving": moving with the vehicle's
    initial velocity rounded to the nearest velocity cell centre u (`drift`), so that at step k
    the cells are shifted by u k dt: a vehicle that keeps its speed stays on its cell instead of
    smearing over two every step, and the x axis need only span what the accelerations reach.
    """

    x: Axis
    y: Axis
    vx: Axis
    vy: Axis
    frame: str = "road"

    def __post_init__(self):
        if self.frame not in FRAMES:
            raise InputError(f"grid.frame: unknown frame {self.frame!r}; expected one of {', '.join(FRAMES)}")
        if self.size > MAX_STATES:
            raise InputError(f"grid: {' x '.join(map(str, self.shape))} = {self.size:,} states; "
                             f"at most {MAX_STATES:,}")

    @classmethod
    def paper(cls) -> "Grid":
        """The paper's grid: 42 x 9 x 51 x 26 = 501,228 states."""
        return cls(Axis(-2.0, 80.0, 2.0, "grid.x"), Axis(-4.0, 4.0, 1.0, "grid.y"),
                   Axis(20.0, 40.0, 0.4, "grid.vx"), Axis(-2.5, 2.5, 0.2, "grid.vy"))

    @classmethod
    def wide(cls) -> "Grid":
        """The paper's grid with vx from 0 m/s (congested traffic, braking): 42 x 9 x 101 x 26 states."""
        g = cls.paper()
        return cls(g.x, g.y, Axis(0.0, 40.0, 0.4, "grid.vx"), g.vy)

    @classmethod
    def moving(cls) -> "Grid":
        """The product's grid and the one default: of `propagate()`, of a case file without a grid,
        and of the commands (`scenarios.grids`; `rearend`, whose braking leader leaves 20..40 m/s,
        and `--grid auto` on slow recordings take `moving_wide`). 1 m x 0.5 m position cells moving
        with the vehicle (x -14..10 m, what 2 s of accelerations in -5..3 m/s^2 reach), the paper's
        velocity axes: 25 x 17 x 51 x 26 = 563,550 states. Measured with `warpfrs calibrate`
        (README, "Calibration")."""
        g = cls.paper()
        return cls(Axis(-14.0, 10.0, 1.0, "grid.x"), Axis(-4.0, 4.0, 0.5, "grid.y"), g.vx, g.vy, "moving")

    @classmethod
    def moving_wide(cls) -> "Grid":
        """`moving` with vx from 0 m/s (congested traffic): 25 x 17 x 101 x 26 states."""
        g = cls.moving()
        return cls(g.x, g.y, Axis(0.0, 40.0, 0.4, "grid.vx"), g.vy, "moving")

    @classmethod
    def braking(cls) -> "Grid":
        """The guardian's grid (`warpfrs guard`), on which a car can brake to a standstill:
        `moving_wide` with x from -22 m (a vehicle braking at 9 m/s^2, `Inputs.braking`, falls 18 m
        behind its frame in 2 s) and vy centred on 0 m/s (-2.4..2.4, the same admissible range
        within 0.1 m/s). The paper's vy cells (+-0.1, +-0.3, ...) hold no zero, so that the heading
        constraint, |vy'| <= vx' tan(heading_max), bars every vx below 1 m/s. 33 x 17 x 101 x 25 =
        1,416,525 states."""
        g = cls.moving_wide()
        return cls(Axis(-22.0, 10.0, 1.0, "grid.x"), g.y, g.vx, Axis(-2.4, 2.4, 0.2, "grid.vy"), "moving")

    @classmethod
    def parse(cls, value, key: str = "grid") -> "Grid":
        """A grid from `{"x": [lo, hi, step], "y": ..., "vx": ..., "vy": ..., "frame": "road"}`
        (case and grid files; frame optional, default "road")."""
        axes = {k: v for k, v in value.items() if k != "frame"} if isinstance(value, dict) else value
        return cls(*_axes(axes, key, ("x", "y", "vx", "vy")), value.get("frame", "road"))

    @classmethod
    def load(cls, path: str) -> "Grid":
        """A grid from a JSON file holding the object `parse` takes."""
        return cls.parse(read_json(path, "grid", 1 << 16, root="grid"), "grid")

    def as_dict(self) -> dict:
        """The `parse` form: {"x": [lo, hi, step], ..., "frame": ...}."""
        out = {name: [a.lo, a.hi, a.step] for name, a in zip(("x", "y", "vx", "vy"), self.axes)}
        return {**out, "frame": self.frame}

    def drift(self, velocity) -> tuple:
        """The frame's velocity for vehicles starting at `velocity` (..., 2) m/s: (u (..., 2) m/s,
        cell (..., 2) int). "moving": u the nearest velocity cell centre (clamped to the axes),
        cell its indices; "road": u = 0, cell = (nvx, nvy), past the axes (the kernels' row of
        the unmoving frame)."""
        v = np.asarray(velocity, dtype=float)
        if self.frame == "road":
            return np.zeros(v.shape), np.broadcast_to([self.vx.n, self.vy.n], v.shape).astype(int)
        cell = np.stack([a.nearest(v[..., i]) for i, a in enumerate((self.vx, self.vy))], axis=-1)
        return self.frame_velocity(cell), cell

    def frame_velocity(self, cell) -> np.ndarray:
        """The velocity (..., 2) m/s of the frames of `drift`'s velocity cells `cell` (..., 2): the
        cell centre, 0 for the road frame's (nvx, nvy)."""
        cell = np.asarray(cell)
        return np.stack([np.where(cell[..., i] < a.n, a.lo + a.step * cell[..., i], 0.0)
                         for i, a in enumerate((self.vx, self.vy))], axis=-1)

    @property
    def axes(self) -> tuple:
        return (self.x, self.y, self.vx, self.vy)

    @property
    def shape(self) -> tuple:
        """(nx, ny, nvx, nvy)."""
        return tuple(a.n for a in self.axes)

    @property
    def size(self) -> int:
        """Number of states."""
        return math.prod(self.shape)


@dataclass(frozen=True)
class Inputs:
    """The discrete accelerations (ax, ay); flat input index u = a * n_ay + b."""

    ax: Axis
    ay: Axis

    @classmethod
    def parse(cls, value, key: str = "inputs") -> "Inputs":
        """Inputs from `{"ax": [lo, hi, step], "ay": [lo, hi, step]}` (case files)."""
        return cls(*_axes(value, key, ("ax", "ay")))

    @classmethod
    def paper(cls) -> "Inputs":
        """The paper's 9 x 7 = 63 inputs (ay read as -1.5..1.5, the only reading that gives 63)."""
        return cls(Axis(-5.0, 3.0, 1.0, "inputs.ax"), Axis(-1.5, 1.5, 0.5, "inputs.ay"))

    @classmethod
    def braking(cls) -> "Inputs":
        """The paper's inputs with ax from -9 m/s^2 (full braking on a dry road): 13 x 7 = 91 inputs,
        so that an FRS can hold a car that keeps braking hard (the guardian's persistent hypothesis,
        `scenarios.guardian.persistence`)."""
        return cls(Axis(-9.0, 3.0, 1.0, "inputs.ax"), Axis(-1.5, 1.5, 0.5, "inputs.ay"))

    def as_dict(self) -> dict:
        """The `parse` form: {"ax": [lo, hi, step], "ay": [lo, hi, step]}."""
        return {name: [a.lo, a.hi, a.step] for name, a in (("ax", self.ax), ("ay", self.ay))}

    @property
    def shape(self) -> tuple:
        """(n_ax, n_ay)."""
        return (self.ax.n, self.ay.n)

    @property
    def size(self) -> int:
        return self.ax.n * self.ay.n

    def edges(self, axis: Axis) -> tuple:
        """Lower and upper box edges of every cell of `axis`, the outermost open (+-inf)."""
        c = axis.centres
        lower = c - axis.step / 2
        upper = c + axis.step / 2
        lower[0] = -np.inf
        upper[-1] = np.inf
        return lower, upper


def _axes(value, key: str, names: tuple) -> list:
    """The axes `names` of a JSON object, each `[lo, hi, step]`; InputError naming the key."""
    if not isinstance(value, dict):
        raise InputError(f"{key}: expected an object with keys {', '.join(names)}")
    unknown = sorted(set(value) - set(names))
    if unknown:
        raise InputError(f"{key}.{unknown[0]}: unknown key")
    missing = [n for n in names if n not in value]
    if missing:
        raise InputError(f"{key}.{missing[0]}: missing")
    return [Axis.parse(value[n], f"{key}.{n}") for n in names]
