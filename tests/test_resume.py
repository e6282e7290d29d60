"""`--resume` trusts no unit file it did not check (`scenarios.unit_files`): a resumed calibration on
unit files renamed, cut short, re-keyed, reshaped (also digested again, as by hand) or written on
other inputs either equals a fresh run or is refused in one line naming the file; the fingerprint
follows the inputs' content; an output may not be a unit file."""
import contextlib
import hashlib
import json
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_execution import APPROACHES, FIXTURE, GRID, scores, square

from scenarios import calibration, execution
from scenarios.execution import Options, Recipe, Unit
from scenarios.risk_loop import Models
from warpfrs.errors import InputError

PREDICTOR = Recipe("fake_predictor:RecordingPredictor")
KEYS = ["vehicle-times-00000", "vehicle-times-00016", "vehicle-times-00032"]


def recording_files(folder) -> list:
    return sorted(str(p) for p in Path(folder).glob("01_*.csv"))


def calibrate(folder, out, resume=False) -> dict:
    """The calibration record (timings dropped) of 48 vehicle-times x 6 ghosts of the recording in
    ``folder``, its unit files in ``out``."""
    units = calibration.units((str(folder),), Models("cpu", PREDICTOR, GRID), 48, 6, seed=3,
                              lane_change_share=0.5, approaches=APPROACHES)
    report = execution.run(units, {"grid": GRID.as_dict()}, Options(out=str(out), resume=resume, progress=False),
                           inputs=recording_files(folder))
    assert list(report.results) == KEYS and not report.failed
    return scores(report)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A recording copied from the fixture, a fresh run on it, and the unit files of a run on the
    same path after one of its speeds changed (then changed back)."""
    root = tmp_path_factory.mktemp("resume")
    folder = root / "rec"
    shutil.copytree(FIXTURE, folder)
    fresh = calibrate(folder, root / "fresh")
    tracks = folder / "01_tracks.csv"
    original = tracks.read_text()
    lines = original.splitlines(keepends=True)
    header = lines[0].split(",")
    row = lines[40].split(",")
    column = header.index("xVelocity")
    row[column] = f"{float(row[column]) + 100.5:.2f}"  # one more digit: a new size, read again (`memo`)
    tracks.write_text("".join(lines[:40] + [",".join(row)] + lines[41:]))
    calibrate(folder, root / "other")
    tracks.write_text(original)
    return folder, root / "fresh", root / "other", fresh


def another(a, b):
    """A unit index other than a."""
    return (a + 1 + b % 2) % 3


def rename(out, other, a, b, _):
    shutil.copy(out / f"{KEYS[a]}.json", out / f"{KEYS[another(a, b)]}.json")


def truncate(out, other, a, b, cut):
    path = out / f"{KEYS[a]}.json"
    data = path.read_bytes()
    path.write_bytes(data[:cut % max(len(data), 1)])


def rekey(out, other, a, b, _):
    b = another(a, b)
    shutil.copy(out / f"{KEYS[a]}.json", out / f"{KEYS[b]}.json")
    stored = json.loads((out / f"{KEYS[b]}.json").read_text())
    stored["key"] = KEYS[b]
    (out / f"{KEYS[b]}.json").write_text(json.dumps(stored))


def signed(stored: dict) -> dict:
    """`stored` with the digest the module docstring names (SHA-256 of the canonical JSON of key,
    fingerprint and result): a file edited by hand and digested again."""
    fields = {name: stored[name] for name in ("key", "fingerprint", "result")}
    return {**fields, "digest": hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()}


def rekey_signed(out, other, a, b, cut):
    rekey(out, other, a, b, cut)
    path = out / f"{KEYS[another(a, b)]}.json"
    path.write_text(json.dumps(signed(json.loads(path.read_text()))))


WRONG = [[[7.5]], {}, None, 7.5, float("nan"), [], "x"]


def reshape(out, other, a, b, cut, sign=False):
    """One entry of the result, or of its forecasts or times, replaced by a value of the wrong
    shape or range."""
    path = out / f"{KEYS[a]}.json"
    stored = json.loads(path.read_text())
    result = stored["result"]
    where = [result, result["forecast"], result["seconds"]][b]
    name = sorted(where)[cut % len(where)]
    where[name] = WRONG[cut % len(WRONG)]
    path.write_text(json.dumps(signed(stored) if sign else stored))


def reshape_signed(out, other, a, b, cut):
    reshape(out, other, a, b, cut, sign=True)


def from_other_inputs(out, other, a, b, _):
    shutil.copy(other / f"{KEYS[a]}.json", out / f"{KEYS[a]}.json")


def delete(out, other, a, b, _):
    os.remove(out / f"{KEYS[a]}.json")


MUTATIONS = st.lists(st.tuples(st.sampled_from([rename, truncate, rekey, rekey_signed, reshape,
                                                reshape_signed, from_other_inputs, delete]),
                               st.integers(0, 2), st.integers(0, 2), st.integers(0, 10**6)), max_size=2)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutations=MUTATIONS)
def test_a_resumed_run_equals_a_fresh_one_or_is_refused(runs, tmp_path_factory, mutations):
    folder, fresh_out, other_out, fresh = runs
    out = tmp_path_factory.mktemp("mutated") / "out"
    shutil.copytree(fresh_out, out)
    for mutate, a, b, cut in mutations:
        # a mutation that cannot read what an earlier one left (cut short, reshaped) stops there
        with contextlib.suppress(ValueError, KeyError, TypeError, AttributeError, IndexError, ZeroDivisionError):
            if (out / f"{KEYS[a]}.json").exists():
                mutate(out, other_out, a, b, cut)
    try:
        resumed = calibrate(folder, out, resume=True)
    except InputError as exc:
        assert str(exc).startswith(f"--resume: {out}{os.sep}vehicle-times-") and "\n" not in str(exc)
        return
    assert resumed == fresh


def test_replaced_inputs_change_the_fingerprint(tmp_path):
    """A recording's CSV replaced in place (the same path) makes the old unit files another run's."""
    data = tmp_path / "input.csv"
    data.write_text("1\n")
    units = [Unit("a", square, (2,)), Unit("b", square, (3,))]
    execution.run(units, {"n": 1}, Options(out=str(tmp_path / "out"), progress=False), inputs=[str(data)])
    os.remove(tmp_path / "out" / "b.json")
    data.write_text("2\n")
    with pytest.raises(InputError, match=r"a\.json was written with other arguments or inputs"):
        execution.run(units, {"n": 1}, Options(out=str(tmp_path / "out"), resume=True, progress=False),
                      inputs=[str(data)])


def test_an_output_may_not_be_a_unit_file(tmp_path):
    out = tmp_path / "out"
    units = [Unit("a", square, (2,))]
    options = Options(out=str(out), progress=False, outputs=(("--json", str(out / "a.json")),))
    with pytest.raises(InputError, match=r"--json .*a\.json: is the unit file of unit a in --out"):
        execution.run(units, {}, options)
    assert not out.exists()
