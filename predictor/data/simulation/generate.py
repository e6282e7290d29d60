"""``warpfrs data generate``: simulated recordings in highD format, reproducible from one seed.

Recording i (1-based) is simulated from ``np.random.SeedSequence(seed).spawn(n)[i - 1]``; all of
its randomness (layout, arrivals, drivers, MOBIL phases, highway-env's own ``np_random``) comes
from that one stream, so a recording's files depend only on (seed, i, minutes, regime), not on
``--jobs``.
"""
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from predictor.constants import FRAME_RATE
from predictor.data.highd_writer import check_folder, remove_others
from predictor.data.simulation.highd_writer import write_recording
from predictor.data.simulation.recording import REGIMES, draw_layout, simulate
from warpfrs.errors import InputError
from warpfrs.values import number

MINUTES = (0.1, 120.0)   # a recording's length: long enough for a sample (8 s of track), short enough for memory


def check_request(minutes, seed, flag: str = "--minutes") -> None:
    """InputError unless ``minutes`` lies in ``MINUTES`` and ``seed`` is a non-negative integer (what
    ``np.random.SeedSequence`` takes)."""
    if not (number(minutes, flag) >= MINUTES[0] and minutes <= MINUTES[1]):
        raise InputError(f"{flag}: must lie in [{MINUTES[0]:g}, {MINUTES[1]:g}] minutes, got {minutes:g}")
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise InputError(f"--seed: must be a non-negative integer, got {seed}")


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
             regime: str = "free", overwrite: bool = False) -> list[dict]:
    """Write ``recordings`` recordings of ``minutes`` each of ``regime`` traffic into ``out_dir`` (new
    or empty, or any folder with ``overwrite``: ``check_folder``), with a progress bar; at most one
    process per recording. Each file is written atomically; with ``overwrite`` the recordings of an
    earlier run that this one does not write again are removed."""
    check_request(minutes, seed)
    before = check_folder(out_dir, overwrite)
    os.makedirs(out_dir, exist_ok=True)
    results = _simulate_all(out_dir, recordings, minutes, seed, min(jobs, recordings), regime)
    remove_others(out_dir, before, [r["recording"] for r in results])
    return results


def _simulate_all(out_dir, recordings, minutes, seed, jobs, regime) -> list[dict]:
    """The recordings' summaries, simulated in this process (``jobs`` 1) or in ``jobs`` processes."""
    from tqdm import tqdm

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
