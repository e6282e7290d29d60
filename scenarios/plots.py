"""The figures of the commands: an event, a sweep, its twins, a calibration, an assessment
(matplotlib, imported when called).

Event figure:

- The FRS of each approach whose FRS was kept, assessed at ``t_frs`` (2.4 s) for the predicted time
  t + step dt (t + 2.0 s): probability summed over velocities (%), cells above ``MIN_SHOWN`` (1%)
  drawn, darker = more likely, in the road frame (x along the road, y to the left, m) at equal
  scale, with the boxes at t (solid) and at the predicted time (dashed: the ego's plan, the other
  car's actual position).
- P_col(t) (%) of each approach with the 20% threshold, each approach's first crossing (star) and
  the crash time.

Sweep figure: the warning time (crash time minus the first alarm at 20%) per event and approach.

Twins figure (`warpfrs sweep --plot-twins`, and `warpfrs sequences --plot` with collision and near-miss
ghosts for crashes and twins): per approach and alarm threshold, the mean warning time
on the crash events (s) against the share of near-miss twins alarmed (%), a point per threshold
(labelled with it, and with the share of crashes warned when not all are), the false-alarm budget
and each approach's matched threshold (the smallest within the budget, star); definitions in
`scenarios.sweep`.

Reliability figure (`warpfrs calibrate`): per approach the observed collision frequency against
the mean P_col in each fixed bin, with the bin's count, above the counts per bin.

Assessment figure (`warpfrs assess --plot`): P_col over time of each neighbour in reach, a panel per
approach, a cross where the boxes overlapped within 2 s.
All functions return the ``matplotlib.figure.Figure`` they wrote (no pyplot, no global backend).
"""
import numpy as np

from scenarios.alarm import LEVEL, THRESHOLD
from scenarios.assess_text import count
from scenarios.risk_loop import DT, EVERY

MIN_SHOWN = 0.01
LABELS = {"predicted": "prediction-based (ours)", "predicted_confidence": "prediction-based, confidence-aware",
          "markov": "Markov baseline (zero input)", "markov_measured": "Markov baseline (measured input)"}
STYLES = {"predicted": "o-", "predicted_confidence": "D-.", "markov": "s--", "markov_measured": "^:"}
COLOURS = {"ego": "tab:blue", "other": "tab:red",                          # boxes
           "predicted": "C0", "predicted_confidence": "C4", "markov": "C1", "markov_measured": "C2"}    # P_col lines
SWEEP_KEYS = {"v_ego": ("ego speed", "m/s"), "v_diff": ("ego speed minus the other car's", "m/s"),
              "v_lead": ("leader speed", "m/s"), "gap": ("gap, centre to centre", "m"),
              "decel": ("leader's deceleration", "m/s²")}
MAP_WIDTH = 9.0    # in, width of a road map's axes
MARGIN = 6.0       # m along x around the drawn cells and boxes
DPI = 120


def _box(ax, centre, event, colour, dashed, label=None):
    from matplotlib.patches import Rectangle

    corner = (centre[0] - event.length / 2, centre[1] - event.width / 2)
    ax.add_patch(Rectangle(corner, event.length, event.width, fill=False, edgecolor=colour, lw=1.6,
                           ls="--" if dashed else "-", label=label))


def cell_edges(axis, offset: float) -> np.ndarray:
    """Cell edges (n + 1,) m of a grid axis shifted by the grid frame's ``offset`` (m)."""
    return offset + axis.lo - axis.step / 2 + axis.step * np.arange(axis.n + 1)


def road_window(event, result, grid, approaches, index: int, step: int) -> tuple:
    """x limits (m) shared by the road maps: both cars at t and t + step dt and every drawn cell of
    ``approaches``, plus ``MARGIN``."""
    t = result.times[index]
    xs = [getattr(event, who)(when).position[0, 0] + side * event.length / 2
          for who in ("ego", "other") for when in (t, t + step * DT) for side in (-1, 1)]
    x_edges = cell_edges(grid.x, result.frame_origin(index, step)[0])
    for name in approaches:
        cells = np.flatnonzero((result.frs[name][index, step] > MIN_SHOWN).any(axis=1))
        if len(cells):
            xs += [x_edges[cells[0]], x_edges[cells[-1] + 1]]
    return min(xs) - MARGIN, max(xs) + MARGIN


def draw_frs(ax, event, result, grid, approach: str, index: int, step: int, vmax: float, x_window):
    """One road map: the FRS of ``approach`` at assessment ``index`` and step ``step`` (1..K);
    ``vmax`` (%) tops the colour scale, ``x_window`` (m) the x limits."""
    t = result.times[index]
    future = t + step * DT
    ox, oy = result.frame_origin(index, step)
    shown = np.ma.masked_less_equal(100 * result.frs[approach][index, step].T, 100 * MIN_SHOWN)   # (ny, nx) %
    mesh = ax.pcolormesh(cell_edges(grid.x, ox), cell_edges(grid.y, oy), shown, cmap="Greys", vmin=0.0, vmax=vmax,
                         shading="flat")
    for who, then in (("ego", "plan"), ("other", "actual")):
        motion = getattr(event, who)
        _box(ax, motion(t).position[0], event, COLOURS[who], False, f"{who} at {t:.1f} s")
        _box(ax, motion(future).position[0], event, COLOURS[who], True, f"{who} at {future:.1f} s ({then})")
    for y in event.bounds:
        ax.axhline(y, color="0.6", lw=0.8, ls=(0, (6, 4)) if 0 < y < event.bounds[-1] else "-")
    ax.set_xlim(*x_window)
    ax.set_ylim(event.bounds[0] - 0.5, event.bounds[-1] + 0.5)
    ax.set_aspect("equal")
    ax.set_title(f"{LABELS[approach]}: FRS at t + {step * DT:.1f} s = {future:.1f} s, assessed at t = {t:.1f} s "
                 f"(cells > {MIN_SHOWN:.0%})", fontsize=9)
    ax.set_xlabel("x along the road (m)")
    ax.set_ylabel("y to the left (m)")
    return mesh


def draw_collision(ax, result, approaches):
    """P_col(t) panel (%) with the threshold, each approach's first crossing and the crash time."""
    for name in approaches:
        p = 100 * result.p_col[name]
        t20 = result.t20(name)
        when = f"never above {LEVEL}" if t20 is None else f"above {LEVEL} at {t20:.1f} s"
        ax.plot(result.times, p, STYLES[name], color=COLOURS[name], ms=3, label=f"{LABELS[name]}, {when}")
        if t20 is not None:
            ax.plot(t20, p[np.searchsorted(result.times, t20)], "*", ms=13, color=COLOURS[name], mec="k", zorder=3)
    ax.axhline(100 * THRESHOLD, color="k", lw=0.8, ls=":", label=f"{LEVEL} threshold")
    ax.axvline(result.crash_time, color="tab:red", lw=1.0, ls="--", label=f"crash at {result.crash_time:.2f} s")
    ax.set_xlabel("assessment time t (s)")
    ax.set_ylabel("collision probability P_col (%)")
    ax.set_ylim(-2, 102)
    ax.set_title(f"P_col per assessment time (star: first time above {LEVEL})", fontsize=9)
    ax.legend(fontsize=8, loc="upper left")


def event_figure(path: str, event, result, grid, t_frs: float = 2.4, step: int = 5):
    """Write the road maps of every kept FRS and the P_col panel of ``result`` to the PNG ``path``;
    ``t_frs`` (s) picks the nearest assessment time, ``step`` (1..K) the FRS step. Returns the figure."""
    from matplotlib.figure import Figure

    index = int(np.argmin(np.abs(result.times - t_frs)))
    approaches = list(result.p_col)
    frs_names = sorted((n for n in approaches if n in result.frs), key=lambda n: n == "predicted")
    vmax = 100 * max([MIN_SHOWN] + [float(result.frs[n][index, step].max()) for n in frs_names])
    x_window = road_window(event, result, grid, frs_names, index, step)
    y_span = event.bounds[-1] - event.bounds[0] + 1.0
    # in: a road map at equal scale plus its title and x label, then the P_col panel
    heights = [MAP_WIDTH * y_span / (x_window[1] - x_window[0]) + 1.0] * len(frs_names) + [3.4]
    fig = Figure(figsize=(MAP_WIDTH + 1.8, sum(heights) + 0.5), layout="constrained")
    axes = fig.subplots(len(heights), 1, height_ratios=heights)
    for ax, name in zip(axes, frs_names):
        mesh = draw_frs(ax, event, result, grid, name, index, step, vmax, x_window)
    fig.colorbar(mesh, ax=axes[:-1], label="cell probability (%)", pad=0.01)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center", ncol=4, fontsize=8)
    draw_collision(axes[-1], result, approaches)
    fig.savefig(path, dpi=DPI)
    return fig


def sweep_figure(path: str, rows: list, title: str, x_key: str, group_key: str):
    """Write the warning time before the crash per event and approach to the PNG ``path``; ``rows``
    are the sweep's JSON events, ``x_key`` and ``group_key`` two of their parameters (``SWEEP_KEYS``).
    Returns the figure."""
    from matplotlib.figure import Figure

    names = [key[len("t20_"):] for key in rows[0] if key.startswith("t20_")]
    fig = Figure(figsize=(8, 5), layout="constrained")
    ax = fig.subplots()
    group_unit = SWEEP_KEYS[group_key][1]
    groups = sorted({r[group_key] for r in rows})
    for n, g in enumerate(groups):
        sel = [r for r in rows if r[group_key] == g]
        x = [r[x_key] for r in sel]
        for name in names:
            warn = [np.nan if r[f"t20_{name}"] is None else r["crash_time"] - r[f"t20_{name}"] for r in sel]
            ax.plot(x, warn, STYLES[name], color=f"C{n}", ms=4, label=f"{LABELS[name]}, {group_key} {g:g} {group_unit}")
    what, unit = SWEEP_KEYS[x_key]
    ax.set_xlabel(f"{what} {x_key} ({unit})")
    ax.set_ylabel("warning time before the crash (s)")
    ax.set_title(f"{title}: warning time, crash time minus the first time P_col > {LEVEL}", fontsize=10)
    fig.legend(loc="outside lower center", ncol=len(groups), fontsize=7)   # a column per group
    fig.savefig(path, dpi=DPI)
    return fig


def reliability_figure(path: str, summaries: dict, title: str):
    """Write the reliability diagram of ``summaries`` (approach -> ``scores.summary``) to the PNG
    ``path``: observed frequency against mean forecast per fixed bin, the diagonal a calibrated
    forecast, counts per bin below. Returns the figure."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 8), layout="constrained")
    ax, bars = fig.subplots(2, 1, height_ratios=[3, 1.2])
    ax.plot([0, 100], [0, 100], color="0.6", lw=1, ls="--", label="calibrated")
    names = list(summaries)
    width = 0.8 / max(len(names), 1)
    for n, name in enumerate(names):
        table = [b for b in summaries[name]["reliability"] if b["count"]]
        x = [100 * b["mean_p"] for b in table]
        y = [100 * b["observed"] for b in table]
        ece = summaries[name]["ece_fixed"]
        ax.plot(x, y, STYLES.get(name, "o-"), color=COLOURS.get(name), ms=5,
                label=f"{LABELS.get(name, name)}: ECE {ece:.4f}, Brier {summaries[name]['brier']:.4f}")
        for xi, yi, b in zip(x, y, table):
            ax.annotate(f"{b['count']}", (xi, yi), textcoords="offset points", xytext=(4, -10), fontsize=7,
                        color=COLOURS.get(name))
        every = summaries[name]["reliability"]
        bars.bar(np.arange(len(every)) + (n - (len(names) - 1) / 2) * width, [b["count"] for b in every], width,
                 color=COLOURS.get(name), label=LABELS.get(name, name))
    ax.set_xlim(-2, 102)
    ax.set_ylim(-2, 102)
    ax.set_aspect("equal")
    ax.set_xlabel("mean P_col in the bin (%)")
    ax.set_ylabel("observed collision frequency (%)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    edges = summaries[names[0]]["reliability"]
    bars.set_xticks(np.arange(len(edges)), [f"{100 * b['low']:g}-{100 * b['high']:g}" for b in edges])
    bars.set_yscale("log")
    bars.set_xlabel("P_col bin (%)")
    bars.set_ylabel("ghosts (count)")
    fig.savefig(path, dpi=DPI)
    return fig


def twins_figure(path: str, record: dict, title: str, crashes: str = "crashes", twins: str = "twins"):
    """Write the mean warning time against the twins' false-alarm share of a sweep ``record`` (its
    ``warning_vs_false_alarm``, ``false_alarm_budget`` and ``matched_threshold``) to the PNG ``path``,
    a curve per approach, a point per threshold; ``crashes`` and ``twins`` name the two kinds of runs
    (`warpfrs sequences`: collision and near-miss ghosts). Returns the figure."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax = fig.subplots()
    budget = record["false_alarm_budget"]
    ax.axvspan(-2, 100 * budget, color="0.92", zorder=0, label=f"false-alarm budget ({budget:.0%} of the {twins})")
    for n, (name, rows) in enumerate(record["warning_vs_false_alarm"].items()):
        shown = [r for r in rows if r["mean_warning_time"] is not None]   # thresholds that warn of a crash
        x = [100 * r["false_alarm_share"] for r in shown]                 # %
        y = [r["mean_warning_time"] for r in shown]                       # s
        matched = record["matched_threshold"][name]
        when = "no threshold within the budget" if matched is None else f"matched threshold {matched:.0%}"
        ax.plot(x, y, STYLES[name], color=COLOURS[name], ms=5, label=f"{LABELS[name]}: {when}")
        labels = {}   # one label per point, naming every threshold there
        for xi, yi, r in zip(x, y, shown):
            warned = "" if r["warned_share"] == 1 else f" ({r['warned_share']:.0%} warned)"
            labels.setdefault((xi, yi), []).append(f"{r['threshold']:.0%}{warned}")
            if r["threshold"] == matched:
                ax.plot(xi, yi, "*", ms=14, color=COLOURS[name], mec="k", zorder=3)
        for point, names in labels.items():   # each approach's labels a line below the previous one's
            ax.annotate(", ".join(names), point, textcoords="offset points", xytext=(6, 4 - 10 * n), fontsize=7,
                        color=COLOURS[name])
    ax.set_xlim(-2, 102)
    ax.set_xlabel(f"{twins} alarmed: false-alarm share (%), P_col >= threshold at any assessment time")
    ax.set_ylabel(f"mean warning time on the warned {crashes} (s)")
    ax.set_title(f"{title}: warning time against false alarms on the {twins}\n"
                 f"a point per alarm threshold; star: the smallest threshold within {budget:.0%}", fontsize=10)
    ax.legend(fontsize=8, loc="best")
    fig.savefig(path, dpi=DPI)
    return fig


GUARD_LABELS = {"none": "no system", "ttc": "TTC rule (AEB baseline)", **LABELS,
                "hedged": "prediction-based, hedged by persistence (ours)"}
GUARD_STYLES = {"none": "*", "ttc": "d-.", **STYLES, "hedged": "P-"}
GUARD_COLOURS = {"none": "k", "ttc": "C3", **COLOURS, "hedged": "C9"}


def guard_figure(path: str, systems: dict, title: str):
    """Write crashes per 100 hazard episodes against false interventions per 100 km of hazard-free
    driving of a guardian sweep (``warpfrs guard``: system -> rows) to the PNG ``path``: on the left
    a curve per system, a point per threshold (labelled with it); on the right the same crashes as
    bars, one per system and threshold, each labelled with its false interventions, which stay
    readable where many points share a false-intervention rate (0 when no system intervened
    falsely). Returns the figure."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 5.5), layout="constrained")
    curve, bars = fig.subplots(1, 2, width_ratios=(1.2, 1))
    rates = [r["false_interventions_per_100km"] for rows in systems.values() for r in rows
             if r["false_interventions_per_100km"] is not None]
    top = max(rates, default=0.0)
    position, ticks = 0, []
    for name, rows in systems.items():
        shown = sorted((r for r in rows if r["false_interventions_per_100km"] is not None),
                       key=lambda r: (r["false_interventions_per_100km"], -r["crashes_per_100"]))
        x = [r["false_interventions_per_100km"] for r in shown]
        y = [r["crashes_per_100"] for r in shown]
        curve.plot(x, y, GUARD_STYLES[name], color=GUARD_COLOURS[name], ms=6 if name != "none" else 12,
                   label=GUARD_LABELS[name])
        labels = {}   # thresholds whose points nearly coincide (within 2 % of the x range) share one label
        for xi, yi, r in zip(x, y, shown):
            if r["threshold"] is not None:
                labels.setdefault((round(xi / (0.02 * (top or 1.0))), yi), (xi, []))[1].append(f"{r['threshold']:g}")
        for (_, yi), (xi, names) in labels.items():
            curve.annotate(", ".join(names), (xi, yi), textcoords="offset points", xytext=(5, 3), fontsize=7,
                           color=GUARD_COLOURS[name])
        for r in sorted(rows, key=lambda r: r["threshold"] if r["threshold"] is not None else 0):
            bars.bar(position, r["crashes_per_100"], color=GUARD_COLOURS[name], width=0.8)
            fi = r["false_interventions_per_100km"]
            text = "" if fi is None else f"{fi:,.0f}" if fi >= 100 else f"{fi:.3g}"
            bars.annotate(text, (position, r["crashes_per_100"]), textcoords="offset points", xytext=(0, 2),
                          ha="center", fontsize=7, rotation=90 if len(text) > 3 else 0)
            unit = " s" if name == "ttc" else ""
            ticks.append((position, "none" if r["threshold"] is None else f"{name} {r['threshold']:g}{unit}"))
            position += 1
        position += 0.5
    curve.set_xlabel("false interventions per 100 km (hazard-free episodes)")
    curve.set_ylabel("crashes per 100 hazard episodes")
    curve.set_title("a point per threshold (TTC: s; P_col: its value); lower left is better", fontsize=9)
    curve.set_ylim(bottom=0)
    curve.set_xlim(-0.03 * (top or 1.0), 1.1 * top or 1.0)
    curve.legend(fontsize=8, loc="best")
    bars.set_xticks([t for t, _ in ticks], [label for _, label in ticks], rotation=60, fontsize=7, ha="right")
    bars.set_ylabel("crashes per 100 hazard episodes")
    bars.set_title("per system and threshold; above each bar its false interventions per 100 km", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=DPI)
    return fig


# tab10, one colour per neighbour in the assess figure and its Rerun recording (0..255 RGB)
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


def colour(n: int) -> tuple:
    """The n-th neighbour's colour, 0..255 RGB."""
    return PALETTE[n % len(PALETTE)]


def series(a, values: np.ndarray, vid: int) -> np.ndarray:
    """(T,) ``values`` (N,) of neighbour ``vid`` at every assessment time, NaN where not assessed."""
    out = np.full(len(a.selection.times), np.nan)
    sel = a.neighbour == vid
    out[a.rows[sel, 0]] = values[sel]
    return out


def assess_figure(path: str, a):
    """Write P_col over time per neighbour of the assessment ``a`` (``scenarios.assess.Assessment``),
    a panel per approach, to the PNG ``path``; returns the figure."""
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
