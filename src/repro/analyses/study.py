"""The study's analysis: every method on the sampled maps (the paper's Figures 9-11), its
statistics, figures and claim verdicts. The study *runner* is :mod:`repro.analyses.batches`; this module reads
its tables (or runs a tiny study in place) and turns them into what the report shows.

Data flow::

    maps = study_maps(n_maps, map_seed, size, crop_px, source)      # the maps, regenerated
    summary, traces = study_tables(summary_paths, traces_paths, maps, max_sensors=200)
    result = analyse(summary, traces, maps, max_sensors=200, alpha=0.05)
    rows = study_claims.claims(result, plan)                         # the claim rows (the plan's rules)
    fig_sensors_needed(result), fig_pvalues(result), ...             # figures (matplotlib Figures)

Conventions. A count of sensors is the number placed when order-3 coverage (of the free volume)
first reaches the threshold; a run that never reaches it within ``max_sensors`` counts as
``max_sensors + 1`` (:attr:`StudyResult.censor`), as in :func:`repro.analyses.batches.paired_tests`. Every
statistic is given on *all maps* and on the *non-empty maps* (building fraction > 0): a map
without a building is seen to 100% by any 3 sensors, so such maps are ties in every paired test,
and the verdicts' paired tests (:mod:`repro.analyses.study_claims`, by the analysis plan) use the
non-empty maps. The paper's comparison is at street level
(``where == "street"``), placement seed 0; the ``anywhere`` runs (sensors on any cell, rooftops
included) answer what the street restriction costs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from repro.analyses.plots import new_figure as _figure
from repro.analyses import batches as study
from repro.analyses import method_label
from repro.analyses.inference import min_p
from repro.base.errors import ReproError
from repro.maps.selection import study_squares

__all__ = ["SUBSETS", "CORE", "MapSet", "StudyResult", "study_maps", "maps_line", "study_tables", "check_maps",
           "study_methods", "censored_counts", "quartiles", "tests_on", "min_p", "pvalue_matrix",
           "saturation_table", "spread_over_seeds", "analyse", "HEIGHTS_WORDS",
           "overview_table", "quartile_table", "tests_table", "saturation_summary",
           "spread_table", "compute_table", "unreached_kind", "unreached_table", "fig_map_gallery", "fig_building_fractions", "fig_sensors_needed",
           "fig_scatter", "fig_pvalues", "fig_saturation", "fig_spread"]

#: The two sets of maps every statistic is given on: all maps (the primary) and the maps with at
#: least one building cell.
SUBSETS = ("all maps", "non-empty maps")

#: The paper's three methods (the claims study-70 and study-90-random are about these).
CORE = ("lazy", "parallel", "random")

#: The thresholds of order-3 coverage the study records, and their summary columns.
THRESHOLDS = {"n90": "90%", "n70": "70%"}

_REPORT = "study.html"
_WILCOXON = "Wilcoxon signed-rank"


# ---------------------------------------------------------------------------------------------
# The maps
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapSet:
    """The study's maps, regenerated from their seeds exactly as :func:`repro.analyses.batches.run_batch` samples
    them (map ``i`` has seed ``map_seed + i``).

    Attributes
    ----------
    seeds : (n,) int64, the maps' seeds
    heights : tuple of n (M, M) float64 arrays, obstacle tops in domain units (0 = street)
    building_fraction : (n,) float64, share of building cells in [0, 1]
    n_buildings : (n,) int64, buildings (connected footprints) per map
    size, crop_px : cells per side, and source pixels (1 m each) per side of each crop
    source : "synthetic", "masks:PATH" or "osm:SPEC" (:func:`repro.maps.environments.sample_environment`)
    map_seed : the first seed
    squares : for grid crops, per map its square (mask file or extract, row0, col0) of
        :func:`repro.maps.selection.study_squares`; () for random crops
    select : which squares of a grid-crop set, "all" or "paper" (:data:`repro.maps.selection.SELECTIONS`)
    """

    seeds: np.ndarray
    heights: tuple
    building_fraction: np.ndarray
    n_buildings: np.ndarray
    size: int
    crop_px: int
    source: str
    map_seed: int
    squares: tuple = ()
    select: str = "all"

    @property
    def n(self) -> int:
        return len(self.seeds)

    @property
    def metres_per_cell(self) -> float:
        return self.crop_px / self.size

    @property
    def nonempty(self) -> np.ndarray:
        """(n,) bool: the maps with at least one building cell."""
        return self.building_fraction > 0

    def info(self) -> pd.DataFrame:
        """One row per map (index ``map``): ``map_seed``, ``building_fraction`` (0-1), ``n_buildings``."""
        return pd.DataFrame({"map_seed": self.seeds, "building_fraction": self.building_fraction,
                             "n_buildings": self.n_buildings}, index=pd.RangeIndex(self.n, name="map"))

    def subset(self, name: str) -> np.ndarray:
        """The map indices (int64) of subset ``name`` (one of :data:`SUBSETS`)."""
        if name == SUBSETS[0]:
            return np.arange(self.n)
        if name == SUBSETS[1]:
            return np.flatnonzero(self.nonempty)
        raise ValueError(f"subset must be one of {SUBSETS}, got {name!r}")


def study_maps(n_maps: int, map_seed: int, size: int, crop_px: int, source: str = "synthetic",
               crops: str = "random", select: str = "all") -> MapSet:
    """Regenerate the study's ``n_maps`` maps (:func:`repro.analyses.batches.study_map` of each of
    :func:`repro.analyses.batches.map_seeds`); deterministic in its arguments. ``crops="grid"``:
    map i is square i of :func:`repro.maps.selection.study_squares` with ``select`` ("all": the
    seeded order of :func:`repro.maps.environments.grid_crops`; "paper": the squares chosen to be
    like the paper's maps), as ``repro study batch --crops grid --select SELECT``; a ValueError
    when the source holds fewer than ``n_maps`` such squares, or ``select`` is not "all" for
    random crops."""
    seeds = study.map_seeds(n_maps, map_seed)
    squares = ()
    if crops == "grid":
        try:
            squares = tuple(study_squares(source, crop_px, size, n_maps, map_seed, select))
        except ReproError as err:
            raise ValueError(str(err)) from None
    elif crops != "random":
        raise ValueError(f"crops must be 'random' or 'grid', got {crops!r}")
    elif select != "all":
        raise ValueError(f"select={select!r} chooses among grid squares; random crops take select='all'")
    envs = [study.study_map(s, size, crop_px, source, crop_at=squares[i] if squares else None)
            for i, s in enumerate(seeds)]
    return MapSet(seeds=np.asarray(seeds, dtype=np.int64), heights=tuple(e.heights for e in envs),
                  building_fraction=np.array([e.building_fraction for e in envs], dtype=np.float64),
                  n_buildings=np.array([e.n_buildings for e in envs], dtype=np.int64), size=int(size),
                  crop_px=int(crop_px), source=str(source), map_seed=int(map_seed), squares=squares,
                  select=str(select))


def _source_words(source: str) -> str:
    if source == "synthetic":
        return "synthetic generator (repro.maps.environments, footprints at 1 m per pixel)"
    kind, _, what = source.partition(":")
    if kind == "masks":
        return f"footprint masks from file ({what})"
    if kind == "osm":
        return f"OpenStreetMap footprints ({what})"
    return source


def _seed_range(maps: MapSet) -> str:
    if maps.n == 0:
        return "no seeds"
    return f"seed {maps.seeds[0]}" if maps.n == 1 else f"seeds {maps.seeds[0]}-{maps.seeds[-1]}"


def _squares_words(maps: MapSet) -> str:
    from collections import Counter

    per = Counter(sq[0] for sq in maps.squares)
    return ", ".join(f"{n} of {item.removeprefix('bundled:')}" for item, n in per.items())


def maps_line(maps: MapSet) -> str:
    """The line every report states about its maps: source, seeds, size and scale, empty maps."""
    empty = int((~maps.nonempty).sum())
    if maps.squares:
        kind, _, what = maps.source.partition(":")
        where = f"the OpenStreetMap extracts {what}" if kind == "osm" else f"the footprint masks {what}"
        return (f"{maps.n} non-overlapping {maps.crop_px} m squares of {where} ("
                f"{_squares_words(maps)}; order and heights from seed {maps.map_seed}), {maps.size} x {maps.size} "
                f"cells ({maps.metres_per_cell:g} m per cell); {empty} of them without any building")
    return (f"{maps.n} maps from the {_source_words(maps.source)}, {_seed_range(maps)} (map i: seed "
            f"{maps.map_seed} + i), {maps.size} x {maps.size} cells from {maps.crop_px} px crops "
            f"({maps.metres_per_cell:g} m per cell); {empty} of them without any building")


def _maps_short(maps: MapSet) -> str:
    kind = maps.source.partition(":")[0]
    if maps.squares:
        return (f"real footprints, {maps.n} non-overlapping squares of {maps.source.partition(':')[2]} ("
                f"{maps.size}^2 at {maps.metres_per_cell:g} m per cell)")
    return f"{kind}, {_seed_range(maps)} ({maps.n} maps, {maps.size}^2 at {maps.metres_per_cell:g} m per cell)"


# ---------------------------------------------------------------------------------------------
# The tables
# ---------------------------------------------------------------------------------------------


def study_tables(summary_paths, traces_paths, maps: MapSet, *, max_sensors: int = 200,
                 spread_seeds=(1, 2), where=("street", "anywhere")) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The study's (summary, traces) tables: read from the workflow's parquet files, or, when
    ``summary_paths`` is None, a tiny study run in place on ``maps`` (Algorithm 1, Algorithm 2 and
    random on every placement rule of ``where``; Algorithm 1 and random also with ``spread_seeds``;
    grid maps, :attr:`MapSet.squares`, as ``repro study batch --crops grid``). Checked against
    ``maps`` (:func:`check_maps`)."""
    if summary_paths is None:
        spread = ["lazy", "random"] if spread_seeds else []
        parts = [study.run_batch(range(maps.n), n_maps=maps.n, map_seed=maps.map_seed, size=maps.size,
                                 crop_px=maps.crop_px, source=maps.source, spread_methods=spread,
                                 spread_seeds=list(spread_seeds), where=w, max_sensors=max_sensors,
                                 crops="grid" if maps.squares else "random", select=maps.select) for w in where]
        summary = pd.concat([p[0] for p in parts], ignore_index=True)
        traces = pd.concat([p[1] for p in parts], ignore_index=True)
        summary = study.with_timings(summary, pd.concat([p[2] for p in parts], ignore_index=True))
    else:
        summary, traces = study.load_summary(list(summary_paths)), study.load_tables(list(traces_paths or []))
    check_maps(summary, maps)
    return summary, traces


def check_maps(summary: pd.DataFrame, maps: MapSet) -> None:
    """Raise ValueError unless every map of ``summary`` is one of ``maps``: index in range, the
    same seed and the same building fraction (to 1e-12) as regenerated."""
    if summary.empty:
        raise ValueError("the study's summary table is empty")
    kind = "masks" if maps.source.startswith("masks:") else maps.source  # as repro.analyses.batches.run_batch records it
    if "source" in summary and summary["source"].notna().any():
        other = sorted(set(summary["source"].dropna()) - {kind})
        if other:
            raise ValueError(f"the summary's maps come from {other}, the report's from {kind!r}: source differs")
    first = summary.groupby("map")[["map_seed"] + (["building_fraction"] if "building_fraction" in summary else [])]
    first = first.first()
    bad = [int(m) for m in first.index if not 0 <= int(m) < maps.n]
    if bad:
        raise ValueError(f"the summary has maps {bad[:5]} outside the study's 0..{maps.n - 1}: n_maps differs")
    for m, row in first.iterrows():
        if int(row["map_seed"]) != int(maps.seeds[m]):
            raise ValueError(f"map {m}: the summary's seed {int(row['map_seed'])} is not the study's "
                             f"{int(maps.seeds[m])}: map_seed differs")
        bf = row.get("building_fraction", np.nan)
        if pd.notna(bf) and abs(float(bf) - maps.building_fraction[m]) > 1e-12:
            raise ValueError(f"map {m}: building fraction {float(bf):.4f} in the summary, "
                             f"{maps.building_fraction[m]:.4f} regenerated: map_size, crop_px or source differs")
    if maps.squares:
        if "crop_row" not in summary:
            raise ValueError("the summary has random crops, the report grid squares: run it with --crops grid")
        at = summary.groupby("map")[["extract", "crop_row", "crop_col"]].first()
        for m, row in at.iterrows():
            if (row["extract"], int(row["crop_row"]), int(row["crop_col"])) != tuple(maps.squares[m][:1]) + tuple(
                    int(v) for v in maps.squares[m][1:]):
                raise ValueError(f"map {m}: the summary's square {tuple(row)} is not the report's "
                                 f"{maps.squares[m]}: map_seed or crop_px differs")
    elif "crop_row" in summary and summary["crop_row"].notna().any():
        raise ValueError("the summary has grid squares, the report random crops")


def study_methods(summary: pd.DataFrame, where: str = "street") -> list[str]:
    """The methods with placement-seed-0 runs under ``where``, the paper's three first
    (:data:`CORE`), then the others (greedy with the networks) sorted."""
    run = summary[(summary["method"] != "none") & (summary["where"] == where) & (summary["seed"] == 0)]
    have = set(run["method"])
    return [m for m in CORE if m in have] + sorted(have - set(CORE))


def _runs(summary: pd.DataFrame, where: str, seed: int = 0) -> pd.DataFrame:
    return summary[(summary["method"] != "none") & (summary["where"] == where) & (summary["seed"] == seed)]


def censored_counts(summary: pd.DataFrame, column: str, methods, censor: int, where: str = "street",
                    maps=None, seed: int = 0) -> pd.DataFrame:
    """Sensors needed per map (rows, index ``map``) and method (columns, in ``methods`` order):
    ``column`` (``n70``, ``n90``) of the runs under ``where`` with placement seed ``seed``, float64,
    ``censor`` where the threshold was not reached. ``maps``: keep only these map indices."""
    runs = _runs(summary, where, seed)
    if maps is not None:
        runs = runs[runs["map"].isin(np.asarray(maps))]
    runs = runs[runs["method"].isin(list(methods))]
    if runs.duplicated(["map", "method"]).any():
        raise ValueError("several rows per (map, method, where, seed) in the summary")
    wide = runs.pivot(index="map", columns="method", values=column).reindex(columns=list(methods))
    return wide.astype("Float64").fillna(float(censor)).astype(np.float64)


def _not_reached(summary, column, methods, where, maps, seed=0) -> pd.Series:
    runs = _runs(summary, where, seed)
    runs = runs[runs["map"].isin(np.asarray(maps)) & runs["method"].isin(list(methods))]
    return runs.groupby("method")[column].apply(lambda s: int(s.isna().sum())).reindex(list(methods)).fillna(0)


def quartiles(counts: pd.DataFrame) -> pd.DataFrame:
    """q25, median and q75 (linear interpolation, ``numpy.percentile``) of each column of
    ``counts`` (maps x methods): one row per method."""
    q = np.percentile(counts.to_numpy(float), [25, 50, 75], axis=0) if len(counts) else \
        np.full((3, counts.shape[1]), np.nan)
    return pd.DataFrame(q.T, index=counts.columns, columns=["q25", "median", "q75"])


def tests_on(summary: pd.DataFrame, column: str, methods, censor: int, maps) -> pd.DataFrame:
    """:func:`repro.analyses.batches.paired_tests` (two-sided Wilcoxon signed-rank, paired maps) of the street
    runs on the map indices ``maps``, with ``untied`` (maps where the pair differs) and ``min_p``
    (:func:`min_p`); an empty table when no map is left."""
    runs = _runs(summary, "street")
    runs = runs[runs["map"].isin(np.asarray(maps)) & runs["method"].isin(list(methods))]
    if runs.empty:
        return pd.DataFrame(columns=["a", "b", "maps", "median a - b", "a better on", "b better on", "statistic",
                                     "p", "untied", "min_p"])
    t = study.paired_tests(runs, column, list(methods), censor)
    t["untied"] = t["a better on"] + t["b better on"]
    t["min_p"] = [min_p(n, "two") for n in t["untied"]]
    return t


def _pair(tests: pd.DataFrame, a: str, b: str) -> dict | None:
    """The row of ``tests`` for methods a and b (either order), oriented as a - b."""
    r = tests[(tests["a"] == a) & (tests["b"] == b)]
    if len(r):
        return r.iloc[0].to_dict()
    r = tests[(tests["a"] == b) & (tests["b"] == a)]
    if len(r):
        d = r.iloc[0].to_dict()
        return dict(d, a=a, b=b, **{"median a - b": -d["median a - b"], "a better on": d["b better on"],
                                    "b better on": d["a better on"]})
    return None


def pvalue_matrix(tests: pd.DataFrame, methods) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(p, diff): methods x methods DataFrames from a :func:`tests_on` table; ``p[a][b]`` the
    two-sided p-value of a vs b (symmetric), ``diff.loc[a, b]`` the median per-map difference
    a - b in sensors (antisymmetric); NaN on the diagonal and for pairs not tested."""
    methods = list(methods)
    p = pd.DataFrame(np.nan, index=methods, columns=methods)
    d = p.copy()
    for a in methods:
        for b in methods:
            if a == b:
                continue
            r = _pair(tests, a, b)
            if r is not None:
                p.loc[a, b], d.loc[a, b] = float(r["p"]), float(r["median a - b"])
    return p, d


def saturation_table(summary: pd.DataFrame, traces: pd.DataFrame, maps: MapSet, max_sensors: int,
                     threshold: float = 0.9) -> pd.DataFrame:
    """Algorithm 1 (``lazy``, seed 0) on each map, streets against anywhere: one row per map
    (index ``map``) with ``building_fraction``, ``street n90`` / ``anywhere n90`` (Int64, <NA> when
    not reached within ``max_sensors``), ``street ceiling`` / ``anywhere ceiling`` (order-3 coverage
    with every candidate a sensor, 0-1), ``street final`` (order-3 coverage at the end, 0-1),
    ``street stop``, ``street n90 of ceiling`` (sensors for ``threshold`` x the street ceiling),
    ``saturated`` (street run short of ``threshold``) and ``lifted`` (saturated, while the
    anywhere run reached it); the anywhere columns are <NA> where the study ran no anywhere runs."""
    col = f"n{round(100 * threshold)}"
    out = maps.info()[["building_fraction"]].copy()
    for w in ("street", "anywhere"):
        r = _runs(summary, w)
        r = r[r["method"] == "lazy"].set_index("map")
        out[f"{w} {col}"] = r[col].reindex(out.index).astype("Int64") if col in r else pd.array([pd.NA] * maps.n,
                                                                                                  "Int64")
        out[f"{w} ceiling"] = r["ceiling"].reindex(out.index) if "ceiling" in r else np.nan
        if w == "street":
            out["street final"] = r["final"].reindex(out.index) if "final" in r else np.nan
            out["street stop"] = r["stop_reason"].reindex(out.index) if "stop_reason" in r else None
    ran = _runs(summary, "street")
    ran = set(ran[ran["method"] == "lazy"]["map"])
    t = traces[(traces["method"] == "lazy") & (traces["where"] == "street") & (traces["seed"] == 0)] \
        if len(traces) else traces
    of_ceiling = {}
    for m in out.index:
        tm = t[t["map"] == m] if len(t) else t
        hit = tm[tm["order3"] >= threshold * out.loc[m, "street ceiling"]] if len(tm) else tm
        of_ceiling[m] = int(hit["step"].min()) if len(hit) else pd.NA
    out[f"street {col} of ceiling"] = pd.array([of_ceiling[m] for m in out.index], dtype="Int64")
    out["ran"] = out.index.isin(sorted(ran))
    out["saturated"] = out["ran"] & out[f"street {col}"].isna()
    out["lifted"] = out["saturated"] & out[f"anywhere {col}"].notna()
    return out


def spread_over_seeds(summary: pd.DataFrame, censor: int, methods=("lazy", "random"),
                      column: str = "n90") -> pd.DataFrame:
    """How much the placement seed moves the count: one row per (method, map) of the street runs
    with ``spread`` = max - min of ``column`` (censored) over the seeds run, and ``seeds``, the
    number of seeds; only methods with more than one seed."""
    r = summary[(summary["method"].isin(list(methods))) & (summary["where"] == "street")]
    rows = []
    for (m, mp), g in r.groupby(["method", "map"], sort=True):
        v = g[column].astype("Float64").fillna(float(censor)).to_numpy(float)
        rows.append({"method": m, "map": int(mp), "spread": float(v.max() - v.min()),
                     "seeds": int(g["seed"].nunique())})
    df = pd.DataFrame(rows, columns=["method", "map", "spread", "seeds"])
    many = df.groupby("method")["seeds"].transform("max") > 1 if len(df) else pd.Series([], dtype=bool)
    return df[many].reset_index(drop=True)


def unreached_kind(stop_reason: str, final: float, ceiling: float, threshold: float = 0.9) -> str:
    """Why a run stopped short of ``threshold`` (fractions in 0-1): 'ceiling below the target' when
    every candidate a sensor would not reach it (the placement rule's limit, whatever the method);
    'saturated at the ceiling' when no candidate gained any more (stop reason ``saturated``);
    Algorithm 2's sequences ended (``sequences_done``); 'plateau at the cap' when the run was still gaining at
    max_sensors (the paper's end stage: "continually add new sensors"); else the stop reason."""
    if ceiling < threshold:
        return "ceiling below the target"
    if stop_reason == "sequences_done":
        return "Algorithm 2's sequences ended (each met its G_1 goal or saturated) short of the target"
    if stop_reason == "saturated":
        return "saturated at the ceiling" if final >= ceiling - 1e-9 else "saturated below the ceiling"
    if stop_reason == "max_sensors":
        return "plateau at the cap"
    return str(stop_reason)


def unreached_table(summary: pd.DataFrame, max_sensors: int, threshold: float = 0.9) -> pd.DataFrame:
    """Every run (placement seed 0, every method and placement rule) short of ``threshold``: one
    row with its map, method, placement rule, stop reason, sensors placed, final and ceiling
    order-3 coverage (%), the gap between them (points) and :func:`unreached_kind`."""
    col = f"n{round(100 * threshold)}"
    r = summary[(summary["method"] != "none") & (summary["seed"] == 0)]
    r = r[r[col].isna()] if col in r else r.iloc[0:0]
    rows = [{"map": int(x["map"]), "method": method_label(x["method"]), "where": x["where"],
             "stop reason": x["stop_reason"], "sensors placed": int(x["n_sensors"]),
             "final (%)": round(100 * float(x["final"]), 2), "ceiling (%)": round(100 * float(x["ceiling"]), 2),
             "gap to ceiling (points)": round(100 * (float(x["ceiling"]) - float(x["final"])), 2),
             "why": unreached_kind(x["stop_reason"], float(x["final"]), float(x["ceiling"]), threshold)}
            for _, x in r.sort_values(["where", "method", "map"]).iterrows()]
    cols = ["map", "method", "where", "stop reason", "sensors placed", "final (%)", "ceiling (%)",
            "gap to ceiling (points)", "why"]
    return pd.DataFrame(rows, columns=cols)


# ---------------------------------------------------------------------------------------------
# The analysis
# ---------------------------------------------------------------------------------------------


@dataclass
class StudyResult:
    """Everything the study's report shows, computed by :func:`analyse`.

    ``counts[(column, subset)]``: maps x methods float64 sensor counts (censored at ``censor``);
    ``not_reached[(column, subset)]``: method -> runs short of the threshold; ``tests[(column,
    subset)]``: :func:`tests_on` tables; ``saturation``: :func:`saturation_table`; ``spread``:
    :func:`spread_over_seeds`; ``traces``: the street, seed-0 traces of ``methods`` (order1..3 in
    0-1 after each step); ``anywhere``: whether the study ran sensors anywhere."""

    maps: MapSet
    alpha: float
    max_sensors: int
    methods: list
    counts: dict
    not_reached: dict
    tests: dict
    saturation: pd.DataFrame
    spread: pd.DataFrame
    traces: pd.DataFrame
    summary: pd.DataFrame
    anywhere: bool
    extra: dict = field(default_factory=dict)

    @property
    def censor(self) -> int:
        return self.max_sensors + 1

    def n_maps(self, subset: str) -> int:
        """Maps of ``subset`` with street runs."""
        return len(self.counts[("n90", subset)])


def analyse(summary: pd.DataFrame, traces: pd.DataFrame, maps: MapSet, *, max_sensors: int = 200,
            alpha: float = 0.05) -> StudyResult:
    """All the study's statistics, on all maps and on the non-empty maps (:data:`SUBSETS`)."""
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    censor = int(max_sensors) + 1
    methods = study_methods(summary)
    if not methods:
        raise ValueError("the summary has no street runs with placement seed 0")
    runs = _runs(summary, "street")
    ran = set(runs["map"])
    for m in methods:
        missing = sorted(ran - set(runs.loc[runs["method"] == m, "map"]))
        if missing:  # a run absent would count as a run short of the threshold
            raise ValueError(f"method {m!r} has no street run on maps {missing[:5]}: the study tables are "
                             "incomplete")
    counts, missing, tests = {}, {}, {}
    for col in THRESHOLDS:
        for sub in SUBSETS:
            idx = maps.subset(sub)
            counts[(col, sub)] = censored_counts(summary, col, methods, censor, maps=idx)
            missing[(col, sub)] = _not_reached(summary, col, methods, "street", idx)
            tests[(col, sub)] = tests_on(summary, col, methods, censor, idx)
    tr = traces[(traces["where"] == "street") & (traces["seed"] == 0) & traces["method"].isin(methods)] \
        if len(traces) else traces
    anywhere = bool(((summary["where"] == "anywhere") & (summary["method"] == "lazy")).any())
    return StudyResult(maps=maps, alpha=float(alpha), max_sensors=int(max_sensors), methods=methods, counts=counts,
                       not_reached=missing, tests=tests,
                       saturation=saturation_table(summary, traces, maps, max_sensors),
                       spread=spread_over_seeds(summary, censor), traces=tr.reset_index(drop=True), summary=summary,
                       anywhere=anywhere)


def _signed(x: float) -> str:
    """A difference in sensors with its sign: +0, -0.5, +7 (never '-0')."""
    x = float(x)
    return "+0" if x == 0 else f"{x:+g}"


def _core_pairs(methods) -> list[tuple[str, str]]:
    core = [m for m in CORE if m in methods]
    return [(a, b) for i, a in enumerate(core) for b in core[i + 1:]]


#: The height convention of every sampled map, in words (the index's banner).
HEIGHTS_WORDS = ("each building's height drawn U(0, 1) in units of the map's side, as the paper does (on a 256 m "
                 "map up to 256 m); the calibration report measures storey heights instead")


# ---------------------------------------------------------------------------------------------
# Tables the report shows
# ---------------------------------------------------------------------------------------------


def overview_table(res: StudyResult) -> pd.DataFrame:
    """The study at a glance: maps, how many are empty or nearly so, scale, methods, rules."""
    m = res.maps
    bf = 100 * m.building_fraction
    rules = sorted(set(res.summary["where"]))
    v = {
        "maps": m.n,
        "maps without any building": int((bf == 0).sum()),
        "maps under 2% buildings": int((bf < 2).sum()),
        "median building fraction, all maps (%)": round(float(np.median(bf)), 1) if m.n else np.nan,
        "median building fraction, non-empty maps (%)": round(float(np.median(bf[bf > 0])), 1) if (bf > 0).any()
        else np.nan,
        "cells per map": f"{m.size} x {m.size}",
        "metres per cell": f"{m.metres_per_cell:g}",
        "methods (street)": ", ".join(method_label(x) for x in res.methods),
        "placement rules": ", ".join(rules),
        "sensors at most (a run short of the threshold counts as)": f"{res.max_sensors} ({res.censor})",
    }
    return pd.Series(v, dtype=object).to_frame("value")


def quartile_table(res: StudyResult) -> pd.DataFrame:
    """Sensors needed (street, seed 0): q25, median, q75 and runs not reaching the threshold, per
    threshold and method (rows), on all maps and on non-empty maps (column groups)."""
    blocks = {}
    for sub in SUBSETS:
        parts = []
        for col, th in THRESHOLDS.items():
            q = quartiles(res.counts[(col, sub)])
            q["not reached"] = res.not_reached[(col, sub)].astype(int)
            q.index = pd.MultiIndex.from_tuples([(th, method_label(x)) for x in q.index], names=["threshold", "method"])
            parts.append(q)
        blocks[f"{sub} ({res.n_maps(sub)})"] = pd.concat(parts)
    return pd.concat(blocks, axis=1)


def tests_table(res: StudyResult) -> pd.DataFrame:
    """The pairs of the paper's three methods (the claims' pairs): two-sided p, median difference
    (a - b, sensors) and untied maps, per threshold, on all maps and on non-empty maps."""
    out = {}
    for sub in SUBSETS:
        for col, th in THRESHOLDS.items():
            t = res.tests[(col, sub)]
            for a, b in _core_pairs(res.methods):
                r = _pair(t, a, b)
                if r is None:
                    continue
                key = (th, f"{method_label(a)} vs {method_label(b)}")
                out.setdefault(key, {})
                out[key].update({(sub, "p"): float(r["p"]), (sub, "median a - b"): float(r["median a - b"]),
                                 (sub, "n untied"): int(r["untied"])})
    df = pd.DataFrame.from_dict(out, orient="index")
    if len(df):
        df.index = pd.MultiIndex.from_tuples(df.index, names=["threshold", "pair (a vs b)"])
        df.columns = pd.MultiIndex.from_tuples(df.columns)
    return df


def saturation_summary(res: StudyResult) -> pd.DataFrame:
    """The saturation numbers (Algorithm 1, seed 0), on all maps and on non-empty maps."""
    cols = {}
    for sub in SUBSETS:
        s = res.saturation.loc[res.maps.subset(sub)]
        s = s[s["ran"]]
        st = s["street n90"].astype("Float64").fillna(float(res.censor))
        an = s["anywhere n90"].astype("Float64").fillna(float(res.censor))
        cols[f"{sub} ({len(s)})"] = {
            "maps whose street ceiling is below 90%": int((s["street ceiling"] < 0.9).sum()),
            "median street ceiling, order 3 (%)": round(100 * float(s["street ceiling"].median()), 2) if len(s)
            else np.nan,
            f"street runs short of 90% within {res.max_sensors} sensors": int(s["saturated"].sum()),
            "... of which sensors anywhere reach 90%": int(s["lifted"].sum()) if res.anywhere else "not run",
            "median sensors for 90% of the street ceiling": float(s["street n90 of ceiling"].astype("Float64").median())
            if len(s) else np.nan,
            "median sensors for 90%, streets": float(st.median()) if len(s) else np.nan,
            "median sensors for 90%, anywhere": float(an.median()) if res.anywhere and len(s) else np.nan,
        }
    return pd.DataFrame({k: pd.Series(v, dtype=object) for k, v in cols.items()})


def spread_table(res: StudyResult) -> pd.DataFrame:
    """Spread of the sensors for 90% over placement seeds (max - min per map): mean, median and max
    per method, on all maps and on non-empty maps, with the number of seeds."""
    sp = res.spread
    out = {}
    for sub in SUBSETS:
        s = sp[sp["map"].isin(res.maps.subset(sub))]
        g = s.groupby("method")["spread"]
        out[(sub, "mean")] = g.mean().round(2)
        out[(sub, "median")] = g.median()
        out[(sub, "max")] = g.max()
    df = pd.DataFrame(out)
    if len(sp):
        df[("", "seeds")] = sp.groupby("method")["seeds"].max()
    df.index = [method_label(m) for m in df.index]
    return df


def compute_table(res: StudyResult) -> pd.DataFrame:
    """Seconds of compute per placement rule (viewshed tables and ceilings once per map, plus every
    run): measured, so they vary from run to run; NaN without timings."""
    s = res.summary
    ok = s[s["error"] == ""] if "error" in s else s
    if "build_s" not in ok or "run_s" not in ok:
        return pd.DataFrame({"seconds": []})
    cost = {}
    for w, d in ok.groupby("where"):
        cost[f"compute, {w} (viewsheds, ceiling, every method and seed; s)"] = round(
            float(d.groupby("map")["build_s"].first().sum() + d["run_s"].sum()), 1)
    return pd.Series(cost, dtype=float).to_frame("seconds")


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------



def _integer_axis(axis) -> None:
    """Whole-number ticks on a count axis."""
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True))


def _count_scale(ax, which: str = "y") -> None:
    """A log scale for a count of sensors (3 to a few hundred) on ``ax``'s ``which`` axis ('x' or
    'y'), ticked in plain numbers."""
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator, ScalarFormatter

    (ax.set_yscale if which == "y" else ax.set_xscale)("log")
    lo, hi = ax.get_ylim() if which == "y" else ax.get_xlim()
    axis = ax.yaxis if which == "y" else ax.xaxis
    if hi - lo <= 12:
        ticks = list(range(max(1, int(np.ceil(lo))), int(np.floor(hi)) + 1))
    else:
        ticks = [t for t in (1, 2, 3, 5, 10, 20, 30, 50, 100, 200, 300, 500, 1000) if lo <= t <= hi]
    axis.set_major_locator(FixedLocator(ticks))
    axis.set_major_formatter(ScalarFormatter())
    axis.set_minor_locator(NullLocator())
    axis.set_minor_formatter(NullFormatter())


def _colour(i: int):
    import matplotlib

    return matplotlib.colormaps["tab10"](i % 10)


def fig_map_gallery(maps: MapSet, max_maps: int = 100):
    """Small multiples of the study's maps (first ``max_maps``): building height in domain units
    (streets white), each titled with its seed and building fraction; one colour bar."""
    import matplotlib

    n = min(maps.n, max_maps)
    ncols = min(10, max(n, 1))
    nrows = max(1, -(-n // ncols))
    fig = _figure((max(8.0, 1.15 * ncols + 1.4), 1.35 * nrows + 0.9))
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    im = None
    for i, ax in enumerate(axes):
        ax.set_xticks([]), ax.set_yticks([])
        if i >= n:
            ax.set_axis_off()
            continue
        h = np.ma.masked_where(maps.heights[i] <= 0, maps.heights[i])
        im = ax.imshow(h, cmap=cmap, vmin=0, vmax=1, interpolation="nearest")
        ax.set_title(f"seed {maps.seeds[i]}\n{100 * maps.building_fraction[i]:.1f}% buildings", fontsize=7)
        if not maps.nonempty[i]:
            ax.text(0.5, 0.5, "no building", ha="center", va="center", fontsize=7, color="0.5", transform=ax.transAxes)
        for sp in ax.spines.values():
            sp.set_color("0.6")
    if im is not None:
        cb = fig.colorbar(im, ax=list(axes), shrink=0.9, aspect=30)
        cb.set_label("building height\n(domain units, top = 1)", fontsize=8)
    more = f" (first {n} of {maps.n})" if n < maps.n else ""
    fig.suptitle(f"The study's maps{more}: {maps.size} x {maps.size} cells at {maps.metres_per_cell:g} m per cell,\n"
                 f"streets white; {int((~maps.nonempty).sum())} of {maps.n} maps have no building")
    return fig


def fig_building_fractions(maps: MapSet):
    """Histogram of the maps' building fractions (% of cells), 1-percentage-point bins, with the
    maps without any building counted apart."""
    fig = _figure((7, 3.2))
    ax = fig.subplots()
    bf = 100 * maps.building_fraction
    top = max(1.0, float(np.ceil(bf.max()))) if maps.n else 1.0
    ax.hist(bf[bf > 0], bins=np.arange(0, top + 1, 1.0), color=_colour(0), label="maps with buildings")
    n0 = int((bf == 0).sum())
    ax.bar(-0.5, n0, width=0.8, color="0.4", label=f"no building ({n0} maps)")
    ax.set_xlabel("building fraction (% of cells)")
    ax.set_ylabel("maps")
    _integer_axis(ax.yaxis)
    ax.set_xlim(-1.2, top + 1)
    ax.legend(fontsize=8)
    ax.set_title(f"Building fraction of the {maps.n} study maps: {n0} without a building, "
                 f"{int((bf < 2).sum())} under 2% (those included)")
    return fig


def _boxes(ax, data: list, positions, colour, label):
    bp = ax.boxplot(data, positions=positions, widths=0.34, whis=(0, 100), patch_artist=True,
                    medianprops={"color": "k"})
    for b in bp["boxes"]:
        b.set_facecolor(colour)
        b.set_alpha(0.6)
    bp["boxes"][0].set_label(label)


def fig_sensors_needed(res: StudyResult):
    """The paper's box plots (Figures 9 and 10): sensors needed for 90% and for 70% order-3
    coverage, per method (street, seed 0), on all maps and on non-empty maps side by side; boxes
    are the quartiles, whiskers min and max; runs short of the threshold sit at the censor line."""
    fig = _figure((12, 4.6))
    axes = fig.subplots(1, 2)
    x = np.arange(len(res.methods))
    for ax, (col, th) in zip(axes, THRESHOLDS.items()):
        for j, sub in enumerate(SUBSETS):
            c = res.counts[(col, sub)]
            if len(c) == 0:
                continue
            _boxes(ax, [c[m].to_numpy() for m in res.methods], x + (j - 0.5) * 0.38, _colour(j),
                   f"{sub} ({len(c)})")
            for i, m in enumerate(res.methods):
                miss = int(res.not_reached[(col, sub)].get(m, 0))
                if miss:
                    ax.annotate(f"{miss} short", (x[i] + (j - 0.5) * 0.38, res.censor), fontsize=6, ha="center",
                                va="bottom")
        if any(int(res.not_reached[(col, sub)].sum()) for sub in SUBSETS):
            ax.axhline(res.censor, color="0.5", ls=":", lw=0.8)
        ax.set_xticks(x, [method_label(m, math=True).replace(" with ", "\nwith ") for m in res.methods], fontsize=7,
                      rotation=20, ha="right")
        _count_scale(ax)
        ax.set_xlabel("method")
        ax.set_ylabel(f"sensors for {th} order-3 coverage (count, log scale)")
        ax.set_title(f"Sensors needed for {th} order-3 coverage")
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Street sensors, placement seed 0; boxes: quartiles, whiskers: min and max; a run short of the "
                 f"threshold within {res.max_sensors} sensors counts as {res.censor}")
    return fig


def fig_scatter(res: StudyResult, ncols: int = 3):
    """The paper's Figure 11, one panel per method: order-3 coverage (% of free volume) after each
    sensor, every map's run (street, seed 0) as dots, coloured by the map's building fraction (maps
    without a building grey); dotted lines at 70% and 90%."""
    import matplotlib
    from matplotlib.colors import Normalize

    ms = res.methods
    nrows = -(-len(ms) // ncols)
    fig = _figure((4.0 * ncols + 1, 3.0 * nrows + 0.6))
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)).ravel()
    bf = 100 * res.maps.building_fraction
    norm = Normalize(0, max(1.0, float(bf.max())) if res.maps.n else 1.0)
    cmap = matplotlib.colormaps["viridis"]
    tr = res.traces
    xmax = int(tr["step"].max()) if len(tr) else 1
    sc = None
    for ax, m in zip(axes, ms):
        t = tr[tr["method"] == m]
        f = bf[t["map"].to_numpy()] if len(t) else np.zeros(0)
        empty = f == 0
        ax.scatter(t["step"][empty], 100 * t["order3"][empty], s=6, color="0.6",
                   label="maps without a building" if empty.any() else None)
        sc = ax.scatter(t["step"][~empty], 100 * t["order3"][~empty], s=4, c=f[~empty], cmap=cmap, norm=norm,
                        alpha=0.6)
        for y in (70, 90):
            ax.axhline(y, color="k", ls=":", lw=0.8)
        ax.set_title(f"{method_label(m, math=True)} ({t['map'].nunique()} maps)", fontsize=8)
        ax.set_xlim(0, xmax + 1)
        ax.set_ylim(0, 101)
    for ax in axes[len(ms):]:
        ax.set_axis_off()
    for ax in axes[:len(ms)]:
        ax.set_xlabel("sensors placed (count)")
        ax.set_ylabel("order-3 coverage (% of free volume)")
    if sc is not None:
        fig.colorbar(sc, ax=list(axes), shrink=0.8, label="building fraction of the map (% of cells)")
    if (bf == 0).any():
        axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"Order-3 coverage after each sensor, street sensors, every map ({res.maps.n}); dotted: 70% and "
                 "90%; each run stops at 90%")
    return fig


def fig_pvalues(res: StudyResult):
    """Heat maps of the paired tests' p-values (methods x methods; rows 70% and 90%, columns all maps
    and non-empty maps), colour log10 p centred on alpha, each cell annotated with p and the median
    difference row - column in sensors; the test and alpha in the title."""
    import matplotlib
    from matplotlib.colors import TwoSlopeNorm

    ms = res.methods
    k = len(ms)
    mats = {(col, sub): pvalue_matrix(res.tests[(col, sub)], ms) for col in ("n70", "n90") for sub in SUBSETS}
    logs = np.concatenate([np.log10(np.clip(p.to_numpy().ravel(), 1e-300, 1)) for p, _ in mats.values()])
    logs = logs[np.isfinite(logs)]
    la = np.log10(res.alpha)
    lo = min(la - 1.0, float(logs.min())) if len(logs) else la - 1.0
    norm = TwoSlopeNorm(vmin=lo, vcenter=la, vmax=0.0)
    cmap = matplotlib.colormaps["RdBu"].with_extremes(bad="0.85")
    side = 0.9 * k + 1.6
    fig = _figure((2 * side + 1.2, 2 * side + 0.4))
    axes = fig.subplots(2, 2)
    labels = [method_label(m, math=True) for m in ms]
    im = None
    for r, (col, th) in enumerate((("n70", "70%"), ("n90", "90%"))):
        for c, sub in enumerate(SUBSETS):
            ax = axes[r, c]
            p, d = mats[(col, sub)]
            lp = np.log10(np.clip(p.to_numpy(float), 1e-300, 1))
            im = ax.imshow(np.ma.masked_invalid(lp), cmap=cmap, norm=norm)
            for i in range(k):
                for j in range(k):
                    if i == j or not np.isfinite(p.iat[i, j]):
                        continue
                    dark = abs(norm(lp[i, j]) - 0.5) > 0.3
                    ax.text(j, i, f"{p.iat[i, j]:.2g}\n({_signed(d.iat[i, j])})", ha="center", va="center",
                            fontsize=6.5, color="w" if dark else "k")
            ax.set_xticks(range(k), labels, rotation=35, ha="right", fontsize=7)
            ax.set_yticks(range(k), labels, fontsize=7)
            ax.set_title(f"sensors for {th} order 3, {sub} ({res.n_maps(sub)})", fontsize=8)
            ax.set_xlabel("method (column)", fontsize=7)
            ax.set_ylabel("method (row)", fontsize=7)
    cb = fig.colorbar(im, ax=list(axes.ravel()), shrink=0.7, label=r"$\log_{10} p$ (red: $p < \alpha$)")
    cb.ax.axhline(la, color="k", lw=1.0)
    cb.ax.text(1.6, la, r"$\alpha$", va="center", fontsize=8, transform=cb.ax.get_yaxis_transform())
    fig.suptitle(f"{_WILCOXON} test (two-sided), paired maps, alpha = {res.alpha:g}\neach cell: p-value of row vs "
                 "column, and (the median per-map difference row - column, in sensors)")
    return fig


def fig_saturation(res: StudyResult):
    """What the streets cost Algorithm 1: the street ceiling of each map (order-3 coverage with every
    street cell a sensor), the sensors for 90% on the streets and anywhere on all and non-empty maps,
    and the two counts map by map."""
    s = res.saturation[res.saturation["ran"]]
    fig = _figure((14, 4.2))
    ax = fig.subplots(1, 3)
    ceil = 100 * s["street ceiling"].to_numpy(float)
    lo = float(np.nanmin(ceil)) if len(ceil) else 90.0
    left = max(0.0, lo - 0.05 * (100.0 - lo) - 0.1)
    ax[0].hist(ceil, bins=np.linspace(left, 100.0, 21), color=_colour(0))
    ax[0].set_xlim(left, 100.0)
    below = int((ceil < 90).sum())
    ax[0].set_xlabel("street ceiling, order 3 (% of free volume)")
    ax[0].set_ylabel("maps")
    _integer_axis(ax[0].yaxis)
    ax[0].set_title(f"What every street cell as a sensor sees\n({below} of {len(ceil)} maps below 90%)")
    street = s["street n90"].astype("Float64").fillna(float(res.censor)).to_numpy(float)
    anyw = s["anywhere n90"].astype("Float64").fillna(float(res.censor)).to_numpy(float)
    ne = s["building_fraction"].to_numpy() > 0
    data, pos, names = [], [], []
    for j, (sub, keep) in enumerate(((SUBSETS[0], np.ones(len(s), bool)), (SUBSETS[1], ne))):
        data += [street[keep]] + ([anyw[keep]] if res.anywhere else [])
        names += [f"streets\n{sub}"] + ([f"anywhere\n{sub}"] if res.anywhere else [])
    pos = list(range(1, len(data) + 1))
    ax[1].boxplot([d if len(d) else [np.nan] for d in data], positions=pos, whis=(0, 100))
    ax[1].set_xticks(pos, names, fontsize=7)
    ax[1].set_xlabel("placement rule, maps")
    _count_scale(ax[1])
    ax[1].set_ylabel("sensors for 90% order 3 (count, log scale)")
    ax[1].set_title(f"{method_label('lazy', math=True)}: streets vs anywhere")
    if res.anywhere:
        sc = ax[2].scatter(street, anyw, c=100 * s["building_fraction"], s=12, cmap="viridis")
        lo = 0.8 * min(float(street.min()), float(anyw.min()), 3.0)
        hi = 1.25 * max(float(street.max()), float(anyw.max()), 3.0)
        ax[2].plot([lo, hi], [lo, hi], "k:", lw=0.8, label="same count")
        ax[2].set_xlim(lo, hi), ax[2].set_ylim(lo, hi)
        _count_scale(ax[2], "x"), _count_scale(ax[2], "y")
        ax[2].set_aspect("equal")
        ax[2].legend(fontsize=7)
        fig.colorbar(sc, ax=ax[2], label="building fraction (% of cells)")
    else:
        ax[2].text(0.5, 0.5, "no 'anywhere' runs in this study", ha="center", va="center", transform=ax[2].transAxes)
    ax[2].set_xlabel("sensors for 90%, streets (count, log scale)")
    ax[2].set_ylabel("sensors for 90%, anywhere (count, log scale)")
    ax[2].set_title("Map by map (below the line: anywhere needs fewer)")
    return fig


def fig_spread(res: StudyResult):
    """Spread over placement seeds: max - min of the sensors for 90% per map (street), for the
    methods run with several seeds; maps without a building hollow."""
    fig = _figure((8, 3.4))
    ax = fig.subplots()
    sp = res.spread
    bf = res.maps.building_fraction
    for i, (m, g) in enumerate(sp.groupby("method", sort=False)):
        ne = bf[g["map"].to_numpy()] > 0
        off = (i - 0.5) * 0.2
        ax.plot(g["map"][ne] + off, g["spread"][ne], "o", ms=4, color=_colour(i),
                label=f"{method_label(m, math=True)} ({int(g['seeds'].max())} seeds)")
        ax.plot(g["map"][~ne] + off, g["spread"][~ne], "o", ms=4, mfc="none", color=_colour(i))
    ax.set_xlabel(f"map index (seed = {res.maps.map_seed} + index; hollow: no building)")
    ax.set_ylabel("max - min sensors for 90% (count)")
    _integer_axis(ax.yaxis)
    _integer_axis(ax.xaxis)
    ax.set_title("Spread of the sensors needed for 90% over placement seeds, street sensors")
    if len(sp):
        ax.legend(fontsize=7)
    return fig
