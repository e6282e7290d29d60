"""Model inputs: the sample arrays of the data pipeline (docs/data.md) as one typed batch of tensors.

Units and frame: the road frame of docs/engine.md (x along the driving direction, y positive to the
driver's left), metres, seconds; positions are relative to the vehicle's own position at time t.
History: T = 11 points 0.2 s apart (t-2.0 .. t); future: K = 5 points 0.4 s apart (t+0.4 .. t+2.0).
Neighbours sit on Deo & Trivedi's 13 x 3 grid (13 cells along x, 3 lanes: left, own, right).

`ARRAYS` is the one place that names the arrays of `samples.npz`.
"""
from __future__ import annotations

import os
import zipfile
import zlib
from dataclasses import dataclass, fields, replace
from typing import Mapping

import numpy as np
import torch

from predictor.constants import GRID_COLS, GRID_ROWS, HISTORY, HORIZON, INTEGER_LIMIT
from warpfrs.errors import InputError

# Batch field -> array name in samples.npz.
ARRAYS = {
    "hist": "hist",  # (N, T, 2) m
    "vel": "hist_vel",  # (N, T, 2) m/s
    "acc": "hist_acc",  # (N, T, 2) m/s^2
    "nbrs": "nbrs",  # (N, 13, 3, T, 2) m, relative to the vehicle's position at t
    "nbrs_mask": "nbrs_mask",  # (N, 13, 3) True where a neighbour occupies the cell
    "can_left": "can_left",  # (N,) 1 if a lane exists to the left
    "can_right": "can_right",  # (N,) 1 if a lane exists to the right
    "lane_dev": "lane_dev",  # (N,) deviation from the lane centre, normalised to [-1, 1]
    "fut": "fut",  # (N, K, 2) m, the target (training and evaluation only)
    "label": "label",  # (N,) 0 keep / 1 left / 2 right (training and evaluation only)
}
TARGETS = ("fut", "label")
NBRS_VALID = "nbrs_valid"  # optional (N, 13, 3, T) bool: history point observed; a neighbour with a
# gap is dropped from the grid, as in Deo & Trivedi's code (which skips short neighbour histories)
VEHICLE_KEYS = ("recording", "vehicle_id")  # (N,) each: together they name a vehicle


@dataclass
class Batch:
    """A batch of B samples as tensors (shapes with B = batch size, T = 11, K = 5)."""

    hist: torch.Tensor  # (B, T, 2) m
    vel: torch.Tensor  # (B, T, 2) m/s
    acc: torch.Tensor  # (B, T, 2) m/s^2
    nbrs: torch.Tensor  # (B, 13, 3, T, 2) m
    nbrs_mask: torch.Tensor  # (B, 13, 3) bool
    can_left: torch.Tensor  # (B,) float 0/1
    can_right: torch.Tensor  # (B,) float 0/1
    lane_dev: torch.Tensor  # (B,) in [-1, 1]
    fut: torch.Tensor | None = None  # (B, K, 2) m
    label: torch.Tensor | None = None  # (B,) long

    def __post_init__(self):
        B = self.hist.shape[0]
        assert self.hist.shape == (B, HISTORY, 2), self.hist.shape
        assert self.vel.shape == self.acc.shape == self.hist.shape
        assert self.nbrs.shape == (B, GRID_ROWS, GRID_COLS, HISTORY, 2), self.nbrs.shape
        assert self.nbrs_mask.shape == (B, GRID_ROWS, GRID_COLS) and self.nbrs_mask.dtype == torch.bool
        assert self.can_left.shape == self.can_right.shape == self.lane_dev.shape == (B,)
        assert self.fut is None or self.fut.shape == (B, HORIZON, 2)
        assert self.label is None or self.label.shape == (B,)

    def __len__(self) -> int:
        return self.hist.shape[0]

    @property
    def has_targets(self) -> bool:
        return self.fut is not None and self.label is not None

    def __getitem__(self, index) -> Batch:
        """The samples at `index` (a slice or an index tensor)."""
        return replace(self, **{f.name: None if (v := getattr(self, f.name)) is None else v[index]
                                for f in fields(self)})

    def to(self, device) -> Batch:
        return replace(self, **{f.name: None if (v := getattr(self, f.name)) is None else v.to(device)
                                for f in fields(self)})

    @classmethod
    def cat(cls, batches: list[Batch]) -> Batch:
        """One batch of the samples of `batches`, in order (fields absent from all stay None)."""
        if len(batches) == 1:
            return batches[0]
        return cls(**{f.name: None if getattr(batches[0], f.name) is None
                      else torch.cat([getattr(b, f.name) for b in batches]) for f in fields(cls)})

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], targets: bool = True,
                    source: str = "samples") -> Batch:
        """Build a batch from arrays named as in `ARRAYS`; a missing or misshapen array is an InputError.

        Args:
            arrays: name -> array, e.g. an opened `samples.npz`.
            targets: also read `fut` and `label` (required then).
            source: what to call the arrays in error messages (a file name).
        """
        wanted = [k for k in ARRAYS if targets or k not in TARGETS]
        missing = [ARRAYS[k] for k in wanted if ARRAYS[k] not in arrays]
        if missing:
            raise InputError(f"{source}: missing array(s) {', '.join(missing)}")
        n = len(arrays[ARRAYS["hist"]])
        expect = {"hist": (n, HISTORY, 2), "vel": (n, HISTORY, 2), "acc": (n, HISTORY, 2),
                  "nbrs": (n, GRID_ROWS, GRID_COLS, HISTORY, 2), "nbrs_mask": (n, GRID_ROWS, GRID_COLS),
                  "can_left": (n,), "can_right": (n,), "lane_dev": (n,), "fut": (n, HORIZON, 2), "label": (n,)}
        out = {}
        for key in wanted:
            a = numeric(arrays[ARRAYS[key]], ARRAYS[key], source)
            if a.shape != expect[key]:
                raise InputError(f"{source}: array {ARRAYS[key]} has shape {a.shape}, expected {expect[key]}")
            if key == "nbrs_mask":
                out[key] = torch.from_numpy(a.astype(bool))
            elif key == "label":
                a = whole(a, "label", source)
                if n and (a.min() < 0 or a.max() > 2):
                    raise InputError(f"{source}: array label must hold 0 (keep), 1 (left), 2 (right)")
                out[key] = torch.from_numpy(a)
            else:
                out[key] = torch.from_numpy(a.astype(np.float32))
        if NBRS_VALID in arrays:
            valid = numeric(arrays[NBRS_VALID], NBRS_VALID, source)
            if valid.shape != expect["nbrs"][:-1]:
                raise InputError(f"{source}: array {NBRS_VALID} has shape {valid.shape}, "
                                 f"expected {expect['nbrs'][:-1]}")
            out["nbrs_mask"] &= torch.from_numpy(valid.astype(bool).all(-1))
        return cls(**out)


def numeric(value, name: str, source: str = "samples") -> np.ndarray:
    """Array `name` as a NumPy array of booleans or finite numbers, or InputError."""
    a = np.asarray(value)
    if a.dtype.kind not in "biuf":
        raise InputError(f"{source}: array {name} has dtype {a.dtype}, expected numbers")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise InputError(f"{source}: array {name} holds NaN or infinity")
    return a


def whole(a: np.ndarray, name: str, source: str = "samples") -> np.ndarray:
    """A numeric array (`numeric`) as int64, or InputError when a value is not a whole number (a
    fractional label or id is never truncated) or lies beyond 2^53 (where float64 holds no exact integer)."""
    if a.dtype.kind == "f":
        bad = (a != np.round(a)) | (np.abs(a) > INTEGER_LIMIT)
        if bad.any():
            raise InputError(f"{source}: array {name} must hold whole numbers, found {float(a[bad][0])!r}")
    if a.dtype.kind == "u" and a.size and a.max() > np.iinfo(np.int64).max:
        raise InputError(f"{source}: array {name} holds {a.max()}, beyond the int64 range")
    return a.astype(np.int64)


def read_samples(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """All arrays of a `samples.npz` file (the contract of docs/data.md)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    try:
        with np.load(path) as npz:
            return {name: npz[name] for name in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:  # damaged or cut short
        raise InputError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})") from None


def vehicle_groups(arrays: Mapping[str, np.ndarray], source: str = "samples") -> np.ndarray:
    """(N,) int: one id per vehicle (recording, vehicle_id); every sample its own when the ids are absent."""
    n = len(arrays[ARRAYS["hist"]])
    if not all(k in arrays for k in VEHICLE_KEYS):
        return np.arange(n)
    keys = np.stack([whole(numeric(arrays[k], k, source), k, source) for k in VEHICLE_KEYS], axis=1)  # (N, 2)
    return np.unique(keys, axis=0, return_inverse=True)[1].reshape(n)


@dataclass(frozen=True)
class InputStats:
    """Per-axis means and standard deviations of the inputs (and of the future, for CS-LSTM's output).

    Fitted on the training split and stored in each model's config, so that a checkpoint rebuilds
    exactly the same model. Units as the arrays (m, m/s^2). The defaults are the identity.
    """

    hist_mean: tuple[float, float] = (0.0, 0.0)
    hist_std: tuple[float, float] = (1.0, 1.0)
    acc_mean: tuple[float, float] = (0.0, 0.0)
    acc_std: tuple[float, float] = (1.0, 1.0)
    nbrs_mean: tuple[float, float] = (0.0, 0.0)
    nbrs_std: tuple[float, float] = (1.0, 1.0)
    fut_mean: tuple[tuple[float, float], ...] = ((0.0, 0.0),) * HORIZON  # per future step
    fut_std: tuple[tuple[float, float], ...] = ((1.0, 1.0),) * HORIZON

    @classmethod
    def fit(cls, batch: Batch) -> InputStats:
        """Statistics of a (training) batch with targets; standard deviations floored at 1e-3."""
        assert batch.has_targets

        def stats(x: torch.Tensor, dims) -> tuple:
            x = x.double()
            return x.mean(dims).tolist(), x.std(dims).clamp_min(1e-3).tolist()

        nbrs = batch.nbrs[batch.nbrs_mask]  # (P, T, 2) present neighbours only
        if len(nbrs) == 0:
            nbrs = torch.zeros(1, HISTORY, 2)
        (hm, hs), (am, as_), (nm, ns) = (stats(x.reshape(-1, 2), 0) for x in (batch.hist, batch.acc, nbrs))
        fm, fs = stats(batch.fut, 0)  # (K, 2) each
        return cls(tuple(hm), tuple(hs), tuple(am), tuple(as_), tuple(nm), tuple(ns),
                   tuple(map(tuple, fm)), tuple(map(tuple, fs)))
