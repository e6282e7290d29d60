"""``warpfrs data generate``: simulated recordings in highD format, reproducible from one seed.

Recording i (1-based) is simulated from ``np.random.SeedSequence(seed).spawn(n)[i - 1]``; all of
its randomness (layout, arrivals, drivers, MOBIL phases, highway-env's own ``np_random``) comes
from that one stream, so a recording's files depend only on (seed, i, minutes, regime), not on
``--jobs``.
"""
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from predictor.data.simulation.highd_writer import write_recording
from predictor.data.simulation.recording import FRAME_RATE, REGIMES, draw_layout, simulate


def generate_one(out_dir: str, recording: int, seed_seq, minutes: float, tick=None,
                 regime: str = "free") -> dict:
    """Simulate and write recording number ``recording`` of ``regime`` (a ``REGIMES`` key);
    returns its summary."""
    rng = np.random.default_rng(seed_seq)
    layout = draw_layout(rng, REGIMES[regime])
    observations, crashes, dropped = simulate(layout, round(minutes * 60 * FRAME_RATE), rng, tick)
    meta = write_recording(out_dir, recording, observations, layout.lanes)
    return {"recording": recording, "vehicles": meta["numVehicles"], "crashes": crashes,
            "dropped": dropped, "lanes": layout.lanes[0]}


def generate(out_dir: str, recordings: int, minutes: float, seed: int, jobs: int = 1,
             regime: str = "free") -> list[dict]:
    """Write ``recordings`` recordings of ``minutes`` each of ``regime`` traffic into ``out_dir``,
    with a progress bar."""
    from tqdm import tqdm

    os.makedirs(out_dir, exist_ok=True)
    seeds = np.random.SeedSequence(seed).spawn(recordings)
    frames = round(minutes * 60 * FRAME_RATE)
    with tqdm(total=recordings * frames, unit="frame", unit_scale=True, desc="simulating") as bar:
        if jobs == 1:
            return [generate_one(out_dir, i + 1, s, minutes, bar.update, regime)
                    for i, s in enumerate(seeds)]
        with ProcessPoolExecutor(jobs) as pool:
            futures = [pool.submit(generate_one, out_dir, i + 1, s, minutes, None, regime)
                       for i, s in enumerate(seeds)]
            results = []
            for f in futures:
                results.append(f.result())
                bar.update(frames)
            return results
