"""Line-of-sight visibility on height fields (3D) and on obstacle grids (2D).

Conventions (DESIGN.md): ``heights[r, c] >= 0`` is the obstacle top of the square column
``(r, c)``; the terrain is point-sampled at cell centres. For a sensor at the centre of cell
``s = (r0, c0)``, raised ``sensor_height`` above ``heights[s]``, ``g[r, c]`` is the lowest absolute
height at which the vertical line through the centre of ``(r, c)`` is visible, never below the
obstacle top: column ``(r, c)`` is seen on ``(g[r, c], top]``. Heights and g share the map's units
(domain units, 0 = street).

Two models:

* ``sweep`` -- the single-pass sweep of Wang, Robinson & White (2000), each cell's horizon
  interpolated from its two parents on the previous ring ("Edge" mode). It reproduces
  ``gdal_viewshed -om DEM -cc 0 -oz <sensor_height>`` followed by ``g = max(output, heights)``.
  O(M^2) per sensor.
* ``r3`` -- the accuracy reference: for every target, the sight line is sampled at each crossing
  of a row or column line through cell centres, the terrain linearly interpolated between the two
  neighbouring centres there. O(M^3) per sensor.

Kernels are numba-compiled (``cache=True``); the all-candidates kernels run ``parallel=True`` over
blocks of sensors, each block with its own scratch, so a table of g for every candidate is written
in place without temporaries (:func:`total_viewshed`) and maps whose table does not fit in memory are
handled chunk by chunk (:func:`iter_viewsheds`) or by fused kernels that reduce as they go
(:mod:`repro.engine.objective`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from repro.base.checks import as_heights
from repro.base.errors import ReproError

__all__ = [
    "candidate_cells",
    "viewshed",
    "viewshed_r3",
    "total_viewshed",
    "iter_viewsheds",
    "sensor_heights",
    "kind_mounts",
    "range_cells",
    "visibility_2d",
    "table_nbytes",
    "sweep_vs_r3",
    "check_fov",
    "cut_sector",
    "check_azimuth",
    "azimuth_list",
    "in_sector",
    "sector_masks",
    "sectors_for",
    "NO_SECTORS",
    "r3_ceiling_psi1",
]


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------




def as_sensor(heights: np.ndarray, sensor) -> tuple[int, int]:
    try:
        r, c = (int(v) for v in sensor)
    except (TypeError, ValueError):
        raise ReproError(f"a sensor is a cell ROW,COL, got {sensor!r}") from None
    n_rows, n_cols = heights.shape
    if not (0 <= r < n_rows and 0 <= c < n_cols):
        raise ReproError(
            f"sensor ({r}, {c}) lies outside the {n_rows} x {n_cols} map; rows 0..{n_rows - 1}, "
            f"columns 0..{n_cols - 1}"
        )
    return r, c


def as_candidates(heights: np.ndarray, candidates) -> np.ndarray:
    cand = np.asarray(candidates)
    if cand.ndim != 2 or cand.shape[1] != 2 or not np.issubdtype(cand.dtype, np.integer):
        raise ReproError("candidates must be an (n, 2) integer array of ROW, COL cells")
    n_rows, n_cols = heights.shape
    if cand.size and (
        cand[:, 0].min() < 0 or cand[:, 0].max() >= n_rows or cand[:, 1].min() < 0 or cand[:, 1].max() >= n_cols
    ):
        raise ReproError(f"candidate cells must lie inside the {n_rows} x {n_cols} map")
    return np.ascontiguousarray(cand, dtype=np.int64)


def candidate_cells(heights, where: str = "street") -> np.ndarray:
    """Cells where a sensor may stand, in row-major order.

    Parameters
    ----------
    heights : (M, N) float array
        Obstacle tops, 0 = street.
    where : {"street", "anywhere"}
        ``"street"``: cells with ``heights == 0`` (the paper's sensors in the streets);
        ``"anywhere"``: every cell (rooftops included).

    Returns
    -------
    (n, 2) int64 array of ``(row, col)``.
    """
    h = as_heights(heights)
    if where == "street":
        mask = h == 0
    elif where == "anywhere":
        mask = np.ones(h.shape, dtype=bool)
    else:
        raise ReproError(f"candidates must be 'street' or 'anywhere', got {where!r}")
    cells = np.argwhere(mask).astype(np.int64)
    if len(cells) == 0:
        raise ReproError("the map has no street cell (heights == 0) to place a sensor on; use anywhere placement")
    return cells


def table_nbytes(shape: tuple[int, int], n_candidates: int) -> int:
    """Bytes of a float32 table of g for ``n_candidates`` sensors on a map of ``shape``."""
    return int(n_candidates) * int(shape[0]) * int(shape[1]) * 4


# --------------------------------------------------------------------------------------------
# Wang-Robinson-White sweep ("Edge" mode), GDAL-exact
# --------------------------------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _settle(Z, out, heights, r, c, dfz, zo):
    # g = max(horizon, obstacle top); the effective surface carried outward is max(terrain, horizon).
    h = heights[r, c]
    v = dfz + zo
    out[r, c] = v if v > h else h
    own = h - zo
    Z[r, c] = dfz if dfz > own else own


@nb.njit(cache=True, inline="always")
def _ring_row(zp, zs, hr, orow, zr, w, yf, inv, zo):
    """:func:`_settle` for a run of cells of one ring row (1D C-contiguous slices, no dependency
    between them, so the loop vectorises): cell j takes its horizon from its two parents on the
    previous row, ``zp[j]`` (diagonal) and ``zs[j]`` (straight), weighted by its offset across
    ``w[j]`` and along ``yf - w[j]``; ``inv`` = 1 / (yf - 1)."""
    for j in range(hr.shape[0]):
        a = w[j]
        dfz = (zp[j] * a + zs[j] * (yf - a)) * inv
        h = hr[j]
        v = dfz + zo
        orow[j] = v if v > h else h
        own = h - zo
        zr[j] = dfz if dfz > own else own


@nb.njit(cache=True, inline="always")
def disc_half(y, lim):
    """A bound >= the largest x >= 0 with x^2 + y^2 <= lim (-1: none; lim < 0: no range)."""
    if lim < 0:
        return 1 << 40
    d = lim - y * y
    if d < 0:
        return -1
    return int(np.sqrt(d)) + 1


@nb.njit(cache=True)
def _rows_pass(H, r0, c0, zo, Z, O, wa, wd, lim, diagonals):
    """The ring rows of the two y-major octants (|column offset| < row offset), row by row, on
    C-contiguous arrays; the diagonals too when ``diagonals``. Within ``lim`` (squared range in
    cells, < 0: none) of the sensor only: a cell's parents are nearer the sensor than itself, so
    the cells of the range's disc need no cell outside it (those are left unset)."""
    n_rows, n_cols = H.shape
    L = wd.shape[0]
    left, right, up, down = c0, n_cols - 1 - c0, r0, n_rows - 1 - r0
    for sr in (-1, 1):
        nr = up if sr < 0 else down
        for yoff in range(1 if diagonals else 2, nr + 1):
            r = r0 + sr * yoff
            last = r - sr
            yf = np.float64(yoff)
            inv = 1.0 / (yoff - 1) if yoff > 1 else 0.0
            xl = disc_half(yoff, lim)
            m = min(yoff - 1, right, xl)
            if m > 0:
                _ring_row(Z[last, c0:c0 + m], Z[last, c0 + 1:c0 + m + 1], H[r, c0 + 1:c0 + m + 1],
                          O[r, c0 + 1:c0 + m + 1], Z[r, c0 + 1:c0 + m + 1], wa[1:m + 1], yf, inv, zo)
            m = min(yoff - 1, left, xl)
            if m > 0:
                _ring_row(Z[last, c0 - m + 1:c0 + 1], Z[last, c0 - m:c0], H[r, c0 - m:c0],
                          O[r, c0 - m:c0], Z[r, c0 - m:c0], wd[L - m:L], yf, inv, zo)
            if diagonals and yoff <= xl:
                if yoff <= right:
                    c = c0 + yoff
                    _settle(Z, O, H, r, c, H[r, c] - zo if yoff == 1 else Z[last, c - 1] * yoff * inv, zo)
                if yoff <= left:
                    c = c0 - yoff
                    _settle(Z, O, H, r, c, H[r, c] - zo if yoff == 1 else Z[last, c + 1] * yoff * inv, zo)


@nb.njit(cache=True)
def _sweep(H, Ht, r0, c0, sensor_height, Z, Zt, O, Ot, lim=-1.0):
    """g for one sensor into ``O`` (any float dtype), GDAL's "Edge" mode.

    ``H`` (M, N) and its transpose ``Ht`` (N, M) float64, ``Z``/``Zt`` float64 scratch of the same
    shapes, ``O``/``Ot`` the output and its scratch: all C-contiguous. ``Z`` holds the effective
    surface relative to the observer, max(terrain, horizon) - zo. A cell at offsets (xoff, yoff)
    takes its horizon from its two parents on the previous ring: y-major cells (xoff < yoff) from
    the previous row, x-major cells from the previous column, diagonal and axis cells by straight
    extrapolation. Those dependencies let the y-major octants run row by row with no chain inside
    a row; the x-major ones run the same way on the transposed arrays, so every inner loop is a
    contiguous, vectorised run (GDAL scans lines, so its x-major cells wait on their left
    neighbour); the values are GDAL's up to rounding of a division. ``lim`` >= 0: only the cells
    within sqrt(lim) cells of the sensor (and a rim) are set, the rest left for the caller to mask.
    """
    n_rows, n_cols = H.shape
    zo = H[r0, c0] + sensor_height
    Z[r0, c0] = H[r0, c0] - zo
    O[r0, c0] = H[r0, c0]
    # the observer's row and column: straight lines; the four neighbours see their own top
    for c in range(c0 - 1, -1, -1):
        d = c0 - c
        _settle(Z, O, H, r0, c, H[r0, c] - zo if d == 1 else Z[r0, c + 1] * d / (d - 1), zo)
    for c in range(c0 + 1, n_cols):
        d = c - c0
        _settle(Z, O, H, r0, c, H[r0, c] - zo if d == 1 else Z[r0, c - 1] * d / (d - 1), zo)
    for r in range(r0 - 1, -1, -1):
        d = r0 - r
        _settle(Z, O, H, r, c0, H[r, c0] - zo if d == 1 else Z[r + 1, c0] * d / (d - 1), zo)
    for r in range(r0 + 1, n_rows):
        d = r - r0
        _settle(Z, O, H, r, c0, H[r, c0] - zo if d == 1 else Z[r - 1, c0] * d / (d - 1), zo)
    L = max(n_rows, n_cols) + 1
    wa = np.arange(L).astype(np.float64)  # offsets 0, 1, ...
    wd = wa[::-1].copy()[: L - 1]  # wd[len - m:] = m, ..., 1
    _rows_pass(H, r0, c0, zo, Z, O, wa, wd, lim, True)
    # x-major octants: the y-major interiors of the transposed arrays, which read the observer's
    # row and the diagonals settled above
    for c in range(n_cols):
        Zt[c, r0] = Z[r0, c]
    for d in range(1, max(n_rows, n_cols)):
        for r in (r0 - d, r0 + d):
            for c in (c0 - d, c0 + d):
                if 0 <= r < n_rows and 0 <= c < n_cols:
                    Zt[c, r] = Z[r, c]
    _rows_pass(Ht, c0, r0, zo, Zt, Ot, wa, wd, lim, False)
    # back to O, row by row: row r's x-major cells are the columns beyond |r - r0| on either side
    for r in range(n_rows):
        if r == r0:
            continue
        dr = abs(r - r0)
        xl = min(disc_half(dr, lim), n_cols)
        for c in range(c0 + dr + 1, min(c0 + xl + 1, n_cols)):
            O[r, c] = Ot[c, r]
        for c in range(max(c0 - xl, 0), c0 - dr):
            O[r, c] = Ot[c, r]


@nb.njit(cache=True)
def transposed(a):
    """A C-contiguous transposed copy of a 2D array."""
    out = np.empty((a.shape[1], a.shape[0]), dtype=a.dtype)
    for c in range(a.shape[1]):
        for r in range(a.shape[0]):
            out[c, r] = a[r, c]
    return out


#: Relative slack of the range test: a cell at exactly the range (in cells, after a metres or
#: domain-units conversion that may round by an ulp) stays in range, as in gdal_viewshed -md.
RANGE_SLACK = 1e-9


@nb.njit(cache=True, inline="always")
def range_window(n_rows, n_cols, r0, c0, rc):
    """The rows [ra, rb) and columns [ca, cb) within Chebyshev distance floor(rc) of (r0, c0);
    the whole map when rc < 0 (no range)."""
    if rc < 0:
        return 0, n_rows, 0, n_cols
    w = int(np.floor(rc * (1.0 + RANGE_SLACK)))
    return max(r0 - w, 0), min(r0 + w + 1, n_rows), max(c0 - w, 0), min(c0 + w + 1, n_cols)


@nb.njit(cache=True, inline="always")
def window_cells(n_rows, n_cols, rc):
    """The most cells a window (:func:`range_window`) of this map and range holds."""
    if rc < 0:
        return n_rows * n_cols
    w = int(np.floor(rc * (1.0 + RANGE_SLACK)))
    return min(n_rows, 2 * w + 1) * min(n_cols, 2 * w + 1)


@nb.njit(cache=True)
def scratch_buffers(n_rows, n_cols, rc):
    """float64 scratch for one thread's sweeps (:func:`sweep_window`, :func:`sweep_full`): six
    windows' worth (heights and their transpose, Z and its transpose, the transposed output, and
    an output for :func:`sweep_full`)."""
    return np.empty(6 * window_cells(n_rows, n_cols, rc), dtype=np.float64)


@nb.njit(cache=True)
def sweep_window(heights, heights_t, r0, c0, sensor_height, rc, ws, o):
    """g for one sensor with a horizontal range of ``rc`` cells (rc < 0: none) over its window
    (:func:`range_window`, returned) into ``o[:cells]`` (1D, any float dtype): g at (r, c) is
    ``o[(r - ra) * (cb - ca) + c - ca]``, +inf on the window's cells farther than ``rc`` from
    the sensor's centre. ``heights_t``: the map transposed, C-contiguous (:func:`transposed`);
    ``ws``: :func:`scratch_buffers`.

    Confining the sweep changes no value inside the window: a cell's horizon comes from its
    parents on the previous ring, which lie in the rectangle spanned by the sensor and the cell."""
    n_rows, n_cols = heights.shape
    ra, rb, ca, cb = range_window(n_rows, n_cols, r0, c0, rc)
    nr, nc = rb - ra, cb - ca
    s = nr * nc
    if nr == n_rows and nc == n_cols:
        H, Ht = heights, heights_t
    else:  # the window's heights, contiguous, and their transpose
        H = ws[:s].reshape((nr, nc))
        Ht = ws[s:2 * s].reshape((nc, nr))
        for r in range(nr):
            H[r, :] = heights[ra + r, ca:cb]
        for c in range(nc):
            Ht[c, :] = heights_t[ca + c, ra:rb]
    g = o[:s].reshape((nr, nc))
    lim = rc * rc * (1.0 + RANGE_SLACK) if rc >= 0 else -1.0
    _sweep(H, Ht, r0 - ra, c0 - ca, sensor_height, ws[2 * s:3 * s].reshape((nr, nc)),
           ws[3 * s:4 * s].reshape((nc, nr)), g, ws[4 * s:5 * s].reshape((nc, nr)), lim)
    if rc >= 0:
        _out_of_range(g, r0 - ra, c0 - ca, rc)
    return ra, rb, ca, cb


@nb.njit(cache=True)
def _out_of_range(out, r0, c0, rc):
    """+inf on the cells of ``out`` (a window, the sensor at (r0, c0) in its coordinates) farther
    than ``rc`` cells from the sensor's centre."""
    lim = rc * rc * (1.0 + RANGE_SLACK)
    for r in range(out.shape[0]):
        dr = r - r0
        for c in range(out.shape[1]):
            dc = c - c0
            if dr * dr + dc * dc > lim:
                out[r, c] = np.inf


@nb.njit(cache=True)
def sweep_full(heights, heights_t, r0, c0, sensor_height, rc, ws, out):
    """:func:`sweep_window` into a map-shaped ``out`` (C-contiguous, any float dtype): +inf outside
    the window too. The sweep goes to a window-sized buffer of ``ws`` first and is copied out row
    by row: the transposed half of a sweep lands column-wise, which in a large table thrashes the
    cache."""
    n_rows, n_cols = heights.shape
    cells = ws.shape[0] // 6
    o = ws[5 * cells:]
    ra, rb, ca, cb = sweep_window(heights, heights_t, r0, c0, sensor_height, rc, ws, o)
    nc = cb - ca
    for r in range(n_rows):
        if r < ra or r >= rb:
            out[r, :] = np.inf
            continue
        q = (r - ra) * nc
        out[r, :ca] = np.inf
        for c in range(ca, cb):
            out[r, c] = o[q + c - ca]
        out[r, cb:] = np.inf


@nb.njit(cache=True, parallel=True)
def _total_sweep(heights, cand, shs, out, n_blocks, rc, sec, masks):
    """g of every candidate into ``out`` (n, M, N); candidate i seen through sector ``sec[i]`` of
    ``masks`` (:func:`sectors_for`; an empty ``sec``: all around). Consecutive candidates on the
    same cell and mount (a cell's azimuths) share one sweep."""
    n = cand.shape[0]
    n_rows, n_cols = heights.shape
    heights_t = transposed(heights)
    for b in nb.prange(n_blocks):
        ws = scratch_buffers(n_rows, n_cols, rc)
        raw = np.empty(window_cells(n_rows, n_cols, rc), dtype=np.float64)
        lo = b * n // n_blocks
        hi = (b + 1) * n // n_blocks
        have = -1  # the candidate whose sweep ``raw`` holds (a cell's azimuths share it)
        for i in range(lo, hi):
            j = sec[i] if sec.shape[0] else -1
            if j < 0:
                sweep_full(heights, heights_t, cand[i, 0], cand[i, 1], shs[i], rc, ws, out[i])
                continue
            r0, c0 = cand[i, 0], cand[i, 1]
            if not (have >= 0 and cand[have, 0] == r0 and cand[have, 1] == c0 and shs[have] == shs[i]):
                sweep_window(heights, heights_t, r0, c0, shs[i], rc, ws, raw)
                have = i
            ra, rb, ca, cb = range_window(n_rows, n_cols, r0, c0, rc)
            out[i, :, :] = np.inf
            cut_copy(raw, out[i], ra, rb, ca, cb, r0, c0, masks, j, 0, 0)


# --------------------------------------------------------------------------------------------
# Directional sensors: a horizontal field of view
# --------------------------------------------------------------------------------------------

#: Slack of the sector test, in degrees: a column centre whose azimuth lies within F/2 + this of
#: the sensor's azimuth is inside (so boundary rays, which rounding may put an ulp out, are in).
SECTOR_SLACK_DEG = 1e-9


def check_fov(fov_deg) -> float:
    """A horizontal field of view in degrees: a finite number in (0, 360]; 360 sees all around."""
    try:
        f = float(fov_deg)
    except (TypeError, ValueError):
        raise ReproError(f"the field of view must be a number of degrees in (0, 360], got {fov_deg!r}") from None
    if not np.isfinite(f) or not 0 < f <= 360:
        raise ReproError(f"the field of view must be a number of degrees in (0, 360], got {fov_deg!r}")
    return f


def check_azimuth(azimuth_deg) -> float:
    """An azimuth in degrees clockwise from north, any finite number, returned in [0, 360)."""
    try:
        a = float(azimuth_deg)
    except (TypeError, ValueError):
        raise ReproError(f"an azimuth must be a number of degrees clockwise from north, got {azimuth_deg!r}") from None
    if not np.isfinite(a):
        raise ReproError(f"an azimuth must be a finite number of degrees clockwise from north, got {azimuth_deg!r}")
    a = a % 360.0
    return 0.0 if a >= 360.0 else a


def azimuth_list(n) -> np.ndarray:
    """``n`` azimuths evenly spaced clockwise from north, the first at 0: (n,) float64 degrees."""
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or not 1 <= int(n) <= 360:
        raise ReproError(f"the number of azimuths must be a whole number from 1 to 360, got {n!r}")
    return np.arange(int(n), dtype=np.float64) * (360.0 / int(n))


def in_sector(drow, dcol, azimuth_deg: float, fov_deg: float):
    """The sector rule, the one definition every kernel uses (through :func:`sector_masks`).

    A column whose centre lies ``drow`` rows south and ``dcol`` columns east of the sensor's
    cell centre (arrays of whole numbers, broadcast) is inside the field of view ``fov_deg``
    centred on ``azimuth_deg`` when its azimuth theta = atan2(dcol, -drow), in degrees clockwise
    from north in [0, 360) (row 0 is north, as in GDAL's angles), satisfies
    ``|((theta - azimuth + 180) mod 360) - 180| <= fov / 2 + SECTOR_SLACK_DEG``: boundary rays are
    inside. The sensor's own cell is always inside, and a field of view of 360 is every cell.
    Returns a bool array."""
    dr = np.asarray(drow, dtype=np.float64)
    dc = np.asarray(dcol, dtype=np.float64)
    f = check_fov(fov_deg)
    if f >= 360.0:
        return np.ones(np.broadcast(dr, dc).shape, dtype=bool)
    a = check_azimuth(azimuth_deg)
    theta = np.degrees(np.arctan2(dc, -dr)) % 360.0
    d = np.abs((theta - a + 180.0) % 360.0 - 180.0)
    return (d <= f / 2.0 + SECTOR_SLACK_DEG) | ((dr == 0) & (dc == 0))


def _half_sides(shape, rc: float) -> tuple[int, int]:
    """Rows and columns a sensor's window reaches on either side (the whole map without a range)."""
    m, n = int(shape[0]), int(shape[1])
    if rc < 0:
        return m - 1, n - 1
    w = int(np.floor(rc * (1.0 + RANGE_SLACK)))
    return min(w, m - 1), min(w, n - 1)


def sector_masks(azimuths_deg, fov_deg: float, shape, rc: float = -1.0) -> np.ndarray:
    """The sector of each azimuth as a mask of offsets from the sensor: (n_az, 2W + 1, 2V + 1)
    uint8, the sensor at (W, V) (W, V: the rows and columns its window reaches, the map's size
    less one without a range), 1 where :func:`in_sector` holds."""
    W, V = _half_sides(shape, rc)
    dr = np.arange(-W, W + 1)[:, None]
    dc = np.arange(-V, V + 1)[None, :]
    az = np.atleast_1d(np.asarray(azimuths_deg, dtype=np.float64))
    out = np.empty((len(az), 2 * W + 1, 2 * V + 1), dtype=np.uint8)
    for j, a in enumerate(az):
        out[j] = in_sector(dr, dc, a, fov_deg)
    return out


#: (per-candidate sector index, masks) for sensors that see all around: every kernel's default
NO_SECTORS = (np.zeros(0, dtype=np.int64), np.ones((1, 1, 1), dtype=np.uint8))


def sectors_for(azimuths, fov_deg: float, shape, rc: float = -1.0):
    """(sec, masks) for the kernels: ``azimuths`` (n,) degrees, one per candidate, NaN for a
    sensor that sees all around; ``sec[i]`` indexes ``masks`` (:func:`sector_masks` of the
    distinct azimuths), -1 for all around. A field of view of 360, or no azimuth at all, gives
    :data:`NO_SECTORS` (the paper's model, bit for bit)."""
    f = check_fov(fov_deg)
    if azimuths is None or f >= 360.0:
        return NO_SECTORS
    az = np.asarray(azimuths, dtype=np.float64).ravel()
    live = ~np.isnan(az)
    if not live.any():
        return NO_SECTORS
    norm = np.array([check_azimuth(a) for a in az[live]])
    uniq, inv = np.unique(norm, return_inverse=True)
    sec = np.full(len(az), -1, dtype=np.int64)
    sec[live] = inv
    return sec, sector_masks(uniq, f, shape, rc)


@nb.njit(cache=True)
def cut_map(g, r0, c0, masks, j):
    """+inf, in place, on the cells of a map-shaped g (M, N) that sector ``j`` of ``masks``
    excludes about a sensor at (r0, c0) (the masks span the sensor's window; beyond it g is
    +inf already)."""
    W = masks.shape[1] // 2
    V = masks.shape[2] // 2
    for r in range(max(r0 - W, 0), min(r0 + W + 1, g.shape[0])):
        for c in range(max(c0 - V, 0), min(c0 + V + 1, g.shape[1])):
            if not masks[j, r - r0 + W, c - c0 + V]:
                g[r, c] = np.inf


@nb.njit(cache=True)
def cut_copy(src, dst, ra, rb, ca, cb, r0, c0, masks, j, gr, gc):
    """Copy a window's g ``src`` (1D, the window rows [ra, rb) by columns [ca, cb), row-major) to
    ``dst`` (2D, g at (r, c) in ``dst[r - gr, c - gc]``) through sector ``j`` of ``masks`` about
    the sensor at (r0, c0): +inf where the sector excludes a cell. ``src`` and ``dst`` may be
    the same buffer (gr = ra, gc = ca, dst its 2D view): each value is read before it is written."""
    W = masks.shape[1] // 2
    V = masks.shape[2] // 2
    nc = cb - ca
    for r in range(ra, rb):
        q = (r - ra) * nc
        mr = r - r0 + W
        for c in range(ca, cb):
            dst[r - gr, c - gc] = src[q + c - ca] if masks[j, mr, c - c0 + V] else np.inf


# --------------------------------------------------------------------------------------------
# R3 reference
# --------------------------------------------------------------------------------------------


@nb.njit(cache=True)
def _r3_target(heights, r0, c0, zo, r1, c1):
    """Horizon height over target (r1, c1): the sight line sampled at every row/column centre line."""
    dr = r1 - r0
    dc = c1 - c0
    n_rows, n_cols = heights.shape
    best = -np.inf  # max over samples of (z - zo) / t, t in (0, 1) the fraction of the way
    adc = abs(dc)
    adr = abs(dr)
    # crossings of column centre lines c = c0 + s * sign(dc), s = 1 .. |dc| - 1
    sc = 1 if dc > 0 else -1
    for s in range(1, adc):
        t = s / adc
        c = c0 + s * sc
        rf = r0 + t * dr
        ri = int(np.floor(rf))
        f = rf - ri
        if f > 0.0 and ri + 1 < n_rows:
            z = heights[ri, c] * (1.0 - f) + heights[ri + 1, c] * f
        else:
            z = heights[ri, c]
        v = (z - zo) / t
        if v > best:
            best = v
    sr = 1 if dr > 0 else -1
    for s in range(1, adr):
        t = s / adr
        r = r0 + s * sr
        cf = c0 + t * dc
        ci = int(np.floor(cf))
        f = cf - ci
        if f > 0.0 and ci + 1 < n_cols:
            z = heights[r, ci] * (1.0 - f) + heights[r, ci + 1] * f
        else:
            z = heights[r, ci]
        v = (z - zo) / t
        if v > best:
            best = v
    return zo + best


@nb.njit(cache=True, parallel=True)
def _total_r3(heights, cand, shs, out):
    n_rows, n_cols = heights.shape
    for i in nb.prange(cand.shape[0]):
        r0, c0 = cand[i, 0], cand[i, 1]
        zo = heights[r0, c0] + shs[i]
        for r1 in range(n_rows):
            for c1 in range(n_cols):
                h = heights[r1, c1]
                if r1 == r0 and c1 == c0:
                    out[i, r1, c1] = h
                else:
                    v = _r3_target(heights, r0, c0, zo, r1, c1)
                    out[i, r1, c1] = v if v > h else h


@nb.njit(cache=True, parallel=True)
def _r3(heights, r0, c0, sensor_height, out):
    n_rows, n_cols = heights.shape
    zo = heights[r0, c0] + sensor_height
    for r1 in nb.prange(n_rows):
        for c1 in range(n_cols):
            h = heights[r1, c1]
            if r1 == r0 and c1 == c0:
                out[r1, c1] = h
                continue
            v = _r3_target(heights, r0, c0, zo, r1, c1)
            out[r1, c1] = v if v > h else h


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def sensor_heights(sensor_height, n: int) -> np.ndarray:
    """Each candidate's sensor height above its cell's surface, (n,) float64, domain units:
    ``sensor_height`` is one number for every candidate or one per candidate (a mount per kind
    of place, e.g. street poles and rooftops). Each must be finite and >= 0."""
    try:
        a = None if isinstance(sensor_height, str) else np.asarray(sensor_height, dtype=np.float64)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim > 1 or (a.ndim == 1 and len(a) != int(n)):
        raise ReproError(f"sensor height must be a number or one number per candidate ({n}), got {sensor_height!r}"[:200])
    if a.size and (not np.all(np.isfinite(a)) or np.any(a < 0)):
        raise ReproError(f"sensor height must be a finite number >= 0, got {sensor_height!r}"[:200])
    return np.ascontiguousarray(np.broadcast_to(a, (int(n),)), dtype=np.float64)


@nb.njit(cache=True, parallel=True)
def _r3_floor(heights, cand, zos, targets, top, out):
    """For each target column, the lowest height any candidate sees over it by R3, clipped to
    ``top``; a scan over the candidates stops once one sees the column from its floor."""
    for j in nb.prange(targets.shape[0]):
        r1, c1 = targets[j, 0], targets[j, 1]
        h = heights[r1, c1]
        best = top
        for i in range(cand.shape[0]):
            r0, c0 = cand[i, 0], cand[i, 1]
            if r0 == r1 and c0 == c1:
                v = h
            else:
                v = _r3_target(heights, r0, c0, zos[i], r1, c1)
                if v < h:
                    v = h
            if v < best:
                best = v
            if best <= h:
                break
        out[j] = best


def r3_ceiling_psi1(heights, candidates, sensor_height=0.0, top: float = 1.0) -> np.ndarray:
    """The street ceiling's Psi_1 by the sight-line reference R3: over each column, the lowest
    height (domain units) that any of ``candidates`` sees by R3, min over x of
    min(max(g_x, heights), top); (M, N) float64.

    Exact, and cheap enough for every street cell of a 128 x 128 map (seconds, not the minutes of
    a full R3 table): a column that holds a candidate is seen from its floor (R3's own rule,
    :func:`repro.engine.viewsheds.viewshed` with ``model="r3"``), and the scan over the candidates
    for any other column stops as soon as one sees it from its floor, so only the columns some
    of the free space of which stays hidden are scanned whole. ``candidates``: (n, 2) cells;
    ``sensor_height``: one mount or one per candidate (domain units)."""
    h = np.ascontiguousarray(np.asarray(heights, dtype=np.float64))
    cand = np.ascontiguousarray(np.asarray(candidates, dtype=np.int64).reshape(-1, 2))
    zos = h[cand[:, 0], cand[:, 1]] + sensor_heights(sensor_height, len(cand))
    out = np.array(h, dtype=np.float64)  # candidate columns: seen from the floor
    held = np.zeros(h.shape, dtype=bool)
    held[cand[:, 0], cand[:, 1]] = True
    targets = np.ascontiguousarray(np.argwhere(~held).astype(np.int64))
    vals = np.empty(len(targets), dtype=np.float64)
    if len(targets) and len(cand):
        _r3_floor(h, cand, zos, targets, float(top), vals)
    elif len(targets):
        vals[:] = top
    out[targets[:, 0], targets[:, 1]] = vals
    return np.minimum(out, top)



def kind_mounts(spec: dict, heights, cells) -> np.ndarray:
    """A mount per kind of place, ``{"street": s, "roof": r}`` (a kind left out takes the other's),
    as each cell's: (n,) float64, ``roof`` where ``heights[cell] > 0``, else ``street``."""
    kinds = set(spec)
    if not kinds or not kinds <= {"street", "roof"}:
        raise ReproError(f"a mount per kind of place takes the kinds 'street' and 'roof', got {sorted(kinds)}")
    for kind, v in spec.items():
        if not (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
                and np.isfinite(v) and v >= 0):
            raise ReproError(f"the {kind} mount must be a finite number >= 0, got {v!r}")
    street = float(spec.get("street", spec.get("roof")))
    roof = float(spec.get("roof", street))
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    return np.where(np.asarray(heights)[c[:, 0], c[:, 1]] > 0, roof, street).astype(np.float64)


def range_cells(max_range, shape) -> float:
    """A horizontal range in domain units as a number of cells (``max_range * max(M, N)``, since
    ``dx = 1 / max(M, N)``), -1.0 for no range: ``None``, or a range at least the map's diagonal,
    which every cell is within (so results are bit for bit those without a range)."""
    if max_range is None:
        return -1.0
    try:
        v = float(max_range)
    except (TypeError, ValueError):
        raise ReproError(f"the range must be a number > 0, got {max_range!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise ReproError(f"the range must be a finite number > 0 (a horizontal distance), got {max_range!r}")
    m, n = int(shape[0]), int(shape[1])
    rc = v * max(m, n)
    return -1.0 if rc * rc >= (m - 1) ** 2 + (n - 1) ** 2 else rc


def viewshed(heights, sensor, sensor_height: float = 0.0, model: str = "sweep", max_range=None,
             azimuth_deg=None, fov_deg: float = 360.0) -> np.ndarray:
    """g for one sensor.

    Parameters
    ----------
    heights : (M, N) float array
        Obstacle tops, >= 0, domain units.
    sensor : (row, col)
        The sensor's cell; it stands at the cell centre, ``sensor_height`` above ``heights[sensor]``.
    sensor_height : float
        Height of the sensor above the obstacle top of its cell, domain units (default 0).
    model : {"sweep", "r3"}
        ``"sweep"``: Wang-Robinson-White Edge sweep (GDAL-exact); ``"r3"``: the sight-line reference.
    max_range : float, optional
        Horizontal range in domain units: a cell whose centre is farther from the sensor's is
        never seen (g = +inf there), as ``gdal_viewshed -md`` measures it. None: no range.
    azimuth_deg, fov_deg : float, optional
        A directional sensor: it looks towards ``azimuth_deg`` (degrees clockwise from north)
        with a horizontal field of view of ``fov_deg`` degrees; a column outside the sector
        (:func:`in_sector`) is never seen (g = +inf there), the rest is unchanged (occlusion does
        not depend on where the sensor looks). ``fov_deg`` 360 (default) sees all around.

    Returns
    -------
    g : (M, N) float64 array
        Lowest visible absolute height over each cell centre, ``g >= heights`` (+inf out of range
        or out of the field of view).
    """
    h = as_heights(heights)
    r0, c0 = as_sensor(h, sensor)
    sh = float(sensor_height)
    if not np.isfinite(sh) or sh < 0:
        raise ReproError(f"sensor height must be a finite number >= 0, got {sensor_height!r}")
    rc = range_cells(max_range, h.shape)
    out = np.empty(h.shape, dtype=np.float64)
    if model == "sweep":
        sweep_full(h, transposed(h), r0, c0, sh, rc, scratch_buffers(h.shape[0], h.shape[1], rc), out)
    elif model == "r3":
        _r3(h, r0, c0, sh, out)
        if rc >= 0:
            rr, cc = np.ogrid[: h.shape[0], : h.shape[1]]
            out[(rr - r0) ** 2 + (cc - c0) ** 2 > rc * rc * (1 + RANGE_SLACK)] = np.inf
    else:
        raise ReproError(f"visibility model must be 'sweep' or 'r3', got {model!r}")
    cut_sector(out, r0, c0, azimuth_deg, fov_deg)
    return out


def cut_sector(g, r0: int, c0: int, azimuth_deg, fov_deg: float = 360.0):
    """Set g (M, N) to +inf, in place, outside the field of view ``fov_deg`` about ``azimuth_deg``
    of a sensor at (r0, c0) (:func:`in_sector`); nothing for 360. Returns g."""
    f = check_fov(fov_deg)
    if f >= 360.0:
        return g
    if azimuth_deg is None:
        raise ReproError(f"a field of view of {f:g} degrees needs an azimuth (where the sensor looks)")
    rr, cc = np.ogrid[: g.shape[-2], : g.shape[-1]]
    g[..., ~in_sector(rr - r0, cc - c0, azimuth_deg, f)] = np.inf
    return g


def viewshed_r3(heights, sensor, sensor_height: float = 0.0) -> np.ndarray:
    """The R3 reference viewshed; see :func:`viewshed` with ``model="r3"``."""
    return viewshed(heights, sensor, sensor_height, model="r3")


def block_count(n: int) -> int:
    return max(1, min(n, 8 * nb.get_num_threads()))


def total_viewshed(heights, candidates, sensor_height: float = 0.0, out: np.ndarray | None = None,
                   model: str = "sweep", max_range=None, azimuths=None, fov_deg: float = 360.0) -> np.ndarray:
    """g of every candidate at once, as a float32 table (``model``: "sweep", or "r3", O(M^3) each).

    Parameters
    ----------
    heights : (M, N) float array
    candidates : (n, 2) int array of (row, col), e.g. from :func:`candidate_cells`
    sensor_height : float
    out : optional (n, M, N) float32 C-contiguous array to write into (e.g. a memmap)
    max_range : optional horizontal range in domain units (see :func:`viewshed`; sweep only)
    azimuths, fov_deg : optional (n,) azimuths in degrees, one per candidate (NaN: all around),
        and the field of view of every candidate (see :func:`viewshed`)

    Returns
    -------
    table : (n, M, N) float32 array; ``table[i]`` is g of ``candidates[i]`` rounded to float32.
        At 128 x 128 with about 14,000 street cells this is about 0.9 GB.
    """
    h = as_heights(heights)
    cand = as_candidates(h, candidates)
    sh = sensor_heights(sensor_height, len(cand))
    if model not in ("sweep", "r3"):
        raise ReproError(f"visibility model must be 'sweep' or 'r3', got {model!r}")
    shape = (len(cand),) + h.shape
    if out is None:
        try:
            out = np.empty(shape, dtype=np.float32)
        except MemoryError:
            raise ReproError(
                f"a g table of {table_nbytes(h.shape, len(cand)) / 2**30:.1f} GiB does not fit in memory; "
                "use the streamed path (iter_viewsheds or the streamed gain kernels)"
            ) from None
    elif out.shape != shape or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ReproError(f"out must be a C-contiguous float32 array of shape {shape}")
    rc = range_cells(max_range, h.shape)
    if rc >= 0 and model != "sweep":
        raise ReproError("a range goes with the sweep model only in total_viewshed; use viewshed(..., model='r3')")
    sec, masks = sectors_for(azimuths, fov_deg, h.shape, rc)
    if sec.shape[0] and len(sec) != len(cand):
        raise ReproError(f"need one azimuth per candidate ({len(cand)}), got {len(sec)}")
    if len(cand):
        if model == "sweep":
            _total_sweep(h, cand, sh, out, block_count(len(cand)), rc, sec, masks)
        else:
            _total_r3(h, cand, sh, out)
            for i in np.flatnonzero(sec >= 0):
                cut_sector(out[i], cand[i, 0], cand[i, 1], float(np.asarray(azimuths, dtype=np.float64).ravel()[i]),
                           fov_deg)
    return out


def iter_viewsheds(heights, candidates, sensor_height: float = 0.0, chunk: int = 256, max_range=None,
                   azimuths=None, fov_deg: float = 360.0):
    """Stream g for many candidates, ``chunk`` at a time, reusing one float32 buffer
    (``max_range``, ``azimuths``, ``fov_deg``: see :func:`total_viewshed`).

    Yields ``(start, block)`` where ``block[j]`` is g of ``candidates[start + j]``; the buffer is
    overwritten by the next chunk, so reduce or copy it before advancing.
    """
    h = as_heights(heights)
    cand = as_candidates(h, candidates)
    if chunk < 1:
        raise ReproError(f"chunk must be >= 1, got {chunk}")
    rc = range_cells(max_range, h.shape)
    shs = sensor_heights(sensor_height, len(cand))
    sec, masks = sectors_for(azimuths, fov_deg, h.shape, rc)
    if sec.shape[0] and len(sec) != len(cand):
        raise ReproError(f"need one azimuth per candidate ({len(cand)}), got {len(sec)}")
    buf = np.empty((min(chunk, max(len(cand), 1)),) + h.shape, dtype=np.float32)
    for start in range(0, len(cand), chunk):
        part = cand[start : start + chunk]
        block = buf[: len(part)]
        _total_sweep(h, part, shs[start : start + chunk], block, block_count(len(part)), rc,
                     sec[start : start + chunk] if sec.shape[0] else sec, masks)
        yield start, block


# --------------------------------------------------------------------------------------------
# 2D: exact segment / cell test
# --------------------------------------------------------------------------------------------


@nb.njit(cache=True)
def _segment_blocked(obst, a0, a1, b0, b1, transposed):
    """Does the segment between centres (a0, a1) -> (b0, b1) meet a closed obstacle square?

    Coordinates are (major, minor) with |b0 - a0| >= |b1 - a1| and b0 > a0; cell (i, j) is the
    square [i - 1/2, i + 1/2] x [j - 1/2, j + 1/2]. Exact integer arithmetic: along the major axis
    the minor coordinate is m(x) = a1 + (x - a0) * d1 / d0; every test is scaled by 2 * d0.
    """
    d0 = b0 - a0
    d1 = b1 - a1
    for i in range(a0, b0 + 1):
        # the part of the segment inside the major slab [i - 1/2, i + 1/2], in doubled coordinates
        x2lo = max(2 * i - 1, 2 * a0)
        x2hi = min(2 * i + 1, 2 * b0)
        # minor coordinate scaled by 2 * d0: M(x2) = 2*d0*a1 + (x2 - 2*a0) * d1
        m_lo = 2 * d0 * a1 + (x2lo - 2 * a0) * d1
        m_hi = 2 * d0 * a1 + (x2hi - 2 * a0) * d1
        if m_lo > m_hi:
            m_lo, m_hi = m_hi, m_lo
        # rows j whose closed interval [j - 1/2, j + 1/2] meets [m_lo, m_hi] / (2 d0):
        # (2j - 1) d0 <= m_hi and (2j + 1) d0 >= m_lo
        j_lo = -((-(m_lo - d0)) // (2 * d0))  # ceil((m_lo - d0) / (2 d0))
        j_hi = (m_hi + d0) // (2 * d0)  # floor((m_hi + d0) / (2 d0))
        for j in range(j_lo, j_hi + 1):
            if transposed:
                if 0 <= j < obst.shape[0] and 0 <= i < obst.shape[1] and obst[j, i]:
                    return True
            else:
                if 0 <= i < obst.shape[0] and 0 <= j < obst.shape[1] and obst[i, j]:
                    return True
    return False


@nb.njit(cache=True, parallel=True)
def _vis2d(obst, r0, c0, out):
    n_rows, n_cols = obst.shape
    for r in nb.prange(n_rows):
        for c in range(n_cols):
            if obst[r, c]:
                out[r, c] = False
                continue
            dr = r - r0
            dc = c - c0
            if dr == 0 and dc == 0:
                out[r, c] = True
            elif abs(dr) >= abs(dc):
                if dr > 0:
                    out[r, c] = not _segment_blocked(obst, r0, c0, r, c, False)
                else:
                    out[r, c] = not _segment_blocked(obst, r, c, r0, c0, False)
            else:
                if dc > 0:
                    out[r, c] = not _segment_blocked(obst, c0, r0, c, r, True)
                else:
                    out[r, c] = not _segment_blocked(obst, c, r, c0, r0, True)


def visibility_2d(obstacles, sensor) -> np.ndarray:
    """phi_x on a 2D obstacle grid: which free cells the sensor sees.

    Parameters
    ----------
    obstacles : (M, N) bool array, True = obstacle
    sensor : (row, col) of a free cell

    Returns
    -------
    (M, N) bool array: True where the segment between the two cell centres meets no obstacle cell
    (cells are closed squares, so a sight line through the corner between two obstacles is
    blocked). Obstacle cells are never visible.
    """
    obst = np.asarray(obstacles)
    if obst.ndim != 2:
        raise ReproError(f"obstacles must be a 2D boolean grid, got {obst.ndim} dimension(s)")
    obst = np.ascontiguousarray(obst, dtype=np.bool_)
    r0, c0 = as_sensor(obst, sensor)
    if obst[r0, c0]:
        raise ReproError(f"sensor ({r0}, {c0}) stands in an obstacle; pick a free cell")
    out = np.empty(obst.shape, dtype=np.bool_)
    _vis2d(obst, r0, c0, out)
    return out


# --------------------------------------------------------------------------------------------
# Accuracy of the sweep against R3
# --------------------------------------------------------------------------------------------


def sweep_vs_r3(heights, sensors, sensor_height: float = 0.0, top: float = 1.0) -> dict:
    """How much visible volume the sweep gains or loses against the R3 reference, per sensor.

    Parameters
    ----------
    heights : (M, N) float array
    sensors : (n, 2) int array
    sensor_height, top : floats, domain units

    Returns
    -------
    dict of float64 (n,) arrays, volumes in domain units (dx = 1 / max(M, N)):
    ``sweep`` and ``r3`` (volume each model sees), ``gained`` (seen by the sweep, hidden in R3),
    ``lost`` (seen in R3, hidden by the sweep). ``sweep - r3 == gained - lost``.
    """
    h = as_heights(heights)
    cand = as_candidates(h, sensors)
    area = (1.0 / max(h.shape)) ** 2
    out = {key: np.empty(len(cand)) for key in ("sweep", "r3", "gained", "lost")}
    for i, s in enumerate(cand):
        gs = np.minimum(viewshed(h, s, sensor_height), top)
        gr = np.minimum(viewshed_r3(h, s, sensor_height), top)
        out["sweep"][i] = area * np.sum(top - gs)
        out["r3"][i] = area * np.sum(top - gr)
        out["gained"][i] = area * np.sum(np.maximum(gr - gs, 0.0))
        out["lost"][i] = area * np.sum(np.maximum(gs - gr, 0.0))
    return out
