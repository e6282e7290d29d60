"""The Markov baseline (docs/engine.md, "The Markov baseline") for many vehicles per call, as a
safety loop or a large evaluation runs it: the batched counterpart of `realtime.RealtimeFRS`.

`RealtimeMarkov` allocates every buffer once for a batch of B vehicles. The joint chain over
(state, input) is kept only over each vehicle's sheared support region of each step
(`support.sheared`: a velocity box with a position row per velocity cell), one float per region
cell and input, input major. The regions depend on a vehicle's initial cells and on the velocity
cells that cannot move (no admissible input of positive priority), which gamma and the
priorities fix, so they are exact, and they are cached per initial box (`batching.Plans`).

A call stages the vehicles' start inputs, initial masses, ego plans, boxes and regions in one
packed buffer of pinned memory (`batching.Packed`) and runs 3 K + 3 launches of fixed capacity:
the first copies the staged inputs to the device; `step` 0 places each vehicle's mass on its
start input; before each move k the cells of step k are mixed in place (`mix_region`), then the
move tabulates where every road pair gets its mass from (`lines`, small) and gathers, for every
cell of step k + 1's regions and every input, the mass it receives (`step`: a thread per target
cell, no atomics, every slot written once, so nothing is cleared), scoring or absorbing the cell
against the ego; the last launch writes P_k into pinned memory. The mix and the gather touch only
cells whose road pairs, (x, vx) and (y, vy), hold mass (the support is close to the product of
the two), which skips most of a region's empty cells. On CUDA the whole call is one CUDA graph,
recaptured only when the regions outgrow the launch sizes it was captured with. Nothing is read
back inside a call: the input marginal q, which the engine path reports, is not formed.

Memory: 4 bytes per region cell and input over steps 0..K, plus ~1.1 MB of tables a vehicle. On
the paper grid (63 inputs, 5 steps) a vehicle starting at (0, 0, 28, 0.1) has regions of 1, 594,
7,140, 32,550, 77,922 and 115,128 cells, 233,335 in all: 58.8 MB (the whole chain takes 126 MB
per step); the benchmarks' fleet at 22..36 m/s takes 33 to 68 MB a vehicle (60 the median), so
64 vehicles fit in 3.7 GB (4.6 GB once the launch sizes have grown by their 25% headroom). The
kernels index the store in 32 bits, which caps a call at about 140 vehicles of that fleet.
"""
import numpy as np

from warpfrs.batching import Packed, Plans, check_call, initial_boxes, velocity_sources
from warpfrs.collision import Vehicle, check_mode, half_extents
from warpfrs.engine import Engine, check_memory
from warpfrs.errors import BatchTooLarge, finite
from warpfrs.guard import OneCaller
from warpfrs.initial import point_cells
from warpfrs.kernels import lattice, staging
from warpfrs.kernels import markov as kernels
from warpfrs.models.markov import MarkovModel, initial_inputs, mixing_tables
from warpfrs.realtime import MAX_CELLS
from warpfrs.values import integer, numbers


class RealtimeMarkov:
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

    def __init__(self, engine: Engine, steps: int, batch: int = 1, gamma: float = 0.2, priority: dict = None,
                 vehicle: Vehicle = None, ego: Vehicle = None, collision: str = "product"):
        self.collision = check_mode(collision)
        self._caller = OneCaller("RealtimeMarkov")
        self.engine, self.steps, self.batch = engine, integer(steps, "steps"), integer(batch, "batch")
        self.model = MarkovModel(accel=(0.0, 0.0), gamma=gamma, priority=priority)  # (the start comes per call)
        self.vehicle, self.ego_size = vehicle or Vehicle(), ego or Vehicle()
        wp, dev, g = engine.wp, engine.device, engine.grid
        self.wp = wp
        B, K = self.batch, self.steps
        pairs = [(g.x.n * g.vx.n, engine.inputs.ax.n), (g.y.n * g.vy.n, engine.inputs.ay.n)]
        engine.check_budget(K)
        check_memory({dev: 4 * K * B * sum(n for n, _ in pairs)}, "batch", f"a batch of {B} vehicles x {K} steps",
                     BatchTooLarge)
        self._norm, self._chosen, self._aff, stuck = mixing_tables(engine, self.model.priorities(engine.inputs),
                                                                   self.model.gamma)
        self._stuck_cells = int(stuck.any())
        self._plans = Plans(engine, [stuck] * K)
        self._velocities = velocity_sources(engine)
        _, self._mix = kernels.specialised(*engine.inputs.shape)
        self._in = Packed(wp, dev, {
            "mass": (wp.float32, (B, MAX_CELLS)), "start": (wp.int32, (B,)), "ego": (wp.vec2, (B, K)),
            "half": (wp.vec2, (B,)), "drift": (wp.vec2, (B,)), "frame": (wp.vec2i, (B,)),
            "box_lo": (wp.vec4i, (K + 1, B)), "box_n": (wp.vec4i, (K + 1, B)),
            "offsets": (wp.int32, (K + 1, B + 1)), "x_start": (wp.int32, (K + 1, B, g.vx.n)),
            "y_start": (wp.int32, (K + 1, B, g.vy.n)), "stamp": (wp.int32, (1,))})
        self._regions = [self._sources(k) for k in range(K + 1)]
        # per move, the road pairs that hold mass before it (marked with the call's stamp) and their sources
        self._occupied = [wp.zeros((K, B, n), dtype=wp.int32, device=dev) for n, _ in pairs]
        self._lines = [self._new_lines(n * rows) for n, rows in pairs]
        self._calls = 0
        self.summary = wp.zeros((B, K), dtype=wp.float64, device=dev)  # P_k
        self._summary_flat = self.summary.reshape((B * K,))
        self._summary_host = wp.zeros((B, K), dtype=wp.float64, device="cpu", pinned=dev != "cpu")
        self._summary = self._summary_host.numpy()
        self._summary_out = wp.array(ptr=self._summary_host.ptr, shape=(B * K,), dtype=wp.float64, device=dev)
        self._absorb = engine.absorber()  # on in both modes: the product mode scores the same cells
        self._absorb.on, self._absorb.ego, self._absorb.half = 1, self._in.views["ego"], self._in.views["half"]
        self._absorb.drift, self._absorb.frame = self._in.views["drift"], self._in.views["frame"]
        self._no_cells = (wp.empty(0, dtype=wp.int32, device=dev), wp.empty(0, dtype=wp.float32, device=dev))
        self._capacity = None  # cells per step that the launches and the store are sized for
        self.store = None  # the chain: (n_u, slots) flat, each step's regions from its first slot on
        self._graph = None
        self._staged = None  # the initial boxes (bytes) whose regions are staged
        self._count = 0  # vehicles of the last call

    def __call__(self, accel, state, ego_positions) -> np.ndarray:
        """P_k (K,) float64 of one vehicle with measured acceleration `accel` (ax, ay) at `state`
        (x, y, vx, vy), against the ego's planned centres `ego_positions` (K, 2), grid frame."""
        return self.assess([accel], [state], [ego_positions])[0]

    def assess(self, accels, states, ego_positions, vehicles: list = None) -> np.ndarray:
        """P_k (len(states), K) float64 for up to `batch` vehicles, each in its own grid frame:
        accels (count, 2) measured accelerations (m/s^2; the chain starts on the nearest input
        cell, (0, 0) for Althoff's default), states (count, 4), ego_positions (count, K, 2);
        vehicles: each one's box (default: the constructor's `vehicle`), scored against the ego's.

        The host side is vectorised over the vehicles and runs once per call, before the launches."""
        with self._caller:
            return self._assess(accels, states, ego_positions, vehicles)

    def _assess(self, accels, states, ego_positions, vehicles) -> np.ndarray:
        e, K, B = self.engine, self.steps, self.batch
        states, plans, vehicles = check_call("RealtimeMarkov", "accels", accels, states, ego_positions, vehicles, B,
                                             K, self.vehicle)
        count = len(states)
        accels = numbers(accels, "accels", (count, 2))
        index, weight = point_cells(e.grid, e.mapping, states)                 # (count, 16, 4), (count, 16)
        live = weight > 0
        drift, frame = e.grid.drift(states[:, 2:])                            # (count, 2) m/s, cells
        first = initial_boxes(index, weight, frame)                            # (count, 10)
        host = self._in.host
        if first.tobytes() != self._staged:  # else the packed inputs hold this call's regions already
            self._stage_regions(*self._plans.get(first)[:4])
            self._staged = first.tobytes()
        sizes = host["offsets"][:, -1].astype(np.int64)
        if self._capacity is None or np.any(sizes > self._capacity):
            grown = sizes if self._capacity is None else np.maximum(sizes, (1.25 * self._capacity).astype(np.int64))
            self._resize(grown if grown.sum() * e.inputs.size < 2 ** 31 else sizes)  # room to grow if it fits
        host["start"][:count] = initial_inputs(e.inputs, accels)
        host["mass"][:count] = 0.0
        vehicle, cell = np.nonzero(live)
        np.add.at(host["mass"], (vehicle, self._initial_slots(vehicle, index[vehicle, cell])), weight[vehicle, cell])
        host["ego"][:count] = e.frame_plans(plans, drift)                    # as each grid frame sees them
        host["half"][:count] = [half_extents(v, self.ego_size) for v in vehicles]
        host["drift"][:count], host["frame"][:count] = drift, frame
        # A stamp comes back after 2^31 - 1 calls; marks it finds then are of pairs in the regions,
        # whose slots this call writes, so they only cost reads.
        self._calls = self._calls % (2 ** 31 - 1) + 1
        host["stamp"][0] = self._calls
        self.replay()
        self.wp.synchronize_device(e.device)
        self._count = count
        return finite(self._summary[:count].copy())

    def marginals(self) -> np.ndarray:
        """The last call's FRS summed over velocities, (count, K + 1, nx, ny) float64: steps 0..K of
        each vehicle in its grid frame (in the first-hit mode, what was not absorbed). One launch
        over the call's regions; on demand, not part of the call."""
        with self._caller:
            return self._marginals()

    def _marginals(self) -> np.ndarray:
        e, wp, g, K = self.engine, self.wp, self.engine.grid, self.steps
        if self._count == 0:
            return np.zeros((0, K + 1, g.x.n, g.y.n))
        marginal = wp.zeros((self.batch, K + 1, g.x.n * g.y.n), dtype=wp.float32, device=e.device)
        wp.launch(kernels.region_marginal, dim=(self.batch, K + 1, g.vx.n * g.vy.n), device=e.device,
                  inputs=[e.lattice, self.store, self._planes, self._all_regions(), self._in.views["offsets"],
                          self._firsts, marginal])
        return marginal.numpy()[:self._count].astype(np.float64).reshape(self._count, K + 1, g.x.n, g.y.n)

    def region_sizes(self) -> np.ndarray:
        """Cells in each staged vehicle's region at steps 0..K, (batch, K + 1)."""
        return np.prod(self._in.host["box_n"], axis=2).T

    def replay(self) -> None:
        """Run the batch on the staged inputs: the graph on CUDA."""
        if self._graph is not None:
            self.wp.capture_launch(self._graph)
        else:
            self._launch()

    def _stage_regions(self, lo, n, x_start, y_start) -> None:
        """Write the regions of steps 0..K (per vehicle: (count, K + 1, ...)) and the prefix sums
        of their cells; vehicles past the count get empty regions."""
        host, count = self._in.host, len(lo)
        host["box_lo"][:, :count] = lo.transpose(1, 0, 2)
        host["box_n"][:, :count] = n.transpose(1, 0, 2)
        host["box_n"][:, count:] = 0
        host["x_start"][:, :count] = x_start.transpose(1, 0, 2)
        host["y_start"][:, :count] = y_start.transpose(1, 0, 2)
        np.cumsum(np.prod(host["box_n"], axis=2), axis=1, out=host["offsets"][:, 1:])

    def _initial_slots(self, vehicle: np.ndarray, index: np.ndarray) -> np.ndarray:
        """The places of initial cells `index` (m, 4) of vehicles `vehicle` (m,) in their step-0
        regions (`kernels.region_slot`)."""
        host = self._in.host
        lo, n = host["box_lo"][0, vehicle], host["box_n"][0, vehicle]
        rx = index[:, 0] - host["x_start"][0, vehicle, index[:, 2]]
        ry = index[:, 1] - host["y_start"][0, vehicle, index[:, 3]]
        return ((rx * n[:, 1] + ry) * n[:, 2] + index[:, 2] - lo[:, 2]) * n[:, 3] + index[:, 3] - lo[:, 3]

    def _resize(self, capacity: np.ndarray) -> None:
        """Size the launches and the store for `capacity` cells per step; recapture the graph."""
        e, wp = self.engine, self.wp
        slots = int(capacity.sum())
        if slots * e.inputs.size >= 2 ** 31:  # the kernels index the store in 32 bits
            raise BatchTooLarge(f"batch: {self.batch} vehicles' {slots:,} occupied cells exceed the kernels' "
                                "32-bit indexing on this grid; split the batch")
        check_memory({e.device: 4 * e.inputs.size * slots}, "batch",
                     f"the chain of {self.batch} vehicles' {slots:,} occupied cells", BatchTooLarge)
        firsts = np.concatenate([[0], np.cumsum(capacity)[:-1]]).astype(np.int32)
        self._capacity, self._planes, self._first_slots = capacity, slots, [int(f) for f in firsts]
        self._firsts = wp.array(firsts, dtype=wp.int32, device=e.device)
        self.store = None  # (the old one is freed before the new one is taken)
        self.store = wp.zeros(e.inputs.size * slots, dtype=wp.float32, device=e.device)
        self._graph = None
        if e.device.startswith("cuda"):
            self._launch()  # compile and load every kernel before capturing
            with wp.ScopedCapture(device=e.device) as capture:
                self._launch()
            self._graph = capture.graph

    def _new_lines(self, rows: int):
        """Room for one road pair's `kernels.Lines`, `rows` rows per vehicle."""
        wp, dev, B = self.wp, self.engine.device, self.batch
        out = kernels.Lines()
        out.count = wp.zeros((B, rows), dtype=wp.int32, device=dev)
        out.part, out.vel = (wp.zeros((B, rows), dtype=wp.vec4i, device=dev) for _ in range(2))
        out.weight = wp.zeros((B, rows), dtype=wp.vec4, device=dev)
        return out

    def _sources(self, k: int):
        """The kernels' Sources struct over step k's regions."""
        views = self._in.views
        S = lattice.Sources()
        S.lo, S.n, S.offsets = views["box_lo"][k], views["box_n"][k], views["offsets"][k]
        S.listed, S.list = 0, self.engine._no_list
        S.sheared, S.x_start, S.y_start = 1, views["x_start"][k], views["y_start"][k]
        return S

    def _all_regions(self):
        """Every step's regions in one Sources struct, row k * B + b."""
        views, rows = self._in.views, (self.steps + 1) * self.batch
        S = lattice.Sources()
        S.lo, S.n = views["box_lo"].reshape((rows,)), views["box_n"].reshape((rows,))
        S.offsets, S.listed, S.list, S.sheared = views["offsets"][0], 0, self.engine._no_list, 1
        S.x_start = views["x_start"].reshape((rows, self.engine.grid.vx.n))
        S.y_start = views["y_start"].reshape((rows, self.engine.grid.vy.n))
        return S

    def _launch(self) -> None:
        e, wp, K, B = self.engine, self.wp, self.steps, self.batch
        dev, words, views = e.device, self._in.words, self._in.views
        wp.launch(staging.place, dim=max(self.summary.size, words[0].size), device=dev,
                  inputs=[self.store, *self._no_cells, self._summary_flat, *words])
        X, Y = self._lines
        occupied_x, occupied_y = self._occupied
        for k in range(K + 1):
            src = self._regions[max(k - 1, 0)]  # (step 0 has none)
            if k > 0:
                wp.launch(kernels.lines, dim=(B, X.count.shape[1] + Y.count.shape[1]), device=dev, inputs=[
                    e.lattice, src, self._regions[k], *self._velocities, occupied_x[k - 1], occupied_y[k - 1],
                    views["stamp"], self._absorb, X, Y])
            wp.launch(kernels.step, dim=int(self._capacity[k]), device=dev, inputs=[
                e.lattice, self.store, self._planes, k, K, src, self._regions[k], self._first_slots[max(k - 1, 0)],
                self._first_slots[k], X, Y, self._norm, self._stuck_cells, views["start"], views["mass"], occupied_x,
                occupied_y, views["stamp"], self._absorb, int(self.collision == "first_hit"), self.summary])
            if k < K:
                wp.launch(self._mix, dim=int(self._capacity[k]), device=dev, inputs=[
                    e.lattice, self.store, self._planes, k, self._regions[k], self._first_slots[k], self._norm,
                    self._chosen, self._aff, occupied_x, occupied_y, views["stamp"]])
        wp.launch(staging.read_back, dim=self.summary.size, inputs=[self._summary_flat, self._summary_out], device=dev)
