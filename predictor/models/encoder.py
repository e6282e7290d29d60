"""Shared layers: history encoders and convolutional social pooling (Deo & Trivedi 2018).

A history (B, T, F) is standardised, embedded by a linear layer (LeakyReLU 0.1), run through an LSTM,
and summarised by the LSTM's last hidden state. Neighbours' encodings are placed on the 13 x 3 grid
and pooled: 3x3 conv (64 filters) -> 3x1 conv (16 filters) -> 2x1 max pool, giving 16 x 5 = 80
features. The ego's encoding passes a fully connected layer ("FC 32") and is joined with the pooled
social features.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from predictor.constants import GRID_COLS, GRID_ROWS

LEAK = 0.1  # LeakyReLU slope throughout


@dataclass(frozen=True)
class EncoderConfig:
    """Sizes of the scene encoder; defaults are the paper's (= Deo & Trivedi's)."""

    embedding: int = 32  # input embedding width
    hidden: int = 64  # encoder LSTM size
    fc: int = 32  # FC layer on the ego's encoding
    conv1: int = 64  # 3x3 social conv filters
    conv2: int = 16  # 3x1 social conv filters

    @classmethod
    def tiny(cls) -> EncoderConfig:
        return cls(embedding=8, hidden=8, fc=8, conv1=8, conv2=4)

    @property
    def social_features(self) -> int:
        rows = GRID_ROWS - 2 - 2  # 3x3 conv, then 3x1 conv, along x
        return self.conv2 * ((rows + 2 - 2) // 2 + 1)  # 2x1 max pool with padding 1

    @property
    def out_features(self) -> int:
        return self.fc + self.social_features


class HistoryEncoder(nn.Module):
    """Standardise -> Linear + LeakyReLU -> LSTM; (N, T, F) -> last hidden state (N, hidden)."""

    def __init__(self, features: int, cfg: EncoderConfig, mean, std):
        super().__init__()
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32), persistent=False)  # (F,)
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32), persistent=False)  # (F,)
        assert self.mean.shape == self.std.shape == (features,)
        self.embed = nn.Linear(features, cfg.embedding)
        self.lstm = nn.LSTM(cfg.embedding, cfg.hidden, batch_first=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        e = nn.functional.leaky_relu(self.embed((x - self.mean) / self.std), LEAK)  # (N, T, E)
        return self.lstm(e)[1][0][0]  # (N, H)


class SocialPooling(nn.Module):
    """Encode the present neighbours and pool them on the grid: (B, 13, 3, T, 2) -> (B, social_features)."""

    def __init__(self, encoder: HistoryEncoder, cfg: EncoderConfig):
        super().__init__()
        self.encoder, self.hidden = encoder, cfg.hidden
        self.conv1 = nn.Conv2d(cfg.hidden, cfg.conv1, kernel_size=3)
        self.conv2 = nn.Conv2d(cfg.conv1, cfg.conv2, kernel_size=(3, 1))
        self.pool = nn.MaxPool2d((2, 1), padding=(1, 0))

    def forward(self, nbrs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        B = nbrs.shape[0]
        h = self.encoder(nbrs[mask])  # (P, H) for the P present neighbours
        grid = h.new_zeros(B, GRID_ROWS, GRID_COLS, self.hidden).masked_scatter(mask.unsqueeze(-1), h)  # (B, 13, 3, H)
        s = grid.permute(0, 3, 1, 2)  # (B, H, 13, 3)
        s = nn.functional.leaky_relu(self.conv1(s), LEAK)  # (B, C1, 11, 1)
        s = nn.functional.leaky_relu(self.conv2(s), LEAK)  # (B, C2, 9, 1)
        return self.pool(s).flatten(1)  # (B, C2 * 5)


class SceneEncoder(nn.Module):
    """The ego's history (B, T, F) and the neighbours' (B, 13, 3, T, 2) -> (B, fc + social_features).

    With `share` (as in CS-LSTM, which needs F = 2) ego and neighbours use one history encoder;
    otherwise (A-LSTM with its extra acceleration inputs, LC-LSTM) each has its own.
    """

    def __init__(self, features: int, cfg: EncoderConfig, ego_mean, ego_std, nbr_mean, nbr_std,
                 share: bool = False):
        super().__init__()
        assert not share or features == 2
        self.ego = HistoryEncoder(features, cfg, ego_mean, ego_std)
        self.ego_fc = nn.Linear(cfg.hidden, cfg.fc)
        nbr_encoder = self.ego if share else HistoryEncoder(2, cfg, nbr_mean, nbr_std)
        self.social = SocialPooling(nbr_encoder, cfg)

    def forward(self, ego: torch.Tensor, nbrs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        e = nn.functional.leaky_relu(self.ego_fc(self.ego(ego)), LEAK)  # (B, fc)
        return torch.cat([e, self.social(nbrs, mask)], dim=-1)  # (B, fc + social)


class Decoder(nn.Module):
    """LSTM decoder over the K future steps, fed the same context each step: (B, C) -> (B, K, out)."""

    def __init__(self, context: int, hidden: int, steps: int, out: int):
        super().__init__()
        self.steps = steps
        self.lstm = nn.LSTM(context, hidden, batch_first=True)
        self.out = nn.Linear(hidden, out)

    def forward(self, context: torch.Tensor) -> torch.Tensor:
        h = self.lstm(context.unsqueeze(1).expand(-1, self.steps, -1))[0]  # (B, K, hidden)
        return self.out(h)  # (B, K, out)
