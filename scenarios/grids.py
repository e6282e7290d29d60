"""Which grid a command runs on: `--grid auto | moving | moving-wide | braking | paper | wide | FILE`.

`moving` is the product's grid (`Grid.moving`: 1 m x 0.5 m cells in a frame moving with the
vehicle, the paper's velocity axes, vx 20..40 m/s), `moving-wide` the same with vx from 0 m/s
(congested real traffic, braking; twice the states), `braking` that with x from -22 m (a car
braking at 9 m/s^2 for 2 s: the guardian's grid); `paper` and `wide` are the paper's grid fixed
on the road and its wide form; FILE a JSON grid (`Grid.parse`). `auto` takes `moving` unless more
than `OFF_AXIS_SHARE` of the speeds leave its vx axis, and then `moving-wide`, saying so on
stderr. Vehicle-times whose speed is off the chosen grid are skipped and counted by the commands.
"""
import sys

import numpy as np

from warpfrs import Grid

PRESETS = {"moving": Grid.moving, "moving-wide": Grid.moving_wide, "braking": Grid.braking, "paper": Grid.paper,
           "wide": Grid.wide}
CHOICES = ("auto",) + tuple(PRESETS)
OFF_AXIS_SHARE = 0.01


def on_grid(grid: Grid, velocity) -> np.ndarray:
    """(N,) bool: velocities (N, 2) m/s within the grid's admissible vx and vy ranges."""
    v = np.asarray(velocity, dtype=float).reshape(-1, 2)
    vx, vy = grid.vx, grid.vy
    return ((v[:, 0] >= vx.lo - vx.step / 2) & (v[:, 0] <= vx.hi + vx.step / 2)
            & (v[:, 1] >= vy.lo - vy.step / 2) & (v[:, 1] <= vy.hi + vy.step / 2))


def select_grid(spec: str, velocity=None) -> Grid:
    """The grid named by `spec` (one of CHOICES or a grid file); `auto` looks at `velocity` (N, 2)."""
    if spec in PRESETS:
        return PRESETS[spec]()
    if spec != "auto":
        return Grid.load(spec)
    off = 1.0 - on_grid(Grid.moving(), velocity).mean() if velocity is not None and len(velocity) else 0.0
    if off <= OFF_AXIS_SHARE:
        return Grid.moving()
    print(f"warpfrs: {100 * off:.1f}% of the speeds leave the vx axis of the moving grid (20..40 m/s): "
          f"running on moving-wide (vx 0..40 m/s)", file=sys.stderr)
    return Grid.moving_wide()
