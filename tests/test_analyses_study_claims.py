"""repro.analyses.study_claims: every rule of the study's claims reaches each status of its plan
(inputs built to reach it), and the claims on synthetic study tables follow the evidence: an
equivalence that holds, a difference beyond the margin, a counterexample to Algorithm 2's
guarantee, a population that cannot stall."""

import numpy as np
import pytest
import yaml
from pathlib import Path

from repro.analyses import study as A
from repro.analyses import study_claims as C

from test_analyses_study import both, fake_maps, fake_tables

PLAN = yaml.safe_load((Path(__file__).parents[1] / "params" / "default.yaml").read_text())["plan"]

_EQ = dict(alpha=0.05, min_untied=6)

#: claim id -> [(status, keyword arguments of the plan's rule)]: every status of its decision table
RULE_CASES = {
    "study-70": [("reproduced", dict(p_equivalent=0.001, p_beyond=1.0, untied=30, **_EQ)),
                 ("reproduced at reduced scale", dict(p_equivalent=0.001, p_beyond=1.0, untied=20, ratio=0.4, **_EQ)),
                 ("not reproduced", dict(p_equivalent=0.9, p_beyond=0.001, untied=30, **_EQ)),
                 ("contrary at reduced scale", dict(p_equivalent=0.9, p_beyond=0.001, untied=10, ratio=0.2, **_EQ)),
                 ("inconclusive", dict(p_equivalent=0.2, p_beyond=0.3, untied=30, **_EQ))],
    "study-alg2": [("reproduced", dict(p_equivalent=0.01, p_beyond=0.9, untied=40, **_EQ)),
                   ("reproduced at reduced scale", dict(p_equivalent=0.01, p_beyond=0.9, untied=12, ratio=0.3, **_EQ)),
                   ("not reproduced", dict(p_equivalent=0.6, p_beyond=0.004, untied=40, **_EQ)),
                   ("contrary at reduced scale", dict(p_equivalent=0.6, p_beyond=0.004, untied=12, ratio=0.3, **_EQ)),
                   ("inconclusive", dict(p_equivalent=0.001, p_beyond=1.0, untied=5, **_EQ))],
    "study-90-random": [("reproduced", dict(p_for=1e-6, p_against=1.0, p_equivalent=1.0, untied=30, **_EQ)),
                        ("reproduced at reduced scale", dict(p_for=1e-4, p_against=1.0, p_equivalent=1.0, untied=12,
                                                             ratio=0.24, **_EQ)),
                        ("not reproduced", dict(p_for=0.4, p_against=0.5, p_equivalent=0.001, untied=30, **_EQ)),
                        ("contrary at reduced scale", dict(p_for=0.9, p_against=0.01, p_equivalent=1.0, untied=12,
                                                           ratio=0.24, **_EQ)),
                        ("inconclusive", dict(p_for=0.03, p_against=1.0, p_equivalent=1.0, untied=4, **_EQ)),
                        ("inconclusive", dict(p_for=0.2, p_against=0.6, p_equivalent=0.3, untied=30, **_EQ))],
    "street-restriction": [("reproduced", dict(p_for=1e-4, p_against=1.0, p_equivalent=1.0, untied=20, **_EQ)),
                           ("reproduced at reduced scale", dict(p_for=1e-4, p_against=1.0, p_equivalent=1.0,
                                                                untied=12, ratio=0.2, **_EQ)),
                           ("not reproduced", dict(p_for=1.0, p_against=1e-3, p_equivalent=1.0, untied=20, **_EQ)),
                           ("contrary at reduced scale", dict(p_for=0.5, p_against=0.5, p_equivalent=0.01, untied=12,
                                                              ratio=0.2, **_EQ)),
                           ("inconclusive", dict(p_for=0.02, p_against=1.0, p_equivalent=1.0, untied=3, **_EQ))],
    "study-under-100": [("reproduced", dict(p_majority=1e-5, p_minority=1.0, iqr_low=1.0, iqr_high=5.0, alpha=0.05)),
                        ("reproduced at reduced scale", dict(p_majority=1e-3, p_minority=1.0, iqr_low=1.0,
                                                             iqr_high=5.0, alpha=0.05, ratio=0.2)),
                        ("not reproduced", dict(p_majority=1e-5, p_minority=1.0, iqr_low=-6.0, iqr_high=-1.0,
                                                alpha=0.05)),
                        ("contrary at reduced scale", dict(p_majority=0.9, p_minority=0.01, iqr_low=1.0, iqr_high=5.0,
                                                           alpha=0.05, ratio=0.2)),
                        ("inconclusive", dict(p_majority=0.3, p_minority=0.4, iqr_low=1.0, iqr_high=5.0, alpha=0.05)),
                        ("inconclusive", dict(p_majority=1e-5, p_minority=1.0, iqr_low=1.0, iqr_high=5.0, alpha=0.05,
                                              censored=0.3))],
    "study-consistent": [("reproduced", dict(intervals=[(0.5, 4.0, 0.0), (1.0, 3.0, 0.1)])),
                         ("reproduced at reduced scale", dict(intervals=[(0.5, 4.0, 0.0), (1.0, 3.0, 0.0)], ratio=0.3)),
                         ("not reproduced", dict(intervals=[(0.5, 4.0, 0.0), (-3.0, -0.5, 0.0)])),
                         ("contrary at reduced scale", dict(intervals=[(-3.0, -0.5, 0.0)], ratio=0.3)),
                         ("inconclusive", dict(intervals=[(0.5, 4.0, 0.0), (-1.0, 2.0, 0.0)])),
                         ("inconclusive", dict(intervals=[(0.5, 4.0, 0.4)]))],
    "alg2-stopping": [("reproduced", dict(guarantee_runs=50, counterexamples=0)),
                      ("not reproduced", dict(guarantee_runs=50, counterexamples=1)),
                      ("inconclusive", dict(guarantee_runs=0, counterexamples=0))],
    "premature-saturation": [("reproduced", dict(observed=2, contrary=1, capable=5)),
                             ("not reproduced", dict(observed=2, contrary=2, capable=5)),
                             ("inconclusive", dict(observed=0, contrary=0, capable=0)),
                             ("inconclusive", dict(observed=0, contrary=0, capable=4))],
}

# RULE_CASES: tests/test_plan.py calls each plan's rule with each case and checks that the cases reach every
# status of its decision table.


def test_rules_refuse_impossible_evidence():
    with pytest.raises(ValueError):
        C.status_alg2_stopping(guarantee_runs=1, counterexamples=2)
    with pytest.raises(ValueError):
        C.status_saturation(observed=1, contrary=2, capable=1)
    with pytest.raises(ValueError):  # significant both ways
        C.status_street(p_for=0.01, p_against=0.01, p_equivalent=1.0, untied=20, alpha=0.05, min_untied=6)


def _study(lazy, par, rnd, anywhere=None, stop_par=None, ceiling=None):
    n = len(lazy)
    maps = fake_maps([0.2] * n)
    parts = [fake_tables(maps, {"lazy": lazy, "random": rnd}, ceiling=ceiling),
             fake_tables(maps, {"parallel": par}, stop=stop_par, ceiling=ceiling)]
    if anywhere is not None:
        parts.append(fake_tables(maps, {"lazy": anywhere}, where="anywhere"))
    s, t = both(*parts)
    s["duplicates"] = 0
    return A.analyse(s, t, maps, max_sensors=200)


def _rows(res):
    return {r["id"]: r for r in C.claims(res, PLAN)}


def test_equivalent_methods_give_reproduced_and_a_doubling_beyond_the_margin_gives_not_reproduced():
    rng = np.random.default_rng(0)
    lazy = [int(x) for x in rng.integers(15, 40, 30)]
    same = [x + int(d) for x, d in zip(lazy, rng.integers(-1, 2, 30))]
    rows = _rows(_study(lazy, same, [2 * x for x in lazy], anywhere=[x - 4 for x in lazy]))
    assert rows["study-alg2"]["status"] == "reproduced"
    assert rows["study-90-random"]["status"] == "reproduced"
    assert rows["street-restriction"]["status"] == "reproduced"
    rows = _rows(_study(lazy, [2 * x for x in lazy], [2 * x for x in lazy], anywhere=[x + 3 for x in lazy]))
    assert rows["study-alg2"]["status"] == "not reproduced"  # beyond the margin: never reproduced
    assert rows["street-restriction"]["status"] == "not reproduced"
    assert "Holm" in rows["study-alg2"]["reproduced"] and "Holm family" in rows["study-alg2"]["note"]


def test_a_run_whose_sequences_met_their_goal_short_of_the_target_refutes_the_guarantee():
    lazy = list(range(10, 30))
    par = list(lazy)
    par[3] = None  # never reached: its sequences ended ('sequences_done')
    stops = ["sequences_done"] * len(lazy)
    rows = _rows(_study(lazy, par, [x + 5 for x in lazy], stop_par=stops))
    assert rows["alg2-stopping"]["status"] == "not reproduced"
    assert "1 of 20" in rows["alg2-stopping"]["reproduced"]
    rows = _rows(_study(lazy, list(lazy), [x + 5 for x in lazy]))
    assert rows["alg2-stopping"]["status"] == "reproduced"


def test_a_population_that_cannot_stall_is_inconclusive_not_contrary():
    lazy = list(range(10, 30))
    rows = _rows(_study(lazy, lazy, [x + 5 for x in lazy], anywhere=lazy))
    row = rows["premature-saturation"]
    assert row["status"] == "inconclusive" and "no map of this population can stall" in row["reproduced"]


def test_the_real_twins_carry_the_suffix_and_the_population_sentence():
    lazy = list(range(10, 30))
    res = _study(lazy, lazy, [x + 5 for x in lazy], anywhere=lazy)
    rows = C.claims(res, PLAN, real=True, population="does not match the paper's dataset")
    assert all(r["id"].endswith("-real") for r in rows)
    assert all("does not match the paper's dataset" in r["note"] for r in rows)
    side = C.side_by_side(C.claims(res, PLAN) + rows)
    assert list(side.index) == list(C.STUDY_IDS)
