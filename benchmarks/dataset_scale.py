"""A dataset-scale run, measured on a slice and extrapolated: simulated highD-like recordings through
`calibrate` and `assess --ego all`, on local workers (`--workers N`) and on a Dask cluster of
processes (`dask scheduler` and `dask worker`, started here on this machine), with throughput,
memory per worker and the cost per million assessments.

    python benchmarks/dataset_scale.py [--recordings 2] [--minutes 2] [--workers 2] [--device cpu]
                                       [--approaches predicted] [--data DIR] [--json OUT.json]

The slice (`warpfrs data generate --recordings R --minutes M`, or `--data DIR`) runs each command
as a user runs it, in a subprocess, once per way of running. Rates: ghosts a second for
`calibrate` (its default 300 vehicle-times x 60 ghosts), neighbour-times a second for `assess`,
both over the command's whole wall time, start-up included. Memory per worker: the largest
resident set of one process of the run (a worker; the driver for the serial run), sampled every
0.5 s. Extrapolation to highD's size (60 recordings x 17 min): `assess --ego all` scales with the
neighbour-times, so its slice's neighbour-times per recorded minute times 1,020 minutes; `calibrate`
at its default per recording (18,000 ghosts each, 60 recordings). Cost per million assessments:
the wall hours at the measured rate and the core-hours (wall hours times the processes running).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

import psutil

HIGHD = (60, 17.0)  # recordings, minutes each
PORT = 8791


def peak_memory(process: psutil.Process, stop: threading.Event, out: dict) -> None:
    """The largest resident set (MB) of `process` and its descendants, one process at a time."""
    while not stop.is_set():
        try:
            family = [process] + process.children(recursive=True)
            out["mb"] = max([out.get("mb", 0.0)] + [p.memory_info().rss / 2**20 for p in family if p.is_running()])
        except psutil.Error:
            pass
        stop.wait(0.5)


def timed(command: list, watched=None) -> dict:
    """Run `command`; its wall seconds and the peak memory of it (or of `watched`, a process whose
    family does the work)."""
    start = time.perf_counter()
    child = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    stop, memory = threading.Event(), {}
    sampler = threading.Thread(target=peak_memory, args=(watched or psutil.Process(child.pid), stop, memory))
    sampler.start()
    output, _ = child.communicate()
    stop.set()
    sampler.join()
    if child.returncode:
        raise SystemExit(f"dataset_scale: {' '.join(command)} failed:\n{output[-2000:]}")
    return {"seconds": round(time.perf_counter() - start, 2), "peak_mb": round(memory.get("mb", 0.0))}


def cluster(workers: int):
    """A local `dask scheduler` and `dask worker` of `workers` single-threaded processes, as a
    cluster's machines start them (`scenarios.execution`), returned once every worker has joined."""
    from distributed import Client

    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    address = f"tcp://127.0.0.1:{PORT}"
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--port", str(PORT),
                                  "--dashboard-address", ":0"], **quiet)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers",
                               str(workers), "--nthreads", "1", "--name", "local"], **quiet)
    with Client(address, timeout=60) as client:
        client.wait_for_workers(workers, timeout=120)
    return scheduler, worker


def recorded_minutes(folder: str) -> float:
    """Minutes recorded in the highD-format folder (the recordings' `duration` column)."""
    import csv
    import glob

    total = 0.0
    for path in glob.glob(os.path.join(folder, "*_recordingMeta.csv")):
        with open(path) as fh:
            total += sum(float(row["duration"]) for row in csv.DictReader(fh))
    return total / 60


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=2, help="simulated recordings of the slice (default 2)")
    ap.add_argument("--minutes", type=float, default=2.0, help="minutes per recording (default 2)")
    ap.add_argument("--data", help="a folder of highD-format recordings instead of simulating")
    ap.add_argument("--workers", type=int, default=2, help="local workers and cluster worker processes (default 2)")
    ap.add_argument("--device", default="cpu", help="cpu | cuda | auto (default cpu)")
    ap.add_argument("--approaches", default="predicted", help="the commands' --approaches (default predicted)")
    ap.add_argument("--json", help="write the table to OUT.json")
    args = ap.parse_args()
    wf = [sys.executable, "-m", "warpfrs.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if data is None:
            data = os.path.join(tmp, "sim")
            subprocess.run(wf + ["data", "generate", "-o", data, "--recordings", str(args.recordings), "--minutes",
                                 str(args.minutes), "--seed", "11", "--jobs", str(args.workers)], check=True,
                           capture_output=True)
        minutes = recorded_minutes(data)
        common = ["--device", args.device, "--approaches", args.approaches]
        commands = {"calibrate": wf + ["calibrate", data, *common],
                    "assess": wf + ["assess", "--recording", data, "--ego", "all", *common]}
        rows = []
        scheduler, worker = cluster(args.workers)
        try:
            for name, command in commands.items():
                for way, extra, watched in (("workers", ["--workers", str(args.workers)], None),
                                            ("cluster", ["--cluster", f"tcp://127.0.0.1:{PORT}"],
                                             psutil.Process(worker.pid))):
                    out = os.path.join(tmp, f"{name}-{way}.json")
                    row = {"command": name, "way": way, **timed(command + extra + ["--json", out], watched)}
                    with open(out) as fh:
                        summary = json.load(fh)
                    row["count"] = (summary["counts"]["ghosts"] if name == "calibrate"
                                    else summary["summary"]["neighbour_times"])
                    rows.append(row)
                    print(row, flush=True)
        finally:
            worker.terminate()
            scheduler.terminate()
    table = []
    for row in rows:
        rate = row["count"] / row["seconds"]
        volume = row["count"] / minutes * HIGHD[0] * HIGHD[1] if row["command"] == "assess" else 18_000 * HIGHD[0]
        per_million = 1e6 / rate / 3600
        table.append({**row, "per_second": round(rate, 1), "highd_volume": round(volume),
                      "highd_hours": round(volume / rate / 3600, 2), "hours_per_million": round(per_million, 3),
                      "core_hours_per_million": round(per_million * args.workers, 3)})
    print(f"\n{os.cpu_count()} cores; device {args.device}; approaches {args.approaches}; slice: {minutes:.1f} "
          f"recorded minutes ({args.data or f'{args.recordings} x {args.minutes:g} min simulated'}); "
          f"{args.workers} worker processes")
    print("| command | run on | in the slice | wall s | per s | peak MB per process | highD-sized volume | "
          "highD-sized hours | hours per million | core-hours per million |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in table:
        print(f"| {r['command']} | {r['way']} | {r['count']:,} | {r['seconds']} | {r['per_second']:,} | "
              f"{r['peak_mb']} | {r['highd_volume']:,} | {r['highd_hours']} | {r['hours_per_million']} | "
              f"{r['core_hours_per_million']} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"cores": os.cpu_count(), "device": args.device, "approaches": args.approaches,
                       "workers": args.workers,
                       "recorded_minutes": minutes, "rows": table}, fh, indent=1)


if __name__ == "__main__":
    main()
