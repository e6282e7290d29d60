"""What a scripted event offers the risk loop: analytic road-frame motion of two vehicles.

Road frame: x along the road in the driving direction, y to the left, metres and seconds; lane
markings ``bounds`` ascending from the right edge (0 m). An event has an ego vehicle (the automated
car, whose motion is its plan) and one surrounding vehicle ("other"); both are L x W boxes aligned
with the road. ``Motion`` holds positions, velocities and accelerations at given times.
"""
from dataclasses import dataclass, fields

import numpy as np

from warpfrs.values import number


@dataclass(frozen=True)
class Motion:
    """A vehicle at n times: position (n, 2) m, velocity (n, 2) m/s, acceleration (n, 2) m/s^2."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def check_parameters(event) -> None:
    """InputError naming the first parameter of a dataclass event that is not a finite number."""
    for f in fields(event):
        number(getattr(event, f.name), f.name)


def constant_velocity(t, x0: float, y: float, v: float) -> Motion:
    """Motion along x at constant speed ``v`` (m/s) from x0 at t = 0, in a lane centred at y."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    zero = np.zeros_like(t)
    return Motion(np.stack([x0 + v * t, zero + y], axis=1), np.stack([zero + v, zero], axis=1),
                  np.zeros((len(t), 2)))


def overlap_interval(lo: float, hi: float) -> tuple:
    """An (open) time interval (lo, hi), empty when lo >= hi."""
    return (lo, hi) if lo < hi else None


def first_overlap(*intervals) -> float:
    """Start of the intersection of open time intervals (None entries mean empty); None if empty."""
    if any(i is None for i in intervals):
        return None
    lo, hi = max(i[0] for i in intervals), min(i[1] for i in intervals)
    return lo if lo < hi else None
