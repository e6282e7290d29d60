"""Plan scoring: G candidate ego plans x V vehicles x K steps by `score` (the FRS left on the device)
against today's route (the marginals to the host, then `Engine.collision` per vehicle), in one run.

After one `assess` of V vehicles (the bench's fleet, spread over three lanes), the rows time
`score` returning P_k (G, V, K), P_col (G, V) (`reduce="vehicles"`) and each candidate's combined
risk (G,) (`reduce="plans"`): the median call (ms, host and device) and, on CUDA, the device time
of one call (its kernels and copies, summed), on the CPU the process time of one call (what a
shared machine's load does not inflate); `first_after_assess` is the first call after each
`assess`, which also sums the FRS over velocities and builds the summed-area tables (the assess
itself not timed). Then today's route on the same candidates, checked to give the same P_k, and
the ratio of the two.

    python benchmarks/plan_scoring.py [--device cuda:0] [--candidates 10000] [--vehicles 64]
        [--grid moving] [--path predicted] [--repeat 20] [--out FILE]
"""
import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from warpfrs.collision import Vehicle
from warpfrs.constraints import Constraints
from warpfrs.device import resolve_device
from warpfrs.engine import Engine
from warpfrs.grid import Grid, Inputs
from warpfrs.realtime import RealtimeFRS, RealtimeMarkov

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script: the checkout holds `benchmarks`
from benchmarks.bench import bench_model, ego_plan, fleet_states  # noqa: E402
from benchmarks.timing import device_ms, process_ms, timed  # noqa: E402

K = 5


def scene(engine: Engine, vehicles: int, candidates: int, seed: int = 0) -> tuple:
    """The fleet's positions at t in the road frame (ahead of and beside the ego, three lanes) and
    random candidate plans of the ego from (0, 0) (speeds 20..36 m/s, lateral moves up to a lane
    either way)."""
    rng = np.random.default_rng(seed)
    origins = np.stack([np.linspace(-20.0, 60.0, vehicles), 3.75 * (np.arange(vehicles) % 3 - 1)], axis=1)
    t = engine.dt * np.arange(1, K + 1)
    speed, lateral = rng.uniform(20, 36, candidates), rng.uniform(-3.75, 3.75, candidates)
    plans = np.stack([speed[:, None] * t, lateral[:, None] * t / t[-1]], axis=2)
    return origins, plans


def todays_route(realtime, engine: Engine, states, origins, plans) -> np.ndarray:
    """P_k (G, V, K) the way the commands score many plans today: the last call's marginals to the
    host, then per vehicle its FRS back on the device and `Engine.collision` over the G plans as
    its frame sees them."""
    wp = engine.wp
    frs = realtime.marginals()
    drift = engine.grid.drift(np.asarray(states)[:, 2:])[0]
    out = np.empty((len(plans), len(origins), K))
    for v in range(len(origins)):
        seen = engine.frame_plans(plans - origins[v], drift[v])
        marginal = wp.array(frs[v].reshape(K + 1, -1).astype(np.float32), dtype=wp.float32, device=engine.device)
        out[:, v] = engine.collision(marginal, Vehicle(), Vehicle(), seen)
    return out


def first_after_assess(realtime, inputs, states, origins, plans, repeat: int, sync) -> tuple:
    """Wall and process times (ms) of the first `score` after each of `repeat` calls of `assess`
    (not timed)."""
    wall, process = [], []
    for _ in range(repeat):
        realtime.assess(inputs, states, [ego_plan(K, realtime.engine.dt)] * len(states))
        sync()
        start = time.process_time()
        wall += timed(lambda: realtime.score(plans, origins), 1, sync)
        process.append((time.process_time() - start) * 1e3)
    return wall, process


def score_rows(realtime, inputs, states, candidates: int, repeat: int) -> dict:
    """The rows of one real-time object whose last `assess` was of `inputs` and `states` (the
    fleet): `score` per reduction, its first call after an `assess`, today's route and the ratios."""
    engine = realtime.engine
    device, wp = engine.device, engine.wp
    sync = lambda: wp.synchronize_device(device)  # noqa: E731
    origins, plans = scene(engine, len(states), candidates)
    out = {"candidates": candidates, "vehicles": len(states), "steps": K}
    scored = realtime.score(plans, origins)  # compiles
    for reduce in ("steps", "vehicles", "plans"):
        call = lambda: realtime.score(plans, origins, reduce=reduce)  # noqa: E731
        call()
        row = {"call_ms": statistics.median(timed(call, repeat, sync))}
        if device.startswith("cuda"):
            row["device_ms"] = device_ms(call, wp, device, repeat)
        else:
            row["process_ms"] = statistics.median(process_ms(call, repeat))
        out[f"score_{reduce}"] = row
    wall, process = first_after_assess(realtime, inputs, states, origins, plans, repeat, sync)
    out["score_steps"]["first_after_assess_ms"] = statistics.median(wall)
    if not device.startswith("cuda"):
        out["score_steps"]["first_after_assess_process_ms"] = statistics.median(process)
    route = lambda: todays_route(realtime, engine, states, origins, plans)  # noqa: E731
    out["max_difference"] = float(np.abs(route() - scored).max())
    out["today_ms"] = statistics.median(timed(route, max(repeat // 4, 3), sync))
    if not device.startswith("cuda"):
        out["today_process_ms"] = statistics.median(process_ms(route, max(repeat // 4, 3)))
    out["ratio_today_to_score"] = out["today_ms"] / out["score_steps"]["call_ms"]
    out["ratio_today_to_score_plans"] = out["today_ms"] / out["score_plans"]["call_ms"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--candidates", type=int, default=10_000)
    ap.add_argument("--vehicles", type=int, default=64)
    ap.add_argument("--grid", default="moving", help="a Grid preset")
    ap.add_argument("--path", default="predicted", choices=["predicted", "markov"])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--out", help="also write the numbers to this JSON file")
    args = ap.parse_args()
    device = resolve_device(args.device)
    engine = Engine(getattr(Grid, args.grid)(), Inputs.paper(), Constraints(), 0.4, "split", device)
    V = args.vehicles
    states = fleet_states(engine.grid, V)
    if args.path == "predicted":
        realtime, inputs = RealtimeFRS(engine, K, batch=V), [bench_model(K)] * V
    else:
        realtime, inputs = RealtimeMarkov(engine, K, batch=V), [(0.0, 0.0)] * V
    realtime.assess(inputs, states, [ego_plan(K, engine.dt)] * V)
    out = {"device": device, "device_name": engine.wp.get_device(device).name, "grid": args.grid,
           "path": args.path, **score_rows(realtime, inputs, states, args.candidates, args.repeat)}
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
