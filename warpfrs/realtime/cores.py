"""The CPU's cores for the real-time paths: Warp runs a CPU launch's threads one after another, but
a launch releases the interpreter lock, so launches from several Python threads run at once. A
call's vehicles are split into one contiguous group per core, each group launched from its own
thread (the calling thread takes the first); each vehicle has its own rows of every buffer, so
the groups share nothing they write."""
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

_POOL = {}  # the process' worker threads by count, made on first use


def threads(batch: int, wanted: int = None) -> int:
    """Launches to run at once for `batch` vehicles: `wanted` (default the cores this process may
    run on), at most one per vehicle."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(wanted or cores or 1, batch))


def groups(work: np.ndarray, count: int) -> list:
    """(first vehicle, vehicles) of at most `count` contiguous groups of about equal work, from the
    vehicles' cumulative work `work` (B + 1,), starting at 0; groups without work are left out."""
    cuts = np.searchsorted(work, work[-1] * np.arange(1, count) / count, side="right") - 1
    bounds = np.unique(np.concatenate([[0], cuts, [len(work) - 1]]))
    return [(int(lo), int(hi - lo)) for lo, hi in zip(bounds[:-1], bounds[1:]) if work[hi] > work[lo]]


def run(task, parts: list) -> None:
    """task(*part) for every part of `parts`, the first on the calling thread and the others at once
    on the process' worker threads."""
    helpers = len(parts) - 1
    if helpers > 0 and helpers not in _POOL:
        _POOL[helpers] = ThreadPoolExecutor(helpers, thread_name_prefix="warpfrs-cpu")
    pending = [_POOL[helpers].submit(task, *part) for part in parts[1:]]
    for part in parts[:1]:
        task(*part)
    for job in pending:
        job.result()
