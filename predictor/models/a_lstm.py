"""A-LSTM: the second stage, per-maneuver acceleration mixtures P(U | m, X_T) over the horizon.

Inputs: the vehicle's history of positions and accelerations (4 features per step) and its
neighbours' position histories (social pooling). The decoder gets the scene encoding and the
maneuver as a one-hot vector and gives, per future step k = 1..K, a bivariate normal over the
acceleration (ax, ay) in m/s^2 held over (t_{k-1}, t_k]. Positions follow from eq. (propagate) with
the current velocity (`predictor.propagation`); training minimises their NLL (eq. nll-revised) under
the labelled maneuver, separately from the LC model (the paper's -log sum_m P(Y | m, X_T) with the
sum reduced to the true m, as CS-LSTM trains its decoder).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import torch
from torch import nn

from predictor.constants import DT, HORIZON, MANEUVERS
from predictor.distributions import BivariateNormal, modes_last
from predictor.models.encoder import Decoder, EncoderConfig, SceneEncoder
from predictor.models.inputs import Batch, InputStats
from predictor.propagation import VARIANCE_RULES, propagate


@dataclass(frozen=True)
class ALSTMConfig:
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    decoder: int = 128  # decoder LSTM size
    horizon: int = HORIZON  # K future steps
    dt: float = DT  # s per future step
    variance_rule: str = "accumulate"  # "paper" | "accumulate", see predictor.propagation
    stats: InputStats = field(default_factory=InputStats)

    def __post_init__(self):
        if self.variance_rule not in VARIANCE_RULES:
            raise ValueError(f"variance_rule {self.variance_rule!r} is not one of {', '.join(VARIANCE_RULES)}")

    @classmethod
    def paper(cls) -> ALSTMConfig:
        return cls()

    @classmethod
    def tiny(cls) -> ALSTMConfig:
        return cls(encoder=EncoderConfig.tiny(), decoder=8)


class ALSTM(nn.Module):
    """Acceleration predictor; `forward(batch, maneuver)` -> accelerations, batch shape (B, K)."""

    name = "a-lstm"
    Config = ALSTMConfig

    def __init__(self, cfg: ALSTMConfig):
        super().__init__()
        self.cfg = cfg
        st = cfg.stats
        self.encoder = SceneEncoder(4, cfg.encoder, st.hist_mean + st.acc_mean, st.hist_std + st.acc_std,
                                    st.nbrs_mean, st.nbrs_std)
        self.decoder = Decoder(cfg.encoder.out_features + len(MANEUVERS), cfg.decoder, cfg.horizon, 5)

    def encode(self, batch: Batch) -> torch.Tensor:
        ego = torch.cat([batch.hist, batch.acc], dim=-1)  # (B, T, 4)
        return self.encoder(ego, batch.nbrs, batch.nbrs_mask)  # (B, C)

    def decode(self, enc: torch.Tensor, maneuver: torch.Tensor) -> BivariateNormal:
        """enc (B, C), maneuver (B,) long -> accelerations (m/s^2), batch shape (B, K)."""
        onehot = nn.functional.one_hot(maneuver, len(MANEUVERS)).to(enc.dtype)  # (B, 3)
        return BivariateNormal.from_raw(self.decoder(torch.cat([enc, onehot], dim=-1)))

    def forward(self, batch: Batch, maneuver: torch.Tensor) -> BivariateNormal:
        return self.decode(self.encode(batch), maneuver)

    def positions(self, accel: BivariateNormal, v0: torch.Tensor) -> BivariateNormal:
        """Accelerations of batch shape (B, K), velocity at t v0 (B, 2) m/s -> positions (m, relative to t)."""
        return propagate(accel, v0, self.cfg.dt, self.cfg.variance_rule)

    def all_maneuvers(self, batch: Batch) -> tuple[BivariateNormal, BivariateNormal]:
        """Accelerations (m/s^2) and positions (m) under keep, left and right: batch shapes (B, K, 3)."""
        B, M = len(batch), len(MANEUVERS)
        enc = self.encode(batch).repeat(M, 1)  # (M B, C), maneuver-major
        accel = self.decode(enc, torch.arange(M, device=enc.device).repeat_interleave(B))  # (M B, K)
        pos = self.positions(accel, batch.vel[:, -1].repeat(M, 1))  # (M B, K)
        return modes_last(accel, M), modes_last(pos, M)

    def with_variance_rule(self, rule: str) -> ALSTM:
        """The same weights, propagating positions with another variance rule (evaluation only)."""
        other = ALSTM(replace(self.cfg, variance_rule=rule)).to(next(self.parameters()).device)
        other.load_state_dict(self.state_dict())
        return other.eval()

    def loss(self, batch: Batch) -> torch.Tensor:
        """Position NLL per step and sample (eq. nll-revised under the labelled maneuver), with log 2 pi."""
        pos = self.positions(self(batch, batch.label), batch.vel[:, -1])  # (B, K)
        return -pos.log_prob(batch.fut).mean()

