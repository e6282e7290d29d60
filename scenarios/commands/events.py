"""`warpfrs cutin`, `rearend` and `sweep`: the synthetic crash events, one or a sweep of them."""
import time
from argparse import BooleanOptionalAction

from predictor.constants import LANE_WIDTH
from scenarios import execution, sweep
from scenarios.alarm import LEVEL, RULE
from scenarios.commands.common import (
    add_common_args,
    check_outputs,
    confidence,
    finish,
    loop,
    markov_names,
    models,
    run_inputs,
    write_rerun,
)
from scenarios.cutin import CutIn
from scenarios.event_recording import check_event, write_event
from scenarios.execution import add_arguments as add_execution_args
from scenarios.grids import select_grid
from scenarios.playback import check_render, render
from scenarios.plots import event_figure, sweep_figure, twins_figure
from scenarios.rearend import RearEnd
from warpfrs.errors import InputError
from warpfrs.options import command_parser, flags_for
from warpfrs.outputs import check_output


def register(sub, command: str, help: str) -> None:
    """Add the parser of `command` (one of `PARSERS`)."""
    PARSERS[command](command_parser(sub, command, help))


def _cutin_parser(c) -> None:
    _event_args(c)
    c.add_argument("--v-ego", type=float, default=31.0, help="ego speed, m/s (default 31)")
    c.add_argument("--v-diff", type=float, default=3.0, help="ego speed minus the other car's, m/s (default 3)")
    c.add_argument("--gap", type=float, default=15.0, help="centre-to-centre gap at t = 1 s, m (default 15)")
    c.add_argument("--t-cross", type=float, default=4.8,
                   help="time the other car's centre crosses the lane marking, s (default 4.8)")
    c.add_argument("--lane-width", type=float, default=LANE_WIDTH, help=f"m (default {LANE_WIDTH:g})")
    c.add_argument("--render", help="play the event in highway-env with P_col on the frames: OUT.gif "
                                    "or a folder for PNG frames")
    _write_recording_arg(c)
    c.set_defaults(func=_cutin)


def _sweep_parser(s) -> None:
    add_common_args(s)
    _event_grid_arg(s, "moving")
    s.add_argument("--markov-init", choices=("zero", "measured", "both"), default="both",
                   help="Markov baseline's initial input (default both)")
    s.add_argument("--twins", action=BooleanOptionalAction, default=True,
                   help="also assess per event two near-miss twins that never crash (the cut-in aborted 0.25 m "
                        "short of the marking; the same cut-in with the ego 1 s behind the other car when the "
                        "boxes begin to overlap laterally) at the event's assessment times, every time of every "
                        "run, and report the warning time at matched false alarms (default on; --no-twins: the "
                        f"first alarms ({RULE.replace('%', '%%')}) only, each approach stopping at its first "
                        "unless --rerun)")
    s.add_argument("--plot-twins", help="write the mean warning time against the share of twins alarmed, a point "
                                        "per threshold and a curve per approach, to OUT.png (needs --twins; "
                                        "--plot keeps the warning time per event)")
    for flag, values, what in (("--v-egos", sweep.PAPER_V_EGOS, "ego speeds"),
                               ("--v-diffs", sweep.PAPER_V_DIFFS, "ego speed minus the other car's")):
        text = ",".join(map(str, values))
        s.add_argument(flag, default=text, help=f"{what}, m/s, every pair one event (default {text}: the paper's)")
    add_execution_args(s)
    s.set_defaults(func=_sweep)


def _rearend_parser(r) -> None:
    _event_args(r, grid="moving-wide")
    r.add_argument("--v-ego", type=float, default=30.0, help="ego speed, m/s (default 30)")
    r.add_argument("--v-lead", type=float, default=30.0, help="leader speed before braking, m/s (default 30)")
    r.add_argument("--gap", type=float, default=25.0, help="centre-to-centre gap when braking starts, m (default 25)")
    r.add_argument("--decel", type=float, default=6.0, help="leader's deceleration, m/s^2 (default 6)")
    single = r.add_mutually_exclusive_group()
    single.add_argument("--sweep", action="store_true", help="run every --gaps x --decels event instead")
    _write_recording_arg(single)
    r.add_argument("--gaps", default="15,20,25,30,35", help="sweep gaps, m (default 15,20,25,30,35)")
    r.add_argument("--decels", default="4,6,8", help="sweep decelerations, m/s^2 (default 4,6,8)")
    r.set_defaults(func=_rearend)


PARSERS = {"cutin": _cutin_parser, "sweep": _sweep_parser, "rearend": _rearend_parser}


def _write_recording_arg(p) -> None:
    p.add_argument("--write-recording", metavar="DIR",
                   help="also write the event (ego and other car, t = -2 s to the last assessment + 2 s) as a "
                        "highD-format recording into DIR, for `warpfrs assess --recording DIR`")


def _event_grid_arg(p, default: str) -> None:
    p.add_argument("--grid", default=default,
                   help=f"moving | moving-wide | paper | wide | FILE.json (default {default}; paper: the paper's grid, "
                        f"fixed on the road)")


def _event_args(p, grid: str = "moving") -> None:
    add_common_args(p)
    _event_grid_arg(p, grid)
    p.add_argument("--markov-init", choices=("zero", "measured"), default="zero",
                   help="Markov baseline's initial input: the zero-acceleration cell (Althoff's default) "
                        "or the measured acceleration's")


def _cutin(args) -> int:
    check_outputs(args)
    if args.render:
        check_render(args.render)
    with flags_for("v_ego", "v_diff", "gap", "t_cross", "lane_width"):
        event = CutIn(v_ego=args.v_ego, v_diff=args.v_diff, gap=args.gap, t_cross=args.t_cross,
                      lane_width=args.lane_width)
    event.crash_time()
    return _single_event(args, event, grid=select_grid(args.grid))


def _rearend(args) -> int:
    """The rear-end event(s), by default on the moving-wide grid: a braking leader leaves 20..40 m/s."""
    check_outputs(args)
    if args.sweep:
        with flags_for("v_ego", "v_lead", "gap", "decel"):
            events = sweep.rearend_events(_numbers(args.gaps, "--gaps"), _numbers(args.decels, "--decels"),
                                          args.v_ego, args.v_lead)
        return _run_sweep(args, events, (args.markov_init,), f"rear-end sweep ({len(events)} events)",
                          "gap", "decel", grid=select_grid(args.grid))
    with flags_for("v_ego", "v_lead", "gap", "decel"):
        event = RearEnd(v_ego=args.v_ego, v_lead=args.v_lead, gap=args.gap, decel=args.decel)
    event.crash_time()
    return _single_event(args, event, grid=select_grid(args.grid))


def _numbers(text: str, flag: str) -> list:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{flag}: expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise InputError(f"{flag}: no values")
    return values


def _single_event(args, event, grid) -> int:
    """Run one event, print its times to 20%, write the requested outputs."""
    if args.write_recording:
        with flags_for("lane_width"):
            check_event(args.write_recording, event)
    risk = loop(args, (args.markov_init,), keep_frs=bool(args.plot or args.rerun), grid=grid, progress=True)
    result = risk.run(event)
    _print_event(event, result)
    if args.json:
        sweep.write_json(args.json, sweep.event_record(event, result, series=True))
    if args.plot:
        event_figure(args.plot, event, result, risk.engine.grid, t_frs=event.figure_time)
    if args.rerun:
        write_rerun(args.rerun, [(event, result)], risk.engine.grid)
    render_to = getattr(args, "render", None)
    if render_to:
        render(render_to, event, result)
    for path in (args.json, args.plot, args.rerun, render_to):
        if path:
            print(f"wrote {path}")
    if args.write_recording:
        ego = write_event(args.write_recording, event)
        print(f"wrote {args.write_recording}: the ego is vehicle {ego} "
              f"(warpfrs assess --recording {args.write_recording} --ego {ego})")
    return 0


def _print_event(event, result) -> None:
    def when(t):
        return "never" if t is None else f"{t:.2f} s"

    print(f"{event.name}: crash at {result.crash_time:.3f} s; {len(result.times)} assessments")
    for name in result.p_col:
        print(f"  {name:<16} {RULE} at {when(result.t20(name)):>8}   "
              f"({result.ms_per_assessment(name):.0f} ms per assessment)")
    for name in result.p_col:
        if name != "predicted":
            lead = result.lead(name)
            print(f"  lead over {name}: " + ("n/a" if lead is None else f"{lead:+.2f} s"))


def _sweep(args) -> int:
    check_outputs(args)
    if args.plot_twins is not None:
        if not args.twins:
            raise InputError("--plot-twins: needs the twins (drop --no-twins)")
        check_output(args.plot_twins, "--plot-twins", ".png")
    inits = ("zero", "measured") if args.markov_init == "both" else (args.markov_init,)
    v_egos, v_diffs = _numbers(args.v_egos, "--v-egos"), _numbers(args.v_diffs, "--v-diffs")
    try:
        events = sweep.cutin_events(v_egos, v_diffs)
    except InputError as exc:
        raise InputError(f"--v-egos, --v-diffs: {exc}") from None
    paper = (v_egos, v_diffs) == (list(sweep.PAPER_V_EGOS), list(sweep.PAPER_V_DIFFS))
    return _run_sweep(args, events, inits, f"cut-in sweep ({len(events)} events)", "v_ego", "v_diff",
                      grid=select_grid(args.grid), paper_lead=sweep.PAPER_MEAN_LEAD if paper else None,
                      twins=sweep.twin_events(events) if args.twins else ())


def _run_sweep(args, events, inits, title, x_key, group_key, grid, paper_lead=None, twins=()) -> int:
    """Run ``events`` and their non-crash ``twins`` (``scenarios.sweep.Twin``), print, write the outputs.
    Without twins each approach stops at its first 20% crossing unless a recording keeps every FRS.
    Each event with its twins is a unit of ``scenarios.execution``; a Rerun recording keeps every
    FRS, so it runs here, serially."""
    for event in events:
        event.crash_time()
    options = execution.Options.from_args(args)
    if args.rerun and (options.parallel or options.out is not None):
        raise InputError("--rerun: keeps every FRS in this process; drop --workers, --cluster and --out")
    start = time.perf_counter()
    report = execution.Report({})
    if args.rerun:
        runs = sweep.run_events(loop(args, inits, keep_frs=True, grid=grid), list(events) + list(twins))
        pairs, twin_pairs = runs[:len(events)], runs[len(events):]
    else:
        beliefs = confidence(args)
        recipes = models(args, grid, options)
        markov = markov_names(inits)
        stop_above = not twins
        config = {"command": "sweep", "title": title, "approaches": markov, "collision": args.collision,
                  "stop_above": stop_above, "grid": recipes.grid.as_dict(), "predictor": recipes.predictor,
                  "confidence": beliefs and beliefs.as_dict()}
        units = sweep.units(events, twins, recipes, markov, args.collision, stop_above, beliefs)
        report = execution.run(units, config, options, "events", inputs=run_inputs((), recipes))
        pairs, twin_pairs = sweep.unit_runs(units, report.results)
    seconds = time.perf_counter() - start
    record = _print_sweep(pairs, twin_pairs, title, seconds, paper_lead) if pairs else None
    return finish(report, "sweep", options.out,
                  [(args.json, lambda path: sweep.write_json(path, record)),
                   (args.plot, lambda path: sweep_figure(path, record["events"], title, x_key, group_key)),
                   (getattr(args, "plot_twins", None), lambda path: twins_figure(path, record, title)),
                   (args.rerun, lambda path: write_rerun(path, pairs + twin_pairs, grid))])


def _print_sweep(pairs, twin_pairs, title, seconds, paper_lead) -> dict:
    """Print a sweep's summary; its JSON record."""
    runs = pairs + twin_pairs
    record = sweep.sweep_record(pairs)
    names = list(pairs[0][1].p_col)
    record["seconds"] = round(seconds, 1)
    record["ms_per_assessment"] = {
        n: round(1e3 * sum(r.seconds[n] for _, r in runs) / max(sum(r.calls[n] for _, r in runs), 1), 1)
        for n in names}
    if twin_pairs:
        record.update(sweep.twins_record(pairs, twin_pairs))
    print(f"{title}: {len(pairs)} events" + (f" and {len(twin_pairs)} twins" if twin_pairs else "")
          + f" in {seconds:.0f} s")
    print(f"  events crossing {LEVEL}: {record['crossed']}")
    for key in ("mean_lead", "mean_lead_measured"):
        if key in record:
            value = record[key]
            text = "n/a" if value is None else f"{value:+.2f} s"
            paper = f" (the paper: {paper_lead} s)" if paper_lead is not None and key == "mean_lead" else ""
            print(f"  {key}: {text}{paper}")
    if twin_pairs:
        print(sweep.format_twins(record))
    print("  ms per assessment: " + ", ".join(f"{n} {v}" for n, v in record["ms_per_assessment"].items()))
    return record
