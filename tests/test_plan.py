"""The analysis plan: every judged claim has one, it names only the profile's plan values, its
rule resolves, the unit tests reach every status of its decision table (RULE_CASES of the
tests/test_analyses_*.py files), and docs/analysis-plan.md is the plan rendered with the
default profile's values."""

import importlib.util
from pathlib import Path

import pytest
import yaml

from repro.analyses import ANALYSES, REAL_SUFFIX
from repro.analyses.claims import STATUSES
from repro.analyses.plan import PLAN_KEYS, Plan, fill, plan_keys_of, plan_values, resolve
from repro.analyses.plan_doc import plan_markdown, plan_rows

ROOT = Path(__file__).parents[1]
DEFAULT = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())

SPECS = [c for a in ANALYSES for c in a.claims]
JUDGED = [c for c in SPECS if c.cls != "assumption" and not c.id.endswith(REAL_SUFFIX)]


def _rule_cases() -> dict:
    out = {}
    for f in sorted(Path(__file__).parent.glob("test_analyses_*.py")):
        spec = importlib.util.spec_from_file_location(f"_plan_cases_{f.stem}", f)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        for cid, cases in getattr(mod, "RULE_CASES", {}).items():
            assert cid not in out, f"{cid}: RULE_CASES in two test files"
            out[cid] = cases
    return out


CASES = _rule_cases()


def test_the_default_profile_holds_every_plan_value_and_no_other():
    assert set(DEFAULT["plan"]) == set(PLAN_KEYS)
    plan_values(DEFAULT)
    with pytest.raises(ValueError, match="missing keys"):
        plan_values({"plan": {"alpha": 0.05}})
    with pytest.raises(ValueError, match="unknown keys"):
        plan_values({"plan": dict(DEFAULT["plan"], margin=3)})


@pytest.mark.parametrize("spec", JUDGED, ids=lambda c: c.id)
def test_every_judged_claim_has_a_plan_whose_statuses_the_tests_reach(spec):
    assert isinstance(spec.plan, Plan), f"{spec.id}: no plan"
    plan_keys_of(spec.plan)
    assert set(spec.plan.statuses()) <= set(STATUSES)
    assert len(spec.plan.statuses()) >= 2, f"{spec.id}: a rule must be able to fail"
    rule = resolve(spec.plan.rule)
    assert callable(rule)
    cases = CASES.get(spec.id)
    assert cases, f"{spec.id}: no RULE_CASES in tests/test_analyses_*.py"
    assert {s for s, _ in cases} == set(spec.plan.statuses()), \
        f"{spec.id}: the tests reach {sorted({s for s, _ in cases})}, the plan {sorted(spec.plan.statuses())}"
    for status, kwargs in cases:
        assert rule(**kwargs) == status, f"{spec.id}: {kwargs} gives {rule(**kwargs)!r}, expected {status!r}"


def test_every_row_has_a_plan_entry_and_an_assumption_is_never_judged():
    for c in SPECS:
        if c.id.endswith(REAL_SUFFIX):
            continue  # a second population of its first row's claim: the same entry
        assert isinstance(c.plan, Plan), c.id
        if c.cls == "assumption":
            assert c.plan.statuses() == ("assumption",) and resolve(c.plan.rule)() == "assumption", c.id


def test_fill_reads_the_profile_values_and_a_typo_in_a_plan_is_refused():
    assert fill("alpha {alpha}, ratio {equivalence_ratio}", DEFAULT["plan"]) == "alpha 0.05, ratio 1.25"
    bad = Plan(hypothesis="{alhpa}", contrary="", population="", statistic="", test="", decision=(), rule="repro.x:y")
    with pytest.raises(ValueError, match="unknown keys"):
        plan_keys_of(bad)
    with pytest.raises(ValueError):
        resolve("os:system")


def test_the_plan_document_is_the_plan_rendered_with_the_default_values():
    doc = ROOT / "docs" / "analysis-plan.md"
    assert doc.read_text() == plan_markdown(DEFAULT["plan"], DEFAULT["profile"]), \
        "docs/analysis-plan.md is stale: run `repro report plan --out docs/analysis-plan.md`"


def test_changing_a_value_changes_the_document_and_every_row_names_its_claim():
    rows = plan_rows(DEFAULT["plan"])
    assert {r["id"] for r in rows} == {c.id for c in SPECS if c.plan is not None}
    other = plan_markdown(dict(DEFAULT["plan"], equivalence_ratio=1.1))
    assert "1.1" in other and other != plan_markdown(DEFAULT["plan"])


def test_the_index_counts_a_twin_once_and_links_each_row_to_its_plan_entry(tmp_path):
    from repro.analyses import reporting as report

    st = {"profile": "ci", "commit": "abc", "date": "2026-12-23 00:00 UTC"}
    rows = [report.claim("study-alg2", "w", "p", "r1", "reproduced", "study.html", "n1"),
            report.claim("study-alg2-real", "w", "p", "r2", "not reproduced", "study.html", "n2")]
    assert [r["id"] for r in report.merge_twins(rows)] == ["study-alg2"]
    assert report.merge_twins(rows[1:])[0]["id"] == "study-alg2-real"  # alone, a twin stays a row
    out = tmp_path / "index.html"
    report.render_index(rows, out, st, [], plan=DEFAULT["plan"])
    page = out.read_text()
    row = page[page.index("<tr class=reproduced id=study-alg2>"):]
    row = row[:row.index("</tr>")]
    assert "real squares: <b>not reproduced</b>" in row and "href=#plan-study-alg2" in row
    assert "id=study-alg2-real" not in page
    assert "<h2 id=plan>Appendix: the analysis plan</h2>" in page and "id=plan-study-alg2" in page
    assert "equivalence_ratio = 1.25" in page


def test_repro_report_plan_writes_the_document_and_refuses_bad_params(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "plan.md"
    r = subprocess.run([sys.executable, "-m", "repro", "report", "plan", "--out", str(out)], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert out.read_text() == (ROOT / "docs" / "analysis-plan.md").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text("plan: {alpha: 0.05}\n")
    out2 = tmp_path / "plan2.md"
    r = subprocess.run([sys.executable, "-m", "repro", "report", "plan", "--params", str(bad), "--out", str(out2)],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "missing keys" in r.stderr
    assert not out2.exists()
