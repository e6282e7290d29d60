"""Subcommands of `warpfrs` that belong to the scenarios package (events and the risk loop).

`register` adds one command's parser; handlers import the predictor, highway-env and friends
lazily.
"""
import numpy as np

from scenarios.execution import add_arguments as add_execution_args
from warpfrs.cli import add_collision, add_device, command_parser, flags_for


def register(sub, command: str, help: str):
    """Add the parser of `command` (one of `PARSERS`)."""
    p = command_parser(sub, command, help)
    PARSERS[command](p)


def _cutin_parser(c) -> None:
    _event_args(c)
    c.add_argument("--v-ego", type=float, default=31.0, help="ego speed, m/s (default 31)")
    c.add_argument("--v-diff", type=float, default=3.0, help="ego speed minus the other car's, m/s (default 3)")
    c.add_argument("--gap", type=float, default=15.0, help="centre-to-centre gap at t = 1 s, m (default 15)")
    c.add_argument("--t-cross", type=float, default=4.8,
                   help="time the other car's centre crosses the lane marking, s (default 4.8)")
    c.add_argument("--lane-width", type=float, default=3.75, help="m (default 3.75)")
    c.add_argument("--render", help="play the event in highway-env with P_col on the frames: OUT.gif "
                                    "or a folder for PNG frames")
    _write_recording_arg(c)
    c.set_defaults(func=_cutin)


def _sweep_parser(s) -> None:
    from argparse import BooleanOptionalAction

    _common_args(s)
    _event_grid_arg(s, "moving")
    s.add_argument("--markov-init", choices=("zero", "measured", "both"), default="both",
                   help="Markov baseline's initial input (default both)")
    s.add_argument("--twins", action=BooleanOptionalAction, default=True,
                   help="also assess per event two near-miss twins that never crash (the cut-in aborted 0.25 m "
                        "short of the marking; the same cut-in with the ego 1 s behind the other car when the "
                        "boxes begin to overlap laterally) at the event's assessment times, every time of every "
                        "run, and report the warning time at matched false alarms (default on; --no-twins: the "
                        "20%% crossings only, each approach stopping at its first unless --rerun)")
    s.add_argument("--plot-twins", help="write the mean warning time against the share of twins alarmed, a point "
                                        "per threshold and a curve per approach, to OUT.png (needs --twins; "
                                        "--plot keeps the warning time per event)")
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


def _write_recording_arg(p) -> None:
    p.add_argument("--write-recording", metavar="DIR",
                   help="also write the event (ego and other car, t = -2 s to the last assessment + 2 s) as a "
                        "highD-format recording into DIR, for `warpfrs assess --recording DIR`")


def _assess_parser(a) -> None:
    from scenarios.assess import REACH_X

    a.epilog = ("Every 0.2 s while the ego is observed with 2 s of recorded future, each neighbour in reach "
                f"(another vehicle of its carriageway whose centre is within {REACH_X:g} m of the ego's along "
                "the road, at most one lane aside, with 2 s of recorded history) gets its FRS and P_col against "
                "the ego's recorded future at t + 0.4 .. t + 2.0 s, per approach. A neighbour whose speed is "
                "off the grid is skipped and counted. No neighbour in reach is not an error: the run says so "
                "in one line and writes empty results.")
    a.add_argument("--recording", required=True, nargs="+", metavar="DIR",
                   help="folders of highD-format recordings (recording ids unique across them)")
    a.add_argument("--ego", required=True, nargs="+", metavar="ID",
                   help="the egos' vehicle ids, each REC:ID (recording id, vehicle id) when several recordings "
                        "have that id; or all: every vehicle with an assessment time. Each (recording, ego) is "
                        "a unit; --plot and --rerun need a single one")
    a.add_argument("--from", dest="start", type=float, default=-np.inf, metavar="T",
                   help="first assessment time, s of the recording (frame / frame rate; default: the first)")
    a.add_argument("--to", dest="stop", type=float, default=np.inf, metavar="T",
                   help="last assessment time, s of the recording (default: the last)")
    a.add_argument("--approaches", default="predicted,markov",
                   help="comma-separated: predicted, markov, markov_measured (default predicted,markov)")
    _recording_args(a)
    _common_args(a)
    add_execution_args(a)
    a.set_defaults(func=_assess)


def _traffic_parser(t) -> None:
    _common_args(t, outputs=("json",))
    source = t.add_mutually_exclusive_group(required=True)
    source.add_argument("--recording", help="folder of highD-format recordings (generated or real)")
    source.add_argument("--generate", action="store_true", help="simulate a short recording with highway-env")
    t.add_argument("--minutes", type=float, default=1.0, help="minutes to simulate with --generate (default 1)")
    t.add_argument("--seed", type=int, default=0, help="random seed of --generate (default 0)")
    t.add_argument("--every", type=float, default=1.0, help="seconds between assessed times (default 1)")
    t.add_argument("--max-pairs", type=int, default=200, help="assessments drawn at most (default 200)")
    t.add_argument("--markov-init", choices=("zero", "measured"), default="zero",
                   help="Markov baseline's initial input (default zero)")
    t.set_defaults(func=_traffic)


def _calibrate_parser(c) -> None:
    c.add_argument("folders", nargs="+", metavar="DIR", help="folders of highD-format recordings")
    c.add_argument("--samples", type=int, default=300, help="vehicle-times drawn (default 300)")
    c.add_argument("--ghosts", type=int, default=60, help="ghost egos per vehicle-time (default 60)")
    c.add_argument("--seed", type=int, default=0, help="seed of every draw (default 0)")
    c.add_argument("--lane-change-share", type=float, default=0.4,
                   help="share of vehicle-times within 2 s before a lane change (default 0.4)")
    c.add_argument("--approaches", default="predicted,markov",
                   help="comma-separated: predicted, markov, markov_measured (default predicted,markov)")
    _recording_args(c)
    c.add_argument("--draws", type=int, default=1000, help="bootstrap draws for the 95%% intervals (default 1000)")
    _common_args(c, outputs=("json", "plot"))
    add_execution_args(c)
    c.set_defaults(func=_calibrate)


def _recording_args(p) -> None:
    p.add_argument("--grid", default="auto",
                   help="auto | moving | moving-wide | paper | wide | FILE.json (default auto: moving, or "
                        "moving-wide when the speeds leave its 20..40 m/s)")


PARSERS = {"cutin": _cutin_parser, "sweep": _sweep_parser, "rearend": _rearend_parser, "traffic": _traffic_parser,
           "calibrate": _calibrate_parser, "assess": _assess_parser}
OUTPUTS = {"json": (".json", "write the results to OUT.json"), "plot": (".png", "write the figure to OUT.png"),
           "rerun": (".rrd", "write a Rerun recording OUT.rrd (open with `rerun OUT.rrd`)")}


def _common_args(p, outputs=tuple(OUTPUTS)) -> None:
    add_device(p)
    add_collision(p)
    for flag in outputs:
        p.add_argument(f"--{flag}", help=OUTPUTS[flag][1])
    p.add_argument("--lc-lstm", help="LC-LSTM checkpoint (default: the shipped weights)")
    p.add_argument("--a-lstm", help="A-LSTM checkpoint (default: the shipped weights)")


def _event_grid_arg(p, default: str) -> None:
    p.add_argument("--grid", default=default,
                   help=f"moving | moving-wide | paper | wide | FILE.json (default {default}; paper: the paper's grid, "
                        f"fixed on the road)")


def _event_args(p, grid: str = "moving") -> None:
    _common_args(p)
    _event_grid_arg(p, grid)
    p.add_argument("--markov-init", choices=("zero", "measured"), default="zero",
                   help="Markov baseline's initial input: the zero-acceleration cell (Althoff's default) "
                        "or the measured acceleration's")


def _check_outputs(args) -> None:
    """Every output is checked before the work starts (`warpfrs.outputs.check_output`)."""
    from warpfrs.outputs import check_output

    for flag, (suffix, _) in OUTPUTS.items():
        if getattr(args, flag, None) is not None:
            check_output(getattr(args, flag), f"--{flag}", suffix)


def _loop(args, markov_inits, keep_frs, stop_above=False, grid=None, progress=False):
    """The risk loop of a command: device, engine and predictor picked once; markov_inits: the
    Markov baselines' starts ("zero", "measured")."""
    from scenarios import execution
    from scenarios.risk_loop import RiskLoop

    models = _models(args, grid, execution.Options())
    return RiskLoop(models.engine(), models.load_predictor(), ["predicted", *_markov_names(markov_inits)],
                    collision=args.collision, keep_frs=keep_frs, stop_above=stop_above, progress=progress)


def _markov_names(markov_inits) -> tuple:
    """The Markov approaches ("markov", "markov_measured") of the starts ``markov_inits``."""
    from scenarios.approaches import MARKOV_STARTS

    return tuple(name for name, start in MARKOV_STARTS.items() if start in markov_inits)


def _single_event(args, event, grid=None) -> int:
    """Run one event, print its times to 20%, write the requested outputs."""
    from scenarios import sweep

    if args.write_recording:
        from scenarios.event_recording import check_event

        with flags_for("lane_width"):
            check_event(args.write_recording, event)
    keep = bool(args.plot or args.rerun)
    loop = _loop(args, (args.markov_init,), keep_frs=keep, grid=grid, progress=True)
    result = loop.run(event)
    _print_event(event, result)
    if args.json:
        sweep.write_json(args.json, sweep.event_record(event, result, series=True))
    if args.plot:
        from scenarios.plots import event_figure

        event_figure(args.plot, event, result, loop.engine.grid, t_frs=event.figure_time)
    if args.rerun:
        from scenarios.rerun_log import write_recording

        write_recording(args.rerun, [(event, result)], loop.engine.grid)
    if getattr(args, "render", None):
        from scenarios.playback import render

        render(args.render, event, result)
    for path in (args.json, args.plot, args.rerun, getattr(args, "render", None)):
        if path:
            print(f"wrote {path}")
    if args.write_recording:
        from scenarios.event_recording import write_event

        ego = write_event(args.write_recording, event)
        print(f"wrote {args.write_recording}: the ego is vehicle {ego} "
              f"(warpfrs assess --recording {args.write_recording} --ego {ego})")
    return 0


def _print_event(event, result) -> None:
    def when(t):
        return "never" if t is None else f"{t:.2f} s"

    print(f"{event.name}: crash at {result.crash_time:.3f} s; {len(result.times)} assessments")
    for name in result.p_col:
        print(f"  {name:<16} P_col > 20% at {when(result.t20(name)):>8}   "
              f"({result.ms_per_assessment(name):.0f} ms per assessment)")
    for name in result.p_col:
        if name != "predicted":
            lead = result.lead(name)
            print(f"  lead over {name}: " + ("n/a" if lead is None else f"{lead:+.2f} s"))


def _cutin(args) -> int:
    _check_outputs(args)
    if args.render:
        from scenarios.playback import check_render

        check_render(args.render)
    from scenarios.cutin import CutIn

    with flags_for("v_ego", "v_diff", "gap", "t_cross", "lane_width"):
        event = CutIn(v_ego=args.v_ego, v_diff=args.v_diff, gap=args.gap, t_cross=args.t_cross,
                      lane_width=args.lane_width)
    event.crash_time()
    return _single_event(args, event, grid=_event_grid(args))


def _event_grid(args):
    """The grid named by an event command's --grid."""
    from scenarios.grids import select_grid

    return select_grid(args.grid)


def _sweep(args) -> int:
    _check_outputs(args)
    from scenarios.sweep import PAPER_MEAN_LEAD, cutin_events, twin_events
    from warpfrs.errors import InputError
    from warpfrs.outputs import check_output

    if args.plot_twins is not None:
        if not args.twins:
            raise InputError("--plot-twins: needs the twins (drop --no-twins)")
        check_output(args.plot_twins, "--plot-twins", ".png")
    inits = ("zero", "measured") if args.markov_init == "both" else (args.markov_init,)
    events = cutin_events()
    return _run_sweep(args, events, inits, f"cut-in sweep ({len(events)} events)", "v_ego", "v_diff",
                      grid=_event_grid(args), paper_lead=PAPER_MEAN_LEAD,
                      twins=twin_events(events) if args.twins else ())


def _run_sweep(args, events, inits, title, x_key, group_key, grid=None, paper_lead=None, twins=()) -> int:
    """Run ``events`` and their non-crash ``twins`` (``scenarios.sweep.Twin``), print, write the outputs.
    Without twins each approach stops at its first 20% crossing unless a recording keeps every FRS.
    Each event with its twins is a unit of ``scenarios.execution``; a Rerun recording keeps every
    FRS, so it runs here, serially."""
    import time

    from scenarios import execution, sweep
    from warpfrs.errors import InputError

    for event in events:
        event.crash_time()
    options = execution.Options.from_args(args)
    if args.rerun and (options.parallel or options.out is not None):
        raise InputError("--rerun: keeps every FRS in this process; drop --workers, --cluster and --out")
    start = time.perf_counter()
    report = execution.Report({})
    if args.rerun:
        loop = _loop(args, inits, keep_frs=True, grid=grid)
        runs = sweep.run_events(loop, list(events) + list(twins))
        pairs, twin_pairs = runs[:len(events)], runs[len(events):]
    else:
        models = _models(args, grid, options)
        markov = _markov_names(inits)
        stop_above = not twins
        config = {"command": "sweep", "title": title, "approaches": markov, "collision": args.collision,
                  "stop_above": stop_above, "grid": models.grid.as_dict(), "predictor": models.predictor}
        units = sweep.units(events, twins, models, markov, args.collision, stop_above)
        report = execution.run(units, config, options, "events")
        pairs, twin_pairs = sweep.unit_runs(units, report.results)
    seconds = time.perf_counter() - start
    if pairs:
        record = _print_sweep(pairs, twin_pairs, title, seconds, paper_lead)

    def plot(path):
        from scenarios.plots import sweep_figure

        sweep_figure(path, record["events"], title, x_key, group_key)

    def plot_twins(path):
        from scenarios.plots import twins_figure

        twins_figure(path, record, title)

    def recording(path):
        from scenarios.rerun_log import write_recording

        write_recording(path, runs, loop.engine.grid)

    return _finish(report, "sweep", options.out, [(args.json, lambda path: sweep.write_json(path, record)),
                                                  (args.plot, plot),
                                                  (getattr(args, "plot_twins", None), plot_twins),
                                                  (args.rerun, recording)])


def _print_sweep(pairs, twin_pairs, title, seconds, paper_lead) -> dict:
    """Print a sweep's summary; its JSON record."""
    from scenarios import sweep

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
    print(f"  events crossing 20%: {record['crossed']}")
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


def _models(args, grid, options):
    """The recipes of the engine on ``grid`` and the predictor (``scenarios.execution.Models``) of a
    command run in units. The device is checked, and auto announced, here; on a cluster each worker
    resolves it (``execution.process_device``), and the parallel workers get it as asked."""
    import os

    from predictor.api import DEFAULT_A, DEFAULT_LC
    from scenarios.execution import Models, Recipe
    from warpfrs.device import resolve_device
    from warpfrs.errors import InputError

    checkpoints = []
    for flag, path in (("--lc-lstm", args.lc_lstm or DEFAULT_LC), ("--a-lstm", args.a_lstm or DEFAULT_A)):
        if not os.path.isfile(path):
            raise InputError(f"{flag} {path}: no such file")
        checkpoints.append(os.path.abspath(path))
    device = args.device if options.cluster is not None else resolve_device(args.device)
    return Models(args.device if options.parallel else device, Recipe("predictor.api:Predictor.load",
                                                                      tuple(checkpoints)), grid)


def _numbers(text: str, flag: str) -> list:
    from warpfrs.errors import InputError

    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{flag}: expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise InputError(f"{flag}: no values")
    return values


def _rearend(args) -> int:
    """The rear-end event(s), by default on the moving-wide grid: a braking leader leaves 20..40 m/s."""
    _check_outputs(args)
    from scenarios.rearend import RearEnd
    from scenarios.sweep import rearend_events

    if args.sweep:
        with flags_for("v_ego", "v_lead", "gap", "decel"):
            events = rearend_events(_numbers(args.gaps, "--gaps"), _numbers(args.decels, "--decels"),
                                    args.v_ego, args.v_lead)
        return _run_sweep(args, events, (args.markov_init,), f"rear-end sweep ({len(events)} events)",
                          "gap", "decel", grid=_event_grid(args))
    with flags_for("v_ego", "v_lead", "gap", "decel"):
        event = RearEnd(v_ego=args.v_ego, v_lead=args.v_lead, gap=args.gap, decel=args.decel)
    event.crash_time()
    return _single_event(args, event, grid=_event_grid(args))


def _traffic(args) -> int:
    _check_outputs(args)
    from scenarios.traffic_risk import run_traffic

    return run_traffic(args, _loop(args, (args.markov_init,), keep_frs=False))


def _calibrate(args) -> int:
    """Handler of `warpfrs calibrate`: ghost egos on recordings, scores per approach; a unit of
    ``scenarios.execution`` per chunk of vehicle-times."""
    _check_outputs(args)
    import os
    import time

    from scenarios import calibration, execution, scores
    from scenarios.approaches import parse_approaches
    from scenarios.grids import select_grid
    from scenarios.sweep import write_json
    from warpfrs.values import integer

    options = execution.Options.from_args(args)
    folders = tuple(os.path.abspath(folder) for folder in args.folders)
    with flags_for("samples", "ghosts", "draws", "approaches", "lane_change_share"):
        samples, ghosts = integer(args.samples, "samples"), integer(args.ghosts, "ghosts")
        draws = integer(args.draws, "draws")
        approaches = parse_approaches(args.approaches)
        scenes = execution.scenes(folders)
        grid = select_grid(args.grid, np.concatenate([t.velocity for s in scenes for t in s.tracks]))
        models = _models(args, grid, options)
        units = calibration.units(folders, models, samples, ghosts, args.seed, args.lane_change_share, approaches,
                                  args.collision)
    settings = calibration.settings(samples, ghosts, args.seed, args.lane_change_share, args.collision, grid,
                                    models.device)
    config = {"command": "calibrate", "folders": folders, **{k: v for k, v in settings.items() if k != "device"},
              "approaches": approaches, "predictor": models.predictor, "chunk": calibration.CHUNK}
    start = time.perf_counter()
    report = execution.run(units, config, options, "vehicle-time chunks")
    if report.results:
        result = calibration.summarize(list(report.results.values()), settings, approaches, draws,
                                       time.perf_counter() - start)
        counts = result["counts"]
        print(f"calibration: {result['config']['samples']} vehicle-times x {ghosts} ghosts = {counts['ghosts']} "
              f"({counts['collisions']} collisions), {args.collision} rule, {result['seconds']:.0f} s")
        print(scores.format_summary(result["approaches"]))
        for name, summary in result["approaches"].items():
            print(f"  {name}: {summary['ghosts_per_second']} ghosts/s")

    def plot(path):
        from scenarios.plots import reliability_figure

        reliability_figure(path, result["approaches"],
                           f"Reliability on {', '.join(args.folders)}: {counts['ghosts']} ghosts, {args.collision}")

    return _finish(report, "calibrate", options.out, [(args.json, lambda path: write_json(path, result)),
                                                      (args.plot, plot)])


def _assess(args) -> int:
    """Handler of `warpfrs assess`: the risk loop over the neighbours of recorded egos, a unit of
    ``scenarios.execution`` per (recording, ego); a figure or Rerun recording of one, drawn here."""
    _check_outputs(args)
    import os

    from scenarios import assess, execution
    from scenarios.approaches import parse_approaches
    from scenarios.grids import select_grid
    from scenarios.sweep import write_json
    from warpfrs.errors import InputError

    if args.start > args.stop:
        raise InputError(f"--from: {args.start:g} s is after --to {args.stop:g} s")
    options = execution.Options.from_args(args)
    folders = tuple(os.path.abspath(folder) for folder in args.recording)
    with flags_for("ego", "approaches"):
        approaches = parse_approaches(args.approaches)
        try:
            scenes = execution.scenes(folders)
        except InputError as exc:
            raise InputError(f"--recording {exc}") from None
        chosen = assess.egos(scenes, args.ego, args.start, args.stop)
    drawn = bool(args.plot or args.rerun)
    if drawn and (len(chosen) > 1 or options.parallel or options.out is not None):
        raise InputError(f"--plot, --rerun: drawn here for one (recording, ego), not {len(chosen)}; drop --workers, "
                         f"--cluster and --out")
    carriageways = sorted({s for s, _ in chosen})
    grid = select_grid(args.grid, np.concatenate([t.velocity for s in carriageways for t in scenes[s].tracks]))
    models = _models(args, grid, options)
    units = assess.units(scenes, chosen, folders, models, args.start, args.stop, approaches, args.collision)
    report = execution.Report({})
    if drawn:
        result = assess.evaluate(*units[0].args, keep_frs=bool(args.rerun), progress=True)
        records = [assess.record(result)]
    else:
        config = {"command": "assess", "folders": folders, "from": args.start, "to": args.stop,
                  "approaches": approaches, "collision": args.collision, "grid": grid.as_dict(),
                  "predictor": models.predictor}
        report = execution.run(units, config, options, "egos")
        records = list(report.results.values())
    if len(units) == 1 and records:
        print("\n".join(assess.describe(records[0])))
        output = records[0]
    elif records:
        output = {"assessments": records, "summary": assess.totals(records)}
        print("\n".join(assess.describe_totals(output["summary"])))
    return _finish(report, "assess", options.out, [(args.json, lambda path: write_json(path, output)),
                                                   (args.plot, lambda path: assess.figure(path, result)),
                                                   (args.rerun, lambda path: assess.write_rerun(path, result))])


def _finish(report, command: str, out, writes) -> int:
    """The exit status of a run over units: its failures' (then nothing is written), else 0 after
    writing each (path, write) of `writes` whose path was given."""
    status = report.finish(command, out)
    if status:
        return status
    for path, write in writes:
        if path:
            write(path)
            print(f"wrote {path}")
    return 0
