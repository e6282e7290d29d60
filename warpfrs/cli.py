"""Command line: `warpfrs propagate | data ... | predictor ... | <scenario commands>`.

Each command lives in the package it belongs to and is imported only when it runs (`COMMANDS`),
so `warpfrs propagate` never loads torch and no package imports one above it at import time.
Every handler returns an exit status. A user mistake (`InputError`, a missing file) ends the run
with status 2 and one line on stderr, never a traceback and never a partial output file.
"""
import argparse
import importlib
import sys

from warpfrs import __version__
from warpfrs.errors import InputError
from warpfrs.options import add_device, command_parser

# command -> (module whose `register(sub, command, help)` adds its parser, one-line help)
COMMANDS = {
    "propagate": ("warpfrs.cli", "one FRS from a JSON case file, written as NPZ"),
    "data": ("predictor.data.cli", "highD-format recordings and training samples"),
    "predictor": ("predictor.cli", "train and evaluate the acceleration predictor"),
    "cutin": ("scenarios.commands.events", "the paper's cut-in crash event: P_col(t) of both approaches"),
    "sweep": ("scenarios.commands.events", "the paper's 33 cut-in events: time to 20% and the mean lead"),
    "rearend": ("scenarios.commands.events", "rear-end event: the leader brakes hard (--sweep: gaps x decelerations)"),
    "traffic": ("scenarios.commands.traffic", "false alarms: the loop over every ego/neighbour pair of a recording"),
    "calibrate": ("scenarios.commands.calibrate",
                  "is P_col a probability? ghost egos on recordings: Brier, ECE, reliability"),
    "sequences": ("scenarios.commands.sequences",
                  "recorded lane changes into ghost egos: warning time against near misses alarmed, per approach"),
    "assess": ("scenarios.commands.assess",
               "the risk loop on a recording: P_col of every neighbour of one recorded ego"),
    "guard": ("scenarios.commands.guard",
              "safety systems in closed loop: crashes against false interventions (none, TTC, Markov, predicted)"),
}


def cmd_propagate(args) -> int:
    """Validate the case, pick the device, run the FRS, write the NPZ, print P_col."""
    from warpfrs.case import Case
    from warpfrs.device import resolve_device
    from warpfrs.outputs import check_output

    check_output(args.out, "-o", ".npz", inputs=[args.case])
    case = Case.load(args.case)
    device = resolve_device(args.device)
    result = case.run(device=device, kernel=args.kernel)
    result.save(args.out)
    steps = " ".join(f"{p:.4f}" for p in result.collision_step)
    print(f"collision probability {result.collision:.6f} (per step: {steps}); "
          f"outside {result.outside[-1]:.2e}; wrote {args.out}")
    return 0


def register(sub, command: str, help: str) -> None:
    """The engine's own command, `propagate`."""
    p = command_parser(sub, command, help)
    p.add_argument("case", help="case file (JSON; its keys: docs/engine.md, 'The case file')")
    p.add_argument("-o", "--out", required=True, help="output .npz")
    add_device(p)
    p.add_argument("--kernel", default="scatter", choices=("scatter", "gather"),
                   help="scatter: atomic adds (default); gather: deterministic")
    p.set_defaults(func=cmd_propagate)


class Parser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line on stderr and exit status 2,
    `warpfrs COMMAND: <message> (see warpfrs COMMAND --help)`; its subparsers are Parsers too
    (argparse makes them of the parent's class)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The parser; only the command named in `argv` is imported and fully registered."""
    argv = sys.argv[1:] if argv is None else argv
    wanted = next((a for a in argv if not a.startswith("-")), None)
    ap = Parser(prog="warpfrs", description="Prediction-based collision risk for highway "
                "driving: stochastic forward reachable sets in NVIDIA Warp.")
    ap.add_argument("--version", action="version", version=f"warpfrs {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command, (module, help) in COMMANDS.items():
        if command == wanted:
            importlib.import_module(module).register(sub, command, help)
        else:
            sub.add_parser(command, help=help.replace("%", "%%"), add_help=False)
    return ap


def main(argv=None) -> int:
    args = build_parser(argv).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (InputError, FileNotFoundError) as exc:
        print(f"warpfrs {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
