"""The statistics of the analysis plan (``docs/analysis-plan.md``), in one place: paired tests on
per-map values with one convention for ties, equivalence by two one-sided tests (TOST),
intersection-union tests, Holm's correction, exact binomial tests and bounds, the smallest effect
a test can see, and the generic decision rules that turn them into statuses.

Every function is pure: arrays and numbers in, numbers or a status out. The conventions
(:mod:`repro.analyses.plan_doc` states them in words):

- a paired test drops ties (differences of exactly zero after any shift by a margin:
  Wilcoxon's own ``zero_method="wilcox"``) and reports how many pairs were untied;
- with no untied pair a test's p-value is 1;
- equivalence within +-margin: both one-sided tests must reject, p = the larger of the two;
- "beyond the margin": the smaller one-sided p against either side, times 2 (Bonferroni);
- a claim made of several component tests takes the largest component p (intersection-union);
- claims of one family are corrected together by Holm's step-down method.
"""

from __future__ import annotations

import math

import numpy as np

from repro.analyses.claims import HALF_SCALE

__all__ = ["min_p", "signed_rank", "tost", "beyond_margin", "intersection_union", "holm", "hodges_lehmann",
           "scaled", "log_ratio", "binom_greater", "binom_less", "lower_bound", "upper_bound", "mde_signed_rank",
           "paired_bootstrap", "verdict_equivalence", "verdict_directional", "min_untied_for", "verdict_existence",
           "verdict_majority"]


def min_p(n_untied: int, sided: str = "two") -> float:
    """The smallest p-value an exact Wilcoxon signed-rank test can give on ``n_untied`` pairs (all
    differences of one sign): 2^-n one-sided, 2^(1-n) two-sided (1 with no untied pair)."""
    if sided not in ("one", "two"):
        raise ValueError(f"sided must be 'one' or 'two', got {sided!r}")
    if n_untied <= 0:
        return 1.0
    return float(min(1.0, 2.0 ** (-n_untied) * (2 if sided == "two" else 1)))


def signed_rank(d, alternative: str = "two-sided") -> dict:
    """Wilcoxon signed-rank test of the location of the paired differences ``d`` ((n,) floats)
    against 0: ``alternative`` 'two-sided', 'greater' (H1: location > 0) or 'less'. Ties (d == 0)
    are dropped. Returns {"p", "untied", "positive", "negative"} (p = 1 with no untied pair)."""
    from scipy.stats import wilcoxon

    d = np.asarray(d, float)
    if d.ndim != 1 or not np.isfinite(d).all():
        raise ValueError("paired differences must be a 1-D array of finite numbers")
    if alternative not in ("two-sided", "greater", "less"):
        raise ValueError(f"alternative must be 'two-sided', 'greater' or 'less', got {alternative!r}")
    nz = d[d != 0]
    n = int(nz.size)
    p = 1.0 if n == 0 else float(wilcoxon(nz, zero_method="wilcox", alternative=alternative).pvalue)
    return {"p": p, "untied": n, "positive": int((nz > 0).sum()), "negative": int((nz < 0).sum())}


def _exact(d: np.ndarray) -> np.ndarray:
    """Shifted differences rounded to 12 decimals, so that a difference exactly at the margin (a
    count ratio of exactly 1.25: 25 / 20) is a tie whatever the float rounding of the logs."""
    return np.round(np.asarray(d, float), 12)


def tost(d, margin: float) -> dict:
    """Equivalence of the location of ``d`` to 0 within +-``margin`` (> 0): two one-sided
    signed-rank tests, H1: location > -margin and H1: location < +margin. Returns {"p" (the
    larger), "p_lower", "p_upper", "untied" (the fewer untied pairs of the two)}."""
    if not margin > 0:
        raise ValueError(f"an equivalence margin must be > 0, got {margin!r}")
    d = np.asarray(d, float)
    lo, hi = signed_rank(_exact(d + margin), "greater"), signed_rank(_exact(d - margin), "less")
    return {"p": max(lo["p"], hi["p"]), "p_lower": lo["p"], "p_upper": hi["p"],
            "untied": min(lo["untied"], hi["untied"])}


def beyond_margin(d, margin: float) -> dict:
    """Is the location of ``d`` outside +-``margin``? One-sided signed-rank tests H1: location >
    +margin and H1: location < -margin; p = 2 x the smaller (Bonferroni, at most 1), ``side``
    +1 or -1 for the side of the smaller. Returns {"p", "side", "p_above", "p_below", "untied"}."""
    if not margin >= 0:
        raise ValueError(f"a margin must be >= 0, got {margin!r}")
    d = np.asarray(d, float)
    above, below = signed_rank(_exact(d - margin), "greater"), signed_rank(_exact(d + margin), "less")
    side = 1 if above["p"] <= below["p"] else -1
    return {"p": min(1.0, 2 * min(above["p"], below["p"])), "side": side, "p_above": above["p"],
            "p_below": below["p"], "untied": above["untied"] if side == 1 else below["untied"]}


def intersection_union(ps) -> float:
    """The p-value of a claim that needs every component test to reject: the largest (1 with none)."""
    ps = [float(p) for p in ps]
    return max(ps) if ps else 1.0


def holm(pvalues: dict) -> dict:
    """Holm's step-down adjusted p-values of a family: name -> p in, name -> adjusted p out
    (monotone, at most 1; NaN stays NaN and does not count in the family)."""
    items = [(k, float(v)) for k, v in pvalues.items() if not math.isnan(float(v))]
    items.sort(key=lambda kv: (kv[1], str(kv[0])))
    m, out, run = len(items), {}, 0.0
    for i, (k, p) in enumerate(items):
        run = max(run, min(1.0, (m - i) * p))
        out[k] = run
    for k, v in pvalues.items():
        if math.isnan(float(v)):
            out[k] = float("nan")
    return {k: out[k] for k in pvalues}


def hodges_lehmann(d) -> float:
    """The Hodges-Lehmann location of ``d``: the median of the Walsh averages (d_i + d_j) / 2,
    i <= j; the estimate the signed-rank test tests. NaN for an empty array."""
    d = np.asarray(d, float)
    if d.size == 0:
        return float("nan")
    i, j = np.triu_indices(d.size)
    return float(np.median((d[i] + d[j]) / 2))


def log_ratio(a, b) -> np.ndarray:
    """Per-map log(b / a) of two (n,) arrays of positive counts (the scale of every equivalence
    test of sensor counts); a count <= 0 is a ValueError."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        raise ValueError(f"paired counts must have one shape, got {a.shape} and {b.shape}")
    if (a <= 0).any() or (b <= 0).any():
        raise ValueError("a log ratio needs positive counts (maps without any building are left out first)")
    return np.log(b) - np.log(a)


def binom_greater(k: int, n: int, p0: float) -> float:
    """Exact one-sided binomial p-value of H1: success rate > ``p0`` after ``k`` of ``n`` (1 for n = 0)."""
    from scipy.stats import binomtest

    return 1.0 if n == 0 else float(binomtest(int(k), int(n), p0, alternative="greater").pvalue)


def binom_less(k: int, n: int, p0: float) -> float:
    """Exact one-sided binomial p-value of H1: success rate < ``p0`` (1 for n = 0)."""
    from scipy.stats import binomtest

    return 1.0 if n == 0 else float(binomtest(int(k), int(n), p0, alternative="less").pvalue)


def lower_bound(k: int, n: int, conf: float = 0.95) -> float:
    """The one-sided Clopper-Pearson lower confidence bound of a rate after ``k`` of ``n`` (0 when k = 0)."""
    from scipy.stats import beta

    if n <= 0 or k <= 0:
        return 0.0
    return float(beta.ppf(1 - conf, k, n - k + 1))


def upper_bound(k: int, n: int, conf: float = 0.95) -> float:
    """The one-sided Clopper-Pearson upper confidence bound (1 when k = n)."""
    from scipy.stats import beta

    if n <= 0 or k >= n:
        return 1.0
    return float(beta.ppf(conf, k + 1, n - k))


def mde_signed_rank(n: int, alpha: float, power: float = 0.8, sided: str = "two") -> float:
    """The smallest shift of the paired differences, in standard deviations of the differences,
    that a signed-rank test on ``n`` untied pairs detects with ``power`` at ``alpha`` (normal
    approximation with the test's efficiency 3/pi against the t-test); inf when the exact test
    cannot reach alpha on n pairs (:func:`min_p`)."""
    from scipy.stats import norm

    if n <= 0 or min_p(n, sided) >= alpha:
        return float("inf")
    za = norm.ppf(1 - alpha / (2 if sided == "two" else 1))
    return float((za + norm.ppf(power)) / math.sqrt(n * 3 / math.pi))


def paired_bootstrap(stat, arrays, n_boot: int, seed: int, conf: float = 0.95) -> tuple[float, float, float]:
    """(estimate, low, high): ``stat(*arrays)`` and its percentile bootstrap interval, resampling
    the maps (the rows shared by every array) ``n_boot`` times with ``numpy.random.default_rng(seed)``."""
    arrays = [np.asarray(a, float) for a in arrays]
    n = len(arrays[0])
    if n == 0 or any(len(a) != n for a in arrays):
        raise ValueError("paired arrays must be non-empty and of one length")
    rng = np.random.default_rng(seed)
    est = float(stat(*arrays))
    reps = np.empty(n_boot)
    for i in range(n_boot):
        idx = rng.integers(0, n, n)
        reps[i] = stat(*(a[idx] for a in arrays))
    lo, hi = np.percentile(reps, [100 * (1 - conf) / 2, 100 * (1 + conf) / 2])
    return est, float(lo), float(hi)


# ---------------------------------------------------------------------------------------------
# Decision rules: the plan's tables, as functions of the (corrected) evidence
# ---------------------------------------------------------------------------------------------


def scaled(favourable: bool, contrary: bool, ratio: float) -> str:
    """A decided outcome qualified by scale: favourable 'reproduced' (below half the paper's
    ``ratio``: 'reproduced at reduced scale'), contrary 'not reproduced' ('contrary at reduced
    scale'), neither 'inconclusive'."""
    small = ratio < HALF_SCALE
    if favourable:
        return "reproduced at reduced scale" if small else "reproduced"
    if contrary:
        return "contrary at reduced scale" if small else "not reproduced"
    return "inconclusive"


def verdict_equivalence(p_equivalent: float, p_beyond: float, untied: int, alpha: float, min_untied: int,
                        ratio: float = 1.0, valid: bool = True) -> str:
    """An "as good as" / "no gap" claim: 'inconclusive' when a check before the verdict failed
    (``valid`` False) or fewer than ``min_untied`` pairs were untied; 'reproduced' (or 'reproduced
    at reduced scale' below half the paper's ``ratio``) when the equivalence test rejects
    (``p_equivalent`` < alpha, already corrected); 'not reproduced' (or 'contrary at reduced
    scale') when the difference is beyond the margin (``p_beyond`` < alpha); 'inconclusive'
    otherwise (the interval straddles the margin)."""
    if not valid or untied < min_untied:
        return "inconclusive"
    return scaled(p_equivalent < alpha, p_beyond < alpha, ratio)


def verdict_directional(p_for: float, p_against: float, untied: int, alpha: float, min_untied: int,
                        ratio: float = 1.0, valid: bool = True, p_equivalent: float = 1.0) -> str:
    """A directional claim (A needs fewer sensors than B): 'inconclusive' when a check failed or
    too few pairs were untied; 'reproduced' (at reduced scale below half the paper's ``ratio``)
    when the one-sided test in the claim's direction rejects; 'not reproduced' (or 'contrary at
    reduced scale') when the one-sided test the other way rejects, or, the claimed direction not
    shown, when the two are equivalent within the plan's margin (``p_equivalent`` < alpha: no
    difference to find);
    'inconclusive' when none of these rejects (a difference neither shown nor ruled out: low
    power is not evidence against a claim)."""
    if not valid or untied < min_untied:
        return "inconclusive"
    if p_for < alpha and p_against < alpha:
        raise ValueError("a claim cannot be significant both ways")
    # a difference shown in the claim's direction holds even when it is small enough to be equivalent
    return scaled(p_for < alpha, p_for >= alpha and (p_against < alpha or p_equivalent < alpha), ratio)


def min_untied_for(family_size: int, alpha: float, floor: int = 1, sided: str = "one") -> int:
    """The fewest untied pairs whose smallest exact p-value (:func:`min_p`) survives Holm over a
    family of ``family_size`` tests at ``alpha`` (min_p x family_size < alpha), at least ``floor``:
    fewer cannot reach alpha whatever the maps say."""
    n = max(1, int(floor))
    while min_p(n, sided) * max(1, int(family_size)) >= alpha:
        n += 1
    return n


def verdict_existence(observed: int, contrary: int, capable: int) -> str:
    """An existence claim ("may happen", "some maps"): 'inconclusive' when no unit of the
    population can show the effect (``capable`` == 0) or when it was not observed on those that
    can (not observed is not contrary); 'reproduced' when it was observed at least once
    (``observed`` >= 1) and no observation contradicts its stated cause; 'not reproduced' when
    the effect was observed only where its stated cause is absent (``contrary`` == observed >= 1)."""
    if min(observed, contrary, capable) < 0 or contrary > observed:
        raise ValueError("counts must be >= 0 and contrary <= observed")
    if capable == 0 or observed == 0:
        return "inconclusive"
    if contrary == observed:
        return "not reproduced"
    return "reproduced"


def verdict_majority(k: int, n: int, majority: float, alpha: float, ratio: float = 1.0) -> str:
    """"Most of the time" (a share above ``majority``) after ``k`` of ``n`` maps: 'reproduced' when
    the exact one-sided binomial test of H1: share > majority rejects, 'not reproduced' (or
    'contrary at reduced scale') when the test of H1: share < majority rejects, else
    'inconclusive' (no maps, or the share too close to the bar for these maps)."""
    if n == 0:
        return "inconclusive"
    return scaled(binom_greater(k, n, majority) < alpha, binom_less(k, n, majority) < alpha, ratio)
