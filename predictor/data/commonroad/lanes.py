"""The lane graph of a lanelet network: carriageways (directions of travel), the lane number of
every lanelet, and each carriageway's lane-normalised road frame (docs/data.md, "CommonRoad
import": carriageways, lanes, road frame, lateral coordinate)."""
from collections import deque
from dataclasses import dataclass

import numpy as np

from predictor.data.commonroad.reference_line import ReferenceLine, dedupe, polyline_length
from predictor.data.highd_format import LOWER, UPPER
from predictor.data.plausibility import position_problem
from warpfrs.errors import InputError

MAIN_CHAIN = 0.8  # a reference chain is at least this fraction of the longest one
VERTICES = ("left_vertices", "center_vertices", "right_vertices")


@dataclass
class Profile:
    """A lanelet in its carriageway's road frame: boundary offsets as functions of arc length."""

    begin: float        # m, arc length of its centre line's first point
    end: float          # m, ... last point
    left: tuple         # (s, d) arrays (m) of the left boundary, s ascending
    right: tuple        # (s, d) arrays of the right boundary


class Carriageway:
    """One direction of travel: its lanelets, their lane numbers and the lane-normalised road
    frame (docs/data.md)."""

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
    the upper one; ``InputError`` for a lanelet whose polylines are not points on the map."""
    lanelets = {lane.lanelet_id: lane for lane in network.lanelets}
    if not lanelets:
        raise InputError("no lanelets")
    for i, lane in lanelets.items():
        for name in VERTICES:
            points = np.asarray(getattr(lane, name), dtype=float)
            if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
                raise InputError(f"lanelet {i}: its {name.replace('_', ' ')} are not a polyline")
            if problem := position_problem(points):
                raise InputError(f"lanelet {i}, {name.replace('_', ' ')}: {problem}")
    length = {i: polyline_length(lane.center_vertices) for i, lane in lanelets.items()}
    parts = sorted(_components(lanelets), key=lambda p: (-sum(length[i] for i in p), min(p)))
    lower = Carriageway(lanelets, parts[0], LOWER)
    for part in parts[1:]:
        longest = lanelets[max(part, key=lambda i: length[i])].center_vertices
        s, _ = lower.reference.project(longest[[0, -1]])
        if s[1] < s[0]:
            return [Carriageway(lanelets, part, UPPER), lower]
    return [lower]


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
            best[i] = (polyline_length(lanelets[i].center_vertices) + tail[0], [i] + tail[1])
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
        s, d = ref.project(dedupe(getattr(lanelet, name)))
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


