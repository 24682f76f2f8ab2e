"""The multiple-coverage objective: Psi_n, A_i, f_k, and the gains V_i, G_k for every candidate.

Definitions (DESIGN.md), for a sensor set P with ``e_x = min(g_x, top)`` (g_x >= heights):

* ``Psi_n[r, c]`` = n-th smallest e_x over x in P (``top`` when |P| < n): the paper's n-min;
* ``A_i(P) = dx^2 * sum(top - Psi_i)``: the volume seen by at least i sensors;
* ``f_k(P) = sum_{i<=k} w_i A_i(P)``;
* ``V_i(x, P) = A_i(P + x) - A_i(P)`` and ``G_k(x, P) = sum_i w_i V_i(x, P)``;
* order-i coverage = ``A_i / V_free`` with ``V_free = dx^2 * sum(top - heights)``.

Inserting e_x into a column's sorted list gives the closed form used by every kernel here:
``V_i(x, P) = dx^2 * sum max(0, Psi_i - max(Psi_{i-1}, e_x))`` with ``Psi_0 = -inf``.

Representation: Psi is a float32 ``(k, M, N)`` array, sorted along axis 0, and every g is rounded
to float32 before use, the same whether it comes from a table or from a streamed kernel, so the
two paths give bit-identical gains. Heights enter V_free rounded to float32 too: rounding is
monotone, so ``e_x >= heights`` survives it and no coverage fraction can exceed 1.
Sums run in float32 over one map row and in float64 across rows. Units: volumes in domain units
(``dx = 1 / max(M, N)``), so V_free of an empty unit-top map is 1.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from repro.errors import ReproError, is_whole
from repro.visibility import (_as_candidates, _as_heights, _n_blocks, _sweep_full, _sweep_local, _sweep_window, _window,
                              range_cells)

__all__ = [
    "cell_area",
    "check_top",
    "check_weights",
    "default_weights",
    "free_volume",
    "empty_psi",
    "insert",
    "psi_of",
    "order_volumes",
    "coverage_fractions",
    "objective",
    "gains_from_table",
    "gains_streamed",
    "kmin_streamed",
    "ceiling_psi",
    "ceiling_pass",
    "tile_size",
    "GainState",
]


# --------------------------------------------------------------------------------------------
# Parameters and small quantities
# --------------------------------------------------------------------------------------------


def cell_area(shape: tuple[int, int]) -> float:
    """dx^2 for a map of ``shape`` over the unit square (``dx = 1 / max(M, N)``)."""
    dx = 1.0 / max(int(shape[0]), int(shape[1]))
    return dx * dx


def default_weights(k: int) -> np.ndarray:
    """The paper's weights ``w_i = 2^-(i-1)``: (1, 1/2, 1/4) for k = 3."""
    if not is_whole(k, 1):
        raise ReproError(f"k (the order of coverage) must be an integer >= 1, got {k!r}")
    return 0.5 ** np.arange(int(k), dtype=np.float64)


def check_weights(weights, k: int | None = None) -> np.ndarray:
    """Validate weights: finite, >= 0, one per order. Returns float64 (k,).

    Non-increasing weights make f_k submodular (the paper's Proposition 2); others are allowed
    here (the bound checks need them) and callers that rely on the bound warn about them.
    """
    try:
        w = np.asarray(weights, dtype=np.float64).ravel()
    except (TypeError, ValueError, OverflowError):
        raise ReproError(f"weights must be a list of numbers (one per order), got {weights!r}"[:200]) from None
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ReproError(f"weights must be finite numbers >= 0, got {[float(v) for v in w]}"[:200])
    if k is not None and w.size != k:
        raise ReproError(f"need {k} weights (one per order 1..{k}), got {w.size}")
    return w


def check_top(heights: np.ndarray, top: float) -> np.float32:
    """The domain top as float32; every obstacle must fit below it."""
    try:
        t = float(top)
    except (TypeError, ValueError):
        raise ReproError(f"top must be a finite number > 0, got {top!r}") from None
    if not np.isfinite(t) or t <= 0 or t > float(np.finfo(np.float32).max):
        raise ReproError(f"top must be a finite number > 0, got {top!r}")
    hmax = float(np.max(heights))
    if hmax > t:
        raise ReproError(
            f"obstacles reach {hmax:g} but the domain top is {t:g}; rescale the heights into [0, top] or raise top"
        )
    return np.float32(t)


def free_volume(heights, top: float = 1.0) -> float:
    """V_free = dx^2 * sum(top - heights), heights rounded to float32 like every g.

    A map whose every column reaches the top has none, and no coverage fraction: an error."""
    h = _as_heights(heights)
    t = check_top(h, top)
    h32 = h.astype(np.float32).astype(np.float64)
    v = cell_area(h.shape) * float(np.sum(np.float64(t) - h32))
    if not v > 0:
        raise ReproError(
            f"the map has no free volume: every column reaches the top ({float(t):g}); lower the heights or raise --top"
        )
    return v


def empty_psi(shape: tuple[int, int], k: int, top: float = 1.0) -> np.ndarray:
    """Psi of the empty set: ``(k, M, N)`` float32 filled with ``top``."""
    if int(k) != k or k < 1:
        raise ReproError(f"k (the order of coverage) must be an integer >= 1, got {k!r}")
    return np.full((int(k),) + tuple(shape), np.float32(top), dtype=np.float32)


# --------------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _insert_value(psi, r, c, e):
    k = psi.shape[0]
    if e >= psi[k - 1, r, c]:
        return
    j = k - 1
    while j > 0 and psi[j - 1, r, c] > e:
        psi[j, r, c] = psi[j - 1, r, c]
        j -= 1
    psi[j, r, c] = e


@nb.njit(cache=True, fastmath=True)
def _row_sums(gr, psi, r, top, dst):
    """dst[l] = sum over row r of max(0, Psi_l - max(Psi_{l-1}, e)), float32, for one candidate."""
    k = psi.shape[0]
    n_cols = gr.shape[0]
    p0 = psi[0, r]
    acc = np.float32(0.0)
    for c in range(n_cols):
        e = min(np.float32(gr[c]), top)
        acc += max(p0[c] - e, np.float32(0.0))
    dst[0] = acc
    for l in range(1, k):
        lo = psi[l - 1, r]
        hi = psi[l, r]
        acc = np.float32(0.0)
        for c in range(n_cols):
            e = min(np.float32(gr[c]), top)
            acc += max(hi[c] - max(lo[c], e), np.float32(0.0))
        dst[l] = acc


@nb.njit(cache=True, fastmath=True)
def _row_sums_window(gr, psi, r, top, dst, ca, cb, off):
    """:func:`_row_sums` over the columns [ca, cb) of row r only (a ranged candidate's window;
    outside it every term is 0), with ``gr[c - off]`` its g at column c (off = 0: a map-wide row,
    off = ca: the window's own). A separate kernel, so that the unranged sums keep their bits."""
    k = psi.shape[0]
    p0 = psi[0, r]
    acc = np.float32(0.0)
    for c in range(ca, cb):
        e = min(np.float32(gr[c - off]), top)
        acc += max(p0[c] - e, np.float32(0.0))
    dst[0] = acc
    for l in range(1, k):
        lo = psi[l - 1, r]
        hi = psi[l, r]
        acc = np.float32(0.0)
        for c in range(ca, cb):
            e = min(np.float32(gr[c - off]), top)
            acc += max(hi[c] - max(lo[c], e), np.float32(0.0))
        dst[l] = acc


@nb.njit(cache=True)
def _eval_local(gw, psi, top, stamp, since, rs, out, ra, rb, ca, cb):
    """:func:`_eval_one` for a ranged candidate whose g is held window-local (``gw[r - ra, c - ca]``)."""
    k = psi.shape[0]
    whole = ca == 0 and cb == psi.shape[2]  # the window spans every column: the whole-row kernel (same bits)
    for r in range(ra, rb):
        if stamp[r] > since:
            if whole:
                _row_sums(gw[r - ra, : cb], psi, r, top, rs[r - ra])
            else:
                _row_sums_window(gw[r - ra], psi, r, top, rs[r - ra], ca, cb, ca)
    for l in range(k):
        tot = 0.0
        for r in range(rb - ra):
            tot += rs[r, l]
        out[l] = tot


@nb.njit(cache=True)
def _eval_one(g, psi, top, stamp, since, rs, out, ra=0, rb=-1, ca=0, cb=-1):
    """V (unscaled) of one candidate: refresh its row sums ``rs`` on the rows of Psi that changed
    after step ``since`` (``stamp[r]`` = step of row r's last change), then add the rows in order
    in float64. A full evaluation is the case since = -1; both give the same bits.

    A ranged candidate sees only its window, rows [ra, rb) and columns [ca, cb) (rb, cb < 0: the
    whole map); outside it every term is 0, so only the window is summed, and ``rs[r - ra]``
    holds the sums of row r (``rs`` has at least rb - ra rows)."""
    k = psi.shape[0]
    if rb < 0:
        rb = psi.shape[1]
    if cb < 0:
        cb = psi.shape[2]
    whole = ca == 0 and cb == psi.shape[2]
    for r in range(ra, rb):
        if stamp[r] > since:
            if whole:
                _row_sums(g[r], psi, r, top, rs[r - ra])
            else:
                _row_sums_window(g[r], psi, r, top, rs[r - ra], ca, cb, 0)
    for l in range(k):
        tot = 0.0
        for r in range(rb - ra):
            tot += rs[r, l]
        out[l] = tot


@nb.njit(cache=True)
def _stale(tiles, i, tile_stamp, since):
    """Has Psi changed, since step ``since``, on a tile where candidate ``i`` sees anything?

    Outside those tiles every term of the candidate's gain is exactly 0 before and after, so an
    unchanged answer means its gain is bit for bit what it was (``since < 0``: never evaluated)."""
    if since < 0:
        return True
    for w in range(tiles.shape[1]):
        bits = tiles[i, w]
        if bits == 0:
            continue
        for b in range(64):
            if (bits >> np.uint64(b)) & np.uint64(1) and tile_stamp[w * 64 + b] > since:
                return True
    return False


@nb.njit(cache=True, parallel=True)
def _eval_table(table, idx, psi, top, stamp, since, rs, slot, out, n_blocks, tiles, tile_stamp, last, cand, rc):
    """Gains from the table; with a range (rc >= 0, ``cand`` the table's candidates) each
    candidate is summed over its window only, in the streamed path's order (the same bits)."""
    n = idx.shape[0]
    n_rows, n_cols = table.shape[1], table.shape[2]
    for b in nb.prange(n_blocks):
        for q in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            i = idx[q]
            if tiles.shape[0] and not _stale(tiles, i, tile_stamp, since[q]):
                out[q] = last[slot[q]]
                continue
            # bounds always passed (never the defaults): one compiled _eval_one for every path, so
            # LLVM folds no constant bound into the vectorised sums and every path gives the same bits
            ra, rb, ca, cb = _window(n_rows, n_cols, cand[i, 0] if rc >= 0 else 0, cand[i, 1] if rc >= 0 else 0, rc)
            _eval_one(table[i], psi, top, stamp, since[q], rs[slot[q]], out[q], ra, rb, ca, cb)
            last[slot[q]] = out[q]


_NO_CAND = np.zeros((1, 2), dtype=np.int64)


@nb.njit(cache=True, parallel=True)
def _eval_streamed(heights, cand, sensor_height, idx, psi, top, stamp, since, rs, slot, out, n_blocks,
                   tiles, tile_stamp, last, rc=-1.0):
    n = idx.shape[0]
    n_rows, n_cols = heights.shape
    # a ranged sensor's buffers are its window's size: small, cache-resident, no map-sized pages
    ws = min(max(n_rows, n_cols), 2 * int(np.floor(rc * (1.0 + 1e-9))) + 1) if rc >= 0 else 0
    br, bc = (n_rows, n_cols) if rc < 0 else (min(n_rows, ws), min(n_cols, ws))
    for b in nb.prange(n_blocks):
        Z = np.empty((br, bc), dtype=np.float64)
        gbuf = np.empty((br, bc), dtype=np.float32)
        for q in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            i = idx[q]
            if tiles.shape[0] and not _stale(tiles, i, tile_stamp, since[q]):
                out[q] = last[slot[q]]
                continue
            if rc < 0:
                ra, rb, ca, cb = _sweep_window(heights, cand[i, 0], cand[i, 1], sensor_height, rc, Z, gbuf)
                _eval_one(gbuf, psi, top, stamp, since[q], rs[slot[q]], out[q], ra, rb, ca, cb)
            else:
                ra, rb, ca, cb = _sweep_local(heights, cand[i, 0], cand[i, 1], sensor_height, rc, Z, gbuf)
                _eval_local(gbuf, psi, top, stamp, since[q], rs[slot[q]], out[q], ra, rb, ca, cb)
            last[slot[q]] = out[q]


@nb.njit(cache=True, parallel=True)
def _insert_rows(psi, g, top, changed, tile, changed_tiles):
    """Insert one sensor's g into Psi in place. changed[r]: row r of Psi changed;
    changed_tiles[r, j]: it changed in tile column j (tiles of ``tile`` x ``tile`` cells)."""
    k, n_rows, n_cols = psi.shape
    for r in nb.prange(n_rows):
        hit = False
        for j in range(changed_tiles.shape[1]):
            changed_tiles[r, j] = False
        for c in range(n_cols):
            e = np.float32(g[r, c])
            if e > top:
                e = top
            if e < psi[k - 1, r, c]:
                hit = True
                changed_tiles[r, c // tile] = True
                _insert_value(psi, r, c, e)
        changed[r] = hit


def tile_size(shape) -> int:
    """Side of the square tiles that track where Psi changed and where a candidate sees
    (at most 16 x 16 tiles)."""
    return max(1, -(-max(int(shape[0]), int(shape[1])) // 16))


def _tile_grid(shape):
    t = tile_size(shape)
    return t, -(-int(shape[0]) // t), -(-int(shape[1]) // t)


@nb.njit(cache=True)
def _mark_tiles(g, top, tile, n_tile_cols, words, ra=0, rb=-1, ca=0, cb=-1):
    """Set bit (r // tile) * n_tile_cols + c // tile of ``words`` wherever g < top (within rows
    [ra, rb) and columns [ca, cb); rb, cb < 0: to the end)."""
    if rb < 0:
        rb = g.shape[0]
    if cb < 0:
        cb = g.shape[1]
    for r in range(ra, rb):
        for c in range(ca, cb):
            if np.float32(g[r, c]) < top:
                t = (r // tile) * n_tile_cols + c // tile
                words[t // 64] |= np.uint64(1) << np.uint64(t % 64)


@nb.njit(cache=True, inline="always")
def _kmin_add(g, psi, top, ra=0, rb=-1, ca=0, cb=-1):
    """Insert one g into a k-min accumulator; returns its visible volume sum(top - e) (unscaled).
    Only rows [ra, rb) and columns [ca, cb) (a ranged sensor's window; < 0: to the end)."""
    if rb < 0:
        rb = g.shape[0]
    if cb < 0:
        cb = g.shape[1]
    vis = 0.0
    for r in range(ra, rb):
        acc = np.float32(0.0)
        for c in range(ca, cb):
            e = np.float32(g[r, c])
            if e > top:
                e = top
            acc += top - e
            _insert_value(psi, r, c, e)
        vis += acc
    return vis


@nb.njit(cache=True, parallel=True)
def _kmin_blocks(heights, cand, sensor_height, top, acc, vis, tile, n_tile_cols, tiles, rc=-1.0):
    n_blocks, k, n_rows, n_cols = acc.shape
    n = cand.shape[0]
    for b in nb.prange(n_blocks):
        Z = np.empty((n_rows, n_cols), dtype=np.float64)
        gbuf = np.empty((n_rows, n_cols), dtype=np.float32)
        for i in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            ra, rb, ca, cb = _sweep_window(heights, cand[i, 0], cand[i, 1], sensor_height, rc, Z, gbuf)
            vis[i] = _kmin_add(gbuf, acc[b], top, ra, rb, ca, cb)
            _mark_tiles(gbuf, top, tile, n_tile_cols, tiles[i], ra, rb, ca, cb)


@nb.njit(cache=True, parallel=True)
def _kmin_table(table, top, acc, vis, tile, n_tile_cols, tiles, cand, rc):
    n_blocks = acc.shape[0]
    n, n_rows, n_cols = table.shape
    for b in nb.prange(n_blocks):
        for i in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            if rc < 0:
                ra, rb, ca, cb = 0, n_rows, 0, n_cols
            else:
                ra, rb, ca, cb = _window(n_rows, n_cols, cand[i, 0], cand[i, 1], rc)
            vis[i] = _kmin_add(table[i], acc[b], top, ra, rb, ca, cb)
            _mark_tiles(table[i], top, tile, n_tile_cols, tiles[i], ra, rb, ca, cb)


@nb.njit(cache=True, parallel=True)
def _merge_blocks(acc):
    n_blocks, k, n_rows, n_cols = acc.shape
    out = acc[0]
    for r in nb.prange(n_rows):
        for b in range(1, n_blocks):
            for c in range(n_cols):
                for l in range(k):
                    _insert_value(out, r, c, acc[b, l, r, c])
    return out


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def _check_psi(psi, shape=None) -> np.ndarray:
    if not (isinstance(psi, np.ndarray) and psi.ndim == 3 and psi.dtype == np.float32 and psi.flags.c_contiguous):
        raise ReproError("psi must be a C-contiguous float32 (k, M, N) array, e.g. from empty_psi")
    if shape is not None and psi.shape[1:] != tuple(shape):
        raise ReproError(f"psi is for a {psi.shape[1]} x {psi.shape[2]} map, not {shape[0]} x {shape[1]}")
    return psi


def insert(psi: np.ndarray, g, top: float = 1.0) -> np.ndarray:
    """Add one sensor with viewshed ``g`` (M, N) to ``psi`` in place; returns ``psi``."""
    _check_psi(psi, np.shape(g))
    tile, _, n_tc = _tile_grid(psi.shape[1:])
    _insert_rows(psi, np.ascontiguousarray(g), np.float32(top), np.empty(psi.shape[1], dtype=np.bool_), tile,
                 np.empty((psi.shape[1], n_tc), dtype=np.bool_))
    return psi


def psi_of(gs, k: int, top: float = 1.0, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Psi (k, M, N) of the sensors whose viewsheds are ``gs`` (iterable of (M, N) arrays)."""
    psi = None
    for g in gs:
        if psi is None:
            psi = empty_psi(np.shape(g), k, top)
        insert(psi, g, top)
    if psi is None:
        if shape is None:
            raise ReproError("psi of no sensor needs the map shape")
        psi = empty_psi(shape, k, top)
    return psi


def order_volumes(psi: np.ndarray, top: float = 1.0) -> np.ndarray:
    """A_i for i = 1..k: the volume seen by at least i sensors, float64 (k,)."""
    _check_psi(psi)
    t = np.float64(np.float32(top))
    sums = np.sum(t - psi.reshape(psi.shape[0], -1).astype(np.float64), axis=1)
    return cell_area(psi.shape[1:]) * sums


def coverage_fractions(psi: np.ndarray, heights, top: float = 1.0) -> np.ndarray:
    """Order-1..k coverage: A_i / V_free, float64 (k,)."""
    return order_volumes(psi, top) / free_volume(heights, top)


def objective(psi: np.ndarray, weights, top: float = 1.0) -> float:
    """f_k = sum_i w_i A_i."""
    w = check_weights(weights, psi.shape[0])
    return float(np.dot(w, order_volumes(psi, top)))


def _one_shot(n_idx, psi):
    """Buffers for a full evaluation of ``n_idx`` candidates (every row counts as changed): row
    sums live in one scratch slot per block of candidates. Returns (stamp, since, rs, slot, n_blocks)."""
    k, n_rows = psi.shape[0], psi.shape[1]
    n_blocks = _n_blocks(n_idx)
    slot = np.empty(n_idx, dtype=np.int64)
    for b in range(n_blocks):
        slot[b * n_idx // n_blocks : (b + 1) * n_idx // n_blocks] = b
    return (
        np.zeros(n_rows, dtype=np.int64),
        np.full(n_idx, -1, dtype=np.int64),
        np.empty((n_blocks, n_rows, k), dtype=np.float32),
        slot,
        n_blocks,
    )


def _NO_TILES(rs, psi):
    """Tile arguments that switch the unchanged-tiles shortcut off."""
    return np.zeros((0, 1), dtype=np.uint64), np.zeros(1, dtype=np.int64), np.empty((rs.shape[0], psi.shape[0]))


def gains_from_table(table: np.ndarray, psi: np.ndarray, top: float = 1.0, idx=None, candidates=None,
                     max_range=None) -> np.ndarray:
    """V_i(x, P) for the candidates ``idx`` (default: all rows of ``table``).

    With ``max_range`` (the table's range, domain units) and ``candidates`` (its rows' cells),
    each candidate is summed over its window only, as :func:`gains_streamed` does (the same bits).

    Parameters
    ----------
    table : (n, M, N) float32, g of every candidate (:func:`repro.visibility.total_viewshed`)
    psi : (k, M, N) float32, Psi of the current set P
    top : float
    idx : optional int array of rows of ``table`` to evaluate

    Returns
    -------
    V : (len(idx), k) float64, volumes in domain units. ``G_k = V @ weights``.
    """
    _check_psi(psi, table.shape[1:])
    if table.dtype != np.float32 or table.ndim != 3:
        raise ReproError("table must be a float32 (n, M, N) array from total_viewshed")
    idx = np.arange(table.shape[0], dtype=np.int64) if idx is None else np.ascontiguousarray(idx, dtype=np.int64)
    out = np.empty((len(idx), psi.shape[0]), dtype=np.float64)
    if len(idx):
        stamp, since, rs, slot, n_blocks = _one_shot(len(idx), psi)
        rc = range_cells(max_range, psi.shape[1:])
        if rc >= 0 and candidates is None:
            raise ReproError("gains_from_table with a max_range needs the table's candidates")
        cand = _NO_CAND if rc < 0 else np.ascontiguousarray(candidates, dtype=np.int64)
        _eval_table(table, idx, psi, np.float32(top), stamp, since, rs, slot, out, n_blocks, *_NO_TILES(rs, psi),
                    cand, rc)
    return out * cell_area(psi.shape[1:])


def gains_streamed(heights, candidates, psi: np.ndarray, top: float = 1.0, sensor_height: float = 0.0, idx=None,
                   max_range=None):
    """V_i(x, P) without a table: each candidate's viewshed is swept and reduced at once
    (``max_range``: a horizontal range in domain units, :func:`repro.visibility.viewshed`; only
    each candidate's window is swept and summed).

    Same values as :func:`gains_from_table` bit for bit; memory O(threads * M * N).
    Returns (len(idx), k) float64 (default idx: every candidate).
    """
    h = _as_heights(heights)
    cand = _as_candidates(h, candidates)
    _check_psi(psi, h.shape)
    idx = np.arange(len(cand), dtype=np.int64) if idx is None else np.ascontiguousarray(idx, dtype=np.int64)
    out = np.empty((len(idx), psi.shape[0]), dtype=np.float64)
    if len(idx):
        stamp, since, rs, slot, n_blocks = _one_shot(len(idx), psi)
        _eval_streamed(h, cand, float(sensor_height), idx, psi, np.float32(top), stamp, since, rs, slot, out, n_blocks,
                       *_NO_TILES(rs, psi), range_cells(max_range, h.shape))
    return out * cell_area(h.shape)


def _kmin(heights, candidates, k, top, sensor_height, table, max_range=None):
    h = _as_heights(heights)
    cand = _as_candidates(h, candidates)
    if table is not None and (table.dtype != np.float32 or table.ndim != 3 or len(table) != len(cand)):
        raise ReproError("table must be a float32 (n, M, N) array from total_viewshed, one row per candidate")
    n_blocks = max(1, min(len(cand), nb.get_num_threads()))
    acc = np.full((n_blocks, int(k)) + h.shape, np.float32(top), dtype=np.float32)
    vis = np.zeros(len(cand), dtype=np.float64)
    tile, n_tr, n_tc = _tile_grid(h.shape)
    tiles = np.zeros((len(cand), -(-(n_tr * n_tc) // 64)), dtype=np.uint64)
    if len(cand):
        if table is None:
            _kmin_blocks(h, cand, float(sensor_height), np.float32(top), acc, vis, tile, n_tc, tiles,
                         range_cells(max_range, h.shape))
        else:
            _kmin_table(table, np.float32(top), acc, vis, tile, n_tc, tiles, cand, range_cells(max_range, h.shape))
    return np.ascontiguousarray(_merge_blocks(acc)), vis * cell_area(h.shape), tiles


def kmin_streamed(heights, candidates, k: int, top: float = 1.0, sensor_height: float = 0.0,
                  max_range=None) -> np.ndarray:
    """Psi (k, M, N) of all ``candidates`` at once, streamed (no table)."""
    return _kmin(heights, candidates, k, top, sensor_height, None, max_range)[0]


def ceiling_pass(heights, candidates, k: int, top: float = 1.0, sensor_height: float = 0.0, table=None,
                 max_range=None):
    """One pass over every candidate's viewshed: (ceiling Psi (k, M, N), visible volume of each
    candidate (n,) = V_1(x, {}), tiles (n, words) uint64 bitmask of the tiles each one sees into).
    A ``table`` must hold the candidates' g for the same ``max_range`` (which then is not used)."""
    return _kmin(heights, candidates, k, top, sensor_height, table, max_range)


def ceiling_psi(heights, candidates, k: int, top: float = 1.0, sensor_height: float = 0.0, table=None,
                max_range=None):
    """Psi of every candidate at once: what the candidates can see at best (the ceiling).

    Uses ``table`` when given (its rows must be the candidates' g), else the streamed kernel;
    :func:`ceiling_pass` returns what the same pass learns about each candidate as well.
    """
    return _kmin(heights, candidates, k, top, sensor_height, table, max_range)[0]


# --------------------------------------------------------------------------------------------
# A growing sensor set with incrementally exact gains
# --------------------------------------------------------------------------------------------


class GainState:
    """Psi of a growing sensor set P, and exact gains V_i(x, P) of candidates on demand.

    Two shortcuts keep re-evaluation cheap and exact. (1) Each candidate keeps the per-row
    partial sums of its last evaluation; a new evaluation recomputes only the rows of Psi that
    changed since (a sensor changes Psi only where it sees below Psi_k), then adds the rows in
    order. (2) Given ``tiles`` (where each candidate sees anything, from :func:`ceiling_pass`), a
    candidate none of whose tiles changed since its last evaluation keeps its gain without being
    looked at (in the streamed path: without sweeping its viewshed). Both give the bits of a full
    evaluation (``full=True``), which is what makes lazy and brute-force greedy choose the same
    sensors.

    Parameters
    ----------
    heights : (M, N) float array
    candidates : (n, 2) int array
    k : int, orders tracked
    top, sensor_height : floats
    table : optional (n, M, N) float32 g of every candidate; without it every evaluation sweeps
        the candidate's viewshed afresh (the streamed path, memory O(threads * M * N)).
    tiles : optional (n, words) uint64 from :func:`ceiling_pass`
    cache_rows : keep per-row partial sums (n * M * k float32; ranged: n * window rows * k);
        off, every evaluation is full.
    max_range : optional horizontal range in domain units (:func:`repro.visibility.viewshed`): a
        candidate sees only its window, and the streamed path sweeps and sums only that; a
        ``table`` must hold the ranged g.
    """

    def __init__(self, heights, candidates, k, top=1.0, sensor_height=0.0, table=None, tiles=None,
                 cache_rows=True, max_range=None):
        self.heights = _as_heights(heights)
        self.candidates = _as_candidates(self.heights, candidates)
        self.k = int(k)
        self.top = np.float32(check_top(self.heights, top))
        self.sensor_height = float(sensor_height)
        self.rc = range_cells(max_range, self.heights.shape)
        n = len(self.candidates)
        m = self.heights.shape[0]
        # a ranged candidate's row sums cover its window's rows
        rows = m if self.rc < 0 else min(m, 2 * _window(m, 1, 0, 0, self.rc)[1] - 1)
        if table is not None and (table.dtype != np.float32 or table.shape != (n,) + self.heights.shape):
            raise ReproError("table must be float32 (n_candidates, M, N) for these candidates")
        self.table = table
        self.psi = empty_psi(self.heights.shape, self.k, float(self.top))
        self.step = 0
        self.stamp = np.zeros(m, dtype=np.int64)
        self.cache_rows = bool(cache_rows)
        self.since = np.full(n, -1, dtype=np.int64)
        self.rs = np.empty((n, rows, self.k), dtype=np.float32) if self.cache_rows else None
        self.tile, n_tr, self.n_tile_cols = _tile_grid(self.heights.shape)
        if tiles is not None and self.cache_rows:
            if tiles.dtype != np.uint64 or tiles.shape != (n, -(-(n_tr * self.n_tile_cols) // 64)):
                raise ReproError("tiles must come from ceiling_pass for these candidates")
            self.tiles = tiles
        else:
            self.tiles = np.zeros((0, 1), dtype=np.uint64)
        self.tile_stamp = np.zeros(n_tr * self.n_tile_cols, dtype=np.int64)
        self.last = np.zeros((n, self.k)) if self.cache_rows else None
        self.area = cell_area(self.heights.shape)
        self.free_volume = free_volume(self.heights, float(self.top))
        self.n_evaluations = 0
        self._changed = np.empty(m, dtype=np.bool_)
        self._changed_tiles = np.empty((m, self.n_tile_cols), dtype=np.bool_)

    def g(self, i: int) -> np.ndarray:
        """g of candidate ``i`` (a table row, or swept now)."""
        if self.table is not None:
            return self.table[i]
        out = np.empty(self.heights.shape, dtype=np.float32)
        r, c = self.candidates[i]
        _sweep_full(self.heights, r, c, self.sensor_height, self.rc, np.empty(self.heights.shape), out)
        return out

    def evaluate(self, idx, full: bool = False) -> np.ndarray:
        """V_i(x, P) for candidates ``idx``: (len(idx), k) float64, domain units."""
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        out = np.empty((len(idx), self.k), dtype=np.float64)
        if len(idx) == 0:
            return out
        if self.cache_rows:
            since = np.full(len(idx), -1, dtype=np.int64) if full else self.since[idx]
            stamp, rs, slot, n_blocks = self.stamp, self.rs, idx, _n_blocks(len(idx))
            tiles, tile_stamp, last = self.tiles, self.tile_stamp, self.last
        else:
            stamp, since, rs, slot, n_blocks = _one_shot(len(idx), self.psi)
            tiles, tile_stamp, last = _NO_TILES(rs, self.psi)
        if self.table is not None:
            _eval_table(self.table, idx, self.psi, self.top, stamp, since, rs, slot, out, n_blocks,
                        tiles, tile_stamp, last, self.candidates, self.rc)
        else:
            _eval_streamed(
                self.heights, self.candidates, self.sensor_height, idx, self.psi, self.top,
                stamp, since, rs, slot, out, n_blocks, tiles, tile_stamp, last, self.rc,
            )
        if self.cache_rows:
            self.since[idx] = self.step
        self.n_evaluations += len(idx)
        return out * self.area

    def add(self, i: int, g: np.ndarray | None = None) -> None:
        """Add candidate ``i`` to P (``g``: its viewshed, if already at hand)."""
        g = self.g(i) if g is None else g
        _insert_rows(self.psi, np.ascontiguousarray(g), self.top, self._changed, self.tile, self._changed_tiles)
        self.step += 1
        self.stamp[self._changed] = self.step
        t = self.tile
        n_tr = len(self.tile_stamp) // self.n_tile_cols
        pad = n_tr * t - self._changed_tiles.shape[0]
        ct = np.pad(self._changed_tiles, ((0, pad), (0, 0))).reshape(n_tr, t, self.n_tile_cols).any(axis=1)
        self.tile_stamp[ct.ravel()] = self.step

    def volumes(self) -> np.ndarray:
        """A_1..A_k of P."""
        return order_volumes(self.psi, float(self.top))

    def fractions(self) -> np.ndarray:
        """Order-1..k coverage of P: A_i / V_free."""
        return self.volumes() / self.free_volume
