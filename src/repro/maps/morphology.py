"""Urban morphology of footprint masks: the statistics that drive visibility.

Small pure functions on a boolean mask (``True`` = building, rows north to south, square cells of
``cell_m`` metres). They compare the synthetic generator with real footprints (the calibration
report) on what decides how far a street sensor sees, not only on the building fraction:

- :func:`open_runs`: lengths (metres) of maximal runs of street cells along rows, columns and the
  two diagonals: how far one sees down a street, a gap or a yard, before a building or the map's
  edge. A diagonal step is sqrt(2) cells long.
- :func:`orientation_spread`: the distribution of building-edge orientations (the street grid's
  directions), as an edge-weighted histogram of gradient orientations mod 180 degrees; its spread
  as ``1 - R4``, R4 the mean resultant length of the quadrupled angles (so a grid of perpendicular
  streets is as ordered at 0/90 degrees as rotated by 45: spread 0; edges in every direction:
  spread near 1), and the orientation entropy of the 36-bin histogram (Boeing 2019, nats; uniform
  over the bins: log 36 = 3.58; a perfect 0/90 grid: log 4 = 1.39 when the staircase of
  rasterization spreads each direction over its neighbouring bin, log 2 = 0.69 at best).
- :func:`building_fraction`, :func:`footprint_areas` (4-connected components, as the flood fill
  of :func:`repro.maps.environments.label_buildings` finds buildings).
- :func:`map_statistics` (one map to one row), :func:`summarise` (a set of maps to one table and
  the pooled distributions), :func:`ks_distance` (two samples' Kolmogorov-Smirnov distance).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import ndimage

__all__ = ["DIRECTIONS", "as_mask", "building_fraction", "footprint_areas", "open_runs", "run_stats",
           "orientation_histogram", "orientation_spread", "map_statistics", "summarise", "ks_distance",
           "quantiles"]

#: The four line directions of :func:`open_runs` and the length of one step along each, in cells.
DIRECTIONS = {"rows": 1.0, "cols": 1.0, "diag": float(np.sqrt(2.0)), "anti": float(np.sqrt(2.0))}


def as_mask(mask) -> np.ndarray:
    """A 2D bool array (True = building) from a mask, a labels array or a height map (> 0)."""
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"a mask is 2D, got shape {m.shape}")
    return m > 0 if m.dtype != bool else m


def building_fraction(mask) -> float:
    """Share of building cells in ``mask`` (0..1)."""
    m = as_mask(mask)
    return float(m.mean()) if m.size else 0.0


def footprint_areas(mask, cell_m: float = 1.0) -> np.ndarray:
    """Areas in m^2 (float64, one per building) of the 4-connected components of ``mask``."""
    lab, n = ndimage.label(as_mask(mask))
    if n == 0:
        return np.zeros(0)
    return np.bincount(lab.ravel(), minlength=n + 1)[1:].astype(np.float64) * float(cell_m) ** 2


def _runs_along_rows(street: np.ndarray) -> np.ndarray:
    """Lengths (cells, int64) of maximal runs of True along each row of a 2D bool array."""
    h, w = street.shape
    if street.size == 0:
        return np.zeros(0, dtype=np.int64)
    pad = np.zeros((h, w + 1), dtype=np.int8)  # a False column ends every row's last run
    pad[:, :w] = street
    flat = np.concatenate([[0], pad.ravel()])
    d = np.diff(flat)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return (ends - starts).astype(np.int64)


def _shear(a: np.ndarray) -> np.ndarray:
    """Anti-diagonals of ``a`` as the columns of a (H, W + H - 1) array (False elsewhere): row i of
    ``a`` shifted right by i, so cells with i + j = c land in column c (top to bottom)."""
    h, w = a.shape
    out = np.zeros((h, w + h - 1), dtype=bool)
    rows = np.repeat(np.arange(h), w)
    cols = rows + np.tile(np.arange(w), h)
    out[rows, cols] = a.ravel()
    return out


def open_runs(mask, direction: str = "rows", cell_m: float = 1.0) -> np.ndarray:
    """Lengths in metres (float64) of the maximal runs of street cells (``mask`` False) along
    ``direction``: ``"rows"`` (west-east), ``"cols"`` (north-south), ``"diag"`` (north-west to
    south-east) or ``"anti"`` (north-east to south-west). A run of n cells is n x ``cell_m``
    metres along rows and columns and n x sqrt(2) x ``cell_m`` along the diagonals. Runs that
    reach the map's edge are cut there (what a crop of that size shows). Order: line by line."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, got {direction!r}")
    street = ~as_mask(mask)
    if direction == "cols":
        street = street.T
    elif direction == "anti":
        street = _shear(street).T
    elif direction == "diag":
        street = _shear(street[:, ::-1]).T
    n = _runs_along_rows(np.ascontiguousarray(street))
    return n * (DIRECTIONS[direction] * float(cell_m))


def quantiles(x, qs=(0.5, 0.9)) -> list[float]:
    """Quantiles of ``x`` (NaN for an empty sample)."""
    x = np.asarray(x, dtype=np.float64)
    return [float(np.quantile(x, q)) if x.size else float("nan") for q in qs]


def run_stats(runs) -> dict:
    """Median and p90 of run lengths (per run), and the length-weighted median: the run through a
    random street cell (what a sensor standing there sees along that direction), in metres."""
    r = np.asarray(runs, dtype=np.float64)
    med, p90 = quantiles(r)
    if r.size:
        order = np.sort(r)
        cw = np.cumsum(order)
        cell_median = float(order[np.searchsorted(cw, 0.5 * cw[-1])])
    else:
        cell_median = float("nan")
    return {"median_m": med, "p90_m": p90, "cell_median_m": cell_median, "n_runs": int(r.size)}


def orientation_histogram(mask, bins: int = 36, sigma: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Edge-weighted histogram of edge orientations mod 180 degrees: (weights (bins,) float64
    summing to the total gradient magnitude, bin edges in degrees). The mask is smoothed by a
    Gaussian of ``sigma`` cells (softening the staircase of rasterized edges), the gradient taken
    by Sobel filters (the map's edge replicated, so it adds no edge); an edge runs perpendicular to
    its gradient, at angle atan2(gx, gy) counter-clockwise from east (gx, gy: the derivatives along
    columns (east) and rows (south))."""
    f = as_mask(mask).astype(np.float64)
    if sigma > 0:
        f = ndimage.gaussian_filter(f, sigma, mode="nearest")
    gy = ndimage.sobel(f, axis=0, mode="nearest")  # d/d(row), rows going south
    gx = ndimage.sobel(f, axis=1, mode="nearest")  # d/d(col), going east
    mag = np.hypot(gx, gy).ravel()
    # gradient (east, north) = (gx, -gy); the edge is perpendicular to it
    theta = np.degrees(np.arctan2(gx, gy)).ravel() % 180.0
    edges = np.linspace(0.0, 180.0, bins + 1)
    keep = mag > 1e-9
    w, _ = np.histogram(theta[keep], bins=edges, weights=mag[keep])
    return w, edges


def orientation_spread(mask, bins: int = 36, sigma: float = 1.0) -> dict:
    """Spread of the edge orientations of :func:`orientation_histogram`.

    Returns ``spread`` = 1 - R4 (0: every edge in one grid of perpendicular directions, at any
    rotation; near 1: edges in every direction), R4 = |sum w exp(4 i theta)| / sum w over the
    histogram's bin centres; ``entropy`` (nats) of the normalised histogram; ``dominant_deg`` the
    grid's direction mod 90 degrees (NaN without edges); ``edge_weight`` the total gradient (0 for
    a map without building edges, whose spread and entropy are NaN)."""
    w, edges = orientation_histogram(mask, bins, sigma)
    total = float(w.sum())
    if total <= 0:
        return {"spread": float("nan"), "entropy": float("nan"), "dominant_deg": float("nan"), "edge_weight": 0.0}
    c = np.radians(0.5 * (edges[:-1] + edges[1:]))
    z = np.sum(w * np.exp(4j * c)) / total
    p = w / total
    nz = p[p > 0]
    return {"spread": float(1.0 - abs(z)), "entropy": float(-np.sum(nz * np.log(nz))),
            "dominant_deg": float(np.degrees(np.angle(z)) / 4.0 % 90.0), "edge_weight": total}


def map_statistics(mask, cell_m: float = 1.0) -> dict:
    """One map's row: building fraction, number of buildings, median footprint area (m^2),
    orientation spread and entropy, and per direction the median / p90 / length-weighted median
    run (metres, :func:`run_stats`)."""
    m = as_mask(mask)
    areas = footprint_areas(m, cell_m)
    o = orientation_spread(m)
    row = {"building_fraction": building_fraction(m), "n_buildings": int(areas.size),
           "area_median_m2": float(np.median(areas)) if areas.size else float("nan"),
           "orientation_spread": o["spread"], "orientation_entropy": o["entropy"]}
    for d in DIRECTIONS:
        s = run_stats(open_runs(m, d, cell_m))
        row.update({f"{d}_median_m": s["median_m"], f"{d}_p90_m": s["p90_m"], f"{d}_cell_median_m": s["cell_median_m"]})
    return row


def summarise(masks, cell_m: float = 1.0, ids=None) -> tuple[pd.DataFrame, dict]:
    """A set of maps (an iterable of 2D masks, all at ``cell_m``) into one table and pooled samples.

    Returns ``(table, pooled)``: ``table`` one :func:`map_statistics` row per map (index ``ids``
    or 0..n-1); ``pooled`` the distributions over all maps: ``areas_m2`` (every building),
    ``runs`` (direction -> every run in metres, rows / cols / diag / anti, and ``diagonals`` both
    diagonals together), ``orientation`` (the summed histogram weights, 36 bins mod 180 degrees)."""
    rows, areas, hist = [], [], np.zeros(36)
    runs = {d: [] for d in DIRECTIONS}
    for m in masks:
        m = as_mask(m)
        rows.append(map_statistics(m, cell_m))
        areas.append(footprint_areas(m, cell_m))
        for d in DIRECTIONS:
            runs[d].append(open_runs(m, d, cell_m))
        hist += orientation_histogram(m)[0]
    table = pd.DataFrame(rows, index=list(ids) if ids is not None else None)
    cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0)  # noqa: E731
    pooled_runs = {d: cat(v) for d, v in runs.items()}
    pooled_runs["diagonals"] = np.concatenate([pooled_runs["diag"], pooled_runs["anti"]])
    return table, {"areas_m2": cat(areas), "runs": pooled_runs, "orientation": hist, "n_maps": len(rows)}


def ks_distance(a, b) -> float:
    """Two-sample Kolmogorov-Smirnov distance: the largest gap between the empirical CDFs of
    ``a`` and ``b`` (0..1; NaN if either is empty)."""
    a, b = np.sort(np.asarray(a, dtype=np.float64)), np.sort(np.asarray(b, dtype=np.float64))
    if a.size == 0 or b.size == 0:
        return float("nan")
    x = np.concatenate([a, b])
    fa = np.searchsorted(a, x, side="right") / a.size
    fb = np.searchsorted(b, x, side="right") / b.size
    return float(np.max(np.abs(fa - fb)))
