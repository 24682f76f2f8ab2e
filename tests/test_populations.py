"""Map populations beside the paper's maps: building statistics, the matching rule, the paper-like selection
of real squares (repro.maps.statistics, repro.maps.selection, repro.analyses.populations)."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from repro.analyses.populations import PAPER_ROW, composition_line, population_caveat, population_table
from repro.analyses.study import study_maps
from repro.base.errors import ReproError
from repro.maps.environments import grid_crops, label_buildings, resample_mask
from repro.maps.selection import (choose_matching, match_loss, select_paper_squares, square_crop, square_table,
                                  study_squares)
from repro.maps.statistics import (PAPER_MAPS, BuildingStats, PaperMaps, building_statistics, map_buildings,
                                   matches_paper)

ROOT = Path(__file__).resolve().parents[1]


def _stats(fraction=(0.06, 0.15, 0.20), buildings=(14.5, 71.0, 113.0), area=(90.0, 124.0, 153.0), sparse=0.1,
           side=256.0, n=50):
    return BuildingStats(n_maps=n, cell_m=2.0, side_m=side, fractions=np.zeros(n), n_buildings=np.zeros(n, dtype=np.int64),
                         areas_m2=np.zeros(0), fraction=fraction, buildings=buildings, area_m2=area, sparse_share=sparse)


# --------------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------------


def test_building_statistics_by_hand():
    a = np.zeros((10, 10), dtype=bool)
    a[0:2, 0:3] = True      # 6 cells
    a[5, 5] = True          # 1 cell
    a[6, 6] = True          # touches (5, 5) at a corner only: its own building (4-connectivity)
    b = np.zeros((10, 10))  # an empty map (heights)
    c = np.zeros((10, 10))
    c[2:6, 2:6] = 0.7       # a height map: one building of 16 cells
    s = building_statistics([a, b, c], cell_m=2.0)
    assert s.n_maps == 3 and s.side_m == 20.0 and s.cell_m == 2.0
    np.testing.assert_allclose(s.fractions, [0.08, 0.0, 0.16])
    assert s.n_buildings.tolist() == [3, 0, 1]
    assert sorted(s.areas_m2.tolist()) == [4.0, 4.0, 24.0, 64.0]  # cells x 4 m^2, pooled over the maps
    assert s.fraction == pytest.approx((0.04, 0.08, 0.12))
    assert s.buildings == pytest.approx((0.5, 1.0, 2.0))
    assert s.area_m2 == pytest.approx(tuple(np.quantile([4, 4, 24, 64], [0.25, 0.5, 0.75])))
    assert s.sparse_share == pytest.approx(1 / 3)  # only the empty map is under 2%
    # the same connectivity as the flood fill that gives each building its height
    assert label_buildings(a)[1] == map_buildings(a)[1].size
    row = s.row()
    assert row["n_maps"] == 3 and row["buildings_q50"] == 1.0 and row["under_2pct"] == pytest.approx(1 / 3)


def test_building_statistics_edges():
    s = building_statistics([], cell_m=1.0)
    assert s.n_maps == 0 and np.isnan(s.fraction[1]) and np.isnan(s.sparse_share) and np.isnan(s.side_m)
    assert not matches_paper(s).ok
    mixed = building_statistics([np.zeros((4, 4)), np.zeros((8, 8))], cell_m=1.0)
    assert np.isnan(mixed.side_m)
    with pytest.raises(ValueError):
        building_statistics([np.zeros((4, 4))], cell_m=0)


def test_paper_reference_is_the_measured_numbers():
    assert PAPER_MAPS.fraction == (0.06, 0.15, 0.20)
    assert PAPER_MAPS.buildings == (14.5, 71.0, 113.0)
    assert PAPER_MAPS.area_m2 == (90.0, 124.0, 153.0)
    assert PAPER_MAPS.sparse_share == (0.035, 0.285) and PAPER_MAPS.side_m == 256.0
    assert "Massachusetts" in PAPER_MAPS.source


# --------------------------------------------------------------------------------------------
# The matching rule
# --------------------------------------------------------------------------------------------


def test_matches_paper_both_outcomes():
    assert matches_paper(_stats()) == (True, ())
    # the bounds are inclusive: a median on q25 or q75 matches
    assert matches_paper(_stats(fraction=(0, 0.06, 0.5), buildings=(0, 113.0, 500), sparse=0.285)).ok
    cases = {
        "building fraction": _stats(fraction=(0.0, 0.45, 0.6)),
        "buildings per map": _stats(buildings=(3, 12.0, 40)),
        "building area": _stats(area=(300, 600.0, 2000)),
        "under 2%": _stats(sparse=0.30),
        "a side": _stats(side=64.0),
    }
    for what, stats in cases.items():
        verdict = matches_paper(stats)
        assert not verdict.ok and len(verdict.failures) == 1 and what in verdict.failures[0], (what, verdict)
    assert not matches_paper(_stats(sparse=0.0)).ok  # fewer near-empty maps than either paper tile
    assert len(matches_paper(_stats(fraction=(0, 0.5, 1), buildings=(0, 1.0, 2), sparse=0.9)).failures) == 3


def test_matches_paper_takes_another_reference():
    ref = PaperMaps(fraction=(0.3, 0.4, 0.5), buildings=(1, 2, 3), area_m2=(1, 2, 3), sparse_share=(0, 1),
                    side_m=256.0, source="test")
    assert matches_paper(_stats()).ok and not matches_paper(_stats(), ref).ok
    assert matches_paper(_stats(fraction=(0, 0.4, 1), buildings=(0, 2, 9), area=(0, 2, 9)), ref).ok


# --------------------------------------------------------------------------------------------
# The selection
# --------------------------------------------------------------------------------------------


def test_match_loss_zero_on_the_reference_and_grows_away():
    ref = PaperMaps(fraction=(0.1, 0.2, 0.3), buildings=(1.0, 2.0, 3.0), area_m2=(10.0, 20.0, 30.0),
                    sparse_share=(0.0, 0.5), side_m=1.0, source="test")
    fr, nb, ar = [0.1, 0.1, 0.2, 0.3, 0.3], [1, 1, 2, 3, 3], [10, 10, 20, 30, 30]  # quartiles: the reference's
    assert match_loss(fr, nb, ar, ref) == pytest.approx(0.0)
    # every fraction 0.1 higher: (0.1 / 0.2)^2 at each of the three quartiles
    assert match_loss(np.add(fr, 0.1), nb, ar, ref) == pytest.approx(3 * 0.25)
    # three of five maps under 2%: 0.1 over the range's top, in units of its width 0.5
    assert match_loss([0.0, 0.01, 0.015, 0.3, 0.3], nb, ar, ref) > match_loss(fr, nb, ar, ref)
    assert match_loss([], [], [], ref) == float("inf")


def test_choose_matching_finds_the_reference_set():
    ref = PaperMaps(fraction=(0.1, 0.2, 0.3), buildings=(1.0, 2.0, 3.0), area_m2=(10.0, 20.0, 30.0),
                    sparse_share=(0.0, 0.5), side_m=1.0, source="test")
    # candidates 0, 2, 4, 6, 7 make the reference's quartiles exactly; 1, 3, 5 are far from it
    fr = [0.1, 0.9, 0.2, 0.8, 0.3, 0.7, 0.1, 0.3]
    nb = [1, 50, 2, 60, 3, 70, 1, 3]
    areas = [np.array([v]) for v in (10.0, 900.0, 20.0, 800.0, 30.0, 700.0, 10.0, 30.0)]
    chosen = choose_matching(fr, nb, areas, 5, ref)
    # quartiles do not see a tail: one far candidate among four of the reference's is a loss of 0 too
    loss = match_loss(np.take(fr, chosen), np.take(nb, chosen), np.concatenate([areas[i] for i in chosen]), ref)
    assert loss == pytest.approx(0.0) and len(set(chosen)) == 5
    assert choose_matching(fr, nb, areas, 5, ref) == chosen  # deterministic
    assert choose_matching(fr, nb, areas, 1, ref) == [2]  # the one nearest the medians
    assert sorted(choose_matching(fr, nb, areas, 3, ref)) != [1, 3, 5]
    with pytest.raises(ReproError):
        choose_matching(fr, nb, areas, 9, ref)


def test_study_squares_all_is_the_old_order():
    src = "osm:helsinki,kotka"
    assert study_squares(src, 256, 128, 50, seed=3000, select="all") == grid_crops(src, 256, seed=3000)[:50]
    with pytest.raises(ReproError, match="holds 88"):
        study_squares(src, 256, 128, 89, seed=3000)
    with pytest.raises(ReproError, match="select"):
        study_squares(src, 256, 128, 4, seed=3000, select="best")


def _square_stats(source, squares, crop_px=256, size=128):
    return building_statistics([resample_mask(square_crop(source, crop_px, sq), size) for sq in squares],
                               cell_m=crop_px / size)


def test_default_real_selection_matches_the_paper_and_the_old_does_not():
    """The default profile's real population (params/default.yaml study.real): the paper-like
    selection of all bundled extracts matches the paper's maps; the first 50 squares of Helsinki
    and Kotka (the old real population) do not (12 buildings a map at the median)."""
    params = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())
    real, study = params["study"]["real"], params["study"]
    size = study["map_size"]
    crop_px = size * params["map_scale_m"]
    assert real["select"] == "paper"
    squares = select_paper_squares(real["source"], crop_px, size, real["n_maps"], seed=real["map_seed"])
    assert len(squares) == real["n_maps"] == len(set(squares))  # each square once: no two maps share a pixel
    assert squares == study_squares(real["source"], crop_px, size, real["n_maps"], real["map_seed"], "paper")
    order = grid_crops(real["source"], crop_px, seed=real["map_seed"])
    assert [order.index(sq) for sq in squares] == sorted(order.index(sq) for sq in squares)  # the seeded order
    new = _square_stats(real["source"], squares, crop_px, size)
    assert matches_paper(new).ok, matches_paper(new)
    old = _square_stats("osm:helsinki,kotka", grid_crops("osm:helsinki,kotka", crop_px, seed=real["map_seed"])[:50],
                        crop_px, size)
    verdict = matches_paper(old)
    assert not verdict.ok and any("buildings per map" in f for f in verdict.failures)


def test_square_table_lists_every_square():
    t = square_table("osm:kotka", 256, 128, seed=1)
    assert len(t) == 64 and list(t.columns) == ["item", "row0", "col0", "building_fraction", "n_buildings",
                                                "area_median_m2"]
    assert list(zip(t.item, t.row0, t.col0)) == grid_crops("osm:kotka", 256, seed=1)
    assert t.building_fraction.between(0, 1).all() and (t.n_buildings >= 0).all()


def test_study_maps_select_paper_small():
    """The study's map set takes the selection (CI scale: 32 cells of 64 px crops)."""
    maps = study_maps(4, 3000, 32, 64, "osm:helsinki,kotka,bubenec", crops="grid", select="paper")
    assert maps.n == 4 and maps.select == "paper"
    assert list(maps.squares) == select_paper_squares("osm:helsinki,kotka,bubenec", 64, 32, 4, seed=3000)
    again = study_maps(4, 3000, 32, 64, "osm:helsinki,kotka,bubenec", crops="grid", select="paper")
    assert all(np.array_equal(a, b) for a, b in zip(maps.heights, again.heights))
    with pytest.raises(ValueError, match="random crops"):
        study_maps(2, 3000, 32, 64, "synthetic", select="paper")


# --------------------------------------------------------------------------------------------
# The synthetic generator against the same statistics (measured, not tuned)
# --------------------------------------------------------------------------------------------


def test_synthetic_study_maps_statistics_measured():
    """The synthetic study maps (seeds 1000-1049, 128 cells of 256 px crops, 2 m per cell):
    measured median fraction 0.185, 69 buildings a map, pooled area median 124 m^2, 28% of the
    maps under 2% buildings (14 of 50: within the paper's 3.5..28.5%, one map short of its top):
    they match the paper's maps by the pre-declared rule. The test pins the measurement; a
    change of the generator that moves it out of the paper's ranges fails here."""
    maps = study_maps(50, 1000, 128, 256)
    s = building_statistics(maps.heights, cell_m=maps.metres_per_cell)
    assert s.n_maps == 50 and s.side_m == 256.0
    assert s.fraction[1] == pytest.approx(0.185, abs=0.001)
    assert s.buildings[1] == 69 and s.area_m2[1] == 124.0
    assert s.sparse_share == pytest.approx(0.28)
    assert matches_paper(s).ok


# --------------------------------------------------------------------------------------------
# The report's table and the banner's line
# --------------------------------------------------------------------------------------------


def _fake_maps(heights, squares=(), source="synthetic", select="all", cell_m=2.0):
    return SimpleNamespace(heights=tuple(heights), metres_per_cell=cell_m, n=len(heights), source=source,
                           squares=tuple(squares), seeds=np.arange(7, 7 + len(heights)), select=select)


def _paper_like_map(n_houses, rng):
    """A 128-cell map at 2 m of ``n_houses`` separate 6 x 5-cell houses (120 m^2) on a lattice."""
    h = np.zeros((128, 128))
    for j in range(n_houses):
        r, c = 10 * (j // 12) + 1, 10 * (j % 12) + 1
        h[r:r + 6, c:c + 5] = rng.uniform(0.1, 1.0)
    return h


def test_population_table_and_lines():
    rng = np.random.default_rng(0)
    like = [_paper_like_map(n, rng) for n in (0, 60, 70, 80, 90, 100, 110, 40, 50, 65)]  # 1 of 10 empty
    dense = [np.pad(np.full((100, 100), 0.5), 14) for _ in range(4)]  # one big block: 61% built, 1 building
    pops = {"like": _fake_maps(like), "dense": _fake_maps(dense, squares=[("bundled:helsinki", 0, 0)] * 3
                                                           + [("bundled:kotka", 0, 0)], source="osm:helsinki,kotka",
                                                           select="paper")}
    t = population_table(pops)
    assert list(t.index) == [PAPER_ROW, "like", "dense"]
    assert t.loc[PAPER_ROW, "matches the paper's"] == "reference" and t.loc[PAPER_ROW, "fraction_q50"] == 0.15
    assert t.loc[PAPER_ROW, "under_2pct"] == "3.5-28.5%"
    assert t.loc["like", "matches the paper's"] == "yes" and t.loc["like", "why not"] == ""
    assert t.loc["like", "area_m2_q50"] == 120.0 and t.loc["like", "under_2pct"] == "10.0%"
    assert t.loc["dense", "matches the paper's"] == "no" and "buildings per map" in t.loc["dense", "why not"]
    assert t.loc["dense", "n_maps"] == 4 and t.loc["dense", "cell_m"] == 2.0
    # a BuildingStats is a population too
    assert population_table({"s": _stats()}).loc["s", "matches the paper's"] == "yes"

    line = composition_line(pops["dense"])
    assert line.startswith("4 squares chosen like the paper's maps: 3 of Helsinki centre, 1 of Kotka (suburban);")
    assert "building fraction median 0.61" in line and "unlike the paper's maps" in line
    line = composition_line(pops["like"])
    assert line.startswith("10 synthetic maps (seeds 7-16);") and line.endswith("; like the paper's maps by their medians (the plan's rule; the tails may differ)")
    assert population_caveat(pops["like"]) == ""
    assert population_caveat(pops["dense"]).startswith("judged on maps unlike the paper's: ")


@pytest.mark.parametrize("select, ok", [("paper", True), ("all", True), ("best", False)])
def test_the_schema_takes_the_selections(select, ok):
    from snakemake.exceptions import WorkflowError
    from snakemake.utils import validate

    config = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())
    config["study"]["real"]["select"] = select
    if ok:
        validate(config, str(ROOT / "schemas" / "config.schema.yaml"))
    else:
        with pytest.raises(WorkflowError):
            validate(config, str(ROOT / "schemas" / "config.schema.yaml"))
