"""`warpfrs calibrate`: ghost egos on recordings, forecast scores per approach."""
import os
import time

import numpy as np

from scenarios import calibration, execution, scores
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
from scenarios.plots import reliability_figure
from scenarios.sweep import write_json
from warpfrs.errors import InputError
from warpfrs.options import command_parser, flags_for
from warpfrs.values import integer_option, seed_option

MAX_SAMPLES = 100_000      # vehicle-times of one run
MAX_GHOSTS = 10_000        # ghosts per vehicle-time
MAX_TOTAL = 5_000_000      # vehicle-times x ghosts: the ghosts' plans take 80 bytes each (400 MB)
MAX_DRAWS = 100_000        # bootstrap draws (percentile intervals settle long before)


def register(sub, command: str, help: str) -> None:
    c = command_parser(sub, command, help)
    c.add_argument("folders", nargs="+", metavar="DIR", help="folders of highD-format recordings")
    c.add_argument("--samples", type=integer_option(1, MAX_SAMPLES), default=300,
                   help="vehicle-times drawn (default 300)")
    c.add_argument("--ghosts", type=integer_option(1, MAX_GHOSTS), default=60,
                   help="ghost egos per vehicle-time (default 60)")
    c.add_argument("--seed", type=seed_option(), default=0, help="seed of every draw (default 0)")
    c.add_argument("--lane-change-share", type=float, default=0.4,
                   help="share of vehicle-times within 2 s before a lane change (default 0.4)")
    add_approaches(c)
    add_recording_grid(c)
    c.add_argument("--draws", type=integer_option(1, MAX_DRAWS), default=1000,
                   help="bootstrap draws for the 95%% intervals (default 1000)")
    add_common_args(c, outputs=("json", "plot"))
    add_execution_args(c)
    c.set_defaults(func=run)


def run(args) -> int:
    """Ghost egos on recordings, scores per approach; a unit of ``scenarios.execution`` per chunk of
    vehicle-times."""
    check_outputs(args)
    options = execution.Options.from_args(args)
    folders = tuple(os.path.abspath(folder) for folder in args.folders)
    samples, ghosts, draws = args.samples, args.ghosts, args.draws  # checked as they were parsed
    with flags_for("samples", "ghosts", "approaches", "lane_change_share"):
        if samples * ghosts > MAX_TOTAL:
            raise InputError(f"samples, ghosts: at most {MAX_TOTAL:,} ghosts in one run, got {samples:,} x {ghosts:,} "
                             f"(run the recordings in parts)")
        approaches = parse_approaches(args.approaches)
        scenes = execution.scenes(folders)
        grid = select_grid(args.grid, np.concatenate([t.velocity for s in scenes for t in s.tracks]))
        beliefs = confidence(args)
        recipes = models(args, grid, options)
        units = calibration.units(folders, recipes, samples, ghosts, args.seed, args.lane_change_share, approaches,
                                  args.collision, beliefs)
    settings = calibration.settings(samples, ghosts, args.seed, args.lane_change_share, args.collision, grid,
                                    recipes.device, beliefs)
    config = {"command": "calibrate", "folders": folders, **{k: v for k, v in settings.items() if k != "device"},
              "approaches": approaches, "predictor": recipes.predictor, "chunk": calibration.CHUNK}
    start = time.perf_counter()
    report = execution.run(units, config, options, "vehicle-time chunks", inputs=run_inputs(folders, recipes))
    result = None
    if report.results:
        result = calibration.summarize(list(report.results.values()), settings, approaches, draws,
                                       time.perf_counter() - start)
        _print_result(result, ghosts, args.collision)

    def plot(path):
        reliability_figure(path, result["approaches"], f"Reliability on {', '.join(args.folders)}: "
                                                       f"{result['counts']['ghosts']} ghosts, {args.collision}")

    return finish(report, "calibrate", options.out, [(args.json, lambda path: write_json(path, result)),
                                                     (args.plot, plot)])


def _print_result(result: dict, ghosts: int, collision: str) -> None:
    counts = result["counts"]
    print(f"calibration: {result['config']['samples']} vehicle-times x {ghosts} ghosts = {counts['ghosts']} "
          f"({counts['collisions']} collisions), {collision} rule, {result['seconds']:.0f} s")
    print(scores.format_summary(result["approaches"]))
    for name, summary in result["approaches"].items():
        print(f"  {name}: {summary['ghosts_per_second']} ghosts/s")
