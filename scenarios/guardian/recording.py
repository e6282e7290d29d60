"""A Rerun recording of one guarded episode: the road, every box, the nominal plan's risk, and at
each intervention the candidates coloured by risk (``scenarios.rerun_log.log_candidates``) and
the chosen plan. Road frame (x along the road, y to the left, m); timeline ``t`` (s)."""
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from scenarios.guardian.episodes import LENGTH, WIDTH
from scenarios.guardian.observe import BOUNDS, to_road
from scenarios.rerun_log import COLOURS, log_candidates, log_lanes, recording


def write_episode(path: str, episode, system: str, threshold: float, frames: list) -> None:
    """Write the ``frames`` (``loop.Outcome.frames``) of ``episode`` under ``system`` at ``threshold``."""
    root = f"/{episode.key}"
    layout = rrb.Blueprint(rrb.Vertical(rrb.Spatial2DView(origin=f"{root}/world", name=f"{episode.key}: {system}"),
                                        rrb.TimeSeriesView(origin=f"{root}/value", name="nominal plan's value")))
    with recording(path, layout) as rec:
        xs = [f["ego"][0] for f in frames]
        log_lanes(rec, f"{root}", BOUNDS, (min(xs) - 60.0, max(xs) + 120.0))
        rec.log(f"{root}/value/threshold", rr.SeriesLines(names=f"threshold {threshold:g}"), static=True)
        for frame in frames:
            _log_frame(rec, root, frame, threshold)


def _log_frame(rec, root: str, frame: dict, threshold: float) -> None:
    rec.set_time("t", duration=float(frame["t"]))
    decision = frame["decision"]
    others = to_road(frame["others"])
    rec.log(f"{root}/world/ego", rr.Boxes2D(centers=[to_road(frame["ego"])], sizes=[(LENGTH, WIDTH)],
                                            colors=COLOURS["ego"], labels="ego"))
    rec.log(f"{root}/world/others", rr.Boxes2D(centers=others, sizes=np.tile((LENGTH, WIDTH), (len(others), 1)),
                                               colors=COLOURS["other"]))
    if decision.value is not None and np.isfinite(decision.value):
        rec.log(f"{root}/value/nominal", rr.Scalars(float(decision.value)))
        rec.log(f"{root}/value/threshold", rr.Scalars(float(threshold)))
    if decision.plans is not None:
        log_candidates(rec, root, to_road(decision.plans), decision.risks, decision.chosen)
    else:
        rec.log(f"{root}/world/candidates", rr.Clear(recursive=False))
        rec.log(f"{root}/world/chosen", rr.Clear(recursive=False))
