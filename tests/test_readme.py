"""The README's numbers from one source: its blocks generated from stored records (the measured
default run, the claims table's banner) are the records' own text, and the profile values it
quotes are the profile's."""

import html
import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def block(name: str) -> str:
    m = re.search(rf"<!-- {name}:[^>]*-->\n(.*?)<!-- /{name} -->", README, re.S)
    assert m, f"the README has no {name} block"
    return m.group(1).strip()


def _words(text: str) -> str:
    return " ".join(text.split())


def test_the_measured_default_run_is_the_record_of_it():
    record = (ROOT / "reports" / "default_run.md").read_text().strip()
    assert block("default-run") == record
    m = re.search(r"\*\*([\d.]+) min\*\* wall", record)
    assert m and float(m.group(1)) > 0
    rules = {line.split("|")[1].strip() for line in record.splitlines()[4:] if line.startswith("| ")}
    assert {"surrogate_train", "study_batch", "real_study_batch", "analysis"} <= rules


def test_the_banner_is_the_claims_table_banner():
    page = (ROOT / "reports" / "index.html").read_text()
    m = re.search(r"<div class=banner><b>What these numbers rest on\.</b> (.*?)</div>", page, re.S)
    assert m, "the committed index has no banner"
    banner = html.unescape(re.sub(r"<[^>]+>", "", m.group(1)))
    assert _words(block("banner")) == _words(banner)


def test_the_profile_values_the_readme_quotes_are_the_profile():
    d = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())
    s = d["surrogate"]
    text = _words(README)
    quoted = (f"builds D_0 on {s['datasets']['d0']['n_maps']} maps and D_eps on {s['datasets']['deps']['n_maps']}",
              f"at most {s['train']['max_train']:,} samples per network (`train.max_train`) for {s['train']['epochs']} "
              "epochs",
              f"squares of real footprints from the bundled OSM extracts of Helsinki, Kotka and Bubenec (`study.real`, "
              f"`select: {d['study']['real']['select']}`",
              f"the {d['study']['n_maps']} synthetic maps and on {d['study']['real']['n_maps']} squares of real footprints")
    for q in quoted:
        assert _words(q) in text, q
    assert d["study"]["real"]["source"] == "osm:helsinki,kotka,bubenec" and d["map_scale_m"] * d["study"]["map_size"] == 256
    assert d["cpu_isa"] == "avx2" and "`cpu_isa` (`avx2` by default" in README
