"""The surrogate report: the learned gain functions of the paper's Section 4.3 and its Figure 6.

Everything ``notebooks/surrogate.ipynb`` shows is computed and drawn here; the notebook passes its
parameters and displays what these functions return.

- :func:`load` gathers the inputs: the datasets D_0, D_eps, D_+ and their trained networks (built
  at toy scale in place when the workflow gives none), greedy with each network on the study's
  maps (read from the study's tables, or run here), the example map and the timing map, and a
  line saying where every map came from (:attr:`Inputs.maps`).
- :func:`dataset_table`, :func:`network_table`, :func:`history_table`, :func:`validation` and
  :func:`history_figure` describe the data and the networks.
- :func:`compare` and :func:`box_figure`: the sensors each method needs on the study's maps, and
  the paired tests behind the claim ``surrogate-dplus`` (:func:`dplus_status`, :func:`dplus_claim`).
- :func:`run_example` and :func:`example_figure`: the paper's Figure 6, Algorithm 1 with the D_+
  network beside Algorithm 1 with the exact G_k and Algorithm 2 on one map (``surrogate-example``,
  :func:`example_claim`); :func:`other_weights_table`: greedy with the networks' V channels
  recombined for other weights.
- :func:`check_label_weights`: the stored V_i labels rebuilt into the gain of other weights,
  against the exact gain with those weights (``surrogate-weights``, :func:`weights_claim`).
- :func:`scale`: the datasets, the network and the training against the paper's sizes
  (``surrogate-scale``, :func:`scale_claim`).
- :func:`measure_timing`: one exact G_k against one forward pass (``timing``, :func:`timing_claim`).

Units: map rows and columns are cells; heights, gains and volumes are domain units (the map's
side is 1, the domain's top 1; a volume of 1 is the whole domain); coverages are fractions of the
free volume V_free unless a name ends in ``_pct``; times are seconds.
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from repro.analyses.claims import seed_ranges  # noqa: F401 - re-exported
from repro.analyses.plots import new_figure as _figure
from repro.engine import objective as cv
from repro.analyses import method_label
from repro.analyses.claims import EXAMPLE_RULE, claim, example_status, fmt, scale_verdict
from repro.analyses.examples import percentile_table
from repro.maps.environments import sample_environment, study_map
from repro.base.errors import ReproError
from repro.placement.problem import Placement, Problem, place
from repro.analyses.plots import draw_order, order_at_height
from repro.learned import pipeline as analysis
from repro.learned.data import LABEL_WEIGHTS, PAPER_SIZES, PLUS_FRACTION, Manifest, load_manifest, sample_refs
from repro.learned.net_greedy import surrogate_greedy
from repro.engine.viewsheds import candidate_cells, viewshed
from repro.analyses import batches as study

__all__ = ["REPORT", "DATASETS", "GREEDY_DATASETS", "COMPARED", "PAIRS", "PAPER_PARAMETERS", "PAPER_EPOCHS",
           "PAPER_EXAMPLE", "PAPER_TIMING", "OTHER_WEIGHTS", "CHECK_WEIGHTS", "SLICE_HEIGHT",
           "dataset_label", "seed_ranges", "Inputs", "load", "example_map", "dataset_table", "plus_text",
           "network_table", "network_text", "history_table", "history_summary", "history_figure", "Validation",
           "validation", "Comparison", "compare", "pairs_table", "box_figure", "dplus_status", "dplus_claim",
           "EXAMPLE_METHODS", "Example", "run_example", "example_table", "example_figure", "combined_status",
           "example_claim", "other_weights_table", "label_gain_errors", "WeightsCheck", "check_label_weights",
           "weights_status", "weights_claim", "weights_net_status", "weights_net_claim", "example_percentiles", "facts", "Scale", "scale", "scale_claim", "Timing", "measure_timing",
           "timing_status", "timing_claim", "claims"]

REPORT = "surrogate.html"

#: The datasets (and networks), in the report's order; the first two are built by greedy runs,
#: D_+ is a view of their samples.
DATASETS = ("d0", "deps", "dplus")
GREEDY_DATASETS = ("d0", "deps")

#: The methods compared on the study's maps (names of the study's tables), in the figures' order.
COMPARED = ("lazy", "surrogate:d0", "surrogate:deps", "surrogate:dplus", "parallel", "random")
#: The pairs tested (a, b): D_+ against the others first, then the exact gain against the networks.
PAIRS = (("surrogate:dplus", "surrogate:d0"), ("surrogate:dplus", "surrogate:deps"),
         ("surrogate:deps", "surrogate:d0"), ("lazy", "surrogate:dplus"), ("lazy", "surrogate:d0"))

#: The paper's network (its appendix's hyperparameters; ``n_parameters(FCDenseNet(PAPER))``).
PAPER_PARAMETERS = 12_702_628
#: Training epochs: the paper does not state them; ``params/paper.yaml`` trains for 30.
PAPER_EPOCHS = 30
#: Figure 6: Algorithm 1 with G_k^theta[D_+], 57% order-3 coverage at 20 sensors, 90% at 47.
PAPER_EXAMPLE = {"n_early": 20, "coverage_early_pct": 57.0, "n_target": 47, "target": 0.9}
#: Section 4: 1.44 s for a brute-force G_k (C++, 24 cores), 0.08 s for a forward pass (V100).
PAPER_TIMING = {"exact_s": 1.44, "forward_s": 0.08}

#: Weights the report runs greedy with, choosing by the network's V channels recombined.
OTHER_WEIGHTS = ((1.0, 1.0, 1.0), (1.0, 0.0, 0.0))
#: Weights the stored labels are rebuilt with (the label weights first, as the baseline).
CHECK_WEIGHTS = (tuple(LABEL_WEIGHTS), (1.0, 1.0, 1.0), (1.0, 0.9, 0.1))
#: The height (domain units) of the horizontal slice the example figure shows, as the examples report.
SLICE_HEIGHT = 0.25

_U32 = 2.0 ** -24  # float32 unit roundoff


# ---------------------------------------------------------------------------------------------
# Labels
# ---------------------------------------------------------------------------------------------


def _tex_sub(s: str) -> str:
    return {"ε": r"\epsilon", "θ": r"\theta"}.get(s, s)


def dataset_label(name: str, tex: bool = False) -> str:
    """The printed name of dataset ``name`` (d0, deps, dplus): the bracket of its network's method
    label (``D_0``, ``D_ε``, ``D_+``); ``tex``: as mathtext (``$D_\\epsilon$``)."""
    m = re.search(r"\[(.+?)\]", method_label(f"surrogate:{name}"))
    label = m.group(1) if m else name
    if tex:
        sub = label.partition("_")[2]
        return f"$D_{{{_tex_sub(sub)}}}$" if sub else label
    return label




# ---------------------------------------------------------------------------------------------
# The inputs
# ---------------------------------------------------------------------------------------------


@dataclass(repr=False)
class Inputs:
    """What the report works on.

    ``manifests``, ``nets``: dataset name (:data:`DATASETS`) -> :class:`repro.learned.data.Manifest`
    and the trained network (a ``Surrogate``); ``data_dirs``, ``model_paths``: their folders and
    files. ``summary``: the study's summary table (one row per map, method and placement seed;
    ``n90``, ``n70`` sensor counts, ``run_s`` seconds). ``heights``: (M, N) float64 example map;
    ``heights_timing``: the timing map. ``maps_*``: where each set of maps came from, in words;
    :attr:`maps` all of them in one line (the report's header)."""
    data_dirs: dict
    model_paths: dict
    manifests: dict
    nets: dict
    summary: pd.DataFrame
    heights: np.ndarray
    heights_timing: np.ndarray
    maps_example: str
    maps_study: str
    maps_datasets: str
    maps_timing: str
    built_here: bool = False
    traces: pd.DataFrame = field(default_factory=pd.DataFrame)

    @property
    def maps(self) -> str:
        return (f"example map: {self.maps_example}. Study maps (greedy with each network): {self.maps_study}. "
                f"Datasets: {self.maps_datasets}. Timing map: {self.maps_timing}.")


def example_map(map_path=None, map_size: int = 32, crop_px: int = 64, seed: int = 7,
                map_crop_px: int | None = None) -> tuple[np.ndarray, str]:
    """The example map and where it came from, in words: ``(heights (M, N) float64, text)``.

    With ``map_path`` (a ``.npy`` of ``repro map``), its heights; the synthetic generator's map
    of ``seed`` (crop ``map_crop_px``, default the study's scale: ``crop_px * M / map_size``) is
    sampled again, and the text says whether it is the same bit for bit (then its seed is known)
    or not (its seed is unknown). Without, the generator's ``map_size`` map of ``seed``."""
    if not map_path:
        env = sample_environment(map_size, seed, crop_px=crop_px)
        return env.heights, f"synthetic generator, seed {seed} ({map_size}^2 cells, crop {crop_px} px)"
    h = np.asarray(np.load(map_path), dtype=np.float64)
    m = h.shape[0]
    crop = int(map_crop_px) if map_crop_px else int(round(crop_px * m / map_size))
    try:
        same = bool(np.array_equal(sample_environment(m, seed, crop_px=crop).heights, h))
    except (ReproError, ValueError):
        same = False
    if same:
        return h, (f"file {map_path} = the synthetic generator's map of seed {seed} ({m}^2 cells, crop {crop} px; "
                   "checked bit for bit)")
    return h, (f"file {map_path} ({h.shape[0]} x {h.shape[1]} cells; not the synthetic generator's map of seed "
               f"{seed} at crop {crop} px: its seed is unknown to this report)")


def _datasets_text(manifests: dict) -> str:
    parts = []
    for name in GREEDY_DATASETS:
        man = manifests[name]
        p = man.data["params"]
        seeds = [c["map_seed"] for c in man.chunks()]
        parts.append(f"{dataset_label(name)}: {p['source']}, seeds {seed_ranges(seeds)} ({len(set(seeds))} maps, "
                     f"{p['size']}^2 cells, crop {p['crop_px']} px, greedy seed = map seed)")
    return "; ".join(parts) + f"; {dataset_label('dplus')} takes its samples from both"


def _study_text(summary: pd.DataFrame) -> str:
    s = summary[summary["method"].isin(COMPARED)] if "method" in summary else summary
    if "where" in s:
        s = s[s["where"] == "street"]
    if s.empty:
        return "none"
    src = ", ".join(sorted(set(map(str, s["source"])))) if "source" in s else "synthetic"
    sizes = ", ".join(f"{v}^2" for v in sorted(set(s["size"])))
    crops = ", ".join(str(v) for v in sorted(set(s["crop_px"])))
    return (f"{src}, seeds {seed_ranges(s['map_seed'])} ({s['map_seed'].nunique()} maps, {sizes} cells, crop {crops} "
            "px)")


def load(data_dirs=None, model_paths=None, summary_paths=None, map_path=None, *, map_size: int = 32,
         crop_px: int = 64, seed: int = 7, map_crop_px: int | None = None, n_maps: int = 4, map_seed: int = 1000,
         eps: float = 0.01, max_sensors: int = 200, timing_size: int = 64, workdir=None, traces_paths=None) -> Inputs:
    """The report's :class:`Inputs`.

    ``data_dirs``, ``model_paths``: dataset name -> folder and -> ``model.pt``; None (the
    notebook run by itself): toy datasets and networks are built in ``workdir`` (a new temporary
    folder by default; :func:`repro.learned.pipeline.tiny_pipeline`, ``map_size`` maps).
    ``summary_paths`` (``traces_paths``): the study's summary (and traces) tables; None: greedy with each network, exact
    Algorithm 1, Algorithm 2 and random placement are run here on the study's ``n_maps`` maps
    (seeds from ``map_seed``, ``map_size`` cells, crop ``crop_px``; ``eps``, ``max_sensors``).
    The example map: :func:`example_map`; the timing map: the example map when it has
    ``timing_size`` cells a side, else the generator's map of ``seed`` at that size (crop 2 px a cell).
    """
    from repro.learned.train import load_model

    built = data_dirs is None
    if built:
        folder = workdir or tempfile.mkdtemp(prefix="surrogate-report-")
        data_dirs, model_paths = analysis.tiny_pipeline(folder, size=map_size, crop_px=crop_px)
    if model_paths is None:
        raise ReproError("data_dirs without model_paths: give both (the workflow does), or neither")
    manifests = {k: load_manifest(data_dirs[k]) for k in DATASETS}
    nets = {k: load_model(model_paths[k], "cpu") for k in DATASETS}
    if summary_paths is None:
        methods = ["lazy", "parallel", "random"] + [f"surrogate:{k}" for k in DATASETS]
        summary, traces, timings = study.run_batch(range(n_maps), n_maps=n_maps, map_seed=map_seed, size=map_size,
                                                   crop_px=crop_px, methods=methods, models=model_paths, eps=eps,
                                                   max_sensors=max_sensors)
        summary = study.with_timings(summary, timings)
    else:
        summary = study.load_summary(summary_paths)
        traces = study.load_tables(list(traces_paths)) if traces_paths else pd.DataFrame()
    heights, ex_text = example_map(map_path, map_size, crop_px, seed, map_crop_px)
    if heights.shape[0] == timing_size:
        ht, t_text = heights, "the example map"
    else:
        ht = sample_environment(timing_size, seed, crop_px=2 * timing_size).heights
        t_text = f"synthetic generator, seed {seed} ({timing_size}^2 cells, crop {2 * timing_size} px)"
    return Inputs(dict(data_dirs), dict(model_paths), manifests, nets, summary, heights, ht, ex_text,
                  _study_text(summary), _datasets_text(manifests), t_text, built, traces)


# ---------------------------------------------------------------------------------------------
# Datasets and networks
# ---------------------------------------------------------------------------------------------


def dataset_table(inputs: Inputs) -> pd.DataFrame:
    """One row per dataset: eps, maps and samples per split, samples per map, how the greedy runs
    stopped, and the paper's size (:func:`repro.learned.pipeline.dataset_table`)."""
    t = analysis.dataset_table(inputs.manifests)
    return t.rename(index=dataset_label)


def plus_text(inputs: Inputs) -> str:
    """How D_+ is made of D_0's samples, against the paper's proportion (12,773 of 25,202)."""
    man = inputs.manifests
    plus = man["dplus"]
    n0 = man["d0"].n_samples()
    from_d0 = sum(len(c["indices"]) for c in plus.chunks() if c.get("source") == "d0")
    p0 = man["d0"].data["params"]
    return (f"maps {p0['size']} x {p0['size']} cells, crop {p0['crop_px']} px ({p0['crop_px'] / p0['size']:g} m per "
            f"cell); Algorithm 1 to {100 * p0['target']:g}% order 3, saturation or {p0['max_sensors']} sensors. "
            f"{dataset_label('dplus')} takes {from_d0} of {dataset_label('d0')}'s {n0} samples "
            f"({100 * from_d0 / max(n0, 1):.1f}%; the paper {100 * PLUS_FRACTION:.1f}%): "
            f"{100 * from_d0 / max(plus.n_samples(), 1):.1f}% of {dataset_label('dplus')} (the paper "
            f"{100 * PAPER_SIZES['dplus_from_d0'] / PAPER_SIZES['dplus']:.1f}%)")


def network_table(inputs: Inputs) -> pd.DataFrame:
    """The paper's FC-DenseNet configuration beside the one trained here, with parameter counts
    (strings)."""
    from repro.learned.model import PAPER

    net = inputs.nets["dplus"]
    return pd.DataFrame({"paper": {**PAPER.to_dict(), "parameters": PAPER_PARAMETERS},
                         "trained here": {**net.model.config.to_dict(),
                                          "parameters": net.meta["n_parameters"]}}).astype(str)


def network_text(inputs: Inputs) -> str:
    """The training setup, and what the networks' bits depend on."""
    net = inputs.nets["dplus"]
    s, env = net.meta["setup"], net.meta.get("environment", {})
    used = ", ".join(f"{dataset_label(k)} {inputs.nets[k].meta['setup']['n_train']} of "
                     f"{inputs.manifests[k].n_samples('train')}" for k in DATASETS)
    return (f"paper configuration: {PAPER_PARAMETERS:,} parameters; trained here: {net.meta['n_parameters']:,}. "
            f"{s['epochs']} epochs, batch {s['batch_size']}, Adam lr {s['lr']}, targets normalized "
            f"({s.get('norm', 'sample')}); training samples used (evenly spaced over the split): {used}. "
            f"The weights depend on their seed ({s['seed']}) and setup and on: torch {env.get('torch')}, "
            f"{env.get('torch_threads')} torch threads, CPU capability {env.get('cpu_capability')}, device "
            f"{env.get('device')}" + _pin_words(env))


def _pin_words(env: dict) -> str:
    pin = (env.get("cpu_isa") or {})
    level = pin.get("REPRO_CPU_ISA")
    if not level or level == "native":
        return (". The kernels' instruction set was not pinned: another CPU (AVX-512 against AVX2) may train other "
                "weights")
    return (f". The kernels' instruction set was pinned to {level} (ATEN_CPU_CAPABILITY {pin.get('ATEN_CPU_CAPABILITY')}, "
            f"ONEDNN_MAX_CPU_ISA {pin.get('ONEDNN_MAX_CPU_ISA')}, MKL_CBWR {pin.get('MKL_CBWR')}; repro.base.isa): "
            "tests/test_isa.py trains the ci network under every level this machine offers and finds the same bytes, "
            f"so any x86 machine with {level} trains these weights")


def history_table(inputs: Inputs) -> pd.DataFrame:
    """The training histories, one row per network and epoch (:func:`repro.learned.pipeline.history_frame`:
    losses, validation metrics, seconds per epoch)."""
    return analysis.history_frame(inputs.nets)


def history_summary(inputs: Inputs) -> pd.DataFrame:
    """Each network's last epoch: losses, validation choice metrics and its seconds of training."""
    hist = history_table(inputs)
    cols = ["epoch", "train_loss", "val_loss", "val_argmax_in_set_G", "val_gain_ratio_G", "train_s"]
    return hist.groupby("network", sort=False).last()[cols].rename(index=dataset_label)


def history_figure(hist: pd.DataFrame):
    """Three panels against the epoch, one line per network: the loss (training dashed,
    validation solid; log scale), how often the network's argmax lies in the true (1 - 0.01)
    choice set of G_3, and G_3(argmax) / max G_3. ``hist``: :func:`history_table`. Returns a Figure
    with 3 axes."""
    from matplotlib.ticker import MaxNLocator

    fig = _figure(figsize=(13, 3.9))
    ax = fig.subplots(1, 3)
    for name, h in hist.groupby("network", sort=False):
        lab = dataset_label(name, tex=True)
        line, = ax[0].plot(h["epoch"], h["val_loss"], "-o", ms=3, label=f"{lab} validation")
        ax[0].plot(h["epoch"], h["train_loss"], "--x", ms=4, color=line.get_color(), label=f"{lab} training")
        ax[1].plot(h["epoch"], h["val_argmax_in_set_G"], "-o", ms=3, label=lab)
        ax[2].plot(h["epoch"], h["val_gain_ratio_G"], "-o", ms=3, label=lab)
    ax[0].set_yscale("log")
    ax[0].set_ylabel("loss (normalized MSE, dimensionless)")
    ax[0].set_title("loss over the candidate cells")
    ax[1].set_ylabel("share of validation samples")
    ax[1].set_title(r"argmax in the true $(1 - 0.01)$ choice set of $G_3$")
    ax[2].set_ylabel(r"$G_3(\mathrm{argmax}) \,/\, \max\, G_3$ (mean over samples)")
    ax[2].set_title("share of the best exact gain the pick gets")
    for a in ax:
        a.set_xlabel("epoch")
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
        a.legend(fontsize=7)
    fig.suptitle("Training and validation, per network (each on its own validation maps)")
    return fig


@dataclass(repr=False)
class Validation:
    """Every network on the same validation samples: ``table`` (one row per network and one for a
    uniformly random pick: loss, relative RMSE per channel, choice metrics by the G channel and
    by the V channels recombined, samples scored), on ``n_samples`` samples of ``n_maps`` maps."""
    table: pd.DataFrame
    n_samples: int
    n_maps: int

    @property
    def caption(self) -> str:
        return (f"{self.n_samples} validation samples on {self.n_maps} maps, the same for every network (none "
                "trained on them)")


def validation(inputs: Inputs, eps: float = 0.01) -> Validation:
    """:class:`Validation` on the validation maps of D_0 and D_eps together (D_+'s are among them)."""
    from repro.learned.train import GainSamples, evaluate

    common = GainSamples(analysis.common_validation_refs(inputs.manifests), inputs.nets["dplus"].levels)
    t = pd.DataFrame({dataset_label(k): evaluate(net.model, common, net.scales, net.device, eps=eps,
                                                 norm=net.meta["norm"]) for k, net in inputs.nets.items()}).T
    rnd = analysis.random_pick_metrics(common, eps=eps)
    t.loc["random pick (expected)", list(rnd)] = list(rnd.values())
    return Validation(t, len(common), len({r.map_key for r in common.refs}))


# ---------------------------------------------------------------------------------------------
# Greedy with the networks on the study's maps (surrogate-dplus)
# ---------------------------------------------------------------------------------------------


@dataclass(repr=False)
class Comparison:
    """The methods of :data:`COMPARED` on the study's maps (placement seed 0, street sensors).

    ``counts``: column (``n90``, ``n70``) -> method -> (n_maps,) float sensor counts, maps where the
    method did not reach the threshold counted as ``censor`` (= max_sensors + 1); ``reached``: the
    same, False where not reached. ``quartiles``, ``run_s``, ``pairs``: tables (the paired
    two-sided Wilcoxon signed-rank tests of :data:`PAIRS`, :func:`repro.analyses.batches.paired_tests`)."""
    methods: list
    n_maps: int
    censor: int
    counts: dict
    reached: dict
    quartiles: pd.DataFrame
    run_s: pd.DataFrame
    pairs: pd.DataFrame
    maps: str = ""

    def pair(self, threshold: str, a: str, b: str) -> pd.Series:
        """The test of ``a`` against ``b`` at ``threshold`` ('90%' or '70%'), oriented a - b."""
        t = self.pairs
        return t[(t["threshold"] == threshold) & (t["a"] == a) & (t["b"] == b)].iloc[0]

    def median(self, method: str, column: str = "n90") -> float:
        return float(np.median(self.counts[column][method]))


def compare(summary: pd.DataFrame, max_sensors: int, maps: str = "") -> Comparison:
    """:class:`Comparison` of the runs in ``summary`` (the study's table; maps cut at ``max_sensors``)."""
    main = summary[(summary["seed"] == 0) & (summary["where"] == "street") & summary["method"].isin(COMPARED)]
    methods = [m for m in COMPARED if m in set(main["method"])]
    censor = int(max_sensors) + 1
    per = {col: study.per_map_counts(main, col) for col in ("n90", "n70")}
    counts = {col: {m: per[col][m].astype("Float64").fillna(censor).to_numpy(float) for m in methods}
              for col in per}
    reached = {col: {m: per[col][m].notna().to_numpy() for m in methods} for col in per}
    quart = {}
    for th, col in (("90%", "n90"), ("70%", "n70")):
        for m in methods:
            q = np.percentile(counts[col][m], [25, 50, 75])
            quart[(th, method_label(m))] = {"q25": q[0], "median": q[1], "q75": q[2],
                                            "not reached": int((~reached[col][m]).sum())}
    run_s = main.groupby("method")["run_s"].median().reindex(methods).rename(index=method_label)
    rows = []
    for th, col in (("70%", "n70"), ("90%", "n90")):
        t = study.paired_tests(main, col, methods, censor)
        for a, b in PAIRS:
            r = t[((t["a"] == a) & (t["b"] == b)) | ((t["a"] == b) & (t["b"] == a))]
            if not len(r):
                continue
            r = r.iloc[0]
            fwd = r["a"] == a
            rows.append({"threshold": th, "a": a, "b": b, "maps": int(r["maps"]),
                         "median a - b": (1 if fwd else -1) * r["median a - b"],
                         "a better on": r["a better on"] if fwd else r["b better on"],
                         "b better on": r["b better on"] if fwd else r["a better on"], "p": r["p"]})
    pairs = pd.DataFrame(rows, columns=["threshold", "a", "b", "maps", "median a - b", "a better on", "b better on",
                                        "p"])
    return Comparison(methods, int(main["map"].nunique()), censor, counts, reached,
                      pd.DataFrame(quart).T, run_s.to_frame("median placement time per map (s)"), pairs, maps)


def pairs_table(comp: Comparison) -> pd.DataFrame:
    """:attr:`Comparison.pairs` with the methods' printed names."""
    return comp.pairs.assign(a=comp.pairs["a"].map(method_label), b=comp.pairs["b"].map(method_label))


def box_figure(comp: Comparison):
    """Box plots (whiskers at the extremes) of the sensors each method needs for 90% and for 70%
    order-3 coverage on the study's maps, maps not reaching it at max_sensors + 1 (a dotted
    line). Returns a Figure with 2 axes."""
    fig = _figure(figsize=(12.5, 4.6))
    axes = fig.subplots(1, 2)
    for ax, col, th in ((axes[0], "n90", "90%"), (axes[1], "n70", "70%")):
        data = [comp.counts[col][m] for m in comp.methods]
        ax.boxplot(data, whis=(0, 100))
        ax.set_xticks(range(1, len(comp.methods) + 1), [method_label(m, math=True).replace(" with ", "\nwith ")
                                                         for m in comp.methods], fontsize=7, rotation=20, ha="right")
        if any((~comp.reached[col][m]).any() for m in comp.methods):
            ax.axhline(comp.censor, color="grey", lw=0.8, ls=":", label=f"not reached ({comp.censor})")
            ax.legend(fontsize=7)
        ax.set_ylabel("sensors (count)")
        ax.set_title(f"sensors for {th} order-3 coverage ({comp.n_maps} maps)")
    fig.suptitle("Algorithm 1 choosing by each network, beside the exact gain, Algorithm 2 and random placement")
    return fig


def dplus_status(p: float, dplus_better_on: int, d0_better_on: int, alpha: float, data_ratio: float,
                 param_ratio: float) -> str:
    """The verdict of ``surrogate-dplus`` (:func:`repro.analyses.claims.scale_verdict`):
    'reproduced' when D_+'s network needs significantly fewer sensors for 90% than D_0's
    (two-sided Wilcoxon ``p`` < ``alpha`` and D_+ better on more maps); significantly more is
    contrary ('not reproduced', or 'contrary at reduced scale' when the data or the network is
    below half the paper's: ``data_ratio``, ``param_ratio``, ours / the paper's); no significant
    difference is 'not reproduced' at the paper's scale, 'inconclusive' below half of it."""
    favourable = p < alpha and dplus_better_on > d0_better_on
    contrary = p < alpha and dplus_better_on < d0_better_on
    return scale_verdict(favourable, contrary, min(data_ratio, param_ratio))


def dplus_claim(comp: Comparison, val: Validation, sc: "Scale", alpha: float) -> dict:
    """The claim row ``surrogate-dplus`` (:func:`dplus_status` on the 90% test of :attr:`Comparison.pairs`)."""
    d90 = comp.pair("90%", "surrogate:dplus", "surrogate:d0")
    d70 = comp.pair("70%", "surrogate:dplus", "surrogate:d0")
    status = dplus_status(d90["p"], d90["a better on"], d90["b better on"], alpha, sc.data_ratio, sc.param_ratio)
    worse = d90["p"] < alpha and d90["a better on"] < d90["b better on"]
    vt = val.table
    p, z = dataset_label("dplus"), dataset_label("d0")
    reproduced = (f"sensors for 90%: median {comp.median('surrogate:dplus'):g} ({p}) vs "
                  f"{comp.median('surrogate:d0'):g} ({z}); {p} fewer on {d90['a better on']} maps, more on "
                  f"{d90['b better on']}; two-sided Wilcoxon signed-rank test on {d90['maps']} paired maps (not "
                  f"reached = {comp.censor}), alpha = {alpha:g}: p = {d90['p']:.2g} (70%: p = {d70['p']:.2g}); "
                  f"validation argmax in the choice set {vt.loc[p, 'argmax_in_set_G']:.2f} vs "
                  f"{vt.loc[z, 'argmax_in_set_G']:.2f}")
    note = f"{comp.n_maps} maps; scale: {sc.text}"
    if worse:
        note += f"; {z} was significantly better"
    if status in ("inconclusive", "contrary at reduced scale"):
        note += (f"; at {sc.data_ratio:.2g} of the paper's training data and {sc.param_ratio:.2g} of its parameters "
                 "this scale cannot refute the claim")
    return claim("surrogate-dplus", "the neural network trained on D_0 performs poorly compared to the one trained "
                 "on D_+", "D_+ better than D_0", reproduced, status, REPORT, note, maps=comp.maps or None)


# ---------------------------------------------------------------------------------------------
# The paper's example (surrogate-example), beside the exact gain and Algorithm 2
# ---------------------------------------------------------------------------------------------

#: The example's methods, in the figure's order: the D_+ network, the exact gain, Algorithm 2.
EXAMPLE_METHODS = ("surrogate:dplus", "lazy", "parallel")


@dataclass(repr=False)
class Example:
    """The example map's runs. ``runs``: method (:data:`EXAMPLE_METHODS`) -> the run to the target;
    ``early``: method -> the run read at the paper's 20 sensors (extended with target 1 when it met
    the target with fewer: the same seed gives the same first sensors); ``n_early``: the sensors
    in that snapshot; ``coverage_early``: order-3 fraction of V_free there; ``gs``: (row, col) ->
    viewshed (M, N) of every sensor shown; ``heights`` (M, N); ``eps``, ``place_seed``."""
    heights: np.ndarray
    runs: dict
    early: dict
    n_early: dict
    coverage_early: dict
    gs: dict = field(default_factory=dict)
    eps: float = 0.01
    place_seed: int = 0
    maps: str = ""

    def needed(self, method: str, target: float = PAPER_EXAMPLE["target"]) -> int | None:
        return self.runs[method].sensors_needed(target)


def _method(m: str):
    return surrogate_greedy if m.startswith("surrogate:") else m


def _extend(problem: Problem, run: Placement, m: str, n: int, kw: dict) -> Placement:
    """``run`` read at ``n`` sensors: itself when it has at least ``n`` or stopped for another
    reason than the target, else the same method and seed rerun with target 1 and at most ``n``."""
    if run.n_sensors >= n or run.stop_reason != "target":
        return run
    return place(problem, _method(m), **{**kw, "target": 1.0, "max_sensors": n})


def run_example(heights, net, eps: float = 0.01, max_sensors: int = 200, place_seed: int = 0,
                methods=EXAMPLE_METHODS, maps: str = "") -> Example:
    """Each of ``methods`` on ``heights`` (k = 3, street sensors at height 0, target 90%);
    ``net``: the D_+ network (a ``Surrogate``) for the ``surrogate:`` method. See :class:`Example`."""
    pr = Problem.build(heights, 3)
    n = PAPER_EXAMPLE["n_early"]
    runs, early, n_early, cov = {}, {}, {}, {}
    for m in methods:
        kw = {"eps": eps, "target": PAPER_EXAMPLE["target"], "max_sensors": max_sensors, "seed": place_seed}
        if m.startswith("surrogate:"):
            kw["model"] = net
        runs[m] = place(pr, _method(m), **kw)
        early[m] = _extend(pr, runs[m], m, n, kw)
        n_early[m] = min(n, early[m].n_sensors)
        cov[m] = float(early[m].coverage[n_early[m] - 1][-1]) if n_early[m] else 0.0
    gs = {}
    for m in methods:
        for s in list(runs[m].sensors) + list(early[m].sensors[:n_early[m]]):
            if tuple(s) not in gs:
                gs[tuple(s)] = viewshed(pr.heights, s, pr.sensor_height)
    return Example(np.asarray(heights, dtype=np.float64), runs, early, n_early, cov, gs, float(eps), int(place_seed),
                   maps)


def example_table(ex: Example) -> pd.DataFrame:
    """One row per method: order-3 coverage at the paper's 20 sensors, sensors for 90%, placed, stop."""
    rows = {}
    for m, r in ex.runs.items():
        n = ex.needed(m)
        rows[method_label(m)] = {"sensors at the snapshot": ex.n_early[m],
                                 "order-3 coverage there (%)": round(100 * ex.coverage_early[m], 1),
                                 "sensors for 90%": n if n is not None else "not reached",
                                 "sensors placed": r.n_sensors, "stop": r.stop_reason}
    return pd.DataFrame(rows).T


def example_figure(ex: Example, z: float = SLICE_HEIGHT):
    """The paper's Figure 6 with its two neighbours: one column per method (the D_+ network, the
    exact G_k, Algorithm 2), the order of visibility on the horizontal plane at height ``z``
    (domain units) with the sensors (black), at the paper's 20 sensors (top row) and at the end
    of the run (bottom row), all on the same colour scale (obstacle, 0, 1, 2, >= 3). Each panel
    is titled with its method, sensors and order-3 coverage. Returns a Figure with 6 map axes
    (and their colour bars)."""
    h = ex.heights
    m_, n_ = h.shape
    methods = list(ex.runs)
    fig = _figure(figsize=(5.0 * len(methods), 9.6))
    axes = np.asarray(fig.subplots(2, len(methods), squeeze=False))
    for j, m in enumerate(methods):
        end = ex.runs[m]
        snaps = ((ex.early[m], ex.n_early[m], ex.coverage_early[m]),
                 (end, end.n_sensors, float(end.coverage[-1][-1]) if end.n_sensors else 0.0))
        for i, (run, n, c) in enumerate(snaps):
            ax = axes[i, j]
            s = np.asarray(run.sensors[:n]).reshape(-1, 2)
            count = order_at_height([ex.gs[tuple(v)] for v in s], h, z)
            what = "snapshot" if i == 0 else f"end: {end.stop_reason}"
            draw_order(ax, count, kmax=3, extent=[0, n_, m_, 0], origin="upper",
                       title=f"{method_label(m, math=True)}\n{n} sensors ({what}), order-3 coverage {100 * c:.1f}%")
            ax.images[0].colorbar.set_label("sensors that see the point (order)")
            ax.set_aspect("equal")
            if len(s):
                ax.plot(s[:, 1] + 0.5, s[:, 0] + 0.5, "ko", ms=3.5)
            ax.set_xlabel("column (cells)")
            ax.set_ylabel("row (cells)")
    fig.suptitle(f"Order of visibility at height {z:g} (domain units) on the example map, sensors in black; top: at "
                 f"the paper's {PAPER_EXAMPLE['n_early']} sensors, bottom: the end of each run (target 90% order 3); "
                 f"eps = {ex.eps:g}\n(the paper's Figure 6, with $G_k^\\theta[D_+]$: 57% at 20 sensors, 90% at 47)")
    return fig


def combined_status(statuses) -> str:
    """One status for a claim of several numbers: 'reproduced' when all are, 'not reproduced' when
    any is (e.g. a count never reached), else 'differs'."""
    statuses = list(statuses)
    if all(s == "reproduced" for s in statuses):
        return "reproduced"
    return "not reproduced" if "not reproduced" in statuses else "differs"


def example_percentiles(summary: pd.DataFrame, traces: pd.DataFrame, ex: Example, max_sensors: int,
                        method: str = "surrogate:dplus") -> pd.DataFrame:
    """The paper's Figure 6 numbers (57% at 20 sensors, 47 for 90%) among the study's maps, greedy
    with the D_+ network: :func:`repro.analyses.examples.percentile_table` with this map's values."""
    n90 = ex.needed(method)
    numbers = {"coverage at 20": (method, "order-3 coverage (%) at 20 sensors", PAPER_EXAMPLE["coverage_early_pct"],
                                  "coverage", PAPER_EXAMPLE["n_early"]),
               "sensors for 90%": (method, "sensors for 90% order 3", float(PAPER_EXAMPLE["n_target"]), "count",
                                   PAPER_EXAMPLE["n_early"])}
    mine = {"coverage at 20": 100 * ex.coverage_early[method],
            "sensors for 90%": float(n90 if n90 is not None else max_sensors + 1)}
    return percentile_table(summary, traces, max_sensors, mine, numbers)


def example_claim(ex: Example, method: str = "surrogate:dplus", percentiles=None) -> dict:
    """The claim row ``surrogate-example``: :func:`repro.analyses.claims.example_status` on the
    coverage at 20 sensors (10 points) and on the sensors for 90% (25%), combined
    (:func:`combined_status`)."""
    c20, n90 = 100 * ex.coverage_early[method], ex.needed(method)
    status = combined_status([example_status(c20, PAPER_EXAMPLE["coverage_early_pct"], "coverage"),
                              example_status(n90, PAPER_EXAMPLE["n_target"], "count")])
    others = "; ".join(f"{method_label(m)}: {100 * ex.coverage_early[m]:.0f}% at {ex.n_early[m]}, 90% at "
                       f"{ex.needed(m) if ex.needed(m) is not None else 'not reached'}" for m in ex.runs if m != method)
    reproduced = (f"{c20:.0f}% at {ex.n_early[method]}; 90% at {n90 if n90 is not None else 'not reached'} "
                  f"(same map: {others})")
    h = ex.heights
    extra = ""
    if percentiles is not None and len(percentiles):
        pp = [fmt(r["paper's percentile"], 0) + f" ({i})" for i, r in percentiles.iterrows()]
        pm = [fmt(r["this map's percentile"], 0) for _, r in percentiles.iterrows()]
        extra = f"; over the study's maps, the paper's values at percentiles {', '.join(pp)} (this map's: {', '.join(pm)})"
    return claim("surrogate-example", "Algorithm 1 using G_k^theta[D_+]. Left: 20 sensors placed, 57% order 3 "
                 "coverage. Right: 47 sensors placed, 90% order 3 coverage.", "57% at 20; 90% at 47", reproduced,
                 status, REPORT, f"one {h.shape[0]} x {h.shape[1]} map (not the paper's); rule: {EXAMPLE_RULE}{extra}",
                 maps=ex.maps or None)


def other_weights_table(heights, net, weights=OTHER_WEIGHTS, eps: float = 0.01, max_sensors: int = 200,
                        place_seed: int = 0) -> pd.DataFrame:
    """Greedy with other weights on ``heights``: the network (its V channels recombined with the
    weights) against exact Algorithm 1 with the same weights; one row per (weights, method):
    sensors for 90% order 3 and order-3 coverage (%) at 20 sensors (or at the end of a shorter run)."""
    rows = {}
    for w in weights:
        pr = Problem.build(heights, 3, weights=w)
        for m in ("surrogate:dplus", "lazy"):
            kw = {"eps": eps, "target": 0.9, "max_sensors": max_sensors, "seed": place_seed}
            if m != "lazy":
                kw["model"] = net
            r = place(pr, _method(m), **kw)
            c = np.asarray(r.coverage)
            name = "network, V channels recombined" if m != "lazy" else "exact G_k (Algorithm 1)"
            n90 = r.sensors_needed(0.9)
            rows[(str(tuple(w)), name)] = {"sensors for 90% order 3": n90 if n90 is not None else "not reached",
                                          "order-3 coverage at 20 sensors (%)":
                                              round(100 * float(c[min(20, len(c)) - 1, -1]), 1) if len(c) else 0.0}
    t = pd.DataFrame(rows).T
    t.index.names = ["weights", "gain"]
    return t


def weights_net_status(counts, ratio: float) -> str:
    """The verdict of ``surrogate-weights-net``: ``counts`` is a list of (network, exact) sensors
    for 90% per other weight (None: not reached). 'reproduced' when every network count is within
    25% of the exact one; contrary when one is more than twice the exact count or never reached
    (:func:`repro.analyses.claims.scale_verdict` at ``ratio`` of the paper's scale: 'not
    reproduced', or 'contrary at reduced scale' below half); 'differs' in between; 'inconclusive'
    when an exact run itself never reached 90% (nothing to compare with) or none ran."""
    counts = list(counts)
    if not counts or any(e is None for _, e in counts):
        return "inconclusive"
    if all(n is not None and abs(n - e) <= 0.25 * e for n, e in counts):
        return "reproduced"
    if any(n is None or n > 2 * e for n, e in counts):
        return scale_verdict(False, True, ratio)
    return "differs"


def weights_net_claim(table: pd.DataFrame, sc: "Scale", maps: str = "") -> dict:
    """The claim row ``surrogate-weights-net`` from :func:`other_weights_table`."""
    col = "sensors for 90% order 3"
    counts, words = [], []
    for w in dict.fromkeys(table.index.get_level_values("weights")):
        n = table.loc[(w, "network, V channels recombined"), col]
        e = table.loc[(w, "exact G_k (Algorithm 1)"), col]
        n, e = (None if v == "not reached" else int(v) for v in (n, e))
        counts.append((n, e))
        words.append(f"w = {w}: network {n if n is not None else 'not reached'}, exact {e if e is not None else 'not reached'}")
    ratio = min(sc.data_ratio, sc.param_ratio)
    return claim("surrogate-weights-net", "Storing these in addition to the gain function allows for different "
                 "weights w_1,...,w_3 without retraining the neural network.", "other weights without retraining",
                 "sensors for 90% order 3 on the example map, greedy by the D_+ network's V channels recombined vs "
                 "exact Algorithm 1 with the same weights: " + "; ".join(words),
                 weights_net_status(counts, ratio), REPORT,
                 f"one map; rule: within 25% of the exact count for every weight, contrary beyond twice it; scale: data "
                 f"{sc.data_ratio:.3f}, parameters {sc.param_ratio:.3f} of the paper's", maps=maps or None)


# ---------------------------------------------------------------------------------------------
# The stored labels serve other weights (surrogate-weights)
# ---------------------------------------------------------------------------------------------


def label_gain_errors(x, y, mask, heights, weights=CHECK_WEIGHTS, cells=None, where: str = "street") -> dict:
    """For one stored sample, the gain of each weight vector rebuilt from the stored V_i labels
    against the exact gain computed by :mod:`repro.engine.objective` from the definition.

    ``x``: (4, M, N) float32 stored input (heights, Psi_1..3); ``y``: (4, M, N) float32 labels
    (G_3 with the label weights, V_1..V_3; domain volume units); ``mask``: (M, N) uint8, the
    candidates not yet chosen; ``heights``: (M, N) float64, the map regenerated from its seed;
    ``cells``: (n, 2) cells to check (default every masked cell). The sensor set P is the
    candidate cells (``where``) outside the mask. For weights w and cell x, exact =
    f_k^w(P + x) - f_k^w(P) (:func:`repro.engine.objective.objective` of Psi rebuilt from the sensors'
    viewsheds), rebuilt = sum_i w_i V_i(x) of the stored labels (float64 sums), and bound =
    (N + 1) 2^-24 sum_i w_i |V_i(x)| + 2^-50 (the float32 rounding of the labels' row sums
    over N cells and of their storage, with float64 slack).

    Returns ``{"rebuilt", "exact", "bound"}`` (n, len(weights)) float64, ``"stored_g"`` (n,) the
    stored G_3 channel, ``"n_sensors"``, ``"psi_equal"`` (whether the rebuilt Psi equals the
    stored input bit for bit) and ``"heights_equal"`` (the stored height channel is the map's)."""
    h = np.asarray(heights, dtype=np.float64)
    x, y, mask = np.asarray(x), np.asarray(y), np.asarray(mask)
    k = y.shape[0] - 1
    cand = candidate_cells(h, where)
    sensors = cand[mask[cand[:, 0], cand[:, 1]] == 0]
    psi = cv.psi_of([viewshed(h, tuple(s)) for s in sensors], k, shape=h.shape)
    cells = np.argwhere(mask > 0) if cells is None else np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    W = np.asarray(weights, dtype=np.float64).reshape(-1, k)
    f0 = np.array([cv.objective(psi, w) for w in W])
    exact = np.empty((len(cells), len(W)))
    for i, (r, c) in enumerate(cells):
        p2 = cv.insert(psi.copy(), viewshed(h, (int(r), int(c))))
        exact[i] = [cv.objective(p2, w) - f0[j] for j, w in enumerate(W)]
    V = y[1:, cells[:, 0], cells[:, 1]].astype(np.float64).T  # (n, k)
    rebuilt = V @ W.T
    bound = (h.shape[1] + 1) * _U32 * (np.abs(V) @ np.abs(W).T) + 2.0 ** -50
    return {"rebuilt": rebuilt, "exact": exact, "bound": bound, "stored_g": y[0, cells[:, 0], cells[:, 1]].astype(
        np.float64), "n_sensors": int(len(sensors)), "psi_equal": bool(np.array_equal(psi, x[1:])),
            "heights_equal": bool(np.array_equal(x[0], h.astype(np.float32)))}


def weights_status(errors, bounds, consistent: bool = True, n_checked: int | None = None) -> str:
    """The verdict of ``surrogate-weights``: 'reproduced' when every ``|rebuilt - exact|``
    (``errors``) is within its ``bounds`` and the samples are what they claim to be
    (``consistent``: the map and the Psi rebuilt from the sensor set equal the stored input);
    'not reproduced' otherwise; 'inconclusive' when nothing was checked."""
    e, b = np.asarray(errors, dtype=float), np.asarray(bounds, dtype=float)
    if (n_checked is not None and n_checked == 0) or e.size == 0:
        return "inconclusive"
    return "reproduced" if consistent and bool(np.all(np.abs(e) <= b)) else "not reproduced"


@dataclass(repr=False)
class WeightsCheck:
    """The labels check: ``table``, one row per checked sample and weight vector (dataset, map
    seed, |P|, cells checked, of which with a positive gain, the largest |rebuilt - exact|, its
    ratio to the float32 bound, the largest exact gain); ``errors``, ``bounds``: every checked
    value; ``consistent``: every sample's map and Psi matched its stored input; ``weights``."""
    table: pd.DataFrame
    errors: np.ndarray
    bounds: np.ndarray
    consistent: bool
    weights: tuple
    n_samples: int
    maps: str = ""

    @property
    def status(self) -> str:
        return weights_status(self.errors, self.bounds, self.consistent, self.n_samples)

    @property
    def caption(self) -> str:
        return (f"{self.n_samples} stored samples, {self.errors.size} gains checked: the gain rebuilt from the "
                "stored V_1..V_3 with each weight vector against f_k^w(P + x) - f_k^w(P) computed exactly from the "
                "sample's map and sensor set; bound: (N + 1) 2^-24 sum_i w_i V_i (float32 row sums over N cells and "
                "float32 storage). Psi rebuilt from the sensor set equals the stored input: "
                + ("yes, on every sample" if self.consistent else "NO, on some sample"))


def check_label_weights(manifests: dict, weights=CHECK_WEIGHTS, n_samples: int = 2, n_cells: int = 64,
                        seed: int = 0, datasets=GREEDY_DATASETS, maps: str = "") -> WeightsCheck:
    """:func:`label_gain_errors` on ``n_samples`` stored samples of each of ``datasets`` (drawn
    uniformly over the dataset's samples with seed (``seed``, dataset index)), each at up to
    ``n_cells`` masked cells with a positive stored gain (all masked cells when none has one),
    drawn with the same generator. The map of each sample is regenerated from its chunk's map
    seed and the dataset's parameters (:func:`repro.maps.environments.study_map`)."""
    rows, errs, bnds, ok, total = [], [], [], True, 0
    for d_i, name in enumerate(datasets):
        man: Manifest = manifests[name]
        p = man.data["params"]
        refs = sample_refs(man)
        rng = np.random.default_rng([int(seed), d_i])
        for j in np.sort(rng.choice(len(refs), min(int(n_samples), len(refs)), replace=False)):
            ref = refs[int(j)]
            x = np.load(ref.x, mmap_mode="r")[ref.row]
            y = np.load(ref.y, mmap_mode="r")[ref.row]
            mask = np.load(ref.mask, mmap_mode="r")[ref.row]
            heights = study_map(ref.map_key[1], p["size"], p["crop_px"], p["source"]).heights
            on = np.argwhere(mask > 0)
            pos = on[y[0][on[:, 0], on[:, 1]] > 0]
            pool = pos if len(pos) else on
            cells = pool[np.sort(rng.choice(len(pool), min(int(n_cells), len(pool)), replace=False))]
            r = label_gain_errors(x, y, mask, heights, weights, cells, p.get("where", "street"))
            total += 1
            ok &= r["psi_equal"] and r["heights_equal"]
            e = np.abs(r["rebuilt"] - r["exact"])
            errs.append(e)
            bnds.append(r["bound"])
            for wi, w in enumerate(weights):
                rows.append({"dataset": dataset_label(name), "map seed": ref.map_key[1], "sensors in P": r["n_sensors"],
                             "weights": str(tuple(w)), "cells": len(cells),
                             "with positive gain": int((r["exact"][:, wi] > 0).sum()),
                             "max exact gain": float(r["exact"][:, wi].max()) if len(cells) else 0.0,
                             "max |rebuilt - exact|": float(e[:, wi].max()) if len(cells) else 0.0,
                             "max error / bound": float((e[:, wi] / r["bound"][:, wi]).max()) if len(cells) else 0.0})
    e = np.concatenate([v.ravel() for v in errs]) if errs else np.zeros(0)
    b = np.concatenate([v.ravel() for v in bnds]) if bnds else np.zeros(0)
    return WeightsCheck(pd.DataFrame(rows), e, b, bool(ok), tuple(tuple(w) for w in weights), total, maps)


def weights_claim(wc: WeightsCheck) -> dict:
    """The claim row ``surrogate-weights``."""
    ratio = float(np.max(wc.errors / wc.bounds)) if wc.errors.size else float("nan")
    others = ", ".join(str(w) for w in wc.weights if tuple(w) != tuple(LABEL_WEIGHTS))
    worst = float(np.max(wc.errors)) if wc.errors.size else 0.0
    reproduced = (f"{wc.errors.size} gains on {wc.n_samples} stored samples (weights {others} and the label weights "
                  f"{tuple(LABEL_WEIGHTS)}): largest |rebuilt - exact| {worst:.2g} "
                  f"(domain volume), {ratio:.3f} of the float32 bound; sample inputs match their maps and sensor sets: "
                  + ("yes" if wc.consistent else "no"))
    return claim("surrogate-weights", "Storing these in addition to the gain function allows for different weights "
                 "w_1,...,w_3 without retraining the neural network.", "other weights from the stored V_i",
                 reproduced, wc.status, REPORT, "the labels (data), not the networks' predictions, are checked; the "
                 "table of greedy with other weights shows how well the networks' V channels serve them",
                 maps=wc.maps or None)


# ---------------------------------------------------------------------------------------------
# The scale against the paper's (surrogate-scale)
# ---------------------------------------------------------------------------------------------


@dataclass(repr=False)
class Scale:
    """Our datasets, network and training against the paper's: ``table`` (rows: samples of each
    dataset, training samples the networks used, parameters, epochs; columns here, paper, ratio);
    ``data_ratio``: the smallest training-split size / the paper's dataset size over the three
    datasets (what ``surrogate-dplus`` is judged at), ``param_ratio``, ``epoch_ratio``."""
    table: pd.DataFrame
    data_ratio: float
    param_ratio: float
    epoch_ratio: float
    text: str


def scale(inputs: Inputs, surrogate: dict | None = None) -> Scale:
    """:class:`Scale` of ``inputs`` (``surrogate``: the profile's section, for its ``max_train``)."""
    man, nets = inputs.manifests, inputs.nets
    rows = {}
    for k in DATASETS:
        rows[f"{dataset_label(k)}: samples"] = (man[k].n_samples(), PAPER_SIZES[k])
        rows[f"{dataset_label(k)}: training split"] = (man[k].n_samples("train"), PAPER_SIZES[k])
        rows[f"{dataset_label(k)}: samples the network trained on"] = (nets[k].meta["setup"]["n_train"], PAPER_SIZES[k])
    n_par = int(nets["dplus"].meta["n_parameters"])
    epochs = int(nets["dplus"].meta["setup"]["epochs"])
    rows["network parameters"] = (n_par, PAPER_PARAMETERS)
    rows["epochs"] = (epochs, PAPER_EPOCHS)
    t = pd.DataFrame(rows, index=["here", "paper"]).T
    t["ratio"] = (t["here"] / t["paper"]).round(4)
    data_ratio = min(man[k].n_samples("train") / PAPER_SIZES[k] for k in DATASETS)
    max_train = (surrogate or {}).get("train", {}).get("max_train")
    text = (f"samples {' / '.join(f'{man[k].n_samples():,}' for k in DATASETS)} "
            f"({' / '.join(dataset_label(k) for k in DATASETS)}; paper "
            f"{' / '.join(f'{PAPER_SIZES[k]:,}' for k in DATASETS)}), training split at least {data_ratio:.3f} of "
            f"the paper's, networks trained on {' / '.join(str(nets[k].meta['setup']['n_train']) for k in DATASETS)}"
            + (f" (at most {max_train} by the profile)" if max_train else "")
            + f"; {n_par:,} parameters ({n_par / PAPER_PARAMETERS:.3f} of {PAPER_PARAMETERS:,}); {epochs} epochs "
            f"({epochs / PAPER_EPOCHS:.2f} of {PAPER_EPOCHS}, which the paper does not state: params/paper.yaml)")
    return Scale(t, float(data_ratio), n_par / PAPER_PARAMETERS, epochs / PAPER_EPOCHS, text)


def facts(inputs: Inputs, sc: Scale) -> dict:
    """What the network rows rest on, for the index's banner: the samples each network trained on
    against the paper's D_0, the data, parameter and epoch ratios, and the instruction set the
    networks' kernels were pinned to (from their model files)."""
    trained = max(int(inputs.nets[k].meta["setup"]["n_train"]) for k in DATASETS)
    env = inputs.nets["dplus"].meta.get("environment", {})
    pin = (env.get("cpu_isa") or {}).get("REPRO_CPU_ISA")
    return {"samples_trained": trained, "paper_samples": int(PAPER_SIZES["d0"]),
            "trained_ratio": trained / PAPER_SIZES["d0"], "data_ratio": sc.data_ratio,
            "parameters": int(inputs.nets["dplus"].meta["n_parameters"]), "param_ratio": sc.param_ratio,
            "epochs": int(inputs.nets["dplus"].meta["setup"]["epochs"]), "epoch_ratio": sc.epoch_ratio,
            "cpu_isa": f"{pin} (dispatched: {env.get('cpu_capability')})" if pin else None}


def scale_claim(sc: Scale, maps: str = "") -> dict:
    """The claim row ``surrogate-scale`` (status 'assumption': measured, not judged)."""
    return claim("surrogate-scale", "# Data Points ~25,202 / ~11,924 / ~24,697 (D_0 / D_eps / D_+); the TiraFL "
                 "architecture with the appendix's hyperparameters", "25,202 / 11,924 / 24,697 samples; 12,702,628 "
                 "parameters; epochs not stated (30 in params/paper.yaml)", sc.text, "assumption", REPORT,
                 f"ratios: data {sc.data_ratio:.3f}, parameters {sc.param_ratio:.3f}, epochs {sc.epoch_ratio:.2f}; "
                 "every network row is judged at this scale (below 0.5: a contrary result is 'contrary at reduced "
                 "scale', an undecided one 'inconclusive'; neither refutes)",
                 maps=maps or None)


# ---------------------------------------------------------------------------------------------
# Timing (timing)
# ---------------------------------------------------------------------------------------------


@dataclass(repr=False)
class Timing:
    """One exact G_k against one forward pass, on this machine. ``exact``:
    :func:`repro.learned.timing.exact_gain_times` (seconds); ``forward``: (device, network) ->
    :func:`repro.learned.timing.forward_times` (seconds per sample, fp32 and channels_last +
    bf16); ``size``: map cells a side; ``machine``: CPU, cores, threads, GPU in words; ``gpu``:
    the GPU's name or None; ``rounds``: the two speed-ups of each round of measurements (the
    exact paths and the paper's network timed one after the other, round after round, so that a
    change of the machine's load shows as rounds that disagree); ``exact`` and ``forward`` are
    the median round's."""
    exact: dict
    forward: dict
    size: int
    machine: str
    gpu: str | None
    maps: str = ""
    rounds: list = field(default_factory=list)  # (streamed / network, best exact / network) per round

    @property
    def table(self) -> pd.DataFrame:
        rows = {"exact G_3, streamed (viewsheds swept)": self.exact["exact_streamed_s"],
                "exact G_3, from the table": self.exact["exact_table_s"],
                "(building the table, once per map)": self.exact["table_build_s"]}
        for (d, name), v in self.forward.items():
            rows[f"forward, {name}, {d}, float32"] = v["fp32_s"]
            rows[f"forward, {name}, {d}, channels_last + bf16"] = v["cl_bf16_s"]
        t = pd.Series(rows).to_frame("seconds")
        t["paper"] = ""
        t.loc["exact G_3, streamed (viewsheds swept)", "paper"] = f"{PAPER_TIMING['exact_s']} s (C++, 24 cores, 128^2)"
        t.loc["forward, paper network, cpu, float32", "paper"] = f"{PAPER_TIMING['forward_s']} s (V100)"
        return t

    @property
    def network_s(self) -> float:
        """The paper network's best forward pass here (any device, any layout)."""
        return min(s for (d, name), v in self.forward.items() if name == "paper network" for s in v.values())

    @property
    def ratios(self) -> tuple[float, float]:
        """(streamed exact / network, best exact / network): the speed-ups."""
        best = min(self.exact["exact_streamed_s"], self.exact["exact_table_s"])
        return self.exact["exact_streamed_s"] / self.network_s, best / self.network_s


def measure_timing(heights, config, repeats: int = 3, maps: str = "", rounds: int = 3) -> Timing:
    """:class:`Timing` on ``heights`` (its side is the size): the exact G_3 of every street
    candidate (streamed and from the table), and forward passes of the paper's network and of
    ``config`` (the network trained here) on the CPU and, when torch sees one, the GPU; the exact
    paths and the paper's network ``rounds`` times, in turn (the median of ``repeats`` runs each)."""
    import platform

    import numba
    import torch

    from repro.learned import timing
    from repro.learned.model import PAPER

    size = int(np.shape(heights)[0])
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    measured = []
    for _ in range(max(1, int(rounds))):
        ex = timing.exact_gain_times(heights, repeats=repeats)
        fw = {(d, "paper network"): timing.forward_times(PAPER, size, d, repeats=repeats) for d in devices}
        measured.append(Timing(ex, fw, size, "", None, maps))
    ratios = [m.ratios for m in measured]
    mid = measured[int(np.argsort([r[1] for r in ratios])[len(ratios) // 2])]  # the median round (by r_best)
    fw = dict(mid.forward)
    fw.update({(d, "trained here"): timing.forward_times(config, size, d, repeats=repeats) for d in devices})
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    cpu = platform.processor() or platform.machine()
    machine = (f"{size}^2 map, {mid.exact['candidates']} street candidates; CPU: {cpu}, "
               f"{os.cpu_count()} cores, torch {torch.__version__} with {torch.get_num_threads()} threads, numba "
               f"threads {numba.get_num_threads()}; GPU: {gpu or 'none'}")
    return Timing(mid.exact, fw, size, machine, gpu, maps, [tuple(map(float, r)) for r in ratios])


#: The timing claim's bands, on the speed-up of the forward pass over the best exact path here
#: (``r_best``): at least half the paper's 18x is the claim; 2x or more a real but smaller one.
TIMING_REPRODUCED, TIMING_FASTER = 9.0, 2.0


def _timing_band(r_best: float) -> str:
    return "reproduced" if r_best >= TIMING_REPRODUCED else "differs" if r_best >= TIMING_FASTER else "not reproduced"


def timing_status(r_stream: float, r_best: float, rounds=None) -> str:
    """The verdict of ``timing``, judged against the claim it quotes (the network's forward pass
    18x faster than the exact G_k): 'reproduced' when the speed-up over the best exact path here
    (``r_best`` = best exact / network) is at least half of that, 9x; 'differs' when it is at
    least 2x but less; 'not reproduced' below 2x (about as fast, or slower: not the paper's
    speed-up). ``r_stream`` (over the streamed brute force) is reported, not judged. With
    ``rounds`` (each round's (r_stream, r_best)), the median round's band, unless the rounds reach
    both 'reproduced' and 'not reproduced': then the load of the machine decided, 'inconclusive'."""
    if rounds:
        bands = {_timing_band(b) for _, b in rounds}
        if {"reproduced", "not reproduced"} <= bands:
            return "inconclusive"
        return _timing_band(float(np.median([b for _, b in rounds])))
    return _timing_band(r_best)


def timing_claim(t: Timing) -> dict:
    """The claim row ``timing`` (flagged ``varies``: timings change from run to run)."""
    r_stream, r_best = t.ratios
    cpu = min(t.forward[("cpu", "paper network")].values())
    gpu = t.forward.get(("cuda", "paper network"))
    paper_ratio = PAPER_TIMING["exact_s"] / PAPER_TIMING["forward_s"]
    reproduced = (f"exact G_3 {t.exact['exact_streamed_s']:.3g} s streamed, {t.exact['exact_table_s']:.3g} s from the "
                  f"table; the paper's network {cpu:.3g} s on this CPU"
                  + (f", {min(gpu.values()):.4f} s on {t.gpu}" if gpu else " (no GPU here)")
                  + f"; speed-up {r_stream:.2g}x over the streamed G_k, {r_best:.2g}x over the best exact path "
                  f"(paper: {paper_ratio:.0f}x)")
    note = f"{t.size}^2, {os.cpu_count()} CPU cores"
    if t.rounds:
        note += (f"; {len(t.rounds)} rounds, speed-up over the best exact path "
                 + ", ".join(f"{b:.2g}x" for _, b in t.rounds)
                 + ("" if timing_status(0, 0, t.rounds) != "inconclusive" else
                    ": the rounds reach both sides of the bands (the machine's load varied), so the verdict is "
                    "inconclusive"))
    return claim("timing", "a brute force computation of G_k by optimized C++ code took (representatively) 1.44 s "
                 "... the feedforward evaluation of the network took 0.08 s on a Nvidia V100 GPU.",
                 f"1.44 s; 0.08 s ({paper_ratio:.0f}x)", reproduced, timing_status(r_stream, r_best, t.rounds), REPORT,
                 note, varies=True, maps=t.maps or None)


def claims(comp: Comparison, val: Validation, ex: Example, sc: Scale, wc: WeightsCheck, t: Timing,
           alpha: float, other_weights: pd.DataFrame, percentiles=None) -> list[dict]:
    """The report's claim rows, in the registry's order (``other_weights``: :func:`other_weights_table`
    on the example map, for ``surrogate-weights-net``; ``percentiles``: :func:`example_percentiles`)."""
    return [dplus_claim(comp, val, sc, alpha), example_claim(ex, percentiles=percentiles), scale_claim(sc, wc.maps),
            weights_claim(wc), weights_net_claim(other_weights, sc, ex.maps), timing_claim(t)]
