"""The Rerun recording and the figures of a tiny run, read back with Rerun's and matplotlib's own APIs."""
import re

import numpy as np
import pytest
from fake_predictor import RecordingPredictor
from rerun_rows import at_times, image_of, inside, read_rows, road_views, seconds, view_frame_points

from scenarios import rerun_log, risk_loop, sweep
from scenarios.cutin import CutIn
from warpfrs import Axis, Grid

K = risk_loop.STEPS
PLAN_LABELS = ["t+0.4", "t+0.8", "t+1.2", "t+1.6", "t+2.0"]
# x reaches 2 s ahead at 28 m/s; the y cells are not symmetric about 0, so no row maps onto itself
# when flipped.
GRID = Grid(Axis(-2.0, 70.0, 4.0, "grid.x"), Axis(-4.0, 5.0, 1.0, "grid.y"),
            Axis(26.0, 30.0, 0.8, "grid.vx"), Axis(-1.2, 1.2, 0.4, "grid.vy"))


@pytest.fixture(scope="module")
def pairs():
    loop = risk_loop.RiskLoop(risk_loop.make_engine("cpu", GRID), RecordingPredictor(),
                              ("predicted", "markov", "markov_measured"), keep_frs=True)
    return [(e, loop.run(e)) for e in (CutIn(v_ego=31.0, v_diff=3.0), CutIn(v_ego=30.0, v_diff=4.0))]


@pytest.fixture(scope="module")
def recording(pairs, tmp_path_factory):
    from scenarios.rerun_log import write_recording

    path = tmp_path_factory.mktemp("rerun") / "run.rrd"
    write_recording(str(path), pairs, GRID)
    return str(path)


def test_rerun_recording_reads_back(pairs, recording):
    import rerun as rr

    entities, times, ranges = set(), {}, []
    for chunk in rr.chunk.RrdReader(recording).stream().to_chunks():
        entities.add(chunk.entity_path)
        batch = chunk.to_record_batch()
        if "t" in batch.schema.names:
            times.setdefault(chunk.entity_path, set()).update(batch.column("t").to_pylist())
        if "colour_range" in batch.schema.names:
            ranges += [tuple(r) for r in batch.column("colour_range").to_pylist()]
    for event, result in pairs:
        root = f"/{event.name}"
        expect = {f"{root}/world/ego", f"{root}/world/other", f"{root}/world/lanes", f"{root}/p_col/threshold",
                  f"{root}/view", f"{root}/colour_range"}
        expect |= {f"{root}/p_col/{a}" for a in result.p_col}
        expect |= {f"{root}/frs/{a}/step_{k}" for a in result.p_col for k in range(1, 6)}
        assert expect <= entities
        stamps = sorted(seconds(t) for t in times[f"{root}/p_col/predicted"])
        assert np.allclose(stamps, result.times)
    vmax = rerun_log.colour_range([r for _, r in pairs])
    assert len(ranges) == len(pairs) and ranges == [pytest.approx((rerun_log.FLOOR, vmax))] * len(pairs)


def test_heatmaps_sit_on_their_cells_under_the_boxes(pairs, recording):
    rows = read_rows(recording)
    corner = np.array([GRID.x.lo - GRID.x.step / 2, GRID.y.lo - GRID.y.step / 2])
    vmax = rerun_log.colour_range([r for _, r in pairs])
    for event, result in pairs:
        translation = {t: v[0] for t, v in at_times(rows[f"/{event.name}/frs"], "Transform3D:translation").items()}
        scale = {t: v[0] for t, v in at_times(rows[f"/{event.name}/frs"], "Transform3D:scale").items()}
        for approach in result.frs:
            images = {round(seconds(r["t"]), 6): image_of(r) for r in rows[f"/{event.name}/frs/{approach}/step_{K}"]
                      if r.get("Image:buffer")}
            for i, t in enumerate(np.round(result.times, 6)):
                assert np.allclose(translation[t], [*(result.origin[i] + corner), 0.0], atol=1e-4)
                assert np.allclose(scale[t], [GRID.x.step, GRID.y.step, 1.0])
                if not np.isfinite(result.p_col[approach][i]):
                    continue
                frs = result.frs[approach][i, K]
                assert images[t].shape == (GRID.y.n, GRID.x.n, 4)
                # rows: y ascending, not flipped; the recording's one colour scale
                assert np.array_equal(images[t], rerun_log.heat_rgba(frs.T, vmax))
                # pixel (col, row) spans [col, col + 1] x [row, row + 1] before the transform
                ix, iy = np.unravel_index(np.argmax(frs), frs.shape)
                hot = np.array(translation[t][:2]) + (np.array([ix, iy]) + 0.5) * scale[t][:2]
                assert np.allclose(hot, result.origin[i] + (GRID.x.centres[ix], GRID.y.centres[iy]), atol=1e-4)
                if approach == "predicted":       # the likeliest cell overlaps the other car at t + 2 s
                    gap = np.abs(hot - event.other(t + K * risk_loop.DT).position[0])
                    assert np.all(gap < (np.array([event.length, event.width]) + scale[t][:2]) / 2)


def test_ego_plan_lanes_and_threshold(pairs, recording):
    rows = read_rows(recording)
    for event, result in pairs:
        root = f"/{event.name}"
        centres = at_times(rows[f"{root}/world/ego_plan"], "Boxes2D:centers")
        labels = at_times(rows[f"{root}/world/ego_plan"], "Boxes2D:labels")
        assert len(centres) == len(result.times)
        for i, t in enumerate(np.round(result.times, 6)):
            assert np.allclose(centres[t], risk_loop.ego_plan(event, t) + result.origin[i], atol=1e-4)
        assert [r["static"] for r in rows[f"{root}/world/lanes"]] == [True]
        assert labels[round(float(result.times[0]), 6)] == PLAN_LABELS     # 12 m apart: every label is clear
        threshold = rows[f"{root}/p_col/threshold"]
        style = [r for r in threshold if r["static"]]
        assert len(style) == 1 and style[0]["SeriesLines:names"] == ["20% threshold"]
        values = [r for r in threshold if not r["static"]]        # one column: the run's first and last time
        assert [seconds(r["t"]) for r in values] == pytest.approx([result.times[0], result.times[-1]])
        assert [r["Scalars:scalars"] for r in values] == [[risk_loop.THRESHOLD]] * 2


def test_blueprint_opens_on_road_views_and_the_plot(pairs, recording):
    rows = read_rows(recording, blueprint=True)
    views = {path: r[0] for path, r in rows.items() if "ViewBlueprint:space_origin" in r[0]}
    queries = {path: r[0]["ViewContents:query"] for path, r in rows.items() if "ViewContents:query" in r[0]}
    for event, result in pairs:
        root = f"/{event.name}"
        roads = [p for p, v in views.items() if v["ViewBlueprint:class_identifier"] == ["2D"]
                 and v["ViewBlueprint:space_origin"] == [f"{root}/view"]]
        shown = {q for p in roads for q in queries[f"{p}/ViewContents"]}
        assert {f"{root}/frs/{a}/step_{K}" for a in result.frs} <= shown and f"{root}/world/**" in shown
        assert len(roads) == len(result.frs)
        assert any(v["ViewBlueprint:class_identifier"] == ["TimeSeries"]
                   and v["ViewBlueprint:space_origin"] == [f"{root}/p_col"] for v in views.values())


UNIT = re.compile(r"\(.+\)$")


def axis_labels(fig) -> list:
    """Every axis label of a figure; a colour bar has one, on its long axis."""
    return [label for ax in fig.axes
            for label in ([ax.get_ylabel()] if ax.get_label() == "<colorbar>" else [ax.get_xlabel(), ax.get_ylabel()])]


def test_event_figure(pairs, tmp_path):
    from scenarios.plots import event_figure

    event, result = pairs[0]
    fig = event_figure(str(tmp_path / "event.png"), event, result, GRID, t_frs=2.4)
    assert (tmp_path / "event.png").stat().st_size > 10_000
    labels = axis_labels(fig)
    assert len(labels) == 2 * 4 + 1 and all(UNIT.search(label) for label in labels), labels
    maps = [ax for ax in fig.axes if "FRS" in ax.get_title()]
    assert len(maps) == 3                 # both Markov baselines and the prediction
    for ax in maps:
        assert ax.get_aspect() == 1.0
        assert "FRS at t + 2.0 s" in ax.get_title() and "assessed at t = 2.4 s" in ax.get_title()
    (p_col,) = [ax for ax in fig.axes if ax.get_title().startswith("P_col")]
    legend = [text.get_text() for text in p_col.get_legend().get_texts()]
    assert any("measured input" in label for label in legend)
    assert any(label.startswith("crash at") for label in legend)
    stars = [line for line in p_col.get_lines() if line.get_marker() == "*"]
    assert len(stars) == sum(result.t20(a) is not None for a in result.p_col)


def test_sweep_figure(pairs, tmp_path):
    from scenarios.plots import sweep_figure

    rows = sweep.sweep_record(pairs)["events"]
    fig = sweep_figure(str(tmp_path / "sweep.png"), rows, "cut-in sweep", "v_ego", "v_diff")
    assert (tmp_path / "sweep.png").stat().st_size > 10_000
    assert all(UNIT.search(label) for label in axis_labels(fig))
    (ax,) = fig.axes
    assert ax.get_title().startswith("cut-in sweep")
    labels = [text.get_text() for text in fig.legends[0].get_texts()]
    assert len(labels) == 3 * 2 and "Markov baseline (measured input), v_diff 4 m/s" in labels


def test_heatmaps_of_a_moving_grid_follow_its_frame(tmp_path):
    """On a moving grid each step's image carries its own shift, drift k dt in cells: through both
    transforms the likeliest cell lands where the engine puts it, on the other car at t + 2 s."""
    from scenarios.rerun_log import write_recording

    grid = Grid(Axis(-10.0, 10.0, 2.0, "grid.x"), Axis(-4.0, 5.0, 1.0, "grid.y"), GRID.vx, GRID.vy, "moving")
    loop = risk_loop.RiskLoop(risk_loop.make_engine("cpu", grid), RecordingPredictor(), ("predicted",), keep_frs=True)
    event = CutIn(v_ego=31.0, v_diff=3.0)
    result = loop.run(event)
    assert np.all(result.drift[:, 0] > 26.0)
    path = str(tmp_path / "moving.rrd")
    write_recording(path, [(event, result)], grid)
    rows = read_rows(path)
    frame = {t: v[0] for t, v in at_times(rows[f"/{event.name}/frs"], "Transform3D:translation").items()}
    step_rows = rows[f"/{event.name}/frs/predicted/step_{K}"]
    shift = {t: v[0] for t, v in at_times(step_rows, "Transform3D:translation").items()}
    images = {round(seconds(r["t"]), 6): image_of(r) for r in step_rows if r.get("Image:buffer")}
    vmax = rerun_log.colour_range([result])
    for i, t in enumerate(np.round(result.times, 6)):
        expected = result.drift[i] * K * risk_loop.DT / (grid.x.step, grid.y.step)
        assert np.allclose(shift[t][:2], expected, atol=1e-5)
        frs = result.frs["predicted"][i, K]
        assert np.array_equal(images[t], rerun_log.heat_rgba(frs.T, vmax))
        ix, iy = np.unravel_index(np.argmax(frs), frs.shape)
        hot = np.array(frame[t][:2]) + (np.array([ix, iy]) + np.array(shift[t][:2]) + 0.5) * (grid.x.step,
                                                                                              grid.y.step)
        assert np.allclose(hot, result.frame_origin(i, K) + (grid.x.centres[ix], grid.y.centres[iy]), atol=1e-4)
        gap = np.abs(hot - event.other(t + K * risk_loop.DT).position[0])
        assert np.all(gap < (np.array([event.length, event.width]) + (grid.x.step, grid.y.step)) / 2)


def test_heatmap_colours_are_clear_at_zero_and_rise_with_probability(rng):
    p = np.concatenate([[0.0, rerun_log.FLOOR, 0.3], rng.uniform(0.0, 0.3, 200) ** 3])
    rgba = rerun_log.heat_rgba(p, 0.3)
    clear = p <= rerun_log.FLOOR
    assert clear[:2].all() and clear[3:].any() and (~clear).sum() > 50
    assert np.all(rgba[clear, 3] == 0) and np.all(rgba[~clear, 3] >= round(0.4 * 255))
    order = np.argsort(p[~clear])
    assert np.all(np.diff(rgba[~clear, 3][order].astype(int)) >= 0)          # opacity rises with p
    assert rgba[2, 3] == round(0.9 * 255) and np.array_equal(rerun_log.heat_rgba(p, 0.3), rgba)


def test_road_views_open_on_the_road_the_cars_the_plan_and_the_reach_set(pairs, recording):
    """Each road view follows the ego with y up, and its default framing holds the road's full
    width and, at every t, both cars, the plan and the shown FRS cells above the floor."""
    rows = read_rows(recording)
    views = road_views(recording)
    vmax = rerun_log.colour_range([r for _, r in pairs])
    assert len(views) == sum(len(r.frs) for _, r in pairs)
    assert all(rerun_log.scale_text(vmax) in v[0] for v in views.values())    # the one colour scale, stated
    for event, result in pairs:
        root = f"/{event.name}"
        lanes = np.array(rows[f"{root}/world/lanes"][0]["LineStrips2D:strips"], dtype=float)
        for approach in result.frs:
            (_, _, x_range, y_range), = [v for v in views.values() if f"{root}/frs/{approach}/step_{K}" in v[1]]
            assert inside(np.stack([np.zeros_like(lanes[:, 0, 1]), -lanes[:, 0, 1]], 1), x_range, y_range)
            frs_move = at_times(rows[f"{root}/frs"], "Transform3D:translation")
            step = rows[f"{root}/frs/{approach}/step_{K}"]
            shifts = at_times(step, "Transform3D:translation")
            images = {round(seconds(r["t"]), 6): image_of(r) for r in step if r.get("Image:buffer")}
            shown = 0
            for t in np.round(result.times, 6):
                x_ego = at_times(rows[f"{root}/view"], "Transform3D:translation")[t][0][0]
                assert x_ego == pytest.approx(event.ego(t).position[0, 0], abs=1e-4)
                for path in ("world/ego", "world/other", "world/ego_plan"):
                    assert inside(view_frame_points(rows, root, path, t), x_range, y_range), (path, t)
                if t in images:
                    iy, ix = np.nonzero(images[t][..., 3])
                    corner = np.array(frs_move[t][0][:2]) + np.array(shifts[t][0][:2]) * (GRID.x.step, GRID.y.step)
                    for dx, dy in ((0, 0), (1, 1)):
                        cells = corner + np.stack([ix + dx, iy + dy], 1) * (GRID.x.step, GRID.y.step)
                        assert inside((cells - (x_ego, 0.0)) * (1, -1), x_range, y_range), (approach, t)
                    shown += len(ix)
            assert shown > 0


def rgb(colours) -> list:
    """(r, g, b) of Rerun's packed 0xRRGGBBAA colours."""
    return [((c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255) for c in colours]


def test_candidates_are_coloured_by_risk(tmp_path):
    import rerun as rr

    path = str(tmp_path / "c.rrd")
    rec = rr.RecordingStream("test")
    rec.save(path)
    plans = np.cumsum(np.full((3, K, 2), (8.0, 0.5)), axis=1)
    rerun_log.log_candidates(rec, "ev", plans, [0.0, risk_loop.THRESHOLD, 1.0], chosen=0)
    rec.flush()
    rec.disconnect()
    rows = read_rows(path)
    assert rgb(rows["/ev/world/candidates"][0]["LineStrips2D:colors"]) == [(40, 190, 80), (235, 200, 40),
                                                                           (225, 40, 40)]   # green, yellow at 20 %, red
    chosen = rows["/ev/world/chosen"][0]
    assert chosen["LineStrips2D:labels"] == ["chosen: risk 0%"]
    assert rgb(chosen["LineStrips2D:colors"]) == [rerun_log.COLOURS["ego_plan"]]
    assert np.allclose(chosen["LineStrips2D:strips"][0], plans[0])
    assert chosen["LineStrips2D:draw_order"] > rows["/ev/world/candidates"][0]["LineStrips2D:draw_order"]


def test_plan_labels_keep_clear_of_each_other_and_the_cars():
    """At 5 m/s the plan's boxes are 2 m apart: the labels kept are LABEL_GAP apart, the last first."""
    plan = np.stack([2.0 * np.arange(1, K + 1), np.zeros(K)], 1)
    cars = np.array([[0.0, 0.0], [9.0, 0.2], [4.0, 3.5]])
    labels = rerun_log.spaced_labels(plan, PLAN_LABELS, cars)
    kept = [i for i, label in enumerate(labels) if label]
    assert labels == ["", "t+0.8", "", "", ""]              # t+1.6 and t+2.0 sit on the car at 9 m
    anchors = np.concatenate([cars, plan[kept]])
    for a in range(len(anchors)):
        for b in range(a + 1, len(anchors)):
            assert np.any(np.abs(anchors[a] - anchors[b]) >= rerun_log.LABEL_GAP)


def test_look_opens_on_the_first_alarm(pairs, recording):
    """`python -m scenarios.look` pauses the viewer at the first event's first alarm of any approach."""
    from scenarios.look import alarm_time, parse

    firsts = [pairs[0][1].t20(a) for a in pairs[0][1].p_col if pairs[0][1].t20(a) is not None]
    assert firsts and alarm_time(recording) == pytest.approx(min(firsts))      # of the event in the first tab
    assert [k.name for k in parse(["--kinds", "assess,cutin"]).kinds] == ["assess", "cutin"]
    for bad in (["--kinds", "cutin,nope"], ["--width", "4"]):
        with pytest.raises(SystemExit) as exit_:
            parse(bad)
        assert exit_.value.code == 2


def test_look_shrinks_a_screenshot_keeping_its_colours():
    """`--width`: the picture scaled to that width in at most 256 colours, a flat colour kept to
    within 3 of 255 a channel."""
    import io

    from PIL import Image

    from scenarios.look import shrink

    picture = np.zeros((100, 160, 3), np.uint8)
    picture[:, :80] = rerun_log.COLOURS["ego"]
    picture[:, 80:] = np.linspace(0, 255, 80)[None, :, None].astype(np.uint8)
    png = io.BytesIO()
    Image.fromarray(picture).save(png, format="PNG")
    small = Image.open(io.BytesIO(shrink(png.getvalue(), 80)))
    assert small.size == (80, 50) and small.mode == "P" and len(small.getcolors(256)) <= 256
    kept = np.asarray(small.convert("RGB"))[25, 10].astype(int)
    assert np.all(np.abs(kept - rerun_log.COLOURS["ego"]) <= 3)


def guard_frames() -> list:
    """A tiny guarded cut-in in highway-env's frame (y to the right, the middle lane at 4 m): the ego
    at 30 m/s, the hazard cutting in 15 m ahead, a car beside the hazard's path and one far behind;
    the system intervenes at decisions 3 .. 5 with three candidates."""
    from scenarios.guardian.systems import Decision

    frames = []
    for i in range(13):
        t = 0.2 * i
        ego = np.array([100.0 + 30.0 * t, 4.0])
        decision = Decision(None, 0.05 + 0.05 * i)
        if 3 <= i <= 5:
            tau = risk_loop.DT * np.arange(1, K + 1)
            plans = np.stack([np.stack([ego[0] + (30.0 + a / 2 * tau) * tau, np.full(K, y)], 1)
                              for a, y in ((-6.0, 4.0), (0.0, 0.0), (0.0, 4.0))])
            decision = Decision("brake", decision.value, plans, np.array([0.02, 0.2, 0.9]), 0)
        frames.append({"t": t, "ego": ego, "hazard": np.array([115.0 + 27.0 * t, 8.0 - 1.5 * t]),
                       "others": np.array([[140.0 + 27.0 * t, 0.0], [ego[0] - 200.0, 0.0]]), "decision": decision})
    return frames


def test_guard_recording_opens_on_the_ego_the_hazard_and_the_candidates(tmp_path):
    """The guard's road view follows the ego with y up; its framing holds the road's width, the ego,
    the hazard and every candidate at every decision, not the whole traffic; candidates coloured by
    risk on one stated scale, the chosen one thick and labelled, cleared when the driver drives."""
    from scenarios.guardian.episodes import Episode
    from scenarios.guardian.observe import BOUNDS, to_road
    from scenarios.guardian.recording import write_episode

    path, frames = str(tmp_path / "guard.rrd"), guard_frames()
    write_episode(path, Episode("cutin", 0, 0), "predicted", 0.2, frames)
    rows, views, root = read_rows(path), road_views(path), "/cutin-0000"
    (name, contents, x_range, y_range), = views.values()
    assert rerun_log.RISK_SCALE in name and contents == [f"{root}/world/**"]
    assert inside(np.stack([np.zeros(len(BOUNDS)), -BOUNDS], 1), x_range, y_range)    # the road's full width
    candidates = at_times(rows[f"{root}/world/candidates"], "LineStrips2D:strips")
    colours = at_times(rows[f"{root}/world/candidates"], "LineStrips2D:colors")
    for frame in frames:
        t = round(frame["t"], 6)
        x_ego = frame["ego"][0]
        assert at_times(rows[f"{root}/view"], "Transform3D:translation")[t][0][:2] == pytest.approx([x_ego, 0.0])
        for part in ("world/ego", "world/hazard"):
            assert inside(view_frame_points(rows, root, part, t), x_range, y_range), (part, t)
        far = view_frame_points(rows, root, "world/traffic", t)[1]
        assert not inside(far, x_range, y_range)                         # the car 200 m behind is not framed
        if frame["decision"].plans is None:
            assert t not in candidates
            continue
        strips = np.array(candidates[t])                                     # each from the ego now
        assert np.allclose(strips[:, 0], to_road(frame["ego"])) and np.allclose(strips[:, 1:],
                                                                                to_road(frame["decision"].plans))
        assert inside((strips.reshape(-1, 2) - (x_ego, 0.0)) * (1, -1), x_range, y_range)
        assert rgb(colours[t]) == [rerun_log.risk_colour(r) for r in frame["decision"].risks]
    cleared = [round(seconds(r["t"]), 6) for r in rows[f"{root}/world/candidates"] if r.get("Clear:is_recursive")]
    assert cleared == [round(f["t"], 6) for f in frames if f["decision"].plans is None]
    chosen = [r for r in rows[f"{root}/world/chosen"] if r.get("LineStrips2D:labels")]
    assert len(chosen) == 3 and chosen[0]["LineStrips2D:labels"] == ["chosen: risk 2%"]
    thin = [r["LineStrips2D:radii"][0] for r in rows[f"{root}/world/candidates"] if r.get("LineStrips2D:radii")]
    assert len(thin) == 3 and chosen[0]["LineStrips2D:radii"][0] > max(thin)
    hazard = at_times(rows[f"{root}/world/hazard"], "Boxes2D:labels")
    assert set(map(tuple, hazard.values())) == {("cutin",)}
    nominal = at_times(rows[f"{root}/p_col/nominal"], "Scalars:scalars")
    assert [nominal[round(f["t"], 6)][0] for f in frames] == pytest.approx([f["decision"].value for f in frames])
    level = [r["Scalars:scalars"] for r in rows[f"{root}/p_col/threshold"] if not r["static"]]
    assert level == [[0.2], [0.2]]
