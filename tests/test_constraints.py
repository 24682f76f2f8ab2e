"""Placement constraints from files (repro.geodata.constraints): candidate masks (.npy, GeoTIFF, vector)
and fixed sensors (.json, .npy, .csv, vector), each format and each error."""

import json

import numpy as np
import pytest

from repro.geodata.constraints import FIXED_FORMATS, MASK_FORMATS, read_fixed, read_mask
from repro.base.errors import ReproError
from repro.geodata.metric import MapMeta, cell_centres

gpd = pytest.importorskip("geopandas")
rasterio = pytest.importorskip("rasterio")
shapely = pytest.importorskip("shapely")
pyproj = pytest.importorskip("pyproj")

from affine import Affine  # noqa: E402 - after the importorskip of rasterio, which brings it
from pyproj import CRS, Transformer  # noqa: E402

M, N = 20, 30
CELL = 2.0
X0, Y0 = 385412.0, 6673150.0  # Helsinki, UTM 35N
TRANSFORM = [CELL, 0.0, X0, 0.0, -CELL, Y0]
UTM = "EPSG:32635"


def make_meta(shape=(M, N), transform=TRANSFORM, crs=UTM):
    wkt = CRS.from_user_input(crs).to_wkt() if crs else None
    return MapMeta(shape=shape, cell_m=CELL, top_m=30.0, crs=crs, crs_wkt=wkt, transform=transform)


@pytest.fixture
def meta():
    return make_meta()


@pytest.fixture
def plain():
    """A map in domain units: no CRS, no transform."""
    return MapMeta(shape=(M, N), cell_m=CELL, top_m=30.0)


def centre(r, c):
    """(x, y) of the centre of cell (r, c)."""
    return X0 + (c + 0.5) * CELL, Y0 - (r + 0.5) * CELL


def to_lonlat(x, y):
    return Transformer.from_crs(UTM, "EPSG:4326", always_xy=True).transform(x, y)


def write_tif(path, data, transform=None, crs=None, nodata=None):
    """A GeoTIFF of ``data``: (M, N) one band, or (bands, M, N)."""
    data = np.asarray(data)
    if data.ndim == 2:
        data = data[None]
    profile = dict(driver="GTiff", width=data.shape[2], height=data.shape[1], count=data.shape[0],
                   dtype=data.dtype.name, nodata=nodata)
    if transform is not None:
        profile["transform"] = transform
    if crs is not None:
        profile["crs"] = crs
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        with rasterio.open(path, "w", **profile) as dst:
            dst.write(data)
    return path


def write_vector(path, geoms, crs, driver=None):
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="'crs' was not provided")  # the no-CRS cases, on purpose
        gpd.GeoDataFrame({"id": list(range(len(geoms)))}, geometry=list(geoms), crs=crs).to_file(path, driver=driver)
    return path


def feature_collection(path, geoms):
    """A GeoJSON FeatureCollection with no 'crs' member (CRS84, lon/lat)."""
    feats = [{"type": "Feature", "properties": {}, "geometry": shapely.geometry.mapping(g)} for g in geoms]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def err(fn, *args, **kw) -> str:
    with pytest.raises(ReproError) as info:
        fn(*args, **kw)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


# ---------------------------------------------------------------------------------------------
# Masks: .npy
# ---------------------------------------------------------------------------------------------


def test_mask_npy_bool_and_01(tmp_path):
    rng = np.random.default_rng(0)
    m = rng.uniform(size=(M, N)) < 0.3
    np.save(tmp_path / "b.npy", np.asfortranarray(m))
    np.save(tmp_path / "i.npy", m.astype(np.uint8))
    np.save(tmp_path / "f.npy", m.astype(np.float32))
    for name in ("b.npy", "i.npy", "f.npy"):
        out = read_mask(tmp_path / name, (M, N))
        assert out.dtype == np.bool_ and out.flags.c_contiguous and out.shape == (M, N)
        np.testing.assert_array_equal(out, m)
    # the extension in capitals, and a str path
    with open(tmp_path / "u.NPY", "wb") as f:  # np.save would append .npy
        np.save(f, m)
    np.testing.assert_array_equal(read_mask(str(tmp_path / "u.NPY"), (M, N)), m)


@pytest.mark.parametrize("bad", [2.0, np.nan, -1.0, 0.5])
def test_mask_npy_values_not_01(tmp_path, bad):
    a = np.zeros((M, N))
    a[3, 4] = 1
    a[5, 6] = bad
    np.save(tmp_path / "x.npy", a)
    msg = err(read_mask, tmp_path / "x.npy", (M, N))
    assert "must hold only 0 and 1" in msg and "x.npy" in msg and msg.startswith("--candidates ")


def test_mask_npy_shape(tmp_path):
    np.save(tmp_path / "x.npy", np.ones((100, 80), bool))
    msg = err(read_mask, tmp_path / "x.npy", (128, 128))
    assert msg == (f"--candidates {str(tmp_path / 'x.npy')!r} is 100 x 80 cells, the map is 128 x 128; make the mask "
                   "on the map's grid")
    np.save(tmp_path / "y.npy", np.ones((2, M, N), bool))
    assert "must be a 2D array" in err(read_mask, tmp_path / "y.npy", (M, N))
    np.save(tmp_path / "z.npy", np.array(True))
    assert "a scalar" in err(read_mask, tmp_path / "z.npy", (M, N))


def test_mask_npy_dtype_and_damage(tmp_path):
    np.save(tmp_path / "s.npy", np.full((M, N), "a"))
    assert "dtype <U1" in err(read_mask, tmp_path / "s.npy", (M, N))
    (tmp_path / "e.npy").write_bytes(b"")
    assert "the file is empty" in err(read_mask, tmp_path / "e.npy", (M, N))
    (tmp_path / "d.npy").write_bytes(b"\x93NUMPY garbage")
    assert "as a .npy array" in err(read_mask, tmp_path / "d.npy", (M, N))
    np.savez(tmp_path / "z.npz", a=np.ones((M, N), bool))
    (tmp_path / "z.npz").rename(tmp_path / "z.npy")
    assert ".npz archive" in err(read_mask, tmp_path / "z.npy", (M, N))
    np.save(tmp_path / "o.npy", np.array([[None]], dtype=object), allow_pickle=True)
    assert "as a .npy array" in err(read_mask, tmp_path / "o.npy", (1, 1))


def test_mask_selects_nothing(tmp_path):
    np.save(tmp_path / "x.npy", np.zeros((M, N), bool))
    msg = err(read_mask, tmp_path / "x.npy", (M, N), what="--mask")
    assert msg.startswith(f"--mask {str(tmp_path / 'x.npy')!r} selects no cell of the map")


def test_mask_missing_folder_unknown(tmp_path):
    assert err(read_mask, tmp_path / "no.npy", (M, N)) == f"--candidates {str(tmp_path / 'no.npy')!r} does not exist"
    (tmp_path / "dir.npy").mkdir()
    assert "is a folder" in err(read_mask, tmp_path / "dir.npy", (M, N))
    (tmp_path / "m.png").write_bytes(b"x")
    msg = err(read_mask, tmp_path / "m.png", (M, N))
    assert "(.png)" in msg and all(e in msg for e in MASK_FORMATS)
    (tmp_path / "noext").write_bytes(b"x")
    assert "(none)" in err(read_mask, tmp_path / "noext", (M, N))


# ---------------------------------------------------------------------------------------------
# Masks: GeoTIFF
# ---------------------------------------------------------------------------------------------


def test_mask_tif_as_is(tmp_path, meta, plain):
    rng = np.random.default_rng(1)
    v = rng.integers(0, 2, size=(M, N)).astype(np.float32)  # 0 and 1 only (others: test_masks_strict.py)
    v[0, 0] = np.nan
    v[1, 1] = -9  # nodata
    v[2, 2] = 1  # selected
    want = (v != 0) & np.isfinite(v) & (v != -9)
    write_tif(tmp_path / "plain.tif", v, nodata=-9)  # no CRS, no transform: a pixel mask
    for m in (None, plain, meta):
        np.testing.assert_array_equal(read_mask(tmp_path / "plain.tif", (M, N), m), want)
    # on the map's own grid (to float noise), on a georeferenced map
    tr = Affine(CELL, 0, X0 + 1e-7, 0, -CELL, Y0)
    write_tif(tmp_path / "grid.TIFF", v, tr, UTM, nodata=-9)
    out = read_mask(tmp_path / "grid.TIFF", (M, N), meta)
    assert out.dtype == np.bool_ and out.flags.c_contiguous
    np.testing.assert_array_equal(out, want)
    # uint8 without nodata
    write_tif(tmp_path / "u8.tif", want.astype(np.uint8), tr, UTM)
    np.testing.assert_array_equal(read_mask(tmp_path / "u8.tif", (M, N), meta), want)


def test_mask_tif_reprojected_same_crs(tmp_path, meta):
    """A coarser raster (5 m pixels) offset from the map: each cell takes the pixel under its centre."""
    rng = np.random.default_rng(2)
    src = (rng.uniform(size=(12, 16)) < 0.5).astype(np.uint8)
    sx0, sy0, px = X0 - 7.0, Y0 + 3.0, 5.0
    write_tif(tmp_path / "c.tif", src, Affine(px, 0, sx0, 0, -px, sy0), UTM)
    out = read_mask(tmp_path / "c.tif", (M, N), meta)
    rr, cc = np.mgrid[0:M, 0:N]
    xs, ys = cell_centres(meta, rr, cc)
    want = src[np.floor((sy0 - ys) / px).astype(int), np.floor((xs - sx0) / px).astype(int)] != 0
    np.testing.assert_array_equal(out, want)


def test_mask_tif_reprojected_other_crs(tmp_path, meta):
    """A raster in lon/lat: cells whose centre (in lon/lat by pyproj) falls in a selected pixel."""
    lon, lat = to_lonlat(np.array([X0 - 10, X0 + N * CELL + 10]), np.array([Y0 + 10, Y0 - M * CELL - 10]))
    h, w = 15, 9
    dlon, dlat = (lon[1] - lon[0]) / w, (lat[0] - lat[1]) / h
    src = np.zeros((h, w), np.uint8)
    src[4:9, 2:6] = 1
    write_tif(tmp_path / "ll.tif", src, Affine(dlon, 0, lon[0], 0, -dlat, lat[0]), "EPSG:4326")
    out = read_mask(tmp_path / "ll.tif", (M, N), meta)
    rr, cc = np.mgrid[0:M, 0:N]
    clon, clat = to_lonlat(*cell_centres(meta, rr, cc))
    fr, fc = (lat[0] - clat) / dlat, (clon - lon[0]) / dlon
    want = src[np.floor(fr).astype(int), np.floor(fc).astype(int)] != 0
    # GDAL's approximate transformer may move a centre by a small fraction of a pixel
    near = (np.abs(fr - np.round(fr)) < 0.02) | (np.abs(fc - np.round(fc)) < 0.02)
    assert out.any() and np.array_equal(out[~near], want[~near])


def test_mask_tif_errors(tmp_path, meta, plain):
    write_tif(tmp_path / "s.tif", np.ones((10, 12), np.uint8), Affine(CELL, 0, X0, 0, -CELL, Y0), UTM)
    for m in (None, plain):
        msg = err(read_mask, tmp_path / "s.tif", (M, N), m)
        assert msg == (f"--candidates {str(tmp_path / 's.tif')!r} is 10 x 12 cells, the map is 20 x 30; make the "
                       "mask on the map's grid")
    write_tif(tmp_path / "nocrs.tif", np.ones((10, 12), np.uint8))
    msg = err(read_mask, tmp_path / "nocrs.tif", (M, N), meta)
    assert "is 10 x 12 cells" in msg and "give the raster a CRS" in msg
    # far away from the map
    write_tif(tmp_path / "far.tif", np.ones((10, 10), np.uint8), Affine(CELL, 0, X0 + 1e5, 0, -CELL, Y0), UTM)
    assert "selects no cell of the map" in err(read_mask, tmp_path / "far.tif", (M, N), meta)
    write_tif(tmp_path / "zero.tif", np.zeros((M, N), np.uint8))
    assert "selects no cell of the map" in err(read_mask, tmp_path / "zero.tif", (M, N), meta)
    (tmp_path / "bad.tif").write_bytes(b"II*\x00 not a tiff")
    assert "as a raster" in err(read_mask, tmp_path / "bad.tif", (M, N), meta)


# ---------------------------------------------------------------------------------------------
# Masks: vector
# ---------------------------------------------------------------------------------------------


STAR = shapely.geometry.Polygon([(X0 + 3.3, Y0 - 4.1), (X0 + 31.7, Y0 - 2.9), (X0 + 20.2, Y0 - 13.3),
                                 (X0 + 51.1, Y0 - 30.6), (X0 + 12.4, Y0 - 36.8)],
                                holes=[[(X0 + 10.1, Y0 - 20.3), (X0 + 16.9, Y0 - 20.3), (X0 + 13.3, Y0 - 27.1)]])


def test_mask_polygon_cell_centres(tmp_path, meta):
    """Polygons select exactly the cells whose centres they contain (shapely on cell_centres)."""
    rr, cc = np.mgrid[0:M, 0:N]
    xs, ys = cell_centres(meta, rr, cc)
    want = shapely.contains_xy(STAR, xs, ys)
    assert 20 < want.sum() < M * N / 2
    write_vector(tmp_path / "p.gpkg", [STAR], UTM)
    write_vector(tmp_path / "p.shp", [STAR], UTM)
    for name in ("p.gpkg", "p.shp"):
        out = read_mask(tmp_path / name, (M, N), meta)
        assert out.dtype == np.bool_ and out.flags.c_contiguous
        np.testing.assert_array_equal(out, want)


def test_mask_geojson_lonlat(tmp_path, meta):
    """A GeoJSON in lon/lat (no crs member: CRS84), reprojected to the map's CRS; also as .json."""
    ll = shapely.transform(STAR, lambda xy: np.column_stack(to_lonlat(xy[:, 0], xy[:, 1])))
    feature_collection(tmp_path / "p.geojson", [ll])
    feature_collection(tmp_path / "p.json", [ll])
    rr, cc = np.mgrid[0:M, 0:N]
    xs, ys = cell_centres(meta, rr, cc)
    proj = gpd.GeoSeries([ll], crs="EPSG:4326").to_crs(UTM).iloc[0]
    want = shapely.contains_xy(proj, xs, ys)
    np.testing.assert_array_equal(want, shapely.contains_xy(STAR, xs, ys))  # no centre within mm of an edge
    for name in ("p.geojson", "p.json"):
        np.testing.assert_array_equal(read_mask(tmp_path / name, (M, N), meta), want)


def test_mask_lines_and_points_touch(tmp_path, meta):
    """Lines and points select every cell they touch; a polygon beside them its centres."""
    line = shapely.geometry.LineString([(X0 + 1.3, Y0 - 1.7), (X0 + 41.9, Y0 - 25.3)])
    pts = shapely.geometry.MultiPoint([(X0 + 55.1, Y0 - 3.3), (X0 + 5.5, Y0 - 37.9)])
    write_vector(tmp_path / "lp.gpkg", [line, pts], UTM)
    out = read_mask(tmp_path / "lp.gpkg", (M, N), meta)
    rr, cc = np.mgrid[0:M, 0:N]
    x0 = X0 + cc * CELL
    y1 = Y0 - rr * CELL
    boxes = shapely.box(x0, y1 - CELL, x0 + CELL, y1)
    want = shapely.intersects(boxes, line) | shapely.intersects(boxes, pts)
    np.testing.assert_array_equal(out, want)
    assert out[1, 27] and out[18, 2] and out[0, 0]
    # polygons keep the centre rule in a file that mixes them with lines
    write_vector(tmp_path / "mix.gpkg", [line, STAR], UTM)
    out = read_mask(tmp_path / "mix.gpkg", (M, N), meta)
    xs, ys = cell_centres(meta, rr, cc)
    np.testing.assert_array_equal(out, shapely.intersects(boxes, line) | shapely.contains_xy(STAR, xs, ys))


def test_mask_vector_errors(tmp_path, meta, plain):
    write_vector(tmp_path / "p.gpkg", [STAR], UTM)
    for m in (None, plain):
        msg = err(read_mask, tmp_path / "p.gpkg", (M, N), m)
        assert "is a vector file; vector masks need a map in metres from repro import" in msg
    feature_collection(tmp_path / "empty.geojson", [])
    msg = err(read_mask, tmp_path / "empty.geojson", (M, N), meta)
    assert "selects no cell of the map (it holds no geometry)" in msg
    (tmp_path / "null.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"a": 1}, "geometry": None}]}))
    assert "selects no cell" in err(read_mask, tmp_path / "null.geojson", (M, N), meta)
    write_vector(tmp_path / "far.gpkg", [shapely.affinity.translate(STAR, 1e4)], UTM)
    msg = err(read_mask, tmp_path / "far.gpkg", (M, N), meta)
    assert "selects no cell of the map (its geometries lie outside the map" in msg
    tiny = shapely.geometry.box(X0 + 0.1, Y0 - 0.9, X0 + 0.9, Y0 - 0.1)  # misses every cell centre
    write_vector(tmp_path / "tiny.gpkg", [tiny], UTM)
    assert "selects no cell" in err(read_mask, tmp_path / "tiny.gpkg", (M, N), meta)
    write_vector(tmp_path / "nocrs.gpkg", [STAR], None)
    assert "has no CRS; set one first" in err(read_mask, tmp_path / "nocrs.gpkg", (M, N), meta)
    (tmp_path / "bad.geojson").write_text("{not json")
    assert "as a vector file" in err(read_mask, tmp_path / "bad.geojson", (M, N), meta)
    (tmp_path / "sensors.json").write_text(json.dumps({"sensors": [[1, 2]]}))
    assert "as a vector file" in err(read_mask, tmp_path / "sensors.json", (M, N), meta)
    (tmp_path / "alone.shp").write_bytes(b"\x00" * 10)
    assert "as a vector file" in err(read_mask, tmp_path / "alone.shp", (M, N), meta)


# ---------------------------------------------------------------------------------------------
# Fixed sensors: JSON, .npy
# ---------------------------------------------------------------------------------------------


def test_fixed_json(tmp_path):
    (tmp_path / "r.json").write_text(json.dumps({"sensors": [[1, 2], [3, 4], [0, 29]], "coverage": [0.5]}))
    cells, dropped = read_fixed(tmp_path / "r.json", (M, N))
    assert cells.dtype == np.int64 and cells.flags.c_contiguous and dropped == 0
    np.testing.assert_array_equal(cells, [[1, 2], [3, 4], [0, 29]])
    (tmp_path / "bare.json").write_text(json.dumps([[5, 6], [7.0, 8]]))
    np.testing.assert_array_equal(read_fixed(tmp_path / "bare.json", (M, N))[0], [[5, 6], [7, 8]])


def test_fixed_json_result_with_fixed_sensors(tmp_path):
    """A previous run's result: its fixed sensors first, then its new ones (apart from them)."""
    res = {"fixed_sensors": [[9, 9], [1, 1]], "sensors": [[4, 5], [6, 7]]}
    (tmp_path / "r.json").write_text(json.dumps(res))
    cells, dropped = read_fixed(tmp_path / "r.json", (M, N))
    np.testing.assert_array_equal(cells, [[9, 9], [1, 1], [4, 5], [6, 7]])
    assert dropped == 0
    res = {"fixed_sensors": [[6, 7]], "sensors": [[4, 5], [6, 7], [4, 5]]}  # two duplicates
    (tmp_path / "d.json").write_text(json.dumps(res))
    cells, dropped = read_fixed(tmp_path / "d.json", (M, N))
    np.testing.assert_array_equal(cells, [[6, 7], [4, 5]])
    assert dropped == 2
    (tmp_path / "b.json").write_text(json.dumps({"fixed_sensors": [[1, 2.5]], "sensors": [[1, 2]]}))
    assert "'fixed_sensors' in --fixed" in err(read_fixed, tmp_path / "b.json", (M, N))


def test_fixed_json_errors(tmp_path):
    (tmp_path / "n.json").write_text(json.dumps({"coverage": [1]}))
    assert "has no 'sensors' list" in err(read_fixed, tmp_path / "n.json", (M, N))
    (tmp_path / "f.json").write_text(json.dumps({"sensors": [[1, 2.5]]}))
    assert "integer [row, col]" in err(read_fixed, tmp_path / "f.json", (M, N))
    (tmp_path / "bad.json").write_text("{oops")
    assert "not valid JSON" in err(read_fixed, tmp_path / "bad.json", (M, N))
    (tmp_path / "e.json").write_text(json.dumps({"sensors": []}))
    msg = err(read_fixed, tmp_path / "e.json", (M, N))
    assert msg.startswith(f"--fixed {str(tmp_path / 'e.json')!r} holds no sensor")


def test_fixed_npy(tmp_path):
    np.save(tmp_path / "i.npy", np.array([[1, 2], [3, 4]], dtype=np.int32))
    np.save(tmp_path / "f.npy", np.array([[1.0, 2.0], [3.0, 4.0]]))
    for name in ("i.npy", "f.npy"):
        cells, dropped = read_fixed(tmp_path / name, (M, N))
        assert cells.dtype == np.int64 and dropped == 0
        np.testing.assert_array_equal(cells, [[1, 2], [3, 4]])
    np.save(tmp_path / "h.npy", np.array([[1.5, 2.0]]))
    assert "whole [row, col] cells" in err(read_fixed, tmp_path / "h.npy", (M, N))
    np.save(tmp_path / "nan.npy", np.array([[np.nan, 2.0]]))
    assert "whole [row, col] cells" in err(read_fixed, tmp_path / "nan.npy", (M, N))
    np.save(tmp_path / "s.npy", np.array([1, 2, 3]))
    assert "(n, 2) array" in err(read_fixed, tmp_path / "s.npy", (M, N))
    np.save(tmp_path / "b.npy", np.array([[True, False]]))
    assert "dtype bool" in err(read_fixed, tmp_path / "b.npy", (M, N))
    np.save(tmp_path / "z.npy", np.zeros((0, 2), np.int64))
    assert "holds no sensor" in err(read_fixed, tmp_path / "z.npy", (M, N))


# ---------------------------------------------------------------------------------------------
# Fixed sensors: CSV
# ---------------------------------------------------------------------------------------------


def test_fixed_csv_row_col(tmp_path, plain):
    (tmp_path / "a.csv").write_text("name,Col, ROW\nA,2,1\nB,29,19\n\n")
    cells, dropped = read_fixed(tmp_path / "a.csv", (M, N), plain)
    np.testing.assert_array_equal(cells, [[1, 2], [19, 29]])
    assert dropped == 0 and cells.dtype == np.int64
    # row,col wins over x,y and lon,lat (a sensors CSV that repro writes has all three)
    (tmp_path / "b.csv").write_text("\ufefforder,row,col,x,y,lon,lat\n1,3,4,0,0,0,0\n")
    np.testing.assert_array_equal(read_fixed(tmp_path / "b.csv", (M, N))[0], [[3, 4]])


def test_fixed_csv_xy(tmp_path, meta):
    pts = [centre(3, 4), (X0 + 0.0, Y0 - 0.0), (X0 + 59.99, Y0 - 39.99), (X0 + 6.0, Y0 - 8.0)]
    (tmp_path / "xy.csv").write_text("X,Y\n" + "".join(f"{x!r},{y!r}\n" for x, y in pts))
    cells, _ = read_fixed(tmp_path / "xy.csv", (M, N), meta)
    # col = floor((x - c) / a), row = floor((y - f) / e); a corner belongs to the cell east / south of it
    np.testing.assert_array_equal(cells, [[3, 4], [0, 0], [19, 29], [4, 3]])


def test_fixed_csv_lonlat_against_pyproj(tmp_path, meta):
    rng = np.random.default_rng(4)
    x = X0 + rng.uniform(0.2, N * CELL - 0.2, 12)
    y = Y0 - rng.uniform(0.2, M * CELL - 0.2, 12)
    lon, lat = to_lonlat(x, y)
    (tmp_path / "ll.csv").write_text("lat,lon\n" + "".join(f"{float(b)!r},{float(a)!r}\n" for a, b in zip(lon, lat)))
    cells, dropped = read_fixed(tmp_path / "ll.csv", (M, N), meta)
    px, py = Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(lon, lat)
    want = np.stack([np.floor((Y0 - py) / CELL), np.floor((px - X0) / CELL)], 1).astype(np.int64)
    _, first = np.unique(want[:, 0] * N + want[:, 1], return_index=True)
    np.testing.assert_array_equal(cells, want[np.sort(first)])
    assert dropped == len(want) - len(first)


def test_fixed_csv_errors(tmp_path, plain):
    (tmp_path / "xy.csv").write_text("x,y\n1,2\n")
    for m in (None, plain):
        msg = err(read_fixed, tmp_path / "xy.csv", (M, N), m)
        assert "gives sensors as x,y; that needs a map in metres from repro import" in msg
    (tmp_path / "ll.csv").write_text("lon,lat\n24.9,60.1\n")
    assert "lon,lat; that needs a map in metres" in err(read_fixed, tmp_path / "ll.csv", (M, N))
    (tmp_path / "far.csv").write_text("lon,lat\n24.9,160.1\n")
    assert "sensor 1 at lon=24.9, lat=160.1 cannot be projected" in err(read_fixed, tmp_path / "far.csv", (M, N),
                                                                        make_meta())
    (tmp_path / "nan.csv").write_text("x,y\nnan,1\n")
    assert "line 2: x must be a finite number, got 'nan'" in err(read_fixed, tmp_path / "nan.csv", (M, N), make_meta())
    (tmp_path / "h.csv").write_text("a,b\n1,2\n")
    msg = err(read_fixed, tmp_path / "h.csv", (M, N))
    assert "needs columns row,col" in msg and "'a', 'b'" in msg
    (tmp_path / "v.csv").write_text("row,col\n1,2\n3,x\n")
    assert "line 3: col must be an integer, got 'x'" in err(read_fixed, tmp_path / "v.csv", (M, N))
    (tmp_path / "f.csv").write_text("row,col\n1.5,2\n")
    assert "line 2: row must be an integer" in err(read_fixed, tmp_path / "f.csv", (M, N))
    (tmp_path / "s.csv").write_text("row,col\n1\n")
    assert "line 2: col must be an integer, got ''" in err(read_fixed, tmp_path / "s.csv", (M, N))
    (tmp_path / "e.csv").write_text("")
    assert "holds no sensor" in err(read_fixed, tmp_path / "e.csv", (M, N))
    (tmp_path / "hd.csv").write_text("row,col\n")
    assert "holds no sensor" in err(read_fixed, tmp_path / "hd.csv", (M, N))
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    assert "not UTF-8 text" in err(read_fixed, tmp_path / "bin.csv", (M, N))


# ---------------------------------------------------------------------------------------------
# Fixed sensors: vector
# ---------------------------------------------------------------------------------------------


def test_fixed_geojson_points_lonlat(tmp_path, meta):
    cells = [(3, 4), (19, 0), (0, 29)]
    ll = [shapely.geometry.Point(*to_lonlat(*centre(r, c))) for r, c in cells]
    geoms = [ll[0], shapely.geometry.MultiPoint([ll[1], ll[2]])]
    feature_collection(tmp_path / "p.geojson", geoms)
    feature_collection(tmp_path / "p.json", geoms)  # a FeatureCollection under .json
    for name in ("p.geojson", "p.json"):
        out, dropped = read_fixed(tmp_path / name, (M, N), meta)
        np.testing.assert_array_equal(out, cells)
        assert dropped == 0 and out.dtype == np.int64


def test_fixed_gpkg_shp_utm(tmp_path, meta):
    pts = [shapely.geometry.Point(*centre(5, 6)), shapely.geometry.Point(X0 + 13.0, Y0 - 1.0),
           shapely.geometry.Point(*centre(5, 6))]
    for name in ("p.gpkg", "p.shp"):
        write_vector(tmp_path / name, pts, UTM)
        out, dropped = read_fixed(tmp_path / name, (M, N), meta)
        np.testing.assert_array_equal(out, [[5, 6], [0, 6]])
        assert dropped == 1


def test_fixed_roundtrip_repro_sensor_files(tmp_path, meta):
    """The sensor files repro.geodata.georef writes read back to the same cells."""
    from repro.geodata import georef

    sensors = np.array([[0, 0], [7, 11], [19, 29]])
    table = georef.sensor_table(meta, sensors, 0.0, [0.1, 0.1, 0.1], [[0.1], [0.2], [0.3]],
                                heights_units=np.zeros((M, N)))
    for name in ("s.geojson", "s.gpkg", "s.csv"):
        georef.write_sensors(tmp_path / name, table, meta)
        out, dropped = read_fixed(tmp_path / name, (M, N), meta)
        np.testing.assert_array_equal(out, sensors)
        assert dropped == 0


def test_fixed_vector_errors(tmp_path, meta, plain):
    write_vector(tmp_path / "p.gpkg", [shapely.geometry.Point(*centre(1, 1))], UTM)
    for m in (None, plain):
        assert "is a vector file; sensors in map coordinates need" in err(read_fixed, tmp_path / "p.gpkg", (M, N), m)
    write_vector(tmp_path / "l.gpkg", [shapely.geometry.LineString([centre(1, 1), centre(2, 2)])], UTM)
    msg = err(read_fixed, tmp_path / "l.gpkg", (M, N), meta)
    assert "holds LineString features; fixed sensors are Point features" in msg
    feature_collection(tmp_path / "e.geojson", [])
    assert "holds no sensor" in err(read_fixed, tmp_path / "e.geojson", (M, N), meta)
    write_vector(tmp_path / "nocrs.gpkg", [shapely.geometry.Point(*centre(1, 1))], None)
    assert "has no CRS" in err(read_fixed, tmp_path / "nocrs.gpkg", (M, N), meta)
    two = tmp_path / "two.gpkg"
    write_vector(two, [shapely.geometry.Point(*centre(1, 1))], UTM)
    gpd.GeoDataFrame(geometry=[shapely.geometry.Point(*centre(2, 2))], crs=UTM).to_file(two, layer="more")
    assert "has 2 layers (two, more); give a file with one layer" in err(read_fixed, two, (M, N), meta)
    assert "has 2 layers" in err(read_mask, two, (M, N), meta)
    (tmp_path / "bad.geojson").write_text("[1, 2")
    assert "as a vector file" in err(read_fixed, tmp_path / "bad.geojson", (M, N), meta)


# ---------------------------------------------------------------------------------------------
# Fixed sensors: off the map, duplicates, files
# ---------------------------------------------------------------------------------------------


def test_fixed_off_map_xy(tmp_path, meta):
    """The first sensor off the map is named with its coordinates and cell, and the rest counted."""
    pts = [centre(1, 1), centre(2, 2), (X0 + 15.0, Y0 + 3.0), centre(0, 40), centre(-5, -5)]
    (tmp_path / "f.csv").write_text("x,y\n" + "".join(f"{x},{y}\n" for x, y in pts))
    msg = err(read_fixed, tmp_path / "f.csv", (M, N), meta)
    assert msg == (f"--fixed {str(tmp_path / 'f.csv')!r}: sensor 3 at x={X0 + 15:.3f}, y={Y0 + 3:.3f} (row -2, "
                   "col 7) is off the 20 x 30 map (and 2 more); every fixed sensor must stand on the map (rows 0..19, "
                   "columns 0..29)")


def test_fixed_off_map_cells_and_lonlat(tmp_path, meta):
    (tmp_path / "r.json").write_text(json.dumps({"sensors": [[1, 2], [20, 0]]}))
    msg = err(read_fixed, tmp_path / "r.json", (M, N))
    assert ": sensor 2 at (row 20, col 0) is off the 20 x 30 map; every fixed sensor must stand on the map" in msg
    assert "more)" not in msg
    lon, lat = to_lonlat(*centre(3, -1))
    (tmp_path / "ll.csv").write_text(f"lon,lat\n{float(lon)!r},{float(lat)!r}\n")
    msg = err(read_fixed, tmp_path / "ll.csv", (M, N), meta)
    assert f"sensor 1 at lon={lon:.6f}, lat={lat:.6f} (row 3, col -1) is off the 20 x 30 map" in msg


def test_fixed_duplicates_keep_first(tmp_path):
    (tmp_path / "d.csv").write_text("row,col\n5,5\n1,1\n5,5\n2,2\n1,1\n5,5\n")
    cells, dropped = read_fixed(tmp_path / "d.csv", (M, N))
    np.testing.assert_array_equal(cells, [[5, 5], [1, 1], [2, 2]])
    assert dropped == 3


def test_fixed_files(tmp_path):
    msg = err(read_fixed, tmp_path / "no.json", (M, N), what="--keep")
    assert msg == f"--keep {str(tmp_path / 'no.json')!r} does not exist"
    (tmp_path / "s.txt").write_text("1,2\n")
    msg = err(read_fixed, tmp_path / "s.txt", (M, N))
    assert "(.txt)" in msg and all(e in msg for e in FIXED_FORMATS)
    (tmp_path / "s.tif").write_text("x")
    assert "(.tif)" in err(read_fixed, tmp_path / "s.tif", (M, N))


@pytest.mark.parametrize("ext", sorted(set(MASK_FORMATS) | set(FIXED_FORMATS)))
def test_garbage_is_one_line_error(tmp_path, meta, ext):
    """Random bytes under every accepted extension: a ReproError, never a library's exception."""
    p = tmp_path / f"g{ext}"
    p.write_bytes(np.random.default_rng(7).bytes(300))
    if ext in MASK_FORMATS:
        err(read_mask, p, (M, N), meta)
    if ext in FIXED_FORMATS:
        err(read_fixed, p, (M, N), meta)
