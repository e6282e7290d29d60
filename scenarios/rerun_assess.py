"""The Rerun recording of an ``assess`` run (``scenarios.assess.Assessment``), built from
``scenarios.rerun_log``'s pieces and placement.

Entity tree under ``recording_{NN}_ego_{ID}``: ``view`` (the road view follows the ego, y up, as in
``rerun_log``), ``world/lanes``; per assessment time t ``world/ego`` (blue, thick), ``world/assessed``
(the neighbours assessed at t, thick, each in its figure colour, labelled with its id and the
first approach's P_col), ``world/vehicles`` (every other vehicle of the carriageway, grey, its id),
``world/ego_plan`` (thin, labels where clear of the vehicles' labels); ``vehicle_{id}/frs``
(transform) and ``vehicle_{id}/frs/predicted/step_{k}`` while vehicle id is assessed (cleared when
it is not), ``vehicle_{id}/p_col/{approach}``, ``p_col/threshold``, ``colour_range`` (static, the
one colour scale of the heatmaps). Timeline ``t``: the recording time (s). The road view's visual
bounds hold the road's width and, at every t, the ego, its plan, the neighbours assessed and their
FRS cells at t + K dt above ``rerun_log.FLOOR``.
"""
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from predictor.constants import FUTURE_EVERY
from predictor.data.samples import frames_per_step
from scenarios import rerun_log
from scenarios.plots import LABELS, colour
from scenarios.risk_loop import DT, STEPS


def plan_index(a) -> np.ndarray:
    """(K,) offsets into the ego's track of its plan's steps t + 0.4 .. t + 2.0 s."""
    return FUTURE_EVERY * frames_per_step(a.selection.scene.recording) * np.arange(1, STEPS + 1)


def extents(a) -> list:
    """What the road view must hold at every assessment time (``rerun_log.view_bounds``' extents):
    the ego, its plan, the neighbours assessed and their FRS cells above the floor at t + K dt."""
    sel, ego, ahead = a.selection, a.ego, plan_index(a)
    tracks = sel.scene.tracks
    out = []
    for n in range(len(sel.times)):
        i = sel.ego_index[n]
        x_ego = ego.position[i, 0]
        out.append(rerun_log.box_extent(np.concatenate([ego.position[i][None], ego.position[i + ahead]]),
                                        (ego.length, ego.width), x_ego))
        for r in np.flatnonzero(a.rows[:, 0] == n):
            track = tracks[a.rows[r, 1]]
            out.append(rerun_log.box_extent(a.origin[r], (track.length, track.width), x_ego))
            if a.frs is not None:
                out.append(rerun_log.cell_extent(a.frs[r, STEPS], a.grid, a.origin[r] + a.drift[r] * STEPS * DT, x_ego))
    return [e for e in out if e is not None]


def layout(a, root: str, ids: list, vmax: float) -> rrb.Blueprint:
    """The road view over the P_col plots, one per approach (legends on top: P_col on real traffic
    is mostly low)."""
    bounds = rerun_log.view_bounds(extents(a), (a.selection.scene.bounds[0], a.selection.scene.bounds[-1]))
    road = rerun_log.road_view(root, [f"{root}/world/**"] + [f"{root}/vehicle_{vid}/frs/predicted/step_{STEPS}"
                                                            for vid in ids],
                               f"{LABELS['predicted']}: FRS at t + {STEPS * DT:.1f} s of each neighbour assessed "
                               f"({rerun_log.scale_text(vmax)})", bounds)
    plots = [rrb.TimeSeriesView(origin=root, name=f"P_col, {LABELS[name]}", axis_y=rrb.ScalarAxis(range=(0.0, 1.0)),
                                plot_legend=rrb.PlotLegend("LeftTop"),
                                contents=[f"{root}/vehicle_{vid}/p_col/{name}" for vid in ids]
                                + [f"{root}/p_col/threshold"])
             for name in a.names]
    return rrb.Blueprint(rrb.Vertical(road, *plots, row_shares=[2.0] + [1.2] * len(plots)), *rerun_log.panels())


def log_boxes(rec, path: str, centres, sizes, colours, labels, radius: float) -> None:
    """Boxes at ``centres`` (n, 2) m of ``sizes`` (n, 2), an empty batch when n is 0."""
    rec.log(path, rr.Boxes2D(centers=np.reshape(centres, (-1, 2)), sizes=np.reshape(sizes, (-1, 2)),
                             colors=colours, labels=labels, radii=radius))


def log_time(rec, a, root: str, n: int, tint: dict) -> list:
    """The boxes and plan at assessment time ``n``; returns the rows assessed then."""
    sel, ego = a.selection, a.ego
    scene, i = sel.scene, sel.ego_index[n]
    here = scene.positions(np.arange(len(scene.tracks)), np.array([ego.frame[i]]))[:, 0]   # (tracks, 2), NaN: absent
    rows = np.flatnonzero(a.rows[:, 0] == n)
    assessed = {int(a.rows[r, 1]): r for r in rows}
    first = a.names[0]
    idle = [k for k in np.flatnonzero(np.isfinite(here[:, 0])) if k != sel.ego and k not in assessed]
    size = [(scene.tracks[k].length, scene.tracks[k].width) for k in idle]
    log_boxes(rec, f"{root}/world/vehicles", here[idle], size, rerun_log.COLOURS["idle"],
              [str(scene.tracks[k].id) for k in idle], rerun_log.RADII["plan"])
    near = list(assessed)
    sizes = [(scene.tracks[k].length, scene.tracks[k].width) for k in near]
    log_boxes(rec, f"{root}/world/assessed", here[near], sizes,
              [tint[scene.tracks[k].id] for k in near],
              [f"{scene.tracks[k].id}: {a.p_col[first][assessed[k]]:.0%}" for k in near], rerun_log.RADII["car"])
    log_boxes(rec, f"{root}/world/ego", ego.position[i], (ego.length, ego.width), rerun_log.COLOURS["ego"],
              f"ego {ego.id}", rerun_log.RADII["car"])
    taken = np.concatenate([ego.position[i][None], here[near], here[idle]])
    rerun_log.log_plan(rec, f"{root}/world/ego_plan", ego.position[i + plan_index(a)], (ego.length, ego.width), taken)
    return rows


def write_assessment(path: str, a) -> None:
    """Write a Rerun recording of the ``Assessment`` ``a``: lanes, every vehicle's box, the ego's
    plan, per neighbour assessed the predicted FRS heatmaps and P_col per approach."""
    sel, ego = a.selection, a.ego
    root = f"recording_{ego.recording:02d}_ego_{ego.id}"
    ids = list(dict.fromkeys(a.neighbour.tolist()))
    tint = {vid: colour(n) for n, vid in enumerate(ids)}
    vmax = max(1e-6, float(a.frs[:, 1:].max())) if a.frs is not None and len(a.frs) else 1e-6
    with rerun_log.recording(path, layout(a, root, ids, vmax)) as rec:
        x = ego.position[sel.ego_index, 0]
        rerun_log.log_lanes(rec, root, sel.scene.bounds, (float(x.min()) - 80.0, float(x.max()) + 140.0))
        rerun_log.log_series_names(rec, root, ())
        rerun_log.log_threshold(rec, root, sel.times)
        rerun_log.log_colour_range(rec, root, vmax)
        for vid in ids:
            for name in a.names:
                rec.log(f"{root}/vehicle_{vid}/p_col/{name}", rr.SeriesLines(names=f"vehicle {vid}", colors=tint[vid]),
                        static=True)
        drift, row_ids, previous = a.drift, a.neighbour, set()
        for n, t in enumerate(sel.times):
            rec.set_time("t", duration=float(t))
            rerun_log.log_view_frame(rec, root, ego.position[sel.ego_index[n], 0])
            rows = log_time(rec, a, root, n, tint)
            current = set(row_ids[rows].tolist())
            for vid in previous - current:
                rec.log(f"{root}/vehicle_{vid}/frs", rr.Clear(recursive=True))
            for r in rows:
                name = f"{root}/vehicle_{row_ids[r]}"
                if a.frs is not None:
                    rerun_log.log_grid_frame(rec, name, a.grid, a.origin[r])
                    rerun_log.log_reach_sets(rec, name, "predicted", a.frs[r], vmax, a.grid, drift[r])
                for approach in a.names:
                    rerun_log.log_collision_probability(rec, name, approach, a.p_col[approach][r])
            previous = current
