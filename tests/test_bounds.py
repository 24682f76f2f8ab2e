"""The theory checks: exact optima against brute force, only proven optima in the bound checks,
and the proposition counts run by the production kernels."""

import itertools

import numba
import numpy as np
import pytest

from conftest import blocky_map
from repro.placement import theory as bd
from repro.engine import objective as cv
from repro.base.errors import ReproError
from repro.placement.problem import Problem, place
from repro.engine.viewsheds import candidate_cells, total_viewshed

K = 3
W = cv.default_weights(K)


def _instance(size, n_cand, seed):
    h = blocky_map(size, seed)
    cells = candidate_cells(h)
    rng = np.random.default_rng(seed)
    cand = cells[np.sort(rng.choice(len(cells), n_cand, replace=False))]
    table = total_viewshed(h, cand)
    return h, cand, table


@pytest.fixture(scope="module")
def tiny():
    """8 candidates on a 12 x 12 map: small enough to enumerate every subset."""
    h, cand, table = _instance(12, 8, 0)
    E = np.minimum(table.astype(np.float64), 1.0)
    sees, vol = bd.pieces(E, h)
    return h, cand, table, sees, vol


def _f(table, subset):
    """f_k by the production kernels."""
    return cv.objective(cv.psi_of(table[list(subset)], K, shape=table.shape[1:]), W)


# --------------------------------------------------------------------------------------------
# Exact optima against enumeration
# --------------------------------------------------------------------------------------------


def test_max_coverage_is_the_brute_force_optimum_and_beats_greedy(tiny):
    h, cand, table, sees, vol = tiny
    n = len(cand)
    pr = Problem.build(h, K, candidates=cand)
    g = place(pr, "greedy", eps=0.0, target=1.0, max_sensors=3, seed=0)
    fg = bd.objective_trace(g.coverage, W, pr.free_volume)
    opt = {}
    for l in (1, 2, 3):
        o = bd.max_coverage(sees, vol, W, l, time_limit=60)
        assert o["optimal"] and o["message"] == "proven optimal"
        brute = max(_f(table, S) for S in itertools.combinations(range(n), l))
        assert o["f"] == pytest.approx(brute, rel=1e-9, abs=1e-12)
        assert _f(table, o["sensors"]) == pytest.approx(brute, rel=1e-9)  # its sensors reach it
        assert len(o["sensors"]) == l
        assert o["f"] >= fg[l - 1] - 1e-12  # the optimum is at least greedy's value
        opt[l] = o
    assert opt[3]["f"] > fg[2] * (1 + 1e-4)  # on this map greedy's third sensor is not the optimum's
    c = bd.check_bound(fg, opt, 0.0)
    assert c["holds"] and c["l"] == [1, 2, 3] and not c["excluded"]
    assert np.all(np.diag(c["ratio"]) <= 1 + 1e-9)


def test_min_sensors_is_the_brute_force_minimum(tiny):
    h, cand, table, sees, vol = tiny
    n = len(cand)
    reach = float(vol[sees.sum(axis=1) >= K].sum())
    target = 0.9 * reach
    best = bd.min_sensors(sees, vol, K, target, time_limit=60)
    assert best["optimal"]
    order_k = lambda S: cv.order_volumes(cv.psi_of(table[list(S)], K, shape=table.shape[1:]))[-1]  # noqa: E731
    brute = next(m for m in range(K, n + 1)
                 if any(order_k(S) >= target * (1 - 1e-12) for S in itertools.combinations(range(n), m)))
    assert best["n"] == brute and order_k(best["sensors"]) >= target * (1 - 1e-9)
    pr = Problem.build(h, K, candidates=cand)
    goal = target / pr.free_volume
    g = place(pr, "greedy", eps=0.0, target=min(goal * (1 + 1e-9), 1.0), max_sensors=n, seed=0)
    c = bd.check_min_sensors(best, g.sensors_needed(goal * (1 - 1e-9)))
    assert c["checked"] and c["holds"] and c["exact"] == brute


# --------------------------------------------------------------------------------------------
# Only proven optima count
# --------------------------------------------------------------------------------------------


def test_check_bound_refuses_bare_values():
    with pytest.raises(ReproError, match="proven optimum"):
        bd.check_bound([0.5, 0.8], {1: 0.6, 2: 0.9}, 0.0)
    with pytest.raises(ReproError, match="proven optimum"):
        bd.check_min_sensors(4, 5)


def test_check_bound_excludes_unproven_optima():
    fg = [0.3, 0.5, 0.6]
    proven = {1: {"f": 1.0, "optimal": True}, 2: {"f": 1.2, "optimal": True}}
    # a time-limited incumbent far below the optimum: used, it would make every ratio look fine
    weak = {"f": 0.01, "optimal": False, "message": "not proven optimal within the time limit of 1 s"}
    c = bd.check_bound(fg, {**proven, 3: weak}, 0.0)
    assert c["l"] == [1, 2] and list(c["excluded"]) == [3] and "time limit" in c["excluded"][3]
    assert c["ratio"].shape == (3, 2) and c["n_checked_l"] == 2 and c["n_excluded_l"] == 1
    assert c["holds"] is False  # n = 1, l = 1: 0.3 < 1 - 1/e, against the proven optimum
    assert np.array_equal(c["ratio"], bd.check_bound(fg, proven, 0.0)["ratio"])
    # the violation is not hidden by a weak incumbent either
    good = bd.check_bound([0.7, 0.9, 1.0], {1: {"f": 1.0, "optimal": True}, 2: weak}, 0.0)
    assert good["holds"] is True and good["l"] == [1] and 2 in good["excluded"]
    none = bd.check_bound(fg, {2: weak, 3: {"f": None, "optimal": False}}, 0.0)
    assert none["holds"] is None and none["l"] == [] and sorted(none["excluded"]) == [2, 3]
    assert np.isnan(none["min_margin"])
    c = bd.check_min_sensors({"n": 3, "optimal": False, "message": "not proven optimal"}, 2)
    assert not c["checked"] and c["holds"] is None and "excluded" in c["note"]
    c = bd.check_min_sensors({"n": 3, "optimal": True}, 2)
    assert c["checked"] and c["holds"] is False  # greedy below a proven minimum: the check fails
    assert bd.check_min_sensors({"n": 3, "optimal": True}, None)["holds"] is False


def test_time_limited_solver_is_not_proven(monkeypatch):
    """The solver stopped by its time limit: the result says so, and the checks leave it out."""
    import scipy.optimize

    h, cand, table = _instance(16, 12, 2)
    E = np.minimum(table.astype(np.float64), 1.0)
    sees, vol = bd.pieces(E, h)
    real = scipy.optimize.milp

    def time_limited(*args, **kwargs):  # the incumbent HiGHS returns at its time limit
        res = real(*args, **kwargs)
        res.status, res.success, res.message = 1, False, "Time limit reached. (HiGHS Status 13)"
        return res

    monkeypatch.setattr(scipy.optimize, "milp", time_limited)
    o = bd.max_coverage(sees, vol, W, 2, time_limit=60)
    assert o["optimal"] is False and o["f"] is not None and "time limit" in o["message"]
    m = bd.min_sensors(sees, vol, K, 0.5 * float(vol[sees.sum(axis=1) >= K].sum()), time_limit=60)
    assert m["optimal"] is False and m["n"] is not None
    monkeypatch.undo()
    # a real run with a time limit far too short for HiGHS: no proof (and maybe no solution)
    short = bd.max_coverage(sees, vol, W, 3, time_limit=1e-6)
    assert short["optimal"] is False
    full = {1: bd.max_coverage(sees, vol, W, 1), 2: o, 3: short}
    assert full[1]["optimal"]
    c = bd.check_bound([full[1]["f"]] * 3, full, 0.0)
    assert c["l"] == [1] and sorted(c["excluded"]) == [2, 3]
    assert not bd.check_min_sensors(m, 10)["checked"]


# --------------------------------------------------------------------------------------------
# Propositions 1 and 2 by the production kernels
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def table20():
    return _instance(20, 20, 7)[2]


@pytest.fixture
def one_thread():
    """Many tiny kernel calls: one numba thread spares the parallel launch (same bits)."""
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)


def test_violation_counts(table20, one_thread):
    dec = bd.violation_counts(table20, W, 150, 0)
    assert dec["monotone_violations"] == 0 and dec["submodular_violations"] == 0
    assert dec["agrees_with_reference"] and dec["reference_gain_difference"] < 1e-6
    inc = bd.violation_counts(table20, W[::-1], 150, 0)
    assert inc["monotone_violations"] == 0 and inc["submodular_violations"] > 0
    assert inc["agrees_with_reference"] and inc["worst_submodular"] > 1e-3


def test_violation_counts_see_a_broken_kernel(table20, monkeypatch, one_thread):
    """The counts come from repro.engine.objective: break its gain kernel and they show it."""
    real_gains, real_objective = cv.gains_from_table, cv.objective

    def shifted(table, psi, top=1.0, idx=None):  # a kernel reading Psi one row off
        return real_gains(table, np.ascontiguousarray(np.roll(psi, 1, axis=1)), top, idx)

    monkeypatch.setattr(cv, "gains_from_table", shifted)
    bad = bd.violation_counts(table20, W, 150, 0)
    assert not bad["agrees_with_reference"] or bad["submodular_violations"] > 0
    monkeypatch.setattr(cv, "gains_from_table", real_gains)

    def drops_last_order(psi, weights, top=1.0):  # f_k that forgets Psi_k
        p = psi.copy()
        p[-1] = np.float32(top)
        return real_objective(p, weights, top)

    monkeypatch.setattr(cv, "objective", drops_last_order)
    bad = bd.violation_counts(table20, W, 150, 0)
    assert not bad["agrees_with_reference"]
