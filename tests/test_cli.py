"""The command-line assembly: version, lazy imports, flag names in errors, the refused outputs."""
import subprocess
import sys

import pytest

from warpfrs import __version__
from warpfrs.cli import COMMANDS, main


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"warpfrs {__version__}"


def test_help_lists_every_command_without_importing_them(capsys):
    code = ("import sys; from warpfrs.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('torch', 'predictor', 'scenarios', 'warp') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip().splitlines()[-1] == "[]"
    assert all(command in run.stdout for command in COMMANDS)


def test_the_engine_command_loads_neither_torch_nor_the_scenarios(tmp_path):
    code = ("import sys; from warpfrs.cli import build_parser; build_parser(['propagate', 'x.json', '-o', 'o.npz'])\n"
            "print(sorted(m for m in ('torch', 'predictor', 'scenarios') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "[]"


def test_import_of_the_predictor_package_costs_no_engine():
    code = "import sys, predictor.models.inputs; print('warp' in sys.modules, 'warpfrs.engine' in sys.modules)"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "False False"


@pytest.mark.parametrize("argv, flag", [(["cutin", "--v-diff", "-1"], "--v-diff"),
                                        (["cutin", "--t-cross", "inf"], "--t-cross"),
                                        (["rearend", "--gap", "nan"], "--gap"),
                                        (["rearend", "--decel", "0"], "--decel"),
                                        (["predictor", "train", "--data", "x.npz", "--model", "a-lstm",
                                          "--lr", "0", "-o", "m.pt"], "--lr")])
def test_library_errors_name_the_flag(argv, flag, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f": {flag}: " in err[0]


def test_traffic_offers_no_figure_or_recording(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["traffic", "--generate", "--plot", "x.png"])
    assert stop.value.code == 2 and "unrecognized arguments: --plot" in capsys.readouterr().err
