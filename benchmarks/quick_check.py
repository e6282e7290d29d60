"""The bench's headline rows in under a minute of GPU time: the first launch in a fresh process
(empty and warm kernel cache), the real-time call for one vehicle and for a batch (call and
graph replay) on each grid and collision mode asked for, the torch CSR peer (values rebuilt each
step), the Markov baseline by the engine and by its real-time path (one vehicle and a batch), all
in one process; with `--candidates G`, also plan scoring on each grid (`plan_scoring.score_rows`:
G plans against the batch's last call; off by default, so that the default run times what the
bench timed before plan scoring existed).

    python benchmarks/quick_check.py [--device cuda:0] [--vehicles 64] [--repeat 50]
        [--grids paper,moving] [--collisions product,first_hit] [--kernels compact,auto] [--candidates 0]
        [--no-first-launch] [--out FILE]

--kernels: the real-time rows for each of these step kernels (`LaunchForm`; default: the device's
own), named "<grid> <collision> <name> <kernel>" after the first.
"""
import argparse
import itertools
import json
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

from warpfrs.collision import Vehicle
from warpfrs.constraints import Constraints
from warpfrs.device import resolve_device
from warpfrs.engine import Engine
from warpfrs.grid import Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.models import MarkovModel
from warpfrs.realtime import LaunchForm, RealtimeFRS

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script: the checkout holds `benchmarks`
from benchmarks.bench import (  # noqa: E402
    INITIAL_STATE,
    bench_model,
    ego_plan,
    first_launch,
    fleet_states,
    markov_realtime,
)
from benchmarks.peers import time_torch_peer, transition_triplets  # noqa: E402
from benchmarks.plan_scoring import score_rows  # noqa: E402
from benchmarks.timing import timed  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--vehicles", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=50)
    ap.add_argument("--grids", default="paper,moving", help="grids of the real-time rows (Grid presets)")
    ap.add_argument("--collisions", default="product", help="collision modes of the real-time rows")
    ap.add_argument("--kernels", help="step kernels of the real-time rows (default: the device's own)")
    ap.add_argument("--candidates", type=int, default=0, help="plans of the scoring rows (default 0: none)")
    ap.add_argument("--first-launch", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--out", help="also write the rows measured so far to this JSON file after each one")
    args = ap.parse_args()
    device = resolve_device(args.device)
    out = {}
    if args.first_launch:
        with tempfile.TemporaryDirectory() as cache:
            out["first_launch_cold_s"] = first_launch(device, cache)
            out["first_launch_warm_s"] = first_launch(device, cache)
    model, ego = bench_model(5), ego_plan(5, 0.4)
    kernels = args.kernels.split(",") if args.kernels else [None]
    for grid in args.grids.split(","):
        engine = Engine(getattr(Grid, grid)(), Inputs.paper(), Constraints(), 0.4, "split", device)
        wp = engine.wp
        sync = lambda: wp.synchronize_device(device)  # noqa: E731
        for collision in args.collisions.split(","):
            for (name, count), kernel in itertools.product((("one", 1), ("batch", args.vehicles)), kernels):
                states = fleet_states(engine.grid, count)
                form = LaunchForm.default(device, count, kernel=kernel)
                realtime = RealtimeFRS(engine, 5, batch=len(states), collision=collision, form=form)
                call = lambda: realtime.assess([model] * len(states), states, [ego] * len(states))  # noqa: E731
                call()  # compiles, and on CUDA captures the graph
                row = f"{grid} {collision} {name}" + ("" if kernel == kernels[0] else f" {kernel}")
                out[row] = {"kernel": form.kernel, "vehicles": len(states), "states": engine.grid.size,
                            "call_ms": statistics.median(timed(call, args.repeat, sync)),
                            "replay_ms": statistics.median(timed(realtime.replay, args.repeat, sync))}
                keep(out, args.out)
            if args.candidates and collision == "product":  # (`realtime` holds the batch's last call)
                out[f"{grid} score"] = score_rows(realtime, [model] * len(states), states, args.candidates,
                                                  args.repeat)
                keep(out, args.out)
    out["device_name"] = wp.get_device(device).name  # the Markov and torch rows below: on the last grid
    q0 = model.box_probabilities(engine.inputs, device).numpy()[0]
    x = np.random.default_rng(0).random(engine.grid.size).astype(np.float32)
    out["torch_csr_step_ms"], _ = time_torch_peer(transition_triplets(engine), engine, q0, x / x.sum(),
                                                  "cuda" if device.startswith("cuda") else "cpu", args.repeat)
    for kernel in kernels:
        suffix = "" if kernel == kernels[0] else f" {kernel}"
        out["ratio_torch_5_steps_to_one_call" + suffix] = (
            5 * out["torch_csr_step_ms"] / out[f"{grid} {collision} one{suffix}"]["call_ms"])
    keep(out, args.out)
    p0 = Initial(state=INITIAL_STATE).distribution(engine.grid, "split")

    def engine_markov():  # the bench's "markov" row: the engine path, one vehicle
        p = MarkovModel(accel=(0.0, 0.0)).run(engine, p0, 5, "scatter")[0]
        engine.collision(engine.position_marginal(p), Vehicle(), Vehicle(), ego)

    engine_markov()
    out["markov"] = {"engine_ms": statistics.median(timed(engine_markov, min(args.repeat, 10), sync)),
                     "one": markov_realtime(engine, 5, 1, args.repeat, sync),
                     "batch": markov_realtime(engine, 5, args.vehicles, args.repeat, sync)}
    out["markov"]["ratio_assessments_per_s_batch_to_engine"] = (
        out["markov"]["engine_ms"] * args.vehicles / out["markov"]["batch"]["call_ms"])
    keep(out, args.out)
    print(json.dumps(out, indent=1))


def keep(out: dict, path) -> None:
    """Write the rows so far to `path` (if any), so that a run cut short keeps what it measured."""
    if path:
        Path(path).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
