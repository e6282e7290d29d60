"""`warpfrs traffic`: false alarms over the ego/neighbour pairs of a recording (or a fresh simulation)."""
import os
import tempfile

import numpy as np

from predictor.data.samples import load_scenes
from scenarios.alarm import RULE
from scenarios.commands.common import add_common_args, check_outputs, loop
from scenarios.sweep import write_json
from scenarios.traffic_risk import pairs_of, run_pairs
from warpfrs.errors import InputError
from warpfrs.options import command_parser
from warpfrs.values import integer_option, seed_option


def register(sub, command: str, help: str) -> None:
    t = command_parser(sub, command, help)
    add_common_args(t, outputs=("json",))
    source = t.add_mutually_exclusive_group(required=True)
    source.add_argument("--recording", help="folder of highD-format recordings (generated or real)")
    source.add_argument("--generate", action="store_true", help="simulate a short recording with highway-env")
    t.add_argument("--minutes", type=float, default=1.0, help="minutes to simulate with --generate (default 1)")
    t.add_argument("--seed", type=seed_option(), default=0, help="random seed of --generate (default 0)")
    t.add_argument("--every", type=float, default=1.0, help="seconds between assessed times (default 1)")
    t.add_argument("--max-pairs", type=integer_option(1, 100_000), default=200,
                   help="assessments drawn at most (default 200)")
    t.add_argument("--markov-init", choices=("zero", "measured"), default="zero",
                   help="Markov baseline's initial input (default zero)")
    t.set_defaults(func=run)


def run(args) -> int:
    """The pairs of a recording folder (or a fresh simulation, highway-env imported only then)."""
    check_outputs(args)
    if args.every <= 0:
        raise InputError(f"--every must be positive, got {args.every}")
    if args.generate:
        from predictor.data.simulation.generate import check_request

        check_request(args.minutes, args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.recording
        if args.generate:
            from predictor.data.simulation.generate import generate

            folder = os.path.join(tmp, "recording")
            generate(folder, 1, args.minutes, args.seed)
        elif not os.path.isdir(folder):
            raise InputError(f"--recording {folder}: no such folder")
        scenes = load_scenes([folder])
    risk = loop(args, (args.markov_init,), keep_frs=False)
    pairs = pairs_of(scenes, args.every)
    if not pairs:
        raise InputError("no ego/neighbour pairs with 2 s of history and future in the recording")
    rng = np.random.default_rng(args.seed)
    if len(pairs) > args.max_pairs:
        pairs = [pairs[i] for i in np.sort(rng.choice(len(pairs), args.max_pairs, replace=False))]
    summary = run_pairs(risk, scenes, pairs)
    _print_summary(summary)
    if args.json:
        write_json(args.json, summary)
        print(f"wrote {args.json}")
    return 0


def _print_summary(summary: dict) -> None:
    print(f"{summary['pairs']} pairs ({summary['conflicts']} conflicts, {summary['skipped_off_grid']} skipped: "
          f"speed off the grid)")
    for name, share in summary["false_alarm_share"].items():
        text = "n/a" if share is None else f"{100 * share:.1f}%"
        print(f"  {name:<16} false alarms ({RULE}, no overlap within 2 s): {text}")
