"""Which inputs a state may use (docs/engine.md, "Admissibility").

Input (ax, ay) is inadmissible in a state with velocity (vx, vy) when, over dt, the new velocity
vx' = vx + ax dt, vy' = vy + ay dt leaves [lo - step/2, hi + step/2] of its axis (always checked), or
when it breaks one of three physical constraints, each of which can be switched off:

- forward motion: vx' <= 0;
- acceleration: ax > a_max * v_switch / vx for vx > v_switch (speed-dependent engine limit), or
  sqrt(ax^2 + ay^2) > a_max (Kamm's circle);
- heading (stands in for the maximal steering angle): |vy'| > vx' * tan(heading_max).

Leaving the grid in position is not a constraint: that mass goes to the `outside` bin.
"""
from dataclasses import dataclass

import numpy as np

from warpfrs.errors import InputError
from warpfrs.values import number


@dataclass(frozen=True)
class Constraints:
    """Physical input constraints; `Constraints.none()` switches all three off."""

    a_max: float = 11.5          # m/s^2, maximal acceleration (Kamm's circle radius)
    v_switch: float = 7.319      # m/s, speed above which the engine limits the acceleration
    heading_max: float = 0.1     # rad, maximal heading relative to the road
    forward: bool = True         # check forward motion
    acceleration: bool = True    # check speed-dependent acceleration and Kamm's circle
    heading: bool = True         # check the heading limit

    def __post_init__(self):
        for key in ("a_max", "v_switch", "heading_max"):
            value = getattr(self, key)
            number(value, f"constraints.{key}", positive=True)
        if self.heading_max >= np.pi / 2:
            raise InputError(f"constraints.heading_max: must be < pi/2, got {self.heading_max}")
        for key in ("forward", "acceleration", "heading"):
            if not isinstance(getattr(self, key), (bool, np.bool_)):
                raise InputError(f"constraints.{key}: must be true or false, got {getattr(self, key)!r}")
            object.__setattr__(self, key, bool(getattr(self, key)))

    @classmethod
    def none(cls) -> "Constraints":
        """No physical constraint (velocity bounds are still enforced)."""
        return cls(forward=False, acceleration=False, heading=False)

    @classmethod
    def parse(cls, value) -> "Constraints":
        """From a case file's `constraints` value: a dict of the fields above, or null for none."""
        if value is None:
            return cls.none()
        if not isinstance(value, dict):
            raise InputError(f"constraints: expected an object or null, got {value!r}")
        unknown = set(value) - set(cls.__dataclass_fields__)
        if unknown:
            raise InputError(f"constraints: unknown key {sorted(unknown)[0]!r}")
        return cls(**value)
