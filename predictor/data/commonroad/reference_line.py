"""A carriageway's reference line: a smoothed, resampled centre line and the projection of world
points onto it as (arc length, offset to the left), continuous across vertices and continued
straight beyond the line's ends (docs/data.md, "CommonRoad import": road frame)."""
import numpy as np

from warpfrs.errors import InputError

SPACING = 1.0       # m between the reference line's resampled vertices
WINDOW = 41.0       # m, local cubic smoothing of the reference line
ORDER = 3           # the smoothing's polynomial order
EXTENSION = 1000.0  # m, straight continuation of the reference line beyond its ends
MAX_LENGTH = 100e3  # m, the longest reference line resampled (a scenario is a road window)


class ReferenceLine:
    """A reference line; ``length`` m; ``project`` maps world points to (arc length, left
    offset)."""

    def __init__(self, polyline: np.ndarray):
        """``polyline`` (n, 2) m, world frame, in the driving direction; its first point is at
        arc length 0 (the smoothing's end effects do not move the origin)."""
        from scipy.signal import savgol_filter
        from scipy.spatial import cKDTree

        given = dedupe(polyline)
        if len(given) < 2:
            raise InputError("the reference line has fewer than two distinct points")
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(given, axis=0), axis=1))]
        if not arc[-1] <= MAX_LENGTH:
            raise InputError(f"the reference line is {arc[-1] / 1e3:.3g} km long, beyond "
                             f"{MAX_LENGTH / 1e3:g} km")
        n = max(int(np.ceil(arc[-1] / SPACING)), 1) + 1
        grid = np.linspace(0.0, arc[-1], n)
        pts = np.stack([np.interp(grid, arc, given[:, 0]), np.interp(grid, arc, given[:, 1])],
                       axis=1)
        window = min(int(WINDOW / SPACING) | 1, n if n % 2 else n - 1)
        if window > ORDER + 1:
            pts = savgol_filter(pts, window, ORDER, axis=0, mode="interp")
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


def dedupe(points: np.ndarray) -> np.ndarray:
    """(n, 2) polyline without repeated consecutive points (closer than 1 mm)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) < 2:
        return points
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return points[np.r_[True, step > 1e-3]]


def polyline_length(points: np.ndarray) -> float:
    """m, the summed segment lengths of an (n, 2) polyline."""
    return float(np.linalg.norm(np.diff(np.asarray(points, dtype=float), axis=0), axis=1).sum())


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
