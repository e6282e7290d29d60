"""P_SRS, CommonRoad-CriMe's collision probability from stochastic reachable sets, by warpfrs.

CriMe (``commonroad-crime``, criticality measures on CommonRoad scenarios) lists P_SRS among its
probability measures and ships it as a stub. ``P_SRS`` is that measure: built from a configuration
holding a CommonRoad scenario and the id of the ego obstacle (CriMe's ``CriMeConfiguration``, or
``Configuration`` below when CriMe is not installed), ``compute(vehicle_id, time_step)`` is the
probability that vehicle ``vehicle_id`` collides with the ego within 2 s of ``time_step``, and
``compute(None, time_step)`` the probability that any vehicle in reach does.

Method: the scenario goes through the CommonRoad import of ``warpfrs data import-commonroad``
(road frame per direction of travel, trajectories smoothed, written as a highD-format recording
and read back as every recording is), then through ``scenarios.assess.assess`` at the one
recording time of ``time_step``: the vehicle's 2-s history -> predictor -> FRS from its state at t
-> P_col against the ego's recorded centres at t + 0.4 .. t + 2.0 s (the ego obstacle's trajectory
is its plan: give a planner's trajectory as the ego obstacle to score it). So P_SRS is
``warpfrs assess`` on the imported recording, for any time step with 2 s of history and future.

- Time step n of the scenario is frame n + 1 of the recording, at 1 / dt Hz (a multiple of 5 Hz).
- A vehicle needs 2 s of recorded history at ``time_step`` and the ego 2 s of recorded future;
  both on one carriageway (the FRS lives in one direction's road frame).
- Combined over vehicles: ``1 - prod_v (1 - P_col,v)`` over the ego's neighbours in reach
  (``scenarios.neighbours.REACH``), the FRS of each vehicle propagated on its own (independent
  vehicles); 0 when none is in reach. ``compute_criticality`` gives this value too (CriMe's base
  class would take the largest single P_col over every obstacle of the scenario instead).
"""
import copy
import tempfile
from types import SimpleNamespace

import numpy as np

from predictor.constants import FUTURE_EVERY, HISTORY
from predictor.data.samples import frames_per_step
from scenarios.assess import assess
from scenarios.neighbours import Selection, neighbours
from scenarios.risk_loop import DT, STEPS
from warpfrs.errors import InputError

try:  # the optional extra: pip install -e '.[crime]'
    from commonroad_crime.data_structure.base import CriMeBase
    from commonroad_crime.data_structure.configuration import CriMeConfiguration
    from commonroad_crime.data_structure.type import TypeMonotone, TypeProbability
except ImportError:
    CriMeBase = CriMeConfiguration = None

NAME = "collision probability via stochastic reachable sets"  # CriMe's TypeProbability.P_SRS
APPROACH = "predicted"


class Configuration:
    """What ``P_SRS`` reads of CriMe's ``CriMeConfiguration``, for when CriMe is not installed:
    ``scenario`` and ``vehicle.ego_id``, set by ``update(ego_id=..., sce=...)`` as there."""

    def __init__(self):
        self.scenario = None
        self.vehicle = SimpleNamespace(ego_id=None)

    def update(self, ego_id: int = None, sce=None) -> None:
        if sce is not None:
            self.scenario = sce
        if ego_id is not None:
            self.vehicle.ego_id = ego_id


def configuration(scenario, ego_id: int):
    """A configuration of ``scenario`` (a CommonRoad ``Scenario``) and its ego obstacle: CriMe's
    ``CriMeConfiguration`` when CriMe is installed (its obstacles then assigned to lanelets when they
    are not, as CriMe's measures need), else ``Configuration``."""
    if CriMeConfiguration is None:
        config = Configuration()
    else:
        config = CriMeConfiguration()
        ego = _obstacles(scenario).get(ego_id)
        if ego is not None and getattr(ego.prediction, "center_lanelet_assignment", None) is None:
            scenario.assign_obstacles_to_lanelets()
    config.update(ego_id=ego_id, sce=scenario)
    return config


class Standalone:
    """The attributes of CriMe's ``CriMeBase`` that ``P_SRS`` uses, for when CriMe is not installed:
    ``configuration``, ``sce`` (a copy of the scenario), ``dt``, ``ego_vehicle``, ``value``,
    ``time_step``."""

    measure_name = NAME

    def __init__(self, config):
        self.configuration = config
        self.sce = copy.deepcopy(config.scenario)
        self.dt = self.sce.dt
        self.ego_vehicle = _obstacles(self.sce)[config.vehicle.ego_id]
        self.value, self.time_step, self.other_vehicle = None, 0, None


def check(config) -> None:
    """InputError, before CriMe's own checks (asserts), for a configuration ``P_SRS`` cannot use."""
    if CriMeConfiguration is not None and not isinstance(config, CriMeConfiguration):
        raise InputError("configuration: commonroad-crime is installed, so P_SRS takes a CriMeConfiguration "
                         "(scenarios.crime.configuration builds one)")
    if config.scenario is None:
        raise InputError("configuration: no scenario (config.update(sce=...))")
    ego = _obstacles(config.scenario).get(config.vehicle.ego_id)
    if ego is None:
        raise InputError(f"configuration: the ego vehicle {config.vehicle.ego_id} is not in the scenario")
    if CriMeBase is not None and getattr(ego.prediction, "center_lanelet_assignment", None) is None:
        raise InputError("configuration: CriMe needs the obstacles assigned to lanelets (open the scenario with "
                         "CommonRoadFileReader(path).open(lanelet_assignment=True))")


def _obstacles(scenario) -> dict:
    """Obstacle id -> obstacle of ``scenario`` (``obstacle_by_id`` warns on a missing id)."""
    return {o.obstacle_id: o for o in scenario.obstacles}


def frame_rate(dt: float) -> int:
    """The recording's frame rate (Hz) for a scenario time step ``dt`` (s): 1 / dt, a multiple of 5 Hz."""
    rate = 1.0 / float(dt)
    if abs(rate - round(rate)) > 1e-6 or round(rate) % 5:
        raise InputError(f"scenario: time step {dt:g} s is not 1 / (a multiple of 5 Hz)")
    return int(round(rate))


def imported(scenario) -> tuple:
    """``scenario`` as the risk loop reads recordings: (scenes (``load_scenes``, one per carriageway),
    obstacle id -> (scene number, track number), obstacle id -> why the import left it out, frame
    rate Hz)."""
    from predictor.data.commonroad.importer import INFO
    from predictor.data.commonroad.tracks import convert
    from predictor.data.highd_writer import vehicle_ids, write_recording
    from predictor.data.samples import load_scenes

    rate = frame_rate(scenario.dt)
    result = convert(scenario, rate)
    with tempfile.TemporaryDirectory() as folder:
        write_recording(folder, 1, result.carriageways, result.upper_markings, result.lower_markings, rate, INFO)
        scenes = load_scenes([folder])
    where = {track.id: (s, k) for s, scene in enumerate(scenes) for k, track in enumerate(scene.tracks)}
    tracks = {key: where[vid] for (_, key), vid in vehicle_ids(result.carriageways).items()}
    return scenes, tracks, dict(result.implausible), rate


def combined(p_col) -> float:
    """The probability that at least one of independent collisions of probabilities ``p_col`` occurs."""
    return float(1.0 - np.prod(1.0 - np.asarray(p_col, dtype=float)))


class P_SRS(CriMeBase or Standalone):
    """P_SRS of the ego of ``config`` on warpfrs; a ``CriMeBase`` when CriMe is installed.

    Args:
        config: the scenario and ``vehicle.ego_id``, the ego obstacle (its trajectory is the plan):
            a ``CriMeConfiguration`` when CriMe is installed, else a ``Configuration``
            (``configuration`` builds the right one).
        predictor: a ``predictor.api.Predictor`` (default: the shipped weights, loaded on first use).
        engine: a ``warpfrs.Engine`` (default: ``risk_loop.make_engine`` on ``device`` and the grid
            ``grid`` picks, ``scenarios.grids.select_grid`` over the scenario's speeds).
        collision: "product" (the paper's rule) or "first_hit".
    """

    measure_name = TypeProbability.P_SRS if CriMeBase else NAME
    if CriMeBase:
        monotone = TypeMonotone.POS

    def __init__(self, config, predictor=None, engine=None, device: str = "auto", grid: str = "auto",
                 collision: str = "product"):
        check(config)
        super().__init__(config)
        self.predictor, self.engine, self.device, self.grid, self.collision = predictor, engine, device, grid, collision
        self.scenes, self.tracks, self.left_out, self.rate = imported(self.sce)
        self.assessment = self.approaches = self.scene_number = None

    def compute(self, vehicle_id: int = None, time_step: int = 0, verbose: bool = True) -> float:
        """P_col of ``vehicle_id`` with the ego within 2 s of ``time_step``; with ``vehicle_id`` None
        the combined probability over the ego's neighbours in reach. InputError when the ego has no
        2 s of recorded future there, or the vehicle no 2 s of history, another carriageway or a speed
        off the grid. Keeps the assessment for ``visualize``."""
        s, k, i = self._ego_at(time_step)
        scene, self.scene_number = self.scenes[s], s
        if vehicle_id is None:
            rows = neighbours(scene, k, i)
        else:
            rows = [self._vehicle_at(vehicle_id, s, scene.tracks[k].frame[i], time_step)]
        selection = Selection(scene, k, scene.tracks[k].frame[[i]] / self.rate, np.array([i]),
                              np.array([(0, j, m) for j, m in rows], dtype=np.int64).reshape(-1, 3))
        self.assessment = assess(selection, self._predictor(), self._engine(), (APPROACH,), self.collision,
                                 keep_frs=True, runner=self._runner())
        if vehicle_id is not None and self.assessment.skipped:
            raise InputError(f"vehicle {vehicle_id}: its speed at time step {time_step} is off the grid's velocity "
                             f"axes")
        self.time_step = time_step
        self.value = combined(self.assessment.p_col[APPROACH])
        if verbose:
            who = "the vehicles in reach" if vehicle_id is None else f"vehicle {vehicle_id}"
            print(f"{NAME} of {who} with ego {self.ego_vehicle.obstacle_id} at time step {time_step}: {self.value:.6f}")
        return self.value

    def assessed(self) -> list:
        """The obstacle ids of the vehicles the last ``compute`` assessed, in the order of the rows of
        ``assessment`` (its ``p_col["predicted"]``, ``frs``)."""
        if self.assessment is None:
            raise InputError("assessed: compute first")
        names = {k: o for o, (s, k) in self.tracks.items() if s == self.scene_number}
        return [names[int(k)] for k in self.assessment.rows[:, 1]]

    def compute_criticality(self, time_step: int, vehicle_id: int = None, verbose: bool = True) -> float:
        """CriMe's entry point: ``compute`` (without a vehicle: combined over the neighbours in reach)."""
        return self.compute(vehicle_id, time_step, verbose)

    def visualize(self, path: str = None, step: int = STEPS):
        """A matplotlib figure of the last ``compute``: each assessed vehicle's FRS position marginal
        at ``step`` (1..K) in the road frame, the vehicles at t and the ego's plan; written to the PNG
        ``path`` when given."""
        if self.assessment is None:
            raise InputError("visualize: compute first")
        if not 1 <= step <= STEPS:
            raise InputError(f"visualize: step must be within 1..{STEPS}, got {step}")
        fig = figure(self.assessment, step, self.assessed(), self.ego_vehicle.obstacle_id,
                     f"P_SRS = {self.value:.4f} at time step {self.time_step}")
        if path:
            from warpfrs.outputs import atomic_write

            with atomic_write(path, "wb") as fh:
                fig.savefig(fh, format="png")
        return fig

    def _ego_at(self, time_step: int) -> tuple:
        """(scene number, ego's track number, its index) at ``time_step``; InputError without 2 s of
        recorded future."""
        ego = self.ego_vehicle.obstacle_id
        if ego not in self.tracks:
            raise InputError(f"ego {ego}: {self._missing(ego)}")
        s, k = self.tracks[ego]
        track = self.scenes[s].tracks[k]
        i = int(time_step) + 1 - int(track.frame[0])
        ahead = STEPS * FUTURE_EVERY * frames_per_step(self.scenes[s].recording)
        if not 0 <= i < len(track.frame) - ahead:
            raise InputError(f"ego {ego}: no state with 2 s of recorded future at time step {time_step} (it has "
                             f"time steps {track.frame[0] - 1} .. {track.frame[-1] - 1})")
        return s, k, i

    def _vehicle_at(self, vehicle_id: int, s: int, frame: int, time_step: int) -> tuple:
        """(track number, index) of ``vehicle_id`` at ``frame`` of scene ``s``; InputError when it is
        not there with 2 s of history."""
        if vehicle_id == self.ego_vehicle.obstacle_id:
            raise InputError(f"vehicle {vehicle_id}: is the ego")
        if vehicle_id not in self.tracks:
            raise InputError(f"vehicle {vehicle_id}: {self._missing(vehicle_id)}")
        t, j = self.tracks[vehicle_id]
        if t != s:
            raise InputError(f"vehicle {vehicle_id}: drives on the other carriageway than the ego")
        m = int(frame - self.scenes[s].first_frame[j])
        if not 0 <= m < len(self.scenes[s].tracks[j].frame):
            raise InputError(f"vehicle {vehicle_id}: not in the scenario at time step {time_step}")
        if m < (HISTORY - 1) * frames_per_step(self.scenes[s].recording):
            raise InputError(f"vehicle {vehicle_id}: no 2 s of recorded history at time step {time_step}")
        return j, m

    def _missing(self, obstacle: int) -> str:
        """Why ``obstacle`` has no track."""
        if obstacle in self.left_out:
            return f"left out by the import as implausible ({self.left_out[obstacle]})"
        if obstacle not in _obstacles(self.sce):
            return "not in the scenario"
        return "not imported (no trajectory, too short or off the road)"

    def _predictor(self):
        if self.predictor is None:
            from predictor.api import Predictor

            self.predictor = Predictor.load()
        return self.predictor

    def _runner(self):
        """The ``Approaches`` every ``compute`` runs on (its buffers kept between calls; ``assess`` sets
        each ego's box)."""
        if self.approaches is None:
            from scenarios.assess import make_runner

            self.approaches = make_runner(self._engine(), (APPROACH,), self.collision)
        return self.approaches

    def _engine(self):
        if self.engine is None:
            from scenarios.grids import select_grid
            from scenarios.risk_loop import make_engine
            from warpfrs.device import resolve_device

            speeds = np.concatenate([t.velocity for scene in self.scenes for t in scene.tracks])
            self.engine = make_engine(resolve_device(self.device), select_grid(self.grid, speeds))
        return self.engine


def figure(a, step: int, names: list, ego_name, title: str):
    """The road map of an assessment ``a`` at one time: each row's FRS position marginal at FRS step
    ``step`` (probability summed over velocities, %, cells above ``MIN_SHOWN``) in the road frame,
    the boxes at t of the ego (``ego_name``) and of the vehicles assessed (labelled ``names[row]``
    and their P_col), the ego's planned box at t + step dt (dashed); a ``Figure``."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from scenarios.plots import COLOURS, DPI, MAP_WIDTH, MARGIN, MIN_SHOWN, cell_edges

    scene, ego = a.selection.scene, a.ego
    i = a.selection.ego_index[0]
    fig = Figure(figsize=(MAP_WIDTH + 2.0, 3.6), layout="constrained", dpi=DPI)
    ax = fig.subplots()
    xs = [ego.position[i, 0]]
    vmax = max(1e-6, 100 * float(a.frs[:, step].max())) if len(a.rows) else 1.0
    mesh = None
    for r, (_, k, m) in enumerate(a.rows):
        ox, oy = a.origin[r] + a.drift[r] * step * DT
        shown = np.ma.masked_less_equal(100 * a.frs[r, step].T, 100 * MIN_SHOWN)
        mesh = ax.pcolormesh(cell_edges(a.grid.x, ox), cell_edges(a.grid.y, oy), shown, cmap="Greys", vmin=0.0,
                             vmax=vmax, shading="flat")
        xs.append(scene.tracks[k].position[m, 0])
        ax.annotate(f"{names[r]}: {100 * a.p_col[APPROACH][r]:.2f}%", scene.tracks[k].position[m],
                    fontsize=7, color=COLOURS["other"], ha="center", va="bottom")
    for (centre, length, width), colour, dashed in (
            ((ego.position[i], ego.length, ego.width), COLOURS["ego"], False),
            ((a.plan[0, step - 1] + a.origin[0] if len(a.rows) else ego.position[i], ego.length, ego.width),
             COLOURS["ego"], True),
            *(((scene.tracks[k].position[m], scene.tracks[k].length, scene.tracks[k].width), COLOURS["other"], False)
              for _, k, m in a.rows)):
        ax.add_patch(Rectangle(centre - np.array([length, width]) / 2, length, width, fill=False, edgecolor=colour,
                               lw=1.4, ls="--" if dashed else "-"))
    for y in scene.bounds:
        ax.axhline(y, color="0.6", lw=0.8, ls=(0, (6, 4)) if 0 < y < scene.bounds[-1] else "-")
    ax.set_xlim(min(xs) - 2 * MARGIN, max(xs) + 2 * MARGIN + STEPS * DT * float(ego.velocity[i, 0]))
    ax.set_ylim(scene.bounds[0] - 0.5, scene.bounds[-1] + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x along the road (m)")
    ax.set_ylabel("y to the left (m)")
    ax.set_title(f"{title}: FRS of each vehicle in reach at t + {step * DT:.1f} s (cells > {MIN_SHOWN:.0%}); "
                 f"ego {ego_name} blue, its plan dashed", fontsize=9)
    if mesh is not None:
        fig.colorbar(mesh, ax=ax, label="probability (%)", shrink=0.8)
    return fig
