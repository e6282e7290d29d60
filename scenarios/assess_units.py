"""`warpfrs assess` as units of ``scenarios.execution``: each (recording, ego) is one, whose result is
its JSON record (``scenarios.assess_record``)."""
from scenarios import execution
from scenarios.assess import Assessment, assess, make_runner
from scenarios.assess_record import record
from scenarios.neighbours import select


def evaluate(models, folders: tuple, ego: str, start: float, stop: float, names: tuple, collision: str,
             confidence=None, keep_frs: bool = False, progress: bool = False) -> Assessment:
    """``assess`` of the ego ``ego`` (REC:ID) with this process's recordings of ``folders``, predictor,
    engine and real-time buffers of ``models`` (a ``scenarios.risk_loop.Models``), each built once
    per process."""
    selection = select(execution.scenes(folders), ego, start, stop)
    predictor = models.load_predictor() if "predicted" in names else None
    engine = models.engine()
    runner = execution.memo(make_runner, engine, tuple(names), collision, confidence)
    return assess(selection, predictor, engine, names, collision, keep_frs=keep_frs, progress=progress,
                  confidence=confidence, runner=runner)


def unit(models, folders: tuple, ego: str, start: float, stop: float, names: tuple, collision: str,
         confidence=None) -> dict:
    """An assess unit (``scenarios.execution``): the ``record`` of one (recording, ego)."""
    return record(evaluate(models, folders, ego, start, stop, names, collision, confidence))


def units(scenes, chosen: list, folders: tuple, models, start: float, stop: float, names: tuple,
          collision: str, confidence=None) -> list:
    """A ``unit`` per (scene number, track number) of ``chosen`` (``egos``) of the recordings ``scenes``
    read from ``folders`` (absolute paths, as every worker reads them)."""
    out = []
    for s, k in chosen:
        rec, vid = scenes[s].recording.id, scenes[s].tracks[k].id
        out.append(execution.Unit(f"rec{rec:02d}_ego{vid}", unit,
                                  (models, tuple(folders), f"{rec}:{vid}", start, stop, tuple(names), collision,
                                   confidence)))
    return out
