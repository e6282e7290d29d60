"""Warp start-up, device choice ("auto", "cpu", "cuda", "cuda:N") and the memory a device has left."""
import os
import sys
import tempfile

from warpfrs.errors import InputError

DEVICE_CHOICES = "auto, cpu, cuda or cuda:N"
_READY = False  # set once Warp is initialised


def init_warp():
    """Import and initialise Warp quietly; returns the module.

    Warp's native code prints a "CUDA driver not found" line on machines without a GPU; that line
    is dropped (the choice of device is reported by `resolve_device` instead), other output kept.
    """
    import warp as wp

    global _READY
    if _READY:
        return wp
    wp.config.log_level = wp.LOG_WARNING
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as captured:
        os.dup2(captured.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        captured.seek(0)
        text = captured.read().decode(errors="replace")
    for line in text.splitlines():
        if "CUDA driver" not in line and line.strip():
            print(line, file=sys.stderr)
    _READY = True
    return wp


def resolve_device(name: str = "auto", announce: bool = True) -> str:
    """The Warp device string for `name`; "auto" picks CUDA when present, else the CPU.

    Raises InputError for an unknown device or a CUDA device that this machine lacks.
    """
    if not isinstance(name, str) or not (name in ("auto", "cpu", "cuda") or name.startswith("cuda:")):
        raise InputError(f"device: unknown device {name!r}; expected {DEVICE_CHOICES}")
    if name.startswith("cuda:") and not name[5:].isdigit():
        raise InputError(f"device: unknown device {name!r}; expected {DEVICE_CHOICES}")
    wp = init_warp()
    if name == "auto":
        chosen = "cuda:0" if wp.is_cuda_available() else "cpu"
        if announce:
            print(f"warpfrs: running on {chosen} ({wp.get_device(chosen).name})", file=sys.stderr)
        return chosen
    if name == "cpu":
        return "cpu"
    if not wp.is_cuda_available():
        raise InputError(f"device: {name!r} requested but no CUDA device is available")
    index = 0 if name == "cuda" else int(name[5:])
    if index >= wp.get_cuda_device_count():
        raise InputError(f"device: {name!r} requested but only {wp.get_cuda_device_count()} CUDA device(s) exist")
    return f"cuda:{index}"


def available_memory(device: str = "cpu") -> int:
    """Bytes a run may still allocate on `device` (a resolved Warp device string): the host's
    MemAvailable (Linux; elsewhere the free physical pages), or a CUDA device's free memory plus
    what Warp's memory pool holds for reuse (the driver counts it as used; at most the pool's
    release threshold, and at most its peak use less its current use)."""
    if device != "cpu":
        wp = init_warp()
        free = wp.get_device(device).free_memory
        if wp.is_mempool_enabled(device):
            free += min(wp.get_mempool_release_threshold(device),
                        wp.get_mempool_used_mem_high(device) - wp.get_mempool_used_mem_current(device))
        return int(free)
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
