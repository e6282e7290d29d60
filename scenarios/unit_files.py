"""The unit files of a run under `--out DIR` (`scenarios.execution`): what is written, and what a
resumed run accepts.

A unit file `DIR/<key>.json` holds the unit's key, the run's fingerprint, the unit's result and a
digest of those three (SHA-256 of their canonical JSON). The **fingerprint** digests the arguments
that decide the units' results and the content (SHA-256) of every input file the units read: the
recordings' CSV files and the predictor's checkpoints. So a recording replaced in place, or
weights retrained to the same path, make the old unit files another run's. Every input is read
once more per run for this.

A resumed run takes a file only when it is a JSON object of that shape, its key is the unit's (a
file copied under another unit's name is refused), its fingerprint is this run's, its digest
matches (a file edited, cut short, re-keyed or of another version is refused) and the unit's
`check` accepts its result (its sizes and what the driver already knows of it, e.g. the drawn
vehicle-times and ghost outcomes of a calibration chunk: a file re-keyed and re-digested by
hand). Each refusal is one line that names the file and says what to do; nothing runs before
every file has been checked.
An output file of the command (`--json`) may not be one of the unit files: they are the run's
inputs when it is resumed.
"""
import hashlib
import json
import os

from warpfrs.errors import InputError

FORMAT = 2          # of the unit files, part of the fingerprint: files of another format are refused
FIELDS = ("key", "fingerprint", "result")
CHUNK = 1 << 20     # bytes read at a time when digesting an input


def fingerprint(config: dict, inputs=()) -> str:
    """A short digest of the arguments `config` that decide the units' results (JSON, keys sorted)
    and of the content of each file of `inputs` (paths)."""
    contents = {os.path.abspath(path): file_digest(path) for path in inputs}
    text = json.dumps({"format": FORMAT, "config": config, "inputs": contents}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def file_digest(path: str) -> str:
    """The SHA-256 of the file at `path`; InputError naming it when it cannot be read."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            while block := fh.read(CHUNK):
                digest.update(block)
    except OSError as exc:
        raise InputError(f"{path}: cannot be read ({exc.strerror})") from None
    return digest.hexdigest()


def path_of(out: str, key: str) -> str:
    return os.path.join(out, f"{key}.json")


def check_outputs(out: str, keys: list, outputs) -> None:
    """InputError when one of the (flag, path) `outputs` would be the unit file of one of `keys` in
    the folder `out`."""
    files = {os.path.abspath(path_of(out, key)): key for key in keys}
    for flag, path in outputs:
        if path is not None and os.path.abspath(path) in files:
            raise InputError(f"{flag} {path}: is the unit file of unit {files[os.path.abspath(path)]} in --out "
                             f"{out}; name another file")


def finished(units: list, stamp: str, out: str, resume: bool) -> dict:
    """key -> result of the `units` (`scenarios.execution.Unit`) already in `out` (None: no folder);
    InputError for a file found without `resume`, of another run, not as written, or with a result
    its unit's `check` refuses (module docstring)."""
    if out is None:
        return {}
    found = [unit for unit in units if os.path.isfile(path_of(out, unit.key))]
    if found and not resume:
        raise InputError(f"--out {out}: holds {len(found)} unit files of a run already; add --resume to continue "
                         f"it, or name another folder")
    return {unit.key: _read(path_of(out, unit.key), unit, stamp) for unit in found}


def write(out: str, key: str, stamp: str, result: dict) -> None:
    """The unit file of `key` in `out`, atomically."""
    from warpfrs.outputs import atomic_write

    stored = json.loads(json.dumps({"key": key, "fingerprint": stamp, "result": result}))
    with atomic_write(path_of(out, key), "w") as fh:
        json.dump({**stored, "digest": _digest(stored)}, fh)


def _read(path: str, unit, stamp: str) -> dict:
    """The result in the unit file `path` of `unit` of the run `stamp`; InputError otherwise."""
    remove, key = "remove it (the unit then runs again), or name another --out", unit.key
    try:
        with open(path, "rb") as fh:
            stored = json.loads(fh.read().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        raise InputError(f"--resume: {path} is not a unit file (not JSON, or cut short); {remove}") from None
    if not (isinstance(stored, dict) and set(stored) == {*FIELDS, "digest"} and isinstance(stored["result"], dict)):
        raise InputError(f"--resume: {path} is not a unit file of this version of warpfrs; {remove}")
    if stored["key"] != key:
        raise InputError(f"--resume: {path} holds unit {stored['key']!r}, not {key!r} (a copied or renamed file); "
                         f"{remove}")
    if stored["fingerprint"] != stamp:
        raise InputError(f"--resume: {path} was written with other arguments or inputs (fingerprint "
                         f"{stored['fingerprint']}, this run {stamp}); repeat those, or name another --out")
    if stored["digest"] != _digest({name: stored[name] for name in FIELDS}):
        raise InputError(f"--resume: {path} was changed after it was written; {remove}")
    if unit.check is not None:
        try:
            unit.check(stored["result"])
        except InputError as exc:
            raise InputError(f"--resume: {path} holds no result of unit {key} ({exc}); {remove}") from None
    return stored["result"]


def _digest(stored: dict) -> str:
    return hashlib.sha256(json.dumps(stored, sort_keys=True).encode()).hexdigest()
