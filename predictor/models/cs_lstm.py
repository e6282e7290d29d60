"""CS-LSTM (Deo & Trivedi 2018), the baseline: convolutional social pooling, positions predicted directly.

One network encodes the vehicle's and its neighbours' position histories (one shared history
encoder), predicts lateral (keep / left / right) and longitudinal (normal / braking) maneuver
probabilities with two softmax heads, and decodes, for a maneuver pair given as two one-hot vectors,
a bivariate normal over the position (m, relative to t) at each future step. The position outputs
are de-standardised with the training split's per-step statistics (`InputStats.fut_*`), which only
rescales them. A sample is "braking" when its mean speed along x over the horizon is below
`braking_ratio` times its mean speed over the history (Deo & Trivedi's rule). Training minimises the
NLL under the true maneuver pair plus the two cross-entropies; evaluation uses the mixture over all
six pairs weighted by P(lat) P(lon).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn

from predictor.constants import DT, HORIZON, MANEUVERS, STEP
from predictor.distributions import BivariateNormal, BivariateNormalMixture, modes_last
from predictor.models.encoder import Decoder, EncoderConfig, SceneEncoder
from predictor.models.inputs import Batch, InputStats

LON_MANEUVERS = ("normal", "braking")


@dataclass(frozen=True)
class CSConfig:
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    decoder: int = 128  # decoder LSTM size
    horizon: int = HORIZON  # K future steps
    braking_ratio: float = 0.8  # mean future speed / mean past speed below this: braking
    stats: InputStats = field(default_factory=InputStats)

    @classmethod
    def paper(cls) -> CSConfig:
        return cls()

    @classmethod
    def tiny(cls) -> CSConfig:
        return cls(encoder=EncoderConfig.tiny(), decoder=8)


class CSLSTM(nn.Module):
    """Baseline; `forward(batch, lat, lon)` -> positions (m), batch shape (B, K), for maneuvers (B,) each."""

    name = "cs-lstm"
    Config = CSConfig

    def __init__(self, cfg: CSConfig):
        super().__init__()
        self.cfg = cfg
        st = cfg.stats
        self.encoder = SceneEncoder(2, cfg.encoder, st.hist_mean, st.hist_std, st.nbrs_mean, st.nbrs_std, share=True)
        C = cfg.encoder.out_features
        self.lat_head = nn.Linear(C, len(MANEUVERS))
        self.lon_head = nn.Linear(C, len(LON_MANEUVERS))
        self.decoder = Decoder(C + len(MANEUVERS) + len(LON_MANEUVERS), cfg.decoder, cfg.horizon, 5)
        self.register_buffer("fut_mean", torch.tensor(st.fut_mean, dtype=torch.float32), persistent=False)  # (K, 2)
        self.register_buffer("fut_std", torch.tensor(st.fut_std, dtype=torch.float32), persistent=False)  # (K, 2)

    def encode(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """-> scene encoding (B, C), lateral logits (B, 3), longitudinal logits (B, 2)."""
        enc = self.encoder(batch.hist, batch.nbrs, batch.nbrs_mask)
        return enc, self.lat_head(enc), self.lon_head(enc)

    def decode(self, enc: torch.Tensor, lat: torch.Tensor, lon: torch.Tensor) -> BivariateNormal:
        """enc (B, C), lat (B,), lon (B,) long -> positions (m), batch shape (B, K)."""
        onehots = [nn.functional.one_hot(lat, len(MANEUVERS)), nn.functional.one_hot(lon, len(LON_MANEUVERS))]
        d = BivariateNormal.from_raw(self.decoder(torch.cat([enc, *onehots], dim=-1).to(enc.dtype)))
        return BivariateNormal(d.loc * self.fut_std + self.fut_mean, d.scale * self.fut_std, d.rho)

    def forward(self, batch: Batch, lat: torch.Tensor, lon: torch.Tensor) -> BivariateNormal:
        return self.decode(self.encode(batch)[0], lat, lon)

    def lon_label(self, batch: Batch) -> torch.Tensor:
        """(B,) long: 1 (braking) where mean future speed < braking_ratio * mean past speed (along x)."""
        v_past = (batch.hist[:, -1, 0] - batch.hist[:, 0, 0]) / ((batch.hist.shape[1] - 1) * STEP)
        v_fut = batch.fut[:, -1, 0] / (batch.fut.shape[1] * DT)
        return (v_fut < self.cfg.braking_ratio * v_past).long()

    def loss(self, batch: Batch) -> torch.Tensor:
        """Position NLL per step under the true maneuver pair (with log 2 pi) + both cross-entropies."""
        enc, lat_logits, lon_logits = self.encode(batch)
        lon = self.lon_label(batch)
        nll = -self.decode(enc, batch.label, lon).log_prob(batch.fut).mean()
        ce = nn.functional.cross_entropy(lat_logits, batch.label) + nn.functional.cross_entropy(lon_logits, lon)
        return nll + ce

    def position_mixture(self, batch: Batch) -> BivariateNormalMixture:
        """Positions (m) as a mixture over the 6 maneuver pairs (lat-major), batch shape (B, K)."""
        enc, lat_logits, lon_logits = self.encode(batch)
        B, L, N = len(batch), len(MANEUVERS), len(LON_MANEUVERS)
        lat = torch.arange(L, device=enc.device).repeat_interleave(N)  # (6,) 0 0 1 1 2 2
        lon = torch.arange(N, device=enc.device).repeat(L)  # (6,) 0 1 0 1 0 1
        pos = self.decode(enc.repeat(L * N, 1), lat.repeat_interleave(B), lon.repeat_interleave(B))  # (6 B, K)
        weights = torch.softmax(lat_logits.double(), -1)[:, lat] * torch.softmax(lon_logits.double(), -1)[:, lon]
        weights = weights.to(enc.dtype).unsqueeze(1).expand(B, self.cfg.horizon, L * N)  # (B, K, 6)
        return BivariateNormalMixture(weights, modes_last(pos, L * N))
