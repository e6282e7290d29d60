"""`warpfrs assess` as units of ``scenarios.execution``: up to ``EGOS_PER_UNIT`` egos of one
carriageway each, nearest in time, so that the vehicle-times they share are predicted and
propagated once (``scenarios.assess.assess_egos``); a unit's result holds each ego's JSON record
(``scenarios.assess_record``)."""
from functools import partial

from scenarios import execution
from scenarios.assess import assess_egos, make_runner
from scenarios.assess_record import record
from scenarios.neighbours import select
from warpfrs.errors import InputError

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


def check_unit(egos: tuple, result) -> None:
    """InputError unless `result` holds a record per ego of `egos` (REC:ID each), in order: what a
    resumed run checks of a unit file (`scenarios.unit_files`; a file of one ego as an earlier
    version wrote it is refused)."""
    records = result.get("egos") if isinstance(result, dict) else None
    if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
        raise InputError("expected a record per ego under 'egos'")
    found = [f"{r.get('recording')}:{r.get('ego')}" for r in records]
    if found != list(egos):
        raise InputError(f"records of the egos {', '.join(found) or 'none'}, not of {', '.join(egos)}")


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
            egos = tuple(f"{rec}:{v}" for v in group)
            out.append(execution.Unit(key, unit, (models, tuple(folders), egos, start, stop, tuple(names), collision,
                                                  confidence), partial(check_unit, egos)))
    return out
