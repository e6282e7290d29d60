"""Statistics of sets of highD-format recordings: one set next to highD's published figures
(``format_summary``), or several sets side by side (``format_comparison``), e.g. simulated and
recorded traffic.

Lane change: the vehicle's lane number (``road_frame``) changes. Its extent: the contiguous run
of frames around the crossing where the lateral speed |vy| is at least ``MOVING`` m/s; duration
is that run's length, peak lateral acceleration the largest |ay| in it. Changes whose run touches
either end of the track are counted but not measured.

Every figure is independent of the frame rate, so recordings at 25 Hz (simulated, highD) and
10 Hz (NGSIM) compare directly: a frame stands for 1 / frame rate seconds, and the distributions
of speed and acceleration are over time (each frame weighted by its duration), not over frames;
durations are frames / frame rate; rates are per hour of recording or of vehicle time in view.
Flow and density per lane are Edie's: over each carriageway's stretch in view (the x range its
vehicles' centres cover) and the recording's duration, flow = distance driven / (length x
duration), density = time spent / (length x duration), divided by its number of lanes.
"""
import os

import numpy as np

from predictor.data.highd import read_folder
from predictor.data.road_frame import lane_bounds, to_road_frame

MOVING = 0.1  # m/s, lateral speed that counts as moving sideways

# highD's published figures (Krajewski et al. 2018, ITSC; highD website)
HIGHD = {"recordings": 60, "hours": 16.5, "vehicles": 110_500, "lane_changes": 5_600,
         "driven_km": 45_000, "median_visible_s": 13.6}


def lane_change_shapes(track, frame_rate: float) -> list[tuple[float, float, float, float]]:
    """(duration s, peak |ay| m/s^2, peak |vy| m/s, +1 left / -1 right) per measurable change
    of a ``RoadTrack`` recorded at ``frame_rate`` Hz."""
    changes = np.flatnonzero(track.lane[1:] != track.lane[:-1]) + 1
    moving = np.abs(track.velocity[:, 1]) >= MOVING
    out = []
    for c in changes:
        a = c
        while a > 0 and moving[a - 1]:
            a -= 1
        b = c
        while b < len(moving) - 1 and moving[b + 1]:
            b += 1
        if a == 0 or b == len(moving) - 1 or not moving[c]:
            continue
        out.append(((b - a + 1) / frame_rate, float(np.abs(track.acceleration[a:b + 1, 1]).max()),
                    float(np.abs(track.velocity[a:b + 1, 1]).max()),
                    1.0 if track.lane[c] > track.lane[c - 1] else -1.0))
    return out


def summarise(folders) -> dict:
    """Counts, lane-change shapes and time-weighted motion over all recordings of ``folders``."""
    n_rec = hours = vehicles = trucks = changes = 0
    driven_m = area = 0.0  # area: sum over carriageways of stretch (m) x duration (h) x lanes
    visible, shapes, motion = [], [], []
    for folder in folders:
        for rec in read_folder(folder):
            n_rec += 1
            first = min(int(t.frame[0]) for t in rec.tracks)
            duration = (max(int(t.frame[-1]) for t in rec.tracks) - first + 1) / rec.frame_rate
            hours += duration / 3600
            stretch = {}
            for track in rec.tracks:
                rt = to_road_frame(track, rec)
                vehicles += 1
                trucks += rt.is_truck
                visible.append(len(rt.frame) / rec.frame_rate)
                driven_m += abs(rt.position[-1, 0] - rt.position[0, 0])
                changes += int(np.count_nonzero(rt.lane[1:] != rt.lane[:-1]))
                shapes += lane_change_shapes(rt, rec.frame_rate)
                motion.append(np.column_stack([rt.velocity[:, 0], rt.acceleration,
                                               np.full(len(rt.frame), 1 / rec.frame_rate)]))
                lo, hi = stretch.get(rt.direction, (np.inf, -np.inf))
                stretch[rt.direction] = (min(lo, rt.position[:, 0].min()),
                                         max(hi, rt.position[:, 0].max()))
            for direction, (lo, hi) in stretch.items():
                area += (hi - lo) * duration / 3600 * (len(lane_bounds(rec, direction)) - 1)
    s = np.array(shapes).reshape(-1, 4)
    m = np.concatenate(motion) if motion else np.zeros((0, 4))
    return {"recordings": n_rec, "hours": hours, "vehicles": vehicles, "trucks": trucks,
            "driven_km": driven_m / 1000, "visible": np.array(visible), "lane_changes": changes,
            "left": int((s[:, 3] > 0).sum()), "right": int((s[:, 3] < 0).sum()),
            "duration": s[:, 0], "peak_ay": s[:, 1], "peak_vy": s[:, 2],
            "speed": m[:, 0], "ax": m[:, 1], "ay": m[:, 2], "frame_s": m[:, 3],
            "vehicle_hours": float(m[:, 3].sum()) / 3600, "lane_km_hours": area / 1000}


def weighted_percentile(values, weights, q):
    """Percentile(s) ``q`` (0-100) of ``values`` weighted by ``weights``: each value sits at the
    middle of its share of the total weight (numpy's "hazen" method when the weights are equal);
    NaN for no values."""
    values, weights = np.asarray(values, dtype=float), np.asarray(weights, dtype=float)
    if not len(values):
        return np.full(np.shape(q), np.nan)
    order = np.argsort(values, kind="stable")
    w = weights[order]
    at = (np.cumsum(w) - w / 2) / w.sum()
    return np.interp(np.asarray(q, dtype=float) / 100, at, values[order])


def _spread(v, digits=2) -> str:
    """'median (p10-p90)' of per-event values, '-' for none."""
    if not len(v):
        return "-"
    p10, p50, p90 = np.percentile(v, [10, 50, 90])
    return f"{p50:.{digits}f} ({p10:.{digits}f}-{p90:.{digits}f})"


def format_summary(s: dict) -> str:
    """A markdown table of ``summarise``'s result next to highD's published figures."""
    h = HIGHD
    rows = [
        ("recordings", s["recordings"], h["recordings"]),
        ("hours recorded", f"{s['hours']:.2f}", h["hours"]),
        ("vehicles", s["vehicles"], f"{h['vehicles']:,}"),
        ("vehicles per hour", f"{s['vehicles'] / s['hours']:.0f}",
         f"{h['vehicles'] / h['hours']:.0f}"),
        ("vehicles per recording", f"{s['vehicles'] / s['recordings']:.0f}",
         f"{h['vehicles'] / h['recordings']:.0f} (17 min avg)"),
        ("truck share", f"{s['trucks'] / max(s['vehicles'], 1):.2f}", "-"),
        ("driven km", f"{s['driven_km']:.0f}", f"~{h['driven_km']:,}"),
        ("visible s per vehicle, median", f"{np.median(s['visible']):.1f}",
         h["median_visible_s"]),
        ("lane changes", s["lane_changes"], f"~{h['lane_changes']:,}"),
        ("lane changes per hour", f"{s['lane_changes'] / s['hours']:.0f}",
         f"{h['lane_changes'] / h['hours']:.0f}"),
        ("lane changes per vehicle", f"{s['lane_changes'] / max(s['vehicles'], 1):.3f}",
         f"{h['lane_changes'] / h['vehicles']:.3f}"),
        ("measured changes left / right", f"{s['left']} / {s['right']}", "-"),
        ("duration s, median (p10-p90)", _spread(s["duration"]), "typ. 4-6 (humans)"),
        ("peak lateral acc. m/s^2", _spread(s["peak_ay"]), "typ. 1-2 (humans)"),
        ("peak lateral speed m/s", _spread(s["peak_vy"]), "-"),
    ]
    lines = ["| quantity | these recordings | highD |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def comparison_rows(s: dict) -> list[tuple[str, str]]:
    """(quantity, value) rows of one set for ``format_comparison``."""
    def over_time(key, qs):
        return " / ".join(f"{v:.2f}" for v in weighted_percentile(s[key], s["frame_s"], qs))

    n, veh_h = max(s["vehicles"], 1), s["vehicle_hours"]
    lane_km_h = s["lane_km_hours"]
    return [
        ("recordings", f"{s['recordings']}"),
        ("hours recorded", f"{s['hours']:.3f}"),
        ("vehicles", f"{s['vehicles']}"),
        ("vehicle-hours in view", f"{veh_h:.2f}"),
        ("vehicles per hour", f"{s['vehicles'] / s['hours']:.0f}"),
        ("flow per lane, veh/h", f"{s['driven_km'] / lane_km_h:.0f}" if lane_km_h else "-"),
        ("density per lane, veh/km", f"{veh_h / lane_km_h:.1f}" if lane_km_h else "-"),
        ("truck share", f"{s['trucks'] / n:.2f}"),
        ("speed m/s, p10 / median / p90", over_time("speed", [10, 50, 90])),
        ("ax m/s^2, p5 / p95", over_time("ax", [5, 95])),
        ("ay m/s^2, p5 / p95", over_time("ay", [5, 95])),
        ("visible s per vehicle, median", f"{np.median(s['visible']):.1f}"),
        ("lane changes", f"{s['lane_changes']}"),
        ("lane changes per vehicle-hour", f"{s['lane_changes'] / veh_h:.1f}" if veh_h else "-"),
        ("lane changes per vehicle", f"{s['lane_changes'] / n:.3f}"),
        ("measured changes left / right", f"{s['left']} / {s['right']}"),
        ("lane-change duration s, median (p10-p90)", _spread(s["duration"])),
        ("peak lateral acc. in changes m/s^2, median (p10-p90)", _spread(s["peak_ay"])),
    ]


def format_comparison(sets: list[tuple[str, dict]]) -> str:
    """A markdown table with one column per (label, ``summarise`` result)."""
    columns = [comparison_rows(s) for _, s in sets]
    lines = ["| quantity | " + " | ".join(label for label, _ in sets) + " |",
             "|---" * (len(sets) + 1) + "|"]
    for i, (name, _) in enumerate(columns[0]):
        lines.append(f"| {name} | " + " | ".join(c[i][1] for c in columns) + " |")
    return "\n".join(lines)


def label(folders) -> str:
    """Column label of a set of folders: their paths, joined by ' + '."""
    return " + ".join(os.path.normpath(f) for f in folders)
