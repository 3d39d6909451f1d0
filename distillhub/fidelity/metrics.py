"""How well a proxy score ranks architectures the way the ground truth does, with bootstrap intervals.

For a proxy ``p`` and ground truth ``t`` over the same architectures:

- ``spearman``: Spearman's rho (average ranks for ties);
- ``kendall``: Kendall's tau-b (ties counted as tau-b does);
- ``spearman_top5`` / ``top10`` / ``top20``: Spearman's rho among the k architectures best by ``t``
  (does the proxy order the good ones?); NaN with fewer than k architectures;
- ``top1_pct_of_best``: the true return of the proxy's favourite, as % of the true best (the
  favourite's return is averaged over the architectures tied for the proxy's best score);
- ``regret_at_1_pct``: 100 minus that, the share of the best return lost by trusting the proxy;
- ``partial_spearman``: Spearman's rho with the parameter count held fixed: the ranks of ``p`` and of ``t``
  each residualised (least squares, with an intercept) on the rank of the parameter count (the rank of log
  params is the same), then correlated; what a proxy knows beyond "bigger is better";
- ``spearman_binned``: Spearman's rho within parameter-count bins (quartiles of log params by default,
  :func:`param_bins`), averaged over the bins weighted by their size (bins of fewer than 3 architectures, or
  where either score is constant, left out).

The two size-controlled metrics need the parameter counts (``size``); without them they are left out.

Each comes with a 95% percentile bootstrap interval over architectures (resampled with replacement,
proxy and truth together). The **noise ceiling** applies the same metrics to the ground truth against
itself: one half of its seeds as the "proxy", the other half as the truth, averaged over every way of
splitting the seeds in two (three splits for three seeds). No proxy can be expected to beat it by much;
it is conservative, since each half has fewer seeds than the full ground truth.
"""

from __future__ import annotations

import functools
import itertools
import math
import warnings
from collections.abc import Callable

import numpy as np
from scipy import stats as sstats

__all__ = ["GROUP_FIELDS", "METRICS", "SIZE_METRICS", "TOP_K", "binned_spearman", "bootstrap_metrics", "group_ranking",
           "noise_ceiling", "param_bins", "partial_spearman", "rank_metrics", "seed_splits"]

TOP_K = (5, 10, 20)
SIZE_METRICS = ("partial_spearman", "spearman_binned")
"""The metrics that control for the parameter count (left out when :func:`rank_metrics` is given no sizes)."""
METRICS = ("spearman", "kendall", *SIZE_METRICS, *(f"spearman_top{k}" for k in TOP_K), "top1_pct_of_best",
           "regret_at_1_pct")


def _rankdata(a: np.ndarray) -> np.ndarray:
    """``scipy.stats.rankdata(a)`` (average ranks for ties, 1-based; all NaN if any is NaN), without its
    wrappers: a bootstrap calls it hundreds of thousands of times."""
    a = np.asarray(a, dtype=np.float64)
    if np.isnan(a).any():
        return np.full(a.shape, np.nan)
    order = np.argsort(a, kind="mergesort")
    sa = a[order]
    new = np.empty(len(a), dtype=bool)
    new[:1] = True
    np.not_equal(sa[1:], sa[:-1], out=new[1:])
    dense = np.cumsum(new)
    bounds = np.append(np.flatnonzero(new), len(a))
    out = np.empty(len(a), dtype=np.float64)
    out[order] = 0.5 * (bounds[dense] + bounds[dense - 1] + 1)
    return out


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a @ b) / np.sqrt((a @ a) * (b @ b)))


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 2 or np.all(a == a[0]) or np.all(b == b[0]):
        return float("nan")
    return _pearson(_rankdata(a), _rankdata(b))


def _kendall(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 2 or np.all(a == a[0]) or np.all(b == b[0]):
        return float("nan")
    return float(sstats.kendalltau(a, b, variant="b").statistic)


def partial_spearman(proxy, truth, covariate) -> float:
    """Spearman's rho of ``proxy`` and ``truth`` with ``covariate`` held fixed: the partial correlation of the
    three rank vectors, ``(r_pt - r_pc r_tc) / sqrt((1 - r_pc^2)(1 - r_tc^2))``, which is the correlation of the
    ranks of ``proxy`` and ``truth`` after each is residualised on the covariate's ranks. NaN where a vector is
    constant or the covariate explains one of them completely (the parameter count as its own proxy)."""
    p, t, c = (np.asarray(v, dtype=np.float64) for v in (proxy, truth, covariate))
    if len(p) < 3 or any(np.all(v == v[0]) for v in (p, t, c)):
        return float("nan")
    rp, rt, rc = _rankdata(p), _rankdata(t), _rankdata(c)
    r_pt, r_pc, r_tc = _pearson(rp, rt), _pearson(rp, rc), _pearson(rt, rc)
    den = (1 - r_pc**2) * (1 - r_tc**2)
    if den <= 1e-12:
        return float("nan")
    return float(np.clip((r_pt - r_pc * r_tc) / np.sqrt(den), -1.0, 1.0))


def param_bins(n_params, bins: int = 4) -> np.ndarray:
    """Each architecture's parameter-count bin, ``0..bins-1``: quantiles of log params (quartiles by default),
    an architecture on an edge in the upper bin, so equal counts share a bin (a bin may then be empty)."""
    x = np.log(np.asarray(n_params, dtype=np.float64))
    if bins < 1:
        raise ValueError(f"bins must be at least 1, got {bins}")
    edges = np.quantile(x, np.linspace(0, 1, bins + 1)[1:-1]) if len(x) else np.array([])
    return np.searchsorted(edges, x, side="right")


def binned_spearman(proxy, truth, labels) -> tuple[float, dict[int, float]]:
    """Spearman's rho within each bin of ``labels`` (bins of 3 or more architectures), and their mean weighted by
    the bins' sizes (over the bins where rho is defined; NaN if none is)."""
    p, t, b = np.asarray(proxy, dtype=np.float64), np.asarray(truth, dtype=np.float64), np.asarray(labels)
    within: dict[int, float] = {}
    for label in np.unique(b):
        idx = b == label
        within[int(label)] = _spearman(p[idx], t[idx]) if idx.sum() >= 3 else float("nan")
    ok = [(v, int((b == k).sum())) for k, v in within.items() if math.isfinite(v)]
    mean = float(sum(v * n for v, n in ok) / sum(n for _, n in ok)) if ok else float("nan")
    return mean, within


def rank_metrics(proxy, truth, *, size=None, bins=None) -> dict[str, float]:
    """Every metric of :data:`METRICS` for one proxy against one ground truth (see the module docstring), the
    size-controlled ones (:data:`SIZE_METRICS`) only with ``size`` (the architectures' parameter counts), within
    ``bins`` (each architecture's bin label; default :func:`param_bins` of ``size``)."""
    p, t = np.asarray(proxy, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    if p.shape != t.shape or p.ndim != 1:
        raise ValueError(f"proxy and truth must be 1-D of one length, got {p.shape} and {t.shape}")
    out = {"spearman": _spearman(p, t), "kendall": _kendall(p, t)}
    if size is not None:
        out["partial_spearman"] = partial_spearman(p, t, size)
        out["spearman_binned"] = binned_spearman(p, t, param_bins(size) if bins is None else bins)[0]
    order = np.argsort(-t, kind="stable")
    for k in TOP_K:
        top = order[:k]
        out[f"spearman_top{k}"] = _spearman(p[top], t[top]) if len(t) >= k else float("nan")
    best = t.max()
    fav = t[p == p.max()].mean()
    pct = 100.0 * fav / best if best > 0 else float("nan")
    out["top1_pct_of_best"] = float(pct)
    out["regret_at_1_pct"] = float(100.0 - pct)
    return out


def _interval(samples: list[dict[str, float]], key: str) -> tuple[float, float]:
    v = np.array([s[key] for s in samples], dtype=np.float64)
    v = v[np.isfinite(v)]
    if len(v) < max(10, len(samples) // 2):  # mostly undefined resamples: no interval
        return float("nan"), float("nan")
    lo, hi = np.percentile(v, [2.5, 97.5])
    return float(lo), float(hi)


def bootstrap_metrics(fn: Callable[[np.ndarray], dict[str, float]], n: int, *, n_resamples: int = 1000,
                      seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """``{metric: (value, ci_low, ci_high)}`` where ``fn(index)`` computes the metrics on the architectures
    ``index`` (all ``n`` for the value; ``n_resamples`` resamples with replacement for the interval)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 12]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # constant resamples: their metrics are NaN, and left out
        point = fn(np.arange(n))
        samples = [fn(rng.integers(0, n, n)) for _ in range(n_resamples)] if n_resamples and n >= 2 else []
    return {k: (point[k], *(_interval(samples, k) if samples else (float("nan"), float("nan")))) for k in point}


def seed_splits(n_seeds: int) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
    """Every split of seed columns ``0..n-1`` into two halves (sizes ``n // 2`` and the rest), each once."""
    if n_seeds < 2:
        return []
    k = n_seeds // 2
    out, seen = [], set()
    for a in itertools.combinations(range(n_seeds), k):
        b = tuple(i for i in range(n_seeds) if i not in a)
        if (b, a) in seen:
            continue
        seen.add((a, b))
        out.append((a, b))
    return out


def noise_ceiling(per_seed: np.ndarray, *, size=None, bins=None) -> Callable[[np.ndarray], dict[str, float]]:
    """The metrics function of the noise ceiling for ``per_seed`` ground truth ``[n_archs, n_seeds]``:
    each split's half-mean against the other half-mean, averaged over :func:`seed_splits` (``size`` and
    ``bins``, per architecture, as :func:`rank_metrics` takes them)."""
    splits = seed_splits(per_seed.shape[1])

    def fn(index: np.ndarray) -> dict[str, float]:
        if not splits:
            return dict.fromkeys(METRICS, float("nan"))
        sub = {} if size is None else {"size": np.asarray(size)[index],
                                       "bins": None if bins is None else np.asarray(bins)[index]}
        rows = [rank_metrics(per_seed[index][:, list(a)].mean(1), per_seed[index][:, list(b)].mean(1), **sub)
                for a, b in splits]
        return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}

    return fn


def _group_label(field: str, value) -> str:
    """A group's name: width in bands, depth as an integer, anything else as it is."""
    if field == "h":
        return "8-31" if value < 32 else "32-127" if value < 128 else "128-512"
    return str(int(value)) if field == "L" else str(value)


GROUP_FIELDS = ("L", "h", "act", "init", "out_gain")
"""The fields of a search space's architectures that :func:`group_ranking` groups by (width in bands)."""


def group_ranking(archs, proxy: str = "one_step", truth: str = "gt_mean", fields: tuple[str, ...] = GROUP_FIELDS):
    """Where ``proxy`` mis-ranks: one row per (field, value) of the architectures in ``archs`` (a DataFrame with
    the ``fields`` as columns, width ``h`` in bands; a missing value, such as the width and activation of a
    0-layer net, is no group, as those nets are the row ``L = 0``), with ``n``, the mean ``truth`` and ``proxy``, ``rank_shift`` (the mean of the proxy's
    percentile rank minus the truth's, over the group: +0.3 means the proxy puts the group 30 percentile
    points above where RL puts it, so it is over-rated) and ``spearman_within`` (rho inside the group)."""
    import pandas as pd

    shift = archs[proxy].rank(pct=True) - archs[truth].rank(pct=True)
    rows = []
    for f in fields:
        if f not in archs.columns:
            continue
        present = archs[f].where(archs[f] != "").dropna()  # a 0-layer net's activation is "" (NaN once read from CSV)
        values = present.map(functools.partial(_group_label, f))
        for value, idx in values.groupby(values, sort=True).groups.items():
            sub = archs.loc[idx]
            rows.append({"field": f, "value": value, "n": len(sub), "truth_mean": float(sub[truth].mean()),
                         "proxy_mean": float(sub[proxy].mean()), "rank_shift": float(shift.loc[idx].mean()),
                         "spearman_within": _spearman(sub[proxy].to_numpy(float), sub[truth].to_numpy(float))})
    return pd.DataFrame(rows, columns=["field", "value", "n", "truth_mean", "proxy_mean", "rank_shift",
                                       "spearman_within"])
