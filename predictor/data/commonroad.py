"""CommonRoad scenarios (``commonroad-io``) -> highD-format recordings (``highd_writer``).

One scenario file becomes one recording: its lanelet network gives each direction of travel a
road frame, its dynamic obstacles' trajectories become tracks. Method:

**Carriageways.** Lanelets linked by a successor / predecessor or by a same-direction left / right
neighbour form a carriageway. The one with the most lane length is the lower carriageway (highD's
drivingDirection 2, toward +x); the next one whose longest lanelet runs against it, if any, is the
upper one (direction 1). Lanelets in neither (unlinked pieces) are ignored; a vehicle whose median
distance outside both carriageways' lanelets exceeds ``OFF_ROAD`` lane widths is left out.

**Lanes.** Each lanelet gets a lane number from the links: a same-direction left neighbour is one
lane higher, a right one one lower, a successor continues the lane when its centre line starts
within half a lane width of where its predecessor's ends (a merge or split across lanes is not
followed); numbers count from 0 at the rightmost lane. A road whose links contradict each other,
or whose numbering disagrees with the lanelets' lateral order where they lie side by side, is
refused ("cannot order"), as is a lanelet that does not run along its carriageway.

**Road frame.** x is the arc length along the carriageway's reference line, y the signed lateral
offset (+ to the driver's left). The reference line is the centre line of the longest chain of
successive lanelets of one lane, in the lane nearest the middle of the road among those whose
chain is at least ``MAIN_CHAIN`` as long as the longest chain of any lane. Not simply the longest
chain: on the NGSIM files that is a ramp curving into the road (its extra arc length is the
curve), which would bend the frame of every lane by its turn. The middle lane also about halves
the largest lateral offset. Lanelet polylines of real roads zigzag (the NGSIM centre lines turn by
up to 2 degrees from one vertex to the next, a few metres apart), and lateral offsets multiply
every wiggle of the line's direction (at 15 m from the line a 1-degree kink moves x by 0.26 m), so
the line is resampled every ``REFERENCE_SPACING`` m and smoothed by a local cubic fit over
``REFERENCE_WINDOW`` m (Savitzky-Golay: straight lines stay exact; on a 205 m radius x and y stay
within 2 mm of arc length and offset), x = 0 at the chain's start. Points are projected onto it
along normals interpolated linearly between the vertices' bisector normals, so (x, y) is a
continuous function of the position, also across vertices, and the line is continued straight
beyond its ends. x is exact arc length on the line itself; off it, a vehicle's x advances by 1 /
(1 - kappa * y) per metre driven on a curve of curvature kappa (on the NGSIM files |kappa * y| <
1.4 % for 99 % of the states, 3.2 % at most).

**Lateral coordinate.** highD's format has fixed markings per carriageway, while real lanes vary
in width (3.0-4.0 m on the NGSIM files, 7.9 m in a merge taper) and appear or end (ramps, an
auxiliary lane). y is therefore normalised per lane: a centre at lateral offset d in a lanelet of
lane k whose boundaries lie at r(x) < l(x) (projected into the road frame) is written at

    y = (k + (d - r(x)) / (l(x) - r(x))) * W,

with W the carriageway's median lane width and the markings at 0, W, 2W, ...: a vehicle is in lane
k of the recording exactly when its centre is inside a lanelet of lane k, a lane change is its
centre crossing the shared boundary, and ``lane_dev`` is its offset within the real lane. Where
lanelets overlap the most central one counts; a centre outside every lanelet is placed relative to
the nearest one (its fraction then lies outside 0..1). The costs: lateral positions and speeds are
scaled by W / (local lane width) (0.87-1.14 over all NGSIM states, down to 0.33 inside a ramp
lanelet that meets the road at an angle), and lateral gaps are not true distances. A lane that
exists on part of the road only (the auxiliary lane, a ramp) keeps its place over the whole
recording: no vehicle is in it elsewhere, but ``can_right`` / ``can_left`` report it there too.

**Trajectories.** Velocities and accelerations come from the positions, not from the stored values
(the NGSIM accelerations are raw, clipped at +-3.41 m/s^2 and noisy). The road-frame centres are
fitted by a local cubic in time over ``SMOOTH_WINDOW`` = 2 s (Savitzky-Golay at the scenario's
rate, the window shifted inward at a track's ends), and position, velocity and acceleration are
the fit's value and first two derivatives at each output time, hence consistent with each other.
Why 2 s: the NGSIM positions in these files move at piecewise-constant speed between knots about
1 s apart (their speed steps by 0.2-0.5 m/s at each), which any shorter window turns into
acceleration spikes (|ax| p99 4.6 m/s^2 over 1 s, 3.1 over 2 s, 2.4 over 3 s; ax std 1.38, 1.00,
0.78); a cubic over 2 s still keeps 83 % of the peak lateral acceleration and 99.6 % of the peak
lateral speed of a 4-s minimum-jerk lane change (3 s: 67 %). An output rate other than the
scenario's evaluates the same fits at the output times (resampling). Frames count from 1 at the
scenario's time step 0.

**Vehicles.** Size from the obstacle shape (length along its heading, width across); the box
centre from the state's position and the shape's origin shift. Class Truck for trucks and buses,
Car for every other type (motorcycles, bicycles, unknown ...). Obstacles without a trajectory
(static ones, set-based predictions, none) are left out and counted, as are tracks shorter than
``MIN_STEPS`` time steps.

The upper carriageway's road-frame x is its arc length minus its reference line's length, so that
its image x, -x, lies in 0 .. length like the lower one's. A scenario with one direction gets an
empty upper carriageway with the lower one's lane layout (the format requires its markings).
"""
import os
import xml.etree.ElementTree as ElementTree
from collections import deque
from dataclasses import dataclass

import numpy as np

from predictor.data.features import lane_of
from predictor.data.highd_format import LOWER, UPPER
from predictor.data.highd_writer import (
    CarriagewayTracks,
    check_folder,
    layout_markings,
    remove_others,
    write_recording,
)
from warpfrs.errors import InputError

REFERENCE_SPACING = 1.0   # m between the reference line's resampled vertices
REFERENCE_WINDOW = 41.0   # m, local cubic smoothing of the reference line
EXTENSION = 1000.0        # m, straight continuation of the reference line beyond its ends
SMOOTH_WINDOW = 2.0       # s, local cubic fit of the trajectories
SMOOTH_ORDER = 3
MIN_STEPS = SMOOTH_ORDER + 1  # time steps a track needs (a cubic fit)
MAIN_CHAIN = 0.8          # a reference chain is at least this fraction of the longest one
OFF_ROAD = 1.0            # lane widths: a vehicle's median distance outside the lanes to skip it
INFO = {"locationId": 0, "speedLimit": -1, "month": "-", "weekDay": "-", "startTime": "-"}
TRUCK_TYPES = ("TRUCK", "BUS")
SOURCES = "sources.csv"    # recording number -> source file name, scenario id


@dataclass
class Converted:
    """One scenario as highD-format tracks, and what was left out."""

    scenario_id: str
    carriageways: list     # highd_writer.CarriagewayTracks, upper first
    upper_markings: np.ndarray
    lower_markings: np.ndarray
    vehicles: int
    no_trajectory: int     # obstacles skipped: no trajectory
    too_short: int         # tracks skipped: fewer than MIN_STEPS time steps
    off_road: int          # vehicles skipped: off both carriageways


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
    reader does not support (2018a: its header check is an AssertionError), or unreadable."""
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
        scenario, _ = commonroad.common.file_reader.CommonRoadFileReader(path).open()
    except Exception as exc:  # the reader's own checks raise anything from asserts to KeyErrors
        raise InputError(f"cannot be read ({type(exc).__name__}: {exc})") from None
    return scenario


class ReferenceLine:
    """A carriageway's reference line and the projection of points onto it (see the module
    docstring). ``length`` m; ``project`` maps world points to (arc length, left offset)."""

    def __init__(self, polyline: np.ndarray):
        """``polyline`` (n, 2) m, world frame, in the driving direction; its first point is at
        arc length 0 (the smoothing's end effects do not move the origin)."""
        from scipy.signal import savgol_filter
        from scipy.spatial import cKDTree

        given = _dedupe(polyline)
        if len(given) < 2:
            raise InputError("the reference line has fewer than two distinct points")
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(given, axis=0), axis=1))]
        n = max(int(np.ceil(arc[-1] / REFERENCE_SPACING)), 1) + 1
        grid = np.linspace(0.0, arc[-1], n)
        pts = np.stack([np.interp(grid, arc, given[:, 0]), np.interp(grid, arc, given[:, 1])],
                       axis=1)
        window = min(int(REFERENCE_WINDOW / REFERENCE_SPACING) | 1, n if n % 2 else n - 1)
        if window > SMOOTH_ORDER + 1:
            pts = savgol_filter(pts, window, SMOOTH_ORDER, axis=0, mode="interp")
        heads = _unit(pts[[1, -1]] - pts[[0, -2]])
        pts = np.vstack([pts[0] - EXTENSION * heads[0], pts, pts[-1] + EXTENSION * heads[1]])
        seg = np.diff(pts, axis=0)
        self.seg_len = np.linalg.norm(seg, axis=1)                      # (M,)
        normal = _unit(np.stack([-seg[:, 1], seg[:, 0]], axis=1))       # left normals
        self.normals = _unit(np.vstack([normal[0], normal[:-1] + normal[1:], normal[-1]]))
        self.points = pts                                               # (M + 1, 2)
        self.arc = np.r_[0.0, np.cumsum(self.seg_len)]                  # (M + 1,) m
        self.tree = cKDTree(pts)
        ends, _ = self.project(given[[0, -1]])  # arc length 0 at the given line's start
        self.arc -= ends[0]
        self.length = float(ends[1] - ends[0])

    def project(self, q: np.ndarray):
        """(K, 2) world points -> (s (K,), d (K,)) m: arc length, offset to the left."""
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        _, near = self.tree.query(q)
        m = len(self.seg_len)
        cand = np.clip(near[:, None] + np.arange(-3, 3), 0, m - 1)      # (K, 6) segments
        p0, n0, n1 = self.points[cand], self.normals[cand], self.normals[cand + 1]
        seg, dn = self.points[cand + 1] - p0, n1 - n0
        a_vec = q[:, None, :] - p0
        # u in [0, 1] with (q - p(u)) parallel to n(u): a u^2 + b u + c = 0
        a = -_cross(seg, dn)
        b = _cross(a_vec, dn) - _cross(seg, n0)
        c = _cross(a_vec, n0)
        disc = b * b - 4 * a * c
        qq = -0.5 * (b + np.where(b >= 0, 1.0, -1.0) * np.sqrt(np.maximum(disc, 0.0)))
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(qq != 0, c / qq, np.inf)
        ok = (disc >= 0) & (u >= -1e-9) & (u <= 1 + 1e-9)
        normal = (1 - u[..., None]) * n0 + u[..., None] * n1
        d = np.einsum("kij,kij->ki", a_vec - u[..., None] * seg, normal) / np.maximum(
            np.linalg.norm(normal, axis=-1), 1e-12)
        best = np.argmin(np.where(ok, np.abs(d), np.inf), axis=1)
        rows = np.arange(len(q))
        seg_id = cand[rows, best]
        s = self.arc[seg_id] + u[rows, best] * self.seg_len[seg_id]
        d = d[rows, best]
        lost = ~ok[rows, best]  # far from the line (beyond a centre of curvature): nearest vertex
        if lost.any():
            s[lost] = self.arc[near[lost]]
            d[lost] = np.einsum("kj,kj->k", q[lost] - self.points[near[lost]],
                                self.normals[near[lost]])
        return s, d


@dataclass
class Profile:
    """A lanelet in its carriageway's road frame: boundary offsets as functions of arc length."""

    begin: float        # m, arc length of its centre line's first point
    end: float          # m, ... last point
    left: tuple         # (s, d) arrays (m) of the left boundary, s ascending
    right: tuple        # (s, d) arrays of the right boundary


class Carriageway:
    """One direction of travel: its lanelets, their lane numbers and the lane-normalised road
    frame of the module docstring."""

    def __init__(self, lanelets: dict, ids: set, direction: int):
        """``ids`` of ``lanelets`` (id -> ``Lanelet``) form the carriageway of ``direction``."""
        self.direction = direction
        self.ids = sorted(ids)
        self.slot = _lane_numbers(self.ids, lanelets)
        self.lanes = max(self.slot.values()) + 1
        chain = _reference_chain(self.ids, lanelets, self.slot)
        self.reference = ReferenceLine(np.vstack([lanelets[i].center_vertices for i in chain]))
        self.profiles = {i: _profile(i, lanelets[i], self.reference) for i in self.ids}
        _check_order(self.ids, self.slot, self.profiles)
        widths = np.concatenate([np.linalg.norm(lanelets[i].left_vertices
                                                - lanelets[i].right_vertices, axis=1)
                                 for i in self.ids])
        self.width = round(float(np.median(widths)), 2)
        self.begin = min(p.begin for p in self.profiles.values())
        self.end = max(p.end for p in self.profiles.values())
        self.x_shift = self.reference.length if direction == UPPER else 0.0

    def road_frame(self, q: np.ndarray):
        """(K, 2) world points -> (K, 2) road-frame (x, y) m and (K,) distance outside the
        nearest lanelet (m, 0 inside)."""
        s, d = self.reference.project(q)
        n = len(self.ids)
        out = np.empty((n, len(s)))
        frac = np.empty((n, len(s)))
        for j, i in enumerate(self.ids):
            p = self.profiles[i]
            left, right = np.interp(s, *p.left), np.interp(s, *p.right)
            out_s = np.maximum.reduce([p.begin - s, s - p.end, np.zeros_like(s)])
            out_d = np.maximum.reduce([right - d, d - left, np.zeros_like(s)])
            out[j] = np.hypot(out_s, out_d)
            frac[j] = (d - right) / np.maximum(left - right, 0.01)
        key = np.where(out > 0, 1.0 + out, np.abs(frac - 0.5))  # inside: the most central
        best = np.argmin(key, axis=0)
        cols = np.arange(len(s))
        slot = np.array([self.slot[i] for i in self.ids])[best]
        y = (slot + frac[best, cols]) * self.width
        return np.stack([s - self.x_shift, y], axis=1), out[best, cols]

    @property
    def bounds(self) -> np.ndarray:
        """Road-frame y (m) of the markings, ascending from 0 (as ``road_frame.lane_bounds``)."""
        return self.width * np.arange(self.lanes + 1)


def carriageways(network) -> list[Carriageway]:
    """The lower carriageway of ``network`` (a ``LaneletNetwork``) and, when one runs against it,
    the upper one."""
    lanelets = {lane.lanelet_id: lane for lane in network.lanelets}
    if not lanelets:
        raise InputError("no lanelets")
    length = {i: _polyline_length(lane.center_vertices) for i, lane in lanelets.items()}
    parts = sorted(_components(lanelets), key=lambda p: (-sum(length[i] for i in p), min(p)))
    lower = Carriageway(lanelets, parts[0], LOWER)
    for part in parts[1:]:
        longest = lanelets[max(part, key=lambda i: length[i])].center_vertices
        s, _ = lower.reference.project(longest[[0, -1]])
        if s[1] < s[0]:
            return [Carriageway(lanelets, part, UPPER), lower]
    return [lower]


def convert(scenario, frame_rate: int) -> Converted:
    """``scenario`` (a CommonRoad ``Scenario``) as highD-format tracks at ``frame_rate`` Hz."""
    dt = float(scenario.dt)
    ways = carriageways(scenario.lanelet_network)
    vehicles, no_trajectory, too_short = [], len(scenario.static_obstacles), 0
    for obstacle in scenario.dynamic_obstacles:
        track = _raw_track(obstacle)
        if track is None:
            no_trajectory += 1
        elif len(track[0]) < MIN_STEPS:
            too_short += 1
        else:
            vehicles.append((obstacle, *track))
    if not vehicles:
        raise InputError("no vehicle with a trajectory" if not too_short else
                         f"no vehicle with a trajectory of at least {MIN_STEPS} time steps")
    starts = np.cumsum([0] + [len(v[1]) for v in vehicles])
    world = np.concatenate([v[2] for v in vehicles])
    mapped = [w.road_frame(world) for w in ways]
    rows = {w.direction: [] for w in ways}
    sizes = {w.direction: {} for w in ways}
    off_road = 0
    for v, (obstacle, steps, _, size) in enumerate(vehicles):
        part = slice(starts[v], starts[v + 1])
        outside = [np.median(m[1][part]) / w.width for w, m in zip(ways, mapped)]
        k = int(np.argmin(outside))
        if outside[k] > OFF_ROAD:
            off_road += 1
            continue
        frame, pos, vel, acc = smooth(steps * dt, mapped[k][0][part], frame_rate)
        if not len(frame):
            too_short += 1
            continue
        way = ways[k]
        rows[way.direction].append((obstacle.obstacle_id, frame, pos, vel, acc,
                                    lane_of(pos[:, 1], way.bounds)))
        sizes[way.direction][obstacle.obstacle_id] = size
    if not any(rows.values()):
        raise InputError(f"no vehicle left ({off_road} off the road, {too_short} too short)")
    tracks = [_carriageway_tracks(w, rows[w.direction], sizes[w.direction])
              for w in ways if rows[w.direction]]
    lanes = {w.direction: (w.lanes, w.width) for w in ways}
    lanes.setdefault(UPPER, lanes[LOWER])
    upper, lower = layout_markings((lanes[UPPER][0], lanes[LOWER][0]),
                                   (lanes[UPPER][1], lanes[LOWER][1]))
    return Converted(str(scenario.scenario_id), tracks, upper, lower,
                     sum(len(r) for r in rows.values()), no_trajectory, too_short, off_road)


def smooth(times: np.ndarray, values: np.ndarray, frame_rate: int):
    """Local cubic fit of one track (module docstring), evaluated at the output frames.

    Args:
        times: (T,) s, ascending sample times (time step * dt), T >= MIN_STEPS.
        values: (T, C) the samples (road-frame positions, m).
        frame_rate: output rate, Hz; output frame f is at time (f - 1) / frame_rate.

    Returns: frames (F,) int, and the fit's value (F, C), first (F, C) and second (F, C)
    derivatives (m, m/s, m/s^2) at those frames' times within [times[0], times[-1]].
    """
    first = int(np.ceil(times[0] * frame_rate - 1e-6))
    last = int(np.floor(times[-1] * frame_rate + 1e-6))
    frames = np.arange(first, last + 1) + 1
    t_out = (frames - 1) / frame_rate
    step = float(np.median(np.diff(times)))
    n = min(2 * int(round(SMOOTH_WINDOW / 2 / step)) + 1, len(times))  # >= MIN_STEPS
    right = np.clip(np.searchsorted(times, t_out), 1, len(times) - 1)
    centre = np.where(t_out - times[right - 1] < times[right] - t_out, right - 1, right)
    start = np.clip(centre - n // 2, 0, len(times) - n)
    idx = start[:, None] + np.arange(n)                        # (F, n)
    scale = SMOOTH_WINDOW / 2
    tau = (times[idx] - t_out[:, None]) / scale                # (F, n), dimensionless
    vander = tau[..., None] ** np.arange(SMOOTH_ORDER + 1)     # (F, n, p + 1)
    vt = np.swapaxes(vander, 1, 2)
    coef = np.linalg.solve(vt @ vander, vt @ values[idx])      # (F, p + 1, C)
    return frames, coef[:, 0], coef[:, 1] / scale, 2 * coef[:, 2] / scale**2


def import_files(paths, out_dir: str, frame_rate: int = 10, overwrite: bool = False,
                 report=None, progress: bool = True) -> list:
    """Convert the scenario files ``paths`` into highD-format recordings in ``out_dir``.

    Recording NN is the file at position NN of ``paths`` (from 1), so a number names the same
    input whatever else fails; ``out_dir/sources.csv`` maps each number to the file's name and
    scenario id. A file that cannot be converted is passed to ``report(path, reason)`` and left
    out. A folder that is not empty is refused unless ``overwrite``; then the recordings this run
    does not write again are removed, so the folder holds this run's only (``check_folder``).

    Returns (number, path, ``Converted``) per recording written; ``InputError`` when none was.
    """
    import csv
    import io

    from tqdm import tqdm

    from warpfrs.outputs import atomic_write

    commonroad_io()
    if not (frame_rate > 0 and float(frame_rate) % 5 == 0):
        raise InputError(f"--frame-rate must be a positive multiple of 5 Hz (the samples are "
                         f"5 Hz), got {frame_rate:g}")
    frame_rate = int(frame_rate)
    before = check_folder(out_dir, overwrite)
    os.makedirs(out_dir, exist_ok=True)
    done, seen = [], {}
    for number, path in enumerate(tqdm(paths, desc="importing", unit="file",
                                       disable=not progress), start=1):
        real = os.path.realpath(path)
        try:
            if real in seen:
                raise InputError(f"the same file as recording {seen[real]:02d}")
            result = convert(read_scenario(path), frame_rate)
        except InputError as exc:
            if report is not None:
                report(path, str(exc))
            continue
        write_recording(out_dir, number, result.carriageways, result.upper_markings,
                        result.lower_markings, frame_rate, INFO)
        seen[real] = number
        done.append((number, path, result))
    if not done:
        raise InputError(f"none of the {len(paths)} files could be converted")
    table = io.StringIO()
    writer = csv.writer(table, lineterminator="\n")
    writer.writerow(["recording", "file", "scenario_id"])
    writer.writerows([f"{n:02d}", os.path.basename(p), r.scenario_id] for n, p, r in done)
    with atomic_write(os.path.join(out_dir, SOURCES), "w") as fh:
        fh.write(table.getvalue())
    remove_others(out_dir, before, [n for n, _, _ in done])
    return done


def _raw_track(obstacle):
    """(time steps (T,) int, box centres (T, 2) m, (length m, width m, is_truck)) of a dynamic
    obstacle, or None without a trajectory."""
    trajectory = getattr(obstacle.prediction, "trajectory", None)
    if trajectory is None:
        return None
    states = {s.time_step: s for s in [obstacle.initial_state, *trajectory.state_list]}
    steps = np.array(sorted(states))
    centre = np.array([states[t].position for t in steps], dtype=float).reshape(-1, 2)
    length, width, offset = _shape(obstacle.obstacle_shape)
    if np.any(offset != 0):  # the state's position is not the box centre (rear-axle origin)
        heading = np.array([getattr(states[t], "orientation", 0.0) for t in steps], dtype=float)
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
        return float(shape.length), float(shape.width), np.array([-shape.origin_x_shift, 0.0])
    if hasattr(shape, "vertices"):
        v = np.asarray(shape.vertices, dtype=float)
        lo, hi = v.min(axis=0), v.max(axis=0)
    else:  # other shapes (trucks with trailers): the occupancy at the origin, heading 0
        from commonroad.scenario.state import InitialState

        state = InitialState(time_step=0, position=np.zeros(2), orientation=0.0)
        b = shape.compute_occupancy_for_state(state).shapely_object.bounds
        lo, hi = np.array(b[:2]), np.array(b[2:])
    return float(hi[0] - lo[0]), float(hi[1] - lo[1]), (lo + hi) / 2


def _carriageway_tracks(way: Carriageway, rows: list, sizes: dict) -> CarriagewayTracks:
    """The writer's input for one carriageway from (id, frame, pos, vel, acc, lane) per vehicle
    (at least one)."""
    ids, frame, pos, vel, acc, lane = zip(*rows)
    return CarriagewayTracks(
        direction=way.direction, frame=np.concatenate(frame),
        vehicle=np.repeat(np.array(ids, dtype=np.int64), [len(f) for f in frame]),
        position=np.concatenate(pos), velocity=np.concatenate(vel),
        acceleration=np.concatenate(acc), lane=np.concatenate(lane), sizes=sizes,
        section=(way.begin - way.x_shift, way.end - way.x_shift))


def _components(lanelets: dict) -> list[set]:
    """Lanelet id sets linked by successors / predecessors and same-direction neighbours."""
    parts, seen = [], set()
    for start in lanelets:
        if start in seen:
            continue
        part, queue = set(), deque([start])
        while queue:
            i = queue.popleft()
            if i in part:
                continue
            part.add(i)
            queue.extend(j for j, _ in _links(lanelets[i]) if j in lanelets and j not in part)
        seen |= part
        parts.append(part)
    return parts


def _links(lanelet):
    """(neighbour id, lane step) pairs of a lanelet: left +1, right -1, successor / predecessor
    0 (same-direction neighbours only)."""
    out = [(j, 0) for j in [*lanelet.successor, *lanelet.predecessor]]
    if lanelet.adj_left is not None and lanelet.adj_left_same_direction:
        out.append((lanelet.adj_left, 1))
    if lanelet.adj_right is not None and lanelet.adj_right_same_direction:
        out.append((lanelet.adj_right, -1))
    return out


def _lane_numbers(ids: list, lanelets: dict) -> dict:
    """Lane number (0 = rightmost) of every lanelet of ``ids``, from the links (module
    docstring); a successor link that is a merge or split across lanes is not followed."""
    members = set(ids)
    start = max(ids, key=lambda i: (len(_links(lanelets[i])), -i))  # a well-linked main lane
    slot, queue = {start: 0}, deque([start])
    while queue:
        i = queue.popleft()
        for j, step in _links(lanelets[i]):
            if j not in members or (step == 0 and not _continues(lanelets, i, j)):
                continue
            if j not in slot:
                slot[j] = slot[i] + step
                queue.append(j)
            elif slot[j] != slot[i] + step:
                raise InputError(f"cannot order the lanes: lanelet {j} would be in lanes "
                                 f"{slot[j]} and {slot[i] + step} (relative to lanelet {start})")
    missing = sorted(members - set(slot))
    if missing:
        raise InputError(f"cannot order the lanes: lanelet {missing[0]} is linked only by a "
                         f"merge or split")
    low = min(slot.values())
    return {i: k - low for i, k in slot.items()}


def _continues(lanelets: dict, i: int, j: int) -> bool:
    """Whether lanelets i and j, one the other's successor, are one lane: the later one's centre
    line starts within half a lane width of where the earlier one's ends."""
    a, b = (i, j) if j in lanelets[i].successor else (j, i)
    first, second = lanelets[a], lanelets[b]
    half = np.linalg.norm(first.left_vertices[-1] - first.right_vertices[-1]) / 2
    return bool(np.linalg.norm(second.center_vertices[0] - first.center_vertices[-1]) < half)


def _reference_chain(ids: list, lanelets: dict, slot: dict) -> list[int]:
    """The lanelets of the reference line: the longest chain of successors within one lane, in the
    lane nearest the middle of the road among those whose chain is at least ``MAIN_CHAIN`` as long
    as the longest one (a ramp or auxiliary lane at the edge is not chosen, and the largest
    lateral offset, hence the 1 / (1 - kappa y) scaling of x, is about halved)."""
    best = {}

    def walk(i, path):
        if i in path:
            raise InputError(f"cannot order the road: lanelet {i} is its own successor")
        if i not in best:
            tails = [walk(j, path | {i}) for j in lanelets[i].successor
                     if j in slot and slot[j] == slot[i]]
            tail = max(tails, key=lambda t: t[0], default=(0.0, []))
            best[i] = (_polyline_length(lanelets[i].center_vertices) + tail[0], [i] + tail[1])
        return best[i]

    chains = [walk(i, frozenset()) for i in ids]
    longest = max(length for length, _ in chains)
    middle = max(slot.values()) / 2
    fit = [(abs(slot[c[0]] - middle), -length, c) for length, c in chains
           if length >= MAIN_CHAIN * longest]
    return min(fit, key=lambda f: f[:2])[2]


def _profile(i: int, lanelet, ref: ReferenceLine) -> Profile:
    """A lanelet's boundaries in the road frame of ``ref``; refused when they run against it."""
    parts = []
    for name in ("left_vertices", "right_vertices", "center_vertices"):
        s, d = ref.project(_dedupe(getattr(lanelet, name)))
        if len(s) > 1 and np.any(np.diff(s) < -0.5):
            raise InputError(f"cannot order the road: lanelet {i} does not run along the "
                             f"carriageway")
        keep = np.r_[True, np.diff(np.maximum.accumulate(s)) > 0]
        parts.append((s[keep], d[keep]))
    centre = parts[2][0]
    return Profile(float(centre[0]), float(centre[-1]), parts[0], parts[1])


def _check_order(ids: list, slot: dict, profiles: dict) -> None:
    """Refuse lane numbers that disagree with the lateral order of lanelets side by side."""
    for a_pos, a in enumerate(ids):
        for b in ids[a_pos + 1:]:
            pa, pb = profiles[a], profiles[b]
            lo, hi = max(pa.begin, pb.begin), min(pa.end, pb.end)
            if hi - lo < 1.0:
                continue
            s = np.linspace(lo, hi, 5)[1:-1]
            ra, la = np.interp(s, *pa.right), np.interp(s, *pa.left)
            rb, lb = np.interp(s, *pb.right), np.interp(s, *pb.left)
            if slot[a] == slot[b]:
                ok = np.all((ra < lb) & (rb < la))
            elif slot[a] < slot[b]:
                ok = np.all(ra + la < rb + lb)
            else:
                ok = np.all(rb + lb < ra + la)
            if not ok:
                raise InputError(f"cannot order the lanes: lanelets {a} (lane {slot[a]}) and "
                                 f"{b} (lane {slot[b]}) lie the other way round")


def _dedupe(points: np.ndarray) -> np.ndarray:
    """(n, 2) polyline without repeated consecutive points (closer than 1 mm)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) < 2:
        return points
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return points[np.r_[True, step > 1e-3]]


def _polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(np.asarray(points, dtype=float), axis=0), axis=1).sum())


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
