"""Map bundles: a height map with its place on the Earth, and the one path from metres to domain units.

A :class:`MapBundle` is what every command and API call works on: the heights in domain units
(as the engine takes them, DESIGN.md) and, for a real city, the sidecar's
:class:`~repro.geodata.metric.MapMeta` (CRS, transform, cell size, top). It reads and writes the
files ``repro import`` writes (``city.npy`` and its sidecar ``city.json``) and is made in memory by
:func:`import_map` from every source ``repro import`` takes. A plain ``.npy`` without a sidecar is
a bundle without ``meta``: domain units only.

:meth:`MapBundle.setup` is the one place where the sensors' metres (mount, top, range) become
domain units: the command line, the API and the tiles all call it.
"""

from __future__ import annotations

import hashlib
import io
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from repro.base.checks import as_heights
from repro.base.errors import ReproError, ReproWarning
from repro.base.files import check_outputs, load_heights, save_json, save_npy, sha256_file
from repro.geodata import cities
from repro.geodata.georef import write_heights_tif
from repro.geodata.metric import DEFAULT_MOUNT_M, MapMeta, bundle_units, load_meta, sidecar_path, to_metres, to_units


@dataclass
class Setup:
    """The sensors' setup on a map, in domain units: ``heights`` (clipped to the top on a metric
    map), ``top``, ``sensor_height`` (a number, or ``{"street": s, "roof": r}``), ``max_range``
    (None: unlimited) and ``clipped`` (cells above the top, clipped to it)."""

    heights: np.ndarray
    top: float
    sensor_height: float | dict
    max_range: float | None = None
    clipped: int = 0


class MapBundle:
    """A height map: heights in domain units, and the sidecar's metadata when it is a real city.

    Parameters
    ----------
    heights : (M, N) array
        Obstacle tops in domain units (0 = street; the domain's side is 1, DESIGN.md).
    meta : MapMeta, optional
        The sidecar (``repro import``): CRS, transform, cell size, top. None: a plain map.
    path : str or Path, optional
        The ``.npy`` it was read from (messages name it).

    Use :func:`read_map` for files and :func:`import_map` for real data; :meth:`from_metres` for
    heights in metres on a grid you describe.
    """

    def __init__(self, heights, meta: MapMeta | None = None, path=None, facts: dict | None = None):
        self.heights = as_heights(heights)
        if meta is not None and tuple(meta.shape) != self.heights.shape:
            raise ReproError(f"the map's metadata is for a {meta.shape[0]} x {meta.shape[1]} map but the heights are "
                             f"{self.heights.shape[0]} x {self.heights.shape[1]}")
        self.meta = meta
        self.path = None if path is None else Path(path)
        self.facts = facts or {}
        self._units32 = None  # the float32 heights a write saves (an import's, before it is written)
        self._heights_m = None  # an import's heights in metres, clipped to the top (its --geotiff)
        self._digest = None  # the heights' SHA-256, for a bundle made in memory (see digest)

    # -- making and writing -----------------------------------------------------------------

    @classmethod
    def read(cls, path) -> "MapBundle":
        """The bundle at ``path`` (a heights ``.npy``; its sidecar ``.json`` beside it, if any),
        the sidecar verified against the heights (:func:`repro.geodata.metric.load_meta`)."""
        h = load_heights(path)
        return cls(h, load_meta(path, h.shape), path)

    @classmethod
    def from_metres(cls, heights_m, meta: MapMeta) -> "MapBundle":
        """Heights above the ground in metres on the grid ``meta`` describes (clipped to ``meta.top_m``)."""
        units = bundle_units(heights_m, meta)
        b = cls(units.astype(np.float64), meta)
        b._units32 = units
        b._heights_m = np.minimum(np.asarray(heights_m, dtype=np.float64), meta.top_m)  # what --geotiff writes
        return b

    def write(self, path, geotiff=None) -> list[Path]:
        """Write the bundle: ``path`` (heights in domain units, float32 ``.npy``) and its sidecar
        beside it (``city.npy`` -> ``city.json``), each to a temporary name and renamed, the
        sidecar last; with ``geotiff``, the heights in metres as a GeoTIFF too. Returns the paths."""
        if Path(path).suffix.lower() != ".npy":
            raise ReproError(f"--out {str(path)!r} must end in .npy (the heights; the sidecar goes beside it as .json)")
        out, _, _ = check_outputs([("--out", path), ("the sidecar of --out", sidecar_path(path)),
                                   ("--geotiff", geotiff)], self.input_files(read_back=False))
        units = self._units32 if self._units32 is not None else self.heights.astype(np.float32)
        written = []
        try:
            save_npy(out, units)
            written.append(out)
            if self.meta is not None:
                side = sidecar_path(out)
                self.meta = replace(self.meta, heights_sha256=sha256_file(out))
                save_json(side, self.meta.to_dict())
                written.append(side)
            if geotiff is not None:
                write_heights_tif(geotiff, self._heights_m if self._heights_m is not None else self.heights_m, self.meta)
                written.append(Path(geotiff))
        except BaseException:
            for p in written:  # a bundle is whole or gone
                p.unlink(missing_ok=True)
            raise
        self.path = out
        return written

    def input_files(self, read_back: bool = True) -> list[tuple[str, str]]:
        """The files this bundle was made from, as (label, path): the ``.npy`` it was read from and
        its sidecar (``read_back``), the import's source and DTM. Nothing may be written over them
        (:func:`repro.base.files.check_outputs`)."""
        out = []
        if read_back and self.path is not None:
            out += [("the map (--heights)", str(self.path)), ("the map's sidecar", str(sidecar_path(self.path)))]
        src = self.facts.get("input_paths", {}) if isinstance(self.facts, dict) else {}
        for label, key in (("the import's source", "source"), ("the import's --dtm", "dtm")):
            if src.get(key):
                out.append((label, str(src[key])))
        return out

    # -- what it is ---------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def georeferenced(self) -> bool:
        return self.meta is not None and self.meta.georeferenced

    @property
    def metric(self) -> bool:
        return self.meta is not None

    @property
    def crs(self):
        """The map's CRS as a ``pyproj.CRS`` (None on a plain map)."""
        return self.meta.pyproj_crs() if self.georeferenced else None

    @property
    def transform(self):
        """The affine transform (rasterio's ``Affine``) of the cell corners (None on a plain map)."""
        return self.meta.affine() if self.georeferenced else None

    @property
    def cell_m(self) -> float | None:
        return None if self.meta is None else self.meta.cell_m

    @property
    def top_m(self) -> float | None:
        return None if self.meta is None else self.meta.top_m

    @property
    def heights_m(self) -> np.ndarray:
        """Obstacle tops in metres above the ground (a metric map)."""
        self._need_metric("heights in metres")
        return to_metres(self.heights, self.meta)

    @property
    def digest(self) -> str:
        """The SHA-256 of the heights as their ``.npy`` holds them: the sidecar's (verified when
        read), else that of the bytes :meth:`write` would save (an import or a bundle made in memory)."""
        if self.meta is not None and self.meta.heights_sha256 and self.path is not None:
            return self.meta.heights_sha256
        if self._digest is None:  # once: the heights of a bundle are not changed in place
            buf = io.BytesIO()
            np.save(buf, self._units32 if self._units32 is not None else self.heights.astype(np.float32))
            self._digest = hashlib.sha256(buf.getvalue()).hexdigest()
        return self._digest

    @property
    def label(self) -> str:
        return repr(str(self.path)) if self.path is not None else "the map"

    def __repr__(self) -> str:
        m, n = self.shape
        if self.meta is None:
            return f"MapBundle({m} x {n} cells, domain units)"
        return f"MapBundle({m} x {n} cells at {self.meta.cell_m:g} m in {self.meta.crs or 'its CRS'}, top {self.meta.top_m:g} m)"

    def _need_metric(self, what: str) -> None:
        if self.meta is None:
            raise ReproError(f"{what} needs a map in metres: {self.label} has no sidecar (repro import writes one)")

    def need_georeferenced(self, flag: str) -> None:
        if not self.georeferenced:
            raise ReproError(f"{flag} needs a georeferenced map: {self.label} has no georeferenced sidecar (repro import "
                             "writes one)")

    # -- the one path from metres to domain units ---------------------------------------------

    def setup(self, *, top=None, sensor_height=None, top_m=None, mount_m=None, max_range=None, max_range_m=None,
              anywhere: bool = False, file_params: dict | None = None) -> Setup:
        """The top, the sensors' mount and range in domain units, and the heights they apply to.

        On a metric map from ``top_m`` / ``mount_m`` / ``max_range_m`` (metres; defaults: the
        sidecar's top, a 4 m mount, no range), on a plain map from ``top`` / ``sensor_height``
        (domain units; defaults 1 and 0); ``max_range`` in cells on either; else from
        ``file_params`` (a sensors file's parameters, domain units). A metric top below the
        tallest building clips the buildings to it, which changes no sight line inside the space
        to cover as long as every sensor stands below the top (street sensors with a mount under
        it); rooftop sensors (``anywhere``) are refused then.
        """
        h = self.heights
        meta = self.meta
        fp = file_params or {}
        rng = self._range(max_range, max_range_m, fp)
        if meta is None:
            for flag, v in (("--top-m", top_m), ("--mount-m", mount_m)):
                if v is not None:
                    side = f" {str(sidecar_path(self.path))!r}" if self.path else ""
                    raise ReproError(f"{flag} needs a map in metres: {self.label} has no sidecar{side} (repro import "
                                     f"writes one); on a plain map use {'--top' if flag == '--top-m' else '--sensor-height'} "
                                     "in domain units")
            t = top if top is not None else fp.get("top", 1.0)
            sh = sensor_height if sensor_height is not None else fp.get("sensor_height", 0.0)
            return Setup(h, t, sh, rng)
        for flag, v, alt in (("--top", top, "--top-m"), ("--sensor-height", sensor_height, "--mount-m")):
            if v is not None:
                side = f" (its sidecar {str(sidecar_path(self.path))!r})" if self.path else ""
                raise ReproError(f"{self.label} is a map in metres{side}; give {alt} in metres instead of {flag}")
        t = float(to_units(top_m, meta)) if top_m is not None else fp.get("top", float(to_units(meta.top_m, meta)))
        t = float(np.float32(t))  # the .npy holds float32 heights clipped to float32(top)
        if isinstance(mount_m, dict):
            sh = {kind: float(to_units(v, meta)) for kind, v in mount_m.items()}
        else:
            sh = float(to_units(mount_m, meta)) if mount_m is not None else fp.get(
                "sensor_height", float(to_units(DEFAULT_MOUNT_M, meta)))
        top32 = np.float32(t)
        clipped = int(np.sum(h > top32))
        if clipped:
            if anywhere:
                raise ReproError(f"--top-m {top_m if top_m is not None else meta.top_m:g} is below the tallest building "
                                 f"({float(np.max(h)) * meta.m_per_unit:.1f} m), which would move a sensor on a roof "
                                 "(--anywhere, or repro viewshed); give a --top-m at least that tall")
            hi = (max(sh.values()) if anywhere else sh.get("street", sh.get("roof"))) if isinstance(sh, dict) else sh
            if hi > t:
                raise ReproError(f"the mount ({hi * meta.m_per_unit:g} m) is above the top ({t * meta.m_per_unit:g} m); "
                                 "raise --top-m or lower --mount-m")
            h = np.minimum(h, np.float64(top32))
        return Setup(h, t, sh, rng, clipped)

    def _range(self, cells, metres, fp: dict):
        """The sensors' range in domain units (None: unlimited) from ``max_range`` (cells) or
        ``max_range_m`` (metres, metric maps), else a sensors file's ``parameters.max_range``."""
        if cells is not None and metres is not None:
            raise ReproError("give the range once: --max-range in cells or --max-range-m in metres")
        if metres is not None:
            if self.meta is None:
                raise ReproError(f"--max-range-m needs a map in metres: {self.label} has no sidecar (repro import "
                                 "writes one); on a plain map give --max-range in cells")
            return float(to_units(metres, self.meta))
        if cells is not None:
            if self.meta is not None:
                warnings.warn(f"--max-range {float(cells):g} is in cells: {float(cells) * self.meta.cell_m:g} m on "
                              f"{self.label} ({self.meta.cell_m:g} m cells); on a map in metres give --max-range-m",
                              ReproWarning, stacklevel=3)
            return float(cells) / max(int(self.shape[0]), int(self.shape[1]))  # cells x dx, dx = 1 / max(M, N)
        return fp.get("max_range")

    def range_cells(self, max_range_units: float) -> float:
        """A range in domain units as cells (centre to centre)."""
        return float(max_range_units) * max(int(self.shape[0]), int(self.shape[1]))


def read_map(path) -> MapBundle:
    """Read a map bundle: a heights ``.npy`` (domain units) and, when it is there, its sidecar
    ``.json`` (then the map speaks metres). Like ``geopandas.read_file`` / ``rasterio.open``."""
    return MapBundle.read(path)


def import_map(source, *, bbox=None, cell_m: float | None = None, height_column: str | None = None,
               layer: str | None = None, dtm=None, storey_m: float = 3.0, default_height_m: float = 9.0,
               top_m: float | None = None, crs: str | None = None, band: int | None = None) -> MapBundle:
    """A real city as a map bundle, in memory (write it with :meth:`MapBundle.write`).

    ``source``: an OSM extract (``.osm.pbf``), footprints (GeoJSON, GeoPackage, Shapefile; heights
    from ``height_column`` in metres), a GeoTIFF surface model (with ``dtm``: DSM - DTM), or
    ``bundled:helsinki`` / ``bundled:kotka`` / ``bundled:bubenec``. ``bbox``: (W, S, E, N) in
    degrees. ``cell_m``: the cell size in metres (default 2 for footprints, a raster's own).
    ``top_m``: the top of the space to cover (default: the tallest building, rounded up to a metre).
    ``crs``: the metric CRS to grid in (default: the input's if projected in metres, else UTM).
    ``band``: a surface model's band (1-based; needed when the raster has more than one).
    Every default or repair the import applied is a line of ``bundle.meta.assumptions`` (and a
    count in ``bundle.meta.counts``); ``repro import`` prints them under its summary.
    The options are ``repro import``'s.
    """
    heights_m, facts = cities.import_map(str(source), bbox=bbox, cell_m=cell_m, height_column=height_column,
                                         layer=layer, dtm=None if dtm is None else str(dtm), storey_m=storey_m,
                                         default_height_m=default_height_m, crs=crs, band=band)
    facts["input_paths"] = {"source": str(cities.resolve_source(str(source))),
                            "dtm": None if dtm is None else str(dtm)}  # (not in the sidecar: local paths)
    meta = cities.bundle_meta(heights_m, facts, top_m)
    meta = replace(meta, assumptions=list(facts.get("assumptions", [])), counts=dict(facts.get("counts", {})))
    if not np.any(np.minimum(heights_m, meta.top_m) <= 0):
        raise ReproError("the imported map has no ground cell (every cell under a building or surface); choose a larger "
                         "--bbox")
    b = MapBundle.from_metres(heights_m, meta)
    b.facts = facts
    return b
