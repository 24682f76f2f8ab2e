"""Each rule's jobs as a real SLURM recorded them: ``sacct``'s elapsed time and CPU time (user +
system of every step: the rule's command and the executor's own Snakemake in the job), the peak
resident memory of a step, and what each job asked (memory, time limit, CPUs), per rule of the
workflow (a job's rule is in its ``--comment``, set by snakemake-executor-plugin-slurm; a group job
counts under its group and rules). Measured, not extrapolated: the README's hours table takes these
rows beside benchmarks/cluster_hours.py's.

    SLURM_CONF=/tmp/slurm/etc/slurm.conf python benchmarks/slurm_hours.py [--since 2026-12-20T09:00] [--json]

Needs accounting (slurmdbd), as profiles/slurm/single_node.py sets up.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
from collections import defaultdict

FIELDS = ("JobID", "Comment", "State", "Elapsed", "TotalCPU", "ReqMem", "Timelimit", "AllocCPUS", "MaxRSS")


def seconds(text: str) -> float:
    """sacct's [D-][HH:]MM:SS[.mmm] as seconds (0 for an empty field)."""
    if not text or text in ("UNLIMITED", "Partition_Limit", "INVALID"):
        return 0.0
    days, _, rest = text.rpartition("-")
    parts = [float(v) for v in rest.split(":")]
    while len(parts) < 3:
        parts.insert(0, 0.0)
    h, m, s = parts
    return (int(days) if days else 0) * 86400 + h * 3600 + m * 60 + s


def megabytes(text: str) -> float:
    """sacct's memory (``2000M``, ``530136K``, ``8G``, possibly with a trailing n or c) in MB."""
    m = re.fullmatch(r"([\d.]+)([KMGT]?)[nc]?", text or "")
    if not m:
        return 0.0
    return float(m.group(1)) * {"K": 1 / 1024, "": 1 / 1024 ** 2, "M": 1, "G": 1024, "T": 1024 ** 2}[m.group(2)]


def rule_of(comment: str) -> str:
    """The rule (or group) of a job from its comment: ``rule_study_batch_wildcards_street_0`` ->
    ``study_batch``."""
    name = comment[len("rule_"):] if comment.startswith("rule_") else comment
    return name.split("_wildcards_")[0] or "?"


def records(since: str) -> list[dict]:
    out = subprocess.run(["sacct", "-a", "-P", "-n", "-S", since, "-o", ",".join(FIELDS)], capture_output=True,
                         text=True, check=True).stdout
    return [dict(zip(FIELDS, line.split("|"))) for line in out.splitlines() if line]


def per_rule(rows: list[dict]) -> dict[str, dict]:
    """rule -> jobs, jobs that did not complete, elapsed and CPU seconds of the completed ones (sum,
    longest), peak step RSS (MB), what a job asked (the first attempt's memory MB, minutes, CPUs)."""
    peak = defaultdict(float)
    for r in rows:
        if "." in r["JobID"]:
            peak[r["JobID"].split(".")[0]] = max(peak[r["JobID"].split(".")[0]], megabytes(r["MaxRSS"]))
    out: dict[str, dict] = {}
    for r in rows:
        if "." in r["JobID"] or not r["Comment"]:
            continue
        s = out.setdefault(rule_of(r["Comment"]), {"jobs": 0, "not_completed": 0, "elapsed_s": 0.0, "longest_s": 0.0,
                                                   "cpu_s": 0.0, "peak_rss_mb": 0.0, "req_mem_mb": None,
                                                   "req_min": None, "cpus": None})
        s["jobs"] += 1
        if s["req_mem_mb"] is None:
            s["req_mem_mb"], s["req_min"] = megabytes(r["ReqMem"]), seconds(r["Timelimit"]) / 60
            s["cpus"] = int(r["AllocCPUS"] or 0)
        if r["State"] != "COMPLETED":
            s["not_completed"] += 1
            continue
        e = seconds(r["Elapsed"])
        s["elapsed_s"] += e
        s["longest_s"] = max(s["longest_s"], e)
        s["cpu_s"] += seconds(r["TotalCPU"])
        s["peak_rss_mb"] = max(s["peak_rss_mb"], peak[r["JobID"]])
    return out


def table(stats: dict[str, dict]) -> str:
    lines = ["| rule (SLURM job) | jobs | not completed | elapsed s (sum) | longest s | CPU s (sum) | CPU-h | "
             "peak step RSS MB | asked: MB, min, CPUs |", "|---|---|---|---|---|---|---|---|---|"]
    for rule, s in sorted(stats.items(), key=lambda kv: -kv[1]["cpu_s"]):
        lines.append(f"| {rule} | {s['jobs']} | {s['not_completed']} | {s['elapsed_s']:.0f} | {s['longest_s']:.0f} | "
                     f"{s['cpu_s']:.0f} | {s['cpu_s'] / 3600:.2f} | {s['peak_rss_mb']:.0f} | "
                     f"{s['req_mem_mb']:.0f}, {s['req_min']:.0f}, {s['cpus']} |")
    tot = sum(s["cpu_s"] for s in stats.values())
    lines.append(f"| total | {sum(s['jobs'] for s in stats.values())} | "
                 f"{sum(s['not_completed'] for s in stats.values())} | "
                 f"{sum(s['elapsed_s'] for s in stats.values()):.0f} | | {tot:.0f} | {tot / 3600:.2f} | | |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--since", default="now-7days", help="sacct -S: jobs that started since (default: a week)")
    ap.add_argument("--json", action="store_true", help="the per-rule numbers as JSON instead of a table")
    a = ap.parse_args()
    stats = per_rule(records(a.since))
    print(json.dumps(stats, indent=1) if a.json else table(stats))


if __name__ == "__main__":
    main()
