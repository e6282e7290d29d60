"""Table I metrics and calibration on a hand-made mixture with known errors."""
import math

import pytest
import torch
from test_predictor_synthetic import make_samples

from predictor.distributions import BivariateNormal, BivariateNormalMixture
from predictor.evaluate import evaluate, format_maneuvers, format_table, maneuver_scores
from predictor.models.inputs import Batch

N, K = 4, 5


def test_metrics_by_hand():
    data = Batch.from_arrays(make_samples(N))
    # mode 0 (weight 0.9) is off by 3-4-5 m at the last step only and by 1 m along x before; mode 1 far away
    off = torch.zeros(N, K, 2)
    off[:, :-1, 0] = 1.0
    off[:, -1] = torch.tensor([3.0, 4.0])

    def mixture_of(batch):
        loc = torch.stack([batch.fut + off[:len(batch)], batch.fut + 100.0], dim=2)  # (B, K, 2, 2)
        comps = BivariateNormal(loc, torch.ones_like(loc), torch.zeros(len(batch), K, 2))
        return BivariateNormalMixture(torch.tensor([0.9, 0.1]).expand(len(batch), K, 2), comps)

    m = evaluate(mixture_of, data, batch_size=3)
    assert m.ade == pytest.approx((4 * 1 + 5) / 5) and m.fde == pytest.approx(5.0)
    assert m.rmse == pytest.approx((4 * 1 + 5) / 5)  # every sample has the same errors
    nll = lambda d2: -math.log(0.9) + math.log(2 * math.pi) + d2 / 2  # the far mode adds ~nothing
    assert m.nll == pytest.approx((4 * nll(1.0) + nll(25.0)) / 5, rel=1e-5)
    assert m.inside_1sigma == [1.0, 1.0, 1.0, 1.0, 0.0] and m.inside_2sigma == [1.0, 1.0, 1.0, 1.0, 0.0]
    text = format_table(m, m, N)
    assert "0.00" in text and "RMSE (m)" in text


def test_maneuver_scores_by_hand():
    data = Batch.from_arrays(make_samples(7))
    data.label = torch.tensor([0, 0, 0, 0, 1, 1, 2])
    data.lane_dev = torch.tensor([0, 0, 1, 2, 1, 0, 2.0])  # the stand-in model's answer: keep 2 of 4 right,
    probs_of = lambda batch: torch.nn.functional.one_hot(batch.lane_dev.long(), 3).double()  # left 1 of 2, right 1/1

    m = maneuver_scores(probs_of, data, batch_size=3)
    assert m.confusion == [[2, 1, 1], [1, 1, 0], [0, 0, 1]]
    assert m.accuracy == pytest.approx(4 / 7) and m.balanced_accuracy == pytest.approx((2 / 4 + 1 / 2 + 1) / 3)
    assert m.table()["confusion"] == m.confusion
    text = format_maneuvers(m)
    assert "accuracy 57.1%" in text and "balanced accuracy 66.7%" in text and "keep" in text.splitlines()[2]


def test_balanced_accuracy_skips_labels_without_samples():
    from predictor.evaluate import ManeuverScores

    m = ManeuverScores([[3, 1, 0], [0, 0, 0], [0, 2, 2]])
    assert m.accuracy == pytest.approx(5 / 8) and m.balanced_accuracy == pytest.approx((3 / 4 + 2 / 4) / 2)
