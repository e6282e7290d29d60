"""LC-LSTM: the first stage, lane-change maneuver probabilities P(m | X) for keep / left / right.

Inputs (paper, section III-A): the vehicle's and its neighbours' position histories, the two
can-turn flags and the normalised lane-centre deviation (the latter three at time t). The scene
encoding and the three scalars pass a fully connected layer, an LSTM decoder runs over the horizon,
and its last state gives the maneuver logits: one distribution for "which maneuver within 2 s".
Trained alone, on the cross-entropy of the labels.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn

from predictor.constants import HORIZON, MANEUVERS
from predictor.models.encoder import LEAK, Decoder, EncoderConfig, SceneEncoder
from predictor.models.inputs import Batch, InputStats


@dataclass(frozen=True)
class LCConfig:
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    fc: int = 32  # FC layer between encoder and decoder
    decoder: int = 128  # decoder LSTM size
    horizon: int = HORIZON  # decoder steps
    stats: InputStats = field(default_factory=InputStats)

    @classmethod
    def paper(cls) -> LCConfig:
        return cls()

    @classmethod
    def tiny(cls) -> LCConfig:
        return cls(encoder=EncoderConfig.tiny(), fc=8, decoder=8)


class LCLSTM(nn.Module):
    """Maneuver classifier; `forward(batch)` -> logits (B, 3) over (keep, left, right)."""

    name = "lc-lstm"
    Config = LCConfig

    def __init__(self, cfg: LCConfig):
        super().__init__()
        self.cfg = cfg
        st = cfg.stats
        self.encoder = SceneEncoder(2, cfg.encoder, st.hist_mean, st.hist_std, st.nbrs_mean, st.nbrs_std)
        self.fc = nn.Linear(cfg.encoder.out_features + 3, cfg.fc)
        self.decoder = Decoder(cfg.fc, cfg.decoder, cfg.horizon, len(MANEUVERS))

    def forward(self, batch: Batch) -> torch.Tensor:
        lane = torch.stack([batch.can_left, batch.can_right, batch.lane_dev], dim=-1)  # (B, 3)
        enc = torch.cat([self.encoder(batch.hist, batch.nbrs, batch.nbrs_mask), lane], dim=-1)
        return self.decoder(nn.functional.leaky_relu(self.fc(enc), LEAK))[:, -1]  # (B, 3)

    def probs(self, batch: Batch) -> torch.Tensor:
        """P(m | X) (B, 3), computed in float64 so that each row sums to 1 within 1e-12."""
        return torch.softmax(self(batch).double(), dim=-1)

    def loss(self, batch: Batch) -> torch.Tensor:
        """Mean cross-entropy of the maneuver labels (nats)."""
        return nn.functional.cross_entropy(self(batch), batch.label)
