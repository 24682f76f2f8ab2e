"""Tests for repro.maps.synthetic: API contract and statistics against Massachusetts Buildings targets.

Targets (two real 1500 x 1500 tiles of the dataset, 1 m / px): tile building fraction 0.124
and 0.151; buildings (4-connected components) of median area 113-136 px with sqrt(area)
p10 / p50 / p90 about 7 / 11 / 14 px; random 128 x 128 crops with median building fraction
0.13-0.16, p90 about 0.25, p10 = 0 (at least ~10 % of crops empty) and about 20 buildings.
The bands below are sampling-error bands around those targets, not fitted to the generator.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from repro.base.errors import ReproError
from repro.maps.synthetic import synthetic_mask

TILE = 1500
CROP = 128
N_TILES = 6
N_CROPS = 360  # random crops cut from the tiles
N_DRAWS = 300  # independent synthetic_mask(CROP, seed) draws


def _areas(mask: np.ndarray) -> np.ndarray:
    labels, _ = ndimage.label(mask)  # default structure: 4-connectivity
    return np.bincount(labels.ravel())[1:]


def _n_buildings(mask: np.ndarray) -> int:
    return int(ndimage.label(mask)[1])


@pytest.fixture(scope="module")
def tiles() -> list[np.ndarray]:
    return [synthetic_mask(TILE, seed) for seed in range(N_TILES)]


@pytest.fixture(scope="module")
def tile_crops(tiles: list[np.ndarray]) -> list[np.ndarray]:
    rng = np.random.default_rng(2024)
    crops = []
    for _ in range(N_CROPS):
        t = tiles[rng.integers(len(tiles))]
        i, j = rng.integers(0, TILE - CROP + 1, size=2)
        crops.append(t[i : i + CROP, j : j + CROP])
    return crops


@pytest.fixture(scope="module")
def draws() -> list[np.ndarray]:
    return [synthetic_mask(CROP, 10_000 + s) for s in range(N_DRAWS)]


def _crop_stats(crops: list[np.ndarray]) -> dict[str, float]:
    frac = np.array([c.mean() for c in crops])
    count = np.array([_n_buildings(c) for c in crops])
    return {
        "p10": float(np.percentile(frac, 10)),
        "p50": float(np.median(frac)),
        "p90": float(np.percentile(frac, 90)),
        "empty": float(np.mean(frac == 0.0)),
        "count": float(np.median(count)),
        "area": float(np.median(np.concatenate([_areas(c) for c in crops]))),
    }


# --- API contract ----------------------------------------------------------------------------


@pytest.mark.parametrize("size", [32, 100, 257])
def test_shape_and_dtype(size: int) -> None:
    m = synthetic_mask(size, 3)
    assert m.shape == (size, size)
    assert m.dtype == np.bool_


def test_same_seed_is_bit_identical() -> None:
    a = synthetic_mask(300, 42)
    b = synthetic_mask(300, 42)
    assert np.array_equal(a, b)


def test_different_seeds_differ() -> None:
    masks = [synthetic_mask(256, s) for s in range(5)]
    for i in range(len(masks)):
        for j in range(i + 1, len(masks)):
            assert not np.array_equal(masks[i], masks[j])


def test_no_global_rng_state() -> None:
    np.random.seed(0)
    before = np.random.random()
    np.random.seed(0)
    synthetic_mask(64, 1)
    assert np.random.random() == before


@pytest.mark.parametrize("size", [31, 2049, 0, -128, 128.0, "128", None, True])
def test_bad_size_raises(size: object) -> None:
    with pytest.raises(ReproError, match=r"\[32, 2048\]") as info:
        synthetic_mask(size, 0)  # type: ignore[arg-type]
    assert "\n" not in str(info.value)


def test_numpy_int_size_accepted() -> None:
    assert synthetic_mask(np.int64(40), 0).shape == (40, 40)


# --- fixed physical scale and stationarity ---------------------------------------------------


@pytest.mark.parametrize("size", [32, 128, 511])
def test_small_mask_is_window_of_large_one(tiles: list[np.ndarray], size: int) -> None:
    # Fixed scale in metres, not relative to the image: the same seed gives the same world.
    for seed in (0, 1):
        assert np.array_equal(synthetic_mask(size, seed), tiles[seed][:size, :size])


def test_stationary_crops_match_independent_draws(
    tile_crops: list[np.ndarray], draws: list[np.ndarray]
) -> None:
    # synthetic_mask(128, s) must be distributed like a random 128-crop of a big tile.
    a, b = _crop_stats(tile_crops), _crop_stats(draws)
    assert abs(a["p50"] - b["p50"]) <= 0.035, (a, b)
    assert abs(a["p90"] - b["p90"]) <= 0.05, (a, b)
    assert abs(a["empty"] - b["empty"]) <= 0.10, (a, b)
    assert 0.8 <= a["count"] / b["count"] <= 1.25, (a, b)
    assert 0.85 <= a["area"] / b["area"] <= 1.15, (a, b)


def test_stationary_within_tiles(tiles: list[np.ndarray]) -> None:
    # No drift across the tile: building fraction of the four quadrants, pooled over tiles.
    h = TILE // 2
    quads = [
        np.mean([t[r : r + h, c : c + h].mean() for t in tiles]) for r in (0, h) for c in (0, h)
    ]
    total = np.mean([t.mean() for t in tiles])
    assert max(abs(q - total) for q in quads) <= 0.04, (quads, total)


# --- statistics against the dataset targets ---------------------------------------------------


def test_tile_building_fraction(tiles: list[np.ndarray]) -> None:
    fracs = np.array([t.mean() for t in tiles])
    assert 0.10 <= fracs.mean() <= 0.18, fracs
    assert np.all((fracs > 0.03) & (fracs < 0.30)), fracs  # no degenerate tile


def test_building_sizes(tiles: list[np.ndarray]) -> None:
    areas = np.concatenate([_areas(t) for t in tiles])
    assert areas.size > 5000
    assert 95 <= np.median(areas) <= 155
    p10, p50, p90 = np.percentile(np.sqrt(areas), [10, 50, 90])
    assert 5 <= p10 <= 9, p10
    assert 9.5 <= p50 <= 12.5, p50
    assert 12 <= p90 <= 17, p90
    # a minority of bigger footprints exists, but no giant merged blobs
    assert 0.01 <= np.mean(areas > 400) <= 0.10
    assert areas.max() < 2000


def test_buildings_per_tile(tiles: list[np.ndarray]) -> None:
    # Per km^2: ~20 buildings per 128 x 128 crop -> ~1200 per km^2 over built land.
    counts = np.array([_n_buildings(t) for t in tiles]) / (TILE * TILE / 1e6)
    assert 600 <= np.median(counts) <= 2000, counts


@pytest.mark.parametrize("source", ["tile_crops", "draws"])
def test_crop_statistics(source: str, request: pytest.FixtureRequest) -> None:
    s = _crop_stats(request.getfixturevalue(source))
    assert s["p10"] == 0.0, s
    assert s["empty"] >= 0.10, s
    assert s["empty"] <= 0.35, s  # open land is not the norm
    assert 0.11 <= s["p50"] <= 0.18, s
    assert 0.19 <= s["p90"] <= 0.31, s
    assert 13 <= s["count"] <= 28, s


def test_open_land_is_contiguous(tiles: list[np.ndarray]) -> None:
    # Open land comes in areas of a few hundred metres: some 200 m x 200 m windows are empty,
    # but buildings are not spread evenly (empty windows are far more common than for a
    # uniform scatter of the same density, where they would essentially never occur).
    w = 200
    empty = [
        not t[r : r + w, c : c + w].any()
        for t in tiles
        for r in range(0, TILE - w + 1, w)
        for c in range(0, TILE - w + 1, w)
    ]
    assert 0.03 <= np.mean(empty) <= 0.35, np.mean(empty)
