"""What a recorded track may hold and still be road traffic: the limits `warpfrs data
import-commonroad` applies before it writes a track, and that any recording can be checked
against (`track_problem`). The limits and why each is where it is: docs/data.md, "Plausibility".
"""
import numpy as np

MAX_COORDINATE = 1e8     # m, a position's coordinates in a planar world frame
MAX_SPEED = 70.0          # m/s (252 km/h)
MAX_ACCELERATION = 30.0   # m/s^2 per axis (3 g)
MAX_GAP = 1.0             # s between two recorded states of one track
MIN_TIME_STEP = 1e-3      # s, the finest sampling read (1 kHz)
MAX_FRAME_RATE = 100      # Hz, output frames
MAX_SPAN = 3600.0         # s, one track's first to last state
LENGTH = (0.2, 60.0)      # m, a vehicle's length along its heading
WIDTH = (0.2, 6.0)        # m, ... across it


def position_problem(points: np.ndarray):
    """Why these world positions (m) are not on Earth's map, or None."""
    points = np.asarray(points, dtype=float)
    if not np.all(np.isfinite(points)):
        return "a position is not finite"
    if points.size and np.abs(points).max() > MAX_COORDINATE:
        return f"a position is beyond {MAX_COORDINATE:g} m"
    return None


def size_problem(length: float, width: float):
    """Why a vehicle of this size (m) is no road vehicle, or None."""
    for name, value, (low, high) in (("length", length, LENGTH), ("width", width, WIDTH)):
        if not (np.isfinite(value) and low <= value <= high):
            return f"{name} {value:.3g} m is outside {low:g}..{high:g} m"
    return None


def motion_problem(position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray):
    """Why these (T, 2) positions (m), velocities (m/s) and accelerations (m/s^2) are not a
    vehicle's, or None: a value that is not finite, a speed above `MAX_SPEED`, an acceleration
    component above `MAX_ACCELERATION`."""
    for name, values in (("position", position), ("velocity", velocity), ("acceleration", acceleration)):
        if not np.all(np.isfinite(values)):
            return f"a {name} is not finite"
    speed = float(np.max(np.linalg.norm(velocity, axis=1), initial=0.0))
    if speed > MAX_SPEED:
        return f"speed {speed:.3g} m/s beyond {MAX_SPEED:g} m/s"
    accel = float(np.max(np.abs(acceleration), initial=0.0))
    if accel > MAX_ACCELERATION:
        return f"acceleration {accel:.3g} m/s^2 beyond {MAX_ACCELERATION:g} m/s^2"
    return None


def times_problem(times: np.ndarray):
    """Why these state times (s, in the file's order) are no track to interpolate, or None: not
    increasing, a gap above `MAX_GAP`, a span above `MAX_SPAN`."""
    step = np.diff(times)
    if not np.all(np.isfinite(times)) or np.any(step <= 0):
        return "its time steps do not increase"
    if len(step) and step.max() > MAX_GAP + 1e-9:
        return f"a gap of {step.max():.3g} s between two states, beyond {MAX_GAP:g} s"
    if times[-1] - times[0] > MAX_SPAN:
        return f"it spans {times[-1] - times[0]:.3g} s, beyond {MAX_SPAN:g} s"
    return None


def track_problem(track, frame_rate: float):
    """Why a `predictor.data.highd.Track` read from a recording of `frame_rate` Hz breaks a limit
    of this module, or None (frames consecutive, size, motion; `corner` stands in for position)."""
    frames = np.asarray(track.frame)
    if np.any(np.diff(frames) != 1):
        return "its frames are not consecutive"
    if not (0 < frame_rate <= MAX_FRAME_RATE):
        return f"frame rate {frame_rate:g} Hz is outside 0..{MAX_FRAME_RATE} Hz"
    if (frames[-1] - frames[0]) / frame_rate > MAX_SPAN:
        return f"it spans more than {MAX_SPAN:g} s"
    return (size_problem(track.length, track.width)
            or motion_problem(track.corner, track.velocity, track.acceleration))
