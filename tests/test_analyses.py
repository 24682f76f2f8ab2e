"""The analyses registry and the claims table built on it: every claim a notebook writes is
registered with its class, place in the paper and criterion; rows carry their report's stamp;
the index counts classes, explains statuses and marks reports older than their code."""

import html
import json
import re
import subprocess
from pathlib import Path

import pytest

from repro.analyses import reporting as report
from repro.analyses import (ANALYSES, CLASSES, DERIVED, INPUT_GROUPS, METHOD_LABELS, REAL_SUFFIX, REGISTRY, ClaimSpec,
                            analysis_of, claim_spec, method_label)
from repro.analyses.claims import example_status, fmt

ROOT = Path(__file__).resolve().parents[1]


def _notebook_claim_ids(name):
    """The claim ids written by an analysis: in its module (repro.analyses.<name>) and its notebook."""
    nb = json.loads((ROOT / "notebooks" / f"{name}.ipynb").read_text())
    src = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    for module in (ROOT / "src" / "repro" / "analyses" / f"{name}.py",
                   ROOT / "src" / "repro" / "analyses" / f"{name}_claims.py"):  # its verdicts, when apart
        if module.exists():
            src += "\n" + module.read_text()
    ids = set(re.findall(r'(?<![A-Za-z_])claim\(\s*"([a-z0-9-]+)"', src))
    for m in re.finditer(r"^[A-Z_]+_IDS = \(([^)]*)\)", src, re.M):  # a tuple of the ids it writes in a loop
        ids |= set(re.findall(r'"([a-z0-9-]+)"', m.group(1)))
    return ids


@pytest.mark.parametrize("name", list(REGISTRY))
def test_every_claim_a_notebook_writes_is_registered_with_its_analysis(name):
    ids = _notebook_claim_ids(name)
    assert ids, name
    if name == "study":  # each row also on the real footprints: claim("study-70" + sx, ...)
        ids |= {i + REAL_SUFFIX for i in ids}
    assert ids == {c.id for c in REGISTRY[name].claims}
    for cid in ids:
        assert analysis_of(cid).name == name
        assert claim_spec(cid).cls in CLASSES and claim_spec(cid).criterion and claim_spec(cid).where


def test_registry_lists_each_notebook_once_and_the_workflow_reads_it():
    names = [a.name for a in ANALYSES]
    assert len(names) == len(set(names))
    for a in ANALYSES:
        assert (ROOT / "notebooks" / f"{a.name}.ipynb").exists()
        assert a.threads in ("all", 1)
    assert "REGISTRY" in (ROOT / "rules" / "common.smk").read_text()
    smk = (ROOT / "rules" / "reports.smk").read_text()
    for group in INPUT_GROUPS:  # each input group has its files and its parameters in the workflow
        assert smk.count(f'"{group}"') >= 2, group  # in group_files and in group_params
    for name in DERIVED:
        assert f'"{name}":' in smk, name
    ids = [c.id for a in ANALYSES for c in a.claims]
    assert len(ids) == len(set(ids))
    with pytest.raises(ValueError, match="class must be one of"):
        ClaimSpec("x", "Figure 1", "anecdote", "none")


def test_claim_rows_join_the_registry_and_refuse_unregistered_ids():
    row = report.claim("study-70", "words", "no gap", "p = 0.3", "reproduced", "study.html", "note")
    spec = claim_spec("study-70")
    assert (row["class"], row["where"], row["criterion"]) == (spec.cls, spec.where, spec.criterion)
    assert row["maps"] == "synthetic" and row["class"] == "statistics over maps"
    assert report.claim("rooftop", "w", "p", "r", "reproduced", "examples.html", maps="real: Kotka")["maps"] == \
        "real: Kotka"
    with pytest.raises(ValueError, match="not registered"):
        report.claim("no-such-claim", "w", "p", "r", "reproduced", "x.html")
    with pytest.raises(ValueError, match="status must be one of"):
        report.claim("study-70", "w", "p", "r", "refuted", "study.html")


def test_stamps_live_apart_from_the_rows_and_come_back_with_them(tmp_path):
    rows = [report.claim("study-70", "w", "p", "r", "reproduced", "study.html"),
            report.claim("timing", "w", "p", "0.1 s", "reproduced", "surrogate.html", varies=True)]
    st = {"profile": "ci", "commit": "abc123", "date": "2026-12-15 00:00 UTC"}
    path = tmp_path / "claims" / "x.json"
    path.parent.mkdir()
    report.write_claims(path, rows, st)
    fixed = json.loads(path.read_text())
    assert "stamp" not in fixed[0] and "2026" not in path.read_text()  # the rows repeat bit for bit
    back = report.read_claims([path])
    assert [r["id"] for r in back] == ["study-70", "timing"] and all(r["stamp"] == st for r in back)
    assert report.stamp_path(path).name == "x.stamp.json"
    assert any(__import__("fnmatch").fnmatch("claims/x.stamp.json", p) for p in report.VARYING)


def test_index_counts_classes_explains_statuses_and_marks_stale_reports(tmp_path):
    st = {"profile": "ci", "commit": "abc123", "date": "2026-12-15 00:00 UTC"}
    rows = [dict(report.claim("study-70", "w", "p", "r", "reproduced", "study.html"), stamp=st),
            dict(report.claim("geometry", "w", "p", "r", "inconclusive", "geometry.html", "at 0.09 of the data"),
                 stamp=st),
            {"id": "map-scale", "claim": "w", "paper": "p", "reproduced": "r", "status": "assumption",
             "report": "calibration.html", "note": ""}]  # an older file without the registry's fields
    out = tmp_path / "index.html"
    report.render_index(rows, out, dict(st, commit="def456"), ["study.html"],
                        stale={"study.html": "rendered at abc123; since then 3 file(s) it depends on changed"})
    page = out.read_text()
    assert re.search(r"<tr class=inconclusive id=geometry>", page)
    assert "class: statistics over maps" in page and "assumption" in page
    # the counts by class (each class by status) come first, before the counts by status
    counts = page[page.index("<table class=counts>"):page.index("By status:")]
    assert "<tr><td>statistics over maps</td><td>" in counts and "<th>inconclusive</th>" in counts
    assert html.escape(claim_spec("map-scale").criterion) in page  # filled from the registry
    for meaning in report.STATUS_MEANING.values():
        assert html.escape(meaning) in page
    assert page.count("<small class=stale>stale</small>") == 1 and "older than the code" in page


def test_the_registry_class_wins_over_an_older_row_and_the_banner_states_the_scale(tmp_path):
    st = {"profile": "ci", "commit": "abc123", "date": "2026-12-15 00:00 UTC"}
    old = {"id": "synthetic-vs-real", "claim": "w", "paper": "p", "reproduced": "r", "status": "differs",
           "report": "calibration.html", "note": "", "class": "statistics over maps", "criterion": "none"}
    facts = {"study": {"synthetic": "50 maps from the generator", "real": "50 squares of Kotka", "heights": "U(0, 1)"},
             "surrogate": {"samples_trained": 1200, "paper_samples": 25202, "trained_ratio": 1200 / 25202,
                           "data_ratio": 0.09, "parameters": 780000, "param_ratio": 0.062, "epochs": 2,
                           "epoch_ratio": 2 / 30, "cpu_isa": "avx2 (dispatched: AVX2)"},
             "bounds": {"map": "32 x 32"}}
    lines = report.banner(facts, "Some CPU, 2 cores")
    text = " ".join(lines)
    for words in ("50 maps from the generator", "50 squares of Kotka", "1,200 samples each (at most 0.048", "0.062",
                  "32 x 32", "U(0, 1)", "Some CPU, 2 cores", "avx2"):
        assert words in text, words
    assert report.banner({}, None) == []  # no facts, no sentence
    out = tmp_path / "index.html"
    report.render_index([old], out, st, [], banner_lines=lines)
    page = out.read_text()
    assert page.index("class=banner") < page.index("<table class=counts>")
    row = page[page.index("id=synthetic-vs-real"):]
    row = row[:row.index("</tr>")]  # the registry now classes it an assumption: its old verdict goes to the note
    assert "<td>assumption</td>" in row and "written as &#x27;differs&#x27; when this row was judged" in row
    d = tmp_path / "claims"
    d.mkdir()
    report.write_claims(d / "study.json", [], st, facts=facts["study"])
    assert report.read_facts([d / "study.json", d / "none.json"]) == {"study": facts["study"]}


def _git(*args):
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)


def test_stale_reports_compares_the_code_a_report_depends_on():
    head = _git("rev-parse", "--short=12", "HEAD")
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    head = head.stdout.strip()
    # the commit before the last change to the package: a report rendered there is stale
    log = _git("log", "--format=%h", "-n", "2", "--", "src/repro").stdout.split()
    rows = [{"report": "fresh.html", "stamp": {"commit": head}},
            {"report": "dirty.html", "stamp": {"commit": head + "+dirty"}},
            {"report": "gone.html", "stamp": {"commit": "0000000deadbeef"}}]
    if len(log) == 2:
        rows.append({"report": "old.html", "stamp": {"commit": log[1]}})
    stale = report.stale_reports(rows, head)
    assert "fresh.html" not in stale
    assert "cannot be compared" in stale["dirty.html"] and "not in this checkout" in stale["gone.html"]
    if len(log) == 2:
        assert "changed" in stale["old.html"]
    assert report.stale_reports(rows, None) == {}


def test_registry_config_keys_exist_in_every_profile():
    import yaml
    from snakemake.utils import update_config

    for profile in ("default", "ci", "paper"):
        config = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())
        if profile != "default":
            update_config(config, yaml.safe_load((ROOT / "params" / f"{profile}.yaml").read_text()))
        for a in ANALYSES:
            for param, key in a.config.items():
                if key.startswith("="):
                    continue
                value = config
                for part in key.split("."):
                    if part == "crop_px":  # derived from map_scale_m by the workflow
                        value = None
                        break
                    assert part in value, (profile, a.name, param, key)
                    value = value[part]


def test_profiles_hold_only_what_they_change():
    """params/ci.yaml and params/paper.yaml repeat no value of the default profile, and the map
    scale is set once (map_scale_m), never as a section's crop_px."""
    import yaml

    default = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())

    def repeats(base, over, path=""):
        out = []
        for k, v in over.items():
            if isinstance(v, dict) and isinstance(base.get(k), dict):
                out += repeats(base[k], v, f"{path}{k}.")
            elif k in base and base[k] == v and k != "profile":
                out.append(path + k)
        return out

    for profile in ("ci", "paper"):
        over = yaml.safe_load((ROOT / "params" / f"{profile}.yaml").read_text())
        assert repeats(default, over) == [], profile
        assert "crop_px:" not in (ROOT / "params" / f"{profile}.yaml").read_text()
    assert "crop_px:" not in (ROOT / "params" / "default.yaml").read_text()
    assert default["map_scale_m"] == 2


def test_the_workflow_derives_every_crop_from_the_one_scale():
    src = (ROOT / "rules" / "common.smk").read_text()
    start, end = src.index("def _derive_crops"), src.index("_derive_crops(config)")
    from repro.base.errors import ReproError
    from repro.maps.environments import crop_for_scale

    ns = {"ReproError": ReproError, "crop_for_scale": crop_for_scale}
    exec(src[start:end], ns)
    cfg = {"map_scale_m": 2, "map": {"size": 48, "seed": 7}, "study": {"n_maps": 3, "map_size": 32, "map_seed": 1},
           "surrogate": {"map_size": 32}, "notebooks": {"bounds": {"map_size": 24, "k": 3}}}
    ns["_derive_crops"](cfg)
    assert cfg["map"]["crop_px"] == 96 and cfg["study"]["crop_px"] == 64 and cfg["notebooks"]["bounds"]["crop_px"] == 48
    assert list(cfg["study"]) == ["n_maps", "map_size", "crop_px", "map_seed"]  # the order params print in
    cfg = {"map_scale_m": 1.5, "map": {"size": 33}, "study": {"map_size": 32}, "surrogate": {"map_size": 32},
           "notebooks": {}}
    with pytest.raises(ValueError, match="not a whole number"):
        ns["_derive_crops"](cfg)


def test_one_table_of_method_labels_and_one_rule_for_examples():
    assert method_label("lazy") == METHOD_LABELS["lazy"] and method_label("lazy@anywhere").endswith(", anywhere")
    assert method_label("surrogate:dplus") == METHOD_LABELS["surrogate:dplus"] and "D_+" in method_label("surrogate:dplus")
    assert method_label("nope") == "nope"
    assert example_status(40.0, 45.0, "coverage") == "reproduced"
    assert example_status(34.0, 45.0, "coverage") == "differs"
    assert example_status(30, 24, "count") == "reproduced" and example_status(31, 24, "count") == "differs"
    assert example_status(None, 24, "count") == "not reproduced"
    with pytest.raises(ValueError):
        example_status(1, 2, "ratio")


def test_fmt_rounds_half_away_from_zero():
    assert (fmt(12.5), fmt(13.5), fmt(-2.5), fmt(0.125, 2), fmt(7)) == ("13", "14", "-3", "0.13", "7")
    assert format(12.5, ".0f") == "12"  # what it replaces


def test_scale_verdict_reaches_every_status():
    from repro.analyses.claims import HALF_SCALE, STATUS_MEANING, scale_verdict

    assert scale_verdict(True, False, 0.01) == "reproduced at reduced scale"
    assert scale_verdict(True, False, HALF_SCALE) == "reproduced"
    assert scale_verdict(False, True, HALF_SCALE - 1e-9) == "contrary at reduced scale"
    assert scale_verdict(False, True, HALF_SCALE) == "not reproduced"
    assert scale_verdict(False, False, 0.1) == "inconclusive"
    assert scale_verdict(False, False, 1.0) == "not reproduced"
    with pytest.raises(ValueError):
        scale_verdict(True, True, 1.0)
    assert "contrary at reduced scale" in STATUS_MEANING and "contrary at reduced scale" in report.STATUSES
