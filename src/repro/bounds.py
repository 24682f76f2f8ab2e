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
"""

from __future__ import annotations

import numpy as np

from repro.errors import ReproError

__all__ = [
    "bound_table",
    "greedy_bound",
    "violation_counts",
    "pieces",
    "max_coverage",
    "min_sensors",
    "objective_trace",
    "greedy_ratio_grid",
    "check_bound",
]


def greedy_bound(n, l, eps: float = 0.0):
    """The theorem's guarantee ``1 - exp(-(1 - eps) n / l)`` (broadcasts)."""
    return 1.0 - np.exp(-(1.0 - eps) * np.asarray(n, dtype=float) / np.asarray(l, dtype=float))


def bound_table(eps_values=(0.0, 0.01, 0.05)) -> dict:
    """The paper's table: the guarantee at l = n for each eps (paper: 0.6321, 0.6284, 0.6133)."""
    return {float(e): float(greedy_bound(1, 1, e)) for e in eps_values}


def _f_sorted(E: np.ndarray, subset, weights, top: float, area: float) -> float:
    """f_k by sorting, in float64: E (n, M, N) holds e_x = min(g_x, top)."""
    k = len(weights)
    vals = np.full((max(k, len(subset)),) + E.shape[1:], top)
    if len(subset):
        vals[: len(subset)] = E[np.asarray(subset, dtype=np.int64)]
    psi = np.sort(vals, axis=0)[:k]
    return float(np.dot(weights, area * np.sum(top - psi, axis=(1, 2))))


def violation_counts(E: np.ndarray, weights, trials: int, seed: int, max_set: int = 12, top: float = 1.0,
                     tol: float = 1e-12) -> dict:
    """Count violations of Propositions 1 and 2 on random A within B and random z.

    Parameters
    ----------
    E : (n, M, N) float64, e_x = min(g_x, top) of n candidates
    weights : (k,) weights of f_k
    trials : number of random (A, B, z)
    seed : int
    max_set : largest |B|
    tol : a violation is a difference beyond ``tol`` times V_free

    Returns
    -------
    dict: trials, monotone_violations (f(A) > f(B)), submodular_violations (G(z, A) < G(z, B)),
    worst_monotone, worst_submodular (largest violation, volume units; <= 0 when none).
    """
    w = np.asarray(weights, dtype=float)
    rng = np.random.default_rng(seed)
    n = E.shape[0]
    area = 1.0 / max(E.shape[1:]) ** 2
    scale = area * E[0].size * top
    mono = sub = 0
    worst_m = worst_s = -np.inf
    for _ in range(int(trials)):
        B = rng.choice(n, int(rng.integers(1, max_set + 1)), replace=False)
        A = B[: int(rng.integers(0, len(B) + 1))]
        z = int(rng.integers(n))
        fA, fB = _f_sorted(E, A, w, top, area), _f_sorted(E, B, w, top, area)
        gA = _f_sorted(E, np.append(A, z), w, top, area) - fA
        gB = _f_sorted(E, np.append(B, z), w, top, area) - fB
        worst_m = max(worst_m, fA - fB)
        worst_s = max(worst_s, gB - gA)
        mono += fA - fB > tol * scale
        sub += gB - gA > tol * scale
    return {"trials": int(trials), "monotone_violations": int(mono), "submodular_violations": int(sub),
            "worst_monotone": float(worst_m), "worst_submodular": float(worst_s)}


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


def _milp(c, integrality, bounds, constraints, time_limit):
    from scipy.optimize import milp

    res = milp(c, integrality=integrality, bounds=bounds, constraints=constraints,
               options={"time_limit": float(time_limit), "disp": False})
    if res.x is None:
        raise ReproError(f"the exact optimum was not found: {res.message}")
    return res


def max_coverage(sees: np.ndarray, vol: np.ndarray, weights, l: int, time_limit: float = 120.0) -> dict:
    """max f_k(P) over |P| = l, exactly. Returns {f, sensors (candidate ids), optimal (proven)}."""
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
    res = _milp(cost, integ, Bounds(0, 1), cons, time_limit)
    y = np.round(res.x[:n]).astype(bool)
    return {"f": float(-res.fun), "sensors": np.flatnonzero(y).tolist(), "optimal": res.status == 0,
            "gap": float(getattr(res, "mip_gap", 0.0) or 0.0)}


def min_sensors(sees: np.ndarray, vol: np.ndarray, k: int, target_volume: float, time_limit: float = 120.0) -> dict:
    """The fewest sensors whose order-k coverage reaches ``target_volume``, exactly.

    Returns {n, sensors, optimal}; raises ReproError when the target is out of reach.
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
    res = _milp(cost, np.ones(n + n_s), Bounds(0, 1), cons, time_limit)
    y = np.round(res.x[:n]).astype(bool)
    return {"n": int(y.sum()), "sensors": np.flatnonzero(y).tolist(), "optimal": res.status == 0}


def greedy_ratio_grid(f_greedy: np.ndarray, f_opt: dict) -> dict:
    """ratio[n, l] = f_k(P_n) / f_k(P*_l) for n = 1..len(f_greedy), l in f_opt (dict l -> f*)."""
    ls = sorted(f_opt)
    ratio = np.array([[f_greedy[n - 1] / f_opt[l] for l in ls] for n in range(1, len(f_greedy) + 1)])
    return {"n": list(range(1, len(f_greedy) + 1)), "l": ls, "ratio": ratio}


def objective_trace(coverage: list, weights, free_volume: float) -> np.ndarray:
    """f_k after each step of a placement, from its order-1..k coverage fractions."""
    return free_volume * np.asarray(coverage, dtype=float) @ np.asarray(weights, dtype=float)


def check_bound(f_greedy, f_opt: dict, eps: float) -> dict:
    """Does the measured ratio stay above the guarantee on the whole grid? Returns the margins."""
    grid = greedy_ratio_grid(np.asarray(f_greedy), f_opt)
    n = np.array(grid["n"])[:, None]
    l = np.array(grid["l"])[None, :]
    margin = grid["ratio"] - greedy_bound(n, l, eps)
    return {**grid, "bound": greedy_bound(n, l, eps), "margin": margin, "min_margin": float(margin.min()),
            "holds": bool(margin.min() >= -1e-9)}

