"""The exception for mistakes a user can make (bad case files, bad arguments, bad data), and the check
that a real-time result is a number.

The CLI turns an InputError into exit status 2 and one line on stderr; the library raises it with a
message that names the offending key or argument.
"""
import numpy as np


class InputError(ValueError):
    """A user-supplied value is invalid; the message names the key and the problem."""


class BatchTooLarge(InputError):
    """A real-time batch holds more vehicles than the kernels' 32-bit indexing or the device's memory
    allows on its grid; the same vehicles in smaller batches may fit (`scenarios.approaches` builds
    smaller real-time objects and splits calls)."""


def finite(p_step):
    """`p_step` unchanged if every entry is finite; else FloatingPointError, never a NaN read as no risk
    (a NaN P_col would pass every alarm threshold silently)."""
    if not np.isfinite(p_step).all():
        raise FloatingPointError(f"a real-time call produced {int(np.sum(~np.isfinite(p_step)))} non-finite P_k; "
                                 "the result is withheld")
    return p_step
