"""The metric model: metres in, domain units for the engine, metres and m^3 back out, in this
one module.

The engine works on the unit square: a map of M x N cells has cell side ``dx = 1 / max(M, N)`` and
heights in the same units (DESIGN.md). A *map bundle* is the heights ``.npy`` in those domain
units plus a sidecar JSON beside it (``city.npy`` -> ``city.json``) that says where the map lies
and how big it is:

- ``crs`` (an authority code such as ``EPSG:32635``, else WKT) and ``crs_wkt``;
- ``transform``: the affine map from (column, row) of a cell's corner to (x, y) in the CRS, as
  rasterio's ``Affine`` coefficients ``[a, b, c, d, e, f]`` (x = a col + b row + c, y = d col + e
  row + f; north up: ``b = d = 0``, ``a = cell_m``, ``e = -cell_m``, ``(c, f)`` the north-west corner);
- ``cell_m``: the side of a cell in metres, and ``m_per_unit = cell_m * max(M, N)``: metres per
  domain unit (the domain's side is 1);
- ``top_m``: the top of the space to cover, in metres above the ground;
- ``source``, ``attribution``, ``licence``, ``n_buildings`` and how the heights were found.

Heights are above the ground (an nDSM). Every conversion between metres and domain units is
:func:`to_units` / :func:`to_metres` / :func:`volume_m3` below; nothing else divides by
``m_per_unit``.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from repro.base.errors import ReproError

__all__ = ["FORMAT", "DEFAULT_MOUNT_M", "PEDESTRIAN_M", "MapMeta", "sidecar_path", "load_meta", "bundle_units",
           "to_units", "to_metres", "volume_m3", "default_top_m", "cell_centres", "metric_summary"]

FORMAT = "repro-map/1"
#: The default mount of a sensor above its ground on a metric map: a street pole (a camera, a
#: small cell). The paper's model (and every plain map) mounts sensors at 0.
DEFAULT_MOUNT_M = 4.0
#: The height above the surface at which the coverage raster counts sensors: a pedestrian's face.
PEDESTRIAN_M = 1.5


@dataclass
class MapMeta:
    """The sidecar of a map bundle (see the module's docstring); ``shape`` is (M, N) = (rows, cols)."""

    shape: tuple[int, int]
    cell_m: float
    top_m: float
    crs: str | None = None
    crs_wkt: str | None = None
    transform: list[float] | None = None
    source: dict = field(default_factory=dict)
    attribution: str = ""
    licence: str = ""
    n_buildings: int | None = None
    heights: dict = field(default_factory=dict)
    format: str = FORMAT

    @property
    def m_per_unit(self) -> float:
        """Metres per domain unit: ``cell_m * max(M, N)``."""
        return float(self.cell_m) * max(int(self.shape[0]), int(self.shape[1]))

    @property
    def georeferenced(self) -> bool:
        return self.crs_wkt is not None and self.transform is not None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["shape"] = [int(v) for v in self.shape]
        d["m_per_unit"] = self.m_per_unit
        return d

    def affine(self):
        """The transform as a rasterio ``Affine``."""
        from affine import Affine

        return Affine(*self.transform)

    def pyproj_crs(self):
        from pyproj import CRS

        return CRS.from_wkt(self.crs_wkt)


def sidecar_path(npy) -> Path:
    """The sidecar of a heights file: ``city.npy`` -> ``city.json``."""
    return Path(npy).with_suffix(".json")


def _num(d: dict, key: str, where: str, positive: bool = True) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        raise ReproError(f"'{key}' in the map sidecar {where} must be a finite number > 0, got {v!r}"[:200]
                         + "; rewrite it with repro import")
    return float(v)


def load_meta(npy, shape: tuple[int, int] | None = None) -> MapMeta | None:
    """The sidecar beside ``npy``, checked (and against the heights' ``shape`` if given); ``None``
    when there is none (a plain map in domain units) or the JSON beside it is not a map sidecar."""
    p = sidecar_path(npy)
    if not p.is_file():
        return None
    try:
        d = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ReproError(f"the map sidecar {str(p)!r} is not readable JSON ({err}); rewrite it with repro import") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        return None  # some other JSON with the same stem (a result file): not a sidecar
    where = repr(str(p))
    sh = d.get("shape")
    if not (isinstance(sh, list) and len(sh) == 2 and all(isinstance(v, int) and v > 0 for v in sh)):
        raise ReproError(f"'shape' in the map sidecar {where} must be [rows, cols], got {sh!r}"[:200])
    if shape is not None and tuple(sh) != tuple(shape):
        raise ReproError(f"the map sidecar {where} is for a {sh[0]} x {sh[1]} map but the heights are "
                         f"{shape[0]} x {shape[1]}; import the map again (repro import) or remove the sidecar")
    tr = d.get("transform")
    if tr is not None and not (isinstance(tr, list) and len(tr) == 6 and all(
            isinstance(v, (int, float)) and math.isfinite(v) for v in tr)):
        raise ReproError(f"'transform' in the map sidecar {where} must be 6 numbers [a, b, c, d, e, f], got {tr!r}"[:200])
    wkt = d.get("crs_wkt")
    if wkt is not None:
        from pyproj import CRS
        from pyproj.exceptions import CRSError

        try:
            c = CRS.from_wkt(wkt)
        except CRSError:
            raise ReproError(f"'crs_wkt' in the map sidecar {where} is not a CRS; rewrite it with repro import") from None
        if not c.is_projected or {a.unit_name for a in c.axis_info} != {"metre"}:
            raise ReproError(f"'crs_wkt' in the map sidecar {where} is not a CRS projected in metres; rewrite it with "
                             "repro import")
    return MapMeta(
        shape=(sh[0], sh[1]), cell_m=_num(d, "cell_m", where), top_m=_num(d, "top_m", where), crs=d.get("crs"),
        crs_wkt=wkt, transform=None if tr is None else [float(v) for v in tr], source=d.get("source") or {},
        attribution=str(d.get("attribution", "")), licence=str(d.get("licence", "")),
        n_buildings=d.get("n_buildings"), heights=d.get("heights") or {},
    )


# ---------------------------------------------------------------------------------------------
# The conversions: the only place where metres become domain units and back
# ---------------------------------------------------------------------------------------------


def to_units(metres, meta: MapMeta):
    """Metres (a height, a mount, a range, a top) to domain units: ``metres / m_per_unit``."""
    return np.asarray(metres, dtype=np.float64) / meta.m_per_unit if np.ndim(metres) else float(metres) / meta.m_per_unit


def to_metres(units, meta: MapMeta):
    """Domain units to metres: ``units * m_per_unit``."""
    return np.asarray(units, dtype=np.float64) * meta.m_per_unit if np.ndim(units) else float(units) * meta.m_per_unit


def volume_m3(volume, meta: MapMeta) -> float:
    """A volume in domain units^3 (``dx^2 * sum(...)``) to m^3: ``volume * m_per_unit^3``."""
    return float(volume) * meta.m_per_unit ** 3


def default_top_m(heights_m: np.ndarray) -> float:
    """The default top of the space to cover: the tallest obstacle, rounded up to a whole metre
    (at least 1 m). This is the paper's convention (its domain top is the tallest possible
    building): the space to cover is the street canyons up to the roofs; above every roof a
    sensor in view sees everything, and counting that volume would inflate every fraction with
    space nobody needs watched."""
    hmax = float(np.max(heights_m)) if heights_m.size else 0.0
    return float(max(1.0, math.ceil(round(hmax, 3))))  # to the millimetre first: float32 noise is no metre


def bundle_units(heights_m: np.ndarray, meta: MapMeta) -> np.ndarray:
    """The heights a bundle's ``.npy`` holds: metres above the ground to domain units, float32.
    Obstacles above ``meta.top_m`` are clipped to it, which changes no sight line inside the space
    to cover (a segment between two points below the top stays below it)."""
    h = np.minimum(np.asarray(heights_m, dtype=np.float64), meta.top_m)
    units = to_units(h, meta).astype(np.float32)
    top_units = np.float32(to_units(meta.top_m, meta))
    return np.minimum(units, top_units)  # float rounding must not lift a roof above the top


def cell_centres(meta: MapMeta, rows, cols) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) in the map's CRS of the centres of cells (rows, cols)."""
    a, b, c, d, e, f = meta.transform
    cc = np.asarray(cols, dtype=np.float64) + 0.5
    rr = np.asarray(rows, dtype=np.float64) + 0.5
    return a * cc + b * rr + c, d * cc + e * rr + f


def metric_summary(meta: MapMeta, free_volume: float, fractions, mount_units, top_units: float) -> dict:
    """The metric block of a result: the free volume and the volume seen by at least i sensors in
    m^3, beside the fractions, and the scale they come from."""
    fv = volume_m3(free_volume, meta)
    return {
        "cell_m": meta.cell_m,
        "m_per_unit": meta.m_per_unit,
        "top_m": round(to_metres(top_units, meta), 4),
        "mount_m": ({kind: round(to_metres(v, meta), 4) for kind, v in mount_units.items()}
                    if isinstance(mount_units, dict) else round(to_metres(mount_units, meta), 4)),
        "free_volume_m3": fv,
        "covered_m3": [fv * float(v) for v in fractions],
        "crs": meta.crs,
    }
