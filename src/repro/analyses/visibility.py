"""The visibility report: the paper's Figures 1-3 (an environment, phi_x, the order of visibility)
and how much visible volume the fast sweep gains or loses against the sight-line reference R3.

The maps: one 2D obstacle grid (:func:`repro.maps.environments.random_obstacles_2d`) for the
illustrations, and ``n_maps`` 3D maps of the synthetic generator (:func:`repro.maps.environments.
sample_environment`), the first of which is Figure 1's. Every random choice takes the report's
``seed``: the 2D grid, its three sensors, the 3D maps' seeds (the first seed from ``seed`` whose
map has enough buildings, then the next ones) and the street sensors measured on each map.

Pipeline (what the notebook calls, in order): :func:`choose_maps` -> :func:`describe_maps`;
:func:`figure_environments` (Figure 1); :func:`two_d` -> :func:`describe_phi`, :func:`figure_phi`
(Figure 2), :func:`describe_order`, :func:`figure_order` (Figure 3); :func:`sweep_accuracy` ->
:func:`summary_frame`, :func:`describe_accuracy`, :func:`figure_sweep_vs_r3`; :func:`claims`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import AutoLocator

from repro.analyses.claims import claim
from repro.engine.objective import free_volume
from repro.maps.environments import Environment, first_map_above, random_obstacles_2d
from repro.base.errors import ReproError
from repro.analyses.plots import draw_buildings_3d, draw_env_2d, draw_order_2d, draw_phi_2d, order_2d
from repro.engine.viewsheds import candidate_cells, sweep_vs_r3, visibility_2d

__all__ = ["MIN_BUILDING_FRACTION", "MAX_MEDIAN_DIFFERENCE", "Maps", "TwoD", "Accuracy", "first_map", "choose_maps",
           "describe_maps", "figure_environments", "two_d", "describe_phi", "describe_order", "figure_phi",
           "figure_order", "sensor_sample", "sweep_accuracy", "accuracy_summary", "check_accuracy", "summary_frame",
           "describe_accuracy", "figure_sweep_vs_r3", "claims"]

#: A 3D map is used when more than this fraction of its cells are buildings (a map with hardly any
#: building shows little occlusion): the first seed from the report's ``seed`` that passes is taken.
MIN_BUILDING_FRACTION = 0.1

#: A guard, not a verdict: the median relative difference of visible volume (sweep / R3 - 1) per
#: sensor must stay below this; a larger one means a broken kernel, and the report stops.
MAX_MEDIAN_DIFFERENCE = 0.15


# --------------------------------------------------------------------------------------------
# Maps
# --------------------------------------------------------------------------------------------


@dataclass
class Maps:
    """The report's maps.

    Attributes
    ----------
    obstacles : (size_2d, size_2d) bool, the 2D grid (True = obstacle)
    seed : int, the report's seed (the 2D grid's, and the first 3D seed tried)
    envs : list of ``n_maps`` :class:`repro.maps.environments.Environment`, (M, M) heights in domain
        units; ``envs[0]`` is Figure 1's
    map_size, crop_px : int, cells per side of a 3D map and source pixels (1 m) per side of its crop
    """

    obstacles: np.ndarray
    seed: int
    envs: list
    map_size: int
    crop_px: int

    @property
    def seeds(self) -> list[int]:
        """The 3D maps' seeds (ints), in order."""
        return [int(e.meta["seed"]) for e in self.envs]


def first_map(size: int, seed: int, crop_px: int, min_fraction: float = MIN_BUILDING_FRACTION,
              tries: int = 200) -> Environment:
    """:func:`repro.maps.environments.first_map_above` with this report's threshold."""
    return first_map_above(size, seed, crop_px, min_fraction, tries)


def choose_maps(size_2d: int, map_size: int, crop_px: int, seed: int, n_maps: int) -> Maps:
    """The 2D grid (``random_obstacles_2d(size_2d, seed)``) and ``n_maps`` >= 1 synthetic 3D maps:
    the first from ``seed`` (:func:`first_map`), each next one from the previous one's seed + 1."""
    if int(n_maps) < 1:
        raise ReproError(f"n_maps must be >= 1 (Figure 1 shows the first map), got {n_maps!r}")
    envs, s = [], int(seed)
    for _ in range(int(n_maps)):
        envs.append(first_map(map_size, s, crop_px))
        s = envs[-1].meta["seed"] + 1
    return Maps(obstacles=random_obstacles_2d(size_2d, seed), seed=int(seed), envs=envs, map_size=int(map_size),
                crop_px=int(crop_px))


def describe_maps(maps: Maps) -> str:
    """One line for the report's header: the maps' sources and seeds."""
    n2 = maps.obstacles.shape[0]
    m = maps.map_size
    return (f"2D illustrations: random rectangles and discs (`random_obstacles_2d`), {n2} x {n2} cells, seed "
            f"{maps.seed}. 3D maps: the synthetic generator (`repro.maps.synthetic`, footprints at 1 m per pixel; "
            f"{maps.crop_px} px crops resampled to {m} x {m} cells, {maps.crop_px / m:g} m per cell; building "
            f"heights U(0, 1)), seeds {', '.join(map(str, maps.seeds))} (from seed {maps.seed}, each the first "
            f"with building fraction > {MIN_BUILDING_FRACTION:g}); Figure 1 shows seed {maps.seeds[0]}.")


def _cell_axes(ax):
    """Ticks back on a map drawn by :mod:`repro.analyses.plots` (which hides them), axes labelled in cells."""
    ax.xaxis.set_major_locator(AutoLocator())
    ax.yaxis.set_major_locator(AutoLocator())
    ax.set_xlabel("column (cells)")
    ax.set_ylabel("row (cells)")
    return ax


def figure_environments(maps: Maps) -> Figure:
    """Figure 1: the 2D grid (left) and the first 3D map as building columns (right)."""
    env = maps.envs[0]
    m = maps.map_size
    fig = Figure(figsize=(11, 4.8), layout="constrained")
    n2 = maps.obstacles.shape[0]
    _cell_axes(draw_env_2d(fig.add_subplot(1, 2, 1), maps.obstacles,
                           f"2D, {n2} x {n2} cells (seed {maps.seed}): obstacles green, free white"))
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    draw_buildings_3d(ax, env.heights, top=env.top,
                      title=f"3D, {m} x {m} cells at {maps.crop_px / m:g} m (seed {env.meta['seed']}): "
                            f"{env.n_buildings} buildings")
    ax.set_xlabel("column (cells)")
    ax.set_ylabel("row (cells)")
    ax.set_zlabel("height (domain units)")
    fig.suptitle("Figure 1: an environment in 2D and in 3D")
    return fig


# --------------------------------------------------------------------------------------------
# Figures 2 and 3: phi_x and the order of visibility in 2D
# --------------------------------------------------------------------------------------------


@dataclass
class TwoD:
    """phi_x and the order of visibility on the 2D grid.

    Attributes
    ----------
    obstacles : (M, N) bool
    sensors : list of (row, col) int tuples, free cells
    visible : (M, N) bool, phi of ``sensors[0]``
    count : (M, N) int32, how many sensors see each free cell (-1 in obstacles)
    seen_fraction : float, the free area ``sensors[0]`` sees, a fraction in [0, 1]
    order_fractions : (n_sensors + 1,) float64, the free area of order 0, 1, ..., n_sensors
        (fractions; they sum to 1)
    at_sensors, own : list of int: the order at each sensor's own cell, and how many sensors
        (itself included) each sensor sees from its viewpoint; equal, since 2D visibility is
        symmetric
    """

    obstacles: np.ndarray
    sensors: list
    visible: np.ndarray
    count: np.ndarray
    seen_fraction: float
    order_fractions: np.ndarray
    at_sensors: list
    own: list


def two_d(obstacles, seed: int, n_sensors: int = 3) -> TwoD:
    """Figures 2 and 3 on the 2D grid: ``n_sensors`` distinct free cells drawn with ``seed``.

    Checks two properties the figures rely on (a ReproError when one fails): a sensor sees its
    own cell and no obstacle, and the order at each sensor's cell equals the number of sensors it
    sees (visibility is symmetric)."""
    obst = np.asarray(obstacles, dtype=bool)
    free = np.argwhere(~obst)
    rng = np.random.default_rng(seed)
    sensors = [tuple(int(v) for v in free[i]) for i in rng.choice(len(free), n_sensors, replace=False)]
    vis = visibility_2d(obst, sensors[0])
    if not vis[sensors[0]] or vis[obst].any():
        raise ReproError("phi_x must see the sensor's own cell and no obstacle cell")
    count = order_2d(obst, sensors)
    area = int((~obst).sum())
    fractions = np.array([(count == i).sum() / area for i in range(n_sensors + 1)], dtype=np.float64)
    at = [int(count[s]) for s in sensors]
    own = [int(sum(visibility_2d(obst, s)[t] for t in sensors)) for s in sensors]
    if at != own:
        raise ReproError(f"2D visibility must be symmetric: order at the sensors {at}, sensors each one sees {own}")
    return TwoD(obstacles=obst, sensors=sensors, visible=vis, count=count, seen_fraction=float(vis.sum() / area),
                order_fractions=fractions, at_sensors=at, own=own)


def describe_phi(t: TwoD) -> str:
    """What Figure 2 shows, in numbers."""
    return f"The sensor at (row, column) {t.sensors[0]} sees {100 * t.seen_fraction:.1f}% of the free area."


def describe_order(t: TwoD) -> str:
    """What Figure 3 shows, in numbers, with the symmetry check."""
    parts = ", ".join(f"order {i}: {100 * f:.1f}%" for i, f in enumerate(t.order_fractions))
    return (f"Share of the free area by order of visibility: {parts}. The order at the sensors' own cells "
            f"{t.at_sensors} equals the number of sensors each one sees, itself included, {t.own} "
            "(2D visibility is symmetric).")


def figure_phi(t: TwoD) -> Figure:
    """Figure 2: phi_x of the first sensor (black dot)."""
    fig = Figure(figsize=(5.8, 5.2), layout="constrained")
    ax = fig.add_subplot()
    draw_phi_2d(ax, t.obstacles, t.visible, t.sensors[0],
                title=r"Figure 2: $\phi_x$ of the sensor $x$ (black dot): visible (blue), hidden (red)")
    _cell_axes(ax)
    return fig


def figure_order(t: TwoD) -> Figure:
    """Figure 3: the order of visibility of the sensors (black dots), with its colour bar."""
    fig = Figure(figsize=(6.8, 5.2), layout="constrained")
    ax = fig.add_subplot()
    n = len(t.sensors)
    draw_order_2d(ax, t.obstacles, t.count, t.sensors, kmax=n,
                  title=rf"Figure 3: order of visibility $\mathcal{{O}}_{{vis}}$ of {n} sensors (black dots)")
    ax.images[0].colorbar.set_label("sensors that see the cell")
    _cell_axes(ax)
    return fig


# --------------------------------------------------------------------------------------------
# The sweep against R3
# --------------------------------------------------------------------------------------------


@dataclass
class Accuracy:
    """The sweep against R3, per street sensor.

    Attributes
    ----------
    table : DataFrame, one row per sensor: ``map seed`` (int), ``sensor`` ((row, col)), and as
        fractions of the map's free volume: ``sweep`` and ``R3`` (the volume each model says the
        sensor sees), ``gained`` (seen by the sweep, hidden in R3), ``lost`` (seen in R3, hidden
        by the sweep), ``sweep - R3`` (= gained - lost)
    summary : dict (:func:`accuracy_summary`)
    n_maps : int
    """

    table: pd.DataFrame
    summary: dict
    n_maps: int


def sensor_sample(heights, n: int, seed: int, map_seed: int) -> np.ndarray:
    """``n`` distinct street cells of a map, (n, 2) int64, drawn with the report's ``seed`` and the
    map's own seed (so that each map gets its own draw)."""
    cells = candidate_cells(heights)
    pick = np.random.default_rng([int(seed), int(map_seed)]).choice(len(cells), min(int(n), len(cells)), replace=False)
    return cells[pick]


def accuracy_summary(table: pd.DataFrame) -> dict:
    """The sweep against R3 over all sensors: counts (int), medians (fractions of the free volume)
    and the median relative difference of visible volume, sweep / R3 - 1."""
    diff = table["sweep"] - table["R3"]
    return {
        "sensors": int(len(table)),
        "median relative difference (sweep / R3 - 1)": float(np.median(table["sweep"] / table["R3"] - 1)),
        "median gained": float(table["gained"].median()),
        "median lost": float(table["lost"].median()),
        "mean gained": float(table["gained"].mean()),
        "mean lost": float(table["lost"].mean()),
        "sensors where the sweep sees less than R3": int((diff < 0).sum()),
        "sensors where the sweep sees more than R3": int((diff > 0).sum()),
    }


def check_accuracy(summary: dict, limit: float = MAX_MEDIAN_DIFFERENCE) -> None:
    """The guard :data:`MAX_MEDIAN_DIFFERENCE`: a ReproError when the sweep's median relative
    difference from R3 is ``limit`` or more (a broken kernel, not a modelling difference)."""
    d = summary["median relative difference (sweep / R3 - 1)"]
    if not abs(d) < limit:
        raise ReproError(f"the sweep's median visible volume differs from R3's by {100 * d:+.1f}% (guard: "
                         f"{100 * limit:g}%): a kernel is broken")


def sweep_accuracy(envs, sensors_per_map: int, seed: int) -> Accuracy:
    """The visible volume of ``sensors_per_map`` street sensors per map (:func:`sensor_sample`)
    by the sweep and by R3 (:func:`repro.engine.viewsheds.sweep_vs_r3`), as fractions of the free
    volume; checked by :func:`check_accuracy`."""
    rows = []
    for e in envs:
        pick = sensor_sample(e.heights, sensors_per_map, seed, e.meta["seed"])
        acc = sweep_vs_r3(e.heights, pick, top=e.top)
        fv = free_volume(e.heights, e.top)
        for j in range(len(pick)):
            rows.append({"map seed": int(e.meta["seed"]), "sensor": tuple(int(v) for v in pick[j]),
                         "sweep": acc["sweep"][j] / fv, "R3": acc["r3"][j] / fv,
                         "gained": acc["gained"][j] / fv, "lost": acc["lost"][j] / fv})
    table = pd.DataFrame(rows, columns=["map seed", "sensor", "sweep", "R3", "gained", "lost"])
    table["sweep - R3"] = table["sweep"] - table["R3"]
    summary = accuracy_summary(table)
    check_accuracy(summary)
    return Accuracy(table=table, summary=summary, n_maps=len(envs))


def summary_frame(acc: Accuracy) -> pd.DataFrame:
    """The summary as a table for the report, volumes in % of the free volume."""
    s = acc.summary
    rows = {
        "street sensors (on all maps)": f"{s['sensors']}",
        "median relative difference of visible volume, sweep / R3 - 1":
            f"{100 * s['median relative difference (sweep / R3 - 1)']:+.2f}%",
        "median volume gained by the sweep (% of free volume)": f"{100 * s['median gained']:.2f}",
        "median volume lost by the sweep (% of free volume)": f"{100 * s['median lost']:.2f}",
        "sensors where the sweep sees less than R3": f"{s['sensors where the sweep sees less than R3']}",
        "sensors where the sweep sees more than R3": f"{s['sensors where the sweep sees more than R3']}",
    }
    return pd.Series(rows).to_frame("value")


def describe_accuracy(acc: Accuracy) -> str:
    """The measurement in one sentence."""
    s = acc.summary
    n = s["sensors"]
    less, more = s["sensors where the sweep sees less than R3"], s["sensors where the sweep sees more than R3"]
    return (f"The sweep sees less volume than R3 for {less} of {n} sensors ({100 * less / max(n, 1):.0f}%), more "
            f"for {more}; per sensor it hides {100 * s['mean lost']:.2f}% and adds {100 * s['mean gained']:.2f}% "
            "of the free volume on average.")


def figure_sweep_vs_r3(acc: Accuracy) -> Figure:
    """Left: each sensor's visible volume by the sweep minus R3's, against R3's (the dotted line
    is equality).
    Right: histograms of the volume the sweep gains and loses, per sensor."""
    t = acc.table
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax0, ax1 = fig.subplots(1, 2)
    ax0.axhline(0.0, color="k", ls=":", lw=0.8, label="sweep = R3")
    ax0.scatter(100 * t["R3"], 100 * t["sweep - R3"], s=14, label="one street sensor")
    ax0.set_xlabel("visible volume, R3 (% of free volume)")
    ax0.set_ylabel("sweep - R3 (percentage points of free volume)")
    ax0.set_title(f"visible volume, sweep minus R3 ({len(t)} sensors, {acc.n_maps} maps)")
    ax0.legend()
    ax1.hist([100 * t["gained"], 100 * t["lost"]], bins=15, label=["gained (sweep sees, R3 hides)",
                                                                    "lost (R3 sees, sweep hides)"])
    ax1.set_xlabel("volume per sensor (% of free volume)")
    ax1.set_ylabel("sensors")
    ax1.set_title("volume the sweep gains and loses against R3")
    ax1.legend()
    return fig


def claims(acc: Accuracy) -> list[dict]:
    """The report's claim rows: ``visibility-model`` (an assumption: measured, not judged)."""
    s = acc.summary
    return [claim(
        "visibility-model",
        "the visibility information computed on the grid, using algorithms introduced in [tsai2004visibility, visalg]",
        "not stated numerically",
        f"sweep (GDAL-exact WRW) vs R3: median {100 * s['median relative difference (sweep / R3 - 1)']:+.1f}% "
        f"visible volume per sensor ({s['sensors']} street sensors on {acc.n_maps} maps; the sweep sees less for "
        f"{s['sensors where the sweep sees less than R3']}, more for {s['sensors where the sweep sees more than R3']})",
        "assumption", "visibility.html",
        "DESIGN.md fixes the model: point-sampled terrain, the single-pass sweep; R3 is the reference",
        maps=f"synthetic, seeds {', '.join(str(x) for x in sorted(set(acc.table['map seed'])))}")]
