"""Which grid a recording command runs on: `--grid auto | paper | wide | FILE`.

`paper` is the paper's grid (vx 20..40 m/s), `wide` the same with vx from 0 m/s (congested real
traffic, braking; twice the states), FILE a JSON grid (`Grid.parse`). `auto` takes the paper grid
unless more than `OFF_AXIS_SHARE` of the recording's speeds leave its vx axis, and then the wide
one, saying so on stderr. Vehicle-times whose speed is off the chosen grid are skipped and counted
by the commands.
"""
import sys

import numpy as np

from warpfrs import Grid

CHOICES = ("auto", "paper", "wide")
OFF_AXIS_SHARE = 0.01


def on_grid(grid: Grid, velocity) -> np.ndarray:
    """(N,) bool: velocities (N, 2) m/s within the grid's admissible vx and vy ranges."""
    v = np.asarray(velocity, dtype=float).reshape(-1, 2)
    vx, vy = grid.vx, grid.vy
    return ((v[:, 0] >= vx.lo - vx.step / 2) & (v[:, 0] <= vx.hi + vx.step / 2)
            & (v[:, 1] >= vy.lo - vy.step / 2) & (v[:, 1] <= vy.hi + vy.step / 2))


def select_grid(spec: str, velocity=None) -> Grid:
    """The grid named by `spec` (one of CHOICES or a grid file); `auto` looks at `velocity` (N, 2)."""
    if spec == "paper":
        return Grid.paper()
    if spec == "wide":
        return Grid.wide()
    if spec != "auto":
        return Grid.load(spec)
    off = 1.0 - on_grid(Grid.paper(), velocity).mean() if velocity is not None and len(velocity) else 0.0
    if off <= OFF_AXIS_SHARE:
        return Grid.paper()
    print(f"warpfrs: {100 * off:.1f}% of the speeds leave the paper grid's vx axis (20..40 m/s): "
          f"running on the wide grid (vx 0..40 m/s)", file=sys.stderr)
    return Grid.wide()
