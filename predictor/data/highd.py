"""Reader of highD recordings (``NN_tracks.csv``, ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv``).

Values are kept as in the files (image frame, see ``highd_format``); ``road_frame`` converts them.
Only the columns used downstream are required; a missing file, a missing column or a value that
is not a number (or not finite, or not an integer where one is needed, or out of range) raises
``InputError`` naming the file, the column and the row (data rows count from 1, the header is
line 1 of the file). So does a file that is cut short or damaged: not UTF-8 (a byte-order mark is
allowed), a last line without a newline, a row whose number of fields differs from the header's,
a tracks file without data rows, a vehicle of tracksMeta without rows in the tracks file or with
other first and last frames than its ``initialFrame`` and ``finalFrame``.
"""
import csv
import glob
import io
import itertools
import os
import re
from dataclasses import dataclass

import numpy as np

from predictor.constants import INTEGER_LIMIT
from predictor.data.highd_format import LOWER, UPPER, file_names
from warpfrs.errors import InputError

TRACKS_USED = ("frame", "id", "x", "y", "xVelocity", "yVelocity", "xAcceleration", "yAcceleration")
TRACKS_INTEGER = ("frame", "id")
META_USED = ("id", "width", "height", "class", "drivingDirection")
META_FRAMES = ("initialFrame", "finalFrame")  # optional: when present, each track must span exactly these
RECORDING_USED = ("id", "frameRate", "upperLaneMarkings", "lowerLaneMarkings")


@dataclass
class Track:
    """One vehicle as recorded (image frame, metres, seconds; arrays over its T frames)."""

    id: int
    direction: int           # 1: upper lanes, toward -x; 2: lower lanes, toward +x
    vehicle_class: str       # "Car", "Truck", ...
    length: float            # m along x (highD ``width``)
    width: float             # m along y (highD ``height``)
    frame: np.ndarray        # (T,) int, consecutive
    corner: np.ndarray       # (T, 2) m, upper-left corner of the bounding box
    velocity: np.ndarray     # (T, 2) m/s
    acceleration: np.ndarray  # (T, 2) m/s^2


@dataclass
class Recording:
    """One recording: its meta data and its tracks."""

    id: int
    path: str                  # the tracks file, for messages
    frame_rate: float          # Hz
    upper_markings: np.ndarray  # (n + 1,) m, image y, top to bottom
    lower_markings: np.ndarray  # (m + 1,) m
    tracks: list


def recording_numbers(folder: str) -> list[int]:
    """Numbers NN of the ``NN_recordingMeta.csv`` files in ``folder``, ascending."""
    if not os.path.isdir(folder):
        raise InputError(f"{folder}: no such folder")
    names = glob.glob(os.path.join(folder, "*_recordingMeta.csv"))
    numbers = sorted(int(m.group(1)) for n in names
                     if (m := re.fullmatch(r"(\d+)_recordingMeta\.csv", os.path.basename(n))))
    if not numbers:
        raise InputError(f"{folder}: no NN_recordingMeta.csv files (not a highD folder?)")
    return numbers


def read_recording(folder: str, number: int) -> Recording:
    """Read recording ``number`` of ``folder``."""
    tracks_path, meta_path, rec_path = (os.path.join(folder, n) for n in file_names(number))
    rec = _read_small(rec_path, RECORDING_USED)
    if len(rec) != 1:
        raise InputError(f"{rec_path}: expected one data row, found {len(rec)}")
    rec = rec[0]
    frame_rate = _number(rec_path, "frameRate", 1, rec["frameRate"], positive=True)
    upper = _markings(rec_path, "upperLaneMarkings", rec["upperLaneMarkings"])
    lower = _markings(rec_path, "lowerLaneMarkings", rec["lowerLaneMarkings"])
    meta = {}
    for row_no, row in enumerate(_read_small(meta_path, META_USED), start=1):
        vid = int(_number(meta_path, "id", row_no, row["id"], integer=True))
        direction = int(_number(meta_path, "drivingDirection", row_no, row["drivingDirection"],
                                integer=True))
        if direction not in (UPPER, LOWER):
            raise InputError(f"{meta_path}, row {row_no}, column drivingDirection: "
                             f"{row['drivingDirection']!r} is neither 1 nor 2")
        span = (tuple(int(_number(meta_path, c, row_no, row[c], integer=True)) for c in META_FRAMES)
                if all(c in row for c in META_FRAMES) else None)
        meta[vid] = (direction, row["class"],
                     _number(meta_path, "width", row_no, row["width"], positive=True),
                     _number(meta_path, "height", row_no, row["height"], positive=True), span)
    table = _read_numeric(tracks_path, TRACKS_USED)
    tracks = _split_tracks(tracks_path, table, meta, meta_path)
    return Recording(int(_number(rec_path, "id", 1, rec["id"], integer=True)), tracks_path,
                     frame_rate, upper, lower, tracks)


def read_folder(folder: str) -> list[Recording]:
    """All recordings of ``folder``, by number."""
    return [read_recording(folder, n) for n in recording_numbers(folder)]


def _read_text(path: str) -> str:
    """The text of a CSV file: UTF-8 (a byte-order mark is dropped), ending with a newline (a file
    cut short ends inside its last line)."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    with open(path, "rb") as f:
        raw = f.read()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})") from None
    if text and not text.endswith("\n"):
        rows = text.count("\n")  # complete lines: the header and rows - 1 data rows
        where = f"row {rows}" if rows else "the header"
        raise InputError(f"{path}, {where}: the last line ends without a newline (the file is cut short?)")
    return text


def _header(path: str, line: str, used) -> list[str]:
    """The header ``line`` of ``path``, checked to contain the ``used`` columns."""
    header = [h.strip() for h in next(csv.reader([line]))]
    missing = [c for c in used if c not in header]
    if missing:
        raise InputError(f"{path}: missing column {missing[0]!r}")
    return header


def _read_small(path: str, used) -> list[dict]:
    """Rows of a small CSV file (meta data) as dicts of strings."""
    text = _read_text(path)
    header = _header(path, text.partition("\n")[0], used)
    out = []
    for row_no, row in enumerate(list(csv.reader(io.StringIO(text)))[1:], start=1):
        if len(row) != len(header):
            raise InputError(f"{path}, row {row_no}: {len(row)} fields, the header has "
                             f"{len(header)}")
        out.append({h: v.strip() for h, v in zip(header, row)})
    return out


def _read_numeric(path: str, used) -> dict:
    """The ``used`` columns of a large all-numeric CSV file as float64 arrays (fast path: loadtxt;
    when it fails, a row-by-row scan finds the offending cell for the message). Every row must
    have the header's number of fields, and one row at least."""
    lines = _read_text(path).split("\n")  # data row i is lines[i]; the last line is empty
    header = _header(path, lines[0], used)
    rows = _check_fields(path, lines, len(header))  # the line of each data row (loadtxt skips blank lines)
    cols = [header.index(c) for c in used]
    try:
        data = np.loadtxt(lines, delimiter=",", skiprows=1, usecols=cols, ndmin=2)
    except ValueError as exc:
        _locate_bad_cell(path, lines, header, used)
        raise InputError(f"{path}: {exc}") from None
    for j, name in enumerate(used):
        integer = name in TRACKS_INTEGER
        bad = ~np.isfinite(data[:, j])
        if integer:
            bad |= (data[:, j] != np.round(data[:, j])) | (np.abs(data[:, j]) > INTEGER_LIMIT)
        if bad.any():
            row_no = int(rows[np.flatnonzero(bad)[0]])
            _number(path, name, row_no, next(csv.reader([lines[row_no]]))[header.index(name)], integer=integer)
    return {name: data[:, j] for j, name in enumerate(used)}


def _check_fields(path: str, lines: list[str], fields: int) -> np.ndarray:
    """The indices in ``lines`` of the data rows (``lines[1:]``, blank lines aside), or ``InputError``
    unless each holds ``fields`` comma-separated fields and one row at least exists."""
    commas = np.fromiter(map(str.count, lines, itertools.repeat(",")), dtype=np.int64, count=len(lines))
    blank = np.zeros(len(lines), dtype=bool)
    blank[[i for i in np.flatnonzero(commas == 0) if not lines[i].strip()]] = True
    bad = np.flatnonzero((commas != fields - 1) & ~blank)
    bad = bad[bad > 0]  # line 0 is the header
    if len(bad):
        raise InputError(f"{path}, row {bad[0]}: {commas[bad[0]] + 1} fields, the header has {fields}")
    if blank[1:].all():
        raise InputError(f"{path}: no data rows, only a header")
    return np.flatnonzero(~blank[1:]) + 1


def _locate_bad_cell(path: str, lines: list[str], header: list[str], used) -> None:
    """Raise ``InputError`` for the first data row of ``lines`` whose ``used`` cells are not numbers."""
    for row_no, row in enumerate(csv.reader(lines[1:]), start=1):
        for name in used if row else ():  # blank lines hold no cells
            _number(path, name, row_no, row[header.index(name)])


def _number(path, column, row_no, text, integer=False, positive=False) -> float:
    """``text`` as a float, or ``InputError`` naming the file, column and row; an integer beyond
    ``INTEGER_LIMIT`` is refused as given (float64 would change it)."""
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{path}, row {row_no}, column {column}: {text!r} is not a "
                         f"number") from None
    if (not np.isfinite(value) or (integer and (value != round(value) or abs(value) > INTEGER_LIMIT))
            or (positive and value <= 0)):
        kind = ("an integer (of magnitude at most 2^53)" if integer else "a positive number" if positive
                else "a finite number")
        raise InputError(f"{path}, row {row_no}, column {column}: {text!r} is not {kind}")
    return value


def _markings(path, column, text) -> np.ndarray:
    """';'-separated lane marking y values (m), at least two, increasing."""
    values = np.array([_number(path, column, 1, t) for t in text.split(";")])
    if len(values) < 2 or np.any(np.diff(values) <= 0):
        raise InputError(f"{path}, row 1, column {column}: {text!r} is not an increasing list of "
                         f"at least two y values")
    return values


def _split_tracks(path: str, table: dict, meta: dict, meta_path: str) -> list[Track]:
    """Group the tracks table by vehicle (rows sorted by id, then frame); every vehicle of
    tracksMeta must have rows, spanning its initialFrame .. finalFrame where those are given."""
    ids = table["id"].astype(np.int64)
    frames = table["frame"].astype(np.int64)
    order = np.lexsort((frames, ids))
    ids, frames = ids[order], frames[order]
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    tracks = []
    for a, b in zip(starts, np.r_[starts[1:], len(ids)]):
        vid = int(ids[a])
        if vid not in meta:
            row_no = int(order[a]) + 1
            raise InputError(f"{path}, row {row_no}, column id: vehicle {vid} is not in tracksMeta")
        gaps = np.flatnonzero(np.diff(frames[a:b]) != 1)
        if len(gaps):
            row_no = int(order[a + gaps[0] + 1]) + 1
            raise InputError(f"{path}, row {row_no}, column frame: frames of vehicle {vid} are not "
                             f"consecutive")
        rows = order[a:b]
        direction, cls, length, width, span = meta[vid]
        if span is not None and span != (int(frames[a]), int(frames[b - 1])):
            raise InputError(f"{path}: vehicle {vid} has frames {frames[a]}..{frames[b - 1]}, {meta_path} "
                             f"says {span[0]}..{span[1]} (a file cut short?)")
        tracks.append(Track(
            id=vid, direction=direction, vehicle_class=cls, length=length, width=width,
            frame=frames[a:b],
            corner=np.stack([table["x"][rows], table["y"][rows]], axis=1),
            velocity=np.stack([table["xVelocity"][rows], table["yVelocity"][rows]], axis=1),
            acceleration=np.stack([table["xAcceleration"][rows], table["yAcceleration"][rows]],
                                  axis=1)))
    missing = sorted(set(meta) - {t.id for t in tracks})
    if missing:
        named = ", ".join(map(str, missing[:10])) + (f" and {len(missing) - 10} more" if len(missing) > 10 else "")
        raise InputError(f"{meta_path}: {len(missing)} vehicle(s) without rows in {path}: {named}")
    return tracks
