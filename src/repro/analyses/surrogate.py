"""The surrogate report: the learned gain functions of the paper's Section 4.3 and its Figure 6.

Everything ``notebooks/surrogate.ipynb`` shows is computed and drawn here; the notebook passes its
parameters and displays what these functions return.

- :func:`load` gathers the inputs: the datasets D_0, D_eps, D_+ and their trained networks (built
  at toy scale in place when the workflow gives none), greedy with each network on the study's
  maps (read from the study's tables, or run here), the example map and the timing map, and a
  line saying where every map came from (:attr:`Inputs.maps`).
- :func:`dataset_table`, :func:`network_table`, :func:`history_table`, :func:`validation` and
  :func:`history_figure` describe the data and the networks.
- :func:`hit_rates` (:func:`network_valid`): the check before every verdict that rests on a
  network, its held-out hit rate (argmax inside Algorithm 1's choice set) against a random pick's;
  a network that does not clearly beat chance makes its rows 'inconclusive', with the reason.
- :func:`compare` and :func:`box_figure`: the sensors each method needs on the study's maps, and
  the paired tests behind the claim ``surrogate-dplus`` (:func:`dplus_tests`, :func:`dplus_status`,
  :func:`dplus_claim`).
- :func:`run_example` and :func:`example_figure`: the paper's Figure 6, Algorithm 1 with the D_+
  network beside Algorithm 1 with the exact G_k and Algorithm 2 on one map (``surrogate-example``,
  :func:`example_claim`); :func:`other_weights_table`: greedy with the networks' V channels
  recombined for other weights.
- :func:`check_label_weights`: the stored V_i labels rebuilt into the gain of other weights,
  against the exact gain with those weights (``surrogate-weights``, :func:`weights_claim`).
- :func:`scale`: the datasets, the network and the training against the paper's sizes
  (``surrogate-scale``, :func:`scale_claim`).
- :func:`measure_timing`: the exact G_k by four paths (brute force, streamed, table read, table
  with its build) against forward passes of the paper-size and the trained network, as a matrix;
  the verdict on the pair the plan names, brute force against the paper-size network (``timing``,
  :func:`timing_status`, :func:`timing_claim`).

Each claim's rule (``*_status``, :func:`example_rule`, :func:`scale_status`) is a pure function
of numbers, named by the claim's :class:`repro.analyses.plan.Plan` in :mod:`repro.analyses`.

Units: map rows and columns are cells; heights, gains and volumes are domain units (the map's
side is 1, the domain's top 1; a volume of 1 is the whole domain); coverages are fractions of the
free volume V_free unless a name ends in ``_pct``; times are seconds.
"""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from repro.analyses.claims import seed_ranges  # noqa: F401 - re-exported
from repro.analyses.plots import new_figure as _figure
from repro.engine import objective as cv
from repro.analyses import method_label
from repro.analyses.claims import EXAMPLE_RULE, HALF_SCALE, claim, example_status, fmt, scale_verdict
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
from repro.analyses import inference as inf
from repro.analyses.reporting import machine_words

__all__ = ["REPORT", "DATASETS", "GREEDY_DATASETS", "COMPARED", "PAIRS", "PAPER_PARAMETERS", "PAPER_EPOCHS",
           "PAPER_EXAMPLE", "PAPER_TIMING", "OTHER_WEIGHTS", "CHECK_WEIGHTS", "SLICE_HEIGHT",
           "dataset_label", "seed_ranges", "Inputs", "load", "example_map", "dataset_table", "plus_text",
           "network_table", "network_text", "history_table", "history_summary", "history_figure", "Validation",
           "validation", "Comparison", "compare", "pairs_table", "box_figure", "dplus_status", "dplus_claim",
           "EXAMPLE_METHODS", "Example", "run_example", "example_table", "example_figure", "combined_status",
           "example_claim", "other_weights_table", "label_gain_errors", "WeightsCheck", "check_label_weights",
           "weights_status", "weights_claim", "weights_net_status", "weights_net_claim", "example_percentiles", "facts", "Scale", "scale", "scale_claim", "Timing", "measure_timing",
           "timing_status", "timing_claim", "claims", "val_eps", "RANDOM_ROW", "VALIDITY_CONF", "network_valid",
           "hit_rates", "hit_rate_table", "invalid_reason", "dplus_tests", "example_rule", "brute_force_gains",
           "EXACT_PATHS", "exact_setup", "exact_times", "hardware_words", "TIMING_FASTER", "networks_from",
           "scale_status"]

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
    eps: float = 0.01

    @property
    def caption(self) -> str:
        return (f"{self.n_samples} validation samples on {self.n_maps} maps, the same for every network (none "
                "trained on them)")


def val_eps(surrogate: dict | None = None) -> float:
    """The eps of the validation's choice set: the profile's ``surrogate.train.val_eps`` (the
    networks were scored with it while training), 0.01 without a profile."""
    return float(((surrogate or {}).get("train") or {}).get("val_eps", 0.01))


def validation(inputs: Inputs, eps: float = 0.01) -> Validation:
    """:class:`Validation` on the validation maps of D_0 and D_eps together (D_+'s are among them)."""
    from repro.learned.train import GainSamples, evaluate

    common = GainSamples(analysis.common_validation_refs(inputs.manifests), inputs.nets["dplus"].levels)
    t = pd.DataFrame({dataset_label(k): evaluate(net.model, common, net.scales, net.device, eps=eps,
                                                 norm=net.meta["norm"]) for k, net in inputs.nets.items()}).T
    rnd = analysis.random_pick_metrics(common, eps=eps)
    t.loc[RANDOM_ROW, list(rnd)] = list(rnd.values())
    return Validation(t, len(common), len({r.map_key for r in common.refs}), float(eps))


# ---------------------------------------------------------------------------------------------
# The check before every verdict through a network: does it beat a random pick?
# ---------------------------------------------------------------------------------------------

#: The validation table's row of a uniformly random pick (its expected choice metrics).
RANDOM_ROW = "random pick (expected)"
#: The one-sided confidence of the hit rate's lower bound (Clopper-Pearson).
VALIDITY_CONF = 0.95


def network_valid(hits: int, n: int, chance: float, chance_factor: float, conf: float = VALIDITY_CONF) -> bool:
    """The plan's check before a verdict that rests on a network: its held-out hit rate (``hits``
    of ``n`` validation samples with the argmax inside Algorithm 1's (1 - eps) choice set) has a
    one-sided ``conf`` Clopper-Pearson lower bound above ``chance_factor`` times a random pick's
    rate ``chance``. No sample scored, or no known chance rate: not valid."""
    if n <= 0 or not np.isfinite(chance):
        return False
    return bool(inf.lower_bound(int(hits), int(n), conf) > float(chance_factor) * float(chance))


def hit_rates(val: Validation, chance_factor: float, conf: float = VALIDITY_CONF) -> dict:
    """Each network's held-out hit rate against chance (:func:`network_valid`), from
    :func:`validation`'s table: dataset name (:data:`DATASETS`) -> ``{"rate", "lower" (one-sided
    ``conf`` Clopper-Pearson bound), "chance" (a random pick's expected rate on the same samples),
    "valid", "hits", "n", "eps"}``. Networks missing from the table are left out."""
    t = val.table
    chance = float(t.loc[RANDOM_ROW, "argmax_in_set_G"]) if RANDOM_ROW in t.index else float("nan")
    out = {}
    for k in DATASETS:
        lab = dataset_label(k)
        if lab not in t.index:
            continue
        n = int(t.loc[lab, "n_scored"]) if "n_scored" in t and np.isfinite(t.loc[lab, "n_scored"]) else 0
        rate = float(t.loc[lab, "argmax_in_set_G"])
        hits = int(round(rate * n)) if n else 0
        out[k] = {"rate": rate, "lower": inf.lower_bound(hits, n, conf) if n else 0.0, "chance": chance,
                  "valid": network_valid(hits, n, chance, chance_factor, conf), "hits": hits, "n": n,
                  "eps": val.eps, "factor": float(chance_factor)}
    return out


def hit_rate_table(hits: dict, chance_factor: float) -> pd.DataFrame:
    """:func:`hit_rates` as a table, one row per network: rate, its lower bound, the bar
    (``chance_factor`` x chance) and whether the network is valid for a verdict."""
    rows = {dataset_label(k): {"hits": h["hits"], "samples": h["n"], "hit rate": h["rate"],
                               f"{100 * VALIDITY_CONF:.0f}% lower bound": h["lower"], "random pick": h["chance"],
                               f"bar ({chance_factor:g} x random)": chance_factor * h["chance"],
                               "valid for a verdict": h["valid"]} for k, h in hits.items()}
    return pd.DataFrame(rows).T


def invalid_reason(hits: dict | None, names) -> str:
    """Why the networks ``names`` (dataset names) rest on cannot carry a verdict, in words: '' when
    every one is valid for a verdict, or when ``hits`` (:func:`hit_rates`) is None (nothing checked)."""
    if hits is None:
        return ""
    parts = []
    for k in names:
        h = hits.get(k)
        if h is None:
            parts.append(f"{dataset_label(k)}: not scored on the validation samples")
        elif not h["valid"]:
            parts.append(f"{dataset_label(k)}'s argmax falls in Algorithm 1's (1 - {h['eps']:g}) choice set on "
                         f"{h['hits']} of {h['n']} validation samples ({h['rate']:.3f}; {100 * VALIDITY_CONF:.0f}% "
                         f"lower bound {h['lower']:.4f}), not above {h['factor']:g} x a random pick's "
                         f"{h['chance']:.4f}")
    if not parts:
        return ""
    return ("inconclusive: the network" + ("s" if len(parts) > 1 else "") + " it rests on did not learn to choose ("
            + "; ".join(parts) + ")")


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


def dplus_status(p_for: float, p_against: float, untied: int, alpha: float, min_untied: int, ratio: float,
                 dplus_valid: bool = True, d0_valid: bool = True) -> str:
    """The rule of ``surrogate-dplus`` (:func:`repro.analyses.inference.verdict_directional`):
    'inconclusive' when the D_+ or the D_0 network is no better than a random pick
    (``dplus_valid``, ``d0_valid``: :func:`network_valid`) or fewer than ``min_untied`` maps are
    untied; 'reproduced' (at reduced scale below half the paper's ``ratio``) when the one-sided
    signed-rank test of "D_+'s network needs fewer sensors for 90%" rejects (``p_for`` <
    ``alpha``); contrary ('not reproduced', or 'contrary at reduced scale') when the test the other
    way rejects (``p_against``); neither: 'inconclusive' (low power is not evidence against it)."""
    return inf.verdict_directional(p_for, p_against, untied, alpha, min_untied, ratio,
                                   valid=bool(dplus_valid and d0_valid))


def dplus_tests(comp: Comparison, column: str = "n90") -> dict:
    """The one-sided paired signed-rank tests of ``surrogate-dplus`` on the per-map counts
    (``column``; not reached = :attr:`Comparison.censor`): d = D_+ - D_0 per map; ``p_for``: H1
    location < 0 (D_+ needs fewer), ``p_against``: H1 location > 0; ``untied`` maps, maps where
    each needs fewer, the Hodges-Lehmann location of d."""
    d = comp.counts[column]["surrogate:dplus"] - comp.counts[column]["surrogate:d0"]
    lo, hi = inf.signed_rank(d, "less"), inf.signed_rank(d, "greater")
    return {"p_for": lo["p"], "p_against": hi["p"], "untied": lo["untied"], "dplus_fewer": lo["negative"],
            "d0_fewer": lo["positive"], "location": inf.hodges_lehmann(d), "maps": int(d.size)}


def dplus_claim(comp: Comparison, sc: "Scale", plan: dict, hits: dict | None = None) -> dict:
    """The claim row ``surrogate-dplus``: :func:`dplus_status` on :func:`dplus_tests` at 90%,
    with the networks' validity (``hits``: :func:`hit_rates`; None: not checked) and the scale
    (the smaller of the data and parameter ratios)."""
    t90, t70 = dplus_tests(comp, "n90"), dplus_tests(comp, "n70")
    ratio = min(sc.data_ratio, sc.param_ratio)
    ok = {k: (hits or {}).get(k, {}).get("valid", hits is None) for k in ("dplus", "d0")}
    alpha, min_untied = float(plan["alpha"]), int(plan["min_untied"])
    status = dplus_status(t90["p_for"], t90["p_against"], t90["untied"], alpha, min_untied, ratio,
                          ok["dplus"], ok["d0"])
    p, z = dataset_label("dplus"), dataset_label("d0")
    reproduced = (f"sensors for 90%: median {comp.median('surrogate:dplus'):g} ({p}) vs "
                  f"{comp.median('surrogate:d0'):g} ({z}); {p} fewer on {t90['dplus_fewer']} maps, more on "
                  f"{t90['d0_fewer']}; one-sided Wilcoxon signed-rank tests on {t90['untied']} untied of "
                  f"{t90['maps']} paired maps (not reached = {comp.censor}), alpha = {alpha:g}: p = {t90['p_for']:.2g} "
                  f"for fewer, {t90['p_against']:.2g} for more (70%: {t70['p_for']:.2g}, {t70['p_against']:.2g})")
    if hits:
        reproduced += "; validation hit rate " + ", ".join(
            f"{dataset_label(k)} {hits[k]['rate']:.3f} (lower bound {hits[k]['lower']:.4f})" for k in ("dplus", "d0")
            if k in hits) + f" against a random pick's {next(iter(hits.values()))['chance']:.4f}"
    mde = inf.mde_signed_rank(t90["untied"], alpha, sided="one")
    note = (f"{comp.n_maps} maps; the smallest shift the test sees (80% power): "
            + (f"{mde:.2g} standard deviations of the per-map differences" if np.isfinite(mde) else
               "none (too few untied maps)") + f"; scale: {sc.text}")
    why = invalid_reason(hits, ("dplus", "d0"))
    if why:
        note = f"{why}; {note}"
    elif t90["untied"] < min_untied:
        note = (f"inconclusive: {t90['untied']} untied maps, fewer than the {min_untied} a test needs to reach alpha; "
                f"{note}")
    else:
        if t90["p_against"] < alpha:
            note += f"; {z} was significantly better"
        if ratio < HALF_SCALE:
            note += (f"; at {sc.data_ratio:.2g} of the paper's training data and {sc.param_ratio:.2g} of its "
                     "parameters this scale cannot refute the claim, and the paper's scale may still differ")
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


def example_rule(coverage_early_pct: float, n_target: int | None, ratio: float = 1.0, valid: bool = True) -> str:
    """The rule of ``surrogate-example`` (the examples' one rule, :data:`EXAMPLE_RULE`, through a
    network): 'inconclusive' when the D_+ network is no better than a random pick (``valid``);
    both numbers within the rule (``coverage_early_pct`` within 10 points of 57%, ``n_target``
    sensors for 90% within 25% of 47): 'reproduced', or 'reproduced at reduced scale' below half
    the paper's scale (``ratio``); 90% never reached (``n_target`` None): 'not reproduced', or
    'contrary at reduced scale'; otherwise 'differs'."""
    if not valid:
        return "inconclusive"
    st = combined_status([example_status(coverage_early_pct, PAPER_EXAMPLE["coverage_early_pct"], "coverage"),
                          example_status(n_target, PAPER_EXAMPLE["n_target"], "count")])
    if st == "differs":
        return st
    return scale_verdict(st == "reproduced", st == "not reproduced", ratio)


def example_claim(ex: Example, method: str = "surrogate:dplus", percentiles=None, sc: "Scale | None" = None,
                  hits: dict | None = None) -> dict:
    """The claim row ``surrogate-example``: :func:`example_rule` on the coverage at 20 sensors
    and the sensors for 90% of ``method`` on the example map, at the scale ``sc`` (None: the
    paper's) and with the D_+ network's validity (``hits``: :func:`hit_rates`; None: not checked)."""
    c20, n90 = 100 * ex.coverage_early[method], ex.needed(method)
    ratio = min(sc.data_ratio, sc.param_ratio) if sc is not None else 1.0
    valid = (hits or {}).get("dplus", {}).get("valid", hits is None)
    status = example_rule(c20, n90, ratio, valid)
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
    note = f"one {h.shape[0]} x {h.shape[1]} map (not the paper's); rule: {EXAMPLE_RULE}{extra}"
    if sc is not None:
        note += f"; scale: data {sc.data_ratio:.3f}, parameters {sc.param_ratio:.3f} of the paper's"
    why = invalid_reason(hits, ("dplus",))
    if why:
        note = f"{why}; {note}"
    return claim("surrogate-example", "Algorithm 1 using G_k^theta[D_+]. Left: 20 sensors placed, 57% order 3 "
                 "coverage. Right: 47 sensors placed, 90% order 3 coverage.", "57% at 20; 90% at 47", reproduced,
                 status, REPORT, note, maps=ex.maps or None)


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


def weights_net_status(counts, ratio: float, valid: bool = True) -> str:
    """The rule of ``surrogate-weights-net``: ``counts`` is a list of (network, exact) sensors
    for 90% per other weight (None: not reached). 'inconclusive' when the D_+ network is no better
    than a random pick (``valid``), when an exact run itself never reached 90% (nothing to compare
    with) or when none ran; every network count within 25% of the exact one: 'reproduced', or
    'reproduced at reduced scale' below half the paper's scale (``ratio``); one more than twice the
    exact count or never reached: 'not reproduced', or 'contrary at reduced scale' below half
    (:func:`repro.analyses.claims.scale_verdict`); 'differs' in between."""
    counts = [tuple(c) for c in counts]
    if not valid or not counts or any(e is None for _, e in counts):
        return "inconclusive"
    if all(n is not None and abs(n - e) <= 0.25 * e for n, e in counts):
        return scale_verdict(True, False, ratio)
    if any(n is None or n > 2 * e for n, e in counts):
        return scale_verdict(False, True, ratio)
    return "differs"


def weights_net_claim(table: pd.DataFrame, sc: "Scale", maps: str = "", hits: dict | None = None) -> dict:
    """The claim row ``surrogate-weights-net`` from :func:`other_weights_table` (``hits``:
    :func:`hit_rates`, for the D_+ network's validity; None: not checked)."""
    col = "sensors for 90% order 3"
    counts, words = [], []
    for w in dict.fromkeys(table.index.get_level_values("weights")):
        n = table.loc[(w, "network, V channels recombined"), col]
        e = table.loc[(w, "exact G_k (Algorithm 1)"), col]
        n, e = (None if v == "not reached" else int(v) for v in (n, e))
        counts.append((n, e))
        words.append(f"w = {w}: network {n if n is not None else 'not reached'}, exact {e if e is not None else 'not reached'}")
    ratio = min(sc.data_ratio, sc.param_ratio)
    valid = (hits or {}).get("dplus", {}).get("valid", hits is None)
    note = (f"one map; rule: within 25% of the exact count for every weight, contrary beyond twice it; scale: data "
            f"{sc.data_ratio:.3f}, parameters {sc.param_ratio:.3f} of the paper's")
    why = invalid_reason(hits, ("dplus",))
    if why:
        note = f"{why}; {note}"
    return claim("surrogate-weights-net", "Storing these in addition to the gain function allows for different "
                 "weights w_1,...,w_3 without retraining the neural network.", "other weights without retraining",
                 "sensors for 90% order 3 on the example map, greedy by the D_+ network's V channels recombined vs "
                 "exact Algorithm 1 with the same weights: " + "; ".join(words),
                 weights_net_status(counts, ratio, valid), REPORT, note, maps=maps or None)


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


def epochs_trained(meta: dict) -> int:
    """The epochs a network's saved weights come from: its early stopping's best epoch when it
    trained with early stopping (``surrogate_full``: ``setup["epochs"]`` is then the maximum), else
    the epochs of its setup."""
    es = meta.get("early_stopping")
    if isinstance(es, dict) and es.get("best_epoch") is not None:
        return int(es["best_epoch"])
    return int(meta["setup"]["epochs"])


def scale(inputs: Inputs, surrogate: dict | None = None) -> Scale:
    """:class:`Scale` of ``inputs`` (``surrogate``: the profile's section, for its ``max_train``)."""
    man, nets = inputs.manifests, inputs.nets
    rows = {}
    for k in DATASETS:
        rows[f"{dataset_label(k)}: samples"] = (man[k].n_samples(), PAPER_SIZES[k])
        rows[f"{dataset_label(k)}: training split"] = (man[k].n_samples("train"), PAPER_SIZES[k])
        rows[f"{dataset_label(k)}: samples the network trained on"] = (nets[k].meta["setup"]["n_train"], PAPER_SIZES[k])
    n_par = int(nets["dplus"].meta["n_parameters"])
    epochs = epochs_trained(nets["dplus"].meta)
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


def networks_from(model_paths: dict | None, built_here: bool = False) -> str:
    """Which networks the report read: 'built here' (toy networks built in place), 'full' when a
    model path lies in a folder named ``full`` or ``*_full`` / ``full_*`` (the heavy training
    target's), else 'default' (the default workflow's)."""
    if built_here:
        return "built here"
    from pathlib import Path

    for v in (model_paths or {}).values():
        if any(part == "full" or part.endswith("_full") or part.startswith("full_") or part.endswith("-full")
               for part in Path(str(v)).parts[:-1]):
            return "full"
    return "default"


def facts(inputs: Inputs, sc: Scale, hits: dict | None = None, timing: "Timing | None" = None) -> dict:
    """What the network rows rest on, for the index's banner: the samples each network trained on
    (``samples_per_network``; ``samples_trained`` the most of them) against the paper's D_0, the
    data, parameter and epoch ratios, the instruction set the networks' kernels were pinned to
    (from their model files), which networks were read (``networks_from``: :func:`networks_from`),
    with ``hits`` (:func:`hit_rates`) each network's held-out hit rate against chance
    (``hit_rate``: name -> rate, lower bound, chance, valid) and with ``timing`` the hardware it
    ran on (``timing_hardware``)."""
    per = {k: int(inputs.nets[k].meta["setup"]["n_train"]) for k in DATASETS}
    trained = max(per.values())
    env = inputs.nets["dplus"].meta.get("environment", {})
    pin = (env.get("cpu_isa") or {}).get("REPRO_CPU_ISA")
    out = {"samples_trained": trained, "paper_samples": int(PAPER_SIZES["d0"]),
           "trained_ratio": trained / PAPER_SIZES["d0"], "data_ratio": sc.data_ratio,
           "parameters": int(inputs.nets["dplus"].meta["n_parameters"]), "param_ratio": sc.param_ratio,
           "epochs": epochs_trained(inputs.nets["dplus"].meta), "epoch_ratio": sc.epoch_ratio,
           "cpu_isa": f"{pin} (dispatched: {env.get('cpu_capability')})" if pin else None,
           "samples_per_network": per,
           "networks_from": networks_from(inputs.model_paths, inputs.built_here)}
    if hits is not None:
        out["hit_rate"] = {k: {"rate": float(h["rate"]), "lower": float(h["lower"]), "chance": float(h["chance"]),
                               "valid": bool(h["valid"])} for k, h in hits.items()}
    if timing is not None:
        out["timing_hardware"] = timing.hardware or timing.machine
    return out


def scale_status() -> str:
    """The rule of ``surrogate-scale``: an assumption, measured and not judged."""
    return "assumption"


def scale_claim(sc: Scale, maps: str = "") -> dict:
    """The claim row ``surrogate-scale`` (status 'assumption': measured, not judged)."""
    return claim("surrogate-scale", "# Data Points ~25,202 / ~11,924 / ~24,697 (D_0 / D_eps / D_+); the TiraFL "
                 "architecture with the appendix's hyperparameters", "25,202 / 11,924 / 24,697 samples; 12,702,628 "
                 "parameters; epochs not stated (30 in params/paper.yaml)", sc.text, scale_status(), REPORT,
                 f"ratios: data {sc.data_ratio:.3f}, parameters {sc.param_ratio:.3f}, epochs {sc.epoch_ratio:.2f}; "
                 "every network row is judged at this scale (below 0.5: a favourable result is 'reproduced at "
                 "reduced scale', a contrary one 'contrary at reduced scale', an undecided one 'inconclusive')",
                 maps=maps or None)


# ---------------------------------------------------------------------------------------------
# Timing (timing)
# ---------------------------------------------------------------------------------------------


def brute_force_gains(heights, candidates, psi: np.ndarray, weights, top: float = 1.0,
                      sensor_height: float = 0.0) -> np.ndarray:
    """G_k of every candidate by the definition, with nothing stored: for each candidate x a fresh
    sweep of its viewshed g (:func:`repro.engine.viewsheds.viewshed`) and f_k(P + x) - f_k(P) over
    the whole map, with Psi of P + x the k smallest of Psi's values and min(g, top) per cell
    (what :func:`repro.engine.objective.insert` does), in float64 arrays, one candidate after the
    other on one core. ``candidates``: (n, 2) cells; ``psi``: (k, M, N) float32 of the sensor set
    P. Returns (n,) float64 gains (domain volume)."""
    h = np.asarray(heights, dtype=np.float64)
    p64 = np.asarray(psi, dtype=np.float64)
    below = np.concatenate([np.full((1,) + p64.shape[1:], -np.inf), p64[:-1]])  # Psi_{l-1}, Psi_0 = -inf
    w = cv.check_weights(weights, p64.shape[0])
    top32 = np.float32(top)
    area = cv.cell_area(h.shape)
    out = np.empty(len(candidates))
    for i, (r, c) in enumerate(np.asarray(candidates, dtype=np.int64).reshape(-1, 2)):
        e = np.minimum(viewshed(h, (int(r), int(c)), sensor_height).astype(np.float32), top32).astype(np.float64)
        new = np.minimum(p64, np.maximum(below, e))  # Psi_l of P + x: e inserted into the k smallest
        out[i] = area * float(w @ (p64 - new).reshape(len(w), -1).sum(axis=1))
    return out


#: The exact paths to G_k the timing measures, in the matrix's order (keys of :func:`exact_times`).
EXACT_PATHS = {"brute_s": "brute force (a fresh sweep per candidate, no table)",
               "streamed_s": "streamed kernel (fresh sweeps, parallel, no table)",
               "table_s": "from the table (read only)",
               "table_total_s": "from the table, including its build"}


def exact_setup(heights, k: int = 3, n_sensors: int = 10, seed: int = 0):
    """The timing's problem: street candidates of ``heights`` with the table of viewsheds built
    (its build timed), and ``n_sensors`` random street sensors (generator ``seed``) placed.
    Returns (problem, psi (k, M, N) float32)."""
    pr = Problem.build(np.asarray(heights, dtype=np.float64), k, table=True)
    rng = np.random.default_rng(seed)
    st = pr.state()
    for i in rng.choice(len(pr.candidates), min(n_sensors, len(pr.candidates)), replace=False):
        st.add(int(i))
    return pr, np.array(st.psi)


def exact_times(pr: Problem, psi: np.ndarray, repeats: int = 3, brute_repeats: int = 1) -> dict:
    """Seconds for one full G_k (every candidate of ``pr`` against ``psi``) by each exact path of
    :data:`EXACT_PATHS`: the brute force (:func:`brute_force_gains`, median of ``brute_repeats``
    after a warm-up on two candidates), the streamed kernel and the table read (medians of
    ``repeats`` after one warm-up), and the table read plus the table's build (timed once, when
    ``pr`` was built). Also ``candidates`` and ``table_build_s``."""
    from repro.learned.timing import median_time

    idx = np.arange(len(pr.candidates))
    cand = np.asarray(pr.candidates)
    brute_force_gains(pr.heights, cand[:2], psi, pr.weights, pr.top, pr.sensor_height)  # compile, once
    brute = median_time(lambda: brute_force_gains(pr.heights, cand, psi, pr.weights, pr.top, pr.sensor_height),
                        max(1, int(brute_repeats)), warmup=0)
    table = median_time(lambda: cv.gains_from_table(pr.table, psi, pr.top), repeats)
    streamed = median_time(lambda: cv.gains_streamed(pr.heights, pr.candidates, psi, pr.top, idx=idx), repeats)
    build = float(pr.timings["viewsheds_s"])
    return {"candidates": int(len(cand)), "brute_s": brute, "streamed_s": streamed, "table_s": table,
            "table_build_s": build, "table_total_s": table + build}


def hardware_words(gpu: str | None = None) -> str:
    """The machine the timing ran on, in words: :func:`repro.analyses.reporting.machine_words`
    (CPU model, cores, OS) and the GPU's name, or 'no GPU' when torch sees none."""
    return f"{machine_words()}; " + (f"GPU {gpu}" if gpu else "no GPU")


@dataclass(repr=False)
class Timing:
    """The exact paths to G_k against forward passes, on this machine. ``exact``:
    :func:`exact_times` of the median round (seconds); ``forward``: (device, network) ->
    :func:`repro.learned.timing.forward_times` (seconds per sample, fp32 and channels_last +
    bf16), network 'paper network' (the paper's size, untrained: the time does not depend on the
    weights) or 'trained here'; ``size``: map cells a side; ``machine``: the setup in words;
    ``hardware``: :func:`hardware_words`; ``gpu``: the GPU's name or None; ``rounds``: each round's
    speed-up of the pair the plan names (brute force / the paper network's best forward pass),
    the exact paths and the paper's network timed one after the other, round after round, so that
    a change of the machine's load shows as rounds that disagree; ``round_times``: each round's
    exact seconds and the paper network's best seconds."""
    exact: dict
    forward: dict
    size: int
    machine: str
    gpu: str | None
    maps: str = ""
    rounds: list = field(default_factory=list)
    hardware: str = ""
    round_times: list = field(default_factory=list)

    def network_s(self, name: str = "paper network") -> float:
        """The best forward pass of ``name`` here (any device, any layout); NaN when not timed."""
        v = [s for (d, n), layouts in self.forward.items() if n == name for s in layouts.values()]
        return min(v) if v else float("nan")

    @property
    def table(self) -> pd.DataFrame:
        """Seconds of each exact path and of each forward pass, with the paper's two figures."""
        rows = {f"exact G_3, {w}": self.exact[k] for k, w in EXACT_PATHS.items() if k in self.exact}
        if "table_build_s" in self.exact:
            rows["(building the table, once per map)"] = self.exact["table_build_s"]
        for (d, name), v in self.forward.items():
            rows[f"forward, {name}, {d}, float32"] = v["fp32_s"]
            rows[f"forward, {name}, {d}, channels_last + bf16"] = v["cl_bf16_s"]
        t = pd.Series(rows).to_frame("seconds")
        t["paper"] = ""
        brute = f"exact G_3, {EXACT_PATHS['brute_s']}"
        if brute in t.index:
            t.loc[brute, "paper"] = f"{PAPER_TIMING['exact_s']} s (C++, 24 cores, 128^2)"
        fw = next((r for r in t.index if r.startswith("forward, paper network, cuda")),
                  "forward, paper network, cpu, float32")
        if fw in t.index:
            t.loc[fw, "paper"] = f"{PAPER_TIMING['forward_s']} s (V100)"
        return t

    @property
    def matrix(self) -> pd.DataFrame:
        """Speed-ups (exact seconds / the network's best forward pass): one row per network (the
        one trained here, the paper's size), one column per exact path (:data:`EXACT_PATHS`)."""
        nets = [n for n in ("trained here", "paper network") if np.isfinite(self.network_s(n))]
        out = pd.DataFrame({w: {n: self.exact[k] / self.network_s(n) for n in nets}
                            for k, w in EXACT_PATHS.items() if k in self.exact})
        out.index = [{"trained here": "network trained here", "paper network": "the paper's size"}[n] for n in nets]
        return out

    @property
    def speedup(self) -> float:
        """The pair the plan names: brute force / the paper-size network's best forward pass."""
        return self.exact["brute_s"] / self.network_s("paper network")


def measure_timing(heights, config, repeats: int = 3, maps: str = "", rounds: int = 3,
                   brute_repeats: int = 1) -> Timing:
    """:class:`Timing` on ``heights`` (its side is the size): the exact G_3 of every street
    candidate by each path of :data:`EXACT_PATHS` (:func:`exact_times`), and forward passes of the
    paper's network and of ``config`` (the network trained here) on the CPU and, when torch sees
    one, the GPU; the exact paths and the paper's network ``rounds`` times, in turn (the median of
    ``repeats`` runs each, ``brute_repeats`` for the brute force); the median round (by the plan's
    pair) is kept."""
    import numba
    import torch

    from repro.learned import timing
    from repro.learned.model import PAPER

    size = int(np.shape(heights)[0])
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    pr, psi = exact_setup(heights)
    measured = []
    for _ in range(max(1, int(rounds))):
        ex = exact_times(pr, psi, repeats=repeats, brute_repeats=brute_repeats)
        fw = {(d, "paper network"): timing.forward_times(PAPER, size, d, repeats=repeats) for d in devices}
        measured.append(Timing(ex, fw, size, "", None, maps))
    speedups = [m.speedup for m in measured]
    mid = measured[int(np.argsort(speedups)[len(speedups) // 2])]  # the median round
    fw = dict(mid.forward)
    fw.update({(d, "trained here"): timing.forward_times(config, size, d, repeats=repeats) for d in devices})
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    machine = (f"{size}^2 map, {mid.exact['candidates']} street candidates, 10 random sensors placed; "
               f"{hardware_words(gpu)}; torch {torch.__version__} with {torch.get_num_threads()} threads, numba "
               f"threads {numba.get_num_threads()}; the brute force on one core")
    times = [{**{k: m.exact[k] for k in EXACT_PATHS}, "network_s": m.network_s()} for m in measured]
    return Timing(mid.exact, fw, size, machine, gpu, maps, [float(v) for v in speedups], hardware_words(gpu), times)


#: The timing rule's lower band: below 2x the network is about as fast as the exact path, or
#: slower (not the paper's speed-up); the upper band is half the plan's ``timing_factor``.
TIMING_FASTER = 2.0


def _timing_band(r: float, timing_factor: float) -> str:
    return "reproduced" if r >= timing_factor / 2 else "differs" if r >= TIMING_FASTER else "not reproduced"


def timing_status(speedups, timing_factor: float) -> str:
    """The rule of ``timing`` on the pair the plan names, the paper-size network's forward pass
    against the brute-force G_k over every candidate (no table), both on this machine:
    ``speedups``, one brute / network ratio per round of measurements. The median round's band:
    'reproduced' at half the paper's ``timing_factor`` (18x) or more, 'differs' from 2x to that,
    'not reproduced' below 2x; 'inconclusive' when the rounds reach both 'reproduced' and 'not
    reproduced' (the machine's load decided) or when nothing was timed."""
    r = [float(v) for v in speedups]
    if not r or not all(np.isfinite(r)):
        return "inconclusive"
    bands = {_timing_band(v, timing_factor) for v in r}
    if {"reproduced", "not reproduced"} <= bands:
        return "inconclusive"
    return _timing_band(float(np.median(r)), timing_factor)


def timing_claim(t: Timing, plan: dict) -> dict:
    """The claim row ``timing`` (flagged ``varies``: timings change from run to run), judged by
    :func:`timing_status` on the paper network against the brute force; the other pairs (the
    network trained here, the streamed kernel, the table) are stated in the note (:attr:`Timing.matrix`)."""
    factor = float(plan["timing_factor"])
    speedups = t.rounds or [t.speedup]
    status = timing_status(speedups, factor)
    cpu = min(t.forward[("cpu", "paper network")].values())
    gpu = t.forward.get(("cuda", "paper network"))
    paper_ratio = PAPER_TIMING["exact_s"] / PAPER_TIMING["forward_s"]
    e = t.exact
    reproduced = (f"brute-force G_3 over {e['candidates']} candidates {e['brute_s']:.3g} s (no table); the paper's "
                  f"network (untrained, its size) {cpu:.3g} s on this CPU"
                  + (f", {min(gpu.values()):.4f} s on {t.gpu}" if gpu else " (no GPU here)")
                  + f"; speed-up {t.speedup:.2g}x (paper: {paper_ratio:.0f}x; the bar: {factor / 2:g}x)")
    m = t.matrix
    others = "; ".join(f"{net} over {path.split(' (')[0]}: {v:.2g}x" for net, row in m.iterrows()
                       for path, v in row.items())
    note = (f"{t.size}^2 map (the paper's 128^2), on {t.hardware or t.machine}; the brute force on one core, the "
            f"paper's on 24; other exact paths: streamed {e['streamed_s']:.3g} s, table {e['table_s']:.3g} s read "
            f"only, {e['table_total_s']:.3g} s with its build; every pair: {others}")
    if len(speedups) > 1:
        note += f"; {len(speedups)} rounds: " + ", ".join(f"{v:.2g}x" for v in speedups)
        if status == "inconclusive":
            note += (": the rounds reach both sides of the bands (the machine's load varied), so the verdict is "
                     "inconclusive")
    return claim("timing", "a brute force computation of G_k by optimized C++ code took (representatively) 1.44 s "
                 "... the feedforward evaluation of the network took 0.08 s on a Nvidia V100 GPU.",
                 f"1.44 s; 0.08 s ({paper_ratio:.0f}x)", reproduced, status, REPORT, note, varies=True,
                 maps=t.maps or None)


def claims(comp: Comparison, val: Validation, ex: Example, sc: Scale, wc: WeightsCheck, t: Timing,
           plan: dict, other_weights: pd.DataFrame, percentiles=None, hits: dict | None = None) -> list[dict]:
    """The report's claim rows, in the registry's order. ``plan``: the profile's ``plan`` section
    (alpha, min_untied, chance_factor, timing_factor); ``other_weights``: :func:`other_weights_table`
    on the example map, for ``surrogate-weights-net``; ``percentiles``: :func:`example_percentiles`;
    ``hits``: :func:`hit_rates` (default: from ``val`` with the plan's ``chance_factor``), the
    check before every row that judges through a network."""
    if hits is None:
        hits = hit_rates(val, float(plan["chance_factor"]))
    return [dplus_claim(comp, sc, plan, hits), example_claim(ex, percentiles=percentiles, sc=sc, hits=hits),
            scale_claim(sc, wc.maps), weights_claim(wc), weights_net_claim(other_weights, sc, ex.maps, hits),
            timing_claim(t, plan)]
