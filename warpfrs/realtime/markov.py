"""The Markov baseline (docs/engine.md, "The Markov baseline") for many vehicles per call, as a
safety loop or a large evaluation runs it: the batched counterpart of `RealtimeFRS`.

The joint chain over (state, input) is kept only over each vehicle's sheared support region of each
step (`support.sheared`: a velocity box with a position row per velocity cell), one float per
region cell and input (input major on CUDA, cell major on the CPU). The regions depend on a
vehicle's initial cells and on the velocity cells that cannot move (no admissible input of positive
priority), which gamma and the priorities fix, so they are exact, and they are cached per initial
box (`regions.RegionPlans`).

A call stages the vehicles' start inputs, initial masses, ego plans, boxes and regions
(`base.Realtime`) and runs 3 K + 3 launches of fixed capacity (`kernels/markov_region.py`): the
first copies the staged inputs to the device; `step` 0 places each vehicle's mass on its start
input; before each move k the cells of step k are mixed in place (`mix_region`), then the move
tabulates where every road pair gets its mass from (`lines`, small) and gathers, for every cell
of step k + 1's regions and every input, the mass it receives (`step`: a thread per target cell,
no atomics, every slot written once, so nothing is cleared), scoring or absorbing the cell
against the ego; the last launch writes P_k into pinned memory. The mix and the gather touch only
cells whose road pairs, (x, vx) and (y, vy), hold mass. On CUDA the whole call is one CUDA graph;
on the CPU the vehicles run in groups, one per core (`cores`).
Nothing is read back inside a call: the input marginal q, which the engine path reports, is not
formed. Memory: 4 bytes per region cell and input over steps 0..K, plus the tables of each
vehicle's road pairs (docs/engine.md gives the sizes on the paper grid).
"""
import numpy as np

from warpfrs.collision import Vehicle
from warpfrs.engine import INDEX_LIMIT, Engine, check_memory
from warpfrs.errors import BatchTooLarge
from warpfrs.kernels import markov_region as kernels
from warpfrs.models.markov import MarkovModel, initial_inputs, mixing_tables
from warpfrs.realtime import cores
from warpfrs.realtime.base import INITIAL_CELLS, Call, Realtime
from warpfrs.realtime.regions import velocity_sources
from warpfrs.values import integer, numbers


class RealtimeMarkov(Realtime):
    """P_k of the Markov baseline for up to `batch` vehicles per call, preallocated, graphed on CUDA.

    Args:
        engine: the lattice and device.
        steps: K.
        batch: vehicles per call.
        gamma, priority: Althoff's input persistence and the free-driving priorities, as in
            `MarkovModel` (fixed per object: the mixing tables and the regions depend on them).
        vehicle: the surrounding vehicles' default box; ego: the ego's (default 4 m x 2 m).
        collision: "product" (P_k the overlapping mass of each step) or "first_hit" (the
            overlapping mass absorbed after each move; P_k the first-hit mass).
    """

    INPUTS = "accels"

    def __init__(self, engine: Engine, steps: int, batch: int = 1, gamma: float = 0.2, priority: dict = None,
                 vehicle: Vehicle = None, ego: Vehicle = None, collision: str = "product"):
        K, B = integer(steps, "steps"), integer(batch, "batch")
        self.model = MarkovModel(accel=(0.0, 0.0), gamma=gamma, priority=priority)  # (the start comes per call)
        wp, dev, g = engine.wp, engine.device, engine.grid
        pairs = [(g.x.n * g.vx.n, engine.inputs.ax.n), (g.y.n * g.vy.n, engine.inputs.ay.n)]
        engine.check_budget(K)
        check_memory({dev: 4 * K * B * sum(n for n, _ in pairs)}, "batch", f"a batch of {B} vehicles x {K} steps",
                     BatchTooLarge)
        self._norm, self._chosen, self._aff, stuck = mixing_tables(engine, self.model.priorities(engine.inputs),
                                                                   self.model.gamma)
        super().__init__(engine, K, B, collision, vehicle, ego, [stuck] * K, K)
        self._stuck_cells = int(stuck.any())
        self._velocities = velocity_sources(engine)
        self._mix = kernels.mix_region(*engine.inputs.shape)
        self._stage({"mass": (wp.float32, (B, INITIAL_CELLS)), "start": (wp.int32, (B,)),
                     "stamp": (wp.int32, (1,))})
        self._step_sources = [self._step_regions(k) for k in range(K + 1)]
        # per move, the road pairs that hold mass before it (marked with the call's stamp) and their sources
        self._occupied = [wp.zeros((K, B, n), dtype=wp.int32, device=dev) for n, _ in pairs]
        self._lines = [self._new_lines(n * rows) for n, rows in pairs]
        self._calls = 0
        self._absorb = self._absorber(True)  # on in both modes: the product mode scores the same cells
        self._no_cells = (wp.empty(0, dtype=wp.int32, device=dev), wp.empty(0, dtype=wp.float32, device=dev))
        self._store = None  # the chain: (n_u, slots) flat, each step's regions from its first slot on

    def __call__(self, accel, state, ego_positions) -> np.ndarray:
        """P_k (K,) float64 of one vehicle with measured acceleration `accel` (ax, ay) at `state`
        (x, y, vx, vy), against the ego's planned centres `ego_positions` (K, 2), grid frame."""
        return self.assess([accel], [state], [ego_positions])[0]

    def assess(self, accels, states, ego_positions, vehicles: list = None) -> np.ndarray:
        """P_k (len(states), K) float64 for up to `batch` vehicles, each in its own grid frame:
        accels (count, 2) measured accelerations (m/s^2; the chain starts on the nearest input
        cell, (0, 0) for Althoff's default), states (count, 4), ego_positions (count, K, 2);
        vehicles: each one's box (default: the constructor's `vehicle`), scored against the ego's."""
        return super().assess(accels, states, ego_positions, vehicles)

    def _stage_inputs(self, accels, call: Call) -> None:
        e, host, count = self.engine, self._in.host, len(call.states)
        accels = numbers(accels, "accels", (count, 2))
        host["start"][:count] = initial_inputs(e.inputs, accels)
        host["mass"][:count] = 0.0
        vehicle, cell = np.nonzero(call.weight > 0)
        np.add.at(host["mass"], (vehicle, self._initial_slots(vehicle, call.index[vehicle, cell])),
                  call.weight[vehicle, cell])
        # A stamp comes back after 2^31 - 1 calls; marks it finds then are of pairs in the regions,
        # whose slots this call writes, so they only cost reads.
        self._calls = self._calls % (INDEX_LIMIT - 1) + 1
        host["stamp"][0] = self._calls

    def _stage_regions(self, regions) -> np.ndarray:
        """The regions of steps 0..K; returns the cells per step that the launches need."""
        self._stage_shared_regions(*regions[:4])
        return self._in.host["offsets"][:, -1].astype(np.int64)

    def _finish(self, call: Call) -> np.ndarray:
        return self._summary.host[:len(call.states)].copy()

    def _launch_marginals(self, marginal) -> None:
        e, g = self.engine, self.engine.grid
        self._wp.launch(kernels.region_marginal, dim=(self.batch, self.steps + 1, g.vx.n * g.vy.n), device=e.device,
                        inputs=[e.lattice, self._store, self._layout, self._all_regions(), self._in.views["offsets"],
                                self._step_starts, marginal])

    def _initial_slots(self, vehicle: np.ndarray, index: np.ndarray) -> np.ndarray:
        """The places of initial cells `index` (m, 4) of vehicles `vehicle` (m,) in their step-0
        regions (`kernels.region_slot`)."""
        host = self._in.host
        lo, n = host["box_lo"][0, vehicle], host["box_n"][0, vehicle]
        rx = index[:, 0] - host["x_start"][0, vehicle, index[:, 2]]
        ry = index[:, 1] - host["y_start"][0, vehicle, index[:, 3]]
        return ((rx * n[:, 1] + ry) * n[:, 2] + index[:, 2] - lo[:, 2]) * n[:, 3] + index[:, 3] - lo[:, 3]

    def _indexable(self, capacity: np.ndarray) -> bool:
        return int(capacity.sum()) * self.engine.inputs.size < INDEX_LIMIT

    def _allocate(self, capacity: np.ndarray) -> None:
        """The store for `capacity` cells per step, and where each step's slots start."""
        e, wp = self.engine, self._wp
        slots = int(capacity.sum())
        if not self._indexable(capacity):  # the kernels index the store in 32 bits
            raise BatchTooLarge(f"batch: {self.batch} vehicles' {slots:,} occupied cells exceed the kernels' "
                                "32-bit indexing on this grid; split the batch")
        check_memory({e.device: 4 * e.inputs.size * slots}, "batch",
                     f"the chain of {self.batch} vehicles' {slots:,} occupied cells", BatchTooLarge)
        starts = np.concatenate([[0], np.cumsum(capacity)[:-1]]).astype(np.int32)
        self._slot_starts = [int(f) for f in starts]
        self._layout = wp.vec2i(slots, 1) if self._graphed else wp.vec2i(1, e.inputs.size)  # (`kernels.at`)
        self._step_starts = wp.array(starts, dtype=wp.int32, device=e.device)
        self._store = None  # (the old one is freed before the new one is taken)
        self._store = wp.zeros(e.inputs.size * slots, dtype=wp.float32, device=e.device)

    def _new_lines(self, rows: int):
        """Room for one road pair's `kernels.Lines`, `rows` rows per vehicle."""
        wp, dev, B = self._wp, self.engine.device, self.batch
        out = kernels.Lines()
        out.count = wp.zeros((B, rows), dtype=wp.int32, device=dev)
        out.part, out.vel = (wp.zeros((B, rows), dtype=wp.vec4i, device=dev) for _ in range(2))
        out.weight = wp.zeros((B, rows), dtype=wp.vec4, device=dev)
        return out

    def _record(self) -> None:
        self._place(self._store, *self._no_cells)
        if self._graphed:  # the graph's launches have fixed capacities and start at cell 0
            self._moves(0, self.batch)
        else:  # the vehicles in groups of about equal cells over the steps, one per core (`cores`)
            cores.run(self._moves, cores.groups(self._in.host["offsets"].sum(axis=0), cores.threads(self.batch)))
        self._read_back()

    def _moves(self, first: int, count: int) -> None:
        """Steps 0..K of vehicles first..first + count - 1: on CUDA over the launches' capacities, on
        the CPU over the group's cells."""
        e, wp, K = self.engine, self._wp, self.steps
        dev, views, regions, starts = e.device, self._in.views, self._step_sources, self._slot_starts
        X, Y = self._lines
        occupied_x, occupied_y = self._occupied
        offsets = self._in.host["offsets"]
        for k in range(K + 1):
            src = regions[max(k - 1, 0)]  # (step 0 has none)
            cell, cells = ((0, int(self._capacity[k])) if self._graphed else
                           (int(offsets[k, first]), int(offsets[k, first + count] - offsets[k, first])))
            if k > 0:
                wp.launch(kernels.lines, dim=(count, X.count.shape[1] + Y.count.shape[1]), device=dev, inputs=[
                    e.lattice, src, regions[k], *self._velocities, occupied_x[k - 1], occupied_y[k - 1],
                    views["stamp"], self._absorb, X, Y, first])
            wp.launch(kernels.step, dim=cells, device=dev, inputs=[
                e.lattice, self._store, self._layout, k, K, src, regions[k], starts[max(k - 1, 0)], starts[k], X, Y,
                self._norm, self._stuck_cells, views["start"], views["mass"], occupied_x, occupied_y, views["stamp"],
                self._absorb, int(self.collision == "first_hit"), self._summary.device, cell])
            if k < K:
                wp.launch(self._mix, dim=cells, device=dev, inputs=[
                    e.lattice, self._store, self._layout, k, regions[k], starts[k], self._norm, self._chosen,
                    self._aff, occupied_x, occupied_y, views["stamp"], cell])
