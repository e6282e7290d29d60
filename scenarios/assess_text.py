"""The printed summaries of `warpfrs assess`, from the JSON records (``scenarios.assess_record``)."""
from scenarios.alarm import RULE
from scenarios.neighbours import REACH


def describe(rec: dict) -> list:
    """The summary of one (recording, ego) as printed lines, from its ``record``."""
    s, times = rec["summary"], rec["times"]
    head = (f"recording {rec['recording']}, ego vehicle {rec['ego']}: {count(len(times), 'assessment time')} "
            f"{times[0]:.2f} .. {times[-1]:.2f} s")
    skipped = s["skipped_off_grid"]
    if not s["assessments"]:
        why = f"{skipped} neighbour-times skipped, speed off the grid" if skipped else REACH
        return [f"no neighbours assessed for {head} ({why})"]
    lines = [f"{head}; {count(s['neighbours'], 'neighbour')} assessed ({s['assessments']} neighbour-times, "
             f"{skipped} skipped: speed off the grid)"]
    for name in rec["approaches"]:
        top, alarm = s["max_p_col"][name], s["alarms"][name]
        first = f", first at {alarm['first_time']:.2f} s, vehicles {alarm['vehicles']}" if alarm["assessments"] else ""
        lines.append(f"  {name:<16} max P_col {100 * top['p_col']:5.1f}% (vehicle {top['vehicle']} at "
                     f"{top['time']:.2f} s); alarms ({RULE}): {alarm['assessments']}{first}")
    return lines


def describe_totals(t: dict) -> list:
    """``totals`` as printed lines."""
    lines = [f"{count(t['egos'], 'ego')} in {count(t['recordings'], 'recording')}: {t['assessment_times']} assessment "
             f"times, {t['neighbour_times']} neighbour-times assessed ({t['skipped_off_grid']} skipped: speed off the "
             f"grid), {t['overlaps']} with the boxes overlapping within 2 s"]
    for name, a in t["approaches"].items():
        top = a["max_p_col"]
        where = "" if top is None else (f"; max P_col {100 * top['p_col']:5.1f}% (recording {top['recording']}, ego "
                                        f"{top['ego']}, vehicle {top['vehicle']} at {top['time']:.2f} s)")
        lines.append(f"  {name:<16} alarms ({RULE}): {a['alarms']} ({a['with_overlap']} with an overlap), "
                     f"{count(a['egos_alarmed'], 'ego')} with one{where}")
    return lines


def count(n: int, noun: str) -> str:
    """"1 vehicle", "2 vehicles"."""
    return f"{n} {noun}{'' if n == 1 else 's'}"
