"""Dataset geometry: the principal value analysis the paper uses to explain why D_+ trains better.

The paper builds "the coordinate frame constructed by the principal value analysis of D_+",
projects X samples drawn uniformly from each of D_0, D_eps and D_+ onto it, and compares the
variances of the projections per component, sorted, from the 11,000-th on (of D_+'s 24,697): D_+
is "significantly fuller" than D_0. Here a sample is a network input (heights, Psi_1, Psi_2,
Psi_3) flattened to ``4 * M * N`` numbers (optionally the labels instead).

Memory: the frame is never formed. With ``F`` the D_+ samples (centred by their mean) and ``Y``
any other samples, the Gram matrix ``F F^T = U S^2 U^T`` gives the frame's directions
``F^T U S^-1``, and the projections of ``Y`` are ``(Y - mu) F^T U S^-1``: two n x n products
accumulated one channel at a time from the memory-mapped chunks. Peak memory is about
``max(2 n^2 * 8 + n * M * N * 12, 3 n^2 * 8)`` bytes (the Gram matrix, one product, one channel of
the samples in float32 and float64; then the eigendecomposition's workspace): about 15 GB at the
paper's n = 24,697 samples of 128^2, which fits a 24 GiB machine.

"Fuller", measured: the share of the projected variance beyond the paper's index (tail energy)
and the effective rank (the exponential of the entropy of the normalized variances; Roy &
Vetterli 2007), each with a bootstrap interval over the X samples.
"""

from __future__ import annotations

import time

import numpy as np

from repro.base.errors import ReproError
from repro.learned.data import MemmapCache, SampleRef

__all__ = ["channel_block", "Frame", "build_frame", "project", "spectrum", "tail_energy", "effective_rank",
           "bootstrap", "PAPER_START", "PAPER_RANK"]

PAPER_START = 11000  # the paper's plot starts at the 11,000-th singular value
PAPER_RANK = 24697  # of D_+'s samples


class _Reader:
    def __init__(self):
        self.arr = MemmapCache()


def channel_block(refs: list[SampleRef], channel: int, what: str = "x", reader: _Reader | None = None) -> np.ndarray:
    """One channel of ``refs`` flattened: (len(refs), M * N) float32 (``what``: 'x' inputs, 'y' labels)."""
    rd = reader or _Reader()
    rows = [np.asarray(rd.arr(getattr(r, what))[r.row, channel], dtype=np.float32).ravel() for r in refs]
    return np.stack(rows)


class Frame:
    """The principal frame of a sample set: its mean, and the eigenpairs of its centred Gram matrix."""

    def __init__(self, refs, mean, U, s, what, n_channels, timings):
        self.refs = refs
        self.mean = mean  # (C, M * N) float64
        self.U = U  # (n, r)
        self.s = s  # (r,) singular values, descending
        self.what = what
        self.n_channels = n_channels
        self.timings = timings

    @property
    def rank(self) -> int:
        return len(self.s)


def build_frame(refs: list[SampleRef], what: str = "x", rtol: float = 1e-6) -> Frame:
    """The frame of ``refs`` (its principal directions), via the Gram matrix; directions whose
    singular value is below ``rtol`` times the largest are dropped (numerical rank)."""
    if len(refs) < 2:
        raise ReproError(f"a principal frame needs at least 2 samples, got {len(refs)}")
    t0 = time.perf_counter()
    rd = _Reader()
    C = rd.arr(getattr(refs[0], what)).shape[1]
    n = len(refs)
    G = np.zeros((n, n))
    means = []
    for ch in range(C):
        B = channel_block(refs, ch, what, rd).astype(np.float64)
        mu = B.mean(axis=0)
        B -= mu
        G += B @ B.T
        means.append(mu)
        del B
    t1 = time.perf_counter()
    from scipy.linalg import eigh

    lam, U = eigh(G, overwrite_a=True, check_finite=False)
    del G
    order = np.argsort(lam)[::-1]
    lam, U = np.clip(lam[order], 0, None), U[:, order]
    s = np.sqrt(lam)
    keep = s > rtol * s[0] if s[0] > 0 else np.zeros(len(s), dtype=bool)
    return Frame(refs, np.stack(means), U[:, keep], s[keep], what, C,
                 {"gram_s": t1 - t0, "eigh_s": time.perf_counter() - t1, "n": n, "features": int(C * len(means[0]))})


def project(frame: Frame, refs: list[SampleRef]) -> np.ndarray:
    """Coordinates of ``refs`` in ``frame``: (len(refs), frame.rank) float64."""
    rd = _Reader()
    K = np.zeros((len(refs), len(frame.refs)))
    for ch in range(frame.n_channels):
        F = channel_block(frame.refs, ch, frame.what, rd).astype(np.float64) - frame.mean[ch]
        Y = channel_block(refs, ch, frame.what, rd).astype(np.float64) - frame.mean[ch]
        K += Y @ F.T
    return K @ (frame.U / frame.s)


def spectrum(P: np.ndarray) -> np.ndarray:
    """Variance of each projection (column of ``P``), sorted descending: (rank,)."""
    return np.sort(P.var(axis=0))[::-1]


def tail_energy(var: np.ndarray, start: int) -> float:
    """Share of the total variance in the components from index ``start`` (0-based) on."""
    tot = float(var.sum())
    return float(var[start:].sum()) / tot if tot > 0 else 0.0


def effective_rank(var: np.ndarray) -> float:
    """exp(entropy) of the normalized variances: 1 for a line, the rank for a round cloud."""
    p = var[var > 0] / var.sum()
    return float(np.exp(-(p * np.log(p)).sum()))


def bootstrap(P: np.ndarray, start: int, n_boot: int = 200, seed: int = 0) -> dict:
    """Tail energy and effective rank of ``P``'s spectrum, with 95% intervals over resampled rows."""
    rng = np.random.default_rng(seed)
    te, er = [], []
    for _ in range(n_boot):
        idx = rng.integers(len(P), size=len(P))
        v = spectrum(P[idx])
        te.append(tail_energy(v, start))
        er.append(effective_rank(v))
    v = spectrum(P)
    q = lambda a: [float(np.percentile(a, 2.5)), float(np.percentile(a, 97.5))]  # noqa: E731
    return {"tail_energy": tail_energy(v, start), "tail_energy_ci": q(te), "effective_rank": effective_rank(v),
            "effective_rank_ci": q(er), "boot_tail": np.asarray(te), "boot_rank": np.asarray(er)}
