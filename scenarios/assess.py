"""The online risk loop on a recording: P_col of every neighbour of one recorded ego vehicle.

Frames: each carriageway's road frame (``predictor.data.road_frame``: x along the driving
direction, y to the driver's left, vehicle centres, m, s). Times are recording times
t = frame / frame rate.

- Assessment times: every ``EVERY`` = 0.2 s (frames that are multiples of frame rate x 0.2 s)
  between ``start`` and ``stop`` at which the ego is observed with 2 s of recorded future. Its
  plan at t is that future: its centres at t + 0.4 .. t + 2.0 s.
- Neighbours at t: the other vehicles of the ego's carriageway with 2 s of recorded history
  (t - 2.0 .. t) whose centre is within ``REACH_X`` = 30 m of the ego's along the road and at most
  ``LANES_ASIDE`` = 1 lane aside (lane numbers of ``road_frame``). A neighbour whose velocity at t
  is off the grid is skipped and counted.
- Per neighbour-time: predictor inputs built as its training sample's (``build_features`` on its
  5 Hz history and those of the carriageway's other vehicles), the FRS from its recorded velocity
  at t in its grid frame (anchored at its centre at t, road-aligned: state (0, 0, vx, vy)), the
  ego's plan in that frame, each box its recorded length and width. The neighbour-times of
  consecutive times go through the predictor and ``Approaches.assess`` together, about ``BATCH``
  at a time (the predicted approach on the batched real-time path).
- Outcome: whether the two boxes overlap (``warpfrs.collision``'s rule) at a recorded frame in
  (t, t + 2 s]; unknown when the neighbour's 2 s future is not all recorded.

Scale-out (``scenarios.execution``): each (recording, ego) is a unit (``units``), whose result is
its JSON ``record``; ``totals`` sums several.

No neighbour in reach is a result, not an error: an assessment with no rows.
"""
from dataclasses import dataclass

import numpy as np

from predictor.constants import FUTURE_EVERY, HISTORY
from predictor.data.samples import Scene, features_at, frames_per_step
from scenarios import beliefs, execution
from scenarios.alarm import LEVEL, RULE, THRESHOLD, alarms
from scenarios.approaches import BATCH, Approaches
from scenarios.grids import on_grid
from scenarios.plots import DPI, LABELS
from scenarios.risk_loop import EVERY, STEPS
from scenarios.traffic_risk import REACH_X
from warpfrs import Grid
from warpfrs.collision import Vehicle, combine, half_extents
from warpfrs.errors import InputError

LANES_ASIDE = 1
REACH = f"centres within {REACH_X:g} m along the road, at most {LANES_ASIDE} lane aside, 2 s of history"
# tab10, one colour per neighbour in the figure and the Rerun recording (0..255 RGB)
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


@dataclass
class Selection:
    """The ego and its neighbour-times in one carriageway (module docstring); T times, N rows."""

    scene: Scene
    ego: int                # the ego's index in scene.tracks
    times: np.ndarray       # (T,) s, recording times of the assessments
    ego_index: np.ndarray   # (T,) each time's index in the ego's track
    rows: np.ndarray        # (N, 3) int: time number, neighbour's index in scene.tracks, index in its track

    @property
    def velocity(self) -> np.ndarray:
        """(N, 2) m/s, each neighbour's velocity at its time."""
        return np.array([self.scene.tracks[k].velocity[i] for _, k, i in self.rows]).reshape(-1, 2)


@dataclass
class Assessment:
    """P_col of N assessed neighbour-times (rows of the selection on the grid)."""

    selection: Selection
    names: tuple            # approaches run
    collision: str
    grid: Grid
    device: str
    rows: np.ndarray        # (N, 3) as Selection.rows
    p_step: dict            # approach -> (N, K) P_k
    p_col: dict             # approach -> (N,)
    overlap: np.ndarray     # (N,) bool, the boxes overlapped in (t, t + 2 s] (False where not observed)
    observed: np.ndarray    # (N,) bool, the neighbour's 2 s future is recorded
    origin: np.ndarray      # (N, 2) m, the neighbour at t: its grid frame's origin (road frame)
    plan: np.ndarray        # (N, K, 2) m, the ego's plan in the neighbour's grid frame
    skipped: int            # neighbour-times whose velocity is off the grid
    frs: np.ndarray = None  # (N, K + 1, nx, ny) position marginals of the predicted FRS, when kept

    @property
    def drift(self) -> np.ndarray:
        """(N, 2) m/s, each row's grid frame velocity (`Grid.drift`; zero on a road-fixed grid)."""
        tracks = self.selection.scene.tracks
        velocity = np.array([tracks[k].velocity[i] for _, k, i in self.rows]).reshape(-1, 2)
        return self.grid.drift(velocity)[0]

    @property
    def ego(self):
        """The ego's ``RoadTrack``."""
        return self.selection.scene.tracks[self.selection.ego]

    @property
    def row_times(self) -> np.ndarray:
        """(N,) s, each row's assessment time."""
        return self.selection.times[self.rows[:, 0]]

    @property
    def neighbour(self) -> np.ndarray:
        """(N,) int, each row's vehicle id."""
        return np.array([self.selection.scene.tracks[k].id for k in self.rows[:, 1]], dtype=np.int64)


def find_ego(scenes, spec: str) -> tuple:
    """(scene number, track number) of the vehicle ``spec``: its id, or REC:ID (recording id, vehicle
    id); InputError for a malformed, unknown or ambiguous ``spec``."""
    rec, sep, vid = str(spec).rpartition(":")
    try:
        vid, rec = int(vid), int(rec) if sep else None
    except ValueError:
        raise InputError(f"ego: expected a vehicle id or REC:ID (integers), got {spec!r}") from None
    recordings = sorted({s.recording.id for s in scenes})
    if rec is not None and rec not in recordings:
        raise InputError(f"ego: no recording {rec} in the folder (recordings {', '.join(map(str, recordings))})")
    hits = [(s, k) for s, scene in enumerate(scenes) for k, track in enumerate(scene.tracks)
            if track.id == vid and rec in (None, scene.recording.id)]
    held = sorted({scenes[s].recording.id for s, _ in hits})
    if not hits:
        only = recordings[0] if rec is None else rec
        where = "any recording" if rec is None and len(recordings) > 1 else f"recording {only}"
        raise InputError(f"ego: no vehicle {vid} in {where}")
    if len(held) > 1:
        raise InputError(f"ego: vehicle {vid} is in recordings {', '.join(map(str, held))}; "
                         f"name one as REC:ID, e.g. {held[0]}:{vid}")
    return hits[0]


def assessment_index(scene: Scene, k: int, start: float = -np.inf, stop: float = np.inf) -> np.ndarray:
    """Indices into track ``k`` of ``scene`` of its assessment times between ``start`` and ``stop`` (s)."""
    track = scene.tracks[k]
    rate = scene.recording.frame_rate
    index = np.arange(max(len(track.frame) - STEPS * FUTURE_EVERY * frames_per_step(scene.recording), 0))
    t = track.frame[index] / rate
    return index[(track.frame[index] % round(EVERY * rate) == 0) & (t >= start - 1e-9) & (t <= stop + 1e-9)]


def check_times(scene: Scene, k: int, index: np.ndarray, start: float, stop: float) -> None:
    """InputError when track ``k`` has no assessment time (``index`` empty)."""
    if not len(index):
        track, rate = scene.tracks[k], scene.recording.frame_rate
        span = "" if np.isinf(start) and np.isinf(stop) else f" between {start:g} and {stop:g} s"
        raise InputError(f"ego: vehicle {track.id} of recording {scene.recording.id} has no assessment time{span} "
                         f"(it needs 2 s of recorded future; it is observed {track.frame[0] / rate:.2f} .. "
                         f"{track.frame[-1] / rate:.2f} s)")


def select(scenes, ego: str, start: float = -np.inf, stop: float = np.inf) -> Selection:
    """The assessment times of the vehicle ``ego`` (``find_ego``) between ``start`` and ``stop`` (s)
    and its neighbours at each; InputError when it has no such time."""
    s, k = find_ego(scenes, ego)
    scene = scenes[s]
    index = assessment_index(scene, k, start, stop)
    check_times(scene, k, index, start, stop)
    rows = [(n, j, m) for n, i in enumerate(index) for j, m in neighbours(scene, k, i)]
    return Selection(scene, k, scene.tracks[k].frame[index] / scene.recording.frame_rate, index,
                     np.array(rows, dtype=np.int64).reshape(-1, 3))


def neighbours(scene: Scene, k: int, i: int) -> list:
    """(track number, index in its track) of the neighbours (``REACH``) of track ``k`` of ``scene`` at its
    index ``i``."""
    track = scene.tracks[k]
    back = (HISTORY - 1) * frames_per_step(scene.recording)
    frame, here = track.frame[i], track.position[i]
    found = []
    for j in scene.others_at(frame, k, here[0]):
        other, m = scene.tracks[j], frame - scene.first_frame[j]
        if (m >= back and abs(other.position[m, 0] - here[0]) < REACH_X
                and abs(int(other.lane[m]) - int(track.lane[i])) <= LANES_ASIDE):
            found.append((j, m))
    return found


def predictor_inputs(scene: Scene, rows: np.ndarray) -> dict:
    """Stacked predictor inputs of the neighbour-times ``rows`` (N, 3), each built with the arguments
    ``samples.sample_arrays`` gives ``build_features`` for a training sample (which also needs its
    future)."""
    built = [features_at(scene, k, i) for _, k, i in rows]
    return {name: np.stack([b[name] for b in built]) for name in built[0]}


def outcomes(selection: Selection, rows: np.ndarray) -> tuple:
    """(overlap, observed), (N,) bool each: whether the boxes overlap at a frame in (t, t + 2 s], and
    whether the neighbour's 2 s future is recorded (overlap False where it is not)."""
    scene, ego = selection.scene, selection.scene.tracks[selection.ego]
    span = np.arange(1, STEPS * FUTURE_EVERY * frames_per_step(scene.recording) + 1)
    overlap, observed = np.zeros(len(rows), dtype=bool), np.zeros(len(rows), dtype=bool)
    for r, (n, k, _) in enumerate(rows):
        i = selection.ego_index[n]
        path = scene.positions(np.array([k]), ego.frame[i] + span)[0]                  # (F, 2) m, NaN: unseen
        gap = np.abs(path - ego.position[i + span])
        half = half_extents(Vehicle(scene.tracks[k].length, scene.tracks[k].width), Vehicle(ego.length, ego.width))
        observed[r] = np.isfinite(path).all()
        overlap[r] = observed[r] and bool(np.any((gap[:, 0] < half[0]) & (gap[:, 1] < half[1])))
    return overlap, observed


def time_chunks(time: np.ndarray, count: int, size: int):
    """(row slice, number of times) of consecutive whole times of the rows' time numbers ``time``
    (sorted, values < ``count``), at most ``size`` rows each unless one time holds more."""
    first_row = np.searchsorted(time, np.arange(count + 1))     # (count + 1,) each time's first row
    first = 0
    for last in range(1, count + 1):
        if last == count or first_row[last + 1] - first_row[first] > size:
            yield slice(first_row[first], first_row[last]), last - first
            first = last


def assess(selection: Selection, predictor, engine, names=("predicted", "markov"), collision: str = "product",
           keep_frs: bool = False, progress: bool = False, confidence=None, runner: Approaches = None) -> Assessment:
    """P_k and P_col of every neighbour-time of ``selection`` on ``engine`` for the approaches
    ``names``; ``keep_frs`` keeps the predicted approach's position marginals (when it runs);
    ``confidence`` (a ``predictor.confidence.Settings``) weights the predicted mixtures by each
    neighbour's belief, kept over the assessment times (``scenarios.beliefs.online``). ``runner``: the
    ``Approaches`` of ``names`` on ``engine`` with ``collision``, K = ``STEPS``, the ego's box and the
    modes ``confidence`` needs, kept by a caller that assesses one ego many times (default: built here)."""
    from tqdm import tqdm

    scene, ego = selection.scene, selection.scene.tracks[selection.ego]
    on = on_grid(engine.grid, selection.velocity)
    rows = selection.rows[on]
    tracks = [scene.tracks[k] for k in rows[:, 1]]
    origin = np.array([t.position[i] for t, (_, _, i) in zip(tracks, rows)]).reshape(-1, 2)
    states = np.array([[0.0, 0.0, *t.velocity[i]] for t, (_, _, i) in zip(tracks, rows)]).reshape(-1, 4)
    accels = np.array([t.acceleration[i] for t, (_, _, i) in zip(tracks, rows)]).reshape(-1, 2)
    boxes = [Vehicle(t.length, t.width) for t in tracks]
    ahead = FUTURE_EVERY * frames_per_step(scene.recording) * np.arange(1, STEPS + 1)
    plan = ego.position[selection.ego_index[rows[:, 0], None] + ahead] - origin[:, None]   # (N, K, 2)
    runner = runner or Approaches(engine, names, collision, batch=BATCH, steps=STEPS,
                                  ego=Vehicle(ego.length, ego.width), modes=3 * (confidence.size if confidence else 1))
    tracker = beliefs.tracker(confidence)
    keep = keep_frs and "predicted" in names
    p_step = {name: np.zeros((len(rows), STEPS)) for name in names}
    frs = np.zeros((len(rows), STEPS + 1, engine.grid.x.n, engine.grid.y.n), np.float32) if keep else None
    bar = tqdm(total=len(selection.times), desc="assessment times", unit="time", disable=not progress)
    for part, done in time_chunks(rows[:, 0], len(selection.times), BATCH):
        if part.stop > part.start:
            prediction = predictor.predict(predictor_inputs(scene, rows[part])) if "predicted" in names else None
            if tracker is not None and prediction is not None:
                prediction = beliefs.online(tracker, scene, predictor, rows[part], prediction)
            scored = runner.assess(prediction, np.arange(part.stop - part.start), states[part], accels[part],
                                   plan[part, None], boxes[part], keep_frs=keep)
            for name, (p, marginals) in scored.items():
                p_step[name][part] = p[:, 0]
                if keep and name == "predicted":
                    frs[part] = marginals
        bar.update(done)
    bar.close()
    overlap, observed = outcomes(selection, rows)
    return Assessment(selection, tuple(names), collision, engine.grid, engine.device, rows, p_step,
                      {name: np.clip(combine(p, collision), 0.0, 1.0) for name, p in p_step.items()},
                      overlap, observed, origin, plan, int((~on).sum()), frs)


def summary(a: Assessment) -> dict:
    """Neighbours and rows assessed, the largest P_col and the alarms (``scenarios.alarm``) per approach."""
    ids, times = a.neighbour, a.row_times
    out = {"neighbours": len(set(ids.tolist())), "assessments": len(a.rows), "skipped_off_grid": a.skipped,
           "max_p_col": {}, "alarms": {}}
    for name in a.names:
        p = a.p_col[name]
        top = int(np.argmax(p)) if len(p) else None
        out["max_p_col"][name] = None if top is None else {"p_col": round(float(p[top]), 6), "vehicle": int(ids[top]),
                                                           "time": round(float(times[top]), 2)}
        alarm = alarms(p)
        out["alarms"][name] = {"assessments": int(alarm.sum()), "vehicles": sorted(set(ids[alarm].tolist())),
                               "first_time": round(float(times[alarm].min()), 2) if alarm.any() else None,
                               "with_overlap": int((alarm & a.overlap).sum())}
    return out


def describe(rec: dict) -> list:
    """The summary of one (recording, ego) as printed lines, from its ``record``."""
    s, times = rec["summary"], rec["times"]
    head = (f"recording {rec['recording']}, ego vehicle {rec['ego']}: {count(len(times), 'assessment time')} "
            f"{times[0]:.2f} .. {times[-1]:.2f} s")
    skipped = s["skipped_off_grid"]
    if not s["assessments"]:
        why = f"{skipped} neighbour-times skipped, speed off the grid" if skipped else REACH
        return [f"no neighbours assessed for {head} ({why})"]
    lines = [f"{head}; {count(s['neighbours'], 'neighbour')} assessed ({s['assessments']} neighbour-times, "
             f"{skipped} skipped: speed off the grid)"]
    for name in rec["approaches"]:
        top, alarm = s["max_p_col"][name], s["alarms"][name]
        first = f", first at {alarm['first_time']:.2f} s, vehicles {alarm['vehicles']}" if alarm["assessments"] else ""
        lines.append(f"  {name:<16} max P_col {100 * top['p_col']:5.1f}% (vehicle {top['vehicle']} at "
                     f"{top['time']:.2f} s); alarms ({RULE}): {alarm['assessments']}{first}")
    return lines


def totals(records: list) -> dict:
    """The summary of several (recording, ego) ``record``s: counts, overlaps seen, and per approach the
    alarms, those with an overlap, the egos with one, and the largest P_col."""
    summaries = [r["summary"] for r in records]
    out = {"egos": len(records), "recordings": len({r["recording"] for r in records}),
           "assessment_times": sum(len(r["times"]) for r in records),
           "neighbour_times": sum(s["assessments"] for s in summaries),
           "skipped_off_grid": sum(s["skipped_off_grid"] for s in summaries),
           "overlaps": sum(flag is True for r in records for n in r["neighbours"].values() for flag in n["overlap"]),
           "approaches": {}}
    for name in records[0]["approaches"]:
        alarms = [s["alarms"][name] for s in summaries]
        tops = [dict(s["max_p_col"][name], recording=r["recording"], ego=r["ego"])
                for r, s in zip(records, summaries) if s["max_p_col"][name] is not None]
        out["approaches"][name] = {"alarms": sum(a["assessments"] for a in alarms),
                                   "with_overlap": sum(a["with_overlap"] for a in alarms),
                                   "egos_alarmed": sum(a["assessments"] > 0 for a in alarms),
                                   "max_p_col": max(tops, key=lambda top: top["p_col"], default=None)}
    return out


def describe_totals(t: dict) -> list:
    """``totals`` as printed lines."""
    lines = [f"{count(t['egos'], 'ego')} in {count(t['recordings'], 'recording')}: {t['assessment_times']} assessment "
             f"times, {t['neighbour_times']} neighbour-times assessed ({t['skipped_off_grid']} skipped: speed off the "
             f"grid), {t['overlaps']} with the boxes overlapping within 2 s"]
    for name, a in t["approaches"].items():
        top = a["max_p_col"]
        where = "" if top is None else (f"; max P_col {100 * top['p_col']:5.1f}% (recording {top['recording']}, ego "
                                        f"{top['ego']}, vehicle {top['vehicle']} at {top['time']:.2f} s)")
        lines.append(f"  {name:<16} alarms ({RULE}): {a['alarms']} ({a['with_overlap']} with an overlap), "
                     f"{count(a['egos_alarmed'], 'ego')} with one{where}")
    return lines


def egos(scenes, specs, start: float = -np.inf, stop: float = np.inf) -> list:
    """(scene number, track number) of every ego of ``specs``: vehicle ids or REC:ID (``find_ego``), or
    the one word ``all``: every vehicle with an assessment time between ``start`` and ``stop`` (s);
    InputError for a named one without."""
    specs = list(specs)
    if "all" in specs:
        if len(specs) > 1:
            raise InputError("ego: 'all' stands alone")
        found = [(s, k) for s, scene in enumerate(scenes) for k in range(len(scene.tracks))
                 if len(assessment_index(scene, k, start, stop))]
        if not found:
            raise InputError("ego: no vehicle has an assessment time (2 s of recorded future) in this window")
        return found
    found = list(dict.fromkeys(find_ego(scenes, spec) for spec in specs))
    for s, k in found:
        check_times(scenes[s], k, assessment_index(scenes[s], k, start, stop), start, stop)
    return found


def evaluate(models, folders: tuple, ego: str, start: float, stop: float, names: tuple, collision: str,
             confidence=None, keep_frs: bool = False, progress: bool = False) -> Assessment:
    """``assess`` of the ego ``ego`` (REC:ID) with this process's recordings of ``folders``, predictor
    and engine of ``models`` (a ``scenarios.risk_loop.Models``), each built once per process."""
    selection = select(execution.scenes(folders), ego, start, stop)
    predictor = models.load_predictor() if "predicted" in names else None
    return assess(selection, predictor, models.engine(), names, collision, keep_frs=keep_frs, progress=progress,
                  confidence=confidence)


def unit(models, folders: tuple, ego: str, start: float, stop: float, names: tuple, collision: str,
         confidence=None) -> dict:
    """An assess unit (``scenarios.execution``): the ``record`` of one (recording, ego)."""
    return record(evaluate(models, folders, ego, start, stop, names, collision, confidence))


def units(scenes, chosen: list, folders: tuple, models, start: float, stop: float, names: tuple,
          collision: str, confidence=None) -> list:
    """A ``unit`` per (scene number, track number) of ``chosen`` (``egos``) of the recordings ``scenes``
    read from ``folders`` (absolute paths, as every worker reads them)."""
    out = []
    for s, k in chosen:
        rec, vid = scenes[s].recording.id, scenes[s].tracks[k].id
        out.append(execution.Unit(f"rec{rec:02d}_ego{vid}", unit,
                                  (models, tuple(folders), f"{rec}:{vid}", start, stop, tuple(names), collision,
                                   confidence)))
    return out


def record(a: Assessment) -> dict:
    """The JSON record: the run's settings, per neighbour id its times, P_col and P_k per approach and
    the overlap flags (null where its future is not recorded), and the summary."""
    ego = a.ego
    ids, times = a.neighbour, a.row_times
    neighbours = {}
    for vid in dict.fromkeys(ids.tolist()):
        sel = ids == vid
        track = a.selection.scene.tracks[a.rows[sel][0, 1]]
        neighbours[str(vid)] = {
            "length": track.length, "width": track.width,
            "times": [round(float(t), 2) for t in times[sel]],
            "overlap": [bool(o) if seen else None for o, seen in zip(a.overlap[sel], a.observed[sel])],
            "p_col": {n: np.round(a.p_col[n][sel], 6).tolist() for n in a.names},
            "p_k": {n: np.round(a.p_step[n][sel], 6).tolist() for n in a.names}}
    return {"recording": int(ego.recording), "ego": int(ego.id), "ego_length": ego.length, "ego_width": ego.width,
            "approaches": list(a.names), "collision": a.collision, "grid": a.grid.as_dict(), "device": a.device,
            "reach": REACH, "threshold": THRESHOLD, "times": [round(float(t), 2) for t in a.selection.times],
            "neighbours": neighbours, "summary": summary(a)}


def count(n: int, noun: str) -> str:
    """"1 vehicle", "2 vehicles"."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def colour(n: int) -> tuple:
    """The n-th neighbour's colour, 0..255 RGB."""
    return PALETTE[n % len(PALETTE)]


def series(a: Assessment, values: np.ndarray, vid: int) -> np.ndarray:
    """(T,) ``values`` (N,) of neighbour ``vid`` at every assessment time, NaN where not assessed."""
    out = np.full(len(a.selection.times), np.nan)
    sel = a.neighbour == vid
    out[a.rows[sel, 0]] = values[sel]
    return out


def figure(path: str, a: Assessment):
    """Write P_col over time per neighbour, a panel per approach, to the PNG ``path``; returns the figure."""
    from matplotlib.figure import Figure

    ego, times = a.ego, a.selection.times
    ids = list(dict.fromkeys(a.neighbour.tolist()))
    fig = Figure(figsize=(10, 2.6 * len(a.names) + 1.0), layout="constrained")
    axes = fig.subplots(len(a.names), 1, sharex=True, squeeze=False)[:, 0]
    for ax, name in zip(axes, a.names):
        for n, vid in enumerate(ids):
            rgb = np.array(colour(n)) / 255
            p = 100 * series(a, a.p_col[name], vid)
            hit = series(a, a.overlap.astype(float), vid) == 1
            ax.plot(times, p, ".-", color=rgb, ms=3, lw=1.2, label=f"vehicle {vid}")
            ax.plot(times[hit], p[hit], "x", color=rgb, ms=6)
        ax.axhline(100 * THRESHOLD, color="k", lw=0.8, ls=":", label=f"{LEVEL} threshold")
        ax.set_ylim(-2, 102)
        ax.set_ylabel("P_col (%)")
        ax.set_title(LABELS[name], fontsize=9)
    axes[-1].set_xlabel("recording time t (s)")
    axes[-1].set_xlim(times[0] - EVERY, times[-1] + EVERY)
    axes[0].plot([], [], "x", color="k", ms=6, label="the boxes overlapped\nwithin 2 s (recorded)")
    fig.suptitle(f"Recording {ego.recording}: collision probability of each neighbour in reach "
                 f"({count(len(ids), 'vehicle')}) with ego vehicle {ego.id},\n"
                 f"against the ego's recorded future at t + 0.4 .. t + 2.0 s, {a.collision} rule", fontsize=10)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside right center", fontsize=8)
    fig.savefig(path, dpi=DPI)
    return fig

