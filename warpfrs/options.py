"""The options and parser helpers every command shares, whichever package it lives in: one
`--device` and `--collision`, a command's parser, and errors that name the flag a user typed.

Kept apart from the program (`warpfrs.cli`: the dispatcher and `propagate`) so that the
commands of `predictor` and `scenarios` import only these helpers, never the program.
"""
import argparse
import contextlib

from warpfrs.collision import MODES
from warpfrs.errors import InputError

DEVICE_HELP = "auto | cpu | cuda | cuda:N (default auto: CUDA when present)"


def command_parser(sub, command: str, help: str) -> argparse.ArgumentParser:
    """The parser of one command, with `help` as its one line in `warpfrs --help` and its description."""
    return sub.add_parser(command, help=help.replace("%", "%%"), description=help)


@contextlib.contextmanager
def flags_for(*names):
    """Inside, an InputError about a library parameter in `names` ("v_diff: must be ...") is
    re-raised naming the command-line flag that set it ("--v-diff: must be ...")."""
    try:
        yield
    except InputError as exc:
        key, sep, rest = str(exc).partition(": ")
        if sep and key in names:
            raise InputError(f"--{key.replace('_', '-')}: {rest}") from None
        raise


def add_collision(parser) -> None:
    """The `--collision` option of every command that scores P_col."""
    parser.add_argument("--collision", default="product", choices=MODES,
                        help="product: the paper's 1 - prod(1 - P_k) (default); first_hit: overlapping mass "
                             "absorbed step by step, the exact probability of a first overlap")


def add_device(parser) -> None:
    """The `--device` option every command that runs kernels or models shares."""
    parser.add_argument("--device", default="auto", help=DEVICE_HELP)
