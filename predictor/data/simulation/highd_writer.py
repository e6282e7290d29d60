"""Turn simulated observations into the three highD CSV files (``predictor.data.highd_format``).

Image layout: the upper carriageway's markings from y = ``TOP`` down, a ``MEDIAN`` gap, then the
lower carriageway's. Upper vehicles drive toward -x (drivingDirection 1), so the simulator's
frame is turned by 180 degrees: ``x_img = SECTION - (x - ENTRY)``, ``y_img = y_median_edge - w/2 -
y``; lower vehicles drive toward +x: ``x_img = x - ENTRY``, ``y_img = y_median_edge + w/2 + y``.
Velocities and accelerations are central differences of the simulated centre positions (exact
up to the integrator's step), turned the same way. ``laneId`` numbers the marking intervals from
the top of the image as highD does: 2.. for the upper lanes, one id for the median, then the lower
lanes. Neighbours (highD's definitions, from the driver's point of view): preceding / following
are the nearest vehicles ahead / behind in the same lane; on each adjacent lane "alongside"
overlaps the vehicle longitudinally, "preceding" / "following" are the nearest ones entirely
ahead / behind. ``dhw`` is the bumper-to-bumper gap to the preceding vehicle, ``thw = dhw /
speed``, ``ttc = dhw / closing speed`` when closing; 0 where undefined (highD's convention),
and -1 in tracksMeta when never defined.
"""
import os

import numpy as np

from predictor.data.highd_format import (LOWER, RECORDING_META_COLUMNS, TRACKS_COLUMNS,
                                         TRACKS_META_COLUMNS, UPPER, file_names)
from predictor.data.simulation.recording import ENTRY, FRAME_RATE, LANE_WIDTH, SECTION

TOP = 8.0     # m, y of the first upper marking in the image
MEDIAN = 2.0  # m between the two carriageways' inner markings

# printf formats of the tracks columns, in TRACKS_COLUMNS order
TRACKS_FORMATS = ("%d", "%d", "%.3f", "%.3f", "%.2f", "%.2f", "%.3f", "%.3f", "%.4f", "%.4f",
                  "%.2f", "%.2f", "%.3f", "%.3f", "%.3f", "%.3f") + ("%d",) * 9
NEIGHBOUR_COLUMNS = TRACKS_COLUMNS[16:24]


def markings(lanes: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower lane markings (m, image y, top to bottom) for (upper, lower) lane counts."""
    upper = TOP + LANE_WIDTH * np.arange(lanes[0] + 1)
    lower = upper[-1] + MEDIAN + LANE_WIDTH * np.arange(lanes[1] + 1)
    return upper, lower


def neighbours(frame, x, lane, length):
    """highD neighbour relations of every row, in the simulator frame (x forward, lane 0 leftmost).

    Args: per row ``frame``, ``x`` (m, centre), ``lane`` (int), ``length`` (m), rows of one
    carriageway. Returns (R, 8) row indices (-1: none) in NEIGHBOUR_COLUMNS order.
    """
    out = np.full((len(frame), 8), -1, dtype=np.int64)
    order = np.argsort(frame, kind="stable")
    for rows in np.split(order, np.flatnonzero(np.diff(frame[order])) + 1):
        dx = x[rows][None, :] - x[rows][:, None]            # (n, n) other minus ego, m
        reach = (length[rows][None, :] + length[rows][:, None]) / 2
        dlane = lane[rows][None, :] - lane[rows][:, None]
        np.fill_diagonal(dlane, 99)
        same = dlane == 0
        out[rows, 0] = _nearest(rows, same & (dx > 0), dx)
        out[rows, 1] = _nearest(rows, same & (dx < 0), -dx)
        for base, side in ((2, -1), (5, 1)):  # left = lane - 1, right = lane + 1
            on = dlane == side
            ahead, behind = on & (dx > reach), on & (dx < -reach)
            out[rows, base] = _nearest(rows, ahead, dx)
            out[rows, base + 1] = _nearest(rows, on & ~ahead & ~behind, np.abs(dx))
            out[rows, base + 2] = _nearest(rows, behind, -dx)
    return out


def _nearest(rows, mask, distance):
    """Per ego (matrix row), the row index of the masked other with the least distance, or -1."""
    d = np.where(mask, distance, np.inf)
    best = np.argmin(d, axis=1)
    return np.where(np.isfinite(d[np.arange(len(rows)), best]), rows[best], -1)


def carriageway_rows(obs, direction: int, lanes: int, upper_marks, lower_marks):
    """Tracks columns (except ``id`` and the neighbour ids) for one carriageway, rows sorted by
    (vehicle, frame); returns (columns dict of (R,) arrays, uid (R,), neighbour rows (R, 8))."""
    order = np.lexsort((obs.frame, obs.uid))
    frame, uid, pos = obs.frame[order], obs.uid[order], obs.position[order]
    dt = 1.0 / FRAME_RATE
    starts = np.flatnonzero(np.r_[True, uid[1:] != uid[:-1]])
    vel, acc = np.zeros_like(pos), np.zeros_like(pos)
    for a, b in zip(starts, np.r_[starts[1:], len(uid)]):
        assert np.all(np.diff(frame[a:b]) == 1), "a vehicle left the section and came back"
        if b - a >= 2:
            vel[a:b] = np.gradient(pos[a:b], dt, axis=0)
            acc[a:b] = np.gradient(vel[a:b], dt, axis=0)
    length = np.array([obs.drivers[u].length for u in uid])
    width = np.array([obs.drivers[u].width for u in uid])
    lane = np.clip(np.rint(pos[:, 1] / LANE_WIDTH), 0, lanes - 1).astype(np.int64)
    along = pos[:, 0] - ENTRY
    if direction == UPPER:
        sign, xc = -1.0, SECTION - along
        yc = upper_marks[-1] - LANE_WIDTH / 2 - pos[:, 1]
        lane_id = 2 + (lanes - 1 - lane)
    else:
        sign, xc = 1.0, along
        yc = lower_marks[0] + LANE_WIDTH / 2 + pos[:, 1]
        lane_id = len(upper_marks) + 1 + lane
    nb = neighbours(frame, pos[:, 0], lane, length)
    speed = vel[:, 0]
    pre = nb[:, 0]
    has_pre = pre >= 0
    dhw = np.where(has_pre, pos[pre, 0] - pos[:, 0] - (length[pre] + length) / 2, 0.0)
    closing = np.where(has_pre, speed - speed[pre], 0.0)
    cols = {
        "frame": frame, "x": xc - length / 2, "y": yc - width / 2, "width": length, "height": width,
        "xVelocity": sign * vel[:, 0], "yVelocity": sign * vel[:, 1],
        "xAcceleration": sign * acc[:, 0], "yAcceleration": sign * acc[:, 1],
        "frontSightDistance": SECTION - along, "backSightDistance": along,
        "dhw": dhw, "thw": np.where(has_pre, dhw / np.maximum(speed, 0.1), 0.0),
        "ttc": np.where(has_pre & (closing > 0), dhw / np.where(closing > 0, closing, 1.0), 0.0),
        "precedingXVelocity": np.where(has_pre, sign * vel[pre, 0], 0.0), "laneId": lane_id,
    }
    return cols, uid, nb


def write_recording(out_dir: str, recording: int, observations, lanes: tuple[int, int]) -> dict:
    """Write ``NN_tracks.csv``, ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv``; returns the
    recordingMeta values. ``observations`` = [upper, lower] ``recording.Observation``s."""
    upper_marks, lower_marks = markings(lanes)
    parts = []
    for obs, direction, n in zip(observations, (UPPER, LOWER), lanes):
        cols, uid, nb = carriageway_rows(obs, direction, n, upper_marks, lower_marks)
        parts.append((direction, obs, cols, uid, nb))
    # highD ids: in order of appearance (first frame), upper carriageway first on ties
    firsts = []
    for direction, obs, cols, uid, nb in parts:
        for u in np.unique(uid):
            firsts.append((int(cols["frame"][uid == u][0]), direction, int(u)))
    ids = {(d, u): i + 1 for i, (_, d, u) in enumerate(sorted(firsts))}
    tables, meta_rows = [], []
    for direction, obs, cols, uid, nb in parts:
        vid = np.array([ids[(direction, u)] for u in uid], dtype=np.int64)
        nbr_ids = np.where(nb >= 0, vid[np.maximum(nb, 0)], 0)
        table = np.empty((len(uid), len(TRACKS_COLUMNS)))
        for j, name in enumerate(TRACKS_COLUMNS):
            if name == "id":
                table[:, j] = vid
            elif name in NEIGHBOUR_COLUMNS:
                table[:, j] = nbr_ids[:, NEIGHBOUR_COLUMNS.index(name)]
            else:
                table[:, j] = cols[name]
        tables.append(table)
        meta_rows += _tracks_meta(table, direction, obs, uid)
    tracks = np.concatenate(tables) + 0.0  # + 0.0 turns -0.0 into 0.0 for the CSV
    tracks = tracks[np.lexsort((tracks[:, 0], tracks[:, 1]))]
    meta_rows.sort(key=lambda r: r[0])
    names = file_names(recording)
    header = ",".join(TRACKS_COLUMNS)
    np.savetxt(os.path.join(out_dir, names[0]), tracks, fmt=TRACKS_FORMATS, delimiter=",",
               header=header, comments="")
    _write_rows(os.path.join(out_dir, names[1]), TRACKS_META_COLUMNS, meta_rows)
    frames = int(tracks[:, 0].max()) if len(tracks) else 0
    n_trucks = sum(r[6] == "Truck" for r in meta_rows)
    rec = {"id": recording, "frameRate": FRAME_RATE, "locationId": 0, "speedLimit": -1,
           "month": "sim", "weekDay": "sim", "startTime": "00:00",
           "duration": round(frames / FRAME_RATE, 2),
           "totalDrivenDistance": round(sum(r[8] for r in meta_rows), 2),
           "totalDrivenTime": round(len(tracks) / FRAME_RATE, 2),
           "numVehicles": len(meta_rows), "numCars": len(meta_rows) - n_trucks,
           "numTrucks": n_trucks,
           "upperLaneMarkings": ";".join(f"{m:.2f}" for m in upper_marks),
           "lowerLaneMarkings": ";".join(f"{m:.2f}" for m in lower_marks)}
    _write_rows(os.path.join(out_dir, names[2]), RECORDING_META_COLUMNS,
                [[rec[c] for c in RECORDING_META_COLUMNS]])
    return rec


def _tracks_meta(table, direction: int, obs, uid) -> list[list]:
    """One tracksMeta row per vehicle of one carriageway's tracks table."""
    col = {name: j for j, name in enumerate(TRACKS_COLUMNS)}
    rows = []
    for u in np.unique(uid):
        t = table[uid == u]
        speed = np.abs(t[:, col["xVelocity"]])
        centre = t[:, col["x"]] + t[:, col["width"]] / 2
        defined = {k: t[t[:, col[k]] > 0, col[k]] for k in ("dhw", "thw", "ttc")}
        driver = obs.drivers[u]
        rows.append([int(t[0, col["id"]]), round(driver.length, 2), round(driver.width, 2),
                     int(t[0, 0]), int(t[-1, 0]), len(t), "Truck" if driver.is_truck else "Car",
                     direction, round(float(abs(centre[-1] - centre[0])), 2),
                     round(float(speed.min()), 3), round(float(speed.max()), 3),
                     round(float(speed.mean()), 3)]
                    + [round(float(v.min()), 3) if len(v) else -1 for v in defined.values()]
                    + [int(np.count_nonzero(np.diff(t[:, col["laneId"]])))])
    return rows


def _write_rows(path: str, columns, rows) -> None:
    """A small CSV file with a header row."""
    with open(path, "w") as f:
        f.write(",".join(columns) + "\n")
        for r in rows:
            f.write(",".join(str(v) for v in r) + "\n")
