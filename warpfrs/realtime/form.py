"""How `RealtimeFRS` launches its steps: the knobs that exist for the tests and the benchmarks,
in one value, chosen per device and batch size by `LaunchForm.default`.

Step kernels: `factored` (`kernels/factored.py`: two gathers per step, no atomics; the default on
CUDA), `scatter` (one thread per state transfer with atomic adds; on the CPU it walks only the
states with mass) and, on the CPU, `compact` (`realtime/compact.py`: each vehicle's K moves in
one thread over the cells with mass, the vehicles spread over the cores; the default there) and
`auto` (per move, the scatter or the factored step, whichever the cost rule finds cheaper). On
CUDA the factored kernel leaves its first moves (two for one vehicle, one for a batch) to one
scatter launch each over the still small regions (`first_moves.scatter_region`), which costs less than
two gathers.
"""
from dataclasses import dataclass

from warpfrs.errors import InputError
from warpfrs.realtime.compact import FLOOR

KERNELS = ("factored", "scatter", "auto", "compact")
ON_THE_CPU = ("auto", "compact")  # kernels that run on the CPU only
RUN_ONE, RUN_MANY = 1, 4  # cells per thread of the factored step, one vehicle / a batch (the fastest on a GPU)
SCATTER_ONE, SCATTER_MANY = 2, 1  # first moves that the factored kernel leaves to atomics on CUDA (the fastest)


def kernels(device: str) -> tuple:
    """The step kernels `RealtimeFRS` runs on `device` ("auto" and "compact": the CPU only)."""
    return KERNELS if device == "cpu" else tuple(k for k in KERNELS if k not in ON_THE_CPU)


@dataclass(frozen=True)
class LaunchForm:
    """kernel: "factored", "scatter" or "auto" (per move, the scatter over the states with mass
    when they are few, else factored; the CPU only). boxes: the scatter kernel walks the launch
    regions (its CUDA launch) rather than the states with mass. run: cells per thread of the
    factored step (`factored.specialised`). scatter_moves: how many first moves the factored
    kernel runs as one thread per transfer with atomics (`first_moves.scatter_region`). branchless: the
    factored kernels in their GPU form (loads masked, not skipped). schedule: with kernel "auto",
    a fixed choice per move (True: factored, False: scatter) instead of the cost rule. floor: with
    kernel "compact", the smallest transfer made (0: every one; `compact.CompactSteps`); threads:
    its launches at once (None: one per core)."""

    kernel: str
    boxes: bool
    run: int
    scatter_moves: int
    branchless: bool
    schedule: tuple = None
    floor: float = FLOOR
    threads: int = None

    def __post_init__(self):
        if self.kernel not in KERNELS:
            raise InputError(f"kernel: unknown real-time kernel {self.kernel!r}; expected one of {', '.join(KERNELS)}")
        if self.scatter_moves < 0:
            raise InputError(f"scatter_moves: the first moves run by atomics must be >= 0, got {self.scatter_moves}")
        if self.schedule is not None and self.kernel != "auto":
            raise InputError("schedule: a choice per move for kernel 'auto' only")

    @classmethod
    def default(cls, device: str, batch: int = 1, kernel: str = None, boxes: bool = None, run: int = None,
                scatter_moves: int = None, branchless: bool = None, schedule=None, floor: float = FLOOR,
                threads: int = None) -> "LaunchForm":
        """The form `RealtimeFRS` runs on `device` for `batch` vehicles a call, with any knob
        given here in place of its default: kernel "factored" on CUDA, "compact" on the CPU; the
        scatter over regions on CUDA; runs of `RUN_ONE` cells for one vehicle, `RUN_MANY` for a
        batch; on CUDA `SCATTER_ONE` first moves by atomics for one vehicle, `SCATTER_MANY` for a
        batch, none on the CPU; the branchless kernels on CUDA."""
        on_cpu = device == "cpu"
        kernel = kernel or ("compact" if on_cpu else "factored")
        if kernel in ON_THE_CPU and not on_cpu:
            raise InputError(f"kernel: {kernel!r} runs on the CPU only")
        if scatter_moves is None:
            scatter_moves = 0 if on_cpu else SCATTER_ONE if batch == 1 else SCATTER_MANY
        return cls(kernel=kernel, boxes=kernel == "factored" or (not on_cpu if boxes is None else bool(boxes)),
                   run=run or (RUN_ONE if batch == 1 else RUN_MANY),
                   scatter_moves=scatter_moves if kernel == "factored" else min(scatter_moves, 0),  # (< 0: refused)
                   branchless=not on_cpu if branchless is None else bool(branchless),
                   schedule=None if schedule is None else tuple(bool(s) for s in schedule), floor=float(floor),
                   threads=threads)
