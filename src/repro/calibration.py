"""Calibrating the map scale against the paper's own numbers, and what each modelling choice does.

The paper never says at what ground resolution its 128 x 128 maps were cropped (DESIGN.md, "Map
scale"). :func:`scale_statistics` summarises the study's runs per scale (crop_px); :func:`distance`
states one number for how far a scale is from the paper:

    D = mean over the paper's four example numbers of |ours - paper| / paper
        + 0.25 x (the number of the paper's qualitative statements that fail),

with "ours" the median over the sampled maps of Algorithm 1's order-3 coverage at 10 sensors
(paper 45%) and sensors for 90% (24), and Algorithm 2's coverage at 9 (43%) and sensors for 90% (18);
the statements: Algorithm 1 under 100 sensors on most maps; no significant gap at 70% (every
pair p >= alpha); random significantly worse at 90% (both pairs p < alpha); some runs stall below
90% at 200 sensors (the paper's "premature saturation"). A run that met 90% before n sensors
counts with its final coverage for "coverage at n" (a lower bound).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from repro import study

__all__ = ["PAPER", "coverage_at", "scale_statistics", "distance", "sensitivity"]

PAPER = {"alg1_cov10": 0.45, "alg1_n90": 24, "alg2_cov9": 0.43, "alg2_n90": 18}
QUALITATIVE = ("alg1_under_100", "no_gap_70", "random_worse_90", "some_stall")


def coverage_at(traces: pd.DataFrame, method: str, n: int) -> pd.Series:
    """Per map: order-3 coverage after ``n`` sensors (the final value for a run that stopped earlier)."""
    t = traces[traces["method"] == method]
    out = {}
    for m, g in t.groupby("map"):
        g = g.sort_values("step")
        row = g[g["step"] == n]
        out[m] = float(row["order3"].iloc[0]) if len(row) else float(g["order3"].iloc[-1])
    return pd.Series(out)


def scale_statistics(summary: pd.DataFrame, traces: pd.DataFrame, max_sensors: int = 200, alpha: float = 0.05) -> dict:
    """Statistics of one scale's runs (seed 0, street sensors): the numbers D compares and more."""
    main = summary[(summary["seed"] == 0) & (summary["where"] == "street")]
    tr = traces[(traces["seed"] == 0) & (traces["where"] == "street")]
    censor = max_sensors + 1
    c = {m: main[main["method"] == m] for m in ("lazy", "parallel", "random")}
    n90 = {m: d["n90"].astype("Float64").fillna(censor).to_numpy(float) for m, d in c.items()}
    n70 = {m: d["n70"].astype("Float64").fillna(censor).to_numpy(float) for m, d in c.items()}
    t70 = study.paired_tests(main, "n70", ["lazy", "parallel", "random"], censor)
    t90 = study.paired_tests(main, "n90", ["lazy", "parallel", "random"], censor)
    p = lambda t, a, b: float(t[(t["a"] == a) & (t["b"] == b)]["p"].iloc[0])  # noqa: E731
    d90 = lambda a, b: float(np.median(n90[a] - n90[b]))  # noqa: E731
    stall = float(np.mean(c["lazy"]["n90"].isna()))
    s = {
        "maps": int(main["map"].nunique()),
        "alg1_cov10": float(coverage_at(tr, "lazy", 10).median()),
        "alg1_cov24": float(coverage_at(tr, "lazy", 24).median()),
        "alg1_n90": float(np.median(n90["lazy"])),
        "alg1_n70": float(np.median(n70["lazy"])),
        "alg2_cov9": float(coverage_at(tr, "parallel", 9).median()),
        "alg2_n90": float(np.median(n90["parallel"])),
        "random_n90": float(np.median(n90["random"])),
        "stall_share": stall,
        "ceiling_median": float(c["lazy"]["ceiling"].median()),
        "buildings_median": float(c["lazy"]["n_buildings"].median()),
        "alg1_under_100": bool(np.mean(n90["lazy"] < 100) > 0.5),
        "no_gap_70": bool(min(p(t70, "lazy", "parallel"), p(t70, "lazy", "random"), p(t70, "parallel", "random")) >= alpha),
        "random_worse_90": bool(p(t90, "lazy", "random") < alpha and p(t90, "parallel", "random") < alpha
                                and d90("lazy", "random") < 0 and d90("parallel", "random") < 0),
        "some_stall": stall > 0,
    }
    return s


def distance(stats: dict) -> dict:
    """D for one scale (see the module docstring), with its parts."""
    rel = {key: abs(stats[key] - v) / v for key, v in PAPER.items()}
    fails = [q for q in QUALITATIVE if not stats[q]]
    return {"D": float(np.mean(list(rel.values())) + 0.25 * len(fails)), "relative_errors": rel, "fails": fails}


def sensitivity(map_seeds, size: int, crop_px: int, variants: dict, k: int = 3, eps: float = 0.01,
                target: float = 0.9, max_sensors: int = 200, progress=None) -> pd.DataFrame:
    """Algorithm 1 (lazy) on the same maps under each variant; sensors needed for ``target``.

    ``variants``: name -> dict with any of ``model`` ("sweep"/"r3"), ``sensor_height`` (domain
    units), ``top``, ``heights`` ("uniform"/"storeys"). Returns one row per (variant, map).
    """
    from repro.environments import sample_environment
    from repro.placement import Problem, place

    rows = []
    for name, v in variants.items():
        for s in map_seeds:
            env = sample_environment(size, s, crop_px=crop_px, top=v.get("top", 1.0), heights=v.get("heights", "uniform"))
            pr = Problem.build(env.heights, k, top=v.get("top", 1.0), sensor_height=v.get("sensor_height", 0.0),
                               model=v.get("model", "sweep"), table=True)
            r = place(pr, "lazy", eps=eps, target=target, max_sensors=max_sensors, seed=0)
            n = r.sensors_needed(target)
            rows.append({"variant": name, "map_seed": s, "n90": n if n is not None else pd.NA,
                         "final": float(r.final()[-1]), "ceiling": float(pr.ceiling[-1])})
            if progress is not None:
                progress.update(1)
    df = pd.DataFrame(rows)
    df["n90"] = df["n90"].astype("Int64")
    return df
