"""What counts as a number in a case file or an API argument, and how a JSON file is read,
checked in one place.

A number is an int or float (Python or NumPy), never a bool or a string, and finite; an array of
numbers has a numeric dtype (not bool, string or object) and the expected shape. Anything else
is an `InputError` naming the key, so that `"0.55"`, `true` or 1e400 never turn into values. An
integer too large for a float (10**400) is not a number either; messages show at most 60
characters of a value.

A JSON file (`read_json`) is read up to a size limit, must be UTF-8 (a byte-order mark is
allowed), nest no deeper than Python's parser goes and hold no NaN or Infinity; every failure is
one `InputError` naming the file, or for a NaN or Infinity the key that holds it.
"""
import json

import numpy as np

from warpfrs.errors import InputError

NUMBER_TYPES = (int, float, np.integer, np.floating)


def is_number(value) -> bool:
    """Whether `value` is a finite int or float (Python or NumPy scalar), not a bool."""
    if not isinstance(value, NUMBER_TYPES) or isinstance(value, (bool, np.bool_)):
        return False
    try:
        return bool(np.isfinite(float(value)))
    except OverflowError:  # an int beyond float range
        return False


def number(value, key: str, positive: bool = False) -> float:
    """`value` as a float, or InputError naming `key` ("must be a (positive) finite number")."""
    if not is_number(value) or (positive and value <= 0):
        kind = "a positive number" if positive else "a finite number"
        raise InputError(f"{key}: must be {kind}, got {shown(value)}")
    return float(value)


def integer(value, key: str, minimum: int = 1) -> int:
    """`value` as an int >= minimum (Python or NumPy integer, not a bool, within float range), or
    InputError."""
    if not isinstance(value, (int, np.integer)) or not is_number(value) or value < minimum:
        raise InputError(f"{key}: must be an integer >= {minimum}, got {shown(value)}")
    return int(value)


SEED_MAX = 2**63 - 1  # the largest seed every seeded library here takes (NumPy, torch)


def integer_option(low: int, high: int):
    """An argparse `type` for an integer option from `low` to `high`, checked when the command line
    is parsed: "3" -> 3; a fraction, "1e9", a sign where none fits or a number out of range is a
    usage error naming the option (one line, exit status 2), before anything is read or allocated.
    Every seed and count option of the commands goes through it (`seed_option` for the seeds)."""
    import argparse

    def integer(text: str) -> int:
        try:
            value = int(text, 10)
        except (TypeError, ValueError):
            value = None
        if value is None or not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be an integer from {low:,} to {high:,}, got {shown(text)}")
        return value

    return integer


def max_processes() -> int:
    """The most processes (or threads) a command starts: 4 per core (beyond, they only compete for
    the cores)."""
    import os

    return 4 * (os.cpu_count() or 1)


def seed_option():
    """The argparse `type` of a `--seed` option: 0 .. `SEED_MAX`."""
    return integer_option(0, SEED_MAX)


def numbers(value, key: str, shape: tuple) -> np.ndarray:
    """A finite float64 array of exactly `shape` (None entries: any length), or InputError."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        arr = None
    if arr is None or arr.dtype.kind not in "iuf":
        raise InputError(f"{key}: expected numbers of shape {shape_text(shape)}, got {shown(value)}")
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise InputError(f"{key}: expected shape {shape_text(shape)}, got {list(arr.shape)}")
    arr = arr.astype(np.float64)
    if arr.size and not (np.isfinite(arr.min()) and np.isfinite(arr.max())):   # NaN spreads to both
        raise InputError(f"{key}: contains NaN or infinity")
    return arr


def read_json(path: str, what: str, limit: int = 16 << 20, root: str = ""):
    """The JSON document in file `path` (a `what` file: "case", "grid"), at most `limit` bytes.

    A NaN or Infinity is reported with the dotted key that holds it, counted from `root` (the
    document's own key: "" for a case file, whose keys are the top-level names)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {what} file ({exc.strerror})") from None
    if len(raw) > limit:
        raise InputError(f"{path}: the {what} file is larger than {limit / 2**20:g} MiB, the most that is read")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: the {what} file is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                         f"{exc.start})") from None
    try:
        value = json.loads(text, parse_constant=_Constant)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
    except RecursionError:
        raise InputError(f"{path}: malformed JSON: nested too deeply") from None
    except ValueError as exc:  # an integer of more digits than Python converts
        raise InputError(f"{path}: malformed JSON: {str(exc).split(';')[0]}") from None
    stack = [(root, value)]  # depth first in document order, without recursion (the nesting may be deep)
    while stack:
        key, node = stack.pop()
        if isinstance(node, _Constant):
            raise InputError(f"{key or what}: {node.name} is not allowed (numbers must be finite)")
        if isinstance(node, dict):
            stack.extend((f"{key}.{k}" if key else k, v) for k, v in reversed(node.items()))
        elif isinstance(node, list):
            stack.extend((key, v) for v in reversed(node))
    return value


class _Constant:
    """A NaN, Infinity or -Infinity of a JSON text, held until `read_json` names its key."""

    def __init__(self, name: str):
        self.name = name


def shown(value, width: int = 60) -> str:
    """`repr(value)` cut to `width` characters ("..." marks a cut), for messages."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond Python's limit on digits in a string
        return f"an integer of {value.bit_length()} bits"
    return text if len(text) <= width else text[:width - 3] + "..."


def shape_text(shape: tuple) -> str:
    """`(5, None, 2)` as "5 x M x 2"."""
    return " x ".join("M" if s is None else str(s) for s in shape)
