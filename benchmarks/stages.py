"""Where a whole command's time goes: a `warpfrs` command run in this process with its stages timed.

    python benchmarks/stages.py [--json OUT.json] -- COMMAND ARGS...
    e.g. python benchmarks/stages.py -- assess --recording data/ngsim-us101/test --ego all --device cuda

Each stage is a set of the project's functions, wrapped for the run; time is charged to the
innermost stage running (the predictor inside a confidence warm-up counts as the predictor), and
the units' time outside every stage is "other in units" (the loops, staging in Python, outcomes,
records). Reported, in s: `start-up` (process start to the first unit: interpreter, imports, the
command's parsing and reading), `set-up` (what the units build once per process through
`execution.memo`: recordings, predictor, engine, real-time buffers; kernels load on first use, so
their loading counts where they are first launched), the stages, and `after units` (summary,
files). On CUDA the GPU's utilisation is sampled every 100 ms with `nvidia-smi` while the units
run: `gpu_busy` is the mean share of samples in which a kernel ran (the card's own measure). The
numbers add a wrapper's cost per call (about a microsecond); the command's own output is printed
as usual.
"""
import argparse
import json
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script: the checkout's packages

# stage -> (module, attribute path) of the functions charged to it
STAGES = {
    "features": [("predictor.data.samples", "features_many"), ("predictor.data.samples", "sample_arrays"),
                 ("scenarios.risk_loop", "features")],
    "predictor": [("predictor.api", "Predictor.predict")],
    "confidence tracker": [("predictor.confidence", "Tracker.step"), ("scenarios.beliefs", "warm_up")],
    "predicted FRS": [("scenarios.approaches", "Approaches._predicted")],
    "Markov FRS": [("scenarios.approaches", "Approaches._markov")],
    "set-up": [("scenarios.execution", "memo")],
}


class Clock:
    """Exclusive time per stage: a stack of the stages running, time charged to the top one."""

    def __init__(self):
        self.seconds, self.calls, self._stack = {}, {}, []
        self._since = time.perf_counter()

    def _switch(self):
        now = time.perf_counter()
        if self._stack:
            self.seconds[self._stack[-1]] = self.seconds.get(self._stack[-1], 0.0) + now - self._since
        self._since = now

    def wrap(self, stage: str, function):
        def timed(*args, **kwargs):
            if threading.current_thread() is not threading.main_thread():
                return function(*args, **kwargs)
            self._switch()
            self._stack.append(stage)
            self.calls[stage] = self.calls.get(stage, 0) + 1
            try:
                return function(*args, **kwargs)
            finally:
                self._switch()
                self._stack.pop()
        return timed


def install(clock: Clock) -> None:
    """Wrap every stage function, also where a module imported it by name."""
    import importlib

    for stage, targets in STAGES.items():
        for module_name, path in targets:
            owner = importlib.import_module(module_name)
            *parents, name = path.split(".")
            for part in parents:
                owner = getattr(owner, part)
            original = getattr(owner, name)
            wrapped = clock.wrap(stage, original)
            setattr(owner, name, wrapped)
            if not parents:  # `from module import function` elsewhere
                for module in list(sys.modules.values()):
                    if getattr(module, name, None) is original:
                        setattr(module, name, wrapped)


class GpuBusy:
    """nvidia-smi's utilisation samples (time, %) every 100 ms, where the tool exists."""

    def __init__(self):
        self.samples, self._process = [], None
        if shutil.which("nvidia-smi"):
            query = ["nvidia-smi", "--query-gpu=utilization.gpu", "--format=csv,noheader,nounits", "-lms", "100"]
            self._process = subprocess.Popen(query, stdout=subprocess.PIPE, text=True)
            threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self._process.stdout:
            if line.strip().isdigit():
                self.samples.append((time.perf_counter(), int(line)))

    def mean(self, start: float, stop: float):
        inside = [v for t, v in self.samples if start <= t <= stop]
        return round(sum(inside) / len(inside), 1) if inside else None

    def stop(self):
        if self._process:
            self._process.terminate()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", help="also write the numbers to this JSON file")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="the warpfrs command and its arguments (after --)")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    born = psutil.Process().create_time()
    from scenarios import execution
    from warpfrs import cli

    clock, marks = Clock(), {}
    run = execution.run

    def timed_run(*a, **k):
        marks["units_start"], marks["before"] = time.perf_counter(), dict(clock.seconds)
        try:
            return run(*a, **k)
        finally:
            marks["units_stop"], marks["during"] = time.perf_counter(), dict(clock.seconds)

    execution.run = timed_run
    busy = GpuBusy()
    start_wall, start = time.time(), time.perf_counter()
    cli.build_parser(command)  # imports the command's modules, so that their functions can be wrapped
    install(clock)
    status = cli.main(command)
    end = time.perf_counter()
    busy.stop()
    if "units_start" not in marks:
        raise SystemExit("stages: the command ran no units")
    units = marks["units_stop"] - marks["units_start"]
    during = {k: v - marks["before"].get(k, 0.0) for k, v in marks["during"].items()}  # (the units' share)
    inside = {k: round(v, 3) for k, v in sorted(during.items(), key=lambda kv: -kv[1]) if v > 0}
    record = {"command": command, "status": status,
              "start_up_s": round(marks["units_start"] - start + (start_wall - born), 3),
              "units_s": round(units, 3), "after_units_s": round(end - marks["units_stop"], 3),
              "stages_s": inside, "calls": clock.calls,
              "other_in_units_s": round(units - sum(during.values()), 3),
              "gpu_busy_percent": busy.mean(marks["units_start"], marks["units_stop"])}
    print(f"\nstages of `warpfrs {' '.join(command)}`")
    print(f"  start-up (process start to the first unit) {record['start_up_s']:8.2f} s")
    print(f"  units {units:8.2f} s" + (f", GPU busy {record['gpu_busy_percent']} %" if busy.samples else ""))
    for stage, seconds in inside.items():
        print(f"    {stage:22s} {seconds:8.2f} s  {100 * seconds / units:5.1f} %")
    print(f"    {'other in units':22s} {record['other_in_units_s']:8.2f} s")
    print(f"  after units {record['after_units_s']:8.2f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=1))
    return status


if __name__ == "__main__":
    sys.exit(main())
