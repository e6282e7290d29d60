"""The guardian sweep on the execution layer: one unit per episode, every system and threshold.

A unit (``unit``) runs one episode under every (system, threshold) of the run's ``plan``, so that
every system sees the same seeded episode, and returns each run's ``loop.Outcome.record``. The
engine, the predictor and the approaches are built once per process (``execution.memo``); the
predictor runs on one thread.
"""
from scenarios import execution
from scenarios.approaches import Approaches
from scenarios.guardian import metrics, systems
from scenarios.guardian.episodes import LENGTH, WIDTH, Episode
from scenarios.guardian.loop import run_episode
from scenarios.risk_loop import STEPS
from warpfrs.collision import Vehicle
from warpfrs.errors import InputError

BATCH = 4  # vehicles per real-time call, at most: few reach a plan, and the CPU path's cost grows with the capacity


def parse_plan(names: str, thresholds: list = ()) -> dict:
    """System -> thresholds: ``names`` "none,ttc,markov,predicted,hedged" (a subset, in that order); each
    ``thresholds`` entry "SYSTEM=V,V,..." replaces that system's defaults (``systems.DEFAULT_THRESHOLDS``)."""
    chosen = [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in chosen if n not in systems.SYSTEMS]
    if not chosen or unknown:
        raise InputError(f"--systems: expected a comma-separated list of {', '.join(systems.SYSTEMS)}, got {names!r}")
    plan = {n: systems.DEFAULT_THRESHOLDS[n] for n in systems.SYSTEMS if n in chosen}
    for entry in thresholds or ():
        name, _, values = entry.partition("=")
        if name not in plan or name == "none":
            raise InputError(f"--thresholds: {entry!r} must name one of the chosen systems with a threshold "
                             f"({', '.join(n for n in plan if n != 'none')}), as SYSTEM=V,V,...")
        try:
            parsed = tuple(sorted({float(v) for v in values.split(",") if v.strip()}))
        except ValueError:
            raise InputError(f"--thresholds: {entry!r}: expected numbers after '='") from None
        if not parsed or min(parsed) <= 0:
            raise InputError(f"--thresholds: {entry!r}: expected positive numbers after '='")
        plan[name] = parsed
    return plan


def approaches(models, names: tuple) -> Approaches:
    """This process's approaches ``names`` on the run's engine."""
    return execution.memo(Approaches, models.engine(), tuple(names), "product", BATCH, STEPS, Vehicle(LENGTH, WIDTH))


def build_systems(models, names) -> dict:
    """System -> the system, built on this process's objects."""
    risky = tuple(sorted({systems.APPROACH[n] for n in names if n in systems.APPROACH}))
    shared = approaches(models, risky) if risky else None
    predictor = None
    if "predicted" in risky:
        import torch

        torch.set_num_threads(1)   # a few vehicles per call: more threads only wait on the others' cores
        predictor = models.load_predictor()
    return {name: systems.make(name, shared, predictor) for name in names}


def unit(models, plan: tuple, episode: Episode) -> dict:
    """One episode under every system and threshold of ``plan`` ((system, thresholds) pairs)."""
    built = build_systems(models, [name for name, _ in plan])
    return {"episode": {"key": episode.key, "kind": episode.kind, **episode.params()},
            "runs": {name: [o.record() for o in run_episode(episode, built[name], thresholds)]
                     for name, thresholds in plan}}


def units(models, plan: dict, episodes: list) -> list:
    frozen = tuple((name, tuple(t)) for name, t in plan.items())
    return [execution.Unit(e.key, unit, (models, frozen, e)) for e in episodes]


def summarize(episodes: list, results: dict, plan: dict) -> dict:
    """The run's JSON record from the unit ``results`` (key -> result) of the finished ``episodes``."""
    done = [e for e in episodes if e.key in results]
    rows = metrics.table(done, [results[e.key] for e in done], plan)
    return {"systems": rows, "episodes": [results[e.key]["episode"] for e in done]}
