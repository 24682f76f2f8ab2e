"""Visibility kernels: GDAL cross-check, the R3 reference, tables and streams, 2D segments."""

import shutil
import subprocess
from fractions import Fraction

import numpy as np
import pytest

from conftest import blocky_map
from repro.base.errors import ReproError
from repro.engine.viewsheds import (
    candidate_cells,
    iter_viewsheds,
    total_viewshed,
    visibility_2d,
    viewshed,
    viewshed_r3,
)

GDAL = shutil.which("gdal_viewshed")


def gdal_g(tmp_path, heights, sensor, sensor_height=0.0):
    """g from ``gdal_viewshed -om DEM -cc 0 -oz h``: g = max(output, heights).

    The map goes in as a float64 ENVI raster with pixel size 1/M and origin (0, 1); the observer
    stands at the centre of its cell.
    """
    m, n = heights.shape
    dx = 1.0 / max(m, n)
    src, dst = tmp_path / "dem.bin", tmp_path / "vs.bin"
    heights.astype("<f8").tofile(src)
    (tmp_path / "dem.hdr").write_text(
        "ENVI\n"
        f"samples = {n}\nlines = {m}\nbands = 1\nheader offset = 0\nfile type = ENVI Standard\n"
        f"data type = 5\ninterleave = bsq\nbyte order = 0\n"
        f"map info = {{Arbitrary, 1, 1, 0, {m * dx!r}, {dx!r}, {dx!r}, 0}}\n"
    )
    r, c = (int(v) for v in sensor)
    x, y = (c + 0.5) * dx, m * dx - (r + 0.5) * dx
    cmd = [GDAL, "-q", "-om", "DEM", "-cc", "0", "-oz", repr(float(sensor_height)), "-ox", repr(x), "-oy", repr(y)]
    subprocess.run(cmd + ["-f", "ENVI", str(src), str(dst)], check=True, capture_output=True)
    out = np.fromfile(dst, dtype="<f8").reshape(m, n)
    return np.maximum(out, heights)


def _gdal_version():
    if GDAL is None:
        return None
    out = subprocess.run([GDAL, "--version"], capture_output=True, text=True).stdout  # "GDAL 3.6.2, released ..."
    return tuple(int(v) for v in out.split()[1].rstrip(",").split(".")[:2])


@pytest.mark.parametrize("seed", range(6))
def test_sweep_equals_gdal_viewshed(tmp_path, seed, needs_gdal):
    """Street sensors (the paper's case), any sensor height, urban and rough maps, square or not."""
    rng = np.random.default_rng(seed)
    shape = [(32, 32), (48, 48), (40, 57), (64, 64), (17, 23), (128, 128)][seed]
    if seed % 2:
        h = rng.uniform(0, 1, shape) * (rng.uniform(size=shape) < 0.35)  # rough terrain
    else:
        h = blocky_map(max(shape), seed)[: shape[0], : shape[1]]  # urban blocks
    street = candidate_cells(h)
    sensors = [street[0], street[-1], street[int(rng.integers(len(street)))], street[len(street) // 2]]
    for sensor, sh in zip(sensors, [0.0, 0.05, 0.3, 0.0]):
        expect = gdal_g(tmp_path, h, tuple(sensor), sh)
        got = viewshed(h, sensor, sh)
        assert np.max(np.abs(got - expect)) <= 1e-9, (sensor, sh)


def test_rooftop_sensors_against_gdal(tmp_path, needs_gdal):
    """Sensors on raised cells. GDAL before 3.10 gives the ring-1 cells off the observer's row the
    observer's terrain height as horizon (newer GDAL and this kernel: their own height), so only
    the observer's row and everything the difference cannot reach are compared there."""
    rng = np.random.default_rng(5)
    h = rng.uniform(0, 1, (40, 40)) * (rng.uniform(size=(40, 40)) < 0.5)
    raised = np.argwhere(h > 0)
    new_gdal = _gdal_version() >= (3, 10)
    for sensor in raised[rng.choice(len(raised), 3, replace=False)]:
        expect = gdal_g(tmp_path, h, tuple(sensor), 0.1)
        got = viewshed(h, sensor, 0.1)
        if new_gdal:
            assert np.max(np.abs(got - expect)) <= 1e-9
        else:
            row = sensor[0]
            assert np.max(np.abs(got[row] - expect[row])) <= 1e-9
            # the old ring-1 horizon is never lower than this kernel's, so GDAL hides more
            assert np.all(expect >= got - 1e-9)


def test_flat_map_sees_everything():
    h = np.zeros((20, 30))
    for model in ("sweep", "r3"):
        assert np.all(viewshed(h, (4, 7), model=model) == 0)


def test_wall_shadow_on_axis_and_diagonal():
    h = np.zeros((21, 21))
    h[:, 12] = 0.5  # a wall two cells east of the sensor at column 10
    for model in ("sweep", "r3"):
        g = viewshed(h, (10, 10), model=model)
        # along the row: the wall at distance 2 casts horizon 0.5 * d / 2 at distance d
        for d in range(3, 11):
            assert g[10, 10 + d] == pytest.approx(0.5 * d / 2, abs=1e-12)
        assert g[10, 12] == 0.5  # the wall top itself is seen
        assert np.all(g[:, :10] == 0)  # nothing west of the sensor is occluded


@pytest.mark.parametrize("seed", range(4))
def test_sweep_and_r3_agree_on_axes_and_diagonals(seed):
    h = blocky_map(40, seed)
    cells = candidate_cells(h)
    r0, c0 = cells[len(cells) // 3]
    gs, gr = viewshed(h, (r0, c0)), viewshed_r3(h, (r0, c0))
    rr, cc = np.mgrid[0:40, 0:40]
    exact = (rr == r0) | (cc == c0) | (np.abs(rr - r0) == np.abs(cc - c0))
    assert np.allclose(gs[exact], gr[exact], rtol=0, atol=1e-12)
    assert np.all(gs >= h) and np.all(gr >= h)
    # elsewhere the interpolations differ; the visible volumes stay within a few percent
    seen_s, seen_r = np.sum(1 - np.minimum(gs, 1)), np.sum(1 - np.minimum(gr, 1))
    assert abs(seen_s - seen_r) < 0.15 * seen_r


def test_observer_and_neighbours_visible(map32):
    cells = candidate_cells(map32)
    for r, c in cells[:: max(1, len(cells) // 7)]:
        for model in ("sweep", "r3"):
            g = viewshed(map32, (r, c), model=model)
            r_lo, r_hi, c_lo, c_hi = max(r - 1, 0), r + 2, max(c - 1, 0), c + 2
            assert np.array_equal(g[r_lo:r_hi, c_lo:c_hi], map32[r_lo:r_hi, c_lo:c_hi])


def test_raising_the_sensor_never_hides_anything(map32):
    cells = candidate_cells(map32)
    sensor = tuple(cells[len(cells) // 2])
    for model in ("sweep", "r3"):
        low = viewshed(map32, sensor, 0.0, model=model)
        high = viewshed(map32, sensor, 0.2, model=model)
        assert np.all(high <= low + 1e-12)
        assert np.any(high < low - 1e-6)


def test_total_viewshed_rows_are_single_viewsheds(map32):
    cells = candidate_cells(map32)
    table = total_viewshed(map32, cells, 0.05)
    assert table.dtype == np.float32 and table.shape == (len(cells),) + map32.shape
    for i in range(0, len(cells), 37):
        assert np.array_equal(table[i], viewshed(map32, cells[i], 0.05).astype(np.float32))
    streamed = np.concatenate([blk.copy() for _, blk in iter_viewsheds(map32, cells, 0.05, chunk=50)])
    assert np.array_equal(streamed, table)
    out = np.empty_like(table)
    assert total_viewshed(map32, cells, 0.05, out=out) is out and np.array_equal(out, table)


def test_candidates():
    h = np.zeros((5, 6))
    h[1:3, 1:3] = 0.4
    street = candidate_cells(h)
    assert len(street) == 30 - 4 and np.all(h[street[:, 0], street[:, 1]] == 0)
    assert len(candidate_cells(h, "anywhere")) == 30
    with pytest.raises(ReproError, match="no street cell"):
        candidate_cells(np.ones((4, 4)))
    with pytest.raises(ReproError, match="street"):
        candidate_cells(h, "roof")


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros(5), "2D"),
        (np.zeros((3, 3, 3)), "2D"),
        (np.array([[0.0, np.nan], [0, 0]]), "NaN"),
        (np.array([[0.0, -1], [0, 0]]), ">= 0"),
        (np.array([["a", "b"], ["c", "d"]]), "real numbers"),
    ],
)
def test_bad_heights(bad, match):
    with pytest.raises(ReproError, match=match):
        viewshed(bad, (0, 0))


def test_bad_sensor_and_model():
    h = np.zeros((4, 4))
    with pytest.raises(ReproError, match="outside"):
        viewshed(h, (4, 0))
    with pytest.raises(ReproError, match="sensor height"):
        viewshed(h, (0, 0), -1.0)
    with pytest.raises(ReproError, match="model"):
        viewshed(h, (0, 0), model="exact")
    with pytest.raises(ReproError, match="inside"):
        total_viewshed(h, np.array([[0, 9]]))


# --------------------------------------------------------------------------------------------
# 2D
# --------------------------------------------------------------------------------------------


def _seg_meets_square(p, q, i, j):
    """Exact: does segment p-q meet the closed square [i -/+ 1/2] x [j -/+ 1/2]? (Liang-Barsky, rationals)."""
    t0, t1 = Fraction(0), Fraction(1)
    for a, b, lo, hi in ((p[0], q[0], Fraction(2 * i - 1, 2), Fraction(2 * i + 1, 2)),
                         (p[1], q[1], Fraction(2 * j - 1, 2), Fraction(2 * j + 1, 2))):
        d = b - a
        if d == 0:
            if a < lo or a > hi:
                return False
            continue
        ta, tb = (lo - a) / Fraction(d), (hi - a) / Fraction(d)
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return False
    return True


def _vis2d_reference(obst, sensor):
    out = np.zeros(obst.shape, dtype=bool)
    blocks = np.argwhere(obst)
    for r in range(obst.shape[0]):
        for c in range(obst.shape[1]):
            if obst[r, c]:
                continue
            out[r, c] = not any(_seg_meets_square(sensor, (r, c), i, j) for i, j in blocks)
    return out


@pytest.mark.parametrize("seed", range(3))
def test_visibility_2d_exact(seed):
    rng = np.random.default_rng(seed)
    obst = rng.uniform(size=(11, 13)) < 0.18
    free = np.argwhere(~obst)
    for r, c in free[rng.choice(len(free), 3, replace=False)]:
        assert np.array_equal(visibility_2d(obst, (r, c)), _vis2d_reference(obst, (int(r), int(c))))


def test_visibility_2d_corner_blocks_and_symmetry():
    obst = np.zeros((5, 5), dtype=bool)
    obst[1, 2] = obst[2, 1] = True  # two obstacles touching at a corner on the diagonal
    assert not visibility_2d(obst, (1, 1))[2, 2]
    rng = np.random.default_rng(7)
    obst = rng.uniform(size=(20, 20)) < 0.15
    free = [tuple(v) for v in np.argwhere(~obst)]
    vis = {s: visibility_2d(obst, s) for s in free[::9]}
    for a in vis:
        for b in vis:
            assert vis[a][b] == vis[b][a]
    with pytest.raises(ReproError, match="obstacle"):
        visibility_2d(obst, tuple(np.argwhere(obst)[0]))


def _voxels_seen(g, h, top, levels):
    """Voxel centres z in column (r, c) seen by a sensor with horizon g: z > g and z > h."""
    z = (np.arange(levels) + 0.5) * top / levels
    return (z[None, None, :] > g[:, :, None]) & (z[None, None, :] > h[:, :, None])


def test_sweep_vs_r3_accounting_against_voxel_counts(map32):
    """Each sensor's volumes, recomputed independently by counting voxels of both viewsheds."""
    from repro.engine.viewsheds import sweep_vs_r3

    cells = candidate_cells(map32)[::40]
    top, levels = 1.0, 4000
    acc = sweep_vs_r3(map32, cells, 0.0, top)
    vox = (1.0 / 32) ** 2 * top / levels
    tol = map32.size * vox  # each set is one interval per column: at most one voxel off per column
    for j, s in enumerate(cells):
        S = _voxels_seen(viewshed(map32, s), map32, top, levels)
        R = _voxels_seen(viewshed_r3(map32, s), map32, top, levels)
        assert abs(acc["sweep"][j] - vox * S.sum()) <= tol
        assert abs(acc["r3"][j] - vox * R.sum()) <= tol
        assert abs(acc["gained"][j] - vox * (S & ~R).sum()) <= tol  # seen by the sweep, hidden in R3
        assert abs(acc["lost"][j] - vox * (R & ~S).sum()) <= tol  # seen in R3, hidden by the sweep
    # on an urban map the two models disagree for most sensors, and the sweep is the more
    # conservative one (its interpolated horizons carry the highest parent outward)
    assert np.mean(acc["lost"] + acc["gained"] > 4 * tol) > 0.5
    assert acc["lost"].sum() > 2 * acc["gained"].sum()


@pytest.mark.parametrize("row", [7, 0, 23])
def test_sweep_vs_r3_wall_shadow(row):
    """A wall of height H across the map, d cells east of the sensor: behind it the horizon is the
    plane z = H (c - c_s) / d in both models (the shadow reaches the top at c_s + d top / H), so
    the visible volume is known in closed form and neither model gains or loses anything."""
    from repro.engine.viewsheds import sweep_vs_r3

    m, cw, cs, H = 24, 14, 10, 0.5
    h = np.zeros((m, m))
    h[:, cw] = H
    d = cw - cs
    per_row = cw * 1.0 + (1.0 - H) + sum(max(0.0, 1.0 - H * (c - cs) / d) for c in range(cw + 1, m))
    expect = per_row * m / m**2  # 14 + 0.5 + (0.375 + 0.25 + 0.125) per row
    assert per_row == pytest.approx(15.25)
    acc = sweep_vs_r3(h, np.array([[row, cs]]))
    assert acc["sweep"][0] == pytest.approx(expect, abs=1e-12)
    assert acc["r3"][0] == pytest.approx(expect, abs=1e-12)
    assert acc["gained"][0] == pytest.approx(0, abs=1e-12) and acc["lost"][0] == pytest.approx(0, abs=1e-12)


def _edge_sweep_reference(h, r0, c0, sh):
    """GDAL's "Edge" recurrence cell by cell, ring by ring, in plain Python: the reference for the
    vectorised kernel (row runs, and the x-major octants swept on the transposed map)."""
    m, n = h.shape
    zo = h[r0, c0] + sh
    Z = np.full((m, n), np.nan)
    g = np.full((m, n), np.nan)

    def settle(r, c, dfz):
        v = dfz + zo
        g[r, c] = v if v > h[r, c] else h[r, c]
        own = h[r, c] - zo
        Z[r, c] = dfz if dfz > own else own

    Z[r0, c0], g[r0, c0] = h[r0, c0] - zo, h[r0, c0]
    for ring in range(1, max(m, n)):
        for r in range(max(r0 - ring, 0), min(r0 + ring + 1, m)):
            for c in range(max(c0 - ring, 0), min(c0 + ring + 1, n)):
                yo, xo = abs(r - r0), abs(c - c0)
                if max(yo, xo) != ring:
                    continue
                sr, sc = np.sign(r - r0), np.sign(c - c0)
                if max(yo, xo) == 1:
                    dfz = h[r, c] - zo
                elif xo == 0 or yo == 0 or xo == yo:  # axes and diagonals: straight lines
                    d = max(yo, xo)
                    prev = Z[r - sr, c - sc]
                    dfz = prev * d / (d - 1) if xo != yo else prev * d * (1.0 / (d - 1))
                elif xo < yo:  # y-major: parents on the previous row
                    dfz = (Z[r - sr, c - sc] * xo + Z[r - sr, c] * (yo - xo)) * (1.0 / (yo - 1))
                else:  # x-major: parents on the previous column
                    dfz = (Z[r - sr, c - sc] * yo + Z[r, c - sc] * (xo - yo)) * (1.0 / (xo - 1))
                settle(r, c, dfz)
    return g


@pytest.mark.parametrize("seed", range(4))
def test_vectorised_sweep_is_the_edge_recurrence_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    for _ in range(12):
        m, n = (int(v) for v in rng.integers(2, 30, 2))
        h = rng.random((m, n)) * rng.choice([0.05, 1.0, 20.0])
        if rng.random() < 0.5:  # flat runs and plateaus, as real maps have
            h = np.round(h, 1)
        s = (int(rng.integers(0, m)), int(rng.integers(0, n)))
        sh = float(rng.choice([0.0, 0.03, 2.0]))
        np.testing.assert_array_equal(viewshed(h, s, sh), _edge_sweep_reference(h, *s, sh))
