"""The measured default run: ``snakemake -j2`` on the default profile, from Snakemake's own records
of it (``.snakemake/metadata``: the start and end of the last run of every output; each rule's
``benchmark:`` file under ``results/<profile>/benchmarks/``: its CPU seconds and peak memory).
Writes a Markdown summary, the one the README quotes (``tests/test_readme.py`` checks the README's
copy against it): the wall time from the first job's start to the last job's end, and per rule its
jobs, their summed and longest wall time, CPU time and peak memory.

    python benchmarks/default_run.py --root CHECKOUT [--results results/default] [--out reports/default_run.md]

``--root``: the checkout the run was made in (a fresh clone, for the README's number).
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from _common import snakemake_jobs  # noqa: E402


def benchmark_rows(root: Path, results: str) -> dict[str, dict]:
    """benchmark file stem -> its last row (s, cpu_time, max_rss, ...), as floats."""
    out = {}
    for f in sorted((root / results / "benchmarks").glob("*.tsv")):
        rows = list(csv.DictReader(f.open(), delimiter="\t"))
        if rows:
            out[f.stem] = {k: float(v) for k, v in rows[-1].items() if k != "h:m:s" and v not in ("", "NA")}
    return out


def summary(root: Path, results: str) -> str:
    from repro.analyses.reporting import machine_words

    js = snakemake_jobs(root, results)
    if not js:
        raise SystemExit(f"no records of a run under {root}/.snakemake/metadata for {results}")
    bench = benchmark_rows(root, results)
    per = defaultdict(lambda: {"jobs": 0, "wall": 0.0, "longest": 0.0, "cpu": 0.0, "rss": 0.0})
    for j in js:
        p = per[j["rule"]]
        w = j["end"] - j["start"]
        p["jobs"] += 1
        p["wall"] += w
        p["longest"] = max(p["longest"], w)
        b = bench.get(Path(j["log"]).stem, {})
        p["cpu"] += b.get("cpu_time", 0.0)
        p["rss"] = max(p["rss"], b.get("max_rss", 0.0))
    start, end = min(j["start"] for j in js), max(j["end"] for j in js)
    commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=root, capture_output=True,
                            text=True).stdout.strip() or "unknown"
    day = dt.datetime.fromtimestamp(start, dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [f"Measured: `snakemake -j2` on the default profile, {len(js)} jobs, **{(end - start) / 60:.1f} min** "
             f"wall from the first job's start to the last job's end (commit `{commit}`, {day}; {machine_words()}).",
             "",
             "| rule | jobs | wall s (sum) | longest job s | CPU s (sum) | peak memory MB |",
             "|---|---|---|---|---|---|"]
    for rule, p in sorted(per.items(), key=lambda kv: -kv[1]["wall"]):
        lines.append(f"| {rule} | {p['jobs']} | {p['wall']:.0f} | {p['longest']:.0f} | {p['cpu']:.0f} | "
                     f"{p['rss']:.0f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=str(ROOT), help="the checkout the run was made in")
    ap.add_argument("--results", default="results/default")
    ap.add_argument("--out", default=None, help="write the summary here (default: print it)")
    a = ap.parse_args()
    text = summary(Path(a.root), a.results)
    if a.out:
        Path(a.out).write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
