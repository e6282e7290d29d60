"""`warpfrs predictor train | eval` end to end on a tiny synthetic set, and their user errors."""
import json
import os

import numpy as np
import pytest
from test_predictor_synthetic import make_samples

from predictor.api import Predictor
from predictor.data.samples import extract
from predictor.models import checkpoint
from predictor.models.inputs import Batch, read_samples
from predictor.train import mean_loss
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


FIXTURE = os.path.join(os.path.dirname(__file__), "fixtures", "highd")


def test_fine_tuning_starts_from_the_checkpoint_and_keeps_its_statistics(trained, tmp_path, capsys):
    d, out = trained, tmp_path / "tuned.pt"
    rc = main(["predictor", "train", "--data", str(d / "test.npz"), "--val", str(d / "train.npz"), "--model", "a-lstm",
               "--init", str(d / "a-lstm.pt"), "--epochs", "2", "--batch-size", "16", "--lr", "1e-4", "--device", "cpu",
               "--out", str(out)])
    assert rc == 0 and "initial model" in capsys.readouterr().out
    base, tuned = checkpoint.load(d / "a-lstm.pt")[0], checkpoint.load(out)
    model, meta = tuned
    assert model.cfg == base.cfg  # the statistics of train.npz, not of the fine-tuning data
    val = Batch.from_arrays(read_samples(d / "train.npz"))
    history = meta["history"]
    assert [h["epoch"] for h in history] == [0, 1, 2] and history[0]["samples_seen"] == 0
    assert history[0]["val_loss"] == pytest.approx(mean_loss(base, val, 64), rel=1e-5)
    assert min(h["val_loss"] for h in history) == pytest.approx(mean_loss(model, val, 64), rel=1e-5)
    assert meta["init"] == str(d / "a-lstm.pt") and meta["data"] == [str(d / "test.npz")]


def test_training_on_files_and_recordings_together(trained, tmp_path, capsys):
    d, out = trained, tmp_path / "joint.pt"
    rc = main(["predictor", "train", "--data", str(d / "train.npz"), str(d / "test.npz"), "--highd", FIXTURE,
               "--split", "all", "--no-balance", "--model", "lc-lstm", "--epochs", "1", "--batch-size", "16",
               "--device", "cpu", "--out", str(out)])
    assert rc == 0 and "no --val: holding out" in capsys.readouterr().out
    meta = checkpoint.load(out)[1]
    recorded = len(extract([FIXTURE], balance=False, progress=False)["label"])
    assert meta["train_samples"] + meta["val_samples"] == 48 + 24 + recorded
    assert meta["highd"] == [FIXTURE] and meta["extract"]["split"] == "all" and not meta["extract"]["balance"]


def test_training_with_recordings_for_validation(trained, tmp_path):
    d, out = trained, tmp_path / "v.pt"
    assert main(["predictor", "train", "--data", str(d / "train.npz"), "--val-highd", FIXTURE, "--val-split", "all",
                 "--no-balance", "--model", "lc-lstm", "--epochs", "1", "--device", "cpu", "--out", str(out)]) == 0
    meta = checkpoint.load(out)[1]
    assert meta["train_samples"] == 48 and meta["val_samples"] == len(extract([FIXTURE], balance=False,
                                                                              progress=False)["label"])


def test_training_and_lane_change_user_errors_exit_2(trained, tmp_path, capsys):
    d, out = trained, str(tmp_path / "x.pt")
    train = ["predictor", "train", "--model", "lc-lstm", "--device", "cpu", "--out", out]
    assert main(train) == 2
    assert "no training data" in capsys.readouterr().err
    assert main(train + ["--data", str(d / "train.npz"), "--init", str(d / "a-lstm.pt")]) == 2
    assert "expected lc-lstm" in capsys.readouterr().err
    assert main(train + ["--data", str(d / "train.npz"), "--lr", "0"]) == 2
    assert "--lr: must be positive" in capsys.readouterr().err
    assert main(["predictor", "eval", "--data", str(d / "test.npz"), "--lane-changes"]) == 2
    assert "--lane-changes needs --highd" in capsys.readouterr().err
    assert not os.path.exists(out)


def test_eval_reports_maneuvers_and_lane_change_leads(trained, capsys):
    d = trained
    json_out = d / "lanes.json"
    rc = main(["predictor", "eval", "--highd", FIXTURE, "--split", "all", "--no-balance", "--lane-changes",
               "--device", "cpu", "--lc-lstm", str(d / "lc-lstm.pt"), "--a-lstm", str(d / "a-lstm.pt"),
               "--cs-lstm", str(d / "cs-lstm.pt"), "--json", str(json_out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "LC-LSTM maneuvers: accuracy" in text and "LC-LSTM on 2 lane changes (1 left, 1 right)" in text
    out = json.loads(json_out.read_text())
    assert sum(map(sum, out["lc_lstm"]["confusion"])) == out["samples"]
    changes = out["lane_changes"]
    assert changes["lane_changes"] == 2 and {c["vehicle"] for c in changes["changes"]} == {1, 3}
    assert changes["detected_before"] + changes["at_crossing"] + changes["not_detected"] == 2
