"""The paper's cut-in crash event (section IV-C), exactly and analytically, and its near-miss twins.

Three lanes of ``lane_width`` w (markings at 0, w, 2w, 3w, road frame, y to the left). The ego drives
in the middle lane (y = 1.5 w) at constant ``v_ego``; the other car drives in the right lane
(y_0 = 0.5 w) at constant ``v_ego - v_diff`` and is ``gap`` ahead (centre to centre) at ``t_gap``:
dx(t) = x_o - x_e = gap - v_diff (t - t_gap). From ``t_start`` it moves left toward the ego's lane
with the constant lateral acceleration ``a_lat = w / (t_cross - t_start)^2`` that puts its centre on
the marking (y = w) at ``t_cross``: y(t) = y_0 + a_lat (t - t_start)^2 / 2. Both cars are
``length`` L x ``width`` W boxes aligned with the road; they overlap when |dx| < L and
|y_e - y_o| < W. Each condition holds on one open time interval, solved in closed form; the crash
time is the start of their intersection.

Twins, events that end well (for false alarms); each changes one thing of a crash event, and neither
lets the boxes overlap at any time (closed form, ``contact_time`` is None):

- ``AbortedCutIn`` (``aborted_twin``): the same longitudinal motion, and the same cut-in until
  ``t_abort``; then the lateral acceleration flips to ``-a_back`` until the lateral speed is zero at
  ``t_peak``, where the centre is at its highest, y_peak = w - margin - W / 2 (the box's left edge
  ``margin`` short of the marking); then a quintic return to the lane centre over
  T = sqrt(20 D / (3 a_back)), D = y_peak - y_0: with u = (t - t_peak) / T,
  y = y_0 + D (1 - 10/3 u^2 + 5 u^4 - 8/3 u^5). It starts at rest with acceleration -a_back and zero
  jerk (position, velocity and acceleration are continuous at t_peak), descends monotonically
  (vy = -(20/3) (D / T) u (1 - u)^2 (1 + 2 u) <= 0) and settles at y_0 with zero speed and
  acceleration at t_settle = t_peak + T; its acceleration stays in [-a_back, 0.6875 a_back]. With
  tau_a = t_abort - t_start, y_peak = y_0 + a_lat tau_a^2 (1 + a_lat / a_back) / 2, so
  tau_a = sqrt(2 D / (a_lat (1 + a_lat / a_back))). The lateral distance to the ego is
  1.5 w - y >= 1.5 w - y_peak = W + (w - W) / 2 + margin > W: the boxes never overlap.
- ``wide_gap_twin``: the same speeds and lateral motion with a larger ``gap``, chosen so that when
  the boxes begin to overlap laterally (t_lat, the crash time where the lateral condition binds)
  the ego is ``headway`` seconds behind the other car's tail: dx(t_lat) - L = headway v_ego. The
  ego, closing at v_diff, reaches the tail only at t_lat + headway v_ego / v_diff, after the
  constant lateral acceleration has carried the car across the ego's lane (the lateral interval
  ends at t_start + sqrt(2 (w + W) / a_lat)): no overlap at any time. (The other reading, the ego
  past the car before it enters, needs gap < v_diff (t_lat - t_gap) - L: 3.3 m for v_diff = 2, less
  than the car length, and 10.7 m for v_diff = 4, 0.2-0.3 s of headway: no driver accepts that.)
"""
from dataclasses import dataclass, fields, replace

import numpy as np

from predictor.constants import LANE_WIDTH
from scenarios.event import Motion, check_parameters, constant_velocity, first_overlap, overlap_interval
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
    lane_width: float = LANE_WIDTH
    length: float = 4.0
    width: float = 2.0

    KEYS = ("v_ego", "v_diff")  # parameters that name the event in JSON outputs

    def __post_init__(self):
        check_parameters(self)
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

    def lateral(self, t: np.ndarray) -> tuple:
        """The other car's y (m), vy (m/s) and ay (m/s^2) at the times ``t`` (n,) s."""
        tau = np.maximum(t - self.t_start, 0.0)
        return (0.5 * self.lane_width + 0.5 * self.a_lat * tau ** 2, self.a_lat * tau,
                self.a_lat * (t > self.t_start))

    def other(self, t) -> Motion:
        """The cutting-in car."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        v = self.v_ego - self.v_diff
        lon = constant_velocity(t, self.v_ego * self.t_gap + self.gap - v * self.t_gap, 0.0, v)
        y, vy, ay = self.lateral(t)
        return Motion(np.stack([lon.position[:, 0], y], axis=1), np.stack([lon.velocity[:, 0], vy], axis=1),
                      np.stack([np.zeros_like(t), ay], axis=1))

    def longitudinal_overlap(self) -> tuple:
        """The open interval (s) where |dx| < L: dx = gap - v_diff (t - t_gap)."""
        vd, L = self.v_diff, self.length
        return overlap_interval(self.t_gap + (self.gap - L) / vd, self.t_gap + (self.gap + L) / vd)

    def lateral_overlap(self) -> tuple:
        """The open interval (s) where |dy| < W: dy = w - a_lat (t - t_start)^2 / 2 after t_start."""
        lw, W, a = self.lane_width, self.width, self.a_lat
        return overlap_interval(self.t_start + np.sqrt(2 * (lw - W) / a), self.t_start + np.sqrt(2 * (lw + W) / a))

    def contact_time(self):
        """First overlap of the two boxes (s), None when they never overlap."""
        return first_overlap(self.longitudinal_overlap(), self.lateral_overlap())

    def crash_time(self) -> float:
        """First overlap of the two boxes (s); InputError when the parameters give no crash."""
        t = self.contact_time()
        if t is None:
            raise InputError(f"cut-in {self.name}: the cars never overlap (no crash)")
        return float(t)


@dataclass(frozen=True)
class AbortedCutIn(CutIn):
    """The cut-in aborted before the marking (module docstring). ``margin``: m between the box's left
    edge and the marking at the deepest point (0.25 m: in a 3.75 m lane a 2 m car drifts 0.625 m of
    the 0.875 m beside it). ``a_back``: m/s^2, the lateral deceleration of the abort (1 m/s^2: brisk,
    yet within the 1-2 m/s^2 of human lane changes; the return peaks at 0.69 m/s^2)."""

    margin: float = 0.25
    a_back: float = 1.0

    def __post_init__(self):
        super().__post_init__()
        room = (self.lane_width - self.width) / 2
        if not 0 <= self.margin < room:
            raise InputError(f"margin: must lie in [0, {room:g}) m (the room beside the car), got {self.margin}")
        if not self.a_back > 0:
            raise InputError(f"a_back: must be positive, got {self.a_back}")

    @property
    def name(self) -> str:
        return f"{super().name}_aborted"

    @property
    def y_peak(self) -> float:
        """The centre's largest y (m), at t_peak."""
        return self.lane_width - self.margin - self.width / 2

    @property
    def drift(self) -> float:
        """D = y_peak - y_0 (m), how far the car leaves its lane centre."""
        return self.y_peak - 0.5 * self.lane_width

    @property
    def t_abort(self) -> float:
        """When the lateral acceleration flips from a_lat to -a_back (s)."""
        a = self.a_lat
        return self.t_start + np.sqrt(2 * self.drift / (a * (1 + a / self.a_back)))

    @property
    def t_peak(self) -> float:
        """When the lateral speed is zero and y = y_peak (s)."""
        return self.t_abort + self.a_lat * (self.t_abort - self.t_start) / self.a_back

    @property
    def return_time(self) -> float:
        """T (s), the quintic return's duration from t_peak to the lane centre."""
        return np.sqrt(20 * self.drift / (3 * self.a_back))

    @property
    def t_settle(self) -> float:
        """When the car is back at its lane centre at rest laterally (s)."""
        return self.t_peak + self.return_time

    def lateral(self, t: np.ndarray) -> tuple:
        """y (m), vy (m/s), ay (m/s^2): the cut-in until t_abort, -a_back until t_peak, the quintic
        return until t_settle, then the lane centre."""
        y0, a, b, D, T = 0.5 * self.lane_width, self.a_lat, self.a_back, self.drift, self.return_time
        tau_a = self.t_abort - self.t_start
        y, vy, ay = super().lateral(np.minimum(t, self.t_abort))        # the cut-in, held at t_abort
        s = np.clip(t - self.t_abort, 0.0, self.t_peak - self.t_abort)   # the abort's deceleration
        y, vy = y + a * tau_a * s - b * s ** 2 / 2, vy - b * s
        ay = np.where(t > self.t_abort, -b, ay)
        u = np.clip((t - self.t_peak) / T, 0.0, 1.0)                     # the quintic return
        back = t > self.t_peak
        y = np.where(back, y0 + D * (1 - 10 / 3 * u ** 2 + 5 * u ** 4 - 8 / 3 * u ** 5), y)
        vy = np.where(back, -(20 / 3) * D / T * u * (1 - u) ** 2 * (1 + 2 * u), vy)
        ay = np.where(back, -(20 / 3) * D / T ** 2 * (1 - 9 * u ** 2 + 8 * u ** 3), ay)
        return y, vy, ay

    def lateral_overlap(self):
        """None: |dy| >= 1.5 w - y_peak = W + (w - W) / 2 + margin > W at every time."""
        return None


def aborted_twin(event: CutIn, margin: float = AbortedCutIn.margin,
                 a_back: float = AbortedCutIn.a_back) -> AbortedCutIn:
    """``event`` aborted ``margin`` m short of the marking with the lateral deceleration ``a_back`` (m/s^2)."""
    return AbortedCutIn(**{f.name: getattr(event, f.name) for f in fields(CutIn)}, margin=margin, a_back=a_back)


def wide_gap_twin(event: CutIn, headway: float = 1.0) -> CutIn:
    """``event`` with the gap that leaves the ego ``headway`` s (bumper to bumper, at v_ego) behind the
    other car when the boxes begin to overlap laterally: 1 s, about the shortest lag gap drivers
    commonly accept when merging ahead of a faster car; InputError if the boxes would still overlap."""
    if not headway > 0:
        raise InputError(f"headway: must be positive, got {headway}")
    t_lat = event.lateral_overlap()[0]
    twin = replace(event, gap=event.length + headway * event.v_ego + event.v_diff * (t_lat - event.t_gap))
    if twin.contact_time() is not None:
        raise InputError(f"headway: {headway} s still lets the boxes of {event.name} overlap")
    return twin
