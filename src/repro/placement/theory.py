"""The paper's theory, checked: monotonicity and submodularity of f_k, the greedy bound
``f_k(P_n) >= (1 - exp(-(1 - eps) n / l)) f_k(P*_l)``, and exact optima to compare with.

Exact optima come from a mixed-integer program (scipy.optimize.milp, HiGHS). The free space is cut
exactly, not on a voxel grid: in each column the candidates' visibility heights e_x split
``(heights, top]`` into intervals, each seen by exactly the candidates whose e_x lies below it;
intervals seen by the same set of candidates are merged into one "piece" with their total
volume. With y_x the binary choice of candidate x and c_{s,i} in [0, 1] the credit of piece s at
order i:

* max f_k over |P| = l:  max sum_s vol_s sum_i w_i c_{s,i}  s.t.  sum_i c_{s,i} <= sum_{x sees s} y_x,
  sum_x y_x = l. With non-increasing weights the best credits fill the orders in turn, so the
  continuous c are exact: c_{s,i} = 1 iff at least i chosen sensors see s.
* min |P| with order-k coverage >= target: min sum_x y_x  s.t.  k b_s <= sum_{x sees s} y_x,
  sum_s vol_s b_s >= target V_free, b_s binary.

Only proven optima count. The solver runs under a time limit; a solution it has not proven optimal
understates max f_k (and overstates min |P|), so :func:`check_bound` and :func:`check_min_sensors`
take the solver's result dicts, leave out every entry whose ``optimal`` is False and say which.
The proposition counts (:func:`violation_counts`) run the production kernels of
:mod:`repro.engine.objective`; a float64 sorting reference only cross-checks them.
"""

from __future__ import annotations

import numpy as np

from repro.base.errors import ReproError
from repro.engine import objective as cv

__all__ = [
    "bound_table",
    "greedy_bound",
    "violation_counts",
    "pieces",
    "max_coverage",
    "min_sensors",
    "objective_trace",
    "greedy_ratio_grid",
    "proven_optima",
    "check_bound",
    "check_min_sensors",
]


def greedy_bound(n, l, eps: float = 0.0):
    """The theorem's guarantee ``1 - exp(-(1 - eps) n / l)`` (broadcasts)."""
    return 1.0 - np.exp(-(1.0 - eps) * np.asarray(n, dtype=float) / np.asarray(l, dtype=float))


def bound_table(eps_values=(0.0, 0.01, 0.05)) -> dict:
    """The paper's table: the guarantee at l = n for each eps (paper: 0.6321, 0.6284, 0.6133)."""
    return {float(e): float(greedy_bound(1, 1, e)) for e in eps_values}


def _f_sorted(E: np.ndarray, subset, weights, top: float, area: float) -> float:
    """f_k by sorting, in float64: E (n, M, N) holds e_x = min(g_x, top). An independent reference,
    used only to cross-check the production kernels."""
    k = len(weights)
    vals = np.full((max(k, len(subset)),) + E.shape[1:], top)
    if len(subset):
        vals[: len(subset)] = E[np.asarray(subset, dtype=np.int64)]
    psi = np.sort(vals, axis=0)[:k]
    return float(np.dot(weights, area * np.sum(top - psi, axis=(1, 2))))


_U32 = 2.0**-24  # float32 unit roundoff


def violation_counts(table: np.ndarray, weights, trials: int, seed: int, max_set: int = 12, top: float = 1.0) -> dict:
    """Count violations of Propositions 1 and 2 on random A within B and random z outside B,
    computed by the production code (:mod:`repro.engine.objective`: ``psi_of``, ``objective``,
    ``gains_from_table``), so that a bug in those kernels shows as a violation.

    Parameters
    ----------
    table : (n, M, N) g of n candidates (float32, as :func:`repro.engine.viewsheds.total_viewshed` gives;
        other float dtypes are rounded to float32, as every kernel does)
    weights : (k,) weights of f_k
    trials : number of random (A, B, z)
    seed : int
    max_set : largest |B| (at most n - 1, so that some z lies outside B)

    A difference counts as a violation when it exceeds the rounding the kernels can make: f_k from
    :func:`repro.engine.objective.objective` is summed in float64 (allowance 1e-12 of the map's volume); a
    gain G_k from :func:`repro.engine.objective.gains_from_table` sums float32 terms along a map row, so
    its allowance is ``(N + 1) * 2^-24 * (G_k(z, A) + G_k(z, B))`` plus the same 1e-12.

    Returns
    -------
    dict: trials, monotone_violations (f(A) > f(B)), submodular_violations (G(z, A) < G(z, B)),
    worst_monotone, worst_submodular (largest f(A) - f(B) and G(z, B) - G(z, A), volume units;
    <= 0 when none), and the cross-check against an independent float64 reference (sorting the
    e_x): reference_f_difference, reference_gain_difference (largest absolute differences) and
    agrees_with_reference (every difference within the rounding allowance above).
    """
    w = cv.check_weights(weights)
    k = len(w)
    g32 = np.ascontiguousarray(table, dtype=np.float32)
    if g32.ndim != 3:
        raise ReproError("violation_counts needs the g of the candidates as an (n, M, N) array")
    n, shape = g32.shape[0], g32.shape[1:]
    if n < 2:
        raise ReproError("violation_counts needs at least 2 candidates")
    t32 = float(np.float32(top))
    E = np.minimum(g32.astype(np.float64), t32)  # the reference's e_x, from the same float32 g
    rng = np.random.default_rng(seed)
    area = cv.cell_area(shape)
    scale = area * g32[0].size * t32
    n_cols = shape[1]
    top_set = max(1, min(int(max_set), n - 1))
    mono = sub = 0
    worst_m = worst_s = -np.inf
    ref_f = ref_g = 0.0
    agrees = True
    for _ in range(int(trials)):
        B = rng.choice(n, int(rng.integers(1, top_set + 1)), replace=False)
        A = B[: int(rng.integers(0, len(B) + 1))]
        outside = np.setdiff1d(np.arange(n), B)
        z = int(outside[rng.integers(len(outside))])
        psi_A = cv.psi_of(g32[A], k, top, shape=shape)
        psi_B = psi_A.copy()
        for x in B[len(A):]:  # B = A + the rest
            cv.insert(psi_B, g32[x], top)
        fA, fB = cv.objective(psi_A, w, top), cv.objective(psi_B, w, top)
        gA = float(cv.gains_from_table(g32, psi_A, top, idx=[z])[0] @ w)
        gB = float(cv.gains_from_table(g32, psi_B, top, idx=[z])[0] @ w)
        tol_f = 1e-12 * scale
        tol_g = (n_cols + 1) * _U32 * (abs(gA) + abs(gB)) + tol_f
        worst_m = max(worst_m, fA - fB)
        worst_s = max(worst_s, gB - gA)
        mono += fA - fB > tol_f
        sub += gB - gA > tol_g
        # the float64 reference: the same quantities by sorting, to float rounding
        rA, rB = _f_sorted(E, A, w, t32, area), _f_sorted(E, B, w, t32, area)
        rgA = _f_sorted(E, np.append(A, z), w, t32, area) - rA
        rgB = _f_sorted(E, np.append(B, z), w, t32, area) - rB
        df = max(abs(fA - rA), abs(fB - rB))
        dg = max(abs(gA - rgA), abs(gB - rgB))
        ref_f, ref_g = max(ref_f, df), max(ref_g, dg)
        agrees &= df <= tol_f and dg <= (n_cols + 1) * _U32 * (abs(rgA) + abs(rgB)) + 2 * tol_f
    return {"trials": int(trials), "monotone_violations": int(mono), "submodular_violations": int(sub),
            "worst_monotone": float(worst_m), "worst_submodular": float(worst_s),
            "reference_f_difference": float(ref_f), "reference_gain_difference": float(ref_g),
            "agrees_with_reference": bool(agrees)}


# --------------------------------------------------------------------------------------------
# Exact optima
# --------------------------------------------------------------------------------------------


def pieces(E: np.ndarray, heights: np.ndarray, top: float = 1.0):
    """Cut the free space into pieces seen by the same candidates.

    Returns (sees, vol): ``sees`` bool (n_pieces, n) whether candidate x sees piece s, ``vol``
    (n_pieces,) float64 volumes in domain units. Space no candidate sees is left out.
    """
    n = E.shape[0]
    area = 1.0 / max(heights.shape) ** 2
    acc: dict[bytes, float] = {}
    keys: dict[bytes, np.ndarray] = {}
    flat = E.reshape(n, -1)
    for col in range(flat.shape[1]):
        e = flat[:, col]
        order = np.argsort(e, kind="stable")
        ev = e[order]
        upper = np.append(ev[1:], top)
        seen = np.zeros(n, dtype=bool)
        for j in range(n):
            seen[order[j]] = True
            length = upper[j] - ev[j]
            if length <= 0:
                continue
            key = np.packbits(seen).tobytes()
            if key not in acc:
                acc[key] = 0.0
                keys[key] = seen.copy()
            acc[key] += area * length
    if not acc:
        return np.zeros((0, n), dtype=bool), np.zeros(0)
    order = list(acc)
    return np.array([keys[s] for s in order]), np.array([acc[s] for s in order])


def _milp(c, integrality, bounds, constraints, time_limit, mip_rel_gap):
    """Solve; returns (res, proven): ``proven`` is HiGHS's status 0 (optimal, here with the gap
    tolerance ``mip_rel_gap``, 0 by default). A time or iteration limit (status 1) is not an error:
    the caller gets the incumbent, if any, marked not optimal. Infeasible or unbounded is."""
    from scipy.optimize import milp

    res = milp(c, integrality=integrality, bounds=bounds, constraints=constraints,
               options={"time_limit": float(time_limit), "disp": False, "mip_rel_gap": float(mip_rel_gap)})
    if res.status not in (0, 1):
        raise ReproError(f"the exact optimum was not found: {res.message}")
    return res, res.status == 0 and res.x is not None


def _not_proven(res, time_limit) -> str:
    return (f"not proven optimal within the time limit of {float(time_limit):g} s"
            + ("" if res.x is not None else ", no solution found") + f" ({res.message})")


def max_coverage(sees: np.ndarray, vol: np.ndarray, weights, l: int, time_limit: float = 120.0,
                 mip_rel_gap: float = 0.0) -> dict:
    """max f_k(P) over |P| = l, exactly.

    Returns {f, sensors (candidate ids), optimal, gap, dual_bound, message}. ``optimal`` is True
    only for a solution HiGHS proved optimal (status 0, relative gap <= ``mip_rel_gap``). When the
    time limit stops it first, ``optimal`` is False and ``f`` is the incumbent's value (it
    understates the optimum, possibly by far) or None when there is none: such a result must not
    stand in for f_k(P*_l) (:func:`check_bound` refuses it).
    """
    from scipy.optimize import Bounds, LinearConstraint
    from scipy.sparse import csr_matrix, hstack, identity, kron

    w = np.asarray(weights, dtype=float)
    if np.any(np.diff(w) > 0):
        raise ReproError("max_coverage needs non-increasing weights (the continuous credits are exact only then)")
    n_s, n = sees.shape
    k = len(w)
    if not 1 <= l <= n:
        raise ReproError(f"l must be in 1..{n}, got {l}")
    # variables: y (n), then c (n_s * k, piece-major)
    cost = np.concatenate([np.zeros(n), -(vol[:, None] * w[None, :]).ravel()])
    A_cover = hstack([-csr_matrix(sees.astype(float)), kron(identity(n_s), np.ones((1, k)))]).tocsr()
    A_card = csr_matrix(np.concatenate([np.ones(n), np.zeros(n_s * k)])[None, :])
    cons = [LinearConstraint(A_cover, -np.inf, 0.0), LinearConstraint(A_card, l, l)]
    integ = np.concatenate([np.ones(n), np.zeros(n_s * k)])
    res, proven = _milp(cost, integ, Bounds(0, 1), cons, time_limit, mip_rel_gap)
    dual = getattr(res, "mip_dual_bound", None)
    out = {"f": None, "sensors": [], "optimal": bool(proven), "gap": float(getattr(res, "mip_gap", 0.0) or 0.0),
           "dual_bound": None if dual is None or not np.isfinite(dual) else float(-dual),
           "message": "proven optimal" if proven else _not_proven(res, time_limit)}
    if res.x is not None:
        y = np.round(res.x[:n]).astype(bool)
        out.update(f=float(-res.fun), sensors=np.flatnonzero(y).tolist())
    return out


def min_sensors(sees: np.ndarray, vol: np.ndarray, k: int, target_volume: float, time_limit: float = 120.0,
                mip_rel_gap: float = 0.0) -> dict:
    """The fewest sensors whose order-k coverage reaches ``target_volume``, exactly.

    Returns {n, sensors, optimal, message}; raises ReproError when the target is out of reach.
    ``optimal`` is True only for a proven optimum; otherwise ``n`` is the incumbent's count (an
    upper bound on the minimum) or None, and :func:`check_min_sensors` leaves it out.
    """
    from scipy.optimize import Bounds, LinearConstraint
    from scipy.sparse import csr_matrix, diags, hstack

    n_s, n = sees.shape
    reach = float(vol[sees.sum(axis=1) >= k].sum())
    if reach < target_volume:
        raise ReproError(f"order-{k} coverage of {target_volume:.4g} is out of reach (all candidates: {reach:.4g})")
    cost = np.concatenate([np.ones(n), np.zeros(n_s)])
    A_cover = hstack([-csr_matrix(sees.astype(float)), diags(np.full(n_s, float(k)))]).tocsr()
    A_vol = csr_matrix(np.concatenate([np.zeros(n), vol])[None, :])
    cons = [LinearConstraint(A_cover, -np.inf, 0.0), LinearConstraint(A_vol, target_volume, np.inf)]
    res, proven = _milp(cost, np.ones(n + n_s), Bounds(0, 1), cons, time_limit, mip_rel_gap)
    out = {"n": None, "sensors": [], "optimal": bool(proven),
           "message": "proven optimal" if proven else _not_proven(res, time_limit)}
    if res.x is not None:
        y = np.round(res.x[:n]).astype(bool)
        out.update(n=int(y.sum()), sensors=np.flatnonzero(y).tolist())
    return out


def _solution(v, what: str) -> dict:
    if not (isinstance(v, dict) and "optimal" in v):
        raise ReproError(
            f"{what} needs the result dicts of the exact solver (with 'optimal'), got {type(v).__name__}: "
            "a bare value cannot say whether it is a proven optimum"
        )
    return v


def proven_optima(f_opt: dict) -> tuple[dict, dict]:
    """Split {l: max_coverage result} into ({l: f*} proven optimal, {l: why excluded} the rest)."""
    proven, excluded = {}, {}
    for l in sorted(f_opt):
        o = _solution(f_opt[l], "the bound check")
        if o["optimal"] and o.get("f") is not None:
            proven[l] = float(o["f"])
        else:
            excluded[l] = o.get("message") or "not proven optimal"
    return proven, excluded


def greedy_ratio_grid(f_greedy: np.ndarray, f_opt: dict) -> dict:
    """ratio[n, l] = f_k(P_n) / f_k(P*_l) for n = 1..len(f_greedy) and the l of ``f_opt``
    ({l: max_coverage result}) whose optimum is proven; the others are listed in ``excluded``
    ({l: why}) and take no part."""
    proven, excluded = proven_optima(f_opt)
    ls = sorted(proven)
    f_greedy = np.asarray(f_greedy, dtype=float)
    ratio = np.array([[f_greedy[n - 1] / proven[l] for l in ls] for n in range(1, len(f_greedy) + 1)])
    return {"n": list(range(1, len(f_greedy) + 1)), "l": ls, "ratio": ratio.reshape(len(f_greedy), len(ls)),
            "excluded": excluded}


def objective_trace(coverage: list, weights, free_volume: float) -> np.ndarray:
    """f_k after each step of a placement, from its order-1..k coverage fractions."""
    return free_volume * np.asarray(coverage, dtype=float) @ np.asarray(weights, dtype=float)


def check_bound(f_greedy, f_opt: dict, eps: float) -> dict:
    """Does the measured ratio stay above the guarantee on the whole grid? Returns the margins.

    ``f_opt`` maps l to the :func:`max_coverage` result (a dict with ``optimal``; bare numbers are
    refused). Only proven optima are compared: a time-limited incumbent understates f_k(P*_l) and
    would make the bound easier to meet. The others are returned in ``excluded`` ({l: why});
    ``holds`` is None (not checked) when no l is proven.
    """
    grid = greedy_ratio_grid(f_greedy, f_opt)
    n = np.array(grid["n"])[:, None]
    l = np.array(grid["l"], dtype=float)[None, :]
    bound = greedy_bound(n, l, eps)
    margin = grid["ratio"] - bound
    checked = margin.size > 0
    return {**grid, "bound": bound, "margin": margin, "min_margin": float(margin.min()) if checked else float("nan"),
            "holds": bool(margin.min() >= -1e-9) if checked else None, "n_checked_l": len(grid["l"]),
            "n_excluded_l": len(grid["excluded"])}


def check_min_sensors(best: dict, n_greedy) -> dict:
    """Greedy's count against the exact minimum (a :func:`min_sensors` result), when proven.

    Returns {checked, holds, exact, greedy, note}: ``checked`` False (and ``holds`` None) when the
    minimum is not proven optimal, since an incumbent's count only bounds the minimum from above;
    ``holds`` is whether greedy reached the target with at least the exact minimum (greedy that
    did not reach it fails)."""
    b = _solution(best, "the comparison with the exact minimum")
    if not b["optimal"] or b.get("n") is None:
        return {"checked": False, "holds": None, "exact": None, "greedy": n_greedy,
                "note": f"exact minimum {b.get('message') or 'not proven optimal'}: excluded"}
    ok = n_greedy is not None and int(n_greedy) >= int(b["n"])
    return {"checked": True, "holds": bool(ok), "exact": int(b["n"]), "greedy": n_greedy,
            "note": f"exact minimum {b['n']} (proven optimal), greedy {n_greedy}"}
