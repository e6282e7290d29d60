"""What a safety system sees: every vehicle's 5-Hz history in the road frame, and the predictor's
inputs built from it by the project's one feature builder.

highway-env's frame (lane 0 leftmost at y = 0, y to the right) maps to the road frame of the
predictor and the engine (y to the left, lane markings ascending from the right edge at 0) by
y_road = (lanes - 1/2) w - y, vy_road = -vy. Accelerations are the differences of the 5-Hz
velocities (the first sample takes the second's).
"""
import numpy as np

from predictor.constants import HISTORY, STEP
from predictor.data.features import build_many
from scenarios.guardian.episodes import LANE_WIDTH, LANES
from warpfrs.collision import Vehicle


def to_road(points) -> np.ndarray:
    """highway-env (..., 2) positions -> road frame."""
    p = np.array(points, dtype=np.float64)
    p[..., 1] = (LANES - 0.5) * LANE_WIDTH - p[..., 1]
    return p


def velocity_to_road(velocity) -> np.ndarray:
    v = np.array(velocity, dtype=np.float64)
    v[..., 1] = -v[..., 1]
    return v


BOUNDS = LANE_WIDTH * np.arange(LANES + 1.0)   # m, road-frame lane markings


class History:
    """Road-frame positions and velocities of the world's vehicles every ``STEP`` s (``sample``);
    vehicle 0 is the ego, ``others`` the indices of the rest, ``boxes`` their ``Vehicle`` boxes."""

    def __init__(self, ego, others: list):
        self.vehicles = [ego, *others]
        self.others = list(range(1, len(self.vehicles)))
        self.boxes = [Vehicle(v.LENGTH, v.WIDTH) for v in self.vehicles]
        self.position, self.velocity = [], []   # per sample: (N, 2)

    def sample(self) -> None:
        self.position.append(to_road([v.position for v in self.vehicles]))
        self.velocity.append(velocity_to_road([v.velocity for v in self.vehicles]))

    def now(self, index) -> tuple:
        """Road-frame positions (n, 2) and velocities (n, 2) of the vehicles ``index`` at the last sample."""
        return self.position[-1][index], self.velocity[-1][index]

    def accelerations(self, index) -> np.ndarray:
        """(n, 2) m/s^2 at the last sample."""
        return self.window()[2][-1, index]

    def window(self) -> tuple:
        """The last ``HISTORY`` samples: positions, velocities, accelerations (HISTORY, N, 2)."""
        if len(self.position) < HISTORY:
            raise ValueError(f"history: {len(self.position)} samples, the predictor needs {HISTORY}")
        pos, vel = np.stack(self.position[-HISTORY:]), np.stack(self.velocity[-HISTORY - 1:])
        acc = np.diff(vel, axis=0) / STEP
        if len(acc) < HISTORY:
            acc = np.concatenate([acc[:1], acc])
        return pos, vel[-HISTORY:], acc[-HISTORY:]

    def features(self, index) -> dict:
        """Stacked predictor inputs of the vehicles ``index``, every other vehicle a neighbour."""
        pos, vel, acc = self.window()                       # (HISTORY, N, 2)
        index = np.asarray(index, dtype=np.int64)
        others = np.arange(pos.shape[1])
        owner, other = np.nonzero(others[None, :] != index[:, None])   # each vehicle's others, in order
        return build_many(pos[:, index].transpose(1, 0, 2), vel[:, index].transpose(1, 0, 2),
                          acc[:, index].transpose(1, 0, 2), pos[:, other].transpose(1, 0, 2), owner, BOUNDS)
