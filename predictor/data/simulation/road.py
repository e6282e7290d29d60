"""A straight multi-lane carriageway in highway-env, with neighbour search fast enough for hours.

highway-env's ``Road.neighbour_vehicles`` and collision check loop over every vehicle in Python for
every vehicle, every step (O(N^2) per step with several calls per vehicle for MOBIL). On a straight
road with parallel lanes the same answers come from one array of positions per step:
``FastRoad`` snapshots the positions when the vehicles decide (``act``), answers neighbour queries
from the snapshot, and checks collisions only for pairs whose boxes are close.

Frame (highway-env's): x along the road, lane i centred at y = i * lane_width, lane 0 leftmost.
"""
import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork

ON_LANE_MARGIN = 1.0  # m beyond half a lane width, as in highway-env's on_lane(margin=1)


def straight_network(lanes: int, lane_width: float, length: float) -> RoadNetwork:
    """``lanes`` parallel straight lanes from x = 0 to x = ``length`` (m), no speed limit."""
    net = RoadNetwork()
    for i in range(lanes):
        lines = (LineType.CONTINUOUS_LINE if i == 0 else LineType.STRIPED,
                 LineType.CONTINUOUS_LINE if i == lanes - 1 else LineType.NONE)
        net.add_lane("a", "b", StraightLane([0.0, i * lane_width], [length, i * lane_width],
                                            width=lane_width, line_types=lines, speed_limit=None))
    return net


class FastRoad(Road):
    """A ``Road`` over a ``straight_network`` with fast neighbour and collision queries."""

    def __init__(self, lanes: int, lane_width: float, length: float, np_random):
        super().__init__(network=straight_network(lanes, lane_width, length), np_random=np_random)
        self.lanes, self.lane_width, self.length = lanes, lane_width, length
        self._snapshot = None  # [(vehicle, x, y, target lane id)] while the vehicles decide

    def lane_index_at(self, position) -> tuple:
        """The lane whose centre line is nearest to ``position`` (m)."""
        i = min(max(round(float(position[1]) / self.lane_width), 0), self.lanes - 1)
        return ("a", "b", i)

    def act(self) -> None:
        """Let every vehicle decide, answering neighbour queries from one position snapshot."""
        self._snapshot = [(v, float(v.position[0]), float(v.position[1]), v.target_lane_index[2])
                          for v in self.vehicles]
        try:
            super().act()
        finally:
            self._snapshot = None

    def neighbour_vehicles(self, vehicle, lane_index=None):
        """Nearest vehicle ahead (s >= own s) and behind (s < own s) on ``lane_index``.

        A vehicle is on a lane when its centre is within half a lane width plus 1 m of the lane's
        centre line (the library's rule) or when it is changing into that lane (drivers see the
        indicator: without this, followers notice a slow lane change too late and crash). A plain
        loop over the snapshot: for the 10-40 vehicles of a carriageway it is several times
        faster than NumPy calls on small arrays.
        """
        lane_index = lane_index or vehicle.lane_index
        if self._snapshot is None or lane_index is None:
            return super().neighbour_vehicles(vehicle, lane_index)
        y_lane = lane_index[2] * self.lane_width
        reach = self.lane_width / 2 + ON_LANE_MARGIN
        s = float(vehicle.position[0])
        front = rear = None
        s_front, s_rear = np.inf, -np.inf
        for other, x, y, target in self._snapshot:
            if other is vehicle or (abs(y - y_lane) > reach and target != lane_index[2]):
                continue
            if s <= x < s_front:
                front, s_front = other, x
            elif s_rear < x < s:
                rear, s_rear = other, x
        return front, rear

    def step(self, dt: float) -> None:
        """Move every vehicle, then check collisions between pairs whose boxes nearly touch."""
        for vehicle in self.vehicles:
            vehicle.step(dt)
        if len(self.vehicles) < 2:
            return
        pos = np.array([v.position for v in self.vehicles])
        half_len = np.array([v.LENGTH for v in self.vehicles]) / 2
        half_wid = np.array([v.WIDTH for v in self.vehicles]) / 2
        reach = np.array([v.speed for v in self.vehicles]) * dt
        close = ((np.abs(pos[:, None, 0] - pos[None, :, 0])
                  < half_len[:, None] + half_len[None, :] + reach[:, None] + reach[None, :])
                 & (np.abs(pos[:, None, 1] - pos[None, :, 1])
                    < half_wid[:, None] + half_wid[None, :] + 1.0))
        for i, j in zip(*np.nonzero(np.triu(close, 1))):
            self.vehicles[i].handle_collisions(self.vehicles[j], dt)
