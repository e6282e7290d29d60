"""What the scenario commands share: the risk options, the output flags, the model recipes of a run."""
import json
import os

from scenarios import execution
from scenarios.approaches import MARKOV_STARTS
from scenarios.risk_loop import Models, RiskLoop
from warpfrs.device import resolve_device
from warpfrs.errors import InputError
from warpfrs.options import add_collision, add_device
from warpfrs.outputs import check_output

CONFIDENCE = "off"  # --confidence's default: the better calibrated on held-out data (docs/confidence.md)
OUTPUTS = {"json": (".json", "write the results to OUT.json"), "plot": (".png", "write the figure to OUT.png"),
           "rerun": (".rrd", "write a Rerun recording OUT.rrd (open with `rerun OUT.rrd`)")}


def add_common_args(p, outputs=tuple(OUTPUTS), confidence: str = CONFIDENCE) -> None:
    """--device, --collision, the output flags `outputs` (keys of OUTPUTS), the predictor's checkpoints,
    --confidence (default `confidence`)."""
    add_device(p)
    add_collision(p)
    for flag in outputs:
        p.add_argument(f"--{flag}", help=OUTPUTS[flag][1])
    p.add_argument("--lc-lstm", help="LC-LSTM checkpoint (default: the shipped weights)")
    p.add_argument("--a-lstm", help="A-LSTM checkpoint (default: the shipped weights)")
    p.add_argument("--confidence", default=confidence, metavar="on|off|FILE.json",
                   help="weight the predicted mixtures by each vehicle's belief over the predictor's spread, "
                        "updated from its observed motion; FILE.json: other settings (scales, prior, memory, "
                        f"weight) (docs/confidence.md; default {confidence})")


def confidence(args):
    """The `predictor.confidence.Settings` of --confidence (on: the shipped ones, FILE.json: its
    keys), None when off; InputError naming the option for a bad value or file."""
    from predictor.confidence import Settings

    value = args.confidence
    if value in ("on", "off"):
        return Settings() if value == "on" else None
    try:
        with open(value) as f:
            keys = json.load(f)
        return Settings(**keys)
    except (OSError, ValueError) as exc:
        raise InputError(f"--confidence {value}: expected on, off or a JSON file of settings ({exc})") from None
    except TypeError:
        raise InputError(f"--confidence {value}: expected keys scales, prior, memory, weight") from None


def add_recording_grid(p) -> None:
    """--grid of a command on recordings: auto picks by the recorded speeds."""
    p.add_argument("--grid", default="auto",
                   help="auto | moving | moving-wide | braking | paper | wide | FILE.json (default auto: moving, or "
                        "moving-wide when the speeds leave its 20..40 m/s)")


def add_approaches(p) -> None:
    """--approaches of a command on recordings."""
    p.add_argument("--approaches", default="predicted,markov",
                   help="comma-separated: predicted, markov, markov_measured (default predicted,markov)")


def check_outputs(args) -> None:
    """Every output is checked before the work starts (`warpfrs.outputs.check_output`)."""
    for flag, (suffix, _) in OUTPUTS.items():
        if getattr(args, flag, None) is not None:
            check_output(getattr(args, flag), f"--{flag}", suffix)


def models(args, grid, options: execution.Options, inputs=None, constraints=None) -> Models:
    """The recipes of the engine on ``grid``, ``inputs`` and ``constraints`` (None: the paper's) and the predictor
    (``scenarios.risk_loop.Models``) of a command run in units. The device is checked, and auto
    announced, here; on a cluster each worker resolves it (``execution.process_device``), and the
    parallel workers get it as asked."""
    from predictor.api import DEFAULT_A, DEFAULT_LC

    checkpoints = []
    for flag, path in (("--lc-lstm", args.lc_lstm or DEFAULT_LC), ("--a-lstm", args.a_lstm or DEFAULT_A)):
        if not os.path.isfile(path):
            raise InputError(f"{flag} {path}: no such file")
        checkpoints.append(os.path.abspath(path))
    device = args.device if options.cluster is not None else resolve_device(args.device)
    recipes = Models(args.device if options.parallel else device,
                     execution.Recipe("predictor.api:Predictor.load", tuple(checkpoints), tuple(checkpoints)),
                     grid, inputs, constraints)
    recipes.load_predictor()  # checked once, here: a unit would fail on it, and be retried on every worker
    return recipes


def run_inputs(folders, recipes: Models) -> list:
    """The files the units of a run read (their content is in the run's fingerprint,
    ``scenarios.unit_files``): the recordings' CSV files in ``folders`` and the predictor's checkpoints."""
    from predictor.data.highd import recording_numbers
    from predictor.data.highd_format import file_names

    recordings = [os.path.join(folder, name) for folder in folders for number in recording_numbers(folder)
                  for name in file_names(number)]
    return recordings + list(recipes.predictor.reads)


def loop(args, markov_inits, keep_frs, stop_above=False, grid=None, progress=False) -> RiskLoop:
    """The risk loop of a command: device, engine and predictor picked once; markov_inits: the
    Markov baselines' starts ("zero", "measured")."""
    beliefs = confidence(args)
    recipes = models(args, grid, execution.Options())
    return RiskLoop(recipes.engine(), recipes.load_predictor(), ["predicted", *markov_names(markov_inits)],
                    collision=args.collision, keep_frs=keep_frs, stop_above=stop_above, progress=progress,
                    confidence=beliefs)


def markov_names(markov_inits) -> tuple:
    """The Markov approaches ("markov", "markov_measured") of the starts ``markov_inits``."""
    return tuple(name for name, start in MARKOV_STARTS.items() if start in markov_inits)


def write_rerun(path: str, runs, grid) -> None:
    """The Rerun recording of the (event, LoopResult) pairs ``runs`` on ``grid``."""
    from scenarios.rerun_log import write_recording

    write_recording(path, runs, grid)


def finish(report: execution.Report, command: str, out, writes) -> int:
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
