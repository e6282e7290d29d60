"""Model shapes, the engine's mixture contract, training lowers the loss, checkpoints round-trip."""
import dataclasses

import numpy as np
import pytest
import torch
from test_predictor_synthetic import make_samples

from predictor.api import Predictor
from predictor.models import MODELS, ALSTMConfig, CSConfig, LCConfig, checkpoint
from predictor.models.inputs import ARRAYS, Batch, InputStats
from predictor.train import TrainConfig, train
from warpfrs.errors import InputError

B, K = 6, 5
TINY = {"lc-lstm": LCConfig.tiny, "a-lstm": ALSTMConfig.tiny, "cs-lstm": CSConfig.tiny}


@pytest.fixture(scope="module")
def batch():
    return Batch.from_arrays(make_samples(B, seed=3))


def tiny(name, batch):
    torch.manual_seed(0)
    return MODELS[name](dataclasses.replace(TINY[name](), stats=InputStats.fit(batch)))


def test_lc_lstm_gives_maneuver_probabilities(batch):
    model = tiny("lc-lstm", batch)
    assert model(batch).shape == (B, 3)
    p = model.probs(batch)
    assert p.dtype == torch.float64 and torch.allclose(p.sum(-1), torch.ones(B, dtype=torch.float64), atol=1e-12)


def test_a_lstm_shapes_and_positions_follow_the_accelerations(batch):
    model = tiny("a-lstm", batch)
    accel, pos = model.all_maneuvers(batch)
    assert accel.batch_shape == pos.batch_shape == (B, K, 3) and accel.loc.shape == (B, K, 3, 2)
    assert (accel.scale > 0).all() and (accel.rho.abs() < 1).all()
    one = model(batch, torch.full((B,), 2, dtype=torch.long))  # maneuver "right" alone
    assert torch.allclose(one.loc, accel.loc[:, :, 2], atol=1e-6)
    moved = model.positions(one, batch.vel[:, -1])
    assert torch.allclose(moved.loc, pos.loc[:, :, 2], atol=1e-5)
    paper = model.with_variance_rule("paper").all_maneuvers(batch)[1]
    assert torch.allclose(paper.loc, pos.loc, atol=1e-5) and torch.allclose(paper.scale, accel.scale * 0.08)


def test_cs_lstm_mixture_over_six_maneuver_pairs(batch):
    mix = tiny("cs-lstm", batch).position_mixture(batch)
    assert mix.batch_shape == (B, K) and mix.weights.shape == (B, K, 6)
    assert torch.allclose(mix.weights.sum(-1), torch.ones(B, K), atol=1e-6)
    assert mix.log_prob(batch.fut).shape == (B, K)


def test_predict_returns_the_engine_predicted_model(batch):
    pred = Predictor(tiny("lc-lstm", batch), tiny("a-lstm", batch)).predict(make_samples(B, seed=3))
    assert pred.probs.shape == (B, 3) and pred.weights.shape == (B, K, 3)
    assert pred.mean.shape == pred.std.shape == (B, K, 3, 2) and pred.rho.shape == (B, K, 3)
    assert np.abs(pred.weights.sum(-1) - 1).max() < 1e-12 and (pred.std > 0).all() and (np.abs(pred.rho) < 1).all()
    m = pred.model(0)
    assert m["kind"] == "predicted" and np.array(m["mean"]).shape == (K, 3, 2)
    assert np.array(m["weights"]).shape == (K, 3)
    from warpfrs.models import PredictedModel

    assert PredictedModel.parse(m).steps == K  # the engine accepts it as is


@pytest.mark.parametrize("name", list(MODELS))
def test_a_few_training_steps_lower_the_loss(name):
    data = Batch.from_arrays(make_samples(32, seed=5))
    model = tiny(name, data)
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    before = model.loss(data).item()
    for _ in range(30):
        opt.zero_grad()
        model.loss(data).backward()
        opt.step()
    assert model.loss(data).item() < before - 0.1


def test_train_with_early_stopping_history():
    data = Batch.from_arrays(make_samples(48, seed=1))
    model, history = train("a-lstm", data[:40], data[40:], TrainConfig.tiny(), torch.device("cpu"),
                           {"variance_rule": "paper"}, progress=False)
    assert model.cfg.variance_rule == "paper" and 1 <= len(history) <= 2
    assert all(np.isfinite(h["val_loss"]) for h in history)


@pytest.mark.parametrize("name", list(MODELS))
def test_checkpoint_round_trip(name, batch, tmp_path):
    model = tiny(name, batch).eval()
    checkpoint.save(model, tmp_path / "m.pt", {"note": "test"})
    again, meta = checkpoint.load(tmp_path / "m.pt", expect=name)
    assert meta == {"note": "test"} and again.cfg == model.cfg
    with torch.no_grad():
        a, b = model.loss(batch), again.loss(batch)
    assert torch.equal(a, b)


def test_corrupt_or_mismatched_checkpoint_is_a_clear_input_error(batch, tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="not a readable torch checkpoint"):
        checkpoint.load(bad)
    with pytest.raises(InputError, match="no such checkpoint"):
        checkpoint.load(tmp_path / "absent.pt")
    good = tmp_path / "cs.pt"
    checkpoint.save(tiny("cs-lstm", batch), good)
    with pytest.raises(InputError, match="holds a cs-lstm model, expected a-lstm"):
        checkpoint.load(good, expect="a-lstm")
    ckpt = torch.load(good, weights_only=True)
    ckpt["config"]["decoder"] = 9  # weights no longer fit the config
    torch.save(ckpt, tmp_path / "shape.pt")
    with pytest.raises(InputError, match="weights do not match"):
        checkpoint.load(tmp_path / "shape.pt")
    ckpt["config"]["colour"] = "red"
    torch.save(ckpt, tmp_path / "field.pt")
    with pytest.raises(InputError, match="unknown field"):
        checkpoint.load(tmp_path / "field.pt")
    torch.save({"weights": 1}, tmp_path / "foreign.pt")
    with pytest.raises(InputError, match="not a warpfrs predictor checkpoint"):
        checkpoint.load(tmp_path / "foreign.pt")


def test_missing_or_misshapen_arrays_are_input_errors():
    s = make_samples(4)
    with pytest.raises(InputError, match=ARRAYS["nbrs_mask"]):
        Batch.from_arrays({k: v for k, v in s.items() if k != ARRAYS["nbrs_mask"]})
    s[ARRAYS["hist"]] = s[ARRAYS["hist"]][:, :5]
    with pytest.raises(InputError, match="expected"):
        Batch.from_arrays(s)


def test_batch_without_neighbours():
    s = make_samples(3, nbr_rate=0.0)
    model = tiny("a-lstm", Batch.from_arrays(make_samples(8)))
    assert model.loss(Batch.from_arrays(s)).isfinite()


def test_neighbours_with_history_gaps_are_dropped():
    s = make_samples(4, nbr_rate=1.0)
    valid = np.ones((4, 13, 3, 11), bool)
    valid[0, 2, 1, 0] = False  # one neighbour entered the scene less than 2 s ago
    mask = Batch.from_arrays({**s, "nbrs_valid": valid}).nbrs_mask
    assert not mask[0, 2, 1] and int(mask.sum()) == 4 * 39 - 1
