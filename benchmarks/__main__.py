"""`python -m benchmarks`: kernel timings on the paper grid, with the peers measured in the same run.

A bad option ends the run with status 2 and one line on stderr naming it, as in `warpfrs`; the
checks come before the minutes of timing.
"""
import argparse
import sys

from benchmarks.bench import run_bench
from warpfrs.errors import InputError
from warpfrs.options import add_device
from warpfrs.outputs import check_output

COUNTS = ("steps", "repeat", "vehicles")  # options that must be at least 1


def build_parser() -> argparse.ArgumentParser:
    """The runner's options; `--device` as in every `warpfrs` command."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    add_device(ap)
    ap.add_argument("--steps", type=int, default=5, help="FRS steps (default 5)")
    ap.add_argument("--repeat", type=int, default=5, help="timed repetitions, median reported (default 5)")
    ap.add_argument("--vehicles", type=int, default=64, help="vehicles in the batched row (default 64)")
    ap.add_argument("--json", help="also write the numbers to this JSON file")
    return ap


def check(args) -> None:
    """InputError naming the first option whose value cannot run."""
    for name in COUNTS:
        if getattr(args, name) < 1:
            raise InputError(f"--{name} must be at least 1, got {getattr(args, name)}")
    if args.json is not None:
        check_output(args.json, "--json")


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        check(args)
        return run_bench(args)
    except InputError as exc:
        print(f"python -m benchmarks: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
