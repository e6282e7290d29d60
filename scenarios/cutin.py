"""The paper's cut-in crash event (section IV-C), exactly and analytically.

Three lanes of ``lane_width`` (markings at 0, w, 2w, 3w, road frame, y to the left). The ego drives
in the middle lane (y = 1.5 w) at constant ``v_ego``; the other car drives in the right lane
(y = 0.5 w) at constant ``v_ego - v_diff`` and is ``gap`` ahead (centre to centre) at ``t_gap``.
From ``t_start`` it moves left toward the ego's lane with the constant lateral acceleration
``a_lat = w / (t_cross - t_start)^2`` that puts its centre on the marking (y = w) at ``t_cross``:
y(t) = 0.5 w + a_lat (t - t_start)^2 / 2. Both cars are ``length`` x ``width`` boxes aligned with
the road; the crash time is the first time the boxes overlap,
|x_o - x_e| < length and |y_e - y_o| < width, solved in closed form.
"""
from dataclasses import dataclass

import numpy as np

from scenarios.event import Motion, constant_velocity, first_overlap, overlap_interval
from warpfrs.errors import InputError


@dataclass(frozen=True)
class CutIn:
    """Parameters in m, m/s, s; defaults are the paper's event."""

    v_ego: float = 31.0
    v_diff: float = 3.0
    gap: float = 15.0          # m ahead, centre to centre, at t_gap
    t_gap: float = 1.0
    t_start: float = 1.0       # the lateral acceleration starts
    t_cross: float = 4.8       # the other car's centre crosses the lane marking
    lane_width: float = 3.75
    length: float = 4.0
    width: float = 2.0

    KEYS = ("v_ego", "v_diff")  # parameters that name the event in JSON outputs

    def __post_init__(self):
        if not self.v_diff > 0:
            raise InputError(f"v_diff: must be positive (the ego must close in), got {self.v_diff}")
        if not self.v_ego - self.v_diff > 0:
            raise InputError(f"v_ego: {self.v_ego} minus v_diff {self.v_diff} must be positive")
        if not self.t_cross > self.t_start:
            raise InputError(f"t_cross: {self.t_cross} must be after t_start {self.t_start}")
        if not self.lane_width > self.width:
            raise InputError(f"lane_width: {self.lane_width} must exceed the car width {self.width}")
        if not self.gap > self.length:
            raise InputError(f"gap: {self.gap} must exceed the car length {self.length}")

    @property
    def name(self) -> str:
        return f"cutin_v{self.v_ego:g}_d{self.v_diff:g}"

    @property
    def figure_time(self) -> float:
        """Assessment time (s) of the FRS figure: the paper's 2.4 s."""
        return 2.4

    @property
    def bounds(self) -> np.ndarray:
        """Lane markings (4,) m, ascending from the right edge."""
        return self.lane_width * np.arange(4.0)

    @property
    def a_lat(self) -> float:
        """Lateral acceleration (m/s^2) that brings the centre onto the marking at t_cross."""
        return self.lane_width / (self.t_cross - self.t_start) ** 2

    def ego(self, t) -> Motion:
        """The ego: middle lane, x = 0 at t = 0."""
        return constant_velocity(t, 0.0, 1.5 * self.lane_width, self.v_ego)

    def other(self, t) -> Motion:
        """The cutting-in car."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        v = self.v_ego - self.v_diff
        lon = constant_velocity(t, self.v_ego * self.t_gap + self.gap - v * self.t_gap, 0.0, v)
        tau = np.maximum(t - self.t_start, 0.0)
        on = (t > self.t_start).astype(float)
        y = 0.5 * self.lane_width + 0.5 * self.a_lat * tau ** 2
        position = np.stack([lon.position[:, 0], y], axis=1)
        velocity = np.stack([lon.velocity[:, 0], self.a_lat * tau], axis=1)
        return Motion(position, velocity, np.stack([np.zeros_like(t), self.a_lat * on], axis=1))

    def crash_time(self) -> float:
        """First overlap of the two boxes (s); InputError when the parameters give no crash."""
        vd, lw, L, W = self.v_diff, self.lane_width, self.length, self.width
        # dx = gap - vd (t - t_gap): |dx| < L
        lon = overlap_interval(self.t_gap + (self.gap - L) / vd, self.t_gap + (self.gap + L) / vd)
        # dy = lw - a (t - t_start)^2 / 2 after t_start: |dy| < W
        a = self.a_lat
        lat = overlap_interval(self.t_start + np.sqrt(2 * (lw - W) / a), self.t_start + np.sqrt(2 * (lw + W) / a))
        t = first_overlap(lon, lat)
        if t is None:
            raise InputError(f"cut-in {self.name}: the cars never overlap (no crash)")
        return float(t)
