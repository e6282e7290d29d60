"""Turn simulated observations into the three highD CSV files (``predictor.data.highd_writer``).

Image layout: ``highd_writer.layout_markings`` with lanes of ``LANE_WIDTH``. The simulator's frame
(x along the road from its start, y to the driver's right, lane i centred at y = i * lane width)
maps to each carriageway's road frame (``road_frame``: x along the driving direction, y to the
driver's left from the right edge): ``x = x_sim - ENTRY`` on the lower carriageway (drivingDirection
2, the section at 0 .. SECTION) and ``x = x_sim - ENTRY - SECTION`` on the upper one (direction 1,
the section at -SECTION .. 0, so that its image x, ``-x``, runs over 0 .. SECTION as well);
``y = (lanes - 1/2) * LANE_WIDTH - y_sim``. Velocities and accelerations are central differences
of the simulated centre positions (exact up to the integrator's step). The rest (image frame,
neighbours, gaps, ``laneId``, meta data) is ``highd_writer``'s.
"""
import numpy as np

from predictor.constants import FRAME_RATE, LANE_WIDTH
from predictor.data.highd_format import LOWER, UPPER
from predictor.data.highd_writer import CarriagewayTracks, layout_markings
from predictor.data.highd_writer import write_recording as write_highd
from predictor.data.simulation.recording import ENTRY, SECTION

SIM_INFO = {"locationId": 0, "speedLimit": -1, "month": "sim", "weekDay": "sim",
            "startTime": "00:00"}


def road_tracks(obs, direction: int, lanes: int) -> CarriagewayTracks:
    """One carriageway's ``recording.Observation`` in its road frame."""
    order = np.lexsort((obs.frame, obs.uid))
    frame, uid, pos = obs.frame[order], obs.uid[order], obs.position[order]
    dt = 1.0 / FRAME_RATE
    starts = np.flatnonzero(np.r_[True, uid[1:] != uid[:-1]])
    vel, acc = np.zeros_like(pos), np.zeros_like(pos)
    for a, b in zip(starts, np.r_[starts[1:], len(uid)]):
        assert np.all(np.diff(frame[a:b]) == 1), "a vehicle left the section and came back"
        if b - a >= 2:
            vel[a:b] = np.gradient(pos[a:b], dt, axis=0)
            acc[a:b] = np.gradient(vel[a:b], dt, axis=0)
    lane_sim = np.clip(np.rint(pos[:, 1] / LANE_WIDTH), 0, lanes - 1).astype(np.int64)
    if direction == UPPER:
        x0, section = ENTRY + SECTION, (-SECTION, 0.0)
    else:
        x0, section = ENTRY, (0.0, SECTION)
    flip = np.array([1.0, -1.0])
    position = np.stack([pos[:, 0] - x0, (lanes - 0.5) * LANE_WIDTH - pos[:, 1]], axis=1)
    sizes = {u: (d.length, d.width, d.is_truck) for u, d in obs.drivers.items()}
    return CarriagewayTracks(direction=direction, frame=frame, vehicle=uid, position=position,
                             velocity=vel * flip, acceleration=acc * flip,
                             lane=lanes - 1 - lane_sim, sizes=sizes, section=section)


def write_recording(out_dir: str, recording: int, observations, lanes: tuple[int, int]) -> dict:
    """Write ``NN_tracks.csv``, ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv``; returns the
    recordingMeta values. ``observations`` = [upper, lower] ``recording.Observation``s."""
    upper_marks, lower_marks = layout_markings(lanes, (LANE_WIDTH, LANE_WIDTH))
    carriageways = [road_tracks(obs, d, n)
                    for obs, d, n in zip(observations, (UPPER, LOWER), lanes)]
    return write_highd(out_dir, recording, carriageways, upper_marks, lower_marks, FRAME_RATE,
                       SIM_INFO)
