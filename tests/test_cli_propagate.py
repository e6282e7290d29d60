"""`warpfrs propagate` end to end: a valid case, and every class of invalid input (exit 2)."""
import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from warpfrs.device import init_warp

K = 3
CASE = {
    "grid": {"x": [-2, 30, 2], "y": [-3, 3, 1], "vx": [8, 14, 0.5], "vy": [-1, 1, 0.25]},
    "inputs": {"ax": [-3, 2, 1], "ay": [-1, 1, 0.5]},
    "dt": 0.4,
    "steps": K,
    "mapping": "split",
    "constraints": {"a_max": 11.5, "v_switch": 7.319, "heading_max": 0.1},
    "initial": {"state": [0.0, 0.3, 11.2, 0.1]},
    "model": {"kind": "predicted",
              "weights": [[0.6, 0.3, 0.1]] * K,
              "mean": [[[0.2, 0.0], [-0.5, 0.4], [0.1, -0.4]]] * K,
              "std": [[[0.8, 0.2], [0.5, 0.3], [0.6, 0.3]]] * K,
              "rho": [[0.1, -0.3, 0.4]] * K},
    "vehicle": {"length": 4, "width": 2},
    "ego": {"length": 4, "width": 2, "positions": [[3.0, 1.5], [7.5, 1.8], [12.0, 2.0]]},
}


def cli(*args):
    return subprocess.run([sys.executable, "-m", "warpfrs.cli", *args], capture_output=True, text=True, timeout=300)


def write_case(tmp_path, case, name="case.json"):
    path = tmp_path / name
    path.write_text(case if isinstance(case, str) else json.dumps(case))
    return path


def test_valid_case_writes_the_npz(tmp_path):
    out = tmp_path / "out.npz"
    run = cli("propagate", str(write_case(tmp_path, CASE)), "-o", str(out), "--device", "cpu")
    assert run.returncode == 0, run.stderr
    assert "collision probability" in run.stdout
    data = np.load(out)
    assert data["p"].shape == (K + 1, 17, 7, 13, 9) and data["p"].dtype == np.float32
    assert data["q"].shape == (K, 6, 5)
    for key in ("outside", "stuck"):
        assert data[key].shape == (K + 1,)
    assert data["collision_step"].shape == (K,)
    np.testing.assert_allclose(data["p"].reshape(K + 1, -1).sum(axis=1) + data["outside"], 1, atol=2e-6)
    pk = data["collision_step"]
    assert pk.max() > 0.05, "the ego plan crosses the FRS"
    assert abs(float(data["collision"]) - (1 - np.prod(1 - pk))) < 1e-9
    gathered = tmp_path / "gather.npz"
    assert cli("propagate", str(write_case(tmp_path, CASE)), "-o", str(gathered), "--device", "cpu",
               "--kernel", "gather").returncode == 0
    np.testing.assert_allclose(np.load(gathered)["p"], data["p"], atol=1e-6)


def test_auto_device_says_which(tmp_path):
    run = cli("propagate", str(write_case(tmp_path, CASE)), "-o", str(tmp_path / "o.npz"))
    assert run.returncode == 0
    assert "running on" in run.stderr


def edit(path: str, value):
    """A copy of CASE with the dotted key set to value (None deletes it)."""
    case = copy.deepcopy(CASE)
    *parents, last = path.split(".")
    node = case
    for key in parents:
        node = node[key]
    if value is None:
        del node[last]
    else:
        node[last] = value
    return case


INVALID = {
    "malformed JSON": ('{"steps": 3,', "malformed JSON"),
    "missing key": (edit("model", None), "model"),
    "missing nested key": (edit("ego.positions", None), "ego.positions"),
    "unknown key": ({**CASE, "colour": "red"}, "colour"),
    "unknown mapping": (edit("mapping", "bilinear"), "mapping"),
    "unknown model kind": (edit("model.kind", "oracle"), "model.kind"),
    "wrong shape": (edit("model.mean", [[[0.0, 0.0]] * 3] * (K - 1)), "model.mean"),
    "wrong length": (edit("grid.x", [-2, 30]), "grid.x"),
    "wrong ego length": (edit("ego.positions", [[1.0, 2.0]] * (K + 1)), "ego.positions"),
    "NaN": ('{"steps": 3, "dt": NaN}', "NaN"),
    "infinity": (json.dumps(CASE).replace('"dt": 0.4', '"dt": Infinity'), "Infinity"),
    "std <= 0": (edit("model.std", [[[0.8, 0.2], [0.0, 0.3], [0.6, 0.3]]] * K), "model.std"),
    "|rho| >= 1": (edit("model.rho", [[0.1, -1.0, 0.4]] * K), "model.rho"),
    "negative weight": (edit("model.weights", [[1.1, -0.2, 0.1]] * K), "model.weights"),
    "weights not summing to 1": (edit("model.weights", [[0.6, 0.3, 0.2]] * K), "model.weights"),
    "dt <= 0": (edit("dt", 0), "dt"),
    "grid step <= 0": (edit("grid.vx", [8, 14, -0.5]), "grid.vx"),
    "lo > hi": (edit("grid.y", [3, -3, 1]), "grid.y"),
    "initial state off the grid": (edit("initial.state", [0.0, 5.0, 11.2, 0.1]), "initial.state"),
    "initial velocity inadmissible": (edit("initial.state", [0.0, 0.0, 20.0, 0.1]), "initial.state"),
    "steps not a positive integer": (edit("steps", 0), "steps"),
    "constraint not positive": (edit("constraints.a_max", -1), "constraints.a_max"),
}


@pytest.mark.parametrize("name", sorted(INVALID))
def test_invalid_case_exits_2_with_one_line(tmp_path, name):
    case, key = INVALID[name]
    out = tmp_path / "out.npz"
    run = cli("propagate", str(write_case(tmp_path, case)), "-o", str(out), "--device", "cpu")
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert key in lines[0]
    assert "Traceback" not in run.stderr
    assert not out.exists()
    assert not list(tmp_path.glob("*.part"))


@pytest.mark.parametrize("name", ["gpu", "cuda:x", "cuda:7"])
def test_unknown_or_absent_device_exits_2(tmp_path, name):
    if name == "cuda:7" and init_warp().get_cuda_device_count() > 7:
        pytest.skip("this machine has eight GPUs")
    run = cli("propagate", str(write_case(tmp_path, CASE)), "-o", str(tmp_path / "o.npz"), "--device", name)
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1 and "device" in run.stderr
    assert not (tmp_path / "o.npz").exists()


def test_missing_case_file_exits_2(tmp_path):
    run = cli("propagate", str(tmp_path / "nope.json"), "-o", str(tmp_path / "o.npz"))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert "nope.json" in run.stderr


def test_missing_output_folders_are_made_but_not_through_a_file(tmp_path):
    case = str(write_case(tmp_path, CASE))
    nested = tmp_path / "runs" / "a" / "out.npz"
    run = cli("propagate", case, "-o", str(nested), "--device", "cpu")
    assert run.returncode == 0, run.stderr
    assert np.load(nested)["p"].shape == (K + 1, 17, 7, 13, 9)
    assert sorted(p.name for p in nested.parent.iterdir()) == ["out.npz"]   # no temporary file left
    (tmp_path / "file.npz").write_bytes(b"kept")
    run = cli("propagate", case, "-o", str(tmp_path / "file.npz" / "b" / "out.npz"), "--device", "cpu")
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert f"{tmp_path / 'file.npz'} is not a folder" in run.stderr
    assert (tmp_path / "file.npz").read_bytes() == b"kept"
    # a refused case leaves no folder behind: folders are made when the output is written
    run = cli("propagate", str(tmp_path / "nope.json"), "-o", str(tmp_path / "later" / "o.npz"))
    assert run.returncode == 2 and not (tmp_path / "later").exists()
