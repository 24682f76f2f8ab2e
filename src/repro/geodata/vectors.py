"""Vector files read strictly, for footprints (:mod:`repro.geodata.cities`) and placement
constraints (:mod:`repro.geodata.constraints`) alike.

- :func:`geojson_crs`: the CRS a GeoJSON's (pre-RFC 7946) ``crs`` member names, checked with
  pyproj. GDAL reads a code it does not know as WGS84 without a word; this refuses it.
- :func:`read_quietly`: a file's features (geopandas, pyogrio) without the libraries' warnings,
  the geometries GEOS refused to build (an unclosed ring) rebuilt from their WKB with
  ``on_invalid="fix"``; which were rebuilt and which could not be is returned for the caller to say.
"""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np

from repro.base.checks import is_integral
from repro.base.errors import ReproError, one_line

__all__ = ["geojson_crs", "read_quietly"]

_EXAMPLE = '{"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32635"}}'


def _crs_member(p: Path):
    """The ``crs`` member of a GeoJSON file (None: none, or not JSON Python reads: the reader says
    why). A large file is read only at its head, where a ``crs`` member stands when written at all."""
    try:
        if p.stat().st_size <= 64 << 20:
            doc = json.loads(p.read_text(encoding="utf-8-sig", errors="replace"))
            return doc.get("crs") if isinstance(doc, dict) else None
        with open(p, encoding="utf-8-sig", errors="replace") as f:
            head = f.read(1 << 20)
        m = re.search(r'"crs"\s*:\s*', head)
        return json.JSONDecoder().raw_decode(head, m.end())[0] if m else None
    except (OSError, ValueError, RecursionError):
        return None


def geojson_crs(path, what: str = ""):
    """The CRS (``pyproj.CRS``) that the ``crs`` member of the GeoJSON ``path`` names; None for a
    file without one (RFC 7946: CRS84) or that is not a ``.geojson`` / ``.json``. A member that
    names no CRS, or one pyproj does not know, is a one-line :class:`ReproError` (``what`` is how
    the message names the file's role, e.g. ``--candidates``)."""
    import pyproj

    p = Path(path)
    if p.suffix.lower() not in (".geojson", ".json"):
        return None
    c = _crs_member(p)
    if c is None:
        return None
    props = c.get("properties") if isinstance(c, dict) and isinstance(c.get("properties"), dict) else {}
    kind = c.get("type") if isinstance(c, dict) else None
    name = None
    if kind == "name" and isinstance(props.get("name"), str):
        name = props["name"].strip()
    elif kind == "EPSG" and is_integral(props.get("code")):  # the 2008 form
        name = f"EPSG:{int(props['code'])}"
    label = f"{what} {str(p)!r}" if what else repr(str(p))
    if not name:
        raise ReproError(f"{label} has a 'crs' member that names no CRS ({one_line(json.dumps(c))[:80]}); name one, "
                         f"e.g. {_EXAMPLE}, or remove it (the file is then lon/lat, CRS84)")
    try:
        return pyproj.CRS.from_user_input(name)
    except Exception:  # noqa: BLE001 - pyproj.exceptions.CRSError
        raise ReproError(f"{label} names the CRS {name[:80]!r} in its 'crs' member, which is not a CRS pyproj knows; "
                         f"name a known one, e.g. {_EXAMPLE}, or remove the member (the file is then lon/lat, "
                         "CRS84)") from None


def read_quietly(path, layer=None):
    """``geopandas.read_file(path, layer=layer)`` without GDAL's and numpy's warnings (a "Non closed
    ring", an "invalid value" of a NaN vertex: the callers repair, drop and say them), the
    geometries that came back None although the file has one (GEOS refused to build it: an
    unclosed ring) rebuilt from their WKB with ``on_invalid="fix"``.

    Returns (the GeoDataFrame, a bool per feature: rebuilt, a bool per feature: there but not
    rebuildable, now None). Errors of the readers propagate (the callers word them)."""
    import geopandas as gpd
    import pyogrio
    import shapely

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        df = gpd.read_file(path, layer=layer, engine="pyogrio", on_invalid="ignore")
    n = len(df)
    rebuilt, unreadable = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    if not isinstance(df, gpd.GeoDataFrame) or df._geometry_column_name not in df.columns:
        return df, rebuilt, unreadable
    missing = np.asarray(shapely.is_missing(np.asarray(df.geometry.to_numpy(), dtype=object)))
    if not missing.any():
        return df, rebuilt, unreadable
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            wkb = pyogrio.raw.read(path, layer=layer, columns=[], read_geometry=True)[2]
    except Exception:  # noqa: BLE001 - read once already: the geometries stay as they are
        return df, rebuilt, unreadable
    if wkb is None or len(wkb) != n:
        return df, rebuilt, unreadable
    redo = np.flatnonzero(missing & np.array([w is not None for w in wkb], dtype=bool))
    if len(redo):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            try:
                again = shapely.from_wkb(np.asarray([wkb[i] for i in redo], dtype=object), on_invalid="fix")
            except Exception:  # noqa: BLE001 - a GEOS without "fix": none rebuilt
                again = np.full(len(redo), None, dtype=object)
        ok = np.array([g is not None and not g.is_empty for g in again], dtype=bool)
        unreadable[redo[~ok]] = True
        if ok.any():
            geom = np.asarray(df.geometry.to_numpy(), dtype=object).copy()
            geom[redo[ok]] = np.asarray(again, dtype=object)[ok]
            df = df.copy()
            df[df.geometry.name] = gpd.GeoSeries(geom, index=df.index, crs=df.crs)
            rebuilt[redo[ok]] = True
    return df, rebuilt, unreadable
