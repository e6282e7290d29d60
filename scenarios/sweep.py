"""Event sweeps and their JSON records.

The paper's 33 cut-in events: v_ego 25..35 m/s in 1 m/s steps, v_s = v_ego - v_diff with v_diff in
{2, 3, 4}. Rear-end sweeps: gaps x decelerations. Per event the crash time and each approach's
first alarm at 20% (``t20``; ``scenarios.alarm``: P_col >= 20%); the lead is t20_markov -
t20_predicted (s, positive = the prediction-based approach warns earlier), averaged over the
events where both cross.

Near-miss twins (``twin_events``): per crash event of a cut-in sweep, the aborted cut-in and the
wide gap of ``scenarios.cutin``, events that never crash, each assessed at its crash event's
assessment times (0, 0.2, ... s before the crash time). Per approach and alarm threshold theta
(``SWEEP_THRESHOLDS``: calibrate's 0.05 .. 0.5 and 0.6 .. 0.9, since a near miss may keep an
approach above 50%; an alarm is P_col >= theta, ``scenarios.alarm``):

- first alarm of a run: its first assessment time t_i with P_col(t_i) >= theta; none if no t_i has.
- warning time of a crash event: its crash time minus its first alarm (s); without an alarm the
  event is not warned. Warned share: warned crash events / crash events; mean warning time: the
  mean over the warned ones (None when none is).
- false-alarm share: twins with an alarm at any of their assessment times / twins.
- matched threshold: the smallest theta whose false-alarm share is at most ``FALSE_ALARM_BUDGET``
  (10%); the share never grows with theta, so every larger theta meets the budget too. None when
  no theta does.
- matched lead over a Markov baseline: the mean, over the crash events both approaches warn at
  their own matched thresholds, of the prediction-based warning time minus the baseline's (s,
  positive = the prediction-based approach warns earlier at the same false-alarm budget); None
  when either approach has no matched threshold or no event is warned by both.

The twins' alarms need every assessment time, the warning times every threshold's first crossing:
these tables refuse runs with skipped (NaN) times (``RiskLoop(stop_above=True)``).

Scale-out (``scenarios.execution``): each crash event with its twins is a unit (``units``), whose
result holds the P_col series of its runs (``run_record``); ``unit_runs`` turns the results back
into the (event, LoopResult) pairs the records above are built from.
"""
import json
from dataclasses import dataclass

import numpy as np

from scenarios import alarm, execution
from scenarios.cutin import AbortedCutIn, CutIn, aborted_twin, wide_gap_twin
from scenarios.rearend import RearEnd
from scenarios.risk_loop import LoopResult, RiskLoop
from scenarios.scores import THRESHOLDS
from warpfrs.errors import InputError
from warpfrs.outputs import atomic_write

PAPER_MEAN_LEAD = 0.76  # s, over the paper's 33 cut-ins: every pair of PAPER_V_EGOS x PAPER_V_DIFFS
PAPER_V_EGOS = tuple(range(25, 36))   # m/s
PAPER_V_DIFFS = (2, 3, 4)             # m/s
FALSE_ALARM_BUDGET = 0.1
SWEEP_THRESHOLDS = THRESHOLDS + (0.6, 0.7, 0.8, 0.9)
TWIN_KINDS = {"aborted": aborted_twin, "wide_gap": wide_gap_twin}   # kind -> crash event -> twin event


def cutin_events(v_egos=PAPER_V_EGOS, v_diffs=PAPER_V_DIFFS) -> list:
    return [CutIn(v_ego=float(v), v_diff=float(d)) for v in v_egos for d in v_diffs]


def rearend_events(gaps, decels, v_ego: float = 30.0, v_lead: float = 30.0) -> list:
    return [RearEnd(v_ego=v_ego, v_lead=v_lead, gap=float(g), decel=float(a)) for g in gaps for a in decels]


@dataclass(frozen=True)
class Twin:
    """``event``, a non-crash twin of the crash event ``crash`` (``kind`` one of ``TWIN_KINDS``), as
    the risk loop assesses it: at ``assessment_times(crash_time())``, so ``crash_time`` answers the
    end of its window, the crash event's crash time (s); the motion is ``event``'s."""

    crash: CutIn
    kind: str
    event: CutIn

    @property
    def name(self) -> str:
        return f"{self.crash.name}_{self.kind}"

    @property
    def bounds(self) -> np.ndarray:
        return self.event.bounds

    @property
    def length(self) -> float:
        return self.event.length

    @property
    def width(self) -> float:
        return self.event.width

    def crash_time(self) -> float:
        """The end of the assessment window (s): the crash event's crash time."""
        return self.crash.crash_time()

    def ego(self, t):
        return self.event.ego(t)

    def other(self, t):
        return self.event.other(t)


def twin_events(events) -> list:
    """Every ``TWIN_KINDS`` twin of every crash event, in the order of ``events``."""
    return [Twin(event, kind, make(event)) for event in events for kind, make in TWIN_KINDS.items()]


def run_events(loop, events, progress: bool = True) -> list:
    """[(event, LoopResult)] for every event, with a progress bar."""
    from tqdm import tqdm

    return [(event, loop.run(event)) for event in tqdm(events, desc="events", unit="event", disable=not progress)]


def run_record(result: LoopResult) -> dict:
    """What the sweep's records need of a run, JSON-ready: times, crash time, P_col per approach (None
    for a skipped time), engine seconds and calls."""
    return {"times": result.times.tolist(), "crash_time": result.crash_time,
            "p_col": {n: [None if np.isnan(p) else float(p) for p in v] for n, v in result.p_col.items()},
            "seconds": result.seconds, "calls": result.calls}


def loop_result(record: dict) -> LoopResult:
    """The LoopResult of a ``run_record`` (no P_k, maneuvers, origins or FRS)."""
    p_col = {n: np.array([np.nan if p is None else p for p in v], dtype=np.float64) for n, v in record["p_col"].items()}
    return LoopResult(np.array(record["times"], dtype=np.float64), record["crash_time"], p_col, {}, None, None,
                      seconds=record["seconds"], calls=record["calls"])


def unit(models, approaches: tuple, collision: str, stop_above: bool, events: tuple, confidence=None) -> dict:
    """A sweep unit: the ``run_record`` of each of ``events`` (a crash event and its twins) on this
    process's risk loop (engine and predictor of ``models``, a ``scenarios.risk_loop.Models``;
    ``confidence`` a ``predictor.confidence.Settings`` or None)."""
    loop = execution.memo(RiskLoop, models.engine(), models.load_predictor(), approaches, collision, False, stop_above,
                          False, confidence)
    return {"runs": [run_record(loop.run(event)) for event in events]}


def units(events, twins, models, approaches: tuple, collision: str, stop_above: bool, confidence=None) -> list:
    """A ``unit`` per event of ``events``, named by it, with its twins of ``twins`` (``twin_events``)."""
    return [execution.Unit(event.name, unit, (models, tuple(approaches), collision, stop_above,
                                              (event, *(t for t in twins if t.crash == event)), confidence))
            for event in events]


def unit_runs(units: list, results: dict) -> tuple:
    """(pairs, twin pairs): [(event, LoopResult)] of the finished ``units`` (key -> result), in order."""
    pairs, twin_pairs = [], []
    for u in units:
        if u.key in results:
            event, *twins = u.args[4]   # the events of ``unit``
            first, *rest = (loop_result(r) for r in results[u.key]["runs"])
            pairs.append((event, first))
            twin_pairs += list(zip(twins, rest))
    return pairs, twin_pairs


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


def twin_record(twin: Twin, result) -> dict:
    """One twin's JSON record: its crash event, kind, gap (m), window end and, if aborted, t_abort
    (s), and each approach's largest P_col over the window."""
    row = {key: getattr(twin.crash, key) for key in twin.crash.KEYS}
    row.update(kind=twin.kind, gap=_round(twin.event.gap, 3), window=_round(result.crash_time))
    if isinstance(twin.event, AbortedCutIn):
        row["t_abort"] = _round(twin.event.t_abort)
    row["max_p_col"] = {n: _round(np.max(p), 6) for n, p in result.p_col.items()}
    return row


def first_alarm(result, name: str, threshold: float):
    """First assessment time (s) of ``result`` with an alarm at ``threshold`` for approach ``name``;
    None if none; InputError when the run skipped times."""
    p = result.p_col[name]
    if np.isnan(p).any():
        raise InputError(f"p_col: {name} skipped assessment times; run the loop without stop_above")
    return alarm.first_alarm(result.times, p, threshold)


def warning_table(crashes, twins, thresholds=SWEEP_THRESHOLDS) -> dict:
    """Approach -> one row per threshold: warned crash events and their share, the mean warning time
    over them (s), twins with an alarm and their share (the false-alarm share); ``crashes`` and
    ``twins`` are LoopResults (module docstring)."""
    if not crashes or not twins:
        raise InputError(f"warning_table: needs crash and twin runs, got {len(crashes)} and {len(twins)}")
    table = {}
    for name in crashes[0].p_col:
        rows = []
        for threshold in thresholds:
            alarms = [first_alarm(r, name, threshold) for r in crashes]
            warnings = [r.crash_time - t for r, t in zip(crashes, alarms) if t is not None]
            false = sum(first_alarm(r, name, threshold) is not None for r in twins)
            rows.append({"threshold": threshold, "warned": len(warnings),
                         "warned_share": _round(len(warnings) / len(crashes)),
                         "mean_warning_time": _round(np.mean(warnings), 3) if warnings else None,
                         "false_alarms": false, "false_alarm_share": _round(false / len(twins))})
        table[name] = rows
    return table


def matched_thresholds(table: dict, twins: int, budget: float = FALSE_ALARM_BUDGET) -> dict:
    """Approach -> the smallest threshold of ``table`` whose twins with an alarm are at most
    ``budget`` of ``twins``, None if none is."""
    return {name: min((r["threshold"] for r in rows if r["false_alarms"] / twins <= budget), default=None)
            for name, rows in table.items()}


def matched_leads(crashes, matched: dict, ours: str = "predicted") -> dict:
    """Every other approach -> {"lead": s or None, "events": warned by both}: how much earlier ``ours``
    warns at the ``matched`` thresholds."""
    out = {}
    for name, threshold in matched.items():
        if name == ours:
            continue
        leads = []
        if threshold is not None and matched[ours] is not None:
            for r in crashes:
                mine, theirs = first_alarm(r, ours, matched[ours]), first_alarm(r, name, threshold)
                if mine is not None and theirs is not None:
                    leads.append(theirs - mine)
        out[name] = {"lead": _round(np.mean(leads), 3) if leads else None, "events": len(leads)}
    return out


def twins_record(pairs, twin_pairs, budget: float = FALSE_ALARM_BUDGET) -> dict:
    """The twins' part of a sweep record: ``twins`` (rows), ``warning_vs_false_alarm`` (the table),
    ``false_alarm_budget``, ``matched_threshold`` and ``matched_lead`` (module docstring)."""
    crashes, twins = [r for _, r in pairs], [r for _, r in twin_pairs]
    table = warning_table(crashes, twins)
    matched = matched_thresholds(table, len(twins), budget)
    return {"twins": [twin_record(t, r) for t, r in twin_pairs], "warning_vs_false_alarm": table,
            "false_alarm_budget": budget, "matched_threshold": matched, "matched_lead": matched_leads(crashes, matched)}


def format_warning_table(record: dict) -> list:
    """The printed lines of a record's ``warning_vs_false_alarm`` table and its matched thresholds."""
    table, names = record["warning_vs_false_alarm"], list(record["warning_vs_false_alarm"])
    lines = ["  threshold " + "".join(f"{n:>26}" for n in names)]
    for rows in zip(*table.values()):
        cells = []
        for row in rows:
            when = "  never" if row["mean_warning_time"] is None else f"{row['mean_warning_time']:5.2f} s"
            cells.append(f"{when} {row['warned_share']:5.0%} {row['false_alarm_share']:5.0%}")
        lines.append(f"  {rows[0]['threshold']:>9.0%} " + "".join(f"{c:>26}" for c in cells))
    budget = percent(record["false_alarm_budget"])
    lines.append(f"  matched threshold (the smallest with at most {budget} alarmed): "
                 + ", ".join(f"{n} {percent(t)}" for n, t in record["matched_threshold"].items()))
    return lines


def format_leads(leads: dict, ours: str = "predicted") -> list:
    """The printed lines of ``matched_leads``."""
    return [f"  {ours} lead over {name} at matched thresholds: "
            + ("n/a" if lead["lead"] is None else f"{lead['lead']:+.2f} s ({lead['events']} warned by both)")
            for name, lead in leads.items()]


def percent(value) -> str:
    return "n/a" if value is None else f"{value:.0%}"


def format_twins(record: dict) -> str:
    """The printed lines of ``twins_record``: the table, the matched thresholds and leads."""
    kinds = sorted({t["kind"] for t in record["twins"]})
    lines = [f"  {len(record['twins'])} twins ({', '.join(kinds)}); per approach: mean warning time over the "
             "warned crashes, share warned, share of twins alarmed (P_col >= threshold)"]
    return "\n".join(lines + format_warning_table(record) + format_leads(record["matched_lead"]))


def write_json(path: str, record: dict) -> None:
    """Write ``record`` to ``path`` atomically."""
    with atomic_write(path, "w") as fh:
        json.dump(record, fh, indent=1)
