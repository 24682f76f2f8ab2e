"""Shared fixtures: small urban-like height maps, seeded."""

import numpy as np
import pytest
from scipy import ndimage


def blocky_map(size: int, seed: int, block: int = 4, density: float = 0.3) -> np.ndarray:
    """Rectangular buildings on a grid of ``block``-cell lots, heights U(0, 1) rounded to float32."""
    rng = np.random.default_rng(seed)
    n = -(-size // block)
    lots = rng.uniform(size=(n, n)) < density
    mask = lots.repeat(block, 0).repeat(block, 1)[:size, :size]
    # carve streets between lots so buildings stay separate
    mask[::block, :] = False
    mask[:, ::block] = False
    labels, nb = ndimage.label(mask)
    h = np.concatenate([[0.0], rng.uniform(0.05, 1, nb)]).astype(np.float32).astype(np.float64)
    return h[labels]


@pytest.fixture
def small_map():
    return blocky_map(24, seed=3)


@pytest.fixture
def map32():
    return blocky_map(32, seed=11)
