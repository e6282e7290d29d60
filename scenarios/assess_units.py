"""`warpfrs assess` as units of ``scenarios.execution``: up to ``EGOS_PER_UNIT`` egos of one
carriageway each, nearest in time, so that the vehicle-times they share are predicted and
propagated once (``scenarios.assess.assess_egos``); a unit's result holds each ego's JSON record
(``scenarios.assess_record``)."""
from scenarios import execution
from scenarios.assess import assess_egos, make_runner
from scenarios.assess_record import record
from scenarios.neighbours import select

EGOS_PER_UNIT = 32  # more shares a little more (US-101's test files: 3.2x fewer vehicle-times at 32, 3.3x at all)


def evaluate(models, folders: tuple, egos: tuple, start: float, stop: float, names: tuple, collision: str,
             confidence=None, keep_frs: bool = False, progress: bool = False) -> list:
    """``assess_egos`` of the egos ``egos`` (REC:ID each, one carriageway) with this process's
    recordings of ``folders``, predictor, engine and real-time buffers of ``models`` (a
    ``scenarios.risk_loop.Models``), each built once per process: an ``Assessment`` per ego."""
    scenes = execution.scenes(folders)
    selections = [select(scenes, ego, start, stop) for ego in egos]
    predictor = models.load_predictor() if "predicted" in names else None
    engine = models.engine()
    runner = execution.memo(make_runner, engine, tuple(names), collision, confidence)
    return assess_egos(selections, predictor, engine, names, collision, keep_frs=keep_frs, progress=progress,
                       confidence=confidence, runner=runner)


def unit(models, folders: tuple, egos: tuple, start: float, stop: float, names: tuple, collision: str,
         confidence=None) -> dict:
    """An assess unit (``scenarios.execution``): {"egos": the ``record`` of each ego}."""
    return {"egos": [record(a) for a in evaluate(models, folders, egos, start, stop, names, collision, confidence)]}


def units(scenes, chosen: list, folders: tuple, models, start: float, stop: float, names: tuple,
          collision: str, confidence=None) -> list:
    """The units of the egos ``chosen`` ((scene number, track number) each, ``neighbours.egos``) of the
    recordings ``scenes`` read from ``folders`` (absolute paths, as every worker reads them): each
    carriageway's egos in order of their first frame, ``EGOS_PER_UNIT`` at a time."""
    out = []
    for s in dict.fromkeys(s for s, _ in chosen):
        scene = scenes[s]
        mine = sorted((k for t, k in chosen if t == s), key=lambda k: (scene.tracks[k].frame[0], k))
        rec = scene.recording.id
        for first in range(0, len(mine), EGOS_PER_UNIT):
            group = [scene.tracks[k].id for k in mine[first:first + EGOS_PER_UNIT]]
            key = f"rec{rec:02d}_ego{group[0]}" + (f"_{len(group)}egos" if len(group) > 1 else "")
            out.append(execution.Unit(key, unit, (models, tuple(folders), tuple(f"{rec}:{v}" for v in group), start,
                                                  stop, tuple(names), collision, confidence)))
    return out
