"""The JSON record of an assessment (``scenarios.assess``): settings, per neighbour its series, and
the summary; ``totals`` sums the records of several (recording, ego)."""
import numpy as np

from scenarios.alarm import THRESHOLD, alarms
from scenarios.assess import Assessment
from scenarios.neighbours import REACH


def record(a: Assessment) -> dict:
    """The JSON record: the run's settings, per neighbour id its times, P_col and P_k per approach and
    the overlap flags (null where its future is not recorded), and the summary."""
    ego = a.ego
    ids, times = a.neighbour, a.row_times
    neighbours = {}
    for vid in dict.fromkeys(ids.tolist()):
        sel = ids == vid
        track = a.selection.scene.tracks[a.rows[sel][0, 1]]
        neighbours[str(vid)] = {
            "length": track.length, "width": track.width,
            "times": [round(float(t), 2) for t in times[sel]],
            "overlap": [bool(o) if seen else None for o, seen in zip(a.overlap[sel], a.observed[sel])],
            "p_col": {n: np.round(a.p_col[n][sel], 6).tolist() for n in a.names},
            "p_k": {n: np.round(a.p_step[n][sel], 6).tolist() for n in a.names}}
    return {"recording": int(ego.recording), "ego": int(ego.id), "ego_length": ego.length, "ego_width": ego.width,
            "approaches": list(a.names), "collision": a.collision, "grid": a.grid.as_dict(), "device": a.device,
            "reach": REACH, "threshold": THRESHOLD, "times": [round(float(t), 2) for t in a.selection.times],
            "neighbours": neighbours, "summary": summary(a)}


def summary(a: Assessment) -> dict:
    """Neighbours and rows assessed, the largest P_col and the alarms (``scenarios.alarm``) per approach."""
    ids, times = a.neighbour, a.row_times
    out = {"neighbours": len(set(ids.tolist())), "assessments": len(a.rows), "skipped_off_grid": a.skipped,
           "max_p_col": {}, "alarms": {}}
    for name in a.names:
        p = a.p_col[name]
        top = int(np.argmax(p)) if len(p) else None
        out["max_p_col"][name] = None if top is None else {"p_col": round(float(p[top]), 6), "vehicle": int(ids[top]),
                                                           "time": round(float(times[top]), 2)}
        alarm = alarms(p)
        out["alarms"][name] = {"assessments": int(alarm.sum()), "vehicles": sorted(set(ids[alarm].tolist())),
                               "first_time": round(float(times[alarm].min()), 2) if alarm.any() else None,
                               "with_overlap": int((alarm & a.overlap).sum())}
    return out


def totals(records: list) -> dict:
    """The summary of several (recording, ego) ``record``s: counts, overlaps seen, and per approach the
    alarms, those with an overlap, the egos with one, and the largest P_col."""
    summaries = [r["summary"] for r in records]
    out = {"egos": len(records), "recordings": len({r["recording"] for r in records}),
           "assessment_times": sum(len(r["times"]) for r in records),
           "neighbour_times": sum(s["assessments"] for s in summaries),
           "skipped_off_grid": sum(s["skipped_off_grid"] for s in summaries),
           "overlaps": sum(flag is True for r in records for n in r["neighbours"].values() for flag in n["overlap"]),
           "approaches": {}}
    for name in records[0]["approaches"]:
        alarms = [s["alarms"][name] for s in summaries]
        tops = [dict(s["max_p_col"][name], recording=r["recording"], ego=r["ego"])
                for r, s in zip(records, summaries) if s["max_p_col"][name] is not None]
        out["approaches"][name] = {"alarms": sum(a["assessments"] for a in alarms),
                                   "with_overlap": sum(a["with_overlap"] for a in alarms),
                                   "egos_alarmed": sum(a["assessments"] > 0 for a in alarms),
                                   "max_p_col": max(tops, key=lambda top: top["p_col"], default=None)}
    return out
