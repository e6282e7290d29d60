"""How `RealtimeFRS` launches its steps: the knobs that exist for the tests and the benchmarks,
in one value, chosen per device and batch size by `LaunchForm.default`.

Step kernels: `factored` (`kernels/factored.py`: two gathers per step, no atomics; the default on
CUDA) and `scatter` (one thread per state transfer with atomic adds; on the CPU it walks only the
states with mass). On CUDA the factored kernel leaves its first moves (two for one vehicle, one
for a batch) to one scatter launch each over the still small regions (`first_moves.scatter_region`),
which costs less than two gathers. On the CPU the default, `auto`, picks per move: a narrow
mixture (the shipped predictor's are) keeps the support far inside the region, where the scatter
over the states with mass is cheaper; a wide one fills it, where the factored step is.
"""
from dataclasses import dataclass

from warpfrs.errors import InputError

KERNELS = ("factored", "scatter", "auto")
RUN_ONE, RUN_MANY = 1, 4  # cells per thread of the factored step, one vehicle / a batch (the fastest on a GPU)
SCATTER_ONE, SCATTER_MANY = 2, 1  # first moves that the factored kernel leaves to atomics on CUDA (the fastest)


def kernels(device: str) -> tuple:
    """The step kernels `RealtimeFRS` runs on `device` ("auto" chooses on the host: CPU only)."""
    return KERNELS if device == "cpu" else KERNELS[:2]


@dataclass(frozen=True)
class LaunchForm:
    """kernel: "factored", "scatter" or "auto" (per move, the scatter over the states with mass
    when they are few, else factored; the CPU only). boxes: the scatter kernel walks the launch
    regions (its CUDA launch) rather than the states with mass. run: cells per thread of the
    factored step (`factored.specialised`). scatter_moves: how many first moves the factored
    kernel runs as one thread per transfer with atomics (`first_moves.scatter_region`). branchless: the
    factored kernels in their GPU form (loads masked, not skipped). schedule: with kernel "auto",
    a fixed choice per move (True: factored, False: scatter) instead of the cost rule."""

    kernel: str
    boxes: bool
    run: int
    scatter_moves: int
    branchless: bool
    schedule: tuple = None

    def __post_init__(self):
        if self.kernel not in KERNELS:
            raise InputError(f"kernel: unknown real-time kernel {self.kernel!r}; expected one of {', '.join(KERNELS)}")
        if self.scatter_moves < 0:
            raise InputError(f"scatter_moves: the first moves run by atomics must be >= 0, got {self.scatter_moves}")
        if self.schedule is not None and self.kernel != "auto":
            raise InputError("schedule: a choice per move for kernel 'auto' only")

    @classmethod
    def default(cls, device: str, batch: int = 1, kernel: str = None, boxes: bool = None, run: int = None,
                scatter_moves: int = None, branchless: bool = None, schedule=None) -> "LaunchForm":
        """The form `RealtimeFRS` runs on `device` for `batch` vehicles a call, with any knob
        given here in place of its default: kernel "factored" on CUDA, "auto" on the CPU; the
        scatter over regions on CUDA; runs of `RUN_ONE` cells for one vehicle, `RUN_MANY` for a
        batch; on CUDA `SCATTER_ONE` first moves by atomics for one vehicle, `SCATTER_MANY` for a
        batch, none on the CPU; the branchless kernels on CUDA."""
        on_cpu = device == "cpu"
        kernel = kernel or ("auto" if on_cpu else "factored")
        if kernel == "auto" and not on_cpu:
            raise InputError("kernel: 'auto' chooses each step on the host, so it runs on the CPU only")
        if scatter_moves is None:
            scatter_moves = 0 if on_cpu else SCATTER_ONE if batch == 1 else SCATTER_MANY
        return cls(kernel=kernel, boxes=kernel == "factored" or (not on_cpu if boxes is None else bool(boxes)),
                   run=run or (RUN_ONE if batch == 1 else RUN_MANY),
                   scatter_moves=scatter_moves if kernel == "factored" else min(scatter_moves, 0),  # (< 0: refused)
                   branchless=not on_cpu if branchless is None else bool(branchless),
                   schedule=None if schedule is None else tuple(bool(s) for s in schedule))
