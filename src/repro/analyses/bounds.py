"""The bounds report: the paper's Propositions 3.1-3.2 counted on random sets, its table of
guarantees, Theorem 3.1 against the exact optimum, and the fewest sensors for a coverage target
against greedy's count.

The map is one synthetic map (the first seed from the report's ``seed`` with enough buildings)
with a subset of its street cells as candidates, both drawn with ``seed``; the exact optima come
from :mod:`repro.placement.theory` (a mixed-integer program on the free space cut into pieces seen by the
same candidates). Only optima the solver proved take part.

Pipeline (what the notebook calls, in order): :func:`setup` -> :func:`describe_maps`;
:func:`propositions` -> :func:`violations_frame`; :func:`paper_table` -> :func:`table_frame`;
:func:`theorem` -> :func:`describe_theorem`, :func:`figure_theorem`; :func:`min_sensors` ->
:func:`min_sensors_frame`; :func:`claims`, :func:`facts`. The statuses are decided by :func:`monotone_status`,
:func:`submodular_status`, :func:`other_weights_status`, :func:`table_status` and
:func:`theorem_status`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from repro.placement import theory as bd
from repro.analyses.claims import claim
from repro.engine.objective import default_weights
from repro.maps.environments import Environment, first_map_above
from repro.base.errors import ReproError
from repro.placement.problem import Problem, place
from repro.engine.viewsheds import candidate_cells, total_viewshed

__all__ = ["MIN_BUILDING_FRACTION", "PAPER_TABLE", "GREEDY_SEEDS", "Setup", "Theorem", "MinSensors", "first_map",
           "setup", "describe_maps", "weight_cases", "weights_text", "propositions", "check_reference",
           "violations_frame", "monotone_status", "submodular_status", "other_weights_status", "paper_table",
           "table_frame", "table_status", "theorem", "theorem_status", "describe_theorem", "figure_theorem",
           "min_sensors", "min_sensors_frame", "claims", "extent", "facts"]

#: The map is used when more than this fraction of its cells are buildings.
MIN_BUILDING_FRACTION = 0.15

#: The paper's table (Section 3.2): the guarantee f_k(P_n) / f_k(P*_n) for each eps.
PAPER_TABLE = {0.0: 0.6321, 0.01: 0.6284, 0.05: 0.6133}

#: eps > 0 draws among near-ties: greedy runs with each of these seeds for every eps.
GREEDY_SEEDS = (0, 1, 2)

REPORT = "bounds.html"


# --------------------------------------------------------------------------------------------
# The map and its candidates
# --------------------------------------------------------------------------------------------


@dataclass
class Setup:
    """The map, its candidates and their visibility.

    Attributes
    ----------
    env : :class:`repro.maps.environments.Environment`, (M, M) heights in domain units
    seed : int, the report's seed (the first map seed tried, and the candidates' draw)
    cells : (n_street, 2) int64, every street cell
    cand : (n, 2) int64, the candidates (a sorted random subset of ``cells``)
    small : (m,) int64, sorted indices into ``cand``: the smaller subset of the exact minimum
    table : (n, M, M) float32, g of each candidate (what every kernel uses)
    E : (n, M, M) float64, e_x = min(g_x, top), for the exact optima
    k : int, the order
    weights : (k,) float64, the default non-increasing weights (1, 1/2, 1/4, ...)
    """

    env: Environment
    seed: int
    cells: np.ndarray
    cand: np.ndarray
    small: np.ndarray
    table: np.ndarray
    E: np.ndarray
    k: int
    weights: np.ndarray

    @property
    def heights(self) -> np.ndarray:
        return self.env.heights


def first_map(size: int, seed: int, crop_px: int, min_fraction: float = MIN_BUILDING_FRACTION,
              tries: int = 500) -> Environment:
    """:func:`repro.maps.environments.first_map_above` with this report's threshold."""
    return first_map_above(size, seed, crop_px, min_fraction, tries)


def setup(map_size: int, crop_px: int, seed: int, k: int, n_candidates: int, min_candidates: int) -> Setup:
    """The map (:func:`first_map`), ``n_candidates`` street cells as candidates and, among them,
    ``min_candidates`` for the exact minimum, both drawn with ``seed`` (one generator, in that
    order); their g by :func:`repro.engine.viewsheds.total_viewshed`."""
    env = first_map(map_size, seed, crop_px)
    h = env.heights
    cells = candidate_cells(h)
    rng = np.random.default_rng(seed)
    cand = cells[np.sort(rng.choice(len(cells), min(int(n_candidates), len(cells)), replace=False))]
    small = np.sort(rng.choice(len(cand), min(int(min_candidates), len(cand)), replace=False))
    table = total_viewshed(h, cand)
    return Setup(env=env, seed=int(seed), cells=cells, cand=cand, small=small, table=table,
                 E=np.minimum(table.astype(np.float64), env.top), k=int(k), weights=default_weights(k))


def describe_maps(s: Setup) -> str:
    """One line for the report's header: the map's source and seed, and the candidates' draw."""
    m, cp = s.env.heights.shape[0], s.env.meta["crop_px"]
    return (f"one map of the synthetic generator (`repro.maps.synthetic`, footprints at 1 m per pixel; a {cp} px crop "
            f"resampled to {m} x {m} cells, {cp / m:g} m per cell; building heights U(0, 1)), seed "
            f"{s.env.meta['seed']} (the first from seed {s.seed} with building fraction > {MIN_BUILDING_FRACTION:g}; "
            f"{s.env.n_buildings} buildings); candidates: {len(s.cand)} of its {len(s.cells)} street cells, and "
            f"{len(s.small)} of those for the exact minimum, drawn with seed {s.seed}.")


def _maps(s: Setup) -> str:
    return f"synthetic, seed {s.env.meta['seed']}"


# --------------------------------------------------------------------------------------------
# Propositions 3.1 and 3.2 (and the condition on the weights)
# --------------------------------------------------------------------------------------------


def weight_cases(k: int) -> dict:
    """The weightings counted: name -> (k,) float64 weights. ``non-increasing`` (the default,
    1, 1/2, 1/4, ...), ``constant`` (all 1: non-increasing too) and ``increasing`` (the default
    reversed: the proposition's condition broken)."""
    w = default_weights(k)
    return {"non-increasing": w, "constant": np.ones(int(k)), "increasing": w[::-1].copy()}


def weights_text(w) -> str:
    """Weights as the paper writes them: ``(1, 1/2, 1/4)``."""
    return "(" + ", ".join(str(Fraction(float(x)).limit_denominator(1000)) for x in w) + ")"


def _non_increasing(w) -> bool:
    return bool(np.all(np.diff(np.asarray(w, dtype=float)) <= 0))


def check_reference(viol: dict) -> None:
    """A guard: the production kernels' values must equal the float64 sorting reference to
    rounding in every weighting (``agrees_with_reference``); a ReproError otherwise, since the
    violation counts would then not be the kernels' truth."""
    bad = [name for name, v in viol.items() if not v["agrees_with_reference"]]
    if bad:
        raise ReproError(f"the coverage kernels disagree with the float64 reference for the {', '.join(bad)} "
                         "weights: the violation counts cannot be trusted")


def propositions(table: np.ndarray, k: int, trials: int, seed: int) -> dict:
    """Violations of Propositions 3.1 and 3.2 for each of :func:`weight_cases`, counted by the
    production kernels on ``trials`` random (A within B, z outside B) drawn with ``seed``
    (:func:`repro.placement.theory.violation_counts`; ``table``: (n, M, N) float32 g of the candidates).

    Returns name -> the counts dict, with ``weights`` ((k,) float64) added; checked by
    :func:`check_reference`."""
    out = {}
    for name, w in weight_cases(k).items():
        out[name] = {"weights": w, **bd.violation_counts(table, w, trials, seed)}
    check_reference(out)
    return out


def violations_frame(viol: dict) -> pd.DataFrame:
    """The counts as a table, one row per weighting (volumes in domain units)."""
    rows = {name: {"weights": weights_text(v["weights"]), "trials": v["trials"],
                   "monotone violations": v["monotone_violations"],
                   "submodular violations": v["submodular_violations"],
                   "largest G_k(z, B) - G_k(z, A) (volume)": v["worst_submodular"],
                   "largest difference from the float64 reference (volume)": v["reference_gain_difference"],
                   "kernels agree with the reference": v["agrees_with_reference"]} for name, v in viol.items()}
    return pd.DataFrame(rows).T.rename_axis("weights w")


def monotone_status(viol: dict) -> str:
    """prop-monotone: 'reproduced' when no weighting (all have w_i >= 0) shows a monotonicity
    violation, else 'not reproduced'."""
    return "reproduced" if sum(v["monotone_violations"] for v in viol.values()) == 0 else "not reproduced"


def submodular_status(viol: dict) -> str:
    """prop-submodular: 'reproduced' when no weighting with non-increasing weights shows a
    submodularity violation, else 'not reproduced' (a ReproError when none is non-increasing)."""
    dec = [v for v in viol.values() if _non_increasing(v["weights"])]
    if not dec:
        raise ReproError("the submodularity claim needs a weighting with non-increasing weights")
    return "reproduced" if sum(v["submodular_violations"] for v in dec) == 0 else "not reproduced"


def other_weights_status(viol: dict) -> str:
    """other-weights (its plan): 'not reproduced' when constant weights give a submodularity
    violation (they are non-increasing: a bug); else 'reproduced' when increasing weights give
    some (> 0), 'inconclusive' when they give none in the trials (an existence not observed)."""
    if viol["constant"]["submodular_violations"] > 0:
        return "not reproduced"
    return "reproduced" if viol["increasing"]["submodular_violations"] > 0 else "inconclusive"


# --------------------------------------------------------------------------------------------
# The paper's table
# --------------------------------------------------------------------------------------------


def paper_table(paper: dict = PAPER_TABLE) -> dict:
    """The guarantee 1 - exp(-(1 - eps)) at l = n for each eps of ``paper`` ({eps: float})."""
    return bd.bound_table(paper)


def table_frame(tab: dict, paper: dict = PAPER_TABLE) -> pd.DataFrame:
    """The paper's values beside the formula's, by eps."""
    return pd.DataFrame({"paper": paper, "1 - exp(-(1 - eps))": tab}).rename_axis("eps")


def table_status(tab: dict, paper: dict = PAPER_TABLE) -> str:
    """bound-table: 'reproduced' when the formula rounds to the paper's value at 4 decimals for
    every eps, else 'differs'."""
    return "reproduced" if all(round(tab[e], 4) == paper[e] for e in paper) else "differs"


# --------------------------------------------------------------------------------------------
# Theorem 3.1 against the exact optimum
# --------------------------------------------------------------------------------------------


@dataclass
class Theorem:
    """Greedy's f_k(P_n) against the exact f_k(P*_l).

    Attributes
    ----------
    n_pieces : int, pieces of free space seen by the same candidates
    optima : {l: :func:`repro.placement.theory.max_coverage` result} for l = 1..l_max
    checks : {(eps, seed): :func:`repro.placement.theory.check_bound` result}: ``ratio``, ``bound`` and
        ``margin`` are (n_max, len(proven l)) float64, dimensionless
    proven_l : list of int, the l whose optimum is proven (the others: ``excluded``, {l: why})
    min_margin : float, the smallest ratio - guarantee over all checks (nan: none proven)
    min_ratio_at_n_eq_l : float, the smallest f_k(P_n) / f_k(P*_n) (nan: none)
    eps_values, n_max, l_max, time_limit : the parameters; seconds : the solver's wall time
    """

    n_pieces: int
    optima: dict
    checks: dict
    proven_l: list
    excluded: dict
    min_margin: float
    min_ratio_at_n_eq_l: float
    eps_values: list
    n_max: int
    l_max: int
    time_limit: float
    seconds: float


def theorem(s: Setup, l_max: int, n_max: int, eps_values, time_limit: float, seeds=GREEDY_SEEDS) -> Theorem:
    """The exact optimum for l = 1..``l_max`` (each solve under ``time_limit`` seconds) and greedy
    for n = 1..``n_max`` sensors with each eps of ``eps_values`` and each of ``seeds``; every
    ratio against the guarantee (:func:`repro.placement.theory.check_bound`, proven optima only)."""
    t0 = time.perf_counter()
    sees, vol = bd.pieces(s.E, s.heights, s.env.top)
    opt = {l: bd.max_coverage(sees, vol, s.weights, l, time_limit=time_limit) for l in range(1, int(l_max) + 1)}
    seconds = time.perf_counter() - t0
    pr = Problem.build(s.heights, s.k, candidates=s.cand, top=s.env.top)
    checks = {}
    for eps in eps_values:
        for seed in seeds:
            r = place(pr, "greedy", eps=eps, target=1.0, max_sensors=n_max, seed=seed)
            f_greedy = bd.objective_trace(r.coverage, s.weights, pr.free_volume)
            checks[(float(eps), int(seed))] = bd.check_bound(f_greedy, opt, eps)
    c0 = next(iter(checks.values()))
    proven = [int(l) for l in c0["l"]]
    margins = [c["min_margin"] for c in checks.values() if c["holds"] is not None]
    at_n = [float(c["ratio"][l - 1, j]) for c in checks.values() for j, l in enumerate(c["l"]) if l <= len(c["n"])]
    return Theorem(n_pieces=len(vol), optima=opt, checks=checks, proven_l=proven, excluded=dict(c0["excluded"]),
                   min_margin=min(margins) if margins else float("nan"),
                   min_ratio_at_n_eq_l=min(at_n) if at_n else float("nan"), eps_values=[float(e) for e in eps_values],
                   n_max=int(n_max), l_max=int(l_max), time_limit=float(time_limit), seconds=seconds)


def theorem_status(checks: dict) -> str:
    """bound-theorem (its plan): 'not reproduced' when any check finds a ratio below the
    guarantee, 'inconclusive' when no optimum was proven (nothing to check against), else
    'reproduced'. ``checks``: (eps, seed) -> a dict whose ``holds`` is True, False or None (no
    proven optimum), as :func:`repro.placement.theory.check_bound` gives."""
    holds = [c["holds"] for c in checks.values()]
    if any(h is False for h in holds):
        return "not reproduced"
    if all(h is None for h in holds):
        return "inconclusive"
    return "reproduced"


def describe_theorem(t: Theorem) -> str:
    """What the solver proved, what was excluded and why, and the smallest margins."""
    lines = [f"{t.n_pieces} pieces; exact optima for l = 1..{t.l_max} in {t.seconds:.1f} s: {len(t.proven_l)} proven "
             f"optimal (l = {', '.join(map(str, t.proven_l)) or 'none'}), {len(t.excluded)} excluded."]
    lines += [f"l = {l}: {why}, excluded." for l, why in t.excluded.items()]
    if t.proven_l:
        lines.append(f"Smallest margin (ratio - guarantee) over the grid: {t.min_margin:.4f}; smallest ratio at "
                     f"n = l: {t.min_ratio_at_n_eq_l:.4f} (the guarantee there is {bd.greedy_bound(1, 1, 0.0):.4f} "
                     "at eps = 0).")
    return "\n\n".join(lines)


def figure_theorem(t: Theorem) -> Figure:
    """Left: every measured ratio f_k(P_n) / f_k(P*_l) against its guarantee (all must lie above
    the diagonal). Right: the margin ratio - guarantee on the (l, n) grid for the first eps and
    seed. A figure that says so when no optimum was proven."""
    fig = Figure(figsize=(11, 4.4), layout="constrained")
    if not t.proven_l:
        ax = fig.add_subplot()
        ax.text(0.5, 0.5, f"no l <= {t.l_max} proven optimal within {t.time_limit:g} s: nothing to compare",
                ha="center", va="center")
        ax.set_axis_off()
        return fig
    ax0, ax1 = fig.subplots(1, 2)
    for (eps, seed), c in t.checks.items():
        ax0.scatter(c["bound"].ravel(), c["ratio"].ravel(), s=10, alpha=0.6,
                    label=rf"$\epsilon$ = {eps:g}, seed {seed}")
    hi = max(1.0, max(float(c["ratio"].max()) for c in t.checks.values()))
    ax0.plot([0, 1], [0, 1], "k:", lw=0.8, label="ratio = guarantee")
    ax0.set_xlim(0, 1)
    ax0.set_ylim(0, hi * 1.05)
    ax0.set_xlabel(r"guarantee $1 - e^{-(1-\epsilon)\,n/l}$ (dimensionless)")
    ax0.set_ylabel(r"measured $f_k(P_n)\,/\,f_k(P^*_l)$ (dimensionless)")
    ax0.set_title("Theorem 3.1: every point must lie above the diagonal")
    ax0.legend(fontsize=7)
    (eps, seed), c0 = next(iter(t.checks.items()))
    ls = c0["l"]
    im = ax1.imshow(c0["margin"], origin="lower", cmap="viridis", aspect="auto",
                    extent=[0.5, len(ls) + 0.5, 0.5, len(c0["n"]) + 0.5])
    ax1.set_xticks(range(1, len(ls) + 1), [str(l) for l in ls])
    fig.colorbar(im, ax=ax1, label=r"margin: ratio $-$ guarantee (dimensionless)")
    ax1.set_xlabel(r"$l$ (optimal sensors; proven optima only)")
    ax1.set_ylabel(r"$n$ (greedy sensors)")
    ax1.set_title(rf"margin above the guarantee, $\epsilon$ = {eps:g}, seed {seed}")
    return fig


# --------------------------------------------------------------------------------------------
# The fewest sensors for a coverage target
# --------------------------------------------------------------------------------------------


@dataclass
class MinSensors:
    """The exact fewest sensors for order-k coverage against greedy's count.

    Attributes
    ----------
    n_candidates : int, the smaller candidate subset's size
    k : int
    min_target : float, the target as a fraction of ``reach``
    reach : float, the order-k volume all the subset's candidates reach together (domain units)
    free_volume : float, V_free (domain units)
    goal : float, the target as a fraction of V_free: min_target * reach / V_free
    best : :func:`repro.placement.theory.min_sensors` result; n_greedy : int or None (not reached)
    comparison : :func:`repro.placement.theory.check_min_sensors` result; seconds : the solver's wall time
    """

    n_candidates: int
    k: int
    min_target: float
    reach: float
    free_volume: float
    goal: float
    best: dict
    n_greedy: int | None
    comparison: dict
    seconds: float


def min_sensors(s: Setup, min_target: float, time_limit: float) -> MinSensors:
    """The fewest of the ``s.small`` candidates whose order-k coverage reaches ``min_target`` of
    what they all reach together at order k (exact, under ``time_limit`` seconds), and the
    sensors greedy (eps = 0) needs for the same target. A ReproError if greedy needs fewer than
    a proven minimum (a bug, not a finding)."""
    sub = s.cand[s.small]
    sees, vol = bd.pieces(s.E[s.small], s.heights, s.env.top)
    reach = float(vol[sees.sum(axis=1) >= s.k].sum())
    t0 = time.perf_counter()
    best = bd.min_sensors(sees, vol, s.k, min_target * reach, time_limit=time_limit)
    seconds = time.perf_counter() - t0
    pr = Problem.build(s.heights, s.k, candidates=sub, top=s.env.top)
    goal = min_target * reach / pr.free_volume
    g = place(pr, "greedy", eps=0.0, target=min(goal * (1 + 1e-9), 1.0), max_sensors=len(sub), seed=0)
    n_greedy = g.sensors_needed(goal * (1 - 1e-9))
    cmp = bd.check_min_sensors(best, n_greedy)
    if cmp["holds"] is False:
        raise ReproError(f"greedy's count is below the proven minimum: {cmp['note']}")
    return MinSensors(n_candidates=len(sub), k=s.k, min_target=float(min_target), reach=reach,
                      free_volume=float(pr.free_volume), goal=float(goal), best=best, n_greedy=n_greedy,
                      comparison=cmp, seconds=seconds)


def min_sensors_frame(m: MinSensors) -> pd.DataFrame:
    """The comparison as a table, the target spelt out: ``min_target`` is a fraction of the
    order-k volume all the candidates reach together."""
    c = m.comparison
    rows = {
        "candidates": m.n_candidates,
        f"min_target: the fraction of what all {m.n_candidates} candidates reach together at order {m.k}": m.min_target,
        f"what they reach together at order {m.k} (% of free volume)": round(100 * m.reach / m.free_volume, 2),
        f"target: min_target x that (order-{m.k} coverage, % of free volume)": round(100 * m.goal, 2),
        "exact minimum (sensors)": c["exact"] if c["checked"] else "excluded (not proven)",
        "proven optimal": m.best["optimal"],
        "greedy, eps = 0 (sensors)": "not reached" if m.n_greedy is None else m.n_greedy,
        "solver (s)": round(m.seconds, 1),
    }
    return pd.Series(rows, dtype=object).to_frame("value")


# --------------------------------------------------------------------------------------------
# Claims
# --------------------------------------------------------------------------------------------


def claims(s: Setup, viol: dict, tab: dict, t: Theorem) -> list[dict]:
    """The report's claim rows: prop-monotone, prop-submodular, other-weights, bound-table and
    bound-theorem, each with its computed status."""
    maps = _maps(s)
    n_mono = sum(v["monotone_violations"] for v in viol.values())
    n_trials = sum(v["trials"] for v in viol.values())
    dec = [v for v in viol.values() if _non_increasing(v["weights"])]
    n_dec = sum(v["submodular_violations"] for v in dec)
    const, inc = viol["constant"], viol["increasing"]
    rows = [
        claim("prop-monotone", "If w_i >= 0 for all 1 <= i <= k, then f_k(A) <= f_k(B) for all countable sets A "
              "within B", "monotone", f"{n_mono} violations in {n_trials} random (A, B) pairs, {len(viol)} "
              "weightings (production kernels)", monotone_status(viol), REPORT, maps=maps),
        claim("prop-submodular", "If w_{i+1} <= w_i for all 1 <= i <= k-1, then G_k(z, A) >= G_k(z, B)",
              "submodular for non-increasing w",
              f"{n_dec} violations in {sum(v['trials'] for v in dec)} trials with non-increasing w; "
              f"{inc['submodular_violations']} of {inc['trials']} with increasing w (the condition matters); "
              "production kernels", submodular_status(viol), REPORT, maps=maps),
        claim("other-weights", "If w_{i+1} <= w_i for all 1 <= i <= k-1, then G_k(z, A) >= G_k(z, B) [the "
              "condition the proof needs]", "constant w allowed; the condition is used in the proof",
              f"constant w {weights_text(const['weights'])}: {const['submodular_violations']} violations in "
              f"{const['trials']} trials; increasing w {weights_text(inc['weights'])}: "
              f"{inc['submodular_violations']} of {inc['trials']} (largest G_k(z, B) - G_k(z, A) "
              f"{inc['worst_submodular']:.3g})", other_weights_status(viol), REPORT, maps=maps),
        claim("bound-table", "f_k(P_n)/f_k(P*_l) [at l = n]: 0.6321, 0.6284, 0.6133 for eps = 0, 0.01, 0.05",
              ", ".join(f"{v:.4f}" for v in PAPER_TABLE.values()), ", ".join(f"{tab[e]:.4f}" for e in PAPER_TABLE),
              table_status(tab), REPORT, maps="none (a formula)"),
    ]
    note = f"{s.heights.shape[0]}^2 map, {len(s.cand)} candidates" + (
        f"; excluded (not proven optimal within {t.time_limit:g} s): l = {', '.join(map(str, t.excluded))}"
        if t.excluded else "")
    status = theorem_status(t.checks)
    if status == "inconclusive":
        text = f"not checked: no l <= {t.l_max} proven optimal within the time limit"
    else:
        bad = sum(int((c["margin"] < -1e-9).sum()) for c in t.checks.values() if c["holds"] is not None)
        text = (f"{'holds' if status == 'reproduced' else f'fails at {bad} (n, l, eps, seed)'} on n <= {t.n_max}, "
                f"l in {{{', '.join(map(str, t.proven_l))}}}, eps in {t.eps_values} against the proven exact optimum; "
                f"smallest margin {t.min_margin:.3f}; smallest f_k(P_n)/f_k(P*_n) {t.min_ratio_at_n_eq_l:.3f}")
    rows.append(claim("bound-theorem", "f_k(P_n) >= (1 - e^{-(1-eps) n/l}) f_k(P*_l)", "holds for all n, l", text,
                      status, REPORT, note, maps=maps))
    # the rows in the order of the registry
    order = ["prop-monotone", "prop-submodular", "bound-table", "bound-theorem", "other-weights"]
    return sorted(rows, key=lambda r: order.index(r["id"]))


def extent(s: Setup, t: Theorem) -> str:
    """The theorem check's real extent in words, from the run: the map (size, seed), the
    candidates out of its street cells, the greedy counts and the proven optima's l
    (``one 32 x 32 map (seed 3), 40 of its 672 street cells as candidates, n <= 12, l <= 6``)."""
    m = s.heights.shape[0]
    proven = (f", l <= {t.l_max} ({len(t.proven_l)} proven optimal)" if len(t.proven_l) != t.l_max
              else f", l <= {t.l_max}")
    return (f"one {m} x {m} map (seed {s.env.meta['seed']}), {len(s.cand)} of its {len(s.cells)} street cells as "
            f"candidates, n <= {t.n_max}{proven}")


def facts(s: Setup, t: Theorem) -> dict:
    """What the report's rows rest on, for the index's banner: ``map`` (its size, ``32 x 32``) and
    ``extent`` (:func:`extent`)."""
    m = s.heights.shape[0]
    return {"map": f"{m} x {m}", "extent": extent(s, t)}
