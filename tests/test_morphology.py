"""Morphology statistics (open runs, orientation spread, footprints) and the osm: map source."""

import numpy as np
import pytest

from repro.maps import morphology as mo
from repro.maps.environments import (check_map_scale, check_source, crop_mask, osm_extracts, osm_mask, resample_mask,
                                sample_environment)
from repro.base.errors import ReproError

S2 = np.sqrt(2.0)


# --------------------------------------------------------------------------------------------
# Open runs
# --------------------------------------------------------------------------------------------


def test_open_runs_by_hand():
    m = np.zeros((3, 4), dtype=bool)
    m[1, 1] = True
    assert sorted(mo.open_runs(m, "rows")) == [1, 2, 4, 4]
    assert sorted(mo.open_runs(m, "cols")) == [1, 1, 3, 3, 3]
    # NW-SE diagonals j - i = 3..-2: 1; 2; 3; (0,0) | (2,2): 1, 1; 2; 1
    assert sorted(mo.open_runs(m, "diag") / S2) == pytest.approx([1, 1, 1, 1, 2, 2, 3])
    # NE-SW anti-diagonals i + j = 0..5: 1; 2; (0,2) | (2,0): 1, 1; 3; 2; 1
    assert sorted(mo.open_runs(m, "anti") / S2) == pytest.approx([1, 1, 1, 1, 2, 2, 3])
    # metres: cell_m scales every run; a diagonal step is sqrt(2) cells
    assert sorted(mo.open_runs(m, "rows", cell_m=2.0)) == [2, 4, 8, 8]
    assert max(mo.open_runs(m, "diag", cell_m=2.0)) == pytest.approx(3 * 2 * S2)


def test_open_runs_diagonal_street_and_totals():
    n = 9
    m = np.ones((n, n), dtype=bool)
    np.fill_diagonal(m, False)  # one NW-SE diagonal street through the map
    assert list(mo.open_runs(m, "diag") / S2) == pytest.approx([n])
    assert sorted(mo.open_runs(m, "anti") / S2) == pytest.approx([1] * n)
    assert list(mo.open_runs(m, "rows")) == [1] * n
    rng = np.random.default_rng(0)
    r = rng.uniform(size=(17, 23)) < 0.4
    street = int((~r).sum())
    for d, step in mo.DIRECTIONS.items():  # every street cell lies in exactly one run of each direction
        assert mo.open_runs(r, d).sum() == pytest.approx(street * step)
    assert mo.open_runs(np.ones((5, 5), bool), "rows").size == 0
    assert list(mo.open_runs(np.zeros((4, 6), bool), "cols")) == [4] * 6
    with pytest.raises(ValueError, match="direction"):
        mo.open_runs(r, "up")


def test_run_stats_cell_weighted():
    s = mo.run_stats([1, 1, 1, 10])
    assert s["median_m"] == 1 and s["cell_median_m"] == 10 and s["n_runs"] == 4


# --------------------------------------------------------------------------------------------
# Orientation spread
# --------------------------------------------------------------------------------------------


def _grid(angle_deg, n=256, spacing=32, width=8):
    rr, cc = np.mgrid[0:n, 0:n].astype(float)
    a = np.radians(angle_deg)
    u = cc * np.cos(a) + rr * np.sin(a)
    v = -cc * np.sin(a) + rr * np.cos(a)
    return ((u % spacing) >= width) & ((v % spacing) >= width)  # blocks between perpendicular streets


def test_orientation_spread_grid_rotated_random():
    from scipy import ndimage

    g0, g45 = mo.orientation_spread(_grid(0)), mo.orientation_spread(_grid(45))
    rng = np.random.default_rng(1)
    blobs = ndimage.gaussian_filter(rng.normal(size=(256, 256)), 4) > 0
    rnd = mo.orientation_spread(blobs)
    assert g0["spread"] < 0.25 and g45["spread"] < 0.25 and abs(g0["spread"] - g45["spread"]) < 0.1
    assert rnd["spread"] > 0.8
    assert g0["entropy"] < rnd["entropy"] and g45["entropy"] < rnd["entropy"]
    assert min(g0["dominant_deg"], 90 - g0["dominant_deg"]) < 5
    assert abs(g45["dominant_deg"] - 45) < 5
    empty = mo.orientation_spread(np.zeros((32, 32), bool))
    assert np.isnan(empty["spread"]) and empty["edge_weight"] == 0


def test_edge_orientation_convention():
    m = np.zeros((64, 64), bool)
    m[:, 32:] = True  # one north-south edge
    w, edges = mo.orientation_histogram(m)
    assert edges[np.argmax(w)] <= 90 < edges[np.argmax(w) + 1]
    w, edges = mo.orientation_histogram(m.T)  # one west-east edge
    assert np.argmax(w) in (0, len(w) - 1)


# --------------------------------------------------------------------------------------------
# Footprints and summaries
# --------------------------------------------------------------------------------------------


def test_footprints_and_summary():
    m = np.zeros((10, 10), bool)
    m[1:3, 1:4] = True  # 6 cells
    m[6:9, 6:9] = True  # 9 cells
    m[5, 0] = True  # 1 cell
    assert sorted(mo.footprint_areas(m, cell_m=2.0)) == [4, 24, 36]
    assert mo.building_fraction(m) == pytest.approx(16 / 100)
    table, pooled = mo.summarise([m, np.zeros((10, 10), bool)], cell_m=1.0, ids=["a", "b"])
    assert list(table.index) == ["a", "b"] and table.loc["a", "n_buildings"] == 3 and table.loc["b", "n_buildings"] == 0
    assert np.isnan(table.loc["b", "area_median_m2"]) and table.loc["b", "rows_median_m"] == 10
    assert pooled["n_maps"] == 2 and len(pooled["areas_m2"]) == 3
    assert len(pooled["runs"]["diagonals"]) == len(pooled["runs"]["diag"]) + len(pooled["runs"]["anti"])
    assert mo.ks_distance([1, 2, 3], [1, 2, 3]) == 0 and mo.ks_distance([1, 2], [5, 6]) == 1
    assert np.isnan(mo.ks_distance([], [1]))


# --------------------------------------------------------------------------------------------
# The osm: source
# --------------------------------------------------------------------------------------------


def test_osm_source_bit_identical_and_crop_fraction():
    a = sample_environment(64, 11, source="osm:helsinki,kotka", crop_px=128)
    b = sample_environment(64, 11, source="osm:helsinki,kotka", crop_px=128)
    assert np.array_equal(a.heights, b.heights) and a.heights.tobytes() == b.heights.tobytes()
    assert a.meta == b.meta and a.meta["source"] == "osm" and a.meta["extract"] in ("bundled:helsinki", "bundled:kotka")
    # the crop is the extract's window at crop_origin; the map is its resampling
    full = osm_mask(a.meta["extract"])
    r0, c0 = a.meta["crop_origin"]
    window = full[r0:r0 + 128, c0:c0 + 128]
    assert window.shape == (128, 128)
    cells = resample_mask(window, 64)
    assert np.array_equal(a.labels > 0, cells)
    assert abs(a.building_fraction - window.mean()) < 0.05
    # native resolution: the map's building fraction is the crop's exactly
    n = sample_environment(64, 5, source="osm:kotka", crop_px=64)
    r0, c0 = n.meta["crop_origin"]
    assert n.building_fraction == pytest.approx(osm_mask("bundled:kotka")[r0:r0 + 64, c0:c0 + 64].mean())
    # seeds pick both extracts, and a list of one is that extract
    picked = {sample_environment(32, s, source="osm:helsinki,kotka", crop_px=64).meta["extract"] for s in range(12)}
    assert picked == {"bundled:helsinki", "bundled:kotka"}
    assert osm_extracts("osm:helsinki, bundled:kotka") == ("bundled:helsinki", "bundled:kotka")


def test_osm_mask_cached_and_read_only():
    m1, m2 = osm_mask("bundled:kotka"), osm_mask("bundled:kotka")
    assert m1 is m2 and not m1.flags.writeable and m1.dtype == bool
    crop, _ = crop_mask(m1, 64, np.random.default_rng(0))
    crop[0, 0] = not crop[0, 0]  # crops are copies


def test_osm_crop_fits():
    assert check_map_scale(128, 512, "osm:helsinki,kotka") == 512
    with pytest.raises(ReproError, match="does not fit in bundled:bubenec") as e:
        check_map_scale(128, 512, "osm:bubenec,kotka")
    assert "\n" not in str(e.value)
    with pytest.raises(ReproError, match="does not fit"):
        sample_environment(128, 0, source="osm:helsinki", crop_px=1280)


@pytest.mark.parametrize("source, match", [
    ("osm:", "needs footprint sources"),
    ("osm: ", "needs footprint sources"),
    ("osm:helsinki,,kotka", "without empty items"),
    ("osm:paris", "neither a bundled extract"),
    ("osm:bundled:paris", "unknown bundled extract"),
    ("osm:/no/such/file.osm.pbf", "neither a bundled extract"),
    ("osm:helsinki,helsinki", "listed twice"),
    ("osm", "unknown environment source"),
    ("masks:", "needs a folder"),
    ("nowhere", "unknown environment source"),
])
def test_bad_sources_one_line(source, match):
    with pytest.raises(ReproError, match=match) as e:
        check_source(source)
    assert "\n" not in str(e.value)


def test_osm_spec_files(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    for spec, match in [(f"osm:{tmp_path}", "is a folder"), (f"osm:{tmp_path / 'notes.txt'}", "not a footprint file")]:
        with pytest.raises(ReproError, match=match):
            check_source(spec)
    assert check_source("synthetic") == "synthetic" and check_source("osm:helsinki,kotka") == "osm:helsinki,kotka"
    bad = tmp_path / "broken.geojson"
    bad.write_text("{not json")
    with pytest.raises(ReproError):
        sample_environment(32, 0, source=f"osm:{bad}", crop_px=64)
