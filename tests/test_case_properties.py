"""The case-file contract of `warpfrs propagate` (docs/engine.md, "The case file"), by property.

Valid cases (tiny random grids, inputs, models, initial states, ego plans) exit 0 with an NPZ whose
accounting holds at every step; a valid case with one key broken (a wrong type, NaN or infinity, a
value out of range, a number too large for a float, a missing key, an unknown key) exits 2 with
exactly one line on stderr that names the key, and writes no output. Derandomised: the same
examples on every run.
"""
import json
import math
import os
import tempfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_robustness import run_cli

SETTINGS = dict(derandomize=True, database=None, deadline=None, suppress_health_check=[HealthCheck.too_slow])
BIG = 10 ** 400  # an integer too large for a float
HUGE = "__HUGE__"  # stands for the JSON number 1e999 (read as infinity), which json.dumps cannot write


def axis(lo, step, n):
    return [lo, lo + step * (n - 1), step]


@st.composite
def valid_cases(draw, kind=None, need="") -> dict:
    """A small valid case (at most 8 x 5 x 5 x 5 states, 4 x 4 inputs, 3 steps) with a model of
    `kind` (None: either) that holds the dotted key `need`, if given."""
    pick = lambda *options: draw(st.sampled_from(options))
    between = lambda lo, hi: draw(st.floats(lo, hi, allow_nan=False))
    steps = draw(st.integers(1, 3))
    vx = axis(pick(4.0, 6.0, 8.0), pick(0.5, 1.0), draw(st.integers(3, 5)))
    vy_step, nvy = pick(0.25, 0.5), pick(3, 5)
    vy = axis(-vy_step * (nvy - 1) / 2, vy_step, nvy)
    x = axis(pick(-4.0, -2.0, 0.0), pick(1.0, 2.0), draw(st.integers(4, 8)))
    y = axis(-1.0, 0.5, draw(st.integers(3, 5)))
    inputs = {"ax": axis(pick(-2.0, -1.0), 1.0, draw(st.integers(3, 4))),
              "ay": axis(-0.5, 0.5, draw(st.integers(3, 4)))}
    case = {"grid": {"x": x, "y": y, "vx": vx, "vy": vy}, "inputs": inputs, "steps": steps,
            "dt": pick(0.1, 0.25, 0.4), "mapping": pick("split", "nearest"), "collision": pick("product", "first_hit")}
    constraints = {"a_max": between(2.0, 12.0), "heading_max": between(0.05, 0.5), "forward": draw(st.booleans())}
    case["constraints"] = constraints if need.startswith("constraints") else pick(None, {}, constraints)
    if need == "initial.state" or (need not in ("initial.mean", "initial.std") and draw(st.booleans())):
        case["initial"] = {"state": [between(x[0], x[1]), between(y[0], y[1]),
                                     between(vx[0] - vx[2] / 2, vx[1] + vx[2] / 2),
                                     between(vy[0] - vy[2] / 2, vy[1] + vy[2] / 2)]}
    else:
        case["initial"] = {"mean": [between(a[0], a[1]) for a in (x, y, vx, vy)],
                           "std": [between(0.5, 2.0) * a[2] for a in (x, y, vx, vy)]}
    markov_keys = ("model.accel", "model.gamma", "model.priority.ax")
    kind = kind or ("markov" if need in markov_keys else "predicted" if need.startswith("model.")
                    and need != "model.kind" else pick("predicted", "markov"))
    if kind == "predicted":
        modes = draw(st.integers(1, 3))
        raw = [[between(0.1, 1.0) for _ in range(modes)] for _ in range(steps)]
        case["model"] = {"kind": "predicted", "weights": [[w / sum(row) for w in row] for row in raw],
                         "mean": [[[between(-2, 2), between(-0.5, 0.5)] for _ in range(modes)] for _ in range(steps)],
                         "std": [[[between(0.1, 2), between(0.1, 1)] for _ in range(modes)] for _ in range(steps)],
                         "rho": [[between(-0.9, 0.9) for _ in range(modes)] for _ in range(steps)]}
    else:
        case["model"] = {"kind": "markov", "accel": [between(-3, 3), between(-1, 1)], "gamma": between(0.05, 1.0)}
        if need == "model.priority.ax" or draw(st.booleans()):
            case["model"]["priority"] = {name: [between(0.1, 1.0) for _ in range(round((a[1] - a[0]) / a[2]) + 1)]
                                         for name, a in inputs.items()}
    case["vehicle"] = {"length": between(1.0, 6.0), "width": between(1.0, 3.0)}
    case["ego"] = {"length": between(1.0, 6.0), "positions": [[between(x[0], x[1]), between(y[0], y[1])]
                                                             for _ in range(steps)]}
    return case


# Values that break a key of each kind (each with a valid case around it).
WRONG_TYPES = ["x", True, [1.0], {"a": 1}]
NOT_FINITE = [math.nan, math.inf, -math.inf, HUGE, BIG]
BAD = {
    "positive": WRONG_TYPES + NOT_FINITE + [None, 0, -1.5],
    "dt": WRONG_TYPES + NOT_FINITE + [None, 0, -1.5, 1e9, 1e30],  # a move beyond float32's whole numbers
    "integer": WRONG_TYPES + NOT_FINITE + [None, 0, -2, 2.5, 3.0],
    "axis": WRONG_TYPES + [None, 5, [0, 1], [0, 1, 1, 1], [1, 0, 1], [0, 1, 0], [0, 1, -1], [0, 1, 0.3],
                           [math.nan, 1, 1], [0, HUGE, 1], [0, BIG, 1], [-1e308, 1e308, 1], [0, 1e6, 1e-3]],
    "choice": WRONG_TYPES + [None, "bogus", 1],
    "boolean": ["x", 1, None, [True]],
    "object": ["x", 1, [1]],
    "state": WRONG_TYPES + [[0, 0, 0], [math.nan, 0, 0, 0], [0, 0, BIG, 0], [1e9, 0, 0, 0], [0, 0, 0, HUGE]],
    "array": WRONG_TYPES + [[[math.nan]], [[BIG]], []],
}
# dotted key -> kind, for the keys a case may hold (the model's by kind)
KEYS = {"dt": "dt", "steps": "integer", "mapping": "choice", "collision": "choice",
        **{f"grid.{a}": "axis" for a in ("x", "y", "vx", "vy")}, "inputs.ax": "axis", "inputs.ay": "axis",
        "constraints.a_max": "positive", "constraints.heading_max": "positive", "constraints.forward": "boolean",
        "initial.state": "state", "initial.mean": "state", "initial.std": "state",
        "model.kind": "choice", "model.weights": "array", "model.mean": "array", "model.std": "array",
        "model.rho": "array", "model.accel": "state", "model.gamma": "positive", "model.priority.ax": "array",
        "vehicle.length": "positive", "vehicle.width": "positive", "ego.length": "positive",
        "ego.positions": "array", "initial": "object", "model": "object", "vehicle": "object", "ego": "object"}
REQUIRED = ["steps", "initial", "model", "model.kind", "ego", "ego.positions", "grid.vy", "inputs.ax",
            "model.weights", "model.rho", "model.accel", "initial.std"]


def node(case: dict, dotted: str) -> tuple:
    """(the object holding the dotted key, its last name)."""
    *parents, last = dotted.split(".")
    for key in parents:
        case = case[key]
    return case, last


def case_text(case: dict) -> str:
    return json.dumps(case).replace(json.dumps(HUGE), "1e999")


def propagate(case: dict, folder: str, *flags):
    path, out = os.path.join(folder, "case.json"), os.path.join(folder, "out.npz")
    with open(path, "w") as f:
        f.write(case_text(case))
    return run_cli("propagate", path, "-o", out, "--device", "cpu", *flags), out


@pytest.mark.parametrize("kind", ["predicted", "markov"])
@pytest.mark.parametrize("collision", ["product", "first_hit"])
@settings(max_examples=8, **SETTINGS)
@given(data=st.data())
def test_valid_cases_write_an_npz_whose_accounting_holds(kind, collision, data):
    case = {**data.draw(valid_cases(kind)), "collision": collision}
    kernel = data.draw(st.sampled_from(["scatter", "gather"])) if kind == "predicted" else "scatter"
    with tempfile.TemporaryDirectory() as folder:
        (status, stdout, stderr), out = propagate(case, folder, "--kernel", kernel)
        assert status == 0 and stderr == [], stderr
        assert "collision probability" in stdout
        with np.load(out) as npz:
            p, outside = npz["p"], npz["outside"]
            hit = npz["hit"] if "hit" in npz.files else 0
            steps = case["steps"]
            assert p.shape[0] == steps + 1 and npz["collision_step"].shape == (steps,)
            np.testing.assert_allclose(p.reshape(steps + 1, -1).sum(axis=1) + outside + hit, 1, atol=1e-5)


def check_refused(case: dict, *words) -> None:
    """`warpfrs propagate` of `case`: exit 2, one line on stderr holding `words`, no output file."""
    with tempfile.TemporaryDirectory() as folder:
        (status, stdout, stderr), out = propagate(case, folder)
        assert status == 2 and stdout == "", (stdout, stderr)
        assert len(stderr) == 1, stderr
        assert stderr[0].startswith("warpfrs propagate: ") and "Traceback" not in stderr[0]
        for word in words:
            assert word in stderr[0], (words, stderr[0])
        assert os.listdir(folder) == ["case.json"]  # neither the NPZ nor a partial file


@pytest.mark.parametrize("key", sorted(KEYS))
@settings(max_examples=4, **SETTINGS)
@given(data=st.data())
def test_every_bad_value_exits_2_naming_its_key(key, data):
    case = data.draw(valid_cases(need=key))
    holder, last = node(case, key)
    for value in BAD[KEYS[key]]:
        holder[last] = value
        check_refused(case, key)


@pytest.mark.parametrize("key", REQUIRED)
@settings(max_examples=3, **SETTINGS)
@given(data=st.data())
def test_a_missing_key_exits_2_naming_it(key, data):
    case = data.draw(valid_cases(need=key))
    holder, last = node(case, key)
    del holder[last]
    check_refused(case, key)


@pytest.mark.parametrize("parent", ["", "grid", "inputs", "constraints", "initial", "model", "vehicle", "ego"])
@settings(max_examples=3, **SETTINGS)
@given(data=st.data())
def test_an_unknown_key_exits_2_naming_it(parent, data):
    case = data.draw(valid_cases(need=f"{parent}.a_max" if parent == "constraints" else ""))
    (case[parent] if parent else case)["colour"] = "red"
    check_refused(case, parent, "colour")
