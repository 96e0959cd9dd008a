"""Is a variant worse than the reference model beyond the spread of training seeds?

One trained network is one draw: two runs of the same setting with different seeds differ by as
much as the paper's ablations do (README, "The paper's ablations ..."). The unit of replication is
the training run, so a variant (NoProb, NoDepth, NoAug) is compared with the full model over the
seeds both were trained with: the per-seed differences (variant - reference) of one metric, their
mean, a Student-t interval on it and the one-sided p of "the variant is worse" (paired t-test,
scipy). Runs of one seed share the training data, the test images and the data order, so pairing
removes what they share; Welch's unpaired test is given beside it, which assumes nothing of the kind.

A difference is told from the noise when the interval lies wholly on one side of zero.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import stats


def compare_over_seeds(variant: dict[int, float], reference: dict[int, float], lower_is_better: bool = True,
                       level: float = 0.90) -> dict:
    """One metric of a variant against the reference, paired by training seed.

    Args:
        variant, reference: {seed: metric value} (e.g. median single-image e_R in degrees); only
            the seeds present in both are paired, and at least two are needed for an interval.
        lower_is_better: True for errors (e_R), False for scores (AP).
        level: two-sided level of the interval on the mean difference (0.90: a one-sided 5% test).

    Returns:
        dict: ``n_seeds``, ``seeds`` ("0 1 2"), ``reference_mean``, ``variant_mean``, ``mean_diff``
        (variant - reference, in the metric's units), ``diff_lo`` / ``diff_hi`` (the interval),
        ``p_worse`` (one-sided paired t-test that the variant is worse), ``p_worse_welch`` (the same,
        unpaired, Welch), ``n_worse`` (seeds on which it is worse) and ``verdict``: ``worse`` /
        ``better`` when the interval excludes zero on that side, else ``not told apart``
        (``too few seeds`` below two).
    """
    seeds = sorted(set(variant) & set(reference))
    a = np.array([variant[s] for s in seeds], float)
    b = np.array([reference[s] for s in seeds], float)
    d = a - b
    sign = 1.0 if lower_is_better else -1.0  # > 0: the variant is worse
    out = {"n_seeds": len(seeds), "seeds": " ".join(map(str, seeds)),
           "reference_mean": float(b.mean()) if len(b) else float("nan"),
           "variant_mean": float(a.mean()) if len(a) else float("nan"),
           "mean_diff": float(d.mean()) if len(d) else float("nan"),
           "n_worse": int((sign * d > 0).sum())}
    if len(seeds) < 2:
        return {**out, "diff_lo": float("nan"), "diff_hi": float("nan"), "p_worse": float("nan"),
                "p_worse_welch": float("nan"), "verdict": "too few seeds"}
    alt = "greater" if lower_is_better else "less"
    with warnings.catch_warnings():
        # one side without spread (e.g. a baseline that is the same on every seed) is fine for Welch
        warnings.simplefilter("ignore", RuntimeWarning)
        p_welch = float(stats.ttest_ind(a, b, equal_var=False, alternative=alt).pvalue)
    if np.ptp(d) == 0:  # the same difference on every seed: no t statistic, the difference is exact
        lo = hi = float(d[0])
        verdict = "worse" if sign * d[0] > 0 else "better" if sign * d[0] < 0 else "not told apart"
        p = {"worse": 0.0, "better": 1.0}.get(verdict, 0.5)
        return {**out, "diff_lo": lo, "diff_hi": hi, "p_worse": p, "p_worse_welch": p_welch, "verdict": verdict}
    p_paired = float(stats.ttest_rel(a, b, alternative=alt).pvalue)
    ci = stats.ttest_rel(a, b).confidence_interval(confidence_level=level)
    lo, hi = float(ci.low), float(ci.high)
    return {**out, "diff_lo": lo, "diff_hi": hi, "p_worse": p_paired, "p_worse_welch": p_welch,
            "verdict": _interval_verdict(lo, hi, sign)}


def _interval_verdict(lo: float, hi: float, sign: float) -> str:
    """``worse`` / ``better`` when the interval on (variant - reference) lies wholly on that side of
    zero (``sign`` 1: lower is better, -1: higher is better), else ``not told apart``."""
    if sign * lo > 0 and sign * hi > 0:
        return "worse"
    if sign * lo < 0 and sign * hi < 0:
        return "better"
    return "not told apart"


def compare_runs(variant: list[float], reference: list[float], lower_is_better: bool = True,
                 level: float = 0.90) -> dict:
    """One metric of two methods' independent training runs (unpaired, Welch).

    Two methods (VpDR-Net and VPNet + aligned) trained with the same seed share the data but not the
    draws made from it (other samplers, other networks), so their runs are not paired; each method's
    runs are a sample of its own and their counts may differ.

    Args:
        variant, reference: one metric value per run (e.g. median single-image e_R in degrees); at
            least two runs of each are needed for an interval.
        lower_is_better: True for errors, False for scores.
        level: two-sided level of Welch's interval on the difference of the means.

    Returns:
        dict: ``n_variant`` / ``n_reference`` (runs), ``variant_mean`` / ``reference_mean``,
        ``mean_diff`` (variant - reference, in the metric's units), ``diff_lo`` / ``diff_hi`` (Welch's
        interval), ``p_worse`` (one-sided Welch test that the variant is worse), ``p_better`` (that it
        is better) and ``verdict``: ``worse`` / ``better`` when the interval excludes zero on that
        side, else ``not told apart`` (``too few runs`` below two of either).
    """
    a = np.asarray(variant, float)
    b = np.asarray(reference, float)
    out = {"n_variant": len(a), "n_reference": len(b),
           "variant_mean": float(a.mean()) if len(a) else float("nan"),
           "reference_mean": float(b.mean()) if len(b) else float("nan")}
    out["mean_diff"] = out["variant_mean"] - out["reference_mean"]
    if len(a) < 2 or len(b) < 2:
        return {**out, "diff_lo": float("nan"), "diff_hi": float("nan"), "p_worse": float("nan"),
                "p_better": float("nan"), "verdict": "too few runs"}
    sign = 1.0 if lower_is_better else -1.0  # > 0: the variant is worse
    res = stats.ttest_ind(a, b, equal_var=False)
    ci = res.confidence_interval(confidence_level=level)
    lo, hi = float(ci.low), float(ci.high)
    worse, better = ("greater", "less") if lower_is_better else ("less", "greater")
    p_worse = float(stats.ttest_ind(a, b, equal_var=False, alternative=worse).pvalue)
    p_better = float(stats.ttest_ind(a, b, equal_var=False, alternative=better).pvalue)
    return {**out, "diff_lo": lo, "diff_hi": hi, "p_worse": p_worse, "p_better": p_better,
            "verdict": _interval_verdict(lo, hi, sign)}
