"""Environments: masks, crops, resampling, flood fill, heights, the 2D grids, bad input."""

import numpy as np
import pytest
from PIL import Image

from repro.maps.environments import (
    crop_mask,
    heights_from_mask,
    label_buildings,
    list_masks,
    load_mask,
    random_obstacles_2d,
    resample_mask,
    sample_environment,
    validate_heights,
)
from repro.base.errors import ReproError


def _tile(seed=0, size=300):
    """A mask of random rectangles, like a dataset tile (0/255)."""
    rng = np.random.default_rng(seed)
    m = np.zeros((size, size), dtype=np.uint8)
    for _ in range(60):
        r, c = rng.integers(0, size - 20, 2)
        m[r : r + rng.integers(6, 18), c : c + rng.integers(6, 18)] = 255
    return m


def test_resample_keeps_the_building_fraction():
    rng = np.random.default_rng(0)
    mask = rng.uniform(size=(64, 64)) < 0.3
    assert np.array_equal(resample_mask(mask, 64), mask)
    small = resample_mask(mask, 16)
    block = mask.reshape(16, 4, 16, 4).mean(axis=(1, 3))
    assert np.array_equal(small, block >= 0.5)
    with pytest.raises(ReproError, match="multiple"):
        resample_mask(mask, 24)


def test_flood_fill_gives_each_building_one_height():
    mask = np.zeros((10, 10), dtype=bool)
    mask[1:3, 1:4] = True
    mask[6:9, 5:7] = True
    mask[5, 0] = True
    labels, n = label_buildings(mask)
    assert n == 3
    h, labels2, n2 = heights_from_mask(mask, np.random.default_rng(1))
    assert n2 == 3 and np.array_equal(labels, labels2)
    for i in range(1, 4):
        vals = np.unique(h[labels == i])
        assert len(vals) == 1 and 0 < vals[0] < 1
        assert vals[0] == np.float32(vals[0])  # float32-exact
    assert np.all(h[~mask] == 0)


def test_masks_folder_png_tiff_rgb(tmp_path):
    (tmp_path / "map").mkdir()
    tile = _tile()
    Image.fromarray(tile).save(tmp_path / "map" / "a.tif")
    Image.fromarray(np.stack([tile] * 3, axis=2)).save(tmp_path / "map" / "b.png")
    Image.fromarray((tile > 0).astype(np.uint8)).save(tmp_path / "map" / "c.tiff")  # 0/1 values
    files = list_masks(tmp_path)
    assert [f.name for f in files] == ["a.tif", "b.png", "c.tiff"]
    for f in files:
        assert np.array_equal(load_mask(f), tile > 0)
    env = sample_environment(64, seed=3, source=f"masks:{tmp_path}", crop_px=128)
    assert env.heights.shape == (64, 64) and env.meta["source"] == "masks"
    again = sample_environment(64, seed=3, source=f"masks:{tmp_path}", crop_px=128)
    assert np.array_equal(env.heights, again.heights) and env.meta == again.meta
    other = sample_environment(64, seed=4, source=f"masks:{tmp_path}", crop_px=128)
    assert not np.array_equal(env.heights, other.heights)
    r0, c0 = env.meta["crop_origin"]
    crop = load_mask(env.meta["file"])[r0 : r0 + 128, c0 : c0 + 128]
    assert np.array_equal(env.labels > 0, resample_mask(crop, 64))


def test_mask_errors(tmp_path):
    with pytest.raises(ReproError, match="does not exist"):
        list_masks(tmp_path / "nope")
    with pytest.raises(ReproError, match="no PNG/TIFF"):
        list_masks(tmp_path)
    bad = tmp_path / "bad.tif"
    bad.write_bytes(b"not an image at all")
    with pytest.raises(ReproError, match="cannot read"):
        load_mask(bad)
    with pytest.raises(ReproError, match="does not fit"):
        crop_mask(np.zeros((50, 50), dtype=bool), 64, np.random.default_rng(0))
    Image.fromarray(_tile(size=100)).save(tmp_path / "small.png")
    with pytest.raises(ReproError, match="does not fit"):
        sample_environment(64, 0, f"masks:{tmp_path / 'small.png'}", crop_px=128)
    with pytest.raises(ReproError, match="unknown environment source"):
        sample_environment(32, 0, "osm")
    with pytest.raises(ReproError, match="multiple"):
        sample_environment(32, 0, crop_px=48)


def test_sources_checked_and_osm_scale():
    from repro.maps.environments import DEFAULT_REAL, check_map_scale, check_source

    for ok in ("synthetic", "masks:somewhere", DEFAULT_REAL, "osm:bubenec"):
        assert check_source(ok) == ok
    for bad in ("osm", "osm:", "masks:", "Synthetic", "osm:tokyo"):
        with pytest.raises(ReproError):
            check_source(bad)
    # an osm source takes the masks' size range (2..4096) and crops that fit every extract
    assert check_map_scale(8, 16, DEFAULT_REAL) == 16
    assert check_map_scale(128, None, DEFAULT_REAL) == 256
    with pytest.raises(ReproError, match="multiple"):
        check_map_scale(128, 300, DEFAULT_REAL)
    with pytest.raises(ReproError, match="does not fit"):
        check_map_scale(128, 1152, DEFAULT_REAL)  # Helsinki is 1065 px wide
    env = sample_environment(32, 3, DEFAULT_REAL, crop_px=64)
    assert env.meta["spec"] == DEFAULT_REAL and env.meta["metres_per_cell"] == 2 and env.heights.shape == (32, 32)
    assert np.all((env.heights == 0) == (env.labels == 0))


def test_synthetic_environment_deterministic():
    a = sample_environment(64, seed=5)
    b = sample_environment(64, seed=5)
    c = sample_environment(64, seed=6)
    assert np.array_equal(a.heights, b.heights) and not np.array_equal(a.heights, c.heights)
    assert a.meta["crop_px"] == 128 and a.meta["metres_per_cell"] == 2
    assert np.all((a.heights >= 0) & (a.heights < 1)) and np.any(a.heights == 0)
    assert a.n_buildings == len(np.unique(a.labels)) - 1


@pytest.mark.parametrize(
    "bad, top, match",
    [
        (np.ones((4, 4)), 1.0, "no street"),
        (np.full((4, 4), 2.0) * np.eye(4), 1.0, "top"),
        (np.array([[0, np.inf], [0, 0]]), 1.0, "NaN or infinite"),
        (np.zeros((4, 4)), -1.0, "top"),
    ],
)
def test_validate_heights(bad, top, match):
    with pytest.raises(ReproError, match=match):
        validate_heights(bad, top)


def test_obstacles_2d():
    a = random_obstacles_2d(48, seed=1)
    assert a.dtype == bool and a.shape == (48, 48)
    assert 0.02 < a.mean() < 0.5
    assert np.array_equal(a, random_obstacles_2d(48, seed=1))
    assert not a[0].any() and not a[-1].any()


def test_a_map_scale_becomes_pixels_in_one_place():
    from repro.base.errors import ReproError
    from repro.maps.environments import crop_for_scale, sample_environment

    assert crop_for_scale(128, 2) == 256 and crop_for_scale(64, 1.5) == 96
    assert sample_environment(32, 0, crop_px=crop_for_scale(32, 2)).meta["metres_per_cell"] == 2
    with pytest.raises(ReproError, match="not a whole number"):
        crop_for_scale(128, 0.3)


def test_grid_crops_tile_each_extract_without_overlap_in_a_seeded_order():
    from repro.maps.environments import grid_crops, osm_mask, sample_environment

    sq = grid_crops("osm:helsinki,kotka", 256, seed=3000)
    assert len(sq) == 88  # 24 squares of 256 m in Helsinki's extract, 64 in Kotka's
    assert len(set(sq)) == len(sq) and sq == grid_crops("osm:helsinki,kotka", 256, seed=3000)
    assert sq != grid_crops("osm:helsinki,kotka", 256, seed=3001)
    for item in ("bundled:helsinki", "bundled:kotka"):
        h, w = osm_mask(item).shape
        mine = sorted((r, c) for i, r, c in sq if i == item)
        assert len(mine) == (h // 256) * (w // 256)
        for a, b in zip(mine, mine[1:]):  # row-major squares of one grid: no two share a pixel
            assert (a[0] != b[0] and abs(a[0] - b[0]) >= 256) or abs(a[1] - b[1]) >= 256
    env = sample_environment(128, 5, source="osm:helsinki,kotka", crop_px=256, crop_at=sq[0])
    item, r0, c0 = sq[0]
    assert env.meta["crop_origin"] == [r0, c0] and env.meta["extract"] == item
    with pytest.raises(ReproError, match="masks:DIR or osm:SPEC"):
        grid_crops("synthetic", 64)
    with pytest.raises(ReproError, match="no square"):
        grid_crops("osm:helsinki", 100000)
    with pytest.raises(ReproError, match="outside"):
        sample_environment(128, 5, source="osm:helsinki", crop_px=256, crop_at=("bundled:helsinki", 10**6, 0))
