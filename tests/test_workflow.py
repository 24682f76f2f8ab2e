"""The whole DAG on params/ci.yaml, in a temporary directory: every report and the claims table."""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ANALYSES = ["visibility", "bounds", "examples", "study", "surrogate", "geometry"]


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake not installed")
def test_dag_renders_every_report_on_the_ci_profile(tmp_path):
    cmd = ["snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path), "--configfile",
           str(ROOT / "params" / "ci.yaml"), "-j2", "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    reports = tmp_path / "results" / "ci" / "reports"
    for name in ANALYSES:
        page = (reports / f"{name}.html").read_text()
        assert "profile **ci**" not in page  # rendered markdown, not source
        assert re.search(r"profile <strong>ci</strong>", page), name  # the stamp
        assert "Traceback" not in page
    index = (reports / "index.html").read_text()
    for name in ANALYSES:
        assert f'href="{name}.html"' in index
    assert "profile <b>ci</b>" in index
    rows = re.findall(r"<tr class=([\w-]+)[ >]", index)
    assert len(rows) >= 18 and "reproduced" in rows and "not-yet" not in rows  # every analysis ran
    # the surrogate's and the geometry's claims are in; the networks joined the study's plots
    for cid in ("surrogate-dplus", "surrogate-example", "timing", "geometry"):
        row = re.search(rf"<tr class=([\w-]+) id={cid}>", index)
        assert row and row.group(1) != "not-yet", cid
    assert "G^theta[D_+]" in (reports / "study.html").read_text()
    # the committed default reports are not touched by a CI-profile run
    assert not (tmp_path / "reports").exists()
    # claims files are JSON lists with the expected fields
    import json

    for name in ANALYSES:
        claims = json.loads((tmp_path / "results" / "ci" / "claims" / f"{name}.json").read_text())
        assert claims and all({"claim", "paper", "reproduced", "status", "report"} <= set(c) for c in claims)
    # the calibration is its own target; once run, its inferred scale joins the claims table
    assert "inferred from the synthetic maps: crop_px" not in index
    for target in ("calibration", "all"):
        r = subprocess.run([cmd[0], target] + cmd[1:], capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert (reports / "calibration.html").exists()
    index = (reports / "index.html").read_text()
    assert "inferred from the synthetic maps: crop_px" in index and 'href="calibration.html"' in index
