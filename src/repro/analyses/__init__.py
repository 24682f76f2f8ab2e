"""The analyses: one registry of the reports, the notebook each runs, and the claims of the paper
each one checks.

Every claim row of the claims table comes from here for what does not depend on a run: where the
paper makes the claim, its class, and the criterion its status is judged by, in words. The
notebooks compute the reproduced value and the status; :func:`repro.report.claim` joins the two,
so a claim that is not registered cannot be written, and the index can show every registered
claim, run or not. The workflow (``rules/common.smk``) takes its list of analyses from here.

This module holds data only (no numerics): :mod:`repro.report` imports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["CLASSES", "ClaimSpec", "AnalysisSpec", "ANALYSES", "REGISTRY", "claim_spec", "analysis_of"]

#: The classes of claims, and what each means (the index's legend).
CLASSES = {
    "theory": "a proposition, theorem or table of the paper checked by computation (no sampled maps needed)",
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
    """One report: ``name`` (its notebook ``notebooks/<name>.ipynb``, its page ``<name>.html``),
    ``title``, ``maps`` (where its maps come from, by default, for its claim rows), ``threads``
    (``"all"``: the rule gets the profile's threads, it times kernels or runs them in parallel;
    1: it shares the machine) and the claims it checks."""

    name: str
    title: str
    maps: str
    threads: str | int
    claims: tuple[ClaimSpec, ...] = field(default_factory=tuple)
    in_all: bool = True  # a target of `snakemake -j2` (the calibration has targets of its own)


_ALPHA = "Wilcoxon signed-rank test on paired maps at the profile's alpha"

ANALYSES = (
    AnalysisSpec("visibility", "Visibility: Figures 1-3, and how exact the sweep is", "synthetic", 1, (
        ClaimSpec("visibility-model", "Section 2; DESIGN.md", "assumption",
                  "none: the visibility model is fixed by DESIGN.md (point-sampled terrain, the single-pass "
                  "sweep); its difference from the sight-line reference R3 is measured"),
    )),
    AnalysisSpec("bounds", "Bounds: Propositions 3.1-3.2, the efficiency table and Theorem 3.1", "synthetic", 1, (
        ClaimSpec("prop-monotone", "Proposition 3.1", "theory",
                  "no violation of f_k(A) <= f_k(B) for A within B, in random pairs, on the production kernels"),
        ClaimSpec("prop-submodular", "Proposition 3.2", "theory",
                  "no violation of G_k(z, A) >= G_k(z, B) for A within B with non-increasing weights"),
        ClaimSpec("bound-table", "Section 3.2, table of f_k(P_n)/f_k(P*_l)", "theory",
                  "1 - e^{-(1 - eps)} equals the table's values to 4 decimals"),
        ClaimSpec("bound-theorem", "Theorem 3.1", "theory",
                  "greedy's f_k(P_n) >= (1 - e^{-(1-eps) n/l}) f_k(P*_l) for every n, l checked, against the "
                  "proven optimum of an exact integer program on small maps"),
    )),
    AnalysisSpec("examples", "Examples: Figures 4, 5 and 8 on one map", "synthetic", "all", (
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
    AnalysisSpec("study", "Study: every method on the sampled maps (Figures 9-11)", "synthetic", 1, (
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
    )),
    AnalysisSpec("surrogate", "Surrogate: the learned gain functions (Section 4.3, Figure 6)", "synthetic", "all", (
        ClaimSpec("surrogate-dplus", "Section 4.3", "statistics over maps",
                  f"greedy with the D_+ network needs fewer sensors for 90% than with the D_0 network ({_ALPHA})"),
        ClaimSpec("surrogate-example", "Figure 6", "single example map",
                  "within 10 percentage points of 57% at 20 sensors, and within 25% of 47 sensors for 90% (the "
                  "examples' one rule)"),
        ClaimSpec("timing", "Section 4", "timing",
                  "the network's forward pass (its best form on this machine) is faster than the best exact path "
                  "to G_k on the same machine (streamed sweeps, or a stored table); differs when it beats only "
                  "the streamed brute force"),
    )),
    AnalysisSpec("geometry", "Geometry of the training data (Figure 7)", "synthetic", "all", (
        ClaimSpec("geometry", "Figure 7; Section 4.3", "statistics over maps",
                  "D_+'s bootstrap 95% intervals lie above D_0's for both the effective rank and the tail energy "
                  "of the singular values"),
    )),
    AnalysisSpec("calibration", "Calibration: the map scale the paper leaves open", "synthetic and real", "all", (
        ClaimSpec("map-scale", "Section 4 (128 x 128 grid; scale not stated)", "assumption",
                  "none: the crop (metres per cell) whose results fit the paper's numbers best is inferred"),
        ClaimSpec("map-scale-real", "Section 4 (Massachusetts footprints)", "assumption",
                  "none: the same inference on real footprints"),
        ClaimSpec("synthetic-vs-real", "Section 4 (Massachusetts footprints)", "assumption",
                  "none: the synthetic maps against real footprints at the chosen scale, measured"),
    ), in_all=False),
)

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
