"""Directional sensors (DESIGN.md, "Directional sensors"): a horizontal field of view F about an
azimuth A (degrees clockwise from north; row 0 is north, columns grow east). A column is seen
when the azimuth of its centre from the sensor's cell centre lies within A +- F/2 (boundary rays
inside, slack 1e-9 deg; the sensor's own cell always), it is in range and the sweep sees it.
F = 360 is the paper's model bit for bit.

Checked here: GDAL's viewshed cut to the sector; GDAL's own angle mask (GDAL >= 3.11, skipped
without it); the sector rule against a plain loop; tables, streams, GainState paths and every
placement method agreeing bit for bit; an independent evaluator of the results; errors; fixed
sensors with azimuths."""

import math
import shutil
import subprocess

import numpy as np
import pytest

from conftest import blocky_map
from repro.base.errors import ReproError
from repro.engine import objective as cv
from repro.engine.viewsheds import (
    NO_SECTORS,
    azimuth_list,
    candidate_cells,
    check_azimuth,
    check_fov,
    cut_sector,
    in_sector,
    iter_viewsheds,
    range_cells,
    sector_masks,
    sectors_for,
    total_viewshed,
    viewshed,
)
from repro.placement.problem import METHODS, Problem, place

GDAL = shutil.which("gdal_viewshed")
GDAL_CLI = shutil.which("gdal")  # GDAL >= 3.11: ``gdal raster viewshed``

#: (azimuth, field of view) pairs: axis and diagonal boundary rays, wrapped and unnormalised azimuths
SECTORS = [
    (45.0, 90.0),  # [0, 90]: the north and east axes are the edges
    (90.0, 90.0),  # [45, 135]: the NE and SE diagonals are the edges
    (0.0, 1.0),  # a sliver about the north axis
    (359.5, 1.0),  # [359, 360]: the north axis is exactly on an edge
    (0.0, 359.0),  # all but a sliver about the south axis
    (180.0, 180.0),  # [90, 270]: the east and west axes are edges
    (-45.0, 90.0),  # = 315: [270, 360], west and north axes are edges
    (405.0, 60.0),  # = 45
    (30.0, 120.0),  # [330, 90]: wraps through north, the east axis is an edge
    (200.0, 270.0),  # [65, 335]
    (10.0, 45.0),
    (135.0, 270.0),  # [0, 270]: the north and west axes are edges
    (0.0, 360.0),  # all around
]


def offsets(shape, sensor):
    rr, cc = np.ogrid[: shape[0], : shape[1]]
    return rr - sensor[0], cc - sensor[1]


def plain_in_sector(drow, dcol, azimuth, fov):
    """The rule, one cell at a time with math.atan2: theta clockwise from north (-drow is north,
    dcol is east), the angular distance to the azimuth on the circle, <= F/2 + 1e-9 inside."""
    out = np.zeros((len(drow), len(dcol)), dtype=bool)
    for i, dr in enumerate(drow):
        for j, dc in enumerate(dcol):
            if fov >= 360 or (dr == 0 and dc == 0):
                out[i, j] = True
                continue
            theta = math.degrees(math.atan2(dc, -dr))
            diff = math.fmod(theta - azimuth, 360.0)
            if diff < 0:
                diff += 360.0
            d = min(diff, 360.0 - diff)
            out[i, j] = d <= fov / 2 + 1e-9
    return out


def edge_distance(dr, dc, azimuth, fov):
    """Angular distance (degrees) of each cell centre from the nearer edge ray of the sector."""
    theta = np.degrees(np.arctan2(dc, -dr)) % 360.0
    d = np.abs((theta - azimuth + 180.0) % 360.0 - 180.0)
    return np.abs(d - fov / 2.0)


def gdal_dem(tmp_path, h_m, tr, sensor, oz, md):
    """``gdal_viewshed -om DEM -cc 0`` (with ``-md`` when given): g in metres, +inf out of range
    (GDAL crops its output to the range's window; that is put back in place)."""
    import rasterio
    from rasterio.transform import Affine

    m, n = h_m.shape
    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", width=n, height=m, count=1, dtype="float64",
                       crs="EPSG:32635", transform=Affine(*tr)) as d:
        d.write(h_m, 1)
    x, y = (float(v) for v in Affine(*tr) @ (sensor[1] + 0.5, sensor[0] + 0.5))
    cmd = [GDAL, "-q", "-om", "DEM", "-cc", "0", "-oz", repr(float(oz)), "-ox", repr(x), "-oy", repr(y), "-ov", "-7"]
    if md is not None:
        cmd += ["-md", repr(float(md))]
    subprocess.run(cmd + [str(tmp_path / "dem.tif"), str(tmp_path / "vs.tif")], check=True, capture_output=True)
    return _read_placed(tmp_path / "vs.tif", tr, (m, n), h_m)


def _read_placed(path, tr, shape, h_m):
    import rasterio

    with rasterio.open(path) as s:
        out, t2 = s.read(1), s.transform
    r0, c0 = int(round((tr[5] - t2.f) / tr[0])), int(round((t2.c - tr[2]) / tr[0]))
    full = np.full(shape, -7.0)
    full[r0:r0 + out.shape[0], c0:c0 + out.shape[1]] = out
    return np.where(full == -7.0, np.inf, np.maximum(full, h_m))


def random_map(rng, m, n, frac=0.3, top=6.0):
    return (rng.uniform(0, top, (m, n)) * (rng.uniform(size=(m, n)) < frac)).astype(np.float32).astype(np.float64)


# --------------------------------------------------------------------------------------------
# 1. GDAL's viewshed cut to the sector
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_directional_viewshed_equals_gdal_cut_to_the_sector(tmp_path, seed, needs_gdal):
    """Random maps, sensors, mounts, ranges (exact cell distances among them) and sectors: the
    directional g is GDAL's g with +inf where in_sector excludes a cell; boundary rays inside."""
    pytest.importorskip("rasterio")
    rng = np.random.default_rng(100 + seed)
    m, n = (int(v) for v in rng.integers(20, 45, 2))
    h = random_map(rng, m, n)
    cell = 2.0
    tr = [cell, 0.0, 385000.0, 0.0, -cell, 6672000.0]
    mpu = cell * max(m, n)
    street = np.argwhere(h == 0)
    # keep sensors off the map's rim so every sector has cells (and boundary rays) in it
    inner = street[(street[:, 0] > 3) & (street[:, 0] < m - 4) & (street[:, 1] > 3) & (street[:, 1] < n - 4)]
    n_boundary = 0
    for t in range(3):
        sensor = inner[rng.integers(len(inner))]
        oz = float(rng.choice([0.0, 1.5, 4.0]))
        md = [None, 10.0, 2 * np.hypot(3, 4), 14.6, 30.0][(seed + t) % 5]
        theirs = gdal_dem(tmp_path, h, tr, sensor, oz, md)
        dr, dc = offsets(h.shape, sensor)
        extra = [(float(rng.uniform(-720, 720)), float(rng.choice([1, 45, 60, 90, 120, 180, 270, 359, 360])))
                 for _ in range(3)]
        for az, fov in SECTORS + extra:
            ours = viewshed(h / mpu, sensor, oz / mpu, max_range=None if md is None else md / mpu,
                            azimuth_deg=az, fov_deg=fov) * mpu
            inside = in_sector(dr, dc, az, fov)
            expect = np.where(inside, theirs, np.inf)
            np.testing.assert_array_equal(np.isinf(ours), np.isinf(expect), err_msg=f"{sensor} {az} {fov} {md}")
            fin = np.isfinite(ours)
            np.testing.assert_allclose(ours[fin], expect[fin], rtol=0, atol=1e-9)
            # boundary rays: every in-range cell whose centre lies on an edge ray is seen
            on_edge = (edge_distance(dr, dc, az, fov) < 1e-7) & np.isfinite(theirs) & (fov < 360)
            on_edge[sensor[0], sensor[1]] = False
            assert np.all(np.isfinite(ours[on_edge])), (az, fov)
            n_boundary += int(on_edge.sum())
            # the sensor's own cell, always
            assert ours[sensor[0], sensor[1]] == pytest.approx(h[sensor[0], sensor[1]], abs=1e-12)
    assert n_boundary > 50  # the boundary cases did occur


def test_boundary_rays_axes_and_diagonals():
    """A = 45, F = 90: the north and east axes are in, the cells beside them outside the sector
    are not; A = 90, F = 90: both eastern diagonals in; A = 359.5, F = 1: the north axis in."""
    h = np.zeros((21, 21))
    r0, c0 = 10, 10
    g = viewshed(h, (r0, c0), azimuth_deg=45, fov_deg=90)
    assert np.all(np.isfinite(g[: r0 + 1, c0])) and np.all(np.isfinite(g[r0, c0:]))  # edges
    assert np.all(np.isinf(g[:r0, c0 - 1])) and np.all(np.isinf(g[r0 + 1, c0:]))  # just outside
    assert np.all(np.isinf(g[r0 + 1:, :])) and np.all(np.isinf(g[:, :c0]))
    assert np.all(np.isfinite(g[: r0 + 1, c0:]))  # the whole NE quadrant
    g = viewshed(h, (r0, c0), azimuth_deg=90, fov_deg=90)
    d = np.arange(1, 11)
    assert np.all(np.isfinite(g[r0 - d, c0 + d])) and np.all(np.isfinite(g[r0 + d, c0 + d]))
    assert np.all(np.isinf(g[r0 - d[1:], c0 + d[1:] - 1])) and np.all(np.isinf(g[r0 + d[1:], c0 + d[1:] - 1]))
    assert np.all(np.isinf(g[:r0, c0])) and np.all(np.isinf(g[r0 + 1:, c0]))
    g = viewshed(h, (r0, c0), azimuth_deg=359.5, fov_deg=1)
    seen = np.isfinite(g)
    expect = np.zeros_like(seen)
    expect[: r0 + 1, c0] = True  # the north axis (on the sector's east edge) and the sensor
    np.testing.assert_array_equal(seen, expect)
    g = viewshed(h, (r0, c0), azimuth_deg=0, fov_deg=359)
    assert np.all(np.isinf(g[r0 + 1:, c0])) and np.isfinite(g).sum() == 21 * 21 - 10  # only the south axis out
    # unnormalised azimuths are their remainders, bit for bit
    hh = blocky_map(24, 2)
    s = tuple(candidate_cells(hh)[50])
    for a, b in ((405.0, 45.0), (-45.0, 315.0), (-720.0, 0.0), (360.0, 0.0), (719.5, 359.5)):
        np.testing.assert_array_equal(viewshed(hh, s, 0.02, azimuth_deg=a, fov_deg=60),
                                      viewshed(hh, s, 0.02, azimuth_deg=b, fov_deg=60))
        assert check_azimuth(a) == b


# --------------------------------------------------------------------------------------------
# 2. GDAL's own angle mask (GDAL >= 3.11)
# --------------------------------------------------------------------------------------------


def _gdal_has_angles():
    if GDAL_CLI is None:
        return False
    try:
        out = subprocess.run([GDAL_CLI, "raster", "viewshed", "--help"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return False
    text = out.stdout + out.stderr
    return "--start-angle" in text and "--end-angle" in text


@pytest.mark.skipif(not _gdal_has_angles(), reason="needs GDAL >= 3.11 with `gdal raster viewshed --start-angle`")
@pytest.mark.parametrize("seed", range(3))
def test_sector_equals_gdal_start_and_end_angles(tmp_path, seed):
    """GDAL's own sector against ours, off the boundary.

    ASSUMED GDAL CONVENTION (gdal raster viewshed docs: "Mask all cells outside of the arc
    ('start-angle', 'end-angle'). Clockwise degrees from north. Also used to clamp the extent of
    the output raster."): angles in degrees clockwise from north (grid north: up, decreasing
    row), the arc running clockwise from --start-angle to --end-angle, a cell in it by the
    direction of its centre from the observer; masked cells get --out-of-range-value (the
    output may be cropped to the arc's box, which is put back in place here). Our sector about
    A with field F is then start = (A - F/2) mod 360, end = (A + F/2) mod 360. Cells within
    0.5 deg of an edge ray (where the two rules may round differently, and where GDAL may test
    corners or use a strict inequality) and the observer's cell are not compared."""
    pytest.importorskip("rasterio")
    rng = np.random.default_rng(300 + seed)
    m, n = (int(v) for v in rng.integers(25, 45, 2))
    h = random_map(rng, m, n)
    cell = 2.0
    tr = [cell, 0.0, 385000.0, 0.0, -cell, 6672000.0]
    mpu = cell * max(m, n)
    street = np.argwhere(h == 0)
    import rasterio
    from rasterio.transform import Affine

    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", width=n, height=m, count=1, dtype="float64",
                       crs="EPSG:32635", transform=Affine(*tr)) as d:
        d.write(h, 1)
    compared = 0
    for _ in range(3):
        sensor = street[rng.integers(len(street))]
        oz = float(rng.choice([0.0, 1.5]))
        x, y = (float(v) for v in Affine(*tr) @ (sensor[1] + 0.5, sensor[0] + 0.5))
        dr, dc = offsets(h.shape, sensor)
        for az, fov in [(45.0, 90.0), (90.0, 60.0), (200.0, 120.0), (330.0, 90.0), (10.0, 270.0),
                        (float(rng.uniform(0, 360)), float(rng.uniform(20, 300)))]:
            start, end = (az - fov / 2) % 360.0, (az + fov / 2) % 360.0
            out = tmp_path / "vs.tif"
            if out.exists():
                out.unlink()
            subprocess.run([GDAL_CLI, "raster", "viewshed", "--mode", "DEM", "--curvature-coefficient", "0",
                            f"--pos={x!r},{y!r},{oz!r}", f"--start-angle={start!r}", f"--end-angle={end!r}",
                            "--out-of-range-value=-7", "--of", "GTiff", str(tmp_path / "dem.tif"), str(out)],
                           check=True, capture_output=True)
            theirs = _read_placed(out, tr, h.shape, h)
            ours = viewshed(h / mpu, sensor, oz / mpu, azimuth_deg=az, fov_deg=fov) * mpu
            away = edge_distance(dr, dc, az, fov) > 0.5
            away[sensor[0], sensor[1]] = False
            np.testing.assert_array_equal(np.isfinite(ours[away]), np.isfinite(theirs[away]), err_msg=f"{az} {fov}")
            compared += int(away.sum())
    assert compared > 1000


# --------------------------------------------------------------------------------------------
# 3. The rule by brute force; tables and streams
# --------------------------------------------------------------------------------------------


def test_in_sector_equals_a_plain_loop():
    rng = np.random.default_rng(7)
    drow, dcol = np.arange(-9, 10), np.arange(-13, 14)
    cases = [(a, f) for a, f in SECTORS] + [(float(rng.uniform(-400, 800)), float(rng.uniform(0.5, 360)))
                                             for _ in range(40)]
    cases += [(float(rng.integers(-8, 9) * 45), float(rng.integers(1, 8) * 45)) for _ in range(20)]  # on the grid's rays
    for a, f in cases:
        got = in_sector(drow[:, None], dcol[None, :], a, f)
        assert got.dtype == bool and got.shape == (19, 27)
        np.testing.assert_array_equal(got, plain_in_sector(drow, dcol, a, f), err_msg=f"{a} {f}")
    # scalars and broadcasting
    assert in_sector(0, 0, 123.0, 1.0) and in_sector(-5, 0, 0.0, 1.0) and not in_sector(5, 0, 0.0, 1.0)
    assert in_sector(0, 3, 0.0, 180.0) and in_sector(0, -3, 0.0, 180.0)  # the east and west edges
    assert not in_sector(1, 3, 0.0, 180.0)


def test_sector_masks_and_sectors_for():
    shape = (17, 23)
    for rc, (W, V) in ((-1.0, (16, 22)), (5.0, (5, 5)), (2.5, (2, 2)), (19.0, (16, 19))):
        az = [0.0, 45.0, 359.5, 200.0]
        for fov in (1.0, 90.0, 270.0, 360.0):
            masks = sector_masks(az, fov, shape, rc)
            assert masks.dtype == np.uint8 and masks.shape == (4, 2 * W + 1, 2 * V + 1)
            for j, a in enumerate(az):
                expect = plain_in_sector(np.arange(-W, W + 1), np.arange(-V, V + 1), a, fov)
                np.testing.assert_array_equal(masks[j].astype(bool), expect)
    # sectors_for: one mask per distinct normalised azimuth, -1 for NaN (all around)
    sec, masks = sectors_for([90.0, np.nan, -270.0, 0.0, 360.0, 450.0], 60.0, shape)
    np.testing.assert_array_equal(sec, [1, -1, 1, 0, 0, 1])
    np.testing.assert_array_equal(masks, sector_masks([0.0, 90.0], 60.0, shape))
    for args in (([10.0, 20.0], 360.0), (None, 90.0), ([np.nan, np.nan], 90.0)):
        s, mk = sectors_for(*args, shape)
        assert s.shape == (0,) and mk.shape == (1, 1, 1) and s is NO_SECTORS[0]
    np.testing.assert_array_equal(azimuth_list(4), [0.0, 90.0, 180.0, 270.0])
    np.testing.assert_array_equal(azimuth_list(3), [0.0, 120.0, 240.0])
    for bad in (0, 361, 2.5, True, "4", None):
        with pytest.raises(ReproError, match="number of azimuths"):
            azimuth_list(bad)
    for bad in (0, -1, 361, float("nan"), float("inf"), "x", None):
        with pytest.raises(ReproError, match="field of view"):
            check_fov(bad)
    assert check_fov(360) == 360.0 and check_fov("90") == 90.0
    for bad in (float("nan"), float("inf"), "north", None):
        with pytest.raises(ReproError, match="azimuth"):
            check_azimuth(bad)


def _directional_candidates(h, rng, n_cells=25, n_az=4, fov=90.0):
    """Cells, each with ``n_az`` azimuths consecutively (they share a sweep), then a few
    repeats out of order, all-round ones (NaN) and the same cell on another mount."""
    cells = candidate_cells(h)
    pick = cells[rng.choice(len(cells), n_cells, replace=False)]
    az_set = azimuth_list(n_az)
    cand = np.repeat(pick, n_az, axis=0)
    az = np.tile(az_set, n_cells)
    sh = np.repeat(rng.choice([0.0, 0.03], n_cells), n_az)
    extra = pick[rng.choice(n_cells, 8)]
    cand = np.concatenate([cand, extra, pick[:3], pick[:3]])
    az = np.concatenate([az, rng.uniform(-360, 720, 8), [np.nan, 33.0, np.nan], [45.0, 45.0, 300.0]])
    sh = np.concatenate([sh, rng.choice([0.0, 0.03], 8), [0.0, 0.0, 0.0], [0.0, 0.05, 0.05]])
    return np.ascontiguousarray(cand), az, sh


@pytest.mark.parametrize("ranged", [False, True])
def test_total_viewshed_with_azimuths_equals_viewshed(ranged):
    rng = np.random.default_rng(11 + ranged)
    h = blocky_map(30, 4)
    mr = 6.5 / 30 if ranged else None
    cand, az, sh = _directional_candidates(h, rng)
    for fov in (45.0, 90.0, 359.0):
        tab = total_viewshed(h, cand, sh, max_range=mr, azimuths=az, fov_deg=fov)
        assert tab.dtype == np.float32 and tab.shape == (len(cand),) + h.shape
        for i in range(len(cand)):
            a = None if np.isnan(az[i]) else az[i]
            one = viewshed(h, cand[i], sh[i], max_range=mr, azimuth_deg=a, fov_deg=fov if a is not None else 360.0)
            np.testing.assert_array_equal(tab[i], one.astype(np.float32), err_msg=f"{i} {az[i]} {fov}")
        # streamed in chunks that split a cell's azimuths: the same bits
        for chunk in (7, 1000):
            for start, block in iter_viewsheds(h, cand, sh, chunk=chunk, max_range=mr, azimuths=az, fov_deg=fov):
                np.testing.assert_array_equal(block, tab[start:start + len(block)])
    # fov 360: the old call, whatever the azimuths
    old = total_viewshed(h, cand, sh, max_range=mr)
    np.testing.assert_array_equal(total_viewshed(h, cand, sh, max_range=mr, azimuths=az, fov_deg=360.0), old)
    np.testing.assert_array_equal(total_viewshed(h, cand, sh, max_range=mr, azimuths=np.full(len(cand), np.nan),
                                                 fov_deg=90.0), old)
    with pytest.raises(ReproError, match="one azimuth per candidate"):
        total_viewshed(h, cand, sh, max_range=mr, azimuths=az[:-1], fov_deg=90.0)
    with pytest.raises(ReproError, match="one azimuth per candidate"):
        next(iter_viewsheds(h, cand, sh, max_range=mr, azimuths=az[:-1], fov_deg=90.0))


def test_r3_table_with_azimuths():
    h = blocky_map(20, 6)
    cells = candidate_cells(h)[::37][:5]
    az = np.array([0.0, 100.0, np.nan, 250.0, 45.0])
    tab = total_viewshed(h, cells, 0.02, model="r3", azimuths=az, fov_deg=120.0)
    for i, (c, a) in enumerate(zip(cells, az)):
        one = viewshed(h, c, 0.02, model="r3", azimuth_deg=None if np.isnan(a) else a,
                       fov_deg=360.0 if np.isnan(a) else 120.0)
        np.testing.assert_array_equal(tab[i], one.astype(np.float32))


@pytest.mark.parametrize("ranged", [False, True])
def test_four_quadrants_make_the_all_round_sensor(ranged):
    h = blocky_map(32, 8)
    mr = 7.0 / 32 if ranged else None
    cells = candidate_cells(h)
    for s in cells[:: len(cells) // 6]:
        full = viewshed(h, s, 0.04, max_range=mr)
        for offset in (0.0, 45.0, 10.0):
            quads = np.stack([viewshed(h, s, 0.04, max_range=mr, azimuth_deg=offset + q, fov_deg=90.0)
                              for q in (0, 90, 180, 270)])
            np.testing.assert_array_equal(quads.min(axis=0), full)
            # each finite value is the all-round one: the sector cuts, occlusion is unchanged
            fin = np.isfinite(quads)
            np.testing.assert_array_equal(quads[fin], np.broadcast_to(full, quads.shape)[fin])
        # the table too
        tab = total_viewshed(h, np.repeat(s[None], 4, axis=0), 0.04, max_range=mr,
                             azimuths=azimuth_list(4), fov_deg=90.0)
        np.testing.assert_array_equal(tab.min(axis=0), full.astype(np.float32))


def test_fov_360_is_the_old_call_and_cut_sector():
    h = blocky_map(28, 9)
    cells = candidate_cells(h)
    for s in cells[::60]:
        for mr in (None, 5.0 / 28):
            old = viewshed(h, s, 0.01, max_range=mr)
            for a in (None, 0.0, 77.0, -10.0):
                np.testing.assert_array_equal(viewshed(h, s, 0.01, max_range=mr, azimuth_deg=a, fov_deg=360.0), old)
            np.testing.assert_array_equal(viewshed(h, s, 0.01, max_range=mr, azimuth_deg=77.0), old)  # default fov
            cut = cut_sector(old.copy(), s[0], s[1], 77.0, 100.0)
            np.testing.assert_array_equal(cut, viewshed(h, s, 0.01, max_range=mr, azimuth_deg=77.0, fov_deg=100.0))
            assert cut_sector(old.copy(), s[0], s[1], None, 360.0) is not None
    with pytest.raises(ReproError, match="needs an azimuth"):
        viewshed(h, cells[0], fov_deg=90.0)
    for bad in (0.0, 361.0, float("nan")):
        with pytest.raises(ReproError, match="field of view"):
            viewshed(h, cells[0], azimuth_deg=0.0, fov_deg=bad)
    with pytest.raises(ReproError, match="azimuth"):
        viewshed(h, cells[0], azimuth_deg=float("nan"), fov_deg=90.0)


# --------------------------------------------------------------------------------------------
# 4. GainState: table, streamed, window cache, full evaluations
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("ranged", [False, True])
def test_gain_state_paths_agree_for_directional_candidates(ranged):
    rng = np.random.default_rng(21 + ranged)
    h = blocky_map(30, 12)
    mr = 6.0 / 30 if ranged else None
    cand, az, sh = _directional_candidates(h, rng, n_cells=30)
    fov = 90.0
    k = 3
    tab = total_viewshed(h, cand, sh, max_range=mr, azimuths=az, fov_deg=fov)
    sectors = sectors_for(az, fov, h.shape, range_cells(mr, h.shape))
    # the ceiling pass: streamed (azimuths or sectors) and from the table, the same bits
    c1 = cv.ceiling_pass(h, cand, k, 1.0, sh, max_range=mr, azimuths=az, fov_deg=fov)
    c2 = cv.ceiling_pass(h, cand, k, 1.0, sh, max_range=mr, sectors=sectors)
    c3 = cv.ceiling_pass(h, cand, k, 1.0, sh, table=tab, max_range=mr)
    for a, b in ((c1, c2), (c1, c3)):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
    np.testing.assert_allclose(c1[0], cv.psi_of(tab, k), rtol=0, atol=0)
    tiles = c1[2]
    # the window table: room for every cell's window, and for only a few
    cells_per = 13 * 13 if ranged else 30 * 30
    states = {
        "table": cv.GainState(h, cand, k, 1.0, sh, table=tab, tiles=tiles, max_range=mr),
        "table_notiles": cv.GainState(h, cand, k, 1.0, sh, table=tab, max_range=mr),
        "streamed": cv.GainState(h, cand, k, 1.0, sh, tiles=tiles, max_range=mr, azimuths=az, fov_deg=fov),
        "streamed_sectors": cv.GainState(h, cand, k, 1.0, sh, tiles=tiles, max_range=mr, sectors=sectors),
        "cache_all": cv.GainState(h, cand, k, 1.0, sh, tiles=tiles, max_range=mr, sectors=sectors,
                                  window_cache_gib=1.0),
        "cache_few": cv.GainState(h, cand, k, 1.0, sh, tiles=tiles, max_range=mr, sectors=sectors,
                                  window_cache_gib=5 * cells_per * 4 / 2**30),
        "nocache_rows": cv.GainState(h, cand, k, 1.0, sh, max_range=mr, sectors=sectors, cache_rows=False),
    }
    assert states["cache_all"]._wcache is not None and states["cache_few"]._wcache.shape[0] == 5
    assert states["streamed"].directional and not states["table"].directional
    # a candidate's g: the table's row
    for i in (0, 5, len(cand) - 1, len(cand) - 4):
        np.testing.assert_array_equal(states["streamed"].g(i), tab[i])
    n = len(cand)
    idx = np.arange(n)
    perm = rng.permutation(n)  # unsorted
    part = rng.permutation(n)[: n // 3]
    steps = [int(v) for v in rng.choice(n, 5, replace=False)] + [n - 3]
    for step in [None] + steps:
        if step is not None:
            for st in states.values():
                st.add(step)
            for name, st in states.items():
                np.testing.assert_array_equal(st.psi, states["table"].psi, err_msg=name)
        ref = states["table"].evaluate(idx, full=True)
        for name, st in states.items():
            for ids in (idx, perm, part):
                got = st.evaluate(ids)
                np.testing.assert_array_equal(got, ref[ids], err_msg=f"{name} after {step}")
            np.testing.assert_array_equal(st.evaluate(perm, full=True), ref[perm], err_msg=name)
        # against an independent kernel on the table (to float32 rounding of the row sums)
        np.testing.assert_allclose(ref, cv.gains_from_table(tab, states["table"].psi), rtol=1e-5, atol=1e-12)
        for name, st in states.items():
            np.testing.assert_allclose(st.fractions(), states["table"].fractions(), rtol=1e-13, atol=0)
    assert states["table"].evaluate(idx).shape == (n, k)
    # gains actually changed with the set (the test is not vacuous)
    assert np.any(ref != cv.GainState(h, cand, k, 1.0, sh, table=tab, max_range=mr).evaluate(idx))


def test_gain_state_fov_360_equals_the_old_state():
    h = blocky_map(24, 13)
    cand = candidate_cells(h)[::3]
    az = np.linspace(0, 350, len(cand))
    a = cv.GainState(h, cand, 3)
    b = cv.GainState(h, cand, 3, azimuths=az, fov_deg=360.0)
    assert not b.directional
    idx = np.arange(len(cand))
    for x in (3, 40, 77):
        a.add(x)
        b.add(x)
        np.testing.assert_array_equal(a.evaluate(idx), b.evaluate(idx))
    np.testing.assert_array_equal(a.psi, b.psi)
    with pytest.raises(ReproError, match="one azimuth per candidate"):
        cv.GainState(h, cand, 3, azimuths=az[:-1], fov_deg=90.0)


# --------------------------------------------------------------------------------------------
# 5. Placement
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dmap():
    return blocky_map(28, 5)


@pytest.fixture(scope="module")
def dproblems(dmap):
    return {tab: Problem.build(dmap, 3, fov_deg=90, azimuths=4, table=tab) for tab in (True, False)}


def independent_coverage(h, cells, azimuths, fov, k=3, max_range=None, fixed=()):
    """Coverage of sensors (fixed ones first) from viewshed() and Psi built here, step by step."""
    gs = [viewshed(h, c, max_range=max_range, azimuth_deg=a, fov_deg=fov if a is not None else 360.0)
          for c, a in fixed]
    out = []
    for c, a in zip(cells, azimuths):
        gs.append(viewshed(h, c, max_range=max_range, azimuth_deg=a, fov_deg=fov if a is not None else 360.0))
        out.append(cv.order_volumes(cv.psi_of(gs, k), 1.0) / cv.free_volume(h))
    base = cv.order_volumes(cv.psi_of(gs[: len(fixed)], k, shape=h.shape), 1.0) / cv.free_volume(h)
    return np.array(out), base


def _same(a, b):
    assert a.sensors == b.sensors and a.azimuths_deg == b.azimuths_deg
    assert a.coverage == b.coverage and a.gains == b.gains and a.stop_reason == b.stop_reason


def test_problem_build_directional(dmap, dproblems):
    p = dproblems[True]
    cells = candidate_cells(dmap)
    assert p.directional and len(p.candidates) == 4 * len(cells)
    np.testing.assert_array_equal(p.candidates[::4], cells)
    np.testing.assert_array_equal(p.azimuths[:8], [0, 90, 180, 270] * 2)
    assert p.azimuth_of(5) == 90.0 and p.azimuth_of(3) == 270.0
    prm = p.parameters()
    assert prm["fov_deg"] == 90.0 and prm["azimuths"] == 4 and prm["azimuth_set_deg"] == [0.0, 90.0, 180.0, 270.0]
    # the ceiling: every (cell, azimuth) at once, recomputed here
    ceil = cv.order_volumes(cv.psi_of(total_viewshed(dmap, p.candidates, azimuths=p.azimuths, fov_deg=90.0), 3), 1.0)
    np.testing.assert_allclose(np.asarray(p.ceiling), ceil / cv.free_volume(dmap), rtol=1e-12)
    # four quadrants of 90 degrees see what one all-round sensor per cell sees
    allround = Problem.build(dmap, 3)
    np.testing.assert_allclose(p.ceiling, allround.ceiling, rtol=1e-12)
    # the default azimuth count: enough to look every way
    assert len(Problem.build(dmap, 3, fov_deg=100).azimuth_set) == 4
    assert len(Problem.build(dmap, 3, fov_deg=120).azimuth_set) == 3
    q = Problem.build(dmap, 3, fov_deg=60, azimuths=[-90.0, 0.0, 450.0, 90.0])
    assert list(q.azimuth_set) == [0.0, 90.0, 270.0]


@pytest.mark.parametrize("eps", [0.0, 0.01])
def test_lazy_equals_greedy_for_directional_sensors(dproblems, eps):
    p = dproblems[True]
    for seed in (0, 3):
        a = place(p, "greedy", eps=eps, target=0.8, seed=seed)
        b = place(p, "lazy", eps=eps, target=0.8, seed=seed)
        _same(a, b)
        assert b.n_evaluations <= a.n_evaluations
        assert len(a.azimuths_deg) == a.n_sensors and set(a.azimuths_deg) <= {0.0, 90.0, 180.0, 270.0}
        assert len(set(map(tuple, (s + [z] for s, z in zip(a.sensors, a.azimuths_deg))))) == a.n_sensors
        assert len(set(a.azimuths_deg)) > 1  # the choice of azimuth matters


@pytest.mark.parametrize("method", METHODS)
def test_table_and_streamed_agree_and_an_independent_evaluator(dmap, dproblems, method):
    kw = {} if method == "random" else {"eps": 0.01}
    a = place(dproblems[True], method, target=0.75, seed=2, **kw)
    b = place(dproblems[False], method, target=0.75, seed=2, **kw)
    _same(a, b)
    assert b.parameters["streamed"] and not a.parameters["streamed"]
    d = a.to_dict()
    assert d["azimuths_deg"] == a.azimuths_deg and "fixed_azimuths_deg" not in d
    cov, _ = independent_coverage(dmap, a.sensors, a.azimuths_deg, 90.0)
    np.testing.assert_allclose(cov[-1], a.coverage[-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(cov, np.array(a.coverage), rtol=0, atol=1e-12)
    if a.stop_reason == "target":
        assert a.coverage[-1][-1] >= 0.75


def test_ranged_directional_placement(dmap):
    mr = 6.0 / 28
    p = Problem.build(dmap, 3, fov_deg=120, azimuths=3, max_range=mr)
    q = Problem.build(dmap, 3, fov_deg=120, azimuths=3, max_range=mr, table=False)
    for method in ("lazy", "greedy", "parallel"):
        a = place(p, method, target=0.6, seed=1)
        _same(a, place(q, method, target=0.6, seed=1))
        cov, _ = independent_coverage(dmap, a.sensors, a.azimuths_deg, 120.0, max_range=mr)
        np.testing.assert_allclose(cov, np.array(a.coverage), rtol=0, atol=1e-12)
    _same(place(p, "lazy", eps=0.0, target=0.6, seed=0), place(p, "greedy", eps=0.0, target=0.6, seed=0))


def test_fov_360_results_equal_results_without_it(dmap):
    a = Problem.build(dmap, 3)
    b = Problem.build(dmap, 3, fov_deg=360)
    c = Problem.build(dmap, 3, fov_deg=360.0, azimuths=1)
    assert not b.directional and not c.directional and b.azimuths is None and b.sectors is None
    assert a.parameters() == b.parameters() == c.parameters()
    for method in METHODS:
        kw = {} if method == "random" else {"eps": 0.01}
        ra = place(a, method, target=0.9, seed=4, **kw).to_dict()
        ra.pop("timings")
        assert "azimuths_deg" not in ra and "fixed_azimuths_deg" not in ra
        for other in (b, c):
            rb = place(other, method, target=0.9, seed=4, **kw).to_dict()
            rb.pop("timings")
            assert ra == rb, method


@pytest.mark.parametrize("kwargs, words", [
    ({"fov_deg": 0}, "field of view"),
    ({"fov_deg": 361}, "field of view"),
    ({"fov_deg": float("nan")}, "field of view"),
    ({"fov_deg": -30}, "field of view"),
    ({"fov_deg": "wide"}, "field of view"),
    ({"azimuths": 4}, "field of view below 360"),
    ({"azimuths": [0.0, 90.0]}, "field of view below 360"),
    ({"fov_deg": 90, "azimuths": 0}, "number of azimuths"),
    ({"fov_deg": 90, "azimuths": 1000}, "number of azimuths"),
    ({"fov_deg": 90, "azimuths": 2.5}, "number of azimuths"),
    ({"fov_deg": 90, "azimuths": [0.0, float("nan")]}, "azimuth"),
    ({"fov_deg": 90, "azimuths": []}, "at least one azimuth"),
])
def test_bad_directional_arguments(dmap, kwargs, words):
    with pytest.raises(ReproError, match=words) as exc:
        Problem.build(dmap, 3, **kwargs)
    assert len(str(exc.value)) > 20


def test_a_field_of_view_below_one_degree_builds_or_names_the_field_of_view():
    """check_fov and viewshed take any F in (0, 360]; Problem.build's default azimuth count,
    ceil(360 / F), exceeds azimuth_list's limit of 360 for F < 1: the build must then either work
    or say what is wrong with what was given (the field of view), not complain of an azimuth
    count the caller never gave."""
    h = blocky_map(12, 1)
    assert np.isfinite(viewshed(h, tuple(candidate_cells(h)[0]), azimuth_deg=0.0, fov_deg=0.5)).any()
    try:
        p = Problem.build(h, 3, fov_deg=0.5)
    except ReproError as exc:
        assert "field of view" in str(exc), str(exc)
    else:
        assert p.directional and len(p.azimuth_set) >= 1


def test_fixed_sensors_with_azimuths(dmap):
    cells = candidate_cells(dmap)
    fixed = [cells[10], cells[200], cells[300]]
    faz = [90.0, 45.0, np.nan]  # one in the azimuth set, one not, one all-round
    p = Problem.build(dmap, 3, fov_deg=90, azimuths=4, fixed=fixed, fixed_azimuths=faz)
    n_cells = len(cells)
    assert len(p.candidates) == 4 * n_cells + 2  # the two not offered join the candidates
    assert int(p.fixed[0]) == 10 * 4 + 1 and [int(v) for v in p.fixed[1:]] == [4 * n_cells, 4 * n_cells + 1]
    assert [p.azimuth_of(int(x)) for x in p.fixed] == [90.0, 45.0, None]
    q = Problem.build(dmap, 3, fov_deg=90, azimuths=4, fixed=fixed, fixed_azimuths=faz, table=False)
    _, base = independent_coverage(dmap, [], [], 90.0, fixed=list(zip(fixed, [90.0, 45.0, None])))
    fixed_pairs = {(tuple(map(int, c)), a) for c, a in zip(fixed, [90.0, 45.0, None])}
    for method in METHODS:
        kw = {} if method == "random" else {"eps": 0.01}
        r = place(p, method, target=0.8, seed=5, **kw)
        _same(r, place(q, method, target=0.8, seed=5, **kw))
        assert r.fixed_azimuths_deg == [90.0, 45.0, None]
        assert r.fixed_sensors == [[int(c[0]), int(c[1])] for c in fixed]
        d = r.to_dict()
        assert d["fixed_azimuths_deg"] == [90.0, 45.0, None] and d["n_fixed"] == 3
        placed = {(tuple(s), a) for s, a in zip(r.sensors, r.azimuths_deg)}
        assert not placed & fixed_pairs, method
        assert None not in r.azimuths_deg  # an all-round sensor is never placed: it is not offered
        np.testing.assert_allclose(r.fixed_coverage, base, rtol=0, atol=1e-12)
        cov, _ = independent_coverage(dmap, r.sensors, r.azimuths_deg, 90.0,
                                      fixed=list(zip(fixed, [90.0, 45.0, None])))
        np.testing.assert_allclose(np.array(r.coverage), cov, rtol=0, atol=1e-12)
        # the first sensor's recorded gain is measured from the fixed sensors' coverage
        w = np.asarray(p.weights)
        assert r.gains[0] == pytest.approx(p.free_volume * float(w @ (np.array(r.coverage[0]) - base)), rel=1e-9)
    with pytest.raises(ReproError, match="one azimuth per fixed sensor"):
        Problem.build(dmap, 3, fov_deg=90, azimuths=4, fixed=fixed, fixed_azimuths=[0.0])
    # no azimuths: every fixed sensor sees all around
    r = place(Problem.build(dmap, 3, fov_deg=90, azimuths=4, fixed=fixed), "lazy", target=0.8)
    assert r.fixed_azimuths_deg == [None, None, None]
