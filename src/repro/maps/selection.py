"""Which real squares a study's map set is made of: all of them, or those chosen to be like the paper's maps.

The real population of the study is a set of non-overlapping ``crop_px`` squares of real footprint
extracts (:func:`repro.maps.environments.grid_crops`, in a seeded order). Two selections
(:data:`SELECTIONS`):

``"all"``
    Map i is square i of the seeded order (the squares as they come: for the bundled extracts
    mostly Kotka's suburbs and Helsinki's centre, whatever their building statistics).
``"paper"``
    ``n_maps`` squares chosen so that the set's building statistics are those of the paper's maps
    (:data:`repro.maps.statistics.PAPER_MAPS`): the set minimising :func:`match_loss` (the
    distance of its quartiles of building fraction, buildings per map and building area, and of its
    share of maps under 2% buildings, from the paper's) found by greedy selection and exchanges
    (:func:`choose_matching`), ties to the earlier square of the seeded order; map i is the i-th
    chosen square of that order. Whether the set then matches is the separate, pre-declared
    :func:`repro.maps.statistics.matches_paper`. Stratifying by building fraction alone (equal
    draws from the paper's four fraction quartile bins) was tried and is not enough for the bundled
    extracts: its median map has 12 buildings against the paper's 14.5..113, Helsinki's centre
    being few large blocks.

A square's statistics are those of the map made from it (the crop resampled to ``size`` cells,
:func:`repro.maps.environments.resample_mask`, at ``crop_px / size`` metres per cell), the map the
placement runs on.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from repro.base.errors import ReproError
from repro.maps.environments import grid_crops, resample_mask, square_mask
from repro.maps.statistics import PAPER_MAPS, QUARTILES, SPARSE_FRACTION, PaperMaps, map_buildings

__all__ = ["SELECTIONS", "square_crop", "square_table", "match_loss", "choose_matching", "select_paper_squares",
           "study_squares"]

#: The selections of :func:`study_squares` (the ``study.real.select`` of params).
SELECTIONS = ("all", "paper")


def square_crop(source: str, crop_px: int, square) -> np.ndarray:
    """The 1 m footprint crop (bool (crop_px, crop_px), True = building) of one square
    ``(mask file or extract, row0, col0)`` of :func:`repro.maps.environments.grid_crops`."""
    return np.asarray(square_mask(source, int(crop_px), square)[0], dtype=bool)


def square_table(source: str, crop_px: int, size: int, seed: int = 0) -> pd.DataFrame:
    """Every non-overlapping square of ``source`` in the seeded order of
    :func:`repro.maps.environments.grid_crops`, with the building statistics of its map.

    Returns
    -------
    DataFrame, one row per square (index 0..n-1, the seeded order): ``item`` (mask file or
    extract), ``row0``, ``col0`` (pixels from the north-west corner), ``building_fraction`` (0..1),
    ``n_buildings``, ``area_median_m2`` (m^2; NaN without buildings), all of the map of ``size``
    cells made from the square (``crop_px / size`` m per cell).
    """
    rows = []
    squares = grid_crops(source, crop_px, seed=seed)
    for sq, (f, areas) in zip(squares, _square_buildings(source, crop_px, size, squares)):
        rows.append({"item": sq[0], "row0": int(sq[1]), "col0": int(sq[2]), "building_fraction": f,
                     "n_buildings": int(areas.size),
                     "area_median_m2": float(np.median(areas)) if areas.size else float("nan")})
    return pd.DataFrame(rows, columns=["item", "row0", "col0", "building_fraction", "n_buildings", "area_median_m2"])


def _square_buildings(source: str, crop_px: int, size: int, squares) -> list[tuple[float, np.ndarray]]:
    """:func:`repro.maps.statistics.map_buildings` of the map (``size`` cells, ``crop_px / size`` m
    per cell) of each square: (building fraction, building areas in m^2)."""
    cell_m = int(crop_px) / int(size)
    return [map_buildings(resample_mask(square_crop(source, crop_px, sq), int(size)), cell_m) for sq in squares]


def _enough(source: str, squares: list, crop_px: int, n_maps: int) -> None:
    if int(n_maps) > len(squares):
        raise ReproError(f"{source} holds {len(squares)} non-overlapping squares of {crop_px} px, not {n_maps}; "
                         "lower n_maps or crop_px, or add extracts")


def _quartiles_sorted(x: np.ndarray) -> np.ndarray:
    """np.quantile(x, QUARTILES) (the default, linear method) by one sort: np.quantile's own
    overhead is most of the selection's time."""
    xs = np.sort(x)
    pos = (xs.size - 1) * np.asarray(QUARTILES)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, xs.size - 1)
    return xs[lo] + (pos - lo) * (xs[hi] - xs[lo])


def match_loss(fractions, n_buildings, areas_m2, reference: PaperMaps = PAPER_MAPS) -> float:
    """How far a set of maps is from the reference's quartiles (0: every quartile hit).

    L = sum over the building fraction, the buildings per map and the building area (all buildings
    pooled) of sum over q25, q50, q75 of ((Q_q - R_q) / (R_q75 - R_q25))^2, plus (d / (hi - lo))^2,
    d the distance of the share of maps under 2% buildings from the reference's range [lo, hi]
    (0 inside). Each statistic in units of the reference's interquartile range, so none weighs
    more for its units. Infinite for a set without maps or without a building.

    Parameters
    ----------
    fractions : (n,) float, building fraction per map (0..1)
    n_buildings : (n,) int, buildings per map
    areas_m2 : (B,) float, the area of every building of the set (m^2)
    """
    f = np.asarray(fractions, dtype=np.float64)
    nb = np.asarray(n_buildings, dtype=np.float64)
    a = np.asarray(areas_m2, dtype=np.float64)
    if f.size == 0 or a.size == 0:
        return float("inf")
    loss = 0.0
    for x, ref in ((f, reference.fraction), (nb, reference.buildings), (a, reference.area_m2)):
        r = np.asarray(ref, dtype=np.float64)
        loss += float(np.sum(((_quartiles_sorted(x) - r) / (r[2] - r[0])) ** 2))
    lo, hi = reference.sparse_share
    share = float(np.mean(f < SPARSE_FRACTION))
    return loss + (max(lo - share, 0.0, share - hi) / (hi - lo)) ** 2


def choose_matching(fractions, n_buildings, areas, n_maps: int, reference: PaperMaps = PAPER_MAPS) -> list[int]:
    """Indices (into the candidates, in the order chosen) of ``n_maps`` candidates whose set
    minimises :func:`match_loss` locally: greedy forward selection (add the candidate that lowers
    the loss most), then exchanges (swap a chosen candidate for another while that lowers the loss
    by more than 1e-12, position by position, until a pass changes nothing). Ties go to the lower
    index, so the order of the candidates (seeded) decides them; deterministic.

    Parameters
    ----------
    fractions : (K,) float, building fraction per candidate (0..1)
    n_buildings : (K,) int, buildings per candidate
    areas : sequence of K float arrays, the building areas (m^2) of each candidate
    n_maps : int, 1..K
    """
    fr = np.asarray(fractions, dtype=np.float64)
    nb = np.asarray(n_buildings, dtype=np.int64)
    areas = [np.asarray(a, dtype=np.float64) for a in areas]
    k = fr.size
    if not 1 <= int(n_maps) <= k:
        raise ReproError(f"cannot choose {n_maps} of {k} squares; n_maps is 1..{k}")

    def loss(idx):
        return match_loss(fr[idx], nb[idx], np.concatenate([areas[i] for i in idx]), reference)

    chosen: list[int] = []
    for _ in range(int(n_maps)):
        rest = [i for i in range(k) if i not in chosen]
        scores = [loss(chosen + [i]) for i in rest]
        chosen.append(rest[int(np.argmin(scores))])
    current = loss(chosen)
    changed = True
    while changed:
        changed = False
        for j in range(len(chosen)):
            for i in range(k):
                if i in chosen:
                    continue
                trial = chosen[:j] + [i] + chosen[j + 1:]
                value = loss(trial)
                if value < current - 1e-12:
                    chosen, current, changed = trial, value, True
    return chosen


def select_paper_squares(source: str, crop_px: int, size: int, n_maps: int, seed: int = 0,
                         reference: PaperMaps = PAPER_MAPS) -> list[tuple[str, int, int]]:
    """The ``"paper"`` selection (module docstring): ``n_maps`` squares (mask file or extract,
    row0, col0) of :func:`repro.maps.environments.grid_crops` (order seeded by ``seed``) chosen by
    :func:`choose_matching` on the statistics of their maps (``size`` cells, ``crop_px / size`` m
    per cell), listed in the seeded order. Deterministic in its arguments; a :class:`ReproError`
    when the source holds fewer than ``n_maps`` squares."""
    squares = grid_crops(source, crop_px, seed=seed)
    _enough(source, squares, crop_px, n_maps)
    stats = _square_buildings(source, crop_px, size, squares)
    fr, nb, areas = [f for f, _ in stats], [a.size for _, a in stats], [a for _, a in stats]
    chosen = sorted(choose_matching(fr, nb, areas, n_maps, reference))
    return [squares[i] for i in chosen]


def study_squares(source: str, crop_px: int, size: int, n_maps: int, seed: int = 0,
                  select: str = "all") -> list[tuple[str, int, int]]:
    """The squares of a grid-crop map set: map i is square i of the list (``n_maps`` long).

    ``select="all"``: the first ``n_maps`` of :func:`repro.maps.environments.grid_crops` (seeded by
    ``seed``); ``"paper"``: :func:`select_paper_squares`. A one-line :class:`ReproError` when the
    source holds fewer squares than ``n_maps`` or ``select`` is unknown."""
    if select == "all":
        squares = grid_crops(source, crop_px, seed=seed)
        _enough(source, squares, crop_px, n_maps)
        return squares[: int(n_maps)]
    if select == "paper":
        return select_paper_squares(source, crop_px, size, n_maps, seed)
    raise ReproError(f"select must be one of {', '.join(SELECTIONS)}, got {select!r}")

