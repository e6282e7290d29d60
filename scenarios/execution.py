"""The execution layer of the commands that loop over independent units (`calibrate`, `sequences`,
`assess`, `sweep`).

A **unit** is a module-level function of picklable arguments that returns a small JSON-able dict:
a chunk of vehicle-times of `calibrate`, a recorded lane change of `sequences`, a (recording, ego)
of `assess`, a crash event and its twins of `sweep`. `run` runs a command's units

- serially in this process (the default; nothing beyond the command's own imports is loaded),
- on all local cores (`--workers N`: a local Dask cluster of N worker processes of one thread each),
- or on a running Dask cluster (`--cluster tcp://host:8786`: `dask scheduler` and `dask worker`).

Dask is imported only when `--workers` or `--cluster` is given (why Dask and not Ray: README,
"Scale-out").

**Once per worker, not once per unit.** A unit receives the recipes of the objects it needs
(a `Recipe`, such as `Recipe("predictor.api:Predictor.load", (lc_path, a_path))`, or the risk
loop's `scenarios.risk_loop.Models`), never the objects, and gets them through `memo`: a
per-process cache keyed by the factory and its arguments, so a worker builds its engine,
predictor, approaches and recordings with its first unit and reuses them for the rest (and for
later runs on a long-lived cluster). The Warp kernel cache lives on disk (Warp's
`~/.cache/warp/<version>/`, or `$WARP_CACHE_PATH/<version>/`): local workers share it; a cluster's
workers find it where `WARP_CACHE_PATH` points (a shared folder, set in the workers' environment)
or compile once per machine. Warp builds each module in a folder of its own process and renames
it into place, so workers compiling at once do not collide. Workers read the recordings and the
checkpoints at the paths the driver names (absolute paths): on a cluster they must be the same
paths on every machine (a shared file system).

**GPUs.** With `--device auto` or `cuda` a worker process takes `cuda:i`, i its worker index
modulo the GPUs it sees: a `LocalCluster`'s workers are named 0..N-1, and `dask worker ADDRESS
--nworkers 8 --nthreads 1 --name NODE` names them NODE-0..NODE-7; a worker of another name takes
`cuda:0`, so pin such workers with `CUDA_VISIBLE_DEVICES=i dask worker ...`. An explicit `cuda:N`
is used as given on every worker.

**Nothing lost, nothing done twice.** With `--out DIR` every finished unit is written by the driver
to `DIR/<key>.json` (`warpfrs.outputs.atomic_write`), with the fingerprint of the arguments that
decide its result (not the device, the worker count or the summary's options) and of the content of
the files it reads. A run into a folder that already holds unit files needs `--resume`; it then
skips the finished units, after checking every file (a file of other arguments or inputs, copied
under another unit's name, or changed is refused in one line). A unit that raises is retried
`RETRIES` times (Dask `retries=`); a unit whose worker dies is rescheduled on another worker, at
most `RETRIES` times again (the scheduler's `allowed-failures`, set for `--workers`; a cluster's
scheduler keeps its own, 3 by default; `worker-saturation` 1.0 so that a worker holds only the unit
it runs and no innocent queued unit is blamed for its death). A unit that keeps failing is reported
by key at the end while the rest complete: the command then prints the summary of what finished,
writes no output file (a partial result is never mistaken for a whole one) and exits with status 2;
`--resume` later retries only the failed units. The serial path catches a unit's exception the same
way, without retries. The summary is computed from the unit results (the files, with `--out`), in
the units' order, so it is the same whether the run was serial, parallel, resumed or had a worker
killed (timings excepted). A progress bar counts the units. What a unit file holds and what a
resumed run accepts: `scenarios.unit_files`; how a cluster is reached (one line, within a connect
timeout, for any address that is not a Dask scheduler's): `scenarios.cluster`.
"""
import contextlib
import importlib
import os
import re
import sys
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Callable

from scenarios import unit_files
from warpfrs.errors import InputError
from warpfrs.outputs import check_parent
from warpfrs.values import integer, integer_option, max_processes

RETRIES = 2          # extra tries of a unit that raised, and worker deaths a unit may survive (--workers)
KEEP = 2             # objects `memo` keeps per factory (e.g. engines of two grids)
OUTPUT_FLAGS = ("json", "plot", "plot_twins", "rerun")  # the commands' output files (Options.outputs)
KEY = re.compile(r"[A-Za-z0-9._-]+")
_MEMO: dict = {}     # factory -> OrderedDict(args -> object), this process's


def memo(factory: Callable, *args, fresh=()):
    """`factory(*args)`, built once per process for these (hashable) arguments and the size and
    modification time of the files `fresh` names (a folder: the files in it), so that a file
    replaced in place, a recording or retrained weights, is read again (on a long-lived cluster's
    workers too); the `KEEP` most recently used per factory are kept."""
    kept = _MEMO.setdefault(factory, OrderedDict())
    key = (args, tuple(stamp(path) for path in fresh))
    if key in kept:
        kept.move_to_end(key)
        return kept[key]
    value = kept[key] = factory(*args)
    while len(kept) > KEEP:
        kept.popitem(last=False)
    return value


def stamp(path: str):
    """(size, modification time in ns) of the file `path`, of each file in the folder `path`, or
    None where there is none."""
    try:
        if os.path.isdir(path):
            return tuple(sorted((e.name, e.stat().st_size, e.stat().st_mtime_ns) for e in os.scandir(path)
                                if e.is_file()))
        info = os.stat(path)
    except OSError:
        return None
    return info.st_size, info.st_mtime_ns


def forget() -> None:
    """Drop what `memo` keeps in this process, e.g. between the workloads of a benchmark, so that one
    workload's set-up does not hold memory during the next."""
    _MEMO.clear()


@dataclass(frozen=True)
class Recipe:
    """A picklable way to build an object in any process: `factory` ("module:qualified.name"),
    called with `args`; `build` keeps it per process (`memo`) while the files it `reads` (paths,
    e.g. checkpoints) stay as they are."""

    factory: str
    args: tuple = ()
    reads: tuple = ()

    def build(self):
        module, _, name = self.factory.partition(":")
        target = importlib.import_module(module)
        for part in name.split("."):
            target = getattr(target, part)
        return memo(target, *self.args, fresh=self.reads)


def worker_index():
    """This process's Dask worker index (`index_of` its name); None outside a Dask worker."""
    distributed = sys.modules.get("distributed")
    if distributed is None:
        return None
    try:
        return index_of(distributed.get_worker().name)
    except ValueError:
        return None


def index_of(name) -> int:
    """The index of a Dask worker named `name`: an integer name (a LocalCluster's), the number after
    the last '-' (`dask worker --name NODE --nworkers K`: NODE-0 .. NODE-{K-1}), else 0."""
    if isinstance(name, int):
        return name
    numbered = re.fullmatch(r"[^/]*-(\d+)", str(name))
    return int(numbered.group(1)) if numbered else 0


def process_device(requested: str) -> str:
    """The Warp device of this process for `requested`: on a Dask worker with CUDA, auto and cuda
    take `cuda:(worker index mod GPUs)`; otherwise `warpfrs.device.resolve_device`."""
    from warpfrs.device import init_warp, resolve_device

    index = worker_index()
    if index is not None and requested in ("auto", "cuda"):
        wp = init_warp()
        if wp.is_cuda_available():
            return f"cuda:{index % wp.get_cuda_device_count()}"
    return resolve_device(requested, announce=False)


def scenes(folders: tuple):
    """The recordings of `folders` (`predictor.data.samples.load_scenes`), read once per process
    while their files stay as they are."""
    from predictor.data.samples import load_scenes

    return memo(load_scenes, tuple(folders), fresh=folders)


@dataclass(frozen=True)
class Unit:
    """`fn(*args)`, a JSON-able dict; `key` names it (its file `<key>.json`), unique in a run.
    `check(result)`, where given, raises InputError when a stored result is not one this unit
    gives (its sizes, what the driver already knows of it): a resumed run checks each file with it."""

    key: str
    fn: Callable
    args: tuple
    check: Callable = None


@dataclass(frozen=True)
class Options:
    """Where and how units run: `workers` local processes or the scheduler at `cluster` (neither:
    serially here), unit files in `out`, `resume` a run there."""

    workers: int = None
    cluster: str = None
    out: str = None
    resume: bool = False
    progress: bool = True
    outputs: tuple = ()  # (flag, path) of the command's output files, none of which may be a unit file

    @classmethod
    def from_args(cls, args, progress: bool = True) -> "Options":
        """The options of parsed command-line arguments (`add_arguments`; absent ones: serial)."""
        workers, cluster = getattr(args, "workers", None), getattr(args, "cluster", None)
        out, resume = getattr(args, "out", None), getattr(args, "resume", False)
        if workers is not None:
            workers = integer(workers, "--workers")
            if workers > max_processes():
                raise InputError(f"--workers: at most {max_processes()} (4 per core), got {workers}")
        if resume and out is None:
            raise InputError("--resume: needs --out DIR (the folder of the run to resume)")
        if out is not None and os.path.exists(out) and not os.path.isdir(out):
            raise InputError(f"--out {out}: exists and is not a folder")
        if out is not None:
            check_parent(out, "--out")
        outputs = tuple((f"--{name.replace('_', '-')}", getattr(args, name)) for name in OUTPUT_FLAGS
                        if getattr(args, name, None) is not None)
        return cls(workers, cluster, out, bool(resume), progress, outputs)

    @property
    def parallel(self) -> bool:
        return self.workers is not None or self.cluster is not None


def add_arguments(parser) -> None:
    """`--workers`, `--cluster`, `--out`, `--resume` (the module docstring)."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=integer_option(1, max_processes()), metavar="N",
                       help="run the units on a local Dask cluster of N single-threaded worker processes, at "
                            "most 4 per core and no more than there are units (default: serially in this process)")
    where.add_argument("--cluster", metavar="ADDRESS",
                       help="run the units on the Dask scheduler at ADDRESS, e.g. tcp://host:8786")
    parser.add_argument("--out", metavar="DIR", help="write one result file per unit into DIR (created if missing)")
    parser.add_argument("--resume", action="store_true",
                        help="with --out: keep the units finished in DIR and run only the others")


@dataclass
class Report:
    """What a run left: `results` (key -> result, every finished unit in the units' order), the keys
    `ran` now, `reused` from --out, `failed` (key -> one-line reason)."""

    results: dict
    ran: list = field(default_factory=list)
    reused: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)

    def finish(self, command: str, out: str = None) -> int:
        """Print the failures on stderr (grouped by reason); the exit status, 2 if any unit failed."""
        if not self.failed:
            return 0
        total = len(self.results) + len(self.failed)
        by_reason = {}
        for key, reason in self.failed.items():
            by_reason.setdefault(reason, []).append(key)
        print(f"warpfrs {command}: {len(self.failed)} of {total} units failed; the summary covers the "
              f"{len(self.results)} that finished, and no output file (--json, --plot) was written", file=sys.stderr)
        for reason, keys in by_reason.items():
            print(f"  {', '.join(keys)}: {reason}", file=sys.stderr)
        if out is not None:
            print(f"  run the same command with --resume to retry them (the others are kept in {out})", file=sys.stderr)
        return 2


def run(units: list, config: dict, options: Options, desc: str = "units", client=None, inputs=()) -> Report:
    """Run the `units` (those not finished in `options.out` when resuming) where `options` says, or
    on the Dask `client` given (`connect`; for several runs on one cluster);
    `config` the arguments their results depend on and `inputs` the files they read (recordings,
    checkpoints): their `unit_files.fingerprint` is in each unit file."""
    keys = [u.key for u in units]
    bad = [k for k in keys if not KEY.fullmatch(k)]
    if bad or len(set(keys)) != len(keys):
        raise InputError(f"units: keys must be unique names of letters, digits, '.', '_' and '-', got {bad or keys}")
    if options.out is not None:
        unit_files.check_outputs(options.out, keys, options.outputs)
    stamp = unit_files.fingerprint(config, inputs)
    done = unit_files.finished(units, stamp, options.out, options.resume)
    report = Report({}, reused=list(done))
    pending = [u for u in units if u.key not in done]
    if options.out is not None:
        os.makedirs(options.out, exist_ok=True)
        print(f"warpfrs: {len(pending)} of {len(units)} units to run, {len(done)} finished in {options.out}",
              file=sys.stderr)
    from tqdm import tqdm

    results = dict(done)
    parallel = client is None and options.parallel and pending
    if parallel and options.workers is not None:  # no idle worker processes
        options = replace(options, workers=min(options.workers, len(pending)))
    opened = connect(options) if parallel else contextlib.nullcontext(client)
    with opened as client, \
            tqdm(total=len(units), initial=len(done), desc=desc, unit="unit", disable=not options.progress) as bar:
        for unit, outcome in _outcomes(pending, client):
            if isinstance(outcome, BaseException):
                report.failed[unit.key] = _reason(outcome)
            else:
                results[unit.key] = outcome
                report.ran.append(unit.key)
                if options.out is not None:
                    unit_files.write(options.out, unit.key, stamp, outcome)
            bar.update(1)
    report.results = {k: results[k] for k in keys if k in results}
    return report


def _reason(exc: BaseException) -> str:
    """One line on why a unit failed."""
    if type(exc).__name__ == "KilledWorker":
        return f"its worker process died {exc.allowed_failures + 1} times while running it"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0][:300] if text else ''}".rstrip(": ")


def _outcomes(pending: list, client):
    """(unit, result or the exception it ended with) of every pending unit, as they finish: on the
    Dask `client`'s workers, or serially here without one."""
    if client is None:
        for unit in pending:
            try:
                outcome = unit.fn(*unit.args)
            except Exception as exc:   # reported by key at the end, like a unit that failed on a worker
                outcome = exc
            yield unit, outcome
        return
    from distributed import as_completed

    futures = {client.submit(unit.fn, *unit.args, key=f"{unit.key}-{os.urandom(4).hex()}", retries=RETRIES,
                             pure=False): unit for unit in pending}
    for future in as_completed(futures, loop=client.loop):
        yield futures[future], future.exception() if future.status == "error" else future.result()


def connect(options: Options):
    """A Dask client (a context manager) of a fresh local cluster (`--workers`) or of the scheduler
    at `--cluster` (`scenarios.cluster.connect`)."""
    from scenarios.cluster import connect as dask_client

    return dask_client(options.workers, options.cluster, RETRIES)
