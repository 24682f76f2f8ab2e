"""The study's map populations beside the paper's maps: their building statistics, whether they match, and
what each is made of (issue [17], item 4).

A population is a :class:`repro.analyses.study.MapSet` (anything with its ``heights``,
``metres_per_cell``, ``n``, ``source``, ``squares``, ``seeds`` and ``select``; this module does
not import the study). Its statistics are those of the maps as placed: the heights' footprints
(> 0) at the map's cell size (2 m for the study's 128-cell maps of 256 px crops), by
:func:`repro.maps.statistics.building_statistics`; the verdict is
:func:`repro.maps.statistics.matches_paper` against :data:`repro.maps.statistics.PAPER_MAPS`.

- :func:`population_stats`: a map set's :class:`repro.maps.statistics.BuildingStats`;
- :func:`population_table`: one row per population beside the paper's row, with "matches the
  paper's" yes / no and why not (the study report's table);
- :func:`composition_line`: one line for the banner ("50 squares chosen like the paper's maps: 36 of
  Kotka (suburban), ...; building fraction median 0.13, buildings per map median 37; like the paper's maps");
- :func:`population_caveat`: the words a row judged on a population unlike the paper's carries
  ('' when it matches).
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pandas as pd

from repro.maps.statistics import PAPER_MAPS, BuildingStats, PaperMaps, building_statistics, matches_paper

__all__ = ["EXTRACT_WORDS", "population_stats", "population_table", "composition_line", "population_caveat",
           "PAPER_ROW"]

#: How the banner names each bundled extract (:data:`repro.maps.environments.BUNDLED_NAMES`).
EXTRACT_WORDS = {"helsinki": "Helsinki centre", "kotka": "Kotka (suburban)", "bubenec": "Bubenec, Prague (blocks)"}

#: The row name of the reference in :func:`population_table`.
PAPER_ROW = "paper (Massachusetts Buildings)"


def population_stats(maps) -> BuildingStats:
    """The building statistics of a map set's maps as placed (footprint = heights > 0, cells of
    ``maps.metres_per_cell`` metres)."""
    return building_statistics(maps.heights, cell_m=float(maps.metres_per_cell))


def _reference_row(reference: PaperMaps) -> dict:
    row = {"n_maps": pd.NA}
    for name in ("fraction", "buildings", "area_m2"):
        for q, v in zip((25, 50, 75), getattr(reference, name)):
            row[f"{name}_q{q}"] = v
    lo, hi = reference.sparse_share
    row["under_2pct"] = f"{100 * lo:g}-{100 * hi:g}%"
    return row


def population_table(populations: dict, reference: PaperMaps = PAPER_MAPS) -> pd.DataFrame:
    """Each population's building statistics beside the paper's maps'.

    Parameters
    ----------
    populations : dict, row name -> a map set (:class:`repro.analyses.study.MapSet`) or its
        :class:`repro.maps.statistics.BuildingStats`, in the order the rows are shown
    reference : the paper's maps (default :data:`repro.maps.statistics.PAPER_MAPS`)

    Returns
    -------
    DataFrame indexed by population (first row :data:`PAPER_ROW`), columns ``n_maps``,
    ``fraction_q25/q50/q75`` (building fraction, 0..1), ``buildings_q25/q50/q75`` (buildings per
    map), ``area_m2_q25/q50/q75`` (building area, m^2, all buildings pooled), ``under_2pct`` (share
    of maps under 2% buildings, as a percentage string; the reference's: its tiles' range),
    ``cell_m`` (metres per cell measured at), ``matches the paper's`` ("yes" / "no"; "reference"
    for the paper's row) and ``why not`` (the criteria missed, '; '-joined).
    """
    rows = {PAPER_ROW: _reference_row(reference) | {"cell_m": pd.NA, "matches the paper's": "reference",
                                                    "why not": ""}}
    for name, pop in populations.items():
        stats = pop if isinstance(pop, BuildingStats) else population_stats(pop)
        verdict = matches_paper(stats, reference)
        row = stats.row()
        row["under_2pct"] = f"{100 * stats.sparse_share:.1f}%" if np.isfinite(stats.sparse_share) else "n/a"
        rows[str(name)] = row | {"cell_m": stats.cell_m, "matches the paper's": "yes" if verdict.ok else "no",
                                 "why not": "; ".join(verdict.failures)}
    table = pd.DataFrame.from_dict(rows, orient="index")
    table.index.name = "population"
    return table


def _extract_name(item: str) -> str:
    name = str(item).removeprefix("bundled:")
    return EXTRACT_WORDS.get(name, name)


def composition_line(maps, reference: PaperMaps = PAPER_MAPS) -> str:
    """One line for the banner: what a population is made of, its median building fraction and
    whether it is like the paper's maps, e.g. "50 squares chosen like the paper's maps: 36 of Kotka
    (suburban), 13 of Helsinki centre, 1 of Bubenec, Prague (blocks); building fraction median
    0.13, buildings per map median 37; like the paper's maps"."""
    stats = population_stats(maps)
    verdict = matches_paper(stats, reference)
    if maps.squares:
        per = Counter(_extract_name(sq[0]) for sq in maps.squares)
        chosen = " chosen like the paper's maps" if getattr(maps, "select", "all") == "paper" else ""
        what = f"{maps.n} squares{chosen}: " + ", ".join(f"{n} of {name}" for name, n in per.most_common())
    else:
        seeds = f"seeds {maps.seeds[0]}-{maps.seeds[-1]}" if maps.n > 1 else f"seed {maps.seeds[0]}" if maps.n else "no seeds"
        kind = maps.source.partition(":")[0]
        what = f"{maps.n} {kind} maps ({seeds})"
    med = stats.fraction[1]
    nb = stats.buildings[1]
    like = ("like the paper's maps by their medians (the plan's rule; the tails may differ)" if verdict.ok else
            "unlike the paper's maps (" + "; ".join(verdict.failures) + ")")
    return f"{what}; building fraction median {med:.2f}, buildings per map median {nb:g}; {like}"


def population_caveat(maps, reference: PaperMaps = PAPER_MAPS) -> str:
    """'' when a population matches the paper's maps; else the words a verdict judged on it carries:
    "judged on maps unlike the paper's: ..." with the criteria missed."""
    verdict = matches_paper(maps if isinstance(maps, BuildingStats) else population_stats(maps), reference)
    return "" if verdict.ok else "judged on maps unlike the paper's: " + "; ".join(verdict.failures)
