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

from repro.errors import ReproError
from repro.visibility import _as_candidates, _as_heights, _n_blocks, _sweep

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
    if int(k) != k or k < 1:
        raise ReproError(f"k (the order of coverage) must be an integer >= 1, got {k!r}")
    return 0.5 ** np.arange(int(k), dtype=np.float64)


def check_weights(weights, k: int | None = None) -> np.ndarray:
    """Validate weights: finite, >= 0, one per order. Returns float64 (k,).

    Non-increasing weights make f_k submodular (the paper's Proposition 2); others are allowed
    here (the bound checks need them) and callers that rely on the bound warn about them.
    """
    w = np.asarray(weights, dtype=np.float64).ravel()
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ReproError(f"weights must be finite numbers >= 0, got {list(np.asarray(weights).ravel())}")
    if k is not None and w.size != k:
        raise ReproError(f"need {k} weights (one per order 1..{k}), got {w.size}")
    return w


def check_top(heights: np.ndarray, top: float) -> np.float32:
    """The domain top as float32; every obstacle must fit below it."""
    t = float(top)
    if not np.isfinite(t) or t <= 0:
        raise ReproError(f"top must be a finite number > 0, got {top!r}")
    hmax = float(np.max(heights))
    if hmax > t:
        raise ReproError(
            f"obstacles reach {hmax:g} but the domain top is {t:g}; rescale the heights into [0, top] or raise top"
        )
    return np.float32(t)


def free_volume(heights, top: float = 1.0) -> float:
    """V_free = dx^2 * sum(top - heights), heights rounded to float32 like every g."""
    h = _as_heights(heights)
    t = check_top(h, top)
    h32 = h.astype(np.float32).astype(np.float64)
    return cell_area(h.shape) * float(np.sum(np.float64(t) - h32))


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


@nb.njit(cache=True, parallel=True)
def _insert(psi, g, top):
    n_rows, n_cols = g.shape
    for r in nb.prange(n_rows):
        for c in range(n_cols):
            e = np.float32(g[r, c])
            if e > top:
                e = top
            _insert_value(psi, r, c, e)


@nb.njit(cache=True, fastmath=True)
def _gain_one(g, psi, top, out):
    """out[l] = sum over columns of max(0, Psi_l - max(Psi_{l-1}, e)) for one candidate's g."""
    k, n_rows, n_cols = psi.shape
    for l in range(k):
        out[l] = 0.0
    for r in range(n_rows):
        acc = np.float32(0.0)
        p0 = psi[0, r]
        gr = g[r]
        for c in range(n_cols):
            e = min(np.float32(gr[c]), top)
            acc += max(p0[c] - e, np.float32(0.0))
        out[0] += acc
        for l in range(1, k):
            lo = psi[l - 1, r]
            hi = psi[l, r]
            acc = np.float32(0.0)
            for c in range(n_cols):
                e = min(np.float32(gr[c]), top)
                acc += max(hi[c] - max(lo[c], e), np.float32(0.0))
            out[l] += acc


@nb.njit(cache=True, parallel=True)
def _gains_table(table, idx, psi, top, out):
    for q in nb.prange(idx.shape[0]):
        _gain_one(table[idx[q]], psi, top, out[q])


@nb.njit(cache=True, parallel=True)
def _gains_streamed(heights, cand, sensor_height, psi, top, out, n_blocks):
    n = cand.shape[0]
    n_rows, n_cols = heights.shape
    for b in nb.prange(n_blocks):
        Z = np.empty((n_rows, n_cols), dtype=np.float64)
        gbuf = np.empty((n_rows, n_cols), dtype=np.float32)
        lo = b * n // n_blocks
        hi = (b + 1) * n // n_blocks
        for i in range(lo, hi):
            _sweep(heights, cand[i, 0], cand[i, 1], sensor_height, Z, gbuf)
            _gain_one(gbuf, psi, top, out[i])


@nb.njit(cache=True, parallel=True)
def _kmin_blocks(heights, cand, sensor_height, top, acc):
    n_blocks, k, n_rows, n_cols = acc.shape
    n = cand.shape[0]
    for b in nb.prange(n_blocks):
        Z = np.empty((n_rows, n_cols), dtype=np.float64)
        gbuf = np.empty((n_rows, n_cols), dtype=np.float32)
        psi = acc[b]
        lo = b * n // n_blocks
        hi = (b + 1) * n // n_blocks
        for i in range(lo, hi):
            _sweep(heights, cand[i, 0], cand[i, 1], sensor_height, Z, gbuf)
            for r in range(n_rows):
                for c in range(n_cols):
                    e = gbuf[r, c]
                    if e > top:
                        e = top
                    _insert_value(psi, r, c, e)


@nb.njit(cache=True, parallel=True)
def _kmin_table(table, top, psi):
    n = table.shape[0]
    k, n_rows, n_cols = psi.shape
    for r in nb.prange(n_rows):
        for i in range(n):
            for c in range(n_cols):
                e = table[i, r, c]
                if e > top:
                    e = top
                _insert_value(psi, r, c, e)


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
    _insert(psi, np.ascontiguousarray(g), np.float32(top))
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


def gains_from_table(table: np.ndarray, psi: np.ndarray, top: float = 1.0, idx=None) -> np.ndarray:
    """V_i(x, P) for the candidates ``idx`` (default: all rows of ``table``).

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
        _gains_table(table, idx, psi, np.float32(top), out)
    return out * cell_area(psi.shape[1:])


def gains_streamed(heights, candidates, psi: np.ndarray, top: float = 1.0, sensor_height: float = 0.0) -> np.ndarray:
    """V_i(x, P) for every candidate without a table: each viewshed is swept and reduced at once.

    Same values as :func:`gains_from_table` bit for bit; memory O(threads * M * N).
    Returns (n, k) float64.
    """
    h = _as_heights(heights)
    cand = _as_candidates(h, candidates)
    _check_psi(psi, h.shape)
    out = np.empty((len(cand), psi.shape[0]), dtype=np.float64)
    if len(cand):
        _gains_streamed(h, cand, float(sensor_height), psi, np.float32(top), out, _n_blocks(len(cand)))
    return out * cell_area(h.shape)


def kmin_streamed(heights, candidates, k: int, top: float = 1.0, sensor_height: float = 0.0) -> np.ndarray:
    """Psi (k, M, N) of all ``candidates`` at once, streamed (no table)."""
    h = _as_heights(heights)
    cand = _as_candidates(h, candidates)
    n_blocks = max(1, min(len(cand), nb.get_num_threads()))
    acc = np.full((n_blocks, int(k)) + h.shape, np.float32(top), dtype=np.float32)
    if len(cand):
        _kmin_blocks(h, cand, float(sensor_height), np.float32(top), acc)
    return np.ascontiguousarray(_merge_blocks(acc))


def ceiling_psi(heights, candidates, k: int, top: float = 1.0, sensor_height: float = 0.0, table=None) -> np.ndarray:
    """Psi of every candidate at once: what the candidates can see at best (the ceiling).

    Uses ``table`` when given (its rows must be the candidates' g), else the streamed kernel.
    """
    if table is not None:
        if table.dtype != np.float32 or table.ndim != 3:
            raise ReproError("table must be a float32 (n, M, N) array from total_viewshed")
        psi = empty_psi(table.shape[1:], k, top)
        _kmin_table(table, np.float32(top), psi)
        return psi
    return kmin_streamed(heights, candidates, k, top, sensor_height)
