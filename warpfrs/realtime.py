"""Repeated FRS + collision for one or many vehicles at a time, as a safety loop runs it.

`RealtimeFRS` allocates every buffer once for a batch of B vehicles. A call stages their
mixtures, initial cells, ego plans and launch regions in one packed buffer of pinned memory
(which its first launch copies to the device), runs the box probabilities, K steps and the
collision sums of all B in one launch each, and reads back only P_k (its last launch writes them
into pinned memory). A step launches over each vehicle's sheared region (`support.sheared`: a
velocity box with a position row per velocity cell), which is data (per-vehicle bounds, row
starts and prefix sums of the sizes), so on CUDA the whole call, read-back included, is one CUDA
graph, recaptured only when the regions outgrow the launch sizes it was captured with.

Step kernels: `factored` (`kernels/factored.py`: two gathers per step, no atomics; the default on
CUDA) and `scatter` (one thread per state transfer with atomic adds; on the CPU it walks only the
states with mass). On CUDA the factored kernel leaves its first moves (two for one vehicle, one
for a batch) to one scatter launch each over the still small regions (`steps.scatter_region`),
which costs less than two gathers. On the CPU the default, `auto`, picks per move: a narrow
mixture (the shipped predictor's are) keeps the support far inside the region, where the scatter
over the states with mass is cheaper; a wide one fills it, where the factored step is.

The regions are planned without the step's box probabilities, assuming that only velocity cells
with no admissible input at all can be stuck; they then depend on a vehicle's initial cells
alone and are cached per initial box. If a call finds a cell that cannot move in a step whose
region did not allow for it (all its admissible inputs had q = 0), that vehicle is recomputed
with the engine's exact boxes, so the answer never depends on the shortcut.
"""
import numpy as np

from warpfrs.batching import Packed as _Packed
from warpfrs.batching import Plans as _Plans
from warpfrs.batching import check_call, initial_boxes, velocity_sources
from warpfrs.collision import Vehicle, check_mode, half_extents
from warpfrs.engine import BUCKETS, Engine, check_memory
from warpfrs.errors import BatchTooLarge, InputError, finite
from warpfrs.guard import OneCaller
from warpfrs.initial import Initial, point_cells
from warpfrs.kernels import collision as collision_kernels
from warpfrs.kernels import lattice, reductions, staging
from warpfrs.kernels import steps as step_kernels
from warpfrs.models import BoxIntegrals, PredictedModel
from warpfrs.values import integer

MAX_CELLS = 16  # initial cells of a known state (two per axis under the split mapping)
KERNELS = ("factored", "scatter", "auto")
RUN_ONE, RUN_MANY = 1, 4  # cells per thread of the factored step, one vehicle / a batch (measured on an H100)
SCATTER_ONE, SCATTER_MANY = 2, 1  # first moves that the factored kernel leaves to atomics on CUDA (measured on an H100)
AUTO_SCATTER_US, AUTO_FACTORED_US = 4.9, 0.17  # CPU cost per state with mass / per region cell (see `_factored_now`)
# a mid region's x and vx come from the source region, its y and vy from the target region
_LATERAL = np.array([0, 1, 0, 1], dtype=bool)


def kernels(device: str) -> tuple:
    """The step kernels `RealtimeFRS` runs on `device` ("auto" chooses on the host: CPU only)."""
    return KERNELS if device == "cpu" else KERNELS[:2]


class RealtimeFRS:
    """FRS + collision probability of up to `batch` vehicles per call, preallocated, graphed on CUDA."""

    def __init__(self, engine: Engine, steps: int, modes: int = 3, batch: int = 1, vehicle: Vehicle = None,
                 ego: Vehicle = None, kernel: str = None, boxes: bool = None, run: int = None,
                 scatter_moves: int = None, branchless: bool = None, schedule=None, collision: str = "product"):
        """kernel: "factored" (the default on CUDA), "scatter", or "auto" (the default on the CPU:
        per move, the scatter over the states with mass when they are few, else factored).
        boxes: let the scatter kernel walk the launch regions (its CUDA launch, the default there)
        rather than the states with mass; the tests use it to run that launch on the CPU.
        run: cells per thread of the factored step (see `factored.specialised`); by default
        `RUN_ONE` for one vehicle, `RUN_MANY` for a batch. scatter_moves: how many first moves the
        factored kernel runs as one thread per transfer with atomics (`steps.scatter_region`),
        one launch instead of two where the regions are still small; by default on CUDA
        `SCATTER_ONE` for one vehicle, `SCATTER_MANY` for a batch, none on the CPU.
        branchless: build the factored kernels in their GPU form (loads masked, not skipped; see
        `factored.specialised`); by default on CUDA only. schedule: with kernel "auto", a fixed
        choice per move (True: factored, False: scatter) instead of the cost rule; the tests use
        these two to run every form on the CPU. collision: "product" (P_k the overlapping mass
        of each step, summed after the steps) or "first_hit" (the overlapping mass absorbed as
        each step is written; P_k the first-hit mass)."""
        self.collision = check_mode(collision)
        self._caller = OneCaller("RealtimeFRS")
        steps = integer(steps, "steps")
        modes = integer(modes, "modes")
        batch = integer(batch, "batch")
        on_cpu = engine.device == "cpu"
        self.kernel = kernel or ("auto" if on_cpu else "factored")
        if self.kernel not in KERNELS:
            raise InputError(f"kernel: unknown real-time kernel {self.kernel!r}; expected one of {', '.join(KERNELS)}")
        if self.kernel == "auto" and not on_cpu:
            raise InputError("kernel: 'auto' chooses each step on the host, so it runs on the CPU only")
        self.engine, self.steps, self.modes, self.batch = engine, steps, modes, batch
        self.branchless = not on_cpu if branchless is None else bool(branchless)
        if schedule is not None and (self.kernel != "auto" or len(schedule) != steps):
            raise InputError(f"schedule: a choice per move ({steps}) for kernel 'auto' only")
        self.schedule = None if schedule is None else tuple(bool(s) for s in schedule)
        self.run = run or (RUN_ONE if batch == 1 else RUN_MANY)
        if scatter_moves is None:
            scatter_moves = 0 if on_cpu else SCATTER_ONE if batch == 1 else SCATTER_MANY
        if scatter_moves < 0:
            raise InputError(f"scatter_moves: the first moves run by atomics must be >= 0, got {scatter_moves}")
        self.scatter_moves = min(scatter_moves, steps) if self.kernel == "factored" else 0
        self.use_boxes = self.kernel == "factored" or (not on_cpu if boxes is None else boxes)
        self.vehicle, self.ego_size = vehicle or Vehicle(), ego or Vehicle()
        wp, dev = engine.wp, engine.device
        self.wp = wp
        B, K, n, n_u = batch, steps, engine.grid.size, engine.inputs.size
        nvel = engine.grid.vx.n * engine.grid.vy.n
        per_vehicle = n * max(K + 1, 2 * engine.inputs.ax.n)  # entries of p, and of h with room to grow
        if B * per_vehicle >= 2 ** 31:  # the step kernels index p and h in 32 bits
            raise BatchTooLarge(f"batch: {B} vehicles exceed the kernels' 32-bit indexing on this grid; "
                             f"split the batch (at most {(2 ** 31 - 1) // per_vehicle} a call)")
        engine.check_budget(steps)
        shares = B * K * n_u * nvel if self.kernel != "scatter" else 0
        check_memory({dev: 4 * (2 * B * per_vehicle + shares)}, "batch", f"a batch of {B} vehicles x {K} steps",
                     BatchTooLarge)
        self._in = _Packed(wp, dev, {
            "weights": (wp.float64, (B * K, modes)), "mean": (wp.float64, (B * K, modes, 2)),
            "std": (wp.float64, (B * K, modes, 2)), "rho": (wp.float64, (B * K, modes)),
            "cell_mass": (wp.float32, (B * MAX_CELLS,)), "ego": (wp.vec2, (B, K)), "half": (wp.vec2, (B,)),
            "drift": (wp.vec2, (B,)), "frame": (wp.vec2i, (B,)),
            "cell_index": (wp.int32, (B * MAX_CELLS,)), "foreseen": (wp.int32, (B * K,)),
            "box_lo": (wp.vec4i, (K + 1, B)), "box_n": (wp.vec4i, (K + 1, B)), "offsets": (wp.int32, (K + 1, B + 1)),
            "x_start": (wp.int32, (K + 1, B, engine.grid.vx.n)), "y_start": (wp.int32, (K + 1, B, engine.grid.vy.n)),
            "mid_lo": (wp.vec4i, (K, B)), "mid_n": (wp.vec4i, (K, B)), "mid_offsets": (wp.int32, (K, B + 1)),
            "runs": (wp.int32, (K + 1, B + 1)), "mid_runs": (wp.int32, (K, B + 1))})
        self.q = wp.zeros((B * K, n_u), dtype=wp.float32, device=dev)
        self._boxes = BoxIntegrals(engine.inputs, B * K, modes, dev)
        self.z = wp.zeros((B * K, nvel), dtype=wp.float32, device=dev)
        self.p = wp.zeros((B, K + 1, n), dtype=wp.float32, device=dev)
        # read back as one block (`staging.read_back`): P_k, the stuck mass of each step, unforeseen
        # stuck cells per step
        self.summary = wp.zeros((B, 3 * K), dtype=wp.float64, device=dev)
        self._summary_flat = self.summary.reshape((B * 3 * K,))
        self._summary_host = wp.zeros((B, 3 * K), dtype=wp.float64, device="cpu", pinned=dev != "cpu")
        self._summary = self._summary_host.numpy()
        self._summary_out = wp.array(ptr=self._summary_host.ptr, shape=(B * 3 * K,), dtype=wp.float64, device=dev)
        self._absorb = engine.absorber()
        self._absorb.half, self._absorb.drift = self._in.views["half"], self._in.views["drift"]
        self._absorb.frame = self._in.views["frame"]
        if self.collision == "first_hit":  # against the staged plans
            self._absorb.on, self._absorb.ego = 1, self._in.views["ego"]
        self._last = (0, None, {})  # the last call's count, states and exactly recomputed vehicles
        self._p_flat = self.p.reshape((B * (K + 1) * n,))
        if self.kernel != "scatter":  # the factored step: its kernels, tables and shares q(u) / Z(v)
            self._kernels, self._bits = self._specialised()
            self._tables = velocity_sources(engine)
            self._c = wp.zeros(B * K * n_u * nvel, dtype=wp.float32, device=dev)
        if self.kernel != "factored":  # the scatter's off-grid, stuck and absorbed mass, spread over buckets
            self.outside, self.stuck, self.hit = (wp.zeros((B, K + 1, BUCKETS), dtype=wp.float64, device=dev)
                                                  for _ in range(3))
        self._stuck_cells = [~engine.admissible_table().any(axis=2)] * K
        self._plans = _Plans(engine, self._stuck_cells)
        self._strides = np.cumprod((engine.grid.shape[1:] + (1,))[::-1])[::-1]  # flat index of (ix, iy, ivx, ivy)
        self._vehicle_offsets = np.arange(B) * (K + 1) * n
        self._capacity = None  # threads per launch the current graph (or plan) was sized for
        self._h = None  # the factored kernel's intermediate, sized with the capacity
        self._graph = None
        self._staged = (None, None, None)  # initial boxes (bytes of `first`), their plan and launch sizes, as staged

    def __call__(self, model: PredictedModel, state, ego_positions) -> np.ndarray:
        """P_k (K,) float64 of one vehicle at `state` (x, y, vx, vy) following `model`, against the
        ego's planned centres `ego_positions` (K, 2) in the grid frame."""
        return self.assess([model], [state], [ego_positions])[0]

    def assess(self, models: list, states: list, ego_positions, vehicles: list = None) -> np.ndarray:
        """P_k (len(models), K) float64 for up to `batch` vehicles, each in its own grid frame;
        vehicles: each one's box (default: the constructor's `vehicle`), scored against the ego's.

        The host side is vectorised over the vehicles and runs once per call, before the launches."""
        with self._caller:
            return self._assess(models, states, ego_positions, vehicles)

    def _assess(self, models, states, ego_positions, vehicles) -> np.ndarray:
        e, K, B = self.engine, self.steps, self.batch
        states, plans, vehicles = check_call("RealtimeFRS", "models", models, states, ego_positions, vehicles, B, K,
                                             self.vehicle)
        count = len(states)
        for b, m in enumerate(models):
            if not isinstance(m, PredictedModel) or m.weights.shape != (K, self.modes):
                raise InputError(f"models[{b}]: expected a PredictedModel of {K} steps x {self.modes} maneuvers")
        host, rows, cells = self._in.host, count * K, count * MAX_CELLS
        for name in ("weights", "mean", "std", "rho"):
            host[name][:rows] = np.concatenate([getattr(m, name) for m in models])      # (count K, M, ...)
        index, weight = point_cells(e.grid, e.mapping, states)                 # (count, 16, 4), (count, 16)
        flat = index @ self._strides + self._vehicle_offsets[:count, None]
        host["cell_index"][:cells] = np.where(weight > 0, flat, -1).ravel()
        host["cell_mass"][:cells] = weight.ravel()
        drift, frame = e.grid.drift(states[:, 2:])                            # (count, 2) m/s, cells
        plans = e.frame_plans(plans, drift)                                    # as each grid frame sees them
        host["ego"][:count] = plans
        host["half"][:count] = [half_extents(v, self.ego_size) for v in vehicles]
        host["drift"][:count], host["frame"][:count] = drift, frame
        if count < B:  # unused slots: no initial cells, nothing to place
            host["cell_index"][cells:] = -1
        first = initial_boxes(index, weight, frame)                            # (count, 10)
        if first.tobytes() != self._staged[0]:  # else the packed inputs hold this call's regions already
            plan = self._plans.get(first)
            self._staged = (first.tobytes(), plan, self._stage_regions(*plan))
        _, plan, sizes = self._staged
        if self._capacity is None or np.any(sizes > self._capacity):
            grown = sizes if self._capacity is None else np.maximum(sizes, (1.25 * self._capacity).astype(np.int64))
            self._resize(grown)
        self.replay()
        self.wp.synchronize_device(e.device)
        summary = self._summary[:count]
        p_step = summary[:, :K].copy()
        unforeseen = ~plan[-1] & ((summary[:, K:2 * K] > 0) | (summary[:, 2 * K:] > 0))
        exact = {int(b): self._exact(b, states[b], plans[b], vehicles[b])
                 for b in np.flatnonzero(unforeseen.any(axis=1))}
        for b, (pk, _) in exact.items():
            p_step[b] = pk
        self._last = (count, states, exact)
        return finite(p_step)

    def marginals(self) -> np.ndarray:
        """The last call's FRS summed over velocities, (count, K + 1, nx, ny) float64: steps
        0..K of each vehicle in its grid frame (in the first-hit mode, what was not absorbed).
        Read over the call's regions only (one launch); on demand, not part of the call."""
        with self._caller:
            return self._marginals()

    def _marginals(self) -> np.ndarray:
        e, wp = self.engine, self.wp
        count, _, exact = self._last
        g = e.grid
        marginal = wp.zeros((self.batch, self.steps + 1, g.x.n * g.y.n), dtype=wp.float32, device=e.device)
        wp.launch(reductions.region_marginal, dim=(self.batch, self.steps + 1, g.vx.n * g.vy.n), device=e.device,
                  inputs=[e.lattice, self.p, self._all_regions(), marginal])
        out = marginal.numpy()[:count].astype(np.float64).reshape(count, self.steps + 1, g.x.n, g.y.n)
        for b, (_, frs) in exact.items():
            out[b] = frs
        return out

    def _stage_regions(self, lo, n, x_start, y_start, foreseen) -> np.ndarray:
        """Write the regions of steps 0..K, the factored kernel's mid regions and the prefix
        sums of their cells and of the factored step's runs; returns those totals, the sizes
        that the launches need (see `_sizes`; vehicles past the count get empty regions)."""
        from warpfrs.kernels.factored import run_counts

        host, count, K = self._in.host, len(lo), self.steps
        host["foreseen"][:count * K] = foreseen.ravel()
        host["box_lo"][:, :count] = lo.transpose(1, 0, 2)
        host["box_n"][:, :count] = n.transpose(1, 0, 2)
        host["x_start"][:, :count] = x_start.transpose(1, 0, 2)
        host["y_start"][:, :count] = y_start.transpose(1, 0, 2)
        host["mid_lo"][:, :count] = np.where(_LATERAL, lo[:, 1:], lo[:, :-1]).transpose(1, 0, 2)
        host["mid_n"][:, :count] = np.where(_LATERAL, n[:, 1:], n[:, :-1]).transpose(1, 0, 2)
        if count < self.batch:
            for name in ("box_n", "mid_n"):
                host[name][:, count:] = 0
        totals = []
        for counts, offsets in ((np.prod(host["box_n"], axis=2), host["offsets"]),
                                (np.prod(host["mid_n"], axis=2), host["mid_offsets"]),
                                (run_counts(host["box_n"], self.run, 0), host["runs"]),
                                (run_counts(host["mid_n"], self.run, 1), host["mid_runs"])):
            np.cumsum(counts, axis=1, out=offsets[:, 1:])
            totals.append(offsets[:, -1])
        return np.concatenate(totals).astype(np.int64)

    def _sizes(self, name: str, k: int) -> int:
        """The capacity of one launch: the cells of step k's regions ("cells"), of the move from
        step k's mid regions ("mid"), or the factored step's runs over them ("runs", "mid_runs")."""
        K = self.steps
        start = {"cells": 0, "mid": K + 1, "runs": 2 * K + 1, "mid_runs": 3 * K + 2}[name]
        return int(self._capacity[start + k])

    def region_sizes(self) -> np.ndarray:
        """States in each staged vehicle's launch region at steps 0..K, (batch, K + 1)."""
        return np.prod(self._in.host["box_n"], axis=2).T

    def _exact(self, b: int, state, plan, vehicle: Vehicle) -> tuple:
        """Vehicle b's P_k (K,) and position marginals (K + 1, nx, ny) recomputed with the
        engine's exact (box-probability-aware) boxes; plan: (K, 2) as its grid frame sees it."""
        e, K, g = self.engine, self.steps, self.engine.grid
        b = int(b)
        p0 = Initial(state=tuple(state)).distribution(e.grid, e.mapping)
        first_hit = self.collision == "first_hit"
        absorb = e.absorber(plan if first_hit else None, vehicle, self.ego_size, tuple(state[2:]))
        p, _, _, hit = e.run(self.q[b * K:(b + 1) * K], p0, "scatter", absorb)
        marginal = e.position_marginal(p)
        frs = marginal.numpy().astype(np.float64).reshape(K + 1, g.x.n, g.y.n)
        if first_hit:
            return np.diff(hit), frs
        return e.collision(marginal, vehicle, self.ego_size, plan), frs

    def replay(self) -> None:
        """Run the batch on the staged inputs (its first kernel copies them to the device; its last
        writes the summary back to pinned memory): the graph on CUDA."""
        if self._graph is not None:
            self.wp.capture_launch(self._graph)
        else:
            self._launch()

    def _resize(self, capacity: np.ndarray) -> None:
        """Size the launches (and the factored intermediate) for `capacity` threads; recapture."""
        self._capacity = capacity
        if self.kernel != "scatter":
            self._h = self.wp.zeros(self.engine.inputs.ax.n * int(capacity[self.steps + 1:2 * self.steps + 1].max()),
                                    dtype=self.wp.float32, device=self.engine.device)  # ax rows of columns
        self._graph = None
        if self.engine.device.startswith("cuda") and self.use_boxes:  # (the states-with-mass launch syncs)
            self._launch()  # compile and load every kernel before capturing
            with self.wp.ScopedCapture(device=self.engine.device) as capture:
                self._launch()
            self._graph = capture.graph

    def _specialised(self) -> tuple:
        """The step kernels built for this input shape (`factored.specialised`) and the bit rows
        of admissible inputs they read."""
        from warpfrs.kernels import factored

        e = self.engine
        if e.inputs.ax.n > factored.MAX_AX:
            raise InputError(f"inputs.ax: the real-time kernels take at most {factored.MAX_AX} rows, got "
                             f"{e.inputs.ax.n}")
        table = e.admissible_table().reshape(-1, e.inputs.ax.n, e.inputs.ay.n).transpose(1, 2, 0)
        bits = self.wp.array(factored.admissible_rows(table), dtype=self.wp.int32, device=e.device)
        return factored.specialised(e.inputs.ax.n, e.inputs.ay.n, self.branchless, self.run), bits

    def _sources(self, k: int, mid: bool = False):
        """The kernels' Sources struct over step k's regions, or (mid) the factored kernel's mid
        regions of the move from step k: x and vx of step k's region, y and vy of step k + 1's."""
        views = self._in.views
        S = lattice.Sources()
        prefix = "mid_" if mid else "box_"
        S.lo, S.n = views[prefix + "lo"][k], views[prefix + "n"][k]
        S.offsets = views["mid_offsets" if mid else "offsets"][k]
        S.listed, S.list = 0, self.engine._no_list
        S.sheared, S.x_start, S.y_start = 1, views["x_start"][k], views["y_start"][k + 1 if mid else k]
        return S

    def _all_regions(self):
        """Every step's regions in one Sources struct, row k * B + b (for the collision sums)."""
        views, B, K = self._in.views, self.batch, self.steps
        S = lattice.Sources()
        S.lo, S.n = views["box_lo"].reshape(((K + 1) * B,)), views["box_n"].reshape(((K + 1) * B,))
        S.offsets, S.listed, S.list = views["offsets"][0], 0, self.engine._no_list
        S.sheared = 1
        S.x_start = views["x_start"].reshape(((K + 1) * B, self.engine.grid.vx.n))
        S.y_start = views["y_start"].reshape(((K + 1) * B, self.engine.grid.vy.n))
        return S

    def _launch(self) -> None:
        e, wp = self.engine, self.wp
        L, dev = e.lattice, e.device
        B, K, n_u = self.batch, self.steps, e.inputs.size
        v, staged = self._in.views, self._in.staged
        scatters = self.kernel != "factored"
        if scatters:
            for arr in (self.p, self.outside, self.stuck, self.hit):
                arr.zero_()
        words = self._in.words
        wp.launch(staging.place, dim=max(B * MAX_CELLS, self.summary.size, words[0].size), device=dev,
                  inputs=[self._p_flat, staged["cell_index"], staged["cell_mass"], self._summary_flat, *words])
        self._boxes.launch(v["weights"], v["mean"], v["std"], v["rho"], self.q)
        if self.kernel == "scatter":
            e.normalisers(self.q, self.z)
        else:  # Z and the factored step's shares (and the first scatter move's target cleared)
            clear = 1 if self.scatter_moves else -1  # step 1, move 0's target, cleared by a row more
            wp.launch(self._kernels[0], dim=(self.z.shape[0] + int(clear > 0), e.inputs.ay.n, self.z.shape[1]),
                      device=dev, inputs=[self._bits, self.q, self.z, self._c, L, self.p, self._sources(1), clear])
        q = self.q.reshape((B, K, n_u))
        z = self.z.reshape((B, K, self.z.shape[1]))
        for k in range(K):
            if self._factored_now(k):
                self._factored_step(k, q, z)
            else:
                self._scatter_step(k, q, z)
        if self.kernel != "scatter":
            self._unforeseen()
        if self.collision == "product":  # (first_hit absorbed P_k as the steps were written)
            wp.launch(collision_kernels.collision_direct, dim=(B, K, e.grid.vx.n * e.grid.vy.n), device=dev,
                      inputs=[L, self.p, v["ego"], self._all_regions(), v["half"], self.summary])
        if scatters:
            wp.launch(reductions.summarise, dim=self.stuck.shape, inputs=[self.stuck, self.hit, self.summary],
                      device=dev)
        wp.launch(staging.read_back, dim=self.summary.size, inputs=[self._summary_flat, self._summary_out], device=dev)

    def _factored_now(self, k: int) -> bool:
        """Whether move k runs the factored step. "auto" (the CPU) compares the two costs measured
        on the CPU: the scatter ~4.9 us per state with mass, the factored step ~0.17 us per cell
        of its mid and target regions; a narrow mixture keeps the support far inside the region."""
        if self.kernel != "auto":
            return self.kernel == "factored" and k >= self.scatter_moves
        if self.schedule is not None:
            return self.schedule[k]
        live = np.count_nonzero(self.p.numpy()[:, k])
        cells = int(self._in.host["mid_offsets"][k, -1] + self._in.host["offsets"][k + 1, -1])
        return live * AUTO_SCATTER_US >= cells * AUTO_FACTORED_US

    def _unforeseen(self) -> None:
        from warpfrs.kernels import factored

        self.wp.launch(factored.unforeseen, dim=self.z.shape, device=self.engine.device,
                       inputs=[self.engine.lattice, self.p, self.z, self._all_regions(), self._in.views["foreseen"],
                               self.steps, self.summary])

    def _factored_step(self, k: int, q, z) -> None:
        wp, dev, L = self.wp, self.engine.device, self.engine.lattice
        _, lateral, longitudinal = self._kernels
        vx_moves, vx_shares, vy_moves, vy_shares = self._tables
        src, dst, mid = self._sources(k), self._sources(k + 1), self._sources(k, mid=True)
        views = self._in.views
        wp.launch(lateral, dim=self._sizes("mid_runs", k), device=dev,
                  inputs=[L, self._p_flat, self._c, k, self.steps, src, mid, views["mid_runs"][k], vy_moves, vy_shares,
                          self._h, self._absorb])
        wp.launch(longitudinal, dim=self._sizes("runs", k + 1), device=dev,
                  inputs=[L, self.p, z, k, src, mid, dst, views["runs"][k + 1], vx_moves, vx_shares, self._h,
                          self.summary, self._absorb])

    def _scatter_step(self, k: int, q, z) -> None:
        e, wp = self.engine, self.wp
        if self.kernel == "factored":  # one of its first moves: onto a region cleared beforehand
            then = k + 2 if k + 1 < self.scatter_moves else -1  # the next such move's target
            sources = rows = self._sizes("cells", k)
            if then > 0:  # and rows of threads enough to clear that target in one pass
                rows += -(-self._sizes("cells", then) // e.inputs.size)
            wp.launch(step_kernels.scatter_region, dim=(rows, e.inputs.size), device=e.device,
                      inputs=[e.lattice, self.p, q, z, k, self._sources(k), sources, self._sources(max(then, 0)), then,
                              rows, self._absorb, self.summary])
        elif not self.use_boxes:  # the engine's CPU launch: the states with mass, no fixed capacity
            e.scatter_step(self.p, q, z, self.outside, self.stuck, k, [None] * self.batch, self._absorb, self.hit)
        else:
            wp.launch(step_kernels.scatter, dim=(self._sizes("cells", k), e.inputs.size), device=e.device,
                      inputs=[e.lattice, self.p, q, z, self.outside, self.stuck, k, self._sources(k), self._absorb,
                              self.hit])
