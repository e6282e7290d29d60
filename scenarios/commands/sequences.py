"""`warpfrs sequences`: recorded lane changes into ghost egos, warning time against near misses alarmed."""
import os
import time

import numpy as np

from scenarios import execution, sequences
from scenarios.approaches import parse_approaches
from scenarios.commands.common import (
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
from scenarios.plots import twins_figure
from scenarios.sweep import write_json
from warpfrs.options import command_parser, flags_for
from warpfrs.values import integer_option, seed_option

MAX_CHANGES = 100_000   # lane changes of one run
MAX_GHOSTS = 1_000      # collision and near-miss ghosts each per lane change


def register(sub, command: str, help: str) -> None:
    c = command_parser(sub, command, help)
    c.epilog = (f"Per recorded lane change, ghost egos on constant-velocity plans in the target lane that the "
                f"changer's recorded box overlaps (collision ghosts) or passes {sequences.CLEARANCE[0]:g}-"
                f"{sequences.CLEARANCE[1]:g} m apart (near misses), each assessed every 0.2 s in the "
                f"{sequences.LEAD:g} s before its first overlap or closest approach. Warning time: the first "
                "overlap minus the first alarm; a near miss with an alarm is a false alarm (docs/real-traffic.md).")
    c.add_argument("folders", nargs="+", metavar="DIR", help="folders of highD-format recordings")
    c.add_argument("--lane-changes", type=integer_option(1, MAX_CHANGES), default=None, metavar="N",
                   help="lane changes drawn at random (default: every one)")
    c.add_argument("--ghosts", type=integer_option(1, MAX_GHOSTS), default=10,
                   help="collision and near-miss ghosts each per lane change (default 10)")
    c.add_argument("--seed", type=seed_option(), default=0, help="seed of every draw (default 0)")
    c.add_argument("--approaches", default=",".join(sequences.SEQUENCE_APPROACHES),
                   help=f"comma-separated: {', '.join(sequences.SEQUENCE_APPROACHES)} (default all; "
                        f"{sequences.CONFIDENT}: the predicted approach with the --confidence settings)")
    add_recording_grid(c)
    add_common_args(c, outputs=("json", "plot"), confidence="on")
    add_execution_args(c)
    c.set_defaults(func=run)


def run(args) -> int:
    """Lane-change sequences with ghost egos; a unit of ``scenarios.execution`` per lane change."""
    check_outputs(args)
    options = execution.Options.from_args(args)
    folders = tuple(os.path.abspath(folder) for folder in args.folders)
    count, ghosts = args.lane_changes, args.ghosts  # checked as they were parsed
    with flags_for("lane_changes", "ghosts", "approaches", "confidence"):
        approaches = parse_approaches(args.approaches, sequences.SEQUENCE_APPROACHES)
        scenes = execution.scenes(folders)
        grid = select_grid(args.grid, np.concatenate([t.velocity for s in scenes for t in s.tracks]))
        beliefs = confidence(args)
        recipes = models(args, grid, options)
        units, drawn = sequences.units(folders, recipes, count, ghosts, args.seed, approaches, args.collision,
                                       beliefs)
    settings = sequences.settings(count, ghosts, args.seed, args.collision, grid, beliefs)
    config = {"command": "sequences", "folders": folders, **settings, "approaches": approaches,
              "predictor": recipes.predictor}
    start = time.perf_counter()
    report = execution.run(units, config, options, "lane changes", inputs=run_inputs(folders, recipes))
    result = None
    if report.results:
        result = sequences.summarize(list(report.results.values()), settings, drawn, time.perf_counter() - start)
        print(sequences.format_record(result))

    def plot(path):
        counts = result["counts"]
        twins_figure(path, result, f"{counts['lane_changes']} lane changes of {', '.join(args.folders)}",
                     crashes="collision ghosts", twins="near-miss ghosts")

    return finish(report, "sequences", options.out, [(args.json, lambda path: write_json(path, result)),
                                                     (args.plot, plot)])
