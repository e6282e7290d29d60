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
    """Model inputs of one vehicle at time t (`build_many` of that one).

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
    assert hist_pos.shape == (HISTORY, 2), hist_pos.shape
    nbr_hist = np.asarray(nbr_hist, dtype=np.float64).reshape(-1, HISTORY, 2)
    many = build_many(hist_pos[None], np.asarray(hist_vel)[None], np.asarray(hist_acc)[None], nbr_hist,
                      np.zeros(len(nbr_hist), dtype=np.int64), bounds)
    one = {name: value[0] for name, value in many.items()}
    one["can_left"], one["can_right"] = bool(one["can_left"]), bool(one["can_right"])
    return one


def build_many(hist_pos, hist_vel, hist_acc, nbr_hist, owner, bounds) -> dict:
    """Model inputs of N vehicle-times at once, each as `build_features` builds it.

    Args:
        hist_pos, hist_vel, hist_acc: (N, 11, 2) each vehicle-time's history (`build_features`).
        nbr_hist: (P, 11, 2) m, the other vehicles' positions, all vehicle-times' together;
            owner: (P,) the vehicle-time each belongs to (its neighbours in their order).
        bounds: (L + 1,) m, the carriageway's lane markings.

    Returns:
        The arrays of the module docstring with a leading N axis.
    """
    hist_pos = np.asarray(hist_pos, dtype=np.float64)
    nbr_hist = np.asarray(nbr_hist, dtype=np.float64).reshape(-1, HISTORY, 2)
    owner, bounds = np.asarray(owner, dtype=np.int64), np.asarray(bounds, dtype=np.float64)
    n = len(hist_pos)
    here = hist_pos[:, -1]                                          # (N, 2)
    lanes = len(bounds) - 1
    lane = lane_of(here[:, 1], bounds)
    half = (bounds[lane + 1] - bounds[lane]) / 2
    dev = (here[:, 1] - (bounds[lane] + half)) / half

    nbrs = np.zeros((n, GRID_ROWS, GRID_COLS, HISTORY, 2), dtype=np.float32)
    valid = np.zeros((n, GRID_ROWS, GRID_COLS, HISTORY), dtype=bool)
    mask = np.zeros((n, GRID_ROWS, GRID_COLS), dtype=bool)
    now = nbr_hist[:, -1]
    seen = np.isfinite(now).all(axis=1)
    who = owner[seen]
    rel = nbr_hist[seen] - here[who, None]                          # (P', 11, 2)
    dx = rel[:, -1, 0]
    row = np.rint(dx / CELL).astype(np.int64) + CENTRE_ROW
    col = OWN_COL - (lane_of(now[seen, 1], bounds) - lane[who])     # left lane (+1) -> column 0
    inside = (row >= 0) & (row < GRID_ROWS) & (col >= 0) & (col < GRID_COLS)
    inside &= ~((row == CENTRE_ROW) & (col == OWN_COL))
    off_centre = np.abs(dx - (row - CENTRE_ROW) * CELL)
    # per (vehicle-time, cell) the neighbour nearest the cell's centre, the first of equals
    m = np.flatnonzero(inside)
    cell = row * GRID_COLS + col
    m = m[np.lexsort((m, off_centre[m], cell[m], who[m]))]
    first = np.ones(len(m), dtype=bool)
    first[1:] = (who[m][1:] != who[m][:-1]) | (cell[m][1:] != cell[m][:-1])
    m = m[first]
    b, r, c = who[m], row[m], col[m]
    ok = np.isfinite(rel[m]).all(axis=2)                            # (W, 11)
    mask[b, r, c] = True
    valid[b, r, c] = ok
    nbrs[b, r, c] = np.where(ok[..., None], rel[m], 0.0)
    return {
        "hist": (hist_pos - here[:, None]).astype(np.float32),
        "hist_vel": np.asarray(hist_vel, dtype=np.float32),
        "hist_acc": np.asarray(hist_acc, dtype=np.float32),
        "can_left": lane < lanes - 1,
        "can_right": lane > 0,
        "lane_dev": np.clip(dev, -1.0, 1.0).astype(np.float32),
        "nbrs": nbrs,
        "nbrs_mask": mask,
        "nbrs_valid": valid,
    }


def lane_of(y, bounds):
    """Lane number(s) (0 = rightmost) of road-frame lateral position(s) ``y`` (m); a position
    beyond the outer markings counts in the nearest lane."""
    return np.clip(np.searchsorted(bounds, y, side="right") - 1, 0, len(bounds) - 2)
