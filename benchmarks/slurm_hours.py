"""Each rule's jobs as a real SLURM recorded them: ``sacct``'s elapsed time and CPU time (user +
system) of the ``srun`` step that ran each Snakemake job (its rule read from the step's command
line: ``--target-jobs RULE:...``; a group's SLURM job holds one step per job), its peak resident
memory, and what the SLURM jobs asked (memory, time limit, CPUs). Measured, not extrapolated: the
README's hours table takes these columns beside benchmarks/cluster_hours.py's extrapolation.

    SLURM_CONF=/tmp/slurm/etc/slurm.conf python benchmarks/slurm_hours.py [--since 2026-12-20T09:00] [--json]

Needs accounting (slurmdbd), as profiles/slurm/single_node.py sets up.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess

FIELDS = ("JobID", "Comment", "State", "Elapsed", "TotalCPU", "ReqMem", "Timelimit", "AllocCPUS", "MaxRSS",
          "SubmitLine")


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


def rule_of(submit_line: str) -> str | None:
    """The rule a job step ran: the executor's ``srun ... snakemake --target-jobs RULE:WILDCARDS``."""
    m = re.search(r"--target-jobs '?([A-Za-z_][\w]*):", submit_line or "")
    return m.group(1) if m else None


def records(since: str, name: str | None = None) -> list[dict]:
    """sacct's rows (every job and step of every user since ``since``; of the jobs named ``name``,
    the executor's run id, when given). Raises SystemExit with sacct's message when it fails."""
    cmd = ["sacct", "-a", "-P", "-n", "-S", since, "-o", ",".join(FIELDS)] + (["--name", name] if name else [])
    try:
        r = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as e:
        raise SystemExit(f"slurm_hours.py: cannot run sacct ({e}): run it where SLURM's clients are installed")
    if r.returncode != 0:
        raise SystemExit(f"slurm_hours.py: sacct failed: {r.stderr.strip()} (accounting through slurmdbd is needed)")
    # SubmitLine is last and may hold the separator itself; a line broken inside it is dropped
    rows = [line.split("|", len(FIELDS) - 1) for line in r.stdout.splitlines() if line]
    return [dict(zip(FIELDS, row)) for row in rows if len(row) == len(FIELDS)]


def per_rule(rows: list[dict]) -> dict[str, dict]:
    """rule -> the steps that ran its jobs (one ``srun`` step per Snakemake job, several in a group's
    SLURM job): how many completed and did not, their elapsed and CPU seconds (sum, longest), peak RSS
    (MB), and the SLURM jobs they ran in: how many, what the first asked (MB, minutes, CPUs), the
    states of all."""
    alloc = {r["JobID"]: r for r in rows if "." not in r["JobID"]}
    out: dict[str, dict] = {}
    for r in rows:
        if "." not in r["JobID"] or not r["JobID"].split(".")[1].isdigit():
            continue
        rule = rule_of(r["SubmitLine"])
        if rule is None:
            continue
        job = alloc.get(r["JobID"].split(".")[0], {})
        s = out.setdefault(rule, {"steps": 0, "not_completed": 0, "elapsed_s": 0.0, "longest_s": 0.0, "cpu_s": 0.0,
                                  "peak_rss_mb": 0.0, "slurm_jobs": [], "asked": None, "states": {}})
        s["steps"] += 1
        if job.get("JobID") and job["JobID"] not in s["slurm_jobs"]:
            s["slurm_jobs"].append(job["JobID"])
            s["states"][job["State"]] = s["states"].get(job["State"], 0) + 1
            if s["asked"] is None:
                s["asked"] = [megabytes(job["ReqMem"]), seconds(job["Timelimit"]) / 60, int(job["AllocCPUS"] or 0)]
        if r["State"] != "COMPLETED":
            s["not_completed"] += 1
            continue
        e = seconds(r["Elapsed"])
        s["elapsed_s"] += e
        s["longest_s"] = max(s["longest_s"], e)
        s["cpu_s"] += seconds(r["TotalCPU"])
        s["peak_rss_mb"] = max(s["peak_rss_mb"], megabytes(r["MaxRSS"]))
    return out


def overhead(rows: list[dict]) -> dict:
    """The SLURM jobs themselves: how many, their elapsed seconds times their CPUs (what was
    reserved), and the CPU seconds of their batch steps (the executor's own Snakemake in each job)."""
    alloc = [r for r in rows if "." not in r["JobID"]]
    batch = [r for r in rows if r["JobID"].endswith(".batch")]
    return {"slurm_jobs": len(alloc), "reserved_cpu_s": sum(seconds(r["Elapsed"]) * int(r["AllocCPUS"] or 0)
                                                            for r in alloc),
            "batch_cpu_s": sum(seconds(r["TotalCPU"]) for r in batch)}


def table(stats: dict[str, dict], over: dict) -> str:
    lines = ["| rule | jobs (srun steps) | not completed | in SLURM jobs | elapsed s (sum) | longest s | CPU s (sum) | "
             "peak RSS MB | a SLURM job asked: MB, min, CPUs |", "|---|---|---|---|---|---|---|---|---|"]
    for rule, s in sorted(stats.items(), key=lambda kv: -kv[1]["cpu_s"]):
        mb, mins, cpus = s["asked"] or (0, 0, 0)
        lines.append(f"| {rule} | {s['steps']} | {s['not_completed']} | {len(s['slurm_jobs'])} | {s['elapsed_s']:.0f} | "
                     f"{s['longest_s']:.0f} | {s['cpu_s']:.0f} | {s['peak_rss_mb']:.0f} | {mb:.0f}, {mins:.0f}, {cpus} |")
    tot = sum(s["cpu_s"] for s in stats.values())
    lines.append(f"| all rules | {sum(s['steps'] for s in stats.values())} | "
                 f"{sum(s['not_completed'] for s in stats.values())} | {over['slurm_jobs']} | "
                 f"{sum(s['elapsed_s'] for s in stats.values()):.0f} | | {tot:.0f} ({tot / 3600:.2f} CPU-h) | | "
                 f"reserved {over['reserved_cpu_s'] / 3600:.2f} CPU-h; the executor in each job "
                 f"{over['batch_cpu_s']:.0f} CPU s |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--since", default="now-7days", help="sacct -S: jobs that started since (default: a week)")
    ap.add_argument("--name", default=None, help="only the jobs of this name: a run's id (\"SLURM run ID\" in its log)")
    ap.add_argument("--json", action="store_true", help="the per-rule numbers as JSON instead of a table")
    a = ap.parse_args()
    rows = records(a.since, a.name)
    stats, over = per_rule(rows), overhead(rows)
    print(json.dumps({"rules": stats, "overall": over}, indent=1) if a.json else table(stats, over))


if __name__ == "__main__":
    main()
