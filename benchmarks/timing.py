"""How the benchmarks time a call: wall time around a device synchronisation, the process's CPU
time (what a shared machine's load does not inflate) and, on CUDA, the device time of a call's
kernels and copies."""
import statistics
import time


def timed(fn, repeat: int, sync) -> list:
    """Wall times in ms of `repeat` calls of fn, each followed by a device synchronisation."""
    times = []
    for _ in range(repeat):
        sync()
        start = time.perf_counter()
        fn()
        sync()
        times.append((time.perf_counter() - start) * 1e3)
    return times


def process_ms(fn, repeat: int) -> list:
    """The process times (ms, CPU time of this process) of `repeat` calls of fn."""
    times = []
    for _ in range(repeat):
        start = time.process_time()
        fn()
        times.append((time.process_time() - start) * 1e3)
    return times


def device_ms(fn, wp, device: str, repeat: int) -> float:
    """The median over `repeat` calls of fn of the device time of its kernels and copies (CUDA)."""
    times = []
    for _ in range(repeat):
        wp.timing_begin(cuda_filter=wp.TIMING_ALL)
        fn()
        wp.synchronize_device(device)
        times.append(sum(r.elapsed for r in wp.timing_end()))
    return statistics.median(times)
