"""The performance study: every method on the same sampled maps, per-map statistics, tests.

A batch runs the methods on some of the maps and writes three tables (parquet): ``summary``, one
row per (map, method, seed, candidates) with the sensors needed for each threshold (or none, with
the coverage attained), ``traces``, the order-1..k coverage after every sensor, and ``timings``,
the seconds each map's build and each run took. The first two depend only on the parameters and
seeds (the same bytes on every rerun); the timings vary from run to run and live apart so that
they do not. :func:`load_summary` joins them back for the reports.
:func:`paired_tests` compares methods map by map (Wilcoxon signed-rank on the per-map counts).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from repro.maps.environments import grid_crops, map_seeds, study_map  # noqa: F401 - re-exported: the study's maps
from repro.base.errors import ReproError
from repro.base.files import atomic_path
from repro.maps.selection import study_squares
from repro.placement.problem import Problem, place
from repro.learned.net_greedy import surrogate_greedy

__all__ = ["map_seeds", "study_map", "grid_crops", "run_batch", "write_tables", "load_tables", "needed", "per_map_counts", "paired_tests",
           "load_summary", "with_timings", "timings_path", "TIMING_KEYS",
           "batches"]


def batches(n_maps: int, n_batches: int) -> list[list[int]]:
    """Split map indices 0..n_maps-1 into ``n_batches`` interleaved batches (balanced cost)."""
    return [list(range(b, n_maps, n_batches)) for b in range(n_batches)]


def needed(coverage: np.ndarray, threshold: float) -> int | None:
    """Sensors needed for the last order's coverage to reach ``threshold`` (None: never)."""
    hit = np.flatnonzero(np.asarray(coverage)[:, -1] >= threshold)
    return int(hit[0]) + 1 if len(hit) else None


def run_batch(map_indices, *, n_maps, map_seed, size, crop_px, source="synthetic", methods=("lazy", "parallel",
              "random"), seeds=(0,), spread_methods=(), spread_seeds=(), where="street", k=3, eps=0.01,
              target=0.9, thresholds=(0.7, 0.9), max_sensors=200, models=None, table=True, progress=None,
              crops="random", select="all"):
    """Run ``methods`` (seed ``seeds``; ``spread_methods`` also with ``spread_seeds``) on the maps
    ``map_indices`` of the study. Returns (summary, traces, timings) DataFrames.

    A method ``surrogate:NAME`` is Algorithm 1 choosing by the trained network ``models[NAME]`` (a
    model.pt path); its rows carry the method name as given. ``table=False`` builds no viewshed
    table (what the surrogate needs: it sweeps only the sensors it places)."""
    seeds_all = map_seeds(n_maps, map_seed)
    if crops not in ("random", "grid"):
        raise ReproError(f"crops must be 'random' or 'grid', got {crops!r}")
    squares = None
    if crops == "grid":  # map i is square i of the selection (repro.maps.selection: all, or like the paper's maps)
        squares = study_squares(source, crop_px, size, n_maps, map_seed, select)
    elif select != "all":
        raise ReproError(f"--select {select} chooses among grid squares; give --crops grid")
    nets = {}
    for m in list(methods) + list(spread_methods):
        if m.startswith("surrogate:"):
            name = m.split(":", 1)[1]
            if not models or name not in models:
                raise ReproError(f"method {m!r} needs a model: models={{{name!r}: PATH}} (--models {name}=PATH)")
            from repro.learned.infer import load_model

            nets[m] = load_model(models[name])
    rows, trace_rows, time_rows = [], [], []
    for i in map_indices:
        if not 0 <= i < n_maps:
            raise ReproError(f"map index {i} is outside 0..{n_maps - 1}")
        env = study_map(seeds_all[i], size, crop_px, source, crop_at=None if squares is None else squares[i])
        square = {} if squares is None else {"extract": squares[i][0], "crop_row": squares[i][1],
                                              "crop_col": squares[i][2]}
        t = time.perf_counter()
        try:
            pr = Problem.build(env.heights, k, where=where, table=None if table else False)
        except ReproError as err:  # a map without street cells: recorded, not fatal
            rows.append({"map": i, "map_seed": seeds_all[i], "method": "none", "where": where, "size": int(size),
                         "crop_px": int(crop_px), "error": str(err)} | square)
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
            r = place(pr, surrogate_greedy if method in nets else method, **kw)
            run_s = time.perf_counter() - t
            cov = np.asarray(r.coverage) if r.coverage else np.zeros((0, k))
            row = {"map": i, "map_seed": seeds_all[i], "method": method, "seed": s, "where": where,
                   "size": int(size), "crop_px": int(crop_px), "source": "masks" if source.startswith("masks:") else source,
                   "n_sensors": r.n_sensors, "stop_reason": r.stop_reason, "final": float(cov[-1, -1]) if len(cov) else 0.0,
                   "ceiling": float(pr.ceiling[-1]), "building_fraction": env.building_fraction,
                   "n_buildings": env.n_buildings, "n_candidates": len(pr.candidates),
                   "evaluations": r.n_evaluations, "duplicates": int(r.extra.get("duplicates", 0)),
                   "error": ""} | square
            time_rows.append({key: row[key] for key in TIMING_KEYS} | {"build_s": build_s, "run_s": run_s})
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
    timings = pd.DataFrame(time_rows, columns=list(TIMING_KEYS) + ["build_s", "run_s"])
    return summary, pd.DataFrame(trace_rows), timings


# the columns that identify a run in the summary, and so in the timings table
TIMING_KEYS = ("map", "method", "seed", "where", "crop_px", "source")


def timings_path(summary_path) -> Path:
    """Where a summary table's timings live: ``summary_3.parquet`` -> ``timings_3.parquet`` beside it
    (``surrogate_summary_0`` -> ``surrogate_timings_0``; a name without "summary": ``x.parquet`` ->
    ``x.timings.parquet``)."""
    p = Path(summary_path)
    if "summary" in p.name:
        return p.with_name(p.name.replace("summary", "timings", 1))
    return p.with_name(f"{p.stem}.timings{p.suffix}")


def write_tables(summary: pd.DataFrame, traces: pd.DataFrame, summary_path, traces_path,
                 timings: pd.DataFrame | None = None) -> None:
    """Write the tables atomically; ``timings`` (if given) to :func:`timings_path` of the summary."""
    out = [(summary, summary_path), (traces, traces_path)]
    if timings is not None:
        out.append((timings, timings_path(summary_path)))
    for df, path in out:
        with atomic_path(path) as tmp:
            df.to_parquet(tmp, index=False)


def load_tables(paths) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for p in paths], ignore_index=True) if paths else pd.DataFrame()


def with_timings(summary: pd.DataFrame, timings: pd.DataFrame | None) -> pd.DataFrame:
    """The summary with ``build_s`` and ``run_s`` joined from a timings table (NaN where none)."""
    if timings is None or timings.empty:
        return summary.assign(build_s=np.nan, run_s=np.nan)
    keys = [k for k in TIMING_KEYS if k in summary and k in timings]
    return summary.merge(timings.drop_duplicates(keys), on=keys, how="left")


def load_summary(paths) -> pd.DataFrame:
    """Summary tables with their timings joined (``build_s``, ``run_s``; NaN where a batch has no
    timings file)."""
    summary = load_tables(paths)
    found = [timings_path(p) for p in paths if timings_path(p).exists()]
    if summary.empty:
        return summary
    return with_timings(summary, load_tables(found) if found else None)


def per_map_counts(summary: pd.DataFrame, column: str, seed: int = 0) -> pd.DataFrame:
    """One row per map, one column per method: ``column`` (e.g. ``n90``) of the runs with placement
    seed ``seed``; <NA> where the method did not reach the threshold. Maps where every method
    failed are kept (censored), maps without a candidate at all (method "none") are not."""
    runs = summary[summary["method"] != "none"]
    if "seed" in runs:
        runs = runs[runs["seed"] == seed]
    if runs.empty:
        raise ValueError(f"no run with seed {seed} in the summary")
    if runs.duplicated(["map", "method"]).any():
        raise ValueError("the summary has several rows per (map, method, seed); filter it to one 'where' first")
    return runs.pivot(index="map", columns="method", values=column)


def paired_tests(summary: pd.DataFrame, column: str, methods, censor: int, seed: int = 0) -> pd.DataFrame:
    """Wilcoxon signed-rank tests on per-map sensor counts, for each pair of methods.

    Only the runs with placement seed ``seed`` enter (the spread seeds are another question); maps
    where a method does not reach the threshold count as ``censor`` sensors (one more than the
    cap), so a method that fails more often ranks worse, and maps where both fail are ties that
    still count as maps. Returns one row per pair: the median difference (a - b), the number of
    maps, the statistic and the two-sided p-value (``zero_method="wilcox"``: ties dropped).
    """
    from scipy.stats import wilcoxon

    counts = per_map_counts(summary, column, seed)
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


def non_inferiority(summary: pd.DataFrame, column: str, ref: str, other: str, censor: int, margin: float,
                    seed: int = 0) -> dict:
    """Is ``other`` no worse than ``ref`` by ``margin`` sensors or more? A one-sided Wilcoxon
    signed-rank test of H0: the median of (other - ref) >= margin against H1: < margin, on the
    per-map counts (censored as in :func:`paired_tests`; ties with the margin dropped). A small p
    says ``other`` is as competitive as ``ref`` within the margin; a large one that this many maps
    cannot tell. Returns {"p", "margin", "maps", "median other - ref"}."""
    from scipy.stats import wilcoxon

    counts = per_map_counts(summary, column, seed)
    if ref not in counts or other not in counts:
        raise ValueError(f"the summary needs runs of {ref!r} and {other!r}")
    x = counts[ref].astype("Float64").fillna(censor).to_numpy(dtype=float)
    y = counts[other].astype("Float64").fillna(censor).to_numpy(dtype=float)
    d = y - x - float(margin)
    p = 1.0 if np.all(d == 0) else float(wilcoxon(d, zero_method="wilcox", alternative="less").pvalue)
    return {"p": p, "margin": float(margin), "maps": int(len(d)), "median other - ref": float(np.median(y - x))}
