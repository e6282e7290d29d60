"""What both real-time paths share: a batch of B vehicles per call, every buffer allocated once.

A call checks its vehicles, stages their initial cells, grid frames, ego plans and launch regions
in one packed buffer of pinned memory (`staging.Packed`, copied to the device by the call's first
launch), replays the recorded launches and reads back only its summary (`staging.Summary`, written
into pinned memory by the last launch). The launch regions of a vehicle's steps depend on its
initial cells and frame alone, so they are planned once per initial box (`regions.RegionPlans`)
and restaged only when a call's boxes change. The launches have fixed capacities; when a call's
regions outgrow them they grow by at least `GROWTH`, and on CUDA the launches are recaptured as
one CUDA graph. One thread at a time may be inside an object (`guard.OneCaller`).

A subclass says what it stages per vehicle (`_stage` with its fields, `_stage_inputs`), how its
regions size its launches (`_stage_regions`), what it allocates per capacity (`_allocate`), what it
launches (`_record`), what a call returns (`_finish`) and how its FRS sums over velocities
(`_launch_marginals`).
"""
from typing import NamedTuple

import numpy as np

from warpfrs.collision import Vehicle, check_mode, check_plans, half_extents
from warpfrs.engine import Engine
from warpfrs.errors import InputError, finite
from warpfrs.initial import point_cells
from warpfrs.kernels import staging as staging_kernels
from warpfrs.realtime.guard import OneCaller
from warpfrs.realtime.regions import RegionPlans, initial_boxes
from warpfrs.realtime.score import Scorer, check_score
from warpfrs.realtime.staging import GROWTH, Packed, Summary
from warpfrs.values import integer, numbers

INITIAL_CELLS = 16  # initial cells of a known state (two per axis under the split mapping; `point_cells`)


class Call(NamedTuple):
    """One call's vehicles as staged: states (count, 4), the ego plans as each vehicle's grid
    frame sees them (count, K, 2), the frames' drift (count, 2) m/s, their boxes, initial cells
    (`point_cells`: index (count, 16, 4), weight (count, 16)) and their region plan
    (`RegionPlans.get`)."""

    states: np.ndarray
    plans: np.ndarray
    drift: np.ndarray
    vehicles: list
    index: np.ndarray
    weight: np.ndarray
    regions: tuple


class Realtime:
    """The shared machinery of `RealtimeFRS` and `RealtimeMarkov` (see the module docstring)."""

    INPUTS = "inputs"  # what `assess` takes first per vehicle, for messages

    def __init__(self, engine: Engine, steps: int, batch: int, collision: str, vehicle: Vehicle, ego: Vehicle,
                 stuck_cells: list, summary_columns: int):
        """stuck_cells: per step, the (nvx, nvy) velocity cells the region plans let keep their
        mass; summary_columns: results per vehicle that a call reads back."""
        self.collision = check_mode(collision)
        self._caller = OneCaller(type(self).__name__)
        self.engine, self.steps, self.batch = engine, integer(steps, "steps"), integer(batch, "batch")
        self.vehicle, self.ego = vehicle or Vehicle(), ego or Vehicle()
        self._wp = engine.wp
        self._regions = RegionPlans(engine, stuck_cells)
        self._summary = Summary(engine.wp, engine.device, self.batch, summary_columns)
        self._capacity = None  # threads per launch the current graph (or launches) were sized for
        self._graph = None
        self._graphed = engine.device.startswith("cuda")
        self._staged = (None, None, None)  # initial boxes (bytes), their region plan and launch sizes, as staged
        self._count = 0  # vehicles of the last call
        self._marginal = None  # the device buffer of `_device_marginals`
        self._last = None  # the last call (`Call`)
        self._scorer = None  # the buffers of `score`, made on first use
        self._tables_built = False  # whether `score` has built the last call's summed-area tables
        self._strides = np.cumprod((engine.grid.shape[1:] + (1,))[::-1])[::-1]  # flat index of (ix, iy, ivx, ivy)

    def _stage(self, fields: dict) -> None:
        """Allocate the packed inputs: the shared fields and the subclass' `fields`."""
        wp, B, K, g = self._wp, self.batch, self.steps, self.engine.grid
        self._in = Packed(wp, self.engine.device, {
            "ego": (wp.vec2, (B, K)), "half": (wp.vec2, (B,)), "drift": (wp.vec2, (B,)), "frame": (wp.vec2i, (B,)),
            "box_lo": (wp.vec4i, (K + 1, B)), "box_n": (wp.vec4i, (K + 1, B)), "offsets": (wp.int32, (K + 1, B + 1)),
            "x_start": (wp.int32, (K + 1, B, g.vx.n)), "y_start": (wp.int32, (K + 1, B, g.vy.n)), **fields})

    def _absorber(self, absorbs: bool):
        """The kernels' `Absorb` over the staged frames and boxes; `absorbs`: against the staged
        ego plans (the first-hit mode), else nothing absorbed."""
        v = self._in.views
        return self.engine.batch_absorber(v["half"], v["drift"], v["frame"], v["ego"] if absorbs else None)

    def assess(self, inputs, states, ego_positions, vehicles: list = None) -> np.ndarray:
        """P_k (count, K) float64 for 1 to `batch` vehicles, each in its own grid frame: inputs
        (the subclass' per-vehicle input), states (count, 4), ego_positions (count, K, 2) the ego's
        planned centres in each vehicle's road-anchored grid frame; vehicles: each one's box
        (default: the constructor's `vehicle`), scored against the ego's.

        The host side is vectorised over the vehicles and runs once per call, before the launches."""
        with self._caller:
            self._count, self._tables_built = 0, False  # (until this call's results are in)
            call = self._check(inputs, states, ego_positions, vehicles)
            self._stage_inputs(inputs, call)
            self._grow(self._staged[2])
            self.replay()
            self._wp.synchronize_device(self.engine.device)
            self._count, self._last = len(call.states), call
            return finite(self._finish(call))

    def marginals(self) -> np.ndarray:
        """The last call's FRS summed over velocities, (count, K + 1, nx, ny) float64: steps 0..K of
        each vehicle in its grid frame (in the first-hit mode, what was not absorbed). One launch
        over the call's regions; on demand, not part of the call."""
        with self._caller:
            g = self.engine.grid
            marginal = self._device_marginals().numpy()[:self._count]
            return marginal.astype(np.float64).reshape(self._count, self.steps + 1, g.x.n, g.y.n)

    def _device_marginals(self):
        """The last call's FRS summed over velocities on the device, (batch, K + 1, nx ny) float32
        (one buffer, refilled by each use)."""
        if self._marginal is None:
            g, wp = self.engine.grid, self._wp
            self._marginal = wp.zeros((self.batch, self.steps + 1, g.x.n * g.y.n), dtype=wp.float32,
                                      device=self.engine.device)
        self._marginal.zero_()
        if self._count:
            self._launch_marginals(self._marginal)
        return self._marginal

    def score(self, candidates, origins, ego: Vehicle = None, ego_spread=None, reduce: str = "steps",
              against=None) -> np.ndarray:
        """P_k (G, V, K) float64 of G candidate ego plans against the V vehicles of the last
        `assess`, by its overlap rule, from their FRS left on the device (the product mode only).

        candidates: (G, K, 2) the ego's planned centres at steps 1..K in one road frame (m);
        origins: (V, 2) where each vehicle was at t in that frame (each vehicle's grid frame, its
        drift and its box from the last call are applied here); ego: the ego's box for this call
        (default the constructor's); ego_spread: (dx, dy) m, the ego anywhere within +-dx, +-dy of
        each planned centre (a bound set: the overlap box widens by it); reduce: "vehicles" for
        P_col (G, V) by the product rule, "plans" for each candidate's combined risk
        1 - prod_v (1 - P_col,v) (G,), both folded on the device (`score.py`); against: (G,)
        vehicle numbers of the last call, candidate g scored against vehicle against[g] only, P_k
        (G, K), and `ego` may then be one box per candidate (many ego plans each with its own
        vehicles, as a batch of assessments has them)."""
        with self._caller:
            if self.collision != "product":
                raise InputError("collision: score needs the product mode; a first-hit FRS absorbs the mass that "
                                 "meets one ego plan, so every candidate needs an FRS of its own (assess each)")
            vehicles = self._last.vehicles if self._count else []
            candidates, origins, half, against = check_score(candidates, origins, self._count, self.steps, vehicles,
                                                             ego or self.ego, ego_spread, reduce, against)
            if self._scorer is None:
                self._scorer = Scorer(self.engine, self.batch, self.steps)
            if not self._tables_built:  # once per assess: the FRS summed over velocities, then its tables
                self._scorer.build(self._device_marginals(), self._count)
                self._tables_built = True
            return self._scorer.score(self._count, candidates, origins, self._last.drift, half,
                                      reduce if against is None else "pairs", against)

    def region_sizes(self) -> np.ndarray:
        """States in each staged vehicle's launch region at steps 0..K, (batch, K + 1)."""
        return np.prod(self._in.host["box_n"], axis=2).T

    def replay(self) -> None:
        """Run the batch on the staged inputs (the first launch copies them to the device; the last
        writes the summary back to pinned memory): the graph on CUDA."""
        if self._graph is not None:
            self._wp.capture_launch(self._graph)
        else:
            self._record()

    def launch(self) -> None:
        """Every launch of the staged call, one by one and not graphed (what a replay runs; the
        seam for profiling a call's kernels)."""
        self._record()

    def _check(self, inputs, states, ego_positions, vehicles) -> Call:
        """Check a call and stage what every path needs: frames, ego plans, boxes, regions."""
        e, B, K = self.engine, self.batch, self.steps
        count = len(states)
        if not 0 < count <= B:
            raise InputError(f"states: {count} vehicles given; this {type(self).__name__} takes 1 to {B} a call")
        if len(inputs) != count or len(ego_positions) != count:
            raise InputError(f"{self.INPUTS}, ego_positions: {len(inputs)} and {len(ego_positions)} given for "
                             f"{count} states")
        states = numbers(states, "states", (count, 4))
        plans = check_plans(ego_positions, count, K)
        vehicles = vehicles or [self.vehicle] * count
        if len(vehicles) != count or not all(isinstance(v, Vehicle) for v in vehicles):
            raise InputError(f"vehicles: expected {count} Vehicle boxes")
        index, weight = point_cells(e.grid, e.mapping, states)                 # (count, 16, 4), (count, 16)
        drift, frame = e.grid.drift(states[:, 2:])                            # (count, 2) m/s, cells
        plans = e.frame_plans(plans, drift)                                    # as each grid frame sees them
        host = self._in.host
        host["ego"][:count] = plans
        host["half"][:count] = [half_extents(v, self.ego) for v in vehicles]
        host["drift"][:count], host["frame"][:count] = drift, frame
        boxes = initial_boxes(index, weight, frame)                            # (count, 10)
        if boxes.tobytes() != self._staged[0]:  # else the packed inputs hold this call's regions already
            regions = self._regions.get(boxes)
            self._staged = (boxes.tobytes(), regions, self._stage_regions(regions))
        return Call(states, plans, drift, vehicles, index, weight, self._staged[1])

    def _stage_shared_regions(self, lo, n, x_start, y_start) -> None:
        """Write the regions of steps 0..K (per vehicle: (count, K + 1, ...)) and the prefix sums
        of their cells; vehicles past the count get empty regions."""
        host, count = self._in.host, len(lo)
        host["box_lo"][:, :count] = lo.transpose(1, 0, 2)
        host["box_n"][:, :count] = n.transpose(1, 0, 2)
        host["box_n"][:, count:] = 0
        host["x_start"][:, :count] = x_start.transpose(1, 0, 2)
        host["y_start"][:, :count] = y_start.transpose(1, 0, 2)
        np.cumsum(np.prod(host["box_n"], axis=2), axis=1, out=host["offsets"][:, 1:])

    def _grow(self, sizes: np.ndarray) -> None:
        """Resize the launches when `sizes` outgrow their capacity: by at least GROWTH (where the
        kernels can still index it, `_indexable`), so that slowly growing calls recapture seldom."""
        if self._capacity is not None and not np.any(sizes > self._capacity):
            return
        grown = sizes if self._capacity is None else np.maximum(sizes, (GROWTH * self._capacity).astype(np.int64))
        capacity = grown if self._indexable(grown) else sizes
        self._allocate(capacity)  # (may refuse the batch: then nothing has changed)
        self._capacity, self._graph = capacity, None
        if self._graphed:
            self._record()  # compile and load every kernel before capturing
            with self._wp.ScopedCapture(device=self.engine.device) as capture:
                self._record()
            self._graph = capture.graph

    def _indexable(self, capacity: np.ndarray) -> bool:
        """Whether buffers sized for `capacity` stay within the kernels' 32-bit indexing."""
        return True

    def _step_regions(self, k: int):
        """The kernels' Sources over step k's regions."""
        v = self._in.views
        return self.engine.region_sources(v["box_lo"][k], v["box_n"][k], v["offsets"][k], v["x_start"][k],
                                          v["y_start"][k])

    def _all_regions(self):
        """Every step's regions in one Sources struct, row k * B + b."""
        v, rows, g = self._in.views, (self.steps + 1) * self.batch, self.engine.grid
        return self.engine.region_sources(v["box_lo"].reshape((rows,)), v["box_n"].reshape((rows,)), v["offsets"][0],
                                          v["x_start"].reshape((rows, g.vx.n)), v["y_start"].reshape((rows, g.vy.n)))

    def _place(self, p, index, mass) -> None:
        """The first launch: p[index] = mass (the initial cells; index < 0 unused), the summary
        zeroed and the packed inputs copied to the device."""
        s, words = self._summary, self._in.words
        self._wp.launch(staging_kernels.place, dim=max(index.shape[0], s.flat.size, words[0].size),
                        device=self.engine.device, inputs=[p, index, mass, s.flat, *words])

    def _read_back(self) -> None:
        """The last launch: the summary into pinned host memory."""
        s = self._summary
        self._wp.launch(staging_kernels.read_back, dim=s.flat.size, inputs=[s.flat, s.out], device=self.engine.device)

