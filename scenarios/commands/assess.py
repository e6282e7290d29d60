"""`warpfrs assess`: the risk loop over the neighbours of recorded egos."""
import os

import numpy as np

from scenarios import assess_record, assess_text, assess_units, execution, neighbours
from scenarios.approaches import parse_approaches
from scenarios.commands.common import (
    add_approaches,
    add_common_args,
    add_recording_grid,
    check_outputs,
    confidence,
    finish,
    models,
    run_inputs,
)
from scenarios.execution import add_arguments as add_execution_args
from scenarios.grids import select_grid
from scenarios.plots import assess_figure
from scenarios.sweep import write_json
from warpfrs.errors import InputError
from warpfrs.options import command_parser, flags_for


def register(sub, command: str, help: str) -> None:
    a = command_parser(sub, command, help)
    a.epilog = ("Every 0.2 s while the ego is observed with 2 s of recorded future, each neighbour in reach "
                f"(another vehicle of its carriageway whose centre is within {neighbours.REACH_X:g} m of the ego's "
                "along the road, at most one lane aside, with 2 s of recorded history) gets its FRS and P_col against "
                "the ego's recorded future at t + 0.4 .. t + 2.0 s, per approach. A neighbour whose speed is "
                "off the grid is skipped and counted. No neighbour in reach is not an error: the run says so "
                "in one line and writes empty results.")
    a.add_argument("--recording", required=True, nargs="+", metavar="DIR",
                   help="folders of highD-format recordings (recording ids unique across them)")
    a.add_argument("--ego", required=True, nargs="+", metavar="ID",
                   help="the egos' vehicle ids, each REC:ID (recording id, vehicle id) when several recordings "
                        "have that id; or all: every vehicle with an assessment time. A unit holds up to "
                        f"{assess_units.EGOS_PER_UNIT} egos of one carriageway, which share their neighbours' "
                        "predictions and FRS; --plot and --rerun need a single ego")
    a.add_argument("--from", dest="start", type=float, default=-np.inf, metavar="T",
                   help="first assessment time, s of the recording (frame / frame rate; default: the first)")
    a.add_argument("--to", dest="stop", type=float, default=np.inf, metavar="T",
                   help="last assessment time, s of the recording (default: the last)")
    add_approaches(a)
    add_recording_grid(a)
    add_common_args(a)
    add_execution_args(a)
    a.set_defaults(func=run)


def run(args) -> int:
    """The risk loop over the neighbours of recorded egos, in units of ``scenarios.execution``
    (``assess_units``); a figure or Rerun recording of one ego, drawn here."""
    check_outputs(args)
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
        chosen = neighbours.egos(scenes, args.ego, args.start, args.stop)
    drawn = bool(args.plot or args.rerun)
    if drawn and (len(chosen) > 1 or options.parallel or options.out is not None):
        raise InputError(f"--plot, --rerun: drawn here for one (recording, ego), not {len(chosen)}; drop --workers, "
                         f"--cluster and --out")
    carriageways = sorted({s for s, _ in chosen})
    grid = select_grid(args.grid, np.concatenate([t.velocity for s in carriageways for t in scenes[s].tracks]))
    beliefs = confidence(args)
    recipes = models(args, grid, options)
    units = assess_units.units(scenes, chosen, folders, recipes, args.start, args.stop, approaches, args.collision,
                               beliefs)
    report = execution.Report({})
    result = None
    if drawn:
        result = assess_units.evaluate(*units[0].args, keep_frs=bool(args.rerun), progress=True)[0]
        records = [assess_record.record(result)]
    else:
        config = {"command": "assess", "folders": folders, "from": args.start, "to": args.stop,
                  "approaches": approaches, "collision": args.collision, "grid": grid.as_dict(),
                  "predictor": recipes.predictor, "confidence": beliefs and beliefs.as_dict()}
        report = execution.run(units, config, options, "egos", inputs=run_inputs(folders, recipes))
        records = [r for result in report.results.values() for r in result["egos"]]
    output = _print_output(records, single=len(chosen) == 1)

    def recording(path):
        from scenarios.rerun_assess import write_assessment

        write_assessment(path, result)

    return finish(report, "assess", options.out, [(args.json, lambda path: write_json(path, output)),
                                                  (args.plot, lambda path: assess_figure(path, result)),
                                                  (args.rerun, recording)])


def _print_output(records: list, single: bool):
    """Print the summary of the finished records; the JSON output (None without records)."""
    if not records:
        return None
    if single:
        print("\n".join(assess_text.describe(records[0])))
        return records[0]
    output = {"assessments": records, "summary": assess_record.totals(records)}
    print("\n".join(assess_text.describe_totals(output["summary"])))
    return output
