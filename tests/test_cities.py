"""Real cities in and out: repro import (OSM, footprints, surface models), the metric model, the
georeferenced outputs, and the checks against outside tools (GDAL's gdal_viewshed, geopandas)."""

import json
import shutil
import subprocess

import numpy as np
import pytest

from repro.geodata import cities
from repro.geodata import metric
from repro.interfaces.cli import main

gpd = pytest.importorskip("geopandas")
rasterio = pytest.importorskip("rasterio")
shapely = pytest.importorskip("shapely")

GDAL = shutil.which("gdal_viewshed")
# a neighbourhood of the bundled Helsinki extract (Kamppi / Kluuvi), about 280 m x 330 m
NB = "24.940,60.165,24.945,60.168"


def run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own errors: the usage, then one error line
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def files(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture(scope="module")
def nb(tmp_path_factory):
    """The neighbourhood imported at 2 m with its heights GeoTIFF."""
    d = tmp_path_factory.mktemp("nb")
    assert main(["import", "bundled:helsinki", "--bbox", NB, "--cell-m", "2", "--geotiff", str(d / "h.tif"),
                 "--out", str(d / "nb.npy")]) == 0
    return d


# ---------------------------------------------------------------------------------------------
# Import
# ---------------------------------------------------------------------------------------------


def test_helsinki_bundle(nb):
    h = np.load(nb / "nb.npy")
    meta = metric.load_meta(nb / "nb.npy", h.shape)
    assert meta.crs == "EPSG:32635"  # UTM 35N: Helsinki is at 24.9 E
    assert meta.cell_m == 2.0 and meta.m_per_unit == 2.0 * max(h.shape)
    assert meta.attribution == cities.OSM_ATTRIBUTION and "ODbL" in meta.licence
    assert meta.n_buildings > 20
    # the .npy is in domain units: metres / m_per_unit; the top is the tallest roof rounded up
    hm = metric.to_metres(h, meta)
    assert meta.top_m == np.ceil(hm.max() - 1e-4)
    assert h.dtype == np.float32 and h.max() <= np.float32(meta.top_m / meta.m_per_unit)
    # the grid covers the bbox: its corners, back in lon/lat, lie within one cell of it
    from pyproj import Transformer

    w, s, e, n = (float(v) for v in NB.split(","))
    a, _, c, _, ee, f = meta.transform
    x1, y0 = c + a * h.shape[1], f + ee * h.shape[0]
    lon, lat = Transformer.from_crs(meta.crs, 4326, always_xy=True).transform([c, x1], [f, y0])
    assert lon[0] <= w + 1e-4 and lon[1] >= e - 1e-4 and lat[0] >= n - 1e-4 and lat[1] <= s + 1e-4


def test_osm_heights_land_on_their_polygons(tmp_path):
    """Every building with a height tag: the cells whose centres its polygon (projected with
    pyproj) contains carry at least its height (the tallest wins where parts overlap), and cells
    outside every footprint are ground."""
    fp = cities.read_osm(cities.bundled_extract("helsinki"))
    heights, facts = cities.import_map("bundled:helsinki", cell_m=1.0)
    grid = facts["grid"]
    proj = gpd.GeoSeries(fp.geoms, crs=4326).to_crs(grid.crs).to_numpy()
    rows, cols = np.mgrid[0:grid.shape[0], 0:grid.shape[1]]
    xs, ys = grid.x0 + (cols + 0.5) * grid.cell_m, grid.y0 - (rows + 0.5) * grid.cell_m
    inside_any = np.zeros(grid.shape, dtype=bool)
    checked = 0
    for g, hm in zip(proj, fp.height_m):
        x0, y0, x1, y1 = g.bounds
        c0, c1 = int((x0 - grid.x0) // 1), int((x1 - grid.x0) // 1) + 1
        r0, r1 = int((grid.y0 - y1) // 1), int((grid.y0 - y0) // 1) + 1
        if r1 <= 0 or c1 <= 0 or r0 >= grid.shape[0] or c0 >= grid.shape[1]:
            continue
        sl = (slice(max(r0, 0), r1), slice(max(c0, 0), c1))
        inside = shapely.contains_xy(g, xs[sl], ys[sl])
        inside_any[sl] |= inside
        if inside.any():
            assert np.all(heights[sl][inside] >= hm - 1e-9)
            checked += 1
    assert checked > 400
    assert np.all(heights[~inside_any] == 0)
    assert np.all(heights[inside_any] > 0)


def test_footprints_cells_and_tallest_wins(tmp_path):
    """Hand-made footprints in UTM 33N, two overlapping: each cell is the tallest footprint that
    contains its centre, exactly."""
    from shapely.affinity import rotate

    x0, y0 = 458000.3, 5549000.7
    polys = [
        shapely.box(x0 + 5, y0 + 5, x0 + 25, y0 + 17),
        rotate(shapely.box(x0 + 30, y0 + 4, x0 + 44, y0 + 30), 30, origin="centroid"),
        shapely.box(x0 + 15, y0 + 10, x0 + 33, y0 + 24),  # overlaps both
        shapely.Polygon([(x0 + 2, y0 + 30), (x0 + 20, y0 + 30), (x0 + 20, y0 + 34), (x0 + 6, y0 + 34),
                         (x0 + 6, y0 + 44), (x0 + 2, y0 + 44)]),  # an L
    ]
    hs = [12.0, 30.5, 20.0, None]
    df = gpd.GeoDataFrame({"h": hs}, geometry=polys, crs=32633)
    src = tmp_path / "fp.gpkg"
    df.to_file(src, layer="buildings")
    for cell in (1.0, 2.0, 0.7):
        heights, facts = cities.import_map(str(src), cell_m=cell, height_column="h", default_height_m=7.0)
        grid = facts["grid"]
        assert grid.crs.to_epsg() == 32633  # a metric CRS is kept
        rows, cols = np.mgrid[0:grid.shape[0], 0:grid.shape[1]]
        xs, ys = grid.x0 + (cols + 0.5) * cell, grid.y0 - (rows + 0.5) * cell
        expect = np.zeros(grid.shape)
        for g, hm in zip(polys, [12.0, 30.5, 20.0, 7.0]):
            expect = np.where(shapely.contains_xy(g, xs, ys), np.maximum(expect, hm), expect)
        np.testing.assert_array_equal(heights, expect)
        assert facts["heights"]["found_by"] == {"column": 3, "default": 1}


def test_web_mercator_is_projected_to_utm():
    """momepy's Bubenec blocks come in EPSG:3857, whose unit is cos(50.1 deg) = 0.64 m on the
    ground there: imported, they are in UTM 33N and their burned area is their area on the ground."""
    heights, facts = cities.import_map("bundled:bubenec", cell_m=0.5)
    grid = facts["grid"]
    assert grid.crs.to_epsg() == 32633
    df = gpd.read_file(cities.bundled_extract("bubenec"), layer="buildings")
    ground = df.to_crs(32633).union_all().area
    merc = df.union_all().area
    burned = float((heights > 0).sum()) * 0.25
    assert burned == pytest.approx(ground, rel=0.02)
    assert merc / ground == pytest.approx(1 / np.cos(np.radians(50.1)) ** 2, rel=0.03)  # the trap, avoided


def _write_tif(path, data, transform, crs="EPSG:32635", nodata=None):
    from rasterio.transform import Affine

    with rasterio.open(path, "w", driver="GTiff", width=data.shape[1], height=data.shape[0], count=1,
                       dtype="float32", crs=crs, transform=Affine(*transform), nodata=nodata) as dst:
        dst.write(data.astype(np.float32), 1)


def test_surface_model_max_resampling_dtm_and_nodata(tmp_path):
    """A 0.5 m DSM over a sloping DTM: DSM - DTM resampled to 2 m with the maximum keeps a
    one-pixel pole; nodata becomes ground and is counted."""
    rng = np.random.default_rng(0)
    m = 80
    ground = 30 + np.add.outer(np.arange(m) * 0.05, np.arange(m) * 0.02)
    above = np.zeros((m, m))
    above[10:30, 12:40] = 15.0  # a building
    above[50, 61] = 8.0  # a pole, one 0.5 m pixel
    above += rng.uniform(0, 0.01, (m, m))
    dsm = ground + above
    dsm[70:, :5] = -9999.0
    tr = [0.5, 0, 385000.0, 0, -0.5, 6672000.0]
    _write_tif(tmp_path / "dsm.tif", dsm, tr, nodata=-9999.0)
    _write_tif(tmp_path / "dtm.tif", ground, tr)
    heights, facts = cities.import_map(str(tmp_path / "dsm.tif"), cell_m=2.0, dtm=str(tmp_path / "dtm.tif"))
    assert heights.shape == (20, 20)
    assert heights[50 // 4, 61 // 4] == pytest.approx(8.0, abs=0.011)  # the pole survives
    assert heights[3:7, 3:10].min() == pytest.approx(15.0, abs=0.011)
    assert facts["source"]["nodata_cells"] > 0
    assert heights[19, 0] == 0.0
    # alone, a DSM is taken as heights above ground (an nDSM): one of elevations is refused
    with pytest.raises(cities.ReproError, match="absolute DSM"):
        cities.import_map(str(tmp_path / "dsm.tif"), cell_m=2.0)
    _write_tif(tmp_path / "ndsm.tif", above, tr)
    h2, _ = cities.import_map(str(tmp_path / "ndsm.tif"), cell_m=2.0)
    np.testing.assert_allclose(h2, heights, atol=0.011)
    # a bbox selects part of the raster (lon/lat of the raster's own UTM grid)
    from pyproj import Transformer

    lon, lat = Transformer.from_crs(32635, 4326, always_xy=True).transform([385000.0 + 1, 385000.0 + 20],
                                                                          [6672000.0 - 20, 6672000.0 - 1])
    h3, f3 = cities.import_map(str(tmp_path / "ndsm.tif"), cell_m=2.0, bbox=(lon[0], lat[0], lon[1], lat[1]))
    assert h3.shape[0] <= 11 and h3.shape[1] <= 11 and f3["bbox_lonlat"] is not None
    np.testing.assert_allclose(h3, heights[: h3.shape[0], : h3.shape[1]], atol=0.011)


def test_surface_model_off_the_lattice_keeps_its_cells(tmp_path):
    """A raster whose origin is not a multiple of its cell size: at its own cell size (and at
    multiples of it) each cell is exactly the pixels it holds, not grown into its neighbours."""
    m = 40
    above = np.zeros((m, m))
    above[10:20, 10:20] = 12.0
    above[30, 30] = 5.0
    _write_tif(tmp_path / "off.tif", above, [1.0, 0, 385000.5, 0, -1.0, 6672000.5])
    h1, f1 = cities.import_map(str(tmp_path / "off.tif"), cell_m=1.0)
    np.testing.assert_array_equal(h1, above)
    assert f1["grid"].x0 == 385000.5 and f1["grid"].y0 == 6672000.5
    h2, _ = cities.import_map(str(tmp_path / "off.tif"), cell_m=2.0)
    assert int((h2 > 0).sum()) == 25 + 1  # the 10 x 10 block is 5 x 5 cells, the pole one


def test_metric_crs_by_its_scale_on_the_ground():
    """A CRS is kept when it is true to scale where the map lies (UTM, the Swiss grid, an oblique
    Mercator), replaced by UTM when it is not (Web Mercator, Plate Carree at 60 N)."""
    from pyproj import CRS

    assert cities.metric_crs(CRS.from_epsg(32635), 24.94, 60.17).to_epsg() == 32635
    assert cities.metric_crs(CRS.from_epsg(2056), 7.44, 46.95).to_epsg() == 2056
    assert cities.metric_crs(CRS.from_epsg(3857), 24.94, 60.17).to_epsg() == 32635
    assert cities.metric_crs(CRS.from_epsg(32662), 24.94, 60.17).to_epsg() == 32635
    assert cities.metric_crs(CRS.from_epsg(4326), 14.4, 50.1).to_epsg() == 32633
    with pytest.raises(cities.ReproError, match="true to scale"):
        cities.metric_crs(CRS.from_epsg(4326), 24.94, 60.17, override="EPSG:3857")


def test_bbox_beyond_the_extract_is_clipped_to_it():
    """Nothing is known beyond an extract's extent: a bbox that reaches past it is cut to it
    (and the sidecar says so) instead of inventing open street there."""
    heights, facts = cities.import_map("bundled:helsinki", bbox=(24.930, 60.160, 24.940, 60.168), cell_m=2.0)
    clipped = facts["source"]["bbox_clipped_to_extent"]
    assert clipped[0] >= 24.935 and clipped[1] >= 60.164
    assert facts["bbox_lonlat"] == clipped
    # the counts of how heights were found are those of the footprints kept, not the whole file's
    found = facts["heights"]["found_by"]
    assert sum(found[k] for k in ("height", "levels", "default")) == facts["n_buildings"] + facts["n_parts"]
    assert facts["n_buildings"] < 446


def test_geographic_raster_is_projected(tmp_path):
    data = np.zeros((60, 60))
    data[20:30, 20:30] = 10.0
    _write_tif(tmp_path / "ll.tif", data, [0.0001, 0, 24.94, 0, -0.00005, 60.168], crs="EPSG:4326")
    heights, facts = cities.import_map(str(tmp_path / "ll.tif"), cell_m=1.0)
    assert facts["grid"].crs.to_epsg() == 32635
    # 10 x 10 pixels of 0.0001 deg lon (5.56 m) by 0.00005 deg lat (5.57 m): about 3100 m^2
    assert float((heights > 0).sum()) == pytest.approx(55.6 * 55.7, rel=0.08)


# ---------------------------------------------------------------------------------------------
# Bad input: one line, exit 2, nothing written
# ---------------------------------------------------------------------------------------------


def _bad_rasters(tmp_path):
    d = np.zeros((10, 10))
    d[2:4, 2:4] = 5
    with rasterio.open(tmp_path / "nocrs.tif", "w", driver="GTiff", width=10, height=10, count=1, dtype="float32") as f:
        f.write(d.astype(np.float32), 1)
    _write_tif(tmp_path / "a.tif", d, [1, 0, 385000.0, 0, -1, 6672000.0])
    _write_tif(tmp_path / "b.tif", d, [2, 0, 385000.0, 0, -2, 6672000.0])


@pytest.mark.parametrize("case, argv, words", [
    ("bbox outside", ["bundled:helsinki", "--bbox", "25.5,61.0,25.6,61.1"], "outside"),
    ("empty selection", ["bundled:helsinki", "--bbox", "24.9352,60.1642,24.9354,60.1643"], "no building"),
    ("no crs", ["{d}/nocrs.tif"], "no CRS"),
    ("grids differ", ["{d}/a.tif", "--dtm", "{d}/b.tif"], "different grids"),
    ("no column", ["bundled:bubenec", "--height-column", "height"], "no column 'height'"),
    ("too large", ["bundled:helsinki", "--cell-m", "0.01"], "larger --cell-m"),
    ("bad bbox", ["bundled:helsinki", "--bbox", "25,60,24,61"], "W < E"),
    ("missing file", ["{d}/nothing.pbf"], "does not exist"),
    ("unknown bundled", ["bundled:atlantis"], "unknown bundled"),
    ("not npy", ["bundled:helsinki", "--out", "{d}/x.tif"], "must end in .npy"),
    ("dtm with footprints", ["bundled:bubenec", "--dtm", "{d}/a.tif"], "--dtm goes with"),
    ("geotiff is the bundle", ["bundled:bubenec", "--geotiff", "{d}/out.json"], "its own file name"),
])
def test_import_bad_input(tmp_path, capsys, case, argv, words):
    _bad_rasters(tmp_path)
    before = files(tmp_path)
    argv = [a.format(d=tmp_path) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "out.npy")]
    code, out, err = run(capsys, "import", *argv)
    assert code == 2, (case, err)
    last = err.rstrip("\n").split("\n")[-1]
    assert last.startswith("repro") and words in last, err
    assert err.count("\n") == 1 or err.startswith("usage:"), err  # one line, or argparse's usage and one line
    assert files(tmp_path) == before


def test_metric_flags_need_a_sidecar(tmp_path, capsys, nb):
    h = np.zeros((8, 8))
    np.save(tmp_path / "plain.npy", h)
    code, _, err = run(capsys, "place", "--heights", tmp_path / "plain.npy", "--mount-m", "4", "--out", tmp_path / "r.json")
    assert code == 2 and "needs a map in metres" in err
    code, _, err = run(capsys, "place", "--heights", tmp_path / "plain.npy", "--geojson", tmp_path / "s.geojson",
                       "--out", tmp_path / "r.json")
    assert code == 2 and "georeferenced" in err
    code, _, err = run(capsys, "place", "--heights", nb / "nb.npy", "--top", "1", "--out", tmp_path / "r.json")
    assert code == 2 and "--top-m" in err
    assert files(tmp_path) == ["plain.npy"]
    # a result never overwrites the map's sidecar, the map, or another output
    before = (nb / "nb.json").read_bytes()
    for extra in (["--out", nb / "nb.json"], ["--out", tmp_path / "r.json", "--geojson", nb / "nb.json"],
                  ["--out", tmp_path / "r.json", "--csv", tmp_path / "r.json"],
                  ["--out", tmp_path / "r.json", "--gpkg", nb / "nb.npy"]):
        code, _, err = run(capsys, "place", "--heights", nb / "nb.npy", *extra)
        assert code == 2 and "own file name" in err, err
    assert (nb / "nb.json").read_bytes() == before
    # a sidecar for another shape is refused
    np.save(tmp_path / "other.npy", np.zeros((5, 5)))
    shutil.copy(nb / "nb.json", tmp_path / "other.json")
    code, _, err = run(capsys, "coverage", "--heights", tmp_path / "other.npy")
    assert code == 2 and "sidecar" in err and "5 x 5" in err


# ---------------------------------------------------------------------------------------------
# Out: results in metres, GeoJSON / GeoPackage / CSV, the coverage GeoTIFF, checked by others
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def placed(nb):
    d = nb
    code = main(["place", "--heights", str(d / "nb.npy"), "--k", "3", "--target", "0.8", "--quiet",
                 "--geojson", str(d / "s.geojson"), "--gpkg", str(d / "s.gpkg"), "--csv", str(d / "s.csv"),
                 "--out", str(d / "r.json")])
    assert code == 0
    return json.loads((d / "r.json").read_text())


def test_result_in_metres(nb, placed):
    meta = metric.load_meta(nb / "nb.npy")
    m = placed["metric"]
    h = np.load(nb / "nb.npy").astype(np.float64)
    hm = metric.to_metres(h, meta)
    # V_free in m^3 is cell_m^2 x sum(top_m - heights_m), independently of the domain units
    assert m["free_volume_m3"] == pytest.approx(4.0 * np.sum(meta.top_m - hm), rel=1e-5)
    assert m["mount_m"] == metric.DEFAULT_MOUNT_M
    assert m["covered_m3"][-1] == pytest.approx(m["free_volume_m3"] * placed["coverage"][-1][-1], rel=1e-9)
    assert placed["parameters"]["sensor_height"] == pytest.approx(4.0 / meta.m_per_unit)


def test_geojson_reads_back_with_its_crs(nb, placed):
    meta = metric.load_meta(nb / "nb.npy")
    sensors = np.array(placed["sensors"])
    g = gpd.read_file(nb / "s.geojson")
    assert g.crs.to_epsg() == 4326
    assert len(g) == len(sensors)
    np.testing.assert_array_equal(g[["row", "col"]].to_numpy(), sensors)
    x, y = metric.cell_centres(meta, sensors[:, 0], sensors[:, 1])
    back = g.to_crs(meta.crs)
    np.testing.assert_allclose(back.geometry.x, x, atol=1e-3)
    np.testing.assert_allclose(back.geometry.y, y, atol=1e-3)
    np.testing.assert_allclose(g["cov3"], np.array(placed["coverage"])[:, 2])
    gp = gpd.read_file(nb / "s.gpkg")
    assert gp.crs.to_epsg() == 32635
    np.testing.assert_allclose(gp.geometry.x, x, atol=1e-6)
    import pandas as pd

    csv = pd.read_csv(nb / "s.csv")
    np.testing.assert_allclose(csv["x"], x, atol=1e-6)
    np.testing.assert_array_equal(csv["order"], np.arange(1, len(sensors) + 1))


def test_coverage_raster(nb, placed, capsys):
    code, out, err = run(capsys, "coverage", "--heights", nb / "nb.npy", "--sensors", nb / "r.json",
                         "--raster", nb / "cov.tif")
    assert code == 0, err
    res = json.loads(out)
    with rasterio.open(nb / "cov.tif") as src:
        assert src.crs.to_epsg() == 32635
        meta = metric.load_meta(nb / "nb.npy")
        assert list(src.transform)[:6] == meta.transform
        assert src.count == 4
        bands = src.read()
        assert "seen by >= 3" in src.descriptions[2] and "1.5 m" in src.descriptions[3]
    h = np.load(nb / "nb.npy").astype(np.float64)
    free = np.float32(res["top"]) - h
    # band i, weighted by each column's free height, is the order-i coverage
    for i in range(3):
        b = np.nan_to_num(bands[i].astype(np.float64))
        assert np.sum(b * free) / np.sum(free) == pytest.approx(res["coverage"][i], rel=1e-4)
    assert np.all(np.diff(np.nan_to_num(bands[:3]), axis=0) <= 1e-6)  # seen by >= i+1 is within >= i
    counts = bands[3]
    assert counts.max() <= res["n_sensors"] and counts.min() >= 0
    # a sensor sees the point 1.5 m above its own cell
    r, c = placed["sensors"][0]
    assert counts[r, c] >= 1


def test_gdal_viewshed_on_the_exported_geotiff(nb, tmp_path, capsys, needs_gdal):
    """GDAL's viewshed on the heights GeoTIFF, with its real georeference and -oz = the mount,
    gives our viewshed in metres (max(GDAL's DEM output, the ground) = g)."""
    meta = metric.load_meta(nb / "nb.npy")
    h = np.load(nb / "nb.npy")
    street = np.argwhere(h == 0)
    rng = np.random.default_rng(4)
    with rasterio.open(nb / "h.tif") as src:
        hm = src.read(1).astype(np.float64)
        assert src.crs.to_epsg() == 32635
    np.testing.assert_allclose(hm, metric.to_metres(h.astype(np.float64), meta), atol=1e-4)
    for i, (r, c) in enumerate(street[rng.choice(len(street), 3, replace=False)]):
        mount = [4.0, 0.0, 9.5][i]
        code, _, err = run(capsys, "viewshed", "--heights", nb / "nb.npy", "--sensor", f"{r},{c}", "--mount-m", mount,
                           "--raster", tmp_path / "g.tif", "--out", tmp_path / "g.npy")
        assert code == 0, err
        with rasterio.open(tmp_path / "g.tif") as src:
            ours = src.read(1).astype(np.float64)
        x, y = metric.cell_centres(meta, r, c)
        out = tmp_path / f"gdal{i}.tif"
        subprocess.run([GDAL, "-q", "-om", "DEM", "-cc", "0", "-oz", repr(mount), "-ox", repr(float(x)), "-oy",
                        repr(float(y)), str(nb / "h.tif"), str(out)], check=True, capture_output=True)
        with rasterio.open(out) as src:
            theirs = np.maximum(src.read(1).astype(np.float64), hm)
        np.testing.assert_allclose(ours, theirs, atol=2e-3)  # float32 in domain units vs float32 metres
