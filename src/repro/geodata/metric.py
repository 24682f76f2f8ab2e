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

from repro.base.checks import is_number
from repro.base.errors import ReproError
from repro.base.files import sha256_file

__all__ = ["FORMAT", "DEFAULT_MOUNT_M", "PEDESTRIAN_M", "MapMeta", "sidecar_path", "load_meta", "bundle_units",
           "to_units", "to_metres", "volume_m3", "default_top_m", "cell_centres", "metric_summary"]

FORMAT = "repro-map/2"
#: Sidecars of earlier versions: they carry no digest of their heights and are refused.
OLD_FORMATS = ("repro-map/1",)
#: The cell sizes a sidecar (and an import) may state, in metres: 1 cm to 10 km.
CELL_M_RANGE = (0.01, 10000.0)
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
    #: every default or repair the import applied, one line each, and their counts
    assumptions: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    #: the SHA-256 of the heights ``.npy`` this sidecar was written with (checked when read back)
    heights_sha256: str | None = None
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
    if not is_number(v) or (positive and v <= 0):
        raise ReproError(f"'{key}' in the map sidecar {where} must be a finite number > 0, got {str(v)[:60]}"
                         + "; rewrite it with repro import")
    return float(v)


def load_meta(npy, shape: tuple[int, int] | None = None, verify: bool = True) -> MapMeta | None:
    """The sidecar beside ``npy``, checked; ``None`` when there is none (a plain map in domain
    units) or the JSON beside it is not a map sidecar (another format).

    A sidecar is the tool's own file, so it is verified when read back: its ``shape`` against the
    heights' ``shape`` (if given) and, with ``verify``, its ``heights_sha256`` against the bytes of
    ``npy`` (another map's sidecar, or heights edited since the import, are refused); the
    transform north-up (``b = d = 0``) with square cells of ``cell_m`` (``a = cell_m``, ``e =
    -cell_m``); ``crs`` naming the CRS that ``crs_wkt`` holds; the numbers finite and plausible
    (``cell_m`` in :data:`CELL_M_RANGE`). Each problem is one line naming the file and what disagrees."""
    p = sidecar_path(npy)
    if not p.is_file():
        return None
    try:
        d = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise ReproError(f"the map sidecar {str(p)!r} is not readable JSON ({type(err).__name__}); rewrite it with "
                         "repro import") from None
    if not isinstance(d, dict) or not str(d.get("format", "")).startswith("repro-map/"):
        return None  # some other JSON with the same stem (a result file): not a sidecar
    where = repr(str(p))
    fix = "; import the map again (repro import), which writes both files"
    if d.get("format") in OLD_FORMATS:
        raise ReproError(f"the map sidecar {where} is of an older version ({d['format']}, without a digest of its "
                         f"heights, so it cannot be checked against {str(Path(npy).name)!r}){fix}")
    if d.get("format") != FORMAT:
        raise ReproError(f"the map sidecar {where} has format {str(d.get('format'))[:40]!r}, this version reads "
                         f"{FORMAT}{fix}")
    sh = d.get("shape")
    if not (isinstance(sh, list) and len(sh) == 2 and all(isinstance(v, int) and not isinstance(v, bool) and v > 0
                                                          for v in sh)):
        raise ReproError(f"'shape' in the map sidecar {where} must be [rows, cols], got {sh!r}"[:200] + fix)
    if shape is not None and tuple(sh) != tuple(shape):
        raise ReproError(f"the map sidecar {where} is for a {sh[0]} x {sh[1]} map but the heights are "
                         f"{shape[0]} x {shape[1]}: another map's sidecar{fix}, or remove the sidecar")
    digest = d.get("heights_sha256")
    if not (isinstance(digest, str) and len(digest) == 64 and all(ch in "0123456789abcdef" for ch in digest)):
        raise ReproError(f"'heights_sha256' in the map sidecar {where} must be the SHA-256 of its heights (64 hex "
                         f"digits), got {str(digest)[:70]!r}{fix}")
    if verify:
        if sha256_file(npy) != digest:
            raise ReproError(f"the heights {str(npy)!r} are not the ones the map sidecar {where} was written for (their "
                             f"SHA-256 differs): another map's sidecar, or heights changed since the import{fix}; "
                             "heights edited on purpose: write them with repro.MapBundle(heights, meta).write(path)")
    cell = _num(d, "cell_m", where)
    lo, hi = CELL_M_RANGE
    if not lo <= cell <= hi:
        raise ReproError(f"'cell_m' in the map sidecar {where} is {cell:g} m, outside {lo:g}..{hi:g} m{fix}")
    top = _num(d, "top_m", where)
    if top > 100000:
        raise ReproError(f"'top_m' in the map sidecar {where} is {top:g} m, above 100 km{fix}")
    tr = d.get("transform")
    if tr is not None and not (isinstance(tr, list) and len(tr) == 6 and all(is_number(v) for v in tr)):
        raise ReproError(f"'transform' in the map sidecar {where} must be 6 numbers [a, b, c, d, e, f], got {tr!r}"[:200]
                         + fix)
    if tr is not None:
        a, b, _, dd, e, _ = (float(v) for v in tr)
        tol = 1e-9 * cell
        if b != 0 or dd != 0:
            raise ReproError(f"'transform' in the map sidecar {where} is rotated or sheared (b = {b:g}, d = {dd:g}); a "
                             f"map's grid is north-up (b = d = 0){fix}")
        if abs(a - cell) > tol or abs(e + cell) > tol:
            raise ReproError(f"'transform' in the map sidecar {where} has cells of {a:g} x {-e:g} m (a = {a:g}, e = "
                             f"{e:g}) but 'cell_m' says {cell:g} m, north-up (a = cell_m, e = -cell_m){fix}")
    wkt = d.get("crs_wkt")
    label = d.get("crs")
    if (wkt is None) != (tr is None):
        raise ReproError(f"the map sidecar {where} has {'a transform but no crs_wkt' if wkt is None else 'a crs_wkt but no transform'}; "
                         f"a georeferenced map has both{fix}")
    if label is not None and not isinstance(label, str):
        raise ReproError(f"'crs' in the map sidecar {where} must be a CRS name such as EPSG:32635, got {label!r}"[:200] + fix)
    if wkt is not None:
        from pyproj import CRS
        from pyproj.exceptions import CRSError

        try:
            c = CRS.from_wkt(wkt) if isinstance(wkt, str) else None
        except CRSError:
            c = None
        if c is None:
            raise ReproError(f"'crs_wkt' in the map sidecar {where} is not a CRS{fix}")
        if not c.is_projected or {ax.unit_name for ax in c.axis_info} != {"metre"}:
            raise ReproError(f"'crs_wkt' in the map sidecar {where} is not a CRS projected in metres{fix}")
        if label is not None:
            try:
                named = CRS.from_user_input(label)
            except CRSError:
                raise ReproError(f"'crs' in the map sidecar {where} ({label[:60]!r}) is not a CRS{fix}") from None
            if not named.equals(c, ignore_axis_order=True):
                code = ":".join(c.to_authority(min_confidence=100) or ())
                raise ReproError(f"'crs' in the map sidecar {where} says {label[:60]} but 'crs_wkt' holds "
                                 f"{c.name[:60]!r}{f' ({code})' if code else ''}; the two must name one CRS{fix}")
    elif label is not None:
        raise ReproError(f"the map sidecar {where} names a CRS ({label[:60]}) but has no crs_wkt or transform{fix}")
    nb = d.get("n_buildings")
    return MapMeta(
        shape=(sh[0], sh[1]), cell_m=cell, top_m=top, crs=label,
        crs_wkt=wkt, transform=None if tr is None else [float(v) for v in tr],
        source=d.get("source") if isinstance(d.get("source"), dict) else {},
        attribution=str(d.get("attribution", "")), licence=str(d.get("licence", "")),
        n_buildings=nb if isinstance(nb, int) and not isinstance(nb, bool) else None,
        heights=d.get("heights") if isinstance(d.get("heights"), dict) else {},
        assumptions=[str(v) for v in d.get("assumptions") or [] if isinstance(v, str)],
        counts=d.get("counts") if isinstance(d.get("counts"), dict) else {},
        heights_sha256=digest,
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
