"""Reading a CommonRoad file: the scenario, checked where the conversion relies on it, and each
obstacle's states as recorded (time steps in the file's order, box centres, size)."""
import os
import warnings
import xml.etree.ElementTree as ElementTree

import numpy as np

from predictor.data.plausibility import MAX_GAP, MIN_TIME_STEP
from warpfrs.errors import InputError
from warpfrs.values import is_number

TRUCK_TYPES = ("TRUCK", "BUS")


def commonroad_io():
    """The ``commonroad`` package, or ``InputError`` saying how to install it."""
    try:
        import commonroad
        import commonroad.common.file_reader  # noqa: F401  (the reader, for read_scenario)
    except ImportError:
        raise InputError("CommonRoad files need the commonroad-io package "
                         "(pip install commonroad-io)") from None
    return commonroad


def read_scenario(path: str):
    """The ``commonroad.scenario.scenario.Scenario`` in ``path``; ``InputError`` with the reason
    (without the path) when the file is missing, not a CommonRoad file, of a format version the
    reader does not support (2018a: its header check is an AssertionError), unreadable, or of a
    time step outside ``MIN_TIME_STEP`` .. ``MAX_GAP``."""
    commonroad = commonroad_io()
    if not os.path.isfile(path):
        raise InputError("not a file" if os.path.exists(path) else "no such file")
    try:
        root = next(ElementTree.iterparse(path, events=("start",)))[1]
    except (ElementTree.ParseError, StopIteration) as exc:
        raise InputError(f"not an XML file ({exc})") from None
    if root.tag != "commonRoad":
        raise InputError(f"not a CommonRoad scenario (root element <{root.tag}>)")
    version = root.get("commonRoadVersion")
    supported = sorted(commonroad.SUPPORTED_COMMONROAD_VERSIONS)
    if version not in supported:
        raise InputError(f"CommonRoad format version {version!r} is not supported "
                         f"(commonroad-io reads {', '.join(supported)})")
    try:
        with warnings.catch_warnings():  # its geometry's warnings on bad numbers: checked below
            warnings.simplefilter("ignore", RuntimeWarning)
            scenario, _ = commonroad.common.file_reader.CommonRoadFileReader(path).open()
    except Exception as exc:  # the reader's own checks raise anything from asserts to KeyErrors
        raise InputError(f"cannot be read ({type(exc).__name__}: {exc})") from None
    dt = scenario.dt
    if not (is_number(dt) and MIN_TIME_STEP <= dt <= MAX_GAP):
        raise InputError(f"timeStepSize {dt!r}: must be a time step of {MIN_TIME_STEP:g} to "
                         f"{MAX_GAP:g} s")
    return scenario


def raw_track(obstacle):
    """(time steps (T,) int, box centres (T, 2) m, (length m, width m, is_truck)) of a dynamic
    obstacle, states in the file's order, or None without a trajectory."""
    trajectory = getattr(obstacle.prediction, "trajectory", None)
    if trajectory is None:
        return None
    states = [obstacle.initial_state, *trajectory.state_list]
    steps = np.array([s.time_step for s in states], dtype=float)
    centre = np.array([s.position for s in states], dtype=float).reshape(-1, 2)
    length, width, offset = _shape(obstacle.obstacle_shape)
    if np.any(offset != 0):  # the state's position is not the box centre (rear-axle origin)
        heading = np.array([getattr(s, "orientation", 0.0) for s in states], dtype=float)
        # (a state without an orientation is taken as heading 0: only shifted origins need one)
        c, s = np.cos(heading), np.sin(heading)
        centre += np.stack([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]], axis=1)
    return steps, centre, (length, width, obstacle.obstacle_type.name in TRUCK_TYPES)


def _shape(shape) -> tuple:
    """(length m, width m, (2,) m offset of the box centre from the obstacle's origin, in its own
    frame) of an obstacle shape."""
    if hasattr(shape, "radius"):  # a circle (its occupancy's polygon has half the radius)
        return 2.0 * shape.radius, 2.0 * shape.radius, np.zeros(2)
    if hasattr(shape, "length") and hasattr(shape, "width"):
        return float(shape.length), float(shape.width), np.array([-getattr(shape, "origin_x_shift", 0.0), 0.0])
    if hasattr(shape, "vertices"):
        v = np.asarray(shape.vertices, dtype=float)
        lo, hi = v.min(axis=0), v.max(axis=0)
    else:  # other shapes (trucks with trailers): the occupancy at the origin, heading 0
        from commonroad.scenario.state import InitialState

        state = InitialState(time_step=0, position=np.zeros(2), orientation=0.0)
        b = shape.compute_occupancy_for_state(state).shapely_object.bounds
        lo, hi = np.array(b[:2]), np.array(b[2:])
    return float(hi[0] - lo[0]), float(hi[1] - lo[1]), (lo + hi) / 2
