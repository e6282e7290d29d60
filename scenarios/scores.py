"""Scores of collision-probability forecasts against observed outcomes.

Forecasts p_i in [0, 1] (P_col), outcomes y_i in {0, 1} (1 = collision), i = 1..N; N_1 positives, N_0 negatives.

- Brier score: B = (1/N) sum_i (p_i - y_i)^2.
- Log loss: L = -(1/N) sum_i [y_i ln q_i + (1 - y_i) ln(1 - q_i)], q_i = clip(p_i, eps, 1 - eps).
- AUROC (Mann-Whitney): A = (R_1 - N_1 (N_1 + 1) / 2) / (N_1 N_0), R_1 the sum of the positives' ranks among all
  forecasts, ties given their average rank; A = P(p_pos > p_neg) + P(p_pos = p_neg) / 2. None when N_1 or N_0 is 0.
- Reliability over bins [e_k, e_{k+1}) (the last one closed at 1): count n_k, mean forecast pbar_k, observed
  frequency ybar_k.
- Expected calibration error: ECE = sum_k (n_k / N) |pbar_k - ybar_k| = (1/N) sum_k |sum_{i in bin k} (p_i - y_i)|.
- Alarm at threshold t: p_i >= t. True-alarm rate = #{y = 1, p >= t} / N_1, false-alarm rate = #{y = 0, p >= t} / N_0.
- Cluster bootstrap: each draw picks G of the G groups with replacement and recomputes the statistic on their
  forecasts (a group picked m times counts m times); the percentile interval is the (1 - level)/2 and (1 + level)/2
  quantiles of the draws. For the statistics of this module a draw is a multiplicity vector c (G,) and the statistic
  comes from per-group sums S (G, k) as c @ S (AUROC: from sample weights c[group]), without copying forecasts.

Undefined values are None, so every result goes to JSON as it is.
"""
import functools

import numpy as np

from scenarios.alarm import THRESHOLD, alarms
from warpfrs.errors import InputError

FIXED_EDGES = (0.0, 0.02, 0.1, 0.2, 0.4, 0.7, 1.0)
THRESHOLDS = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)
_BLOCK_ENTRIES = 1 << 18  # matrix entries per block of bootstrap draws (a block stays in cache)


def _array(name: str, values) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected numbers") from None
    if a.ndim != 1:
        raise InputError(f"{name}: expected a 1-D array, got shape {a.shape}")
    return a


def _probabilities(p) -> np.ndarray:
    p = _array("p", p)
    if len(p) == 0:
        raise InputError("p: no forecasts (N = 0)")
    if not np.all((p >= 0) & (p <= 1)):
        raise InputError("p: forecasts must lie in [0, 1] (NaN is not allowed)")
    return p


def _forecasts(p, y) -> tuple:
    """(p, y) as float arrays (N,), N >= 1, p in [0, 1], y in {0, 1}."""
    p, y = _array("p", p), _array("y", y)
    if len(p) != len(y):
        raise InputError(f"p, y: lengths differ ({len(p)} vs {len(y)})")
    p = _probabilities(p)
    if not np.all((y == 0) | (y == 1)):
        raise InputError("y: outcomes must be 0 or 1")
    return p, y


def _edges(edges) -> np.ndarray:
    e = _array("edges", edges)
    if len(e) < 2 or e[0] != 0 or e[-1] != 1 or not np.all(np.diff(e) > 0):
        raise InputError(f"edges: expected strictly increasing values from 0 to 1, got {e.tolist()}")
    return e


def _count(name: str, value, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise InputError(f"{name}: expected an integer >= {least}, got {value!r}")
    return int(value)


def _num(x):
    """A Python float, or None for None / NaN / inf."""
    return None if x is None or not np.isfinite(x) else float(x)


def _bin_index(p: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Bin k of each forecast, e_k <= p < e_{k+1}, p = 1 in the last bin. (N,) ints in 0..len(e) - 2."""
    return np.minimum(np.searchsorted(e, p, side="right") - 1, len(e) - 2)


def _losses(p: np.ndarray, y: np.ndarray, eps: float) -> np.ndarray:
    if not 0 < eps < 0.5:
        raise InputError(f"eps: expected 0 < eps < 0.5, got {eps!r}")
    q = np.clip(p, eps, 1 - eps)
    return -(y * np.log(q) + (1 - y) * np.log1p(-q))


def brier(p, y) -> float:
    """Mean squared error (p - y)^2 of forecasts p (N,) against outcomes y (N,)."""
    p, y = _forecasts(p, y)
    return float(np.mean((p - y) ** 2))


def log_loss(p, y, eps: float = 1e-6) -> float:
    """Mean negative log-likelihood of outcomes y (N,) under forecasts p (N,), p clipped to [eps, 1 - eps]."""
    p, y = _forecasts(p, y)
    return float(np.mean(_losses(p, y, eps)))


def _average_ranks(x: np.ndarray) -> np.ndarray:
    """1-based ranks of x (N,), tied values sharing the mean of their ranks."""
    order = np.argsort(x, kind="stable")
    xs = x[order]
    starts = np.flatnonzero(np.r_[True, xs[1:] != xs[:-1]])
    ends = np.r_[starts[1:], len(x)]
    ranks = np.empty(len(x))
    ranks[order] = np.repeat((starts + 1 + ends) / 2, ends - starts)
    return ranks


def auroc(p, y):
    """Area under the ROC curve of forecasts p (N,) for outcomes y (N,), ties counting 1/2; None if a class is empty."""
    p, y = _forecasts(p, y)
    n1 = int(y.sum())
    n0 = len(y) - n1
    if n1 == 0 or n0 == 0:
        return None
    u = _average_ranks(p)[y == 1].sum() - n1 * (n1 + 1) / 2
    return float(u / (n1 * n0))


def reliability(p, y, edges) -> list:
    """Reliability table of forecasts p (N,) and outcomes y (N,) over bins [e_k, e_{k+1}) (the last closed at 1).

    One dict per bin: low, high, count, mean_p, observed (mean_p and observed None for an empty bin).
    """
    p, y = _forecasts(p, y)
    e = _edges(edges)
    k = _bin_index(p, e)
    counts = np.bincount(k, minlength=len(e) - 1)
    sum_p = np.bincount(k, p, minlength=len(e) - 1)
    sum_y = np.bincount(k, y, minlength=len(e) - 1)
    return [{"low": float(e[b]), "high": float(e[b + 1]), "count": int(counts[b]),
             "mean_p": float(sum_p[b] / counts[b]) if counts[b] else None,
             "observed": float(sum_y[b] / counts[b]) if counts[b] else None} for b in range(len(e) - 1)]


def equal_count_edges(p, bins: int = 10) -> tuple:
    """Bin edges (0, ..., 1) splitting forecasts p (N,) into `bins` bins of equal counts, as nearly as ties allow.

    A split falls between two consecutive distinct sorted forecasts (at their midpoint), at the split point nearest
    to each target position k N / bins; targets sharing a split point merge, so ties can leave fewer bins.
    """
    s = np.sort(_probabilities(p))
    bins = _count("bins", bins, 1)
    cuts = np.flatnonzero(s[1:] > s[:-1]) + 1  # positions where a new distinct value starts
    if len(cuts) == 0:
        return (0.0, 1.0)
    targets = np.arange(1, bins) * len(s) / bins
    right = np.minimum(np.searchsorted(cuts, targets), len(cuts) - 1)
    left = np.maximum(right - 1, 0)
    nearest = np.where(np.abs(cuts[left] - targets) <= np.abs(cuts[right] - targets), cuts[left], cuts[right])
    chosen = np.unique(nearest)
    inner = np.unique((s[chosen - 1] + s[chosen]) / 2)
    return (0.0, *inner[(inner > 0.0) & (inner < 1.0)].tolist(), 1.0)  # a midpoint may round onto 0 or 1


def ece(p, y, edges=FIXED_EDGES) -> float:
    """Expected calibration error of forecasts p (N,) against outcomes y (N,) over the bins given by edges."""
    p, y = _forecasts(p, y)
    e = _edges(edges)
    diffs = np.bincount(_bin_index(p, e), p - y, minlength=len(e) - 1)
    return float(np.abs(diffs).sum() / len(p))


def alarm_rates(p, y, thresholds=THRESHOLDS) -> list:
    """Per threshold t (an alarm is p >= t, ``scenarios.alarm``): dicts threshold, true_alarm_rate (share
    of y = 1 alarmed) and false_alarm_rate (share of y = 0 alarmed), a rate None when its class is missing.
    p, y: (N,)."""
    p, y = _forecasts(p, y)
    t = _array("thresholds", thresholds)
    if len(t) == 0 or not np.all((t >= 0) & (t <= 1)):
        raise InputError(f"thresholds: expected one or more values in [0, 1], got {t.tolist()}")
    alarmed = alarms(p[None, :], t[:, None])  # (T, N)
    pos = y == 1
    n1, n0 = int(pos.sum()), int((~pos).sum())
    caught, false = alarmed[:, pos].sum(1), alarmed[:, ~pos].sum(1)
    return [{"threshold": float(t[i]), "true_alarm_rate": float(caught[i] / n1) if n1 else None,
             "false_alarm_rate": float(false[i] / n0) if n0 else None} for i in range(len(t))]


# Resampled statistics: factory(p, y, group (N,), G, **keywords) -> function of multiplicities (b, G) -> values (b,),
# NaN where undefined.

def _mean_draws(values: np.ndarray, group: np.ndarray, n_groups: int):
    sums = np.bincount(group, values, minlength=n_groups)
    sizes = np.bincount(group, minlength=n_groups).astype(float)
    return lambda counts: (counts @ sums) / (counts @ sizes)


def _brier_draws(p, y, group, n_groups):
    return _mean_draws((p - y) ** 2, group, n_groups)


def _log_loss_draws(p, y, group, n_groups, eps=1e-6):
    return _mean_draws(_losses(p, y, eps), group, n_groups)


def _ece_draws(p, y, group, n_groups, edges=FIXED_EDGES):
    e = _edges(edges)
    n_bins = len(e) - 1
    diffs = np.bincount(group * n_bins + _bin_index(p, e), p - y, minlength=n_groups * n_bins)
    diffs = diffs.reshape(n_groups, n_bins)
    sizes = np.bincount(group, minlength=n_groups).astype(float)
    return lambda counts: np.abs(counts @ diffs).sum(1) / (counts @ sizes)


def _auroc_draws(p, y, group, n_groups):
    order = np.argsort(p, kind="stable")
    pos = y[order] == 1
    tie_block = np.cumsum(np.r_[0, p[order][1:] != p[order][:-1]])
    g_pos, g_neg = group[order][pos], group[order][~pos]
    # per positive, the negatives in lower tie blocks are [0, below), those tied with it [below, upto)
    below = np.searchsorted(tie_block[~pos], tie_block[pos], side="left")
    upto = np.searchsorted(tie_block[~pos], tie_block[pos], side="right")
    n_pos = np.bincount(group[y == 1], minlength=n_groups).astype(float)
    n_neg = np.bincount(group[y == 0], minlength=n_groups).astype(float)

    def values(counts):
        cum = np.zeros((len(counts), len(g_neg) + 1))
        np.cumsum(counts[:, g_neg], axis=1, out=cum[:, 1:])  # weight of the first j negatives
        wins = cum[:, below] + 0.5 * (cum[:, upto] - cum[:, below])
        with np.errstate(invalid="ignore", divide="ignore"):
            return (counts[:, g_pos] * wins).sum(1) / ((counts @ n_pos) * (counts @ n_neg))
    return values


_RESAMPLED = {brier: _brier_draws, log_loss: _log_loss_draws, ece: _ece_draws, auroc: _auroc_draws}


def _generic_draws(statistic, p, y, group):
    samples = np.arange(len(p))

    def values(counts):
        out = np.empty(len(counts))
        for row, c in enumerate(counts):
            take = np.repeat(samples, c.astype(int)[group])
            out[row] = np.nan if (v := statistic(p[take], y[take])) is None else v
        return out
    return values


def _draws_of(statistic, p, y, group, n_groups):
    """The resampled form of statistic: the module's own from sums (keywords via functools.partial), else generic."""
    func, keywords = statistic, {}
    if isinstance(statistic, functools.partial) and not statistic.args:
        func, keywords = statistic.func, statistic.keywords
    factory = _RESAMPLED.get(func)
    return factory(p, y, group, n_groups, **keywords) if factory else _generic_draws(statistic, p, y, group)


def _group_index(groups, n: int) -> tuple:
    """(group (N,) ints in 0..G-1, G); each sample its own group when groups is None."""
    if groups is None:
        return np.arange(n), n
    g = np.asarray(groups)
    if g.shape != (n,):
        raise InputError(f"groups: expected {n} cluster ids, got shape {g.shape}")
    _, group = np.unique(g, return_inverse=True)
    return group.reshape(n), int(group.max()) + 1


def _multiplicities(rng, n_groups: int, draws: int, block: int):
    """Blocks (b, G) of draws: how often each group is picked when picking G groups with replacement."""
    for start in range(0, draws, block):
        b = min(block, draws - start)
        picks = rng.integers(0, n_groups, size=(b, n_groups)) + n_groups * np.arange(b)[:, None]
        yield np.bincount(picks.ravel(), minlength=b * n_groups).reshape(b, n_groups).astype(float)


def bootstrap(statistic, p, y, groups=None, draws: int = 1000, seed: int = 0, level: float = 0.95) -> dict:
    """Percentile interval of statistic(p, y) from a bootstrap over clusters.

    statistic: a function (p, y) -> float or None, invariant to the order of samples; brier, log_loss, auroc, ece
    (and functools.partial of them with keywords, e.g. partial(ece, edges=...)) are evaluated from per-group sums,
    any other function on explicitly resampled copies (slower). p, y: (N,); groups: (N,) cluster ids (None: each
    sample its own cluster). Draws where the statistic is undefined are left out of the quantiles.
    Returns estimate, low, high (None if no draw is defined), level, draws, defined (the draws used).
    """
    p, y = _forecasts(p, y)
    draws = _count("draws", draws, 1)
    if not 0 < level < 1:
        raise InputError(f"level: expected 0 < level < 1, got {level!r}")
    group, n_groups = _group_index(groups, len(p))
    estimate = statistic(p, y)
    values_of = _draws_of(statistic, p, y, group, n_groups)
    rng = np.random.default_rng(seed)
    block = max(1, _BLOCK_ENTRIES // max(len(p), n_groups))
    values = np.concatenate([values_of(c) for c in _multiplicities(rng, n_groups, draws, block)])
    defined = values[np.isfinite(values)]
    low, high = np.quantile(defined, [(1 - level) / 2, (1 + level) / 2]) if len(defined) else (None, None)
    return {"estimate": _num(estimate), "low": _num(low), "high": _num(high), "level": float(level),
            "draws": draws, "defined": int(len(defined))}


_INTERVALS = {"brier": brier, "ece_fixed": functools.partial(ece, edges=FIXED_EDGES), "auroc": auroc}


def summary(p, y, groups=None, strata=None, draws: int = 1000, seed: int = 0) -> dict:
    """All scores of forecasts p (N,) against outcomes y (N,) as a JSON-ready dict (no NaN; None if undefined).

    Keys: n, positives, brier, log_loss, auroc, ece_fixed (FIXED_EDGES), ece_equal_count (10 equal-count bins, edges
    in equal_count_edges), reliability (fixed bins), alarm_rates (THRESHOLDS), intervals (95% bootstrap intervals of
    brier, ece_fixed and auroc over groups (N,) if given, else over samples), and with strata (dict name -> (N,)
    labels) strata: name -> label -> the same summary of that label's subset, without further strata.
    """
    p, y = _forecasts(p, y)
    draws = _count("draws", draws, 1)
    if groups is not None:
        _group_index(groups, len(p))
        groups = np.asarray(groups)
    edges = equal_count_edges(p, 10)
    out = {"n": len(p), "positives": int(y.sum()), "brier": brier(p, y), "log_loss": log_loss(p, y),
           "auroc": auroc(p, y), "ece_fixed": ece(p, y, FIXED_EDGES), "ece_equal_count": ece(p, y, edges),
           "equal_count_edges": list(edges), "reliability": reliability(p, y, FIXED_EDGES),
           "alarm_rates": alarm_rates(p, y, THRESHOLDS),
           "intervals": {"unit": "sample" if groups is None else "group", "level": 0.95, "draws": draws}}
    for name, statistic in _INTERVALS.items():
        b = bootstrap(statistic, p, y, groups, draws=draws, seed=seed, level=0.95)
        out["intervals"][name] = {key: b[key] for key in ("low", "high", "defined")}
    if strata is not None:
        if not isinstance(strata, dict):
            raise InputError(f"strata: expected a dict name -> labels, got {type(strata).__name__}")
        out["strata"] = {}
        for name, labels in strata.items():
            labels = np.asarray(labels)
            if labels.shape != (len(p),):
                raise InputError(f"strata[{name!r}]: expected {len(p)} labels, got shape {labels.shape}")
            out["strata"][str(name)] = {
                str(label): summary(p[labels == label], y[labels == label],
                                    None if groups is None else groups[labels == label], draws=draws, seed=seed)
                for label in np.unique(labels)}
    return out


def _value(s: dict, key: str) -> str:
    v = s[key]
    text = "-" if v is None else f"{v:.4f}"
    ci = s.get("intervals", {}).get(key)
    if ci and ci["low"] is not None:
        text += f" [{ci['low']:.4f}, {ci['high']:.4f}]"
    return text


def _rate(s: dict, key: str) -> str:
    row = next((r for r in s["alarm_rates"] if np.isclose(r["threshold"], THRESHOLD)), None)
    return "-" if row is None or row[key] is None else f"{row[key]:.3f}"


def _bin(b: dict) -> str:
    return "- (n=0)" if not b["count"] else f"{b['mean_p']:.3f} / {b['observed']:.3f} (n={b['count']})"


def format_summary(summaries: dict) -> str:
    """A plain-text table, one column per approach: summaries is name -> summary(...)."""
    cols = list(summaries.values())
    if not cols:
        raise InputError("summaries: expected at least one summary")
    rows = [("", list(map(str, summaries))),
            ("n (positives)", [f"{s['n']} ({s['positives']})" for s in cols]),
            *((label, [_value(s, key) for s in cols]) for label, key in
              (("Brier", "brier"), ("log loss", "log_loss"), ("AUROC", "auroc"), ("ECE fixed", "ece_fixed"),
               ("ECE equal-count", "ece_equal_count"))),
            (f"caught collisions, P >= {THRESHOLD:g}", [_rate(s, "true_alarm_rate") for s in cols]),
            (f"alarms on non-collisions, P >= {THRESHOLD:g}", [_rate(s, "false_alarm_rate") for s in cols])]
    bins = cols[0]["reliability"]
    for k, b in enumerate(bins):
        close = "]" if k == len(bins) - 1 else ")"
        rows.append((f"P in [{b['low']:g}, {b['high']:g}{close} mean P / observed",
                     [_bin(s["reliability"][k]) for s in cols]))
    first = max(len(label) for label, _ in rows)
    widths = [max(len(cells[i]) for _, cells in rows) for i in range(len(cols))]
    return "\n".join("  ".join([label.ljust(first), *(c.rjust(w) for c, w in zip(cells, widths))]).rstrip()
                     for label, cells in rows)
