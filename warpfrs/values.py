"""What counts as a number in a case file or an API argument, checked in one place.

A number is an int or float (Python or NumPy), never a bool or a string, and finite; an array of
numbers has a numeric dtype (not bool, string or object) and the expected shape. Anything else
is an `InputError` naming the key, so that `"0.55"`, `true` or 1e400 never turn into values.
"""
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
        raise InputError(f"{key}: must be {kind}, got {value!r:.60}")
    return float(value)


def integer(value, key: str, minimum: int = 1) -> int:
    """`value` as an int >= minimum (Python or NumPy integer, not a bool), or InputError."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)) or value < minimum:
        raise InputError(f"{key}: must be an integer >= {minimum}, got {value!r:.60}")
    return int(value)


def numbers(value, key: str, shape: tuple) -> np.ndarray:
    """A finite float64 array of exactly `shape` (None entries: any length), or InputError."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        arr = None
    if arr is None or arr.dtype.kind not in "iuf":
        raise InputError(f"{key}: expected numbers of shape {shape_text(shape)}, got {value!r:.60}")
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        raise InputError(f"{key}: expected shape {shape_text(shape)}, got {list(arr.shape)}")
    arr = arr.astype(np.float64)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{key}: contains NaN or infinity")
    return arr


def shape_text(shape: tuple) -> str:
    """`(5, None, 2)` as "5 x M x 2"."""
    return " x ".join("M" if s is None else str(s) for s in shape)
