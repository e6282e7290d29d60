"""The cost of confidence awareness in the real-time path, with it off and on in one process.

Off: the predicted approach's call for a batch of vehicles, 3 components per step (keep, left,
right). On: the same vehicles with the belief-weighted mixture (`predictor.confidence`, the shipped
settings: S x 3 components per step, the belief at its prior, so every scale carries weight), plus
the tracker's host work per call (each vehicle observed against five earlier predictions,
remembered, and its mixture expanded). Median ms per call and per vehicle (the off and on calls
alternated), and the ratio.

    python benchmarks/confidence_cost.py [--device cpu|cuda:0] [--vehicles 64] [--repeat 20]
        [--grid moving] [--out FILE.json]
"""
import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script: the checkout holds `benchmarks`
from benchmarks.bench import bench_model, ego_plan, fleet_states, timed  # noqa: E402
from predictor.api import Prediction  # noqa: E402
from predictor.confidence import Settings, Tracker  # noqa: E402
from predictor.constants import DT  # noqa: E402
from warpfrs.constraints import Constraints  # noqa: E402
from warpfrs.device import resolve_device  # noqa: E402
from warpfrs.engine import Engine  # noqa: E402
from warpfrs.grid import Grid, Inputs  # noqa: E402
from warpfrs.models import PredictedModel  # noqa: E402
from warpfrs.realtime import RealtimeFRS  # noqa: E402


def fed_tracker(settings: Settings, prediction: Prediction, states: list) -> tuple:
    """A tracker that has seen every vehicle at the five earlier times, and the call feeding it the next."""
    tracker, keys = Tracker(settings), list(range(len(states)))
    velocity = np.array([s[2:] for s in states])
    for n in range(5):
        tracker.step(keys, [n * DT] * len(keys), velocity * n * DT, velocity, prediction)
    clock = [5 * DT]

    def call():
        tracker.step(keys, [clock[0]] * len(keys), velocity * clock[0], velocity, prediction)
        clock[0] += DT
    return call


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--vehicles", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--grid", default="moving", help="a Grid preset (default moving, the product's)")
    ap.add_argument("--out", help="also write the numbers to this JSON file")
    args = ap.parse_args()
    device = resolve_device(args.device)
    engine = Engine(getattr(Grid, args.grid)(), Inputs.paper(), Constraints(), DT, "split", device)
    sync = lambda: engine.wp.synchronize_device(device)  # noqa: E731
    settings, base = Settings(), bench_model(5)
    states = fleet_states(engine.grid, args.vehicles)
    plans = [ego_plan(5, DT)] * len(states)
    wide = PredictedModel(*Tracker(settings).expand(settings.prior, base.weights, base.mean, base.std, base.rho))
    out = {"device": engine.wp.get_device(device).name, "vehicles": len(states), "grid": args.grid,
           "confidence": settings.as_dict()}
    calls = {}
    for name, model in (("off", base), ("on", wide)):
        realtime = RealtimeFRS(engine, 5, modes=model.weights.shape[1], batch=len(states))
        calls[name] = lambda r=realtime, m=model: r.assess([m] * len(states), states, plans)
        calls[name]()  # compiles, and on CUDA captures the graph
    times = {name: [] for name in calls}
    for _ in range(args.repeat):  # alternated, so that a change in the machine's load touches both alike
        for name, call in calls.items():
            times[name] += timed(call, 1, sync)
    for name in calls:
        out[f"{name}_call_ms"] = statistics.median(times[name])
    rows = len(states)
    prediction = Prediction(np.tile(base.weights[0], (rows, 1)), *(np.repeat(getattr(base, n)[None], rows, axis=0)
                                                                   for n in ("weights", "mean", "std", "rho")))
    out["tracker_call_ms"] = statistics.median(timed(fed_tracker(settings, prediction, states), args.repeat, sync))
    out["on_with_tracker_call_ms"] = out["on_call_ms"] + out["tracker_call_ms"]
    for key in ("off_call_ms", "on_call_ms", "on_with_tracker_call_ms"):
        out[key.replace("call", "vehicle")] = out[key] / rows
    out["ratio_on_to_off"] = out["on_with_tracker_call_ms"] / out["off_call_ms"]
    print(json.dumps(out, indent=1))
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
