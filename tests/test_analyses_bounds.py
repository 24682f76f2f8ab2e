"""repro.analyses.bounds: the verdicts flip with the evidence (synthetic inputs), and on a tiny map
the exact optima and minima agree with brute force over all subsets."""

import itertools

import numpy as np
import pytest

from repro.analyses import REGISTRY
from repro.analyses import bounds as A
from repro.engine.objective import objective, order_volumes, psi_of
from repro.base.errors import ReproError


def _viol(dec=0, const=0, inc=5, mono=0, agree=True):
    w = A.weight_cases(3)

    def one(name, sub):
        return {"weights": w[name], "trials": 10, "monotone_violations": mono if name == "increasing" else 0,
                "submodular_violations": sub, "worst_submodular": 0.1 * sub, "reference_gain_difference": 0.0,
                "agrees_with_reference": agree}

    return {"non-increasing": one("non-increasing", dec), "constant": one("constant", const),
            "increasing": one("increasing", inc)}


# --------------------------------------------------------------------------------------------
# Verdicts on synthetic evidence
# --------------------------------------------------------------------------------------------


def test_monotone_status_flips_with_one_violation():
    assert A.monotone_status(_viol()) == "reproduced"
    assert A.monotone_status(_viol(mono=1)) == "not reproduced"


def test_submodular_status_counts_only_non_increasing_weights():
    assert A.submodular_status(_viol(inc=50)) == "reproduced"  # the condition broken: not the claim's case
    assert A.submodular_status(_viol(dec=1)) == "not reproduced"
    assert A.submodular_status(_viol(const=1)) == "not reproduced"  # constant weights are non-increasing
    with pytest.raises(ReproError, match="non-increasing"):
        A.submodular_status({"increasing": _viol()["increasing"]})


@pytest.mark.parametrize("const, inc, status", [(0, 3, "reproduced"), (0, 0, "inconclusive"),
                                                (2, 3, "not reproduced"), (2, 0, "not reproduced")])
def test_other_weights_status(const, inc, status):
    assert A.other_weights_status(_viol(const=const, inc=inc)) == status


def test_table_status_flips_when_a_value_differs():
    tab = A.paper_table()
    assert A.table_status(tab) == "reproduced"
    assert A.table_status(tab, {**A.PAPER_TABLE, 0.05: 0.6134}) == "differs"
    assert tab[0.0] == pytest.approx(1 - np.exp(-1)) and tab[0.05] == pytest.approx(1 - np.exp(-0.95))
    frame = A.table_frame(tab)
    assert list(frame.columns) == ["paper", "1 - exp(-(1 - eps))"] and frame.index.name == "eps"


@pytest.mark.parametrize("holds, status", [([True, True], "reproduced"), ([True, False], "not reproduced"),
                                           ([None, None], "inconclusive"), ([None, True], "reproduced"),
                                           ([None, False], "not reproduced")])
def test_theorem_status(holds, status):
    assert A.theorem_status({(0.0, i): {"holds": h} for i, h in enumerate(holds)}) == status


def test_check_reference_stops_the_report_when_kernels_disagree():
    A.check_reference(_viol())
    with pytest.raises(ReproError, match="disagree"):
        A.check_reference(_viol(agree=False))


def test_weights_as_the_paper_writes_them():
    cases = A.weight_cases(3)
    assert list(cases) == ["non-increasing", "constant", "increasing"]
    assert [A.weights_text(w) for w in cases.values()] == ["(1, 1/2, 1/4)", "(1, 1, 1)", "(1/4, 1/2, 1)"]


# --------------------------------------------------------------------------------------------
# A tiny map, against brute force
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny():
    return A.setup(16, 32, 1, 3, 8, 6)


def _f(s, subset, w):
    """f_k of a subset of the candidates, by the production kernels (float32 g)."""
    psi = psi_of(s.table[list(subset)], len(w), 1.0, shape=s.heights.shape)
    return objective(psi, w, 1.0)


def test_setup_draws_a_seeded_subset_of_street_cells(tiny):
    s = tiny
    assert s.env.building_fraction > A.MIN_BUILDING_FRACTION and s.env.meta["seed"] >= 1
    assert s.cand.shape == (8, 2) and (s.heights[s.cand[:, 0], s.cand[:, 1]] == 0).all()
    assert len({tuple(c) for c in s.cand}) == 8
    assert s.small.shape == (6,) and len(set(s.small)) == 6 and (np.diff(s.small) > 0).all() and s.small.max() < 8
    assert s.table.shape == (8, 16, 16) and s.table.dtype == np.float32
    assert s.E.dtype == np.float64 and s.E.max() <= 1.0
    again = A.setup(16, 32, 1, 3, 8, 6)
    np.testing.assert_array_equal(again.cand, s.cand)
    np.testing.assert_array_equal(again.small, s.small)
    line = A.describe_maps(s)
    assert f"seed {s.env.meta['seed']}" in line and "synthetic" in line and "8 of its" in line


def test_propositions_on_the_tiny_map(tiny):
    v = A.propositions(tiny.table, 3, 40, 0)
    assert v["non-increasing"]["submodular_violations"] == 0 and v["constant"]["submodular_violations"] == 0
    assert all(x["monotone_violations"] == 0 and x["trials"] == 40 for x in v.values())
    frame = A.violations_frame(v)
    assert list(frame.index) == ["non-increasing", "constant", "increasing"]
    assert frame.loc["increasing", "weights"] == "(1/4, 1/2, 1)"
    assert frame.loc["constant", "submodular violations"] == 0


def test_theorem_optima_equal_brute_force_and_greedy_starts_optimal(tiny):
    t = A.theorem(tiny, 2, 3, [0.0], 30, seeds=(0,))
    assert t.proven_l == [1, 2] and not t.excluded
    w = tiny.weights
    for l in (1, 2):
        best = max(_f(tiny, c, w) for c in itertools.combinations(range(8), l))
        assert t.optima[l]["f"] == pytest.approx(best, rel=1e-5)
    c = t.checks[(0.0, 0)]
    assert c["ratio"].shape == (3, 2)
    assert c["ratio"][0, 0] == pytest.approx(1.0, rel=1e-5)  # greedy's first sensor is the best single one
    assert t.min_margin == pytest.approx(float(c["margin"].min()))
    assert t.min_ratio_at_n_eq_l == pytest.approx(min(c["ratio"][0, 0], c["ratio"][1, 1]))
    assert "2 proven optimal" in A.describe_theorem(t)
    fig = A.figure_theorem(t)
    scatter, grid, bar = fig.axes
    assert r"$f_k(P_n)\,/\,f_k(P^*_l)$" in scatter.get_ylabel() and "guarantee" in scatter.get_xlabel()
    assert grid.get_xlabel().startswith("$l$") and grid.get_ylabel().startswith("$n$")
    assert "margin" in bar.get_ylabel()
    im = grid.images[0]
    assert im.get_clim() == pytest.approx((c["margin"].min(), c["margin"].max()))  # the scale shows the data
    rows = A.claims(tiny, _viol(), A.paper_table(), t)
    theorem_row = next(r for r in rows if r["id"] == "bound-theorem")
    assert theorem_row["status"] == "reproduced" and "l in {1, 2}" in theorem_row["reproduced"]


def test_theorem_without_a_proven_optimum_is_inconclusive(tiny):
    t = A.theorem(tiny, 1, 2, [0.0], 30, seeds=(0,))
    t.optima = {1: {"optimal": False, "f": 0.1, "message": "not proven optimal within the time limit"}}
    from repro.placement import theory as bd

    t.checks = {(0.0, 0): bd.check_bound(np.array([0.1, 0.2]), t.optima, 0.0)}
    t.proven_l, t.excluded = [], {1: "not proven optimal within the time limit"}
    row = next(r for r in A.claims(tiny, _viol(), A.paper_table(), t) if r["id"] == "bound-theorem")
    assert row["status"] == "inconclusive" and "not checked" in row["reproduced"] and "excluded" in row["note"]
    fig = A.figure_theorem(t)
    assert len(fig.axes) == 1 and "no l <= 1 proven optimal" in fig.axes[0].texts[0].get_text()


def test_min_sensors_equals_brute_force(tiny):
    m = A.min_sensors(tiny, 0.9, 30)
    sub = list(tiny.small)
    assert m.n_candidates == 6 and m.best["optimal"]
    # brute force: the order-3 volume of every subset of the small candidates (production kernels)
    vol = {c: order_volumes(psi_of(tiny.table[[sub[i] for i in c]], 3, 1.0, shape=(16, 16)))[2]
           for n in range(0, 7) for c in itertools.combinations(range(6), n)}
    assert m.reach == pytest.approx(vol[tuple(range(6))], rel=1e-5)
    need = min(len(c) for c, v in vol.items() if v >= 0.9 * m.reach * (1 + 1e-6))
    assert m.best["n"] == need
    assert m.n_greedy is not None and m.n_greedy >= need and m.comparison["checked"]
    assert m.goal == pytest.approx(0.9 * m.reach / m.free_volume)
    frame = A.min_sensors_frame(m)
    assert any("min_target" in i and "reach together at order 3" in i for i in frame.index)
    assert frame.loc["exact minimum (sensors)", "value"] == need


def test_claims_cover_the_registry_and_flip_with_the_evidence(tiny):
    t = A.theorem(tiny, 1, 2, [0.0], 30, seeds=(0,))
    rows = A.claims(tiny, _viol(), A.paper_table(), t)
    assert [r["id"] for r in rows] == [c.id for c in REGISTRY["bounds"].claims]
    st = {r["id"]: r["status"] for r in rows}
    assert set(st.values()) == {"reproduced"}
    assert next(r for r in rows if r["id"] == "bound-table")["maps"] == "none (a formula)"
    st = {r["id"]: r["status"] for r in A.claims(tiny, _viol(const=1), A.paper_table(), t)}
    assert st["other-weights"] == st["prop-submodular"] == "not reproduced" and st["prop-monotone"] == "reproduced"
    st = {r["id"]: r["status"] for r in A.claims(tiny, _viol(inc=0), A.paper_table(), t)}
    assert st["other-weights"] == "inconclusive" and st["prop-submodular"] == "reproduced"
    row = next(r for r in A.claims(tiny, _viol(inc=7), A.paper_table(), t) if r["id"] == "other-weights")
    assert "(1, 1, 1): 0 violations in 10" in row["reproduced"] and "(1/4, 1/2, 1): 7 of 10" in row["reproduced"]


def test_facts_state_the_theorem_checks_real_extent(tiny):
    t = A.theorem(tiny, 2, 3, [0.0], 30, seeds=(0,))
    f = A.facts(tiny, t)
    assert f["map"] == "16 x 16"
    assert f["extent"] == (f"one 16 x 16 map (seed {tiny.env.meta['seed']}), 8 of its {len(tiny.cells)} street cells "
                           "as candidates, n <= 3, l <= 2")
    t.proven_l = [1]  # one of the two not proven: said so
    assert A.extent(tiny, t).endswith("l <= 2 (1 proven optimal)")


# --------------------------------------------------------------------------------------------
# The plan's rules: one case for every status of each decision table
# --------------------------------------------------------------------------------------------

RULE_CASES = {
    "prop-monotone": [("reproduced", dict(viol=_viol())), ("not reproduced", dict(viol=_viol(mono=1)))],
    "prop-submodular": [("reproduced", dict(viol=_viol())), ("not reproduced", dict(viol=_viol(dec=1)))],
    "bound-table": [("reproduced", dict(tab={0.0: 0.63212, 0.01: 0.62843, 0.05: 0.61326})),
                    ("differs", dict(tab={0.0: 0.63212, 0.01: 0.62843, 0.05: 0.6139}))],
    "bound-theorem": [("reproduced", dict(checks={(0.0, 0): {"holds": True}, (0.0, 1): {"holds": None}})),
                      ("not reproduced", dict(checks={(0.0, 0): {"holds": True}, (0.0, 1): {"holds": False}})),
                      ("inconclusive", dict(checks={(0.0, 0): {"holds": None}}))],
    "other-weights": [("reproduced", dict(viol=_viol(const=0, inc=4))),
                      ("not reproduced", dict(viol=_viol(const=1, inc=4))),
                      ("inconclusive", dict(viol=_viol(const=0, inc=0)))],
}

# RULE_CASES: tests/test_plan.py calls each plan's rule with each case and checks that the cases reach every
# status of its decision table.
