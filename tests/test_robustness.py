"""User mistakes and damaged inputs end in one line and exit status 2, never in silent wrong results.

Per class: data that is cut short or damaged (highD CSV files, sample NPZ files, checkpoints);
limits refused before anything is allocated (grid, steps, inputs, dt, memory, case files); errors
of the project's own type (devices, NumPy scalars); the command line's usage errors, seeds and
counts checked as they are parsed, outputs and checkpoints checked before any work; the rear-end
event's crash time.
"""
import copy
import json
import os
import tracemalloc

import numpy as np
import pytest
import torch
from cli_run import run_cli
from test_cli_propagate import CASE, K, edit
from test_highd_reader import FIXTURE, copy_fixture
from test_predictor_synthetic import make_samples

from predictor.data.highd import read_recording
from predictor.models import checkpoint
from predictor.models.inputs import Batch, vehicle_groups
from scenarios.rearend import START, RearEnd
from warpfrs import Axis, Constraints, Engine, Grid, Initial, Inputs, PredictedModel, Vehicle, propagate
from warpfrs.case import Case
from warpfrs.device import init_warp
from warpfrs.errors import InputError

WEIGHTS = os.path.join(os.path.dirname(__file__), "..", "predictor", "weights")


def refused(argv, *words, out=None):
    """Assert `warpfrs argv` exits 2 with one stderr line holding every word, writing no `out`."""
    status, _, lines = run_cli(*argv)
    assert status == 2 and len(lines) == 1, lines
    for word in words:
        assert word in lines[0], lines[0]
    if out is not None:
        assert not os.path.exists(out)
        assert not [n for n in os.listdir(os.path.dirname(out)) if n.endswith(".part")]
    return lines[0]


# 1. Data cut short or damaged ---------------------------------------------------------------------

def rewrite(path, change):
    with open(path, "rb") as f:
        data = f.read()
    with open(path, "wb") as f:
        f.write(change(data))


def extract_refused(folder, *words):
    out = os.path.join(str(folder), "samples.npz")
    return refused(["data", "extract", folder, "-o", out], *words, out=out)


@pytest.mark.parametrize("cut", [lambda b: b[:len(b) // 2],                      # within a line
                                 lambda b: b[:b.index(b".", len(b) // 2) + 1]])  # within a number: "7."
def test_tracks_cut_mid_line_are_refused_with_file_row_and_reason(tmp_path, cut):
    copy_fixture(tmp_path)
    rewrite(tmp_path / "01_tracks.csv", cut)
    line = extract_refused(tmp_path, "01_tracks.csv, row ", "without a newline")
    rows = open(tmp_path / "01_tracks.csv").read().count("\n")
    assert f"row {rows}:" in line  # the header is line 1, the cut row is data row `rows`


def test_tracks_cut_at_a_line_end_disagree_with_the_meta_frames(tmp_path):
    copy_fixture(tmp_path)
    rewrite(tmp_path / "01_tracks.csv", lambda b: b[:b.index(b"\n", len(b) // 2) + 1])
    extract_refused(tmp_path, "vehicle 1 has frames 1..", "01_tracksMeta.csv says 1..151")


def test_a_row_with_missing_fields_is_refused(tmp_path):
    copy_fixture(tmp_path)
    rewrite(tmp_path / "01_tracks.csv", lambda b: b[:-len(b",0,0,0,8\n")] + b",8\n")
    extract_refused(tmp_path, "01_tracks.csv, row 655: 22 fields, the header has 25")


def test_vehicles_of_tracks_meta_without_rows_are_named(tmp_path):
    copy_fixture(tmp_path)
    rewrite(tmp_path / "01_tracksMeta.csv", lambda b: b + b"7,4.5,2.0,1,151,151,Car,2,0,0,0,0,0,0,0,1\n"
                                                         b"9,4.5,2.0,1,151,151,Car,2,0,0,0,0,0,0,0,1\n")
    extract_refused(tmp_path, "01_tracksMeta.csv: 2 vehicle(s) without rows in", "01_tracks.csv: 7, 9")


@pytest.mark.parametrize("bad", ["inf", "nan", "1.5"])
def test_a_bad_number_after_a_blank_line_is_named_at_its_own_row(tmp_path, bad):
    """Blank lines are skipped by the reader, so the row of a bad cell is counted in the file's lines."""
    copy_fixture(tmp_path)

    def damage(data):
        lines = data.decode().split("\n")
        lines.insert(2, "")
        lines[10] = bad + lines[10][lines[10].index(","):]
        return "\n".join(lines).encode()

    rewrite(tmp_path / "01_tracks.csv", damage)
    extract_refused(tmp_path, "01_tracks.csv, row 10, column frame:", repr(bad))


def test_tracks_with_only_a_header_are_refused(tmp_path):
    copy_fixture(tmp_path)
    rewrite(tmp_path / "01_tracks.csv", lambda b: b[:b.index(b"\n") + 1])
    extract_refused(tmp_path, "01_tracks.csv: no data rows")


@pytest.mark.parametrize("name", ["01_tracks.csv", "01_tracksMeta.csv", "01_recordingMeta.csv"])
def test_csv_that_is_not_utf8_is_refused(tmp_path, name):
    copy_fixture(tmp_path)
    rewrite(tmp_path / name, lambda b: b.replace(b"\n1,", b"\n1\xe9,", 1))
    extract_refused(tmp_path, f"{name}: not UTF-8 text (byte 0xe9 at offset")


def test_a_byte_order_mark_is_valid_utf8_csv(tmp_path):
    copy_fixture(tmp_path)
    for name in ("01_tracks.csv", "01_tracksMeta.csv", "01_recordingMeta.csv"):
        rewrite(tmp_path / name, lambda b: b"\xef\xbb\xbf" + b)
    tracks, expected = read_recording(str(tmp_path), 1).tracks, read_recording(FIXTURE, 1).tracks
    assert [t.id for t in tracks] == [t.id for t in expected]
    for t, e in zip(tracks, expected):
        np.testing.assert_array_equal(t.corner, e.corner)


def test_a_vehicle_id_beyond_int64_is_reported_as_given(tmp_path):
    copy_fixture(tmp_path)
    rewrite(tmp_path / "01_tracks.csv", lambda b: b.replace(b"\n1,1,7.75,", b"\n1,99999999999999999999,7.75,", 1))
    extract_refused(tmp_path, "row 1, column id: '99999999999999999999' is not an integer")


def test_fractional_or_missing_labels_and_ids_are_refused():
    samples = make_samples(8)
    for label in (np.where(samples["label"] == 2, 1.5, 0.5), np.full(8, np.nan)):
        with pytest.raises(InputError, match="array label"):
            Batch.from_arrays({**samples, "label": label})
    whole = Batch.from_arrays({**samples, "label": samples["label"].astype(float)})
    assert whole.label.tolist() == samples["label"].tolist()
    with pytest.raises(InputError, match="array vehicle_id must hold whole numbers, found 0.5"):
        vehicle_groups({**samples, "recording": np.ones(8), "vehicle_id": np.arange(8) + 0.5})


def test_a_cut_samples_file_is_one_line(tmp_path):
    np.savez(tmp_path / "s.npz", **make_samples(16))
    rewrite(tmp_path / "s.npz", lambda b: b[:len(b) // 2])
    out = tmp_path / "m.pt"
    refused(["predictor", "train", "--data", tmp_path / "s.npz", "--model", "lc-lstm", "-o", out],
            "s.npz: not a readable .npz file (BadZipFile", out=str(out))


def saved_checkpoint(tmp_path, change):
    ckpt = torch.load(os.path.join(WEIGHTS, "a_lstm.pt"), weights_only=True)
    change(ckpt)
    torch.save(ckpt, tmp_path / "a.pt")
    return tmp_path / "a.pt"


def test_a_checkpoint_with_nan_weights_is_refused_at_load(tmp_path):
    path = saved_checkpoint(tmp_path, lambda c: c["state_dict"]["decoder.out.bias"].__setitem__(0, float("nan")))
    with pytest.raises(InputError, match=r"weights contain NaN or infinity \(decoder.out.bias\)"):
        checkpoint.load(path)


def test_a_checkpoint_of_absurd_size_is_refused_before_allocating(tmp_path):
    path = saved_checkpoint(tmp_path, lambda c: c["config"]["encoder"].__setitem__("hidden", 200_000))
    with pytest.raises(InputError, match=r"asks for 320,\d{3},\d{3},\d{3} parameters; at most 20,000,000"):
        checkpoint.load(path)  # built on torch's meta device first: 1.3 TB are never asked for


# 2. Limits, refused up front with what they would need ----------------------------------------------

def case_file(tmp_path, case):
    path = tmp_path / "case.json"
    path.write_text(case if isinstance(case, str) else json.dumps(case))
    return path


def propagate_refused(tmp_path, case, *words):
    out = str(tmp_path / "out.npz")
    return refused(["propagate", case_file(tmp_path, case), "-o", out, "--device", "cpu"], *words, out=out)


def with_steps(steps):
    case = copy.deepcopy(CASE)
    case["steps"] = steps
    for key in ("weights", "mean", "std", "rho"):
        case["model"][key] = case["model"][key][:1] * steps
    case["ego"]["positions"] = case["ego"]["positions"][:1] * steps
    return case


BIG = 10 ** 400  # an integer too large for a float


@pytest.mark.parametrize("case, words", [
    (edit("grid", {"x": [0, 999, 1], "y": [0, 999, 1], "vx": [8, 14, 0.5], "vy": [0, 999, 1]}),
     ("grid: 1000 x 1000 x 13 x 1000 = 13,000,000,000 states; at most 100,000,000",)),
    ({**with_steps(10_000), "grid": Grid.paper().as_dict()},
     ("steps: 501,228 states x 30 inputs x 10000 steps", "at most 2e+10")),
    (edit("inputs.ax", [-1e6, 1e6, 1]), ("inputs.ax: (hi - lo) / step = 2e+06 cells; at most 100,000 per axis",)),
    (edit("grid.x", [-1e308, 1e308, 1]), ("grid.x: (hi - lo) / step = inf cells",)),
    (edit("grid.y", [1e12, 1e12 + 2, 1]), ("grid.y: centres up to 1e+12", "float32")),
    (edit("dt", 1e30), ("dt: a move of 1e+30 s reaches", "2^24")),
    (edit("dt", 1e9), ("dt: a move of 1e+09 s reaches 7.13e+09 cells along grid.x",)),
    (edit("dt", BIG), ("dt: must be a positive number, got 1000",)),
    (edit("steps", BIG), ("steps: must be an integer >= 1",)),
    (edit("grid.x", [BIG, 30, 2]), ("grid.x.lo: must be a finite number",)),
    (edit("model.weights", [[BIG, 0.3, 0.1]] * K), ("model.weights: expected numbers",)),
    (edit("initial.state", [0.0, BIG, 11.2, 0.1]), ("initial.state: expected numbers",)),
    (edit("constraints.a_max", BIG), ("constraints.a_max",)),
    (edit("vehicle.length", BIG), ("vehicle.length",)),
    (edit("ego.width", BIG), ("ego.width",)),
    (edit("ego.positions", [[BIG, 1.0]] * K), ("ego.positions",)),
    (edit("model", {"kind": "markov", "accel": [0, 0], "gamma": BIG}), ("model.gamma",)),
])
def test_limits_are_refused_up_front(tmp_path, case, words):
    tracemalloc.start()
    try:
        propagate_refused(tmp_path, case, *words)
        assert tracemalloc.get_traced_memory()[1] < 100 << 20
    finally:
        tracemalloc.stop()


def test_memory_is_estimated_once_and_compared_with_what_is_available(monkeypatch):
    model = PredictedModel(**{k: np.asarray(CASE["model"][k][:1] * 40) for k in ("weights", "mean", "std", "rho")})
    run = dict(grid=Grid.paper(), inputs=Inputs(Axis(-3, 2, 1, "inputs.ax"), Axis(-1, 1, 0.5, "inputs.ay")))
    monkeypatch.setattr("warpfrs.engine.available_memory", lambda device: 64 << 20)
    with pytest.raises(InputError, match=r"^steps: a run of 40 steps on 501,228 states needs 0.0\d+ GiB of memory "
                                         r"on cpu, which has 0.0625 GiB available$"):
        propagate(model, Initial(state=[0, 0, 28, 0]), np.zeros((40, 2)), **run)
    monkeypatch.setattr("warpfrs.engine.available_memory", lambda device: 1 << 20)
    with pytest.raises(InputError, match=r"^grid: a run of 40 steps"):
        propagate(model, Initial(state=[0, 0, 28, 0]), np.zeros((40, 2)), **run)


def test_a_long_dt_within_float32_reach_keeps_the_accounting(tmp_path):
    out = tmp_path / "out.npz"
    status, _, _ = run_cli("propagate", case_file(tmp_path, edit("dt", 1e5)), "-o", out, "--device", "cpu")
    data = np.load(out)
    assert status == 0 and data["outside"][-1] == pytest.approx(1.0)
    np.testing.assert_allclose(data["p"].reshape(K + 1, -1).sum(axis=1) + data["outside"] + data["hit"], 1, atol=2e-6)


def test_case_files_that_are_huge_deep_or_not_utf8(tmp_path):
    out = str(tmp_path / "out.npz")
    refused(["propagate", "/dev/zero", "-o", out, "--device", "cpu"], "/dev/zero: the case file is larger than 16 MiB")
    (tmp_path / "big.json").write_text(" " * (17 << 20) + json.dumps(CASE))
    refused(["propagate", tmp_path / "big.json", "-o", out], "larger than 16 MiB", out=out)
    propagate_refused(tmp_path, "[" * 100_000 + "]" * 100_000, "case.json: malformed JSON: nested too deeply")
    propagate_refused(tmp_path, '{"steps": ' + "1" * 5000 + "}", "case.json: malformed JSON: Exceeds the limit")
    (tmp_path / "case.json").write_bytes(json.dumps(CASE).replace("split", "spl\u00e9t").encode("latin-1"))
    refused(["propagate", tmp_path / "case.json", "-o", out], "not UTF-8 text (byte 0xe9 at offset", out=out)


def test_nan_and_infinity_are_reported_with_their_key(tmp_path):
    propagate_refused(tmp_path, json.dumps(edit("grid.vx", [8, float("nan"), 0.5])), "grid.vx: NaN is not allowed")
    propagate_refused(tmp_path, json.dumps(edit("ego.positions", [[-float("inf"), 1]] * K)),
                      "ego.positions: -Infinity is not allowed")


# 3. The project's own errors; NumPy scalars -------------------------------------------------------

def test_unknown_or_absent_devices_are_input_errors():
    grid, inputs = Grid.paper(), Inputs.paper()
    absent = ["cuda:99"] + ([] if init_warp().is_cuda_available() else ["cuda"])
    for device in ["bogus", "cuda:x", 3] + absent:
        with pytest.raises(InputError, match="^device: "):
            Engine(grid, inputs, Constraints(), 0.4, "split", device)
    model = PredictedModel(**{k: np.asarray(v) for k, v in CASE["model"].items() if k != "kind"})
    with pytest.raises(InputError, match="^device: 'cuda:99'"):
        propagate(model, Initial(state=[0, 0, 28, 0]), np.zeros((K, 2)), device="cuda:99")


def test_numpy_scalars_are_numbers_everywhere():
    def run(f, i):
        g = CASE["grid"]
        grid = Grid(*(Axis(*map(f, g[n]), name=f"grid.{n}") for n in ("x", "y", "vx", "vy")))
        inputs = Inputs(*(Axis(*map(f, CASE["inputs"][n]), name=f"inputs.{n}") for n in ("ax", "ay")))
        model = PredictedModel(**{k: np.asarray(v) for k, v in CASE["model"].items() if k != "kind"})
        return propagate(model, Initial(state=[f(0.0), f(0.25), f(11.25), f(0.125)]),
                         np.asarray(CASE["ego"]["positions"], dtype=type(f(0))), steps=i(K), grid=grid,
                         inputs=inputs, dt=f(0.5), constraints=Constraints(a_max=f(11.5), v_switch=f(7.25)),
                         vehicle=Vehicle(f(4), f(2)), ego=Vehicle(i(4), i(2)))

    plain, numpy = run(float, int), run(np.float32, np.int64)
    np.testing.assert_array_equal(numpy.p, plain.p)
    assert numpy.collision == plain.collision > 0


# 4. The command line ------------------------------------------------------------------------------

@pytest.mark.parametrize("argv, line", [
    (["propagate", "c.json", "-o", "o.npz", "--kernel", "bogus"],
     "warpfrs propagate: argument --kernel: invalid choice: 'bogus' (choose from 'scatter', 'gather') "
     "(see warpfrs propagate --help)"),
    (["propagate"], "warpfrs propagate: the following arguments are required: case, -o/--out "
                    "(see warpfrs propagate --help)"),
    ([], "warpfrs: the following arguments are required: COMMAND (see warpfrs --help)"),
    (["predictor"], "warpfrs predictor: the following arguments are required: COMMAND (see warpfrs predictor --help)"),
    (["predictor", "train", "--epochs", "x"], "warpfrs predictor train: argument --epochs: must be an integer from 1 "
                                              "to 100,000, got 'x' (see warpfrs predictor train --help)"),
    (["data", "extract"], "warpfrs data extract: the following arguments are required: DIR, -o/--out "
                          "(see warpfrs data extract --help)"),
])
def test_usage_errors_are_one_line(argv, line):
    assert run_cli(*argv) == (2, "", [line])


def test_predictor_train_on_no_samples_or_bad_threads_is_one_line(tmp_path):
    np.savez(tmp_path / "empty.npz", **make_samples(0))
    np.savez(tmp_path / "s.npz", **make_samples(16))
    out = str(tmp_path / "m.pt")
    train = ["predictor", "train", "--model", "lc-lstm", "--device", "cpu", "-o", out, "--data"]
    refused(train + [tmp_path / "empty.npz"], "training data: samples of 0 vehicle(s)", out=out)
    refused(train + [tmp_path / "s.npz", "--threads", "-3"], "--threads: must be an integer from 1 to", "got '-3'",
            out=out)


# 5. The rear-end event's crash time ---------------------------------------------------------------

def test_rear_end_crash_time_ignores_roots_before_the_event():
    event = RearEnd(v_ego=30, v_lead=35, decel=0.1)   # a faster leader: "overlapped" at t = -3.2 s, before START
    t = event.crash_time()
    assert t > START
    gap = event.other(t).position[0, 0] - event.ego(t).position[0, 0]
    assert gap == pytest.approx(event.length) and t == pytest.approx(105.037, abs=1e-3)
    assert event.other(t - 0.01).position[0, 0] - event.ego(t - 0.01).position[0, 0] > event.length
    assert RearEnd().crash_time() == pytest.approx(3.6457513)   # the default event is unchanged


def test_a_valid_case_file_still_runs(tmp_path):
    case = Case.load(str(case_file(tmp_path, CASE)))
    assert case.steps == K and case.run().collision > 0


# 5. Seeds, counts, outputs and checkpoints, checked before any work ---------------------------------

CALIBRATE = ["calibrate", FIXTURE, "--samples", "16", "--ghosts", "2", "--device", "cpu"]


@pytest.mark.parametrize("argv, words", [
    (CALIBRATE + ["--seed", "-1"], ("argument --seed: must be an integer from 0 to", "got '-1'")),
    (CALIBRATE + ["--draws", "1e9"], ("argument --draws: must be an integer from 1 to 100,000", "'1e9'")),
    (CALIBRATE + ["--draws", "30000000"], ("argument --draws:", "'30000000'")),
    (CALIBRATE + ["--ghosts", "1000000000"], ("argument --ghosts: must be an integer from 1 to 10,000",)),
    (["calibrate", FIXTURE, "--samples", "1000", "--ghosts", "10000"], ("at most 5,000,000 ghosts in one run",)),
    (CALIBRATE + ["--workers", "10000"], ("argument --workers: must be an integer from 1 to",)),
    (["traffic", "--generate", "--seed", "-5"], ("argument --seed:",)),
    (["data", "generate", "-o", "x", "--jobs", "0"], ("argument --jobs: must be an integer from 1 to",)),
    (["data", "extract", FIXTURE, "-o", "x.npz", "--seed", "1.5"], ("argument --seed:", "'1.5'")),
    (["guard", "--seed", "-1"], ("argument --seed: must be an integer from 0 to",)),
    (["guard", "--episodes", "1e9"], ("argument --episodes: must be an integer from 1 to 10,000",)),
    (["predictor", "train", "--batch-size", "0"], ("argument --batch-size: must be an integer from 1 to",)),
])
def test_seeds_and_counts_are_checked_as_they_are_parsed(argv, words):
    refused(argv, *words)


def test_an_output_where_no_file_can_be_made_is_refused_up_front():
    refused(CALIBRATE + ["--json", "/proc/x.json"], "--json /proc/x.json: cannot write in /proc")


def test_a_damaged_checkpoint_is_refused_once_before_any_unit(tmp_path):
    bad = tmp_path / "cut.pt"
    bad.write_bytes(open(os.path.join(WEIGHTS, "lc_lstm.pt"), "rb").read()[:5000])
    refused(CALIBRATE + ["--lc-lstm", bad, "--out", tmp_path / "units"], f"{bad}: not a readable torch checkpoint")
    assert not (tmp_path / "units").exists()  # and no unit ran: its line would be a second one


def test_too_many_vehicle_times_says_how_many_there_are():
    line = refused(["calibrate", FIXTURE, "--samples", "5000", "--ghosts", "2", "--device", "cpu"],
                   "vehicle-times asked, the recordings hold")
    held = [int(word) for word in line.split("hold ")[1].split() if word.isdigit()]
    assert sum(held[:2]) > 16 and held[2:] == [2000, 3000], line


def test_models_of_a_batch_are_checked_at_once(rng):
    """`PredictedModel.many`: the same models as one at a time, and a bad row named by its vehicle."""
    import random_cases

    models = [random_cases.random_model(rng, 4, 3) for _ in range(5)]
    stacked = {k: np.stack([getattr(m, k) for m in models]) for k in ("weights", "mean", "std", "rho")}
    for one, many in zip(models, PredictedModel.many(**stacked)):
        for k in stacked:
            np.testing.assert_array_equal(getattr(many, k), getattr(one, k))
    stacked["weights"][3, 2] *= 1.01
    with pytest.raises(InputError, match="models.weights: vehicle 3, step 2 sums to"):
        PredictedModel.many(**stacked)
    stacked["weights"][3, 2] /= 1.01
    stacked["rho"][1, 0, 0] = 1.0
    with pytest.raises(InputError, match=r"models.rho: \|rho\| must be < 1"):
        PredictedModel.many(**stacked)
    with pytest.raises(InputError, match="models.std: expected shape 5 x 4 x 3 x 2"):
        PredictedModel.many(stacked["weights"], stacked["mean"], stacked["std"][:, :2], stacked["rho"])
