"""The collision rule: when the surrounding vehicle overlaps the ego, and how steps combine.

The vehicle (length Ls, width Ws) in a state whose cell centre is (x, y) overlaps the ego at
(xe, ye) (length Le, width We) when |x - xe| < (Ls + Le) / 2 and |y - ye| < (Ws + We) / 2; both
boxes are aligned with the road. Two collision modes turn the FRS into P_k and P_col:

- `product` (the paper's): P_k is the FRS mass on overlapping cells at step k and
  P_col = 1 - prod_k (1 - P_k), which treats the steps as independent;
- `first_hit`: after each move the mass on overlapping cells moves to an absorbing `hit` bin and
  propagates no further; P_k is the mass absorbed at step k and P_col = sum_k P_k, exactly the
  chain's probability of overlapping at some step. The accounting becomes
  sum(p[k]) + outside[k] + hit[k] = 1.
"""
from dataclasses import dataclass

import numpy as np

from warpfrs.errors import InputError
from warpfrs.values import number, numbers

MODES = ("product", "first_hit")


@dataclass(frozen=True)
class Vehicle:
    """A rectangle aligned with the road: length along x, width along y (m)."""

    length: float = 4.0
    width: float = 2.0

    def __post_init__(self):
        for key in ("length", "width"):
            value = getattr(self, key)
            number(value, f"vehicle.{key}", positive=True)


def half_extents(vehicle: Vehicle, ego: Vehicle) -> tuple:
    """((Ls + Le) / 2, (Ws + We) / 2) in m: how close the centres may come on each axis."""
    return (vehicle.length + ego.length) / 2, (vehicle.width + ego.width) / 2


def check_plan(ego_positions, steps: int) -> np.ndarray:
    """The ego's planned centres at steps 1..K in the grid frame as (K, 2) float64 (m), or
    InputError: exactly K rows of two finite numbers (a transposed or flat plan is refused, never
    reshaped)."""
    return numbers(ego_positions, "ego.positions", (steps, 2))


def check_plans(ego_positions, count: int, steps: int) -> np.ndarray:
    """`count` plans as (count, K, 2) float64 (m): checked as one array, and one by one (`check_plan`)
    only when that fails, so that the message names what is wrong with which plan."""
    try:
        return numbers(ego_positions, "ego.positions", (count, steps, 2))
    except InputError:
        return np.stack([check_plan(plan, steps) for plan in ego_positions])


def check_mode(mode: str) -> str:
    """`mode`, or InputError when it is not one of MODES."""
    if mode not in MODES:
        raise InputError(f"collision: unknown collision mode {mode!r}; expected one of {', '.join(MODES)}")
    return mode


def combine(p_step, mode: str = "product"):
    """P_col from P_k (..., K) under `mode`: 1 - prod(1 - P_k) or sum(P_k), float64 (...)."""
    p_step = np.asarray(p_step, dtype=np.float64)
    if check_mode(mode) == "product":
        return 1.0 - np.prod(1.0 - p_step, axis=-1)
    return np.sum(p_step, axis=-1)
