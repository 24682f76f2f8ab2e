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

from repro.base.checks import as_heights, is_whole
from repro.base.errors import ReproError
from repro.engine.viewsheds import (as_candidates, disc_half, block_count, scratch_buffers, sweep_full, sweep_window,
                              transposed, range_window, window_cells, RANGE_SLACK, range_cells, sensor_heights,
                              NO_SECTORS, sectors_for, cut_copy, cut_map)

__all__ = [
    "cell_area",
    "check_region",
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


def free_volume(heights, top: float = 1.0, region=None) -> float:
    """V_free = dx^2 * sum(top - heights), heights rounded to float32 like every g; with a
    ``region`` (bool (M, N)), the free volume above its cells only.

    A map whose every column reaches the top has none, and no coverage fraction: an error."""
    h = as_heights(heights)
    t = check_top(h, top)
    h32 = h.astype(np.float32).astype(np.float64)
    if region is not None:
        reg = check_region(region, h.shape)
        v = cell_area(h.shape) * float(np.sum(np.float64(t) - h32[reg]))
        if not v > 0:
            raise ReproError(f"the region has no free volume: every column in it reaches the top ({float(t):g}); "
                             "choose a region with open space, or raise the top")
        return v
    v = cell_area(h.shape) * float(np.sum(np.float64(t) - h32))
    if not v > 0:
        raise ReproError(
            f"the map has no free volume: every column reaches the top ({float(t):g}); lower the heights or raise --top"
        )
    return v


def check_region(region, shape) -> np.ndarray:
    """A region mask checked: a C-contiguous bool (M, N) array of the map's ``shape`` that
    selects at least one cell."""
    reg = np.asarray(region)
    if reg.dtype != np.bool_ or reg.shape != tuple(shape):
        raise ReproError(f"a region must be a bool mask of the map's shape {tuple(shape)}, got {reg.dtype} {reg.shape}")
    if not reg.any():
        raise ReproError("the region selects no cell of the map")
    return np.ascontiguousarray(reg)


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
def _row_sums_window(gr, psi, r, top, dst, ca, cb, off, r0, c0, lim):
    """:func:`_row_sums` over the columns [ca, cb) of row r only, and of those only the ones within
    the range's disc (``lim``: the squared range in cells, about the sensor at (r0, c0)): a ranged
    candidate's window, outside which every term is 0 (g = +inf there). ``gr[c - off]`` is its g
    at column c (off = 0: a map-wide row, off = ca: the window's own). A separate kernel, so that
    the unranged sums keep their bits; for k = 3 one pass over the columns computes all three."""
    k = psi.shape[0]
    xl = disc_half(r - r0, lim)
    ca = max(ca, c0 - xl)
    cb = min(cb, c0 + xl + 1)
    z = np.float32(0.0)
    if k == 3:
        p0 = psi[0, r]
        p1 = psi[1, r]
        p2 = psi[2, r]
        a0 = z
        a1 = z
        a2 = z
        for c in range(ca, cb):
            e = min(np.float32(gr[c - off]), top)
            x0 = p0[c]
            x1 = p1[c]
            a0 += max(x0 - e, z)
            a1 += max(x1 - max(x0, e), z)
            a2 += max(p2[c] - max(x1, e), z)
        dst[0] = a0
        dst[1] = a1
        dst[2] = a2
        return
    p0 = psi[0, r]
    acc = z
    for c in range(ca, cb):
        e = min(np.float32(gr[c - off]), top)
        acc += max(p0[c] - e, z)
    dst[0] = acc
    for l in range(1, k):
        lo = psi[l - 1, r]
        hi = psi[l, r]
        acc = z
        for c in range(ca, cb):
            e = min(np.float32(gr[c - off]), top)
            acc += max(hi[c] - max(lo[c], e), z)
        dst[l] = acc


@nb.njit(cache=True, inline="always")
def _row_changed(stamp2, tile, r, ca, cb, since):
    """Has row r of Psi changed, since step ``since``, within the columns [ca, cb)? (``stamp2[r, j]``:
    the step of the last change of row r in tile column j: a superset of [ca, cb), so exact.)"""
    for j in range(ca // tile, (cb - 1) // tile + 1):
        if stamp2[r, j] > since:
            return True
    return False


@nb.njit(cache=True)
def _eval_local(gw, psi, top, stamp2, tile, since, rs, out, ra, rb, ca, cb, r0, c0, lim):
    """:func:`_eval_one` for a ranged candidate at (r0, c0) whose g is held window-local
    (``gw[r - ra, c - ca]``); a row's sums are refreshed only when Psi changed in it within the
    window's columns."""
    k = psi.shape[0]
    whole = ca == 0 and cb == psi.shape[2]  # the window spans every column: the whole-row kernel (same bits)
    for r in range(ra, rb):
        if _row_changed(stamp2, tile, r, ca, cb, since):
            if whole:
                _row_sums(gw[r - ra, : cb], psi, r, top, rs[r - ra])
            else:
                _row_sums_window(gw[r - ra], psi, r, top, rs[r - ra], ca, cb, ca, r0, c0, lim)
    for l in range(k):
        tot = 0.0
        for r in range(rb - ra):
            tot += rs[r, l]
        out[l] = tot


@nb.njit(cache=True)
def _eval_one(g, psi, top, stamp, since, rs, out, ra=0, rb=-1, ca=0, cb=-1, r0=0, c0=0, lim=-1.0):
    """V (unscaled) of one candidate: refresh its row sums ``rs`` on the rows of Psi that changed
    after step ``since`` (``stamp[r]`` = step of row r's last change), then add the rows in order
    in float64. A full evaluation is the case since = -1; both give the same bits.

    A ranged candidate sees only its window, rows [ra, rb) and columns [ca, cb) (rb, cb < 0: the
    whole map); outside it every term is 0, so only the window is summed (within ``lim`` of
    (r0, c0), :func:`_row_sums_window`), and ``rs[r - ra]`` holds the sums of row r (``rs`` has at
    least rb - ra rows)."""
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
                _row_sums_window(g[r], psi, r, top, rs[r - ra], ca, cb, 0, r0, c0, lim)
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


@nb.njit(cache=True, inline="always")
def _stale_local(word, tr0, tc0, tile_stamp, n_tile_cols, since):
    """:func:`_stale` for a ranged candidate: bit (tr - tr0) * 8 + (tc - tc0) of ``word`` marks the
    tiles it sees into, (tr0, tc0) the tile of its window's first cell (a window spans <= 8 x 8 tiles)."""
    if since < 0:
        return True
    if word == 0:
        return False
    for b in range(64):
        if (word >> np.uint64(b)) & np.uint64(1) and tile_stamp[(tr0 + b // 8) * n_tile_cols + tc0 + b % 8] > since:
            return True
    return False


@nb.njit(cache=True, inline="always")
def _is_stale(tiles, i, tile_stamp, since, rc, tile, n_tile_cols, ra, ca):
    if rc < 0:
        return _stale(tiles, i, tile_stamp, since)
    return _stale_local(tiles[i, 0], ra // tile, ca // tile, tile_stamp, n_tile_cols, since)


@nb.njit(cache=True, parallel=True)
def _eval_table(table, idx, psi, top, stamp, since, rs, slot, out, n_blocks, tiles, tile_stamp, last, cand, rc,
                tile, n_tile_cols):
    """Gains from the table; with a range (rc >= 0, ``cand`` the table's candidates) each
    candidate is summed over its window only, in the streamed path's order (the same bits)."""
    n = idx.shape[0]
    n_rows, n_cols = table.shape[1], table.shape[2]
    lim = rc * rc * (1.0 + RANGE_SLACK) if rc >= 0 else -1.0
    for b in nb.prange(n_blocks):
        for q in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            i = idx[q]
            r0, c0 = (cand[i, 0], cand[i, 1]) if rc >= 0 else (0, 0)
            ra, rb, ca, cb = range_window(n_rows, n_cols, r0, c0, rc)
            if tiles.shape[0] and not _is_stale(tiles, i, tile_stamp, since[q], rc, tile, n_tile_cols, ra, ca):
                out[q] = last[slot[q]]
                continue
            # bounds always passed (never the defaults): one compiled _eval_one for every path, so
            # LLVM folds no constant bound into the vectorised sums and every path gives the same bits
            _eval_one(table[i], psi, top, stamp, since[q], rs[slot[q]], out[q], ra, rb, ca, cb, r0, c0, lim)
            last[slot[q]] = out[q]


_NO_CAND = np.zeros((1, 2), dtype=np.int64)
_NO_CACHE = (np.zeros(0, dtype=np.int64), np.zeros((1, 1), dtype=np.float32), np.zeros(1, dtype=np.bool_))


@nb.njit(cache=True, inline="always")
def _same_sweep(cand, shs, a, b):
    """Do candidates a and b share a sweep (the same cell and mount: one cell's azimuths)?"""
    return a >= 0 and cand[a, 0] == cand[b, 0] and cand[a, 1] == cand[b, 1] and shs[a] == shs[b]


@nb.njit(cache=True, parallel=True)
def _eval_streamed(heights, heights_t, cand, shs, idx, psi, top, stamp, since, rs, slot, out, n_blocks,
                   tiles, tile_stamp, last, rc, stamp2, tile, n_tile_cols, wslot, wcache, wfilled, sec, masks, cell_id,
                   scratch, gbufs):
    """Gains without a table: each candidate's g swept and reduced at once. A candidate whose
    sweep has a slot of the table of windows (``wslot[cell_id[i]] >= 0``; without a range the
    window is the map) keeps its g there after its first sweep (``wfilled``), so a
    re-evaluation sweeps nothing (the same g, so the same bits). A directional candidate
    (``sec[i] >= 0``) is its cell's sweep cut to its sector (:func:`repro.engine.viewsheds.cut_copy`):
    the azimuths of one cell share its slot (filled before any is read, by one thread), and
    consecutive ones in ``idx`` share one sweep. ``scratch`` (>= n_blocks, 6 windows) float64
    and ``gbufs`` (>= n_blocks, 2 windows) float32: each block's buffers, kept by the caller
    across calls (a fresh map-sized scratch per block and call cost its page faults every time)."""
    n = idx.shape[0]
    n_rows, n_cols = heights.shape
    lim = rc * rc * (1.0 + RANGE_SLACK) if rc >= 0 else -1.0
    # a ranged sensor's buffers are its window's size: small, cache-resident, no map-sized pages
    cells = window_cells(n_rows, n_cols, rc)
    directional = sec.shape[0] > 0
    if directional and wslot.shape[0]:
        # first fill the slots this batch needs, each cell's by one thread (its first candidate in
        # ``idx``, which holds a cell's candidates next to each other): a slot is never swept while
        # another thread reads it
        for b in nb.prange(n_blocks):
            ws = scratch[b]
            for q in range(b * n // n_blocks, (b + 1) * n // n_blocks):
                i = idx[q]
                u = cell_id[i]
                if wslot[u] < 0 or wfilled[u] or (q > 0 and cell_id[idx[q - 1]] == u):
                    continue
                need = False
                e = q
                while e < n and cell_id[idx[e]] == u and not need:
                    j = idx[e]
                    ra, rb, ca, cb = range_window(n_rows, n_cols, cand[j, 0], cand[j, 1], rc)
                    need = not tiles.shape[0] or _is_stale(tiles, j, tile_stamp, since[e], rc, tile, n_tile_cols, ra, ca)
                    e += 1
                if need:
                    sweep_window(heights, heights_t, cand[i, 0], cand[i, 1], shs[i], rc, ws, wcache[wslot[u]])
                    wfilled[u] = True
    for b in nb.prange(n_blocks):
        ws = scratch[b]
        gbuf = gbufs[b, :cells]
        raw = gbufs[b, cells:]
        have = -1  # the candidate whose sweep ``raw`` holds
        for q in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            i = idx[q]
            r0, c0 = cand[i, 0], cand[i, 1]
            ra, rb, ca, cb = range_window(n_rows, n_cols, r0, c0, rc)
            if tiles.shape[0] and not _is_stale(tiles, i, tile_stamp, since[q], rc, tile, n_tile_cols, ra, ca):
                out[q] = last[slot[q]]
                continue
            j = sec[i] if directional else -1
            u = cell_id[i] if directional else i
            if wslot.shape[0] and wslot[u] >= 0 and (wfilled[u] or not directional):
                o = wcache[wslot[u]]
                if not wfilled[u]:  # all around: a slot is one candidate's, met once in ``idx``
                    sweep_window(heights, heights_t, r0, c0, shs[i], rc, ws, o)
                    wfilled[u] = True
            elif j < 0:
                o = gbuf
                sweep_window(heights, heights_t, r0, c0, shs[i], rc, ws, o)
            else:
                if not _same_sweep(cand, shs, have, i):
                    sweep_window(heights, heights_t, r0, c0, shs[i], rc, ws, raw)
                    have = i
                o = raw
            nw = (rb - ra) * (cb - ca)
            if j >= 0:
                gw = gbuf[:nw].reshape((rb - ra, cb - ca))
                cut_copy(o, gw, ra, rb, ca, cb, r0, c0, masks, j, ra, ca)
            else:
                gw = o[:nw].reshape((rb - ra, cb - ca))
            if rc < 0:
                _eval_one(gw, psi, top, stamp, since[q], rs[slot[q]], out[q], ra, rb, ca, cb, 0, 0, lim)
            else:
                _eval_local(gw, psi, top, stamp2, tile, since[q], rs[slot[q]], out[q], ra, rb, ca, cb, r0, c0, lim)
            last[slot[q]] = out[q]


@nb.njit(cache=True, parallel=True)
def _insert_rows(psi, g, top, changed, tile, changed_tiles):
    """Insert one sensor's g into Psi in place. changed[r]: row r of Psi changed;
    changed_tiles[r, j]: it changed in tile column j (tiles of ``tile`` x ``tile`` cells)."""
    n_rows, n_cols = psi.shape[1], psi.shape[2]
    for r in nb.prange(n_rows):
        _insert_row(psi, g, 0, 0, top, r, 0, n_cols, changed, tile, changed_tiles)


@nb.njit(cache=True, inline="always")
def _insert_row(psi, g, gr, gc, top, r, ca, cb, changed, tile, changed_tiles):
    """Insert row r of one g (``g[r - gr, c - gc]`` at (r, c)) into Psi over columns [ca, cb),
    and mark where it changed."""
    k = psi.shape[0]
    hit = False
    for j in range(changed_tiles.shape[1]):
        changed_tiles[r, j] = False
    for c in range(ca, cb):
        e = np.float32(g[r - gr, c - gc])
        if e > top:
            e = top
        if e < psi[k - 1, r, c]:
            hit = True
            changed_tiles[r, c // tile] = True
            _insert_value(psi, r, c, e)
    changed[r] = hit


@nb.njit(cache=True)
def _insert_window(psi, g, gr, gc, top, ra, rb, ca, cb, changed, tile, changed_tiles):
    """:func:`_insert_rows` within rows [ra, rb) and columns [ca, cb) only (a ranged sensor's
    window; g[r - gr, c - gc] is its g at (r, c)); ``changed`` and ``changed_tiles`` are written
    for those rows only. The same insertions, so the same Psi bits."""
    for r in range(ra, rb):
        _insert_row(psi, g, gr, gc, top, r, ca, cb, changed, tile, changed_tiles)


@nb.njit(cache=True)
def _row_volumes(psi, top, region, out, ra, rb):
    """out[l, r] = sum over row r of (top - Psi_l) in float64 (over ``region`` only, if given),
    for rows [ra, rb)."""
    k, _, n_cols = psi.shape
    masked = region.shape[0] > 0
    t = np.float64(top)
    for r in range(ra, rb):
        for l in range(k):
            acc = 0.0
            for c in range(n_cols):
                if not masked or region[r, c]:
                    acc += t - np.float64(psi[l, r, c])
            out[l, r] = acc


def streamed_nbytes(shape, n_candidates: int, k: int, max_range=None, threads: int | None = None) -> int:
    """Bytes a streamed :class:`GainState` holds besides its table of windows: per candidate the
    per-row partial sums over its window's rows (float32), its last gains, for re-evaluations,
    and its visible volume per tile (the tile bound); the transposed map; the sweep buffers of
    each parallel block of an evaluation."""
    m, n = int(shape[0]), int(shape[1])
    rc = range_cells(max_range, shape)
    rows = m if rc < 0 else min(m, 2 * range_window(m, 1, 0, 0, rc)[1] - 1)
    _, n_tr, n_tc = _tile_grid(shape, rc)
    per_candidate = rows * int(k) * 4 + int(k) * 8 + 8 + 4 * (64 if rc >= 0 else n_tr * n_tc)  # + its tile volumes
    blocks = 8 * (nb.get_num_threads() if threads is None else int(threads))
    scratch = blocks * window_cells(m, n, rc) * (6 * 8 + 2 * 4)
    return int(n_candidates) * per_candidate + m * n * 8 + scratch


def tile_size(shape, rc: float = -1.0) -> int:
    """Side of the square tiles that track where Psi changed and where a candidate sees: at most
    16 x 16 tiles without a range; with a range of ``rc`` cells, tiles small enough that a
    window (2 floor(rc) + 1 cells a side) spans at most 8 x 8 of them (its bits fit one word)."""
    side = max(int(shape[0]), int(shape[1]))
    if rc >= 0:
        ws = min(side, 2 * int(np.floor(rc * (1.0 + RANGE_SLACK))) + 1)
        return max(1, -(-ws // 7))
    return max(1, -(-side // 16))


def _tile_grid(shape, rc: float = -1.0):
    t = tile_size(shape, rc)
    return t, -(-int(shape[0]) // t), -(-int(shape[1]) // t)


def _tile_words(n_tr, n_tc, rc):
    """uint64 words of tile bits per candidate: one for a ranged candidate (window-local bits)."""
    return 1 if rc >= 0 else -(-(n_tr * n_tc) // 64)


@nb.njit(cache=True)
def _mark_tiles_local(g, top, tile, words, ra, rb, ca, cb, gr=0, gc=0):
    """:func:`_mark_tiles` for a ranged candidate: bit (r // tile - tr0) * 8 + (c // tile - tc0) of
    ``words[0]``, (tr0, tc0) the tile of (ra, ca); g at (r, c) is ``g[r - gr, c - gc]``."""
    tr0, tc0 = ra // tile, ca // tile
    for r in range(ra, rb):
        for c in range(ca, cb):
            if np.float32(g[r - gr, c - gc]) < top:
                t = (r // tile - tr0) * 8 + c // tile - tc0
                words[0] |= np.uint64(1) << np.uint64(t)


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


_NO_REGION = np.zeros((0, 0), dtype=np.bool_)


@nb.njit(cache=True, inline="always")
def _kmin_add(g, psi, top, ra, rb, ca, cb, region, gr=0, gc=0):
    """Insert one g into a k-min accumulator; returns its visible volume sum(top - e) (unscaled),
    counted only over ``region`` when one is given (a (M, N) bool mask; an empty array: every
    cell). Only rows [ra, rb) and columns [ca, cb) (a ranged sensor's window); g at (r, c) is
    ``g[r - gr, c - gc]``."""
    masked = region.shape[0] > 0
    vis = 0.0
    k = psi.shape[0]
    for r in range(ra, rb):
        acc = np.float32(0.0)
        if k == 3:  # branch-free insertion, vectorised; the sum stays a sequential pass (same bits)
            _kmin3_row(psi[0, r, ca:cb], psi[1, r, ca:cb], psi[2, r, ca:cb], g[r - gr, ca - gc:cb - gc], top)
            for c in range(ca, cb):
                if not masked or region[r, c]:
                    acc += top - min(np.float32(g[r - gr, c - gc]), top)
        else:
            for c in range(ca, cb):
                e = np.float32(g[r - gr, c - gc])
                if e > top:
                    e = top
                if not masked or region[r, c]:
                    acc += top - e
                _insert_value(psi, r, c, e)
        vis += acc
    return vis


@nb.njit(cache=True, inline="always")
def _kmin3_row(p0, p1, p2, gr, top):
    """Insert min(g, top) into the three smallest values p0 <= p1 <= p2 of a run of cells (1D
    slices): p0' = min(p0, e), p1' = min(p1, max(p0, e)), p2' = min(p2, max(p1, e)), which is the
    sorted insertion (nothing changes where e >= p2) without a branch."""
    for j in range(p0.shape[0]):
        e = min(np.float32(gr[j]), top)
        a = p0[j]
        b = p1[j]
        p0[j] = min(a, e)
        p1[j] = min(b, max(a, e))
        p2[j] = min(p2[j], max(b, e))


@nb.njit(cache=True)
def _tile_volumes(g, top, tile, n_tile_cols, out, ra, rb, ca, cb, gr, gc, local):
    """Add each tile's visible volume sum(top - min(g, top)) (unscaled, float64 over float32
    row runs) to ``out`` (the candidate's row of the tile volumes): ``local`` (ranged) indexes
    the 8 x 8 tiles from the window's first (bit order of :func:`_mark_tiles_local`), else the
    map's tiles. g at (r, c) is ``g[r - gr, c - gc]``."""
    tr0, tc0 = ra // tile, ca // tile
    for r in range(ra, rb):
        trow = r // tile
        c = ca
        while c < cb:
            tcol = c // tile
            end = min(cb, (tcol + 1) * tile)
            acc = np.float32(0.0)
            for cc in range(c, end):
                acc += top - min(np.float32(g[r - gr, cc - gc]), top)
            t = (trow - tr0) * 8 + tcol - tc0 if local else trow * n_tile_cols + tcol
            out[t] += acc
            c = end


@nb.njit(cache=True, inline="always")
def _round_up(acc, area, out):
    """out[t] = acc[t] * area as float32 rounded up (a bound stays a bound: float32 rounds to
    nearest within 2^-24 relative, so scaling by 1 + 2^-22 first lands above), and acc zeroed."""
    for t in range(acc.shape[0]):
        v = acc[t] * area
        out[t] = np.float32(v * (1.0 + 2.0**-22)) if v > 0 else np.float32(0.0)
        acc[t] = 0.0


@nb.njit(cache=True, parallel=True)
def _kmin_blocks(heights, cand, shs, top, acc, vis, tile, n_tile_cols, tiles, rc, region, sec, masks, tvis, area):
    n_blocks, k, n_rows, n_cols = acc.shape
    n = cand.shape[0]
    heights_t = transposed(heights)
    directional = sec.shape[0] > 0
    for b in nb.prange(n_blocks):
        tacc = np.zeros(tvis.shape[1], dtype=np.float64)
        ws = scratch_buffers(n_rows, n_cols, rc)
        cells = window_cells(n_rows, n_cols, rc)
        gbuf = np.empty(cells, dtype=np.float32)
        raw = np.empty(cells if directional else 1, dtype=np.float32)
        have = -1  # the candidate whose sweep ``raw`` holds (consecutive azimuths of a cell share it)
        for i in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            j = sec[i] if directional else -1
            if j < 0:
                ra, rb, ca, cb = sweep_window(heights, heights_t, cand[i, 0], cand[i, 1], shs[i], rc, ws, gbuf)
                g = gbuf[: (rb - ra) * (cb - ca)].reshape((rb - ra, cb - ca))
            else:
                if not _same_sweep(cand, shs, have, i):
                    sweep_window(heights, heights_t, cand[i, 0], cand[i, 1], shs[i], rc, ws, raw)
                    have = i
                ra, rb, ca, cb = range_window(n_rows, n_cols, cand[i, 0], cand[i, 1], rc)
                g = gbuf[: (rb - ra) * (cb - ca)].reshape((rb - ra, cb - ca))
                cut_copy(raw, g, ra, rb, ca, cb, cand[i, 0], cand[i, 1], masks, j, ra, ca)
            vis[i] = _kmin_add(g, acc[b], top, ra, rb, ca, cb, region, ra, ca)
            if rc >= 0:
                _mark_tiles_local(g, top, tile, tiles[i], ra, rb, ca, cb, ra, ca)
            else:
                _mark_tiles(g, top, tile, n_tile_cols, tiles[i], ra, rb, ca, cb)
            if tvis.shape[0]:
                _tile_volumes(g, top, tile, n_tile_cols, tacc, ra, rb, ca, cb, ra, ca, rc >= 0)
                _round_up(tacc, area, tvis[i])


@nb.njit(cache=True, parallel=True)
def _kmin_table(table, top, acc, vis, tile, n_tile_cols, tiles, cand, rc, region, tvis, area):
    n_blocks = acc.shape[0]
    n, n_rows, n_cols = table.shape
    for b in nb.prange(n_blocks):
        tacc = np.zeros(tvis.shape[1], dtype=np.float64)
        for i in range(b * n // n_blocks, (b + 1) * n // n_blocks):
            if rc < 0:
                ra, rb, ca, cb = 0, n_rows, 0, n_cols
            else:
                ra, rb, ca, cb = range_window(n_rows, n_cols, cand[i, 0], cand[i, 1], rc)
            vis[i] = _kmin_add(table[i], acc[b], top, ra, rb, ca, cb, region)
            if rc >= 0:
                _mark_tiles_local(table[i], top, tile, tiles[i], ra, rb, ca, cb)
            else:
                _mark_tiles(table[i], top, tile, n_tile_cols, tiles[i], ra, rb, ca, cb)
            if tvis.shape[0]:
                _tile_volumes(table[i], top, tile, n_tile_cols, tacc, ra, rb, ca, cb, 0, 0, rc >= 0)
                _round_up(tacc, area, tvis[i])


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


def order_volumes(psi: np.ndarray, top: float = 1.0, region=None) -> np.ndarray:
    """A_i for i = 1..k: the volume seen by at least i sensors, float64 (k,); with a ``region``
    (bool (M, N)) only the columns above its cells count."""
    _check_psi(psi)
    t = np.float64(np.float32(top))
    if region is not None:
        reg = check_region(region, psi.shape[1:])
        return cell_area(psi.shape[1:]) * np.sum(t - psi[:, reg].astype(np.float64), axis=1)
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
    n_blocks = block_count(n_idx)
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
    table : (n, M, N) float32, g of every candidate (:func:`repro.engine.viewsheds.total_viewshed`)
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
                    cand, rc, 1, 1)
    return out * cell_area(psi.shape[1:])


def gains_streamed(heights, candidates, psi: np.ndarray, top: float = 1.0, sensor_height: float = 0.0, idx=None,
                   max_range=None):
    """V_i(x, P) without a table: each candidate's viewshed is swept and reduced at once
    (``max_range``: a horizontal range in domain units, :func:`repro.engine.viewsheds.viewshed`; only
    each candidate's window is swept and summed).

    Same values as :func:`gains_from_table` bit for bit; memory O(threads * M * N).
    Returns (len(idx), k) float64 (default idx: every candidate).
    """
    h = as_heights(heights)
    cand = as_candidates(h, candidates)
    _check_psi(psi, h.shape)
    idx = np.arange(len(cand), dtype=np.int64) if idx is None else np.ascontiguousarray(idx, dtype=np.int64)
    out = np.empty((len(idx), psi.shape[0]), dtype=np.float64)
    if len(idx):
        stamp, since, rs, slot, n_blocks = _one_shot(len(idx), psi)
        side = max(h.shape)  # one tile column: every row counts as changed (since = -1)
        _eval_streamed(h, transposed(h), cand, sensor_heights(sensor_height, len(cand)), idx, psi, np.float32(top),
                       stamp, since, rs,
                       slot, out, n_blocks, *_NO_TILES(rs, psi), range_cells(max_range, h.shape),
                       np.zeros((h.shape[0], 1), dtype=np.int64), side, 1, *_NO_CACHE, *NO_SECTORS,
                       np.zeros(0, dtype=np.int64), *_block_buffers(n_blocks, h.shape, range_cells(max_range, h.shape)))
    return out * cell_area(h.shape)


def _block_buffers(n_blocks, shape, rc):
    """Each parallel block's sweep buffers for :func:`_eval_streamed`: (n_blocks, 6 windows) float64
    scratch and (n_blocks, 2 windows) float32 (the g it reduces and a cell's shared sweep)."""
    return _alloc_blocks(int(n_blocks), window_cells(int(shape[0]), int(shape[1]), rc))


@nb.njit(cache=True)
def _alloc_blocks(n_blocks, cells):
    # allocated by numba, as the buffers each call made before were (its allocator's alignment)
    return np.empty((n_blocks, 6 * cells), dtype=np.float64), np.empty((n_blocks, 2 * cells), dtype=np.float32)


def _sectors(sectors, azimuths, fov_deg, shape, rc, n):
    """(sec, masks) from a precomputed ``sectors`` pair or from ``azimuths`` and ``fov_deg``."""
    if sectors is None:
        sectors = sectors_for(azimuths, fov_deg, shape, rc)
    sec, masks = sectors
    if sec.shape[0] and len(sec) != n:
        raise ReproError(f"need one azimuth per candidate ({n}), got {len(sec)}")
    return np.ascontiguousarray(sec, dtype=np.int64), np.ascontiguousarray(masks, dtype=np.uint8)


def _kmin(heights, candidates, k, top, sensor_height, table, max_range=None, region=None, azimuths=None,
          fov_deg=360.0, sectors=None, tile_volumes=False):
    h = as_heights(heights)
    reg = _NO_REGION if region is None else check_region(region, h.shape)
    cand = as_candidates(h, candidates)
    if table is not None and (table.dtype != np.float32 or table.ndim != 3 or len(table) != len(cand)):
        raise ReproError("table must be a float32 (n, M, N) array from total_viewshed, one row per candidate")
    n_blocks = max(1, min(len(cand), nb.get_num_threads()))
    acc = np.full((n_blocks, int(k)) + h.shape, np.float32(top), dtype=np.float32)
    vis = np.zeros(len(cand), dtype=np.float64)
    rc = range_cells(max_range, h.shape)
    tile, n_tr, n_tc = _tile_grid(h.shape, rc)
    tiles = np.zeros((len(cand), _tile_words(n_tr, n_tc, rc)), dtype=np.uint64)
    sec, masks = _sectors(sectors, azimuths, fov_deg, h.shape, rc, len(cand))
    tvis = np.zeros((len(cand) if tile_volumes else 0, 64 if rc >= 0 else n_tr * n_tc), dtype=np.float32)
    if len(cand):
        if table is None:
            _kmin_blocks(h, cand, sensor_heights(sensor_height, len(cand)), np.float32(top), acc, vis, tile, n_tc, tiles,
                         rc, reg, sec, masks, tvis, cell_area(h.shape))
        else:
            _kmin_table(table, np.float32(top), acc, vis, tile, n_tc, tiles, cand, rc, reg, tvis, cell_area(h.shape))
    out = np.ascontiguousarray(_merge_blocks(acc)), vis * cell_area(h.shape), tiles
    return out + (tvis,) if tile_volumes else out


def kmin_streamed(heights, candidates, k: int, top: float = 1.0, sensor_height: float = 0.0,
                  max_range=None, azimuths=None, fov_deg: float = 360.0) -> np.ndarray:
    """Psi (k, M, N) of all ``candidates`` at once, streamed (no table)."""
    return _kmin(heights, candidates, k, top, sensor_height, None, max_range, None, azimuths, fov_deg)[0]


def ceiling_pass(heights, candidates, k: int, top: float = 1.0, sensor_height: float = 0.0, table=None,
                 max_range=None, region=None, azimuths=None, fov_deg: float = 360.0, sectors=None,
                 tile_volumes: bool = False):
    """One pass over every candidate's viewshed: (ceiling Psi (k, M, N), visible volume of each
    candidate (n,) = V_1(x, {}), tiles (n, words) uint64 bitmask of the tiles each one sees into).
    A ``table`` must hold the candidates' g for the same ``max_range`` and sectors (which then are
    not used). With a ``region`` (bool (M, N)) the visible volumes count the region only (Psi is
    the same). Directional candidates: ``azimuths`` (n,) degrees (NaN: all around) and
    ``fov_deg``, or ``sectors`` from :func:`repro.engine.viewsheds.sectors_for`; consecutive
    candidates on one cell share its sweep. ``tile_volumes``: a fourth result, (n, T) float32,
    each candidate's visible volume per tile (domain units; ranged: the 8 x 8 tiles from its
    window's first, else the map's T tiles), float32 rounded up, for
    :meth:`GainState.tile_bound`."""
    return _kmin(heights, candidates, k, top, sensor_height, table, max_range, region, azimuths, fov_deg, sectors,
                 tile_volumes)


def ceiling_psi(heights, candidates, k: int, top: float = 1.0, sensor_height: float = 0.0, table=None,
                max_range=None, azimuths=None, fov_deg: float = 360.0):
    """Psi of every candidate at once: what the candidates can see at best (the ceiling).

    Uses ``table`` when given (its rows must be the candidates' g), else the streamed kernel;
    :func:`ceiling_pass` returns what the same pass learns about each candidate as well.
    """
    return _kmin(heights, candidates, k, top, sensor_height, table, max_range, None, azimuths, fov_deg)[0]


# --------------------------------------------------------------------------------------------
# A growing sensor set with incrementally exact gains
# --------------------------------------------------------------------------------------------


@nb.njit(cache=True)
def _stale_of(idx, since, tiles, tile_stamp, rc, tile, n_tile_cols, cand, n_rows, n_cols):
    """Which candidates of ``idx`` an evaluation now would look at (:func:`_is_stale`)."""
    out = np.empty(idx.shape[0], dtype=np.bool_)
    for q in range(idx.shape[0]):
        i = idx[q]
        ra, rb, ca, cb = range_window(n_rows, n_cols, cand[i, 0], cand[i, 1], rc)
        out[q] = _is_stale(tiles, i, tile_stamp, since[q], rc, tile, n_tile_cols, ra, ca)
    return out


@nb.njit(cache=True)
def _cache_slots(idx, wslot, wfilled, owner, hand):
    """Give each candidate of ``idx`` without one a free slot of the table of windows, in order,
    while there are any (``hand[0]``: the next free slot; ``owner[s]``: slot s's candidate). The
    first met are lazy greedy's highest bounds, the candidates it keeps coming back to; evicting
    for later ones (clock, or counts of use) churned: at 256^2 without a range 24,000 of 290,000
    evaluations found their window against 113,000 this way, and lazy took 1.6x as long."""
    n_slots = owner.shape[0]
    for q in range(idx.shape[0]):
        if hand[0] >= n_slots:
            return
        i = idx[q]
        if wslot[i] < 0:
            owner[hand[0]] = i
            wslot[i] = hand[0]
            wfilled[i] = False
            hand[0] += 1


@nb.njit(cache=True, parallel=True)
def _tile_deficits(psi, h32, tile, n_tile_cols, tdef, tr0, tr1, tc0, tc1):
    """tdef[i, t] = sum over tile t's cells of Psi_i - max(Psi_{i-1}, h) (Psi_0 = h, float64,
    unscaled), for the tiles of rows [tr0, tr1) and columns [tc0, tc1): the most any candidate
    can still add to A_i there (its e >= h)."""
    k, n_rows, n_cols = psi.shape
    for q in nb.prange((tr1 - tr0) * (tc1 - tc0)):
        tr = tr0 + q // (tc1 - tc0)
        tc = tc0 + q % (tc1 - tc0)
        t = tr * n_tile_cols + tc
        for l in range(k):
            acc = 0.0
            for r in range(tr * tile, min((tr + 1) * tile, n_rows)):
                for c in range(tc * tile, min((tc + 1) * tile, n_cols)):
                    lo = h32[r, c] if l == 0 else max(psi[l - 1, r, c], h32[r, c])
                    d = np.float64(psi[l, r, c]) - np.float64(lo)
                    if d > 0:
                        acc += d
            tdef[l, t] = acc


@nb.njit(cache=True, parallel=True)
def _tile_bounds(idx, tvis, tdef, w, cand, rc, tile, n_tile_cols, n_rows, n_cols, area, out):
    """out[q] = sum over the tiles t of candidate idx[q] of sum_i w_i min(vis_t, tdef[i, t] * area):
    an upper bound on its G_k now (per cell V_i <= min(top - e, Psi_i - max(Psi_{i-1}, h)))."""
    k = tdef.shape[0]
    for q in nb.prange(idx.shape[0]):
        i = idx[q]
        if rc >= 0:
            ra, rb, ca, cb = range_window(n_rows, n_cols, cand[i, 0], cand[i, 1], rc)
            tr0, tc0 = ra // tile, ca // tile
        tot = 0.0
        for b in range(tvis.shape[1]):
            v = np.float64(tvis[i, b])
            if v <= 0:
                continue
            t = (tr0 + b // 8) * n_tile_cols + tc0 + b % 8 if rc >= 0 else b
            for l in range(k):
                tot += w[l] * min(v, tdef[l, t] * area)
        out[q] = tot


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
    top : float
    sensor_height : float, or (n,) floats (one per candidate, e.g. a mount per kind of place)
    table : optional (n, M, N) float32 g of every candidate; without it every evaluation sweeps
        the candidate's viewshed afresh (the streamed path, memory O(threads * M * N)).
    tiles : optional (n, words) uint64 from :func:`ceiling_pass`
    cache_rows : keep per-row partial sums (n * M * k float32; ranged: n * window rows * k);
        off, every evaluation is full.
    max_range : optional horizontal range in domain units (:func:`repro.engine.viewsheds.viewshed`): a
        candidate sees only its window, and the streamed path sweeps and sums only that; a
        ``table`` must hold the ranged g.
    region : optional (M, N) bool mask: only the free space above these cells counts (V_free,
        A_i and every gain restricted to it). Exact: Psi starts at the surface outside it.
    window_cache_gib : ranged and streamed: memory for a table of windows, each candidate's g
        over its window kept after its first sweep (as many candidates as fit, the first met
        first), so that re-evaluating it sweeps nothing. The same bits with or without.
    tile_volumes : optional (n, T) float32 from :func:`ceiling_pass` (``tile_volumes=True``):
        each candidate's visible volume per tile, for :meth:`tile_bound`.
    azimuths, fov_deg, sectors : optional directional candidates: ``azimuths`` (n,) degrees, one
        per candidate (NaN: all around), with the field of view ``fov_deg``, or ``sectors`` from
        :func:`repro.engine.viewsheds.sectors_for`; a candidate's g is its cell's cut to its
        sector. Candidates on one cell and mount share one sweep and one slot of the table of
        windows; a ``table`` must hold the cut g.
    """

    def __init__(self, heights, candidates, k, top=1.0, sensor_height=0.0, table=None, tiles=None,
                 cache_rows=True, max_range=None, region=None, window_cache_gib: float = 0.0, azimuths=None,
                 fov_deg: float = 360.0, sectors=None, tile_volumes=None):
        self.heights = as_heights(heights)
        self.candidates = as_candidates(self.heights, candidates)
        self.k = int(k)
        self.top = np.float32(check_top(self.heights, top))
        self.sensor_heights = sensor_heights(sensor_height, len(self.candidates))
        self.rc = range_cells(max_range, self.heights.shape)
        n = len(self.candidates)
        m = self.heights.shape[0]
        # a ranged candidate's row sums cover its window's rows
        rows = m if self.rc < 0 else min(m, 2 * range_window(m, 1, 0, 0, self.rc)[1] - 1)
        if table is not None and (table.dtype != np.float32 or table.shape != (n,) + self.heights.shape):
            raise ReproError("table must be float32 (n_candidates, M, N) for these candidates")
        self.table = table
        self.psi = empty_psi(self.heights.shape, self.k, float(self.top))
        self.region = None if region is None else check_region(region, self.heights.shape)
        if self.region is not None:
            # outside the region Psi starts at the surface: every e_x >= heights (rounded alike),
            # so no sensor changes it there and every gain term there is max(0, h - max(h, e)) = 0
            self.psi[:, ~self.region] = self.heights.astype(np.float32)[~self.region]
        self.step = 0
        self.stamp = np.zeros(m, dtype=np.int64)
        self.cache_rows = bool(cache_rows)
        self.since = np.full(n, -1, dtype=np.int64)
        self.rs = np.empty((n, rows, self.k), dtype=np.float32) if self.cache_rows else None
        self.tile, n_tr, self.n_tile_cols = _tile_grid(self.heights.shape, self.rc)
        if tiles is not None and self.cache_rows:
            if tiles.dtype != np.uint64 or tiles.shape != (n, _tile_words(n_tr, self.n_tile_cols, self.rc)):
                raise ReproError("tiles must come from ceiling_pass for these candidates")
            self.tiles = tiles
        else:
            self.tiles = np.zeros((0, 1), dtype=np.uint64)
        self.tile_stamp = np.zeros(n_tr * self.n_tile_cols, dtype=np.int64)
        self.last = np.zeros((n, self.k)) if self.cache_rows else None
        self.area = cell_area(self.heights.shape)
        self.free_volume = free_volume(self.heights, float(self.top), self.region)
        self.n_evaluations = 0
        self._changed = np.empty(m, dtype=np.bool_)
        self._changed_tiles = np.empty((m, self.n_tile_cols), dtype=np.bool_)
        if self.rc >= 0:
            # ranged: where each row last changed, per tile column (a re-evaluation refreshes only the
            # rows that changed within its window), and each row's volumes (a step updates only the
            # rows of its window: the volumes cost the window, not the map)
            self.stamp2 = np.zeros((m, self.n_tile_cols), dtype=np.int64)
            self._row_vol = np.empty((self.k, m), dtype=np.float64)
            _row_volumes(self.psi, self.top, _NO_REGION if self.region is None else self.region, self._row_vol, 0, m)
            self._ws = scratch_buffers(m, self.heights.shape[1], self.rc)
            self._gw = np.empty(window_cells(m, self.heights.shape[1], self.rc), dtype=np.float32)
        else:
            self.stamp2 = np.zeros((m, 1), dtype=np.int64)
        self.heights_t = transposed(self.heights) if table is None else None
        self._bufs = None
        self.slot_on_second = False
        self.tile_volumes = None
        if tile_volumes is not None:
            T = 64 if self.rc >= 0 else n_tr * self.n_tile_cols
            if tile_volumes.dtype != np.float32 or tile_volumes.shape != (n, T):
                raise ReproError("tile_volumes must come from ceiling_pass(tile_volumes=True) for these candidates")
            self.tile_volumes = tile_volumes
            self._h32 = self.heights.astype(np.float32)
            self._tdef = np.zeros((self.k, n_tr * self.n_tile_cols), dtype=np.float64)
            _tile_deficits(self.psi, self._h32, self.tile, self.n_tile_cols, self._tdef, 0, n_tr, 0, self.n_tile_cols)
        self._sec, self._masks = _sectors(sectors, azimuths, fov_deg, self.heights.shape, self.rc, n)
        self.directional = bool(self._sec.shape[0])
        if self.directional:  # one sweep per cell and mount, shared by its azimuths
            key = np.column_stack([self.candidates.astype(np.float64), self.sensor_heights])
            _, self._cell_id = np.unique(key, axis=0, return_inverse=True)
            self._cell_id = np.ascontiguousarray(self._cell_id.ravel(), dtype=np.int64)
            n_cells = int(self._cell_id.max()) + 1 if n else 0
        else:
            self._cell_id = np.zeros(0, dtype=np.int64)
            n_cells = n
        self._wcache = None
        if table is None and self.cache_rows and window_cache_gib > 0:
            cells = window_cells(m, self.heights.shape[1], self.rc)
            n_slots = min(n_cells, int(window_cache_gib * 2**30 // (cells * 4)))
            if n_slots > 0:
                self._wcache = np.empty((n_slots, cells), dtype=np.float32)
                self._wslot = np.full(n_cells, -1, dtype=np.int64)
                self._wfilled = np.zeros(n_cells, dtype=np.bool_)
                self._owner = np.full(n_slots, -1, dtype=np.int64)
                self._hand = np.zeros(1, dtype=np.int64)
                self.slot_on_second = n_slots < n_cells

    def g(self, i: int) -> np.ndarray:
        """g of candidate ``i`` (a table row, or swept now)."""
        if self.table is not None:
            return self.table[i]
        out = np.empty(self.heights.shape, dtype=np.float32)
        r, c = self.candidates[i]
        h = self.heights
        sweep_full(h, transposed(h) if self.heights_t is None else self.heights_t, r, c, self.sensor_heights[i],
                    self.rc, scratch_buffers(h.shape[0], h.shape[1], self.rc), out)
        if self.directional and self._sec[i] >= 0:
            cut_map(out, r, c, self._masks, self._sec[i])
        return out

    def evaluate(self, idx, full: bool = False) -> np.ndarray:
        """V_i(x, P) for candidates ``idx``: (len(idx), k) float64, domain units."""
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        out = np.empty((len(idx), self.k), dtype=np.float64)
        if len(idx) == 0:
            return out
        if self.directional and self.table is None:
            # by cell, so that a cell's azimuths meet in one block and share its sweep (and its slot
            # of the table of windows is filled once, before any of them reads it)
            cid = self._cell_id[idx]
            if np.any(np.diff(cid) < 0) or np.any((np.diff(cid) == 0) & (np.diff(idx) < 0)):
                perm = np.lexsort((idx, cid))
                out[perm] = self.evaluate(idx[perm], full)
                return out
        if self.cache_rows:
            since = np.full(len(idx), -1, dtype=np.int64) if full else self.since[idx]
            stamp, rs, slot, n_blocks = self.stamp, self.rs, idx, block_count(len(idx))
            tiles, tile_stamp, last = self.tiles, self.tile_stamp, self.last
        else:
            stamp, since, rs, slot, n_blocks = _one_shot(len(idx), self.psi)
            tiles, tile_stamp, last = _NO_TILES(rs, self.psi)
        if self.table is not None:
            _eval_table(self.table, idx, self.psi, self.top, stamp, since, rs, slot, out, n_blocks,
                        tiles, tile_stamp, last, self.candidates, self.rc, self.tile, self.n_tile_cols)
        else:
            _eval_streamed(
                self.heights, self.heights_t, self.candidates, self.sensor_heights, idx, self.psi, self.top,
                stamp, since, rs, slot, out, n_blocks, tiles, tile_stamp, last, self.rc,
                self.stamp2, self.tile if self.rc >= 0 else max(self.heights.shape), self.n_tile_cols,
                *self._window_cache(idx), self._sec, self._masks, self._cell_id, *self._buffers(n_blocks),
            )
        if self.cache_rows:
            self.since[idx] = self.step
        self.n_evaluations += len(idx)
        return out * self.area

    def add(self, i: int, g: np.ndarray | None = None) -> None:
        """Add candidate ``i`` to P (``g``: its viewshed, if already at hand)."""
        if self.rc >= 0:
            self._add_window(i, g)
            return
        g = self.g(i) if g is None else g
        _insert_rows(self.psi, np.ascontiguousarray(g), self.top, self._changed, self.tile, self._changed_tiles)
        self.step += 1
        self.stamp[self._changed] = self.step
        t = self.tile
        n_tr = len(self.tile_stamp) // self.n_tile_cols
        pad = n_tr * t - self._changed_tiles.shape[0]
        ct = np.pad(self._changed_tiles, ((0, pad), (0, 0))).reshape(n_tr, t, self.n_tile_cols).any(axis=1)
        self.tile_stamp[ct.ravel()] = self.step
        if self.tile_volumes is not None:
            _tile_deficits(self.psi, self._h32, self.tile, self.n_tile_cols, self._tdef, 0, n_tr, 0, self.n_tile_cols)

    def _buffers(self, n_blocks: int):
        """The blocks' sweep buffers, kept across evaluations (:func:`_block_buffers`)."""
        if self._bufs is None or self._bufs[0].shape[0] < n_blocks:
            self._bufs = _block_buffers(max(n_blocks, 8 * nb.get_num_threads()), self.heights.shape, self.rc)
        return self._bufs

    def _window_cache(self, idx):
        """(slot of each candidate, the cache, filled flags) for :func:`_eval_streamed`: the
        candidates of ``idx`` that this evaluation sweeps take free slots (:func:`_cache_slots`)."""
        if self._wcache is None:
            return _NO_CACHE
        live = idx if not self.tiles.shape[0] else idx[_stale_of(
            idx, self.since[idx], self.tiles, self.tile_stamp, self.rc, self.tile, self.n_tile_cols, self.candidates,
            self.heights.shape[0], self.heights.shape[1])]
        if self.slot_on_second:
            # when the table cannot hold every cell, a slot for a candidate met the second time: most
            # are evaluated once and never again, and a slot's first touch costs its pages (on this
            # VM 2.5 s per GiB, more than the sweep it saves once)
            live = live[self.since[live] >= 0]
        _cache_slots(self._cell_id[live] if self.directional else live, self._wslot, self._wfilled, self._owner,
                     self._hand)
        return self._wslot, self._wcache, self._wfilled

    def _add_window(self, i, g):
        """:meth:`add` for a ranged sensor: only its window of Psi, its stamps and its rows' volumes."""
        m, n_cols = self.heights.shape
        r0, c0 = self.candidates[i]
        if g is not None or self.table is not None:  # a map-wide g
            g = np.ascontiguousarray(self.table[i] if g is None else g)
            ra, rb, ca, cb = range_window(m, n_cols, r0, c0, self.rc)
            gr, gc = 0, 0
        else:
            ra, rb, ca, cb = sweep_window(self.heights, self.heights_t, r0, c0, self.sensor_heights[i], self.rc, self._ws,
                                       self._gw)
            g, gr, gc = self._gw[: (rb - ra) * (cb - ca)].reshape(rb - ra, cb - ca), ra, ca
            if self.directional and self._sec[i] >= 0:
                cut_copy(self._gw, g, ra, rb, ca, cb, r0, c0, self._masks, self._sec[i], ra, ca)
        _insert_window(self.psi, g, gr, gc, self.top, ra, rb, ca, cb, self._changed, self.tile, self._changed_tiles)
        self.step += 1
        rows = self._changed[ra:rb]
        self.stamp[ra:rb][rows] = self.step
        ct = self._changed_tiles[ra:rb]
        self.stamp2[ra:rb][ct] = self.step
        t = self.tile
        for tr in range(ra // t, (rb - 1) // t + 1):
            lo, hi = max(tr * t, ra), min((tr + 1) * t, rb)
            hit = ct[lo - ra : hi - ra].any(axis=0)
            self.tile_stamp[tr * self.n_tile_cols + np.flatnonzero(hit)] = self.step
        _row_volumes(self.psi, self.top, _NO_REGION if self.region is None else self.region, self._row_vol, ra, rb)
        if self.tile_volumes is not None:
            _tile_deficits(self.psi, self._h32, t, self.n_tile_cols, self._tdef, ra // t, (rb - 1) // t + 1, ca // t,
                           (cb - 1) // t + 1)

    def tile_bound(self, idx, weights) -> np.ndarray | None:
        """An upper bound on G_k(x, P) = weights . V(x, P) for candidates ``idx``, cheap (no sweep, no
        row): over the tiles x sees into, sum_i w_i min(x's visible volume there, what order i can
        still gain there), from each candidate's tile volumes (``tile_volumes``) and the tiles'
        deficits, kept as P grows. It holds in exact arithmetic for every cell (V_i <= top - e and
        V_i <= Psi_i - max(Psi_{i-1}, h)); computed sums are within the float32 row-sum rounding
        that :func:`repro.placement.problem.bound_slack` covers. None without tile volumes."""
        if self.tile_volumes is None:
            return None
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        w = np.ascontiguousarray(weights, dtype=np.float64)
        if len(w) != self.k:
            raise ReproError(f"need {self.k} weights for a bound on G_{self.k}, got {len(w)}")
        out = np.empty(len(idx), dtype=np.float64)
        if len(idx):
            _tile_bounds(idx, self.tile_volumes, self._tdef, w, self.candidates, self.rc, self.tile, self.n_tile_cols,
                         self.heights.shape[0], self.heights.shape[1], self.area, out)
        return out

    def volumes(self) -> np.ndarray:
        """A_1..A_k of P (within the region, if any). Ranged: the sum of per-row volumes, each row
        summed in float64 (updated where a sensor changed Psi), not numpy's pairwise sum over the
        map: the two agree to rounding (~1e-16 relative)."""
        if self.rc >= 0:
            return self.area * self._row_vol.sum(axis=1)
        return order_volumes(self.psi, float(self.top), self.region)

    def fractions(self) -> np.ndarray:
        """Order-1..k coverage of P: A_i / V_free."""
        return self.volumes() / self.free_volume
