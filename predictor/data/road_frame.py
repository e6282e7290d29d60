"""Conversion of highD tracks (image frame) to the road frame (docs/engine.md, "Frame").

Road frame of a carriageway: x along the driving direction, y positive to the driver's left, the
vehicle's centre, metres. Origins: y = 0 on the carriageway's right edge marking (the outermost
one), x = image x for drivingDirection 2 and -image x for drivingDirection 1. The image's y grows
downward and the drivers keep right, so:

    direction 2 (lower lanes, toward +x): x =  x_c, y = y_right - y_c, (vx, vy) = ( xV, -yV)
    direction 1 (upper lanes, toward -x): x = -x_c, y = y_c - y_right, (vx, vy) = (-xV,  yV)

with ``(x_c, y_c)`` the box centre and ``y_right`` the right edge marking (the last lower marking,
the first upper one); accelerations turn like velocities. Lane numbers count from the right edge:
lane k lies between road-frame markings ``bounds[k]`` and ``bounds[k + 1]`` (``bounds`` ascending,
``bounds[0] = 0``); a centre beyond the outer markings counts in the nearest lane.
"""
from dataclasses import dataclass

import numpy as np

from predictor.data.features import lane_of
from predictor.data.highd import Recording, Track
from predictor.data.highd_format import UPPER


@dataclass
class RoadTrack:
    """One vehicle in its carriageway's road frame (arrays over its T consecutive frames)."""

    recording: int
    id: int
    direction: int
    is_truck: bool
    length: float             # m
    width: float              # m
    frame: np.ndarray         # (T,) int
    position: np.ndarray      # (T, 2) m, centre
    velocity: np.ndarray      # (T, 2) m/s
    acceleration: np.ndarray  # (T, 2) m/s^2
    lane: np.ndarray          # (T,) int, 0 = rightmost lane


def lane_bounds(recording: Recording, direction: int) -> np.ndarray:
    """Road-frame y (m) of the markings of the carriageway of ``direction``, ascending from 0."""
    if direction == UPPER:
        m = recording.upper_markings
        return m - m[0]
    m = recording.lower_markings
    return (m[-1] - m)[::-1]


def to_road_frame(track: Track, recording: Recording) -> RoadTrack:
    """``track`` of ``recording`` in its carriageway's road frame."""
    centre = track.corner + np.array([track.length, track.width]) / 2
    if track.direction == UPPER:
        flip, offset = np.array([-1.0, 1.0]), np.array([0.0, -recording.upper_markings[0]])
    else:
        flip, offset = np.array([1.0, -1.0]), np.array([0.0, recording.lower_markings[-1]])
    position = centre * flip + offset
    return RoadTrack(
        recording=recording.id, id=track.id, direction=track.direction,
        is_truck=track.vehicle_class.lower() in ("truck", "bus"),
        length=track.length, width=track.width, frame=track.frame, position=position,
        velocity=track.velocity * flip, acceleration=track.acceleration * flip,
        lane=lane_of(position[:, 1], lane_bounds(recording, track.direction)))
