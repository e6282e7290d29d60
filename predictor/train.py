"""Training: Adam (lr 1e-3) on a model's own loss, validation loss per epoch, early stopping.

Every model trains alone on its `loss(batch)`: LC-LSTM on the maneuver cross-entropy, A-LSTM on the
NLL of the positions propagated from its accelerations (eq. nll-revised, per step, with log 2 pi),
CS-LSTM on its position NLL plus its two maneuver cross-entropies. The input statistics are fitted
on the training split and stored in the model's config. Without a validation file, a share of the
training vehicles (never part of a vehicle) is held out for validation.

Fine-tuning (`init`) starts from a trained model: its config, with the input statistics of the data
it was trained on, and its weights. The statistics are kept rather than refitted: the weights were
learned on inputs standardised with them, so refitting on new data would move every input under the
first layers and the run would no longer start from the trained model (they only rescale, so the
first layers can absorb a different spread). The validation loss of the initial model is the
history's epoch 0, and it is kept when no epoch improves on it.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from predictor.models import MODELS
from predictor.models.inputs import Batch, InputStats
from warpfrs.errors import InputError


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 20  # at most
    batch_size: int = 128  # samples per Adam step
    lr: float = 1e-3  # Adam learning rate (the paper's)
    patience: int = 2  # epochs without a lower validation loss before stopping
    grad_clip: float = 10.0  # max gradient norm
    time_limit: float | None = None  # minutes; stop (after validating) once exceeded
    val_fraction: float = 0.1  # share of training vehicles held out when no validation set is given
    seed: int = 0

    def __post_init__(self):
        for name in ("epochs", "batch_size", "patience"):
            if getattr(self, name) < 1:
                raise InputError(f"{name}: must be at least 1, got {getattr(self, name)}")
        if not 0 < self.val_fraction < 1:
            raise InputError(f"val_fraction must lie in (0, 1), got {self.val_fraction}")
        if not self.lr > 0:
            raise InputError(f"lr: must be positive, got {self.lr}")

    @classmethod
    def tiny(cls) -> TrainConfig:
        return cls(epochs=2, batch_size=16)


def resolve_device(name: str) -> torch.device:
    """"auto" (CUDA when present, else CPU), "cpu", "cuda" or "cuda:N"; an absent device is an InputError."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError:
        raise InputError(f"device: unknown device {name!r}") from None
    if device.type == "cuda" and (not torch.cuda.is_available() or (device.index or 0) >= torch.cuda.device_count()):
        raise InputError(f"device: {name} is not available")
    if device.type not in ("cpu", "cuda"):
        raise InputError(f"device: {name!r} is neither cpu nor cuda")
    return device


def split_by_vehicle(groups: np.ndarray, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices (train, val) with about `fraction` of the vehicles (group ids (N,)) in val; InputError
    for fewer than two vehicles (no samples, or none left to train on)."""
    vehicles = np.unique(groups)
    if len(vehicles) < 2:
        raise InputError(f"training data: samples of {len(vehicles)} vehicle(s); holding some out for validation "
                         f"needs at least 2 (or give a validation set)")
    rng = np.random.default_rng(seed)
    held = rng.choice(vehicles, size=max(1, round(fraction * len(vehicles))), replace=False)
    in_val = np.isin(groups, held)
    return np.flatnonzero(~in_val), np.flatnonzero(in_val)


@torch.no_grad()
def mean_loss(model, batch: Batch, batch_size: int) -> float:
    """Loss averaged over all samples of `batch` (evaluated in chunks)."""
    model.eval()
    total = 0.0
    for s in range(0, len(batch), batch_size):
        part = batch[s:s + batch_size]
        total += float(model.loss(part)) * len(part)
    return total / len(batch)


def train(name: str, data: Batch, val: Batch, cfg: TrainConfig, device: torch.device,
          overrides: dict | None = None, progress: bool = True, init: torch.nn.Module | None = None):
    """Train model `name` (a key of MODELS) -> (model with the best validation loss, history).

    Args:
        data, val: training and validation samples with targets.
        overrides: config fields to change from the model's paper preset, or from `init`'s config
            (e.g. variance_rule).
        progress: show a tqdm bar per epoch.
        init: a trained `name` model to fine-tune (see the module docstring); None trains from scratch.

    Returns:
        The model (eval mode, on `device`) and a list of per-epoch dicts: epoch, train_loss,
        val_loss, seconds (since the start); with `init`, epoch 0 is the initial model.
    """
    if name not in MODELS:
        raise InputError(f"model: unknown model {name!r} (known: {', '.join(MODELS)})")
    if init is not None and init.name != name:
        raise InputError(f"init: holds a {init.name} model, expected {name}")
    if len(data) == 0 or len(val) == 0:
        raise InputError("training and validation sets must not be empty")
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    cls = MODELS[name]
    if init is None:
        model = cls(dataclasses.replace(cls.Config.paper(), stats=InputStats.fit(data), **(overrides or {})))
    else:
        model = cls(dataclasses.replace(init.cfg, **(overrides or {})))
        model.load_state_dict(init.state_dict())
    model = model.to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    data, val = data.to(device), val.to(device)
    best, best_state, history, stale, start = math.inf, None, [], 0, time.monotonic()
    if init is not None:
        best, best_state = mean_loss(model, val, 4 * cfg.batch_size), copy.deepcopy(model.state_dict())
        history.append({"epoch": 0, "train_loss": mean_loss(model, data, 4 * cfg.batch_size), "val_loss": best,
                        "seconds": time.monotonic() - start, "samples_seen": 0})
        tqdm.write(f"{name} initial model: train loss {history[0]['train_loss']:.4f}, val loss {best:.4f}")
    out_of_time = lambda: cfg.time_limit is not None and time.monotonic() - start > 60 * cfg.time_limit
    for epoch in range(1, cfg.epochs + 1):
        model.train()
        order = torch.from_numpy(rng.permutation(len(data))).to(device)
        steps = range(0, len(data), cfg.batch_size)
        bar = tqdm(steps, desc=f"{name} epoch {epoch}", unit="batch", disable=not progress, leave=False,
                   mininterval=2.0)
        running, seen = 0.0, 0
        for s in bar:
            part = data[order[s:s + cfg.batch_size]]
            loss = model.loss(part)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            running, seen = running + loss.item() * len(part), seen + len(part)
            bar.set_postfix(loss=f"{running / seen:.4f}")
            if out_of_time():
                break
        bar.close()
        val_loss = mean_loss(model, val, 4 * cfg.batch_size)
        history.append({"epoch": epoch, "train_loss": running / seen, "val_loss": val_loss,
                        "seconds": time.monotonic() - start, "samples_seen": seen})
        tqdm.write(f"{name} epoch {epoch}: train loss {running / seen:.4f}, val loss {val_loss:.4f}, "
                   f"{history[-1]['seconds']:.0f} s" + ("" if seen == len(data) else " (time limit, partial epoch)"))
        if val_loss < best:
            best, best_state, stale = val_loss, copy.deepcopy(model.state_dict()), 0
        else:
            stale += 1
        if stale >= cfg.patience or out_of_time():
            break
    if best_state is None:
        raise RuntimeError(f"{name}: training diverged (validation loss {history[-1]['val_loss']})")
    model.load_state_dict(best_state)
    return model.eval(), history
