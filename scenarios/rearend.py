"""Rear-end events (the paper's future work): the ego closes on a car in its lane that brakes hard.

Road frame as in ``event``; three lanes of ``lane_width``, both cars in the middle lane. The ego
drives at constant ``v_ego`` (its plan does not react); the leader drives at ``v_lead``, ``gap``
ahead (centre to centre) at ``t_brake``, then brakes at ``decel`` (m/s^2) until it stands still.
The crash time is the first time the boxes overlap (x_lead - x_ego < length), solved piece by piece
in closed form.
"""
from dataclasses import dataclass

import numpy as np

from predictor.constants import HISTORY, LANE_WIDTH, STEP
from scenarios.event import Motion, check_parameters
from warpfrs.errors import InputError

START = -STEP * (HISTORY - 1)  # s: the event begins with the 2-s history of the first assessment (t = 0)


@dataclass(frozen=True)
class RearEnd:
    """Parameters in m, m/s, m/s^2, s."""

    v_ego: float = 30.0
    v_lead: float = 30.0
    gap: float = 25.0          # m, centre to centre, at t_brake
    decel: float = 6.0         # m/s^2, positive
    t_brake: float = 1.0
    lane_width: float = LANE_WIDTH
    length: float = 4.0
    width: float = 2.0

    KEYS = ("v_ego", "v_lead", "gap", "decel")  # parameters that name the event in JSON outputs

    def __post_init__(self):
        check_parameters(self)
        if not self.decel > 0:
            raise InputError(f"decel: must be positive, got {self.decel}")
        if not (self.v_ego > 0 and self.v_lead > 0):
            raise InputError(f"speeds must be positive, got v_ego {self.v_ego}, v_lead {self.v_lead}")
        if not self.gap > self.length:
            raise InputError(f"gap: {self.gap} must exceed the car length {self.length}")

    @property
    def name(self) -> str:
        return f"rearend_g{self.gap:g}_a{self.decel:g}"

    @property
    def figure_time(self) -> float:
        """Assessment time (s) of the FRS figure: the last one at least 2 s before the crash."""
        return max(0.0, 0.2 * np.floor((self.crash_time() - 2.0) / 0.2 + 1e-9))

    @property
    def bounds(self) -> np.ndarray:
        return self.lane_width * np.arange(4.0)

    @property
    def t_stop(self) -> float:
        """When the leader stands still (s)."""
        return self.t_brake + self.v_lead / self.decel

    def ego(self, t) -> Motion:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        zero = np.zeros_like(t)
        return Motion(np.stack([self.v_ego * t, zero + 1.5 * self.lane_width], axis=1),
                      np.stack([zero + self.v_ego, zero], axis=1), np.zeros((len(t), 2)))

    def other(self, t) -> Motion:
        """The leader; x = ego's x + gap at t_brake."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tau = np.clip(t - self.t_brake, 0.0, self.v_lead / self.decel)   # braking time so far
        x_brake = self.v_ego * self.t_brake + self.gap
        x = x_brake + self.v_lead * np.minimum(t - self.t_brake, 0.0) + self.v_lead * tau - 0.5 * self.decel * tau ** 2
        v = self.v_lead - self.decel * tau
        braking = (t > self.t_brake) & (t < self.t_stop)
        zero = np.zeros_like(t)
        return Motion(np.stack([x, zero + 1.5 * self.lane_width], axis=1), np.stack([v, zero], axis=1),
                      np.stack([-self.decel * braking, zero], axis=1))

    def crash_time(self) -> float:
        """First t >= START with x_lead - x_ego < length (s); InputError when the cars overlap
        already at START or never after it."""
        L, ve, vl, d, tb = self.length, self.v_ego, self.v_lead, self.decel, self.t_brake
        # dx - L as polynomials in tau = t - t_brake (highest power first) on three pieces; the
        # first starts with the event (a root before START, a leader faster than the ego, is no crash)
        pieces = [((START - tb, 0.0), [vl - ve, self.gap - L]),
                  ((0.0, vl / d), [-0.5 * d, vl - ve, self.gap - L]),
                  ((vl / d, np.inf), [-ve, self.gap + vl ** 2 / (2 * d) - L])]
        if self.other(START).position[0, 0] - self.ego(START).position[0, 0] <= L:
            raise InputError(f"rear-end {self.name}: the leader is not a car length ahead of the ego at "
                             f"t = {START:g} s (the cars overlap, or the leader is behind)")
        for (lo, hi), poly in pieces:
            roots = np.roots(poly)
            roots = np.sort(roots[np.isreal(roots)].real)
            hits = roots[(roots >= lo) & (roots <= hi)]
            if len(hits):
                return float(tb + hits[0])
        raise InputError(f"rear-end {self.name}: the cars never overlap (no crash)")
