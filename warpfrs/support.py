"""Index boxes that hold the support of the FRS at each step, so kernels launch only there.

The distribution starts in a few cells and spreads by a bounded amount per step: on each
velocity axis by the input range times dt, on each position axis by the displacement range of the
box's velocities. `next_box` bounds where a box's mass can land: fractional index f lands on
floor(f) and floor(f) + 1 (split) or floor(f + 1/2) (nearest), so the bounds are floor(lo + shift)
and floor(hi + shift) + 1, widened by SLACK index units for float32 rounding and the snap. Mass
that cannot move stays where it is, so when any velocity cell of the box may be stuck the new box
also covers the old one. A box is (lo, hi): inclusive index bounds per axis (x, y, vx, vy), int
arrays of 4, or (B, 4) for B vehicles at once. The real-time path launches over tighter `sheared`
regions: the same bounds kept per velocity cell, since fast cells move further. In a moving grid
frame (`Grid.drift`) positions move by the velocity relative to the frame: `drift` (2,) or (B, 2)
m/s, 0 in the road frame.
"""
import numpy as np

from warpfrs.grid import Grid, Inputs

SLACK = 1e-3  # index units; float32 rounding of f is ~1e-5 at most, the split snap 1e-4


def displacement(v, a, dt: float):
    """Metres moved in dt from velocity v (m/s) at acceleration a (m/s^2): the trapezoid rule
    (2 v + a dt) dt / 2 of the engine's transitions (arrays broadcast)."""
    return (2 * v + a * dt) * dt / 2


def initial_box(p0: np.ndarray) -> tuple:
    """The tight box of the nonzero cells of p0 (grid.shape)."""
    return cells_box(np.argwhere(p0))


def cells_box(index: np.ndarray) -> tuple:
    """The tight box of grid cells `index` (n, 4)."""
    return index.min(axis=0), index.max(axis=0)


def next_box(grid: Grid, inputs: Inputs, dt: float, box: tuple, may_stick, drift=(0.0, 0.0)) -> tuple:
    """A box holding every cell that mass in `box` can reach in one move of dt.

    box: (lo, hi), each (4,) or (B, 4) for B vehicles at once; may_stick: bool, or (B,); drift:
    the grid frame's velocity, (2,) or (B, 2) m/s."""
    lo, hi = (np.asarray(b) for b in box)
    drift = np.asarray(drift, dtype=float)
    new_lo, new_hi = np.empty(lo.shape, dtype=int), np.empty(hi.shape, dtype=int)
    for pos, vel, a_axis in ((0, 2, inputs.ax), (1, 3, inputs.ay)):  # ax drives x and vx, ay y and vy
        v_axis = grid.axes[vel]
        v_lo = v_axis.lo + v_axis.step * lo[..., vel]
        v_hi = v_axis.lo + v_axis.step * hi[..., vel]
        # velocity index shift a dt / step; displacement (2 v + a dt) dt / 2 in cells
        new_lo[..., vel] = np.floor(lo[..., vel] + a_axis.lo * dt / v_axis.step - SLACK)
        new_hi[..., vel] = np.floor(hi[..., vel] + a_axis.hi * dt / v_axis.step + SLACK) + 1
        step = grid.axes[pos].step
        d_lo = (displacement(v_lo, a_axis.lo, dt) - drift[..., pos] * dt) / step
        d_hi = (displacement(v_hi, a_axis.hi, dt) - drift[..., pos] * dt) / step
        new_lo[..., pos] = np.floor(lo[..., pos] + np.minimum(d_lo, d_hi) - SLACK)
        new_hi[..., pos] = np.floor(hi[..., pos] + np.maximum(d_lo, d_hi) + SLACK) + 1
    stick = np.asarray(may_stick)[..., None]
    new_lo = np.where(stick, np.minimum(new_lo, lo), new_lo)
    new_hi = np.where(stick, np.maximum(new_hi, hi), new_hi)
    top = np.array(grid.shape) - 1
    new_lo, new_hi = np.clip(new_lo, 0, top), np.clip(new_hi, 0, top)
    return np.minimum(new_lo, new_hi), new_hi  # every share off the grid: keep a valid box


def box_size(box: tuple) -> int:
    lo, hi = box
    return int(np.prod(hi - lo + 1))


def any_in(cells: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether any of the (nvx, nvy) bool `cells` lies in the velocity part of each box,
    for boxes (..., 4), through a summed-area table."""
    table = np.zeros((cells.shape[0] + 1, cells.shape[1] + 1), dtype=int)
    table[1:, 1:] = cells.cumsum(axis=0).cumsum(axis=1)
    a0, b0, a1, b1 = lo[..., 2], lo[..., 3], hi[..., 2] + 1, hi[..., 3] + 1
    return (table[a1, b1] - table[a0, b1] - table[a1, b0] + table[a0, b0]) > 0


def boxes(grid: Grid, inputs: Inputs, dt: float, first: tuple, stuck_cells: list, drift=(0.0, 0.0)) -> list:
    """Boxes for steps 0..K from the box `first` of p[0] ((4,) or (B, 4) bounds). stuck_cells[k]:
    (nvx, nvy) bool, the velocity cells whose mass may be unable to move in the move from step k;
    drift as in `next_box`."""
    out = [tuple(np.asarray(b) for b in first)]
    for stuck in stuck_cells:
        lo, hi = out[-1]
        out.append(next_box(grid, inputs, dt, out[-1], any_in(stuck, lo, hi), drift))
    return out


EMPTY = 1 << 30  # the bounds (EMPTY, -EMPTY) of a velocity row that holds no cell


def sheared(grid: Grid, inputs: Inputs, dt: float, first: tuple, stuck_cells: list, drift=None) -> list:
    """Sheared regions of steps 0..K for B vehicles, tighter than the boxes: the support of each
    road pair (x, vx) and (y, vy) is bounded row by row, a position range per velocity cell, so
    fast cells may sit further ahead than slow ones (in a box the spread of velocities widens the
    position range every step). The pairs move independently (ax drives x and vx, ay y and vy), so
    the support lies in the product of the two.

    first: (lo, hi) (B, 4) bounds of p[0]; stuck_cells as in `boxes`; drift (B, 2) m/s, the grid
    frames' velocities (None: the road frame). Returns per step (lo, n,
    x_start, y_start, foreseen): every row of a pair gets one width, the region's cells being
    (x_start[b, vx] + rx, y_start[b, vy] + ry, vx, vy) for rx < n[b, 0], ry < n[b, 1], vx in
    lo[b, 2] + [0, n[b, 2]), vy in lo[b, 3] + [0, n[b, 3]) (lo[:, :2] = 0); foreseen (B,) whether
    the step's velocity box allowed for stuck cells."""
    lo, hi = (np.asarray(b) for b in first)
    drift = np.zeros((len(lo), 2)) if drift is None else np.asarray(drift, dtype=float).reshape(len(lo), 2)
    pairs = []
    for pos, vel in ((0, 2), (1, 3)):  # per pair: tight position bounds per velocity row, (B, n_vel)
        rows = np.arange(grid.axes[vel].n)
        live = (rows >= lo[:, vel, None]) & (rows <= hi[:, vel, None])
        pairs.append((np.where(live, lo[:, pos, None], EMPTY), np.where(live, hi[:, pos, None], -EMPTY)))
    out = []
    for k in range(len(stuck_cells) + 1):
        out.append(_launch_form(grid, pairs, stuck_cells[k] if k < len(stuck_cells) else None))
        if k < len(stuck_cells):
            stick = out[-1][4]
            pairs = [_advance_rows(grid, inputs, dt, pos, vel, rows_lo, rows_hi, stick, drift[:, pos])
                     for (pos, vel), (rows_lo, rows_hi) in zip(((0, 2), (1, 3)), pairs)]
    return out


def _advance_rows(grid: Grid, inputs: Inputs, dt: float, pos: int, vel: int, rows_lo, rows_hi, stick, drift):
    """Row bounds after one move of dt: source row j under acceleration a lands on velocity rows
    j + floor(a dt / step) and the next (either side of a rounding, clamped to the axis), its
    positions shifted by the displacement (2 v_j + a dt) dt / 2 - drift dt as in `next_box` (drift
    (B,) m/s, each frame's velocity on this axis); stuck mass stays
    (where stick). The shift of the rows does not depend on j, so each (a, shift) is one slice of
    a target array padded by the largest shift; the padding folds onto the edge rows."""
    p_axis, v_axis = grid.axes[pos], grid.axes[vel]
    acc = (inputs.ax if pos == 0 else inputs.ay).centres
    n_vel = v_axis.n
    d = (displacement(v_axis.centres[None, None, :], acc[:, None, None], dt)
         - drift[None, :, None] * dt) / p_axis.step                                  # (n_a, B, n_vel) cells
    live = (rows_lo <= rows_hi)[None]
    src_lo = np.where(live, rows_lo[None] + np.floor(d - SLACK).astype(int), EMPTY)      # (n_a, B, n_vel)
    src_hi = np.where(live, rows_hi[None] + np.floor(d + SLACK).astype(int) + 1, -EMPTY)
    shift = acc * dt / v_axis.step
    first, last = np.floor(shift - SLACK).astype(int), np.floor(shift + SLACK).astype(int) + 1
    pad = int(max(np.abs(first).max(), np.abs(last).max()))
    ext_lo = np.full(rows_lo.shape[:1] + (n_vel + 2 * pad,), EMPTY)
    ext_hi = np.full(rows_hi.shape[:1] + (n_vel + 2 * pad,), -EMPTY)
    for a in range(len(acc)):
        for s in range(first[a], last[a] + 1):
            window = slice(pad + s, pad + s + n_vel)
            ext_lo[:, window] = np.minimum(ext_lo[:, window], src_lo[a])
            ext_hi[:, window] = np.maximum(ext_hi[:, window], src_hi[a])
    new_lo, new_hi = ext_lo[:, pad:pad + n_vel].copy(), ext_hi[:, pad:pad + n_vel].copy()
    new_lo[:, 0] = ext_lo[:, :pad + 1].min(axis=1)  # velocities beyond the axis clamp to its edge rows
    new_hi[:, 0] = ext_hi[:, :pad + 1].max(axis=1)
    new_lo[:, -1] = ext_lo[:, pad + n_vel - 1:].min(axis=1)
    new_hi[:, -1] = ext_hi[:, pad + n_vel - 1:].max(axis=1)
    stick = np.asarray(stick)[:, None]
    new_lo = np.where(stick, np.minimum(new_lo, rows_lo), new_lo)
    new_hi = np.where(stick, np.maximum(new_hi, rows_hi), new_hi)
    new_lo, new_hi = np.maximum(new_lo, 0), np.minimum(new_hi, p_axis.n - 1)
    empty = new_lo > new_hi
    return np.where(empty, EMPTY, new_lo), np.where(empty, -EMPTY, new_hi)


def _launch_form(grid: Grid, pairs: list, stuck):
    """(lo, n, x_start, y_start, foreseen) of row bounds `pairs` (see `sheared`)."""
    B = pairs[0][0].shape[0]
    lo, n = np.zeros((B, 4), dtype=int), np.zeros((B, 4), dtype=int)
    starts = []
    for (pos, vel), (rows_lo, rows_hi) in zip(((0, 2), (1, 3)), pairs):
        live = rows_lo <= rows_hi
        first = np.where(live.any(axis=1), live.argmax(axis=1), 0)
        last = np.where(live.any(axis=1), live.shape[1] - 1 - live[:, ::-1].argmax(axis=1), -1)
        width = np.where(live, rows_hi - rows_lo + 1, 0).max(axis=1)
        lo[:, vel], n[:, vel], n[:, pos] = first, last - first + 1, width
        starts.append(np.where(live, np.clip(np.minimum(rows_lo, grid.axes[pos].n - width[:, None]), 0, None), 0))
    n[(n == 0).any(axis=1)] = 0  # no cell in one pair: no cell at all
    foreseen = np.zeros(B, dtype=bool) if stuck is None else any_in(stuck, lo, lo + np.maximum(n, 1) - 1)
    return lo, n, starts[0], starts[1], foreseen
