"""Environments: footprint masks (synthetic or real), crops, buildings, heights; 2D obstacle grids.

The paper's step (its section "The training data sets"): take a random crop of a building-footprint
mask, separate the buildings by flood fill, give each its own height drawn U(0, 1). DESIGN.md adds
the map scale: a map of ``M`` cells is a crop of ``crop_px`` source pixels (1 m per pixel) resampled
to ``M`` cells, a cell being a building when at least half of its block is.

Sources
-------
``"synthetic"``
    :func:`repro.maps.synthetic.synthetic_mask`, a stationary generator at 1 m per pixel, so a draw of
    ``crop_px`` pixels is distributed like a random crop of a large tile.
``"masks:PATH"``
    A folder of binary PNG/TIFF masks laid out like the Massachusetts Buildings dataset
    (``PATH/*.tif`` or ``PATH/map/*.tif``, 1500 x 1500 at 1 m per pixel), or one mask file.
    Crops are drawn uniformly over (file, offset), seeded.
``"osm:SPEC"``
    Real footprints: ``SPEC`` is a comma-separated list of footprint sources as
    :func:`repro.geodata.cities.footprint_mask` takes them (an ``.osm.pbf``, a GeoJSON / GeoPackage /
    Shapefile of footprints, or ``bundled:NAME``); a bare ``helsinki``, ``kotka`` or ``bubenec``
    means ``bundled:NAME`` (:data:`DEFAULT_REAL` = ``osm:helsinki,kotka`` is the default real
    source). Each extract is rasterized once per process at 1 m per pixel (rows north to south,
    cached) like a Massachusetts tile; a map picks one extract uniformly (each extract counts as
    one tile, whatever its area, as ``masks:`` picks a file uniformly) and a uniformly random crop
    of it. Every extract of the list must hold the crop.

Grid crops (:func:`grid_crops`, ``crops="grid"`` of the study): instead of random crops, which may
overlap, the non-overlapping ``crop_px`` squares of every mask or extract (row-major from its
north-west corner), in a seeded order; map ``i`` of a set is square ``i`` of that order, so no two
maps of a set share a pixel (Helsinki and Kotka hold 88 squares of 256 m).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

from repro.base.checks import as_heights, is_int, is_whole
from repro.base.errors import ReproError
from repro.engine.objective import check_top
from repro.geodata.cities import footprint_mask
from repro.maps.synthetic import MAX_SIZE, MIN_SIZE, synthetic_mask

__all__ = [
    "map_seeds",
    "study_map",
    "first_map_above",
    "Environment",
    "MASK_SUFFIXES",
    "list_masks",
    "load_mask",
    "crop_mask",
    "resample_mask",
    "label_buildings",
    "building_heights",
    "heights_from_mask",
    "sample_environment",
    "check_map_scale",
    "check_source",
    "osm_extracts",
    "osm_mask",
    "source_masks_fit",
    "grid_crops",
    "DEFAULT_REAL",
    "BUNDLED_NAMES",
    "MAX_MAP_SIZE",
    "validate_heights",
    "random_obstacles_2d", "square_mask"]

MASK_SUFFIXES = (".tif", ".tiff", ".png")


@dataclass
class Environment:
    """A sampled 3D environment.

    Attributes
    ----------
    heights : (M, M) float64, obstacle tops in domain units (0 = street), values exactly
        representable in float32 (the precision every viewshed is stored at).
    labels : (M, M) int32, building id per cell (0 = street), from flood fill.
    n_buildings : int
    top : float, the domain top (free space in a column is (heights, top]).
    meta : dict, how it was made (source, crop_px, seed, crop origin, file).
    """
    heights: np.ndarray
    labels: np.ndarray
    n_buildings: int
    top: float = 1.0
    meta: dict = field(default_factory=dict)

    @property
    def building_fraction(self) -> float:
        return float(np.mean(self.labels > 0))


# --------------------------------------------------------------------------------------------
# Masks
# --------------------------------------------------------------------------------------------


def list_masks(path) -> list[Path]:
    """Mask files under ``path``: the file itself, ``path/*.{tif,tiff,png}``, or ``path/map/*``."""
    p = Path(path)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise ReproError(f"mask source {str(p)!r} does not exist; give a folder of PNG/TIFF masks or one mask file")
    for d in (p, p / "map"):
        files = sorted(f for f in d.glob("*") if f.suffix.lower() in MASK_SUFFIXES and f.is_file())
        if files:
            return files
    raise ReproError(f"no PNG/TIFF mask in {str(p)!r} (nor in its map/ folder)")


def source_files(source) -> list[Path]:
    """The files a map source reads (``masks:DIR``: its mask files; ``osm:SPEC``: its footprint
    files, bundled extracts aside; ``synthetic``: none), so that no command writes over one. A
    source that does not exist is left to the command's own check (nothing is listed)."""
    if not isinstance(source, str):
        return []
    try:
        if source.startswith("masks:") and source[len("masks:"):]:
            return list_masks(source[len("masks:"):])
        if source.startswith("osm:"):
            return [Path(v) for v in osm_extracts(source) if not v.startswith("bundled:")]
    except ReproError:
        return []
    return []


def load_mask(path) -> np.ndarray:
    """Read a binary footprint mask: bool (H, W), True = building.

    Any image Pillow reads (PNG, TIFF; grey, RGB or palette): a pixel is a building when any
    channel is above half the image's maximum (masks store 0/1 or 0/255).
    """
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    try:
        with Image.open(p) as im:
            im.load()
            arr = np.asarray(im)
    except FileNotFoundError:
        raise ReproError(f"mask file {str(p)!r} does not exist") from None
    except (UnidentifiedImageError, OSError, ValueError) as err:
        raise ReproError(f"cannot read {str(p)!r} as an image ({type(err).__name__}); give a PNG or TIFF mask") from None
    if arr.ndim == 3:
        arr = arr.max(axis=2)
    if arr.ndim != 2 or arr.size == 0:
        raise ReproError(f"{str(p)!r} is not a 2D image")
    arr = arr.astype(np.float64)
    top = arr.max()
    return arr > (top / 2.0) if top > 0 else np.zeros(arr.shape, dtype=bool)


def crop_mask(mask: np.ndarray, size: int, rng: np.random.Generator) -> tuple[np.ndarray, tuple[int, int]]:
    """A uniformly random ``size`` x ``size`` crop; returns (crop, (row0, col0))."""
    h, w = mask.shape
    if size > h or size > w:
        raise ReproError(f"a crop of {size} px does not fit in a {h} x {w} mask; lower crop_px (--crop-px) or use "
                         "larger masks")
    r0 = int(rng.integers(0, h - size + 1))
    c0 = int(rng.integers(0, w - size + 1))
    return mask[r0 : r0 + size, c0 : c0 + size].copy(), (r0, c0)


def grid_crops(source: str, crop_px: int, seed: int = 0) -> list[tuple[str, int, int]]:
    """The non-overlapping ``crop_px`` x ``crop_px`` squares of a ``masks:`` or ``osm:`` source,
    in an order shuffled by ``seed``: a list of (mask file or extract, row0, col0), rows from the
    north. Each mask or extract is tiled row-major from its north-west corner; the remainder at
    its south and east edges is left out. A one-line :class:`ReproError` for another source or
    when no square fits."""
    crop_px = int(crop_px)
    if source.startswith("osm:"):
        items = [(item, osm_mask(item).shape) for item in osm_extracts(source)]
    elif source.startswith("masks:"):
        items = [(str(f), load_mask(f).shape) for f in list_masks(source[len("masks:"):])]
    else:
        raise ReproError(f"grid crops take a masks:DIR or osm:SPEC source, got {source!r} (synthetic maps are "
                         "drawn afresh per seed and never overlap)")
    squares = [(item, r, c) for item, (h, w) in items for r in range(0, h - crop_px + 1, crop_px)
               for c in range(0, w - crop_px + 1, crop_px)]
    if not squares:
        raise ReproError(f"no square of {crop_px} px fits in {source!r}; lower --crop-px")
    order = np.random.default_rng(np.random.SeedSequence([int(seed), crop_px])).permutation(len(squares))
    return [squares[j] for j in order]


def resample_mask(mask: np.ndarray, size: int) -> np.ndarray:
    """Resample a square mask to ``size`` x ``size`` cells: block mean >= 0.5 is a building.

    ``mask.shape[0]`` must be a multiple of ``size`` (crop_px = n * M); n = 1 returns a copy.
    """
    n = mask.shape[0]
    if mask.shape[0] != mask.shape[1]:
        raise ReproError(f"resample needs a square mask, got {mask.shape[0]} x {mask.shape[1]}")
    if n % size:
        raise ReproError(f"crop_px ({n}) must be a multiple of the map size ({size})")
    f = n // size
    if f == 1:
        return mask.astype(bool, copy=True)
    return mask.reshape(size, f, size, f).mean(axis=(1, 3)) >= 0.5


def label_buildings(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Flood fill: connected components of the footprint (4-connectivity). (labels int32, count)."""
    labels, n = ndimage.label(np.asarray(mask, dtype=bool))
    return labels.astype(np.int32), int(n)


def building_heights(labels: np.ndarray, n: int, rng: np.random.Generator, low: float = 0.0, high: float = 1.0):
    """One height per building drawn U(low, high), rounded to float32; street = 0. (M, M) float64.

    U(0, 1) draws are strictly positive in practice (numpy draws in [0, 1)); a draw of exactly 0
    would turn a building into street, so draws are kept at least the smallest float32 above 0.
    """
    draws = rng.uniform(low, high, size=n).astype(np.float32)
    draws = np.maximum(draws, np.nextafter(np.float32(0), np.float32(1)))
    table = np.concatenate([[np.float32(0)], draws]).astype(np.float64)
    return table[labels]


# A storey-based alternative to U(0, 1) heights, for the sensitivity study: storeys of a building
# (probabilities), 3 m each. Mostly one- to three-storey houses, a few apartment blocks, rare towers.
STOREYS = (np.arange(1, 21), np.array([20, 35, 25, 8, 4, 2.5, 1.5, 1, 0.6, 0.5, 0.4, 0.3, 0.3, 0.2, 0.2,
                                        0.1, 0.1, 0.1, 0.1, 0.1]))
STOREY_M = 3.0


def storey_heights(labels: np.ndarray, n: int, rng: np.random.Generator, metres_per_unit: float, top: float = 1.0):
    """One height per building from a storey distribution (:data:`STOREYS`, 3 m a storey), in domain
    units: metres / ``metres_per_unit`` (the crop's side in metres), capped at ``top``. (M, M) float64."""
    storeys, weight = STOREYS
    draws = rng.choice(storeys, size=n, p=weight / weight.sum()) * STOREY_M / float(metres_per_unit)
    draws = np.minimum(draws, top).astype(np.float32)
    return np.concatenate([[np.float32(0)], draws]).astype(np.float64)[labels]


def heights_from_mask(mask: np.ndarray, rng: np.random.Generator, low: float = 0.0, high: float = 1.0):
    """The paper's step: label buildings and give each a U(low, high) height. (heights, labels, n)."""
    labels, n = label_buildings(mask)
    return building_heights(labels, n, rng, low, high), labels, n


# --------------------------------------------------------------------------------------------
# Real footprints: the osm: source
# --------------------------------------------------------------------------------------------

#: Bare names of an ``osm:`` list that mean ``bundled:NAME`` (:data:`repro.geodata.cities.BUNDLED`).
BUNDLED_NAMES = ("helsinki", "kotka", "bubenec")
#: The default real source: Helsinki's dense centre and a suburban extract (Kotka).
DEFAULT_REAL = "osm:helsinki,kotka"
#: Footprint files an ``osm:`` list takes (by name; surface models are not footprint masks).
FOOTPRINT_SUFFIXES = (".osm.pbf", ".pbf", ".osm", ".geojson", ".json", ".gpkg", ".shp", ".fgb", ".zip")


def osm_extracts(source: str) -> tuple[str, ...]:
    """The footprint sources of ``osm:SPEC`` as :func:`repro.geodata.cities.footprint_mask` takes them
    (bare bundled names become ``bundled:NAME``), checked without reading them: a known bundled
    name, or an existing footprint file. One-line :class:`ReproError` otherwise."""
    if not isinstance(source, str) or not source.startswith("osm:"):
        raise ReproError(f"an osm source is 'osm:SPEC', got {source!r}")
    spec = source[len("osm:"):]
    if not spec.strip():
        raise ReproError("--source osm:SPEC needs footprint sources after 'osm:', e.g. osm:helsinki,kotka "
                         f"(bundled: {', '.join(BUNDLED_NAMES)}) or osm:city.osm.pbf")
    items = [v.strip() for v in spec.split(",")]
    if not all(items):
        raise ReproError(f"osm:SPEC takes a comma-separated list without empty items, got {source!r}")
    out = []
    for v in items:
        if v in BUNDLED_NAMES:
            v = f"bundled:{v}"
        if v.startswith("bundled:"):
            if v[len("bundled:"):] not in BUNDLED_NAMES:
                raise ReproError(f"unknown bundled extract {v[len('bundled:'):]!r} in {source!r}; use one of "
                                 f"{', '.join(BUNDLED_NAMES)} or a footprint file")
        else:
            p = Path(v)
            if not p.exists():
                raise ReproError(f"{v!r} in {source!r} is neither a bundled extract ({', '.join(BUNDLED_NAMES)}) nor "
                                 "an existing file; give an .osm.pbf or a GeoJSON / GeoPackage / Shapefile of footprints")
            if not p.is_file():
                raise ReproError(f"{v!r} in {source!r} is a folder; give footprint files (for a folder of PNG/TIFF "
                                 "masks use masks:DIR)")
            if not p.name.lower().endswith(FOOTPRINT_SUFFIXES):
                raise ReproError(f"{v!r} in {source!r} is not a footprint file by its name; give an .osm.pbf or a "
                                 "GeoJSON / GeoPackage / Shapefile (a PNG/TIFF mask goes with masks:PATH)")
        if v in out:
            raise ReproError(f"{v!r} is listed twice in {source!r}")
        out.append(v)
    return tuple(out)


@functools.lru_cache(maxsize=16)
def _osm_mask_cached(item: str, stamp) -> np.ndarray:

    m = np.ascontiguousarray(footprint_mask(item, cell_m=1.0), dtype=bool)
    m.setflags(write=False)  # shared by every map of the process
    return m


def osm_mask(item: str) -> np.ndarray:
    """The footprint mask of one extract (bool (H, W), True = building, 1 m per pixel, rows north
    to south; read-only), rasterized once per process: a file is re-read when its size or
    modification time changes."""
    if item.startswith("bundled:"):
        stamp = None
    else:
        st = Path(item).stat()
        item, stamp = str(Path(item).resolve()), (st.st_size, st.st_mtime_ns)
    return _osm_mask_cached(item, stamp)


def source_masks_fit(source: str, crop_px: int) -> tuple[bool, str]:
    """Whether a crop of ``crop_px`` px fits every mask of an ``osm:`` source: (ok, the first
    extract it does not fit, with its shape, or '')."""
    for item in osm_extracts(source):
        h, w = osm_mask(item).shape
        if crop_px > h or crop_px > w:
            return False, f"{item} ({h} x {w} px at 1 m)"
    return True, ""


def check_source(source) -> str:
    """Check an environment source string without sampling a map: ``synthetic``, ``masks:PATH``
    (a path after the colon) or ``osm:SPEC`` (:func:`osm_extracts`). Returns it; one-line
    :class:`ReproError` otherwise."""
    if not isinstance(source, str):
        raise ReproError(f"an environment source is a string ('synthetic', 'masks:DIR' or 'osm:SPEC'), got {source!r}")
    if source == "synthetic":
        return source
    if source.startswith("masks:"):
        if not source[len("masks:"):]:
            raise ReproError("--source masks:DIR needs a folder (or a mask file) after 'masks:'")
        return source
    if source.startswith("osm:"):
        osm_extracts(source)
        return source
    raise ReproError(f"unknown environment source {source!r}; use 'synthetic', 'masks:DIR' or 'osm:SPEC' "
                     f"(e.g. {DEFAULT_REAL})")


def _source_mask(source: str, crop_px: int, rng: np.random.Generator, seed: int) -> tuple[np.ndarray, dict]:
    if source == "synthetic":

        return synthetic_mask(crop_px, int(rng.integers(2**63 - 1))), {"source": "synthetic"}
    if isinstance(source, str) and source.startswith("masks:"):
        files = list_masks(source[len("masks:") :])
        f = files[int(rng.integers(len(files)))]
        crop, origin = crop_mask(load_mask(f), crop_px, rng)
        return crop, {"source": "masks", "file": str(f), "crop_origin": list(origin)}
    if isinstance(source, str) and source.startswith("osm:"):
        items = osm_extracts(source)
        item = items[int(rng.integers(len(items)))]  # one extract uniformly, as masks: picks a file
        crop, origin = crop_mask(osm_mask(item), crop_px, rng)
        return crop, {"source": "osm", "spec": source, "extract": item, "crop_origin": list(origin)}
    check_source(source)
    raise ReproError(f"unknown environment source {source!r}; use 'synthetic', 'masks:DIR' or 'osm:SPEC'")


def square_mask(source: str, crop_px: int, crop_at) -> tuple[np.ndarray, dict]:
    """The 1 m footprint crop of one square ``crop_at`` = (mask file or extract, row0, col0) of
    :func:`grid_crops` ((crop_px, crop_px), as the source holds it) and where it came from."""
    item, r0, c0 = crop_at
    r0, c0 = int(r0), int(c0)
    if source.startswith("osm:"):
        full, meta = osm_mask(item), {"source": "osm", "spec": source, "extract": item}
    elif source.startswith("masks:"):
        full, meta = load_mask(item), {"source": "masks", "file": str(item)}
    else:
        raise ReproError(f"a grid crop takes a masks:DIR or osm:SPEC source, got {source!r}")
    h, w = full.shape
    if not (0 <= r0 <= h - crop_px and 0 <= c0 <= w - crop_px):
        raise ReproError(f"the square at ({r0}, {c0}) of {crop_px} px is outside {item} ({h} x {w} px)")
    meta["crop_origin"] = [r0, c0]
    return full[r0:r0 + crop_px, c0:c0 + crop_px].copy(), meta


# The largest map side sample_environment makes (a 4096 x 4096 float64 map is 128 MiB).
MAX_MAP_SIZE = 4096


def crop_for_scale(size: int, map_scale_m: float, name: str = "map_size") -> int:
    """The crop, in source pixels of 1 m per side, of a map of ``size`` cells at ``map_scale_m``
    metres per cell (``size * map_scale_m``, a whole number): the one place where a map scale
    becomes pixels (the workflow derives every section's ``crop_px`` with it; a map's
    ``metres_per_cell`` is ``crop_px / size`` back)."""
    crop = size * map_scale_m
    if abs(crop - round(crop)) > 1e-9:
        raise ReproError(f"{name} = {size} times map_scale_m = {map_scale_m} is {crop:g} source pixels, not a "
                         f"whole number: choose a map_scale_m that makes it one")
    return int(round(crop))


def check_map_scale(size, crop_px=None, source: str = "synthetic", names=("size", "crop_px")) -> int:
    """Check a map's side ``size`` and its crop ``crop_px`` (None: 2 x size) for ``source``; returns
    crop_px. The synthetic source draws crops of :data:`repro.maps.synthetic.MIN_SIZE` ..
    :data:`repro.maps.synthetic.MAX_SIZE` px, so with the default crop the side is half that range.
    ``names`` are what the messages call the two (the command line passes its option names)."""
    sname, cname = names
    synthetic = source == "synthetic"
    if not is_int(size):
        raise ReproError(f"{sname} must be a whole number of cells, got {size!r}")
    if crop_px is not None and not is_int(crop_px):
        raise ReproError(f"{cname} must be a whole number of pixels, got {crop_px!r}")
    size = int(size)
    if synthetic and crop_px is None:
        lo, hi = -(-MIN_SIZE // 2), MAX_SIZE // 2
        if not lo <= size <= hi:
            raise ReproError(f"{sname} must be between {lo} and {hi} cells for the synthetic source ({cname} "
                             f"defaults to 2 x {sname} and synthetic crops are {MIN_SIZE}..{MAX_SIZE} px), got {size}")
    elif not 2 <= size <= MAX_MAP_SIZE:
        raise ReproError(f"{sname} must be between 2 and {MAX_MAP_SIZE} cells, got {size}")
    crop_px = 2 * size if crop_px is None else int(crop_px)
    if synthetic and not MIN_SIZE <= crop_px <= MAX_SIZE:
        raise ReproError(f"{cname} must be between {MIN_SIZE} and {MAX_SIZE} px for the synthetic source, "
                         f"got {crop_px}")
    if crop_px < size or crop_px % size:
        raise ReproError(f"{cname} ({crop_px}) must be a multiple of {sname} ({size}): n x {sname} px, n >= 1")
    if isinstance(source, str) and source.startswith("osm:"):
        ok, where = source_masks_fit(source, crop_px)
        if not ok:
            raise ReproError(f"a crop of {crop_px} px ({cname}) does not fit in {where} of {source!r}; lower {cname} "
                             "or leave that extract out")
    return crop_px


def sample_environment(
    size: int = 128,
    seed: int = 0,
    source: str = "synthetic",
    crop_px: int | None = None,
    top: float = 1.0,
    heights: str = "uniform",
    crop_at: tuple[str, int, int] | None = None,
) -> Environment:
    """Sample one 3D environment as the paper does, at the map scale of DESIGN.md.

    Parameters
    ----------
    size : int, M (cells per side), 32..512 typical
    seed : int, the only source of randomness
    source : "synthetic", "masks:PATH" or "osm:SPEC" (see the module docstring)
    crop_px : source pixels (1 m each) per side of the crop; a multiple of ``size``; default
        ``2 * size`` (2 m per cell, the default profile's scale until calibration decides)
    top : the domain top, >= 1 since heights are drawn U(0, 1) as in the paper (default 1)
    heights : "uniform" (the paper: U(0, 1) per building) or "storeys" (:func:`storey_heights`:
        3 m storeys in domain units, the domain's side being ``crop_px`` metres)
    crop_at : (mask file or extract, row0, col0), one of :func:`grid_crops`: that square instead
        of a random crop (``masks:`` and ``osm:`` sources); the heights are still drawn from ``seed``

    Returns
    -------
    Environment
    """
    size = int(size)
    if size < 2:
        raise ReproError(f"map size must be >= 2 cells, got {size}")
    crop_px = check_map_scale(size, None if crop_px is None else int(crop_px), source)
    if not is_whole(seed, 0):
        raise ReproError(f"seed must be a whole number >= 0, got {seed!r}")
    if not (np.isfinite(top) and top >= 1.0):
        raise ReproError(f"top must be >= 1 (building heights are drawn U(0, 1)), got {top!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), size, crop_px]))
    if crop_at is None:
        mask, meta = _source_mask(source, crop_px, rng, seed)
    else:
        mask, meta = square_mask(source, crop_px, crop_at)
    cells = resample_mask(mask, size)
    if heights == "uniform":
        h, labels, n = heights_from_mask(cells, rng)
    elif heights == "storeys":
        labels, n = label_buildings(cells)
        h = storey_heights(labels, n, rng, metres_per_unit=crop_px, top=top)
    else:
        raise ReproError(f"heights must be 'uniform' or 'storeys', got {heights!r}")
    if n and not np.any(labels == 0):
        raise ReproError("the sampled map has no street cell; try another seed")
    meta.update({"size": size, "crop_px": crop_px, "seed": int(seed), "metres_per_cell": crop_px / size,
                 "heights": heights})
    return Environment(heights=h, labels=labels, n_buildings=n, top=float(top), meta=meta)


def validate_heights(heights, top: float = 1.0, need_street: bool = True) -> np.ndarray:
    """Check a height map for use: 2D, finite, >= 0, <= top, and (optionally) a street cell.

    Returns the map as C-contiguous float64.
    """
    h = as_heights(heights)
    check_top(h, top)
    if need_street and not np.any(h == 0):
        raise ReproError("the map has no street cell (height 0) to place a sensor on; use anywhere placement")
    return h


# --------------------------------------------------------------------------------------------
# 2D environments
# --------------------------------------------------------------------------------------------


def random_obstacles_2d(size: int = 64, seed: int = 0, n_obstacles: int = 8, max_extent: float = 0.2) -> np.ndarray:
    """A 2D environment for the paper's illustrations: random rectangles and discs.

    Returns bool (size, size), True = obstacle, with the border rows free so sensors fit anywhere
    around the obstacles. ``max_extent`` is the largest obstacle side as a fraction of the map.
    """
    size = int(size)
    if size < 8:
        raise ReproError(f"a 2D environment needs at least 8 x 8 cells, got {size}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), size, 2]))
    rr, cc = np.mgrid[0:size, 0:size]
    obst = np.zeros((size, size), dtype=bool)
    big = max(2, int(max_extent * size))
    for _ in range(int(n_obstacles)):
        h, w = rng.integers(2, big + 1, size=2)
        r0 = int(rng.integers(1, size - h - 1))
        c0 = int(rng.integers(1, size - w - 1))
        if rng.uniform() < 0.7:
            obst[r0 : r0 + h, c0 : c0 + w] = True
        else:
            rad = min(h, w) / 2.0
            obst |= (rr - (r0 + rad)) ** 2 + (cc - (c0 + rad)) ** 2 <= rad**2
    return obst


# The sampled maps of the study, the datasets and the calibration: map i of a set is seed + i

def map_seeds(n_maps: int, seed: int) -> list[int]:
    """The seeds of the study's maps: ``n_maps`` consecutive seeds from ``seed`` (map i: seed + i)."""
    return [int(seed) + i for i in range(int(n_maps))]


def study_map(map_seed: int, size: int, crop_px: int, source: str = "synthetic", crop_at=None):
    """The study's map for one seed (same sampling as ``repro map``); ``crop_at``: a square of
    :func:`grid_crops` instead of a random crop."""
    return sample_environment(size, map_seed, source=source, crop_px=crop_px, crop_at=crop_at)


def first_map_above(size: int, seed: int, crop_px: int, min_fraction: float, tries: int = 500) -> Environment:
    """The synthetic map of the first seed in ``seed, seed + 1, ...`` whose building fraction
    exceeds ``min_fraction`` (an example map with something on it); a ReproError after ``tries``
    seeds."""
    for s in range(int(seed), int(seed) + int(tries)):
        env = sample_environment(size, s, crop_px=crop_px)
        if env.building_fraction > min_fraction:
            return env
    raise ReproError(f"no synthetic {size} x {size} map with building fraction > {min_fraction:g} in seeds "
                     f"{seed}..{int(seed) + int(tries) - 1}")
