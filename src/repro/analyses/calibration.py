"""The calibration report: at what ground resolution the paper's maps are, and whether synthetic
maps are like real ones.

The paper never says how many metres a cell of its 128 x 128 maps spans (DESIGN.md, "Map scale").
The study's three methods run on the same maps at each candidate scale (``crop_px`` source pixels
of 1 m resampled to ``map_size`` cells: ``crop_px / map_size`` metres per cell); every scale is
compared with the paper's numbers by the distance D of :mod:`repro.analyses.scales`, and the scale
with the smallest D is the inferred one (claims ``map-scale`` and, on real footprints,
``map-scale-real``). The same runs on real footprints (an ``osm:`` source: OpenStreetMap extracts
rasterized at 1 m) set the synthetic generator against real maps by the rule of
:func:`repro.analyses.scales.verdict` (claim ``synthetic-vs-real``). Then, at the chosen scale, one
modelling choice at a time is changed to see what it does to the sensors Algorithm 1 needs.

This module holds what the report computes, draws and decides; :mod:`repro.analyses.scales` the
statistics it builds on. Sensor counts are sensors; coverages are fractions of the free volume
in [0, 1] (figures print percent); a run that never reaches 90% counts ``max_sensors + 1``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from repro.analyses.claims import seed_ranges as _ranges
from repro.analyses.plots import new_figure as _figure
from repro.analyses import scales as cal
from repro.analyses import batches as study
from repro.analyses import method_label
from repro.analyses.claims import claim
from repro.maps.environments import osm_extracts, source_masks_fit

__all__ = ["KINDS", "METHODS", "Runs", "sweep", "make_runs", "load_runs", "maps_note", "source_note", "Scale",
           "calibrate", "scale_text", "n90_figure", "coverage_figure", "Comparison", "compare_sources",
           "comparison_heading", "comparison_table", "verdict_text", "every_scale_table", "extract_table",
           "comparison_report", "comparison_figures",
           "morphology_figure", "greedy_figure", "variants", "BASELINE", "SENTENCES", "Sensitivity", "run_sensitivity",
           "could_explain", "sensitivity_table", "sensitivity_text", "sensitivity_figure",
           "synthetic_vs_real_status", "claims", "CLAIM_TEXT"]

KINDS = ("synthetic", "masks", "real")  #: the kinds of source, in the order the report shows them
METHODS = ("lazy", "parallel", "random")  #: the study's methods (street sensors)

CLAIM_TEXT = {
    "map-scale": "We use random crops of Massachusetts building footprints from [MnihThesis] ... a 128x128 uniform "
                 "Cartesian grid",
    "map-scale-real": "We use random crops of Massachusetts building footprints from [MnihThesis]",
    "synthetic-vs-real": "We use random crops of Massachusetts building footprints (real maps)",
}







def _censored(s: pd.Series, max_sensors: int) -> np.ndarray:
    """Sensor counts with 'never' (NA) as ``max_sensors + 1``: float64."""
    return s.astype("Float64").fillna(max_sensors + 1).to_numpy(float)


# ---------------------------------------------------------------------------------------------
# The runs: the study's tables per source and scale
# ---------------------------------------------------------------------------------------------


@dataclass
class Runs:
    """The calibration's runs: ``summary`` and ``traces`` (the study's tables, every source, with a
    ``kind`` column: synthetic / masks / real), ``map_size`` (cells per side), and per kind present
    (``sources``, in :data:`KINDS` order) its ``spec`` (the source string), ``crops`` (sorted
    crop_px), ``maps`` (maps per scale: the fewest over its crops) and ``seeds`` (its map seeds)."""
    summary: pd.DataFrame
    traces: pd.DataFrame
    map_size: int
    sources: list = field(default_factory=list)
    spec: dict = field(default_factory=dict)
    crops: dict = field(default_factory=dict)
    maps: dict = field(default_factory=dict)
    seeds: dict = field(default_factory=dict)

    @property
    def primary(self) -> str:
        """The kind that decides the scale: real Massachusetts masks when there are any, else synthetic."""
        return "masks" if "masks" in self.sources else "synthetic"

    def of(self, kind: str, crop: int | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
        """The (summary, traces) rows of one kind (and one crop)."""
        s, t = self.summary[self.summary["kind"] == kind], self.traces[self.traces["kind"] == kind]
        if crop is not None:
            s, t = s[s["crop_px"] == crop], t[t["crop_px"] == crop]
        return s, t


def sweep(crops, n_maps: int, map_seed: int, map_size: int, max_sensors: int, real: str | None = None,
          methods=METHODS) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A calibration sweep in place (the notebook's run without the workflow's tables): the study's
    ``methods`` on maps ``map_seed .. map_seed + n_maps - 1`` at every crop, synthetic and, where
    the crop fits every extract, the ``real`` source (None: none). Returns (summary, traces)."""
    runs = [("synthetic", c) for c in crops] + [(real, c) for c in crops if real and source_masks_fit(real, c)[0]]
    parts = [study.run_batch(range(n_maps), n_maps=n_maps, map_seed=map_seed, size=map_size, crop_px=c, source=s,
                             methods=tuple(methods), max_sensors=max_sensors) for s, c in runs]
    return (pd.concat([p[0] for p in parts], ignore_index=True), pd.concat([p[1] for p in parts], ignore_index=True))


def make_runs(summary: pd.DataFrame, traces: pd.DataFrame, map_size: int) -> Runs:
    """:class:`Runs` from the study's tables (any number of sources and crops)."""
    summary = summary.assign(kind=summary["source"].map(cal.source_kind))
    traces = traces.assign(kind=traces["source"].map(cal.source_kind))
    r = Runs(summary, traces, int(map_size))
    r.sources = [k for k in KINDS if k in set(summary["kind"])]
    for k in r.sources:
        s = summary[summary["kind"] == k]
        r.spec[k] = str(s["source"].iloc[0])
        r.crops[k] = sorted(int(c) for c in s["crop_px"].unique())
        r.maps[k] = int(s.groupby("crop_px")["map"].nunique().min())
        r.seeds[k] = sorted(int(v) for v in s["map_seed"].unique())
    return r


def load_runs(summary_paths, traces_paths, *, crops, n_maps: int, map_seed: int, map_size: int, max_sensors: int,
              real: str | None = None) -> Runs:
    """The workflow's tables (``summary_paths``, ``traces_paths``) as :class:`Runs`; without them
    (None) a :func:`sweep` in place with the other arguments."""
    if summary_paths is None:
        summary, traces = sweep(crops, n_maps, map_seed, map_size, max_sensors, real)
    else:
        summary, traces = study.load_tables(summary_paths), study.load_tables(traces_paths)
    return make_runs(summary, traces, map_size)


def _extracts(spec: str) -> str:
    from pathlib import Path


    return ", ".join(e[len("bundled:"):] if e.startswith("bundled:") else Path(e).name for e in osm_extracts(spec))


def source_note(runs: Runs, kind: str, short: bool = False) -> str:
    """One kind's maps for a reader: the source (generator, mask files or OpenStreetMap extracts),
    its map seeds, the map size and the crops; ``short``: the source and the seeds only (a claim
    row's maps)."""
    spec = runs.spec[kind]
    what = ("synthetic generator" if kind == "synthetic" else f"real OpenStreetMap extracts {_extracts(spec)}"
            if kind == "real" else f"mask files ({spec})")
    if short:
        return f"{what}, map seeds {_ranges(runs.seeds[kind])}"
    if kind == "real":
        what += f" ({spec}; rasterized at 1 m, a random crop per seed)"
    crops = ", ".join(f"{c} px ({c / runs.map_size:g} m per cell)" for c in runs.crops[kind])
    return (f"{what}: map seeds {_ranges(runs.seeds[kind])} ({runs.maps[kind]} maps per scale, {runs.map_size} x "
            f"{runs.map_size} cells, crops of {crops})")


def maps_note(runs: Runs, sensitivity_maps: int | None = None, map_seed: int | None = None) -> str:
    """Every map of the report: :func:`source_note` per kind and, when given, the sensitivity
    runs' synthetic seeds (``sensitivity_maps`` from ``map_seed``, at the chosen crop)."""
    parts = [source_note(runs, k) for k in runs.sources]
    if sensitivity_maps:
        parts.append(f"sensitivity: synthetic generator, map seeds "
                     f"{_ranges(study.map_seeds(sensitivity_maps, map_seed))} at the chosen crop")
    return "; ".join(parts)


# ---------------------------------------------------------------------------------------------
# The scale against the paper's numbers
# ---------------------------------------------------------------------------------------------


@dataclass
class Scale:
    """The scale inference: per kind ``stats`` (crop -> :func:`repro.analyses.scales.scale_statistics`),
    ``dists`` (crop -> :func:`repro.analyses.scales.distance`) and ``tables`` (one row per crop: metres
    per cell, the statistics, D, the statements failed); ``notes`` (kind -> which maps); the
    ``primary`` kind's ``best`` and ``runner`` (runner-up) crops by D; ``max_sensors``: the runs'
    cap (a run that never reached 90% counts one more)."""
    stats: dict
    dists: dict
    tables: dict
    notes: dict
    primary: str
    best: int
    runner: int
    map_size: int
    max_sensors: int = 200

    @property
    def crops(self) -> list:
        """The primary kind's crops."""
        return sorted(self.stats[self.primary])


def calibrate(runs: Runs, max_sensors: int = 200, alpha: float = 0.05) -> Scale:
    """D at every scale of every kind (paired tests at ``alpha``; 'never' counts ``max_sensors +
    1``); the primary kind's best scale is the one with the smallest D (ties: the smaller crop)."""
    stats, dists, tables, notes = {}, {}, {}, {}
    for k in runs.sources:
        st = {}
        for c in runs.crops[k]:
            su, tr = runs.of(k, c)
            st[c] = cal.scale_statistics(su, tr, max_sensors, alpha)
        d = {c: cal.distance(v) for c, v in st.items()}
        t = pd.DataFrame(st).T
        t.insert(0, "m per cell", [c / runs.map_size for c in st])
        t["D"] = [d[c]["D"] for c in st]
        t["statements failed"] = [", ".join(d[c]["fails"]) or "none" for c in st]
        stats[k], dists[k], tables[k] = st, d, t.rename_axis("crop_px")
        notes[k] = cal.maps_note(runs.spec[k], runs.maps[k], runs.map_size, runs.crops[k])
    p = runs.primary
    order = sorted(runs.crops[p], key=lambda c: (dists[p][c]["D"], c))
    return Scale(stats, dists, tables, notes, p, order[0], order[1] if len(order) > 1 else order[0], runs.map_size,
                 int(max_sensors))


def scale_text(scale: Scale) -> str:
    """The best scale and the runner-up, in words (markdown)."""
    d, m = scale.dists[scale.primary], scale.map_size
    return (f"**Best scale** ({scale.primary} maps): crop_px {scale.best} ({scale.best / m:g} m per cell, D = "
            f"{d[scale.best]['D']:.3f}); runner-up crop_px {scale.runner} ({scale.runner / m:g} m per cell, D = "
            f"{d[scale.runner]['D']:.3f}).")


def n90_figure(runs: Runs, scale: Scale):
    """Per method, box plots (min to max) of the sensors for 90% order 3 over the primary kind's maps
    at each scale, with the paper's example count (Algorithms 1 and 2). Returns a Figure."""
    fig = _figure((13, 4))
    axes = fig.subplots(1, len(METHODS))
    kind, crops, m = scale.primary, scale.crops, scale.map_size
    paper = {"lazy": cal.PAPER["alg1_n90"], "parallel": cal.PAPER["alg2_n90"]}
    for ax, meth in zip(axes, METHODS):
        data = []
        for c in crops:
            su, _ = runs.of(kind, c)
            sel = su[(su["method"] == meth) & (su["seed"] == 0) & (su["where"] == "street")]
            data.append(_censored(sel["n90"], scale.max_sensors))
        ax.boxplot(data, whis=(0, 100))
        ax.set_xticks(range(1, len(crops) + 1), [f"{c / m:g} m" for c in crops])
        ax.set_xlabel(f"ground resolution (metres per cell; crop_px / {m})")
        ax.set_title(f"{method_label(meth, math=True)}: sensors for 90% order 3", fontsize=9)
        if meth in paper:
            ax.axhline(paper[meth], color="r", ls=":", lw=1, label=f"the paper's example: {paper[meth]}")
            ax.legend(fontsize=7)
        if max(float(np.max(d)) for d in data) / max(min(float(np.min(d)) for d in data), 1) > 20:
            ax.set_yscale("log")
        ax.set_ylabel(f"sensors ({scale.max_sensors + 1} = 90% not reached)")
    fig.suptitle(f"{cal.source_label(runs.spec[kind])} maps, {runs.maps[kind]} per scale, street sensors", fontsize=10)
    return fig


def coverage_figure(scale: Scale):
    """The medians D compares, per scale: Algorithm 1's order-3 coverage at 10 and 24 sensors and
    Algorithm 2's at 9, in percent, with the paper's values (dotted). Returns a Figure."""
    fig = _figure((8, 3.8))
    ax = fig.subplots()
    crops, st = scale.crops, scale.stats[scale.primary]
    x = [c / scale.map_size for c in crops]
    a1, a2 = method_label("lazy", math=True), method_label("parallel", math=True)
    for j, (key, mark, lab, paper) in enumerate((("alg1_cov10", "o-", f"{a1} at 10 sensors", 45),
                                                 ("alg2_cov9", "s-", f"{a2} at 9 sensors", 43),
                                                 ("alg1_cov24", "^-", f"{a1} at 24 sensors", 90))):
        ax.plot(x, [100 * st[c][key] for c in crops], mark, color=f"C{j}", label=f"{lab} (paper {paper}%)")
        ax.axhline(paper, color=f"C{j}", ls=":", lw=1)
    ax.set_xscale("log", base=2)
    ax.set_xticks(x, [f"{v:g}" for v in x])
    ax.minorticks_off()
    ax.set_xlabel("ground resolution (metres per cell)")
    ax.set_ylabel("median order-3 coverage (% of free volume)")
    ax.set_title(f"Order-3 coverage per scale ({scale.primary} maps; dotted: the paper's examples)", fontsize=9)
    ax.legend(fontsize=7)
    return fig


# ---------------------------------------------------------------------------------------------
# Synthetic against real footprints
# ---------------------------------------------------------------------------------------------


@dataclass
class Comparison:
    """Synthetic against real at every ``common`` crop: ``morph`` ((kind, crop) ->
    :func:`repro.analyses.scales.map_morphology`), ``greedy`` (crop -> kind ->
    :func:`repro.analyses.scales.greedy_statistics`), ``tables`` (crop -> the statistic-by-statistic
    comparison), ``verdicts`` (crop -> :func:`repro.analyses.scales.verdict`); at ``crop`` (the chosen
    scale, or the largest common one) the ``verdict`` with the extracts' ``capacity`` against the
    maps the profile needs; ``maps`` (kind -> maps per scale), ``label`` (the real source in words),
    ``max_sensors`` (the runs' cap)."""
    common: list
    crop: int
    morph: dict
    greedy: dict
    tables: dict
    verdicts: dict
    verdict: dict
    capacity: int | None
    maps: dict
    label: str
    map_size: int
    max_sensors: int = 200


def compare_sources(runs: Runs, scale: Scale, rel_tol: float = cal.REL_TOL, ks_tol: float = cal.KS_TOL,
                    maps_needed: int | None = None) -> Comparison | None:
    """Synthetic against real footprints at every crop both ran (None without a real source or a
    common crop); the verdict at the chosen scale when both ran it, else at the largest common
    crop. ``maps_needed`` (the maps the profile draws): checks the extracts hold that many
    non-overlapping crops (None: not checked)."""
    if "real" not in runs.sources or "synthetic" not in runs.sources:
        return None
    common = [c for c in runs.crops["synthetic"] if c in runs.crops["real"]]
    if not common:
        return None
    morph, greedy, tables, verdicts = {}, {}, {}, {}
    for c in common:
        g = {}
        for k in ("synthetic", "real"):
            su, tr = runs.of(k, c)
            morph[k, c] = cal.map_morphology(runs.spec[k], sorted(su["map_seed"].unique()), runs.map_size, c)
            g[k] = cal.greedy_statistics(su, tr, scale.max_sensors)
        greedy[c] = g
        tables[c] = pd.concat([cal.compare_morphology(morph["synthetic", c], morph["real", c], rel_tol, ks_tol),
                               cal.compare_greedy(g["synthetic"], g["real"], rel_tol, ks_tol)], ignore_index=True)
        verdicts[c] = cal.verdict(tables[c], rel_tol, ks_tol)
    crop = scale.best if scale.best in common else common[-1]
    capacity = cal.independent_crops(runs.spec["real"], crop) if maps_needed else None
    v = cal.verdict(tables[crop], rel_tol, ks_tol, capacity, maps_needed)
    return Comparison(common, crop, morph, greedy, tables, verdicts, v, capacity,
                      {k: runs.maps[k] for k in ("synthetic", "real")}, cal.source_label(runs.spec["real"]),
                      runs.map_size, scale.max_sensors)


def comparison_heading(cmp: Comparison) -> str:
    """What the comparison table compares (markdown)."""
    return (f"**At crop_px {cmp.crop} ({cmp.crop / cmp.map_size:g} m per cell), {cmp.maps['synthetic']} synthetic maps "
            f"against {cmp.maps['real']} maps of {cmp.label}**")


def comparison_table(cmp: Comparison):
    """The statistic-by-statistic comparison at the chosen crop, for display."""
    return cmp.tables[cmp.crop].drop(columns="group").style.hide(axis="index").format(precision=3)


def _cap(s: str) -> str:
    return s[:1].upper() + s[1:]


def verdict_text(cmp: Comparison) -> str:
    """The rule and its outcome at the chosen crop (markdown)."""
    v = cmp.verdict
    return (f"**Rule.** {_cap(v['rule'])}.\n\n**Outcome at {cmp.crop / cmp.map_size:g} m per cell.** "
            f"{_cap(v['text'])}.")


def every_scale_table(cmp: Comparison) -> pd.DataFrame:
    """One row per common crop: Algorithm 1's sensors for 90% (quartiles, maps with buildings;
    median, all maps), its coverage at 10, the maps with buildings, the statistics matching and
    whether the generator is adequate there."""
    rows = []
    for c in cmp.common:
        s, r, t = cmp.greedy[c]["synthetic"], cmp.greedy[c]["real"], cmp.tables[c]
        q = lambda g: f"{g['n90_q1_built']:g} / {g['n90_median_built']:g} / {g['n90_q3_built']:g}"  # noqa: E731
        rows.append({"crop_px": c, "m per cell": c / cmp.map_size,
                     "n90 synthetic (built: q1 / median / q3)": q(s), "n90 real (built: q1 / median / q3)": q(r),
                     "n90 all maps (syn / real)": f"{s['n90_median_all']:g} / {r['n90_median_all']:g}",
                     "cov at 10 (syn / real)": f"{100 * s['cov10_median_all']:.0f}% / {100 * r['cov10_median_all']:.0f}%",
                     "maps with buildings (syn / real)": f"{s['maps_with_buildings']} / {r['maps_with_buildings']}",
                     "statistics matching": f"{int(t['matches'].sum())} / {len(t)}",
                     "adequate for the study": cmp.verdicts[c]["adequate"]})
    return pd.DataFrame(rows)


_EXTRACT_COLS = ["building_fraction", "n_buildings", "area_median_m2", "orientation_spread", "rows_median_m",
                 "rows_cell_median_m", "cols_cell_median_m", "diag_cell_median_m"]


def extract_table(cmp: Comparison) -> pd.DataFrame:
    """Per real extract and for the synthetic maps, at the chosen crop: the medians over maps of
    the morphology statistics, and the number of maps."""
    per = pd.concat([cmp.morph["real", cmp.crop][0], cmp.morph["synthetic", cmp.crop][0]], ignore_index=True)
    g = per.groupby("extract")
    return g[_EXTRACT_COLS].median().assign(maps=g.size()).round(3)


def comparison_report(cmp: Comparison | None) -> list:
    """What the report shows of the comparison, in order, ready for ``display``: the heading, the
    statistic-by-statistic table, the rule and its outcome, the table of every common scale and the
    per-extract medians; one line saying so when there is no real source (``cmp`` None)."""
    from IPython.display import Markdown

    if cmp is None:
        return [Markdown("*No real source in this run (calibration.real is null, or no crop fits its extracts): "
                         "synthetic maps are not compared with real ones.*")]
    return [Markdown(comparison_heading(cmp)), comparison_table(cmp), Markdown(verdict_text(cmp)),
            Markdown("**Every scale**"), every_scale_table(cmp).style.hide(axis="index"),
            Markdown(f"**Per extract at crop_px {cmp.crop}** (medians over maps)"), extract_table(cmp)]


def comparison_figures(cmp: Comparison | None) -> list:
    """:func:`morphology_figure` and :func:`greedy_figure` (none without a comparison)."""
    return [] if cmp is None else [morphology_figure(cmp), greedy_figure(cmp)]


def morphology_figure(cmp: Comparison):
    """At the chosen crop: the distributions (cumulative shares) of open run lengths along rows,
    columns and diagonals, synthetic against real (pooled and per extract), and box plots of the
    orientation spread per map. Returns a Figure."""
    from matplotlib.ticker import NullFormatter

    fig = _figure((15, 3.8))
    axes = fig.subplots(1, 4)
    ps, pr = cmp.morph["synthetic", cmp.crop][1], cmp.morph["real", cmp.crop][1]
    curves = [("synthetic", ps, "-"), ("real (all extracts)", pr, "-")] + [
        (f"real: {e}", q, ":") for e, q in pr["by_extract"].items()]
    for ax, d, name in zip(axes[:3], ("rows", "cols", "diagonals"), ("rows", "columns", "diagonals")):
        for lab, p, st in curves:
            x = np.sort(np.asarray(p["runs"][d], dtype=float))
            if len(x):
                ax.plot(x, np.arange(1, len(x) + 1) / len(x), st, drawstyle="steps-post", label=lab)
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("open run length (m)")
        ax.set_ylabel("share of runs at most this long")
        ax.set_title(f"open runs of street cells along {name}", fontsize=9)
    axes[0].legend(fontsize=7)
    ts, tr = cmp.morph["synthetic", cmp.crop][0], cmp.morph["real", cmp.crop][0]
    groups = [("synthetic", ts["orientation_spread"].dropna().to_numpy())] + [
        (str(e), tr[tr["extract"] == e]["orientation_spread"].dropna().to_numpy()) for e in tr["extract"].unique()]
    full = [(i + 1, v) for i, (_, v) in enumerate(groups) if len(v)]
    if full:
        axes[3].boxplot([v for _, v in full], positions=[i for i, _ in full], whis=(0, 100))
    axes[3].set_xticks(range(1, len(groups) + 1), [n if len(v) else f"{n}\n(no edges)" for n, v in groups], fontsize=7)
    axes[3].set_xlim(0.5, len(groups) + 0.5)
    axes[3].set_xlabel("source")
    axes[3].set_ylabel(r"orientation spread $1 - R_4$ (0: one grid, 1: any)")
    axes[3].set_title("orientation spread of building edges, per map", fontsize=9)
    fig.suptitle(f"Map morphology at crop_px {cmp.crop} ({cmp.crop / cmp.map_size:g} m per cell): synthetic "
                 f"against {cmp.label}", fontsize=10)
    return fig


def greedy_figure(cmp: Comparison):
    """Box plots of Algorithm 1's sensors for 90% order 3 on the maps with buildings, synthetic and
    real at every common crop (log scale). Returns a Figure."""
    fig = _figure((9, 3.8))
    ax = fig.subplots()
    data, labels = [], []
    for c in cmp.common:
        for k in ("synthetic", "real"):
            data.append(np.asarray(cmp.greedy[c][k]["n90_built"], dtype=float))
            labels.append(f"{k}\n{c / cmp.map_size:g} m" + ("" if len(data[-1]) else "\n(none built)"))
    full = [(i + 1, v) for i, v in enumerate(data) if len(v)]
    if full:
        ax.boxplot([v for _, v in full], positions=[i for i, _ in full], whis=(0, 100))
    ax.set_xticks(range(1, len(data) + 1), labels, fontsize=7)
    ax.set_xlim(0.5, len(data) + 0.5)
    ax.set_yscale("log")
    ax.set_xlabel("source and ground resolution (metres per cell)")
    ax.set_ylabel(f"sensors for 90% order 3\n(maps with buildings; {cmp.max_sensors + 1} = never)")
    ax.set_title(f"{method_label('lazy', math=True)}, street sensors: synthetic against {cmp.label}", fontsize=9)
    return fig


# ---------------------------------------------------------------------------------------------
# Sensitivity at the chosen scale
# ---------------------------------------------------------------------------------------------

#: variant -> the modelling choice it changes (the report's sentences)
SENTENCES = {
    "R3 visibility": "the visibility model",
    "sensors 3 cells high": "the sensor height",
    "top 1.5": "the domain top",
    "storey heights": "the height distribution",
}
BASELINE = "baseline (sweep, street height 0, top 1, U(0,1))"


def variants(map_size: int) -> dict:
    """The baseline and one change at a time (:func:`repro.analyses.scales.sensitivity`'s variants):
    the R3 sight-line reference, sensors three cells high (``3 / map_size`` domain units), the top
    at 1.5, storey-based building heights."""
    return {BASELINE: {}, "R3 visibility": {"model": "r3"}, "sensors 3 cells high": {"sensor_height": 3.0 / map_size},
            "top 1.5": {"top": 1.5}, "storey heights": {"heights": "storeys"}}


@dataclass
class Sensitivity:
    """Algorithm 1 under each variant: ``rows`` (one per variant and map:
    :func:`repro.analyses.scales.sensitivity`), the ``seeds``, the ``crop`` and ``map_size``,
    ``max_sensors`` and the ``seconds`` it took."""
    rows: pd.DataFrame
    seeds: list
    crop: int
    map_size: int
    max_sensors: int
    seconds: float = 0.0

    @property
    def medians(self) -> pd.Series:
        """variant -> median sensors for 90% ('never' counts ``max_sensors + 1``), baseline first."""
        med = lambda s: float(np.median(_censored(s, self.max_sensors)))  # noqa: E731
        return self.rows.groupby("variant", sort=False)["n90"].apply(med)

    @property
    def base(self) -> float:
        return float(self.medians.iloc[0])

    @property
    def gap(self) -> float:
        """The paper's example count against our baseline median, relative: 24 / base - 1."""
        return cal.PAPER["alg1_n90"] / max(self.base, 1) - 1


def run_sensitivity(n_maps: int, map_seed: int, map_size: int, crop_px: int, max_sensors: int = 200) -> Sensitivity:
    """:func:`variants` on ``n_maps`` synthetic maps from ``map_seed`` at ``crop_px``."""
    seeds = study.map_seeds(n_maps, map_seed)
    t0 = time.perf_counter()
    rows = cal.sensitivity(seeds, map_size, crop_px, variants(map_size), max_sensors=max_sensors)
    return Sensitivity(rows, seeds, int(crop_px), int(map_size), int(max_sensors), time.perf_counter() - t0)


def could_explain(rel: float, gap: float) -> bool:
    """Whether a change of ``rel`` (relative, in sensors) could explain a ``gap`` to the paper's
    count: the same sign, at least half its size, and the gap over 10%."""
    return bool(abs(rel) >= 0.5 * abs(gap) and np.sign(rel) == np.sign(gap) and abs(gap) > 0.1)


def _rel(m: float, base: float) -> float:
    return m / base - 1 if base else float("nan")


def sensitivity_table(sens: Sensitivity) -> pd.DataFrame:
    """variant, median sensors for 90%, and the change against the baseline."""
    med = sens.medians
    return pd.DataFrame([{"variant": v, "median sensors for 90%": m, "vs baseline": f"{100 * _rel(m, sens.base):+.0f}%"}
                         for v, m in med.items()])


def sensitivity_text(sens: Sensitivity) -> str:
    """One line per modelling choice: its change and whether it could explain the gap to the
    paper's example (markdown)."""
    med, base, gap = sens.medians, sens.base, sens.gap
    lines = []
    for v, what in SENTENCES.items():
        rel = _rel(med[v], base) if base else 0.0
        lines.append(f"- **{what}** ({v}): {100 * rel:+.0f}% sensors; "
                     + ("could explain" if could_explain(rel, gap) else "does not explain")
                     + f" the gap to the paper's example ({cal.PAPER['alg1_n90']} against our median {base:g}, "
                     f"{100 * gap:+.0f}%).")
    lines.append(f"\n{len(sens.seeds)} maps x {len(med)} variants in {sens.seconds:.0f} s.")
    return "\n".join(lines)


def sensitivity_figure(sens: Sensitivity):
    """Box plots of the sensors for 90% per variant, with the baseline median. Returns a Figure."""
    fig = _figure((9, 3.8))
    ax = fig.subplots()
    med = sens.medians
    ax.boxplot([_censored(sens.rows[sens.rows["variant"] == v]["n90"], sens.max_sensors) for v in med.index],
               whis=(0, 100))
    ax.axhline(sens.base, color="0.5", ls="--", lw=1, label=f"baseline median ({sens.base:g})")
    ax.set_xticks(range(1, len(med) + 1), [v.split(" (")[0] for v in med.index], fontsize=7)
    ax.set_xlabel("modelling choice changed")
    ax.set_ylabel(f"sensors for 90% order 3 ({sens.max_sensors + 1} = never)")
    ax.set_title(f"{method_label('lazy', math=True)} on {len(sens.seeds)} synthetic maps at crop_px {sens.crop} "
                 f"({sens.crop / sens.map_size:g} m per cell)", fontsize=9)
    ax.legend(fontsize=7)
    return fig


# ---------------------------------------------------------------------------------------------
# The claims
# ---------------------------------------------------------------------------------------------


def synthetic_vs_real_status(verdict: dict) -> str:
    """'reproduced' when the generator is adequate for the study by the rule (it stands in for real
    footprints); 'differs' when it differs on the study's own numbers."""
    return "reproduced" if verdict["adequate"] else "differs"


def claims(runs: Runs, scale: Scale, cmp: Comparison | None, sens: Sensitivity | None) -> list[dict]:
    """The report's claim rows: ``map-scale``; with a real source ``map-scale-real`` and, when the
    two ran a common crop, ``synthetic-vs-real``."""
    p, m = scale.primary, scale.map_size
    dist, best, runner = scale.dists[p], scale.best, scale.runner
    sens_note = (f"; the sensitivity rows: {len(sens.seeds)} synthetic maps (seeds {_ranges(sens.seeds)}) at crop_px "
                 f"{sens.crop}" if sens is not None else "")
    rows = [claim(
        "map-scale", CLAIM_TEXT["map-scale"], "scale not stated",
        f"inferred from the {p} maps: crop_px {best} ({best / m:g} m per cell), D = {dist[best]['D']:.2f}; runner-up "
        f"crop_px {runner} ({runner / m:g} m per cell), D = {dist[runner]['D']:.2f}; "
        + "; ".join(f"{c / m:g} m: D {dist[c]['D']:.2f}" for c in scale.crops),
        "assumption", "calibration.html",
        f"{scale.notes[p]}; D = mean relative error of the four example numbers + 0.25 per failed statement (failed at "
        f"the best scale: {', '.join(dist[best]['fails']) or 'none'}){sens_note}",
        maps=source_note(runs, p, short=True))]
    if "real" in runs.sources:
        dr = scale.dists["real"]
        rb = min(runs.crops["real"], key=lambda c: (dr[c]["D"], c))
        rows.append(claim(
            "map-scale-real", CLAIM_TEXT["map-scale-real"], "scale not stated",
            f"on {cal.source_label(runs.spec['real'])} footprints the paper's numbers fit best at crop_px {rb} "
            f"({rb / m:g} m per cell), D = {dr[rb]['D']:.2f}; "
            + "; ".join(f"{c / m:g} m: D {dr[c]['D']:.2f}" for c in runs.crops["real"]),
            "assumption", "calibration.html",
            f"{scale.notes['real']} (OpenStreetMap extracts rasterized at 1 m, not Massachusetts); failed at that "
            f"scale: {', '.join(dr[rb]['fails']) or 'none'}", maps=source_note(runs, "real", short=True)))
    if cmp is not None:
        g, v = cmp.greedy[cmp.crop], cmp.verdict
        rows.append(claim(
            "synthetic-vs-real", CLAIM_TEXT["synthetic-vs-real"], "real footprints",
            f"at {cmp.crop / m:g} m per cell Algorithm 1 needs a median {g['synthetic']['n90_median_built']:g} sensors for "
            f"90% order 3 on synthetic maps with buildings against {g['real']['n90_median_built']:g} on real ones (all "
            f"maps: {g['synthetic']['n90_median_all']:g} against {g['real']['n90_median_all']:g}); {v['short']}",
            "assumption", "calibration.html",
            f"{cmp.maps['synthetic']} synthetic maps against {cmp.maps['real']} maps of {cmp.label} (osm extracts "
            f"rasterized at 1 m), {m} x {m} cells, crop_px {cmp.crop}; by the calibration's rule ({v['rule']}): "
            f"{synthetic_vs_real_status(v)} (measured, not judged: not a claim of the paper)",
            maps=f"{source_note(runs, 'synthetic', short=True)}; {source_note(runs, 'real', short=True)}"))
    return rows
