"""The geometry report (Figure 7): a principal value analysis of the training sets D_0, D_eps, D_+.

The paper explains why the network trained on D_+ beats the one trained on D_0 by the geometry
of the datasets: X samples drawn uniformly from each dataset are projected onto the frame of a
principal value analysis of D_+, and the sorted variances of the projections are compared from the
11,000-th component (of D_+'s 24,697) on; D_+ is "significantly fuller" than D_0. This module
runs that analysis on a profile's datasets (:mod:`repro.learned.spectrum` holds the kernels), in three
views (:data:`PAPER_VIEW`, :data:`HELD_VIEW`, :data:`LABELS_VIEW`), draws its figures, sets its
results beside the networks' and decides the claim ``geometry`` on the held-out view
(:data:`JUDGED_VIEW`, :func:`geometry_status`): the paper's view projects D_+'s own samples, which
favours the dataset with samples outside the frame, so it is shown, with the labels view, as
descriptive only.

A sample is a network input (heights, Psi_1, Psi_2, Psi_3: float32, domain units) flattened to
``4 * M * N`` numbers, or its labels (G_3, V_1, V_2, V_3: domain volume units) in the labels view.
Every random draw comes from one ``numpy.random.Generator`` seeded by the report's ``seed``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from repro.analyses.claims import seed_ranges as _ranges
from repro.analyses.plots import new_figure as _figure
from repro.learned import spectrum as geo
from repro.analyses.claims import HALF_SCALE, claim, scale_verdict
from repro.learned.data import PAPER_SIZES
from repro.analyses import batches as study
from repro.learned.data import load_manifest, sample_refs
from repro.learned.pipeline import tiny_pipeline

__all__ = ["DATASETS", "LABELS", "TEX", "PAPER_VIEW", "HELD_VIEW", "LABELS_VIEW", "PAPER_SIDE", "CLAIM_TEXT",
           "Datasets", "View", "Geometry", "load_datasets", "maps_note", "maps_short", "scale_ratios", "datasets_text",
           "JUDGED_VIEW", "MIN_DRAWN",
           "draw", "analyse_view", "analyse", "timings_text", "paper_scale_cost", "paper_scale_text", "fullness_table",
           "fuller_than", "network_histories", "greedy_runs", "network_table", "explanation", "explanation_of",
           "geometry_status", "status_inputs", "claims", "spectra_figure", "fullness_figure"]

DATASETS = ("d0", "deps", "dplus")
#: Dataset names in tables.
LABELS = {"d0": "D_0", "deps": "D_eps", "dplus": "D_+"}
#: Dataset names in figures (mathtext).
TEX = {"d0": r"$D_0$", "deps": r"$D_\varepsilon$", "dplus": r"$D_+$"}

PAPER_VIEW = "inputs, paper (frame = all of D_+)"
HELD_VIEW = "inputs, held out (frame = half of D_+)"
LABELS_VIEW = "labels, paper (frame = all of D_+)"
#: The view the claim is judged on: every dataset's samples from outside the frame (the analysis
#: plan's ``geometry`` entry); the others are descriptive.
JUDGED_VIEW = HELD_VIEW
#: Fewest samples per dataset the judged view needs: a variance (and its bootstrap) needs two.
MIN_DRAWN = 2
PAPER_SIDE = 128  #: the paper's maps: 128 x 128 cells

CLAIM_TEXT = "Notice that the distribution of D_+ is significantly fuller than D_0."

_MEDIAN_N90 = "greedy: median sensors for 90%"


# ---------------------------------------------------------------------------------------------
# The datasets and where their maps come from
# ---------------------------------------------------------------------------------------------


@dataclass
class Datasets:
    """The report's datasets: ``manifests`` (name -> :class:`repro.learned.data.Manifest`),
    ``refs`` (name -> every sample, in manifest order), ``model_paths`` (name -> model.pt, or
    None), ``shape`` (M, N): the cells of one map."""
    manifests: dict
    refs: dict
    model_paths: dict | None
    shape: tuple

    @property
    def sizes(self) -> dict:
        """name -> number of samples."""
        return {k: len(v) for k, v in self.refs.items()}


def load_datasets(data_dirs: dict | None, model_paths: dict | None = None, folder=None) -> Datasets:
    """Load the datasets ``data_dirs`` (name -> folder, keys d0 / deps / dplus) and their networks'
    paths. ``data_dirs`` None builds toy datasets and networks in ``folder`` (a new temporary
    folder when None; :func:`repro.learned.pipeline.tiny_pipeline`): the notebook's in-place run."""
    if data_dirs is None:
        import tempfile


        data_dirs, model_paths = tiny_pipeline(folder or tempfile.mkdtemp(prefix="geometry-nb-"))
    man = {k: load_manifest(data_dirs[k]) for k in DATASETS}
    refs = {k: sample_refs(m) for k, m in man.items()}
    shape = tuple(int(v) for v in np.load(refs["dplus"][0].x, mmap_mode="r").shape[-2:])
    return Datasets(man, refs, dict(model_paths) if model_paths else None, shape)




def _source_words(source: str) -> str:
    s = str(source)
    if s == "synthetic":
        return "synthetic generator"
    if s.startswith("osm:"):
        return f"OpenStreetMap extracts {s[len('osm:'):]}"
    if s.startswith("masks"):
        return f"mask files ({s})"
    return s


def maps_note(manifests: dict) -> str:
    """Where the datasets' maps come from, for a reader: each greedy dataset's source (generator
    or file), map seeds, map size and crop; D_+ as the view it is (its draw seed)."""
    parts = []
    for k in ("d0", "deps"):
        m = manifests[k]
        p = m.data["params"]
        seeds = sorted({c["map_seed"] for c in m.chunks()})
        n = f"{len(seeds)} map" + ("s" if len(seeds) != 1 else "")
        parts.append(f"{LABELS[k]}: {_source_words(p.get('source', 'synthetic'))}, map seeds {_ranges(seeds)} "
                     f"({n}, {p['size']} x {p['size']} cells, crops of {p['crop_px']} px = "
                     f"{p['crop_px'] / p['size']:g} m per cell)")
    pv = manifests["dplus"].data.get("params", {})
    frac = pv.get("fraction_of_d0")
    parts.append("D_+: all of D_eps and " + (f"{100 * frac:.1f}% of " if frac is not None else "part of ")
                 + f"D_0's samples (a view; draw seed {pv.get('seed', 'unknown')})")
    return "; ".join(parts)


def maps_short(manifests: dict) -> str:
    """:func:`maps_note` in one short line (a claim row's maps): source and map seeds."""
    src = {k: _source_words(manifests[k].data["params"].get("source", "synthetic")) for k in ("d0", "deps")}
    seeds = {k: _ranges(c["map_seed"] for c in manifests[k].chunks()) for k in ("d0", "deps")}
    if src["d0"] == src["deps"]:
        return f"{src['d0']}: D_0 map seeds {seeds['d0']}, D_eps map seeds {seeds['deps']} (D_+ a view of both)"
    return (f"D_0: {src['d0']}, map seeds {seeds['d0']}; D_eps: {src['deps']}, map seeds {seeds['deps']} "
            "(D_+ a view of both)")


def scale_ratios(sizes: dict, shape) -> dict:
    """Our datasets against the paper's: name -> samples / the paper's samples (D_0 25,202; D_eps
    11,924; D_+ 24,697), and ``features``: numbers per sample / the paper's 4 x 128 x 128."""
    out = {k: sizes[k] / PAPER_SIZES[k] for k in DATASETS}
    out["features"] = (4 * shape[0] * shape[1]) / (4 * PAPER_SIDE * PAPER_SIDE)
    return out


def datasets_text(ds: Datasets, n_samples: int) -> str:
    """The datasets' sizes against the paper's, in words (markdown)."""
    r = scale_ratios(ds.sizes, ds.shape)
    M, N = ds.shape
    return ("**Samples:** " + ", ".join(f"{LABELS[k]} {ds.sizes[k]:,} (paper {PAPER_SIZES[k]:,}: {r[k]:.3g} of it)"
                                        for k in DATASETS)
            + f"; each sample 4 x {M} x {N} = {4 * M * N:,} numbers (paper 4 x {PAPER_SIDE} x {PAPER_SIDE} = "
            f"{4 * PAPER_SIDE ** 2:,}: {r['features']:.3g} of it); X = {n_samples} samples drawn per dataset.")


# ---------------------------------------------------------------------------------------------
# The analysis
# ---------------------------------------------------------------------------------------------


@dataclass
class View:
    """One view of the analysis: the frame (``what``: 'x' inputs or 'y' labels; ``rank``, its
    numerical rank; ``n_frame`` samples of ``features`` numbers), ``start`` (0-based: the first
    component of the paper's plot, the same fraction of the rank as 11,000 / 24,697), and per
    dataset the drawn ``samples``, the ``spectra`` (sorted variances of the projections, (rank,)
    float64, squared units of the samples) and ``stats`` (:func:`repro.learned.spectrum.bootstrap` plus
    ``X``, the samples drawn); ``timings`` in seconds (gram_s, eigh_s, total_s); ``frame_refs``:
    the samples the frame was built from."""
    name: str
    what: str
    rank: int
    start: int
    n_frame: int
    features: int
    samples: dict
    spectra: dict
    stats: dict
    timings: dict = field(default_factory=dict)
    frame_refs: list = field(default_factory=list)


@dataclass
class Geometry:
    """The analysis: ``views`` (name -> :class:`View`, in order), ``sizes`` (dataset -> samples),
    ``shape`` (M, N), and the parameters it ran with."""
    views: dict
    sizes: dict
    shape: tuple
    n_samples: int
    n_boot: int
    seed: int

    @property
    def fraction(self) -> float:
        """Where the paper's plot starts, as a fraction of the rank (11,000 / 24,697)."""
        return geo.PAPER_START / geo.PAPER_RANK


def draw(refs: list, n: int, rng: np.random.Generator, exclude=()) -> list:
    """``min(n, len(pool))`` samples drawn uniformly without replacement from ``refs`` less
    ``exclude`` (compared by file and row), returned in the pool's order."""
    ex = {(r.x, r.row) for r in exclude}
    pool = [r for r in refs if (r.x, r.row) not in ex]
    idx = rng.choice(len(pool), min(n, len(pool)), replace=False)
    return [pool[i] for i in sorted(idx)]


def analyse_view(name: str, frame_refs: list, pools: dict, what: str, n_samples: int, n_boot: int, seed: int,
                 rng: np.random.Generator, exclude=()) -> View:
    """One view: the frame of ``frame_refs`` (``what``: 'x' or 'y'), ``n_samples`` drawn from each
    of ``pools`` (dataset -> refs, less ``exclude``), projected, their spectra and fullness with
    ``n_boot`` bootstrap resamples (seed ``seed``)."""
    t0 = time.perf_counter()
    fr = geo.build_frame(frame_refs, what)
    start = int(round(geo.PAPER_START / geo.PAPER_RANK * fr.rank))
    Xs = {k: draw(pools[k], n_samples, rng, exclude) for k in pools}
    P_all = geo.project(fr, sum(Xs.values(), []))  # one pass over the frame's samples for all datasets
    spectra, stats, at = {}, {}, 0
    for k, X in Xs.items():
        P = P_all[at:at + len(X)]
        at += len(X)
        spectra[k] = geo.spectrum(P)
        stats[k] = {**geo.bootstrap(P, start, n_boot, seed), "X": len(X)}
    tm = {"gram_s": fr.timings["gram_s"], "eigh_s": fr.timings["eigh_s"], "total_s": time.perf_counter() - t0}
    return View(name, what, fr.rank, start, fr.timings["n"], fr.timings["features"], Xs, spectra, stats, tm,
                list(frame_refs))


def analyse(refs: dict, n_samples: int, n_boot: int, seed: int = 0, labels_view: bool = True,
            shape=None) -> Geometry:
    """The three views on ``refs`` (dataset -> sample refs, keys d0 / deps / dplus): the paper's
    (frame = all of D_+), held out (frame = a random half of D_+, samples from outside it) and,
    when ``labels_view``, the paper's on the labels. Draws in a fixed order from one generator
    seeded by ``seed``, so reruns are bit-identical."""
    rng = np.random.default_rng(seed)
    pools = {k: refs[k] for k in DATASETS}
    half = draw(refs["dplus"], len(refs["dplus"]) // 2, rng)
    specs = [(PAPER_VIEW, "x", refs["dplus"], ()), (HELD_VIEW, "x", half, half)]
    if labels_view:
        specs.append((LABELS_VIEW, "y", refs["dplus"], ()))
    views = {name: analyse_view(name, fr, pools, what, n_samples, n_boot, seed, rng, ex) for name, what, fr, ex in specs}
    if shape is None:
        shape = tuple(int(v) for v in np.load(refs["dplus"][0].x, mmap_mode="r").shape[-2:])
    return Geometry(views, {k: len(v) for k, v in refs.items()}, tuple(shape), int(n_samples), int(n_boot), int(seed))


def timings_text(g: Geometry) -> str:
    """Each view's frame and its seconds, one line each (markdown)."""
    return "\n".join(f"- {v.name}: frame of {v.n_frame} samples x {v.features:,} features, numerical rank {v.rank}; "
                     f"Gram {v.timings['gram_s']:.1f} s, eigh {v.timings['eigh_s']:.1f} s, with all projections "
                     f"{v.timings['total_s']:.1f} s" for v in g.views.values())


def paper_scale_cost(gram_s: float, eigh_s: float, n: int, features: int, n_paper: int = geo.PAPER_RANK,
                     side_paper: int = PAPER_SIDE) -> dict:
    """The paper-scale analysis extrapolated from one frame's timings: the Gram matrix costs
    n^2 x features (``gram_h``, hours), the eigendecomposition n^3 (``eigh_min``, minutes; at
    least 1 ms measured); ``mem_gib``: the peak memory of :mod:`repro.learned.spectrum` at ``n_paper``
    samples of 4 x ``side_paper``^2 numbers (GiB)."""
    f_p = 4 * side_paper * side_paper
    gram = gram_s * (n_paper / n) ** 2 * (f_p / features)
    eigh = max(eigh_s, 1e-3) * (n_paper / n) ** 3
    mem = max(2 * n_paper ** 2 * 8 + n_paper * side_paper * side_paper * 12, 3 * n_paper ** 2 * 8) / 2 ** 30
    return {"gram_h": gram / 3600, "eigh_min": eigh / 60, "mem_gib": mem, "n": int(n_paper), "features": int(f_p)}


def _machine_gib() -> float | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 30
    except (ValueError, OSError, AttributeError):
        return None


def paper_scale_text(g: Geometry, machine_gib: float | None = None) -> str:
    """:func:`paper_scale_cost` of the paper view's frame, in words, against this machine's memory
    (``machine_gib``; read from the system when None)."""
    v = g.views[PAPER_VIEW]
    c = paper_scale_cost(v.timings["gram_s"], v.timings["eigh_s"], v.n_frame, v.features)
    mem = _machine_gib() if machine_gib is None else machine_gib
    eig = f"{c['eigh_min']:.0f} min" if c["eigh_min"] < 120 else f"{c['eigh_min'] / 60:.0f} h"
    fits = ("" if mem is None else
            f": it {'fits' if c['mem_gib'] < mem else 'does not fit'} this machine's {mem:.0f} GiB")
    return (f"**Paper scale** (D_+ of {c['n']:,} samples x {c['features']:,} numbers), extrapolated from this run on "
            f"this machine: Gram matrix about {c['gram_h']:.1f} h, eigendecomposition about {eig}, peak "
            f"memory about {c['mem_gib']:.0f} GiB (the Gram matrix and one product of it, one channel of the samples; "
            f"then the eigendecomposition's workspace){fits}; the Gram products parallelize over cores (BLAS).")


def fullness_table(g: Geometry) -> pd.DataFrame:
    """One row per (view, dataset): X, tail energy and effective rank with their 95% intervals."""
    rows = []
    for name, v in g.views.items():
        for k in DATASETS:
            r = v.stats[k]
            rows.append({"view": name, "dataset": LABELS[k], "X": r["X"], "tail energy": r["tail_energy"],
                         "tail 95% CI": "[%.3g, %.3g]" % tuple(r["tail_energy_ci"]),
                         "effective rank": r["effective_rank"],
                         "rank 95% CI": "[%.1f, %.1f]" % tuple(r["effective_rank_ci"])})
    return pd.DataFrame(rows)


def fuller_than(view: View, a: str = "dplus", b: str = "d0") -> tuple[bool, bool]:
    """Whether dataset ``a`` is fuller than ``b`` in ``view``: (tail energy, effective rank), each
    True when ``a``'s 95% interval lies entirely above ``b``'s."""
    ra, rb = view.stats[a], view.stats[b]
    return (bool(ra["tail_energy_ci"][0] > rb["tail_energy_ci"][1]),
            bool(ra["effective_rank_ci"][0] > rb["effective_rank_ci"][1]))


# ---------------------------------------------------------------------------------------------
# Beside the networks' results
# ---------------------------------------------------------------------------------------------


def network_histories(model_paths: dict | None) -> dict:
    """name -> the training history (list of per-epoch dicts) of each network in ``model_paths``, up
    to the epoch whose weights the model holds: its last, or with early stopping (the workflow's
    ``surrogate_full``) its best (``early_stopping.best_epoch``)."""
    if not model_paths:
        return {}
    from repro.learned.train import load_model

    out = {}
    for k, v in model_paths.items():
        meta = load_model(v, "cpu").meta
        best = (meta.get("early_stopping") or {}).get("best_epoch")
        out[k] = [r for r in meta["history"] if best is None or r["epoch"] <= best]
    return out


def greedy_runs(summary_paths) -> pd.DataFrame:
    """The surrogate study's summary rows (street sensors, seed 0), or an empty table."""
    if not summary_paths:
        return pd.DataFrame()

    s = study.load_tables(summary_paths)
    return s[(s["where"] == "street") & (s["seed"] == 0)]


def network_table(g: Geometry, histories: dict, summary: pd.DataFrame, max_sensors: int) -> pd.DataFrame:
    """Per network (rows D_0, D_eps, D_+ as present in ``histories``): the judged (held-out) view's
    effective rank and tail energy, the last epoch's validation loss, argmax-in-choice-set and gain
    ratio, and, when ``summary`` has its runs, the median sensors for 90% order 3 of Algorithm 1 with
    that network (a run that never gets there counts ``max_sensors + 1``)."""
    pv = g.views[JUDGED_VIEW].stats
    side = {}
    for k, hist in histories.items():
        last = hist[-1]
        row = {"effective rank (held-out view)": pv[k]["effective_rank"],
               "tail energy (held-out view)": pv[k]["tail_energy"],
               "validation loss": last["val_loss"], "val. argmax in choice set": last["val_argmax_in_set_G"],
               "val. gain ratio": last["val_gain_ratio_G"]}
        if len(summary):
            s = summary[summary["method"] == f"surrogate:{k}"]["n90"].astype("Float64").fillna(max_sensors + 1)
            row[_MEDIAN_N90] = float(s.median()) if len(s) else float("nan")
        side[LABELS[k]] = row
    return pd.DataFrame(side).T


def explanation(fuller_rank: bool, dplus_better: bool | None) -> str:
    """Does the geometry explain the networks' results? ``fuller_rank``: D_+ measurably fuller
    (effective rank); ``dplus_better``: its network placed fewer sensors (None: not measured)."""
    if not fuller_rank:
        return "no: D_+ is not measurably fuller here"
    if dplus_better is None:
        return "not measured (no greedy runs)"
    return ("yes: D_+ is fuller and its network places fewer sensors" if dplus_better else
            "no: D_+ is fuller but its network is not better here")


def _dplus_better(side: pd.DataFrame) -> bool | None:
    if _MEDIAN_N90 not in side or not {"D_+", "D_0"} <= set(side.index):
        return None
    a, b = side.loc["D_+", _MEDIAN_N90], side.loc["D_0", _MEDIAN_N90]
    if not (np.isfinite(a) and np.isfinite(b)):
        return None
    return bool(a < b)


def explanation_of(g: Geometry, side: pd.DataFrame) -> str:
    """:func:`explanation` for this analysis (its judged, held-out view) and this network table."""
    return explanation(fuller_than(g.views[JUDGED_VIEW])[1], _dplus_better(side))



# ---------------------------------------------------------------------------------------------
# The verdict
# ---------------------------------------------------------------------------------------------


def _above(a, b) -> bool:
    """Interval ``a`` (lo, hi) lies entirely above interval ``b``."""
    return float(a[0]) > float(b[1])


def geometry_status(*, dplus_tail, d0_tail, dplus_rank, d0_rank, ratio: float, drawn: int) -> str:
    """The claim's status (the plan's rule; :func:`repro.analyses.claims.scale_verdict`), from the
    judged (held-out) view's 95% bootstrap intervals (lo, hi) of D_+'s and D_0's tail energy
    (``dplus_tail``, ``d0_tail``) and effective rank (``dplus_rank``, ``d0_rank``), D_+'s share of the
    paper's samples (``ratio``) and the fewest samples drawn per dataset (``drawn``).

    'inconclusive' when fewer than :data:`MIN_DRAWN` were drawn (a check before the verdict);
    favourable when D_+'s interval lies above D_0's on both measures: 'reproduced', or 'reproduced
    at reduced scale' below half the paper's samples; contrary when D_+'s lies below D_0's on one
    (or both) and above on neither: 'not reproduced', or 'contrary at reduced scale' below half;
    intervals that overlap (or one above, one below) decide nothing: 'not reproduced' at half the
    paper's scale or more (the effect did not show), 'inconclusive' below half."""
    if int(drawn) < MIN_DRAWN:
        return "inconclusive"
    up = (_above(dplus_tail, d0_tail), _above(dplus_rank, d0_rank))
    down = (_above(d0_tail, dplus_tail), _above(d0_rank, dplus_rank))
    return scale_verdict(all(up), any(down) and not any(up), ratio)


def status_inputs(g: Geometry) -> dict:
    """The keyword arguments of :func:`geometry_status` for this analysis (its judged view)."""
    v = g.views[JUDGED_VIEW].stats
    return {"dplus_tail": tuple(v["dplus"]["tail_energy_ci"]), "d0_tail": tuple(v["d0"]["tail_energy_ci"]),
            "dplus_rank": tuple(v["dplus"]["effective_rank_ci"]), "d0_rank": tuple(v["d0"]["effective_rank_ci"]),
            "ratio": scale_ratios(g.sizes, g.shape)["dplus"], "drawn": min(v[k]["X"] for k in ("dplus", "d0"))}


def _view_words(v: View) -> str:
    """One view's D_+ against D_0, both measures with their intervals."""
    st = v.stats
    ci = lambda r, key, f: "[" + ", ".join(format(x, f) for x in r[key]) + "]"  # noqa: E731
    return (f"effective rank D_+ {st['dplus']['effective_rank']:.1f} {ci(st['dplus'], 'effective_rank_ci', '.1f')} vs "
            f"D_0 {st['d0']['effective_rank']:.1f} {ci(st['d0'], 'effective_rank_ci', '.1f')}, tail energy D_+ "
            f"{st['dplus']['tail_energy']:.3g} {ci(st['dplus'], 'tail_energy_ci', '.3g')} vs D_0 "
            f"{st['d0']['tail_energy']:.3g} {ci(st['d0'], 'tail_energy_ci', '.3g')}")


def claims(g: Geometry, side: pd.DataFrame, maps: str | None = None) -> list[dict]:
    """The report's claim rows (``geometry``), judged on the held-out view (:data:`JUDGED_VIEW`),
    the paper's view beside it as descriptive; ``maps``: the datasets' maps (:func:`maps_short`;
    None: the analysis's registered default)."""
    args = status_inputs(g)
    status = geometry_status(**args)
    ratios = scale_ratios(g.sizes, g.shape)
    ratio = args["ratio"]
    M, N = g.shape
    hv = g.views[JUDGED_VIEW]
    reproduced = (f"held-out view (frame = half of D_+, every sample from outside it): {_view_words(hv)}; "
                  f"paper's view (descriptive: its frame holds D_+'s own samples): {_view_words(g.views[PAPER_VIEW])}; "
                  f"geometry explains the networks' results: {explanation_of(g, side)}")
    note = (f"judged on the held-out view; inputs flattened ({4 * M * N:,} numbers, {ratios['features']:.3g} of the "
            f"paper's), X = {args['drawn']} per dataset outside the frame, tail beyond {100 * g.fraction:.1f}% of the "
            f"rank, 95% bootstrap intervals of {g.n_boot} resamples; D_+ of {g.sizes['dplus']} samples ({ratio:.3g} of "
            f"the paper's {PAPER_SIZES['dplus']:,}), D_0 of {g.sizes['d0']} ({ratios['d0']:.3g} of "
            f"{PAPER_SIZES['d0']:,}); reproduced = D_+'s intervals lie above D_0's for both effective rank and tail "
            "energy"
            + (f"; {status}, not refuted: D_+ has {ratio:.3g} of the paper's samples, below the half the claim "
               "is judged at" if status in ("inconclusive", "contrary at reduced scale") and ratio < HALF_SCALE else "")
            + (f"; fewer than {MIN_DRAWN} samples of a dataset outside the frame: no verdict"
               if args["drawn"] < MIN_DRAWN else ""))
    return [claim("geometry", CLAIM_TEXT, "D_+ fuller than D_0", reproduced, status, "geometry.html", note,
                  maps=maps)]


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------



def _units(what: str) -> str:
    return ("variance of the projection (domain units$^2$)" if what == "x" else
            "variance of the projection (domain volume units$^2$)")


def _tex(text: str) -> str:
    """Dataset names in a view's name as mathtext."""
    return text.replace("D_+", TEX["dplus"]).replace("D_0", TEX["d0"]).replace("D_eps", TEX["deps"])


def spectra_figure(g: Geometry):
    """One row per view: the sorted variances of the projections from the paper's index on (left)
    and all of them (right), one line per dataset, log scale. Returns a Figure."""
    n = len(g.views)
    fig = _figure((12, 3.5 * n))
    axes = fig.subplots(n, 2, squeeze=False)
    for row, v in zip(axes, g.views.values()):
        for k in DATASETS:
            s = v.spectra[k]
            row[0].plot(np.arange(v.start, len(s)) + 1, s[v.start:], label=TEX[k])
            row[1].plot(np.arange(len(s)) + 1, s, label=TEX[k])
        row[0].set_title(f"{_tex(v.name)}\ncomponents {v.start + 1} to {v.rank} (the paper's view: from "
                         f"{100 * g.fraction:.1f}% of the rank on)", fontsize=8)
        row[1].set_title(f"{_tex(v.name)}\nall {v.rank} components", fontsize=8)
        for a in row:
            a.set_yscale("log")
            a.set_xlabel("component of the frame (sorted by variance)")
            a.set_ylabel(_units(v.what))
            a.legend(fontsize=8)
    fig.suptitle(f"Sorted variances of the projections of X = {g.n_samples} samples per dataset onto the principal "
                 f"frame (the paper's plot starts at component 11,000 of 24,697)", fontsize=10)
    return fig


def fullness_figure(g: Geometry):
    """Tail energy (log scale when every value is positive: it spans decades) and effective rank
    per dataset and view, with their 95% bootstrap intervals (error bars). Returns a Figure."""
    fig = _figure((11, 3.8))
    axes = fig.subplots(1, 2)
    names = list(g.views)
    width = 0.8 / len(DATASETS)
    for j, (key, label) in enumerate((("tail_energy", "tail energy (share of the projected variance)"),
                                      ("effective_rank", "effective rank (components)"))):
        ax = axes[j]
        vals = []
        for i, k in enumerate(DATASETS):
            x = np.arange(len(names)) + (i - (len(DATASETS) - 1) / 2) * width
            val = np.array([g.views[nm].stats[k][key] for nm in names])
            lo = np.array([g.views[nm].stats[k][key + "_ci"][0] for nm in names])
            hi = np.array([g.views[nm].stats[k][key + "_ci"][1] for nm in names])
            vals.append(np.concatenate([val, lo]))
            err = np.vstack([np.clip(val - lo, 0, None), np.clip(hi - val, 0, None)])
            ax.errorbar(x, val, yerr=err, fmt="o", capsize=3, label=TEX[k])
        if key == "tail_energy" and np.all(np.concatenate(vals) > 0):
            ax.set_yscale("log")
        ax.set_xticks(np.arange(len(names)), [_tex(nm).replace(" (", "\n(") for nm in names], fontsize=7)
        ax.set_xlabel("view")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    axes[0].set_title(f"tail energy beyond {100 * g.fraction:.1f}% of the rank, 95% intervals", fontsize=9)
    axes[1].set_title("effective rank (exp of the spectral entropy), 95% intervals", fontsize=9)
    return fig
