"""A scripted event (ego and other car) written as a highD-format recording, for `warpfrs assess`.

The event's road frame (x along the road, y to the left from the right edge marking, m) is the
road frame of the lower carriageway (drivingDirection 2) of recording 1: its three lanes are the
event's ``bounds``, the upper carriageway has as many lanes of the same width and no vehicles.
Frames are at ``FRAME_RATE`` (25 Hz), frame f at event time t = f / 25 - 2 s, so that a recording's time
(frame / frame rate) is the event time + 2 s: frame 0 is t = -2 s (the history of the first
assessment at t = 0), the last frame the last assessment time + 2 s (its plan). Every frame holds
both cars at their exact analytic positions, velocities and accelerations (``event.ego(t)``,
``event.other(t)``), both ``event.length`` x ``event.width`` boxes; the CSV keeps positions to
1 mm and velocities to 1 mm/s (``highd_writer``). The ego is vehicle 1, the other car vehicle 2
(ids in order of first appearance, ties by key: both appear at frame 0).
"""
import os

import numpy as np

from predictor.constants import FRAME_RATE, HISTORY, HORIZON, STEP
from predictor.data.features import lane_of
from predictor.data.highd_format import LOWER
from predictor.data.highd_writer import CarriagewayTracks, check_folder, layout_markings, write_recording
from scenarios.risk_loop import DT, assessment_times
from warpfrs.errors import InputError

RECORDING = 1              # the recording's number NN
LEAD = (HISTORY - 1) * STEP  # s, recording time minus event time (the first assessment's history)
EGO_ID = 1                 # vehicle ids by first appearance, ties by key: the ego (key 0) first
EVENT_INFO = {"locationId": 0, "speedLimit": -1, "month": "event", "weekDay": "event", "startTime": "00:00"}


def check_event(folder: str, event, flag: str = "--write-recording") -> str:
    """``folder`` if ``event`` may be written there, else InputError: the folder must be new (in an
    existing folder) or empty (named by ``flag``), the event three lanes of one width
    in whole cm (highD's markings; named by ``lane_width``)."""
    check_folder(folder, flag=flag, remedy="name a new or empty folder")
    widths = np.diff(np.asarray(event.bounds, dtype=float))
    if len(widths) != 3 or np.ptp(widths) > 1e-9:
        raise InputError(f"lane_width: an event recording has three lanes of one width, got markings {event.bounds}")
    if abs(100 * widths[0] - round(100 * widths[0])) > 1e-6:
        raise InputError(f"lane_width: highD writes lane markings to the cm, got {widths[0]:g} m")
    return folder


def event_frames(event) -> np.ndarray:
    """Frames (F,) int of the recording of ``event``: t = -2 s .. its last assessment time + 2 s."""
    last = assessment_times(event.crash_time())[-1] + HORIZON * DT
    return np.arange(int(round((last + LEAD) * FRAME_RATE)) + 1)


def event_tracks(event) -> CarriagewayTracks:
    """The two cars of ``event`` at every frame of ``event_frames``, in the lower carriageway's road
    frame; vehicle key 0 the ego, 1 the other car."""
    frames = event_frames(event)
    t = frames / FRAME_RATE - LEAD
    motions = (event.ego(t), event.other(t))
    position = np.concatenate([m.position for m in motions])
    bounds = np.asarray(event.bounds, dtype=float)
    section = (float(position[:, 0].min() - event.length), float(position[:, 0].max() + event.length))
    return CarriagewayTracks(direction=LOWER, frame=np.tile(frames, 2), vehicle=np.repeat([0, 1], len(frames)),
                             position=position, velocity=np.concatenate([m.velocity for m in motions]),
                             acceleration=np.concatenate([m.acceleration for m in motions]),
                             lane=lane_of(position[:, 1], bounds),
                             sizes={k: (event.length, event.width, False) for k in (0, 1)}, section=section)


def write_event(folder: str, event) -> int:
    """Write ``event`` as recording 1 into ``folder`` (created if new; ``check_event``); returns the
    ego's vehicle id."""
    check_event(folder, event)
    width = float(event.bounds[1] - event.bounds[0])
    tracks = event_tracks(event)   # before the folder exists: a failing event leaves nothing behind
    os.makedirs(folder, exist_ok=True)
    upper, lower = layout_markings((3, 3), (width, width))
    write_recording(folder, RECORDING, [tracks], upper, lower, FRAME_RATE, EVENT_INFO)
    return EGO_ID
