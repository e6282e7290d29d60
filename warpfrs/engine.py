"""The FRS propagation: one lattice on one device, kernels launched per step.

`Engine` owns the lattice (grid, inputs, dt, mapping, constraints) on one device and moves a
distribution K steps with the box probabilities of an input model, keeping the exact accounting
sum(p[k]) + outside[k] = 1 (outside is cumulative; stuck[k] is the mass that could not move in the
move into step k). `collision` sums the FRS over the cells that overlap the ego's planned boxes.

What a run may ask is checked before anything is allocated: the constructor refuses a dt whose
moves carry an index beyond float32's whole numbers (`check_dt`), and `check_budget` refuses a
run that would launch more than `MAX_TRANSFERS` state-input transfers or need more memory than
the device (and the host) has available.
"""
import numpy as np

from warpfrs import support
from warpfrs.collision import Vehicle, half_extents
from warpfrs.constraints import Constraints
from warpfrs.device import available_memory, init_warp, resolve_device
from warpfrs.errors import InputError
from warpfrs.grid import Grid, Inputs
from warpfrs.kernels import collision as collision_kernels
from warpfrs.kernels import lattice, reductions
from warpfrs.kernels import steps as step_kernels
from warpfrs.values import number

MAPPINGS = ("split", "nearest")
KERNELS = ("scatter", "gather")
CHUNK = 1024  # states per partial sum in the deterministic reductions
BUCKETS = 256  # addresses the scatter kernels spread their outside / stuck atomics over
FLOAT32_WHOLE = 2 ** 24  # float32 holds every whole number up to here: a farther index loses its cell
INDEX_LIMIT = 2 ** 31  # the kernels index and count in int32: every index and stamp stays below this
MAX_TRANSFERS = 2e10  # state-input transfers of one run (the paper's grid, K = 5: 1.6e8)
HOST_BYTES_PER_STATE = 32  # p0 in float64, its float32 copy, the CPU's source list, a normal's product


class Engine:
    """One lattice on one device: `run` propagates, `collision` scores an ego plan."""

    def __init__(self, grid: Grid, inputs: Inputs, constraints: Constraints, dt: float,
                 mapping: str = "split", device: str = "cpu"):
        if mapping not in MAPPINGS:
            raise InputError(f"mapping: unknown mapping {mapping!r}; expected one of {', '.join(MAPPINGS)}")
        dt = check_dt(grid, inputs, number(dt, "dt", positive=True))
        device = resolve_device(device, announce=False)
        self.wp = init_warp()
        self.grid, self.inputs, self.constraints = grid, inputs, constraints
        self.dt, self.mapping, self.device = dt, mapping, device
        self.lattice = self._lattice()
        self.tables = {}  # device tables an input model derives from the lattice alone (its last set)
        self._admissible = self._admissible_host = None
        self._no_list = self.wp.zeros(1, dtype=self.wp.int32, device=device)  # placeholders in Sources
        self._no_box = self.wp.zeros(1, dtype=self.wp.vec4i, device=device)
        self._no_plan = self.wp.zeros((1, 1), dtype=self.wp.vec2, device=device)
        self._no_rows = self.wp.zeros((1, 1), dtype=self.wp.int32, device=device)

    def check_budget(self, steps: int, joint: bool = False) -> None:
        """`check_budget` for a run of `steps` moves on this engine's lattice and device."""
        check_budget(self.grid, self.inputs, steps, joint, self.device)

    def _lattice(self):
        wp, g, c = self.wp, self.grid, self.constraints
        L = lattice.Lattice()
        L.lo = wp.vec4(*(a.lo for a in g.axes))
        L.step = wp.vec4(*(a.step for a in g.axes))
        L.n = wp.vec4i(*g.shape)
        L.a_lo = wp.vec2(self.inputs.ax.lo, self.inputs.ay.lo)
        L.a_step = wp.vec2(self.inputs.ax.step, self.inputs.ay.step)
        L.n_a = wp.vec2i(*self.inputs.shape)
        L.dt = self.dt
        L.split = int(self.mapping == "split")
        L.forward, L.acceleration, L.heading = int(c.forward), int(c.acceleration), int(c.heading)
        L.a_max, L.v_switch, L.tan_heading = c.a_max, c.v_switch, float(np.tan(c.heading_max))
        return L

    def admissible_table(self) -> np.ndarray:
        """(nvx, nvy, n_u) bool: input u admissible in each velocity cell (computed once)."""
        if self._admissible_host is None:
            table = self.admissible_device().numpy().T
            self._admissible_host = table.reshape(self.grid.vx.n, self.grid.vy.n, -1).astype(bool)
        return self._admissible_host

    def admissible_device(self):
        """The admissibility table on the device, (n_u, velocity cells) int32 (computed once), laid
        out so that threads of neighbouring velocity cells read neighbouring entries."""
        if self._admissible is None:
            wp, g = self.wp, self.grid
            table = wp.zeros((self.inputs.size, g.vx.n, g.vy.n), dtype=wp.int32, device=self.device)
            wp.launch(step_kernels.admissibility, dim=table.shape, inputs=[self.lattice, table], device=self.device)
            self._admissible = table.reshape((self.inputs.size, g.vx.n * g.vy.n))
        return self._admissible

    def boxes(self, p0: np.ndarray, q_host: np.ndarray, drift=(0.0, 0.0)) -> list:
        """The index boxes of steps 0..K (see `warpfrs.support`) for box probabilities q (K, n_u)
        in a grid frame moving at `drift` (m/s)."""
        adm = self.admissible_table()
        stuck = [(adm * q_k[None, None, :]).sum(axis=2) <= 0 for q_k in q_host]
        return support.boxes(self.grid, self.inputs, self.dt, support.initial_box(p0), stuck, drift)

    def absorber(self, plans=None, vehicle: Vehicle = None, ego: Vehicle = None, velocity=(0.0, 0.0)):
        """The kernels' per-vehicle `Absorb` argument of one vehicle starting at `velocity` (m/s):
        its grid frame (`Grid.drift`) and the first-hit collision mode against the ego's planned
        centres `plans` ((K, 2), in that frame, see `frame_plans`) with the two boxes (default
        4 m x 2 m); `plans` None: the product mode, nothing absorbed."""
        wp = self.wp
        drift, cell = self.grid.drift(velocity)
        if plans is not None:
            plans = np.asarray(plans, dtype=np.float32)
            plans = wp.array(plans.reshape((-1,) + plans.shape[-2:]), dtype=wp.vec2, device=self.device)
        return self.batch_absorber(
            wp.array([half_extents(vehicle or Vehicle(), ego or Vehicle())], dtype=wp.vec2, device=self.device),
            wp.array([drift], dtype=wp.vec2, device=self.device), wp.array([cell], dtype=wp.vec2i, device=self.device),
            plans)

    def batch_absorber(self, half, drift, frame, plans=None):
        """The `Absorb` argument of B vehicles from device arrays the caller keeps (and may refill
        between launches): half (B,) vec2 half extents of the two boxes, drift (B,) vec2 m/s and
        frame (B,) vec2i (`Grid.drift`), plans (B, K) vec2 the ego's centres in each grid frame,
        None for the product mode (nothing absorbed)."""
        A = lattice.Absorb()
        A.half, A.drift, A.frame = half, drift, frame
        A.on, A.ego = (0, self._no_plan) if plans is None else (1, plans)
        return A

    def region_sources(self, lo, n, offsets, x_start, y_start):
        """The kernels' `Sources` over B vehicles' sheared regions (`support.sheared`) from device
        arrays the caller keeps: lo, n (B,) vec4i, offsets (B + 1,) int32 prefix sums of their cells,
        x_start (B, nvx) and y_start (B, nvy) int32 each velocity cell's first position cell."""
        S = lattice.Sources()
        S.lo, S.n, S.offsets, S.listed, S.list = lo, n, offsets, 0, self._no_list
        S.sheared, S.x_start, S.y_start = 1, x_start, y_start
        return S

    def frame_plans(self, plans, drift):
        """Planned ego centres (..., K, 2) given in the road-anchored grid frame, as seen from a
        grid frame moving at `drift` (..., 2) m/s (`Grid.drift` of the vehicle's initial velocity):
        at step k shifted back by drift k dt (nothing in the road frame, whose drift is 0)."""
        plans = np.asarray(plans, dtype=float)
        t = self.dt * np.arange(1, plans.shape[-2] + 1)
        return plans - np.asarray(drift)[..., None, :] * t[:, None]

    def run(self, q, p0: np.ndarray, kernel: str = "scatter", absorb=None):
        """Propagate p0 (grid.shape) with q (K, n_u) on the device.

        Each step launches only over the index box that can hold mass (`boxes`); on the CPU the
        scatter kernel runs over the list of states that carry mass instead. absorb: the
        first-hit mode and the grid frame (`absorber`), or None for the product mode in the road
        frame. Returns (p, outside, stuck,
        hit): p a Warp array (K + 1, n_states) float32 with p[0] = p0, outside and hit
        (cumulative) and stuck float64 NumPy arrays (K + 1,); sum(p[k]) + outside[k] + hit[k] = 1.
        """
        if kernel not in KERNELS:
            raise InputError(f"kernel: unknown kernel {kernel!r}; expected one of {', '.join(KERNELS)}")
        wp, L, dev = self.wp, self.lattice, self.device
        absorb = absorb or self.absorber()
        steps, n_u = q.shape
        assert n_u == self.inputs.size, "q must have one column per input"
        n = self.grid.size
        box = self.boxes(p0, q.numpy(), absorb.drift.numpy()[0])
        p = wp.zeros((steps + 1, n), dtype=wp.float32, device=dev)
        wp.copy(p, wp.array(p0.reshape(1, n).astype(np.float32), dtype=wp.float32, device=dev))
        z = self.normalisers(q)
        if kernel == "scatter":
            tallies = [wp.zeros((1, steps + 1, BUCKETS), dtype=wp.float64, device=dev) for _ in range(3)]
            for k in range(steps):
                self.scatter_step(p.reshape((1,) + p.shape), q.reshape((1,) + q.shape), z.reshape((1,) + z.shape),
                                  *tallies[:2], k, [box[k]], absorb, tallies[2])
            outside, stuck, hit = (t.numpy()[0].sum(axis=1) for t in tallies)
            return p, np.cumsum(outside), stuck, np.cumsum(hit)
        largest = max(support.box_size(b) for b in box)
        leaks = [wp.zeros(largest, dtype=wp.float32, device=dev) for _ in range(3)]  # outside, stuck, hit
        partial = wp.zeros((largest + CHUNK - 1) // CHUNK, dtype=wp.float64, device=dev)
        tally = np.zeros((3, steps + 1))
        for k in range(steps):
            self.gather_step(p[k], q[k], z[k], p[k + 1], box[k + 1], absorb, k + 1, leaks[2])
            src_lo, src_n = box_args(wp, box[k])
            size = support.box_size(box[k])
            wp.launch(step_kernels.leak, dim=size, device=dev,
                      inputs=[L, p[k], q[k], z[k], src_lo, src_n, absorb, leaks[0], leaks[1]])
            for row, count in enumerate((size, size, support.box_size(box[k + 1]) if absorb.on else 0)):
                tally[row, k + 1] = self._deterministic_sum(leaks[row], count, partial)
        return p, np.cumsum(tally[0]), tally[1], np.cumsum(tally[2])

    def normalisers(self, q, z=None):
        """Z (K, velocity cells): each step's admissible box probability per velocity cell, one
        launch for all steps (into z when given)."""
        wp = self.wp
        g = self.grid
        if z is None:
            z = wp.zeros((q.shape[0], g.vx.n * g.vy.n), dtype=wp.float32, device=self.device)
        wp.launch(step_kernels.normaliser, dim=z.shape, inputs=[self.admissible_device(), q, z], device=self.device)
        return z

    def scatter_step(self, p, q, z, outside, stuck, k: int, boxes: list, absorb, hit) -> None:
        """Move k -> k + 1 of B vehicles by the scatter kernel (p[:, k + 1] zeroed by the caller).

        p (B, K + 1, N), q (B, K, n_u), z (B, K, velocity cells), outside / stuck / hit (B, K + 1,
        BUCKETS); boxes: each vehicle's support box at step k; absorb: see `absorber`. On CUDA
        the launch walks the boxes; on the CPU, where each of a state's 63 empty threads costs
        ~13 ns, the states with mass.
        """
        sources, count = self.sources(p[:, k], boxes)
        self.wp.launch(step_kernels.scatter, dim=(count, self.inputs.size), device=self.device,
                       inputs=[self.lattice, p, q, z, outside, stuck, k, sources, absorb, hit])

    def sources(self, p_k, boxes: list) -> tuple:
        """The states a launch over p_k (B, N) covers, and how many: each vehicle's support box
        (from `boxes`) on CUDA, where empty threads are cheap and a list would cost a
        device-to-host sync; the list of states with mass on the CPU, or where no box is given."""
        wp, dev = self.wp, self.device
        S = lattice.Sources()
        S.sheared, S.x_start, S.y_start = 0, self._no_rows, self._no_rows
        if dev == "cpu" or any(box is None for box in boxes):
            lists = [np.flatnonzero(row) for row in p_k.numpy()]
            counts = [len(x) for x in lists]
            S.listed, S.list = 1, wp.array(np.concatenate(lists).astype(np.int32), dtype=wp.int32, device=dev)
            S.lo = S.n = self._no_box
        else:
            lo, n = zip(*(box_args(wp, box) for box in boxes))
            S.lo = wp.array(lo, dtype=wp.vec4i, device=dev)
            S.n = wp.array(n, dtype=wp.vec4i, device=dev)
            counts = [support.box_size(box) for box in boxes]
            S.listed, S.list = 0, self._no_list
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        S.offsets = wp.array(offsets, dtype=wp.int32, device=dev)
        return S, int(offsets[-1])

    def gather_step(self, p_k, q_k, z, p_next, next_box: tuple, absorb, step: int, absorbed) -> None:
        """One move by the gather kernel into p_next (step `step`), over the target cells in
        `next_box`; with `absorb` on, the mass of absorbed cells goes to absorbed[t], t the
        cell's place in the box."""
        wp, L, dev = self.wp, self.lattice, self.device
        lo, n = box_args(wp, next_box)
        wp.launch(step_kernels.gather, dim=support.box_size(next_box), device=dev,
                  inputs=[L, p_k, q_k, z, p_next, lo, n, absorb, step, absorbed])

    def _deterministic_sum(self, values, count: int, partial) -> float:
        chunks = (count + CHUNK - 1) // CHUNK
        self.wp.launch(reductions.chunk_sum, dim=chunks, inputs=[values, count, CHUNK, partial],
                       device=self.device)
        return float(np.sum(partial.numpy()[:chunks]))

    def position_marginal(self, p):
        """Mass per position cell, summed over velocities: Warp array (K + 1, nx * ny)."""
        wp = self.wp
        g = self.grid
        marginal = wp.zeros((p.shape[0], g.x.n * g.y.n), dtype=wp.float32, device=self.device)
        wp.launch(reductions.position_marginal, dim=marginal.shape,
                  inputs=[p, g.vx.n * g.vy.n, marginal], device=self.device)
        return marginal

    def collision(self, marginal, vehicle: Vehicle, ego: Vehicle, plans: np.ndarray) -> np.ndarray:
        """P_k for k = 1..K (float64): mass on cells whose centre overlaps the ego at step k, for
        one plan (K, 2) -> (K,) or G plans (G, K, 2) -> (G, K) of planned ego centres in the grid
        frame (m), all scored on the one FRS `marginal`."""
        wp = self.wp
        plans = np.asarray(plans, dtype=np.float32)
        many = plans.reshape((-1,) + plans.shape[-2:])
        assert many.shape[1:] == (marginal.shape[0] - 1, 2), "one ego position per step"
        p_step = wp.zeros(many.shape[:2], dtype=wp.float32, device=self.device)
        wp.launch(collision_kernels.collision_sum, dim=p_step.shape, device=self.device, inputs=[
            self.lattice, marginal, wp.array(many, dtype=wp.vec2, device=self.device),
            wp.vec2(*half_extents(vehicle, ego)), p_step])
        return p_step.numpy().astype(np.float64).reshape(plans.shape[:-1])


def check_dt(grid: Grid, inputs: Inputs, dt: float) -> float:
    """dt, or InputError when one move of dt can carry a fractional index FLOAT32_WHOLE cells or
    more from the grid (the kernels' float32 index then no longer tells cells apart, and mass is
    lost from the accounting): on a position axis at the fastest admissible velocity (the
    velocity axis' outer edge), on a velocity axis at the largest input."""
    for pos, vel, acc in ((grid.x, grid.vx, inputs.ax), (grid.y, grid.vy, inputs.ay)):
        speed = max(abs(vel.lo - vel.step / 2), abs(vel.hi + vel.step / 2))
        for axis, rate in ((pos, speed), (vel, max(abs(acc.lo), abs(acc.hi)))):
            reach = axis.n + rate * dt / axis.step
            if not reach < FLOAT32_WHOLE:
                raise InputError(f"dt: a move of {dt:g} s reaches {reach:.3g} cells along {axis.name}, beyond the "
                                 f"2^24 where float32 indices lose the cell; use a smaller dt or larger cells")
    return dt


def check_budget(grid: Grid, inputs: Inputs, steps: int, joint: bool = False, device: str = "cpu") -> None:
    """InputError, before anything is allocated, when a run of `steps` moves would launch more than
    MAX_TRANSFERS transfers or need more memory than `device` (a resolved Warp device) or the host
    has available. The message names `steps` when a one-step run fits, else `grid`.

    Bytes: p, (K + 1) x states float32, on the device and (from CUDA) again on the host; the Markov
    baseline's (`joint`) two joint chains, states x inputs float32 each; the admissibility table
    and its host copies, 16 bytes per velocity cell and input; HOST_BYTES_PER_STATE on the host."""
    problem = _over_budget(grid, inputs, steps, joint, device)
    if problem:
        key = "steps" if steps > 1 and _over_budget(grid, inputs, 1, joint, device) is None else "grid"
        raise InputError(f"{key}: {problem}")


def _over_budget(grid: Grid, inputs: Inputs, steps: int, joint: bool, device: str):
    """What a run of `steps` moves exceeds, in words, or None when it fits (see `check_budget`)."""
    n, n_u = grid.size, inputs.size
    transfers = n * n_u * steps
    if transfers > MAX_TRANSFERS:
        return (f"{n:,} states x {n_u:,} inputs x {float(steps):.6g} steps = {transfers:.3g} transfers; "
                f"at most {MAX_TRANSFERS:.3g} per run")
    p = 4 * n * (steps + 1)
    on_device = p + (8 * n * n_u if joint else 0) + 16 * grid.vx.n * grid.vy.n * n_u
    host = p + HOST_BYTES_PER_STATE * n
    needs = {"cpu": on_device + host - p} if device == "cpu" else {device: on_device, "cpu": host}
    return memory_shortfall(needs, f"a run of {steps:,} steps on {n:,} states")


def check_memory(needs: dict, key: str, what: str, error=InputError) -> None:
    """`error` (an InputError) naming `key` when `what` needs more bytes than a device has available;
    `needs` maps Warp devices to bytes."""
    problem = memory_shortfall(needs, what)
    if problem:
        raise error(f"{key}: {problem}")


def memory_shortfall(needs: dict, what: str):
    """The first device of `needs` (device -> bytes) that lacks the memory, in words, or None."""
    for where, need in needs.items():
        have = available_memory(where)
        if need > have:
            return (f"{what} needs {need / 2**30:.3g} GiB of memory on {where}, which has {have / 2**30:.3g} GiB "
                    f"available")
    return None


def box_args(wp, box: tuple) -> tuple:
    """A support box as the (lo, n) vectors the kernels take."""
    lo, hi = box
    return wp.vec4i(*(int(v) for v in lo)), wp.vec4i(*(int(v) for v in hi - lo + 1))
