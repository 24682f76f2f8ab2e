"""The CPU-hours and GPU-hours of the paper's scale (params/paper.yaml), extrapolated from a
measured run of the default profile: each job's wall time from Snakemake's records of the run
(``.snakemake/metadata``: start and end of the last run of every output), times its threads, summed
per rule, then scaled per rule by how much more work the paper profile gives it (a stated factor:
maps, seeds, samples, epochs, the network's step time). Extrapolated, not measured: the README
says so beside the table.

    python benchmarks/cluster_hours.py [--results results/default] [--step-paper-s 0.72] [--step-reduced-s 0.075]

``--step-*``: seconds per training step (batch 8, channels_last, 2 threads) of the paper's and the
reduced network, from ``benchmarks/bench_surrogate.py`` (benchmarks/README.md). ``--step-gpu-s``:
the same on a GPU (bench_surrogate.py prints it on a GPU node); without it the GPU-hours are not
given (no GPU was lent to measure one).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import yaml
from _common import snakemake_jobs

ROOT = Path(__file__).resolve().parents[1]
PAPER_SAMPLES = {"d0": 25202, "deps": 11924, "dplus": 24697}  # the paper's dataset sizes


def _config(profile):
    from snakemake.utils import update_config

    c = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())
    if profile != "default":
        update_config(c, yaml.safe_load((ROOT / "params" / f"{profile}.yaml").read_text()))
    return c


def measured_jobs(results: str) -> dict[str, list[tuple[str, float]]]:
    """rule -> [(the job's log, wall seconds)] of the last run of each job under ``results``."""
    jobs = defaultdict(list)
    for j in snakemake_jobs(ROOT, results):
        jobs[j["rule"]].append((j["log"], j["end"] - j["start"]))
    return dict(jobs)


def factors(d, p, step_paper, step_reduced):
    """rule -> (factor, why): the paper profile's work over the default's, per rule."""
    s_d, s_p = d["study"], p["study"]
    per_map_d = len(s_d["methods"]) + len(s_d["spread_methods"]) * len(s_d["spread_seeds"])
    per_map_p = len(s_p["methods"]) + len(s_p["spread_methods"]) * len(s_p["spread_seeds"])
    nd, np_ = d["surrogate"]["datasets"], p["surrogate"]["datasets"]
    maps_d = nd["d0"]["n_maps"] + nd["deps"]["n_maps"]
    maps_p = np_["d0"]["n_maps"] + np_["deps"]["n_maps"]
    c_d, c_p = d["calibration"], p["calibration"]
    real_d, real_p = c_d["real_n_maps"] or c_d["n_maps"], c_p["real_n_maps"] or c_p["n_maps"]
    return {
        "study_batch": (per_map_p / per_map_d, f"runs per map {per_map_d} -> {per_map_p} (spread seeds), same 50 maps"),
        "calib_batch": ((c_p["n_maps"] + real_p) / (c_d["n_maps"] + real_d),
                        f"maps per scale {c_d['n_maps']} + {real_d} real -> {c_p['n_maps']} + {real_p}"),
        "surrogate_data": (maps_p / maps_d, f"maps {maps_d} -> {maps_p}"),
        "surrogate_study": (step_paper / step_reduced, "the paper's network: its step time over the reduced one's"),
        "analysis": (5.0, "notebooks' sizes (visibility 50 maps, bounds 20,000 trials, geometry 5,000 samples): "
                          "a rough 5x, not derived"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="results/default")
    ap.add_argument("--step-paper-s", type=float, default=0.72, help="paper network, s per step of 8 (CPU, 2 threads)")
    ap.add_argument("--step-reduced-s", type=float, default=0.075, help="reduced network, s per step of 8")
    ap.add_argument("--step-gpu-s", type=float, default=None, help="paper network, s per step of 8 on the GPU")
    ap.add_argument("--slurm", default=None, help="benchmarks/slurm_hours.py --json of a run through profiles/slurm: "
                                                  "its measured columns beside the extrapolated ones")
    a = ap.parse_args()
    slurm = json.loads(Path(a.slurm).read_text())["rules"] if a.slurm else None

    def measured(rule):
        """The scheduler's columns of ``rule``: jobs, elapsed s and CPU s summed (sacct)."""
        if slurm is None:
            return ""
        s = slurm.get(rule)
        if not s:
            return " | not run | |"
        return f" | {s['steps'] - s['not_completed']} | {s['elapsed_s']:.0f} | {s['cpu_s']:.0f}"

    d, p = _config("default"), _config("paper")
    jobs = measured_jobs(a.results)
    if not jobs:
        raise SystemExit(f"no finished jobs of {a.results} in .snakemake/metadata: run snakemake -j2 first")
    threads = {"surrogate_train": d["threads"], "analysis": d["threads"]}  # the heavy analyses get the profile's
    jobs = {rule: v for rule, v in jobs.items() if not rule.startswith("city_") or rule == "city_example"}  # the study
    f = factors(d, p, a.step_paper_s, a.step_reduced_s)
    print(f"measured: {a.results} (wall time x threads per job, the last run of each); extrapolated to params/paper.yaml")
    head = "| rule | jobs (default) | CPU-h measured (default) | factor | paper CPU-h | paper GPU-h | why |"
    if slurm is not None:
        head += " SLURM jobs (measured) | SLURM elapsed s (measured) | SLURM CPU s (measured) |"
    print(head)
    print("|---" * head.count(" | ") + "|---|")
    tot_d = tot_p = 0.0
    for rule in sorted(jobs):
        if rule in ("surrogate_train",):
            continue
        cpu = sum(t for _, t in jobs[rule]) * threads.get(rule, 1) / 3600
        fac, why = f.get(rule, (1.0, "the same work"))
        tot_d += cpu
        tot_p += cpu * fac
        print(f"| {rule} | {len(jobs[rule])} | {cpu:.2f} | {fac:.2f} | {cpu * fac:.1f} | 0 | {why}{measured(rule)} |")
    # training: samples x epochs x the network's step time (CPU measured here; GPU when given)
    train_d = sum(t for _, t in jobs.get("surrogate_train", [])) * d["threads"] / 3600
    tr = p["surrogate"]["train"]
    steps = sum(PAPER_SAMPLES.values()) * (1 - p["surrogate"]["val_fraction"]) * tr["epochs"] / tr["batch_size"]
    # the default run's own seconds per step (its quietest epoch; data loading included), with the
    # reduced network's step swapped for the paper network's
    per_step = []
    for t in sorted((ROOT / a.results / "surrogate" / "nets").glob("*/timings.json")):
        epochs = json.loads(t.read_text())["epochs"]
        per_step.append(min(e["train_s"] for e in epochs) / (d["surrogate"]["train"]["max_train"] / tr["batch_size"]))
    measured = min(per_step) if per_step else a.step_reduced_s
    step = max(measured - a.step_reduced_s, 0.0) + a.step_paper_s
    cpu_p = steps * step * 2 / 3600  # 2 threads
    gpu = f"{steps * a.step_gpu_s / 3600:.1f}" if a.step_gpu_s else \
        f"not measured: {steps / 3600:.0f} x the GPU's seconds per step"
    print(f"| surrogate_train | {len(jobs.get('surrogate_train', []))} | {train_d:.2f} | | on CPU instead: {cpu_p:.0f} "
          f"({cpu_p / 2:.0f} h on 2 threads) | {gpu} | {steps:,.0f} steps of {tr['batch_size']} (the paper's "
          f"{sum(PAPER_SAMPLES.values()):,} samples less validation, {tr['epochs']} epochs, 3 networks) x "
          f"{step:.2f} s per step on 2 CPU threads (the default run's {measured:.2f} s, the reduced network's "
          f"{a.step_reduced_s:g} s swapped for the paper network's {a.step_paper_s:g} s){'' if not a.step_gpu_s else f'; {a.step_gpu_s:g} s on the GPU'}{measured('surrogate_train')} |")
    tot = ""
    if slurm is not None:
        rest = [v for k, v in slurm.items() if k != "surrogate_train"]
        tot = (f" | {sum(v['steps'] - v['not_completed'] for v in rest)} | {sum(v['elapsed_s'] for v in rest):.0f} | "
               f"{sum(v['cpu_s'] for v in rest):.0f}")
    print(f"| total, training aside | | {tot_d:.1f} | | {tot_p:.0f} | | {tot} |")


if __name__ == "__main__":
    main()
