"""Rerun recordings of risk-loop runs: one ``log_*`` function per kind of data.

Entity tree per event (``{event}`` is the event's name, e.g. ``cutin_v31_d3``), in the road frame
(x along the road, y to the left, m):

- ``{event}/world/lanes``: lane markings (static).
- ``{event}/world/ego``, ``{event}/world/other``: the two boxes at the assessment time t.
- ``{event}/world/ego_plan``: the ego's planned boxes at t + 0.4 .. t + 2.0 s (labels ``t+0.4``
  ..), the positions P_col is scored against; thin outlines.
- ``{event}/frs``: per t, a ``Transform3D`` from the road frame to the FRS grid of that time in
  cells: translation = the grid frame's origin (the other car at t) plus the lower corner of cell
  (0, 0), (x.lo - x.step / 2, y.lo - y.step / 2); scale = (x.step, y.step, 1).
- ``{event}/frs/{approach}/step_{k}``, k = 1..K: the FRS probability at t + k dt summed over
  velocities, a ``DepthImage`` of ny rows (y ascending) by nx columns (x ascending), one colour
  range for the whole recording. A 2D view draws pixel (column, row) on [column, column + 1] x
  [row, row + 1] of the image's space, so through the transform cell (ix, iy) covers its
  x.step x y.step box centred at origin + (x.centres[ix], y.centres[iy]), under the boxes. On a
  moving grid each step's entity carries its own shift, drift k dt in cells, so that the cells
  are where the moving frame is at t + k dt.
  (``GridMap`` places a grid in metres as well, but as a 3D scene element; the road view is 2D.)
- ``{event}/p_col/{approach}``: P_col per t. ``{event}/p_col/threshold``: the 20% line, one column
  of two values at the event's first and last assessment time (the viewer's plots skip static
  scalars). Series names are static.

Timeline ``t``: the assessment time (s, a duration), set once per assessment. Rerun's 2D views draw
+y downward, so the road appears mirrored (the leftmost lane at the bottom); boxes, lanes and
heatmaps share that frame. The saved blueprint has a tab per event: a road view per approach
(lanes, boxes, plan and that approach's FRS at t + K dt) above the P_col plot. Rerun is imported
here only.
"""
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from scenarios.plots import LABELS
from scenarios.risk_loop import DT, STEPS, THRESHOLD, ego_plan

COLORMAP = "viridis"
COLOURS = {"ego": (40, 110, 220), "other": (220, 60, 40), "ego_plan": (120, 170, 240), "threshold": (90, 90, 90)}
PLAN_LABELS = [f"t+{DT * k:.1f}" for k in range(1, STEPS + 1)]


def blueprint(pairs) -> rrb.Blueprint:
    """One tab per event of the (event, LoopResult) ``pairs``: road views, then the P_col plot."""
    tabs = []
    for event, result in pairs:
        root = f"/{event.name}"
        roads = [rrb.Spatial2DView(origin=root, contents=[f"{root}/world/**", f"{root}/frs/{a}/step_{STEPS}"],
                                   name=f"{LABELS[a]}: FRS at t + {STEPS * DT:.1f} s")
                 for a in result.p_col if a in result.frs]
        plot = rrb.TimeSeriesView(origin=f"{root}/p_col", name="P_col", axis_y=rrb.ScalarAxis(range=(0.0, 1.0)))
        tabs.append(rrb.Vertical(*roads, plot, name=event.name))
    return rrb.Blueprint(rrb.Tabs(*tabs))


def open_recording(path: str, layout: rrb.Blueprint) -> rr.RecordingStream:
    """A recording stream that writes to ``path`` (no viewer), ``layout`` its default blueprint."""
    rec = rr.RecordingStream("warpfrs")
    rec.save(path, default_blueprint=layout)
    return rec


def colour_range(results) -> float:
    """The largest cell probability over all kept FRS steps 1..K of ``results`` (>= 1e-6)."""
    return max([1e-6] + [float(np.nanmax(f[:, 1:])) for r in results for f in r.frs.values()])


def log_lanes(rec, event_name: str, bounds, x_range) -> None:
    """Lane markings ``bounds`` (m) from x_range[0] to x_range[1] (m), static."""
    strips = [[(x_range[0], y), (x_range[1], y)] for y in bounds]
    rec.log(f"{event_name}/world/lanes", rr.LineStrips2D(strips, colors=(160, 160, 160)), static=True)


def log_series_names(rec, event_name: str, approaches) -> None:
    """Static names of the P_col series and the threshold."""
    for approach in approaches:
        rec.log(f"{event_name}/p_col/{approach}", rr.SeriesLines(names=LABELS[approach]), static=True)
    rec.log(f"{event_name}/p_col/threshold",
            rr.SeriesLines(names=f"{THRESHOLD:.0%} threshold", colors=COLOURS["threshold"]), static=True)


def log_threshold(rec, event_name: str, times) -> None:
    """The threshold at the first and last of ``times`` (s): one column, a line over the run."""
    ends = [float(times[0]), float(times[-1])]
    rec.send_columns(f"{event_name}/p_col/threshold", indexes=[rr.TimeColumn("t", duration=ends)],
                     columns=rr.Scalars.columns(scalars=[THRESHOLD, THRESHOLD]))


def log_vehicles(rec, event_name: str, event, t: float) -> None:
    """The ego's and the other car's boxes at ``t`` (s)."""
    size = (event.length, event.width)
    for who in ("ego", "other"):
        centre = getattr(event, who)(t).position[0]
        rec.log(f"{event_name}/world/{who}", rr.Boxes2D(centers=[centre], sizes=[size], colors=COLOURS[who],
                                                        labels=who))


def log_ego_plan(rec, event_name: str, event, t: float, origin) -> None:
    """The ego's planned boxes at t + 0.4 .. t + 2.0 s; ``origin`` (2,) m is the grid frame's."""
    centres = ego_plan(event, t) + origin
    rec.log(f"{event_name}/world/ego_plan",
            rr.Boxes2D(centers=centres, sizes=np.tile((event.length, event.width), (len(centres), 1)),
                       colors=COLOURS["ego_plan"], radii=0.04, labels=PLAN_LABELS))


def log_grid_frame(rec, event_name: str, grid, origin) -> None:
    """The road frame -> FRS cells transform of the grid frame at ``origin`` (2,) m."""
    corner = np.asarray(origin, dtype=float) + (grid.x.lo - grid.x.step / 2, grid.y.lo - grid.y.step / 2)
    rec.log(f"{event_name}/frs", rr.Transform3D(translation=[corner[0], corner[1], 0.0],
                                                scale=[grid.x.step, grid.y.step, 1.0]))


def log_reach_sets(rec, event_name: str, approach: str, frs_t: np.ndarray, vmax: float, grid=None,
                   drift=(0.0, 0.0)) -> None:
    """``frs_t`` (K+1, nx, ny): steps 1..K as (ny, nx) images in cells of the grid frame, each
    shifted by where a frame moving at ``drift`` (m/s) on ``grid`` is at that step (none on a
    road-fixed grid)."""
    for k in range(1, frs_t.shape[0]):
        image = np.ascontiguousarray(frs_t[k].T, dtype=np.float32)
        steps = (1.0, 1.0) if grid is None else (grid.x.step, grid.y.step)
        shift = np.asarray(drift, dtype=float) * k * DT / steps    # cells
        path = f"{event_name}/frs/{approach}/step_{k}"
        rec.log(path, rr.Transform3D(translation=[shift[0], shift[1], 0.0]))
        rec.log(path, rr.DepthImage(image, colormap=COLORMAP, depth_range=[0.0, vmax]))


def log_collision_probability(rec, event_name: str, approach: str, value: float) -> None:
    """P_col of ``approach``; nothing for a skipped (NaN) time."""
    if np.isfinite(value):
        rec.log(f"{event_name}/p_col/{approach}", rr.Scalars(float(value)))


def log_run(rec, event, result, grid, vmax: float) -> None:
    """Everything of one event's ``LoopResult`` on ``grid``: static data, then each assessment time."""
    name = event.name
    span = result.origin[:, 0]
    log_lanes(rec, name, event.bounds, (float(span.min()) - 40.0, float(span.max()) + 100.0))
    log_series_names(rec, name, result.p_col)
    log_threshold(rec, name, result.times)
    for i, t in enumerate(result.times):
        rec.set_time("t", duration=float(t))
        log_vehicles(rec, name, event, t)
        log_ego_plan(rec, name, event, t, result.origin[i])
        log_grid_frame(rec, name, grid, result.origin[i])
        for approach, p_col in result.p_col.items():
            if approach in result.frs and np.isfinite(p_col[i]):
                log_reach_sets(rec, name, approach, result.frs[approach][i], vmax, grid,
                               (0.0, 0.0) if result.drift is None else result.drift[i])
            log_collision_probability(rec, name, approach, p_col[i])


def write_recording(path: str, pairs, grid) -> None:
    """Write the (event, LoopResult) ``pairs`` run on ``grid`` to ``path``, one colour range for all."""
    pairs = list(pairs)
    vmax = colour_range([r for _, r in pairs])
    rec = open_recording(path, blueprint(pairs))
    for event, result in pairs:
        log_run(rec, event, result, grid, vmax)
    rec.flush()
    rec.disconnect()
