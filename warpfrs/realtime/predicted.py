"""Repeated FRS + collision of the predicted model for one or many vehicles at a time, as a safety
loop runs it.

`RealtimeFRS` stages each call's mixtures, initial cells, ego plans and launch regions
(`base.Realtime`), runs the box probabilities, K steps and the collision sums of all B vehicles in
one launch each, and reads back only P_k. A step launches over each vehicle's sheared region
(`support.sheared`: a velocity box with a position row per velocity cell), which is data
(per-vehicle bounds, row starts and prefix sums of the sizes), so on CUDA the whole call,
read-back included, is one CUDA graph. How the steps launch (which kernel, runs, first moves by
atomics) is a `form.LaunchForm`.

The regions are planned without the step's box probabilities, assuming that only velocity cells
with no admissible input at all can be stuck; they then depend on a vehicle's initial cells
alone and are cached per initial box. If a call finds a cell that cannot move in a step whose
region did not allow for it (all its admissible inputs had q = 0), that vehicle is recomputed
with the engine's exact boxes, so the answer never depends on the shortcut.
"""
import numpy as np

from warpfrs.collision import Vehicle
from warpfrs.engine import BUCKETS, INDEX_LIMIT, Engine, check_memory
from warpfrs.errors import BatchTooLarge, InputError
from warpfrs.initial import Initial
from warpfrs.kernels import collision as collision_kernels
from warpfrs.kernels import factored, first_moves, reductions
from warpfrs.kernels import steps as step_kernels
from warpfrs.models import BoxIntegrals, PredictedModel
from warpfrs.realtime.base import INITIAL_CELLS, Call, Realtime
from warpfrs.realtime.compact import CompactSteps
from warpfrs.realtime.form import ON_THE_CPU, LaunchForm
from warpfrs.realtime.regions import velocity_sources
from warpfrs.values import integer

AUTO_SCATTER_US, AUTO_FACTORED_US = 4.9, 0.17  # CPU cost per state with mass / per region cell (see `_factored_now`)
# a mid region's x and vx come from the source region, its y and vy from the target region
_LATERAL = np.array([0, 1, 0, 1], dtype=bool)


class RealtimeFRS(Realtime):
    """FRS + collision probability of up to `batch` vehicles per call, preallocated, graphed on CUDA.

    Args:
        engine: the lattice and device.
        steps: K.
        modes: maneuvers of the predicted mixtures.
        batch: vehicles per call.
        vehicle: the surrounding vehicles' default box; ego: the ego's (default 4 m x 2 m).
        collision: "product" (P_k the overlapping mass of each step, summed after the steps) or
            "first_hit" (the overlapping mass absorbed as each step is written; P_k the first-hit
            mass).
        form: how the steps launch (`LaunchForm`; default `LaunchForm.default(device, batch)`).
    """

    INPUTS = "models"

    def __init__(self, engine: Engine, steps: int, modes: int = 3, batch: int = 1, vehicle: Vehicle = None,
                 ego: Vehicle = None, collision: str = "product", form: LaunchForm = None):
        K, B, self.modes = integer(steps, "steps"), integer(batch, "batch"), integer(modes, "modes")
        self.form = form or LaunchForm.default(engine.device, B)
        if self.form.kernel in ON_THE_CPU and engine.device != "cpu":
            raise InputError(f"kernel: {self.form.kernel!r} runs on the CPU only")
        if self.form.schedule is not None and len(self.form.schedule) != K:
            raise InputError(f"schedule: a choice per move ({K}) for kernel 'auto' only")
        self._scatter_moves = min(self.form.scatter_moves, K)
        wp, dev, n, n_u = engine.wp, engine.device, engine.grid.size, engine.inputs.size
        nvel = engine.grid.vx.n * engine.grid.vy.n
        per_vehicle = n * max(K + 1, 2 * engine.inputs.ax.n)  # entries of p, and of h with room to grow
        if B * per_vehicle >= INDEX_LIMIT:  # the step kernels index p and h in 32 bits
            raise BatchTooLarge(f"batch: {B} vehicles exceed the kernels' 32-bit indexing on this grid; "
                                f"split the batch (at most {(INDEX_LIMIT - 1) // per_vehicle} a call)")
        engine.check_budget(K)
        compact = self.form.kernel == "compact"
        shares = B * K * n_u * nvel if self.form.kernel in ("factored", "auto") else 0
        need = 4 * B * (n * (K + 1) + 4 * (K + 1) * nvel) if compact else 4 * (2 * B * per_vehicle + shares)
        check_memory({dev: need}, "batch", f"a batch of {B} vehicles x {K} steps", BatchTooLarge)
        super().__init__(engine, K, B, collision, vehicle, ego, [~engine.admissible_table().any(axis=2)] * K, 3 * K)
        # the summary: P_k, the stuck mass of each step, unforeseen stuck cells per step
        self._over_regions = self.form.kernel == "factored" or self.form.boxes
        self._graphed = self._graphed and self._over_regions  # (the states-with-mass launch syncs)
        self._stage({
            "weights": (wp.float64, (B * K, modes)), "mean": (wp.float64, (B * K, modes, 2)),
            "std": (wp.float64, (B * K, modes, 2)), "rho": (wp.float64, (B * K, modes)),
            "cell_mass": (wp.float32, (B * INITIAL_CELLS,)), "cell_index": (wp.int32, (B * INITIAL_CELLS,)),
            "foreseen": (wp.int32, (B * K,)), "mid_lo": (wp.vec4i, (K, B)), "mid_n": (wp.vec4i, (K, B)),
            "mid_offsets": (wp.int32, (K, B + 1)), "runs": (wp.int32, (K + 1, B + 1)),
            "mid_runs": (wp.int32, (K, B + 1))})
        self._q = wp.zeros((B * K, n_u), dtype=wp.float32, device=dev)
        self._boxes = BoxIntegrals(engine.inputs, B * K, modes, dev)
        self._z = wp.zeros((B * K, nvel), dtype=wp.float32, device=dev)
        self._p = wp.zeros((B, K + 1, n), dtype=wp.float32, device=dev)
        self._p_flat = self._p.reshape((B * (K + 1) * n,))
        self._absorb = self._absorber(self.collision == "first_hit")
        self._exact = {}  # the last call's vehicles recomputed exactly: b -> (P_k, marginals)
        if compact:  # each vehicle's moves in one thread
            self._compact = CompactSteps(engine, K, B, self.form.threads, self.form.floor)
        self._staged_count = 0  # vehicles of the staged call
        if self.form.kernel in ("factored", "auto"):  # the factored step: its kernels, tables and shares q(u) / Z(v)
            self._kernels, self._bits = self._specialised()
            self._tables = velocity_sources(engine)
            self._c = wp.zeros(B * K * n_u * nvel, dtype=wp.float32, device=dev)
        if self.form.kernel in ("scatter", "auto"):  # the scatter's off-grid, stuck and absorbed mass, in buckets
            self._outside, self._stuck, self._hit = (wp.zeros((B, K + 1, BUCKETS), dtype=wp.float64, device=dev)
                                                     for _ in range(3))
        self._vehicle_offsets = np.arange(B) * (K + 1) * n
        self._h = None  # the factored kernel's intermediate, sized with the capacity

    def __call__(self, model: PredictedModel, state, ego_positions) -> np.ndarray:
        """P_k (K,) float64 of one vehicle at `state` (x, y, vx, vy) following `model`, against the
        ego's planned centres `ego_positions` (K, 2) in the grid frame."""
        return self.assess([model], [state], [ego_positions])[0]

    def distributions(self) -> np.ndarray:
        """The FRS as the kernels hold it after the last call, (batch, K + 1, grid.size) float32:
        steps 0..K of each vehicle over the whole grid (cells outside the call's regions and slots
        past its count keep what earlier calls left)."""
        with self._caller:
            return self._p.numpy()

    def _stage_inputs(self, models, call: Call) -> None:
        host, K, count = self._in.host, self.steps, len(call.states)
        for b, m in enumerate(models):
            if not isinstance(m, PredictedModel) or m.weights.shape != (K, self.modes):
                raise InputError(f"models[{b}]: expected a PredictedModel of {K} steps x {self.modes} maneuvers")
        rows, cells = count * K, count * INITIAL_CELLS
        for name in ("weights", "mean", "std", "rho"):
            host[name][:rows] = np.concatenate([getattr(m, name) for m in models])      # (count K, M, ...)
        flat = call.index @ self._strides + self._vehicle_offsets[:count, None]
        host["cell_index"][:cells] = np.where(call.weight > 0, flat, -1).ravel()
        host["cell_mass"][:cells] = call.weight.ravel()
        host["cell_index"][cells:] = -1  # unused slots: no initial cells, nothing to place
        self._staged_count = count

    def _finish(self, call: Call) -> np.ndarray:
        K, count = self.steps, len(call.states)
        summary = self._summary.host[:count]
        p_step = summary[:, :K].copy()
        if self.form.kernel == "compact":  # (exact by itself: its last columns hold the mass left behind)
            self._exact = {}
            return p_step
        unforeseen = ~call.regions[-1] & ((summary[:, K:2 * K] > 0) | (summary[:, 2 * K:] > 0))
        self._exact = {int(b): self._exactly(b, call.states[b], call.plans[b], call.vehicles[b])
                       for b in np.flatnonzero(unforeseen.any(axis=1))}
        for b, (pk, _) in self._exact.items():
            p_step[b] = pk
        return p_step

    def _launch_marginals(self, marginal) -> None:
        e, g = self.engine, self.engine.grid
        if self.form.kernel == "compact":
            self._compact.marginals(self._p_flat, marginal)
            return
        self._wp.launch(reductions.region_marginal, dim=(self.batch, self.steps + 1, g.vx.n * g.vy.n),
                        device=e.device, inputs=[e.lattice, self._p, self._all_regions(), marginal])
        for b, (_, frs) in self._exact.items():  # (recomputed on the host)
            self._wp.copy(marginal[b], self._wp.array(frs.reshape(self.steps + 1, -1), dtype=self._wp.float32,
                                                      device=e.device))

    def _stage_regions(self, regions) -> np.ndarray:
        """Write the regions of steps 0..K, the factored kernel's mid regions and the prefix
        sums of their cells and of the factored step's runs; returns those totals, the sizes
        that the launches need (see `_sizes`; vehicles past the count get empty regions)."""
        lo, n, x_start, y_start, foreseen = regions
        host, count, K = self._in.host, len(lo), self.steps
        self._stage_shared_regions(lo, n, x_start, y_start)
        host["foreseen"][:count * K] = foreseen.ravel()
        host["mid_lo"][:, :count] = np.where(_LATERAL, lo[:, 1:], lo[:, :-1]).transpose(1, 0, 2)
        host["mid_n"][:, :count] = np.where(_LATERAL, n[:, 1:], n[:, :-1]).transpose(1, 0, 2)
        host["mid_n"][:, count:] = 0
        totals = [host["offsets"][:, -1]]
        for counts, offsets in ((np.prod(host["mid_n"], axis=2), host["mid_offsets"]),
                                (factored.run_counts(host["box_n"], self.form.run, 0), host["runs"]),
                                (factored.run_counts(host["mid_n"], self.form.run, 1), host["mid_runs"])):
            np.cumsum(counts, axis=1, out=offsets[:, 1:])
            totals.append(offsets[:, -1])
        return np.concatenate(totals).astype(np.int64)

    def _sizes(self, name: str, k: int) -> int:
        """The capacity of one launch: the cells of step k's regions ("cells"), of the move from
        step k's mid regions ("mid"), or the factored step's runs over them ("runs", "mid_runs")."""
        K = self.steps
        start = {"cells": 0, "mid": K + 1, "runs": 2 * K + 1, "mid_runs": 3 * K + 2}[name]
        return int(self._capacity[start + k])

    def _exactly(self, b: int, state, plan, vehicle: Vehicle) -> tuple:
        """Vehicle b's P_k (K,) and position marginals (K + 1, nx, ny) recomputed with the
        engine's exact (box-probability-aware) boxes; plan: (K, 2) as its grid frame sees it."""
        e, K, g = self.engine, self.steps, self.engine.grid
        b = int(b)
        p0 = Initial(state=tuple(state)).distribution(e.grid, e.mapping)
        first_hit = self.collision == "first_hit"
        absorb = e.absorber(plan if first_hit else None, vehicle, self.ego, tuple(state[2:]))
        p, _, _, hit = e.run(self._q[b * K:(b + 1) * K], p0, "scatter", absorb)
        marginal = e.position_marginal(p)
        frs = marginal.numpy().astype(np.float64).reshape(K + 1, g.x.n, g.y.n)
        if first_hit:
            return np.diff(hit), frs
        return e.collision(marginal, vehicle, self.ego, plan), frs

    def _allocate(self, capacity: np.ndarray) -> None:
        """The factored kernel's intermediate h, ax rows of the largest mid launch's columns."""
        if self.form.kernel in ("factored", "auto"):
            columns = int(capacity[self.steps + 1:2 * self.steps + 1].max())
            self._h = self._wp.zeros(self.engine.inputs.ax.n * columns, dtype=self._wp.float32,
                                     device=self.engine.device)

    def _specialised(self) -> tuple:
        """The step kernels built for this input shape (`factored.specialised`) and the bit rows
        of admissible inputs they read."""
        e = self.engine
        if e.inputs.ax.n > factored.MAX_AX:
            raise InputError(f"inputs.ax: the real-time kernels take at most {factored.MAX_AX} rows, got "
                             f"{e.inputs.ax.n}")
        table = e.admissible_table().reshape(-1, e.inputs.ax.n, e.inputs.ay.n).transpose(1, 2, 0)
        bits = self._wp.array(factored.admissible_rows(table), dtype=self._wp.int32, device=e.device)
        return factored.specialised(e.inputs.ax.n, e.inputs.ay.n, self.form.branchless, self.form.run), bits

    def _mid_regions(self, k: int):
        """The factored kernel's mid regions of the move from step k: x and vx of step k's
        region, y and vy of step k + 1's."""
        v = self._in.views
        return self.engine.region_sources(v["mid_lo"][k], v["mid_n"][k], v["mid_offsets"][k], v["x_start"][k],
                                          v["y_start"][k + 1])

    def _record(self) -> None:
        e, wp = self.engine, self._wp
        L, dev = e.lattice, e.device
        B, K, n_u = self.batch, self.steps, e.inputs.size
        v = self._in.views
        kernel = self.form.kernel
        if kernel == "compact":
            self._record_compact()
            return
        if kernel != "factored":
            for arr in (self._p, self._outside, self._stuck, self._hit):
                arr.zero_()
        self._place(self._p_flat, self._in.staged["cell_index"], self._in.staged["cell_mass"])
        self._boxes.launch(v["weights"], v["mean"], v["std"], v["rho"], self._q)
        if kernel == "scatter":
            e.normalisers(self._q, self._z)
        else:  # Z and the factored step's shares (and the first scatter move's target cleared)
            clear = 1 if self._scatter_moves else -1  # step 1, move 0's target, cleared by a row more
            wp.launch(self._kernels[0], dim=(self._z.shape[0] + int(clear > 0), e.inputs.ay.n, self._z.shape[1]),
                      device=dev, inputs=[self._bits, self._q, self._z, self._c, L, self._p, self._step_regions(1),
                                          clear])
        q = self._q.reshape((B, K, n_u))
        z = self._z.reshape((B, K, self._z.shape[1]))
        for k in range(K):
            if self._factored_now(k):
                self._factored_step(k, z)
            else:
                self._scatter_step(k, q, z)
        summary = self._summary.device
        if kernel != "scatter":
            wp.launch(factored.unforeseen, dim=self._z.shape, device=dev, inputs=[
                L, self._p, self._z, self._all_regions(), v["foreseen"], K, summary])
        if self.collision == "product":  # (first_hit absorbed P_k as the steps were written)
            wp.launch(collision_kernels.collision_direct, dim=(B, K, e.grid.vx.n * e.grid.vy.n), device=dev,
                      inputs=[L, self._p, v["ego"], self._all_regions(), v["half"], summary])
        if kernel != "factored":
            wp.launch(reductions.summarise, dim=self._stuck.shape, inputs=[self._stuck, self._hit, summary],
                      device=dev)
        self._read_back()

    def _record_compact(self) -> None:
        """The call on the CPU: the box probabilities, then each vehicle's moves and P_k
        (`CompactSteps`; it clears what the last call wrote, so p is not zeroed)."""
        v, staged = self._in.views, self._in.staged
        self._place(self._p_flat, staged["cell_index"], staged["cell_mass"])  # (and the inputs copied over)
        self._boxes.launch(v["weights"], v["mean"], v["std"], v["rho"], self._q)
        self._compact.launch(self._p_flat, self._q, v["cell_index"], v["cell_mass"], v["ego"], self._absorb,
                             self._summary.device, self._staged_count)
        self._read_back()

    def _factored_now(self, k: int) -> bool:
        """Whether move k runs the factored step. "auto" (the CPU) compares the two costs measured
        on the CPU: the scatter ~4.9 us per state with mass, the factored step ~0.17 us per cell
        of its mid and target regions; a narrow mixture keeps the support far inside the region."""
        if self.form.kernel != "auto":
            return self.form.kernel == "factored" and k >= self._scatter_moves
        if self.form.schedule is not None:
            return self.form.schedule[k]
        live = np.count_nonzero(self._p.numpy()[:, k])
        cells = int(self._in.host["mid_offsets"][k, -1] + self._in.host["offsets"][k + 1, -1])
        return live * AUTO_SCATTER_US >= cells * AUTO_FACTORED_US

    def _factored_step(self, k: int, z) -> None:
        wp, dev, L = self._wp, self.engine.device, self.engine.lattice
        _, lateral, longitudinal = self._kernels
        vx_moves, vx_shares, vy_moves, vy_shares = self._tables
        src, dst, mid = self._step_regions(k), self._step_regions(k + 1), self._mid_regions(k)
        views = self._in.views
        wp.launch(lateral, dim=self._sizes("mid_runs", k), device=dev,
                  inputs=[L, self._p_flat, self._c, k, self.steps, src, mid, views["mid_runs"][k], vy_moves,
                          vy_shares, self._h, self._absorb])
        wp.launch(longitudinal, dim=self._sizes("runs", k + 1), device=dev,
                  inputs=[L, self._p, z, k, src, mid, dst, views["runs"][k + 1], vx_moves, vx_shares, self._h,
                          self._summary.device, self._absorb])

    def _scatter_step(self, k: int, q, z) -> None:
        e, wp = self.engine, self._wp
        if self.form.kernel == "factored":  # one of its first moves: onto a region cleared beforehand
            then = k + 2 if k + 1 < self._scatter_moves else -1  # the next such move's target
            sources = rows = self._sizes("cells", k)
            if then > 0:  # and rows of threads enough to clear that target in one pass
                rows += -(-self._sizes("cells", then) // e.inputs.size)
            wp.launch(first_moves.scatter_region, dim=(rows, e.inputs.size), device=e.device,
                      inputs=[e.lattice, self._p, q, z, k, self._step_regions(k), sources,
                              self._step_regions(max(then, 0)), then, rows, self._absorb, self._summary.device])
        elif not self._over_regions:  # the engine's CPU launch: the states with mass, no fixed capacity
            e.scatter_step(self._p, q, z, self._outside, self._stuck, k, [None] * self.batch, self._absorb,
                           self._hit)
        else:
            wp.launch(step_kernels.scatter, dim=(self._sizes("cells", k), e.inputs.size), device=e.device,
                      inputs=[e.lattice, self._p, q, z, self._outside, self._stuck, k, self._step_regions(k),
                              self._absorb, self._hit])
