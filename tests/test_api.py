"""The Python API for real cities (repro.city, at the package's top) and the one command tree over it:
the README's example runs as written; the API and the command line give the same numbers; the
tool reads its own exports back; constraints as geometries equal constraints as files; flags are
declared once, never abbreviated; progress reports its phases."""

import io
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import repro
from repro.base.errors import ReproError
from repro.base.progress import Progress
from repro.interfaces.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
BBOX = (24.940, 60.165, 24.945, 60.168)


def readme_block(heading: str) -> str:
    text = (ROOT / "README.md").read_text()
    part = text[text.index(heading):]
    return re.search(r"```python\n(.*?)```", part, re.S).group(1)


@pytest.fixture(scope="module")
def kamppi(tmp_path_factory):
    d = tmp_path_factory.mktemp("kamppi")
    city = repro.import_map("bundled:helsinki", bbox=BBOX, cell_m=2)
    city.write(d / "kamppi.npy")
    return d


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "repro", *map(str, args)], capture_output=True, text=True, cwd=cwd)


def test_the_readme_example_runs_as_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = readme_block("## Python API")
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("MapBundle(173 x 145 cells at 2 m in EPSG:32635")
    assert out[1] == "32635 2.0 39.0"
    n, _, reason = out[2].partition(" ")
    for f in ("kamppi.npy", "kamppi.json", "sensors.gpkg", "coverage.tif"):
        assert (tmp_path / f).is_file(), f
    # the API's numbers are the command line's
    r = run_cli("place", "--heights", "kamppi.npy", "--k", "3", "--target", "0.9", "--mount-m", "4", "--quiet",
                "--out", "result.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "result.json").read_text())
    assert int(n) == res["n_sensors"] and out[2].endswith("target")
    printed = json.loads(out[4].replace("'", '"'))
    assert printed == [round(v, 3) for v in res["coverage"][-1]]  # the gpkg read back: the same coverage


def test_bundle_round_trip_and_metres(kamppi):
    city = repro.read_map(kamppi / "kamppi.npy")
    assert city.shape == (173, 145) and city.crs.to_epsg() == 32635 and city.cell_m == 2.0
    assert city.transform.a == 2.0 and city.transform.e == -2.0
    np.testing.assert_allclose(city.heights_m, city.heights * city.meta.m_per_unit)
    fresh = repro.import_map("bundled:helsinki", bbox=BBOX, cell_m=2)
    assert np.array_equal(fresh.heights, city.heights)  # in memory exactly what the file holds
    s = city.setup(mount_m=4, max_range_m=100)
    assert s.sensor_height == 4 / city.meta.m_per_unit and s.max_range == 100 / city.meta.m_per_unit
    with pytest.raises(ReproError, match="--max-range-m needs a map in metres"):
        repro.MapBundle(city.heights).setup(max_range_m=100)


@pytest.mark.parametrize("export", ["geojson", "gpkg", "csv"])
def test_coverage_reads_its_own_exports_back(kamppi, tmp_path, export):
    """repro coverage gives the same numbers from an export as from result.json, with a range and
    a mount per kind of place (the export's range_m and mount_m columns)."""
    h = kamppi / "kamppi.npy"
    out = tmp_path / f"s.{export}"
    r = run_cli("place", "--heights", h, "--target", "0.8", "--anywhere", "--mount-m", "street=4,roof=1.5",
                "--max-range-m", "80", "--quiet", f"--{export}", out, "--out", tmp_path / "r.json")
    assert r.returncode == 0, r.stderr
    a = run_cli("coverage", "--heights", h, "--sensors", tmp_path / "r.json", "--quiet")
    b = run_cli("coverage", "--heights", h, "--sensors", out, "--anywhere", "--quiet")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    ja, jb = json.loads(a.stdout), json.loads(b.stdout)
    for key in ("n_sensors", "coverage", "ceiling", "f_k", "max_range", "sensor_height"):
        assert ja[key] == jb[key], key
    assert ja["metric"]["max_range_m"] == 80.0


def test_attributes_of_a_sensors_file_are_carried(kamppi, tmp_path):
    import geopandas as gpd

    city = repro.read_map(kamppi / "kamppi.npy")
    plan = repro.place(city, target=0.5, mount_m=4)
    g = plan.to_geodataframe()[["geometry"]].copy()
    g["name"] = [f"pole {i}" for i in range(len(g))]
    g["id"] = np.arange(100, 100 + len(g))
    g.to_file(tmp_path / "poles.geojson", driver="GeoJSON")
    cov = repro.coverage(city, tmp_path / "poles.geojson")
    assert [s["name"] for s in cov.to_dict()["sensors"]] == list(g["name"])
    assert [s["id"] for s in cov.to_dict()["sensors"]] == list(g["id"])
    assert [[s["row"], s["col"]] for s in cov.to_dict()["sensors"]] == plan.sensors.tolist()
    assert cov.to_dict()["coverage"] == repro.coverage(city, plan).to_dict()["coverage"]
    assert repro.coverage(city, g).to_dict()["sensors"][0]["name"] == "pole 0"  # a GeoDataFrame alike


def test_constraints_as_geometries_equal_constraints_as_files(kamppi, tmp_path):
    import geopandas as gpd

    city = repro.read_map(kamppi / "kamppi.npy")
    first = repro.place(city, target=0.6, mount_m=4)
    pts = first.to_geodataframe()
    disc = pts.geometry.iloc[0].buffer(50)
    gpd.GeoDataFrame(geometry=[disc], crs=city.crs).to_file(tmp_path / "disc.gpkg")
    pts.head(2).to_file(tmp_path / "fixed.gpkg")
    a = repro.place(city, target=0.9, mount_m=4, region=disc, fixed=pts.head(2))
    b = repro.place(city, target=0.9, mount_m=4, region=tmp_path / "disc.gpkg", fixed=tmp_path / "fixed.gpkg")
    c = repro.place(city, target=0.9, mount_m=4, region=str(tmp_path / "disc.gpkg"), fixed=first.sensors[:2])
    assert a.sensors.tolist() == b.sensors.tolist() == c.sensors.tolist()
    assert a.fixed_sensors.tolist() == first.sensors[:2].tolist()
    mask = np.zeros(city.shape, dtype=bool)
    mask[:, :60] = True
    d = repro.place(city, target=0.5, mount_m=4, candidates=mask)
    assert all(c < 60 for _, c in d.sensors)
    with pytest.raises(ReproError, match="must be a 2D array"):
        repro.place(city, candidates=np.ones(5, dtype=bool))
    from shapely.geometry import Point

    with pytest.raises(ReproError, match="selects no cell"):
        repro.place(city, region=Point(0, 0).buffer(10))  # far off the map


def test_results_convert_and_write(kamppi, tmp_path):
    city = repro.read_map(kamppi / "kamppi.npy")
    plan = repro.place(city, target=0.7, mount_m=4)
    g = plan.to_geodataframe()
    assert g.crs.to_epsg() == 32635 and len(g) == plan.n_sensors
    assert list(g.columns[:7]) == ["order", "row", "col", "x", "y", "lon", "lat"]
    for ext in ("json", "geojson", "gpkg", "csv"):
        assert plan.to_file(tmp_path / f"p.{ext}").is_file()
    assert json.loads((tmp_path / "p.json").read_text())["sensors"] == plan.sensors.tolist()
    with pytest.raises(ReproError, match="cannot tell the format"):
        plan.to_file(tmp_path / "p.txt")
    r = plan.coverage_of().raster()
    assert r.array.shape == (4, 173, 145) and r.transform == city.transform and r.crs == city.crs
    v = repro.viewshed(city, tuple(plan.sensors[0]), mount_m=4)
    assert 0 < v.seen_fraction < 1 and v.raster().array.shape == (1, 173, 145)


def test_abbreviated_and_mistyped_flags_are_refused(kamppi, tmp_path):
    r = run_cli("place", "--heights", kamppi / "kamppi.npy", "--budg", "3", "--out", tmp_path / "r.json")
    assert r.returncode == 2 and "unrecognized arguments: --budg 3" in r.stderr
    assert "usage: repro place" in r.stderr  # the subcommand's usage, not the tree's
    assert not (tmp_path / "r.json").exists()
    r = run_cli("tiles", "place", "--plann", "p.json")
    assert r.returncode == 2 and "usage: repro tiles place" in r.stderr


def test_every_command_is_in_one_tree():
    for argv in (["tiles", "--help"], ["tiles", "place", "--help"], ["study", "batch", "--help"],
                 ["surrogate", "train", "--help"], ["report", "index", "--help"]):
        r = run_cli(*argv)
        assert r.returncode == 0 and "usage: repro " + " ".join(argv[:-1]) in r.stdout, argv
    assert "plan" in run_cli("tiles", "--help").stdout and "merge" in run_cli("tiles", "--help").stdout


def test_shared_options_are_declared_once():
    """A flag several commands take has one definition: the same type and default everywhere
    (the tiles' target is repro place's)."""
    p = build_parser()

    def actions(*path):
        q = p
        for word in path:
            q = next(a for a in q._actions if hasattr(a, "choices") and isinstance(a.choices, dict)).choices[word]
        return {s: a for a in q._actions for s in a.option_strings}

    place, tile, merge, cov = actions("place"), actions("tiles", "place"), actions("tiles", "merge"), actions("coverage")
    for flag in ("--k", "--eps", "--seed", "--mount-m", "--top-m", "--max-range-m", "--candidates", "--fixed",
                 "--quiet", "--target-of"):
        assert place[flag].type is tile[flag].type is merge[flag].type, flag
    assert tile["--target-of"].default == place["--target-of"].default == "free"
    assert place["--mount-m"].type is cov["--mount-m"].type


def test_progress_reports_phases_in_a_log():
    s = io.StringIO()
    p = Progress("repro", stream=s, every=0.05, tty=False)
    with p.phase("placement", target=0.9, order=3):
        p.placed(3, 0.4)
        import time

        time.sleep(0.2)
    lines = s.getvalue().splitlines()
    assert lines[0] == "repro: placement: 3 sensors, order-3 coverage 40.0% of the 90.0% target, 0 s"
    assert lines[-1].startswith("repro: placement done: 3 sensors") and p.phases[0][0] == "placement"
    q = io.StringIO()
    with Progress(stream=q, every=0.05, tty=False).phase("ceiling"):
        pass  # shorter than every: nothing
    assert q.getvalue() == ""
    quiet = io.StringIO()
    with Progress(stream=quiet, quiet=True, every=0.01, tty=False).phase("build"):
        time.sleep(0.05)
    assert quiet.getvalue() == ""


def test_a_long_placement_reports_in_its_log(kamppi, tmp_path):
    """Without a terminal the command prints phase lines, not a bar toward --max-sensors."""
    city = repro.read_map(kamppi / "kamppi.npy")
    s = io.StringIO()
    repro.place(city, target=0.9, mount_m=4, method="greedy", progress=Progress(stream=s, every=0.2, tty=False))
    text = s.getvalue()
    assert "repro: placement" in text and "of the 90.0% target" in text and "max_sensors" not in text


def test_frames_keep_their_rows_attributes_and_need_a_crs(kamppi):
    import geopandas as gpd
    from shapely.geometry import MultiPoint

    city = repro.read_map(kamppi / "kamppi.npy")
    plan = repro.place(city, target=0.5, mount_m=4)
    pts = list(plan.to_geodataframe().geometry)
    g = gpd.GeoDataFrame({"name": ["a", "none", "multi"]}, geometry=[pts[0], None, MultiPoint(pts[1:3])], crs=city.crs)
    rows = repro.coverage(city, g).to_dict()["sensors"]
    assert [r["name"] for r in rows] == ["a", "multi", "multi"]  # the empty row dropped, the MultiPoint split
    assert [[r["row"], r["col"]] for r in rows] == plan.sensors[:3].tolist()
    bare = gpd.GeoDataFrame({"name": ["a"]}, geometry=gpd.points_from_xy([0.0], [0.0]))  # no CRS
    with pytest.raises(ReproError, match="has no CRS"):
        repro.coverage(city, bare)
    with pytest.raises(ReproError, match="shapely geometries"):
        repro.place(city, region=[(1, 2)])


def test_a_plans_coverage_keeps_its_candidates_and_region(kamppi):
    city = repro.read_map(kamppi / "kamppi.npy")
    mask = np.zeros(city.shape, dtype=bool)
    mask[:, :80] = True
    region = np.zeros(city.shape, dtype=bool)
    region[40:120, :] = True
    plan = repro.place(city, target=0.8, mount_m=4, candidates=mask & (city.heights == 0), region=region)
    cov = plan.coverage_of()
    assert cov.to_dict()["candidates"] == "mask" and cov.to_dict()["region_cells"] == int(region.sum())
    np.testing.assert_allclose(cov.fractions, plan.coverage, rtol=1e-6)
    np.testing.assert_allclose(cov.ceiling, plan.result.ceiling, rtol=1e-6)


def test_a_budget_fills_its_bar_by_sensors(kamppi):
    city = repro.read_map(kamppi / "kamppi.npy")
    s = io.StringIO()
    p = Progress(stream=s, every=0.05, tty=False)
    plan = repro.place(city, budget=4, mount_m=4, method="greedy", progress=p)
    assert plan.n_sensors == 4 and plan.stop_reason == "budget"
    assert re.search(r"repro: placement: \d of 4 sensors, order-3 coverage", s.getvalue()), s.getvalue()
    with pytest.raises(ReproError, match="repro.Progress"):
        repro.place(city, progress=object())


def test_on_a_terminal_the_bar_fills_toward_the_target():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    s = Tty()
    p = Progress(stream=s)
    assert p.tty
    with p.phase("placement", target=0.9, order=3):
        p.update(1)
        p.placed(1, 0.3)
    assert "placement: 30.0% of 90.0%" in s.getvalue() and "1 sensors" in s.getvalue()
    assert "/200" not in s.getvalue()  # not toward --max-sensors


def test_no_output_is_one_of_the_inputs(kamppi, tmp_path):
    """An output path that names an input (the sensors, the fixed sensors, a mask, the plan) is a
    one-line error, exit 2, and the input is left as it was."""
    h = kamppi / "kamppi.npy"
    fixed = tmp_path / "fixed.json"
    fixed.write_text('{"sensors": [[75, 105]]}')
    before = fixed.read_bytes()
    cases = [["place", "--heights", h, "--fixed", fixed, "--out", fixed],
             ["coverage", "--heights", h, "--sensors", fixed, "--raster", fixed],
             ["tiles", "place", "--plan", fixed, "--tile", "0", "--heights", h, "--max-range-m", "50", "--out", fixed]]
    for argv in cases:
        r = run_cli(*argv)
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "is an input" in r.stderr, (argv, r.stderr)
        assert fixed.read_bytes() == before
