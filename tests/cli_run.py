"""`warpfrs ARGS` run in the test's process, usage errors of the parser included."""
import contextlib
import io

from warpfrs.cli import main


def run_cli(*argv):
    """(exit status, stdout, stderr lines) of `warpfrs argv...` run in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main([str(a) for a in argv])
        except SystemExit as stop:  # argparse
            status = stop.code
    return status, out.getvalue(), err.getvalue().strip().splitlines()
