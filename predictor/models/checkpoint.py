"""Checkpoints: a model's name, its typed config (as plain data) and its weights, in one torch file.

    {"format": FORMAT, "model": "a-lstm", "config": {...}, "state_dict": {...}, "meta": {...}}

Loading rebuilds the model from its config and maps the tensors to the requested device. A file
that is not such a checkpoint, whose config asks for more than `MAX_PARAMETERS` parameters (checked
before anything is allocated), or whose weights do not fit its config or are not finite, is an
`InputError`.
"""
from __future__ import annotations

import dataclasses
import os
import typing

import torch
from torch import nn

from predictor.models import MODELS
from warpfrs.errors import InputError

FORMAT = "warpfrs-predictor/1"
MAX_PARAMETERS = 20_000_000  # the paper's models have about 200,000


def config_from_dict(cls, data):
    """Rebuild a (nested) frozen config dataclass from `dataclasses.asdict` output; lists become tuples."""
    if not isinstance(data, dict):
        raise TypeError(f"{cls.__name__}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise TypeError(f"{cls.__name__}: unknown field(s) {', '.join(sorted(unknown))}")

    def value(hint, v):
        if dataclasses.is_dataclass(hint):
            return config_from_dict(hint, v)
        return to_tuple(v) if isinstance(v, list) else v

    return cls(**{k: value(hints[k], v) for k, v in data.items()})


def to_tuple(v):
    return tuple(to_tuple(x) for x in v) if isinstance(v, (list, tuple)) else v


def save(model: nn.Module, path, meta: dict | None = None) -> None:
    """Write `model` (one of `MODELS`) with its config and `meta` (plain data: numbers, strings, lists)
    to `path` (a file name or an open binary file)."""
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    torch.save({"format": FORMAT, "model": model.name, "config": dataclasses.asdict(model.cfg),
                "state_dict": state, "meta": meta or {}}, path if hasattr(path, "write") else os.fspath(path))


def load(path: str | os.PathLike, expect: str | None = None, device="cpu") -> tuple[nn.Module, dict]:
    """Rebuild the model stored at `path` on `device` (eval mode) -> (model, meta).

    Args:
        expect: the model name required (e.g. "a-lstm"); another model's checkpoint is an InputError.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such checkpoint file")
    try:
        ckpt = torch.load(path, map_location=device, weights_only=True)
    except Exception as exc:  # torch raises several types for a damaged or foreign file
        raise InputError(f"{path}: not a readable torch checkpoint ({type(exc).__name__}: {exc})"[:300]) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise InputError(f"{path}: not a warpfrs predictor checkpoint (format {FORMAT!r} expected)")
    name = ckpt.get("model")
    if name not in MODELS:
        raise InputError(f"{path}: unknown model {name!r} (known: {', '.join(MODELS)})")
    if expect is not None and name != expect:
        raise InputError(f"{path}: holds a {name} model, expected {expect}")
    cls = MODELS[name]
    try:
        cfg = config_from_dict(cls.Config, ckpt.get("config"))
        with torch.device("meta"):  # shapes only: nothing is allocated before the size is checked
            count = sum(p.numel() for p in cls(cfg).parameters())
    except (TypeError, ValueError, AssertionError, RuntimeError) as exc:
        raise InputError(f"{path}: config does not fit {name} ({exc})"[:400]) from None
    if count > MAX_PARAMETERS:
        raise InputError(f"{path}: config of {name} asks for {count:,} parameters; at most {MAX_PARAMETERS:,} "
                         f"are loaded")
    model = cls(cfg)
    state = ckpt.get("state_dict") or {}
    try:
        model.load_state_dict(state)
    except (RuntimeError, TypeError) as exc:
        first = str(exc).splitlines()[:2]
        raise InputError(f"{path}: weights do not match the {name} config ({' '.join(first)})"[:400]) from None
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise InputError(f"{path}: weights contain NaN or infinity ({bad[0]})")
    return model.to(device).eval(), ckpt.get("meta", {})
