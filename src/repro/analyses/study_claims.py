"""The study's verdicts, by the analysis plan (``docs/analysis-plan.md``): the evidence each claim
of the paper's Section 4.4 needs, computed from a :class:`repro.analyses.study.StudyResult`, the
rules that turn it into a status (pure functions, one per claim, tested for every status they can
give), and the claim rows.

The conventions are the plan's: paired tests on the maps with at least one building (a map
without one is a tie by construction), ties dropped, equivalence by two one-sided tests on the
per-map log ratio of the counts against the profile's ``equivalence_ratio``, a claim made of
several component tests takes the largest component p (intersection-union), and every p-value of
the study's verdicts on one population is corrected together by Holm (:func:`evidence`).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from repro.analyses import REAL_SUFFIX, method_label
from repro.analyses import inference as inf
from repro.analyses.claims import claim
from repro.analyses.plan import plan_values
from repro.analyses.populations import composition_line, population_caveat
from repro.analyses.study import CORE, HEIGHTS_WORDS, SUBSETS, StudyResult, maps_line

__all__ = ["STUDY_IDS", "PAPER_N_MAPS", "Evidence", "evidence", "status_no_gap", "status_random_worse", "status_under_100",
           "status_alg2", "status_saturation", "status_street", "status_alg2_stopping", "status_consistent",
           "status_figure11",
           "consistency", "population_words", "claims", "family_table", "side_by_side", "facts"]

#: The study's claims, in the order of the claims table (each also judged on the real squares).
STUDY_IDS = ("study-70", "study-90-random", "study-under-100", "study-consistent", "study-alg2", "alg2-stopping",
             "premature-saturation", "street-restriction")

_REPORT = "study.html"
_TESTED = SUBSETS[1]  # the paired tests' population: maps with at least one building
#: The paper's study: "randomly sampling 50 environments"; the scale of every study row is ours over this.
PAPER_N_MAPS = 50
_BOOT = 2000  # bootstrap resamples of the consistency intervals
_BOOT_SEED = 0


# ---------------------------------------------------------------------------------------------
# Rules: the plan's decision tables, pure functions of the (Holm-corrected) evidence
# ---------------------------------------------------------------------------------------------


def status_no_gap(p_equivalent: float, p_beyond: float, untied: int, alpha: float, min_untied: int,
                  ratio: float = 1.0) -> str:
    """study-70: every pair of the paper's three methods equivalent within the margin (TOST,
    intersection-union, Holm-corrected ``p_equivalent`` < alpha): 'reproduced'; some pair beyond
    the margin (``p_beyond`` < alpha): 'not reproduced'; else, or with fewer than ``min_untied``
    untied maps in some pair, 'inconclusive'. Below half the paper's 50 maps (``ratio``) the first
    two are 'reproduced at reduced scale' and 'contrary at reduced scale'."""
    return inf.verdict_equivalence(p_equivalent, p_beyond, untied, alpha, min_untied, ratio)


def status_alg2(p_equivalent: float, p_beyond: float, untied: int, alpha: float, min_untied: int,
                ratio: float = 1.0) -> str:
    """study-alg2: Algorithm 2 equivalent to Algorithm 1 within the margin at 90% (TOST):
    'reproduced'; beyond the margin either way: 'not reproduced'; else 'inconclusive' (scale as
    :func:`status_no_gap`)."""
    return inf.verdict_equivalence(p_equivalent, p_beyond, untied, alpha, min_untied, ratio)


def status_random_worse(p_for: float, p_against: float, p_equivalent: float, untied: int, alpha: float,
                        min_untied: int, ratio: float = 1.0) -> str:
    """study-90-random: random needs more sensors than each exact method (one-sided,
    intersection-union ``p_for`` < alpha): 'reproduced'; random significantly fewer than some
    method (``p_against``), or equivalent to one within the margin (``p_equivalent``): 'not
    reproduced'; neither shown, or too few untied maps: 'inconclusive' (scale as
    :func:`status_no_gap`)."""
    return inf.verdict_directional(p_for, p_against, untied, alpha, min_untied, ratio, p_equivalent=p_equivalent)


def status_street(p_for: float, p_against: float, p_equivalent: float, untied: int, alpha: float, min_untied: int,
                  ratio: float = 1.0) -> str:
    """street-restriction: Algorithm 1 needs fewer sensors anywhere than on the streets (one-sided
    ``p_for`` < alpha): 'reproduced'; more anywhere (``p_against``) or the two equivalent within
    the margin (``p_equivalent``): 'not reproduced'; neither shown, or too few untied maps:
    'inconclusive' (scale as :func:`status_no_gap`)."""
    return inf.verdict_directional(p_for, p_against, untied, alpha, min_untied, ratio, p_equivalent=p_equivalent)


def status_consistent(low: float, high: float, censored: float = 0.0, ratio: float = 1.0) -> str:
    """A "more consistent than random" half: the bootstrap interval [low, high] of the
    difference IQR(random) - IQR(method) of the sensors needed: 'reproduced' when it lies above
    0, 'not reproduced' when below, 'inconclusive' when it holds 0 (or is not a number) or when
    more than a quarter of either method's runs never reached the threshold (``censored``, 0-1:
    a quartile then sits on the censoring value, and the IQR measures the cap, not the spread);
    below half the paper's 50 maps (``ratio``), at reduced scale."""
    if math.isnan(low) or math.isnan(high) or censored > 0.25:
        return "inconclusive"
    return inf.scaled(low > 0, high < 0, ratio)


def status_figure11(intervals, ratio: float = 1.0) -> str:
    """study-consistent: each of Algorithm 1 and Algorithm 2 more consistent than random.
    ``intervals``: one (low, high, censored) per method (:func:`status_consistent` each); all
    favourable: 'reproduced'; any contrary: 'not reproduced'; else 'inconclusive' (at reduced
    scale below half the paper's 50 maps)."""
    if not intervals:
        return "inconclusive"
    return _combine([status_consistent(lo, hi, c, ratio) for lo, hi, c in intervals])


def _combine(statuses) -> str:
    """Every half must hold: any contrary status wins, then 'inconclusive', then a reduced scale,
    else 'reproduced'."""
    statuses = list(statuses)
    for s in ("not reproduced", "contrary at reduced scale", "inconclusive", "reproduced at reduced scale"):
        if s in statuses:
            return s
    return "reproduced"


def status_under_100(p_majority: float, p_minority: float, iqr_low: float, iqr_high: float, alpha: float,
                     censored: float = 0.0, ratio: float = 1.0) -> str:
    """study-under-100, both halves: Algorithm 1 reaches 90% with fewer than ``under_limit``
    sensors on most maps (exact binomial, H1: share > majority, ``p_majority`` < alpha; the share
    significantly below the majority, ``p_minority`` < alpha, is contrary), and is more
    consistent than random (:func:`status_consistent` of its interval, ``censored``). Both
    favourable: 'reproduced'; either contrary: 'not reproduced'; else 'inconclusive'; below half
    the paper's 50 maps (``ratio``), at reduced scale."""
    share = inf.scaled(p_majority < alpha, p_minority < alpha, ratio)
    return _combine([share, status_consistent(iqr_low, iqr_high, censored, ratio)])


def status_saturation(observed: int, contrary: int, capable: int) -> str:
    """premature-saturation, an existence claim: some street-level run of Algorithm 1 stalls short
    of the target within max_sensors (``observed`` maps) while sensors anywhere reach it on that
    map: 'reproduced'; every stall also stalls anywhere (``contrary`` == observed >= 1, the
    stated cause absent): 'not reproduced'; no stall, whether no map could stall (``capable`` == 0)
    or none did: 'inconclusive' (not observed is not contrary)."""
    return inf.verdict_existence(observed, contrary, capable)


def status_alg2_stopping(guarantee_runs: int, counterexamples: int) -> str:
    """alg2-stopping: of the Algorithm 2 runs whose k sequences all met their order-1 goal
    1 - delta/k (``guarantee_runs``, those that reached the target included), ``counterexamples``
    ended short of order-k coverage 1 - delta: none, with at least one run: 'reproduced'; one or
    more: 'not reproduced'; no run to judge: 'inconclusive'."""
    if min(guarantee_runs, counterexamples) < 0 or counterexamples > guarantee_runs:
        raise ValueError("counts must be >= 0 and counterexamples <= runs")
    if guarantee_runs == 0:
        return "inconclusive"
    return "not reproduced" if counterexamples else "reproduced"


# ---------------------------------------------------------------------------------------------
# Evidence
# ---------------------------------------------------------------------------------------------


def consistency(method: np.ndarray, random: np.ndarray, n_boot: int = _BOOT, seed: int = _BOOT_SEED,
                conf: float = 0.95, censor: float | None = None) -> dict:
    """IQR(random) - IQR(method) of the sensors needed ((n,) censored counts of the same maps) and
    its paired percentile bootstrap ``conf`` interval (the maps resampled); ``censored``: the larger
    share of either method's runs at ``censor`` (never reached). Returns {"diff", "low", "high",
    "iqr method", "iqr random", "censored", "conf"} (NaN with fewer than 2 maps)."""
    def iqr(x):
        q1, q3 = np.percentile(x, [25, 75])
        return q3 - q1

    m, r = np.asarray(method, float), np.asarray(random, float)
    cens = max(float(np.mean(m >= censor)), float(np.mean(r >= censor))) if censor is not None and len(m) else 0.0
    if len(m) < 2:
        nan = float("nan")
        return {"diff": nan, "low": nan, "high": nan, "iqr method": nan, "iqr random": nan, "censored": cens,
                "conf": conf}
    est, lo, hi = inf.paired_bootstrap(lambda a, b: iqr(b) - iqr(a), [m, r], n_boot, seed, conf)
    return {"diff": est, "low": lo, "high": hi, "iqr method": float(iqr(m)), "iqr random": float(iqr(r)),
            "censored": cens, "conf": conf}


class Evidence(dict):
    """claim id -> its evidence (a dict of numbers and words), with ``family``: test name -> (raw
    p, Holm-adjusted p) for every p-value of the population's verdicts."""

    family: dict
    min_untied: int
    family_size: int
    ratio: float


def _counts(res: StudyResult, column: str) -> pd.DataFrame:
    return res.counts[(column, _TESTED)]


def _equivalence(c: pd.DataFrame, a: str, b: str, margin: float) -> dict:
    d = inf.log_ratio(c[a].to_numpy(), c[b].to_numpy())  # log(b / a)
    t, bm, two = inf.tost(d, margin), inf.beyond_margin(d, margin), inf.signed_rank(d)
    return {"a": a, "b": b, "p_eq": t["p"], "p_beyond": bm["p"], "untied": min(t["untied"], bm["untied"]),
            "ratio": float(math.exp(inf.hodges_lehmann(d))) if len(d) else float("nan"), "p_two": two["p"],
            "b more on": two["positive"], "b fewer on": two["negative"], "maps": int(len(d))}


def _directional(more: np.ndarray, fewer: np.ndarray) -> dict:
    """H1: ``more`` needs more sensors than ``fewer`` (paired counts)."""
    d = np.asarray(more, float) - np.asarray(fewer, float)
    up, down = inf.signed_rank(d, "greater"), inf.signed_rank(d, "less")
    return {"p_for": up["p"], "p_against": down["p"], "untied": up["untied"], "more on": up["positive"],
            "fewer on": up["negative"], "median": float(np.median(d)) if len(d) else float("nan"),
            "maps": int(len(d))}


def evidence(res: StudyResult, plan: dict) -> Evidence:
    """Every statistic the study's rules need, on one population (``res``), with the Holm
    correction over the family of all its p-values (``Evidence.family``)."""
    v = plan_values(plan)
    margin = math.log(float(v["equivalence_ratio"]))
    methods = res.methods
    ev = Evidence()
    raw = {}
    # study-70: every pair of the paper's three methods, TOST
    c70 = _counts(res, "n70")
    pairs = [(a, b) for i, a in enumerate(CORE) for b in CORE[i + 1:] if a in methods and b in methods]
    comp = [_equivalence(c70, a, b, margin) for a, b in pairs] if len(c70) else []
    raw["study-70: equivalent"] = inf.intersection_union([x["p_eq"] for x in comp]) if comp else float("nan")
    raw["study-70: beyond"] = min(1.0, len(comp) * min(x["p_beyond"] for x in comp)) if comp else float("nan")
    ev["study-70"] = {"pairs": comp, "untied": min((x["untied"] for x in comp), default=0)}
    # study-90-random: random against each exact method, one-sided
    c90 = _counts(res, "n90")
    exact = [m for m in ("lazy", "parallel") if m in methods]
    comp = [dict(_directional(c90["random"].to_numpy(), c90[m].to_numpy()), method=m) for m in exact] \
        if "random" in methods and len(c90) else []
    raw["study-90-random: random worse"] = inf.intersection_union([x["p_for"] for x in comp]) if comp else float("nan")
    raw["study-90-random: random better"] = (min(1.0, len(comp) * min(x["p_against"] for x in comp)) if comp
                                             else float("nan"))
    for x in comp:  # random as good as the method within the margin: no difference to find
        x["p_eq"] = inf.tost(inf.log_ratio(c90[x["method"]].to_numpy(), c90["random"].to_numpy()), margin)["p"]
    raw["study-90-random: random equivalent to one"] = (min(1.0, len(comp) * min(x["p_eq"] for x in comp)) if comp
                                                        else float("nan"))
    nets = [m for m in methods if m.startswith("surrogate:") and "random" in methods]
    ev["study-90-random"] = {"components": comp, "untied": min((x["untied"] for x in comp), default=0),
                             "networks": [dict(_directional(c90["random"].to_numpy(), c90[m].to_numpy()), method=m)
                                          for m in nets] if len(c90) else []}
    # study-under-100: the share under the limit (binomial), and consistency against random
    limit, maj = int(v["under_limit"]), float(v["majority"])
    if "lazy" in methods and len(c90):
        k, n = int((c90["lazy"] < limit).sum()), int(len(c90))
        raw["study-under-100: most"] = inf.binom_greater(k, n, maj)
        raw["study-under-100: few"] = inf.binom_less(k, n, maj)
        net = {m: float((c90[m] < limit).mean()) for m in methods if m.startswith("surrogate:")}
        ev["study-under-100"] = {"k": k, "n": n, "networks": net,
                                 "consistency": consistency(c90["lazy"].to_numpy(), c90["random"].to_numpy(),
                                                            conf=1 - float(v["alpha"]), censor=res.censor)
                                 if "random" in methods else None,
                                 "random under": float((c90["random"] < limit).mean()) if "random" in methods else None}
    else:
        ev["study-under-100"] = None
    # study-consistent (Figure 11): Algorithm 1 and 2 more consistent than random
    conf = 1 - float(v["alpha"]) / max(1, len(exact))  # both intervals must hold: Bonferroni over the two
    ev["study-consistent"] = {m: consistency(c90[m].to_numpy(), c90["random"].to_numpy(), conf=conf,
                                             censor=res.censor)
                              for m in exact} if "random" in methods and len(c90) else {}
    # study-alg2: TOST at 90%
    if "lazy" in methods and "parallel" in methods and len(c90):
        e = _equivalence(c90, "lazy", "parallel", margin)
        raw["study-alg2: equivalent"], raw["study-alg2: beyond"] = e["p_eq"], e["p_beyond"]
        ev["study-alg2"] = e
    else:
        ev["study-alg2"] = None
    # street-restriction: Algorithm 1 anywhere against the streets, on the tested maps with both runs
    s = res.saturation.loc[res.maps.subset(_TESTED)]
    s = s[s["ran"] & s["anywhere ceiling"].notna()]
    if res.anywhere and len(s):
        street = s["street n90"].astype("Float64").fillna(float(res.censor)).to_numpy(float)
        anyw = s["anywhere n90"].astype("Float64").fillna(float(res.censor)).to_numpy(float)
        e = _directional(street, anyw)
        e.update({"median street": float(np.median(street)), "median anywhere": float(np.median(anyw)),
                  "p_eq": inf.tost(inf.log_ratio(street, anyw), margin)["p"]})
        raw["street-restriction: fewer anywhere"], raw["street-restriction: more anywhere"] = e["p_for"], e["p_against"]
        raw["street-restriction: equivalent"] = e["p_eq"]
        ev["street-restriction"] = e
    else:
        ev["street-restriction"] = None
    # premature-saturation: existence, on every map (an empty map cannot stall)
    sat = res.saturation
    ran = sat[sat["ran"]]
    target = 0.9
    can = ran["street ceiling"] < target + float(v["stall_margin"])
    capable = int(can.sum())
    # a stall is coverage saturating short of the target on a map that can stall; a run that ran out of
    # sensors with its ceiling well above the target is budget-limited, reported apart
    observed = int((ran["saturated"] & can).sum())
    lifted = int((ran["lifted"] & can).sum())
    ev["premature-saturation"] = {"observed": observed, "lifted": lifted, "contrary": observed - lifted if
                                  res.anywhere else 0, "capable": capable, "ran": int(len(ran)),
                                  "budget-limited": int((ran["saturated"] & ~can).sum()),
                                  "ceiling below target": int((ran["street ceiling"] < target).sum()),
                                  "min ceiling": float(ran["street ceiling"].min()) if len(ran) else float("nan"),
                                  "anywhere": res.anywhere}
    # alg2-stopping: Algorithm 2's runs (seed 0, both placement rules)
    par = res.summary[(res.summary["method"] == "parallel") & (res.summary["seed"] == 0)]
    stops = par["stop_reason"].value_counts().to_dict()
    short = par[par["stop_reason"] == "sequences_done"]
    dup = par["duplicates"] if "duplicates" in par else None
    ev["alg2-stopping"] = {"runs": int(len(par)), "guarantee": int(stops.get("target", 0) + stops.get("sequences_done", 0)),
                           "counterexamples": int(len(short)), "stops": stops,
                           "short": [(int(r["map"]), r["where"], float(r["final"]), int(r.get("duplicates", 0) or 0))
                                     for _, r in short.sort_values(["where", "map"]).iterrows()],
                           "duplicates short": float(short["duplicates"].median()) if dup is not None and len(short)
                           else None,
                           "duplicates reached": float(par.loc[par["stop_reason"] == "target", "duplicates"].median())
                           if dup is not None and (par["stop_reason"] == "target").any() else None}
    adj = inf.holm(raw)
    ev.family = {k: (raw[k], adj[k]) for k in raw}
    m = sum(not math.isnan(x) for x in raw.values())
    # fewer untied maps than this cannot give a one-sided p that survives Holm over the family
    ev.min_untied = inf.min_untied_for(m, float(v["alpha"]), int(v["min_untied"]))
    ev.family_size = m
    ev.ratio = res.n_maps(SUBSETS[0]) / PAPER_N_MAPS
    return ev


# ---------------------------------------------------------------------------------------------
# Claim rows
# ---------------------------------------------------------------------------------------------

_WORDS = {
    "study-70": ("We used a threshold of 70% ... We observed no significant performance gap, even with the random "
                 "sensor placement.", "no significant gap at 70%"),
    "study-90-random": ("In Figure 9 [90%] ... The random point placement became significantly less effective.",
                        "random significantly worse at 90%"),
    "study-under-100": ("Algorithm 1 and its neural network approximation had more consistent performance and reached "
                        "the threshold with less than 100 sensors most of the time.",
                        "more consistent; < 100 sensors most of the time"),
    "study-consistent": ("Figure 11 shows that Algorithm 1, its neural network approximation as well as Algorithm 2 "
                         "achieve the threshold more consistently and with fewer sensors.",
                         "more consistently than random"),
    "study-alg2": ("Algorithm 2 seemed as competitive as Algorithm 1!", "as competitive"),
    "alg2-stopping": ("we need to ensure that the merged sensor set covers a volume of (1 - delta) lambda(Omega_free) "
                      "with order k ... Accordingly, we prescribe a stricter termination criterion of covering a volume "
                      "of (1 - delta/k) lambda(Omega_free).", "the stricter goal ensures the target"),
    "premature-saturation": ("the algorithm may continually add new sensors when the sensors' coverage saturates "
                             "before reaching the preset termination coverage ... This premature saturation is "
                             "possible because, in our simulations, we restrict the sensors to the ground level",
                             "saturation below the threshold, from the street restriction"),
    "street-restriction": ("For this reason, we suspect that our greedy algorithms' actual statistical performance is "
                           "better.", "better with sensors off the streets (a suspicion)"),
}


def _p(family: dict, name: str) -> str:
    raw, adj = family[name]
    return f"p = {raw:.2g} (Holm {adj:.2g})"


def _adj(family: dict, name: str) -> float:
    return family[name][1] if name in family else float("nan")


def _mde(untied: int, alpha: float, family_size: int) -> str:
    a = alpha / max(1, family_size)  # Holm's first step: the strictest level a test of the family meets
    m = inf.mde_signed_rank(untied, a, sided="one")
    return (f"the smallest shift these {untied} untied maps detect (one-sided, power 0.8, alpha {alpha:g} / "
            f"{family_size} = {a:.2g}): " + (f"{m:.2f} SD of the paired differences" if math.isfinite(m) else
                                                "none (too few maps)"))


def _scale_words(res: StudyResult) -> str:
    m = res.maps
    return (f"{res.n_maps(SUBSETS[0])} maps, {res.n_maps(_TESTED)} of them with buildings (the paired tests' maps), "
            f"{m.size}^2 at {m.metres_per_cell:g} m per cell; a run short of the threshold counts as {res.censor} "
            "sensors")


def population_words(res: StudyResult) -> str:
    """Whether the population matches the paper's maps (:func:`repro.maps.statistics.matches_paper`),
    in the words every row judged on it carries."""
    caveat = population_caveat(res.maps)
    return caveat or ("like the paper's maps by the plan's rule (medians of building fraction, buildings per map and "
                      "building area inside the paper's quartiles; share of maps under 2% buildings inside its "
                      "range); the tails may differ (the study report's table)")


def claims(res: StudyResult, plan: dict, real: bool = False, population: str | None = None) -> list[dict]:
    """The study's claim rows on one population, judged by the plan (``plan``: the profile's
    ``plan`` section). ``real``: the real squares' rows (ids ending in ``-real``). ``population``:
    a sentence saying whether the population matches the paper's dataset, added to every row
    (default: :func:`population_words`)."""
    v = plan_values(plan)
    population = population_words(res) if population is None else population
    ev = evidence(res, v)
    a, mu, ratio, fam = float(v["alpha"]), ev.min_untied, ev.ratio, ev.family

    def mde(untied):
        return _mde(untied, a, ev.family_size)
    scale = _scale_words(res)
    pop = f" Population: {population}" if population else ""
    r = float(v["equivalence_ratio"])
    out = {}
    # study-70
    e = ev["study-70"]
    if e["pairs"]:
        st = status_no_gap(_adj(fam, "study-70: equivalent"), _adj(fam, "study-70: beyond"), e["untied"], a, mu, ratio)
        words = "; ".join(f"{method_label(x['b'])} / {method_label(x['a'])} {x['ratio']:.3f} (TOST p = {x['p_eq']:.2g}, "
                          f"beyond p = {x['p_beyond']:.2g}, two-sided p = {x['p_two']:.2g}, more on {x['b more on']} / "
                          f"fewer on {x['b fewer on']} maps)" for x in e["pairs"])
        out["study-70"] = (f"equivalence within x{r:g} (TOST on the per-map count ratio), every pair, "
                           f"{_p(fam, 'study-70: equivalent')}; some pair beyond the margin {_p(fam, 'study-70: beyond')}",
                           st, f"{scale}; paired location of each ratio: {words}; fewest untied maps {e['untied']}; "
                           f"{mde(e['untied'])}")
    else:
        out["study-70"] = ("the paper's three methods did not all run", "not yet", scale)
    # study-90-random
    e = ev["study-90-random"]
    if e["components"]:
        st = status_random_worse(_adj(fam, "study-90-random: random worse"), _adj(fam, "study-90-random: random better"),
                                 _adj(fam, "study-90-random: random equivalent to one"), e["untied"], a, mu, ratio)
        comp = "; ".join(f"vs {method_label(x['method'])}: random more on {x['more on']} / fewer on {x['fewer on']} maps, "
                         f"median difference {x['median']:+g}, one-sided p = {x['p_for']:.2g}" for x in e["components"])
        nets = "; ".join(f"{method_label(x['method'])}: random more on {x['more on']} / fewer on {x['fewer on']}, "
                         f"one-sided p = {x['p_for']:.2g}" for x in e["networks"]) or "none ran"
        out["study-90-random"] = (f"random needs more than Algorithm 1 and Algorithm 2 (one-sided signed-rank, "
                                  f"intersection-union) {_p(fam, 'study-90-random: random worse')}; fewer than either "
                                  f"{_p(fam, 'study-90-random: random better')}; as good as either within the "
                                  f"margin {_p(fam, 'study-90-random: random equivalent to one')}", st,
                                  f"{scale}; {comp}; the networks, reported and not judged here (their validity is the "
                                  f"surrogate report's): {nets}; {mde(e['untied'])}")
    else:
        out["study-90-random"] = ("random and the exact methods did not all run", "not yet", scale)
    # study-under-100
    e = ev["study-under-100"]
    if e is not None and e["consistency"] is not None:
        c = e["consistency"]
        st = status_under_100(_adj(fam, "study-under-100: most"), _adj(fam, "study-under-100: few"), c["low"], c["high"], a,
                              c["censored"], ratio)
        nets = ", ".join(f"{method_label(m)} {100 * s:.0f}%" for m, s in e["networks"].items()) or "no network ran"
        out["study-under-100"] = (
            f"under {v['under_limit']} sensors on {e['k']} of {e['n']} maps (share > {v['majority']:g}: exact binomial "
            f"{_p(fam, 'study-under-100: most')}); more consistent than random: IQR {c['iqr method']:g} vs "
            f"{c['iqr random']:g} sensors, difference {c['diff']:+g}, bootstrap {100 * c['conf']:g}% [{c['low']:+g}, "
            f"{c['high']:+g}]", st,
            f"{scale}; random is under {v['under_limit']} on {100 * e['random under']:.0f}% of the maps too (the share "
            f"alone separates little at this scale); the network half, reported and not judged here: {nets}")
    else:
        out["study-under-100"] = ("Algorithm 1 or random did not run in this study", "not yet", scale)
    # study-consistent
    e = ev["study-consistent"]
    if e:
        st = status_figure11([(x["low"], x["high"], x["censored"]) for x in e.values()], ratio)
        words = "; ".join(f"{method_label(m)}: IQR {x['iqr method']:g} vs random's {x['iqr random']:g}, difference "
                          f"{x['diff']:+g}, bootstrap {100 * x['conf']:g}% [{x['low']:+g}, {x['high']:+g}]"
                          + (f" (never reached on {100 * x['censored']:.0f}% of one method's runs: the IQR measures the "
                             "cap)" if x["censored"] > 0.25 else "") for m, x in e.items())
        out["study-consistent"] = (f"spread of the sensors needed for 90% against random's: {words}", st,
                                   f"{scale}; 'with fewer sensors' is the study-90-random row")
    else:
        out["study-consistent"] = ("random and the exact methods did not all run", "not yet", scale)
    # study-alg2
    e = ev["study-alg2"]
    if e is not None:
        st = status_alg2(_adj(fam, "study-alg2: equivalent"), _adj(fam, "study-alg2: beyond"), e["untied"], a, mu, ratio)
        out["study-alg2"] = (
            f"Algorithm 2 / Algorithm 1 at 90%: paired location {e['ratio']:.3f}; equivalent within x{r:g} (TOST) "
            f"{_p(fam, 'study-alg2: equivalent')}; beyond the margin {_p(fam, 'study-alg2: beyond')}", st,
            f"{scale}; two-sided signed-rank p = {e['p_two']:.2g}, Algorithm 2 more on {e['b more on']} / fewer on "
            f"{e['b fewer on']} maps ({e['untied']} untied after the shift); {mde(e['untied'])}")
    else:
        out["study-alg2"] = ("the two algorithms did not both run", "not yet", scale)
    # alg2-stopping
    e = ev["alg2-stopping"]
    short = "; ".join(f"map {m} ({w}): {100 * f:.2f}%, {d} duplicate location(s)" for m, w, f, d in e["short"]) or "none"
    dup = (f"; median duplicate locations (a sensor two sequences chose, counted once in the union): {e['duplicates short']:g} "
           f"in the short runs, {e['duplicates reached']:g} in those that reached the target"
           if e["duplicates short"] is not None and e["duplicates reached"] is not None else "")
    out["alg2-stopping"] = (f"{e['counterexamples']} of {e['guarantee']} Algorithm 2 runs whose sequences all met their "
                            f"goal ended short of the target (both placement rules)",
                            status_alg2_stopping(e["guarantee"], e["counterexamples"]),
                            f"{scale}; stop reasons: {', '.join(f'{k} {n}' for k, n in sorted(e['stops'].items()))}; "
                            f"short runs: {short}{dup}")
    # premature-saturation
    e = ev["premature-saturation"]
    if e["anywhere"]:
        st = status_saturation(e["observed"], e["contrary"], e["capable"])
        why = ("" if e["observed"] else (" (not observed: no map of this population can stall, every street ceiling is "
                                         f"at least {100 * e['min ceiling']:.1f}%)" if e["capable"] == 0 else
                                         f" (not observed on the {e['capable']} maps that could stall)"))
        out["premature-saturation"] = (
            f"street-level Algorithm 1 short of 90% within {res.max_sensors} sensors on {e['observed']} of {e['ran']} "
            f"maps, lifted by sensors anywhere on {e['lifted']}{why}", st,
            f"{scale}; maps that can stall (street ceiling below 90% + {100 * v['stall_margin']:g} points): "
            f"{e['capable']}; street ceiling below 90%: {e['ceiling below target']}; lowest street ceiling "
            f"{100 * e['min ceiling']:.1f}%; runs short of 90% on maps that cannot stall (budget-limited, not a "
            f"stall): {e['budget-limited']}")
    else:
        out["premature-saturation"] = ("the study ran no 'anywhere' placement", "not yet", scale)
    # street-restriction
    e = ev["street-restriction"]
    if e is not None:
        st = status_street(_adj(fam, "street-restriction: fewer anywhere"), _adj(fam, "street-restriction: more anywhere"),
                           _adj(fam, "street-restriction: equivalent"), e["untied"], a, mu, ratio)
        out["street-restriction"] = (
            f"Algorithm 1 for 90%: median {e['median anywhere']:g} sensors anywhere vs {e['median street']:g} on the "
            f"streets; fewer anywhere {_p(fam, 'street-restriction: fewer anywhere')}, more anywhere "
            f"{_p(fam, 'street-restriction: more anywhere')}; equivalent within the margin "
            f"{_p(fam, 'street-restriction: equivalent')}", st,
            f"{scale}; the streets need more on {e['more on']} / fewer on {e['fewer on']} maps (more candidates need not "
            f"give fewer sensors: greedy is not optimal); {mde(e['untied'])}")
    else:
        out["street-restriction"] = ("the study ran no 'anywhere' placement", "not yet", scale)
    fam_words = "; ".join(f"{k}: {raw:.2g} -> {adj:.2g}" for k, (raw, adj) in fam.items())
    sx = REAL_SUFFIX if real else ""
    maps = maps_line(res.maps)
    rows = []
    for cid in STUDY_IDS:
        reproduced, status, note = out[cid]
        words, paper = _WORDS[cid]
        if real:
            words = f"{words} [judged on real footprints]"
        note = (f"{note}; scale {ratio:.2f} of the paper's {PAPER_N_MAPS} maps; fewest untied maps a test needs "
                f"here {mu} (its smallest p must survive Holm over {ev.family_size})")
        note = f"{note}.{pop} Holm family ({len(fam)} p-values of this population's verdicts, raw -> adjusted): {fam_words}"
        rows.append(claim(cid + sx, words, paper, reproduced, status, _REPORT, note, maps=maps))
    return rows


def family_table(res: StudyResult, plan: dict) -> pd.DataFrame:
    """The Holm family of one population's verdicts: one row per test (claim: what it tests),
    its raw p-value, its Holm-adjusted p-value and whether that is below the plan's alpha."""
    v = plan_values(plan)
    fam = evidence(res, v).family
    rows = [{"test": k, "p": raw, "Holm p": adj, f"< {v['alpha']:g}": bool(adj < float(v["alpha"]))}
            for k, (raw, adj) in fam.items()]
    return pd.DataFrame(rows, columns=["test", "p", "Holm p", f"< {v['alpha']:g}"]).set_index("test")


def side_by_side(rows: list[dict]) -> pd.DataFrame:
    """The study's claims on both sources: one row per claim, its status on the synthetic maps and
    on the real footprints (``rows``: :func:`claims` of both)."""
    by = {r["id"]: r for r in rows}
    out = {}
    for cid in STUDY_IDS:
        syn, real = by.get(cid), by.get(cid + REAL_SUFFIX)
        out[cid] = {"synthetic": syn["status"] if syn else "not run",
                    "real footprints": real["status"] if real else "not run"}
    t = pd.DataFrame(out).T
    t.index.name = "claim"
    return t


def facts(res: StudyResult, real_res: StudyResult | None = None, populations: dict | None = None) -> dict:
    """What the study's rows rest on, for the index's banner: each population in words (its maps
    and, from ``populations``, its building statistics against the paper's dataset), and the
    height convention."""
    pops = populations if populations is not None else {
        "synthetic study maps": composition_line(res.maps),
        **({"real squares": composition_line(real_res.maps)} if real_res is not None else {})}
    return {"synthetic": maps_line(res.maps), "real": maps_line(real_res.maps) if real_res is not None else None,
            "heights": HEIGHTS_WORDS, "populations": pops}
