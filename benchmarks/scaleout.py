"""Scale-out of the commands that loop over units (`scenarios.execution`): units per second of
`calibrate` (predicted; Markov) and `assess` serially and on 1 and 2 local workers.

    python benchmarks/scaleout.py [--recording DIR] [--workers 1 2] [--repeat 2] [--device cpu]
                                  [--json OUT.json]

Without `--recording` it simulates a 2-minute recording (`warpfrs data generate --minutes 2
--seed 0`) into a temporary folder. Each workload's units are built once, as the command builds
them. Per configuration a warm-up pass runs one unit per worker (each worker process builds its
engine, predictor and approaches and loads its kernels, as with its first unit of a run); then
timed passes run all units through `scenarios.execution.run` on the same workers, the
configurations one after another, `--repeat` times each, the fastest kept. Reported: units / wall
seconds, and the CPU seconds this process and the workers spent per unit (what the units cost
whatever else runs on the machine) and per wall second (the cores they got). "serial" runs the units in this
process; "N workers" on a local cluster set up as `--workers N` sets it up (N single-threaded
worker processes). The cold start of a `--workers N` run (cluster, imports, set-up) is timed
apart. The machine's load average is printed before and after: other processes on the machine
slow the passes they overlap, which the cores-busy figure shows.
"""
import argparse
import contextlib
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

from predictor.api import DEFAULT_A, DEFAULT_LC
from scenarios import assess_units, calibration, execution, neighbours
from scenarios.risk_loop import Models
from warpfrs import Grid

GHOSTS = 20
WINDOW = (30.0, 31.0)     # s of the recording: the assessment times of `assess`


def workloads(folder: str, models, egos: int) -> list:
    """(name, command, units) of each workload."""
    folders = (os.path.abspath(folder),)
    scenes = execution.scenes(folders)
    chosen = neighbours.egos(scenes, ["all"], *WINDOW)[:egos]
    ids = " ".join(f"{scenes[s].recording.id}:{scenes[s].tracks[k].id}" for s, k in chosen)
    common = f"--grid moving --device {models.device}"
    return [
        ("calibrate, predicted",
         f"warpfrs calibrate {folder} --samples 128 --ghosts {GHOSTS} --approaches predicted {common}",
         calibration.units(folders, models, 128, GHOSTS, approaches=("predicted",))),
        ("calibrate, markov",
         f"warpfrs calibrate {folder} --samples 64 --ghosts {GHOSTS} --approaches markov {common}",
         calibration.units(folders, models, 64, GHOSTS, approaches=("markov",))),
        ("assess, predicted + markov",
         f"warpfrs assess --recording {folder} --ego {ids} --from {WINDOW[0]:g} --to {WINDOW[1]:g} {common}",
         assess_units.units(scenes, chosen, folders, models, *WINDOW, ("predicted", "markov"), "product")),
    ]


def timed(units: list, options: execution.Options, client=None) -> tuple:
    """(wall seconds, CPU seconds of this process and the workers) of a run of all `units`."""
    cpu = [time.process_time()] + ([] if client is None else list(client.run(time.process_time).values()))
    start = time.perf_counter()
    report = execution.run(units, {}, options, client=client)
    seconds = time.perf_counter() - start
    after = [time.process_time()] + ([] if client is None else list(client.run(time.process_time).values()))
    assert not report.failed, report.failed
    return seconds, sum(after) - sum(cpu)


def cold_start(workers: int, units: list) -> float:
    """Seconds of a `--workers` run of one unit per worker, from nothing to its results."""
    start = time.perf_counter()
    execution.run(units[:workers], {}, execution.Options(workers=workers, progress=False))
    return time.perf_counter() - start


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            return next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or "unknown CPU"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recording", help="folder of highD-format recordings (default: simulate 2 minutes)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts (default 1 2)")
    ap.add_argument("--device", default="cpu", help="cpu | cuda | auto (default cpu)")
    ap.add_argument("--egos", type=int, default=16, help="egos of the assess workload (default 16)")
    ap.add_argument("--repeat", type=int, default=2, help="timed passes per configuration, in turn (default 2)")
    ap.add_argument("--json", help="write the table to OUT.json")
    args = ap.parse_args()
    models = Models(args.device, execution.Recipe("predictor.api:Predictor.load", (str(DEFAULT_LC), str(DEFAULT_A))),
                    Grid.moving())
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.recording
        if folder is None:
            folder = os.path.join(tmp, "sim")
            subprocess.run([sys.executable, "-m", "warpfrs.cli", "data", "generate", "-o", folder, "--minutes", "2",
                            "--seed", "0"], check=True, capture_output=True)
        load = os.getloadavg()
        started = datetime.datetime.now().astimezone()
        rows = run_all(workloads(folder, models, args.egos), args.workers, args.repeat)
        end_load = os.getloadavg()
    print(f"\n{platform.node()}: {os.cpu_count()} cores, {cpu_name()}; {started:%Y-%m-%d %H:%M %Z}")
    print(f"load average (1, 5, 15 min) before {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, "
          f"after {end_load[0]:.2f} {end_load[1]:.2f} {end_load[2]:.2f}")
    print(f"data: {args.recording or 'warpfrs data generate --minutes 2 --seed 0'}; device {args.device}; "
          "the moving grid (the default)\n")
    heads = ["serial"] + [f"{n} worker{'s' * (n > 1)}" for n in args.workers]
    print("| workload | units | " + " | ".join(f"{h}: units/s (CPU s per unit, cores busy)" for h in heads)
          + f" | {args.workers[-1]} vs {args.workers[0]} | cold start of --workers {args.workers[-1]} (s) |")
    print("| --- | ---: | " + " | ".join("---:" for _ in heads) + " | ---: | ---: |")
    for row in rows:
        rates = [row["units"] / row["seconds"][h] for h in heads]
        cpu = [row["cpu_seconds"][h] for h in heads]
        cells = [f"{r:.3f} ({c / row['units']:.2f}, {c / row['seconds'][h]:.2f})" for r, c, h in zip(rates, cpu, heads)]
        print(f"| {row['name']} | {row['units']} | " + " | ".join(cells)
              + f" | {rates[-1] / rates[1]:.2f}x | {row['cold']:.1f} |")
    print("\ncommands (each with --workers N for the parallel columns):")
    for row in rows:
        print(f"  {row['command']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": platform.node(), "cpu": cpu_name(), "cores": os.cpu_count(),
                       "date": started.isoformat(), "load_before": load, "load_after": end_load,
                       "device": args.device, "rows": rows}, fh, indent=1)


def run_all(loads: list, workers: list, repeat: int) -> list:
    """Each workload serially and on each worker count in turn, `repeat` timed passes per
    configuration (the fastest kept), each configuration warmed up first; the cold start on the
    largest count. A workload's clusters close before the next one starts and this process forgets
    its set-ups, so that only one workload's engines hold memory at a time."""
    rows = []
    for name, command, units in loads:
        row = {"name": name, "command": command, "units": len(units), "seconds": {}, "cpu_seconds": {}}
        execution.forget()
        for n in [None, *workers]:
            head = "serial" if n is None else f"{n} worker{'s' * (n > 1)}"
            options = execution.Options(progress=False) if n is None else execution.Options(workers=n, progress=False)
            with contextlib.ExitStack() as stack:
                client = None if n is None else stack.enter_context(execution.connect(options))
                execution.run(units[:1 if n is None else n], {}, options, client=client)  # one unit per worker
                for _ in range(repeat):
                    seconds, cpu = timed(units, options, client)
                    if seconds < row["seconds"].get(head, np.inf):
                        row["seconds"][head], row["cpu_seconds"][head] = seconds, cpu
        execution.forget()
        row["cold"] = cold_start(workers[-1], units)
        rows.append(row)
    return rows


if __name__ == "__main__":
    main()
