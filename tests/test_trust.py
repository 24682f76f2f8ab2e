"""Nothing lost, nothing trusted blindly (issue 25): no command writes over one of its inputs,
however the path is spelt; the tool's own files (sidecars, tile plans, tile results) are verified
when read back; hints where a mistake is likely. (The generated families of these kinds are in
tests/test_fuzz_cli.py; here one named case of each, with what must hold after it.)"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from repro.base.errors import ReproError, ReproWarning
from repro.city import tiles
from repro.interfaces import cli
from test_fuzz_cli import city_template


@pytest.fixture
def city(tmp_path):
    """The fuzz template's files (a georeferenced bundle, a plan in 4 tiles and each tile placed,
    a footprint file, a DSM, fixed sensors, a mask) laid out in tmp_path."""
    for name, content in city_template().items():
        (tmp_path / name).write_bytes(content)
    return tmp_path


def run(argv, capsys):
    with contextlib.redirect_stdout(io.StringIO()) as out:
        rc = cli.main([str(a) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    return rc, out.getvalue(), err


def digests(d: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir()) if p.is_file()}


def spelt(d: Path, target: str, how: str) -> str:
    if how == "symlink":
        (d / f"sym-{target}").symlink_to(d / target)
        return str(d / f"sym-{target}")
    if how == "hardlink":
        os.link(d / target, d / f"hard-{target}")
        return str(d / f"hard-{target}")
    if how == "relative":
        return os.path.relpath(d / target)
    return str(d / "." / target)


#: the eight kinds the outside check found: (input, the argv that points an output at it)
OVERWRITES = {
    "footprints by the sidecar of --out": ("fp.json", lambda d, p: ["import", d / "fp.json", "--out", p[:-5] + ".npy"]),
    "the DSM by --geotiff": ("dsm.tif", lambda d, p: ["import", d / "dsm.tif", "--out", d / "n.npy", "--geotiff", p]),
    "the sensors by --raster": ("result.json", lambda d, p: ["coverage", "--heights", d / "city.npy", "--sensors",
                                                             d / "result.json", "--raster", p]),
    "the fixed CSV by --csv": ("fixed.csv", lambda d, p: ["place", "--heights", d / "city.npy", "--fixed",
                                                          d / "fixed.csv", "--quiet", "--out", d / "r.json", "--csv", p]),
    "the candidates by --out": ("cand.npy", lambda d, p: ["place", "--heights", d / "city.npy", "--candidates",
                                                          d / "cand.npy", "--quiet", "--out", p]),
    "the sidecar by tiles plan --out": ("city.json", lambda d, p: ["tiles", "plan", "--heights", d / "city.npy",
                                                                   "--max-range-m", "6", "--out", p]),
    "the plan by tiles place --out": ("plan.json", lambda d, p: ["tiles", "place", "--plan", d / "plan.json", "--tile",
                                                                 "0", "--heights", d / "city.npy", "--max-range-m",
                                                                 "6", "--quiet", "--out", p]),
    "a tile result by tiles merge --out": ("t1.json", lambda d, p: ["tiles", "merge", "--plan", d / "plan.json",
                                                                    "--tiles", *[d / f"t{i}.json" for i in range(4)],
                                                                    "--heights", d / "city.npy", "--max-range-m", "6",
                                                                    "--quiet", "--out", p]),
}


@pytest.mark.parametrize("how", ["dot", "relative", "symlink", "hardlink"])
@pytest.mark.parametrize("kind", list(OVERWRITES))
def test_no_command_writes_over_an_input(city, capsys, kind, how):
    target, argv = OVERWRITES[kind]
    if kind.startswith("footprints") and how in ("symlink", "hardlink"):
        how = "relative"  # the sidecar's name follows from --out: spelt, not linked
    path = spelt(city, target, how)
    before = digests(city)
    rc, out, err = run(argv(city, path), capsys)
    assert rc == 2 and out == "" and len(err) == 1, (kind, how, err)
    assert "never writes over its inputs" in err[0], err
    assert digests(city) == before, f"{kind} ({how}): an input changed or a file was written"


def test_check_outputs_sees_through_links_and_companions(tmp_path):
    from repro.base.files import check_outputs, same_file

    (tmp_path / "a.shp").write_bytes(b"x")
    (tmp_path / "a.dbf").write_bytes(b"y")
    os.link(tmp_path / "a.dbf", tmp_path / "b.csv")
    assert same_file(tmp_path / "a.dbf", tmp_path / "b.csv") and not same_file(tmp_path / "a.shp", tmp_path / "a.dbf")
    with pytest.raises(ReproError, match="a file of --fixed"):  # the .dbf is read with the .shp
        check_outputs([("--csv", tmp_path / "a.dbf")], [("--fixed", tmp_path / "a.shp")])
    with pytest.raises(ReproError, match="is an input"):
        check_outputs([("--csv", tmp_path / "b.csv")], [("--fixed", tmp_path / "a.dbf")])
    with pytest.raises(ReproError, match="also --out"):
        check_outputs([("--out", tmp_path / "o.json"), ("--geojson", tmp_path / "sub" / ".." / "o.json")])
    assert check_outputs([("--out", tmp_path / "o.json"), ("--csv", None)], [("--fixed", tmp_path / "a.shp")]) == [
        tmp_path / "o.json", None]
    assert not (tmp_path / "o.json").exists()


def test_the_api_never_writes_over_the_map(city):
    import repro

    b = repro.read_map(city / "city.npy")
    plan = repro.place(b, k=1, target=0.5)
    for p in ("city.npy", "city.json"):
        with pytest.raises(ReproError, match="never writes over its inputs"):
            plan.to_file(city / p)
    imp = repro.import_map(city / "fp.json", height_column="h")
    with pytest.raises(ReproError, match="import's source"):
        imp.write(city / "fp.npy")  # its sidecar would be fp.json, the source
    assert (city / "fp.json").read_bytes() == city_template()["fp.json"]


# --------------------------------------------------------------------------------------------
# Sidecars verified when read back
# --------------------------------------------------------------------------------------------


def _edit_side(city, **changes):
    side = json.loads((city / "city.json").read_text())
    side.update(changes)
    (city / "city.json").write_text(json.dumps(side))
    return side


@pytest.mark.parametrize("edit, message", [
    ("other", "SHA-256 differs"),
    ("heights", "SHA-256 differs"),
    ("cell", "'cell_m' says 2.5 m"),
    ("rotated", "rotated or sheared"),
    ("crs", "says EPSG:3067 but 'crs_wkt' holds 'WGS 84 / UTM zone 35N'"),
    ("old", "older version"),
    ("no-digest", "'heights_sha256'"),
])
def test_a_sidecar_that_disagrees_is_refused(city, capsys, edit, message):
    if edit == "other":  # another map's sidecar of the same shape
        (city / "city.json").write_bytes((city / "other.json").read_bytes())
    elif edit == "heights":
        h = np.load(city / "city.npy")
        h[0, 0] += np.float32(0.01)
        np.save(city / "city.npy", h)
    elif edit == "cell":
        _edit_side(city, cell_m=2.5)
    elif edit == "rotated":
        side = json.loads((city / "city.json").read_text())
        _edit_side(city, transform=[2.0, 0.1, side["transform"][2], 0.0, -2.0, side["transform"][5]])
    elif edit == "crs":
        _edit_side(city, crs="EPSG:3067")
    elif edit == "old":
        _edit_side(city, format="repro-map/1")
    else:
        side = json.loads((city / "city.json").read_text())
        del side["heights_sha256"]
        (city / "city.json").write_text(json.dumps(side))
    for argv in (["coverage", "--heights", city / "city.npy"],
                 ["place", "--heights", city / "city.npy", "--geojson", city / "s.geojson", "--out", city / "r.json",
                  "--quiet"]):
        rc, out, err = run(argv, capsys)
        assert rc == 2 and len(err) == 1 and message in err[0] and "city.json" in err[0], err
    assert not (city / "r.json").exists() and not (city / "s.geojson").exists()


def test_a_sidecar_written_by_the_library_records_its_heights(city):
    side = json.loads((city / "city.json").read_text())
    assert side["format"] == "repro-map/2"
    assert side["heights_sha256"] == hashlib.sha256((city / "city.npy").read_bytes()).hexdigest()
    assert side["shape"] == [12, 12] and side["transform"][0] == side["cell_m"] == -side["transform"][4]


# --------------------------------------------------------------------------------------------
# Tile plans and tile results verified
# --------------------------------------------------------------------------------------------


def merge_argv(city, tiles_=None, heights="city.npy"):
    return ["tiles", "merge", "--plan", city / "plan.json", "--tiles", *(tiles_ or [city / f"t{i}.json" for i in range(4)]),
            "--heights", city / heights, "--max-range-m", "6", "--quiet", "--out", city / "m.json"]


def test_the_untouched_tiles_merge(city, capsys):
    rc, out, err = run(merge_argv(city), capsys)
    assert rc == 0 and err == [] and (city / "m.json").is_file()


@pytest.mark.parametrize("forge", [False, True])
@pytest.mark.parametrize("edit, message", [
    ("tile-deleted", "has 3 tiles"),
    ("no-halo", "has the crop"),
    ("past-edge", "has the crop"),
])
def test_an_edited_plan_is_refused(city, capsys, edit, message, forge):
    plan = json.loads((city / "plan.json").read_text())
    if edit == "tile-deleted":
        del plan["tiles"][3]
    elif edit == "no-halo":
        plan["tiles"][0]["crop"] = list(plan["tiles"][0]["core"])
    else:
        plan["tiles"][2]["crop"][1] = 20
    if forge:
        plan["digest"] = tiles.plan_digest(plan)
    (city / "plan.json").write_text(json.dumps(plan))
    rc, out, err = run(merge_argv(city), capsys)
    assert rc == 2 and len(err) == 1 and "plan.json" in err[0], err
    assert (message if forge else "was changed after repro tiles plan wrote it") in err[0], err
    assert not (city / "m.json").exists()


@pytest.mark.parametrize("forge", [False, True])
def test_a_tile_result_with_a_sensor_on_a_roof_is_refused(city, capsys, forge):
    t = json.loads((city / "t0.json").read_text())
    t["sensors"][0] = [3, 3]  # a building of the map (rows 2..4, cols 2..4)
    if forge:
        t["digest"] = tiles.result_digest(t)
    (city / "t0.json").write_text(json.dumps(t))
    rc, out, err = run(merge_argv(city), capsys)
    assert rc == 2 and len(err) == 1 and "t0.json" in err[0], err
    assert ("stands where no sensor may" if forge else "was changed after repro tiles place wrote it") in err[0]


def test_a_merge_on_another_map_or_with_a_tile_twice_is_refused(city, capsys):
    rc, out, err = run(merge_argv(city, heights="other.npy"), capsys)
    assert rc == 2 and "made for another map" in err[0], err
    ts = [city / f"t{i}.json" for i in range(4)]
    rc, out, err = run(merge_argv(city, ts + [ts[2]]), capsys)
    assert rc == 2 and "both results of tile 2" in err[0], err
    rc, out, err = run(merge_argv(city, [city / "o0.json", *ts[1:]]), capsys)
    assert rc == 2 and "another plan" in err[0], err


# --------------------------------------------------------------------------------------------
# Hints where a mistake is likely
# --------------------------------------------------------------------------------------------


def test_max_range_in_cells_on_a_metric_map_warns_and_the_summary_says_metres(city, capsys):
    rc, out, err = run(["place", "--heights", city / "city.npy", "--max-range", "3", "--quiet", "--out",
                        city / "a.json"], capsys)
    assert rc == 0 and len(err) == 1 and err[0].startswith("repro: warning: --max-range 3 is in cells: 6 m"), err
    assert "range 6 m" in out
    rc2, out2, err2 = run(["place", "--heights", city / "city.npy", "--max-range-m", "6", "--quiet", "--out",
                           city / "b.json"], capsys)
    assert rc2 == 0 and err2 == []
    a, b = (json.loads((city / n).read_text()) for n in ("a.json", "b.json"))
    assert a["sensors"] == b["sensors"] and a["metric"]["max_range_m"] == b["metric"]["max_range_m"] == 6.0
    rc, out, err = run(["coverage", "--heights", city / "city.npy", "--sensors", city / "b.json"], capsys)
    res = json.loads(out)
    assert res["metric"]["max_range_m"] == 6.0 and res["metric"]["mount_m"] == 4.0 and res["metric"]["top_m"] == 10.0


def test_the_sidecar_given_as_heights_names_the_map(city, capsys):
    rc, out, err = run(["place", "--heights", city / "city.json", "--out", city / "r.json"], capsys)
    assert rc == 2 and len(err) == 1 and "is the sidecar of the map" in err[0] and "--heights " in err[0], err


# --------------------------------------------------------------------------------------------
# What the review of this change found (each failed before its fix)
# --------------------------------------------------------------------------------------------


def test_map_sources_and_the_index_s_side_files_are_inputs_too(city, capsys):
    from PIL import Image

    (city / "masks").mkdir()
    a = np.zeros((64, 64), np.uint8)
    a[5:20, 5:20] = 255
    Image.fromarray(a).save(city / "masks" / "a.png")
    before = digests(city / "masks")
    rc, out, err = run(["map", "--size", "16", "--seed", "1", "--crop-px", "32", "--source", f"masks:{city / 'masks'}",
                        "--out", city / "masks" / "a.png"], capsys)
    assert rc == 2 and "--source" in err[0] and "never writes over its inputs" in err[0], err
    rc, out, err = run(["study", "batch", "--batch", "0", "--n-batches", "1", "--n-maps", "1", "--size", "16",
                        "--crop-px", "32", "--methods", "random", "--source", f"masks:{city / 'masks'}", "--summary",
                        city / "new" / "s.parquet", "--traces", city / "masks" / "a.png"], capsys)
    assert rc == 2 and "never writes over its inputs" in err[0] and not (city / "new").exists(), err
    assert digests(city / "masks") == before
    rc, out, err = run(["report", "index", "--claims", city / "claims.json", "--profile", "ci", "--commit", "x",
                        "--out", city / "claims.stamp.json"], capsys)
    assert rc == 2 and "beside --claims" in err[0], err


def test_a_crs_without_an_exact_code_reads_back(city, capsys):
    rc, out, err = run(["import", city / "fp.json", "--height-column", "h", "--crs",
                        "+proj=utm +zone=35 +ellps=GRS80 +units=m +no_defs", "--out", city / "p.npy"], capsys)
    assert rc == 0, err
    assert json.loads((city / "p.json").read_text())["crs"] is None  # no code at 70% confidence
    rc, out, err = run(["viewshed", "--heights", city / "p.npy", "--sensor", "0,0", "--out", city / "g.npy"], capsys)
    assert rc == 0 and err == [], err


def test_huge_integers_in_the_tool_s_files_are_one_line(city, capsys):
    _edit_side(city, top_m=10**400)
    rc, out, err = run(["coverage", "--heights", city / "city.npy"], capsys)
    assert rc == 2 and len(err) == 1 and "'top_m'" in err[0], err
    (city / "city.json").write_bytes(city_template()["city.json"])
    plan = json.loads((city / "plan.json").read_text())
    plan["max_range_m"] = 10**400
    (city / "plan.json").write_text(json.dumps(plan))
    rc, out, err = run(merge_argv(city), capsys)
    assert rc == 2 and len(err) == 1 and "damaged" in err[0], err


def test_a_plan_for_other_cells_is_refused(city, capsys):
    side = json.loads((city / "city.json").read_text())
    side["cell_m"], side["transform"][0], side["transform"][4] = 1.0, 1.0, -1.0
    (city / "city.json").write_text(json.dumps(side))  # the same heights: the same digest
    rc, out, err = run(["tiles", "place", "--plan", city / "plan.json", "--tile", "0", "--heights", city / "city.npy",
                        "--max-range-m", "6", "--quiet", "--out", city / "x.json"], capsys)
    assert rc == 2 and "cells of 2 m" in err[0] and "cells of 1 m" in err[0], err


@pytest.mark.parametrize("field, value", [("ceiling_units3", ["a", "b", "c"]), ("ceiling_units3", [1.0]),
                                          ("covered_units3", [1e300, 1e300, 1e300]), ("n_candidates", -5),
                                          ("timings", {"total_s": "x"})])
def test_a_forged_tile_result_with_impossible_numbers_is_refused(city, capsys, field, value):
    t = json.loads((city / "t2.json").read_text())
    t[field] = value
    t["digest"] = tiles.result_digest(t)
    (city / "t2.json").write_text(json.dumps(t))
    rc, out, err = run(merge_argv(city), capsys)
    assert rc == 2 and len(err) == 1 and "t2.json" in err[0] and "not what repro tiles place writes" in err[0], err


def test_city_figure_checks_what_it_draws(city, capsys):
    """(Found in review, older than issue 25: --k above the result's order was an IndexError.)"""
    rc, out, err = run(["coverage", "--heights", city / "city.npy", "--sensors", city / "result.json", "--raster",
                        city / "cov.tif"], capsys)
    assert rc == 0
    base = ["report", "city-figure", "--heights", city / "city.npy", "--raster", city / "cov.tif"]
    for extra, message in ((["--sensors", city / "result.json", "--k", "5"], "holds order-3 coverage, not order 5"),
                           (["--sensors", city / "fixed.csv"], "is not valid JSON"),
                           (["--sensors", city / "plan.json"], "is not a repro place result"),
                           (["--sensors", city / "result.json", "--raster", city / "cand.npy"], "as a GeoTIFF")):
        rc, out, err = run(base + extra + ["--out", city / "f.png"], capsys)
        assert rc == 2 and len(err) == 1 and message in err[0], (extra, err)
        assert not (city / "f.png").exists()
    rc, out, err = run(base + ["--sensors", city / "result.json", "--out", city / "f.png"], capsys)
    assert rc == 0 and (city / "f.png").is_file()
