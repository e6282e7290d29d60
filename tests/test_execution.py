"""The execution layer (`scenarios.execution`): serial and parallel runs agree, a killed worker's unit
is retried, a resumed run computes only the missing units, failing units are reported by key, an
unreachable cluster is one line, and nothing needs Dask without --workers or --cluster."""
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from cli_run import run_cli
from fake_predictor import RecordingPredictor
from test_sweep_twins import tiny_sweep

from scenarios import assess_units, calibration, execution, unit_files
from scenarios import cluster as dask_clients
from scenarios.execution import Options, Recipe, Unit
from scenarios.risk_loop import Models
from warpfrs import Axis, Grid
from warpfrs.cli import main
from warpfrs.errors import InputError

FIXTURE = str(Path(__file__).parent / "fixtures" / "highd")
# the fixture's speeds (25..30 m/s) on 6,825 states: units of a fraction of a second
GRID = Grid(Axis(-2, 54, 4, "grid.x"), Axis(-4, 4, 2, "grid.y"), Axis(20, 32, 1.0, "grid.vx"),
            Axis(-1.5, 1.5, 0.5, "grid.vy"))
APPROACHES = ("predicted", "markov")
TIMING = ("seconds", "ghosts_per_second")
needs_dask = pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="needs dask distributed")


class CountingPredictor(RecordingPredictor):
    """The test double, noting each construction's process id in the file `log`."""

    def __init__(self, log: str):
        super().__init__()
        with open(log, "a") as fh:
            fh.write(f"{os.getpid()}\n")


class KillingPredictor(RecordingPredictor):
    """The test double, except that the first predict of all (the file `marker` does not exist yet)
    kills its own process."""

    def __init__(self, marker: str):
        super().__init__()
        self.marker = marker

    def predict(self, samples):
        try:
            os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return super().predict(samples)
        os._exit(1)


def square(x: int) -> dict:
    return {"square": x * x}


def dies() -> dict:
    os._exit(1)


def raises(log: str) -> dict:
    with open(log, "a") as fh:
        fh.write("try\n")
    raise ValueError("no luck")


def calibration_units(predictor: Recipe) -> list:
    models = Models("cpu", predictor, GRID)
    return calibration.units((FIXTURE,), models, 48, 6, seed=3, lane_change_share=0.5, approaches=APPROACHES)


def scores(report) -> dict:
    """The calibration record of a run's units, without its timings."""
    config = calibration.settings(48, 6, 3, 0.5, "product", GRID, "cpu")
    record = calibration.summarize(list(report.results.values()), config, APPROACHES, draws=50, seconds=0.0)
    record.pop("seconds")
    for summary in record["approaches"].values():
        for key in TIMING:
            summary.pop(key)
    return record


@pytest.fixture(scope="module")
def cluster():
    """A local Dask cluster of two single-threaded worker processes: its scheduler's address."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as local:
        yield local.scheduler_address


@pytest.fixture(scope="module")
def serial():
    """The calibration of the fixture by the test double, unit by unit in this process."""
    report = execution.run(calibration_units(Recipe("fake_predictor:RecordingPredictor")), {}, Options(progress=False))
    assert len(report.results) == 3 and report.ran == list(report.results) and not report.failed
    return scores(report)


def test_calibrate_serially_equals_the_in_process_api(serial):
    from predictor.data.samples import load_scenes
    from scenarios import risk_loop

    engine = risk_loop.make_engine("cpu", GRID)
    record = calibration.calibrate(load_scenes([FIXTURE]), RecordingPredictor(), engine, 48, 6, 3, 0.5, APPROACHES,
                                   draws=50, progress=False)
    record.pop("seconds")
    for summary in record["approaches"].values():
        for key in TIMING:
            summary.pop(key)
    assert record == serial


@needs_dask
def test_calibrate_on_two_workers_equals_serial_and_builds_once_per_worker(serial, cluster, tmp_path):
    log = tmp_path / "built.txt"
    units = calibration_units(Recipe("test_execution:CountingPredictor", (str(log),)))
    report = execution.run(units, {"run": 1}, Options(cluster=cluster, out=str(tmp_path / "out"), progress=False))
    assert scores(report) == serial
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [f"{u.key}.json" for u in units]
    built = log.read_text().split()
    assert len(built) == len(set(built)) <= 2 < len(units)      # once per worker process, not per unit
    assert str(os.getpid()) not in built


@needs_dask
def test_a_killed_worker_is_retried_and_the_scores_stay(serial, tmp_path):
    marker = tmp_path / "killed"
    units = calibration_units(Recipe("test_execution:KillingPredictor", (str(marker),)))
    report = execution.run(units, {}, Options(workers=2, progress=False))
    assert marker.exists() and not report.failed and sorted(report.ran) == sorted(u.key for u in units)
    assert scores(report) == serial


@needs_dask
def test_failing_units_are_reported_by_key_and_the_rest_completes(tmp_path, capsys):
    log = tmp_path / "tries.txt"
    units = [Unit("a", square, (2,)), Unit("dies", dies, ()), Unit("raises", raises, (str(log),)),
             Unit("b", square, (3,))]
    report = execution.run(units, {}, Options(workers=2, out=str(tmp_path / "out"), progress=False))
    assert report.results == {"a": {"square": 4}, "b": {"square": 9}}
    assert report.failed == {"dies": f"its worker process died {execution.RETRIES + 1} times while running it",
                             "raises": "ValueError: no luck"}
    assert log.read_text().split() == ["try"] * (execution.RETRIES + 1)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.json", "b.json"]
    capsys.readouterr()
    assert report.finish("calibrate", str(tmp_path / "out")) == 2
    err = capsys.readouterr().err
    assert err.startswith("warpfrs calibrate: 2 of 4 units failed; the summary covers the 2 that finished")
    assert "  dies: its worker process died" in err and "  raises: ValueError: no luck" in err and "--resume" in err


@needs_dask
def test_assess_on_two_workers_and_resumed(cluster, tmp_path, capsys, monkeypatch):
    """`warpfrs assess --ego all` with the shipped predictor, two egos to a unit: serial, on the
    cluster into --out, and resumed after one unit file was deleted: the same JSON, and only the
    missing unit ran."""
    monkeypatch.setattr(assess_units, "EGOS_PER_UNIT", 2)
    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps(GRID.as_dict()))
    out = tmp_path / "units"
    base = ["assess", "--recording", FIXTURE, "--ego", "all", "--device", "cpu", "--grid", str(grid)]
    assert main(base + ["--json", str(tmp_path / "serial.json")]) == 0
    assert main(base + ["--cluster", cluster, "--out", str(out), "--json", str(tmp_path / "parallel.json")]) == 0
    serial = json.loads((tmp_path / "serial.json").read_text())
    assert json.loads((tmp_path / "parallel.json").read_text()) == serial
    assert sorted(r["ego"] for r in serial["assessments"]) == [1, 2, 3, 4, 5]
    assert serial["summary"]["neighbour_times"] > 0
    files = sorted(out.iterdir())
    names = [f.name for f in files]
    assert len(names) == 3 and sum(name.endswith("_2egos.json") for name in names) == 2, names
    middle = out / names[1]
    kept = {f: f.stat().st_mtime_ns for f in files if f != middle}
    middle.unlink()
    capsys.readouterr()
    assert main(base + ["--out", str(out), "--resume", "--json", str(tmp_path / "resumed.json")]) == 0
    assert "warpfrs: 1 of 3 units to run, 2 finished in" in capsys.readouterr().err
    assert json.loads((tmp_path / "resumed.json").read_text()) == serial
    assert {f: f.stat().st_mtime_ns for f in kept} == kept and middle.exists()
    one = json.loads(middle.read_text())
    assert one["key"] == middle.stem and one["result"]["egos"] == [
        r for r in serial["assessments"] if r["ego"] in [e["ego"] for e in one["result"]["egos"]]]
    # a one-ego unit's file as an earlier version wrote it (the record itself) is refused, named
    alone = next(f for f in files if not f.name.endswith("_2egos.json"))
    stored = json.loads(alone.read_text())
    unit_files.write(str(out), stored["key"], stored["fingerprint"], stored["result"]["egos"][0])
    assert main(base + ["--out", str(out), "--resume"]) == 2
    assert f"{alone} holds no result of unit {alone.stem} (expected a record per ego under 'egos')" in \
        capsys.readouterr().err


def test_sweep_summary_comes_from_the_unit_files(tmp_path, capsys):
    """`warpfrs sweep` into --out: a unit per event with its twins; resumed with nothing left to run,
    the same record (its wall time excepted) from the files alone."""
    out = tmp_path / "units"
    argv = tiny_sweep(tmp_path) + ["--out", str(out)]
    assert main(argv + ["--json", str(tmp_path / "a.json")]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["cutin_v30_d3.json", "cutin_v31_d3.json"]
    runs = json.loads((out / "cutin_v31_d3.json").read_text())["result"]["runs"]
    assert len(runs) == 3 and set(runs[0]["p_col"]) == {"predicted", "markov"}
    capsys.readouterr()
    assert main(argv + ["--resume", "--json", str(tmp_path / "b.json")]) == 0
    assert "warpfrs: 0 of 2 units to run, 2 finished in" in capsys.readouterr().err
    first, again = (json.loads((tmp_path / name).read_text()) for name in ("a.json", "b.json"))
    first.pop("seconds"), again.pop("seconds")
    assert again == first and len(first["twins"]) == 4


def test_resume_refuses_other_arguments_and_needs_the_flag(tmp_path):
    out = str(tmp_path / "out")
    units = [Unit("a", square, (2,)), Unit("b", square, (3,))]
    execution.run(units, {"n": 1}, Options(out=out, progress=False))
    with pytest.raises(InputError, match="holds 2 unit files of a run already; add --resume"):
        execution.run(units, {"n": 1}, Options(out=out, progress=False))
    with pytest.raises(InputError, match=r"--resume: .*a\.json was written with other arguments"):
        execution.run(units, {"n": 2}, Options(out=out, resume=True, progress=False))
    report = execution.run(units + [Unit("c", square, (4,))], {"n": 1}, Options(out=out, resume=True, progress=False))
    assert report.reused == ["a", "b"] and report.ran == ["c"] and list(report.results) == ["a", "b", "c"]
    with pytest.raises(InputError, match="keys must be unique"):
        execution.run([Unit("a", square, (1,)), Unit("a", square, (2,))], {}, Options(progress=False))


@pytest.mark.parametrize("argv, text", [
    (["--resume"], "--resume: needs --out DIR"),
    (["--workers", "0"], "argument --workers: must be an integer from 1 to"),
    pytest.param(["--cluster", "tcp://127.0.0.1:1"], "--cluster tcp://127.0.0.1:1: no Dask scheduler answers there",
                 marks=needs_dask),
])
def test_bad_execution_arguments_give_one_line(argv, text, monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(dask_clients, "CONNECT_TIMEOUT", 1)
    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps(GRID.as_dict()))
    status, _, err = run_cli("calibrate", FIXTURE, "--samples", "16", "--ghosts", "2", "--device", "cpu", "--grid",
                             grid, *argv)
    assert status == 2 and len(err) == 1 and text in err[0], err


@needs_dask
def test_addresses_that_are_no_scheduler_fail_at_once_in_one_line(tmp_path):
    """Malformed addresses, schemes without a network, a TCP service answering other bytes and a
    silent one: one line and exit status 2 each, within the connect timeout, nothing printed at exit
    (no half-made client left to time out). The first command of the process reads the recording
    and is not timed."""
    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps(GRID.as_dict()))
    code = f"""
import socket, sys, threading, time
from scenarios import cluster
from warpfrs.cli import main
cluster.CONNECT_TIMEOUT = 2
chatty, silent = socket.create_server(("127.0.0.1", 0)), socket.create_server(("127.0.0.1", 0))
def serve():
    while True:
        peer, _ = chatty.accept()
        peer.sendall(b"HTTP/1.0 200 OK\\r\\n\\r\\n" + b"x" * 64)
threading.Thread(target=serve, daemon=True).start()
for address in ["garbage", "garbage", "", "tcp://[::1", "http://127.0.0.1:80", "inproc://x",
                "tcp://127.0.0.1:%d" % chatty.getsockname()[1], "tcp://127.0.0.1:%d" % silent.getsockname()[1]]:
    start = time.perf_counter()
    status = main(["calibrate", {FIXTURE!r}, "--samples", "16", "--ghosts", "2", "--device", "cpu",
                   "--grid", {str(grid)!r}, "--cluster", address])
    print(status, round(time.perf_counter() - start, 1), file=sys.stderr)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 0 and len(lines) == 16, done.stderr
    for line, timing in list(zip(lines[::2], lines[1::2]))[1:]:  # the first one reads the recording
        assert line.startswith("warpfrs calibrate: --cluster ") and "no Dask scheduler answers there" in line, line
        status, seconds = timing.split()
        assert status == "2" and float(seconds) < 4, "\n".join(lines)


def test_worker_names_give_gpu_indices():
    assert [execution.index_of(name) for name in (0, 3, "node7-5", "tcp://10.0.0.2:40123", "gpu")] == [0, 3, 5, 0, 0]


def test_serial_runs_need_no_dask():
    """`import warpfrs`, `import scenarios.calibration` and a serial run with Dask unimportable;
    --workers then says what to install, in one line."""
    code = f"""
import sys
sys.modules["dask"] = sys.modules["distributed"] = None
import warpfrs, scenarios.calibration
from scenarios import execution
from warpfrs.cli import main
assert execution.run([execution.Unit("a", max, (1, 2))], {{}}, execution.Options(progress=False)).results == {{"a": 2}}
sys.exit(main(["calibrate", {FIXTURE!r}, "--samples", "16", "--ghosts", "2", "--device", "cpu", "--workers", "2"]))
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    err = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(err) == 1, done.stderr
    assert "--workers: needs Dask distributed (pip install dask distributed)" in err[0]
