"""`warpfrs data import-commonroad`: scenario files -> a folder of highD-format recordings, whole
or not at all (``warpfrs.outputs.atomic_folder``): the recordings are written into a hidden folder
beside the output, which takes the output's place once every file has been tried, so a run that
fails or is stopped leaves the folder as it was, and none is created when nothing converts."""
import os
import re

from predictor.data.commonroad.reading import commonroad_io, read_scenario
from predictor.data.commonroad.tracks import convert
from predictor.data.highd_writer import check_folder, write_recording
from predictor.data.plausibility import MAX_FRAME_RATE
from warpfrs.errors import InputError
from warpfrs.outputs import atomic_folder, atomic_write
from warpfrs.values import is_number, shown

INFO = {"locationId": 0, "speedLimit": -1, "month": "-", "weekDay": "-", "startTime": "-"}
SOURCES = "sources.csv"    # recording number -> source file name, scenario id
RECORDING_FILE = re.compile(r"\d+_(tracks|tracksMeta|recordingMeta)\.csv")


def import_files(paths, out_dir: str, frame_rate: int = 10, overwrite: bool = False,
                 report=None, progress: bool = True) -> list:
    """Convert the scenario files ``paths`` into highD-format recordings in ``out_dir``.

    Recording NN is the file at position NN of ``paths`` (from 1), so a number names the same
    input whatever else fails; ``out_dir/sources.csv`` maps each number to the file's name and
    scenario id. A file that cannot be converted is passed to ``report(path, reason)`` and left
    out, as is each track left out as implausible (``report(path, "obstacle N left out: ...")``).
    A folder that is not empty is refused unless ``overwrite`` (``check_folder``); then it ends
    holding this run's recordings and its other files (not the recordings of before).

    Returns (number, path, ``Converted``) per recording written; ``InputError`` when none was.
    """
    from tqdm import tqdm

    commonroad_io()
    if not (is_number(frame_rate) and 0 < frame_rate <= MAX_FRAME_RATE and float(frame_rate) % 5 == 0):
        raise InputError(f"--frame-rate must be a multiple of 5 Hz (the samples are 5 Hz) from 5 to "
                         f"{MAX_FRAME_RATE} Hz, got {shown(frame_rate)}")
    frame_rate = int(frame_rate)
    check_folder(out_dir, overwrite)
    report = report or (lambda path, reason: None)
    with atomic_folder(out_dir, carry=_kept) as staged:
        done, seen = [], {}
        for number, path in enumerate(tqdm(paths, desc="importing", unit="file",
                                           disable=not progress), start=1):
            real = os.path.realpath(path)
            try:
                if real in seen:
                    raise InputError(f"the same file as recording {seen[real]:02d}")
                result = convert(read_scenario(path), frame_rate)
            except InputError as exc:
                report(path, str(exc))
                continue
            for obstacle, reason in result.implausible:
                report(path, f"obstacle {obstacle} left out: {reason}")
            write_recording(staged, number, result.carriageways, result.upper_markings,
                            result.lower_markings, frame_rate, INFO)
            seen[real] = number
            done.append((number, path, result))
        if not done:
            raise InputError(f"none of the {len(paths)} files could be converted")
        _write_sources(staged, done)
    return done


def _kept(name: str) -> bool:
    """Whether an entry of the output folder stays when it is replaced: not a recording's file
    (``RECORDING_FILE``) nor ``SOURCES``."""
    return not RECORDING_FILE.fullmatch(name) and name != SOURCES


def _write_sources(folder: str, done: list) -> None:
    """``SOURCES``: recording, file name, scenario id of each recording written."""
    import csv

    with atomic_write(os.path.join(folder, SOURCES), "w") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(["recording", "file", "scenario_id"])
        writer.writerows([f"{n:02d}", os.path.basename(p), r.scenario_id] for n, p, r in done)
