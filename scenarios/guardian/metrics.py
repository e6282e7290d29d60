"""The rows of a guardian sweep: per system and threshold, over the same episodes.

- ``crashes``: hazard episodes in which the ego crashed; ``crashes_per_100``: per 100 hazard
  episodes (also ``crashes_by_kind``).
- ``false_interventions``: interventions (``loop.Outcome``) in hazard-free episodes, and
  ``false_interventions_per_100km`` per 100 km the ego drove in them.
- ``mean_speed``: the ego's distance over its driving time, all episodes (m/s); ``progress``:
  the mean distance per hazard episode (m; a crash ends the episode, so it is no gain).
- ``min_gap``: the median over the hazard episodes without a crash of the smallest bumper gap
  ahead (m), and ``min_gap_smallest`` the smallest of them.
- ``hard_brakes_per_100km``: onsets of braking harder than ``loop.HARD_BRAKE``, all episodes.
- ``interventions_per_hazard``: interventions per hazard episode; ``guarded_share``: the share of
  driving time under the system's control, all episodes.
"""
import numpy as np


def _round(value, digits=3):
    return None if value is None or not np.isfinite(value) else round(float(value), digits)


def row(threshold, episodes: list, outcomes: list) -> dict:
    """One system's row at ``threshold`` from the ``outcomes`` (``Outcome.record`` dicts) of ``episodes``."""
    hazard = [o for e, o in zip(episodes, outcomes) if e.hazard]
    clean = [o for e, o in zip(episodes, outcomes) if not e.hazard]
    kinds = {}
    for e, o in zip(episodes, outcomes):
        if e.hazard:
            kinds.setdefault(e.kind, [0, 0])
            kinds[e.kind][0] += o["crashed"]
            kinds[e.kind][1] += 1
    crashes = sum(o["crashed"] for o in hazard)
    clean_km = sum(o["distance"] for o in clean) / 1000.0
    false = sum(o["interventions"] for o in clean)
    km = sum(o["distance"] for o in outcomes) / 1000.0
    seconds = sum(o["duration"] for o in outcomes)
    gaps = [o["min_gap"] for o in hazard if not o["crashed"] and o["min_gap"] is not None]
    return {"threshold": threshold, "crashes": crashes, "hazard_episodes": len(hazard),
            "crashes_per_100": _round(100.0 * crashes / len(hazard), 2) if hazard else None,
            "crashes_by_kind": {k: {"crashes": c, "episodes": n} for k, (c, n) in sorted(kinds.items())},
            "false_interventions": false, "clean_episodes": len(clean), "clean_km": _round(clean_km),
            "false_interventions_per_100km": _round(100.0 * false / clean_km, 2) if clean_km > 0 else None,
            "mean_speed": _round(1000.0 * km / seconds, 2) if seconds else None,
            "progress": _round(np.mean([o["distance"] for o in hazard]), 1) if hazard else None,
            "min_gap": _round(np.median(gaps), 2) if gaps else None,
            "min_gap_smallest": _round(min(gaps), 2) if gaps else None,
            "hard_brakes_per_100km": _round(100.0 * sum(o["hard_brakes"] for o in outcomes) / km, 1) if km else None,
            "interventions_per_hazard": _round(np.mean([o["interventions"] for o in hazard]), 3) if hazard else None,
            "guarded_share": _round(sum(o["intervened_s"] for o in outcomes) / seconds, 4) if seconds else None}


def table(episodes: list, results: list, plan: dict) -> dict:
    """System -> rows, one per threshold of ``plan`` (system -> thresholds), from the unit
    ``results`` (one per episode, in the order of ``episodes``)."""
    return {name: [row(threshold, episodes, [r["runs"][name][i] for r in results])
                   for i, threshold in enumerate(thresholds)]
            for name, thresholds in plan.items()}


def format_table(rows: dict) -> str:
    """The printed summary: a line per system and threshold."""
    lines = [f"  {'system':<10} {'threshold':>9} {'crashes/100':>11} {'false/100km':>11} {'speed m/s':>9} "
             f"{'min gap m':>9} {'hard/100km':>10}"]
    for name, entries in rows.items():
        for r in entries:
            threshold = "-" if r["threshold"] is None else f"{r['threshold']:g}"
            lines.append(f"  {name:<10} {threshold:>9} {_text(r['crashes_per_100']):>11} "
                         f"{_text(r['false_interventions_per_100km']):>11} {_text(r['mean_speed']):>9} "
                         f"{_text(r['min_gap']):>9} {_text(r['hard_brakes_per_100km']):>10}")
    return "\n".join(lines)


def _text(value) -> str:
    return "n/a" if value is None else f"{value:g}"
