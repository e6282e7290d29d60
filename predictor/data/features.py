"""The one feature builder: a vehicle's and its neighbours' 2-s road-frame histories -> inputs.

Used for training samples (``samples``) and by the online risk loop, so it takes plain arrays and
knows nothing about files. Road frame (``road_frame``): x along the driving direction, y positive
to the driver's left, vehicle centres, metres, seconds; lane markings ``bounds`` ascending from the
right edge.

History: ``HISTORY = 11`` points at ``STEP = 0.2`` s (5 Hz), t - 2.0 .. t, the last one at t.

Outputs (one sample; ``samples`` stacks them with a leading N axis):

- ``hist`` (11, 2) m: positions relative to the position at t (so ``hist[-1] = 0``).
- ``hist_vel`` (11, 2) m/s, ``hist_acc`` (11, 2) m/s^2: velocities and accelerations, road frame.
- ``can_left``, ``can_right`` (bool): a lane exists on that side of the vehicle's lane at t.
- ``lane_dev`` in [-1, 1]: lateral offset from the lane centre at t over half the lane width,
  positive to the left.
- Neighbours on the 13 x 3 grid of convolutional social pooling (Deo & Trivedi 2018): rows are
  longitudinal cells of ``CELL = 4.572`` m (15 ft) centred on dx = (row - 6) * CELL, row 0 the
  farthest behind, row 12 the farthest ahead (|dx| < 29.7 m); columns are lanes: 0 the left lane,
  1 the vehicle's own lane, 2 the right lane. A neighbour is placed by its position at t (its
  lane from ``bounds``, its cell from dx); the cell (6, 1) is the vehicle's own; when two
  neighbours fall in one cell the one nearer the cell's centre stays.
  ``nbrs`` (13, 3, 11, 2) m: the neighbour's history relative to the vehicle's position at t,
  0 where absent; ``nbrs_mask`` (13, 3) bool: the cell is occupied; ``nbrs_valid`` (13, 3, 11)
  bool: that history point was observed (a neighbour that entered the scene less than 2 s ago
  has a shorter history; Deo & Trivedi's code drops such neighbours, this mask lets a model
  choose).
"""
import numpy as np

from predictor.constants import CELL, GRID_COLS, GRID_ROWS, HISTORY

CENTRE_ROW = GRID_ROWS // 2
OWN_COL = 1


def build_features(hist_pos, hist_vel, hist_acc, nbr_hist, bounds) -> dict:
    """Model inputs of one vehicle at time t.

    Args:
        hist_pos: (11, 2) m, the vehicle's road-frame centre positions at t - 2.0 .. t.
        hist_vel: (11, 2) m/s; hist_acc: (11, 2) m/s^2, at the same times.
        nbr_hist: (M, 11, 2) m, other vehicles' positions on the same carriageway at the same
            times, NaN where a vehicle was not observed; those without a position at t are ignored.
        bounds: (L + 1,) m, the carriageway's lane markings, ascending, in the road frame.

    Returns:
        A dict of the arrays described in the module docstring (float32 / bool).
    """
    hist_pos = np.asarray(hist_pos, dtype=np.float64)
    nbr_hist = np.asarray(nbr_hist, dtype=np.float64).reshape(-1, HISTORY, 2)
    bounds = np.asarray(bounds, dtype=np.float64)
    assert hist_pos.shape == (HISTORY, 2), hist_pos.shape
    here = hist_pos[-1]
    lanes = len(bounds) - 1
    lane = lane_of(here[1], bounds)
    half = (bounds[lane + 1] - bounds[lane]) / 2
    dev = (here[1] - (bounds[lane] + half)) / half

    nbrs = np.zeros((GRID_ROWS, GRID_COLS, HISTORY, 2), dtype=np.float32)
    valid = np.zeros((GRID_ROWS, GRID_COLS, HISTORY), dtype=bool)
    mask = np.zeros((GRID_ROWS, GRID_COLS), dtype=bool)
    now = nbr_hist[:, -1]
    seen = np.isfinite(now).all(axis=1)
    rel = nbr_hist[seen] - here                                   # (M', 11, 2)
    dx = rel[:, -1, 0]
    row = np.rint(dx / CELL).astype(np.int64) + CENTRE_ROW
    col = OWN_COL - (lane_of(now[seen, 1], bounds) - lane)          # left lane (+1) -> column 0
    inside = (row >= 0) & (row < GRID_ROWS) & (col >= 0) & (col < GRID_COLS)
    inside &= ~((row == CENTRE_ROW) & (col == OWN_COL))
    off_centre = np.abs(dx - (row - CENTRE_ROW) * CELL)
    for m in np.flatnonzero(inside)[np.argsort(off_centre[inside], kind="stable")]:
        r, c = row[m], col[m]
        if mask[r, c]:
            continue
        mask[r, c] = True
        ok = np.isfinite(rel[m]).all(axis=1)
        valid[r, c] = ok
        nbrs[r, c][ok] = rel[m][ok]
    return {
        "hist": (hist_pos - here).astype(np.float32),
        "hist_vel": np.asarray(hist_vel, dtype=np.float32),
        "hist_acc": np.asarray(hist_acc, dtype=np.float32),
        "can_left": bool(lane < lanes - 1),
        "can_right": bool(lane > 0),
        "lane_dev": np.float32(np.clip(dev, -1.0, 1.0)),
        "nbrs": nbrs,
        "nbrs_mask": mask,
        "nbrs_valid": valid,
    }


def lane_of(y, bounds):
    """Lane number(s) (0 = rightmost) of road-frame lateral position(s) ``y`` (m); a position
    beyond the outer markings counts in the nearest lane."""
    return np.clip(np.searchsorted(bounds, y, side="right") - 1, 0, len(bounds) - 2)
