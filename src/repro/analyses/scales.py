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

Synthetic against real footprints. The calibration also runs a real source (``osm:SPEC``,
:mod:`repro.maps.environments`) beside the synthetic one, at the crops that fit, and compares the two
on the statistics that drive visibility (:mod:`repro.maps.morphology`: building fraction, footprint
areas, open run lengths along rows, columns and diagonals, the orientation spread) and on what the
study measures (Algorithm 1's sensors for 90% order 3, its order-3 coverage at 10 sensors).
The decision rule (:func:`verdict`): the generator *matches* real footprints on a statistic when
the two values differ by at most ``rel_tol`` relative to the real one (:data:`REL_TOL`, 25%) and,
where the statistic summarises a distribution, the two samples' Kolmogorov-Smirnov distance is at
most ``ks_tol`` (:data:`KS_TOL`, 0.2). The generator is *adequate for the study* when it matches on
the study's own numbers (the greedy rows); otherwise real footprints are recommended as the
default source. Morphology rows that do not match say why.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from repro.analyses import batches as study
from repro.maps import morphology, morphology as mo
from repro.maps.environments import osm_extracts, osm_mask, sample_environment
from repro.placement.problem import Problem, place

__all__ = ["PAPER", "coverage_at", "scale_statistics", "distance", "sensitivity", "source_kind", "source_label",
           "REL_TOL", "KS_TOL", "map_morphology", "compare_morphology", "greedy_statistics", "compare_greedy",
           "verdict", "maps_note", "independent_crops"]

REL_TOL = 0.25  #: synthetic matches real within this relative difference ...
KS_TOL = 0.2  #: ... and, for a distribution, within this Kolmogorov-Smirnov distance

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


# --------------------------------------------------------------------------------------------
# Synthetic against real footprints
# --------------------------------------------------------------------------------------------


def source_kind(source: str) -> str:
    """What a study table's ``source`` column holds: ``synthetic``, ``masks`` or ``real`` (osm:)."""
    s = str(source)
    if s == "synthetic":
        return "synthetic"
    if s == "masks" or s.startswith("masks:"):
        return "masks"
    if s.startswith("osm:"):
        return "real"
    raise ValueError(f"unknown source {source!r}")


def source_label(source: str) -> str:
    """A source for a reader: ``synthetic``, ``masks``, ``real (helsinki, kotka)``."""
    kind = source_kind(source)
    if kind != "real":
        return kind

    return f"real ({', '.join(_short(e) for e in osm_extracts(source))})"


def _short(extract: str) -> str:
    from pathlib import Path

    return extract[len("bundled:"):] if extract.startswith("bundled:") else Path(extract).name


def maps_note(source: str, n_maps: int, size: int, crops) -> str:
    """Which maps a number comes from: source (and extracts), number of maps, map and crop size."""
    crops = [int(c) for c in np.atleast_1d(crops)]
    scale = ", ".join(f"{c} px ({c / size:g} m per cell)" for c in crops)
    return f"{source_label(source)} maps: {n_maps} per scale, {size} x {size} cells, crops of {scale}"


def map_morphology(source: str, map_seeds, size: int, crop_px: int) -> tuple[pd.DataFrame, dict]:
    """:func:`repro.maps.morphology.summarise` of the study's maps (the cells the visibility kernels
    see: ``labels > 0`` after resampling, at crop_px / size metres per cell) of ``source`` for
    ``map_seeds``. The table gets ``map_seed``, ``extract`` (the osm extract a map was cropped
    from, else the source kind) and ``source`` columns; the pooled dict also ``by_extract``
    (extract -> its own pooled dict)."""
    masks, extracts = [], []
    seeds = [int(s) for s in map_seeds]
    for s in seeds:
        env = sample_environment(size, s, source=source, crop_px=crop_px)
        masks.append(env.labels > 0)
        extracts.append(_short(env.meta["extract"]) if "extract" in env.meta else source_kind(source))
    cell_m = crop_px / size
    table, pooled = morphology.summarise(masks, cell_m)
    table.insert(0, "map_seed", seeds)
    table.insert(1, "extract", extracts)
    table.insert(2, "source", source)
    pooled["by_extract"] = {}
    for e in dict.fromkeys(extracts):
        pooled["by_extract"][e] = morphology.summarise([m for m, x in zip(masks, extracts) if x == e], cell_m)[1]
    return table, pooled


def _row(stat, syn, real, ks=None, what="", rel_tol=REL_TOL, ks_tol=KS_TOL) -> dict:
    rel = abs(syn - real) / abs(real) if real not in (0, None) and np.isfinite(real) else (
        0.0 if syn == real else float("inf"))
    ok = bool(rel <= rel_tol) and (ks is None or not np.isfinite(ks) or ks <= ks_tol)
    return {"statistic": stat, "synthetic": float(syn), "real": float(real), "relative difference": float(rel),
            "KS distance": float("nan") if ks is None else float(ks), "matches": ok, "group": what}


def compare_morphology(syn: tuple[pd.DataFrame, dict], real: tuple[pd.DataFrame, dict], rel_tol: float = REL_TOL,
                       ks_tol: float = KS_TOL) -> pd.DataFrame:
    """Synthetic against real, statistic by statistic, from two :func:`map_morphology` results.

    Rows: building fraction and buildings per map (median over maps; KS over the per-map values),
    footprint area (median and p90 over every building; KS over the buildings), open runs along
    rows, columns and both diagonals (median and p90 per run, the length-weighted median; KS over
    every run), orientation spread 1 - R4 (median over maps with building edges; KS over maps).
    Columns: statistic, synthetic, real, relative difference (to real), KS distance, matches
    (:func:`verdict`'s rule), group (``morphology``)."""
    (ts, ps), (tr, pr) = syn, real
    kw = {"what": "morphology", "rel_tol": rel_tol, "ks_tol": ks_tol}
    rows = [_row("building fraction (median per map)", ts["building_fraction"].median(), tr["building_fraction"].median(),
                 mo.ks_distance(ts["building_fraction"], tr["building_fraction"]), **kw),
            _row("buildings per map (median)", ts["n_buildings"].median(), tr["n_buildings"].median(),
                 mo.ks_distance(ts["n_buildings"], tr["n_buildings"]), **kw)]
    ks_a = mo.ks_distance(ps["areas_m2"], pr["areas_m2"])
    qa, qb = mo.quantiles(ps["areas_m2"]), mo.quantiles(pr["areas_m2"])
    rows += [_row("footprint area, m^2 (median)", qa[0], qb[0], ks_a, **kw),
             _row("footprint area, m^2 (p90)", qa[1], qb[1], ks_a, **kw)]
    for d, name in (("rows", "rows"), ("cols", "columns"), ("diagonals", "diagonals")):
        a, b = ps["runs"][d], pr["runs"][d]
        ks = mo.ks_distance(a, b)
        sa, sb = mo.run_stats(a), mo.run_stats(b)
        rows += [_row(f"open run along {name}, m (median)", sa["median_m"], sb["median_m"], ks, **kw),
                 _row(f"open run along {name}, m (p90)", sa["p90_m"], sb["p90_m"], ks, **kw),
                 _row(f"open run along {name}, m (through a street cell, median)", sa["cell_median_m"],
                      sb["cell_median_m"], ks, **kw)]
    os_, or_ = ts["orientation_spread"].dropna(), tr["orientation_spread"].dropna()
    rows.append(_row("orientation spread 1 - R4 (median per map)", os_.median(), or_.median(),
                     mo.ks_distance(os_, or_), **kw))
    return pd.DataFrame(rows)


def greedy_statistics(summary: pd.DataFrame, traces: pd.DataFrame, max_sensors: int = 200) -> dict:
    """Algorithm 1 (lazy, seed 0, street sensors) on one source at one scale: sensors for 90%
    order 3 (a run that never reached it counts max_sensors + 1) as median and quartiles on the
    maps with buildings and on all maps, and the median order-3 coverage at 10 sensors."""
    main = summary[(summary["method"] == "lazy") & (summary["seed"] == 0) & (summary["where"] == "street")]
    tr = traces[(traces["method"] == "lazy") & (traces["seed"] == 0) & (traces["where"] == "street")]
    n90 = main.set_index("map")["n90"].astype("Float64").fillna(max_sensors + 1).astype(float)
    built = main.set_index("map")["n_buildings"] > 0
    cov10 = coverage_at(tr, "lazy", 10)
    q = lambda x: [float(np.quantile(x, v)) if len(x) else float("nan") for v in (0.25, 0.5, 0.75)]  # noqa: E731
    out = {"maps": int(len(n90)), "maps_with_buildings": int(built.sum())}
    for key, sel in (("built", n90[built]), ("all", n90)):
        out[f"n90_q1_{key}"], out[f"n90_median_{key}"], out[f"n90_q3_{key}"] = q(sel.to_numpy())
    out["cov10_median_built"] = float(cov10[built[built].index.intersection(cov10.index)].median()) if built.any() else float("nan")
    out["cov10_median_all"] = float(cov10.median())
    out["n90_built"] = n90[built].to_numpy()
    out["cov10_built"] = cov10.reindex(built[built].index).to_numpy(float)
    return out


def compare_greedy(syn: dict, real: dict, rel_tol: float = REL_TOL, ks_tol: float = KS_TOL) -> pd.DataFrame:
    """Synthetic against real on the study's numbers (two :func:`greedy_statistics`): sensors for
    90% order 3 (median and quartiles, maps with buildings; median, all maps), order-3 coverage at
    10 sensors (median, maps with buildings and all maps); KS over the per-map values with buildings."""
    kw = {"what": "greedy", "rel_tol": rel_tol, "ks_tol": ks_tol}
    ks_n = mo.ks_distance(syn["n90_built"], real["n90_built"])
    ks_c = mo.ks_distance(syn["cov10_built"], real["cov10_built"])
    rows = [_row("sensors for 90% order 3, maps with buildings (median)", syn["n90_median_built"], real["n90_median_built"], ks_n, **kw),
            _row("sensors for 90% order 3, maps with buildings (lower quartile)", syn["n90_q1_built"], real["n90_q1_built"], **kw),
            _row("sensors for 90% order 3, maps with buildings (upper quartile)", syn["n90_q3_built"], real["n90_q3_built"], **kw),
            _row("sensors for 90% order 3, all maps (median)", syn["n90_median_all"], real["n90_median_all"], **kw),
            _row("order-3 coverage at 10 sensors, maps with buildings (median)", syn["cov10_median_built"],
                 real["cov10_median_built"], ks_c, **kw),
            _row("order-3 coverage at 10 sensors, all maps (median)", syn["cov10_median_all"], real["cov10_median_all"], **kw)]
    return pd.DataFrame(rows)


def independent_crops(spec: str, crop_px: int) -> int:
    """How many non-overlapping ``crop_px`` crops the extracts of an ``osm:SPEC`` source hold
    (per extract floor(rows / crop) x floor(cols / crop) of its 1 m mask): the most maps that
    source can give without two of them sharing ground."""
    total = 0
    for src in osm_extracts(spec):
        m, n = osm_mask(src).shape
        total += (m // int(crop_px)) * (n // int(crop_px))
    return int(total)


def verdict(table: pd.DataFrame, rel_tol: float = REL_TOL, ks_tol: float = KS_TOL, capacity: int | None = None,
            needed: int | None = None) -> dict:
    """The decision rule of the module docstring applied to a :func:`compare_morphology` and
    :func:`compare_greedy` table (concatenated). Returns ``adequate`` (the generator matches on
    every greedy row), ``within`` (on every row), ``differs`` (the statistics that do not match),
    ``worst`` (the largest relative difference and its statistic), ``rule`` and ``text`` (the
    rule and its outcome in words, every failing statistic with its numbers), ``short`` (the
    outcome in one sentence), ``recommendation`` (``synthetic`` or ``real``).

    ``capacity`` (:func:`independent_crops`) and ``needed`` (the maps the profile draws from its
    source: the study's and the surrogate datasets'): real footprints can only become the default
    when their extracts hold at least that many non-overlapping crops; overlapping maps would
    share ground (correlated maps in the paired tests; training maps that overlap validation
    maps). When they do not, the generator stays the default and the outcome says what is
    missing. ``feasible`` in the result says which."""
    t = table.reset_index(drop=True)
    bad = t[~t["matches"]]
    greedy_bad = bad[bad["group"] == "greedy"]
    adequate = bool(len(t[t["group"] == "greedy"]) > 0 and greedy_bad.empty)
    rule = (f"the generator matches real footprints on a statistic when the two differ by at most "
            f"{100 * rel_tol:.0f}% of the real value and, for a distribution, by a Kolmogorov-Smirnov distance of at "
            f"most {ks_tol:g}; it is adequate for the study when it matches on Algorithm 1's sensor counts and "
            "coverage (the study's numbers); otherwise real footprints are recommended as the default")
    finite = t["relative difference"].replace(np.inf, np.nan)
    worst_i = int(finite.idxmax()) if finite.notna().any() else 0
    worst = {"statistic": str(t.loc[worst_i, "statistic"]), "relative difference": float(t.loc[worst_i, "relative difference"])}

    def fmt(r):
        ks = "" if not np.isfinite(r["KS distance"]) else f", KS {r['KS distance']:.2f}"
        return f"{r['statistic']} ({r['synthetic']:.3g} synthetic vs {r['real']:.3g} real{ks})"

    if bad.empty:
        text = (f"the generator is within {100 * rel_tol:.0f}% (KS <= {ks_tol:g}) of real footprints on every statistic "
                f"(largest gap: {worst['statistic']}, {100 * worst['relative difference']:.0f}%): synthetic maps "
                "stay the default")
    elif adequate:
        text = (f"the generator matches on the study's numbers but differs on {len(bad)} morphology statistic(s): "
                + "; ".join(fmt(r) for _, r in bad.iterrows()) + ". Synthetic maps stay adequate for the study")
    else:
        text = (f"the generator differs on the study's numbers: " + "; ".join(fmt(r) for _, r in greedy_bad.iterrows())
                + (f"; and on {len(bad) - len(greedy_bad)} morphology statistic(s): "
                   + "; ".join(fmt(r) for _, r in bad[bad["group"] != "greedy"].iterrows())
                   if len(bad) > len(greedy_bad) else "")
                + ". Real footprints are recommended as the default source")
    n_g, n_m = int((t["group"] == "greedy").sum()), int((t["group"] != "greedy").sum())
    g_bad, m_bad = len(greedy_bad), len(bad) - len(greedy_bad)
    feasible = capacity is None or needed is None or capacity >= needed
    if capacity is not None and needed is not None:
        rule += (f"; real footprints can be the default only if their extracts hold as many non-overlapping crops as "
                 f"the profile draws maps ({needed}: the study's and the surrogate datasets'), so that no two maps "
                 "share ground")
    short = (("the generator matches real footprints on the study's numbers" if adequate else
              f"the generator differs from real footprints on {g_bad} of {n_g} of the study's numbers")
             + f" and on {m_bad} of {n_m} morphology statistics"
             + (f" ({', '.join(bad[bad['group'] != 'greedy']['statistic'])})" if 0 < m_bad <= 5 else ""))
    if adequate:
        short += "; synthetic maps stay the default"
    elif feasible:
        short += "; real footprints are recommended as the default"
    else:
        tail = (f"; real footprints would be recommended, but the extracts hold {capacity} non-overlapping crops for "
                f"the {needed} maps the profile draws: synthetic maps stay the default until more extracts are given "
                "(osm:a.osm.pbf,b.osm.pbf as study.source and surrogate.source)")
        short += tail
        text = text.replace(". Real footprints are recommended as the default source", "") + tail
    return {"adequate": adequate, "within": bool(bad.empty), "differs": list(bad["statistic"]), "worst": worst,
            "rule": rule, "text": text, "short": short, "feasible": feasible,
            "recommendation": "synthetic" if adequate or not feasible else "real"}
