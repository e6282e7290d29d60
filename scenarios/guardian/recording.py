"""A Rerun recording of one guarded episode: the road, every box, the nominal plan's P_col, and at
each intervention the drivable candidates (those the system chose among) coloured by risk
(``scenarios.rerun_log.log_candidates``) and the chosen plan. Road frame (x along the road, y to
the left, m); timeline ``t`` (s).

Entities under ``/{episode key}``: ``view`` (the road view follows the ego, y up, as in
``rerun_log``), ``world/lanes`` (static); per decision time ``world/ego`` (blue, thick),
``world/hazard`` (red, thick, labelled with the episode's kind; absent in hazard-free episodes),
``world/traffic`` (grey, thin), ``world/candidates`` and ``world/chosen`` at an intervention,
paths from the ego (cleared otherwise), ``p_col/nominal`` and ``p_col/threshold``. The road view's visual bounds
hold the road's width and, at every t, the ego now and one plan horizon (K dt) later, the hazard
while it is within that span, and every candidate's planned centres (``extents``).
"""
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from scenarios import rerun_log
from scenarios.guardian.episodes import LENGTH, WIDTH
from scenarios.guardian.observe import BOUNDS, to_road
from scenarios.risk_loop import DT, EVERY, STEPS

AHEAD = int(round(STEPS * DT / EVERY))   # decisions per plan horizon


def drawn(decision) -> np.ndarray:
    """The indices of the candidates a recording draws: the drivable ones."""
    return np.flatnonzero(decision.drivable if decision.drivable is not None else np.ones(len(decision.plans), bool))


def extents(frames: list) -> list:
    """What the road view must hold at every decision (``rerun_log.view_bounds``' extents): the
    ego's box now and one horizon later, the hazard's while it lies between them, the candidates."""
    out = []
    for i, frame in enumerate(frames):
        x_ego, later = frame["ego"][0], frames[min(i + AHEAD, len(frames) - 1)]["ego"]
        boxes = [to_road(frame["ego"]), to_road(later)]
        hazard = frame["hazard"]
        if hazard is not None and x_ego - LENGTH <= hazard[0] <= later[0] + LENGTH:
            boxes.append(to_road(hazard))
        if frame["decision"].plans is not None:
            boxes += list(to_road(frame["decision"].plans[drawn(frame["decision"])]).reshape(-1, 2))
        out.append(rerun_log.box_extent(np.stack(boxes), (LENGTH, WIDTH), x_ego))
    return out


def layout(root: str, name: str, frames: list) -> rrb.Blueprint:
    """The road view over the nominal plan's P_col."""
    road = rerun_log.road_view(root, [f"{root}/world/**"],
                               f"{name}: drivable candidate plans ({rerun_log.RISK_SCALE})",
                               rerun_log.view_bounds(extents(frames), (BOUNDS[0], BOUNDS[-1])))
    plot = rrb.TimeSeriesView(origin=f"{root}/p_col", name="P_col of the nominal plan",
                              axis_y=rrb.ScalarAxis(range=(0.0, 1.0)))
    return rrb.Blueprint(rrb.Vertical(road, plot, row_shares=[2.4, 1.0]), *rerun_log.panels())


def write_episode(path: str, episode, system: str, threshold: float, frames: list) -> None:
    """Write the ``frames`` (``loop.Outcome.frames``) of ``episode`` under ``system`` at ``threshold``."""
    root = f"/{episode.key}"
    with rerun_log.recording(path, layout(root, f"{episode.key}: {system} at {threshold:g}", frames)) as rec:
        xs = [f["ego"][0] for f in frames]
        rerun_log.log_lanes(rec, root, BOUNDS, (min(xs) - 60.0, max(xs) + 120.0))
        rec.log(f"{root}/p_col/nominal", rr.SeriesLines(names="nominal plan", colors=rerun_log.COLOURS["ego"]),
                static=True)
        rec.log(f"{root}/p_col/threshold", rr.SeriesLines(names=f"threshold {threshold:g}",
                                                          colors=rerun_log.COLOURS["threshold"]), static=True)
        rerun_log.log_threshold(rec, root, [frames[0]["t"], frames[-1]["t"]], threshold)
        for frame in frames:
            log_frame(rec, root, frame, episode.kind)


def log_frame(rec, root: str, frame: dict, kind: str) -> None:
    """The boxes, the nominal plan's P_col and the candidates of one decision."""
    rec.set_time("t", duration=float(frame["t"]))
    decision = frame["decision"]
    rerun_log.log_view_frame(rec, root, frame["ego"][0])
    traffic = to_road(frame["others"]).reshape(-1, 2)
    car = (LENGTH, WIDTH)
    rec.log(f"{root}/world/ego", rr.Boxes2D(centers=[to_road(frame["ego"])], sizes=[car], labels="ego",
                                            colors=rerun_log.COLOURS["ego"], radii=rerun_log.RADII["car"]))
    if frame["hazard"] is not None:
        rec.log(f"{root}/world/hazard", rr.Boxes2D(centers=[to_road(frame["hazard"])], sizes=[car], labels=kind,
                                                   colors=rerun_log.COLOURS["other"], radii=rerun_log.RADII["car"]))
    rec.log(f"{root}/world/traffic", rr.Boxes2D(centers=traffic, sizes=np.tile(car, (len(traffic), 1)),
                                                colors=rerun_log.COLOURS["idle"], radii=rerun_log.RADII["plan"]))
    if decision.value is not None and np.isfinite(decision.value):
        rec.log(f"{root}/p_col/nominal", rr.Scalars(float(decision.value)))
    if decision.plans is not None:
        shown = drawn(decision)
        rerun_log.log_candidates(rec, root, to_road(decision.plans[shown]), decision.risks[shown],
                                 int(np.flatnonzero(shown == decision.chosen)[0]), start=to_road(frame["ego"]))
    else:
        rec.log(f"{root}/world/candidates", rr.Clear(recursive=False))
        rec.log(f"{root}/world/chosen", rr.Clear(recursive=False))
