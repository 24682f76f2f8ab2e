"""Cameras end to end: ``--fov-deg`` / ``--azimuths`` / ``--azimuth-deg`` through the command line
and the Python API on a small metric map. A camera placement goes out in every export and comes
back through ``repro coverage`` with the same numbers; the GeoPackage's ``fov`` layer holds the
right wedges; ``--fixed`` files carry azimuths; bad directional input is one line and exit 2;
one camera's viewshed is the engine's, cut to its sector; all-round results are as they were."""

import contextlib
import io
import json
import math

import numpy as np
import pandas as pd
import pytest
from pyproj import CRS

from conftest import blocky_map
import repro
from repro.base.errors import ReproError
from repro.city.bundle import MapBundle
from repro.engine import objective as cv
from repro.engine.viewsheds import viewshed
from repro.geodata.metric import MapMeta
from repro.interfaces.cli import main

SIZE = 40  # 40 x 40 cells
CELL = 2.0  # metres: the map is 80 m on a side, 1 domain unit = 80 m
X0, Y0 = 385412.0, 6673150.0  # top-left corner, EPSG:32635
TOP_M = 20.0
MOUNT_M = 4.0  # repro place's default mount
RANGE_M = 20.0
FOV = 90.0
AZ_SET = [0.0, 90.0, 180.0, 270.0]


def _meta() -> MapMeta:
    return MapMeta(shape=(SIZE, SIZE), cell_m=CELL, top_m=TOP_M, crs="EPSG:32635",
                   crs_wkt=CRS.from_epsg(32635).to_wkt(), transform=[CELL, 0.0, X0, 0.0, -CELL, Y0])


def centre_xy(r, c):
    """The centre of cell (r, c) in the map's CRS (north up: row 0 is the north edge)."""
    return X0 + (c + 0.5) * CELL, Y0 - (r + 0.5) * CELL


def cli(argv):
    """``repro ARGV`` in-process: (exit code, stdout, stderr); argparse's exit is caught."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as e:
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


def cov_json(*argv):
    rc, out, err = cli(["coverage", *argv, "--quiet"])
    assert rc == 0, err
    return json.loads(out), err


def error_line(rc, err):
    """Exit code 2 and exactly one error line (after argparse's usage block, if any)."""
    lines = err.splitlines()
    if lines and lines[0].startswith("usage:"):
        lines = [ln for ln in lines[1:] if not ln.startswith(" ")]
    assert rc == 2, err
    assert len(lines) == 1 and "error:" in lines[0] and lines[0].startswith("repro"), err
    assert "Traceback" not in err
    return lines[0]


# ---------------------------------------------------------------------------------------------
# One camera placement and one all-round placement, made once
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    d = tmp_path_factory.mktemp("cameras")
    h_m = blocky_map(SIZE, seed=11) * 15.0  # buildings up to 15 m below a 20 m top
    MapBundle.from_metres(h_m, _meta()).write(d / "city.npy")
    city = repro.read_map(d / "city.npy")
    common = ["--heights", d / "city.npy", "--max-range-m", RANGE_M, "--target", "0.5", "--quiet"]
    rc, out, err = cli(["place", *common, "--fov-deg", FOV, "--azimuths", 4, "--csv", d / "cams.csv",
                        "--geojson", d / "cams.geojson", "--gpkg", d / "cams.gpkg", "--out", d / "cams.json"])
    assert rc == 0, err
    assert "looking 4 ways with a 90 deg field of view" in out
    rc, out, err = cli(["place", *common, "--csv", d / "round.csv", "--geojson", d / "round.geojson",
                        "--gpkg", d / "round.gpkg", "--out", d / "round.json"])
    assert rc == 0, err
    assert "field of view" not in out
    return {"d": d, "city": city, "h": city.heights, "cams": json.loads((d / "cams.json").read_text()),
            "round": json.loads((d / "round.json").read_text())}


def test_camera_result_json(world):
    res = world["cams"]
    n = res["n_sensors"]
    assert n == len(res["sensors"]) > 1
    assert len(res["azimuths_deg"]) == n and set(res["azimuths_deg"]) <= set(AZ_SET)
    assert len(set(res["azimuths_deg"])) > 1  # the choice of azimuth matters
    prm = res["parameters"]
    assert prm["fov_deg"] == FOV and prm["azimuths"] == 4 and prm["azimuth_set_deg"] == AZ_SET
    assert "fixed_azimuths_deg" not in res
    # a sensor is a place and an azimuth: no pair twice
    pairs = {(r, c, a) for (r, c), a in zip(res["sensors"], res["azimuths_deg"])}
    assert len(pairs) == n
    assert res["coverage"][-1][-1] >= 0.5


@pytest.mark.parametrize("name", ["cams.json", "cams.gpkg", "cams.csv", "cams.geojson"])
def test_coverage_reads_every_camera_export_back(world, name):
    res = world["cams"]
    out, err = cov_json("--heights", world["d"] / "city.npy", "--sensors", world["d"] / name)
    np.testing.assert_allclose(out["coverage"], res["coverage"][-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["ceiling"], res["ceiling"], rtol=0, atol=1e-12)
    assert out["fov_deg"] == FOV and out["n_sensors"] == res["n_sensors"]
    assert out["azimuths_deg"] == res["azimuths_deg"]
    assert out["azimuth_set_deg"] == AZ_SET
    assert "repeated" not in err


def test_gpkg_layers_and_wedges(world):
    import geopandas as gpd
    import pyogrio
    import shapely

    d, res, city = world["d"], world["cams"], world["city"]
    assert [str(v) for v in pyogrio.list_layers(d / "cams.gpkg")[:, 0]] == ["sensors", "fov"]
    pts = gpd.read_file(d / "cams.gpkg", layer="sensors")
    w = gpd.read_file(d / "cams.gpkg", layer="fov")
    n = res["n_sensors"]
    assert len(w) == len(pts) == n
    assert (w.geom_type == "Polygon").all()
    assert w.crs is not None and w.crs.equals(city.crs) and pts.crs.equals(city.crs)
    assert w["row"].tolist() == [r for r, _ in res["sensors"]] and w["col"].tolist() == [c for _, c in res["sensors"]]
    np.testing.assert_array_equal(w["azimuth_deg"], res["azimuths_deg"])
    assert (w["fov_deg"] == FOV).all()
    box = shapely.box(X0, Y0 - SIZE * CELL, X0 + SIZE * CELL, Y0)
    full_area = FOV / 360.0 * math.pi * RANGE_M ** 2
    inside = 0
    for (r, c), a, poly, pt in zip(res["sensors"], res["azimuths_deg"], w.geometry, pts.geometry):
        x, y = centre_xy(r, c)
        assert pt.distance(shapely.Point(x, y)) < 1e-6
        # the apex is the cell centre, nothing lies beyond the range
        assert poly.distance(shapely.Point(x, y)) < 1e-6
        vx, vy = shapely.get_coordinates(poly).T
        assert np.hypot(vx - x, vy - y).max() <= RANGE_M * (1 + 1e-9)
        # an independent wedge, finely drawn
        t = np.radians(a - FOV / 2 + np.linspace(0, FOV, 1801))
        ref = shapely.Polygon([(x, y)] + [(x + RANGE_M * math.sin(u), y + RANGE_M * math.cos(u)) for u in t])
        if box.contains(ref):
            inside += 1
            assert poly.area == pytest.approx(full_area, rel=0.01)
        else:
            assert poly.area <= full_area * (1 + 1e-9)
        assert poly.area == pytest.approx(ref.intersection(box).area, rel=0.01)
        ar = math.radians(a)
        ahead = shapely.Point(x + 0.5 * RANGE_M * math.sin(ar), y + 0.5 * RANGE_M * math.cos(ar))
        behind = shapely.Point(x - 0.5 * RANGE_M * math.sin(ar), y - 0.5 * RANGE_M * math.cos(ar))
        if box.contains(ahead):
            assert poly.contains(ahead), (r, c, a)
        assert not poly.intersects(behind), (r, c, a)
    assert inside >= 1  # at least one wedge checked unclipped


def test_csv_and_geojson_columns(world):
    d, res = world["d"], world["cams"]
    t = pd.read_csv(d / "cams.csv")
    assert {"azimuth_deg", "fov_deg", "range_m", "mount_m"} <= set(t.columns)
    np.testing.assert_array_equal(t["azimuth_deg"], res["azimuths_deg"])
    assert (t["fov_deg"] == FOV).all() and (t["range_m"] == RANGE_M).all()
    props = [f["properties"] for f in json.loads((d / "cams.geojson").read_text())["features"]]
    assert [p["azimuth_deg"] for p in props] == res["azimuths_deg"]
    assert all(p["fov_deg"] == FOV for p in props)


def test_all_round_results_are_unchanged(world):
    import pyogrio

    d, res = world["d"], world["round"]
    assert "azimuths_deg" not in res and "fixed_azimuths_deg" not in res
    assert not {"fov_deg", "azimuths", "azimuth_set_deg"} & set(res["parameters"])
    cols = set(pd.read_csv(d / "round.csv").columns)
    assert "x" in cols and not {"azimuth_deg", "fov_deg"} & cols
    props = json.loads((d / "round.geojson").read_text())["features"][0]["properties"]
    assert "x" in props and not {"azimuth_deg", "fov_deg"} & set(props)
    assert [str(v) for v in pyogrio.list_layers(d / "round.gpkg")[:, 0]] == ["sensors"]
    with pytest.raises(ReproError, match="directional"):
        repro.place(world["city"], max_range_m=RANGE_M, target=0.2).wedges()
    out, _ = cov_json("--heights", d / "city.npy", "--sensors", d / "round.gpkg")
    np.testing.assert_allclose(out["coverage"], res["coverage"][-1], rtol=0, atol=1e-12)
    assert "fov_deg" not in out and "azimuths_deg" not in out


# ---------------------------------------------------------------------------------------------
# --fixed with azimuths
# ---------------------------------------------------------------------------------------------


def test_fixed_csv_with_azimuths(world):
    d, h = world["d"], world["h"]
    street = np.argwhere(h == 0)
    c1, c2, c3 = (tuple(int(v) for v in street[i]) for i in (100, 400, 700))
    lines = ["x,y,azimuth_deg"]
    for cell, az in ((c1, "0"), (c1, "90"), (c2, ""), (c3, "45")):  # two on one cell, one all round, one off-set
        x, y = centre_xy(*cell)
        lines.append(f"{x},{y},{az}")
    (d / "fixed.csv").write_text("\n".join(lines) + "\n")
    rc, out, err = cli(["place", "--heights", d / "city.npy", "--fov-deg", FOV, "--azimuths", 4, "--max-range-m",
                        RANGE_M, "--target", "0.5", "--fixed", d / "fixed.csv", "--quiet", "--csv", d / "rf.csv",
                        "--out", d / "rf.json"])
    assert rc == 0, err
    assert "beside 4 fixed" in out and "repeated" not in err
    res = json.loads((d / "rf.json").read_text())
    assert res["fixed_sensors"] == [list(c1), list(c1), list(c2), list(c3)]
    assert res["fixed_azimuths_deg"] == [0.0, 90.0, None, 45.0]
    assert res["n_fixed"] == 4
    assert set(res["azimuths_deg"]) <= set(AZ_SET) and len(res["azimuths_deg"]) == res["n_sensors"] > 0
    placed = {(r, c, a) for (r, c), a in zip(res["sensors"], res["azimuths_deg"])}
    assert not placed & {(*c1, 0.0), (*c1, 90.0), (*c3, 45.0)}
    t = pd.read_csv(d / "rf.csv")
    assert t["fixed"].tolist()[:4] == [True] * 4 and not t["fixed"][4:].any()
    np.testing.assert_array_equal(t["azimuth_deg"][:4], [0.0, 90.0, np.nan, 45.0])
    for name in ("rf.json", "rf.csv"):
        cov, err = cov_json("--heights", d / "city.npy", "--sensors", d / name)
        np.testing.assert_allclose(cov["coverage"], res["coverage"][-1], rtol=0, atol=1e-12)
        assert cov["n_sensors"] == 4 + res["n_sensors"] and "repeated" not in err
        assert cov["azimuths_deg"][:4] == [0.0, 90.0, None, 45.0]
    # the fixed cameras counted independently: fixed_coverage is theirs
    mr, mount = RANGE_M / (CELL * SIZE), MOUNT_M / (CELL * SIZE)
    gs = [viewshed(h, c, mount, max_range=mr, azimuth_deg=a, fov_deg=FOV if a is not None else 360.0)
          for c, a in zip((c1, c1, c2, c3), (0.0, 90.0, None, 45.0))]
    top = TOP_M / (CELL * SIZE)
    base = cv.order_volumes(cv.psi_of(gs, 3, top), top) / cv.free_volume(h, top)
    np.testing.assert_allclose(res["fixed_coverage"], base, rtol=0, atol=1e-12)
    # the raster's last band counts the cameras that see 1.5 m above the surface, each its own way
    rc, out, err = cli(["coverage", "--heights", d / "city.npy", "--sensors", d / "rf.json", "--raster", d / "rf.tif",
                        "--quiet"])
    assert rc == 0, err
    import rasterio

    with rasterio.open(d / "rf.tif") as src:
        band = src.read(src.count)
    thresh = h.astype(np.float32).astype(np.float64) + 1.5 / (CELL * SIZE)
    counts = np.zeros(h.shape, dtype=np.int64)
    for cell, a in zip(res["fixed_sensors"] + res["sensors"], res["fixed_azimuths_deg"] + res["azimuths_deg"]):
        counts += viewshed(h, tuple(cell), mount, max_range=mr, azimuth_deg=a,
                           fov_deg=FOV if a is not None else 360.0) <= thresh
    np.testing.assert_array_equal(band, counts)


# ---------------------------------------------------------------------------------------------
# Bad directional input: one line, exit 2, nothing written
# ---------------------------------------------------------------------------------------------

ERRORS = [
    (["viewshed", "--heights", "{d}/city.npy", "--sensor", "0,0", "--fov-deg", "60", "--out", "{o}/g.npy"],
     ["--azimuth-deg"]),
    (["viewshed", "--heights", "{d}/city.npy", "--sensor", "0,0", "--azimuth-deg", "0", "--fov-deg", "400",
      "--out", "{o}/g.npy"], ["--fov-deg"]),
    (["viewshed", "--heights", "{d}/city.npy", "--sensor", "0,0", "--azimuth-deg", "nan", "--fov-deg", "60",
      "--out", "{o}/g.npy"], ["--azimuth-deg"]),
    (["place", "--heights", "{d}/city.npy", "--azimuths", "4", "--csv", "{o}/s.csv", "--out", "{o}/r.json"],
     ["--azimuths", "--fov-deg"]),
    (["place", "--heights", "{d}/city.npy", "--fov-deg", "0", "--out", "{o}/r.json"], ["--fov-deg", "0"]),
    (["place", "--heights", "{d}/city.npy", "--fov-deg", "400", "--out", "{o}/r.json"], ["--fov-deg", "400"]),
    (["place", "--heights", "{d}/city.npy", "--fov-deg", "90", "--azimuths", "0", "--out", "{o}/r.json"],
     ["--azimuths"]),
    (["coverage", "--heights", "{d}/city.npy", "--sensors", "{o}/cells.npy", "--fov-deg", "90", "--raster",
      "{o}/c.tif"], ["no azimuth", "--fov-deg 90"]),
    (["coverage", "--heights", "{d}/city.npy", "--sensors", "{d}/round.json", "--fov-deg", "90", "--raster",
      "{o}/c.tif"], ["no azimuth"]),
    (["coverage", "--heights", "{d}/city.npy", "--sensors", "{d}/round.gpkg", "--fov-deg", "90"], ["no azimuth"]),
    (["coverage", "--heights", "{d}/city.npy", "--sensors", "{o}/north.csv", "--raster", "{o}/c.tif"],
     ["azimuth_deg", "'north'"]),
    (["place", "--heights", "{d}/city.npy", "--fov-deg", "90", "--fixed", "{o}/north.csv", "--csv", "{o}/s.csv",
      "--out", "{o}/r.json"], ["--fixed", "azimuth_deg", "'north'"]),
    # the field of view is refused before the model file is looked for
    (["place", "--heights", "{d}/city.npy", "--fov-deg", "90", "--method", "surrogate", "--model", "{o}/none.pt",
      "--out", "{o}/r.json"], ["surrogate", "--fov-deg", "lazy"]),
    # without --model the missing model is named first
    (["place", "--heights", "{d}/city.npy", "--fov-deg", "90", "--method", "surrogate", "--out", "{o}/r.json"],
     ["--model"]),
]


@pytest.mark.parametrize("args, words", ERRORS, ids=[f"{a[0]}-{i}" for i, (a, _) in enumerate(ERRORS)])
def test_bad_directional_input(world, tmp_path, args, words):
    o = tmp_path
    np.save(o / "cells.npy", np.argwhere(world["h"] == 0)[:3])
    (o / "north.csv").write_text("row,col,azimuth_deg\n0,0,north\n")
    before = sorted(p.name for p in o.iterdir())
    rc, out, err = cli([a.format(d=world["d"], o=o) for a in args])
    line = error_line(rc, err)
    for w in words:
        assert w in line, line
    assert sorted(p.name for p in o.iterdir()) == before  # no --out, export or raster, no temporary file
    assert out == ""


# ---------------------------------------------------------------------------------------------
# One camera's viewshed
# ---------------------------------------------------------------------------------------------


def test_viewshed_of_a_camera(world, tmp_path):
    d, h = world["d"], world["h"]
    street = np.argwhere(h == 0)
    centre = np.array([SIZE // 2, SIZE // 2])
    s = tuple(int(v) for v in street[np.argmin(np.abs(street - centre).sum(axis=1))])
    rc, out, err = cli(["viewshed", "--heights", d / "city.npy", "--sensor", f"{s[0]},{s[1]}", "--azimuth-deg", 45,
                        "--fov-deg", FOV, "--max-range-m", 30, "--out", tmp_path / "g.npy"])
    assert rc == 0, err
    assert "looking 45 deg with a 90 deg field of view" in out
    g = np.load(tmp_path / "g.npy")
    mount, mr = MOUNT_M / (CELL * SIZE), 30.0 / (CELL * SIZE)
    ref = viewshed(h, s, mount, max_range=mr, azimuth_deg=45, fov_deg=FOV)
    np.testing.assert_array_equal(g, ref)
    # outside the sector nothing is seen; inside it, what the all-round sensor sees
    rows, cols = np.indices(h.shape)
    dr, dc = rows - s[0], cols - s[1]
    theta = np.degrees(np.arctan2(dc, -dr)) % 360.0
    off = np.abs((theta - 45.0 + 180.0) % 360.0 - 180.0)
    outside = (off > FOV / 2 + 1e-6) & ~((dr == 0) & (dc == 0))
    inside = (off <= FOV / 2 - 1e-6) | ((dr == 0) & (dc == 0))
    assert outside.any() and np.all(np.isposinf(g[outside]))
    allround = viewshed(h, s, mount, max_range=mr)
    np.testing.assert_array_equal(g[inside], allround[inside])
    assert np.isfinite(g[inside]).sum() > 10
    # the same through the API, with an azimuth given another way round
    v = repro.viewshed(world["city"], s, azimuth_deg=45 - 360, fov_deg=FOV, max_range_m=30)
    assert v.azimuth_deg == 45.0 and v.fov_deg == FOV
    np.testing.assert_array_equal(v.g, ref)


# ---------------------------------------------------------------------------------------------
# The Python API
# ---------------------------------------------------------------------------------------------


def test_api_cameras(world):
    import geopandas as gpd

    city, h = world["city"], world["h"]
    plan = repro.place(city, fov_deg=FOV, azimuths=[0, 120, 240], max_range_m=RANGE_M, target=0.4)
    az = plan.result.azimuths_deg
    assert plan.n_sensors > 1 and len(az) == plan.n_sensors and set(az) <= {0.0, 120.0, 240.0}
    assert plan.to_dict()["parameters"]["azimuth_set_deg"] == [0.0, 120.0, 240.0]
    wedges = plan.wedges()
    assert isinstance(wedges, gpd.GeoDataFrame) and len(wedges) == plan.n_sensors
    assert wedges.crs.equals(city.crs) and (wedges.geom_type == "Polygon").all()
    np.testing.assert_array_equal(wedges["azimuth_deg"], az)
    # without a range a wedge reaches the map's edge: the sector of the whole map
    import shapely
    from repro.geodata.georef import fov_wedges

    box = shapely.box(X0, Y0 - SIZE * CELL, X0 + SIZE * CELL, Y0)
    far = 2 * SIZE * CELL
    unranged = fov_wedges(plan.table(), city.meta, None)
    assert len(unranged) == plan.n_sensors
    for (r, c), a, poly in zip(plan.sensors, az, unranged.geometry):
        x, y = centre_xy(r, c)
        t = np.radians(a - FOV / 2 + np.linspace(0, FOV, 721))
        ref = shapely.Polygon([(x, y)] + [(x + far * math.sin(u), y + far * math.cos(u)) for u in t]).intersection(box)
        assert poly.area == pytest.approx(ref.area, rel=0.01)
    # the plan read back
    c = repro.coverage(city, plan)
    np.testing.assert_allclose(c.fractions, plan.coverage, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c.to_dict()["ceiling"], plan.result.ceiling, rtol=0, atol=1e-12)
    assert c.to_dict()["azimuth_set_deg"] == [0.0, 120.0, 240.0]
    # an array of cells with their azimuths, and the engine directly
    cells = plan.sensors
    c2 = repro.coverage(city, cells, fov_deg=FOV, azimuth_deg=az, max_range_m=RANGE_M)
    np.testing.assert_allclose(c2.fractions, plan.coverage, rtol=0, atol=1e-12)
    mount, mr, top = MOUNT_M / (CELL * SIZE), RANGE_M / (CELL * SIZE), TOP_M / (CELL * SIZE)
    psi = cv.psi_of([viewshed(h, tuple(s), mount, max_range=mr, azimuth_deg=a, fov_deg=FOV)
                     for s, a in zip(cells, az)], 3, top)
    engine = cv.order_volumes(psi, top) / cv.free_volume(h, top)
    np.testing.assert_allclose(c2.fractions, engine, rtol=0, atol=1e-12)
    # a few cameras by hand, one of them all round (None)
    few = cells[:3]
    c3 = repro.coverage(city, few, fov_deg=FOV, azimuth_deg=[30.0, None, 300.0], max_range_m=RANGE_M)
    gs = [viewshed(h, tuple(few[0]), mount, max_range=mr, azimuth_deg=30.0, fov_deg=FOV),
          viewshed(h, tuple(few[1]), mount, max_range=mr),
          viewshed(h, tuple(few[2]), mount, max_range=mr, azimuth_deg=300.0, fov_deg=FOV)]
    np.testing.assert_allclose(c3.fractions, cv.order_volumes(cv.psi_of(gs, 3, top), top) / cv.free_volume(h, top),
                               rtol=0, atol=1e-12)
    assert c3.to_dict()["azimuths_deg"] == [30.0, None, 300.0]
    with pytest.raises(ReproError, match="one azimuth per sensor"):
        repro.coverage(city, few, fov_deg=FOV, azimuth_deg=[0.0], max_range_m=RANGE_M)
    with pytest.raises(ReproError, match="no azimuth"):
        repro.coverage(city, few, fov_deg=FOV, max_range_m=RANGE_M)


def test_api_fixed_cells_off_the_map_are_one_line_errors(world):
    """An array of fixed cells off the map is refused with a ReproError, for cameras as for
    all-round sensors (the CLI's --fixed files are checked by read_fixed; an array given to the
    API must be checked too)."""
    for fov in (360.0, FOV):
        for cell in ([100, 100], [-1, -1]):
            with pytest.raises(ReproError, match="off the"):
                repro.place(world["city"], fov_deg=fov, fixed=np.array([cell]), max_range_m=RANGE_M, target=0.3)
