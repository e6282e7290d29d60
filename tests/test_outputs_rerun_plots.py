"""The Rerun recording and the figures of a tiny run, read back with Rerun's and matplotlib's own APIs."""
import re

import numpy as np
import pytest
from fake_predictor import RecordingPredictor

from scenarios import risk_loop, sweep
from scenarios.cutin import CutIn
from warpfrs import Axis, Grid

K = risk_loop.STEPS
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


def seconds(stamp) -> float:
    """A value of the duration timeline ``t`` in s."""
    return stamp.total_seconds() if hasattr(stamp, "total_seconds") else stamp * 1e-9


def read_rows(path: str, blueprint: bool = False) -> dict:
    """Entity path -> rows ({column: value}, "static": bool) of the recording (or its blueprint)."""
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    out = {}
    for chunk in reader.stream(store=reader.blueprints()[0] if blueprint else None).to_chunks():
        columns = chunk.to_record_batch().to_pydict()
        for values in zip(*columns.values()):
            out.setdefault(chunk.entity_path, []).append(dict(zip(columns, values), static=chunk.is_static))
    return out


def at_times(rows: list, column: str) -> dict:
    """Assessment time (s, rounded to 1e-6) -> the batch of ``column`` logged then."""
    return {round(seconds(r["t"]), 6): r[column] for r in rows if not r["static"] and r.get(column)}


def test_rerun_recording_reads_back(pairs, recording):
    import rerun as rr

    entities, times, depth_ranges = set(), {}, set()
    for chunk in rr.chunk.RrdReader(recording).stream().to_chunks():
        entities.add(chunk.entity_path)
        batch = chunk.to_record_batch()
        if "t" in batch.schema.names:
            times.setdefault(chunk.entity_path, set()).update(batch.column("t").to_pylist())
        if "DepthImage:depth_range" in batch.schema.names:
            depth_ranges.update(tuple(r) for row in batch.column("DepthImage:depth_range").to_pylist()
                                for r in row or [])
    for event, result in pairs:
        root = f"/{event.name}"
        expect = {f"{root}/world/ego", f"{root}/world/other", f"{root}/world/lanes", f"{root}/p_col/threshold"}
        expect |= {f"{root}/p_col/{a}" for a in result.p_col}
        expect |= {f"{root}/frs/{a}/step_{k}" for a in result.p_col for k in range(1, 6)}
        assert expect <= entities
        stamps = sorted(seconds(t) for t in times[f"{root}/p_col/predicted"])
        assert np.allclose(stamps, result.times)
    assert len(depth_ranges) == 1       # one colour range for the whole recording


def test_heatmaps_sit_on_their_cells_under_the_boxes(pairs, recording):
    rows = read_rows(recording)
    corner = np.array([GRID.x.lo - GRID.x.step / 2, GRID.y.lo - GRID.y.step / 2])
    for event, result in pairs:
        translation = {t: v[0] for t, v in at_times(rows[f"/{event.name}/frs"], "Transform3D:translation").items()}
        scale = {t: v[0] for t, v in at_times(rows[f"/{event.name}/frs"], "Transform3D:scale").items()}
        for approach in result.frs:
            image_rows = rows[f"/{event.name}/frs/{approach}/step_{K}"]
            buffers, formats = at_times(image_rows, "DepthImage:buffer"), at_times(image_rows, "DepthImage:format")
            for i, t in enumerate(np.round(result.times, 6)):
                assert np.allclose(translation[t], [*(result.origin[i] + corner), 0.0], atol=1e-4)
                assert np.allclose(scale[t], [GRID.x.step, GRID.y.step, 1.0])
                if not np.isfinite(result.p_col[approach][i]):
                    continue
                assert (formats[t][0]["height"], formats[t][0]["width"]) == (GRID.y.n, GRID.x.n)
                image = np.frombuffer(bytes(buffers[t][0]), np.float32).reshape(GRID.y.n, GRID.x.n)
                assert np.array_equal(image, result.frs[approach][i, K].T)     # rows: y ascending, not flipped
                # pixel (col, row) spans [col, col + 1] x [row, row + 1] before the transform
                row, col = np.unravel_index(np.argmax(image), image.shape)
                hot = np.array(translation[t][:2]) + (np.array([col, row]) + 0.5) * scale[t][:2]
                ix, iy = np.unravel_index(np.argmax(result.frs[approach][i, K]), (GRID.x.n, GRID.y.n))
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
            assert labels[t] == ["t+0.4", "t+0.8", "t+1.2", "t+1.6", "t+2.0"]
        assert [r["static"] for r in rows[f"{root}/world/lanes"]] == [True]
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
                 and v["ViewBlueprint:space_origin"] == [root]]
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
    buffers = at_times(step_rows, "DepthImage:buffer")
    for i, t in enumerate(np.round(result.times, 6)):
        expected = result.drift[i] * K * risk_loop.DT / (grid.x.step, grid.y.step)
        assert np.allclose(shift[t][:2], expected, atol=1e-5)
        image = np.frombuffer(bytes(buffers[t][0]), np.float32).reshape(grid.y.n, grid.x.n)
        row, col = np.unravel_index(np.argmax(image), image.shape)
        hot = np.array(frame[t][:2]) + (np.array([col, row]) + np.array(shift[t][:2]) + 0.5) * (grid.x.step,
                                                                                                grid.y.step)
        ix, iy = np.unravel_index(np.argmax(result.frs["predicted"][i, K]), (grid.x.n, grid.y.n))
        assert np.allclose(hot, result.frame_origin(i, K) + (grid.x.centres[ix], grid.y.centres[iy]), atol=1e-4)
        gap = np.abs(hot - event.other(t + K * risk_loop.DT).position[0])
        assert np.all(gap < (np.array([event.length, event.width]) + (grid.x.step, grid.y.step)) / 2)
