"""Kernel timings on the paper grid, with the peers measured in the same run (`python -m benchmarks`).

Rows: each FRS step (1..K) from a known initial state, launched over its support box, and a dense
step (all 501,228 states carry mass, whole-grid launch), for the engine's scatter and gather
kernels; the K-step FRS plus collision as the engine runs it, for both kernels; the real-time path
(`RealtimeFRS`) with each of its step kernels, and many vehicles in one batched call; the Markov
baseline, by the engine and by its real-time path (`RealtimeMarkov`, one vehicle and a batch); the
first launch in a fresh process with an empty kernel cache (compile) and with a warm one. Peers:
the same step as sparse matrix-vector products, scipy CSR (matrix built beforehand, not timed) and
torch CSR with the values rebuilt from q on each call (CPU, and CUDA when there), and the
paper-literal step (the box integral in every transfer thread). Needs only warp and
numpy; a peer whose package is missing is skipped (the sparse peers: `peers.py`; timing:
`timing.py`). The set-up (mixture, ego plan, fleet) is shared with the scripts beside this module.
"""
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.peers import peer_normaliser, scipy_peer, time_torch_peer, transition_triplets
from benchmarks.timing import timed
from warpfrs import support
from warpfrs.collision import Vehicle
from warpfrs.constraints import Constraints
from warpfrs.device import init_warp, resolve_device
from warpfrs.engine import BUCKETS, Engine
from warpfrs.grid import Grid, Inputs
from warpfrs.initial import Initial
from warpfrs.models import MarkovModel, PredictedModel
from warpfrs.outputs import atomic_write
from warpfrs.realtime import LaunchForm, RealtimeFRS, RealtimeMarkov, kernels

INITIAL_STATE = (0.0, 0.0, 28.0, 0.1)  # m, m, m/s, m/s: a cell centre of the paper grid
ROOT = Path(__file__).resolve().parents[1]  # the checkout, where `benchmarks` is importable


def bench_model(steps: int) -> PredictedModel:
    """A three-maneuver mixture of the shape the predictor emits (keep, left, right)."""
    return PredictedModel(weights=[[0.6, 0.3, 0.1]] * steps,
                          mean=[[[0.2, 0.0], [-0.3, 0.5], [0.1, -0.5]]] * steps,
                          std=[[[0.7, 0.2], [0.6, 0.3], [0.6, 0.3]]] * steps,
                          rho=[[0.1, -0.2, 0.2]] * steps)


def ego_plan(steps: int, dt: float) -> np.ndarray:
    """An ego 8 m behind in the left lane at 31 m/s (grid frame)."""
    t = dt * np.arange(1, steps + 1)
    return np.stack([-8.0 + 31.0 * t, np.full(steps, 3.75)], axis=1)


def fleet_states(grid: Grid, count: int) -> list:
    """Initial states of `count` vehicles at 22..36 m/s on vx cell centres (a spread of initial
    cells, hence of regions); one vehicle: INITIAL_STATE."""
    if count == 1:
        return [INITIAL_STATE]
    vx = grid.vx
    return [(0.0, 0.0, vx.lo + vx.step * round((v - vx.lo) / vx.step), 0.1) for v in np.linspace(22.0, 36.0, count)]


def markov_realtime(engine: Engine, steps: int, count: int, repeat: int, sync) -> dict:
    """Call and graph-replay times (ms) of the Markov baseline's real-time path for the first
    `count` vehicles of the fleet in one call, each started on the zero-acceleration input cell
    (Althoff's default) against the bench's ego plan."""
    states, plans = fleet_states(engine.grid, count), [ego_plan(steps, engine.dt)] * count
    markov = RealtimeMarkov(engine, steps, batch=count)
    call = lambda: markov.assess([(0.0, 0.0)] * count, states, plans)  # noqa: E731
    call()  # compiles, and on CUDA captures the graph
    return {"vehicles": count, "call_ms": statistics.median(timed(call, repeat, sync)),
            "replay_ms": statistics.median(timed(markov.replay, repeat, sync))}


def first_launch(device: str, cache_dir: str) -> float:
    """Seconds from process start to the end of a first 1-step FRS, with this kernel cache (the
    child runs in the checkout, so that it imports this module from wherever the caller runs)."""
    code = ("import time; t0 = time.perf_counter(); import warp as wp; "
            f"wp.config.kernel_cache_dir = {cache_dir!r}; "
            "from benchmarks import bench; bench.one_step(" + repr(device) + "); "
            "print(time.perf_counter() - t0)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900, cwd=ROOT)
    if run.returncode != 0:
        raise RuntimeError(f"first-launch child failed: {run.stderr.strip().splitlines()[-1:]}")
    return float(run.stdout.strip().splitlines()[-1])


def one_step(device: str) -> None:
    """A complete 1-step FRS with collision, by the engine and by the real-time path (what a cold
    start has to compile)."""
    from warpfrs.frs import propagate

    engine = Engine(Grid.paper(), Inputs.paper(), Constraints(), 0.4, "split", device)
    propagate(bench_model(1), Initial(state=INITIAL_STATE), ego_plan(1, 0.4), engine=engine)
    RealtimeFRS(engine, 1)(bench_model(1), INITIAL_STATE, ego_plan(1, 0.4))


def run_bench(args) -> int:
    """Time every row with `args` (device, steps, repeat, vehicles, json), print the table and
    write the JSON; returns the exit status."""
    device = resolve_device(args.device)
    wp = init_warp()
    steps, repeat = args.steps, args.repeat
    grid, inputs = Grid.paper(), Inputs.paper()
    name = wp.get_device(device).name
    print(f"warpfrs benchmarks on {device} ({name}); paper grid {grid.size:,} states x {inputs.size} inputs, "
          f"split mapping, {steps} steps, median of {repeat}", flush=True)
    results = {"device": device, "device_name": name, "states": grid.size, "inputs": inputs.size,
               "steps": steps, "repeat": repeat, "date": time.strftime("%Y-%m-%d")}
    with tempfile.TemporaryDirectory() as cache:
        results["first_launch_cold_s"] = first_launch(device, cache)
        results["first_launch_warm_s"] = first_launch(device, cache)
    engine = Engine(grid, inputs, Constraints(), 0.4, "split", device)
    sync = lambda: wp.synchronize_device(device)  # noqa: E731
    rng = np.random.default_rng(0)
    dense = rng.random(grid.size).astype(np.float32)
    dense = wp.array(dense / dense.sum(), dtype=wp.float32, device=device)
    q = bench_model(steps).box_probabilities(inputs, device)
    results.update(engine_rows(engine, q, dense, steps, repeat, sync))
    results.update(realtime_rows(engine, steps, repeat, args.vehicles, sync))
    results.update(peer_rows(engine, q, dense, repeat))
    print_table(results)
    if args.json:
        with atomic_write(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


def engine_rows(engine: Engine, q, dense, steps: int, repeat: int, sync) -> dict:
    """The engine's rows: per kernel (scatter, gather) the K-step FRS + collision, each step over
    its support box and one dense step; the paper-literal peer's step K (and a dense step on a
    GPU); the Markov baseline by the engine."""
    p0 = Initial(state=INITIAL_STATE).distribution(engine.grid, "split")
    ego, rows = ego_plan(steps, 0.4), {}

    def frs(kernel):
        p, _, _, _ = engine.run(q, p0, kernel)
        engine.collision(engine.position_marginal(p), Vehicle(), Vehicle(), ego)
        return p

    for kernel in ("scatter", "gather"):
        p_all = frs(kernel)  # warm-up, and the distributions the per-step rows start from
        row = {"frs_ms": statistics.median(timed(lambda: frs(kernel), repeat, sync))}
        boxes = engine.boxes(p0, q.numpy())
        for k in range(steps):
            move = step_only(engine, kernel, p_all[k], q[k], boxes[k], boxes[k + 1])
            row[f"step{k + 1}_ms"] = statistics.median(timed(move, repeat, sync))
        row["box_states"] = [support.box_size(b) for b in boxes]
        row["dense_step_ms"] = statistics.median(timed(step_only(engine, kernel, dense, q[0]), repeat, sync))
        row["support"] = [int(np.count_nonzero(p_all[k].numpy())) for k in range(steps + 1)]
        rows[kernel] = row
        if kernel == "scatter":
            p_last = p_all[steps - 1]  # where the paper-literal peer's step starts
        print(f"  {kernel}: {row['frs_ms']:.2f} ms for {steps} steps + collision", flush=True)
    device = engine.device
    literal = {"step": steps, "cells": "support box" if device != "cpu" else "states with mass"}
    literal_repeat = repeat if device != "cpu" else 1  # seconds a call on the CPU
    last_step = step_only(engine, "literal", p_last, q[steps - 1], boxes[steps - 1], mixture=bench_model(1))
    literal[f"step{steps}_ms"] = statistics.median(timed(last_step, literal_repeat, sync))
    if device != "cpu":  # on the CPU the dense literal step would take minutes
        dense_step = step_only(engine, "literal", dense, q[0], mixture=bench_model(1))
        literal["dense_step_ms"] = statistics.median(timed(dense_step, repeat, sync))
    rows["literal"] = literal
    print(f"  paper-literal step {steps}: {literal[f'step{steps}_ms']:.3f} ms", flush=True)
    markov = MarkovModel(accel=(0.0, 0.0))

    def markov_frs():
        p, _, _, _, _ = markov.run(engine, p0, steps, "scatter")
        engine.collision(engine.position_marginal(p), Vehicle(), Vehicle(), ego)

    markov_frs()
    rows["markov"] = {"frs_ms": statistics.median(timed(markov_frs, repeat, sync))}
    print(f"  markov: {rows['markov']['frs_ms']:.2f} ms for {steps} steps + collision", flush=True)
    return rows


def realtime_rows(engine: Engine, steps: int, repeat: int, vehicles: int, sync) -> dict:
    """The real-time rows: `RealtimeFRS` for one vehicle with each of its step kernels, for a batch
    of `vehicles`, and `RealtimeMarkov` for one vehicle and the batch (call and graph replay)."""
    device, model, ego = engine.device, bench_model(steps), ego_plan(steps, 0.4)
    rows = {"realtime": {}}
    for kernel in kernels(device):
        realtime = RealtimeFRS(engine, steps, form=LaunchForm.default(device, 1, kernel=kernel))
        realtime(model, INITIAL_STATE, ego)  # compiles, and on CUDA captures the graph
        rows["realtime"][kernel] = {
            "frs_ms": statistics.median(timed(lambda: realtime(model, INITIAL_STATE, ego), max(repeat, 20), sync)),
            "replay_ms": statistics.median(timed(realtime.replay, max(repeat, 20), sync)),
            "scatter_moves": realtime.form.scatter_moves}
        print(f"  realtime, {kernel}: {rows['realtime'][kernel]['frs_ms']:.3f} ms for {steps} steps + collision",
              flush=True)
    rows["realtime"]["region_states"] = realtime.region_sizes()[0].tolist()
    fleet = RealtimeFRS(engine, steps, batch=vehicles)
    states = fleet_states(engine.grid, vehicles)
    call = lambda: fleet.assess([model] * vehicles, states, [ego] * vehicles)  # noqa: E731
    call()
    rows["batch"] = {"vehicles": vehicles, "kernel": fleet.form.kernel, "scatter_moves": fleet.form.scatter_moves,
                     "frs_ms": statistics.median(timed(call, max(repeat, 5), sync)),
                     "replay_ms": statistics.median(timed(fleet.replay, max(repeat, 5), sync))}
    print(f"  {vehicles} vehicles batched ({fleet.form.kernel}): {rows['batch']['frs_ms']:.3f} ms", flush=True)
    rows["markov_realtime"] = {"one": markov_realtime(engine, steps, 1, max(repeat, 20), sync),
                               "batch": markov_realtime(engine, steps, vehicles, max(repeat, 5), sync)}
    print(f"  markov, real-time path: {rows['markov_realtime']['one']['call_ms']:.3f} ms one vehicle, "
          f"{rows['markov_realtime']['batch']['call_ms']:.3f} ms {vehicles} vehicles", flush=True)
    return rows


def peer_rows(engine: Engine, q, dense, repeat: int) -> dict:
    """The sparse peers' rows (`peers.py`) on the dense step: scipy CSR, torch CSR on the CPU
    and, where the engine runs on CUDA, on CUDA; a peer whose package is missing is skipped."""
    t = transition_triplets(engine)
    nvel = engine.grid.vx.n * engine.grid.vy.n
    q0, x = q.numpy()[0], dense.numpy()
    check = step_only(engine, "scatter", dense, q[0])().numpy()
    cpu_repeat, rows = min(repeat, 3), {}  # the CPU peers take 0.1-10 s a call
    if _has("scipy"):
        a = scipy_peer(t, q0, peer_normaliser(engine, q0), engine.grid.size, nvel)
        rows["scipy_csr"] = {"nnz": int(a.nnz),
                             "step_ms": statistics.median(timed(lambda: a @ x, cpu_repeat, lambda: None)),
                             "max_abs_diff_vs_scatter": float(np.abs(a @ x - check).max())}
    if _has("torch"):
        import torch

        for where in ["cpu"] + (["cuda"] if engine.device.startswith("cuda") and torch.cuda.is_available() else []):
            ms, y = time_torch_peer(t, engine, q0, x, where, repeat if where == "cuda" else cpu_repeat)
            rows[f"torch_csr_{where}"] = {"step_ms": ms, "max_abs_diff_vs_scatter": float(np.abs(y - check).max())}
    return rows


def step_only(engine: Engine, kernel: str, p, q_k, src_box=None, dst_box=None, mixture=None):
    """A closure doing one move of p (Warp array, n_states) with box probabilities q_k into
    preallocated buffers, as the engine launches it (over the given support boxes, default the
    whole grid); it returns p'. kernel "literal" is the paper-literal peer: each transfer thread
    integrates its own input box from `mixture` (one step's PredictedModel)."""
    wp, dev = engine.wp, engine.device
    n, n_u, nvel = engine.grid.size, engine.inputs.size, engine.grid.vx.n * engine.grid.vy.n
    whole = (np.zeros(4, dtype=int), np.array(engine.grid.shape) - 1)
    src_box, dst_box = src_box or whole, dst_box or whole
    pair = wp.zeros((1, 2, n), dtype=wp.float32, device=dev)  # (vehicle, step k and k + 1, state)
    wp.copy(pair, p.reshape((1, 1, n)), count=n)
    q = wp.zeros((1, 1, n_u), dtype=wp.float32, device=dev)
    wp.copy(q, q_k.reshape((1, 1, n_u)))
    z = wp.zeros((1, 1, nvel), dtype=wp.float32, device=dev)
    acc = wp.zeros((1, 2, BUCKETS), dtype=wp.float64, device=dev)
    out = pair[0, 1]
    if kernel == "literal":
        from benchmarks import literal
        from warpfrs.kernels import bvn

        i = engine.inputs
        fields = (("weights", wp.float64), ("mean", wp.vec2d), ("std", wp.vec2d), ("rho", wp.float64))
        parts = [wp.array(np.asarray(getattr(mixture, name))[0], dtype=dtype, device=dev) for name, dtype in fields]
        nodes = [wp.array(v, dtype=wp.float64, device=dev) for v in bvn.gauss_legendre_genz()]
        constants = [wp.vec2d(i.ax.lo, i.ay.lo), wp.vec2d(i.ax.step, i.ay.step), *nodes]
    absorb = engine.absorber()  # the product mode: nothing absorbed

    def move():
        engine.normalisers(q[0], z[0])
        if kernel == "gather":
            engine.gather_step(pair[0, 0], q[0, 0], z[0, 0], out, dst_box, absorb, 1, out)
            return out
        out.zero_()
        if kernel == "scatter":
            engine.scatter_step(pair, q, z, acc, acc, 0, [src_box], absorb, acc)
        else:
            sources, count = engine.sources(pair[:, 0], [src_box])
            wp.launch(literal.literal_scatter, dim=(count, n_u), device=dev,
                      inputs=[engine.lattice, pair, *parts, *constants, z, acc, acc, 0, sources, absorb, acc])
        return out

    return move


def _has(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        print(f"  {module} not installed: its peer is skipped", flush=True)
        return False
    return True


def _atomic_moves(row: dict) -> str:
    """How many first moves a real-time row ran by atomics (see `RealtimeFRS`), for its label."""
    moves = row.get("scatter_moves", 0)
    return "" if not moves else ", first move by atomics" if moves == 1 else f", first {moves} moves by atomics"


def print_table(r: dict) -> None:
    steps = r["steps"]
    print()
    print(f"device: {r['device']} ({r['device_name']}), {r['date']}")
    print(f"first launch, fresh process: {r['first_launch_cold_s']:.1f} s with an empty kernel cache "
          f"(compile), {r['first_launch_warm_s']:.1f} s with a warm cache")
    head = " ".join(f"{'step ' + str(k + 1):>9}" for k in range(steps))
    print(f"{'kernel':<12}{head} {'dense step':>11} {str(steps) + '-step FRS+col':>15}   (ms)")
    for kernel in ("scatter", "gather"):
        row = r[kernel]
        cells = " ".join(f"{row[f'step{k + 1}_ms']:>9.3f}" for k in range(steps))
        print(f"{kernel:<12}{cells} {row['dense_step_ms']:>11.3f} {row['frs_ms']:>15.3f}")
    print(f"support (states with mass) after each step: {r['scatter']['support']}")
    print(f"launch box (states) at each step: {r['scatter']['box_states']}")
    print(f"real-time launch regions (sheared rows, states) at each step: {r['realtime']['region_states']}")
    for kernel in kernels(r["device"]):
        row = r["realtime"][kernel]
        print(f"realtime path, {kernel} kernel{_atomic_moves(row)} (preallocated, CUDA graph on GPUs): "
              f"{row['frs_ms']:.3f} ms for {steps} steps + collision, of which {row['replay_ms']:.3f} ms replaying "
              f"the device work")
    b = r["batch"]
    print(f"{b['vehicles']} vehicles in one batched call ({b['kernel']}{_atomic_moves(b)}): {b['frs_ms']:.3f} ms "
          f"for {steps} steps + collision each, {b['replay_ms']:.3f} ms of it replaying the device work")
    print(f"markov baseline (joint state x input chain, scatter): {r['markov']['frs_ms']:.3f} ms for "
          f"{steps} steps + collision")
    one, batch = r["markov_realtime"]["one"], r["markov_realtime"]["batch"]
    print(f"markov baseline, real-time path (regions only, CUDA graph on GPUs): one vehicle {one['call_ms']:.3f} ms "
          f"({one['replay_ms']:.3f} ms replaying the device work); {batch['vehicles']} vehicles in one call "
          f"{batch['call_ms']:.3f} ms ({batch['replay_ms']:.3f} ms replaying), "
          f"{r['markov']['frs_ms'] * batch['vehicles'] / batch['call_ms']:.1f}x the assessments per second of the "
          f"engine path")
    best = min([r["scatter"]["frs_ms"], r["gather"]["frs_ms"]]
               + [r["realtime"][kernel]["frs_ms"] for kernel in kernels(r["device"])])
    lit = r["literal"]
    ours = r["scatter"][f"step{steps}_ms"]
    print(f"peer paper-literal (box integral in every transfer thread), step {steps} over the {lit['cells']}: "
          f"{lit[f'step{steps}_ms']:.3f} ms, {lit[f'step{steps}_ms'] / ours:.1f}x our scatter step {steps}")
    if "dense_step_ms" in lit:
        print(f"peer paper-literal, one dense step: {lit['dense_step_ms']:.3f} ms, "
              f"{lit['dense_step_ms'] / r['scatter']['dense_step_ms']:.1f}x our dense scatter step")
    for key, label in (("scipy_csr", "scipy CSR (CPU)"), ("torch_csr_cpu", "torch CSR, values rebuilt (CPU)"),
                       ("torch_csr_cuda", "torch CSR, values rebuilt (CUDA)")):
        if key in r:
            per = r[key]["step_ms"]
            print(f"peer {label}: {per:.3f} ms per step, {steps * per:.3f} ms for {steps} steps; "
                  f"{steps * per / best:.1f}x our best {steps}-step FRS+collision, "
                  f"{per / r['scatter']['dense_step_ms']:.2f}x our dense scatter step "
                  f"(max |A p - scatter p| = {r[key]['max_abs_diff_vs_scatter']:.1e})")
