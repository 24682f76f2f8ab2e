"""Georeferenced outputs that QGIS (and GDAL) open as they are: sensors as points, coverage and
heights as GeoTIFFs in the map's CRS.

Everything here needs a georeferenced map bundle (:class:`repro.geodata.metric.MapMeta` with a CRS and a
transform, the sidecar that ``repro import`` writes) and speaks two unit systems, each named in
the argument: ``*_units`` are the engine's domain units (the domain's side is 1; volumes in domain
units^3), ``*_m`` / ``*_m3`` are metres / cubic metres (converted by :mod:`repro.geodata.metric` only).

- :func:`sensor_table` -- one row per sensor: cell, position in the map's CRS and in WGS84, ground,
  mount and absolute height in metres, gain, cumulative coverage, whether it was fixed;
- :func:`write_sensors` -- that table as RFC 7946 GeoJSON (lon/lat, CRS84), a GeoPackage (layer
  ``sensors``, points in the map's CRS) or CSV (x, y in the map's CRS named in the ``crs``
  column, and lon, lat in WGS84);
- :func:`coverage_bands` -- per cell, the fraction of the column's free space seen by >= i sensors;
- :func:`pedestrian_counts` -- per cell, how many sensors see a point just above the surface;
- :func:`write_raster` / :func:`write_heights_tif` -- float32 GeoTIFFs (DEFLATE, named bands).

Every output is written to a temporary sibling that keeps the extension (GDAL's drivers look at
it) and renamed onto the destination only when complete; a failed write leaves nothing.
"""

from __future__ import annotations

import math
import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from repro.base.errors import ReproError
from repro.geodata.metric import MapMeta, cell_centres, to_metres, volume_m3
from repro.base.files import check_output
from repro.engine.viewsheds import iter_viewsheds

__all__ = ["SENSOR_FORMATS", "sensor_table", "write_sensors", "coverage_bands", "pedestrian_counts",
           "write_raster", "write_heights_tif", "crs_label"]

#: The sensor formats, by the extensions that select them.
SENSOR_FORMATS = {".geojson": "geojson", ".json": "geojson", ".gpkg": "gpkg", ".csv": "csv"}

_GEOREF_HINT = "needs a georeferenced map: a .npy with the sidecar .json that repro import writes"


# ---------------------------------------------------------------------------------------------
# Checks
# ---------------------------------------------------------------------------------------------


def _check_meta(meta, what: str) -> MapMeta:
    if not isinstance(meta, MapMeta) or not meta.georeferenced:
        raise ReproError(f"{what} {_GEOREF_HINT} (this map has no CRS or transform)")
    return meta


def _shape_str(shape) -> str:
    return " x ".join(str(int(v)) for v in shape)


def _check_map(arr, meta: MapMeta | None, name: str, what: str, shape=None) -> np.ndarray:
    """``arr`` as a finite float64 (M, N) array matching ``meta.shape`` (or ``shape``)."""
    a = np.asarray(arr)
    want = tuple(meta.shape) if meta is not None else (tuple(shape) if shape is not None else None)
    if a.ndim != 2 or (want is not None and a.shape != want):
        got = _shape_str(a.shape) if a.ndim else "a scalar"
        exp = _shape_str(want) if want is not None else "2D (rows x cols)"
        raise ReproError(f"{what}: {name} is {got} but the map is {exp}; pass the map's own {name}")
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise ReproError(f"{what}: {name} must be real numbers, got dtype {a.dtype}")
    a = a.astype(np.float64, copy=False)
    if not np.all(np.isfinite(a)) or (a.size and a.min() < 0):
        raise ReproError(f"{what}: {name} must be finite numbers >= 0 (0 = street); fill or clip them")
    return a


def _check_sensors(sensors, shape, what: str) -> np.ndarray:
    s = np.asarray(sensors)
    if s.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if s.ndim != 2 or s.shape[1] != 2 or not (np.issubdtype(s.dtype, np.integer) or (
            np.issubdtype(s.dtype, np.floating) and np.all(np.isfinite(s)) and np.all(s == np.round(s)))):
        raise ReproError(f"{what}: sensors must be an (n, 2) array of whole ROW, COL cells, got shape "
                         f"{_shape_str(s.shape) or 'scalar'}")
    s = s.astype(np.int64)
    m, n = int(shape[0]), int(shape[1])
    bad = (s[:, 0] < 0) | (s[:, 0] >= m) | (s[:, 1] < 0) | (s[:, 1] >= n)
    if bad.any():
        r, c = s[np.argmax(bad)]
        raise ReproError(f"{what}: sensor ({r}, {c}) lies outside the {m} x {n} map; rows 0..{m - 1}, "
                         f"columns 0..{n - 1}")
    return s


def _per_sensor(value, n: int, name: str, what: str) -> np.ndarray:
    """A scalar or (n,) of finite numbers >= 0, as float64 (n,)."""
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ReproError(f"{what}: {name} must be a number or one number per sensor, got {value!r}"[:200]) from None
    if v.ndim == 0:
        v = np.full(n, float(v))
    elif v.shape != (n,):
        raise ReproError(f"{what}: {name} has {v.size} values for {n} sensors; give one per sensor or one for all")
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ReproError(f"{what}: {name} must be finite numbers >= 0")
    return v


def _check_top(top, h: np.ndarray, what: str) -> float:
    try:
        t = float(top)
    except (TypeError, ValueError):
        raise ReproError(f"{what}: top must be a finite number > 0, got {top!r}") from None
    if not math.isfinite(t) or t <= 0:
        raise ReproError(f"{what}: top must be a finite number > 0, got {top!r}")
    return t


def crs_label(meta: MapMeta) -> str:
    """The map's CRS as a short name (``EPSG:32635``), else its WKT."""
    if meta.crs:
        return str(meta.crs)
    crs = meta.pyproj_crs()
    auth = crs.to_authority(min_confidence=100)
    return ":".join(auth) if auth else crs.to_wkt()


# ---------------------------------------------------------------------------------------------
# Sensors
# ---------------------------------------------------------------------------------------------


def sensor_table(meta: MapMeta, sensors, mount_units, gains, coverage, fixed=None, heights_units=None,
                 range_m: float | None = None):
    """One row per sensor, in placement order, as a ``pandas.DataFrame``.

    Parameters
    ----------
    meta : MapMeta, georeferenced, ``shape`` (M, N)
    sensors : (n, 2) int, the ROW, COL of each sensor's cell, in placement order
    mount_units : float or (n,) float, each sensor's height above its cell's obstacle top, domain units
    gains : (n,) float, the gain G_k of each step (the increment of f_k), domain units^3
    coverage : (n, k) float, the cumulative order-1..k coverage fractions after each sensor
    fixed : optional (n,) bool, True for existing (fixed) sensors; all False by default
    heights_units : (M, N) float, the map's obstacle tops in domain units (required)
    range_m : float, optional, the sensors' range in metres: a ``range_m`` column (so that
        ``repro coverage`` reads the export back with the range it was placed with)

    Returns
    -------
    DataFrame with columns ``order`` (int64, 1-based), ``row``, ``col`` (int64), ``x``, ``y``
    (float64, the cell centre in the map's CRS), ``lon``, ``lat`` (float64, WGS84 degrees),
    ``ground_m`` (the cell's obstacle top, m), ``mount_m`` (above the ground, m), ``z_m`` (ground_m +
    mount_m: the sensor's height above street level, m), ``gain`` (domain units^3), ``gain_m3``
    (m^3), ``cov1`` .. ``covk`` (fractions in [0, 1]) and ``fixed`` (bool).
    """
    import pandas as pd
    from pyproj import Transformer

    what = "sensor table"
    _check_meta(meta, what)
    if heights_units is None:
        raise ReproError(f"{what} needs the heights (heights_units, the map's obstacle tops in domain units)")
    h = _check_map(heights_units, meta, "heights", what)
    s = _check_sensors(sensors, meta.shape, what)
    n = len(s)
    mount = _per_sensor(mount_units, n, "mount_units", what)
    g = np.asarray(gains, dtype=np.float64).reshape(-1) if np.size(gains) else np.zeros(0)
    if g.shape != (n,) or not np.all(np.isfinite(g)):
        raise ReproError(f"{what}: gains has {g.size} values for {n} sensors; give one finite gain per sensor")
    cov = np.asarray(coverage, dtype=np.float64)
    if n == 0 and cov.ndim == 1 and cov.size == 0:
        cov = cov.reshape(0, 0)
    if cov.ndim != 2 or cov.shape[0] != n or cov.shape[1] < (1 if n else 0):
        raise ReproError(f"{what}: coverage is {_shape_str(cov.shape) or 'a scalar'} for {n} sensors; "
                         "give an (n, k) array of order-1..k fractions after each sensor")
    if not np.all(np.isfinite(cov)):
        raise ReproError(f"{what}: coverage contains NaN or infinite values")
    if fixed is None:
        fx = np.zeros(n, dtype=bool)
    else:
        fx = np.asarray(fixed)
        if fx.shape != (n,) or not (fx.dtype == bool or np.all(np.isin(fx, (0, 1)))):
            raise ReproError(f"{what}: fixed must be one True/False per sensor ({n}), got shape "
                             f"{_shape_str(fx.shape) or 'scalar'}")
        fx = fx.astype(bool)
    x, y = cell_centres(meta, s[:, 0], s[:, 1])
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    tr = Transformer.from_crs(meta.pyproj_crs(), "EPSG:4326", always_xy=True)
    lon, lat = tr.transform(x, y)
    ground = np.asarray(to_metres(h[s[:, 0], s[:, 1]], meta), dtype=np.float64).reshape(n)
    mount_m = np.asarray(to_metres(mount, meta), dtype=np.float64).reshape(n)
    cols = {
        "order": np.arange(1, n + 1, dtype=np.int64),
        "row": s[:, 0],
        "col": s[:, 1],
        "x": x,
        "y": y,
        "lon": np.asarray(lon, dtype=np.float64).reshape(n),
        "lat": np.asarray(lat, dtype=np.float64).reshape(n),
        "ground_m": ground,
        "mount_m": mount_m,
        "z_m": ground + mount_m,
        "gain": g,
        "gain_m3": np.array([volume_m3(v, meta) for v in g], dtype=np.float64),
    }
    for i in range(cov.shape[1]):
        cols[f"cov{i + 1}"] = cov[:, i]
    cols["fixed"] = fx
    if range_m is not None:
        cols["range_m"] = np.full(n, float(range_m))
    return pd.DataFrame(cols)


_REQUIRED = ("order", "row", "col", "x", "y", "lon", "lat")


def _format_of(path: Path, fmt) -> str:
    if fmt is not None:
        f = str(fmt).lower().lstrip(".")
        if f not in ("geojson", "gpkg", "csv"):
            raise ReproError(f"sensor format must be geojson, gpkg or csv, got {fmt!r}")
        return f
    f = SENSOR_FORMATS.get(path.suffix.lower())
    if f is None:
        raise ReproError(f"cannot tell the sensor format of {str(path)!r} from its extension; "
                         "name it .geojson, .gpkg or .csv (or pass fmt)")
    return f


@contextmanager
def _atomic_ext(path, what: str):
    """Like :func:`repro.base.files.atomic_path`, but the temporary sibling ``.NAME.tmp-PID.EXT`` keeps the
    extension (GDAL's drivers look at it). Checks up front that the folder takes a new file;
    anything the block leaves under the temporary name (GDAL's side files too) is removed unless
    the block succeeds. OS and library errors become a one-line :class:`ReproError`."""
    dest = check_output(path, what)
    tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}{dest.suffix}")
    side = [tmp.with_name(tmp.name + s) for s in ("-journal", "-wal", "-shm", ".aux.xml")]
    for p in [tmp] + side:
        if p.exists():
            p.unlink()
    try:
        try:
            yield tmp
        except ReproError:
            raise
        except (OSError, RuntimeError, ValueError) as err:
            msg = " ".join(str(err).split())[:160] or type(err).__name__
            raise ReproError(f"cannot write {what} {str(dest)!r}: {msg}; check the folder and free space") from None
        os.replace(tmp, dest)
    finally:
        for p in [tmp] + side:
            try:
                if p.exists():
                    p.unlink()
            except OSError:
                pass


def fov_wedges(table, meta: MapMeta, range_m: float | None = None, step_deg: float = 2.0):
    """Each sensor's field of view as a polygon in the map's CRS: a ``geopandas.GeoDataFrame``
    with the table's ``order``, ``row``, ``col``, ``azimuth_deg``, ``fov_deg`` and ``fixed``.

    A wedge runs from the sensor's cell centre ``(x, y)`` out to ``range_m`` (metres; None: the
    map's diagonal), from ``azimuth - fov / 2`` to ``azimuth + fov / 2`` clockwise from north
    (the map is north-up: north is +y), its arc a vertex every ``step_deg`` degrees or less; a
    sensor with no azimuth (NaN) or a field of view of 360 gets a disc. Every polygon is clipped
    to the map's extent, so QGIS draws exactly the ground the sensor can look at.
    """
    import geopandas as gpd
    import shapely

    _check_meta(meta, "field-of-view wedges")
    m, n = (int(v) for v in meta.shape)
    x0, y_top = float(meta.transform[2]), float(meta.transform[5])
    cell = float(meta.cell_m)
    box = shapely.box(x0, y_top - m * cell, x0 + n * cell, y_top)
    radius = float(range_m) if range_m is not None else math.hypot(m * cell, n * cell)
    polys = []
    for x, y, a, f in zip(table["x"], table["y"], table["azimuth_deg"], table["fov_deg"]):
        f = float(f)
        if not math.isfinite(float(a)) or f >= 360:
            polys.append(shapely.Point(x, y).buffer(radius, quad_segs=max(8, int(90 / step_deg))).intersection(box))
            continue
        steps = max(2, int(math.ceil(f / step_deg)) + 1)
        angles = np.radians(float(a) - f / 2 + np.linspace(0.0, f, steps))
        ring = [(x, y)] + [(x + radius * math.sin(t), y + radius * math.cos(t)) for t in angles] + [(x, y)]
        polys.append(shapely.Polygon(ring).intersection(box))
    cols = [c for c in ("order", "row", "col", "azimuth_deg", "fov_deg", "fixed") if c in table.columns]
    return gpd.GeoDataFrame(table[cols].reset_index(drop=True).copy(), geometry=polys, crs=meta.pyproj_crs())


def write_sensors(path, table, meta: MapMeta, fmt: str | None = None, layers: dict | None = None) -> Path:
    """Write a :func:`sensor_table` for GIS; ``fmt`` is ``geojson``, ``gpkg`` or ``csv``, by default
    from the extension (``.geojson`` / ``.json``, ``.gpkg``, ``.csv``).

    - GeoJSON: RFC 7946 (GDAL's ``RFC7946=YES``): points at (lon, lat) in WGS84 / CRS84
      (EPSG:4326 with longitude first), coordinates to 7 decimals (about 1 cm); every column a
      property; the collection's ``name`` is ``sensors``;
    - GeoPackage: layer ``sensors``, points at (x, y) in the map's CRS; every column a field;
      ``layers`` (name -> GeoDataFrame in the map's CRS, e.g. ``{"fov": fov_wedges(...)}``) are
      written after it as further layers of the same file;
    - CSV: a header line first (no comments), every column of the table plus ``crs`` (the CRS of
      ``x``, ``y``, e.g. ``EPSG:32635``); ``lon``, ``lat`` are WGS84 (EPSG:4326). In QGIS: Add
      Delimited Text Layer, X field ``x``, Y field ``y``, geometry CRS the ``crs`` column's (or
      X ``lon``, Y ``lat``, EPSG:4326).

    Returns the path written.
    """
    import geopandas as gpd
    import pandas as pd

    dest = Path(path)
    what = "sensor file"
    _check_meta(meta, f"writing sensors to {str(dest)!r}")
    f = _format_of(dest, fmt)
    if not isinstance(table, pd.DataFrame) or any(c not in table.columns for c in _REQUIRED):
        raise ReproError(f"write_sensors needs a table from sensor_table (with columns {', '.join(_REQUIRED)})")
    m, n = (int(v) for v in meta.shape)
    rows, cols = table["row"].to_numpy(), table["col"].to_numpy()
    if len(table) and (rows.min() < 0 or rows.max() >= m or cols.min() < 0 or cols.max() >= n):
        raise ReproError(f"the sensor table has cells outside the {m} x {n} map; build it with this map's meta")
    df = table.reset_index(drop=True).copy()
    with _atomic_ext(dest, what) as tmp:
        if f == "csv":
            df["crs"] = crs_label(meta)
            df.to_csv(tmp, index=False)
        elif f == "geojson":
            gdf = gpd.GeoDataFrame(df, geometry=gpd.points_from_xy(df["lon"], df["lat"]), crs="EPSG:4326")
            gdf.to_file(tmp, driver="GeoJSON", layer="sensors", engine="pyogrio",
                        layer_options={"RFC7946": "YES"})
        else:
            gdf = gpd.GeoDataFrame(df, geometry=gpd.points_from_xy(df["x"], df["y"]), crs=meta.pyproj_crs())
            gdf.to_file(tmp, driver="GPKG", layer="sensors", engine="pyogrio")
            for name, layer in (layers or {}).items():
                layer.to_file(tmp, driver="GPKG", layer=name, engine="pyogrio")
    return dest


# ---------------------------------------------------------------------------------------------
# Rasters of coverage
# ---------------------------------------------------------------------------------------------


def coverage_bands(heights_units, psi, top, meta: MapMeta | None = None) -> np.ndarray:
    """The fraction of each column's free space seen by at least i sensors, i = 1..k.

    Parameters
    ----------
    heights_units : (M, N) float, obstacle tops, domain units
    psi : (k, M, N) float32, Psi_i (see :func:`repro.engine.objective.psi_of`): the i-th smallest
        ``min(max(g_x, h), top)`` over the sensors, ``top`` where fewer than i sensors
    top : float, the domain top, domain units
    meta : optional MapMeta whose ``shape`` the arrays must have

    Returns
    -------
    (k, M, N) float32: ``(top - Psi_i) / (top - h)`` in [0, 1]; NaN where the column has no free
    space (``h >= top``). Heights and top are rounded to float32 first, as the engine does.
    """
    what = "coverage bands"
    h = _check_map(heights_units, meta, "heights", what)
    p = np.asarray(psi)
    if p.ndim != 3 or p.shape[1:] != h.shape or p.shape[0] < 1:
        raise ReproError(f"{what}: psi is {_shape_str(p.shape) or 'a scalar'} but the map is {_shape_str(h.shape)}; "
                         "pass Psi as (k, rows, cols) for this map")
    t = np.float64(np.float32(_check_top(top, h, what)))
    h32 = h.astype(np.float32).astype(np.float64)
    free = t - h32
    p64 = p.astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.clip((t - p64) / free, 0.0, 1.0)
    frac[:, ~(free > 0)] = np.nan
    return frac.astype(np.float32)


def pedestrian_counts(heights_units, sensors, sensor_height_units, above_units, meta: MapMeta | None = None,
                      chunk: int | None = None, max_range=None, azimuths=None, fov_deg: float = 360.0) -> np.ndarray:
    """How many sensors see the point ``above_units`` over each cell's surface (street or roof).

    Parameters
    ----------
    heights_units : (M, N) float, obstacle tops, domain units
    sensors : (n, 2) int ROW, COL cells
    sensor_height_units : float or (n,) float, each sensor's height above its cell's top, domain units
    above_units : float >= 0, the height of the point above the surface (a pedestrian's face:
        ``to_units(repro.geodata.metric.PEDESTRIAN_M, meta)``), domain units
    meta : optional MapMeta whose ``shape`` the heights must have
    chunk : sensors swept at a time (default: as many as fit in about 256 MiB, at most 256)
    max_range : the sensors' horizontal range in domain units (None: unlimited)
    azimuths, fov_deg : directional sensors: (n,) azimuths in degrees (NaN: all around) and the
        field of view (see :func:`repro.engine.viewsheds.total_viewshed`)

    Returns
    -------
    (M, N) int32: the number of sensors x with ``g_x[r, c] <= h[r, c] + above_units`` (g the sweep
    viewshed of :func:`repro.engine.viewsheds.iter_viewsheds`, in float32, and h rounded to float32 like
    it). The viewsheds are streamed: at most ``chunk`` of them are held at once.
    """
    what = "pedestrian counts"
    h = _check_map(heights_units, meta, "heights", what)
    s = _check_sensors(sensors, h.shape, what)
    mount = _per_sensor(sensor_height_units, len(s), "sensor_height_units", what)
    try:
        above = float(above_units)
    except (TypeError, ValueError):
        raise ReproError(f"{what}: above_units must be a finite number >= 0, got {above_units!r}") from None
    if not math.isfinite(above) or above < 0:
        raise ReproError(f"{what}: above_units must be a finite number >= 0, got {above_units!r}")
    if chunk is None:
        chunk = int(max(1, min(256, (256 << 20) // (4 * h.size))))
    thresh = h.astype(np.float32).astype(np.float64) + above
    counts = np.zeros(h.shape, dtype=np.int32)
    az = None if azimuths is None else np.asarray(azimuths, dtype=np.float64).ravel()
    if az is not None and len(az) != len(s):
        raise ReproError(f"{what}: {len(az)} azimuths for {len(s)} sensors; give one per sensor")
    for mh in np.unique(mount):
        sel = s[mount == mh]
        for _, block in iter_viewsheds(h, sel, float(mh), chunk=chunk, max_range=max_range,
                                       azimuths=None if az is None else az[mount == mh], fov_deg=fov_deg):
            for g in block:
                counts += g <= thresh
    return counts


def write_raster(path, bands, meta: MapMeta, descriptions, nodata=float("nan")) -> Path:
    """Write ``bands`` as a GeoTIFF in the map's CRS and transform.

    Parameters
    ----------
    path : the .tif to write
    bands : (k, M, N) or (M, N) array, written as float32 (counts too)
    meta : MapMeta, georeferenced, ``shape`` (M, N)
    descriptions : k strings, the bands' names (GDAL band descriptions; QGIS shows them)
    nodata : the no-data value (NaN by default; None for none)

    The file is DEFLATE compressed with the floating-point predictor, tiled 256 x 256 when the map
    is larger than 256 cells on a side (striped otherwise). Returns the path written.
    """
    import rasterio
    from rasterio.crs import CRS

    dest = Path(path)
    what = f"writing the raster {str(dest)!r}"
    _check_meta(meta, what)
    b = np.asarray(bands)
    if b.ndim == 2:
        b = b[None]
    if b.ndim != 3 or b.shape[1:] != tuple(meta.shape) or b.shape[0] < 1:
        raise ReproError(f"{what}: the bands are {_shape_str(b.shape) or 'a scalar'} but the map is "
                         f"{_shape_str(meta.shape)}; pass (bands, rows, cols) for this map")
    if not np.issubdtype(b.dtype, np.number) or np.issubdtype(b.dtype, np.complexfloating):
        raise ReproError(f"{what}: the bands must be real numbers, got dtype {b.dtype}")
    desc = [descriptions] if isinstance(descriptions, str) else list(descriptions)
    if len(desc) != b.shape[0] or not all(isinstance(d, str) for d in desc):
        raise ReproError(f"{what}: {len(desc)} descriptions for {b.shape[0]} bands; give one name per band")
    k, m, n = b.shape
    profile = dict(driver="GTiff", width=n, height=m, count=k, dtype="float32",
                   crs=CRS.from_wkt(meta.crs_wkt), transform=meta.affine(), nodata=nodata,
                   compress="deflate", predictor=3)
    if m > 256 or n > 256:
        profile.update(tiled=True, blockxsize=256, blockysize=256)
    data = b.astype(np.float32)
    with _atomic_ext(dest, "raster") as tmp:
        try:
            with rasterio.open(tmp, "w", **profile) as dst:
                dst.write(data)
                for i, d in enumerate(desc, start=1):
                    dst.set_band_description(i, d)
                dst.update_tags(crs=crs_label(meta), cell_m=str(meta.cell_m), m_per_unit=str(meta.m_per_unit))
        except rasterio.errors.RasterioError as err:
            raise OSError(str(err)) from None
    return dest


def write_heights_tif(path, heights_m, meta: MapMeta) -> Path:
    """Write one band, ``height_m``: the heights above ground in metres (M, N), the surface the
    engine sees (an nDSM), float32 with no no-data value, in the map's CRS -- for
    ``gdal_viewshed`` and QGIS. Returns the path written."""
    dest = Path(path)
    what = f"writing the heights {str(dest)!r}"
    _check_meta(meta, what)
    h = _check_map(heights_m, meta, "heights", what)
    return write_raster(dest, h[None], meta, ["height_m"], nodata=None)
