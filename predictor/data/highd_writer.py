"""Write highD-format recordings (``highd_format``) from road-frame tracks, every official column.

The input is what ``road_frame`` gives back: per carriageway, vehicle centres in its road frame
(x along the driving direction, y to the driver's left from the right edge marking), velocities,
accelerations and lane numbers (0 = rightmost). This module inverts ``road_frame``'s map into the
image frame (x to the right, y downward, upper-left corner of the box):

    direction 2 (lower lanes, toward +x): x_c =  x, y_c = y_right - y, (xV, yV) = ( vx, -vy)
    direction 1 (upper lanes, toward -x): x_c = -x, y_c = y_right + y, (xV, yV) = (-vx,  vy)

with ``y_right`` the carriageway's right edge marking (the last lower marking, the first upper
one); so a recording written here and read back by ``highd`` + ``road_frame`` returns the input
positions (to the 1 mm of the CSV's ``%.3f``) and velocities.

Derived columns follow highD's definitions, from the driver's point of view. Neighbours:
preceding / following are the nearest vehicles ahead / behind in the same lane; on each adjacent
lane "alongside" overlaps the vehicle longitudinally, "preceding" / "following" are the nearest
ones entirely ahead / behind. ``dhw`` is the bumper-to-bumper gap to the preceding vehicle,
``thw = dhw / speed``, ``ttc = dhw / closing speed`` when closing; 0 where undefined (highD's
convention), and -1 in tracksMeta when never defined. ``laneId`` numbers the marking intervals
from the top of the image as highD does: 2.. for the upper lanes, one id for the median, then the
lower lanes. ``frontSightDistance`` / ``backSightDistance`` are the distances to the ends of the
section in view. Vehicle ids are 1.. in order of first appearance (upper carriageway first on a
tie).

Files are written atomically (``warpfrs.outputs.atomic_write``), ``NN_recordingMeta.csv`` last:
the reader lists recordings by that file, so a recording is either complete or absent.
"""
import os
import re
from dataclasses import dataclass

import numpy as np

from predictor.data.highd_format import RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS, UPPER, file_names
from warpfrs.errors import InputError
from warpfrs.outputs import atomic_write, check_parent

TOP = 8.0     # m, image y of the first upper marking
MEDIAN = 2.0  # m between the two carriageways' inner markings

# printf formats of the tracks columns, in TRACKS_COLUMNS order
TRACKS_FORMATS = ("%d", "%d", "%.3f", "%.3f", "%.2f", "%.2f", "%.3f", "%.3f", "%.4f", "%.4f",
                  "%.2f", "%.2f", "%.3f", "%.3f", "%.3f", "%.3f") + ("%d",) * 9
NEIGHBOUR_COLUMNS = TRACKS_COLUMNS[16:24]
# recordingMeta values the caller provides; the others are computed from the tracks
RECORDING_INFO = ("locationId", "speedLimit", "month", "weekDay", "startTime")


@dataclass
class CarriagewayTracks:
    """The vehicles of one carriageway in its road frame (``road_frame``); R rows, any order."""

    direction: int            # 1: upper lanes (toward -x), 2: lower lanes (toward +x)
    frame: np.ndarray         # (R,) int, consecutive per vehicle
    vehicle: np.ndarray       # (R,) int, the vehicle's key within the carriageway
    position: np.ndarray      # (R, 2) m, centre
    velocity: np.ndarray      # (R, 2) m/s
    acceleration: np.ndarray  # (R, 2) m/s^2
    lane: np.ndarray          # (R,) int, 0 = rightmost lane
    sizes: dict               # vehicle key -> (length m, width m, is_truck)
    section: tuple            # (x_begin, x_end) m, road-frame x range in view


def layout_markings(lanes: tuple[int, int], widths: tuple[float, float]):
    """Upper and lower lane markings (m, image y, top to bottom) for (upper, lower) lane counts
    and lane widths (m): the upper carriageway from y = ``TOP`` down, a ``MEDIAN`` gap, then the
    lower one."""
    upper = TOP + widths[0] * np.arange(lanes[0] + 1)
    lower = upper[-1] + MEDIAN + widths[1] * np.arange(lanes[1] + 1)
    return upper, lower


def neighbours(frame, x, lane, length):
    """highD neighbour relations of every row of one carriageway.

    Args: per row ``frame``, ``x`` (m, centre, road frame), ``lane`` (int, 0 = rightmost, so the
    driver's left lane is ``lane + 1``), ``length`` (m). Returns (R, 8) row indices (-1: none) in
    NEIGHBOUR_COLUMNS order.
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
        for base, side in ((2, 1), (5, -1)):  # left = lane + 1, right = lane - 1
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


def carriageway_columns(cw: CarriagewayTracks, upper_marks, lower_marks):
    """Tracks columns (except ``id`` and the neighbour ids) of one carriageway, rows sorted by
    (vehicle, frame); returns (columns dict of (R,) arrays, vehicle keys (R,), neighbour rows
    (R, 8))."""
    order = np.lexsort((cw.frame, cw.vehicle))
    frame, key = cw.frame[order], cw.vehicle[order]
    pos, vel, acc = cw.position[order], cw.velocity[order], cw.acceleration[order]
    lane = cw.lane[order]
    length = np.array([cw.sizes[k][0] for k in key], dtype=float)
    width = np.array([cw.sizes[k][1] for k in key], dtype=float)
    lanes = len(upper_marks if cw.direction == UPPER else lower_marks) - 1
    if cw.direction == UPPER:
        flip = np.array([-1.0, 1.0])
        xc, yc = -pos[:, 0], upper_marks[0] + pos[:, 1]
        lane_id = 2 + lane
    else:
        flip = np.array([1.0, -1.0])
        xc, yc = pos[:, 0], lower_marks[-1] - pos[:, 1]
        lane_id = len(upper_marks) + 1 + (lanes - 1 - lane)
    img_vel, img_acc = vel * flip, acc * flip
    nb = neighbours(frame, pos[:, 0], lane, length)
    speed = vel[:, 0]
    pre = nb[:, 0]
    has_pre = pre >= 0
    dhw = np.where(has_pre, pos[pre, 0] - pos[:, 0] - (length[pre] + length) / 2, 0.0)
    closing = np.where(has_pre, speed - speed[pre], 0.0)
    begin, end = cw.section
    cols = {
        "frame": frame, "x": xc - length / 2, "y": yc - width / 2, "width": length, "height": width,
        "xVelocity": img_vel[:, 0], "yVelocity": img_vel[:, 1],
        "xAcceleration": img_acc[:, 0], "yAcceleration": img_acc[:, 1],
        "frontSightDistance": end - pos[:, 0], "backSightDistance": pos[:, 0] - begin,
        "dhw": dhw, "thw": np.where(has_pre, dhw / np.maximum(speed, 0.1), 0.0),
        "ttc": np.where(has_pre & (closing > 0), dhw / np.where(closing > 0, closing, 1.0), 0.0),
        "precedingXVelocity": np.where(has_pre, img_vel[pre, 0], 0.0), "laneId": lane_id,
    }
    return cols, key, nb


def write_recording(out_dir: str, recording: int, carriageways, upper_marks, lower_marks,
                    frame_rate: float, info: dict) -> dict:
    """Write ``NN_tracks.csv``, ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv`` into ``out_dir``.

    Args:
        recording: the number NN (also recordingMeta's ``id``).
        carriageways: ``CarriagewayTracks`` (an upper and / or a lower one).
        upper_marks, lower_marks: (n + 1,), (m + 1,) m, image y of the markings, top to bottom.
        frame_rate: Hz; frames count from 1 (``duration`` = last frame / frame rate).
        info: recordingMeta values of ``RECORDING_INFO``.

    Returns the recordingMeta values.
    """
    parts = [(cw, *carriageway_columns(cw, upper_marks, lower_marks)) for cw in carriageways]
    ids = vehicle_ids(carriageways)
    tables, meta_rows = [], []
    for cw, cols, key, nb in parts:
        vid = np.array([ids[(cw.direction, k)] for k in key], dtype=np.int64)
        nbr_ids = np.where(nb >= 0, vid[np.maximum(nb, 0)], 0)
        table = np.empty((len(key), len(TRACKS_COLUMNS)))
        for j, name in enumerate(TRACKS_COLUMNS):
            if name == "id":
                table[:, j] = vid
            elif name in NEIGHBOUR_COLUMNS:
                table[:, j] = nbr_ids[:, NEIGHBOUR_COLUMNS.index(name)]
            else:
                table[:, j] = cols[name]
        tables.append(table)
        meta_rows += _tracks_meta(table, cw, key)
    tracks = np.concatenate(tables) + 0.0  # + 0.0 turns -0.0 into 0.0 for the CSV
    tracks = tracks[np.lexsort((tracks[:, 0], tracks[:, 1]))]
    meta_rows.sort(key=lambda r: r[0])
    names = [os.path.join(out_dir, n) for n in file_names(recording)]
    with atomic_write(names[0], "w") as fh:
        np.savetxt(fh, tracks, fmt=TRACKS_FORMATS, delimiter=",", header=",".join(TRACKS_COLUMNS),
                   comments="")
    _write_rows(names[1], TRACKS_META_COLUMNS, meta_rows)
    frames = int(tracks[:, 0].max()) if len(tracks) else 0
    n_trucks = sum(r[6] == "Truck" for r in meta_rows)
    rec = {"id": recording, "frameRate": frame_rate, **{k: info[k] for k in RECORDING_INFO},
           "duration": round(frames / frame_rate, 2),
           "totalDrivenDistance": round(sum(r[8] for r in meta_rows), 2),
           "totalDrivenTime": round(len(tracks) / frame_rate, 2),
           "numVehicles": len(meta_rows), "numCars": len(meta_rows) - n_trucks,
           "numTrucks": n_trucks,
           "upperLaneMarkings": ";".join(f"{m:.2f}" for m in upper_marks),
           "lowerLaneMarkings": ";".join(f"{m:.2f}" for m in lower_marks)}
    _write_rows(names[2], RECORDING_META_COLUMNS, [[rec[c] for c in RECORDING_META_COLUMNS]])
    return rec


def vehicle_ids(carriageways) -> dict:
    """(direction, vehicle key) -> the vehicle's id in the recording ``write_recording`` writes from
    ``carriageways``: 1.. in order of first appearance, the upper carriageway first on a tie."""
    firsts = sorted((int(cw.frame[cw.vehicle == k].min()), cw.direction, int(k))
                    for cw in carriageways for k in np.unique(cw.vehicle))
    return {(d, k): i + 1 for i, (_, d, k) in enumerate(firsts)}


def _tracks_meta(table, cw: CarriagewayTracks, key) -> list[list]:
    """One tracksMeta row per vehicle of one carriageway's tracks table."""
    col = {name: j for j, name in enumerate(TRACKS_COLUMNS)}
    rows = []
    for k in np.unique(key):
        t = table[key == k]
        speed = np.abs(t[:, col["xVelocity"]])
        centre = t[:, col["x"]] + t[:, col["width"]] / 2
        defined = {c: t[t[:, col[c]] > 0, col[c]] for c in ("dhw", "thw", "ttc")}
        length, width, is_truck = cw.sizes[k]
        rows.append([int(t[0, col["id"]]), round(length, 2), round(width, 2),
                     int(t[0, 0]), int(t[-1, 0]), len(t), "Truck" if is_truck else "Car",
                     cw.direction, round(float(abs(centre[-1] - centre[0])), 2),
                     round(float(speed.min()), 3), round(float(speed.max()), 3),
                     round(float(speed.mean()), 3)]
                    + [round(float(v.min()), 3) if len(v) else -1 for v in defined.values()]
                    + [int(np.count_nonzero(np.diff(t[:, col["laneId"]])))])
    return rows


def _write_rows(path: str, columns, rows) -> None:
    """A small CSV file with a header row, written atomically."""
    with atomic_write(path, "w") as f:
        f.write(",".join(columns) + "\n")
        for r in rows:
            f.write(",".join(str(v) for v in r) + "\n")


def check_folder(folder: str, overwrite: bool = False, flag: str = "-o",
                 remedy: str = "--overwrite replaces them") -> list:
    """Check, before any work, that a new set of recordings may go into ``folder``: a new folder (its
    missing parents made with it, ``warpfrs.outputs.check_parent``), an empty folder, or with
    ``overwrite`` any folder, never a symbolic link (the recordings would land elsewhere than
    named); InputError naming ``flag`` otherwise (``remedy`` says what to do), since a data set of
    two runs mixed is worse than none.
    Returns the recording files already there, recordingMeta files first (removing them in this
    order never leaves a listed but incomplete recording; ``remove_others``)."""
    if os.path.islink(os.path.normpath(folder)):
        raise InputError(f"{flag} {folder}: is a symbolic link; name the folder itself")
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise InputError(f"{flag} {folder}: exists and is not a folder")
    check_parent(folder, flag)
    entries = sorted(os.listdir(folder)) if os.path.isdir(folder) else []
    held = [n for n in entries if re.fullmatch(r"\d+_(tracks|tracksMeta|recordingMeta)\.csv", n)]
    if entries and not overwrite:
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise InputError(f"{flag} {folder}: already holds {'recordings' if held else 'files'} ({shown}); {remedy}")
    return sorted(held, key=lambda n: (not n.endswith("_recordingMeta.csv"), n))


def remove_others(folder: str, before: list[str], numbers) -> None:
    """Remove the recording files of ``before`` (``check_folder``) that recordings ``numbers`` did not
    write again, so that the folder holds one run's recordings only."""
    written = {name for n in numbers for name in file_names(n)}
    for name in before:
        if name not in written:
            os.remove(os.path.join(folder, name))
