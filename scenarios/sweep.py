"""Event sweeps and their JSON records.

The paper's 33 cut-in events: v_ego 25..35 m/s in 1 m/s steps, v_s = v_ego - v_diff with v_diff in
{2, 3, 4}. Rear-end sweeps: gaps x decelerations. Per event the crash time and each approach's
first time above 20%; the lead is t20_markov - t20_predicted (s, positive = the prediction-based
approach warns earlier), averaged over the events where both cross.
"""
import json

import numpy as np

from scenarios.cutin import CutIn
from scenarios.rearend import RearEnd
from warpfrs.outputs import atomic_write

PAPER_MEAN_LEAD = 0.76  # s


def cutin_events(v_egos=range(25, 36), v_diffs=(2, 3, 4)) -> list:
    return [CutIn(v_ego=float(v), v_diff=float(d)) for v in v_egos for d in v_diffs]


def rearend_events(gaps, decels, v_ego: float = 30.0, v_lead: float = 30.0) -> list:
    return [RearEnd(v_ego=v_ego, v_lead=v_lead, gap=float(g), decel=float(a)) for g in gaps for a in decels]


def run_events(loop, events, progress: bool = True) -> list:
    """[(event, LoopResult)] for every event, with a progress bar."""
    from tqdm import tqdm

    return [(event, loop.run(event)) for event in tqdm(events, desc="events", unit="event", disable=not progress)]


def _round(value, digits=4):
    return None if value is None or not np.isfinite(value) else round(float(value), digits)


def event_record(event, result, series: bool = False) -> dict:
    """One event's JSON record: its parameters, crash time, t20 per approach, leads (s)."""
    row = {key: getattr(event, key) for key in event.KEYS}
    row["crash_time"] = _round(result.crash_time)
    for name in result.p_col:
        row[f"t20_{name}"] = _round(result.t20(name), 2)
    for name in result.p_col:
        if name != "predicted":
            row["lead" + name[len("markov"):]] = _round(result.lead(name), 2)
    if series:
        row["times"] = [_round(t, 2) for t in result.times]
        row["p_col"] = {n: [_round(p, 6) for p in v] for n, v in result.p_col.items()}
        row["maneuver_probs"] = np.round(result.maneuvers, 4).tolist()
    row["ms_per_assessment"] = {n: _round(result.ms_per_assessment(n), 1) for n in result.p_col}
    return row


def mean_lead(rows: list, key: str = "lead"):
    leads = [r[key] for r in rows if r.get(key) is not None]
    return _round(np.mean(leads), 3) if leads else None


def sweep_record(pairs) -> dict:
    """``{"events": [...], "mean_lead": s, ...}`` of a sweep."""
    rows = [event_record(e, r) for e, r in pairs]
    out = {"events": rows, "mean_lead": mean_lead(rows)}
    if any("lead_measured" in r for r in rows):
        out["mean_lead_measured"] = mean_lead(rows, "lead_measured")
    out["crossed"] = {key[4:]: sum(r[key] is not None for r in rows) for key in rows[0] if key.startswith("t20_")}
    return out


def write_json(path: str, record: dict) -> None:
    """Write ``record`` to ``path`` atomically."""
    with atomic_write(path, "w") as fh:
        json.dump(record, fh, indent=1)
