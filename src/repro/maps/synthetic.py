"""Seeded synthetic building-footprint masks resembling the Massachusetts Buildings dataset.

The Massachusetts Buildings dataset (V. Mnih, PhD thesis, 2013) consists of 1500 x 1500 px
binary masks at 1 m per pixel covering Boston and its suburbs. This module draws masks from a
procedural *world* model defined in metres on an infinite plane, and returns the window of
that world seen from a random offset. Because every random quantity is a function of world
position (and of the seed), the model is stationary and has a fixed physical scale: the
``size x size`` mask returned for a seed is exactly the top-left ``size x size`` window of the
mask returned for any larger size with the same seed, and it is distributed like a random
``size x size`` crop of a large tile.

The world model
---------------
* **Open land** (fields, water, parks, rail yards): a smooth Gaussian random field
  (sum of random-phase plane waves, correlation length a few hundred metres) thresholded so
  that about 30 % of the plane is open; no structure has its centre in open land.
* **Districts**: Voronoi cells of a Poisson-like point set (one point per 420 m cell, uniform
  in the cell). Each district has its own street orientation, street width, block length,
  lot width and depth, house-size ranges and a smooth coordinate warp that makes its streets
  curve. Districts are of three kinds: suburban detached houses (most), dense residential
  (narrow lots, triple-deckers) and large buildings (apartments, commercial, industrial).
* **Blocks and lots**: in warped district coordinates ``(u, v)`` streets run along ``u`` and
  cross streets along ``v``; each block holds two rows of lots back to back, each lot faces a
  street. A lot holds at most one house (random width, depth, setback and side offset, drawn
  by hashing the lot id with the seed) and sometimes a small garage or shed at its back.
* **District boundaries**: a structure is kept only if its centre lies in its own district's
  Voronoi cell at least its own (world) radius plus a slack away from the boundary, so
  structures of neighbouring districts never overlap or touch; the margin leaves a road-like
  gap along district boundaries.

All random decisions below the level of the seed are made with a vectorised splitmix64 hash
of integer ids (district cell, block, row, lot) keyed by the seed, so that they do not
depend on the window.
"""

from __future__ import annotations

from statistics import NormalDist

import numpy as np

from repro.base.errors import ReproError

__all__ = ["synthetic_mask", "MIN_SIZE", "MAX_SIZE"]

MIN_SIZE = 32
MAX_SIZE = 2048

# ---------------------------------------------------------------------------------------------
# Model constants (metres unless stated)
# ---------------------------------------------------------------------------------------------
_WORLD_EXTENT = 1.0e5  # the window's origin is uniform in [0, _WORLD_EXTENT)^2
_DISTRICT_CELL = 420.0  # one Voronoi seed per cell of this size
_NODE = 4.0  # spacing of the world-aligned lattice that stores the Voronoi labels
_FIELD_NODE = 16.0  # spacing of the world-aligned lattice that stores the open-land field
_PAD = 64.0  # margin around the window covered by both lattices (> largest world radius)
_OWN_SLACK = 6.0  # extra Voronoi margin; must exceed sqrt(2) * _NODE (lattice label error)
_P_ROW_EMPTY = 0.04  # share of block sides without buildings (schools, playgrounds, lots)
_FIELD_WAVES = 64  # plane waves in the open-land field
_FIELD_LENGTH = 230.0  # length scale of the open-land field (1/|k| median)
_OPEN_FRACTION = 0.30  # share of the plane that is open land
_CHUNK = 1 << 17  # pixels processed at a time

# District kinds: (probability, parameter ranges). Ranges are (lo, hi) of uniform draws.
# lot_w: nominal lot width along the street; lot_d: lot depth from the street;
# street: street width (right of way without houses); block: block length along u;
# hw / hd: house width (along the street) / depth; sb: setback from the street;
# p_house: probability a lot has a house; p_garage: probability of a garage or shed.
_KINDS = (
    dict(
        name="suburban",
        prob=0.62,
        lot_w=(15.0, 21.0),
        lot_d=(22.0, 32.0),
        street=(8.0, 12.0),
        block=(140.0, 260.0),
        hw=(8.0, 17.5),
        hd=(7.5, 15.0),
        sb=(3.0, 9.0),
        p_house=(0.78, 0.95),
        p_garage=0.22,
        big=0.09,
    ),
    dict(
        name="dense",
        prob=0.25,
        lot_w=(10.0, 13.5),
        lot_d=(19.0, 26.0),
        street=(8.0, 11.0),
        block=(90.0, 180.0),
        hw=(6.5, 11.0),
        hd=(9.0, 17.0),
        sb=(2.0, 5.0),
        p_house=(0.78, 0.95),
        p_garage=0.12,
        big=0.06,
    ),
    dict(
        name="large",
        prob=0.13,
        lot_w=(24.0, 44.0),
        lot_d=(28.0, 44.0),
        street=(10.0, 16.0),
        block=(110.0, 220.0),
        hw=(12.0, 40.0),
        hd=(11.0, 32.0),
        sb=(2.0, 6.0),
        p_house=(0.80, 0.95),
        p_garage=0.10,
        big=0.0,
    ),
)

# ---------------------------------------------------------------------------------------------
# Hashing
# ---------------------------------------------------------------------------------------------
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_P = tuple(
    np.uint64(c)
    for c in (
        0x8CB92BA72F3D8DD7,
        0xD6E8FEB86659FD93,
        0xA0761D6478BD642F,
        0xE7037ED1A0B428DB,
        0x8EBC6AF09C88C6E3,
        0x589965CC75374CC3,
    )
)


def _mix(z: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser on a uint64 array (wrap-around arithmetic)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def _hash(key: np.uint64, *ids: np.ndarray) -> np.ndarray:
    """Hash integer id arrays (any int dtype, broadcastable) with ``key`` into uint64."""
    h = np.asarray(key, dtype=np.uint64)
    for i, a in enumerate(ids):
        h = _mix(h ^ (np.asarray(a).astype(np.int64).astype(np.uint64) * _P[i % len(_P)]))
    return h


def _uniform(h: np.ndarray, stream: int) -> np.ndarray:
    """Uniform [0, 1) float64 from hash ``h`` and stream number ``stream``."""
    z = _mix(h + np.uint64(((stream + 1) * 0x9E3779B97F4A7C15) % 2**64))
    return (z >> _S11).astype(np.float64) * (1.0 / 9007199254740992.0)


def _lerp(u: np.ndarray, lo_hi: tuple[float, float]) -> np.ndarray:
    return lo_hi[0] + u * (lo_hi[1] - lo_hi[0])


# ---------------------------------------------------------------------------------------------
# World pieces
# ---------------------------------------------------------------------------------------------
def _districts(key: np.uint64, cx: np.ndarray, cy: np.ndarray) -> dict[str, np.ndarray]:
    """Parameters of the districts seeded in cells ``(cx, cy)`` (1-D int arrays)."""
    h = _hash(key, cx, cy, np.full_like(cx, 7))
    u = [_uniform(h, i) for i in range(16)]
    n = cx.size
    d: dict[str, np.ndarray] = {}
    d["sx"] = (cx + u[0]) * _DISTRICT_CELL
    d["sy"] = (cy + u[1]) * _DISTRICT_CELL
    probs = np.cumsum([k["prob"] for k in _KINDS])
    kind = np.searchsorted(probs / probs[-1], u[2], side="right")
    kind = np.minimum(kind, len(_KINDS) - 1)
    d["kind"] = kind
    theta = u[3] * np.pi
    d["cos"] = np.cos(theta)
    d["sin"] = np.sin(theta)
    names = ("lot_w", "lot_d", "street", "block", "p_house")
    for j, name in enumerate(names):
        lo = np.array([k[name][0] for k in _KINDS])[kind]
        hi = np.array([k[name][1] for k in _KINDS])[kind]
        d[name] = lo + u[4 + j] * (hi - lo)
    for name in ("hw", "hd", "sb"):
        d[name + "_lo"] = np.array([k[name][0] for k in _KINDS])[kind]
        d[name + "_hi"] = np.array([k[name][1] for k in _KINDS])[kind]
    d["p_garage"] = np.array([k["p_garage"] for k in _KINDS])[kind]
    d["big"] = np.array([k["big"] for k in _KINDS])[kind]
    d["bu"] = d["block"]
    d["bv"] = d["street"] + 2.0 * d["lot_d"]
    # Warp: v_w = v + a1 sin(k1 u + p1); u_w = u + a2 sin(k2 v_w + p2). 40% straight grids.
    curved = u[9] < 0.6
    slope1 = np.where(curved, _lerp(u[10], (0.08, 0.3)), 0.0)
    slope2 = np.where(curved, _lerp(u[11], (0.0, 0.2)), 0.0)
    lam1 = _lerp(u[12], (250.0, 700.0))
    lam2 = _lerp(u[13], (300.0, 800.0))
    d["k1"] = 2.0 * np.pi / lam1
    d["k2"] = 2.0 * np.pi / lam2
    d["a1"] = slope1 / d["k1"]
    d["a2"] = slope2 / d["k2"]
    d["p1"] = u[14] * 2.0 * np.pi
    d["p2"] = u[15] * 2.0 * np.pi
    # world distance <= stretch * warped distance
    d["stretch"] = (1.0 + slope1) * (1.0 + slope2)
    d["p_row_empty"] = np.full(n, _P_ROW_EMPTY)
    d["cx"] = cx
    d["cy"] = cy
    return d


def _voronoi(
    key: np.uint64, gx: np.ndarray, gy: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray], int, int, int]:
    """Nearest-district labels on the lattice ``gx`` (columns) x ``gy`` (rows), world metres.

    Returns ``(label, districts, cx0, cy0, ncx)``: ``label`` (int64, lattice shape) indexes
    the table ``districts`` of the cells ``cx0 ..``, ``cy0 ..`` (row-major, ``ncx`` columns),
    which extends three cells beyond the lattice so that 5 x 5 neighbourhoods stay inside it.
    """
    cx0 = int(np.floor(gx[0] / _DISTRICT_CELL)) - 3
    cx1 = int(np.floor(gx[-1] / _DISTRICT_CELL)) + 3
    cy0 = int(np.floor(gy[0] / _DISTRICT_CELL)) - 3
    cy1 = int(np.floor(gy[-1] / _DISTRICT_CELL)) + 3
    ccx, ccy = np.meshgrid(np.arange(cx0, cx1 + 1), np.arange(cy0, cy1 + 1))
    dist = _districts(key, ccx.ravel(), ccy.ravel())
    ncx = cx1 - cx0 + 1
    ix = np.floor(gx / _DISTRICT_CELL).astype(np.int64) - cx0
    iy = np.floor(gy / _DISTRICT_CELL).astype(np.int64) - cy0
    best = np.full((gy.size, gx.size), np.inf)
    label = np.zeros((gy.size, gx.size), dtype=np.int64)
    for oy in range(-2, 3):
        for ox in range(-2, 3):
            idx = (iy[:, None] + oy) * ncx + (ix[None, :] + ox)
            d2 = (gx[None, :] - dist["sx"][idx]) ** 2 + (gy[:, None] - dist["sy"][idx]) ** 2
            closer = d2 < best
            label = np.where(closer, idx, label)
            best = np.where(closer, d2, best)
    return label, dist, cx0, cy0, ncx


def _gap(
    x: np.ndarray, y: np.ndarray, dist: dict[str, np.ndarray], cx0: int, cy0: int, ncx: int
) -> tuple[np.ndarray, np.ndarray]:
    """Exact nearest district (table index) at points ``x``, ``y`` and the distance gap.

    The gap is (distance to the second-nearest seed) - (distance to the nearest seed), metres.
    Uniform seeds in square cells: the nearest seed always lies in the 5 x 5 cell block.
    """
    ix = np.floor(x / _DISTRICT_CELL).astype(np.int64) - cx0
    iy = np.floor(y / _DISTRICT_CELL).astype(np.int64) - cy0
    nrow = dist["sx"].size // ncx
    ix = np.clip(ix, 2, ncx - 3)
    iy = np.clip(iy, 2, nrow - 3)
    best = np.full(x.shape, np.inf)
    second = np.full(x.shape, np.inf)
    label = np.zeros(x.shape, dtype=np.int64)
    for oy in range(-2, 3):
        for ox in range(-2, 3):
            idx = (iy + oy) * ncx + (ix + ox)
            d2 = (x - dist["sx"][idx]) ** 2 + (y - dist["sy"][idx]) ** 2
            closer = d2 < best
            second = np.where(closer, best, np.minimum(second, d2))
            label = np.where(closer, idx, label)
            best = np.where(closer, d2, best)
    return label, np.sqrt(second) - np.sqrt(best)


def _open_field(rng: np.random.Generator, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Unit-variance smooth Gaussian-like random field on the lattice, world metres."""
    kmag = rng.gamma(shape=4.0, scale=0.25, size=_FIELD_WAVES) / _FIELD_LENGTH
    ang = rng.uniform(0.0, 2.0 * np.pi, _FIELD_WAVES)
    phase = rng.uniform(0.0, 2.0 * np.pi, _FIELD_WAVES)
    kx = kmag * np.cos(ang)
    ky = kmag * np.sin(ang)
    f = np.zeros((gy.size, gx.size))
    for i in range(_FIELD_WAVES):
        f += np.cos((kx[i] * gx)[None, :] + (ky[i] * gy)[:, None] + phase[i])
    return f * np.sqrt(2.0 / _FIELD_WAVES)


def _open_threshold() -> float:
    """Field level below which land is open (normal quantile of _OPEN_FRACTION)."""
    return NormalDist().inv_cdf(_OPEN_FRACTION)


# ---------------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------------
def synthetic_mask(size: int, seed: int) -> np.ndarray:
    """Synthetic urban building-footprint mask resembling a Massachusetts Buildings tile.

    Boolean (size, size) footprint mask at 1 m per pixel; True = building.

    The mask is a window onto a stationary procedural world defined in metres (streets,
    blocks, lots, detached houses, some larger buildings, open land). The window's origin
    is drawn from the seed, so ``synthetic_mask(size, seed)`` is distributed like a random
    ``size x size`` crop of a large tile, and it equals
    ``synthetic_mask(bigger, seed)[:size, :size]`` for any ``bigger >= size``.

    Parameters
    ----------
    size : int
        Side of the square mask in pixels (1 pixel = 1 m), in [32, 2048].
    seed : int
        Non-negative seed for ``numpy.random.default_rng`` (no global RNG state is used);
        the same ``(size, seed)`` gives a bit-identical mask.

    Returns
    -------
    mask : (size, size) ndarray of bool
        Row ``i``, column ``j`` is the 1 m x 1 m ground cell at ``i`` m south and ``j`` m
        east of the window's origin; ``True`` where a building footprint covers its centre.

    Raises
    ------
    ReproError
        If ``size`` is not an int in [32, 2048].

    Notes
    -----
    Calibrated against two real tiles of the dataset (building fraction 0.124 and 0.151,
    median building area 113-136 m^2, sqrt-area p10 / p50 / p90 about 7 / 11 / 14 m). Measured
    on seeds 0-5 at 1500 x 1500: tile building fraction 0.09-0.20 (mean 0.14); buildings
    (4-connected components) of median area about 120 m^2, sqrt-area p10 / p50 / p90 about
    7.2 / 10.9 / 14.4 m; in 128 x 128 windows a median building fraction about 0.15, p90
    about 0.25, about 20 % of windows without buildings, and about 20 buildings per window.

    Examples
    --------
    >>> m = synthetic_mask(512, seed=7)
    >>> m.shape, m.dtype
    ((512, 512), dtype('bool'))
    >>> bool((synthetic_mask(128, seed=7) == m[:128, :128]).all())
    True
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise ReproError(f"size must be an int in [{MIN_SIZE}, {MAX_SIZE}], got {size!r}")
    size = int(size)
    if not MIN_SIZE <= size <= MAX_SIZE:
        raise ReproError(f"size must be an int in [{MIN_SIZE}, {MAX_SIZE}], got {size}")
    if isinstance(seed, bool) or (isinstance(seed, (int, np.integer)) and seed < 0):
        raise ReproError(f"seed must be a whole number >= 0, got {seed!r}")

    rng = np.random.default_rng(seed)
    key = np.uint64(rng.integers(0, 2**63, dtype=np.int64))
    x0, y0 = rng.uniform(0.0, _WORLD_EXTENT, size=2)

    # World-aligned lattices covering the window plus a margin.
    def lattice(origin: float, step: float) -> np.ndarray:
        i0 = int(np.floor((origin - _PAD) / step))
        i1 = int(np.ceil((origin + size + _PAD) / step))
        return np.arange(i0, i1 + 1) * step

    vgx, vgy = lattice(x0, _NODE), lattice(y0, _NODE)
    label, dist, cx0, cy0, ncx = _voronoi(key, vgx, vgy)
    fgx, fgy = lattice(x0, _FIELD_NODE), lattice(y0, _FIELD_NODE)
    field = _open_field(rng, fgx, fgy)

    level = _open_threshold()
    # Pixel centres in world metres and the district each pixel is drawn from; rows are
    # processed in chunks (results do not depend on the chunking: all work is per pixel).
    xs = x0 + np.arange(size, dtype=np.float64)
    ys = y0 + np.arange(size, dtype=np.float64)
    jx = np.round((xs - vgx[0]) / _NODE).astype(np.int64)
    jy = np.round((ys - vgy[0]) / _NODE).astype(np.int64)
    mask = np.zeros((size, size), dtype=bool)
    rows = max(1, _CHUNK // size)
    for r0 in range(0, size, rows):
        r1 = min(size, r0 + rows)
        dl = label[jy[r0:r1, None], jx[None, :]].ravel()
        X = np.broadcast_to(xs[None, :], (r1 - r0, size)).ravel()
        Y = np.broadcast_to(ys[r0:r1, None], (r1 - r0, size)).ravel()
        hit, xc, yc, dc, radius = _structures(X, Y, dl, dist, key)
        if hit.size == 0:
            continue
        # A structure is kept if its centre lies in its own district by a margin of twice its
        # (world) radius plus slack -- so structures of neighbouring districts never overlap,
        # and every pixel of a kept structure has that district as its lattice label -- and
        # if its centre is not on open land.
        near, gap = _gap(xc, yc, dist, cx0, cy0, ncx)
        keep = (near == dc) & (gap > 2.0 * radius * dist["stretch"][dc] + _OWN_SLACK)
        keep &= _bilinear(field, fgx, fgy, xc, yc) >= level
        mask[r0:r1].ravel()[hit[keep]] = True
    return mask.reshape(size, size)


def _bilinear(
    f: np.ndarray, gx: np.ndarray, gy: np.ndarray, x: np.ndarray, y: np.ndarray
) -> np.ndarray:
    """Bilinear interpolation of lattice values ``f`` (rows ``gy``, columns ``gx``) at x, y."""
    fx = np.clip((x - gx[0]) / (gx[1] - gx[0]), 0.0, gx.size - 1.000001)
    fy = np.clip((y - gy[0]) / (gy[1] - gy[0]), 0.0, gy.size - 1.000001)
    ix = np.floor(fx).astype(np.int64)
    iy = np.floor(fy).astype(np.int64)
    tx = fx - ix
    ty = fy - iy
    return (f[iy, ix] * (1.0 - tx) + f[iy, ix + 1] * tx) * (1.0 - ty) + (
        f[iy + 1, ix] * (1.0 - tx) + f[iy + 1, ix + 1] * tx
    ) * ty


def _structures(
    X: np.ndarray, Y: np.ndarray, dl: np.ndarray, dist: dict[str, np.ndarray], key: np.uint64
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Candidate structure pixels of district layouts.

    For pixels at world ``X``, ``Y`` (flat float arrays, metres) drawn from districts ``dl``
    (table indices), returns ``(hit, xc, yc, dc, radius)``: the flat indices of pixels inside
    a house or garage of their district's layout, and for each such pixel the world centre of
    that structure, its district and its radius (half diagonal in warped metres). All pixels
    of one structure get bit-identical centres, since these depend on integer lot ids only.
    """
    take = ("sx", "sy", "cos", "sin", "a1", "k1", "p1", "a2", "k2", "p2", "bu", "bv", "street")
    g = {k: dist[k][dl] for k in take}
    dx = X - g["sx"]
    dy = Y - g["sy"]
    u = g["cos"] * dx + g["sin"] * dy
    v = g["cos"] * dy - g["sin"] * dx
    vw = v + g["a1"] * np.sin(g["k1"] * u + g["p1"])
    uw = u + g["a2"] * np.sin(g["k2"] * vw + g["p2"])
    iu = np.floor(uw / g["bu"])
    ur = uw - iu * g["bu"]
    iv = np.floor(vw / g["bv"])
    vr = vw - iv * g["bv"]
    # Drop street pixels: streets along u at vr < ws, cross streets at ur < ws.
    idx = np.flatnonzero((ur >= g["street"]) & (vr >= g["street"]))
    dl = dl[idx]
    ur, vr, iu, iv = ur[idx], vr[idx], iu[idx], iv[idx]
    ws = g["street"][idx]
    bu, bv = g["bu"][idx], g["bv"][idx]
    ld = dist["lot_d"][dl]
    row = (vr >= ws + ld).astype(np.int64)  # 0: faces the street below, 1: the one above
    b = np.where(row == 1, bv - vr, vr - ws)  # distance from the street edge
    cx, cy = dist["cx"][dl], dist["cy"][dl]

    # Per block side ("row"): number of lots (so lots do not line up across rows), setback.
    hrow = _hash(key, cx, cy, iu, iv, row)
    usable = bu - ws
    nominal = dist["lot_w"][dl] * (0.85 + 0.3 * _uniform(hrow, 0))
    lw = usable / np.maximum(np.round(usable / nominal), 1.0)
    sb_lo, sb_hi = dist["sb_lo"][dl], dist["sb_hi"][dl]
    sb_row = sb_lo + _uniform(hrow, 1) * (sb_hi - sb_lo)
    row_ok = _uniform(hrow, 2) >= dist["p_row_empty"][dl]
    k = np.floor((ur - ws) / lw)
    a = ur - ws - k * lw  # distance along the street from the lot's left edge

    hlot = _hash(key, cx, cy, iu, iv, row, k)
    present = row_ok & (_uniform(hlot, 0) < dist["p_house"][dl])
    hw_lo, hw_hi = dist["hw_lo"][dl], dist["hw_hi"][dl]
    hd_lo, hd_hi = dist["hd_lo"][dl], dist["hd_hi"][dl]
    big = _uniform(hlot, 6) < dist["big"][dl]  # oversized house / small apartment block
    hw = np.minimum(hw_lo + _uniform(hlot, 1) * (hw_hi - hw_lo), lw - 2.0)
    hw = np.where(big, (0.75 + 0.25 * _uniform(hlot, 5)) * (lw - 2.0), hw)
    sb = np.maximum(sb_row + 2.0 * (_uniform(hlot, 3) - 0.5), 1.5)
    hd = hd_lo + _uniform(hlot, 2) * (hd_hi - hd_lo)
    hd = np.minimum(np.where(big, 1.5 * hd, hd), ld - 1.0 - sb)
    a0 = 1.0 + (0.2 + 0.6 * _uniform(hlot, 4)) * np.maximum(lw - 2.0 - hw, 0.0)
    in_house = present & (a >= a0) & (a < a0 + hw) & (b >= sb) & (b < sb + hd)
    # Garage or shed at the back of the lot, clear of the house.
    gw = 4.0 + 5.0 * _uniform(hlot, 8)
    gd = 4.0 + 4.0 * _uniform(hlot, 9)
    gb0 = ld - 1.0 - gd
    has_g = row_ok & (_uniform(hlot, 7) < dist["p_garage"][dl]) & (gb0 >= sb + hd + 1.5)
    ga0 = 1.0 + _uniform(hlot, 10) * np.maximum(lw - 2.0 - gw, 0.0)
    in_gar = has_g & (a >= ga0) & (a < ga0 + gw) & (b >= gb0) & (b < gb0 + gd)

    sel = np.flatnonzero(in_house | in_gar)
    ih = in_house[sel]
    dl = dl[sel]
    hw, hd, gw, gd = hw[sel], hd[sel], gw[sel], gd[sel]
    ac = np.where(ih, a0[sel] + 0.5 * hw, ga0[sel] + 0.5 * gw)
    bc = np.where(ih, sb[sel] + 0.5 * hd, gb0[sel] + 0.5 * gd)
    radius = 0.5 * np.where(ih, np.hypot(hw, hd), np.hypot(gw, gd))
    ws, bv = ws[sel], bv[sel]
    uwc = iu[sel] * bu[sel] + ws + k[sel] * lw[sel] + ac
    vwc = iv[sel] * bv + np.where(row[sel] == 1, bv - bc, ws + bc)
    # exact inverse of the warp, then back to world coordinates
    uc = uwc - dist["a2"][dl] * np.sin(dist["k2"][dl] * vwc + dist["p2"][dl])
    vc = vwc - dist["a1"][dl] * np.sin(dist["k1"][dl] * uc + dist["p1"][dl])
    c, s = dist["cos"][dl], dist["sin"][dl]
    xc = dist["sx"][dl] + c * uc - s * vc
    yc = dist["sy"][dl] + s * uc + c * vc
    return idx[sel], xc, yc, dl, radius
