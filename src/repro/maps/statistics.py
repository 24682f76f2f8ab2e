"""Building statistics of a population of maps, the paper's maps' reference, and the matching rule.

A *population* is a set of maps drawn the same way (the synthetic study maps, the real squares of
the study, ...). Its building statistics, from each map's footprint (a mask, a labels array or a
height map, ``> 0`` = building, square cells of ``cell_m`` metres):

- per map the building fraction (share of building cells, 0..1), the number of buildings (the
  4-connected components of the footprint: the flood fill of
  :func:`repro.maps.environments.label_buildings` that gives each building its own height) and
  each building's area (m^2, cells x ``cell_m``^2);
- for the population the q25 / q50 / q75 of the building fraction (over maps), of the buildings
  per map (over maps) and of the building area (**over all buildings of the population pooled**,
  each building counted once, not per-map medians), and the share of maps under 2% buildings
  (:data:`SPARSE_FRACTION`).

Quantiles are numpy's default (linear interpolation), as the reference's 14.5 buildings (the mean
of two middle counts) shows it was taken.

The paper's maps (:data:`PAPER_MAPS`) are 256 px crops of the Massachusetts Buildings dataset
(Mnih 2013: 1500 x 1500 px tiles at 1 m per pixel); the reference numbers are those measured on two
of its tiles (issue [17], item 4). :func:`matches_paper` is the pre-declared rule that says whether
a population's maps are like them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from repro.maps.morphology import as_mask, footprint_areas

__all__ = ["QUARTILES", "SPARSE_FRACTION", "PaperMaps", "PAPER_MAPS", "BuildingStats", "map_buildings",
           "building_statistics", "Match", "matches_paper"]

#: The quantiles every statistic of a population is given at.
QUARTILES = (0.25, 0.5, 0.75)

#: A map "under 2% buildings": building fraction strictly below this.
SPARSE_FRACTION = 0.02


@dataclass(frozen=True)
class PaperMaps:
    """The building statistics of the paper's maps (the reference a population is judged against).

    Attributes
    ----------
    fraction : (q25, q50, q75) of the building fraction per crop, 0..1
    buildings : (q25, q50, q75) of the buildings (connected footprints) per crop
    area_m2 : (q25, q50, q75) of the building area, m^2, over all buildings pooled
    sparse_share : (low, high): the shares of crops under 2% buildings of the tiles measured (0..1)
    side_m : float, the side of a crop in metres (a count of buildings per map depends on it)
    source : where the numbers come from
    """

    fraction: tuple[float, float, float]
    buildings: tuple[float, float, float]
    area_m2: tuple[float, float, float]
    sparse_share: tuple[float, float]
    side_m: float
    source: str


#: The paper's maps, measured on two of the Massachusetts Buildings dataset's 1500 x 1500 px tiles
#: (1 m per pixel) cut into 256 px crops (the crop of a 128-cell map at 2 m per cell, DESIGN.md):
#: building fraction per crop q25 / q50 / q75 0.06 / 0.15 / 0.20, buildings per crop 14.5 / 71 / 113,
#: building area 90 / 124 / 153 m^2, and 3.5% of one tile's crops and 28.5% of the other's under 2%
#: buildings (issue [17], item 4; the tiles are not bundled, so the numbers are constants here).
PAPER_MAPS = PaperMaps(fraction=(0.06, 0.15, 0.20), buildings=(14.5, 71.0, 113.0), area_m2=(90.0, 124.0, 153.0),
                       sparse_share=(0.035, 0.285), side_m=256.0,
                       source="two 1500 x 1500 px tiles of the Massachusetts Buildings dataset (1 m per pixel), "
                              "256 px crops (issue [17], item 4)")


@dataclass(frozen=True, eq=False)
class BuildingStats:
    """A population's building statistics (:func:`building_statistics`).

    Attributes
    ----------
    n_maps : int, maps in the population
    cell_m : float, metres per cell of the maps measured
    side_m : float, the maps' side in metres (cells x ``cell_m``; NaN when the maps differ in
        size or are not square, or without maps)
    fractions : (n_maps,) float64, building fraction per map, 0..1
    n_buildings : (n_maps,) int64, buildings per map
    areas_m2 : (B,) float64, the area of every building of the population (m^2), map by map
    fraction, buildings, area_m2 : (q25, q50, q75) of the three (NaN for an empty sample)
    sparse_share : float, share of maps with building fraction < :data:`SPARSE_FRACTION` (NaN
        without maps)
    """

    n_maps: int
    cell_m: float
    side_m: float
    fractions: np.ndarray
    n_buildings: np.ndarray
    areas_m2: np.ndarray
    fraction: tuple[float, float, float]
    buildings: tuple[float, float, float]
    area_m2: tuple[float, float, float]
    sparse_share: float

    def row(self) -> dict:
        """The statistics as one flat row: ``n_maps``, ``fraction_q25`` .. ``area_m2_q75``,
        ``under_2pct`` (the share of maps under 2% buildings, 0..1)."""
        out = {"n_maps": self.n_maps}
        for name in ("fraction", "buildings", "area_m2"):
            for q, v in zip(QUARTILES, getattr(self, name)):
                out[f"{name}_q{round(100 * q)}"] = v
        out["under_2pct"] = self.sparse_share
        return out


def _quartiles(x) -> tuple[float, float, float]:
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return (float("nan"),) * 3
    return tuple(float(v) for v in np.quantile(x, QUARTILES))


def map_buildings(mask, cell_m: float = 1.0) -> tuple[float, np.ndarray]:
    """One map's building fraction (0..1) and the areas (m^2, float64 (n_buildings,)) of its
    buildings, the 4-connected components of ``mask`` (2D: bool, labels or heights, > 0 =
    building; cells of ``cell_m`` metres)."""
    m = as_mask(mask)
    return (float(m.mean()) if m.size else 0.0), footprint_areas(m, cell_m)


def building_statistics(masks, cell_m: float = 1.0) -> BuildingStats:
    """The building statistics of a population (see the module docstring).

    Parameters
    ----------
    masks : iterable of 2D arrays, one per map (bool masks, labels int or heights float: > 0 is a
        building), all at ``cell_m``
    cell_m : float, metres per cell (2 for the study's 128-cell maps of 256 px crops)

    Returns
    -------
    BuildingStats
    """
    if not (np.isfinite(cell_m) and cell_m > 0):
        raise ValueError(f"cell_m must be a positive number of metres, got {cell_m!r}")
    fr, nb, areas, shapes = [], [], [], set()
    for m in masks:
        shapes.add(np.shape(m))
        f, a = map_buildings(m, cell_m)
        fr.append(f)
        nb.append(a.size)
        areas.append(a)
    fractions = np.asarray(fr, dtype=np.float64)
    n_buildings = np.asarray(nb, dtype=np.int64)
    pooled = np.concatenate(areas) if areas else np.zeros(0)
    sparse = float(np.mean(fractions < SPARSE_FRACTION)) if fractions.size else float("nan")
    side = float("nan")
    if len(shapes) == 1:
        h, w = next(iter(shapes))
        if h == w:
            side = float(h) * float(cell_m)
    return BuildingStats(n_maps=int(fractions.size), cell_m=float(cell_m), side_m=side, fractions=fractions,
                         n_buildings=n_buildings, areas_m2=pooled, fraction=_quartiles(fractions),
                         buildings=_quartiles(n_buildings), area_m2=_quartiles(pooled), sparse_share=sparse)


class Match(NamedTuple):
    """The verdict of :func:`matches_paper`: ``ok``, and ``failures``, one phrase per criterion
    missed (empty when ``ok``)."""

    ok: bool
    failures: tuple[str, ...]


def matches_paper(stats: BuildingStats, reference: PaperMaps = PAPER_MAPS) -> Match:
    """The pre-declared rule: are a population's maps like the paper's?

    A population matches when, for each of the building fraction, the buildings per map and the
    building area, its median lies inside the reference's interquartile range [q25, q75] (bounds
    included), and its share of maps under 2% buildings lies inside the range of the reference's
    tiles, [3.5%, 28.5%] for :data:`PAPER_MAPS`; and its maps are as large as the reference's crops
    (``side_m``, to 1e-9 m: buildings per map count in a given area). A population without maps, or
    without a building, does not match.

    Why this rule: the three statistics decide how far a street sensor sees (how much is built,
    in how many pieces, how large), and the near-empty maps are the ties of every paired test;
    "the typical map is a typical paper map" (median in the paper's middle half) is the weakest
    claim the reference can check with its quartiles alone, and the near-empty share can only be
    held to what the paper's own tiles span. Every bound comes from the reference; none from our
    maps.

    Returns
    -------
    Match
    """
    fails = []
    if not (np.isfinite(stats.side_m) and abs(stats.side_m - reference.side_m) <= 1e-9):
        fails.append(f"maps of {stats.side_m:g} m a side, not the paper's {reference.side_m:g} m crops")
    for name, label in (("fraction", "building fraction"), ("buildings", "buildings per map"),
                        ("area_m2", "building area (m^2)")):
        med = getattr(stats, name)[1]
        lo, _, hi = getattr(reference, name)
        if not (np.isfinite(med) and lo <= med <= hi):
            fails.append(f"median {label} {med:.3g} outside the paper's q25..q75 {lo:g}..{hi:g}")
    lo, hi = reference.sparse_share
    s = stats.sparse_share
    if not (np.isfinite(s) and lo <= s <= hi):
        fails.append(f"{100 * s:.1f}% of maps under 2% buildings, outside the paper's {100 * lo:g}..{100 * hi:g}%")
    return Match(ok=not fails, failures=tuple(fails))
