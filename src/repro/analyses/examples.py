"""The examples report: Algorithm 1 and Algorithm 2 on one map (the paper's Figures 4 and 5), and
the free space no street sensor can see (its Figure 8).

Everything the report ``notebooks/examples.ipynb`` shows is computed and drawn here; the
notebook only passes its parameters and displays what these functions return.

- :func:`load_map` reads the workflow's map (``repro map`` output) or samples one from a seed,
  and says where it came from (:meth:`ExampleMap.describe`).
- :func:`compute` runs both algorithms to the target, reads them at the paper's snapshot counts
  (10 and 9 sensors) and measures the street ceiling by the sweep and by the sight-line reference
  R3 (:func:`r3_ceiling_psi1`): an :class:`Examples`.
- :func:`spacing` runs Algorithm 1 with non-increasing and with constant weights on a few of the
  study's maps and measures how spread out its sensors are (Section 3.1's "spaced out sensors"):
  a :class:`Spacing`, judged by :func:`spacing_status`.
- :func:`snapshot_figure`, :func:`coverage_figure`, :func:`rooftop_figure` draw the matplotlib
  figures (each returns a :class:`matplotlib.figure.Figure` that is not registered with pyplot);
  :func:`view_3d` builds the interactive plotly view.
- :func:`claim_rows` judges the paper's numbers by :data:`repro.analyses.claims.EXAMPLE_RULE`,
  the order-1 words of Sections 4.1 and 4.2 by :func:`majority_order1_status` and
  :func:`covered_order1_status`, and the rooftop claim by :func:`rooftop_status`; :func:`claims`
  applies them to an :class:`Examples` (and :func:`spacing_claim` to a :class:`Spacing`).

Units: map rows and columns are cells; heights are domain units (the map's side is 1, the top of
the domain is ``top``, 1 by default); coverages are fractions of the free volume V_free unless a
name ends in ``_pct``.
"""

from __future__ import annotations

import dataclasses
import re
import time
from dataclasses import dataclass, field

import numpy as np

from repro.analyses.plots import new_figure as _figure
from repro.analyses import method_label
from repro.analyses.claims import EXAMPLE_RULE, claim, example_status, fmt, seed_ranges
from repro.engine.objective import ceiling_psi, cell_area, default_weights, free_volume
from repro.maps.environments import sample_environment, validate_heights
from repro.base.errors import ReproError
from repro.placement.problem import Placement, Problem, place
from repro.analyses.plots import OBSTACLE, draw_buildings_3d, draw_coverage_curves, draw_order, order_at_height, \
    order_vertical_slice
from repro.engine.viewsheds import r3_ceiling_psi1, viewshed
from repro.analyses.inference import mde_signed_rank, signed_rank, verdict_directional

__all__ = ["PaperExample", "PAPER", "PAPER_TARGET", "METHODS", "REPORT", "ExampleMap", "load_map", "RunAt", "Examples",
           "compute", "coverage_at_count", "slice_row", "hidden_depth", "hidden_fraction", "summary_table",
           "summary_text", "rooftop_text", "snapshot_figure", "snapshots", "coverage_figure", "rooftop_figure",
           "view_3d", "order_of_points", "RunNumbers", "coverage_verdict", "count_verdict",
           "claim_rows", "claims", "run_view_3d", "rooftop", "percentile_of", "study_values", "PAPER_NUMBERS",
           "percentile_table", "scale_conflict_text", "facts", "my_numbers", "r3_ceiling_psi1", "rooftop_status",
           "MAJORITY_PCT", "COVERED_PCT", "TOLERANCE_PCT", "majority_order1_status", "covered_order1_status",
           "FIRST_ORDER_IDS", "ORDER1_CLAIMS", "order1_shares", "SPACING_WEIGHTS", "Spacing", "nearest_neighbour_median", "spacing",
           "spacing_status", "spacing_frame", "spacing_text", "spacing_figure", "spacing_claim"]

REPORT = "examples.html"

#: The target the paper's example counts are for: 90% order-3 coverage.
PAPER_TARGET = 0.9


@dataclass(frozen=True)
class PaperExample:
    """One of the paper's example runs: its figure, the method that reproduces it, the snapshot
    count ``n_early`` with its order-3 coverage ``coverage_early_pct`` (%), and the sensors
    ``n_target`` it needed for :data:`PAPER_TARGET`; the caption's words."""

    figure: str
    method: str
    n_early: int
    coverage_early_pct: float
    n_target: int
    words_early: str
    words_target: str


#: The paper's two example runs (Figures 4 and 5), by placement method.
PAPER = {
    "lazy": PaperExample("Figure 4", "lazy", 10, 45.0, 24,
                         "Algorithm 1. Left: 10 sensors places, 45% order 3 coverage.",
                         "Right: 24 sensors places, 90% order 3 coverage."),
    "parallel": PaperExample("Figure 5", "parallel", 9, 43.0, 18,
                             "Algorithm 2 Left: 9 sensors placed, 43% order 3 coverage.",
                             "Right: 18 sensors places, 90% order 3 coverage."),
}
#: Algorithm 1 (lazy greedy with the exact G_k) and Algorithm 2 (k parallel G_1 runs).
METHODS = tuple(PAPER)


def _mathtext(label: str) -> str:
    """A printed method label for matplotlib: ``G_k`` as mathtext ``$G_k$``, `` x `` as a times sign."""
    return re.sub(r"G_(\w)", r"$G_\1$", label).replace(" x ", " × ")


def _html(label: str) -> str:
    """A printed method label for plotly (HTML subscripts)."""
    return re.sub(r"G_(\w)", r"G<sub>\1</sub>", label).replace(" x ", " × ")


# ---------------------------------------------------------------------------------------------
# The map
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ExampleMap:
    """The example map and where it came from.

    ``heights``: (M, N) float64, obstacle tops in domain units (0 = street). ``source``: the
    environment source (``"synthetic"`` or ``masks:DIR``...). ``seed``: the seed it was sampled
    from (None: not stated; for a file whose ``checked`` is False, the stated one, which is wrong).
    ``crop_px``: source pixels (1 m) per side of the crop (None: not known). ``path``: the file it
    was read from (None: sampled here). ``checked``: for a file, whether sampling ``seed`` again
    gave the same heights (None: not checked; ``why_unchecked`` says why).
    ``first_seed``, ``min_building_fraction``: how a sampled map's seed was chosen (the first seed
    from ``first_seed`` on whose map has that building fraction).
    """

    heights: np.ndarray
    source: str
    seed: int | None
    crop_px: int | None = None
    path: str | None = None
    checked: bool | None = None
    first_seed: int | None = None
    min_building_fraction: float | None = None
    why_unchecked: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.heights.shape)

    @property
    def building_fraction(self) -> float:
        return float(np.mean(self.heights > 0))

    @property
    def metres_per_cell(self) -> float | None:
        """Metres of the source footprints per cell (1 m per source pixel), None when the crop is unknown."""
        return None if self.crop_px is None else self.crop_px / max(self.shape)

    def short(self) -> str:
        """Source and seed, for a claim row's ``maps``: ``synthetic, seed 7``."""
        if self.seed is None or self.checked is False:
            return f"{self.source}, seed unknown"
        return f"{self.source}, seed {self.seed}"

    def describe(self) -> str:
        """One line for the report's header: source, seed (and how it was chosen or checked), size, scale."""
        m, n = self.shape
        gen = "the synthetic generator (repro.maps.environments.sample_environment)" if self.source == "synthetic" \
            else f"source {self.source}"
        scale = f"{m} x {n} cells"
        if self.crop_px is not None and (self.path is None or self.checked):
            scale += f", a crop of {self.crop_px} px at 1 m per px ({self.metres_per_cell:g} m per cell)"
        if self.path is None:
            how = f"seed {self.seed}"
            if self.first_seed is not None and self.seed != self.first_seed:
                how += (f" (the first seed from {self.first_seed} whose map has at least "
                        f"{100 * self.min_building_fraction:g}% building cells)")
            return f"one map sampled here by {gen}, {how}; {scale}"
        if self.seed is None:
            return f"one map from the file {self.path}; source {self.source} as stated, seed not stated; {scale}"
        if self.checked:
            return (f"one map from the file {self.path}: {gen}, seed {self.seed} (checked: sampling seed "
                    f"{self.seed} again gives these heights bit for bit); {scale}")
        if self.checked is False:
            return (f"one map from the file {self.path}; stated: {self.source}, seed {self.seed}, crop "
                    f"{self.crop_px} px, but sampling that gives other heights: its seed is unknown; {scale}")
        why = f": {self.why_unchecked}" if self.why_unchecked else ""
        return (f"one map from the file {self.path}; {self.source}, seed {self.seed} as stated (not checked{why}); "
                f"{scale}")


def load_map(map_path=None, map_size: int = 48, crop_px: int | None = 96, seed: int | None = 7,
             min_building_fraction: float = 0.1, map_source: str = "synthetic", max_tries: int = 500) -> ExampleMap:
    """The example map.

    With ``map_path`` (a ``.npy`` of ``repro map``): its heights; ``map_source``, ``seed`` and
    ``crop_px`` are what the workflow says it was made with (``repro map --seed --source
    --crop-px``), and the map is sampled again from them to check it (:attr:`ExampleMap.checked`:
    a map that does not match has an unknown seed). Without: the map of the first seed from
    ``seed`` on (at most ``max_tries``) whose ``map_size``-cell map from ``map_source`` (a crop of
    ``crop_px`` px) has at least ``min_building_fraction`` building cells.
    """
    if map_path:
        h = validate_heights(np.load(map_path))
        checked, why = None, ""
        if seed is not None and crop_px is not None:
            try:
                env = sample_environment(h.shape[0], int(seed), map_source, crop_px=int(crop_px))
                checked = bool(env.heights.shape == h.shape and np.array_equal(env.heights, h))
            except (ReproError, OSError) as err:
                why = str(err)
        elif seed is not None:
            why = "crop_px not given"
        return ExampleMap(h, map_source, None if seed is None else int(seed),
                          None if crop_px is None else int(crop_px), str(map_path), checked, why_unchecked=why)
    if seed is None:
        raise ReproError("a sampled example map needs a seed")
    for s in range(int(seed), int(seed) + int(max_tries)):
        env = sample_environment(map_size, s, map_source, crop_px=crop_px)
        if env.building_fraction >= min_building_fraction:
            return ExampleMap(env.heights, map_source, s, int(env.meta["crop_px"]), None, None, int(seed),
                              float(min_building_fraction))
    raise ReproError(f"no seed in {seed}..{seed + max_tries - 1} gives a {map_size}-cell map with at least "
                     f"{100 * min_building_fraction:g}% building cells")


# ---------------------------------------------------------------------------------------------
# The runs
# ---------------------------------------------------------------------------------------------


@dataclass
class RunAt:
    """One algorithm on the map: ``run`` placed to the target; ``early`` the same run read at the
    paper's snapshot count (``run`` itself, or the run extended with target 1 when it met the
    target with fewer sensors: the same seed gives the same first sensors); ``n_early`` the
    sensors in that snapshot (fewer than the paper's only when coverage saturated);
    ``coverage_early``: order-k fraction of V_free after ``n_early`` sensors; ``gs``: (row, col)
    -> viewshed g (M, N) float64 of each sensor of either run."""

    method: str
    paper: PaperExample
    run: Placement
    early: Placement
    n_early: int
    coverage_early: float
    extended: bool
    gs: dict = field(default_factory=dict, repr=False)

    @property
    def label(self) -> str:
        return method_label(self.method)

    def needed(self, target: float = PAPER_TARGET) -> int | None:
        """Sensors needed for order-k coverage >= ``target`` (None: not reached)."""
        return self.run.sensors_needed(target)

    def viewsheds(self, sensors) -> list[np.ndarray]:
        return [self.gs[tuple(s)] for s in sensors]


@dataclass
class Examples:
    """What the report shows. ``map``; the parameters ``k``, ``eps``, ``target``, ``max_sensors``,
    ``place_seed``; ``runs``: method -> :class:`RunAt`; ``n_candidates`` (street cells);
    ``ceiling``: (k,) order-1..k coverage of every street cell at once (fractions of V_free);
    ``hidden``: (M, N) float64 depth (domain units) of the free space above each column that no
    street cell sees (the sweep); ``hidden_r3``: the same by the sight-line reference R3
    (:func:`r3_ceiling_psi1`; None: not measured); ``row``, ``z``: the slice (map row, height in
    domain units) every snapshot shows; ``seconds``: wall time of both runs; ``r3_seconds``: of
    the R3 ceiling."""

    map: ExampleMap
    k: int
    eps: float
    target: float
    max_sensors: int
    place_seed: int
    runs: dict
    n_candidates: int
    ceiling: np.ndarray
    hidden: np.ndarray
    row: int
    z: float
    top: float = 1.0
    seconds: float = 0.0
    hidden_r3: np.ndarray | None = None
    r3_seconds: float = 0.0

    @property
    def hidden_fraction(self) -> float:
        """Fraction of V_free that no street sensor sees (order 1), from :attr:`hidden`."""
        return hidden_fraction(self.hidden, self.map.heights, self.top)

    @property
    def hidden_fraction_r3(self) -> float | None:
        """The same by R3, from :attr:`hidden_r3` (None: not measured)."""
        return None if self.hidden_r3 is None else hidden_fraction(self.hidden_r3, self.map.heights, self.top)


def coverage_at_count(problem: Problem, run: Placement, method: str, n: int, eps: float, seed: int) -> Placement:
    """``run`` read at ``n`` sensors: itself when it has at least ``n``, else the same method and
    seed rerun with target 1 and at most ``n`` sensors (fewer only if coverage saturates)."""
    if run.n_sensors >= n or run.stop_reason != "target":
        return run
    return place(problem, method, eps=eps, target=1.0, max_sensors=n, seed=seed)


def slice_row(heights) -> int:
    """The map row the snapshots slice: of the middle half of the rows (``M // 4`` to ``M - M // 4``,
    so that the slice's plane stands inside the 3D view), the one with the most building volume
    (sum of heights); the first of equals."""
    vol = np.asarray(heights, dtype=float).sum(axis=1)
    lo, hi = len(vol) // 4, len(vol) - len(vol) // 4
    return lo + int(np.argmax(vol[lo:hi]))


def hidden_depth(ceiling_psi1, heights) -> np.ndarray:
    """Depth (domain units) of the free space above each column that no candidate sees: the
    ceiling's Psi_1 (lowest height any candidate sees, (M, N)) less the obstacle top, >= 0."""
    h32 = np.asarray(heights, dtype=np.float32).astype(np.float64)  # Psi holds float32 values
    return np.maximum(np.asarray(ceiling_psi1, dtype=np.float64) - h32, 0.0)


def hidden_fraction(depth, heights, top: float = 1.0) -> float:
    """The unseen volume ``dx^2 * sum(depth)`` as a fraction of V_free (DESIGN.md's measure)."""
    d = np.asarray(depth, dtype=np.float64)
    return float(cell_area(d.shape) * d.sum() / free_volume(heights, top))


def compute(ex_map: ExampleMap, k: int = 3, eps: float = 0.01, target: float = 0.9, max_sensors: int = 200,
            place_seed: int = 0, row: int | None = None, z: float = 0.25, top: float = 1.0,
            r3: bool = True) -> Examples:
    """Both algorithms on ``ex_map`` with street sensors at height 0 (see :class:`Examples`).
    ``row``: the map row of the snapshots' vertical slice (None: :func:`slice_row`); ``z``: the
    height of their horizontal slice (domain units); ``r3``: measure the street ceiling by R3
    too (:func:`r3_ceiling_psi1`, every street cell a sensor)."""
    h = ex_map.heights
    if row is None:
        row = slice_row(h)
    if not 0 <= int(row) < h.shape[0]:
        raise ReproError(f"slice row must be in 0..{h.shape[0] - 1}, got {row!r}")
    if not 0 < z < top:
        raise ReproError(f"slice height must be in (0, {top:g}), got {z!r}")
    t0 = time.perf_counter()
    pr = Problem.build(h, k, top=top)
    runs = {}
    for method, paper in PAPER.items():
        run = place(pr, method, eps=eps, target=target, max_sensors=max_sensors, seed=place_seed)
        early = coverage_at_count(pr, run, method, paper.n_early, eps, place_seed)
        n_early = min(paper.n_early, early.n_sensors)
        cov = float(early.coverage[n_early - 1][-1]) if n_early else 0.0
        runs[method] = RunAt(method, paper, run, early, n_early, cov, early is not run)
    seconds = time.perf_counter() - t0
    for r in runs.values():
        for s in list(r.run.sensors) + list(r.early.sensors[:r.n_early]):
            if tuple(s) not in r.gs:
                r.gs[tuple(s)] = viewshed(h, s, pr.sensor_height)
    cpsi = ceiling_psi(h, pr.candidates, 1, top, pr.sensor_height, table=pr.table)
    hidden_r3, r3_seconds = None, 0.0
    if r3:
        t1 = time.perf_counter()
        hidden_r3 = np.maximum(r3_ceiling_psi1(h, pr.candidates, pr.sensor_height, top) - h, 0.0)
        r3_seconds = time.perf_counter() - t1
    return Examples(ex_map, int(k), float(eps), float(target), int(max_sensors), int(place_seed), runs,
                    len(pr.candidates), np.asarray(pr.ceiling), hidden_depth(cpsi[0], h), int(row), float(z),
                    float(top), seconds, hidden_r3, r3_seconds)


# ---------------------------------------------------------------------------------------------
# Tables and text
# ---------------------------------------------------------------------------------------------


def summary_table(ex: Examples):
    """One row per algorithm: the paper's numbers beside ours (a pandas DataFrame of strings)."""
    import pandas as pd

    rows = {}
    for m, r in ex.runs.items():
        p, n = r.paper, r.needed()
        rows[r.label] = {
            "paper's figure": p.figure,
            "snapshot (sensors)": str(r.n_early),
            f"order-{ex.k} coverage there: paper": f"{p.coverage_early_pct:.0f}%",
            f"order-{ex.k} coverage there: ours": f"{100 * r.coverage_early:.1f}%"
                                                 + (" (run continued)" if r.extended else ""),
            f"sensors for {PAPER_TARGET:.0%}: paper": str(p.n_target),
            f"sensors for {PAPER_TARGET:.0%}: ours": str(n) if n is not None else
                                                  f"not reached ({r.run.n_sensors} placed)",
            "stop": r.run.stop_reason,
        }
    return pd.DataFrame(rows).T


def summary_text(ex: Examples) -> str:
    """The map and the runs in one Markdown paragraph (no timing: it repeats bit for bit)."""
    h = ex.map.heights
    w = ", ".join(f"{v:g}" for v in default_weights(ex.k))
    return (f"Map: {h.shape[0]} x {h.shape[1]} cells, {100 * ex.map.building_fraction:.1f}% building cells, "
            f"{ex.n_candidates} street cells as candidate sensor sites (height 0). Street ceiling (every street "
            f"cell at once): order 1 {100 * ex.ceiling[0]:.2f}%, order {ex.k} {100 * ex.ceiling[-1]:.2f}% of the "
            f"free volume. eps = {ex.eps:g}, k = {ex.k}, weights ({w}), target {100 * ex.target:.0f}% "
            f"order {ex.k}, at most {ex.max_sensors} sensors, placement seed {ex.place_seed}. Every snapshot "
            f"slices the map at row {ex.row} (vertical) and at height {ex.z:g} (horizontal).")


def rooftop_text(ex: Examples) -> str:
    """The rooftop figure's numbers in one Markdown sentence (by the sweep, and by R3 when measured)."""
    cols = int(np.count_nonzero(ex.hidden > 0))
    out = (f"By the sweep, {100 * ex.hidden_fraction:.3f}% of the free volume is out of sight of every street cell, "
           f"above {cols} of {ex.hidden.size} columns (deepest {ex.hidden.max():.3f} domain units); "
           f"{100 * (1 - ex.ceiling[-1]):.3f}% cannot be seen {ex.k} times from the streets.")
    if ex.hidden_r3 is not None:
        c3 = int(np.count_nonzero(ex.hidden_r3 > 0))
        out += (f" By the sight-line reference R3 (every street cell a sensor), "
                f"{100 * ex.hidden_fraction_r3:.3f}% is, above {c3} columns (deepest {ex.hidden_r3.max():.3f}).")
    return out


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------

SLICE = "#e6550d"  # the slices' colour in every panel



def _mark_slices_3d(ax, shape, row: int, z: float, top: float) -> None:
    """The vertical slice (a translucent plane through the centres of map row ``row``) and the
    horizontal slice (a dashed outline at height ``z``) in a 3D view."""
    m, n = shape
    y = row + 0.5
    X, Z = np.meshgrid([0, n], [0, top])
    ax.plot_surface(X, np.full_like(X, y, dtype=float), Z, color=SLICE, alpha=0.15, linewidth=0, shade=False)
    ax.plot([0, n, n, 0, 0], [y] * 5, [0, 0, top, top, 0], color=SLICE, lw=1.2)
    ax.plot([0, n, n, 0, 0], [0, 0, m, m, 0], [z] * 5, color=SLICE, lw=1.0, ls="--")


def snapshot_figure(heights, sensors, gs, row: int, z: float, k: int, title: str, top: float = 1.0):
    """Three panels for one sensor set: the buildings in 3D with the sensors and both slices
    marked; the order of visibility on the vertical plane through map row ``row``; and on the
    horizontal plane at height ``z`` (domain units), with the sensors and the vertical slice.

    ``heights`` (M, N) domain units; ``sensors`` (n, 2) rows, cols; ``gs`` their viewsheds
    (n arrays (M, N)); returns a Figure with 3 axes (and 2 colour bars). Cell (r, c) spans
    [c, c + 1] x [r, r + 1] in every panel; a sensor stands at its cell's centre."""
    from matplotlib.figure import Figure

    h = np.asarray(heights)
    m, n = h.shape
    s = np.asarray(sensors).reshape(-1, 2)
    fig = Figure(figsize=(14.5, 4.9))
    grid = fig.add_gridspec(1, 3, width_ratios=[1.3, 1, 1], left=0.0, right=0.935, bottom=0.12, top=0.84,
                            wspace=0.32)
    fig.suptitle(title)
    ax3 = fig.add_subplot(grid[0], projection="3d")
    draw_buildings_3d(ax3, h, s, top=top, title="3D: sensors (black), the two slices (orange)")
    _mark_slices_3d(ax3, h.shape, row, z, top)
    ax3.set_xlabel("column (cells)")
    ax3.set_ylabel("row (cells)")
    ax3.set_zlabel("height (domain units)")
    ax3.set_box_aspect(None, zoom=0.92)
    count, _ = order_vertical_slice(gs, h, row, levels=100, top=top)
    ax = fig.add_subplot(grid[1])
    draw_order(ax, count, kmax=k, title=f"order of visibility, vertical slice at row {row}",
               extent=[0, n, 0, top], origin="lower")
    ax.axhline(z, color=SLICE, lw=1, ls="--", label=f"height {z:g} (right panel)")
    ax.set_xlabel("column (cells)")
    ax.set_ylabel("height (domain units)")
    ax.legend(loc="upper right", fontsize=7)
    ax = fig.add_subplot(grid[2])
    draw_order(ax, order_at_height(gs, h, z), kmax=k, title=f"order of visibility at height {z:g}",
               extent=[0, n, m, 0], origin="upper")
    ax.set_aspect("equal")
    if len(s):
        ax.plot(s[:, 1] + 0.5, s[:, 0] + 0.5, "ko", ms=4)
    ax.axhline(row + 0.5, color=SLICE, lw=1, ls="--", label=f"row {row} (middle panel)")
    ax.set_xlabel("column (cells)")
    ax.set_ylabel("row (cells)")
    ax.legend(loc="upper right", fontsize=7)
    return fig


def snapshots(ex: Examples, method: str, which: str = "early"):
    """:func:`snapshot_figure` of one algorithm of ``ex`` at the paper's snapshot count
    (``which="early"``) or at the end of its run (``"end"``)."""
    r = ex.runs[method]
    if which == "early":
        pl, n, cov = r.early, r.n_early, r.coverage_early
    elif which == "end":
        pl, n = r.run, r.run.n_sensors
        cov = float(r.run.coverage[-1][-1]) if n else 0.0
    else:
        raise ValueError(f"which must be 'early' or 'end', got {which!r}")
    sensors = pl.sensors[:n]
    title = (f"{_mathtext(r.label)}: {n} sensors, order-{ex.k} coverage {100 * cov:.1f}% of the free volume "
             f"(paper, {r.paper.figure}: " + (f"{r.paper.coverage_early_pct:.0f}% at {r.paper.n_early})"
                                               if which == "early" else f"90% at {r.paper.n_target})"))
    return snapshot_figure(ex.map.heights, sensors, r.viewsheds(sensors), ex.row, ex.z, ex.k, title, ex.top)


def coverage_figure(ex: Examples):
    """Order-1..k coverage (% of V_free) against sensors placed, one panel per algorithm, with
    the paper's numbers (its snapshot and the count for 90%) marked as "paper", the target and
    the street ceiling of order k. Returns a Figure with one axes per algorithm."""
    fig = _figure(figsize=(11, 4.2))
    axes = fig.subplots(1, len(ex.runs), sharey=True)
    for ax, r in zip(np.atleast_1d(axes), ex.runs.values()):
        draw_coverage_curves(ax, r.run.coverage, ex.target, "")
        p = r.paper
        if r.extended:  # the run met the target before the paper's snapshot: continued to it
            cont = 100 * np.asarray(r.early.coverage)[:, -1]
            ax.plot(np.arange(1, len(cont) + 1), cont, ":", color=f"C{ex.k - 1}",
                    label=f"order {ex.k}, run continued to {r.n_early} sensors")
        ax.plot([p.n_early, p.n_target], [p.coverage_early_pct, 100 * PAPER_TARGET], ls="none", marker="*", ms=11,
                color="crimson", label="paper")
        ax.vlines([p.n_early, p.n_target], 0, [p.coverage_early_pct, 100 * PAPER_TARGET], color="crimson", lw=0.8,
                  ls=":")
        ax.axhline(100 * ex.ceiling[-1], color="k", lw=0.8, ls="--", label=f"street ceiling, order {ex.k}")
        ax.set_xlim(0, max(r.early.n_sensors, r.run.n_sensors, p.n_target) + 1)
        ax.set_title(f"{_mathtext(r.label)}, ε = {ex.eps:g}: {p.figure}'s run on our map")
        ax.legend(fontsize=7, loc="lower right")
    return fig


def rooftop_figure(heights, hidden, hidden_pct: float, top: float = 1.0, row: int | None = None):
    """The paper's rooftop figure: the depth of the free space no street sensor sees above each
    column (colour scaled to the data: 0 to its maximum), over the buildings; and the vertical
    slice through the row with the most of it (``row``), buildings green and unseen red.

    ``heights``, ``hidden``: (M, N) domain units; ``hidden_pct``: the unseen volume in % of
    V_free (for the title). Returns a Figure with 2 axes and a colour bar."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    h = np.asarray(heights, dtype=float)
    d = np.asarray(hidden, dtype=float)
    m, n = h.shape
    row = int(np.argmax(d.sum(axis=1))) if row is None else int(row)
    dmax = float(d.max())
    fig = _figure(figsize=(12, 4.8))
    ax, ax2 = fig.subplots(1, 2, width_ratios=[1, 1.3])
    ax.imshow(h > 0, cmap=ListedColormap(["white", "#c7e9c0"]), interpolation="nearest", vmin=0, vmax=1,
              extent=[0, n, m, 0])
    im = ax.imshow(np.ma.masked_where(d <= 0, d), cmap="Reds", interpolation="nearest", vmin=0,
                   vmax=dmax if dmax > 0 else 1.0, extent=[0, n, m, 0])
    cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
    cb.set_label("unseen depth above the roof (domain units)")
    ax.axhline(row + 0.5, color=SLICE, lw=1, ls="--")
    ax.set_xlabel("column (cells)")
    ax.set_ylabel("row (cells)")
    ax.set_title(f"free space no street sensor sees: {hidden_pct:.3f}% of the free volume\n"
                 f"colour 0 to {dmax:.3g} (its maximum); buildings light green; dashed: the slice", fontsize=9)
    x = np.arange(n)
    ax2.bar(x, h[row], width=1.0, align="edge", color=OBSTACLE, linewidth=0)
    ax2.bar(x, d[row], bottom=h[row], width=1.0, align="edge", color="#d43c3c", linewidth=0)
    ax2.set_xlim(0, n)
    ax2.set_ylim(0, min(top, 1.15 * max(float((h[row] + d[row]).max()), 1e-3)))
    ax2.set_xlabel("column (cells)")
    ax2.set_ylabel("height (domain units)")
    ax2.set_title(f"vertical slice at row {row} (heights up to its tallest roof):\nbuildings green, unseen from "
                  f"every street cell red ({d[row].max():.3g} deepest)", fontsize=9)
    ax2.legend(handles=[Patch(color=OBSTACLE, label="building"), Patch(color="#d43c3c", label="unseen from every "
                                                                                             "street cell")],
               loc="upper right", fontsize=8)
    return fig


def order_of_points(heights, gs, stride: int, levels: int, top: float = 1.0):
    """The order of visibility at a subsample of the free space: the centres of every
    ``stride``-th row and column, at ``levels`` heights (centres of equal layers of (0, top]).

    Returns ``rows``, ``cols`` (int64 cell indices), ``z`` (float64, domain units) and ``order``
    (int64, how many of the sensors with viewsheds ``gs`` see the point: z > g), 1D arrays over the
    free points (z > heights), in row, column, height order."""
    h = np.asarray(heights, dtype=float)
    rs = np.arange(stride // 2, h.shape[0], stride)
    cs = np.arange(stride // 2, h.shape[1], stride)
    zs = (np.arange(levels) + 0.5) * top / levels
    R, C, Z = np.meshgrid(rs, cs, zs, indexing="ij")
    free = Z > h[R, C]
    R, C, Z = R[free], C[free], Z[free]
    order = np.zeros(R.shape, dtype=np.int64)
    for g in gs:
        order += Z > np.asarray(g)[R, C]
    return R.astype(np.int64), C.astype(np.int64), Z, order


def _order_colours(k: int) -> list[str]:
    """Order 0 (unseen) dark red through yellow for orders below ``k``; blue for >= k."""
    import matplotlib
    from matplotlib.colors import to_hex

    low = matplotlib.colormaps["YlOrRd_r"](np.linspace(0.0, 0.75, k))
    return [to_hex(c) for c in low] + ["#4393c3"]


def view_3d(heights, sensors, gs, k: int = 3, top: float = 1.0, label: str = "", max_columns: int = 32,
            levels: int = 16, max_cells: int = 128):
    """An interactive 3D view (plotly) of a map and a sensor set.

    Traces: the buildings as a stepped surface of the heights (one ``Surface``; maps larger than
    ``max_cells`` cells a side are drawn at the block maximum), the sensors as markers (with
    vertical lines, like the paper's figures), and the free space as points coloured by their
    order of visibility (one ``Scatter3d`` per order 0..k-1 and one for >= k;
    :func:`order_of_points` at every ``ceil(M / max_columns)``-th row and column, ``levels``
    heights), so the figure stays light (about 1 MB of JSON at 128 x 128).

    ``heights`` (M, N) domain units; ``sensors`` (n, 2) rows, cols; ``gs`` their viewsheds;
    ``label`` names the sensor set in the title. Returns a ``plotly.graph_objects.Figure`` with
    axes in cells (x: column, y: row) and domain units (z: height)."""
    import plotly.graph_objects as go

    h = np.asarray(heights, dtype=float)
    m, n = h.shape
    s = np.asarray(sensors, dtype=np.int64).reshape(-1, 2)
    # buildings: a stepped surface, each cell a flat top between its two edges
    f = max(1, -(-max(m, n) // max_cells))
    hb = h if f == 1 else np.pad(h, ((0, -m % f), (0, -n % f))).reshape(-(-m // f), f, -(-n // f), f).max(axis=(1, 3))
    ye = np.minimum(np.repeat(np.arange(hb.shape[0] + 1) * f, 2)[1:-1], m).astype(np.float32)
    xe = np.minimum(np.repeat(np.arange(hb.shape[1] + 1) * f, 2)[1:-1], n).astype(np.float32)
    zz = hb.repeat(2, 0).repeat(2, 1).astype(np.float32)
    hmax = max(float(h.max()), 1e-6)
    traces = [go.Surface(x=xe, y=ye, z=zz, cmin=0, cmax=hmax, name="buildings",
                         colorscale=[[0, "#d9d9d9"], [1e-3, "#c7e9c0"], [1, "#00441b"]],
                         colorbar=dict(title=dict(text="building height<br>(domain units)"), len=0.55, x=1.0, y=0.3),
                         hovertemplate="column %{x}, row %{y}<br>height %{z:.3f}<extra>buildings</extra>",
                         lighting=dict(ambient=0.7), showlegend=True)]
    stride = max(1, -(-max(m, n) // max_columns))
    R, C, Z, order = order_of_points(h, gs, stride, levels, top)
    names = [f"order {o}" + (" (unseen)" if o == 0 else "") for o in range(k)] + [f"order >= {k}"]
    colours = _order_colours(k)
    for o in range(k + 1):
        sel = order >= k if o == k else order == o
        traces.append(go.Scatter3d(
            x=(C[sel] + 0.5).astype(np.float32), y=(R[sel] + 0.5).astype(np.float32), z=Z[sel].astype(np.float32),
            mode="markers", name=f"{names[o]}: {int(sel.sum())} points",
            marker=dict(size=2.2, color=colours[o], opacity=0.15 if o == k else 0.75),
            hovertemplate="column %{x}, row %{y}, height %{z:.3f}<extra>" + names[o] + "</extra>"))
    sz = h[s[:, 0], s[:, 1]] if len(s) else np.zeros(0)
    traces.append(go.Scatter3d(x=(s[:, 1] + 0.5).astype(np.float32), y=(s[:, 0] + 0.5).astype(np.float32),
                               z=sz.astype(np.float32), mode="markers", name=f"{len(s)} sensors",
                               marker=dict(size=4, color="black"), text=[f"sensor {i + 1}" for i in range(len(s))],
                               hovertemplate="%{text}: column %{x}, row %{y}<extra></extra>"))
    lx = np.full(3 * len(s), np.nan, dtype=np.float32)
    ly, lz = lx.copy(), lx.copy()
    lx[0::3] = lx[1::3] = s[:, 1] + 0.5
    ly[0::3] = ly[1::3] = s[:, 0] + 0.5
    lz[0::3], lz[1::3] = sz, top
    traces.append(go.Scatter3d(x=lx, y=ly, z=lz, mode="lines", name="sensor lines", showlegend=False,
                               line=dict(color="black", width=2), hoverinfo="skip", connectgaps=False))
    title = (f"{_html(label) + ': ' if label else ''}{len(s)} sensors and the order of visibility of the free space "
             f"(points every {stride} cells across, at {levels} heights)")
    fig = go.Figure(traces)
    fig.update_layout(
        title=dict(text=title, font=dict(size=13)), height=650, margin=dict(l=0, r=0, t=50, b=0),
        legend=dict(title=dict(text="click to hide or show"), x=0, y=1, itemsizing="constant"),
        scene=dict(xaxis=dict(title=dict(text="column (cells)"), range=[0, n]),
                   yaxis=dict(title=dict(text="row (cells)"), range=[m, 0]),
                   zaxis=dict(title=dict(text="height (domain units)"), range=[0, top]),
                   aspectmode="manual", aspectratio=dict(x=n / max(m, n), y=m / max(m, n), z=0.6 * top)))
    return fig


# ---------------------------------------------------------------------------------------------
# Claims
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunNumbers:
    """What one algorithm's claims are judged on: ``coverage_early_pct`` (order-k coverage, %,
    after ``n_early`` sensors), ``needed`` (sensors for 90% order k; None: not reached), the
    run's end (``final_pct`` after ``n_sensors``) for the text when it was not reached, and
    ``order1_early_pct`` (order-1 coverage, %, after ``n_early`` sensors; NaN: not given)."""

    n_early: int
    coverage_early_pct: float
    needed: int | None
    final_pct: float
    n_sensors: int
    order1_early_pct: float = float("nan")


def coverage_verdict(coverage_pct: float, paper_pct: float) -> str:
    """:data:`EXAMPLE_RULE` for a coverage (both in %): within 10 percentage points."""
    return example_status(coverage_pct, paper_pct, "coverage")


def count_verdict(needed: int | None, paper_n: int) -> str:
    """:data:`EXAMPLE_RULE` for a count of sensors: within 25% (None, never reached: not reproduced)."""
    return example_status(needed, paper_n, "count")


def rooftop_status(sweep_unseen: float, r3_unseen: float) -> str:
    """The rooftop claim's rule (its plan): some free volume that no street sensor sees, by both
    visibility models. ``sweep_unseen``, ``r3_unseen``: the unseen fraction of V_free, every
    street cell a sensor, by the sweep and by R3. 'reproduced' when both are > 0, 'not
    reproduced' when both are 0 (every street cell together sees everything), 'inconclusive'
    when the two models disagree."""
    a, b = float(sweep_unseen) > 0, float(r3_unseen) > 0
    if a and b:
        return "reproduced"
    if not a and not b:
        return "not reproduced"
    return "inconclusive"


#: Section 4.1's "the majority of the free space ... is already observed": order-1 coverage above this (%).
MAJORITY_PCT = 50.0
#: Section 4.2's "the map has already been covered with order 1 visibility": order-1 coverage of at
#: least this (%), the paper's own target for "covered" (90%), fixed in the plan before any run.
COVERED_PCT = 90.0
#: The examples' tolerance for a coverage read off one map (:data:`EXAMPLE_RULE`), percentage points.
TOLERANCE_PCT = 10.0


def majority_order1_status(order1_pct: float, order3_pct: float) -> str:
    """Section 4.1's words at 10 sensors ("the majority of the free space ... is already observed.
    However, only with order 1 visibility"), on order-1 and order-3 coverage (% of V_free):
    'reproduced' when order 1 is above :data:`MAJORITY_PCT` and order 3 is not; 'differs' when
    order 1 is above it and order 3 too (observed, but not only with order 1), or when order 1
    falls short of it by at most :data:`TOLERANCE_PCT` points; 'not reproduced' when it falls
    short by more."""
    o1, o3 = float(order1_pct), float(order3_pct)
    if o1 > MAJORITY_PCT:
        return "reproduced" if o3 <= MAJORITY_PCT else "differs"
    return "differs" if o1 > MAJORITY_PCT - TOLERANCE_PCT else "not reproduced"


def covered_order1_status(order1_pct: float) -> str:
    """Section 4.2's "already covered with order 1 visibility" at 9 sensors, on order-1 coverage
    (% of V_free): 'reproduced' at :data:`COVERED_PCT` or more, 'differs' within
    :data:`TOLERANCE_PCT` points below it, 'not reproduced' further below."""
    o1 = float(order1_pct)
    if o1 >= COVERED_PCT:
        return "reproduced"
    return "differs" if o1 >= COVERED_PCT - TOLERANCE_PCT else "not reproduced"


#: The order-1 claims' ids (the rows :func:`claim_rows` writes through ``_order1_row``).
FIRST_ORDER_IDS = ("example-alg1-10-order1", "example-alg2-9-order1")

#: The order-1 claims: id -> (method, snapshot count, what is judged, the study maps' criterion).
ORDER1_CLAIMS = {
    "example-alg1-10-order1": ("lazy", 10, f"order-1 coverage > {MAJORITY_PCT:g}%",
                               lambda v: v > MAJORITY_PCT),
    "example-alg2-9-order1": ("parallel", 9, f"order-1 coverage >= {COVERED_PCT:g}%",
                              lambda v: v >= COVERED_PCT),
}


def order1_shares(summary, traces, max_sensors: int) -> dict:
    """Over the study's maps (street sensors, placement seed 0), how many satisfy each order-1
    claim's criterion at its snapshot count (:data:`ORDER1_CLAIMS`): claim id -> (maps that do,
    maps). Maps without any building are counted as they are (covered from the first sensor)."""
    out = {}
    for cid, (method, n, _, ok) in ORDER1_CLAIMS.items():
        cov, _ = study_values(summary, traces, method, n, max_sensors, order=1)
        out[cid] = (int(sum(bool(ok(v)) for v in cov)), int(cov.size))
    return out


def _early(p: PaperExample, nb: RunNumbers) -> tuple[str, str, str, str]:
    """The snapshot claim's words, paper value, reproduced value and status."""
    cov = f"{fmt(nb.coverage_early_pct, 1)}% at {nb.n_early}"
    if nb.n_early < p.n_early:
        cov += f" (saturated before {p.n_early})"
    return (p.words_early, f"{p.coverage_early_pct:.0f}% at {p.n_early}", cov,
            coverage_verdict(nb.coverage_early_pct, p.coverage_early_pct))


def _target(p: PaperExample, nb: RunNumbers) -> tuple[str, str, str, str]:
    """The count claim's words, paper value, reproduced value and status."""
    got = f"{nb.needed} sensors" if nb.needed is not None else \
        f"not reached ({fmt(nb.final_pct, 1)}% at {nb.n_sensors})"
    return p.words_target, f"{p.n_target} sensors", got, count_verdict(nb.needed, p.n_target)


def claim_rows(numbers: dict, hidden_fraction: float, maps: str, size: tuple[int, int],
               percentiles=None, hidden_r3: float | None = None, shares: dict | None = None) -> list[dict]:
    """The report's claim rows off the one map, in the registry's order: for Algorithm 1
    (``numbers["lazy"]``, a :class:`RunNumbers`) and Algorithm 2 (``numbers["parallel"]``) the
    snapshot coverage and the count for 90%, by :data:`EXAMPLE_RULE`; the order-1 words at the
    snapshots (:func:`majority_order1_status`, :func:`covered_order1_status`); and the rooftop
    claim from ``hidden_fraction`` (of V_free, the sweep) and ``hidden_r3`` (R3; None: not
    measured, the row is 'not yet'). ``maps`` (source and seed) and ``size`` (M, N) go in the rows;
    ``percentiles`` (:func:`percentile_table`) adds to each example row where the paper's value
    and this map's fall among the study's maps, ``shares`` (:func:`order1_shares`) to each order-1
    row how many of the study's maps satisfy it."""
    note = f"one {size[0]} x {size[1]} map ({maps}); the paper's map is another. Rule: {EXAMPLE_RULE}"
    a1, a2 = numbers["lazy"], numbers["parallel"]
    p1, p2 = PAPER["lazy"], PAPER["parallel"]

    def note_of(cid):
        if percentiles is None or cid not in percentiles.index:
            return note
        r = percentiles.loc[cid]
        p_paper, p_mine = fmt(r["paper's percentile"], 0), fmt(r["this map's percentile"], 0)
        return (f"{note}. Over the study's {int(r['study maps'])} maps: median {fmt(r['study median'], 1)} "
                f"(quartiles {fmt(r['study 25%'], 1)}-{fmt(r['study 75%'], 1)}); the paper's value at percentile "
                f"{p_paper}, this map's at {p_mine}")
    return [
        claim("example-alg1-10", *_early(p1, a1), REPORT, note_of("example-alg1-10"), maps=maps),
        claim("example-alg1-90", *_target(p1, a1), REPORT, note_of("example-alg1-90"), maps=maps),
        claim("example-alg2-9", *_early(p2, a2), REPORT, note_of("example-alg2-9"), maps=maps),
        claim("example-alg2-90", *_target(p2, a2), REPORT, note_of("example-alg2-90"), maps=maps),
        _order1_row("example-alg1-10-order1", a1, "with 10 sensors, the majority of the free space in the slice is "
                    "already observed. However, only with order 1 visibility.", "order 1 > 50% (order 3 not)",
                    majority_order1_status(a1.order1_early_pct, a1.coverage_early_pct), maps, size, shares),
        _order1_row("example-alg2-9-order1", a2, "after 9 sensors, i.e., 3 from each separate run ... the map has "
                    "already been covered with order 1 visibility", f"order 1 >= {COVERED_PCT:g}% (covered)",
                    covered_order1_status(a2.order1_early_pct), maps, size, shares),
        _rooftop_row(hidden_fraction, hidden_r3, maps, size),
    ]


def _order1_row(cid: str, nb_: RunNumbers, words: str, paper: str, status: str, maps: str, size, shares) -> dict:
    """One order-1 claim row (its note: the criterion, and the study maps' share when given)."""
    method, n, what, _ = ORDER1_CLAIMS[cid]
    got = (f"order 1 {fmt(nb_.order1_early_pct, 1)}%, order 3 {fmt(nb_.coverage_early_pct, 1)}% at {nb_.n_early}"
           + (f" (saturated before {n})" if nb_.n_early < n else ""))
    note = (f"one {size[0]} x {size[1]} map ({maps}), the whole free volume (the paper reads a slice); criterion "
            f"{what} at {n} sensors" + (", order 3 not" if cid == "example-alg1-10-order1" else "") +
            f"; up to {TOLERANCE_PCT:g} points short of it differs (the examples' tolerance)")
    if shares and cid in shares:
        k, m = shares[cid]
        note += f". Over the study's {m} maps: {k} ({fmt(100 * k / m, 0) if m else 'n/a'}%) satisfy it"
    return claim(cid, words, paper, got, status, REPORT, note, maps=maps)


def _rooftop_row(sweep_unseen: float, r3_unseen: float | None, maps: str, size) -> dict:
    """The rooftop row: both visibility models, every street cell a sensor."""
    note = (f"one {size[0]} x {size[1]} map ({maps}), every street cell a sensor; criterion: unseen volume > 0 by "
            "both the sweep and the sight-line reference R3 (they disagree: inconclusive)")
    got = f"sweep: {fmt(100 * sweep_unseen, 3)}% of the free volume unseen"
    if r3_unseen is None:
        return claim("rooftop", _ROOFTOP_WORDS, "some free space unseen from the streets",
                     got + "; R3 not measured", "not yet", REPORT, note, maps=maps)
    return claim("rooftop", _ROOFTOP_WORDS, "some free space unseen from the streets",
                 got + f"; R3: {fmt(100 * r3_unseen, 3)}%", rooftop_status(sweep_unseen, r3_unseen), REPORT, note,
                 maps=maps)


_ROOFTOP_WORDS = "Urban environment. The red area is impossible to observe from the ground."



def percentile_of(value: float, values) -> float:
    """Where ``value`` falls among ``values`` (a 1-D array), in percent: the share of values below
    it plus half of those equal (mid-rank), 0-100; NaN without values."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return float("nan")
    return float(100.0 * ((v < value).sum() + 0.5 * (v == value).sum()) / v.size)


def study_values(summary, traces, method: str, n_early: int, max_sensors: int, threshold: float = PAPER_TARGET,
                 order: int = 3):
    """Per map of a study (street sensors, placement seed 0, ``method``): order-``order`` coverage
    (%) after ``n_early`` sensors (the run's last value when it stopped sooner, at the target) and
    the sensors for ``threshold`` order 3 (``max_sensors + 1`` when not reached). Returns
    (coverage, counts), float64 arrays over the maps the method ran on, in map order."""
    col = f"n{round(100 * threshold)}"
    s = summary[(summary["method"] == method) & (summary["where"] == "street") & (summary["seed"] == 0)]
    s = s.sort_values("map")
    counts = s[col].astype("Float64").fillna(float(max_sensors + 1)).to_numpy(np.float64)
    t = traces[(traces["method"] == method) & (traces["where"] == "street") & (traces["seed"] == 0)]
    t = t[t["step"] <= n_early].sort_values(["map", "step"]).groupby("map")[f"order{int(order)}"].last()
    cov = 100.0 * t.reindex(s["map"].to_numpy()).astype(float).fillna(0.0).to_numpy(np.float64)
    return cov, counts


#: The example numbers of the paper, per claim: (method, what, the paper's value, kind).
PAPER_NUMBERS = {
    "example-alg1-10": ("lazy", "order-3 coverage (%) at 10 sensors", 45.0, "coverage", 10),
    "example-alg1-90": ("lazy", "sensors for 90% order 3", 24.0, "count", 10),
    "example-alg2-9": ("parallel", "order-3 coverage (%) at 9 sensors", 43.0, "coverage", 9),
    "example-alg2-90": ("parallel", "sensors for 90% order 3", 18.0, "count", 9),
}


def percentile_table(summary, traces, max_sensors: int, mine: dict | None = None, numbers=None):
    """Each example number against the study's maps: one row per claim id with what it is, the
    paper's value, this map's (``mine``: claim id -> value, optional), the study maps' median and
    quartiles, and the percentiles of the paper's value and of this map's among them
    (:func:`percentile_of`). ``numbers``: claim id -> (method, what, paper, kind, n_early), by
    default :data:`PAPER_NUMBERS`."""
    import pandas as pd

    rows = {}
    for cid, (method, what, paper, kind, n_early) in (numbers or PAPER_NUMBERS).items():
        cov, counts = study_values(summary, traces, method, n_early, max_sensors)
        v = cov if kind == "coverage" else counts
        m = (mine or {}).get(cid)
        rows[cid] = {"number": what, "method": method_label(method), "paper": paper,
                     "this map": round(float(m), 1) if m is not None else np.nan, "study maps": int(v.size),
                     "study median": round(float(np.median(v)), 1) if v.size else np.nan,
                     "study 25%": round(float(np.percentile(v, 25)), 1) if v.size else np.nan,
                     "study 75%": round(float(np.percentile(v, 75)), 1) if v.size else np.nan,
                     "paper's percentile": round(percentile_of(paper, v), 1),
                     "this map's percentile": round(percentile_of(m, v), 1) if m is not None else np.nan}
    t = pd.DataFrame(rows).T
    t.index.name = "claim"
    return t


def scale_conflict_text(table) -> str:
    """What the percentiles say about the map scale: for each method, where the paper's coverage
    and its count fall among the study maps. A map with a higher coverage needs fewer sensors, so
    a paper map typical of ours would put its coverage percentile near 100 minus its count
    percentile; the gap between the two says how far the paper's map is from one of ours."""
    parts = []
    for early, target in (("example-alg1-10", "example-alg1-90"), ("example-alg2-9", "example-alg2-90")):
        if early not in table.index or target not in table.index:
            continue
        pc, pn = float(table.loc[early, "paper's percentile"]), float(table.loc[target, "paper's percentile"])
        parts.append(f"{table.loc[early, 'method']}: the paper's coverage is at percentile {pc:g} of our maps, its "
                     f"count at percentile {pn:g} (a map like ours with that coverage would sit near {100 - pc:g}; "
                     f"gap {abs(100 - pc - pn):g} points)")
    if not parts:
        return "no study maps to compare with"
    return ("; ".join(parts) + ". When the gap is large, the paper's coverage and its count cannot both be typical of "
            "one of our maps at this scale: a map scale that matches the one misplaces the other (the calibration "
            "report measures every scale against these four numbers).")


def _numbers(r: RunAt) -> RunNumbers:
    fin = 100 * float(r.run.coverage[-1][-1]) if r.run.n_sensors else 0.0
    o1 = 100 * float(r.early.coverage[r.n_early - 1][0]) if r.n_early else 0.0
    return RunNumbers(r.n_early, 100 * r.coverage_early, r.needed(PAPER_TARGET), fin, r.run.n_sensors, o1)


def facts(ex_map: ExampleMap) -> dict:
    """What the example rows rest on, for the index's banner: the one map, in a few words."""
    m, n = ex_map.shape
    scale = f" at {ex_map.crop_px / m:g} m per cell" if ex_map.crop_px else ""
    return {"map": f"{ex_map.short()}, {m} x {n} cells{scale}"}


def my_numbers(ex: Examples) -> dict:
    """This map's value of each example number (claim id -> coverage % or sensors; a count not
    reached is max_sensors + 1, as in the study), for :func:`percentile_table`."""
    out = {}
    for cid, (method, _, _, kind, _) in PAPER_NUMBERS.items():
        nb = _numbers(ex.runs[method])
        out[cid] = nb.coverage_early_pct if kind == "coverage" else float(
            nb.needed if nb.needed is not None else ex.max_sensors + 1)
    return out


def claims(ex: Examples, percentiles=None, shares: dict | None = None, spacing_result=None,
           plan: dict | None = None) -> list[dict]:
    """:func:`claim_rows` of ``ex`` (with ``percentiles``, :func:`percentile_table`, and ``shares``,
    :func:`order1_shares`, in the notes), and with ``spacing_result`` (a :class:`Spacing`) the
    spaced-out row judged with ``plan`` (the profile's plan values, :func:`spacing_claim`), in
    the registry's order. A run whose target is below :data:`PAPER_TARGET` cannot judge the counts
    for 90%: it is a ValueError."""
    if ex.target < PAPER_TARGET:
        raise ValueError(f"the paper's counts are for {PAPER_TARGET:.0%}; the runs stopped at {ex.target:.0%}")
    rows = claim_rows({m: _numbers(r) for m, r in ex.runs.items()}, ex.hidden_fraction, ex.map.short(),
                      ex.map.shape, percentiles, ex.hidden_fraction_r3, shares)
    if spacing_result is not None:
        if plan is None:
            raise ValueError("the spaced-out row is judged by the plan's values: pass plan")
        rows.append(spacing_claim(spacing_result, plan))
    return rows


# ---------------------------------------------------------------------------------------------
# The report's figures of an Examples, by name (what the notebook calls)
# ---------------------------------------------------------------------------------------------


def run_view_3d(ex: Examples, method: str = "lazy"):
    """:func:`view_3d` of the end of one algorithm's run on ``ex``'s map."""
    r = ex.runs[method]
    return view_3d(ex.map.heights, r.run.sensors, r.viewsheds(r.run.sensors), k=ex.k, top=ex.top, label=r.label)


def rooftop(ex: Examples):
    """:func:`rooftop_figure` of ``ex``'s street ceiling."""
    return rooftop_figure(ex.map.heights, ex.hidden, 100 * ex.hidden_fraction, ex.top)


# ---------------------------------------------------------------------------------------------
# Section 3.1: non-increasing weights give spaced-out sensors
# ---------------------------------------------------------------------------------------------

#: The weightings compared: the default non-increasing (1, 1/2, 1/4) against constant (1, 1, 1),
#: both non-increasing in the weak sense, so lazy evaluation stays exact for both.
SPACING_WEIGHTS = {"non-increasing": (1.0, 0.5, 0.25), "constant": (1.0, 1.0, 1.0)}


@dataclass
class Spacing:
    """Algorithm 1 with each of :data:`SPACING_WEIGHTS` on a few of the study's maps.

    Attributes
    ----------
    table : DataFrame, one row per map used (index ``map``, the study's index): ``map_seed``,
        ``building_fraction``, ``nn non-increasing`` and ``nn constant`` (the median over a
        run's sensors of the distance to the nearest other sensor, cells, between cell centres),
        ``ratio`` (non-increasing / constant) and ``log ratio``
    excluded : dict, map index -> why it was left out (no building; a run that placed fewer
        than ``n_sensors``)
    n_sensors, eps, place_seed, k : the runs' parameters; ``maps``: the study maps' line
    seconds : wall time of the runs
    """

    table: object
    excluded: dict
    n_sensors: int
    eps: float
    place_seed: int
    k: int
    maps: str
    seconds: float = 0.0

    @property
    def n_maps(self) -> int:
        return int(len(self.table))


def nearest_neighbour_median(sensors) -> float:
    """The median over ``sensors`` ((n, 2) cells, n >= 2) of the Euclidean distance from each to
    the nearest other one, in cells (between cell centres)."""
    s = np.asarray(sensors, dtype=np.float64).reshape(-1, 2)
    if len(s) < 2:
        raise ValueError(f"a nearest-neighbour distance needs at least 2 sensors, got {len(s)}")
    d = np.sqrt(((s[:, None, :] - s[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


def spacing(maps, n_maps: int, n_sensors: int, eps: float = 0.01, place_seed: int = 0, k: int = 3,
            maps_text: str = "") -> Spacing:
    """Algorithm 1 (lazy greedy, ``eps``, seed ``place_seed``, street sensors, target 1) to
    ``n_sensors`` sensors with each of :data:`SPACING_WEIGHTS` on the first ``n_maps`` maps of
    ``maps`` (a :class:`repro.analyses.study.MapSet`) that have a building, and the median
    nearest-neighbour distance of each run's sensors (:func:`nearest_neighbour_median`).
    ``maps_text``: the row's maps (default: source, the seeds used, size and scale).

    A map where either run saturates before ``n_sensors`` is left out (its counts would differ,
    and fewer sensors stand further apart), and so is a map without any building (every method
    places k sensors there); both are in :attr:`Spacing.excluded`. The table of g is built once
    per map and shared by both weightings (it does not depend on them)."""
    import pandas as pd

    if int(n_sensors) < 2:
        raise ReproError(f"spaced-out sensors need at least 2 sensors a run, got {n_sensors!r}")
    t0 = time.perf_counter()
    rows, excluded = [], {}
    for i in range(len(maps.heights)):
        if len(rows) >= int(n_maps):
            break
        if not maps.building_fraction[i] > 0:
            excluded[i] = "no building"
            continue
        try:
            pr = Problem.build(maps.heights[i], k)
        except ReproError as err:  # a map without a street cell
            excluded[i] = str(err)
            continue
        nn = {}
        for name, w in SPACING_WEIGHTS.items():
            pw = dataclasses.replace(pr, weights=np.asarray(w[:k], dtype=np.float64))
            r = place(pw, "lazy", eps=eps, target=1.0, max_sensors=int(n_sensors), seed=place_seed)
            if r.n_sensors < int(n_sensors):
                excluded[i] = f"{name} weights saturated at {r.n_sensors} sensors"
                break
            nn[name] = nearest_neighbour_median(r.sensors)
        if len(nn) == len(SPACING_WEIGHTS):
            ratio = nn["non-increasing"] / nn["constant"]
            rows.append({"map": i, "map_seed": int(maps.seeds[i]),
                         "building_fraction": float(maps.building_fraction[i]),
                         "nn non-increasing": nn["non-increasing"], "nn constant": nn["constant"],
                         "ratio": ratio, "log ratio": float(np.log(ratio))})
    table = pd.DataFrame(rows, columns=["map", "map_seed", "building_fraction", "nn non-increasing", "nn constant",
                                        "ratio", "log ratio"]).set_index("map")
    if not maps_text:
        scale = f" at {maps.crop_px / maps.size:g} m per cell" if getattr(maps, "crop_px", None) else ""
        maps_text = (f"{str(getattr(maps, 'source', 'synthetic')).partition(':')[0]}, seeds "
                     f"{seed_ranges(table['map_seed'])} ({len(table)} study maps, {maps.size}^2{scale})")
    return Spacing(table, excluded, int(n_sensors), float(eps), int(place_seed), int(k), maps_text,
                   time.perf_counter() - t0)


def spacing_status(log_ratios, spacing_ratio: float, alpha: float, min_untied: int) -> str:
    """The spaced-out claim's rule (its plan): a one-sided Wilcoxon signed-rank test of the per-map
    log ratio (non-increasing over constant weights' median nearest-neighbour distance) against
    log(``spacing_ratio``), by :func:`repro.analyses.inference.verdict_directional`: 'inconclusive'
    with fewer than ``min_untied`` untied maps; 'reproduced' when the test that the ratio is above
    the bar rejects at ``alpha``; 'not reproduced' when the test the other way rejects; neither:
    'inconclusive'."""
    d = np.asarray(log_ratios, dtype=np.float64) - np.log(float(spacing_ratio))
    up, down = signed_rank(d, "greater"), signed_rank(d, "less")
    return verdict_directional(up["p"], down["p"], up["untied"], float(alpha), int(min_untied))


def _spacing_test(sp: Spacing, plan: dict) -> dict:
    d = sp.table["log ratio"].to_numpy(np.float64) - np.log(float(plan["spacing_ratio"]))
    up = signed_rank(d, "greater")
    return {"p": up["p"], "untied": up["untied"], "above": up["positive"],
            "median ratio": float(np.median(sp.table["ratio"])) if len(sp.table) else float("nan"),
            "mde": mde_signed_rank(up["untied"], float(plan["alpha"]), sided="one")}


def spacing_frame(sp: Spacing):
    """The per-map table for the report, distances in cells (rounded)."""
    return sp.table.round({"building_fraction": 3, "nn non-increasing": 2, "nn constant": 2, "ratio": 2,
                           "log ratio": 3})


def spacing_text(sp: Spacing, plan: dict) -> str:
    """The measurement and its test in one Markdown paragraph."""
    t = _spacing_test(sp, plan)
    ex = "; ".join(f"map {m}: {why}" for m, why in sp.excluded.items()) or "none"
    return (f"Algorithm 1 (ε = {sp.eps:g}, seed {sp.place_seed}) to {sp.n_sensors} street sensors on {sp.n_maps} of "
            f"the study's maps, with weights (1, 1/2, 1/4) and (1, 1, 1). Median over maps of the ratio of the median "
            f"nearest-neighbour distances, non-increasing over constant: {t['median ratio']:.2f} (bar "
            f"{float(plan['spacing_ratio']):g}); above the bar on {t['above']} of {t['untied']} untied maps, one-sided "
            f"signed-rank p = {t['p']:.3g} (alpha {plan['alpha']}; the smallest shift it sees with 80% power: "
            + (f"{t['mde']:.2f} standard deviations of the log ratio" if np.isfinite(t["mde"]) else
               "none, too few untied maps to reach alpha") + f"). Left out: {ex}.")


def spacing_figure(sp: Spacing):
    """Each map's median nearest-neighbour distance with constant weights (x) against with
    non-increasing weights (y), cells; above the diagonal is more spread out with non-increasing
    weights. Returns a Figure with one axes."""
    fig = _figure(figsize=(5.6, 5.0))
    ax = fig.subplots()
    t = sp.table
    hi = max([1.0] + list(t["nn constant"]) + list(t["nn non-increasing"])) * 1.1
    ax.plot([0, hi], [0, hi], "k:", lw=0.8, label="equal spacing")
    ax.scatter(t["nn constant"], t["nn non-increasing"], s=22, label=f"one map ({sp.n_sensors} sensors a run)")
    ax.set_xlim(0, hi)
    ax.set_ylim(0, hi)
    ax.set_aspect("equal")
    ax.set_xlabel("median nearest-neighbour distance, weights (1, 1, 1) (cells)")
    ax.set_ylabel("median nearest-neighbour distance, weights (1, 1/2, 1/4) (cells)")
    ax.set_title(f"Algorithm 1's sensors on {sp.n_maps} study maps", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    return fig


def spacing_claim(sp: Spacing, plan: dict) -> dict:
    """The spaced-out claim row, judged by :func:`spacing_status` with the profile's ``plan``
    values (``alpha``, ``min_untied``, ``spacing_ratio``)."""
    t = _spacing_test(sp, plan)
    status = spacing_status(log_ratios=sp.table["log ratio"].to_numpy(np.float64),
                            spacing_ratio=plan["spacing_ratio"], alpha=plan["alpha"], min_untied=plan["min_untied"])
    got = (f"median ratio {fmt(t['median ratio'], 2)} (non-increasing / constant weights' median nearest-neighbour "
           f"distance); above {float(plan['spacing_ratio']):g} on {t['above']} of {t['untied']} untied maps, "
           f"one-sided signed-rank p = {t['p']:.2g}")
    note = (f"Algorithm 1 to {sp.n_sensors} street sensors with each weighting on {sp.n_maps} study maps; "
            f"{len(sp.excluded)} maps left out before them (no building, or a run saturated)")
    if t["untied"] < int(plan["min_untied"]):
        note += f"; fewer than {plan['min_untied']} untied maps: the test cannot reach alpha"
    return claim("spaced-out", "the condition w_{i+1} <= w_i incentivizes the algorithm to produce spaced out "
                 "sensors", "non-increasing weights spread the sensors out", got, status, REPORT, note,
                 maps=sp.maps or None)
