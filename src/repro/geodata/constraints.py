"""Placement constraints read from files: where sensors may stand, and sensors already standing.

- :func:`read_mask`: a candidate mask (bool, one value per cell of the map) from a ``.npy`` array,
  a GeoTIFF (``.tif`` / ``.tiff``) or a vector file (``.geojson``, ``.json``, ``.gpkg``, ``.shp``).
- :func:`read_fixed`: fixed sensor cells (int64 [row, col]) from a ``repro place`` result or any
  ``{"sensors": [[row, col], ...]}`` JSON, a ``.npy`` array, a CSV (``row,col``, ``x,y`` or
  ``lon,lat``) or a vector file of points.

Both only read and check; they never place anything. Files in map coordinates (GeoTIFFs on another
grid, vector files, ``x,y`` and ``lon,lat`` CSVs) need a georeferenced map (a :class:`MapMeta`
with a CRS and a transform, as ``repro import`` writes). Every problem is a one-line
:class:`repro.base.errors.ReproError` that names the file, says what is wrong and how to fix it; no
exception of numpy, GDAL, geopandas, rasterio or pyproj escapes.

Cells: row ``r``, column ``c`` of an (M, N) map covers ``x`` in ``[c0 + c a, c0 + (c + 1) a)`` and
``y`` in ``(f0 + (r + 1) e, f0 + r e]`` for the transform ``[a, b, c0, d, e, f0]`` (north up:
``e < 0``, rows run north to south). A point at (x, y) stands on cell
``(floor(row'), floor(col'))`` with ``(col', row') = ~affine * (x, y)``.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from pathlib import Path

import numpy as np

from repro.base.errors import ReproError, ReproWarning
from repro.base.files import input_file, load_sensors
from repro.geodata.metric import MapMeta
from repro.geodata.vectors import geojson_crs, read_quietly
from repro.base.checks import is_integral

__all__ = ["MASK_FORMATS", "FIXED_FORMATS", "read_mask", "read_fixed", "check_mask_array", "burn_geometries",
           "cells_of_points", "cells_on_map", "read_vector_frame", "frame_in_map_crs"]

#: Extensions :func:`read_mask` reads (lower case).
MASK_FORMATS = (".npy", ".tif", ".tiff", ".geojson", ".json", ".gpkg", ".shp")
#: Extensions :func:`read_fixed` reads (lower case).
FIXED_FORMATS = (".json", ".npy", ".csv", ".geojson", ".gpkg", ".shp")

_VECTOR = (".geojson", ".json", ".gpkg", ".shp")
_GEO_HINT = "a map in metres from repro import (the .npy with its sidecar .json, which holds the CRS and transform)"


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------


def _shape_str(shape) -> str:
    return " x ".join(str(int(v)) for v in shape)


def _short(err: BaseException) -> str:
    """The first line of a library's message, short: the reason quoted in our one-line errors."""
    lines = str(err).strip().splitlines()
    msg = " ".join(lines[0].split()) if lines else ""
    return msg[:160] if msg else type(err).__name__


def _georef(meta) -> bool:
    return isinstance(meta, MapMeta) and meta.georeferenced


def _dst_crs(meta: MapMeta):
    """The map's CRS for rasterio (from the WKT, else the authority code)."""
    from rasterio.crs import CRS

    return CRS.from_wkt(meta.crs_wkt) if meta.crs_wkt else CRS.from_user_input(meta.crs)


def _load_npy(p: Path, what: str) -> np.ndarray:
    """A .npy array, or a one-line error for an empty, damaged, pickled or .npz file."""
    try:
        if p.stat().st_size == 0:
            raise ReproError(f"cannot read {what} {str(p)!r} as a .npy array: the file is empty (0 bytes)")
        with open(p, "rb") as f:
            arr = np.load(f, allow_pickle=False)
    except ReproError:
        raise
    except PermissionError as err:
        raise ReproError(f"cannot read {what} {str(p)!r}: {err.strerror}") from None
    except Exception as err:  # noqa: BLE001 - a damaged file: whatever numpy raises (EOFError, ValueError, ...)
        raise ReproError(f"cannot read {what} {str(p)!r} as a .npy array ({_short(err)}); save one array with "
                         "numpy.save") from None
    if not isinstance(arr, np.ndarray):  # an .npz archive under a .npy name
        raise ReproError(f"cannot read {what} {str(p)!r} as a .npy array: it is an .npz archive; save one array")
    return arr


def _read_vector(p: Path, what: str, meta: MapMeta):
    """The non-empty geometries of a vector file as a GeoSeries in the map's CRS (GeoJSON without
    a ``crs`` member is CRS84, as RFC 7946 says)."""
    return read_vector_frame(p, what, meta).geometry


def _plural(n: int, one: str, many: str | None = None) -> str:
    return f"{n} {one if n == 1 else (many or one + 's')}"


def _vector_file(p: Path, what: str):
    """(the file's features as read, the CRS they are in (None: none), a bool per feature: its
    geometry was repaired on reading (an unclosed ring closed))."""
    import geopandas as gpd
    import pyproj

    try:
        import pyogrio

        layers = [str(n) for n in pyogrio.list_layers(p)[:, 0]]
    except Exception:  # noqa: BLE001 - not a vector file: read_file below says why
        layers = []
    layer = None
    if len(layers) > 1 and set(layers) == {"sensors", "fov"}:  # repro place --fov-deg --gpkg: points and wedges
        layer = "sensors"
    elif len(layers) > 1:
        raise ReproError(f"{what} {str(p)!r} has {len(layers)} layers ({', '.join(layers)[:120]}); give a file with "
                         f"one layer, e.g. ogr2ogr out{p.suffix} {p.name} {layers[0]}")
    declared = geojson_crs(p, what)
    try:
        df, fixed, unreadable = read_quietly(p, layer)
    except Exception as err:  # noqa: BLE001 - pyogrio raises its own error types
        raise ReproError(f"cannot read {what} {str(p)!r} as a vector file ({_short(err)}); give a GeoJSON, "
                         "GeoPackage or Shapefile") from None
    if not isinstance(df, gpd.GeoDataFrame) or df._geometry_column_name not in df.columns:
        return None, None, None
    if unreadable.any():
        warnings.warn(f"{what} {str(p)!r}: {_plural(int(unreadable.sum()), 'feature')} with a geometry that "
                      "cannot be read or repaired dropped", ReproWarning, stacklevel=4)
    crs = df.crs
    if declared is not None and crs is None:
        crs = declared
    if crs is None and p.suffix.lower() in (".geojson", ".json"):
        crs = pyproj.CRS.from_user_input("OGC:CRS84")
    return df, crs, fixed


def read_vector_frame(p: Path, what: str, meta: MapMeta):
    """The features of a vector file with a non-empty geometry, as a GeoDataFrame in the map's CRS
    (GeoJSON without a ``crs`` member is CRS84, as RFC 7946 says; one that names a CRS pyproj does
    not know is refused), multi-part geometries split into their parts, each part keeping its
    feature's attributes. Invalid geometries are repaired and ones with non-finite coordinates
    dropped, each with one :class:`ReproWarning` (see :func:`frame_in_map_crs`)."""
    return _vector_parts(p, what, meta)[0]


def _vector_parts(p: Path, what: str, meta: MapMeta):
    """:func:`read_vector_frame`, and (the feature number of each part, the number of features
    with a geometry, the CRS the file is in)."""
    import geopandas as gpd

    df, crs, fixed = _vector_file(p, what)
    if df is None:  # a table with no geometry column
        return gpd.GeoDataFrame(geometry=gpd.GeoSeries([], crs=meta.pyproj_crs())), np.zeros(0, np.int64), 0, None
    out, feat, n = _map_frame(df, meta, what, repr(str(p)), crs, f"e.g. ogr2ogr -a_srs EPSG:XXXX out{p.suffix} "
                              f"{p.name}", fixed)
    return out, feat, n, crs


def frame_in_map_crs(df, meta: MapMeta, what: str, label: str, crs=None, fix: str = "with GeoDataFrame.set_crs"):
    """A GeoDataFrame's features with a non-empty geometry, reprojected to the map's CRS and split
    into single parts (each keeping its attributes). ``crs`` overrides the frame's (None: its own;
    a frame without one is refused, as a file without one is).

    Features whose coordinates are not all finite (a NaN vertex; or beyond the reach of the map's
    CRS) are dropped, invalid geometries (a self-intersecting polygon, ...) repaired with
    ``shapely.make_valid`` (polygons stay polygons: collapsed parts are dropped), each with one
    :class:`ReproWarning` that gives the count; if nothing is left, a :class:`ReproError`."""
    return _map_frame(df, meta, what, label, crs, fix)[0]


def _map_frame(df, meta: MapMeta, what: str, label: str, crs=None, fix: str = "with GeoDataFrame.set_crs",
               fixed=None):
    """:func:`frame_in_map_crs`, and (the feature number of each part, the number of features).
    ``fixed``: a bool per row of ``df``, its geometry already repaired (counted with the rest)."""
    import geopandas as gpd
    import shapely

    def empty():
        return gpd.GeoDataFrame(geometry=gpd.GeoSeries([], crs=meta.pyproj_crs())), np.zeros(0, np.int64), 0

    fixed = np.zeros(len(df), dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    g0 = np.asarray(df.geometry.to_numpy(), dtype=object)
    keep = ~(shapely.is_missing(g0) | shapely.is_empty(g0))  # not GeoSeries.notna: it warns about empties
    df, fixed = df[keep], fixed[keep]
    if len(df) == 0:
        return empty()
    crs = crs if crs is not None else df.crs
    if crs is None:
        raise ReproError(f"{what} {label} has no CRS; set one first, {fix}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # numpy on NaN vertices: dropped below
            df = df.set_crs(crs, allow_override=True).to_crs(meta.pyproj_crs())
    except Exception as err:  # noqa: BLE001 - pyproj cannot transform: a CRS it does not know, ...
        raise ReproError(f"cannot reproject {what} {label} to the map's CRS ({_short(err)}); check its "
                         "CRS") from None
    geoms = np.asarray(df.geometry.to_numpy(), dtype=object)
    coords, idx = shapely.get_coordinates(geoms, return_index=True)
    bad = np.zeros(len(geoms), dtype=bool)
    bad[idx[~np.isfinite(coords).all(axis=1)]] = True
    if bad.all():
        raise ReproError(f"{what} {label}: every feature has non-finite coordinates (NaN or infinite, or beyond the "
                         "reach of the map's CRS); fix its geometries")
    if bad.any():
        warnings.warn(f"{what} {label}: {_plural(int(bad.sum()), 'feature')} with non-finite coordinates (NaN or "
                      "infinite, or beyond the reach of the map's CRS) dropped", ReproWarning, stacklevel=3)
        df, geoms, fixed = df[~bad], geoms[~bad], fixed[~bad]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        invalid = ~shapely.is_valid(geoms)
    repaired = invalid | fixed
    if invalid.any():
        area = np.isin(shapely.get_type_id(geoms), [3, 6])  # Polygon, MultiPolygon
        new = geoms.copy()
        i_area, i_other = np.flatnonzero(invalid & area), np.flatnonzero(invalid & ~area)
        try:
            if len(i_area):  # polygons stay polygons
                new[i_area] = shapely.make_valid(geoms[i_area], method="structure", keep_collapsed=False)
            if len(i_other):
                new[i_other] = shapely.make_valid(geoms[i_other])
        except Exception as err:  # noqa: BLE001 - GEOS
            raise ReproError(f"{what} {label}: cannot repair its invalid geometries ({_short(err)}); fix them "
                             "first, e.g. with shapely.make_valid") from None
        df = df.copy()
        df[df.geometry.name] = gpd.GeoSeries(new, index=df.index, crs=df.crs)
        geoms = new
    if repaired.any():
        kinds = shapely.get_type_id(geoms[repaired])
        noun = ("invalid polygon", "invalid polygons") if np.isin(kinds, [3, 6]).all() \
            else ("invalid geometry", "invalid geometries")
        warnings.warn(f"{what} {label}: {_plural(int(repaired.sum()), *noun)} repaired (make_valid)", ReproWarning,
                      stacklevel=3)
    left = ~shapely.is_empty(geoms)
    if not left.any() and not repaired.any():
        return empty()
    if not left.any():
        raise ReproError(f"{what} {label}: no geometry is left after repairing its invalid ones (they collapse to "
                         "nothing); fix its geometries")
    df = df[left]
    n = len(df)
    df = df.set_axis(np.arange(n))
    df = df.explode(index_parts=False)
    feat = np.asarray(df.index, dtype=np.int64)
    return df.reset_index(drop=True), feat, n


# ---------------------------------------------------------------------------------------------
# Masks
# ---------------------------------------------------------------------------------------------


def _nothing(p: Path, what: str, why: str = "") -> ReproError:
    role = "of the region to cover" if what == "--region" else "where sensors may stand"
    return ReproError(f"{what} {str(p)!r} selects no cell of the map{why}; give a mask with at least one cell {role}")


def _shape_error(p: Path, what: str, got, shape, extra: str = "") -> ReproError:
    return ReproError(f"{what} {str(p)!r} is {_shape_str(got)} cells, the map is {_shape_str(shape)}; make the mask "
                      f"on the map's grid{extra}")


def _mask_npy(p: Path, shape, what: str) -> np.ndarray:
    return check_mask_array(_load_npy(p, what), shape, what, repr(str(p)))


def check_mask_array(a, shape, what: str = "--candidates", label: str = "") -> np.ndarray:
    """A mask given as an array, checked: 2D of ``shape``, bool or numbers that are all 0 or 1.
    ``label`` names its file in the messages (empty: an array). Returns a bool (M, N) array."""
    a = np.asarray(a)
    name = f"{what} {label}" if label else f"{what} (an array)"
    if a.ndim != 2:
        raise ReproError(f"{name} must be a 2D array (rows x cols), got "
                         f"{_shape_str(a.shape) + ' cells' if a.ndim else 'a scalar'}; make the mask on the map's grid")
    if a.dtype == np.bool_:
        m = a
    elif a.dtype.kind in "iuf":
        ok = (a == 0) | (a == 1)  # NaN is neither
        if not ok.all():
            bad = a[~ok].flat[0].item()  # a Python number: 25, 0.5, nan (not np.float64(...))
            raise ReproError(f"{name} must hold only 0 and 1 (or True and False), found {bad!r}; "
                             "save the mask as a bool array")
        m = a != 0
    else:
        raise ReproError(f"{name} must be a bool or 0/1 array, got dtype {a.dtype}; save the mask as a "
                         "bool array")
    if m.shape != tuple(shape):
        raise ReproError(f"{name} is {_shape_str(m.shape)} cells, the map is {_shape_str(shape)}; make the mask "
                         "on the map's grid")
    return m


def _mask_tif(p: Path, shape, meta, what: str) -> np.ndarray:
    """Band 1 of a one-band raster: 0 and 1 only (nodata and NaN count as 0), as strict as a .npy
    mask; checked on the raster's own values, before any reprojection."""
    import rasterio
    from rasterio.enums import Resampling
    from rasterio.errors import NotGeoreferencedWarning
    from rasterio.warp import reproject

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            with rasterio.open(p) as src:
                if src.count < 1:
                    raise ReproError(f"{what} {str(p)!r} has no band; give a raster with the mask in band 1")
                if src.count > 1:
                    raise ReproError(f"{what} {str(p)!r} has {src.count} bands; a mask has one: give a one-band "
                                     f"raster of 0 and 1 (e.g. gdal_translate -b 1 {p.name} mask{p.suffix})")
                band = src.read(1, masked=True)
                s_crs, s_tr = src.crs, src.transform
    except ReproError:
        raise
    except Exception as err:  # noqa: BLE001 - RasterioIOError, CPLE_*, a damaged file
        raise ReproError(f"cannot read {what} {str(p)!r} as a raster ({_short(err)}); give a GeoTIFF") from None
    data = np.ma.getdata(band)
    valid = ~np.ma.getmaskarray(band)
    if data.dtype.kind in "fc":
        valid &= ~np.isnan(data)  # NaN with no nodata value set: nodata all the same
    vals = data[valid]
    ok = (vals == 0) | (vals == 1)
    if not ok.all():
        bad = vals[~ok].flat[0].item()
        raise ReproError(f"{what} {str(p)!r} must hold only 0 and 1 in band 1 (nodata counts as 0), found {bad!r}; "
                         f"write the mask as 0 and 1, e.g. gdal_calc.py -A {p.name} --calc=\"A>0\" --type=Byte "
                         f"--outfile=mask{p.suffix}")
    m = valid & (data == 1)
    same = m.shape == tuple(shape)
    if same and not _georef(meta):
        return m
    if same and s_crs is None:  # a bare pixel mask of the map's size
        return m
    if same:
        tol = 1e-6 * abs(float(meta.cell_m))
        if all(abs(u - v) <= tol for u, v in zip(tuple(s_tr)[:6], meta.transform)):
            return m
    if not _georef(meta):
        raise _shape_error(p, what, m.shape, shape)
    if s_crs is None:
        raise _shape_error(p, what, m.shape, shape, " (or give the raster a CRS and a transform, e.g. gdal_edit.py "
                           "-a_srs EPSG:XXXX, to reproject it)")
    out = np.zeros(tuple(int(v) for v in shape), dtype=np.uint8)
    try:
        reproject(m.astype(np.uint8), out, src_transform=s_tr, src_crs=s_crs, dst_transform=meta.affine(),
                  dst_crs=_dst_crs(meta), resampling=Resampling.nearest)
    except Exception as err:  # noqa: BLE001 - GDAL's warper (CPLE_*), pyproj
        raise ReproError(f"cannot reproject {what} {str(p)!r} onto the map's grid ({_short(err)}); warp it onto the "
                         "map's grid first (gdalwarp)") from None
    if not out.any():
        raise _nothing(p, what, " (the raster does not overlap the map, or selects nothing where it does)")
    return out != 0


def _mask_vector(p: Path, shape, meta, what: str) -> np.ndarray:
    if not _georef(meta):
        raise ReproError(f"{what} {str(p)!r} is a vector file; vector masks need {_GEO_HINT}; on a plain map give "
                         "a .npy mask")
    df, feat, n, _ = _vector_parts(p, what, meta)
    g = df.geometry
    if len(g) == 0:
        raise _nothing(p, what, " (it holds no geometry)")
    m = burn_geometries(g, shape, meta, what, repr(str(p)))
    off = _features_off_map(g, feat, n, shape, meta)
    if off:
        warnings.warn(f"{off} of {_plural(n, 'feature')} of {what} {str(p)!r} lie outside the map (they select no "
                      "cell of it)", ReproWarning, stacklevel=3)
    return m


def _features_off_map(g, feat, n: int, shape, meta: MapMeta) -> int:
    """How many of the ``n`` features (``feat``: the feature of each part of ``g``) lie outside the
    map: no part within the map's extent, and none that selects a cell (by the rules of
    :func:`burn_geometries`). A feature wholly inside that covers no cell centre is not counted."""
    import shapely
    from affine import Affine
    from rasterio.features import rasterize

    if n == 0:
        return 0
    rows, cols = int(shape[0]), int(shape[1])
    tr = meta.affine()

    def xy(t, c, r):  # t * (c, r), written out (Affine's `*` is deprecated)
        return t.a * c + t.b * r + t.c, t.d * c + t.e * r + t.f

    extent = shapely.Polygon([xy(tr, 0, 0), xy(tr, cols, 0), xy(tr, cols, rows), xy(tr, 0, rows)])
    shapely.prepare(extent)
    geoms = np.asarray(g.to_numpy(), dtype=object)
    area = np.isin(shapely.get_type_id(geoms), [3, 6])
    on = shapely.within(geoms, extent)
    inv = ~tr
    for i in np.flatnonzero(~on & shapely.intersects(geoms, extent)):  # across the edge: burn it alone
        x0, y0, x1, y1 = geoms[i].bounds
        cs, rs = zip(*(xy(inv, x, y) for x in (x0, x1) for y in (y0, y1)))
        c0, c1 = max(int(math.floor(min(cs))) - 1, 0), min(int(math.ceil(max(cs))) + 1, cols)
        r0, r1 = max(int(math.floor(min(rs))) - 1, 0), min(int(math.ceil(max(rs))) + 1, rows)
        if c0 >= c1 or r0 >= r1:
            continue
        try:
            on[i] = rasterize([(geoms[i], 1)], out_shape=(r1 - r0, c1 - c0), transform=Affine(tr.a, tr.b, xy(tr, c0, r0)[0], tr.d, tr.e, xy(tr, c0, r0)[1]),
                              fill=0, all_touched=not area[i], dtype="uint8").any()
        except Exception:  # noqa: BLE001 - burnt with the rest already: count it as on the map
            on[i] = True
    hit = np.zeros(n, dtype=bool)
    hit[np.asarray(feat, dtype=np.int64)[on]] = True
    return int(n - hit.sum())


def burn_geometries(g, shape, meta: MapMeta, what: str = "--candidates", label: str = "") -> np.ndarray:
    """The cells that geometries select, as a bool (M, N) mask on the map's grid: polygons the
    cells whose centres they contain, lines and points every cell they touch. ``g`` is a
    GeoSeries in the map's CRS; ``label`` names its file in the messages."""
    from rasterio.features import rasterize

    name = f"{what} {label}" if label else f"{what} (geometries)"
    kinds = np.asarray(g.geom_type)
    area = np.isin(kinds, ["Polygon", "MultiPolygon"])
    out_shape = tuple(int(v) for v in shape)
    out = np.zeros(out_shape, dtype=bool)
    tr = meta.affine()
    try:
        geoms = np.asarray(g.to_numpy(), dtype=object)
        if area.any():  # polygons: the cells whose centres they contain
            out |= rasterize(((s, 1) for s in geoms[area]), out_shape=out_shape, transform=tr, fill=0,
                             all_touched=False, dtype="uint8") != 0
        if (~area).any():  # lines and points: every cell they touch
            out |= rasterize(((s, 1) for s in geoms[~area]), out_shape=out_shape, transform=tr, fill=0,
                             all_touched=True, dtype="uint8") != 0
    except Exception as err:  # noqa: BLE001 - a geometry rasterio cannot burn
        raise ReproError(f"cannot rasterize {name} onto the map ({_short(err)}); give polygons, lines or "
                         "points") from None
    if not out.any():
        raise ReproError(f"{name} selects no cell of the map (its geometries lie outside the map, or cover no cell "
                         "centre)")
    return out


def read_mask(path, shape, meta: MapMeta | None = None, what: str = "--candidates") -> np.ndarray:
    """Read a mask of the cells where sensors may stand.

    Parameters
    ----------
    path : str or Path
        The mask file, by its extension (case-insensitive):

        - ``.npy``: a 2D array of ``shape``, bool or numbers that are all 0 or 1;
        - ``.tif`` / ``.tiff``: a raster with one band, as strict as a ``.npy``: band 1 holds
          only 0 and 1 (a byte raster of 0/1, or any number type), True where 1. Nodata pixels
          are allowed and count as 0, and so do NaN pixels of a float raster whatever its nodata
          value (NaN is no number: nodata all the same); any other value, and a raster of more
          than one band, is refused. A raster of ``shape`` on the map's grid (or on a plain map,
          or with no CRS) is taken as it is; on a georeferenced map, a raster with a CRS on
          another grid is reprojected onto the map's grid by nearest neighbour (each cell takes
          the pixel under its centre), its values checked before reprojection;
        - ``.geojson``, ``.json`` (a GeoJSON FeatureCollection), ``.gpkg``, ``.shp``: geometries,
          reprojected to the map's CRS (GeoJSON without a ``crs`` is CRS84; one whose ``crs``
          names a CRS pyproj does not know is refused). Polygons select the cells whose centres
          they contain; lines and points select every cell they touch. Invalid geometries (a
          self-intersecting polygon, an unclosed ring) are repaired with ``shapely.make_valid``
          and ones with non-finite coordinates dropped, each with one :class:`ReproWarning`
          giving the count; features that select no cell of the map (outside it) are counted
          in a warning, and if none selects a cell the mask is refused. Needs a georeferenced
          ``meta``.
    shape : (int, int)
        The map's (M, N) = (rows, cols).
    meta : MapMeta, optional
        The map's sidecar; needed for vector masks and to reproject rasters.
    what : str
        How the error messages name the file (the command-line option).

    Returns
    -------
    mask : (M, N) ndarray of bool, C-contiguous
        True where a sensor may stand; at least one cell is True.

    Raises
    ------
    ReproError
        A missing or unreadable file, an unknown extension, a mask of another shape, values other
        than 0/1, a vector mask on a plain map, or a mask that selects no cell.
    """
    p = input_file(path, what)
    ext = p.suffix.lower()
    if ext == ".npy":
        m = _mask_npy(p, shape, what)
    elif ext in (".tif", ".tiff"):
        m = _mask_tif(p, shape, meta, what)
    elif ext in _VECTOR:
        m = _mask_vector(p, shape, meta, what)
    else:
        raise ReproError(f"{what} {str(p)!r}: cannot tell the mask's format from its extension "
                         f"({ext or 'none'}); give one of {', '.join(MASK_FORMATS)}")
    if not m.any():
        raise _nothing(p, what)
    return np.ascontiguousarray(m, dtype=bool)


# ---------------------------------------------------------------------------------------------
# Fixed sensors
# ---------------------------------------------------------------------------------------------


def cells_of_points(x: np.ndarray, y: np.ndarray, meta: MapMeta) -> np.ndarray:
    """(n, 2) int64 [row, col] of the cells under points (x, y) in the map's CRS."""
    inv = ~meta.affine()  # (col', row') = ~affine * (x, y), written out (Affine's `*` on arrays is deprecated)
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    col = inv.a * x + inv.b * y + inv.c
    row = inv.d * x + inv.e * y + inv.f
    # 1e-9 of a cell: a point on a cell's edge (up to float noise) falls in the cell east / south of it
    col = np.floor(col + 1e-9)
    row = np.floor(row + 1e-9)
    return np.stack([row, col], axis=1).astype(np.int64).reshape(-1, 2)


def _whole_pairs(a: np.ndarray, p: Path, what: str) -> np.ndarray:
    if a.ndim != 2 or a.shape[1] != 2:
        raise ReproError(f"{what} {str(p)!r} must be an (n, 2) array of [row, col] cells, got "
                         f"{_shape_str(a.shape) if a.ndim else 'a scalar'}")
    if a.dtype.kind in "iu":
        if a.dtype.kind == "u" and a.size and a.max() >= 2**62:
            raise ReproError(f"{what} {str(p)!r} holds cells too large for any map")
        return a.astype(np.int64)
    if a.dtype.kind == "f":
        ok = np.isfinite(a) & (a == np.round(a)) & (np.abs(a) < 2**62)
        if not ok.all():
            raise ReproError(f"{what} {str(p)!r} must hold whole [row, col] cells, found {a[~ok].flat[0]!r}; save "
                             "integer cells")
        return a.astype(np.int64)
    raise ReproError(f"{what} {str(p)!r} must hold integer [row, col] cells, got dtype {a.dtype}")


def _pairs_list(v, key: str, p: Path, what: str) -> np.ndarray:

    if not isinstance(v, list) or not all(isinstance(s, list) and len(s) == 2 and all(is_integral(u) for u in s)
                                          for s in v):
        raise ReproError(f"'{key}' in {what} {str(p)!r} must be a list of integer [row, col] pairs")
    return np.array([[int(u) for u in s] for s in v], dtype=np.int64).reshape(-1, 2)


def _fixed_json(p: Path, meta, what: str):
    """(cells, where, expected repeats): a place result's ``fixed_sensors`` then its ``sensors``."""
    import json

    try:
        obj = json.loads(p.read_text())
    except Exception:  # noqa: BLE001 - load_sensors below gives the one-line error
        obj = None
    if isinstance(obj, dict) and obj.get("type") in ("FeatureCollection", "Feature"):
        return _fixed_vector(p, meta, what)
    try:
        sensors, obj = load_sensors(p)
    except ReproError as err:
        raise ReproError(f"{what}: {err}") from None
    if "fixed_sensors" in obj and obj["fixed_sensors"] is not None:
        fixed = _pairs_list(obj["fixed_sensors"], "fixed_sensors", p, what)
        # a result's 'sensors' are its new sensors, apart from its fixed ones: together, the set
        return np.concatenate([fixed, sensors]), None, 0
    return sensors, None, 0


def _fixed_npy(p: Path, what: str):
    return _whole_pairs(_load_npy(p, what), p, what), None, 0


def _fixed_csv(p: Path, meta, what: str, shape=None):
    try:
        with open(p, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError:
        raise ReproError(f"cannot read {what} {str(p)!r}: not UTF-8 text; save it as a UTF-8 CSV") from None
    except OSError as err:
        raise ReproError(f"cannot read {what} {str(p)!r}: {err.strerror or type(err).__name__}") from None
    except csv.Error as err:
        raise ReproError(f"cannot read {what} {str(p)!r} as CSV ({_short(err)})") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise ReproError(f"{what} {str(p)!r} holds no sensor; give a header (row,col or x,y or lon,lat) and one "
                         "sensor a line")
    head = [c.strip().lower() for c in rows[0]]
    pick = None
    for a, b, kind in (("row", "col", "cell"), ("x", "y", "xy"), ("lon", "lat", "lonlat")):
        if a in head and b in head:
            pick = (head.index(a), head.index(b), a, b, kind)
            break
    if pick is None:
        raise ReproError(f"{what} {str(p)!r} needs columns row,col (cells), x,y (the map's CRS) or lon,lat (WGS84 "
                         f"degrees) in its header; it has {', '.join(repr(c) for c in rows[0]) or 'none'}")
    ia, ib, na, nb, kind = pick
    if kind != "cell" and not _georef(meta):
        raise ReproError(f"{what} {str(p)!r} gives sensors as {na},{nb}; that needs {_GEO_HINT}; on a plain map give "
                         "row,col")
    vals = np.empty((len(rows) - 1, 2), dtype=np.float64)
    for k, r in enumerate(rows[1:]):
        line = k + 2
        for j, (i, name) in enumerate(((ia, na), (ib, nb))):
            text = r[i].strip() if i < len(r) else ""
            try:
                v = float(text)
            except ValueError:
                v = math.nan
            if not math.isfinite(v) or (kind == "cell" and (v != round(v) or abs(v) >= 2**62)):
                want = "an integer" if kind == "cell" else "a finite number"
                raise ReproError(f"{what} {str(p)!r} line {line}: {name} must be {want}, got {text!r}"[:240])
            vals[k, j] = v
    if kind == "cell":
        return vals.astype(np.int64), None, 0
    if kind == "xy":
        x, y = vals[:, 0], vals[:, 1]
        return cells_of_points(x, y, meta), ("x", "y", x, y, "csv"), 0
    not_deg = (np.abs(vals[:, 0]) > 180) | (np.abs(vals[:, 1]) > 90)
    if not_deg.any():  # not degrees: x,y in metres under the names lon,lat?
        k = int(np.argmax(not_deg))
        hint = ""
        if _all_on(cells_of_points(vals[:, 0], vals[:, 1], meta), shape if shape is not None else meta.shape):
            hint = (" (these look like x,y in the map's CRS, in metres: as x,y every sensor stands on the map; name "
                    "the columns x,y)")
        elif not_deg.all():
            hint = (" (these are no degrees: |lon| <= 180, |lat| <= 90; if they are x,y in the map's CRS, name the "
                    "columns x,y)")
        raise ReproError(f"{what} {str(p)!r}: sensor {k + 1} at lon={vals[k, 0]:g}, lat={vals[k, 1]:g} cannot be "
                         f"projected to the map's CRS; check that the columns are lon,lat in degrees{hint}")
    from pyproj import Transformer

    try:
        t = Transformer.from_crs("EPSG:4326", meta.pyproj_crs(), always_xy=True)
        x, y = t.transform(vals[:, 0], vals[:, 1])
    except Exception as err:  # noqa: BLE001 - pyproj
        raise ReproError(f"cannot project {what} {str(p)!r} from lon/lat to the map's CRS ({_short(err)})") from None
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    bad = ~(np.isfinite(x) & np.isfinite(y))
    if bad.any():
        k = int(np.argmax(bad))
        raise ReproError(f"{what} {str(p)!r}: sensor {k + 1} at lon={vals[k, 0]:g}, lat={vals[k, 1]:g} cannot be "
                         "projected to the map's CRS; check that the columns are lon,lat in degrees")
    return cells_of_points(x, y, meta), ("lon", "lat", vals[:, 0], vals[:, 1], "csv"), 0


def _fixed_vector(p: Path, meta, what: str):
    if not _georef(meta):
        raise ReproError(f"{what} {str(p)!r} is a vector file; sensors in map coordinates need {_GEO_HINT}; on a "
                         "plain map give a .json or .csv of row,col cells")
    df, _, _, src_crs = _vector_parts(p, what, meta)
    g = df.geometry
    if len(g) == 0:
        return np.zeros((0, 2), dtype=np.int64), None, 0
    kinds = np.asarray(g.geom_type)
    if not (kinds == "Point").all():
        other = sorted(set(kinds[kinds != "Point"].tolist()))
        raise ReproError(f"{what} {str(p)!r} holds {', '.join(other)} features; fixed sensors are Point features "
                         "(one a sensor)")
    x, y = np.asarray(g.x, dtype=np.float64), np.asarray(g.y, dtype=np.float64)
    try:
        same = src_crs is not None and meta.pyproj_crs().equals(src_crs, ignore_axis_order=True)
    except Exception:  # noqa: BLE001 - pyproj: a CRS it cannot compare
        same = False
    return cells_of_points(x, y, meta), ("x", "y", x, y, "vector" if same else None), 0


def _metre_map(meta) -> bool:
    """Whether the map's CRS is projected, in metres, and its extent could not be read as degrees."""
    try:
        crs = meta.pyproj_crs()
        units = {a.unit_name.lower() for a in crs.axis_info[:2]}
    except Exception:  # noqa: BLE001 - pyproj
        return False
    if not crs.is_projected or not units <= {"metre", "meter", "m"}:
        return False
    m, n = (int(v) for v in meta.shape)
    xs, ys = _corner_xy(meta, [0, 0, m, m], [0, n, 0, n])
    return not (np.all(np.abs(xs) <= 180) and np.all(np.abs(ys) <= 90))


def _corner_xy(meta, rows, cols):
    """(x, y) of the corners (row, col) of cells, by the map's transform."""
    t = meta.affine()
    r, c = np.asarray(rows, dtype=np.float64), np.asarray(cols, dtype=np.float64)
    return t.a * c + t.b * r + t.c, t.d * c + t.e * r + t.f


def _lonlat_cells(lon, lat, meta):
    """The cells under (lon, lat) in WGS84 degrees, or None where they cannot be projected."""
    from pyproj import Transformer

    try:
        x, y = Transformer.from_crs("EPSG:4326", meta.pyproj_crs(), always_xy=True).transform(lon, lat)
    except Exception:  # noqa: BLE001 - pyproj
        return None
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        return None
    return cells_of_points(x, y, meta)


def _all_on(cells, shape) -> bool:
    if cells is None or len(cells) == 0:
        return False
    m, n = int(shape[0]), int(shape[1])
    return bool(np.all((cells[:, 0] >= 0) & (cells[:, 0] < m) & (cells[:, 1] >= 0) & (cells[:, 1] < n)))


def _coords_hint(coords, shape, meta) -> str:
    """A hint for sensors off the map whose coordinates look like another kind: x,y that look like
    lon/lat degrees (or lat/lon, lat in x), lon,lat or x,y swapped. Empty when none fits."""
    if coords is None or len(coords) < 5 or coords[4] is None or not _georef(meta):
        return ""
    a, b = np.asarray(coords[2], dtype=np.float64), np.asarray(coords[3], dtype=np.float64)
    if not (np.isfinite(a).all() and np.isfinite(b).all()) or len(a) == 0:
        return ""
    csv_file = coords[4] == "csv"
    if coords[0] == "lon":  # projected from lon,lat and off the map: lat and lon swapped?
        if np.all(np.abs(a) <= 90) and _all_on(_lonlat_cells(b, a, meta), shape):
            return ("(lon and lat look swapped: read the other way round every sensor stands on the map; swap the "
                    "names of the columns)")
        return ""
    if not _metre_map(meta):
        return ""
    if np.all(np.abs(a) <= 180) and np.all(np.abs(b) <= 90):  # x,y in metres that look like degrees
        fix = "name the columns lon,lat" if csv_file else "give the file the CRS EPSG:4326 (ogr2ogr -a_srs EPSG:4326)"
        if not _all_on(_lonlat_cells(a, b, meta), shape) and np.all(np.abs(a) <= 90) \
                and _all_on(_lonlat_cells(b, a, meta), shape):
            how = "rename the column x to lat and y to lon" if csv_file else \
                "swap x and y and give the file the CRS EPSG:4326"
            return (f"(these look like lat/lon degrees with lat in x: as lon=y, lat=x every sensor stands on the map; "
                    f"{how})")
        return f"(these look like lon/lat degrees: {fix})"
    if _all_on(cells_of_points(b, a, meta), shape):
        return "(x and y look swapped: with x and y swapped every sensor stands on the map)"
    return ""


def read_fixed(path, shape, meta: MapMeta | None = None, what: str = "--fixed", return_index: bool = False,
               keys=None):
    """Read sensors that already stand (fixed sensors), as map cells.

    Parameters
    ----------
    path : str or Path
        The file, by its extension (case-insensitive):

        - ``.json``: a ``repro place`` result or any ``{"sensors": [[row, col], ...]}`` (or a bare
          list of pairs). If it also holds ``fixed_sensors`` (a list of [row, col]), those come
          first, then ``sensors`` (a previous run's new sensors: together, its whole set; a cell in
          both counts as a duplicate).
          A GeoJSON FeatureCollection under ``.json`` is read like ``.geojson``;
        - ``.npy``: an (n, 2) array of integer (or whole float) [row, col] cells;
        - ``.csv``: a header with ``row,col`` (integer cells), else ``x,y`` (metres in the map's
          CRS), else ``lon,lat`` (WGS84 degrees), in any case and column order; one sensor a line;
        - ``.geojson``, ``.gpkg``, ``.shp``: Point features (MultiPoints split into their points),
          reprojected to the map's CRS (GeoJSON without a ``crs`` is CRS84).

        Coordinates (x, y) stand on cell ``(floor(row'), floor(col'))``, ``(col', row') =
        ~meta.affine() * (x, y)``; they need a georeferenced ``meta``. Sensors off the map get a
        hint where their coordinates look like another kind: ``x,y`` (or points in a file in the
        map's CRS) that look like lon/lat degrees on a map in metres, or like lat/lon with lat
        in x, or x and y swapped; ``lon,lat`` swapped. ``lon,lat`` values that are no degrees
        (``|lon| > 180`` or ``|lat| > 90``) are refused, with a hint where they look like x,y.
        Vector points are repaired or dropped as :func:`read_mask` says.
    shape : (int, int)
        The map's (M, N) = (rows, cols).
    meta : MapMeta, optional
        The map's sidecar; needed for coordinates (``x,y``, ``lon,lat``, vector files).
    what : str
        How the error messages name the file (the command-line option).
    keys : optional (rows,) floats, one per sensor of the file: a sensor is a cell and its key
        (a directional sensor's azimuth; NaN: none), so one cell may hold several (see
        :func:`cells_on_map`).

    Returns
    -------
    cells : (n, 2) ndarray of int64, C-contiguous
        [row, col] of each sensor, n >= 1, in the file's order; of cells (with ``keys``: cells
        and keys) given more than once only the first is kept.
    dropped : int
        How many repeated cells were dropped (the caller warns about them).
    index : (n,) ndarray of int64, with ``return_index``
        The rows of the file (its sensors, in order) that were kept.

    Raises
    ------
    ReproError
        A missing or unreadable file, an unknown extension, malformed content, coordinates on a
        plain map, a sensor off the map, or a file with no sensor.
    """
    p = input_file(path, what)
    ext = p.suffix.lower()
    if ext == ".json":
        cells, coords, repeats = _fixed_json(p, meta, what)
    elif ext == ".npy":
        cells, coords, repeats = _fixed_npy(p, what)
    elif ext == ".csv":
        cells, coords, repeats = _fixed_csv(p, meta, what, shape)
    elif ext in (".geojson", ".gpkg", ".shp"):
        cells, coords, repeats = _fixed_vector(p, meta, what)
    else:
        raise ReproError(f"{what} {str(p)!r}: cannot tell the sensors' format from its extension ({ext or 'none'}); "
                         f"give one of {', '.join(FIXED_FORMATS)}")
    hint = "" if _all_on(np.asarray(cells).reshape(-1, 2), shape) else _coords_hint(coords, shape, meta)
    if keys is not None and len(np.ravel(keys)) != len(np.asarray(cells).reshape(-1, 2)):
        keys = None  # not one per sensor (e.g. MultiPoints split): each cell once
    kept, keep = cells_on_map(cells, shape, what, repr(str(p)), coords, hint, keys)
    dropped = len(np.asarray(cells).reshape(-1, 2)) - len(keep) - repeats
    if return_index:
        return kept, int(max(dropped, 0)), keep
    return kept, int(max(dropped, 0))


def cells_on_map(cells, shape, what: str, label: str, coords=None, hint: str = "",
                 keys=None) -> tuple[np.ndarray, np.ndarray]:
    """Sensors' cells checked: at least one, every one on the map (else a one-line error naming the
    first off it, by its coordinates ``coords`` = (name_x, name_y, xs, ys) when given, and ending
    with ``hint``), each cell once (its first occurrence); with ``keys`` ((n,) floats, NaN alike)
    each pair of a cell and its key once (a cell may hold cameras looking several ways). Returns
    (the cells kept, C-contiguous int64 (k, 2); their rows)."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(cells) == 0:
        raise ReproError(f"{what} {label} holds no sensor; give at least one [row, col] cell or point")
    m, n = int(shape[0]), int(shape[1])
    off = (cells[:, 0] < 0) | (cells[:, 0] >= m) | (cells[:, 1] < 0) | (cells[:, 1] >= n)
    if off.any():
        k = int(np.argmax(off))
        r, c = (int(v) for v in cells[k])
        if coords is None:
            at = f"(row {r}, col {c})"
        else:
            fmt = ".3f" if coords[0] == "x" else ".6f"  # metres to the mm, degrees to 0.1 m
            at = (f"{coords[0]}={coords[2][k]:{fmt}}, {coords[1]}={coords[3][k]:{fmt}} (row {r}, col {c})")
        more = int(off.sum()) - 1
        raise ReproError(f"{what} {label}: sensor {k + 1} at {at} is off the {m} x {n} map"
                         f"{f' (and {more} more)' if more else ''}; every {'fixed ' if what == '--fixed' else ''}"
                         f"sensor must stand on the map (rows 0..{m - 1}, columns 0..{n - 1})"
                         f"{' ' + hint if hint else ''}")
    ids = cells[:, 0] * n + cells[:, 1]
    if keys is None:
        _, first = np.unique(ids, return_index=True)
    else:
        kv = np.asarray(keys, dtype=np.float64).ravel()
        kv = np.where(np.isnan(kv), -np.inf, kv)
        _, first = np.unique(np.column_stack([ids.astype(np.float64), kv]), axis=0, return_index=True)
    keep = np.sort(first)
    return np.ascontiguousarray(cells[keep]), keep
