"""Rerun recordings of risk-loop runs: one ``log_*`` function per kind of data, the views that open
on them and the heatmaps' colours. ``scenarios.rerun_assess`` writes ``assess`` runs with these.

Entity tree per event (``{event}`` is the event's name, e.g. ``cutin_v31_d3``), in the road frame
(x along the road, y to the left, m):

- ``{event}/view``: per t, a ``Transform3D`` from the road frame to the road views' frame:
  translation (x of the ego at t, 0), scale (1, -1, 1). Every road view has this entity as its
  origin, so it follows the ego (at x = 0) and draws y upward (Rerun's 2D views draw +y down): the
  leftmost lane on top, as on a map. Each view's visual bounds (``VisualBounds2D``, in that frame)
  hold the road's full width and, at every t, the boxes, the plan and the FRS cells it shows above
  ``FLOOR`` (``view_bounds``), so that it opens on them at any time.
- ``{event}/world/lanes``: lane markings (static).
- ``{event}/world/ego``, ``{event}/world/other``: the two boxes at the assessment time t, thick
  outlines (ego blue, other car red).
- ``{event}/world/ego_plan``: the ego's planned boxes at t + 0.4 .. t + 2.0 s, the positions P_col
  is scored against; thin outlines, labelled ``t+0.4`` .. where a label keeps clear of the other
  labels (``spaced_labels``).
- ``{event}/frs``: per t, a ``Transform3D`` from the road frame to the FRS grid of that time in
  cells: translation = the grid frame's origin (the other car at t) plus the lower corner of cell
  (0, 0), (x.lo - x.step / 2, y.lo - y.step / 2); scale = (x.step, y.step, 1).
- ``{event}/colour_range`` (static): ``colour_range`` = (``FLOOR``, vmax), the recording's one
  colour scale.
- ``{event}/frs/{approach}/step_{k}``, k = 1..K: the FRS probability at t + k dt summed over
  velocities, an RGBA ``Image`` of ny rows (y ascending) by nx columns (x ascending) coloured by
  ``heat_rgba``: clear at zero and below ``FLOOR``, colour and opacity rising with the log of the
  probability up to vmax. A 2D view draws pixel (column, row) on [column, column + 1] x [row, row
  + 1] of the image's space, so through the transform cell (ix, iy) covers its x.step x y.step box
  centred at origin + (x.centres[ix], y.centres[iy]), under the lanes and boxes. On a moving grid
  each step's entity carries its own shift, drift k dt in cells, so that the cells are where the
  moving frame is at t + k dt. (``GridMap`` places a grid in metres too, but only in 3D views; an
  image keeps the road view 2D, where boxes and labels are drawn flat and to scale.)
- ``{event}/p_col/{approach}``: P_col per t. ``{event}/p_col/threshold``: the 20% line, one column
  of two values at the event's first and last assessment time (the viewer's plots skip static
  scalars). Series names are static.

Timeline ``t``: the assessment time (s, a duration), set once per assessment. The blueprint, sent
as the recording's active and default one, has a tab per event: a road view per approach (lanes,
boxes, plan and that approach's FRS at t + K dt, the colour scale in its name) above the P_col
plot; the side panels collapsed. Rerun is imported here, in ``scenarios.rerun_assess`` and in
``scenarios.look`` only.
"""
from contextlib import contextmanager

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from scenarios.plots import LABELS
from scenarios.risk_loop import DT, STEPS, THRESHOLD, ego_plan
from warpfrs.outputs import atomic_write

FLOOR = 1e-3          # cell probability below which a heatmap is clear
COLORMAP = "viridis"  # of the heatmaps, on a log scale from FLOOR to the recording's vmax
COLOURS = {"ego": (40, 110, 220), "other": (220, 60, 40), "ego_plan": (120, 170, 240), "threshold": (90, 90, 90),
           "lanes": (170, 170, 170), "idle": (130, 130, 130)}
RADII = {"car": 0.18, "plan": 0.05, "chosen": 0.3}   # m, box outlines and paths
LABEL_GAP = (4.0, 1.2)   # m, along x and y: label anchors closer than this on both axes collide
MARGIN = (4.0, 1.0)      # m around what a road view must hold
DRAW_ORDER = {"heatmap": -20.0, "lanes": -10.0, "candidates": 5.0, "chosen": 25.0}   # defaults: boxes 10, lines 20
PLAN_LABELS = [f"t+{DT * k:.1f}" for k in range(1, STEPS + 1)]
RISK_SCALE = f"coloured by risk: green 0 %, yellow {100 * THRESHOLD:.0f} %, red 100 %; the chosen one thick, light blue"


def heat_rgba(p: np.ndarray, vmax: float) -> np.ndarray:
    """(..., 4) uint8 RGBA of the probabilities ``p``: (0, 0, 0, 0) at and below ``FLOOR``; above it
    colour (``COLORMAP`` from 0.15 to 1) and opacity (0.4 .. 0.9) rise with log(p / FLOOR) /
    log(vmax / FLOOR)."""
    from matplotlib import colormaps

    p = np.asarray(p, dtype=float)
    top = max(float(vmax), 10.0 * FLOOR)
    u = np.clip(np.log(np.maximum(p, FLOOR) / FLOOR) / np.log(top / FLOOR), 0.0, 1.0)
    rgba = colormaps[COLORMAP](0.15 + 0.85 * u)
    rgba[..., 3] = 0.4 + 0.5 * u
    rgba[p <= FLOOR] = 0.0       # clear (and all zero, which the recording stores compactly)
    return np.round(255 * rgba).astype(np.uint8)


def scale_text(vmax: float) -> str:
    """The colour scale as a view's name states it."""
    return f"cell probability, log colour {100 * FLOOR:.3g} % .. {100 * vmax:.3g} %, clear below {100 * FLOOR:.3g} %"


def spaced_labels(centres, labels, taken=()) -> list:
    """``labels`` of the boxes at ``centres`` (n, 2) m, "" for those whose anchor falls within
    ``LABEL_GAP`` of an anchor in ``taken`` (m, 2) or of a label kept before it (last box first)."""
    kept, out = [np.asarray(a, dtype=float) for a in taken], [""] * len(labels)
    for i in reversed(range(len(labels))):
        c = np.asarray(centres[i], dtype=float)
        if all(np.any(np.abs(c - a) >= LABEL_GAP) for a in kept):
            kept.append(c)
            out[i] = labels[i]
    return out


def view_bounds(extents, y_road) -> rrb.VisualBounds2D:
    """Visual bounds of a road view (its frame: x - x of the ego at t, -y) that hold every
    (x_lo, x_hi, y_lo, y_hi) of ``extents`` (m, x relative to the ego) and the road's ``y_road``
    (lo, hi) m, with ``MARGIN``."""
    e = np.asarray(extents, dtype=float).reshape(-1, 4)
    y_lo, y_hi = min(float(e[:, 2].min()), y_road[0]), max(float(e[:, 3].max()), y_road[1])
    return rrb.VisualBounds2D(x_range=[float(e[:, 0].min()) - MARGIN[0], float(e[:, 1].max()) + MARGIN[0]],
                              y_range=[-y_hi - MARGIN[1], -y_lo + MARGIN[1]])


def box_extent(centres, size, x_ego: float) -> tuple:
    """(x_lo, x_hi, y_lo, y_hi) m of boxes of ``size`` (length, width) at ``centres`` (n, 2), x
    relative to ``x_ego``."""
    c, half = np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(size, dtype=float) / 2
    return (c[:, 0].min() - half[0] - x_ego, c[:, 0].max() + half[0] - x_ego, c[:, 1].min() - half[1],
            c[:, 1].max() + half[1])


def cell_extent(frs_k: np.ndarray, grid, origin, x_ego: float):
    """(x_lo, x_hi, y_lo, y_hi) m of the cells of ``frs_k`` (nx, ny) above ``FLOOR`` in the grid
    frame at ``origin`` (2,) m, x relative to ``x_ego``; None when none is."""
    ix, iy = np.nonzero(frs_k > FLOOR)
    if not len(ix):
        return None
    x = origin[0] + grid.x.centres[[ix.min(), ix.max()]] + (-grid.x.step / 2, grid.x.step / 2) - x_ego
    y = origin[1] + grid.y.centres[[iy.min(), iy.max()]] + (-grid.y.step / 2, grid.y.step / 2)
    return x[0], x[1], y[0], y[1]


def panels() -> list:
    """The viewer's panels: side panels collapsed, the time panel collapsed on timeline ``t``."""
    return [rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(state="collapsed", timeline="t")]


def road_view(root: str, contents, name: str, bounds: rrb.VisualBounds2D) -> rrb.Spatial2DView:
    """A road view of ``contents`` that follows ``{root}/view``."""
    return rrb.Spatial2DView(origin=f"{root}/view", contents=list(contents), name=name, visual_bounds=bounds)


def event_extents(event, result, grid, approach: str) -> list:
    """What ``approach``'s road view must hold at every t (``view_bounds``' extents): both boxes,
    the plan and the FRS cells above ``FLOOR`` at t + K dt."""
    out, frs = [], result.frs.get(approach)
    for i, t in enumerate(result.times):
        x_ego = event.ego(t).position[0, 0]
        plan = ego_plan(event, t) + result.origin[i]
        centres = np.concatenate([event.ego(t).position, event.other(t).position, plan])
        out.append(box_extent(centres, (event.length, event.width), x_ego))
        if frs is not None and np.isfinite(result.p_col[approach][i]):
            out.append(cell_extent(frs[i, STEPS], grid, result.frame_origin(i, STEPS), x_ego))
    return [e for e in out if e is not None]


def blueprint(pairs, grid, vmax: float) -> rrb.Blueprint:
    """One tab per event of the (event, LoopResult) ``pairs`` on ``grid``: road views, then the P_col plot."""
    tabs = []
    for event, result in pairs:
        root = f"/{event.name}"
        y_range = (event.bounds[0], event.bounds[-1])
        roads = [road_view(root, [f"{root}/world/**", f"{root}/frs/{a}/step_{STEPS}"],
                           f"{LABELS[a]}: FRS at t + {STEPS * DT:.1f} s ({scale_text(vmax)})",
                           view_bounds(event_extents(event, result, grid, a), y_range))
                 for a in result.p_col if a in result.frs]
        plot = rrb.TimeSeriesView(origin=f"{root}/p_col", name="P_col", axis_y=rrb.ScalarAxis(range=(0.0, 1.0)))
        tabs.append(rrb.Vertical(*roads, plot, name=event.name, row_shares=[2.0] * len(roads) + [1.6]))
    return rrb.Blueprint(rrb.Tabs(*tabs), *panels())


@contextmanager
def recording(path: str, layout: rrb.Blueprint):
    """A recording stream (no viewer) whose data replaces ``path`` when the block ends
    (``warpfrs.outputs.atomic_write``: nothing is left behind on failure); ``layout`` is its
    active and default blueprint, so that it replaces a layout the viewer kept from an earlier
    recording."""
    rec = rr.RecordingStream("warpfrs")
    stream = rec.binary_stream()
    rec.send_blueprint(layout, make_active=True, make_default=True)
    try:
        with atomic_write(path) as fh:
            yield rec
            fh.write(stream.read(flush=True) or b"")
    finally:
        rec.disconnect()


def colour_range(results) -> float:
    """The largest cell probability over all kept FRS steps 1..K of ``results`` (>= 1e-6)."""
    return max([1e-6] + [float(np.nanmax(f[:, 1:])) for r in results for f in r.frs.values()])


def log_colour_range(rec, root: str, vmax: float) -> None:
    """The recording's one colour scale, (FLOOR, vmax), static on ``{root}/colour_range``."""
    rec.log(f"{root}/colour_range", rr.AnyValues(colour_range=[FLOOR, float(vmax)]), static=True)


def log_view_frame(rec, root: str, x_ego: float) -> None:
    """The road views' frame at the current time: following the ego at x ``x_ego`` (m), y up."""
    rec.log(f"{root}/view", rr.Transform3D(translation=[float(x_ego), 0.0, 0.0], scale=[1.0, -1.0, 1.0]))


def log_lanes(rec, event_name: str, bounds, x_range) -> None:
    """Lane markings ``bounds`` (m) from x_range[0] to x_range[1] (m), static."""
    strips = [[(x_range[0], y), (x_range[1], y)] for y in bounds]
    rec.log(f"{event_name}/world/lanes", rr.LineStrips2D(strips, colors=COLOURS["lanes"], radii=0.06,
                                                         draw_order=DRAW_ORDER["lanes"]), static=True)


def log_series_names(rec, event_name: str, approaches) -> None:
    """Static names of the P_col series and the threshold."""
    for approach in approaches:
        rec.log(f"{event_name}/p_col/{approach}", rr.SeriesLines(names=LABELS[approach]), static=True)
    rec.log(f"{event_name}/p_col/threshold",
            rr.SeriesLines(names=f"{THRESHOLD:.0%} threshold", colors=COLOURS["threshold"]), static=True)


def log_threshold(rec, event_name: str, times, level: float = THRESHOLD) -> None:
    """The threshold ``level`` at the first and last of ``times`` (s): one column, a line over the run."""
    ends = [float(times[0]), float(times[-1])]
    rec.send_columns(f"{event_name}/p_col/threshold", indexes=[rr.TimeColumn("t", duration=ends)],
                     columns=rr.Scalars.columns(scalars=[float(level)] * 2))


def log_vehicles(rec, event_name: str, event, t: float) -> None:
    """The ego's and the other car's boxes at ``t`` (s)."""
    size = (event.length, event.width)
    for who in ("ego", "other"):
        centre = getattr(event, who)(t).position[0]
        rec.log(f"{event_name}/world/{who}", rr.Boxes2D(centers=[centre], sizes=[size], colors=COLOURS[who],
                                                        radii=RADII["car"], labels=who))


def log_plan(rec, path: str, centres, size, taken) -> None:
    """The ego's planned boxes at ``centres`` (K, 2) m, road frame, each ``size`` (length, width) m,
    labelled where clear of the label anchors ``taken`` (``spaced_labels``)."""
    rec.log(path, rr.Boxes2D(centers=centres, sizes=np.tile(size, (len(centres), 1)), colors=COLOURS["ego_plan"],
                             radii=RADII["plan"], labels=spaced_labels(centres, PLAN_LABELS, taken)))


def log_grid_frame(rec, event_name: str, grid, origin) -> None:
    """The road frame -> FRS cells transform of the grid frame at ``origin`` (2,) m."""
    corner = np.asarray(origin, dtype=float) + (grid.x.lo - grid.x.step / 2, grid.y.lo - grid.y.step / 2)
    rec.log(f"{event_name}/frs", rr.Transform3D(translation=[corner[0], corner[1], 0.0],
                                                scale=[grid.x.step, grid.y.step, 1.0]))


def log_reach_sets(rec, event_name: str, approach: str, frs_t: np.ndarray, vmax: float, grid=None,
                   drift=(0.0, 0.0)) -> None:
    """``frs_t`` (K+1, nx, ny): steps 1..K as (ny, nx) ``heat_rgba`` images in cells of the grid
    frame, each shifted by where a frame moving at ``drift`` (m/s) on ``grid`` is at that step
    (none on a road-fixed grid)."""
    for k in range(1, frs_t.shape[0]):
        image = heat_rgba(frs_t[k].T, vmax)
        steps = (1.0, 1.0) if grid is None else (grid.x.step, grid.y.step)
        shift = np.asarray(drift, dtype=float) * k * DT / steps    # cells
        path = f"{event_name}/frs/{approach}/step_{k}"
        rec.log(path, rr.Transform3D(translation=[shift[0], shift[1], 0.0]))
        rec.log(path, rr.Image(image, color_model="RGBA", magnification_filter="Nearest", opacity=0.99,
                               draw_order=DRAW_ORDER["heatmap"]))


def log_collision_probability(rec, event_name: str, approach: str, value: float) -> None:
    """P_col of ``approach``; nothing for a skipped (NaN) time."""
    if np.isfinite(value):
        rec.log(f"{event_name}/p_col/{approach}", rr.Scalars(float(value)))


def risk_colour(risk: float) -> tuple:
    """0..255 RGB of a plan's risk: green at 0, yellow at ``THRESHOLD``, red at 1."""
    green, yellow, red = np.array([40, 190, 80]), np.array([235, 200, 40]), np.array([225, 40, 40])
    r = float(np.clip(risk, 0.0, 1.0))
    mix = green + (yellow - green) * min(r / THRESHOLD, 1.0) if r <= THRESHOLD else \
        yellow + (red - yellow) * (r - THRESHOLD) / (1.0 - THRESHOLD)
    return tuple(int(v) for v in np.round(mix))


def log_candidates(rec, root: str, plans, risks, chosen: int, start=None) -> None:
    """Candidate ego plans ``plans`` (C, K, 2) m, road frame, as thin paths coloured by their ``risks``
    (C,) (``risk_colour``) at ``{root}/world/candidates``, each from ``start`` (2,), the ego's
    position now, when given; the plan ``chosen`` (an index) at ``{root}/world/chosen``, thick in
    the ego plan's colour above them, so that it stands out of any bundle of its own risk's
    colour, labelled with its risk."""
    plans, risks = np.asarray(plans, dtype=float), np.asarray(risks, dtype=float)
    if start is not None:
        plans = np.concatenate([np.broadcast_to(np.asarray(start, dtype=float), (len(plans), 1, 2)), plans], axis=1)
    rec.log(f"{root}/world/candidates", rr.LineStrips2D(list(plans), colors=[risk_colour(r) for r in risks],
                                                        radii=RADII["plan"], draw_order=DRAW_ORDER["candidates"]))
    rec.log(f"{root}/world/chosen", rr.LineStrips2D([plans[chosen]], colors=COLOURS["ego_plan"], radii=RADII["chosen"],
                                                    labels=f"chosen: risk {risks[chosen]:.0%}",
                                                    draw_order=DRAW_ORDER["chosen"]))


def log_run(rec, event, result, grid, vmax: float) -> None:
    """Everything of one event's ``LoopResult`` on ``grid``: static data, then each assessment time."""
    name = event.name
    span = result.origin[:, 0]
    log_lanes(rec, name, event.bounds, (float(span.min()) - 80.0, float(span.max()) + 140.0))
    log_series_names(rec, name, result.p_col)
    log_threshold(rec, name, result.times)
    log_colour_range(rec, name, vmax)
    for i, t in enumerate(result.times):
        rec.set_time("t", duration=float(t))
        log_view_frame(rec, name, event.ego(t).position[0, 0])
        log_vehicles(rec, name, event, t)
        log_plan(rec, f"{name}/world/ego_plan", ego_plan(event, t) + result.origin[i], (event.length, event.width),
                 [event.ego(t).position[0], event.other(t).position[0]])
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
    with recording(path, blueprint(pairs, grid, vmax)) as rec:
        for event, result in pairs:
            log_run(rec, event, result, grid, vmax)
