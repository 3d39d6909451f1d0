"""Statistics of a cell: across-learner mean and std, IQM, 95% bootstrap CI of the mean."""

from __future__ import annotations

import numpy as np
from scipy import stats as sstats

__all__ = ["summarize"]


def summarize(scores, *, seed: int = 0, n_resamples: int = 9999) -> dict[str, float]:
    """Summarise per-learner scores (each a learner's mean return over its episodes).

    ``std`` is the population standard deviation across learners (numpy's default, as the paper
    reports); ``iqm`` the 25%-trimmed mean; ``ci_low``/``ci_high`` a BCa bootstrap 95% interval of
    the mean from :func:`scipy.stats.bootstrap`, degenerate (mean, mean) when all scores are equal.
    NaN scores (learners that could not act) are left out; with none left every statistic is NaN.
    """
    a = np.asarray(scores, dtype=np.float64)
    a = a[~np.isnan(a)]  # a learner that could not act has no score (see distillhub.evaluate.guards)
    if not a.size:
        return dict.fromkeys(("mean", "std", "iqm", "ci_low", "ci_high"), float("nan"))
    mean = float(a.mean())
    out = {"mean": mean, "std": float(a.std()), "iqm": float(sstats.trim_mean(a, 0.25))}
    if a.size < 2 or np.all(a == a[0]):
        out["ci_low"] = out["ci_high"] = mean
    else:
        res = sstats.bootstrap(
            (a,), np.mean, confidence_level=0.95, n_resamples=n_resamples, method="BCa", rng=np.random.default_rng(seed)
        )
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if not (np.isfinite(low) and np.isfinite(high)):  # BCa can fail on near-degenerate samples
            res = sstats.bootstrap(
                (a,), np.mean, confidence_level=0.95, n_resamples=n_resamples, method="percentile", rng=np.random.default_rng(seed)
            )
            low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        out["ci_low"], out["ci_high"] = low, high
    return out
