"""Forecast scores against hand-computed values on tiny sets; the cluster bootstrap; the input errors."""
import functools
import json
import math
import re

import numpy as np
import pytest

from scenarios.scores import (
    FIXED_EDGES,
    THRESHOLDS,
    alarm_rates,
    auroc,
    bootstrap,
    brier,
    ece,
    equal_count_edges,
    format_summary,
    log_loss,
    reliability,
    summary,
)
from warpfrs.errors import InputError

# the classic example: negatives 0.1, 0.4; positives 0.35, 0.8
P = [0.1, 0.4, 0.35, 0.8]
Y = [0, 0, 1, 1]


def test_brier_and_log_loss_by_hand():
    # (0.1 - 0)^2 + (0.4 - 0)^2 + (0.35 - 1)^2 + (0.8 - 1)^2 = 0.01 + 0.16 + 0.4225 + 0.04 = 0.6325, / 4
    assert brier(P, Y) == pytest.approx(0.158125)
    # -(ln 0.9 + ln 0.6 + ln 0.35 + ln 0.8) / 4 = (0.1053605 + 0.5108256 + 1.0498221 + 0.2231436) / 4
    assert log_loss(P, Y) == pytest.approx(0.4722880, abs=1e-7)
    # clipped to [eps, 1 - eps]: p = 0 with y = 1 costs -ln(1e-6) = 13.8155, p = 1 with y = 1 costs -ln(1 - 1e-6)
    assert log_loss([0.0, 1.0], [1, 1]) == pytest.approx((math.log(1e6) - math.log1p(-1e-6)) / 2)
    assert log_loss([0.0], [1], eps=0.01) == pytest.approx(-math.log(0.01))
    assert brier([0.0, 1.0], [0, 1]) == 0.0


def test_auroc_classic_example():
    # pairs (positive, negative): (0.35, 0.1) win, (0.35, 0.4) loss, (0.8, 0.1) win, (0.8, 0.4) win -> 3 / 4;
    # by ranks: 0.1, 0.35, 0.4, 0.8 rank 1, 2, 3, 4; R_1 = 2 + 4 = 6, U = 6 - 2 * 3 / 2 = 3, A = 3 / (2 * 2)
    assert auroc(P, Y) == 0.75
    assert auroc(P, 1 - np.array(Y)) == 0.25  # swapping the classes gives 1 - A
    assert auroc([0.1, 0.2, 0.3], [0, 1, 1]) == 1.0


def test_auroc_ties():
    # 0.3, 0.3, 0.3, 0.6 with y = 0, 1, 1, 0: the three 0.3 share rank 2, 0.6 has rank 4; R_1 = 2 + 2 = 4,
    # U = 4 - 3 = 1, A = 1 / 4 (each positive ties the negative 0.3 for 1/2 and loses to 0.6)
    assert auroc([0.3, 0.3, 0.3, 0.6], [0, 1, 1, 0]) == 0.25
    assert auroc([0.2] * 4, [0, 1, 0, 1]) == 0.5  # all tied


def test_auroc_matches_pair_counting(rng):
    p = rng.integers(0, 8, 150) / 8  # many ties
    y = (rng.random(150) < p).astype(int)
    pos, neg = p[y == 1], p[y == 0]
    pairs = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    assert auroc(p, y) == pytest.approx(pairs / (len(pos) * len(neg)), rel=1e-12)


def test_auroc_undefined_without_both_classes():
    assert auroc([0.9, 0.1], [1, 1]) is None
    assert auroc([0.9, 0.1], [0, 0]) is None


def test_reliability_and_ece_on_the_fixed_bins():
    # bins [0, .02) [.02, .1) [.1, .2) [.2, .4) [.4, .7) [.7, 1]: 0.1 -> [.1, .2), 0.35 -> [.2, .4), 0.4 -> [.4, .7),
    # 0.8 -> [.7, 1]; the first two bins are empty
    table = reliability(P, Y, FIXED_EDGES)
    assert [(b["low"], b["high"]) for b in table] == list(zip(FIXED_EDGES[:-1], FIXED_EDGES[1:]))
    assert [b["count"] for b in table] == [0, 0, 1, 1, 1, 1]
    assert [b["mean_p"] for b in table] == [None, None, 0.1, 0.35, 0.4, 0.8]
    assert [b["observed"] for b in table] == [None, None, 0.0, 1.0, 0.0, 1.0]
    # one forecast per bin: (|0.1 - 0| + |0.35 - 1| + |0.4 - 0| + |0.8 - 1|) / 4 = 1.35 / 4
    assert ece(P, Y, FIXED_EDGES) == pytest.approx(0.3375)


def test_reliability_and_ece_on_given_edges():
    # edges (0, 0.3, 1): bin 0 holds 0.1 (y = 0); bin 1 holds 0.4, 0.35, 0.8: mean 1.55 / 3, observed 2 / 3
    # ECE = 1/4 * |0.1 - 0| + 3/4 * |0.516667 - 0.666667| = 0.025 + 0.1125
    assert ece(P, Y, (0, 0.3, 1)) == pytest.approx(0.1375)
    table = reliability(P, Y, (0, 0.3, 1))
    assert [b["count"] for b in table] == [1, 3]
    assert [b["mean_p"] for b in table] == pytest.approx([0.1, 1.55 / 3])
    assert [b["observed"] for b in table] == pytest.approx([0.0, 2 / 3])
    # bins are half-open [e_k, e_k+1) except the last, closed at 1: 0 -> bin 0; 0.5 and 1 -> bin 1
    assert [b["count"] for b in reliability([0.0, 0.5, 1.0], [0, 1, 1], (0, 0.5, 1))] == [1, 2]
    # perfectly calibrated within each bin: 0.25 x 4 with one positive, 0.75 x 4 with three
    assert ece([0.25] * 4 + [0.75] * 4, [1, 0, 0, 0, 1, 1, 1, 0], (0, 0.5, 1)) == pytest.approx(0.0)


def test_equal_count_edges():
    # 0.1 .. 0.8 in 4 bins: splits at sorted positions 2, 4, 6, midway between 0.2|0.3, 0.4|0.5, 0.6|0.7
    p = np.array([0.5, 0.1, 0.8, 0.3, 0.2, 0.7, 0.4, 0.6])
    edges = equal_count_edges(p, 4)
    assert edges == pytest.approx((0, 0.25, 0.45, 0.65, 1))
    assert [b["count"] for b in reliability(p, np.zeros(8), edges)] == [2, 2, 2, 2]
    # N = 10 in 3 bins: targets 3.33 and 6.67 go to positions 3 and 7: counts 3, 4, 3
    p10 = np.arange(10) / 10
    assert equal_count_edges(p10, 3) == pytest.approx((0, 0.25, 0.65, 1))
    # ties: four 0.1 then 0.5, 0.9 in 3 bins: targets 2 and 4 both go to the split after the 0.1s (position 4; the
    # one between 0.5 | 0.9 is position 5), so edges (0, 0.3, 1) hold 4 and 2
    assert equal_count_edges([0.1, 0.1, 0.5, 0.1, 0.9, 0.1], 3) == pytest.approx((0, 0.3, 1))
    # more bins than distinct values: one bin per value; a single value: one bin
    assert equal_count_edges([0.1, 0.2, 0.3], 10) == pytest.approx((0, 0.15, 0.25, 1))
    assert equal_count_edges([0.2] * 5, 10) == (0.0, 1.0)
    assert equal_count_edges(p, 1) == (0.0, 1.0)


def test_alarm_rates_use_greater_or_equal():
    # positives 0.35, 0.8; negatives 0.1, 0.4
    # t = 0: everything alarms; t = 0.35: positives 2/2 (0.35 >= 0.35), negatives 1/2 (0.4);
    # t = 0.4: positives 1/2 (0.8), negatives 1/2 (0.4 >= 0.4); t = 0.9: nothing
    rates = alarm_rates(P, Y, (0.0, 0.35, 0.4, 0.9))
    assert [(r["threshold"], r["true_alarm_rate"], r["false_alarm_rate"]) for r in rates] == [
        (0.0, 1.0, 1.0), (0.35, 1.0, 0.5), (0.4, 0.5, 0.5), (0.9, 0.0, 0.0)]
    assert [r["threshold"] for r in alarm_rates(P, Y)] == list(THRESHOLDS)
    # no negatives: the false-alarm rate is undefined
    assert alarm_rates([0.5, 0.1], [1, 1], (0.5,)) == [
        {"threshold": 0.5, "true_alarm_rate": 0.5, "false_alarm_rate": None}]


def _clustered(rng, n_groups=12, size=5):
    groups = np.repeat(np.arange(n_groups), size)
    p = np.round(rng.random(n_groups * size) * 20) / 20  # ties for AUROC and bin edges
    y = (rng.random(n_groups * size) < p).astype(int)
    return p, y, groups


def test_bootstrap_is_seeded(rng):
    p, y, groups = _clustered(rng)
    first = bootstrap(brier, p, y, groups, draws=300, seed=3)
    assert bootstrap(brier, p, y, groups, draws=300, seed=3) == first
    assert bootstrap(brier, p, y, groups, draws=300, seed=4)["low"] != first["low"]
    assert first["estimate"] == brier(p, y) and first["draws"] == first["defined"] == 300 and first["level"] == 0.95


@pytest.mark.parametrize("statistic", [brier, log_loss, functools.partial(ece, edges=FIXED_EDGES),
                                       functools.partial(ece, edges=(0, 0.3, 0.5, 1)), auroc])
def test_bootstrap_from_sums_equals_resampling_copies(rng, statistic):
    # the lambda hides the statistic, so the interval comes from explicitly resampled copies with the same draws
    p, y, groups = _clustered(rng)
    fast = bootstrap(statistic, p, y, groups, draws=200, seed=1)
    slow = bootstrap(lambda a, b: statistic(a, b), p, y, groups, draws=200, seed=1)
    assert fast["low"] == pytest.approx(slow["low"], rel=1e-12)
    assert fast["high"] == pytest.approx(slow["high"], rel=1e-12)
    assert fast["defined"] == slow["defined"] and fast["low"] < fast["high"]


def test_bootstrap_without_groups_resamples_samples(rng):
    p, y, _ = _clustered(rng)
    assert bootstrap(auroc, p, y, None, draws=200) == bootstrap(auroc, p, y, np.arange(len(p)), draws=200)
    # cluster ids are labels: any relabelling that keeps their order gives the same draws
    _, _, groups = _clustered(rng)
    assert bootstrap(brier, p, y, groups, draws=200) == bootstrap(brier, p, y, 7 * groups + 100, draws=200)


def test_bootstrap_interval_holds_the_estimate_at_any_draw_count(rng):
    p = rng.random(400) * 0.5
    y = (rng.random(400) < p).astype(int)
    groups = rng.integers(0, 40, 400)
    few, many = (bootstrap(brier, p, y, groups, draws=d, seed=2) for d in (200, 2000))
    for b in (few, many):
        assert b["low"] < brier(p, y) < b["high"]
    # the width is a property of the data, not of the number of draws
    assert (few["high"] - few["low"]) / (many["high"] - many["low"]) == pytest.approx(1, abs=0.25)


def test_bootstrap_on_constant_outcome_groups():
    # group 0: five collisions forecast at 1; group 1: five non-collisions forecast at 0
    p, y, groups = [1.0] * 5 + [0.0] * 5, [1] * 5 + [0] * 5, [0] * 5 + [1] * 5
    b = bootstrap(brier, p, y, groups, draws=500)
    assert (b["low"], b["high"], b["defined"]) == (0.0, 0.0, 500)  # every resample is forecast perfectly
    # picking 2 of 2 groups gives both with probability 1/2; the others lack a class and AUROC is undefined there
    a = bootstrap(auroc, p, y, groups, draws=500)
    assert (a["estimate"], a["low"], a["high"]) == (1.0, 1.0, 1.0) and 200 < a["defined"] < 300
    # never both classes: no interval
    none = bootstrap(auroc, [0.5, 0.5], [1, 1], [0, 1], draws=50)
    assert (none["estimate"], none["low"], none["high"], none["defined"]) == (None, None, None, 0)


def test_cluster_bootstrap_is_wider_than_sample_bootstrap():
    # 10 vehicles x 100 forecasts at 0.2; vehicles alternate collision rates 0.1 and 0.9 (Brier 0.1 and 0.58)
    # Brier = 0.04 + 0.6 * mean(y) = 0.34
    # by sample: per-forecast Brier 0.04 or 0.64, sd 0.3, sd of the mean 0.3 / sqrt(1000) = 0.0095, 95% width ~0.037
    # by vehicle: k of 10 picks have rate 0.9, k ~ Binomial(10, 1/2), Brier = 0.1 + 0.048 k, k in 2..8: width ~0.29
    groups = np.repeat(np.arange(10), 100)
    y = np.concatenate([(np.arange(100) < (10 if g % 2 == 0 else 90)) for g in range(10)]).astype(int)
    p = np.full(1000, 0.2)
    assert brier(p, y) == pytest.approx(0.34)
    by_sample = bootstrap(brier, p, y, None, draws=1000)
    by_group = bootstrap(brier, p, y, groups, draws=1000)
    assert by_sample["high"] - by_sample["low"] == pytest.approx(0.037, rel=0.15)
    assert by_group["high"] - by_group["low"] == pytest.approx(0.29, rel=0.15)
    for b in (by_sample, by_group):
        assert b["low"] < 0.34 < b["high"]


def _plain(value) -> bool:
    """True if value is built of dict / list / str / int / float / None only (no NumPy scalars, no NaN)."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    if isinstance(value, list):
        return all(map(_plain, value))
    return value is None or type(value) in (str, int, bool) or (type(value) is float and math.isfinite(value))


def test_summary_is_json_ready_and_split_by_strata(rng):
    p, y, groups = _clustered(rng)
    lane = np.where(groups % 3 == 0, "same", "adjacent")
    s = summary(p, y, groups, strata={"lane": lane}, draws=100)
    assert _plain(s)
    json.dumps(s, allow_nan=False)
    assert (s["n"], s["positives"]) == (60, int(y.sum()))
    assert s["brier"] == brier(p, y) and s["log_loss"] == log_loss(p, y) and s["auroc"] == auroc(p, y)
    assert s["ece_fixed"] == ece(p, y, FIXED_EDGES)
    assert s["ece_equal_count"] == ece(p, y, equal_count_edges(p, 10))
    assert s["reliability"] == reliability(p, y, FIXED_EDGES) and s["alarm_rates"] == alarm_rates(p, y, THRESHOLDS)
    assert s["intervals"]["unit"] == "group" and s["intervals"]["draws"] == 100
    b = bootstrap(auroc, p, y, groups, draws=100)
    assert s["intervals"]["auroc"] == {"low": b["low"], "high": b["high"], "defined": b["defined"]}
    same = lane == "same"
    assert set(s["strata"]["lane"]) == {"same", "adjacent"}
    assert s["strata"]["lane"]["same"] == summary(p[same], y[same], groups[same], draws=100)
    assert "strata" not in s["strata"]["lane"]["same"]
    assert summary(p, y, draws=10)["intervals"]["unit"] == "sample"


def test_summary_with_one_class_has_no_nan():
    s = summary([0.1, 0.3, 0.0], [0, 0, 0], groups=[1, 1, 2], draws=20)
    json.dumps(s, allow_nan=False)
    assert s["auroc"] is None and s["intervals"]["auroc"] == {"low": None, "high": None, "defined": 0}
    assert all(r["true_alarm_rate"] is None for r in s["alarm_rates"])


def test_format_summary_compares_approaches():
    text = format_summary({"zero": summary(P, Y, draws=50), "measured": summary([0.0, 0.1, 0.5, 0.9], Y, draws=50)})
    lines = {line.split("  ")[0]: line for line in text.splitlines()}
    assert text.splitlines()[0].split() == ["zero", "measured"]
    assert "0.1581 [" in lines["Brier"] and "0.0675 [" in lines["Brier"]  # (0.01 + 0.25 + 0.01) / 4
    assert "0.7500" in lines["AUROC"] and "1.0000" in lines["AUROC"]
    # at 0.2 the classic example alarms on both collisions and on 0.4 of the two non-collisions
    assert lines["caught collisions, P >= 0.2"].split()[-2:] == ["1.000", "1.000"]
    assert lines["alarms on non-collisions, P >= 0.2"].split()[-2:] == ["0.500", "0.000"]
    assert "0.100 / 0.000 (n=1)" in lines["P in [0.1, 0.2) mean P / observed"]
    empty_then_one = lines["P in [0, 0.02) mean P / observed"]  # zero: no forecast there; measured: p = 0, y = 0
    assert "- (n=0)" in empty_then_one and empty_then_one.endswith("0.000 / 0.000 (n=1)")
    assert "0.800 / 1.000 (n=1)" in lines["P in [0.7, 1] mean P / observed"]


@pytest.mark.parametrize("call, name", [
    (lambda: brier([0.1, 0.2], [0]), "p, y"),
    (lambda: brier([], []), "p"),
    (lambda: brier([1.2], [1]), "p"),
    (lambda: brier([-0.1], [0]), "p"),
    (lambda: brier([np.nan], [0]), "p"),
    (lambda: brier(["high"], [0]), "p"),
    (lambda: brier([[0.1, 0.2]], [[0, 1]]), "p"),
    (lambda: brier([0.5], [2]), "y"),
    (lambda: auroc([0.5, 0.5], [0.5, 1]), "y"),
    (lambda: log_loss(P, Y, eps=0), "eps"),
    (lambda: ece(P, Y, (0.1, 1)), "edges"),
    (lambda: ece(P, Y, (0, 0.8)), "edges"),
    (lambda: ece(P, Y, (0, 0.5, 0.5, 1)), "edges"),
    (lambda: reliability(P, Y, (0, 0.6, 0.4, 1)), "edges"),
    (lambda: reliability(P, Y, (0, np.nan, 1)), "edges"),
    (lambda: equal_count_edges(P, 0), "bins"),
    (lambda: equal_count_edges([], 3), "p"),
    (lambda: alarm_rates(P, Y, (1.5,)), "thresholds"),
    (lambda: bootstrap(brier, P, Y, draws=0), "draws"),
    (lambda: bootstrap(brier, P, Y, draws=2.5), "draws"),
    (lambda: bootstrap(brier, P, Y, level=1.0), "level"),
    (lambda: bootstrap(brier, P, Y, groups=[0, 1]), "groups"),
    (lambda: bootstrap(brier, [0.1, 2.0], [0, 1], groups=[0, 1]), "p"),
    (lambda: summary(P, Y, draws=0), "draws"),
    (lambda: summary(P, Y, strata={"lane": ["same"] * 3}), "strata['lane']"),
    (lambda: summary(P, Y, strata=["same"] * 4), "strata"),
    (lambda: format_summary({}), "summaries"),
])
def test_input_errors_name_the_argument(call, name):
    with pytest.raises(InputError, match="^" + re.escape(name) + r"\W"):
        call()


def test_equal_count_edges_never_repeat_the_ends():
    """Forecasts a rounding step away from 0 and 1 put their midpoints onto 0 or 1 in float64:
    those splits are dropped, the edges still strictly increase."""
    p = np.r_[np.zeros(5), np.full(5, 1e-17), np.linspace(0.2, 0.8, 10), np.full(5, np.nextafter(1.0, 0)), np.ones(5)]
    edges = equal_count_edges(p, bins=6)
    assert edges[0] == 0.0 and edges[-1] == 1.0 and np.all(np.diff(edges) > 0)
