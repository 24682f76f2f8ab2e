"""Georeferenced outputs (repro.geodata.georef): the sensor table, GeoJSON / GeoPackage / CSV, coverage
bands, pedestrian counts and GeoTIFFs, read back with the tools a GIS user has."""

import json
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest
from pyproj import CRS, Transformer

from conftest import blocky_map
from repro.geodata import georef
from repro.engine.objective import psi_of
from repro.base.errors import ReproError
from repro.geodata.metric import MapMeta, to_units, volume_m3
from repro.engine.viewsheds import viewshed

M, N = 20, 30
CELL = 2.0
TRANSFORM = [2.0, 0.0, 385412.0, 0.0, -2.0, 6673150.0]


def make_meta(shape=(M, N), transform=TRANSFORM, crs="EPSG:32635", top_m=30.0):
    wkt = CRS.from_user_input(crs).to_wkt() if crs else None
    return MapMeta(shape=shape, cell_m=CELL, top_m=top_m, crs=crs, crs_wkt=wkt, transform=transform)


@pytest.fixture
def meta():
    return make_meta()


@pytest.fixture
def heights(meta):
    """A 20 x 30 map in domain units, buildings up to 0.5 (15 m of 60 m per unit), top 30 m."""
    h = blocky_map(max(M, N), seed=5)[:M, :N] * 0.5
    return h


@pytest.fixture
def placed(meta, heights):
    """Four sensors on street cells, with gains and cumulative coverage, the second fixed."""
    street = np.argwhere(heights == 0)
    sensors = street[[0, 57, 131, len(street) - 1]]
    mount = np.array([to_units(4.0, meta), to_units(4.0, meta), to_units(6.0, meta), 0.0])
    gains = np.array([0.05, 0.03, 0.02, 0.01])
    cov = np.cumsum(np.array([[0.5, 0.2, 0.1], [0.2, 0.3, 0.1], [0.1, 0.2, 0.3], [0.05, 0.1, 0.2]]), axis=0)
    fixed = np.array([False, True, False, False])
    table = georef.sensor_table(meta, sensors, mount, gains, cov, fixed, heights_units=heights)
    return sensors, mount, gains, cov, fixed, table


# ---------------------------------------------------------------------------------------------
# The table
# ---------------------------------------------------------------------------------------------


def test_table_columns_and_cell_centres(meta, heights, placed):
    sensors, mount, gains, cov, fixed, t = placed
    assert list(t.columns) == ["order", "row", "col", "x", "y", "lon", "lat", "ground_m", "mount_m", "z_m",
                               "gain", "gain_m3", "cov1", "cov2", "cov3", "fixed"]
    assert t["order"].tolist() == [1, 2, 3, 4]
    np.testing.assert_array_equal(t[["row", "col"]].to_numpy(), sensors)
    # the centre of cell (r, c): x = c0 + (c + 1/2) * 2, y = f0 - (r + 1/2) * 2
    np.testing.assert_array_equal(t["x"], 385412.0 + (sensors[:, 1] + 0.5) * 2.0)
    np.testing.assert_array_equal(t["y"], 6673150.0 - (sensors[:, 0] + 0.5) * 2.0)
    np.testing.assert_allclose(t["mount_m"], [4.0, 4.0, 6.0, 0.0], rtol=1e-12)
    np.testing.assert_allclose(t["gain_m3"], [volume_m3(g, meta) for g in gains])
    np.testing.assert_allclose(t["gain_m3"], gains * 60.0 ** 3)
    np.testing.assert_array_equal(t[["cov1", "cov2", "cov3"]].to_numpy(), cov)
    assert t["fixed"].tolist() == fixed.tolist()


def test_table_ground_and_absolute_height(meta, heights):
    """A sensor on a roof: ground_m is the roof in metres, z_m adds the mount."""
    r, c = np.argwhere(heights > 0)[0]
    t = georef.sensor_table(meta, [[r, c]], to_units(3.0, meta), [0.1], [[0.2]], heights_units=heights)
    assert t["ground_m"][0] == pytest.approx(heights[r, c] * 60.0)
    assert t["ground_m"][0] > 0
    assert t["z_m"][0] == pytest.approx(heights[r, c] * 60.0 + 3.0)
    assert not t["fixed"][0]


def test_table_lon_lat_back_project(meta, placed):
    t = placed[-1]
    back = Transformer.from_crs("EPSG:4326", "EPSG:32635", always_xy=True)
    x, y = back.transform(t["lon"].to_numpy(), t["lat"].to_numpy())
    np.testing.assert_allclose(x, t["x"], atol=1e-6)
    np.testing.assert_allclose(y, t["y"], atol=1e-6)
    # near Helsinki (UTM 35N, zone centre 27 E)
    assert (24.5 < t["lon"]).all() and (t["lon"] < 25.5).all()
    assert (60.0 < t["lat"]).all() and (t["lat"] < 60.5).all()


# ---------------------------------------------------------------------------------------------
# Sensor files
# ---------------------------------------------------------------------------------------------


def test_geojson_rfc7946(tmp_path, meta, placed):
    import geopandas as gpd

    t = placed[-1]
    p = georef.write_sensors(tmp_path / "s.geojson", t, meta)
    raw = json.loads(p.read_text())
    assert raw["type"] == "FeatureCollection"
    assert "crs" not in raw  # RFC 7946: no crs member, the CRS is CRS84
    assert raw["name"] == "sensors"  # not the temporary file's name
    first = raw["features"][0]["geometry"]["coordinates"]
    assert first[0] == pytest.approx(t["lon"][0], abs=1e-7)  # longitude first
    assert first[1] == pytest.approx(t["lat"][0], abs=1e-7)
    g = gpd.read_file(p)
    assert g.crs.to_epsg() == 4326
    np.testing.assert_allclose(g.geometry.x, t["lon"], atol=1e-7)
    np.testing.assert_allclose(g.geometry.y, t["lat"], atol=1e-7)
    assert [c for c in g.columns if c != "geometry"] == list(t.columns)
    np.testing.assert_array_equal(g["row"], t["row"])
    np.testing.assert_allclose(g["gain_m3"], t["gain_m3"])
    assert g["fixed"].astype(bool).tolist() == t["fixed"].tolist()
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_gpkg_in_map_crs(tmp_path, meta, placed):
    import geopandas as gpd
    import pyogrio

    t = placed[-1]
    p = georef.write_sensors(tmp_path / "s.gpkg", t, meta)
    assert [name for name, _ in pyogrio.list_layers(p)] == ["sensors"]
    g = gpd.read_file(p, layer="sensors")
    assert g.crs.to_epsg() == 32635
    np.testing.assert_array_equal(g.geometry.x, t["x"])
    np.testing.assert_array_equal(g.geometry.y, t["y"])
    np.testing.assert_array_equal(g["x"], t["x"])
    assert g["order"].tolist() == t["order"].tolist()
    assert g["fixed"].astype(bool).tolist() == t["fixed"].tolist()
    assert not list(tmp_path.glob(".*"))


def test_gpkg_other_crs(tmp_path, placed, heights):
    """The GeoPackage and lon/lat follow the map's own CRS (here Helsinki's GK25), not a fixed one."""
    import geopandas as gpd

    sensors, mount, gains, cov, fixed, _ = placed
    meta = make_meta(crs="EPSG:3879", transform=[2.0, 0.0, 25496000.0, 0.0, -2.0, 6673000.0])
    t = georef.sensor_table(meta, sensors, mount, gains, cov, fixed, heights_units=heights)
    g = gpd.read_file(georef.write_sensors(tmp_path / "s.gpkg", t, meta))
    assert g.crs.to_epsg() == 3879
    np.testing.assert_array_equal(g.geometry.x, t["x"])
    x, y = Transformer.from_crs("EPSG:4326", "EPSG:3879", always_xy=True).transform(t["lon"], t["lat"])
    np.testing.assert_allclose(x, t["x"], atol=1e-6)
    np.testing.assert_allclose(y, t["y"], atol=1e-6)
    assert 24.9 < t["lon"].min() and t["lon"].max() < 25.0  # central Helsinki


def test_csv_round_trip(tmp_path, meta, placed):
    t = placed[-1]
    p = georef.write_sensors(tmp_path / "s.txt", t, meta, fmt="csv")
    first = p.read_text().splitlines()[0]
    assert not first.startswith("#") and first.split(",")[:7] == ["order", "row", "col", "x", "y", "lon", "lat"]
    back = pd.read_csv(p)
    assert (back["crs"] == "EPSG:32635").all()
    pd.testing.assert_frame_equal(back.drop(columns="crs"), t)


def test_format_from_extension(tmp_path, meta, placed):
    t = placed[-1]
    georef.write_sensors(tmp_path / "a.csv", t, meta)
    assert (tmp_path / "a.csv").read_text().startswith("order,")
    with pytest.raises(ReproError, match="extension"):
        georef.write_sensors(tmp_path / "a.shp", t, meta)
    with pytest.raises(ReproError, match="geojson, gpkg or csv"):
        georef.write_sensors(tmp_path / "a.csv", t, meta, fmt="kml")
    assert not (tmp_path / "a.shp").exists()


# ---------------------------------------------------------------------------------------------
# Rasters
# ---------------------------------------------------------------------------------------------


def brute_psi(heights, sensors, mount, k, top):
    gs = [np.minimum(np.maximum(viewshed(heights, s, m), heights), top) for s, m in zip(sensors, mount)]
    out = np.full((k,) + heights.shape, top)
    if gs:
        srt = np.sort(np.stack(gs), axis=0)
        out[: min(k, len(gs))] = srt[:k]
    return out


def test_coverage_bands_brute_force():
    h = np.array([[0.0, 0.2, 0.0, 1.0], [0.0, 0.0, 0.6, 0.0], [0.3, 0.0, 0.0, 0.0]])
    top = 1.0
    sensors = [(0, 0), (1, 3), (2, 1)]
    k = 4  # more orders than sensors: band 4 sees nothing
    psi = psi_of((viewshed(h, s) for s in sensors), k, top)
    bands = georef.coverage_bands(h, psi, top)
    assert bands.dtype == np.float32 and bands.shape == (k,) + h.shape
    ref = brute_psi(h, sensors, [0, 0, 0], k, top)
    for i in range(k):
        for r in range(h.shape[0]):
            for c in range(h.shape[1]):
                if h[r, c] >= top:
                    assert np.isnan(bands[i, r, c])
                else:
                    want = (top - ref[i, r, c]) / (top - h[r, c])
                    assert bands[i, r, c] == pytest.approx(want, abs=1e-6)
    assert np.isnan(bands[:, 0, 3]).all() and not np.isnan(bands[:, 0, 0]).any()
    assert np.nanmax(bands[3]) == 0.0
    assert np.nanmin(bands[0]) >= 0 and np.nanmax(bands[0]) == pytest.approx(1.0)
    with np.errstate(invalid="ignore"):
        assert np.all(np.diff(bands, axis=0)[:, h < top] <= 1e-7)  # nested: seen by >= i+1 implies >= i
    # an obstacle above the top has no free space either: NaN, not 0
    low = georef.coverage_bands(h, psi_of((viewshed(h, s) for s in sensors), k, 0.9), 0.9)
    assert np.isnan(low[:, 0, 3]).all() and not np.isnan(low[:, 1, 2]).any()


@pytest.mark.parametrize("above", [0.0, 0.02])
def test_pedestrian_counts_brute_force(heights, above):
    street = np.argwhere(heights == 0)
    roof = np.argwhere(heights > 0)
    sensors = np.concatenate([street[::40], roof[:2]])
    mount = np.where(np.arange(len(sensors)) % 2 == 0, 0.05, 0.0)
    got = georef.pedestrian_counts(heights, sensors, mount, above, chunk=2)
    assert got.dtype == np.int32 and got.shape == heights.shape
    want = np.zeros(heights.shape, dtype=np.int32)
    for s, m in zip(sensors, mount):
        want += viewshed(heights, s, m) <= heights + above
    np.testing.assert_array_equal(got, want)
    assert 0 < got.max() <= len(sensors) and got.min() < len(sensors)
    # one height for all
    one = np.zeros(heights.shape, dtype=np.int32)
    for s in sensors:
        one += viewshed(heights, s, 0.03) <= heights + above
    np.testing.assert_array_equal(georef.pedestrian_counts(heights, sensors, 0.03, above), one)


def test_pedestrian_counts_no_sensors(heights):
    got = georef.pedestrian_counts(heights, np.zeros((0, 2), dtype=int), 0.0, 0.01)
    assert got.shape == heights.shape and not got.any()


def test_geotiff_round_trip(tmp_path, meta, heights, placed):
    import rasterio

    sensors, mount = placed[0], placed[1]
    top = float(to_units(meta.top_m, meta))
    k = 3
    gs = [viewshed(heights, s, m) for s, m in zip(sensors, mount)]
    bands = georef.coverage_bands(heights, psi_of(gs, k, top), top, meta=meta)
    counts = georef.pedestrian_counts(heights, sensors, mount, to_units(1.5, meta), meta=meta)
    stack = np.concatenate([bands, counts[None].astype(np.float32)])
    names = ["cov1", "cov2", "cov3", "pedestrians"]
    p = georef.write_raster(tmp_path / "c.tif", stack, meta, names)
    with rasterio.open(p) as src:
        assert src.count == k + 1
        assert src.crs.to_epsg() == 32635
        assert list(src.transform)[:6] == TRANSFORM
        assert src.descriptions == tuple(names)
        assert src.dtypes == ("float32",) * (k + 1)
        assert src.compression.name.lower() == "deflate"
        assert np.isnan(src.nodata)
        assert (src.height, src.width) == (M, N)
        np.testing.assert_array_equal(src.read(), stack)
    assert not list(tmp_path.glob(".*"))


def test_heights_tif_and_tiling(tmp_path, heights):
    import rasterio

    meta = make_meta()
    hm = heights * meta.m_per_unit
    p = georef.write_heights_tif(tmp_path / "h.tif", hm, meta)
    with rasterio.open(p) as src:
        assert src.count == 1 and src.descriptions == ("height_m",) and src.nodata is None
        np.testing.assert_array_equal(src.read(1), hm.astype(np.float32))
        assert src.block_shapes[0][1] == N  # small map: striped, not tiled
    big = make_meta(shape=(300, 260))
    p = georef.write_raster(tmp_path / "big.tif", np.zeros((300, 260), np.float32), big, ["z"])
    with rasterio.open(p) as src:
        assert src.block_shapes[0] == (256, 256)
        assert src.profile.get("tiled")


@pytest.mark.skipif(shutil.which("gdalinfo") is None, reason="gdalinfo is not installed")
def test_gdalinfo_reads_crs_and_band_names(tmp_path, meta):
    p = georef.write_raster(tmp_path / "c.tif", np.full((2, M, N), 0.5, np.float32), meta, ["cov1", "pedestrians"])
    info = json.loads(subprocess.run(["gdalinfo", "-json", str(p)], capture_output=True, text=True,
                                     check=True).stdout)
    wkt = info["coordinateSystem"]["wkt"]
    assert CRS.from_wkt(wkt).to_epsg() == 32635
    assert [b["description"] for b in info["bands"]] == ["cov1", "pedestrians"]
    assert info["geoTransform"] == [385412.0, 2.0, 0.0, 6673150.0, 0.0, -2.0]


@pytest.mark.skipif(shutil.which("gdal_viewshed") is None, reason="gdal_viewshed is not installed")
def test_heights_tif_feeds_gdal_viewshed(tmp_path, meta, heights):
    """gdal_viewshed on the heights GeoTIFF, from a sensor's cell centre in the map's CRS, gives the
    engine's viewshed (in metres): the raster's orientation, transform and units are right."""
    import rasterio

    from repro.geodata.metric import cell_centres

    src = georef.write_heights_tif(tmp_path / "h.tif", heights * meta.m_per_unit, meta)
    r, c = np.argwhere(heights == 0)[57]
    x, y = cell_centres(meta, r, c)
    subprocess.run(["gdal_viewshed", "-q", "-om", "DEM", "-cc", "0", "-oz", "4", "-ox", repr(float(x)),
                    "-oy", repr(float(y)), str(src), str(tmp_path / "v.tif")], check=True, capture_output=True)
    with rasterio.open(tmp_path / "v.tif") as v:
        gd = np.maximum(v.read(1).astype(np.float64), heights * meta.m_per_unit)
    g = viewshed(heights, (r, c), to_units(4.0, meta)) * meta.m_per_unit
    np.testing.assert_allclose(gd, g, atol=1e-3)
    assert (g > heights * meta.m_per_unit + 1e-3).any()  # some cells are hidden below a height


# ---------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------


def one_line(excinfo):
    msg = str(excinfo.value)
    assert "\n" not in msg and msg
    return msg


def test_shape_mismatch_is_one_line(tmp_path, meta, heights, placed):
    sensors, mount, gains, cov, fixed, t = placed
    with pytest.raises(ReproError) as e:
        georef.sensor_table(meta, sensors, mount, gains, cov, fixed, heights_units=heights[:, :-1])
    assert "20 x 29" in one_line(e) and "20 x 30" in one_line(e)
    with pytest.raises(ReproError) as e:
        georef.write_raster(tmp_path / "c.tif", np.zeros((2, N, M)), meta, ["a", "b"])
    assert "30 x 20" in one_line(e)
    with pytest.raises(ReproError) as e:
        georef.write_heights_tif(tmp_path / "h.tif", np.zeros((M + 1, N)), meta)
    one_line(e)
    with pytest.raises(ReproError) as e:
        georef.coverage_bands(heights, np.zeros((3, M, N - 1), np.float32), 0.5)
    one_line(e)
    with pytest.raises(ReproError) as e:
        georef.pedestrian_counts(heights, sensors, mount, 0.01, meta=make_meta(shape=(M, N + 1)))
    one_line(e)
    with pytest.raises(ReproError) as e:
        georef.sensor_table(meta, [[M, 0]], 0.0, [0.1], [[0.1]], heights_units=heights)
    assert "outside" in one_line(e)
    with pytest.raises(ReproError) as e:
        georef.sensor_table(meta, sensors, mount, gains[:-1], cov, heights_units=heights)
    one_line(e)
    with pytest.raises(ReproError) as e:
        georef.write_raster(tmp_path / "c.tif", np.zeros((2, M, N)), meta, ["only one"])
    one_line(e)
    assert not list(tmp_path.iterdir())


def test_not_georeferenced_is_one_line(tmp_path, heights, placed):
    sensors, mount, gains, cov, fixed, t = placed
    plain = MapMeta(shape=(M, N), cell_m=CELL, top_m=30.0)
    calls = [
        lambda: georef.sensor_table(plain, sensors, mount, gains, cov, heights_units=heights),
        lambda: georef.write_sensors(tmp_path / "s.geojson", t, plain),
        lambda: georef.write_raster(tmp_path / "c.tif", np.zeros((M, N)), plain, ["a"]),
        lambda: georef.write_heights_tif(tmp_path / "h.tif", np.zeros((M, N)), plain),
    ]
    for call in calls:
        with pytest.raises(ReproError) as e:
            call()
        assert "needs a georeferenced map" in one_line(e) and "repro import" in one_line(e)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["s.geojson", "s.gpkg", "s.csv", "c.tif"])
def test_failed_write_leaves_nothing(tmp_path, meta, placed, name):
    t = placed[-1]
    missing = tmp_path / "nope" / name
    with pytest.raises(ReproError) as e:
        if name.endswith(".tif"):
            georef.write_raster(missing, np.zeros((M, N)), meta, ["a"])
        else:
            georef.write_sensors(missing, t, meta)
    assert "does not exist" in one_line(e)
    assert not list(tmp_path.rglob("*"))


def test_failed_write_midway_keeps_old_file(tmp_path, meta, placed, monkeypatch):
    """A driver failing halfway: the destination keeps its old bytes and no temporary remains."""
    import geopandas as gpd

    dest = tmp_path / "s.gpkg"
    dest.write_bytes(b"old")

    def boom(self, *a, **kw):
        with open(a[0], "wb") as f:
            f.write(b"partial")
        raise RuntimeError("disk full")

    monkeypatch.setattr(gpd.GeoDataFrame, "to_file", boom)
    with pytest.raises(ReproError) as e:
        georef.write_sensors(dest, placed[-1], meta)
    assert "disk full" in one_line(e)
    assert dest.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["s.gpkg"]
