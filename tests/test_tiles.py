"""A city in tiles (repro.city.tiles): the plan partitions the map, a crop with a halo of the range sees
a core exactly as the whole map does, the merge reaches the whole map's target with the ceiling
the single-machine problem has, the entry points refuse bad input in one line, and
`snakemake city` runs end to end on a real bundle."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from repro.placement.problem import Problem, place
from repro.city.tiles import crop_map, halo_cells, merge_tiles, plan_tiles, run_tile
from repro.interfaces.cli import main as repro_main

ROOT = Path(__file__).resolve().parents[1]
KAMPPI = "24.940,60.165,24.945,60.168"  # the README's neighbourhood: 173 x 145 cells at 2 m


@pytest.mark.parametrize("shape, tile, halo", [((173, 145), 40, 13), ((50, 50), 50, 5), ((7, 300), 64, 20)])
def test_the_plan_partitions_the_map_and_grows_each_core_by_the_halo(shape, tile, halo):
    tiles = plan_tiles(shape, tile, halo)
    count = np.zeros(shape, dtype=int)
    for t in tiles:
        r0, r1, c0, c1 = t["core"]
        assert 0 < r1 - r0 <= tile and 0 < c1 - c0 <= tile
        count[r0:r1, c0:c1] += 1
        assert t["crop"] == [max(0, r0 - halo), min(shape[0], r1 + halo), max(0, c0 - halo), min(shape[1], c1 + halo)]
    assert (count == 1).all()  # every cell in exactly one core
    assert [t["index"] for t in tiles] == list(range(len(tiles)))


def test_the_halo_holds_every_sensor_within_range():
    assert halo_cells(100 / 2) == 51  # a sensor 50 cells away (exactly 100 m) sees the core's edge
    assert halo_cells(99.9 / 2) == 50
    assert halo_cells(1 / 2) == 1
    from repro.base.errors import ReproError

    for bad in (0, -1, float("inf"), float("nan")):
        with pytest.raises(ReproError, match="range"):
            halo_cells(bad)


def _random_map(seed, shape=(60, 70)):
    rng = np.random.default_rng(seed)
    h = np.where(rng.random(shape) < 0.25, rng.uniform(0.05, 0.3, shape), 0.0)
    return h


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_crop_with_the_halo_sees_its_core_as_the_whole_map_does(seed):
    """The volume over a core that a set of sensors standing in the crop covers (orders 1..3), on
    the crop in its own units against the whole map with the core as region: equal to float32 row
    sums' precision."""
    h = _random_map(seed)
    side = max(h.shape)
    range_cells = 9.0
    rng_u = range_cells / side
    tile = plan_tiles(h.shape, 25, halo_cells(range_cells))[seed]  # range 18 m at 2 m per cell
    r0, r1, c0, c1 = tile["crop"]
    R0, R1, C0, C1 = tile["core"]
    rs = np.random.default_rng(seed + 10)
    streets = np.argwhere(h[r0:r1, c0:c1] == 0) + [r0, c0]
    sensors = streets[rs.choice(len(streets), 12, replace=False)]
    core = np.zeros(h.shape, dtype=bool)
    core[R0:R1, C0:C1] = True
    full = Problem.build(h, 3, top=0.35, sensor_height=0.01, candidates=sensors, max_range=rng_u, region=core)
    hc, top_c, mount_c, range_c = crop_map(h, 0.35, 0.01, rng_u, tile["crop"])
    region = core[r0:r1, c0:c1]
    crop = Problem.build(hc, 3, top=top_c, sensor_height=mount_c, candidates=sensors - [r0, c0], max_range=range_c,
                         region=region)
    ratio3 = (max(r1 - r0, c1 - c0) / side) ** 3
    np.testing.assert_allclose(crop.ceiling * crop.free_volume * ratio3, full.ceiling * full.free_volume, rtol=1e-5)
    assert (full.ceiling > 0).all()


def test_merge_reaches_the_whole_maps_target_with_the_single_machine_ceiling():
    h = _random_map(5, (80, 90))
    side = max(h.shape)
    rng_u, top, mount = 10.0 / side, 0.35, 0.01
    tiles = plan_tiles(h.shape, 30, halo_cells(10.0))
    results = [run_tile(h, top, mount, rng_u, t, target=0.9) for t in tiles]
    merged, problem, info = merge_tiles(h, top, mount, rng_u, results, target=0.9)
    single = Problem.build(h, 3, top=top, sensor_height=mount, max_range=rng_u)
    np.testing.assert_allclose(merged.ceiling, single.ceiling, rtol=1e-5)  # the cores' ceilings add up
    assert merged.stop_reason == "target"
    assert merged.final()[-1] >= 0.9 * merged.ceiling[-1] * (1 - 1e-9)
    assert merged.n_sensors <= info["n_union"] <= sum(info["tile_sensors"])
    # every merged sensor is one a tile placed; each tile alone reached its core's target
    union = {tuple(c) for r in results for c in r["sensors"]}
    assert {tuple(c) for c in merged.sensors} <= union
    for r in results:
        if r["ceiling_units3"][-1] > 0:
            assert r["covered_units3"][-1] >= 0.9 * r["ceiling_units3"][-1] * (1 - 1e-6)
    # the coverage the merge reports is the coverage of its sensors, recomputed from scratch
    st = single.state()
    ids = {tuple(c): i for i, c in enumerate(single.candidates.tolist())}
    for c in merged.sensors:
        st.add(ids[tuple(c)])
    np.testing.assert_allclose(st.fractions(), merged.final(), rtol=1e-6)
    # the same seed, the same sensors
    again = merge_tiles(h, top, mount, rng_u, [run_tile(h, top, mount, rng_u, t, target=0.9) for t in tiles],
                        target=0.9)[0]
    assert again.sensors == merged.sensors
    # and within reach of single-machine lazy greedy on this small map (no claim at this scale: the
    # measured comparison is benchmarks/bench_tiles.py's)
    ref = place(single, "lazy", target=0.9 * float(single.ceiling[-1]), max_sensors=1000, seed=0)
    assert merged.n_sensors <= 1.5 * ref.n_sensors


def test_fixed_sensors_and_a_candidate_mask_hold_in_both_rounds():
    h = _random_map(7, (60, 60))
    side = max(h.shape)
    rng_u, top, mount = 8.0 / side, 0.35, 0.01
    mask = (h == 0) & (np.add.outer(np.arange(60), np.arange(60)) % 3 == 0)  # poles on every third diagonal
    fixed = np.argwhere(mask)[[5, 200, 400]]
    tiles = plan_tiles(h.shape, 20, halo_cells(8.0))
    results = [run_tile(h, top, mount, rng_u, t, target=0.9, where="mask", mask=mask, fixed=fixed) for t in tiles]
    merged, problem, _ = merge_tiles(h, top, mount, rng_u, results, target=0.9, where="mask", fixed=fixed)
    assert merged.fixed_sensors == fixed.tolist()
    assert all(mask[r, c] for r, c in merged.sensors)
    assert not {tuple(c) for c in merged.sensors} & {tuple(c) for c in fixed.tolist()}
    assert merged.stop_reason == "target"


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    d = tmp_path_factory.mktemp("kamppi")
    r = subprocess.run(["repro", "import", "bundled:helsinki", "--bbox", KAMPPI, "--cell-m", "2", "--out",
                        str(d / "kamppi.npy")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return d / "kamppi.npy"


def _run(argv, capsys):
    code = repro_main(["tiles", *argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_the_entry_points_place_and_merge_a_real_bundle(bundle, tmp_path, capsys):
    plan = tmp_path / "plan.json"
    code, out, _ = _run(["plan", "--heights", str(bundle), "--tile-m", "200", "--max-range-m", "40", "--out", str(plan)],
                        capsys)
    assert code == 0 and "planned 4 tiles" in out
    opts = ["--heights", str(bundle), "--max-range-m", "40", "--quiet"]
    tiles = []
    for i in range(4):
        tiles.append(str(tmp_path / f"t{i}.json"))
        assert _run(["place", "--plan", str(plan), "--tile", str(i), *opts, "--out", tiles[-1]], capsys)[0] == 0
    res, gj = tmp_path / "r.json", tmp_path / "s.geojson"
    code, out, err = _run(["merge", "--plan", str(plan), "--tiles", *tiles, *opts, "--geojson", str(gj), "--out",
                           str(res)], capsys)
    assert code == 0, err
    r = json.loads(res.read_text())
    assert r["stop_reason"] == "target" and r["coverage_of_ceiling"][-1][-1] >= 0.9
    assert r["tiles"]["n_tiles"] == 4 and r["metric"]["crs"] == "EPSG:32635"
    import geopandas as gpd

    g = gpd.read_file(gj)
    assert len(g) == r["n_sensors"] and g.crs.to_epsg() == 4326
    # repro coverage recomputes the merged sensors' coverage, and the whole map's ceiling, alike
    cov = subprocess.run(["repro", "coverage", "--heights", str(bundle), "--sensors", str(res)], capture_output=True,
                         text=True, timeout=300)
    c = json.loads(cov.stdout)
    np.testing.assert_allclose(c["coverage"], r["coverage"][-1], rtol=1e-6)
    np.testing.assert_allclose(c["ceiling"], r["ceiling"], rtol=1e-5)
    # bad input: one line, exit 2, nothing written
    bad = tmp_path / "bad.json"
    cases = [
        (["place", "--plan", str(plan), "--tile", "9", *opts, "--out", str(bad)], "not in the plan"),
        (["merge", "--plan", str(plan), "--tiles", *tiles[:3], *opts, "--out", str(bad)], "missing"),
        (["merge", "--plan", str(plan), "--tiles", *tiles, "--heights", str(bundle), "--max-range-m", "40", "--k", "2",
          "--out", str(bad)], "other options (k"),
        (["place", "--plan", str(plan), "--tile", "0", "--heights", str(bundle), "--max-range-m", "60", "--out",
          str(bad)], "plan it again"),
        (["place", "--plan", str(bundle.with_suffix(".json")), "--tile", "0", *opts, "--out", str(bad)], "not a tile plan"),
        (["place", "--plan", str(plan), "--tile", "0", *opts, "--tile-target", "0.5", "--out", str(bad)], "below --target"),
    ]
    for argv, msg in cases:
        code, _, err = _run(argv, capsys)
        assert code == 2 and msg in err and len(err.strip().splitlines()) == 1, (argv, err)
        assert not bad.exists()
    plain = tmp_path / "plain.npy"
    np.save(plain, np.zeros((20, 20), dtype=np.float32))
    code, _, err = _run(["plan", "--heights", str(plain), "--max-range-m", "40", "--out", str(bad)], capsys)
    assert code == 2 and "sidecar" in err and not bad.exists()


@pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake not installed")
def test_snakemake_city_runs_the_tiles_end_to_end(bundle, tmp_path):
    cfg = f"city_tiles={{heights: {bundle}, tile_m: 200, max_range_m: 40, max_memory_gib: 1, merge_memory_gib: 1}}"
    r = subprocess.run(["snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path), "--configfile",
                        str(ROOT / "params" / "ci.yaml"), "-j2", "city", "--config", cfg],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    out = tmp_path / "results" / "ci" / "city_tiles" / "kamppi"
    res = json.loads((out / "result.json").read_text())
    assert res["tiles"]["n_tiles"] == 4 and len(list((out / "tiles").glob("*.json"))) == 4
    assert res["stop_reason"] == "target"
    cov = json.loads((out / "coverage.json").read_text())
    np.testing.assert_allclose(cov["coverage"], res["coverage"][-1], rtol=1e-6)
    import rasterio

    with rasterio.open(out / "coverage.tif") as ds:
        assert ds.count == 4 and ds.crs.to_epsg() == 32635
    assert (out / "sensors.gpkg").exists() and (out / "sensors.geojson").exists()
