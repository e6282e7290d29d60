"""`warpfrs predictor train | eval` end to end on a tiny synthetic set, and their user errors."""
import json

import numpy as np
import pytest
from test_predictor_synthetic import make_samples

from predictor.api import Predictor
from warpfrs.cli import main


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    d = tmp_path_factory.mktemp("pred")
    np.savez(d / "train.npz", **make_samples(48, seed=0))
    np.savez(d / "test.npz", **make_samples(24, seed=1))
    for name in ("lc-lstm", "a-lstm", "cs-lstm"):
        rc = main(["predictor", "train", "--data", str(d / "train.npz"), "--model", name, "--epochs", "1",
                   "--batch-size", "16", "--device", "cpu", "--out", str(d / f"{name}.pt")])
        assert rc == 0
    return d


def test_eval_prints_table_and_writes_json(trained, capsys):
    d = trained
    rc = main(["predictor", "eval", "--data", str(d / "test.npz"), "--lc-lstm", str(d / "lc-lstm.pt"),
               "--a-lstm", str(d / "a-lstm.pt"), "--cs-lstm", str(d / "cs-lstm.pt"), "--device", "cpu",
               "--json", str(d / "out.json")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "RMSE (m)" in text and "Dif(%)" in text and "39.3%" in text
    out = json.loads((d / "out.json").read_text())
    for name in ("a_lstm", "cs_lstm"):
        assert set(out[name]) == {"rmse", "ade", "fde", "nll"} and all(np.isfinite(list(out[name].values())))


def test_trained_checkpoints_load_as_predictor(trained):
    pred = Predictor.load(trained / "lc-lstm.pt", trained / "a-lstm.pt").predict(make_samples(2))
    assert pred.mean.shape == (2, 5, 3, 2)


def test_user_errors_exit_2_with_one_line(trained, capsys, tmp_path):
    d = trained
    assert main(["predictor", "train", "--data", str(tmp_path / "none.npz"), "--model", "a-lstm",
                 "--out", str(tmp_path / "x.pt")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["predictor", "train", "--data", str(d / "train.npz"), "--model", "cs-lstm",
                 "--variance-rule", "paper", "--out", str(tmp_path / "x.pt")]) == 2
    assert main(["predictor", "eval", "--data", str(d / "test.npz"), "--a-lstm", str(d / "cs-lstm.pt"),
                 "--lc-lstm", str(d / "lc-lstm.pt"), "--cs-lstm", str(d / "cs-lstm.pt")]) == 2
    err = capsys.readouterr().err
    assert "expected a-lstm" in err and len(err.strip().splitlines()) == 2
    assert not (tmp_path / "x.pt").exists()


def test_eval_on_highd_recordings_extracted_on_the_fly(trained, capsys):
    import os

    fixture = os.path.join(os.path.dirname(__file__), "fixtures", "highd")
    d = trained
    rc = main(["predictor", "eval", "--highd", fixture, "--split", "all", "--no-balance", "--device", "cpu",
               "--lc-lstm", str(d / "lc-lstm.pt"), "--a-lstm", str(d / "a-lstm.pt"),
               "--cs-lstm", str(d / "cs-lstm.pt")])
    assert rc == 0 and "FDE (m)" in capsys.readouterr().out


def test_cli_model_names_match_the_registry():
    from predictor.cli import MODEL_NAMES
    from predictor.models import MODELS

    assert MODEL_NAMES == tuple(MODELS)
