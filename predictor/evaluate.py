r"""Evaluation: the paper's Table I (RMSE, ADE, FDE, NLL) and calibration of the position mixtures.

Both models give, per sample and future step k (t + 0.4 k s), a mixture of bivariate normals over
the position (m, road frame, relative to the position at t). Definitions, over N samples and K steps,
with \hat y the mean of the most probable mode (A-LSTM: argmax of LC-LSTM's P(m | X); CS-LSTM: the
pair argmax P(lat), argmax P(lon)) and d_nk = ||\hat y_nk - y_nk|| in m:

- RMSE = mean_k sqrt(mean_n d_nk^2);  ADE = mean_nk d_nk;  FDE = mean_n d_nK;
- NLL = mean_nk -log p_nk(y_nk), p the whole mixture at step k, a density in m^-2 (log 2 pi included,
  so a standard 2-D normal at its mean scores log 2 pi = 1.838);
- calibration: share of y_nk inside the 1-sigma / 2-sigma ellipse of the most probable mode
  (Mahalanobis distance <= 1 / <= 2); a calibrated 2-D normal gives 1 - e^{-1/2} = 39.3% and
  1 - e^{-2} = 86.5%.

LC-LSTM alone (`maneuver_scores`): the confusion table of the labels against the most probable
maneuver argmax P(m | X), its accuracy (share of samples on the diagonal) and balanced accuracy (the
mean over the labels present of the share of their samples recognised, which equals the accuracy on
a balanced set).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
import torch

from predictor.constants import DT, MANEUVERS
from predictor.distributions import BivariateNormalMixture
from predictor.models.inputs import Batch

CALIBRATED = (1 - math.exp(-0.5), 1 - math.exp(-2.0))  # inside the 1-sigma, 2-sigma ellipse


@dataclass
class Metrics:
    rmse: float  # m
    ade: float  # m
    fde: float  # m
    nll: float  # nats, of a density in m^-2
    inside_1sigma: list[float]  # (K,) share per step
    inside_2sigma: list[float]  # (K,)
    nll_per_step: list[float]  # (K,)

    def table(self) -> dict:
        """The four Table I numbers."""
        return {k: v for k, v in asdict(self).items() if k in ("rmse", "ade", "fde", "nll")}


@torch.no_grad()
def evaluate(mixture_of: Callable[[Batch], BivariateNormalMixture], data: Batch, batch_size: int = 1024,
             device="cpu") -> Metrics:
    """Metrics of a model given as `mixture_of(batch) -> position mixture, batch shape (B, K)`."""
    assert data.has_targets
    dist, nll, maha = [], [], []
    for s in range(0, len(data), batch_size):
        part = data[s:s + batch_size].to(device)
        mix = mixture_of(part)
        best = mix.most_probable()  # (B, K)
        dist.append((best.loc - part.fut).norm(dim=-1).cpu())  # (B, K) m
        nll.append(-mix.log_prob(part.fut).double().cpu())  # (B, K)
        maha.append(best.mahalanobis_sq(part.fut).cpu())  # (B, K)
    d, nll, m2 = (torch.cat(x).double().numpy() for x in (dist, nll, maha))
    return Metrics(rmse=float(np.sqrt((d ** 2).mean(0)).mean()), ade=float(d.mean()), fde=float(d[:, -1].mean()),
                   nll=float(nll.mean()), inside_1sigma=(m2 <= 1).mean(0).tolist(),
                   inside_2sigma=(m2 <= 4).mean(0).tolist(), nll_per_step=nll.mean(0).tolist())


@dataclass
class ManeuverScores:
    confusion: list[list[int]]  # (3, 3) sample counts [label][most probable maneuver], keep / left / right

    @property
    def accuracy(self) -> float:
        c = np.asarray(self.confusion)
        return float(np.trace(c) / c.sum())

    @property
    def balanced_accuracy(self) -> float:
        c = np.asarray(self.confusion)
        present = c.sum(1) > 0
        return float((np.diag(c)[present] / c.sum(1)[present]).mean())

    def table(self) -> dict:
        return {"accuracy": self.accuracy, "balanced_accuracy": self.balanced_accuracy, "confusion": self.confusion}


@torch.no_grad()
def maneuver_scores(probs_of: Callable[[Batch], torch.Tensor], data: Batch, batch_size: int = 1024,
                    device="cpu") -> ManeuverScores:
    """Confusion of the labels against argmax `probs_of(batch)` ((B, 3) P(m | X))."""
    assert data.has_targets
    M = len(MANEUVERS)
    counts = torch.zeros(M * M, dtype=torch.long)
    for s in range(0, len(data), batch_size):
        part = data[s:s + batch_size].to(device)
        counts += torch.bincount((part.label * M + probs_of(part).argmax(-1)).cpu(), minlength=M * M)
    return ManeuverScores(counts.reshape(M, M).tolist())


def format_maneuvers(m: ManeuverScores) -> str:
    """LC-LSTM's confusion table and accuracies as text."""
    width = max(map(len, MANEUVERS)) + 2
    lines = [f"LC-LSTM maneuvers: accuracy {100 * m.accuracy:.1f}%, balanced accuracy "
             f"{100 * m.balanced_accuracy:.1f}% (rows: label, columns: most probable maneuver)",
             f"{'':{width}}" + "".join(f"{name:>{width}}" for name in MANEUVERS)]
    lines += [f"{name:{width}}" + "".join(f"{n:>{width}}" for n in row) for name, row in zip(MANEUVERS, m.confusion)]
    return "\n".join(lines)


def format_table(a: Metrics, cs: Metrics, n: int) -> str:
    """Table I (CS-LSTM, A-LSTM, relative difference) and the calibration table as text."""
    dif = lambda x, y: 100 * (x - y) / x
    lines = [f"Table I: prediction results on {n} test samples, 2-s horizon",
             f"{'':10}{'CS-LSTM':>10}{'A-LSTM':>10}{'Dif(%)':>10}"]
    for key, label in (("rmse", "RMSE (m)"), ("ade", "ADE (m)"), ("fde", "FDE (m)")):
        x, y = getattr(cs, key), getattr(a, key)
        lines.append(f"{label:10}{x:10.3f}{y:10.3f}{dif(x, y):10.2f}")
    lines.append(f"{'NLL':10}{cs.nll:10.3f}{a.nll:10.3f}{'/':>10}")
    lines.append("NLL: mean over samples and steps of -log p(y), p the position mixture's density in m^-2, "
                 "log(2 pi) = 1.838 included")
    lines.append("")
    lines.append("Calibration: share of true positions inside the most probable mode's n-sigma ellipse "
                 f"(calibrated: {100 * CALIBRATED[0]:.1f}% / {100 * CALIBRATED[1]:.1f}%)")
    lines.append(f"{'t (s)':8}{'CS 1sig':>9}{'CS 2sig':>9}{'A 1sig':>9}{'A 2sig':>9}")
    for k in range(len(a.inside_1sigma)):
        lines.append(f"{DT * (k + 1):<8.1f}" + "".join(f"{100 * v:8.1f}%" for v in (
            cs.inside_1sigma[k], cs.inside_2sigma[k], a.inside_1sigma[k], a.inside_2sigma[k])))
    return "\n".join(lines)
