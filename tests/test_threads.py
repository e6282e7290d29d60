"""Threads: engines and real-time objects own their buffers, so threads with their own objects get
the serial answers; one object entered by two threads at once refuses the second."""
import threading

import numpy as np
import pytest
import random_cases

from warpfrs import Axis, Constraints, Engine, Grid, Initial, Inputs, propagate
from warpfrs.errors import InputError
from warpfrs.realtime import RealtimeFRS, RealtimeMarkov
from warpfrs.realtime.guard import OneCaller

GRID = Grid(Axis(-6, 12, 1, "x"), Axis(-3, 3, 0.5, "y"), Axis(20, 30, 0.4, "vx"), Axis(-1, 1, 0.2, "vy"), "moving")


def work(seed: int) -> tuple:
    """A thread's whole job on objects of its own: P_k of the predicted and Markov real-time paths
    and of the engine, for a few calls with new mixtures."""
    rng = np.random.default_rng(seed)
    engine = Engine(GRID, Inputs.paper(), Constraints(), 0.4, "split", "cpu")
    frs, markov = RealtimeFRS(engine, steps=3, batch=2), RealtimeMarkov(engine, steps=3, batch=2)
    out = []
    for _ in range(4):
        models = [random_cases.random_model(rng, 3, 3) for _ in range(2)]
        states = [[0.0, 0.0, rng.uniform(22, 28), rng.uniform(-0.5, 0.5)] for _ in range(2)]
        plans = [np.stack([rng.uniform(-3, 8, 3), rng.uniform(-2, 2, 3)], axis=1) for _ in range(2)]
        out.append(frs.assess(models, states, plans))
        out.append(markov.assess([(0.0, 0.0)] * 2, states, plans))
        out.append(propagate(models[0], Initial(state=states[0]), plans[0], engine=engine).collision_step)
    return out


def test_threads_with_their_own_objects_give_the_serial_results():
    serial = [work(seed) for seed in (1, 2)]
    threaded = [None, None]

    def run(i):
        threaded[i] = work(i + 1)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(serial, threaded):
        for x, y in zip(a, b):
            np.testing.assert_allclose(x, y, atol=1e-7)


def test_a_second_thread_inside_one_object_is_refused():
    guard = OneCaller("RealtimeFRS")
    inside, release, seen = threading.Event(), threading.Event(), []

    def hold():
        with guard:
            inside.set()
            release.wait(5)

    t = threading.Thread(target=hold)
    t.start()
    inside.wait(5)
    with pytest.raises(InputError, match="RealtimeFRS: already in use by another thread"):
        with guard:
            seen.append("entered")
    release.set()
    t.join()
    with guard:  # free again once the first thread left
        seen.append("entered")
    assert seen == ["entered"]


def test_core_groups_cover_every_vehicle_with_work_once():
    from warpfrs.realtime import cores

    work = np.cumsum([0, 5, 0, 5, 10, 30, 0])                 # vehicles 0..5; 1 and 5 have none
    for count in (1, 2, 3, 8):
        parts = cores.groups(work, count)
        covered = [b for first, n in parts for b in range(first, first + n)]
        assert len(parts) <= count and covered == sorted(set(covered))
        assert {0, 2, 3, 4} <= set(covered) and all(work[first + n] > work[first] for first, n in parts)
    assert cores.groups(work, 2) == [(0, 4), (4, 2)]          # 20 cells, then the 30 of vehicle 4
    done = []
    cores.run(lambda first, n: done.append((first, n)), [(0, 2), (2, 3)])
    assert sorted(done) == [(0, 2), (2, 3)]
