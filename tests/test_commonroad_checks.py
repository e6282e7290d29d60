"""`warpfrs data import-commonroad` refuses what is not traffic and writes its folder whole or not
at all: impossible physics, sizes the reader refuses, numbers that are not finite, a folder link;
a fuzz test of mutated scenario files checks every recording written against the project's own
reader and plausibility limits (`predictor.data.plausibility`)."""
import os
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

pytest.importorskip("commonroad")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from test_commonroad import DT, W, import_to, lanelet, straight_world, vehicle, write  # noqa: E402

from predictor.data.commonroad.importer import import_files  # noqa: E402
from predictor.data.highd import read_folder  # noqa: E402
from predictor.data.plausibility import track_problem  # noqa: E402
from warpfrs.errors import InputError  # noqa: E402

STEPS = 30  # time steps per car


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return scenario_text(tmp_path_factory.mktemp("base") / "base.xml")


def scenario_text(path):
    """A 200-m two-lane road with two cars of 30 time steps each, written to ``path``; the XML
    text."""
    x = np.linspace(0.0, 200.0, 6)
    road = [lanelet(1, straight_world(x, 0.0), straight_world(x, W), left_id=2),
            lanelet(2, straight_world(x, W), straight_world(x, 2 * W), right_id=1)]
    t = np.arange(STEPS) * DT
    cars = [vehicle(101, straight_world(10.0 + 20.0 * t, W / 2)),
            vehicle(102, straight_world(30.0 + 25.0 * t, 1.5 * W))]
    return open(write(path, road, cars)).read()


def edited(tmp_path, text, change, name="edited.xml"):
    """A copy of the scenario ``text`` after ``change(root)`` (an ElementTree root), its path."""
    root = ElementTree.fromstring(text.encode())
    change(root)
    path = tmp_path / name
    path.write_bytes(ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True))
    return path


def obstacle(root, oid=101):
    return next(o for o in root.iter("dynamicObstacle") if o.get("id") == str(oid))


def states(element):
    return [element.find("initialState"), *element.iter("state")]


def set_text(element, path, value):
    element.find(path).text = str(value)


def plausible(folder):
    """Every track of every recording in ``folder`` read back by the project's reader passes the
    plausibility limits."""
    for rec in read_folder(str(folder)):
        for track in rec.tracks:
            assert track_problem(track, rec.frame_rate) is None, (rec.path, track.id)


def import_lines(capsys, out, *paths, extra=()):
    status = import_to(out, *paths, extra=extra)
    captured = capsys.readouterr()  # the lines of the command, without the progress bar's
    lines = [e[e.index("warpfrs"):] for e in captured.err.splitlines() if "warpfrs" in e]
    return status, lines, captured.out


# --- impossible physics, per track or per file ---------------------------------------------------

def move_one_far(root):
    set_text(states(obstacle(root))[12], "position/point/x", 1e6)


def move_one_off_the_map(root):
    set_text(states(obstacle(root))[12], "position/point/x", 1e12)


def reverse_times(root):
    steps = states(obstacle(root))
    for k, state in enumerate(steps):
        set_text(state, "time/exact", len(steps) - 1 - k)


def leave_a_gap(root):
    for state in states(obstacle(root))[15:]:
        exact = state.find("time/exact")
        exact.text = str(int(exact.text) + 1000)


def zero_width(root):
    set_text(obstacle(root), "shape/rectangle/width", 0.0)


@pytest.mark.parametrize("change, reason", [
    (move_one_far, "speed"), (move_one_off_the_map, "a position is beyond 1e+08 m"),
    (reverse_times, "time steps do not increase"),
    (leave_a_gap, "a gap of 100 s between two states, beyond 1 s"),
    (zero_width, "width 0 m is outside 0.2..6 m"),
])
def test_an_impossible_track_is_left_out_with_one_line(base, tmp_path, capsys, change, reason):
    path = edited(tmp_path, base, change)
    status, err, out = import_lines(capsys, tmp_path / "out", path)
    assert status == 0
    assert len(err) == 1 and reason in err[0], err
    assert err[0].startswith(f"warpfrs data import-commonroad: {path}: obstacle 101 left out: ")
    assert "1 implausible tracks" in out
    (rec,) = read_folder(str(tmp_path / "out"))
    assert len(rec.tracks) == 1
    plausible(tmp_path / "out")


@pytest.mark.parametrize("value", ["1e-09", "0", "nan", "inf", "-0.1", "1000000.0"])
def test_a_time_step_that_is_no_time_step_refuses_the_file(base, tmp_path, capsys, value):
    path = edited(tmp_path, base, lambda root: root.set("timeStepSize", value))
    out = tmp_path / "out"
    status, err, _ = import_lines(capsys, out, path)
    assert status == 2 and len(err) == 2, err
    assert err[0].startswith(f"warpfrs data import-commonroad: {path}: ")
    assert "timeStepSize" in err[0] or "cannot be read" in err[0]
    assert err[1] == "warpfrs data: none of the 1 files could be converted"
    assert os.listdir(tmp_path) == ["edited.xml"]  # no folder, no hidden leftovers


@pytest.mark.parametrize("where", ["obstacle", "lanelet"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_a_coordinate_that_is_not_finite_is_one_line(base, tmp_path, capsys, where, value):
    def change(root):
        scope = obstacle(root) if where == "obstacle" else root.find("lanelet")
        next(scope.iter("x")).text = value

    bad = edited(tmp_path, base, change, "bad.xml")
    good = edited(tmp_path, base, lambda root: None, "good.xml")
    status, err, _ = import_lines(capsys, tmp_path / "out", bad, good)
    assert status == 0
    lines = [e for e in err if str(bad) in e]
    assert len(lines) == 1 and "not finite" in lines[0], err
    plausible(tmp_path / "out")


def test_frame_rate_and_folder_link_are_refused_up_front(base, tmp_path, capsys):
    path = edited(tmp_path, base, lambda root: None)
    for rate in ("1e9", "105", "nan"):
        status, err, _ = import_lines(capsys, tmp_path / "new", path, extra=["--frame-rate", rate])
        assert status == 2 and len(err) == 1 and "--frame-rate" in err[0], err
    target = tmp_path / "target"
    target.mkdir()
    os.symlink(target, tmp_path / "link")
    status, err, _ = import_lines(capsys, tmp_path / "link", path)
    assert status == 2 and err == [f"warpfrs data: -o {tmp_path / 'link'}: is a symbolic link; "
                                   f"name the folder itself"]
    assert os.listdir(target) == [] and not (tmp_path / "new").exists()


def test_a_failed_overwrite_leaves_the_folder_as_it_was(base, tmp_path):
    """An import stopped on its second file (here by the report callback) leaves the earlier
    recordings and ``sources.csv`` untouched: the new ones are written beside, swapped in at the end."""
    paths = [edited(tmp_path, base, lambda root: None, f"{name}.xml") for name in "ABC"]
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    import_files([str(p) for p in paths], str(out), overwrite=True, progress=False)
    before = {name: (out / name).read_bytes() for name in os.listdir(out)}

    def stop(path, reason):
        raise KeyboardInterrupt(reason)

    bad = edited(tmp_path, base, lambda root: root.set("timeStepSize", "0"), "BAD.xml")
    with pytest.raises(KeyboardInterrupt):
        import_files([str(paths[0]), str(bad)], str(out), overwrite=True, report=stop, progress=False)
    assert {name: (out / name).read_bytes() for name in os.listdir(out)} == before
    assert sorted(os.listdir(tmp_path)) == ["A.xml", "B.xml", "BAD.xml", "C.xml", "out"]
    import_files([str(paths[1])], str(out), overwrite=True, progress=False)  # replaces, keeps notes
    assert sorted(os.listdir(out)) == ["01_recordingMeta.csv", "01_tracks.csv", "01_tracksMeta.csv",
                                       "notes.txt", "sources.csv"]
    assert (out / "sources.csv").read_text().splitlines()[1].startswith("01,B.xml,")
    with pytest.raises(InputError, match="none of the 1 files"):
        import_files([str(bad)], str(out), overwrite=True, progress=False)
    assert sorted(os.listdir(out))[0] == "01_recordingMeta.csv"


# --- fuzz: whatever is written passes the reader and the plausibility limits -------------------

NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(
    [0.0, -1.0, 1e-9, 1e12, -1e300, 1e8, 0.5]), st.integers(-10**9, 10**9))
FIELDS = ("x", "y", "exact", "length", "width", "originXShift")


@st.composite
def mutations(draw):
    """A list of edits to a scenario: numbers replaced (coordinates, time steps, sizes, the time
    step size), elements removed or repeated (structure)."""
    edits = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(("number", "number", "remove", "repeat", "dt")))
        edits.append((kind, draw(st.sampled_from(FIELDS + ("point", "state", "lanelet"))),
                      draw(st.integers(0, 10**6)), draw(NUMBERS)))
    return edits


def apply(root, edits):
    parents = {child: parent for parent in root.iter() for child in parent}
    for kind, tag, pick, value in edits:
        if kind == "dt":
            root.set("timeStepSize", str(value))
            continue
        found = [e for e in root.iter(tag if kind != "number" or tag in FIELDS else "x")]
        if not found:
            continue
        element = found[pick % len(found)]
        if kind == "number":
            element.text = str(value)
        elif kind == "remove" and element in parents:
            parents[element].remove(element)
        elif kind == "repeat" and element in parents:
            parents[element].append(element)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=mutations())
def test_mutated_scenarios_are_refused_or_written_plausible(base, tmp_path_factory, edits):
    folder = tmp_path_factory.mktemp("fuzz")
    path = edited(folder, base, lambda root: apply(root, edits))
    out = folder / "out"
    status = import_to(out, path)  # an exception other than InputError fails the test
    assert status in (0, 2)
    if status == 2:
        assert os.listdir(folder) == ["edited.xml"]
    else:
        plausible(out)
