"""The performance study: every method on the same sampled maps, per-map statistics, tests.

A batch runs the methods on some of the maps and writes two tables (parquet): ``summary``, one
row per (map, method, seed, candidates) with the sensors needed for each threshold (or none, with
the coverage attained), and ``traces``, the order-1..k coverage after every sensor.
:func:`paired_tests` compares methods map by map (Wilcoxon signed-rank on the per-map counts).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from repro.environments import sample_environment
from repro.errors import ReproError
from repro.io import atomic_path
from repro.placement import Problem, place

__all__ = ["map_seeds", "study_map", "run_batch", "write_tables", "load_tables", "needed", "paired_tests",
           "batches"]


def map_seeds(n_maps: int, seed: int) -> list[int]:
    """The seeds of the study's maps: ``n_maps`` consecutive seeds from ``seed`` (map i: seed + i)."""
    return [int(seed) + i for i in range(int(n_maps))]


def batches(n_maps: int, n_batches: int) -> list[list[int]]:
    """Split map indices 0..n_maps-1 into ``n_batches`` interleaved batches (balanced cost)."""
    return [list(range(b, n_maps, n_batches)) for b in range(n_batches)]


def study_map(map_seed: int, size: int, crop_px: int, source: str = "synthetic"):
    """The study's map for one seed (same sampling as ``repro map``)."""
    return sample_environment(size, map_seed, source=source, crop_px=crop_px)


def needed(coverage: np.ndarray, threshold: float) -> int | None:
    """Sensors needed for the last order's coverage to reach ``threshold`` (None: never)."""
    hit = np.flatnonzero(np.asarray(coverage)[:, -1] >= threshold)
    return int(hit[0]) + 1 if len(hit) else None


def run_batch(map_indices, *, n_maps, map_seed, size, crop_px, source="synthetic", methods=("lazy", "parallel",
              "random"), seeds=(0,), spread_methods=(), spread_seeds=(), where="street", k=3, eps=0.01,
              target=0.9, thresholds=(0.7, 0.9), max_sensors=200, models=None, table=True, progress=None):
    """Run ``methods`` (seed ``seeds``; ``spread_methods`` also with ``spread_seeds``) on the maps
    ``map_indices`` of the study. Returns (summary, traces) DataFrames.

    A method ``surrogate:NAME`` is Algorithm 1 choosing by the trained network ``models[NAME]`` (a
    model.pt path); its rows carry the method name as given. ``table=False`` builds no viewshed
    table (what the surrogate needs: it sweeps only the sensors it places)."""
    seeds_all = map_seeds(n_maps, map_seed)
    nets = {}
    for m in list(methods) + list(spread_methods):
        if m.startswith("surrogate:"):
            name = m.split(":", 1)[1]
            if not models or name not in models:
                raise ReproError(f"method {m!r} needs a model: models={{{name!r}: PATH}} (--models {name}=PATH)")
            from repro.surrogate.train import load_model

            nets[m] = load_model(models[name])
    rows, trace_rows = [], []
    for i in map_indices:
        if not 0 <= i < n_maps:
            raise ReproError(f"map index {i} is outside 0..{n_maps - 1}")
        env = study_map(seeds_all[i], size, crop_px, source)
        t = time.perf_counter()
        try:
            pr = Problem.build(env.heights, k, where=where, table=None if table else False)
        except ReproError as err:  # a map without street cells: recorded, not fatal
            rows.append({"map": i, "map_seed": seeds_all[i], "method": "none", "where": where, "size": int(size),
                         "crop_px": int(crop_px), "error": str(err)})
            continue
        build_s = time.perf_counter() - t
        runs = [(m, s) for m in methods for s in seeds]
        runs += [(m, s) for m in spread_methods for s in spread_seeds if (m, s) not in runs]
        for method, s in runs:
            kw = {"target": target, "max_sensors": max_sensors, "seed": s}
            if method != "random":
                kw["eps"] = eps
            if method in nets:
                kw["model"] = nets[method]
            t = time.perf_counter()
            r = place(pr, "surrogate" if method in nets else method, **kw)
            run_s = time.perf_counter() - t
            cov = np.asarray(r.coverage) if r.coverage else np.zeros((0, k))
            row = {"map": i, "map_seed": seeds_all[i], "method": method, "seed": s, "where": where,
                   "size": int(size), "crop_px": int(crop_px), "source": "masks" if source.startswith("masks:") else source,
                   "n_sensors": r.n_sensors, "stop_reason": r.stop_reason, "final": float(cov[-1, -1]) if len(cov) else 0.0,
                   "ceiling": float(pr.ceiling[-1]), "building_fraction": env.building_fraction,
                   "n_buildings": env.n_buildings, "n_candidates": len(pr.candidates), "build_s": build_s,
                   "run_s": run_s, "evaluations": r.n_evaluations, "error": ""}
            for th in thresholds:
                n = needed(cov, th) if len(cov) else None
                row[f"n{round(100 * th)}"] = n if n is not None else pd.NA
            rows.append(row)
            for j, c in enumerate(cov):
                trace_rows.append({"map": i, "method": method, "seed": s, "where": where, "crop_px": int(crop_px),
                                   "source": row["source"],
                                   "step": j + 1,
                                   **{f"order{o + 1}": float(c[o]) for o in range(k)}})
        if progress is not None:
            progress.update(1)
    summary = pd.DataFrame(rows)
    for th in thresholds:
        col = f"n{round(100 * th)}"
        if col in summary:
            summary[col] = summary[col].astype("Int64")
    return summary, pd.DataFrame(trace_rows)


def write_tables(summary: pd.DataFrame, traces: pd.DataFrame, summary_path, traces_path) -> None:
    for df, path in ((summary, summary_path), (traces, traces_path)):
        with atomic_path(path) as tmp:
            df.to_parquet(tmp, index=False)


def load_tables(paths) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for p in paths], ignore_index=True) if paths else pd.DataFrame()


def paired_tests(summary: pd.DataFrame, column: str, methods, censor: int) -> pd.DataFrame:
    """Wilcoxon signed-rank tests on per-map sensor counts, for each pair of methods.

    Maps where a method does not reach the threshold count as ``censor`` sensors (one more than
    the cap), so a method that fails more often ranks worse. Returns one row per pair: the
    median difference (a - b), the number of maps, the statistic and the two-sided p-value.
    """
    from scipy.stats import wilcoxon

    counts = summary.pivot_table(index="map", columns="method", values=column, aggfunc="first")
    out = []
    for a_i, a in enumerate(methods):
        for b in methods[a_i + 1:]:
            if a not in counts or b not in counts:
                continue
            x = counts[a].astype("Float64").fillna(censor).to_numpy(dtype=float)
            y = counts[b].astype("Float64").fillna(censor).to_numpy(dtype=float)
            d = x - y
            if np.all(d == 0):
                stat, p = 0.0, 1.0
            else:
                res = wilcoxon(x, y, zero_method="wilcox")
                stat, p = float(res.statistic), float(res.pvalue)
            out.append({"a": a, "b": b, "maps": len(d), "median a - b": float(np.median(d)),
                        "a better on": int((d < 0).sum()), "b better on": int((d > 0).sum()),
                        "statistic": stat, "p": p})
    return pd.DataFrame(out)


def _main(argv=None) -> int:
    """``python -m repro.study batch ...``: one batch of the study into two parquet files."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m repro.study")
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("batch")
    b.add_argument("--batch", type=int, required=True)
    b.add_argument("--n-batches", type=int, required=True)
    b.add_argument("--n-maps", type=int, required=True)
    b.add_argument("--map-seed", type=int, default=1000)
    b.add_argument("--size", type=int, default=128)
    b.add_argument("--crop-px", type=int, default=256)
    b.add_argument("--source", default="synthetic")
    b.add_argument("--methods", default="lazy,parallel,random")
    b.add_argument("--seeds", default="0")
    b.add_argument("--spread-methods", default="")
    b.add_argument("--spread-seeds", default="")
    b.add_argument("--where", default="street", choices=["street", "anywhere"])
    b.add_argument("--k", type=int, default=3)
    b.add_argument("--eps", type=float, default=0.01)
    b.add_argument("--target", type=float, default=0.9)
    b.add_argument("--thresholds", default="0.7,0.9")
    b.add_argument("--max-sensors", type=int, default=200)
    b.add_argument("--models", default="", help="NAME=PATH,... for methods surrogate:NAME")
    b.add_argument("--table", choices=["auto", "no"], default="auto", help="no: never build the viewshed table")
    b.add_argument("--summary", required=True)
    b.add_argument("--traces", required=True)
    a = ap.parse_args(argv)
    try:
        return _batch(a)
    except ReproError as err:
        print(f"python -m repro.study: error: {err}", file=sys.stderr)
        return 2


def _batch(a) -> int:
    from tqdm import tqdm

    ints = lambda s: [int(v) for v in s.split(",") if v]  # noqa: E731
    if not 0 <= a.batch < a.n_batches:
        raise ReproError(f"--batch must be in 0..{a.n_batches - 1}, got {a.batch}")
    models = {}
    for item in (v for v in a.models.split(",") if v):
        if "=" not in item:
            raise ReproError(f"--models takes NAME=PATH,..., got {item!r}")
        name, path = item.split("=", 1)
        models[name] = path
    idx = batches(a.n_maps, a.n_batches)[a.batch]
    with tqdm(total=len(idx), desc=f"study batch {a.batch} ({a.where})", unit="map") as bar:
        summary, traces = run_batch(
            idx, n_maps=a.n_maps, map_seed=a.map_seed, size=a.size, crop_px=a.crop_px, source=a.source,
            methods=a.methods.split(","), seeds=ints(a.seeds), spread_methods=[m for m in a.spread_methods.split(",") if m],
            spread_seeds=ints(a.spread_seeds), where=a.where, k=a.k, eps=a.eps, target=a.target,
            thresholds=[float(v) for v in a.thresholds.split(",")], max_sensors=a.max_sensors,
            models=models, table=a.table != "no", progress=bar)
    Path(a.summary).parent.mkdir(parents=True, exist_ok=True)
    write_tables(summary, traces, a.summary, a.traces)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
