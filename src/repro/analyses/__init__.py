"""The analyses: one registry of the reports, the notebook each runs, and the claims of the paper
each one checks.

Every claim row of the claims table comes from here for what does not depend on a run: where the
paper makes the claim, its class, and the criterion its status is judged by, in words. The
notebooks compute the reproduced value and the status; :func:`repro.analyses.reporting.claim` joins the two,
so a claim that is not registered cannot be written, and the index can show every registered
claim, run or not. The workflow (``rules/common.smk``) takes its list of analyses from here.

This module holds data only (no numerics): :mod:`repro.analyses.reporting` imports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["METHOD_LABELS", "method_label", "CLASSES", "ClaimSpec", "AnalysisSpec", "ANALYSES", "REGISTRY", "INPUT_GROUPS", "DERIVED", "REAL_SUFFIX", "claim_spec", "analysis_of"]

#: The classes of claims, and what each means (the index's legend).
CLASSES = {
    "implementation check": "an identity or a theorem checked on our own code (a proposition, a proven bound, a "
                            "table's arithmetic, stored labels, a superset of candidates): it tests the "
                            "implementation, not a claim about the world, and a failure means a bug",
    "single example map": "a number the paper reads off one example map (a figure's caption); ours is one map "
                          "of the same kind, not the paper's",
    "statistics over maps": "a comparison over many sampled maps (or datasets), judged by a stated test and level",
    "timing": "seconds on a named machine, against the paper's on its own hardware",
    "assumption": "a convention the paper leaves open, fixed by DESIGN.md or inferred; measured, not judged",
}


@dataclass(frozen=True)
class ClaimSpec:
    """What a claim row says before any run: ``id``; ``where`` in the paper (figure, table,
    proposition, section); ``cls`` (a key of :data:`CLASSES`); ``criterion``: what "reproduced"
    means for it, in words."""

    id: str
    where: str
    cls: str
    criterion: str

    def __post_init__(self):
        if self.cls not in CLASSES:
            raise ValueError(f"claim {self.id!r}: class must be one of {sorted(CLASSES)}, got {self.cls!r}")


@dataclass(frozen=True)
class AnalysisSpec:
    """One report: ``name`` (its notebook ``notebooks/<name>.ipynb``, its page ``<name>.html``,
    its module ``repro.analyses.<name>``), ``title``, ``maps`` (where its maps come from, by
    default, for its claim rows), ``threads`` (``"all"``: the rule gets the profile's threads, it
    times kernels or runs them in parallel; 1: it shares the machine) and the claims it checks.

    What the workflow gives its notebook: ``inputs``, the input groups it reads (each a set of
    files made by other rules, passed as parameters: :data:`INPUT_GROUPS`), and ``config``,
    notebook parameter -> the profile's key (dotted: ``study.n_maps``; a whole section by its
    name; ``=name`` for a value the workflow derives, :data:`DERIVED`). The profile's
    ``notebooks.<name>`` section is passed too, as it is."""

    name: str
    title: str
    maps: str
    threads: str | int
    claims: tuple[ClaimSpec, ...] = field(default_factory=tuple)
    in_all: bool = True  # a target of `snakemake -j2` (the calibration has targets of its own)
    inputs: tuple[str, ...] = ()
    config: dict = field(default_factory=dict)


#: The input groups an analysis may read, and the notebook parameters each one sets (the files
#: themselves are the workflow's: rules/reports.smk).
INPUT_GROUPS = {
    "example_map": "map_path: the example map (repro map, seed map.seed)",
    "study_tables": "summary_paths, traces_paths: the study's tables and greedy with each network on its maps; real_summary_paths, real_traces_paths: the exact methods on real footprints (study.real)",
    "surrogate_tables": "summary_paths: greedy with each network on the study's maps",
    "surrogate_data": "data_dirs: dataset name -> its folder (D_0, D_eps, D_+)",
    "surrogate_models": "model_paths: dataset name -> its trained model.pt",
    "calibration_tables": "summary_paths, traces_paths: the calibration's tables, every source and crop",
}

#: Values the workflow derives from the profile (``=name`` in :attr:`AnalysisSpec.config`).
DERIVED = {
    "maps_needed": "the maps the study and the datasets draw in all (study.n_maps + each dataset's n_maps)",
}

_STUDY = {key: f"study.{key}" for key in ("n_maps", "map_size", "crop_px", "map_seed", "max_sensors")}


_ALPHA = "Wilcoxon signed-rank test on paired maps at the profile's alpha"

_STUDY_CLAIMS = (
    ClaimSpec("study-70", "Figure 10; Section 4.4", "statistics over maps",
              f"no pair of methods differs in sensors for 70% order-3 coverage ({_ALPHA})"),
    ClaimSpec("study-90-random", "Figure 9; Section 4.4", "statistics over maps",
              f"random placement needs more sensors for 90% than every other method ({_ALPHA})"),
    ClaimSpec("study-under-100", "Figures 9 and 11; Section 4.4", "statistics over maps",
              "Algorithm 1 reaches 90% order-3 coverage with fewer than 100 sensors on most (> 50%) maps"),
    ClaimSpec("study-alg2", "Figures 9 and 11; Section 4.4", "statistics over maps",
              "Algorithm 2 needs fewer than 10% of Algorithm 1's median count more sensors for 90% (an "
              "equivalence margin; one-sided Wilcoxon non-inferiority test on paired maps at the profile's "
              "alpha); not reproduced if it is significantly worse beyond it, inconclusive otherwise"),
    ClaimSpec("premature-saturation", "Section 4.4 (end-stage performance); Figure 11", "statistics over maps",
              "some maps' street-level coverage saturates below the 90% target within max_sensors, while "
              "sensors allowed anywhere reach it on the same maps (counts of maps, both placement rules)"),
    ClaimSpec("street-restriction", "Section 4.4 (\"our greedy algorithms' actual statistical performance is "
              "better\"); Figure 8", "implementation check",
              f"Algorithm 1 needs fewer sensors for 90% when it may place them anywhere in the free space than on "
              f"the streets ({_ALPHA}, one-sided); the ratio of medians is stated (an implementation check: the anywhere "
              f"candidates include the street ones)"),
)

#: The real-footprint study (study.real) judges the same claims on non-overlapping squares of real
#: footprints: each row's id ends in "-real", its maps are the real ones.
REAL_SUFFIX = "-real"


def _real(specs) -> tuple:
    return tuple(ClaimSpec(c.id + REAL_SUFFIX, c.where, c.cls, c.criterion + "; here on non-overlapping squares of "
                           "real footprints (study.real)") for c in specs)


ANALYSES = (
    AnalysisSpec("visibility", "Visibility: Figures 1-3, and how exact the sweep is", "synthetic", 1, (
        ClaimSpec("visibility-model", "Section 3 (introduction); DESIGN.md", "assumption",
                  "none: the visibility model is fixed by DESIGN.md (point-sampled terrain, the single-pass "
                  "sweep); its difference from the sight-line reference R3 is measured"),
    )),
    AnalysisSpec("bounds", "Bounds: Propositions 3.1-3.2, the efficiency table and Theorem 3.1", "synthetic", 1, (
        ClaimSpec("prop-monotone", "Proposition 3.1", "implementation check",
                  "no violation of f_k(A) <= f_k(B) for A within B, in random pairs, on the production kernels"),
        ClaimSpec("prop-submodular", "Proposition 3.2", "implementation check",
                  "no violation of G_k(z, A) >= G_k(z, B) for A within B with non-increasing weights"),
        ClaimSpec("bound-table", "Section 3.2, table of f_k(P_n)/f_k(P*_l)", "implementation check",
                  "1 - e^{-(1 - eps)} equals the table's values to 4 decimals"),
        ClaimSpec("bound-theorem", "Theorem 3.1", "implementation check",
                  "greedy's f_k(P_n) >= (1 - e^{-(1-eps) n/l}) f_k(P*_l) for every n, l checked, against the "
                  "proven optimum of an exact integer program on small maps"),
        ClaimSpec("other-weights", "Proposition 3.2 (its condition w_{i+1} <= w_i)", "implementation check",
                  "constant weights keep G_k submodular (no violation); increasing weights break it (violations "
                  "found): the condition is needed, not only sufficient, for the bound's proof"),
    )),
    AnalysisSpec("examples", "Examples: Figures 4, 5 and 8 on one map", "synthetic", "all",
                 inputs=("example_map", "study_tables"),
                 config={"seed": "map.seed", "crop_px": "map.crop_px", "map_size": "map.size", "map_source": "map.source",
                         "study_n_maps": "study.n_maps", "study_map_seed": "study.map_seed",
                         "study_map_size": "study.map_size", "study_crop_px": "study.crop_px",
                         "study_source": "study.source"},
                 claims=(
        ClaimSpec("example-alg1-10", "Figure 4, left", "single example map",
                  "within 10 percentage points of 45% order-3 coverage at 10 sensors"),
        ClaimSpec("example-alg1-90", "Figure 4, right", "single example map",
                  "within 25% of 24 sensors for 90% order-3 coverage"),
        ClaimSpec("example-alg2-9", "Figure 5, left", "single example map",
                  "within 10 percentage points of 43% order-3 coverage at 9 sensors"),
        ClaimSpec("example-alg2-90", "Figure 5, right", "single example map",
                  "within 25% of 18 sensors for 90% order-3 coverage"),
        ClaimSpec("rooftop", "Figure 8", "single example map",
                  "some free volume (> 0) that no street sensor sees"),
    )),
    AnalysisSpec("study", "Study: every method on the sampled maps (Figures 9-11)", "synthetic", 1,
                 inputs=("study_tables",), config={**_STUDY, "source": "study.source", "real": "study.real"},
                 claims=_STUDY_CLAIMS + _real(_STUDY_CLAIMS)),
    AnalysisSpec("surrogate", "Surrogate: the learned gain functions (Section 4.3, Figure 6)", "synthetic", "all",
                 inputs=("study_tables", "example_map", "surrogate_data", "surrogate_models"),
                 config={**_STUDY, "eps": "study.eps", "example_eps": "surrogate.example_eps",
                         "timing_size": "surrogate.map_size", "surrogate": "surrogate", "seed": "map.seed",
                         "map_crop_px": "map.crop_px"}, claims=(
        ClaimSpec("surrogate-dplus", "Section 4.3", "statistics over maps",
                  f"greedy with the D_+ network needs fewer sensors for 90% than with the D_0 network ({_ALPHA}); "
                  "significantly more is contrary (not reproduced, or contrary at reduced scale below half the "
                  "paper's data or parameters); no significant difference is not reproduced at the paper's scale, "
                  "inconclusive below half of it"),
        ClaimSpec("surrogate-example", "Figure 6", "single example map",
                  "within 10 percentage points of 57% at 20 sensors, and within 25% of 47 sensors for 90% (the "
                  "examples' one rule)"),
        ClaimSpec("surrogate-scale", "Section 3.4 (data sets, training); Appendix B (network)", "assumption",
                  "none: our datasets' samples, the network's parameters and its epochs against the paper's, as "
                  "ratios (the scale every network row is judged at)"),
        ClaimSpec("surrogate-weights", "Section 3.4 (\"allows for different weights w_1,...,w_3 without "
                  "retraining\")", "implementation check",
                  "the gain rebuilt from the stored V_i labels with other weights equals the exact gain with those "
                  "weights, to float32 rounding, on every sample checked"),
        ClaimSpec("surrogate-weights-net", "Section 3.4 (\"allows for different weights w_1,...,w_3 without "
                  "retraining\")", "single example map",
                  "greedy choosing by the D_+ network's V channels recombined with each other weight needs within "
                  "25% of exact Algorithm 1's sensors for 90% with the same weights (the examples' rule); more than "
                  "twice as many, or 90% never reached, is contrary (not reproduced, or contrary at reduced scale "
                  "below half the paper's scale); in between differs"),
        ClaimSpec("timing", "Section 4", "timing",
                  "the network's forward pass (its best form on this machine) is at least half the paper's 18x "
                  "faster than the best exact path to G_k on the same machine (streamed sweeps, or a stored "
                  "table): 9x or more; differs from 2x to 9x; not reproduced below 2x; the median of three "
                  "rounds, inconclusive when the rounds reach both 9x and under 2x"),
    )),
    AnalysisSpec("geometry", "Geometry of the training data (Figure 7)", "synthetic", "all",
                 inputs=("surrogate_tables", "surrogate_data", "surrogate_models"),
                 config={"max_sensors": "study.max_sensors"}, claims=(
        ClaimSpec("geometry", "Figure 7; Section 4.3", "statistics over maps",
                  "D_+'s bootstrap 95% intervals lie above D_0's for both the effective rank and the tail energy "
                  "of the singular values; an interval below D_0's (and none above) is contrary (not reproduced, "
                  "or contrary at reduced scale below half the paper's samples); overlapping intervals are not "
                  "reproduced at the paper's scale, inconclusive below half of it"),
    )),
    AnalysisSpec("calibration", "Calibration: the map scale the paper leaves open", "synthetic and real", "all",
                 inputs=("calibration_tables",),
                 config={"maps_needed": "=maps_needed", **{key: f"calibration.{key}" for key in (
                     "crops", "n_maps", "map_size", "map_seed", "max_sensors", "sensitivity_maps")}}, claims=(
        ClaimSpec("map-scale", "Section 4 (128 x 128 grid; scale not stated)", "assumption",
                  "none: the crop (metres per cell) whose results fit the paper's numbers best is inferred"),
        ClaimSpec("map-scale-real", "Section 3.4 (Massachusetts footprints)", "assumption",
                  "none: the same inference on real footprints"),
        ClaimSpec("synthetic-vs-real", "Section 3.4 (Massachusetts footprints)", "statistics over maps",
                  "our synthetic maps stand in for the paper's real footprints: Algorithm 1's sensors for 90% on them "
                  "against real footprints at the chosen scale, by the calibration's rule (its note); reproduced when "
                  "the generator is adequate for the study by it, differs otherwise"),
    ), in_all=False),
)


def _check_registry():
    for a in ANALYSES:
        unknown = set(a.inputs) - set(INPUT_GROUPS)
        if unknown:
            raise ValueError(f"analysis {a.name!r}: unknown input groups {sorted(unknown)}; known: {sorted(INPUT_GROUPS)}")
        bad = {v for v in a.config.values() if v.startswith("=") and v[1:] not in DERIVED}
        if bad:
            raise ValueError(f"analysis {a.name!r}: unknown derived values {sorted(bad)}; known: {sorted(DERIVED)}")


_check_registry()

#: The one table of method labels (study tables' method names -> what figures and tables print).
METHOD_LABELS = {
    "lazy": "Algorithm 1 (G_k)",
    "greedy": "Algorithm 1 (G_k)",
    "parallel": "Algorithm 2 (G_1 x 3)",
    "random": "random",
    "surrogate:d0": "Algorithm 1 with G_k^θ[D_0]",
    "surrogate:deps": "Algorithm 1 with G_k^θ[D_ε]",
    "surrogate:dplus": "Algorithm 1 with G_k^θ[D_+]",
}


def method_label(method: str, math: bool = False) -> str:
    """The printed name of a study method (``lazy``, ``surrogate:dplus``, ``lazy@anywhere``, ...);
    an unknown name prints as itself. ``math``: for a matplotlib figure, its gains and datasets as
    mathtext (``G_k^θ[D_+]`` -> ``$G_{k}^{\\theta}[D_{+}]$``, ``G_1 x 3`` -> ``$G_{1}$ × 3``)."""
    base, _, where = method.partition("@")
    label = METHOD_LABELS.get(base, base)
    label = f"{label}, {where}" if where else label
    return _mathtext(label) if math else label


def _mathtext(label: str) -> str:
    import re

    sym = {"ε": r"\varepsilon", "θ": r"\theta"}

    def gain(m):
        out = f"G_{{{m.group(1)}}}" + (r"^{\theta}" if m.group(2) else "")
        if m.group(3):
            out += f"[D_{{{sym.get(m.group(3), m.group(3))}}}]"
        return f"${out}$"

    label = re.sub(r"G_(\w)(\^θ)?(?:\[D_([^\]]+)\])?", gain, label)
    label = re.sub(r"(?<![\[$])\bD_([0-9+ε])", lambda m: f"$D_{{{sym.get(m.group(1), m.group(1))}}}$", label)
    return label.replace(" x ", " × ")


#: name -> :class:`AnalysisSpec`
REGISTRY = {a.name: a for a in ANALYSES}
_CLAIMS = {c.id: (c, a) for a in ANALYSES for c in a.claims}


def claim_spec(id: str) -> ClaimSpec:
    """The registered claim ``id``; a KeyError naming the known ids otherwise."""
    try:
        return _CLAIMS[id][0]
    except KeyError:
        raise KeyError(f"claim {id!r} is not registered in repro.analyses; known: {', '.join(sorted(_CLAIMS))}") \
            from None


def analysis_of(id: str) -> AnalysisSpec:
    """The analysis that checks claim ``id``."""
    claim_spec(id)
    return _CLAIMS[id][1]
