"""Masks alike in every format, and hints where a mistake is likely (repro.geodata.constraints):
GeoTIFF masks as strict as .npy ones, vector masks and points repaired or refused in one line,
features off the map counted, and fixed sensors whose coordinates look like the wrong kind."""

import json
import warnings

import numpy as np
import pytest

from repro.base.errors import ReproError, ReproWarning
from repro.geodata.constraints import read_fixed, read_mask
from repro.geodata.metric import MapMeta

gpd = pytest.importorskip("geopandas")
rasterio = pytest.importorskip("rasterio")
shapely = pytest.importorskip("shapely")
pyproj = pytest.importorskip("pyproj")

from affine import Affine  # noqa: E402 - after the importorskip of rasterio, which brings it
from test_constraints import err, write_tif  # noqa: E402 - the same GeoTIFF writer and one-line check

M, N = 12, 12
CELL = 2.0
X0, Y0 = 385412.0, 6673150.0  # Helsinki, UTM 35N
UTM = "EPSG:32635"


@pytest.fixture
def meta():
    return MapMeta(shape=(M, N), cell_m=CELL, top_m=10.0, crs=UTM, crs_wkt=pyproj.CRS.from_epsg(32635).to_wkt(),
                   transform=[CELL, 0, X0, 0, -CELL, Y0])


def centre(r, c):
    return X0 + (c + 0.5) * CELL, Y0 - (r + 0.5) * CELL


def lonlat(x, y):
    return pyproj.Transformer.from_crs(UTM, "EPSG:4326", always_xy=True).transform(x, y)


def ours(record):
    return [w for w in record if issubclass(w.category, ReproWarning)]


def collection(path, geoms, crs=None, raw=None):
    """A GeoJSON FeatureCollection of GeoJSON geometry dicts (or shapely geometries)."""
    feats = [{"type": "Feature", "properties": {"id": i},
              "geometry": g if isinstance(g, dict) else shapely.geometry.mapping(g)} for i, g in enumerate(geoms)]
    obj = {"type": "FeatureCollection", "features": feats}
    if crs is not None:
        obj["crs"] = crs
    path.write_text(raw if raw is not None else json.dumps(obj))
    return path


def utm_crs_member(code="32635"):
    return {"type": "name", "properties": {"name": f"urn:ogc:def:crs:EPSG::{code}"}}


def block(r0, c0, r1, c1):
    """A polygon covering cells r0..r1-1, c0..c1-1 (their centres, well inside)."""
    return shapely.geometry.box(X0 + c0 * CELL + 0.2, Y0 - r1 * CELL + 0.2, X0 + c1 * CELL - 0.2, Y0 - r0 * CELL - 0.2)


# ---------------------------------------------------------------------------------------------
# 1. GeoTIFF masks: only 0 and 1, one band
# ---------------------------------------------------------------------------------------------


def test_tif_values_other_than_01_refused(tmp_path, meta):
    m = np.zeros((M, N), np.uint8)
    m[0:3, 0:3] = 25
    write_tif(tmp_path / "m.tif", m)
    for mm in (None, meta):
        msg = err(read_mask, tmp_path / "m.tif", (M, N), mm)
        assert msg.startswith(f"--candidates {str(tmp_path / 'm.tif')!r} must hold only 0 and 1")
        assert "found 25;" in msg
    # the same values in a .npy: refused alike
    np.save(tmp_path / "m.npy", m)
    assert "must hold only 0 and 1" in err(read_mask, tmp_path / "m.npy", (M, N))


def test_tif_float_values_and_nan(tmp_path, meta):
    """Float rasters: 0/1 accepted, NaN counts as nodata (0), any other value refused."""
    v = np.zeros((M, N), np.float32)
    v[2:5, 2:5] = 1
    v[0, 0] = np.nan
    write_tif(tmp_path / "ok.tif", v)
    want = v == 1
    np.testing.assert_array_equal(read_mask(tmp_path / "ok.tif", (M, N), meta), want)
    v[7, 7] = 0.5
    msg = err(read_mask, write_tif(tmp_path / "bad.tif", v), (M, N), meta)
    assert "must hold only 0 and 1" in msg and "found 0.5;" in msg


def test_tif_nodata_counts_as_zero(tmp_path, meta):
    v = np.zeros((M, N), np.int16)
    v[1:4, 1:4] = 1
    v[8, 8] = -9999  # nodata: allowed, counts as 0
    write_tif(tmp_path / "nd.tif", v, nodata=-9999)
    np.testing.assert_array_equal(read_mask(tmp_path / "nd.tif", (M, N), meta), v == 1)
    v[9, 9] = 3
    write_tif(tmp_path / "nd3.tif", v, nodata=-9999)
    assert "found 3;" in err(read_mask, tmp_path / "nd3.tif", (M, N), meta)


def test_tif_several_bands_refused(tmp_path, meta):
    v = np.zeros((3, M, N), np.uint8)
    v[:, 2:5, 2:5] = 1
    write_tif(tmp_path / "rgb.tif", v)
    msg = err(read_mask, tmp_path / "rgb.tif", (M, N), meta)
    assert f"--candidates {str(tmp_path / 'rgb.tif')!r} has 3 bands; a mask has one" in msg


def test_tif_reprojected_checks_source_values(tmp_path, meta):
    """A raster on another grid: its own values are checked, before reprojection."""
    src = np.zeros((10, 10), np.uint8)
    src[2:6, 2:6] = 7
    write_tif(tmp_path / "c.tif", src, Affine(5.0, 0, X0 - 7.0, 0, -5.0, Y0 + 3.0), UTM)
    assert "found 7;" in err(read_mask, tmp_path / "c.tif", (M, N), meta)
    src[src == 7] = 1
    write_tif(tmp_path / "c1.tif", src, Affine(5.0, 0, X0 - 7.0, 0, -5.0, Y0 + 3.0), UTM)
    assert read_mask(tmp_path / "c1.tif", (M, N), meta).any()


# ---------------------------------------------------------------------------------------------
# 2. Vector masks and points: repaired, dropped, refused; features off the map counted
# ---------------------------------------------------------------------------------------------


def test_vector_self_intersecting_repaired_one_warning(tmp_path, meta):
    x0, y0 = X0 + 1.3, Y0 - 0.9  # no cell centre on an edge
    bow = shapely.geometry.Polygon([(x0, y0), (x0 + 15, y0 - 15), (x0 + 15, y0), (x0, y0 - 15), (x0, y0)])
    assert not bow.is_valid
    p = collection(tmp_path / "x.geojson", [bow, block(8, 8, 11, 11)],
                   crs=utm_crs_member())
    with pytest.warns(ReproWarning, match=r"x\.geojson': 1 invalid polygon repaired \(make_valid\)") as rec:
        out = read_mask(p, (M, N), meta)
    assert len(ours(rec)) == 1
    want = shapely.contains_xy(shapely.make_valid(bow), *centre(*np.mgrid[0:M, 0:N]))
    assert want.any()
    np.testing.assert_array_equal(out[:7, :7], want[:7, :7])
    assert out[9, 9]


def test_vector_unclosed_ring_repaired(tmp_path, meta):
    """An unclosed ring: no traceback, no library warning, one of ours."""
    ring = [[X0 + 0.5, Y0 - 0.5], [X0 + 10.5, Y0 - 0.5], [X0 + 10.5, Y0 - 10.5], [X0 + 0.5, Y0 - 10.5]]  # not closed
    bow = [[X0 + 13, Y0 - 13], [X0 + 23, Y0 - 23], [X0 + 23, Y0 - 13], [X0 + 13, Y0 - 23], [X0 + 13, Y0 - 13]]
    p = collection(tmp_path / "u.geojson", [{"type": "Polygon", "coordinates": [ring]},
                                            {"type": "Polygon", "coordinates": [bow]}], crs=utm_crs_member())
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = read_mask(p, (M, N), meta)
    assert [str(w.message) for w in rec] == [f"--candidates {str(p)!r}: 2 invalid polygons repaired (make_valid)"]
    assert rec[0].category is ReproWarning
    assert out[0:5, 0:5].all() and out.sum() > 25


def test_vector_nan_vertex_dropped(tmp_path, meta):
    good = shapely.geometry.mapping(block(2, 2, 5, 5))
    raw = json.dumps({"type": "FeatureCollection", "crs": utm_crs_member(), "features": [
        {"type": "Feature", "properties": {}, "geometry": good},
        {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [
            [[X0 + 1, Y0 - 1], [X0 + 9, Y0 - 1], ["NaN", Y0 - 9], [X0 + 1, Y0 - 1]]]}}]}).replace('"NaN"', "NaN")
    p = collection(tmp_path / "n.geojson", [], raw=raw)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = read_mask(p, (M, N), meta)
    msgs = [str(w.message) for w in rec]
    assert len(msgs) == 1 and rec[0].category is ReproWarning
    assert "1 feature with non-finite coordinates" in msgs[0] and "dropped" in msgs[0]
    np.testing.assert_array_equal(out, shapely.contains_xy(block(2, 2, 5, 5), *centre(*np.mgrid[0:M, 0:N])))
    # nothing left: refused
    only = raw.replace(json.dumps(good), "null")
    q = collection(tmp_path / "only.geojson", [], raw=only)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReproWarning)
        msg = err(read_mask, q, (M, N), meta)
    assert "non-finite" in msg and "only.geojson" in msg


def test_vector_fixed_points_nan_dropped(tmp_path, meta):
    raw = json.dumps({"type": "FeatureCollection", "crs": utm_crs_member(), "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": list(centre(3, 4))}},
        {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": ["NaN", Y0 - 7.0]}}]})  # NaN NaN would be POINT EMPTY
    p = collection(tmp_path / "f.geojson", [], raw=raw.replace('"NaN"', "NaN"))
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        cells, dropped = read_fixed(p, (M, N), meta)
    np.testing.assert_array_equal(cells, [[3, 4]])
    assert len(rec) == 1 and rec[0].category is ReproWarning and "non-finite" in str(rec[0].message)


def test_geojson_unknown_crs_refused(tmp_path, meta):
    lon, lat = lonlat(*centre(5, 5))
    pt = shapely.geometry.Point(lon, lat)
    unknown = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::999999"}}
    for name in ("x.geojson", "x.json"):
        p = collection(tmp_path / name, [pt.buffer(1e-4)], crs=unknown)
        msg = err(read_mask, p, (M, N), meta)
        assert name in msg and "999999" in msg and "CRS" in msg
    p = collection(tmp_path / "f.geojson", [pt], crs=unknown)
    assert "999999" in err(read_fixed, p, (M, N), meta)
    # a known code still reads
    p = collection(tmp_path / "k.geojson", [shapely.geometry.Point(*centre(5, 5))], crs=utm_crs_member())
    np.testing.assert_array_equal(read_fixed(p, (M, N), meta)[0], [[5, 5]])


def test_vector_features_outside_counted(tmp_path, meta):
    far = [shapely.affinity.translate(block(0, 0, 2, 2), 1e4 * (k + 1)) for k in range(3)]
    edge = shapely.geometry.box(X0 - 50, Y0 - 5, X0 + 5, Y0 + 50)  # partly outside, selects cells: not counted
    geoms = [block(2, 2, 5, 5)] + far + [edge] + [block(6, 6, 8, 8)] * 5
    gpd.GeoDataFrame({"id": range(len(geoms))}, geometry=geoms, crs=UTM).to_file(tmp_path / "x.gpkg")
    with pytest.warns(ReproWarning, match=r"^3 of 10 features of --candidates '.*x\.gpkg' lie outside the map") as rec:
        out = read_mask(tmp_path / "x.gpkg", (M, N), meta)
    assert len(ours(rec)) == 1 and out[3, 3] and out[0, 0]
    # all outside: still an error
    gpd.GeoDataFrame(geometry=far, crs=UTM).to_file(tmp_path / "far.gpkg")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReproWarning)
        assert "selects no cell of the map" in err(read_mask, tmp_path / "far.gpkg", (M, N), meta)


# ---------------------------------------------------------------------------------------------
# 4. Fixed sensors whose coordinates look like the wrong kind
# ---------------------------------------------------------------------------------------------


def test_csv_xy_that_look_like_degrees(tmp_path, meta):
    pts = [lonlat(*centre(2, 3)), lonlat(*centre(5, 6))]
    p = tmp_path / "f.csv"
    p.write_text("x,y\n" + "".join(f"{x!r},{y!r}\n" for x, y in pts))
    msg = err(read_fixed, p, (M, N), meta)
    assert "is off the 12 x 12 map" in msg
    assert "(these look like lon/lat degrees: name the columns lon,lat)" in msg
    # named lon,lat they stand on the map
    p.write_text("lon,lat\n" + "".join(f"{x!r},{y!r}\n" for x, y in pts))
    np.testing.assert_array_equal(read_fixed(p, (M, N), meta)[0], [[2, 3], [5, 6]])


def test_vector_points_in_map_crs_that_look_like_degrees(tmp_path, meta):
    pts = [shapely.geometry.Point(*lonlat(*centre(2, 3)))]
    gpd.GeoDataFrame(geometry=pts, crs=UTM).to_file(tmp_path / "f.gpkg")
    msg = err(read_fixed, tmp_path / "f.gpkg", (M, N), meta)
    assert "is off the 12 x 12 map" in msg and "look like lon/lat degrees" in msg


def test_csv_xy_with_lat_in_x(tmp_path, meta):
    pts = [lonlat(*centre(2, 3)), lonlat(*centre(5, 6))]
    p = tmp_path / "s.csv"
    p.write_text("x,y\n" + "".join(f"{lat!r},{lon!r}\n" for lon, lat in pts))  # lat in x
    msg = err(read_fixed, p, (M, N), meta)
    assert "is off the 12 x 12 map" in msg and "lat in x" in msg and "every sensor stands on the map" in msg
    assert "rename the column x to lat and y to lon" in msg
    p.write_text("lat,lon\n" + "".join(f"{lat!r},{lon!r}\n" for lon, lat in pts))  # as the hint says
    np.testing.assert_array_equal(read_fixed(p, (M, N), meta)[0], [[2, 3], [5, 6]])


def test_csv_lonlat_that_look_like_metres(tmp_path, meta):
    p = tmp_path / "m.csv"
    p.write_text("lon,lat\n" + "".join(f"{x!r},{y!r}\n" for x, y in (centre(2, 3), centre(5, 6))))
    msg = err(read_fixed, p, (M, N), meta)
    assert "look like x,y in the map's CRS" in msg and "name the columns x,y" in msg
    p.write_text("x,y\n" + "".join(f"{x!r},{y!r}\n" for x, y in (centre(2, 3), centre(5, 6))))
    np.testing.assert_array_equal(read_fixed(p, (M, N), meta)[0], [[2, 3], [5, 6]])


# ---------------------------------------------------------------------------------------------
# 5. .npy masks: float 0/1 and bool stay accepted
# ---------------------------------------------------------------------------------------------


def test_npy_float_and_bool_accepted(tmp_path):
    m = np.zeros((M, N), bool)
    m[3:6, 3:6] = True
    np.save(tmp_path / "f.npy", m.astype(np.float64))
    np.save(tmp_path / "b.npy", m)
    for name in ("f.npy", "b.npy"):
        np.testing.assert_array_equal(read_mask(tmp_path / name, (M, N)), m)
    a = m.astype(np.float64)
    a[0, 0] = 25.0
    np.save(tmp_path / "x.npy", a)
    assert "found 25.0;" in err(read_mask, tmp_path / "x.npy", (M, N))  # the number, not numpy's repr


# ---------------------------------------------------------------------------------------------
# The command line: a 0/25 GeoTIFF refused in one line, nothing written
# ---------------------------------------------------------------------------------------------


def _plain_map(tmp_path):
    h = np.zeros((M, N))
    h[4:7, 4:7] = 0.5
    np.save(tmp_path / "h.npy", h)
    m = np.zeros((M, N), np.uint8)
    m[0:3, 0:3] = 25
    write_tif(tmp_path / "m.tif", m)


def test_cli_place_tif_mask_0_25_refused(tmp_path, capsys):
    from repro.interfaces import cli

    _plain_map(tmp_path)
    rc = cli.main(["place", "--heights", str(tmp_path / "h.npy"), "--candidates", str(tmp_path / "m.tif"),
                   "--out", str(tmp_path / "r.json"), "--quiet"])
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert rc == 2
    assert len(lines) == 1 and lines[0].startswith("repro: error: --candidates ")
    assert "must hold only 0 and 1" in lines[0] and "found 25;" in lines[0]
    assert not (tmp_path / "r.json").exists()


def test_cli_place_tif_mask_0_25_nothing_written(tmp_path, capsys, monkeypatch):
    from repro.interfaces import cli

    _plain_map(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    rc = cli.main(["place", "--heights", "h.npy", "--candidates", "m.tif", "--out", "r.json", "--quiet"])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == ""
    assert [ln for ln in cap.err.splitlines() if ln.strip()] == [ln for ln in cap.err.splitlines()
                                                                 if ln.startswith("repro: error: ")]
    assert len(cap.err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == before
