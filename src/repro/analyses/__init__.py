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

from repro.analyses.plan import ASSUMPTION_PLAN, Plan

__all__ = ["METHOD_LABELS", "method_label", "CLASSES", "ClaimSpec", "AnalysisSpec", "ANALYSES", "REGISTRY", "INPUT_GROUPS", "DERIVED", "REAL_SUFFIX", "claim_spec", "analysis_of"]

#: The classes of claims, and what each means (the index's legend).
CLASSES = {
    "implementation check": "an identity or a theorem checked on our own code (a proposition, a proven bound, a "
                            "table's arithmetic, stored labels, a superset of candidates): it tests the "
                            "implementation, not a claim about the world, and a failure means a bug",
    "single example map": "a number the paper reads off one example map (a figure's caption); ours is one map "
                          "of the same kind, not the paper's",
    "statistics over maps": "a comparison over many sampled maps (or datasets), judged by a stated test and level",
    "descriptive": "a share or a count over many maps that the paper states without a test; the plan gives the "
                   "criterion it is judged by and says what would contradict it",
    "timing": "seconds on a named machine, against the paper's on its own hardware",
    "assumption": "a convention the paper leaves open, fixed by DESIGN.md or inferred; measured, not judged",
}


@dataclass(frozen=True)
class ClaimSpec:
    """What a claim row says before any run: ``id``; ``where`` in the paper (figure, table,
    proposition, section); ``cls`` (a key of :data:`CLASSES`); ``criterion``: what "reproduced"
    means for it, in words; ``plan``: its entry in the analysis plan (:class:`repro.analyses.plan.Plan`)."""

    id: str
    where: str
    cls: str
    criterion: str
    plan: Plan | None = None

    def __post_init__(self):
        if self.cls == "assumption" and self.plan is None:  # measured, not judged: the plan says so
            object.__setattr__(self, "plan", ASSUMPTION_PLAN)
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

    def __post_init__(self):  # every report judges by the analysis plan: its values are a parameter of each
        if "plan" not in self.config:
            object.__setattr__(self, "config", {**self.config, "plan": "plan"})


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

_POP = ("the study's sampled maps (study.n_maps: 50 in the default profile, the paper's 'randomly sampling 50 "
        "environments'; 128 x 128 cells from 256 px crops of 1 m building footprints, 2 m per cell), compared with the "
        "paper's dataset by the study report's building statistics (a row says when its population does not match); "
        "the paired tests use the maps with at least one building; scale = maps / 50")
_PAIRED = ("paired by map; counts censored at max_sensors + 1; ties dropped (differences rounded to 12 decimals after "
           "a shift by the margin); too few untied maps (fewer than {min_untied}, or than it takes for the smallest "
           "one-sided p to survive Holm over the family) is inconclusive")
_HOLM = "the study's verdicts on one population: every p-value below (each claim's favourable and contrary tests), Holm"
_MDE = ("reported per row: the shift a one-sided signed-rank test detects with power 0.8 at alpha {alpha} / the "
        "family's size (Holm's strictest step) on the row's untied maps, in standard deviations of the paired "
        "differences")
_EQ_DECISION = (("equivalent within the margin (TOST, Holm p < {alpha}), at least 25 maps", "reproduced"),
                ("equivalent, below 25 maps (half the paper's 50)", "reproduced at reduced scale"),
                ("beyond the margin on one side (Holm p < {alpha}), at least 25 maps", "not reproduced"),
                ("beyond the margin, below 25 maps", "contrary at reduced scale"),
                ("neither, or too few untied maps", "inconclusive"))
_DIR_DECISION = (("the claimed direction (one-sided, Holm p < {alpha}), at least 25 maps", "reproduced"),
                 ("the claimed direction, below 25 maps", "reproduced at reduced scale"),
                 ("the other direction, or equivalence within the margin (TOST: no difference to find), at least 25 "
                  "maps", "not reproduced"),
                 ("the other direction or equivalence, below 25 maps", "contrary at reduced scale"),
                 ("none of these (a difference neither shown nor ruled out), or too few untied maps",
                  "inconclusive"))
_M = "repro.analyses.study_claims:"

_STUDY_CLAIMS = (
    ClaimSpec("study-70", "Figure 10; Section 4.4", "statistics over maps",
              "every pair of the paper's three methods equivalent in sensors for 70% order-3 coverage within a ratio "
              "of 1.25 (TOST on the per-map count ratio, Holm); not reproduced when a pair differs beyond it",
              Plan(hypothesis="at 70% order-3 coverage Algorithm 1, Algorithm 2 and random placement need the same "
                              "sensors within the margin, every pair",
                   contrary="some pair's paired count ratio lies beyond the margin",
                   population=_POP, statistic="per map, log(count of B / count of A) for each pair (A, B) at 70%",
                   test="TOST: two one-sided signed-rank tests against +-log({equivalence_ratio}), per pair; the claim "
                        "needs all three pairs (intersection-union: the largest p); beyond: the smaller one-sided p "
                        "against the margin, Bonferroni x2 sides x3 pairs; " + _PAIRED,
                   margin="a count ratio within [1/{equivalence_ratio}, {equivalence_ratio}] (the examples' 25% rule "
                          "for a count of sensors)", family=_HOLM, mde=_MDE, decision=_EQ_DECISION,
                   rule=_M + "status_no_gap")),
    ClaimSpec("study-90-random", "Figure 9; Section 4.4", "statistics over maps",
              "random placement needs more sensors for 90% than Algorithm 1 and than Algorithm 2 (one-sided signed-rank "
              "on paired maps, intersection-union, Holm); the networks' pairs are reported, judged in the surrogate "
              "report",
              Plan(hypothesis="at 90% random placement needs more sensors than each exact method of Figure 9 "
                              "(Algorithm 1 and Algorithm 2; the networks are judged with their validity in the "
                              "surrogate report)",
                   contrary="random needs fewer than either, or no difference shows on maps enough to see one",
                   population=_POP, statistic="per map, count of random - count of the method at 90%",
                   test="one-sided signed-rank per method (H1: random needs more), the claim the largest p; against: "
                        "the smaller other-way p, Bonferroni x2; " + _PAIRED, family=_HOLM, mde=_MDE,
                   decision=_DIR_DECISION, rule=_M + "status_random_worse")),
    ClaimSpec("study-under-100", "Figures 9 and 11; Section 4.4", "statistics over maps",
              "Algorithm 1 reaches 90% with fewer than 100 sensors on more than half the maps (exact binomial, "
              "one-sided) and its spread across maps (IQR) is smaller than random's (bootstrap 95% interval above 0); "
              "the network half is reported, judged in the surrogate report",
              Plan(hypothesis="Algorithm 1 reaches 90% with fewer than {under_limit} sensors on more than {majority} "
                              "of the maps, and is more consistent than random placement: a smaller interquartile "
                              "range of the sensors it needs across maps",
                   contrary="the share under {under_limit} significantly below {majority}, or an IQR significantly "
                            "larger than random's",
                   population=_POP, statistic="the share of maps under {under_limit}; IQR(random) - IQR(Algorithm 1) "
                                              "of the counts at 90%",
                   test="exact one-sided binomial against {majority} (both ways); paired percentile bootstrap (2,000 "
                        "resamples of the maps, seed 0) 1 - {alpha} interval of the IQR difference",
                   family=_HOLM + " (the binomial p-values; the bootstrap interval stands at 95%)",
                   mde="the binomial test at 45 maps rejects from a share of about 0.64",
                   validity=("more than a quarter of either method's runs never reaching 90% puts a quartile on the "
                             "censoring value: the consistency half is then inconclusive",),
                   decision=(("both halves favourable, at least 25 maps", "reproduced"),
                             ("both favourable, below 25 maps", "reproduced at reduced scale"),
                             ("either half contrary (share below, or interval below 0), at least 25 maps",
                              "not reproduced"),
                             ("either contrary, below 25 maps", "contrary at reduced scale"),
                             ("otherwise (a share near {majority}, an interval holding 0, censoring)",
                              "inconclusive")),
                   rule=_M + "status_under_100")),
    ClaimSpec("study-consistent", "Figure 11; Section 4.4", "statistics over maps",
              "Algorithm 1 and Algorithm 2 each spread less across maps than random in the sensors they need for 90% "
              "(IQR difference, bootstrap 95% interval above 0); 'with fewer sensors' is study-90-random",
              Plan(hypothesis="Algorithm 1 and Algorithm 2 'achieve the threshold more consistently' than random: "
                              "each has a smaller interquartile range of the sensors needed for 90% across maps",
                   contrary="an interval of IQR(random) - IQR(method) below 0 for either method",
                   population=_POP, statistic="IQR(random) - IQR(method) of the counts at 90%",
                   test="paired percentile bootstrap, 2,000 resamples of the maps (seed 0), a 1 - {alpha}/2 interval "
                        "per method (Bonferroni over the two); both must hold", family="",
                   validity=("more than a quarter of either method's runs never reaching 90%: that method's interval "
                             "is inconclusive (a quartile on the censoring value)",),
                   mde="an interval's width is reported; it shrinks as 1/sqrt(maps)",
                   decision=(("both intervals above 0, at least 25 maps", "reproduced"),
                             ("both above 0, below 25 maps", "reproduced at reduced scale"),
                             ("either below 0, at least 25 maps", "not reproduced"),
                             ("either below 0, below 25 maps", "contrary at reduced scale"),
                             ("an interval holds 0, or censoring", "inconclusive")), rule=_M + "status_figure11")),
    ClaimSpec("study-alg2", "Figures 9 and 11; Section 4.4", "statistics over maps",
              "Algorithm 2 equivalent to Algorithm 1 in sensors for 90% within a ratio of 1.25 (TOST on the per-map "
              "count ratio, Holm); not reproduced when a two-sided difference lies beyond the margin",
              Plan(hypothesis="at 90% Algorithm 2 needs the same sensors as Algorithm 1 within the margin",
                   contrary="the paired count ratio of Algorithm 2 over Algorithm 1 lies beyond the margin",
                   population=_POP, statistic="per map, log(count of Algorithm 2 / count of Algorithm 1) at 90%",
                   test="TOST against +-log({equivalence_ratio}); beyond: the smaller one-sided p against the margin, "
                        "Bonferroni x2; " + _PAIRED,
                   margin="a count ratio within [1/{equivalence_ratio}, {equivalence_ratio}]", family=_HOLM, mde=_MDE,
                   decision=_EQ_DECISION, rule=_M + "status_alg2")),
    ClaimSpec("alg2-stopping", "Section 3.3 (Algorithm 2's termination)", "statistics over maps",
              "every Algorithm 2 run whose k sequences all reached their order-1 goal 1 - delta/k ends at the order-k "
              "target 1 - delta (no counterexample among the study's runs, both placement rules)",
              Plan(hypothesis="the stricter goal guarantees the target: when every sequence reaches order-1 coverage "
                              "1 - delta/k, the merged set reaches order-k coverage 1 - delta",
                   contrary="a run whose sequences all met their goal (stop 'sequences_done') short of the target",
                   population="every Algorithm 2 run of the study (placement seed 0, streets and anywhere)",
                   statistic="the count of counterexamples among the runs the guarantee covers",
                   test="none: one counterexample refutes a guarantee", family="",
                   decision=(("no counterexample in at least one covered run", "reproduced"),
                             ("one or more counterexamples", "not reproduced"),
                             ("no run the guarantee covers", "inconclusive")), rule=_M + "status_alg2_stopping")),
    ClaimSpec("premature-saturation", "Section 4.4 (end-stage performance); Figure 11", "statistics over maps",
              "an existence claim: some map's street-level Algorithm 1 stalls short of 90% within max_sensors while "
              "sensors anywhere reach it; not observed (or no map able to stall) is inconclusive, not contrary",
              Plan(hypothesis="on some maps street-level coverage saturates before the 90% target, because sensors "
                              "are restricted to the ground: sensors allowed anywhere reach it there",
                   contrary="stalls that sensors anywhere do not lift (the stated cause absent)",
                   population=_POP.replace("; the paired tests use the maps with at least one building", "") +
                              "; a map can stall when its street ceiling is below 90% + {stall_margin} of coverage",
                   statistic="maps that stall; of these, maps the anywhere run lifts; maps that can stall",
                   test="counts (an existence claim)", family="",
                   validity=("no map can stall (every street ceiling at least 90% + {stall_margin}): inconclusive, "
                             "the population cannot show the effect",),
                   decision=(("a stall that sensors anywhere lift", "reproduced"),
                             ("stalls, none lifted", "not reproduced"),
                             ("no stall: none can, or none did (not observed)", "inconclusive")),
                   rule=_M + "status_saturation")),
    ClaimSpec("street-restriction", "Section 4.4 (\"our greedy algorithms' actual statistical performance is "
              "better\"); Figure 8", "statistics over maps",
              "Algorithm 1 needs fewer sensors for 90% when it may place them anywhere in the free space than on the "
              "streets (one-sided signed-rank on paired maps, Holm); an empirical claim: more candidates need not "
              "give fewer sensors to a greedy method",
              Plan(hypothesis="with sensors allowed anywhere Algorithm 1 needs fewer sensors for 90% than on the "
                              "streets",
                   contrary="more sensors anywhere, or no difference on enough maps to see one",
                   population=_POP, statistic="per map, count on the streets - count anywhere at 90%",
                   test="one-sided signed-rank (H1: streets need more); against: the other side; " + _PAIRED,
                   family=_HOLM, mde=_MDE, decision=_DIR_DECISION, rule=_M + "status_street")),
)

#: The real-footprint study (study.real) judges the same claims on non-overlapping squares of real
#: footprints: each row's id ends in "-real", its maps are the real ones.
REAL_SUFFIX = "-real"


def _real(specs) -> tuple:
    return tuple(ClaimSpec(c.id + REAL_SUFFIX, c.where, c.cls, c.criterion + "; here on squares of real footprints "
                           "(study.real), the same claim's second population", None) for c in specs)


ANALYSES = (
    AnalysisSpec("visibility", "Visibility: Figures 1-3, and how exact the sweep is", "synthetic", 1, (
        # an assumption row: measured, not judged; it states no plan of its own (plan=None: ASSUMPTION_PLAN)
        ClaimSpec("visibility-model", "Section 3 (introduction); DESIGN.md", "assumption",
                  "none: the visibility model is fixed by DESIGN.md (point-sampled terrain, the single-pass "
                  "sweep); its difference from the sight-line reference R3 is measured"),
    )),
    AnalysisSpec("bounds", "Bounds: Propositions 3.1-3.2, the efficiency table and Theorem 3.1", "synthetic", 1, (
        ClaimSpec("prop-monotone", "Proposition 3.1", "implementation check",
                  "no violation of f_k(A) <= f_k(B) for A within B, in random pairs, on the production kernels",
                  Plan(hypothesis="f_k(A) <= f_k(B) for every A within B when every w_i >= 0, as the production "
                                  "coverage kernels compute f_k (float32 g, the kernels every method uses)",
                       contrary="one random pair with f_k(A) > f_k(B) beyond float rounding: a bug in the kernels",
                       population="one synthetic map (the bounds report's: the first seed from notebooks.bounds.seed "
                                  "with building fraction > 0.15), a seeded subset of its street cells as candidates; "
                                  "`trials` random nested pairs (A within B) per weighting, for non-increasing, "
                                  "constant and increasing weights: an identity holds on any map, one map suffices",
                       statistic="the number of violations over all trials and weightings",
                       test="none: an identity, counted on every trial",
                       validity=("the kernels' values equal a float64 sorting reference to rounding in every "
                                 "weighting (otherwise the report stops: the counts would not be the kernels')",),
                       decision=(("no violation", "reproduced"), ("a violation", "not reproduced")),
                       rule="repro.analyses.bounds:monotone_status")),
        ClaimSpec("prop-submodular", "Proposition 3.2", "implementation check",
                  "no violation of G_k(z, A) >= G_k(z, B) for A within B with non-increasing weights",
                  Plan(hypothesis="G_k(z, A) >= G_k(z, B) for every A within B and z outside B when w_{i+1} <= w_i, "
                                  "as the production kernels compute G_k",
                       contrary="one random triple (A within B, z) with non-increasing weights and G_k(z, A) < "
                                "G_k(z, B) beyond float rounding: a bug in the kernels",
                       population="the map, candidates and random triples of prop-monotone; the non-increasing "
                                  "weightings among them: the default (1, 1/2, 1/4) and constant (1, 1, 1)",
                       statistic="the number of violations with non-increasing weights",
                       test="none: an identity, counted on every trial",
                       validity=("the kernels agree with the float64 reference (as for prop-monotone)",),
                       decision=(("no violation with non-increasing weights", "reproduced"),
                                 ("a violation with them", "not reproduced")),
                       rule="repro.analyses.bounds:submodular_status")),
        ClaimSpec("bound-table", "Section 3.2, table of f_k(P_n)/f_k(P*_l)", "implementation check",
                  "1 - e^{-(1 - eps)} equals the table's values to 4 decimals",
                  Plan(hypothesis="the table's guarantees at l = n are 1 - e^{-(1 - eps)}: 0.6321, 0.6284, 0.6133 "
                                  "for eps = 0, 0.01, 0.05",
                       contrary="a value of the formula that differs from the table's at 4 decimals",
                       population="none (a formula)",
                       statistic="1 - e^{-(1 - eps)} rounded to 4 decimals, for each eps of the table",
                       test="equality with the table's printed values",
                       decision=(("equal at 4 decimals for every eps", "reproduced"), ("some eps differs", "differs")),
                       rule="repro.analyses.bounds:table_status")),
        ClaimSpec("bound-theorem", "Theorem 3.1", "implementation check",
                  "greedy's f_k(P_n) >= (1 - e^{-(1-eps) n/l}) f_k(P*_l) for every n, l checked, against the "
                  "proven optimum of an exact integer program on small maps",
                  Plan(hypothesis="greedy's f_k(P_n) >= (1 - e^{-(1-eps) n/l}) f_k(P*_l) for every n <= n_max and "
                                  "l <= l_max checked, for each eps and placement seed, P*_l the exact optimum",
                       contrary="one (n, l, eps, seed) whose ratio f_k(P_n) / f_k(P*_l) is below its guarantee "
                                "beyond 1e-9",
                       population="one small synthetic map (notebooks.bounds: map_size, seed) and a seeded subset of "
                                  "n_candidates of its street cells: an exact integer program over pieces of free "
                                  "space bounds the size; the report's banner states the extent (facts 'extent')",
                       statistic="the smallest margin, ratio - guarantee, over the grid of n, l, eps and seed",
                       test="none: a theorem, checked at every point of the grid",
                       validity=("only optima the solver proved optimal within milp_time_limit take part; with none "
                                 "proven there is nothing to check against (inconclusive)",),
                       decision=(("every margin >= 0 against every proven optimum", "reproduced"),
                                 ("a margin below 0", "not reproduced"),
                                 ("no optimum proven", "inconclusive")),
                       rule="repro.analyses.bounds:theorem_status")),
        ClaimSpec("other-weights", "Proposition 3.2 (its condition w_{i+1} <= w_i)", "implementation check",
                  "constant weights keep G_k submodular (no violation); increasing weights break it (violations "
                  "found): the condition is needed, not only sufficient, for the bound's proof; none found with "
                  "increasing weights is inconclusive (not observed in the trials)",
                  Plan(hypothesis="constant weights (1, 1, 1) keep G_k submodular, and increasing weights "
                                  "(1/4, 1/2, 1) do not: the condition w_{i+1} <= w_i is needed",
                       contrary="a violation with constant weights (a bug: they are non-increasing)",
                       population="the map, candidates and random triples of prop-monotone, with constant and with "
                                  "increasing weights",
                       statistic="the number of submodularity violations with each of the two weightings",
                       test="none: counted on every trial (a violation with increasing weights is an existence "
                            "claim, shown by one example)",
                       decision=(("constant weights: no violation; increasing weights: at least one", "reproduced"),
                                 ("constant weights: a violation", "not reproduced"),
                                 ("no violation with increasing weights in the trials (not observed)",
                                  "inconclusive")),
                       rule="repro.analyses.bounds:other_weights_status")),
    )),
    AnalysisSpec("examples", "Examples: Figures 4, 5 and 8 on one map", "synthetic", "all",
                 inputs=("example_map", "study_tables"),
                 config={"seed": "map.seed", "crop_px": "map.crop_px", "map_size": "map.size", "map_source": "map.source",
                         "study_n_maps": "study.n_maps", "study_map_seed": "study.map_seed",
                         "study_map_size": "study.map_size", "study_crop_px": "study.crop_px",
                         "study_source": "study.source"},
                 claims=(
        ClaimSpec("example-alg1-10", "Figure 4, left", "single example map",
                  "within 10 percentage points of 45% order-3 coverage at 10 sensors",
                  Plan(hypothesis="Algorithm 1 (lazy greedy with G_k, eps = 0.01, k = 3, street sensors) reaches "
                                  "about the paper's 45% order-3 coverage at 10 sensors on a map of the paper's kind",
                       contrary="an order-3 coverage at 10 sensors more than 10 points from 45%",
                       population="one example map (map.seed: the first seed on with >= 10% building cells, map.size "
                                  "cells at map_scale_m); the paper's map is another, so the row's note places the "
                                  "paper's value and ours among the study's maps (percentiles)",
                       statistic="order-3 coverage (% of V_free) after 10 sensors, placement seed 0",
                       test="none: one number against the paper's, by the examples' rule",
                       margin="10 percentage points (the examples' rule for a coverage)",
                       decision=(("within 10 points of 45%", "reproduced"), ("further from it", "differs")),
                       rule="repro.analyses.claims:example_status")),
        ClaimSpec("example-alg1-90", "Figure 4, right", "single example map",
                  "within 25% of 24 sensors for 90% order-3 coverage",
                  Plan(hypothesis="Algorithm 1 needs about the paper's 24 sensors for 90% order-3 coverage on a map "
                                  "of the paper's kind",
                       contrary="a count more than 25% from 24, or 90% never reached within max_sensors",
                       population="the example map of example-alg1-10 (percentiles among the study's maps in the note)",
                       statistic="the sensors Algorithm 1 needs for 90% order-3 coverage (placement seed 0)",
                       test="none: one number against the paper's, by the examples' rule",
                       margin="25% of the paper's count (the examples' rule for a count of sensors)",
                       decision=(("within 25% of 24 sensors", "reproduced"), ("further from it", "differs"),
                                 ("90% not reached within max_sensors", "not reproduced")),
                       rule="repro.analyses.claims:example_status")),
        ClaimSpec("example-alg2-9", "Figure 5, left", "single example map",
                  "within 10 percentage points of 43% order-3 coverage at 9 sensors",
                  Plan(hypothesis="Algorithm 2 (three parallel G_1 runs, eps = 0.01) reaches about the paper's 43% "
                                  "order-3 coverage at 9 sensors (3 from each run)",
                       contrary="an order-3 coverage at 9 sensors more than 10 points from 43%",
                       population="the example map of example-alg1-10 (percentiles among the study's maps in the note)",
                       statistic="order-3 coverage (% of V_free) after 9 sensors, placement seed 0",
                       test="none: one number against the paper's, by the examples' rule",
                       margin="10 percentage points (the examples' rule for a coverage)",
                       decision=(("within 10 points of 43%", "reproduced"), ("further from it", "differs")),
                       rule="repro.analyses.claims:example_status")),
        ClaimSpec("example-alg2-90", "Figure 5, right", "single example map",
                  "within 25% of 18 sensors for 90% order-3 coverage",
                  Plan(hypothesis="Algorithm 2 needs about the paper's 18 sensors for 90% order-3 coverage",
                       contrary="a count more than 25% from 18, or 90% never reached within max_sensors",
                       population="the example map of example-alg1-10 (percentiles among the study's maps in the note)",
                       statistic="the sensors Algorithm 2 needs for 90% order-3 coverage (placement seed 0)",
                       test="none: one number against the paper's, by the examples' rule",
                       margin="25% of the paper's count (the examples' rule for a count of sensors)",
                       decision=(("within 25% of 18 sensors", "reproduced"), ("further from it", "differs"),
                                 ("90% not reached within max_sensors", "not reproduced")),
                       rule="repro.analyses.claims:example_status")),
        ClaimSpec("example-alg1-10-order1", "Section 4.1 (\"with 10 sensors, the majority of the free space in the "
                  "slice is already observed. However, only with order 1 visibility\"); Figure 4, left",
                  "single example map",
                  "Algorithm 1's order-1 coverage at 10 sensors above 50% while its order-3 coverage is not; order 1 "
                  "at most 10 points short of 50%, or order 3 above 50% too, differs",
                  Plan(hypothesis="after Algorithm 1's 10th sensor most of the free volume is seen once (order-1 "
                                  "coverage > 50%), but not three times (order-3 coverage <= 50%)",
                       contrary="order-1 coverage at 10 sensors of 40% or less (more than the examples' 10 points "
                                "short of a majority)",
                       population="the example map of example-alg1-10; the note gives how many of the study's maps "
                                  "(street sensors, placement seed 0) have order-1 coverage > 50% at 10 sensors",
                       statistic="order-1 and order-3 coverage (% of V_free, the whole free volume: the paper's words "
                                 "are about its slice) after 10 sensors",
                       test="none: one map, by the examples' 10-point tolerance on a coverage",
                       margin="10 percentage points below the majority (the examples' rule for a coverage)",
                       decision=(("order 1 > 50% and order 3 <= 50%", "reproduced"),
                                 ("order 1 > 50% and order 3 > 50% too (observed, but not only with order 1)",
                                  "differs"),
                                 ("order 1 in (40%, 50%]", "differs"),
                                 ("order 1 <= 40%", "not reproduced")),
                       rule="repro.analyses.examples:majority_order1_status")),
        ClaimSpec("example-alg2-9-order1", "Section 4.2 (\"after 9 sensors, i.e., 3 from each separate run ... the "
                  "map has already been covered with order 1 visibility\"); Figure 5, left", "single example map",
                  "Algorithm 2's order-1 coverage at 9 sensors of at least 90% ('covered': the paper's own target); "
                  "at most 10 points short of it differs",
                  Plan(hypothesis="after Algorithm 2's 9th sensor (3 from each run) the map is covered once: order-1 "
                                  "coverage >= 90%, the paper's target for 'covered', fixed before any run",
                       contrary="order-1 coverage at 9 sensors below 80% (more than the examples' 10 points short)",
                       population="the example map of example-alg1-10; the note gives how many of the study's maps "
                                  "(street sensors, placement seed 0) have order-1 coverage >= 90% at 9 sensors",
                       statistic="order-1 coverage (% of V_free) after 9 sensors",
                       test="none: one map, by the examples' 10-point tolerance on a coverage",
                       margin="10 percentage points below 90% (the examples' rule for a coverage)",
                       decision=(("order 1 >= 90%", "reproduced"), ("80% <= order 1 < 90%", "differs"),
                                 ("order 1 < 80%", "not reproduced")),
                       rule="repro.analyses.examples:covered_order1_status")),
        ClaimSpec("rooftop", "Figure 8", "single example map",
                  "some free volume (> 0) that no street sensor sees, by both the sweep and the sight-line "
                  "reference R3 (every street cell a sensor); the two models disagreeing is inconclusive",
                  Plan(hypothesis="some free volume cannot be seen from any street cell (sensors at height 0), by "
                                  "either visibility model",
                       contrary="every street cell together sees the whole free volume, by both models",
                       population="the example map of example-alg1-10, every street cell a sensor (the street "
                                  "ceiling); R3 exactly, on every column (a column is scanned until a street cell "
                                  "sees it from its floor)",
                       statistic="the unseen fraction of V_free, 1 - the order-1 street ceiling, by the sweep and by R3",
                       test="none: an existence on one map, by both models",
                       decision=(("both models leave > 0 unseen", "reproduced"),
                                 ("both see everything", "not reproduced"),
                                 ("the models disagree", "inconclusive")),
                       rule="repro.analyses.examples:rooftop_status")),
        ClaimSpec("spaced-out", "Section 3.1 (\"the condition w_{i+1} <= w_i incentivizes the algorithm to produce "
                  "spaced out sensors\")", "statistics over maps",
                  "Algorithm 1's sensors stand further apart with non-increasing weights (1, 1/2, 1/4) than with "
                  "constant ones (1, 1, 1): the per-map ratio of the median nearest-neighbour distances above "
                  "spacing_ratio (one-sided Wilcoxon signed-rank test at the profile's alpha); too few untied maps "
                  "is inconclusive",
                  Plan(hypothesis="with non-increasing weights Algorithm 1 prefers lower-order visibility and spreads "
                                  "its sensors out: the median nearest-neighbour distance between its sensors is "
                                  "larger than with constant weights, per-map ratio above {spacing_ratio}",
                       contrary="the ratio's location at or below {spacing_ratio}: no more spread out",
                       population="the first notebooks.examples.spacing_maps of the study's maps that have a building "
                                  "(its seeds, size and scale: the paper's kind of map), Algorithm 1 (the examples' "
                                  "eps, placement seed 0, street sensors) to notebooks.examples.spacing_sensors "
                                  "sensors with each weighting; a map where a run saturates before that is left out",
                       statistic="per map, the log of the ratio of the median nearest-neighbour distances (cells, "
                                 "between cell centres), (1, 1/2, 1/4) over (1, 1, 1)",
                       test="one-sided Wilcoxon signed-rank test of the log ratio against log({spacing_ratio}) at "
                            "alpha = {alpha}",
                       mde="repro.analyses.inference.mde_signed_rank at the untied maps, one-sided, 80% power: "
                           "0.90 standard deviations of the log ratio at 8 maps (the default profile's)",
                       validity=("at least {min_untied} untied maps (fewer cannot reach alpha): inconclusive",),
                       decision=(("the one-sided test rejects: further apart with non-increasing weights",
                                  "reproduced"),
                                 ("the test the other way rejects: closer with non-increasing weights",
                                  "not reproduced"),
                                 ("neither rejects, or fewer than {min_untied} untied maps", "inconclusive")),
                       rule="repro.analyses.examples:spacing_status")),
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
                  "greedy with the D_+ network needs fewer sensors for 90% than with the D_0 network (one-sided "
                  "Wilcoxon signed-rank tests on paired maps at the profile's alpha); first, both networks must "
                  "beat a random pick (their held-out hit rate's 95% lower bound above chance_factor x a random "
                  "pick's) and enough maps must be untied, else inconclusive; significantly fewer is reproduced (at "
                  "reduced scale below half the paper's data or parameters); significantly more is contrary (not "
                  "reproduced, or contrary at reduced scale); no significant difference either way is inconclusive (low "
                  "power is not evidence against the claim)",
                  plan=Plan(
                      hypothesis="Algorithm 1 choosing by the D_+ network needs fewer sensors for 90% order-3 "
                                 "coverage than choosing by the D_0 network, on the same maps",
                      contrary="the D_+ network needs more sensors (the one-sided test the other way rejects)",
                      population="the study's maps (placement seed 0, street sensors), never trained on: drawn as "
                                 "the datasets' maps are, from the same generator with other seeds; the paper does "
                                 "not state the maps it compared the networks on",
                      statistic="per map, sensors for 90% with D_+'s network minus with D_0's (a map not reached "
                                "counts as max_sensors + 1); its Hodges-Lehmann location is reported",
                      test="one-sided Wilcoxon signed-rank tests on the paired maps, H1: D_+ fewer, and H1: D_+ "
                           "more, each at {alpha}; ties dropped",
                      mde="repro.analyses.inference.mde_signed_rank at the untied maps, one-sided, in standard "
                          "deviations of the per-map differences",
                      validity=("both networks valid: the one-sided 95% Clopper-Pearson lower bound of the share of "
                                "validation samples (maps neither trained on) whose argmax lies in Algorithm 1's "
                                "(1 - val_eps) choice set exceeds {chance_factor} x a random pick's expected share "
                                "on the same samples; else inconclusive, with the rates in the row",
                                "at least {min_untied} untied maps (fewer cannot reach {alpha}); else inconclusive"),
                      decision=(("a network fails the hit-rate check, or fewer than {min_untied} untied maps",
                                 "inconclusive"),
                                ("D_+ fewer (p < {alpha}), at half the paper's scale or more", "reproduced"),
                                ("D_+ fewer (p < {alpha}), below half the paper's scale (data or parameters)",
                                 "reproduced at reduced scale"),
                                ("D_+ more (p < {alpha}), at half the paper's scale or more", "not reproduced"),
                                ("D_+ more (p < {alpha}), below half the paper's scale", "contrary at reduced scale"),
                                ("neither test rejects: a difference neither shown nor ruled out", "inconclusive")),
                      rule="repro.analyses.surrogate:dplus_status")),
        ClaimSpec("surrogate-example", "Figure 6", "single example map",
                  "within 10 percentage points of 57% at 20 sensors, and within 25% of 47 sensors for 90% (the "
                  "examples' one rule), reproduced at reduced scale below half the paper's data or parameters; 90% "
                  "never reached is contrary; inconclusive when the D_+ network does not beat a random pick",
                  plan=Plan(
                      hypothesis="on a map of the paper's kind, Algorithm 1 choosing by the D_+ network reaches 57% "
                                 "order-3 coverage at 20 sensors and 90% at 47",
                      contrary="90% is never reached within max_sensors",
                      population="the reports' one example map (not the paper's, which is not published); the "
                                 "study's maps place the paper's numbers among many",
                      statistic="order-3 coverage (%) at 20 sensors; sensors for 90%",
                      test="none (one map): the examples' one rule, within 10 percentage points for a coverage and "
                           "within 25% for a count of sensors",
                      validity=("the D_+ network valid: its held-out hit rate's one-sided 95% lower bound exceeds "
                                "{chance_factor} x a random pick's; else inconclusive, with the rates in the row",),
                      decision=(("the D_+ network fails the hit-rate check", "inconclusive"),
                                ("both numbers within the rule, at half the paper's scale or more", "reproduced"),
                                ("both numbers within the rule, below half the paper's scale",
                                 "reproduced at reduced scale"),
                                ("90% never reached, at half the paper's scale or more", "not reproduced"),
                                ("90% never reached, below half the paper's scale", "contrary at reduced scale"),
                                ("otherwise (a number outside the rule)", "differs")),
                      rule="repro.analyses.surrogate:example_rule")),
        ClaimSpec("surrogate-scale", "Section 3.4 (data sets, training); Appendix B (network)", "assumption",
                  "none: our datasets' samples, the network's parameters and its epochs against the paper's, as "
                  "ratios (the scale every network row is judged at)",
                  plan=Plan(
                      hypothesis="none: the scale the network rows are judged at, measured",
                      contrary="none (measured, not judged)",
                      population="the three datasets and their networks as trained in this profile",
                      statistic="samples per dataset and per network, parameters and epochs, each over the paper's",
                      test="none",
                      decision=(("measured: the ratios to the paper's samples, parameters and epochs", "assumption"),),
                      rule="repro.analyses.surrogate:scale_status")),
        ClaimSpec("surrogate-weights", "Section 3.4 (\"allows for different weights w_1,...,w_3 without "
                  "retraining\")", "implementation check",
                  "the gain rebuilt from the stored V_i labels with other weights equals the exact gain with those "
                  "weights, to float32 rounding, on every sample checked",
                  plan=Plan(
                      hypothesis="sum_i w_i V_i of the stored labels equals f_k^w(P + x) - f_k^w(P) computed from the "
                                 "definition, for weights other than the labels'",
                      contrary="one checked gain differs by more than the float32 bound, or a stored sample is not "
                               "what it claims to be (its map and Psi rebuilt from its sensor set differ)",
                      population="stored samples of D_0 and D_eps drawn with a fixed seed, masked cells of each",
                      statistic="|rebuilt - exact| per cell and weight vector, against (N + 1) 2^-24 sum_i w_i |V_i|",
                      test="none (an identity, checked on every drawn cell)",
                      decision=(("nothing checked", "inconclusive"),
                                ("every error within its bound and every sample consistent", "reproduced"),
                                ("an error beyond its bound, or a sample inconsistent", "not reproduced")),
                      rule="repro.analyses.surrogate:weights_status")),
        ClaimSpec("surrogate-weights-net", "Section 3.4 (\"allows for different weights w_1,...,w_3 without "
                  "retraining\")", "single example map",
                  "greedy choosing by the D_+ network's V channels recombined with each other weight needs within "
                  "25% of exact Algorithm 1's sensors for 90% with the same weights (the examples' rule; reproduced "
                  "at reduced scale below half the paper's scale); more than twice as many, or 90% never reached, is "
                  "contrary (not reproduced, or contrary at reduced scale); in between differs; inconclusive when "
                  "the D_+ network does not beat a random pick",
                  plan=Plan(
                      hypothesis="the D_+ network's V channels recombined with other weights choose as well as the "
                                 "exact gain with those weights: within 25% of its sensors for 90%",
                      contrary="more than twice the exact count, or 90% never reached, for some weight",
                      population="the reports' one example map; weights (1, 1, 1) and (1, 0, 0)",
                      statistic="per weight, sensors for 90% with the network and with exact Algorithm 1",
                      test="none (one map): the examples' 25% rule for a count of sensors",
                      validity=("the D_+ network valid: its held-out hit rate's one-sided 95% lower bound exceeds "
                                "{chance_factor} x a random pick's; else inconclusive, with the rates in the row",
                                "every exact run reaches 90% (else nothing to compare with: inconclusive)"),
                      decision=(("the D_+ network fails the hit-rate check, or an exact run never reaches 90%",
                                 "inconclusive"),
                                ("every weight within 25%, at half the paper's scale or more", "reproduced"),
                                ("every weight within 25%, below half the paper's scale", "reproduced at reduced scale"),
                                ("some weight beyond twice the exact count or never reached, at half the paper's "
                                 "scale or more", "not reproduced"),
                                ("some weight beyond twice or never reached, below half the paper's scale",
                                 "contrary at reduced scale"),
                                ("otherwise (between 25% and twice)", "differs")),
                      rule="repro.analyses.surrogate:weights_net_status")),
        ClaimSpec("timing", "Section 4", "timing",
                  "the paper-size network's forward pass (its best form on this machine) is at least half the "
                  "paper's 18x faster than the brute-force exact G_k over every candidate (a fresh sweep per "
                  "candidate, no stored table) on the same machine: 9x or more; differs from 2x to 9x; not "
                  "reproduced below 2x; the median of three rounds, inconclusive when the rounds reach both 9x and "
                  "under 2x; every other pair (the trained network; streamed, table read, table with its build) is "
                  "shown, not judged, with the hardware",
                  plan=Plan(
                      hypothesis="the network's forward pass is about {timing_factor}x faster than a brute-force G_k "
                                 "(the paper: 1.44 s on 24 CPU cores against 0.08 s on a V100)",
                      contrary="the forward pass is less than 2x faster than the brute force, or slower",
                      population="one map of the surrogate's size (the paper's 128^2 in the default profile), 10 "
                                 "random street sensors placed; the paper's network configuration (untrained: the "
                                 "time does not depend on the weights) and the brute force, both on the machine at "
                                 "hand, its hardware stated",
                      statistic="brute-force seconds (every candidate: a fresh sweep and f_k(P + x) - f_k(P)) over "
                                "the paper-size network's best forward pass (CPU or GPU, float32 or channels_last + "
                                "bf16), per round of measurements",
                      test="none (a timing): the median of three rounds, each a median of repeated runs",
                      validity=("the rounds agree: not both at least half of {timing_factor}x and under 2x (else the "
                                "machine's load decided: inconclusive)",),
                      decision=(("the rounds reach both half of {timing_factor}x and under 2x, or nothing timed",
                                 "inconclusive"),
                                ("median speed-up at least half of {timing_factor}x", "reproduced"),
                                ("median speed-up from 2x to under half of {timing_factor}x", "differs"),
                                ("median speed-up below 2x", "not reproduced")),
                      rule="repro.analyses.surrogate:timing_status")),
    )),
    AnalysisSpec("geometry", "Geometry of the training data (Figure 7)", "synthetic", "all",
                 inputs=("surrogate_tables", "surrogate_data", "surrogate_models"),
                 config={"max_sensors": "study.max_sensors"}, claims=(
        ClaimSpec("geometry", "Figure 7; Section 4.3", "statistics over maps",
                  "on the held-out view (the frame from half of D_+, every dataset's samples from outside it), "
                  "D_+'s bootstrap 95% intervals lie above D_0's for both the effective rank and the tail energy "
                  "of the projections' variances; an interval below D_0's (and none above) is contrary (not "
                  "reproduced, or contrary at reduced scale below half the paper's samples); overlapping intervals "
                  "are not reproduced at the paper's scale, inconclusive below half of it; the paper's own view "
                  "and the labels' are descriptive", plan=Plan(
            hypothesis="in the principal frame of D_+, samples of D_+ spread over more directions than samples of "
                       "D_0: on the held-out view both the tail energy (the share of the projected variance beyond "
                       "the paper's 11,000-th of 24,697 components, the same fraction of our frame's rank) and the "
                       "effective rank (exp of the entropy of the normalized variances) are larger for D_+",
            contrary="D_0's interval lies above D_+'s on one measure (or both) and D_+'s above D_0's on neither: "
                     "D_0 is the fuller one",
            population="the profile's datasets: D_0 (Algorithm 1 runs, eps = 0), D_eps (eps > 0) and D_+ (all of "
                       "D_eps and the paper's share of D_0) on the generator's maps, their own map seeds; the frame "
                       "is built from a seeded random half of D_+ and X samples are drawn uniformly from each "
                       "dataset outside that half. The paper's view (frame = all of D_+, its own samples projected) "
                       "favours a dataset with samples outside the frame (a sample of the frame's data has no "
                       "energy beyond its span's weakest directions), so it and the labels' view are shown as "
                       "descriptive only",
            statistic="tail energy and effective rank of the sorted variances of the X projections per dataset",
            test="percentile bootstrap over the X drawn samples (n_boot resamples, seeded): 95% intervals of each "
                 "measure per dataset; D_+ fuller on a measure when its interval lies entirely above D_0's "
                 "(two disjoint 95% intervals: a difference at about the 0.006 level, two-sided; the intervals' "
                 "level is fixed at 95%, not the profile's alpha); the claim needs both measures "
                 "(intersection-union)",
            family="",
            mde="not computed: the widths of the intervals, in the row, are the differences they resolve",
            validity=("at least 2 samples of D_+ and of D_0 drawn outside the held-out frame (a variance and its "
                      "bootstrap need two), else inconclusive",),
            decision=(
                ("D_+'s intervals above D_0's on both measures, D_+ at half the paper's 24,697 samples or more",
                 "reproduced"),
                ("D_+'s intervals above D_0's on both measures, D_+ below half the paper's samples",
                 "reproduced at reduced scale"),
                ("D_0's interval above D_+'s on a measure and D_+'s above on neither, at half the paper's samples "
                 "or more; or the intervals overlap at that scale (the claimed effect did not show)",
                 "not reproduced"),
                ("D_0's interval above D_+'s on a measure and D_+'s above on neither, below half the paper's "
                 "samples", "contrary at reduced scale"),
                ("the intervals overlap (or D_+ above on one measure only) below half the paper's samples; or "
                 "fewer than 2 samples of a dataset outside the frame", "inconclusive"),
            ),
            rule="repro.analyses.geometry:geometry_status")),
    )),
    AnalysisSpec("calibration", "Calibration: the map scale the paper leaves open", "synthetic and real", "all",
                 inputs=("calibration_tables",),
                 config={"maps_needed": "=maps_needed", **{key: f"calibration.{key}" for key in (
                     "crops", "n_maps", "map_size", "map_seed", "max_sensors", "sensitivity_maps")}}, claims=(
        ClaimSpec("map-scale", "Section 4 (128 x 128 grid; scale not stated)", "assumption",
                  "none: the crop (metres per cell) whose results fit the paper's numbers best is inferred"),
        ClaimSpec("map-scale-real", "Section 3.4 (Massachusetts footprints)", "assumption",
                  "none: the same inference on real footprints"),
        ClaimSpec("synthetic-vs-real", "Section 3.4 (Massachusetts footprints)", "assumption",
                  "none: not a claim of the paper; whether our synthetic maps stand in for real footprints at the chosen "
                  "scale is measured (Algorithm 1's sensors for 90% on both, the calibration's rule in its note), not "
                  "judged; the study report compares each population's building statistics with the paper's dataset"),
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
