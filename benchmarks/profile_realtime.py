"""Where the real-time FRS call's time goes (CUDA): per step kernel and batch size, the median call,
the median graph replay, and the per-kernel device times of calls launched one by one; the
critical path of the factored call's graph (`--leave-out`: its replay with each family of
kernels left out, so the difference is what that family adds to a replay; the results of such a
graph are meaningless, only its time counts); and the launch floor: the replay of the last
call's graph with each of its kernels replaced by one that does nothing.

    python benchmarks/profile_realtime.py [--device cuda:0] [--vehicles 1 64] [--repeat 50] [--runs 1 3]
                                          [--leave-out]
"""
import argparse
import statistics
import sys
from pathlib import Path

import warp as wp

from warpfrs.constraints import Constraints
from warpfrs.device import resolve_device
from warpfrs.engine import Engine
from warpfrs.grid import Grid, Inputs
from warpfrs.realtime import LaunchForm, RealtimeFRS, kernels

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script: the checkout holds `benchmarks`
from benchmarks.bench import bench_model, ego_plan, fleet_states, timed  # noqa: E402


@wp.kernel
def nothing(a: wp.array(dtype=float)):
    pass


def launch_floor(realtime: RealtimeFRS, repeat: int) -> float:
    """Median replay (ms) of the call's graph with an empty kernel in place of each of its kernels."""
    dev = realtime.engine.device
    scratch = wp.zeros(1, dtype=wp.float32, device=dev)
    wp.launch(nothing, dim=1, inputs=[scratch], device=dev)  # loaded before the capture
    return replay_with(realtime, lambda launch, kernel, *args, **kwargs: launch(nothing, dim=1, inputs=[scratch],
                                                                                  device=dev), repeat)


# kernel families of the factored call, by substrings of their keys
FAMILIES = {"box corners": ["box_corners"], "box sums": ["box_probabilities"], "normaliser": ["normaliser"],
            "first moves (atomics)": ["scatter_region"], "lateral": ["lateral"], "longitudinal": ["longitudinal"],
            "place": ["place"], "stuck check": ["unforeseen"], "collision": ["collision"],
            "read-back": ["read_back"]}


def replay_without(realtime: RealtimeFRS, left_out: list, repeat: int) -> float:
    """Median replay (ms) of the call's graph captured with the kernels whose keys contain one of
    `left_out` not launched."""
    def some(launch, kernel, *args, **kwargs):
        if not any(part in kernel.key for part in left_out):
            launch(kernel, *args, **kwargs)

    return replay_with(realtime, some, repeat)


def replay_with(realtime: RealtimeFRS, instead, repeat: int) -> float:
    """Median replay (ms) of the call's graph captured with `instead(wp.launch, kernel, ...)`
    called for each of its launches."""
    launch = wp.launch
    dev = realtime.engine.device
    wp.launch = lambda *args, **kwargs: instead(launch, *args, **kwargs)
    try:
        with wp.ScopedCapture(device=dev) as capture:
            realtime.launch()
    finally:
        wp.launch = launch
    return statistics.median(timed(lambda: wp.capture_launch(capture.graph), repeat,
                                   lambda: wp.synchronize_device(dev)))


def critical_path(realtime: RealtimeFRS, repeat: int) -> None:
    """Print what each kernel family adds to the replay of the call's graph."""
    full = replay_without(realtime, [], repeat)
    print(f"graph replay {full:.4f} ms; left out:")
    for family, parts in FAMILIES.items():
        print(f"  {family:<30} {full - replay_without(realtime, parts, repeat):+.4f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--vehicles", type=int, nargs="+", default=[1])
    ap.add_argument("--repeat", type=int, default=50)
    ap.add_argument("--runs", type=int, nargs="+", default=[None],
                    help="cells per thread of the factored step to compare (default: RealtimeFRS's choice)")
    ap.add_argument("--leave-out", action="store_true",
                    help="also time the factored call's graph with each family of kernels left out")
    args = ap.parse_args()
    device = resolve_device(args.device)
    engine = Engine(Grid.paper(), Inputs.paper(), Constraints(), 0.4, "split", device)
    model, ego = bench_model(5), ego_plan(5, 0.4)
    wp = engine.wp
    sync = lambda: wp.synchronize_device(device)  # noqa: E731
    rows = []
    for count in args.vehicles:
        states = fleet_states(engine.grid, count)
        for kernel, run in [(k, r) for k in kernels(device) for r in (args.runs if k == "factored" else [None])]:
            form = LaunchForm.default(device, count, kernel=kernel, run=run)
            realtime = RealtimeFRS(engine, 5, batch=count, form=form)
            kernel = kernel if run is None else f"{kernel}/{run}"
            call = lambda: realtime.assess([model] * count, states, [ego] * count)  # noqa: E731
            call()  # stages, compiles, captures
            rows.append((count, kernel, statistics.median(timed(call, args.repeat, sync)),
                         statistics.median(timed(realtime.replay, args.repeat, sync))))
            print(f"--- {kernel} kernel, {count} vehicle(s): 3 calls launched one by one (not graphed)")
            wp.timing_begin(cuda_filter=wp.TIMING_ALL)
            for _ in range(3):
                realtime.launch()
            sync()
            wp.timing_print(wp.timing_end())
            if args.leave_out and kernel.startswith("factored") and device.startswith("cuda"):
                critical_path(realtime, args.repeat)
    if device.startswith("cuda"):
        floor = launch_floor(realtime, args.repeat)
        print(f"\n{wp.get_device(device).name}: launch floor (the last call's graph, empty kernels) {floor:.3f} ms")
    print("vehicles, kernel, median call (ms), median graph replay (ms)")
    for count, kernel, call_ms, replay_ms in rows:
        print(f"{count:>4} {kernel:>10} {call_ms:>9.3f} {replay_ms:>9.3f}")


if __name__ == "__main__":
    main()
