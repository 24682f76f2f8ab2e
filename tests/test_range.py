"""Sensors with a range (issue [9], item 1): a sensor sees a column only within a horizontal
distance of it, exactly as ``gdal_viewshed -md`` does; the windowed sweep is the full sweep cut to
the range; every placement method keeps its meaning; a range at least the map's diagonal is no range."""

import json
import shutil
import subprocess

import numpy as np
import pytest

from conftest import blocky_map
from repro.engine import objective as cv
from repro.interfaces.cli import main
from repro.placement.problem import Problem, place
from repro.engine.viewsheds import candidate_cells, range_cells, total_viewshed, viewshed

GDAL = shutil.which("gdal_viewshed")


def masked(g, sensor, rc):
    """The unranged g with every cell farther than ``rc`` cells from the sensor set to +inf."""
    rr, cc = np.ogrid[: g.shape[0], : g.shape[1]]
    out = g.copy()
    out[(rr - sensor[0]) ** 2 + (cc - sensor[1]) ** 2 > rc * rc] = np.inf
    return out


@pytest.mark.parametrize("seed", range(4))
def test_windowed_sweep_is_the_full_sweep_cut_to_the_range(seed):
    rng = np.random.default_rng(seed)
    shape = [(40, 40), (33, 57), (64, 21), (50, 50)][seed]
    h = blocky_map(max(shape), seed)[: shape[0], : shape[1]]
    dx = 1.0 / max(shape)
    for sensor in candidate_cells(h)[rng.choice(len(candidate_cells(h)), 4, replace=False)]:
        for rc in (1.0, 2.5, 5.0, 7.3, 15.0, 2 * np.hypot(3, 4)):
            full = viewshed(h, sensor, 0.05)
            got = viewshed(h, sensor, 0.05, max_range=rc * dx)
            np.testing.assert_array_equal(got, masked(full, sensor, rc))  # bit for bit, inf out of range


def test_range_at_least_the_diagonal_is_no_range():
    h = blocky_map(48, 2)
    diag = np.hypot(47, 47) / 48
    assert range_cells(diag, h.shape) == -1.0 and range_cells(10.0, h.shape) == -1.0
    assert range_cells(diag * 0.99, h.shape) > 0
    base = Problem.build(h, 3)
    far = Problem.build(h, 3, max_range=diag)
    assert far.max_range is None and far.parameters() == base.parameters()
    for method in ("lazy", "parallel", "stochastic", "random"):
        a = place(base, method, target=0.95, seed=3)
        b = place(far, method, target=0.95, seed=3)
        assert a.sensors == b.sensors and a.coverage == b.coverage and a.gains == b.gains


@pytest.mark.parametrize("tab", [True, False])
def test_ranged_methods_keep_their_meaning(tab):
    """Lazy places the sensors brute-force greedy places; the table and the streamed path agree;
    every coverage is that of the ranged viewsheds, recomputed here from unranged ones."""
    h = blocky_map(40, 5)
    rng_units = 6.0 / 40
    p = Problem.build(h, 3, table=tab, max_range=rng_units)
    q = Problem.build(h, 3, table=not tab, max_range=rng_units)
    g = place(p, "greedy", eps=0.0, target=0.9, seed=0)
    lz = place(p, "lazy", eps=0.0, target=0.9, seed=0)
    assert lz.sensors == g.sensors and lz.coverage == g.coverage
    assert place(q, "lazy", eps=0.0, target=0.9, seed=0).sensors == lz.sensors
    for method in ("stochastic", "parallel", "random"):
        assert place(p, method, target=0.9, seed=1).sensors == place(q, method, target=0.9, seed=1).sensors
    # the ranged problem needs more sensors than the unranged one
    assert lz.n_sensors > place(Problem.build(h, 3), "lazy", eps=0.0, target=0.9, seed=0).n_sensors
    gs = np.array([masked(viewshed(h, s), s, 6.0) for s in lz.sensors])
    psi = cv.psi_of(gs, 3)
    np.testing.assert_allclose(cv.coverage_fractions(psi, h), lz.coverage[-1], rtol=1e-6)
    # the ceiling: all candidates at once, ranged
    cand = candidate_cells(h)
    ceil = cv.order_volumes(cv.psi_of(np.array([masked(viewshed(h, s), s, 6.0) for s in cand]), 3), 1.0)
    np.testing.assert_allclose(ceil / cv.free_volume(h), p.ceiling, rtol=1e-6)
    assert p.parameters()["max_range"] == rng_units


def test_streamed_gains_with_a_range_equal_the_table():
    h = blocky_map(36, 7)
    cand = candidate_cells(h)
    tab = total_viewshed(h, cand, 0.0, max_range=5.0 / 36)
    psi = cv.psi_of(tab[[3, 40, 90]], 3)
    a = cv.gains_from_table(tab, psi, candidates=cand, max_range=5.0 / 36)
    b = cv.gains_streamed(h, cand, psi, max_range=5.0 / 36)
    np.testing.assert_array_equal(a, b)  # each summed over its window: the same bits
    # summed over whole rows (the terms out of range are 0) the float32 rounding differs, within the slack
    np.testing.assert_allclose(cv.gains_from_table(tab, psi), a, rtol=1e-6)


def _gdal(tmp_path, h_m, tr, sensor, oz, md):
    import rasterio
    from rasterio.transform import Affine

    m, n = h_m.shape
    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", width=n, height=m, count=1, dtype="float64",
                       crs="EPSG:32635", transform=Affine(*tr)) as d:
        d.write(h_m, 1)
    x, y = (float(v) for v in Affine(*tr) * (sensor[1] + 0.5, sensor[0] + 0.5))
    subprocess.run([GDAL, "-q", "-om", "DEM", "-cc", "0", "-oz", repr(oz), "-md", repr(md), "-ox", repr(x), "-oy",
                    repr(y), "-ov", "-7", str(tmp_path / "dem.tif"), str(tmp_path / "vs.tif")], check=True,
                   capture_output=True)
    with rasterio.open(tmp_path / "vs.tif") as s:  # GDAL crops its output to the range's window
        out, t2 = s.read(1), s.transform
    r0, c0 = int(round((tr[5] - t2.f) / tr[0])), int(round((t2.c - tr[2]) / tr[0]))
    full = np.full((m, n), -7.0)
    full[r0:r0 + out.shape[0], c0:c0 + out.shape[1]] = out
    return np.where(full == -7.0, np.inf, np.maximum(full, h_m))


@pytest.mark.parametrize("seed", range(6))
def test_range_equals_gdal_viewshed_md(tmp_path, seed, needs_gdal):
    """Random maps, sensors, mounts and ranges (exact cell distances among them): the cells in
    range and the heights there are GDAL's."""
    pytest.importorskip("rasterio")
    rng = np.random.default_rng(seed)
    m, n = (int(v) for v in rng.integers(20, 70, 2))
    h = (rng.uniform(0, 6, (m, n)) * (rng.uniform(size=(m, n)) < 0.3)).astype(np.float32).astype(np.float64)
    cell = 2.0
    tr = [cell, 0.0, 385000.0, 0.0, -cell, 6672000.0]
    street = np.argwhere(h == 0)
    mpu = cell * max(m, n)
    for _ in range(3):
        sensor = street[rng.integers(len(street))]
        md = float(rng.choice([3.0, 10.0, 14.6, 20.0, 2 * np.hypot(3, 4), 2 * np.hypot(5, 12), 30.0]))
        oz = float(rng.choice([0.0, 1.5, 4.0]))
        theirs = _gdal(tmp_path, h, tr, sensor, oz, md)
        ours = viewshed(h / mpu, sensor, oz / mpu, max_range=md / mpu) * mpu
        np.testing.assert_array_equal(np.isinf(ours), np.isinf(theirs))
        fin = np.isfinite(ours)
        np.testing.assert_allclose(ours[fin], theirs[fin], rtol=0, atol=1e-9)


def test_cli_range_in_metres_and_cells(tmp_path, capsys, needs_gdal):
    """On a real neighbourhood: --max-range-m and --max-range (cells) are the same range; the
    viewshed raster with a range is GDAL's -md on the exported heights GeoTIFF; coverage of the
    placed sensors with the same range reproduces the placement's."""
    pytest.importorskip("rasterio")
    import rasterio

    from repro.geodata import metric

    d = tmp_path
    assert main(["import", "bundled:helsinki", "--bbox", "24.940,60.165,24.945,60.168", "--cell-m", "2",
                 "--geotiff", str(d / "h.tif"), "--out", str(d / "nb.npy")]) == 0
    assert main(["place", "--heights", str(d / "nb.npy"), "--max-range-m", "50", "--target", "0.8", "--quiet",
                 "--out", str(d / "m.json")]) == 0
    assert main(["place", "--heights", str(d / "nb.npy"), "--max-range", "25", "--target", "0.8", "--quiet",
                 "--out", str(d / "c.json")]) == 0
    a, b = json.loads((d / "m.json").read_text()), json.loads((d / "c.json").read_text())
    assert a["sensors"] == b["sensors"] and a["coverage"] == b["coverage"]
    capsys.readouterr()
    assert main(["coverage", "--heights", str(d / "nb.npy"), "--sensors", str(d / "m.json")]) == 0
    cov = json.loads(capsys.readouterr().out)
    assert cov["max_range"] == a["parameters"]["max_range"]
    np.testing.assert_allclose(cov["coverage"], a["coverage"][-1], rtol=1e-9)
    meta = metric.load_meta(d / "nb.npy")
    r, c = a["sensors"][0]
    assert main(["viewshed", "--heights", str(d / "nb.npy"), "--sensor", f"{r},{c}", "--max-range-m", "40",
                 "--raster", str(d / "g.tif"), "--out", str(d / "g.npy")]) == 0
    with rasterio.open(d / "h.tif") as s:
        hm = s.read(1).astype(np.float64)
    theirs = _gdal(d, hm, meta.transform, (r, c), 4.0, 40.0)
    with rasterio.open(d / "g.tif") as s:
        ours = s.read(1).astype(np.float64)
    np.testing.assert_array_equal(np.isnan(ours), np.isinf(theirs))
    fin = ~np.isnan(ours)
    np.testing.assert_allclose(ours[fin], theirs[fin], atol=2e-3)


@pytest.mark.parametrize("argv, words", [
    (["--max-range", "0"], "--max-range"),
    (["--max-range", "-3"], "--max-range"),
    (["--max-range", "nan"], "--max-range"),
    (["--max-range-m", "inf"], "--max-range-m"),
    (["--max-range", "3", "--max-range-m", "3"], "give the range once"),
    (["--plain", "--max-range-m", "5"], "needs a map in metres"),
])
def test_bad_ranges(tmp_path, capsys, argv, words):
    h = blocky_map(16, 1)
    np.save(tmp_path / "plain.npy", h)
    argv = [a for a in argv if a != "--plain"]
    for cmd in (["place", "--out", str(tmp_path / "r.json")], ["coverage"],
                ["viewshed", "--sensor", "0,0", "--out", str(tmp_path / "g.npy")]):
        try:
            code = main([cmd[0], "--heights", str(tmp_path / "plain.npy"), *cmd[1:], *argv])
        except SystemExit as exc:
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2 and words in err.strip().splitlines()[-1], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.npy"]


@pytest.mark.parametrize("ranged", [True, False])
@pytest.mark.parametrize("extra_gib", [-1.0, 1e-4, 1.0])
def test_window_cache_and_tiles_change_no_bit(extra_gib, ranged):
    """Streamed: a table of windows (none, a few candidates', every one;
    with a range or with the whole map as the window), window-local tile bits and per-tile-column
    row stamps give the bits of the table path and of brute force."""
    h = blocky_map(48, 11)
    mr = 7.0 / 48 if ranged else None
    tab = Problem.build(h, 3, table=True, max_range=mr)
    rows_gib = cv.streamed_nbytes(h.shape, len(tab.candidates), 3, mr) / 2**30
    cache_gib = max(0.0, rows_gib + extra_gib)
    st = Problem.build(h, 3, table=False, max_range=mr, max_table_gib=cache_gib)
    # the budget less what every candidate keeps anyway
    assert st.window_cache_gib == pytest.approx(max(0.0, cache_gib - rows_gib), abs=1e-12)
    assert tab.window_cache_gib == 0.0
    cells = 15 * 15 if ranged else 48 * 48
    state = st.state()
    if extra_gib > 0:
        assert state._wcache is not None and len(state._wcache) == min(len(st.candidates), int(
            st.window_cache_gib * 2**30 // (cells * 4)))
    else:
        assert state._wcache is None
    for method in ("lazy", "greedy", "parallel"):
        a = place(tab, method, target=0.9, seed=2)
        b = place(st, method, target=0.9, seed=2)
        assert a.sensors == b.sensors and a.coverage == b.coverage and a.gains == b.gains
        assert a.n_evaluations == b.n_evaluations
    # the gains after some sensors, cache on and off, and from the table: the same bits
    s1 = st.state()
    for x in (5, 100, 300):
        s1.add(x)
    idx = np.arange(len(st.candidates))
    first = s1.evaluate(idx)
    s1.add(200)
    again = s1.evaluate(idx)  # re-evaluated from cached windows where there are slots
    s2 = tab.state()
    for x in (5, 100, 300, 200):
        s2.add(x)
    np.testing.assert_array_equal(again, s2.evaluate(idx, full=True))
    w = cv.default_weights(3)
    assert np.all(again @ w <= first @ w + 1e-15)  # submodular: no G_k grew
    # the ranged volumes (per-row sums) agree with numpy's over the map
    np.testing.assert_allclose(s1.volumes(), cv.order_volumes(s1.psi, 1.0), rtol=1e-13, atol=0)
    if extra_gib == 1e-4:  # a few slots, all taken, by as many candidates
        assert (s1._owner >= 0).all() and (s1._wslot >= 0).sum() == len(s1._wcache)


def test_ranged_tiles_fit_one_word():
    from repro.engine.objective import tile_size

    for n, rc in ((40, 1.0), (128, 7.5), (512, 50.0), (2048, 50.0), (100, 200.0)):
        t = tile_size((n, n), rc)
        w = int(np.floor(rc * (1 + 1e-9)))
        ws = min(n, 2 * w + 1)
        for start in range(0, n - ws + 1, max(1, (n - ws) // 17 or 1)):
            assert (start + ws - 1) // t - start // t + 1 <= 8
