"""The Python API for real cities: placement, coverage and viewsheds on a map bundle, in metres.

Every function takes a :class:`~repro.city.bundle.MapBundle` (or a path to one) and keyword options
named as ``repro``'s flags are (``--max-range-m`` is ``max_range_m``). Constraints come as
GeoDataFrames, GeoSeries, shapely geometries, arrays or paths; results convert to a GeoDataFrame
of sensors, write every export format, and give the coverage raster as an array with its transform
and CRS. The command line is a thin layer over these functions.

>>> import repro
>>> city = repro.import_map("bundled:helsinki", bbox=(24.940, 60.165, 24.945, 60.168))
>>> plan = repro.place(city, k=3, target=0.9, mount_m=4)
>>> sensors = plan.to_geodataframe()            # one Point per sensor, in the map's CRS
>>> plan.to_file("sensors.gpkg")                # or .geojson, .csv, .json (the result)
>>> raster = repro.coverage(city, plan).raster()  # bands, transform, crs; raster.to_geotiff(...)
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from repro.base.checks import is_number
from repro.base.errors import ReproError, ReproWarning
from repro.base.files import check_outputs, input_file, load_sensors, save_json
from repro.base.progress import Progress
from repro.city.bundle import MapBundle, Setup
from repro.engine import objective as cv
from repro.engine.viewsheds import (as_sensor, azimuth_list, candidate_cells, check_azimuth, check_fov, kind_mounts,
                                   total_viewshed)
from repro.engine.viewsheds import viewshed as sweep_viewshed
from repro.geodata import georef
from repro.geodata.constraints import (burn_geometries, cells_of_points, cells_on_map, check_mask_array,
                                      frame_in_map_crs, read_fixed, read_mask, read_vector_frame)
from repro.geodata.metric import metric_summary, sidecar_path, to_units, volume_m3
from repro.placement.problem import METHODS, Placement, Problem
from repro.placement.problem import place as run_method

MAX_K = 100  #: the largest order of coverage accepted (Psi is k x M x N; the paper uses k = 3)
EXPORTS = ("geojson", "gpkg", "csv")  #: the GIS formats of a sensor table
_EXT = {".geojson": "geojson", ".gpkg": "gpkg", ".csv": "csv"}


def warn(message: str) -> None:
    """A warning the command line prints as one ``repro: warning: ...`` line."""
    warnings.warn(message, ReproWarning, stacklevel=3)


def as_bundle(city) -> MapBundle:
    """A MapBundle from a bundle, a path to one, or a 2D array of heights in domain units."""
    if isinstance(city, MapBundle):
        return city
    if isinstance(city, (str, Path)):
        return MapBundle.read(city)
    if isinstance(city, np.ndarray):
        return MapBundle(city)
    raise ReproError(f"a map is a MapBundle (repro.read_map / repro.import_map), a path to a .npy or an array, got "
                     f"{type(city).__name__}")


def mount_for(mount, heights, cells) -> np.ndarray | float:
    """The mount of each sensor at ``cells`` ((n, 2)): a number as it is, a per-kind mount
    ({"street": s, "roof": r}) as an (n,) array by the kind of each cell (heights > 0: roof), an
    (n,) array as it is."""
    if isinstance(mount, dict):
        return kind_mounts(mount, heights, cells)
    return mount


def _m3(v: float) -> str:
    return f"{v / 1e6:.3g} M m^3" if v >= 1e6 else f"{v:,.0f} m^3"


def volumes_text(bundle: MapBundle, free_volume: float, fraction: float) -> str:
    """``, 1.23 M m^3 of 1.40 M m^3`` on a metric map, else empty."""
    if bundle.meta is None:
        return ""
    fv = volume_m3(free_volume, bundle.meta)
    return f", {_m3(fv * fraction)} of {_m3(fv)}"


def metric_block(bundle: MapBundle, setup: Setup, free_volume: float, fractions, ceiling) -> dict | None:
    """The metric block of a result (free and covered volume in m^3, the scale, the setup in metres)."""
    if bundle.meta is None:
        return None
    out = metric_summary(bundle.meta, free_volume, fractions, setup.sensor_height, setup.top)
    out["clipped_to_top_cells"] = int(setup.clipped)
    out["max_range_m"] = (None if setup.max_range is None  # stated either way: None is no range
                          else round(float(setup.max_range * bundle.meta.m_per_unit), 4))
    out["ceiling_m3"] = [out["free_volume_m3"] * float(v) for v in ceiling]
    return out


def setup_text(bundle: MapBundle, setup: Setup) -> str:
    """The setup in words for a summary line: range, mount and top, in metres on a metric map."""
    def one(v, unit, scale):
        return f"{v * scale:.4g}{unit}"

    if bundle.meta is None:
        scale, unit = 1.0, " units"
    else:
        scale, unit = bundle.meta.m_per_unit, " m"
    sh = setup.sensor_height
    mount = (",".join(f"{k}={one(v, '', scale)}" for k, v in sh.items()) + unit) if isinstance(sh, dict) \
        else one(float(sh), unit, scale)
    if setup.max_range is None:
        rng = "no range"
    elif bundle.meta is None:
        rng = f"range {bundle.range_cells(setup.max_range):.4g} cells"
    else:
        rng = f"range {one(setup.max_range, unit, scale)}"
    return f"{rng}, mount {mount}, top {one(setup.top, unit, scale)}"


# ---------------------------------------------------------------------------------------------
# Constraints as the user holds them: paths, arrays, GeoDataFrames, shapely geometries
# ---------------------------------------------------------------------------------------------


def _is_geo(value) -> bool:
    mod = type(value).__module__.split(".")[0]
    return mod in ("geopandas", "shapely")


def _geoseries(value, bundle: MapBundle, what: str):
    """Geometries as a GeoSeries in the map's CRS: a GeoDataFrame or GeoSeries (reprojected from
    its CRS; one without a CRS is refused, as a file without one is), or shapely geometries (a
    geometry or a list of them: shapely knows no CRS, so they are taken in the map's)."""
    return _frame(value, bundle, what).geometry


def _frame(value, bundle: MapBundle, what: str):
    """:func:`_geoseries` as a GeoDataFrame, each part keeping its feature's attributes."""
    import geopandas as gpd
    from shapely.geometry.base import BaseGeometry

    bundle.need_georeferenced(f"{what} as geometries")
    if isinstance(value, gpd.GeoDataFrame):
        df = value
    elif isinstance(value, gpd.GeoSeries):
        df = gpd.GeoDataFrame(geometry=value)
    else:
        items = [value] if isinstance(value, BaseGeometry) else list(value)
        if not all(isinstance(v, BaseGeometry) for v in items):
            raise ReproError(f"{what} as geometries must be shapely geometries, a GeoSeries or a GeoDataFrame")
        df = gpd.GeoDataFrame(geometry=gpd.GeoSeries(items, crs=bundle.crs))
    return frame_in_map_crs(df, bundle.meta, what, "(geometries)")


def mask_input(value, bundle: MapBundle, what: str = "--candidates") -> np.ndarray | None:
    """A mask of cells from a path (``.npy``, GeoTIFF, vector file), an (M, N) bool or 0/1 array,
    or geometries (GeoDataFrame, GeoSeries, shapely): polygons select the cells whose centres they
    contain, lines and points every cell they touch. None stays None."""
    if value is None:
        return None
    if isinstance(value, (str, Path)):
        return read_mask(value, bundle.shape, bundle.meta, what)
    if isinstance(value, np.ndarray):
        m = check_mask_array(value, bundle.shape, what)
    elif _is_geo(value) or isinstance(value, (list, tuple)):
        g = _geoseries(value, bundle, what)
        if len(g) == 0:
            raise ReproError(f"{what} holds no geometry; give at least one polygon, line or point")
        m = burn_geometries(g, bundle.shape, bundle.meta, what)
    else:
        raise ReproError(f"{what} is a path, an (M, N) bool array or geometries, got {type(value).__name__}")
    if not m.any():
        raise ReproError(f"{what} selects no cell of the map; give a mask with at least one cell")
    return np.ascontiguousarray(m, dtype=bool)


def _cells_input(value, bundle: MapBundle, what: str) -> np.ndarray:
    """Sensors as cells, from an (n, 2) array of [row, col], a placement, or Point geometries."""
    if isinstance(value, PlacementResult):
        return np.asarray(value.result.fixed_sensors + value.result.sensors, dtype=np.int64).reshape(-1, 2)
    if _is_geo(value):
        g = _geoseries(value, bundle, what)
        kinds = np.asarray(g.geom_type)
        if len(g) and not (kinds == "Point").all():
            raise ReproError(f"{what} holds {', '.join(sorted(set(kinds[kinds != 'Point'].tolist())))} geometries; "
                             "sensors are Points (one a sensor)")
        return cells_of_points(np.asarray(g.x, dtype=np.float64), np.asarray(g.y, dtype=np.float64), bundle.meta)
    a = np.asarray(value)
    if a.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if a.ndim != 2 or a.shape[1] != 2 or a.dtype.kind not in "iuf" or not np.all(np.isfinite(a)) \
            or not np.all(a == np.round(a)):
        raise ReproError(f"{what} must be an (n, 2) array of whole [row, col] cells, Point geometries or a placement")
    return a.astype(np.int64)


def fixed_input(value, bundle: MapBundle, what: str = "--fixed") -> tuple[np.ndarray, int]:
    """Existing sensors as cells, and how many repeated cells were dropped: a path (a ``repro
    place`` result, ``.npy``, CSV, GeoJSON / GeoPackage / Shapefile points), an (n, 2) array,
    Point geometries, or a :class:`PlacementResult`."""
    if isinstance(value, (str, Path)):
        return read_fixed(value, bundle.shape, bundle.meta, what)
    cells = _cells_input(value, bundle, what)
    kept, keep = cells_on_map(cells, bundle.shape, what, "(given)")
    return kept, int(len(cells) - len(keep))


# ---------------------------------------------------------------------------------------------
# Placement
# ---------------------------------------------------------------------------------------------


@dataclass(repr=False)
class PlacementResult:
    """A placement on a map bundle: the method's :class:`~repro.placement.problem.Placement`
    (``result``: sensors in placement order, coverage after each, gains, stop reason), the
    :class:`~repro.city.bundle.Setup` it ran with and the problem (ceiling, free volume)."""

    bundle: MapBundle
    setup: Setup
    problem: Problem
    result: Placement
    options: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        fixed = f" beside {len(self.result.fixed_sensors)} fixed" if self.result.fixed_sensors else ""
        return (f"PlacementResult({self.n_sensors} sensors{fixed} ({self.options.get('method_name', self.result.method)}), "
                f"order-{self.problem.k} coverage {100 * self.coverage[-1]:.1f}%, stopped: {self.stop_reason})")

    @property
    def sensors(self) -> np.ndarray:
        """(n, 2) int64 [row, col] of the new sensors, in placement order."""
        return np.asarray(self.result.sensors, dtype=np.int64).reshape(-1, 2)

    @property
    def fixed_sensors(self) -> np.ndarray:
        return np.asarray(self.result.fixed_sensors, dtype=np.int64).reshape(-1, 2)

    @property
    def coverage(self) -> np.ndarray:
        """Order-1..k coverage of the free volume (or of the region) after the last sensor."""
        return self.result.final()

    @property
    def n_sensors(self) -> int:
        return self.result.n_sensors

    @property
    def stop_reason(self) -> str:
        return self.result.stop_reason

    def to_dict(self) -> dict:
        """The result as ``repro place --out`` writes it (JSON-ready)."""
        out = self.result.to_dict()
        if "tiles" in self.options:  # a merge of tiles: the whole map's candidates (repro coverage's ceiling)
            out["parameters"]["candidates"] = self.options["where"]
            out["parameters"]["n_candidates_round2"] = out["parameters"].pop("n_candidates")
        if self.options.get("target_of") == "ceiling":
            out["parameters"]["target_of_ceiling"] = self.options["target_asked"]
        b = self.bundle
        out["map"] = {"path": str(b.path) if b.path is not None else None, "shape": list(b.shape)}
        if b.meta is not None and b.path is not None:
            out["map"]["sidecar"] = str(sidecar_path(b.path))
        metric = metric_block(b, self.setup, self.problem.free_volume, self.result.final(), self.result.ceiling)
        if metric is not None:
            out["metric"] = metric
        if "tiles" in self.options:
            out["tiles"] = self.options["tiles"]
        return out

    def table(self):
        """The sensors as a ``pandas.DataFrame``, fixed ones first (``fixed`` True), as the GIS
        exports hold them: order, row, col, x, y, lon, lat, ground_m, mount_m, z_m, gain, gain_m3,
        cov1..covk, fixed (see :func:`repro.geodata.georef.sensor_table`)."""
        self.bundle.need_georeferenced("a sensor table")
        p, r, h = self.problem, self.result, self.setup.heights
        fcov, fgain = p.fixed_steps()
        cells = np.asarray(r.fixed_sensors + r.sensors, dtype=np.int64).reshape(-1, 2)
        t = georef.sensor_table(self.bundle.meta, cells, mount_for(self.setup.sensor_height, h, cells),
                                np.asarray(fgain + r.gains, dtype=np.float64),
                                np.asarray(fcov + r.coverage, dtype=np.float64).reshape(-1, p.k),
                                fixed=np.arange(len(cells)) < len(fcov), heights_units=h,
                                range_m=self.range_m)
        if p.directional:  # only for directional sensors: the tables of all-round ones are as they were
            az = (r.fixed_azimuths_deg or []) + (r.azimuths_deg or [])
            t["azimuth_deg"] = np.asarray([np.nan if a is None else a for a in az], dtype=np.float64)
            t["fov_deg"] = float(p.fov_deg)
        return t

    def wedges(self):
        """The fields of view as a ``geopandas.GeoDataFrame`` of polygons in the map's CRS, one per
        sensor (fixed ones first), clipped to the range (to the map's extent without one): a
        wedge from the sensor's cell centre, ``fov_deg`` wide about ``azimuth_deg``; a sensor that
        sees all around gets a disc. The columns are the sensor table's order, row, col,
        azimuth_deg, fov_deg, fixed. The GeoPackage export holds them as its layer ``fov``."""
        if not self.problem.directional:
            raise ReproError("wedges are for directional sensors (a field of view below 360 degrees: --fov-deg)")
        return georef.fov_wedges(self.table(), self.bundle.meta, self.range_m)

    @property
    def range_m(self) -> float | None:
        if self.setup.max_range is None or self.bundle.meta is None:
            return None
        return float(self.setup.max_range * self.bundle.meta.m_per_unit)

    def to_geodataframe(self):
        """The sensors as a ``geopandas.GeoDataFrame`` of Points at their cells' centres, in the
        map's CRS, with the columns of :meth:`table`."""
        import geopandas as gpd

        t = self.table()
        return gpd.GeoDataFrame(t, geometry=gpd.points_from_xy(t["x"], t["y"]), crs=self.bundle.crs)

    def to_file(self, path, driver: str | None = None) -> Path:
        """Write the result by the file's extension (or ``driver``: ``json``, ``geojson``,
        ``gpkg``, ``csv``): ``.json`` the whole result as ``repro place --out`` writes it, the
        others the sensor table for GIS (:func:`repro.geodata.georef.write_sensors`)."""
        check_outputs([("the output", path)], self.bundle.input_files())
        fmt = (driver or "").lower() or ("json" if Path(path).suffix.lower() == ".json" else None)
        if fmt == "json":
            save_json(path, self.to_dict())
            return Path(path)
        fmt = fmt or _EXT.get(Path(path).suffix.lower())
        if fmt not in EXPORTS:
            raise ReproError(f"cannot tell the format of {str(path)!r}; give a .json, .geojson, .gpkg or .csv path, or "
                             "driver='geojson' | 'gpkg' | 'csv' | 'json'")
        table = self.table()
        layers = {"fov": georef.fov_wedges(table, self.bundle.meta, self.range_m)} \
            if fmt == "gpkg" and self.problem.directional else None
        return georef.write_sensors(path, table, self.bundle.meta, fmt, layers=layers)

    def coverage_of(self, **kwargs) -> "CoverageResult":
        """The coverage of this placement's sensors (fixed ones included) with the same setup."""
        return coverage(self.bundle, self, **kwargs)

    def summary(self, outputs=()) -> str:
        """The one line ``repro place`` prints."""
        p, r, b = self.problem, self.result, self.bundle
        final = r.final()
        ceil = r.ceiling[-1]
        of_ceiling = 100 * final[-1] / ceil if ceil > 0 else 0.0
        beside = f" beside {len(r.fixed_sensors)} fixed" if r.fixed_sensors else ""
        where = {"mask": "allowed", "anywhere": "anywhere"}.get(p.where, p.where)
        space = "of the region's free volume" if p.region is not None else "of the free volume"
        wrote = f"; wrote {', '.join(str(o) for o in outputs)}" if outputs else ""
        if p.directional:
            beside += (f" looking {len(p.azimuth_set)} way{'s' if len(p.azimuth_set) > 1 else ''} with a "
                       f"{p.fov_deg:g} deg field of view")
        return (f"placed {r.n_sensors} sensors{beside} ({self.options.get('method_name', r.method)}): order-{p.k} "
                f"coverage {100 * final[-1]:.1f}% {space}{volumes_text(b, p.free_volume, final[-1])} ({of_ceiling:.1f}% "
                f"of the {100 * ceil:.1f}% that {where} sensors can reach; {setup_text(b, self.setup)}); stopped: "
                f"{r.stop_reason}{wrote}")


def _check_progress(progress) -> Progress:
    if progress is None:
        return Progress(quiet=True)
    if not isinstance(progress, Progress):
        raise ReproError(f"progress is a repro.Progress (phases and a bar toward the target), got "
                         f"{type(progress).__name__}")
    return progress


def candidates_where(anywhere: bool, mask) -> str:
    """What the candidates are: 'anywhere', 'mask' (a --candidates mask) or 'street'."""
    return "anywhere" if anywhere else ("mask" if mask is not None else "street")


def masks_for(bundle: MapBundle, setup: Setup, candidates, region):
    """``candidates`` and ``region`` (:func:`mask_input`) on the map; a candidate mask that lets a
    sensor stand on a roof clipped to the top is refused (as ``anywhere`` is, by the setup)."""
    mask = mask_input(candidates, bundle, "--candidates")
    reg = mask_input(region, bundle, "--region")
    if mask is not None and setup.clipped and np.any(mask & (setup.heights > 0)):
        raise ReproError("--top-m is below the tallest building, which would move a sensor on a roof that "
                         "--candidates allows; give a --top-m at least as tall as the buildings")
    return mask, reg


def place(city, *, k: int = 3, target: float | None = None, target_of: str = "free", method="lazy",
          eps: float = 0.01, weights=None, max_sensors: int = 200, seed: int = 0, anywhere: bool = False,
          candidates=None, region=None, fixed=None, budget: int | None = None, sensor_height=None, top=None,
          mount_m=None, top_m=None, max_range=None, max_range_m=None, sample_eps: float = 0.01, memory: str = "auto",
          max_memory_gib: float = 4.0, model=None, gain: str = "auto", device: str = "auto",
          progress: Progress | None = None, fov_deg: float = 360.0, azimuths=None) -> PlacementResult:
    """Place sensors on a map for order-k coverage; ``repro place`` with its flags as keywords.

    Parameters
    ----------
    city : MapBundle, path or array
        The map (:func:`repro.read_map`, :func:`repro.import_map`).
    k, target, target_of, method, eps, weights, max_sensors, seed
        As ``repro place``: order k; the order-k coverage to reach (default 0.9, with a budget 1)
        as a fraction of the free volume (``target_of="free"``) or of the ceiling (``"ceiling"``);
        ``method`` one of ``greedy``, ``lazy`` (default), ``stochastic``, ``parallel``, ``random``
        or ``surrogate`` (with ``model``, a trained ``model.pt``).
    mount_m, top_m, max_range_m
        Metres (a metric map): the mount above the ground (a number or ``{"street": 4, "roof":
        1.5}``; default 4), the top of the space to cover (default the sidecar's), the range
        (default none). On a plain map ``sensor_height``, ``top`` in domain units; ``max_range`` in
        cells on either.
    candidates, region : path, (M, N) bool array, GeoDataFrame, GeoSeries or shapely geometry
        Where sensors may stand (default the street cells; ``anywhere`` every cell) and the only
        free space that counts.
    fixed : path, (n, 2) array of [row, col], Points, or a PlacementResult
        Existing sensors, kept; every method grows the set from them.
    budget : int
        Sensors in all, fixed included: the best coverage at that count (instead of the fewest
        for ``target``).
    fov_deg, azimuths
        Directional sensors (cameras, sector antennas): a horizontal field of view in degrees
        (default 360: all around) and the azimuths each place is offered (a whole number N: N
        evenly spaced clockwise from north, the first at 0; or a list of degrees; default
        ceil(360 / fov_deg)). A candidate is a place and an azimuth; every method chooses both.
        Fixed sensors take their azimuths from an ``azimuth_deg`` column (or a result's
        ``azimuths_deg``); one without sees all around.
    progress : Progress, optional
        Where phases and the bar go (:class:`repro.base.progress.Progress`); None: silent.

    Returns
    -------
    PlacementResult
    """
    b = as_bundle(city)
    if method == "surrogate" and model is None:
        raise ReproError("--method surrogate needs --model PATH (a model.pt from repro surrogate train)")
    if model is not None and method != "surrogate":
        raise ReproError("--model is only used with --method surrogate")
    if method not in METHODS and method != "surrogate":
        raise ReproError(f"unknown method {method!r}; choose one of {', '.join(list(METHODS) + ['surrogate'])}")
    if target_of not in ("free", "ceiling"):
        raise ReproError(f"target_of is 'free' or 'ceiling', got {target_of!r}")
    if memory not in ("auto", "table", "streamed"):
        raise ReproError(f"memory is 'auto', 'table' or 'streamed', got {memory!r}")
    if candidates is not None and anywhere:
        raise ReproError("give --candidates MASK or --anywhere (every cell), not both")
    if method == "surrogate" and (region is not None or isinstance(mount_m if mount_m is not None else sensor_height,
                                                                    dict)):
        raise ReproError("--method surrogate takes neither --region nor a mount per kind of place (the networks were "
                         "trained without them); use --method lazy")
    fov = check_fov(fov_deg)
    if method == "surrogate" and fov < 360:
        raise ReproError("--method surrogate predicts the gains of sensors that see all around; with --fov-deg below "
                         "360 use --method lazy (or greedy, stochastic, parallel, random)")
    if azimuths is not None and fov >= 360 and not (np.ndim(azimuths) == 0 and azimuths == 1):
        raise ReproError("--azimuths needs --fov-deg below 360: a sensor that sees all around is the same whichever "
                         "way it looks")
    setup = b.setup(top=top, sensor_height=sensor_height, top_m=top_m, mount_m=mount_m, max_range=max_range,
                    max_range_m=max_range_m, anywhere=anywhere)
    h = setup.heights
    mask, reg = masks_for(b, setup, candidates, region)
    fixed_cells = fixed_az = None
    if fixed is not None:
        if fov < 360:  # a sensor is a place and an azimuth: one place may hold several
            fsi = sensors_input(fixed, b, "--fixed")
            fixed_cells, keep = cells_on_map(fsi.cells, b.shape, "--fixed", fsi.label, keys=fsi.azimuths)
            dup = fsi.repeats + len(fsi.cells) - len(keep)
            fixed_az = None if fsi.azimuths is None else fsi.azimuths[keep]
            if fsi.fov_deg is not None and fsi.fov_deg != fov:
                warn(f"the fixed sensors were exported with a field of view of {fsi.fov_deg:g} degrees; they are "
                     f"counted with --fov-deg {fov:g}")
        else:
            fixed_cells, dup = fixed_input(fixed, b, "--fixed")
        label = f" {str(fixed)!r}" if isinstance(fixed, (str, Path)) else ""
        if dup:
            warn(f"{dup} repeated fixed sensor cell(s){' in' + label if label else ''} counted once")
        allowed = mask if mask is not None else (np.ones(h.shape, dtype=bool) if anywhere else h == 0)
        off = [j for j, (r, c) in enumerate(fixed_cells) if not allowed[r, c]]
        if off:
            r, c = fixed_cells[off[0]]
            more = f" (and {len(off) - 1} more)" if len(off) > 1 else ""
            why = "outside --candidates" if mask is not None else "on a building (height > 0), not a street cell"
            fix = "add it to --candidates" if mask is not None else "pass --anywhere to allow rooftop sensors"
            raise ReproError(f"--fixed{label}: sensor {off[0] + 1} at row {r}, col {c} stands {why}{more}; {fix}")
        if budget is not None and budget < len(fixed_cells):
            raise ReproError(f"--budget {budget} is below the {len(fixed_cells)} fixed sensors{label} it "
                             f"includes; give a --budget of at least {len(fixed_cells)}")
    cv.check_top(h, setup.top)
    weights_used = cv.check_weights(weights if weights is not None else cv.default_weights(k), k)
    net = None
    if model is not None:
        from repro.learned.infer import check_device, load_model  # torch: about 1.5 s to import, only for networks

        input_file(model, "model file")
        check_device(device)
        net = load_model(model, device)
        if net.k != k:
            raise ReproError(f"the network {str(model)!r} was trained for order {net.k}; run with --k {net.k}")
        same = len(weights_used) == len(net.label_weights) and np.allclose(weights_used, net.label_weights)
        if gain == "G" and not same:
            raise ReproError(f"the network's G channel is for weights {list(net.label_weights)}; use --gain V for "
                             f"weights {list(weights_used)}")
    prog = _check_progress(progress)
    problem = Problem.build(  # phases build (the table) and ceiling
        h, k, weights, setup.top, setup.sensor_height, candidates_where(anywhere, mask), candidates=mask,
        # the surrogate sweeps only the sensors it places: no table unless asked for
        table=(False if net is not None else None) if memory == "auto" else memory == "table",
        max_table_gib=max_memory_gib, max_range=setup.max_range, region=reg, fixed=fixed_cells,
        progress=prog, fov_deg=fov, azimuths=azimuths if fov < 360 else None, fixed_azimuths=fixed_az,
    )
    goal = target if target is not None else (1.0 if budget is not None else 0.9)
    if target_of == "ceiling":  # a fraction of what the candidates can see at best
        goal = float(goal * problem.ceiling[-1])
        if not goal > 0:
            raise ReproError("the candidates see nothing of the free volume (their ceiling is 0); --target-of ceiling "
                             "has no target to reach")
    kwargs = {"target": goal, "max_sensors": max_sensors, "seed": seed, "budget": budget}
    if method != "random":
        kwargs["eps"] = eps
    if method == "stochastic":
        kwargs["sample_eps"] = sample_eps
    if net is not None:
        kwargs.update(model=net, gain=gain)
    bar = {"total": budget - len(problem.fixed)} if budget is not None else {"target": goal}
    with prog.phase("placement", order=k, unit="sensors", **bar):
        if net is not None:  # the network greedy is called directly (repro.placement knows no network)
            from repro.learned.net_greedy import surrogate_greedy

            result = run_method(problem, surrogate_greedy, progress=prog, **kwargs)
        else:
            result = run_method(problem, method, progress=prog, **kwargs)
    options = {"target_of": target_of, "target_asked": target if target is not None else (
        1.0 if budget is not None else 0.9), "method_name": method}
    return PlacementResult(b, setup, problem, result, options)


# ---------------------------------------------------------------------------------------------
# Sensors read back: results, GIS exports, tables
# ---------------------------------------------------------------------------------------------

#: Columns a sensor export computes; every other column of a sensors file is an attribute, carried
_COMPUTED = {"order", "row", "col", "x", "y", "lon", "lat", "ground_m", "mount_m", "z_m", "gain", "gain_m3",
             "fixed", "crs", "range_m", "geometry", "azimuth_deg", "fov_deg"}


def azimuth_values(values, what: str, label: str) -> np.ndarray:
    """A column of azimuths (degrees clockwise from north) as (n,) float64 in [0, 360): a blank
    or null value is NaN (a sensor that sees all around); anything else not a finite number is an
    error naming the file."""
    out = np.full(len(values), np.nan)
    for i, v in enumerate(values):
        if v is None or (isinstance(v, str) and not v.strip()) or (isinstance(v, float) and math.isnan(v)):
            continue
        try:
            out[i] = check_azimuth(float(v))
        except (TypeError, ValueError, ReproError):
            raise ReproError(f"{what} {label}: the column 'azimuth_deg' must hold degrees clockwise from north "
                             f"(or nothing, for a sensor that sees all around); sensor {i + 1} has {v!r}"[:240]) from None
    return out


def _one_fov(values, what: str, label: str) -> float | None:
    """The one field of view of a ``fov_deg`` column (blank: none)."""
    vals = {float(v) for v in values if v is not None and not (isinstance(v, str) and not v.strip())
            and not (isinstance(v, float) and math.isnan(v))} if values is not None else set()
    if not vals:
        return None
    if len(vals) > 1:
        raise ReproError(f"{what} {label}: the column 'fov_deg' must hold one field of view for every sensor, "
                         f"got {sorted(vals)}; give --fov-deg instead")
    return check_fov(vals.pop())


def file_parameters(meta: dict, path) -> dict:
    """The ``parameters`` of a sensors file (a ``repro place`` result) that ``coverage`` reuses,
    checked: k, weights, top, sensor_height, max_range, candidates. A malformed one is an error
    naming the file and the key."""
    if "parameters" not in meta:
        return {}
    params = meta["parameters"]
    where = f"in {str(path)!r}"
    if not isinstance(params, dict):
        raise ReproError(f"'parameters' {where} must be a JSON object, got {type(params).__name__}")
    out = {}
    if "k" in params:
        k = params["k"]
        if not (is_number(k) and k == int(k) and 1 <= k <= MAX_K):
            raise ReproError(f"'parameters.k' {where} must be a whole number in 1..{MAX_K}, got {k!r}"[:200])
        out["k"] = int(k)
    if "weights" in params:
        w = params["weights"]
        if not (isinstance(w, list) and w and all(is_number(v) and v >= 0 for v in w)):
            raise ReproError(f"'parameters.weights' {where} must be a list of finite numbers >= 0, got {w!r}"[:200])
        if "k" in out and len(w) != out["k"]:
            raise ReproError(f"'parameters.weights' {where} has {len(w)} weights but 'parameters.k' is {out['k']}")
        out["weights"] = [float(v) for v in w]
    if "top" in params:
        t = params["top"]
        if not (is_number(t) and t > 0):
            raise ReproError(f"'parameters.top' {where} must be a finite number > 0, got {t!r}"[:200])
        out["top"] = float(t)
    if "sensor_height" in params:
        sh = params["sensor_height"]
        per_kind = isinstance(sh, dict) and sh and set(sh) <= {"street", "roof"} and all(
            is_number(v) and v >= 0 for v in sh.values())
        if not (per_kind or (is_number(sh) and sh >= 0)):
            raise ReproError(f"'parameters.sensor_height' {where} must be a finite number >= 0 or "
                             f"{{\"street\": s, \"roof\": r}}, got {sh!r}"[:200])
        out["sensor_height"] = {k: float(v) for k, v in sh.items()} if per_kind else float(sh)
    if "max_range" in params:
        mr = params["max_range"]
        if not (is_number(mr) and mr > 0):
            raise ReproError(f"'parameters.max_range' {where} must be a finite number > 0, got {mr!r}"[:200])
        out["max_range"] = float(mr)
    if "fov_deg" in params:
        f = params["fov_deg"]
        if not (is_number(f) and 0 < f <= 360):
            raise ReproError(f"'parameters.fov_deg' {where} must be a number of degrees in (0, 360], got {f!r}"[:200])
        out["fov_deg"] = float(f)
    if "azimuth_set_deg" in params:
        a = params["azimuth_set_deg"]
        if not (isinstance(a, list) and a and all(is_number(v) for v in a)):
            raise ReproError(f"'parameters.azimuth_set_deg' {where} must be a list of degrees, got {a!r}"[:200])
        out["azimuth_set_deg"] = [float(v) for v in a]
    if "candidates" in params:
        c = params["candidates"]
        if c not in ("street", "anywhere", "mask"):
            raise ReproError(f"'parameters.candidates' {where} must be 'street', 'anywhere' or 'mask', got {c!r}"[:200])
        out["candidates"] = c
    return out


@dataclass
class SensorInput:
    """Sensors to evaluate: ``cells`` ((n, 2) [row, col]), the ``parameters`` their file carries
    (a result's, domain units), their ``attributes`` (columns of the file other than the ones an
    export computes: an id or a name), per-sensor mounts in metres and the range in metres when an
    export recorded them, the file's ``meta`` (a result's whole JSON) and ``repeats`` dropped."""

    cells: np.ndarray
    parameters: dict = field(default_factory=dict)
    attributes: dict = field(default_factory=dict)
    mount_m: np.ndarray | None = None
    range_m: float | None = None
    meta: dict = field(default_factory=dict)
    repeats: int = 0
    label: str = "the sensors"
    azimuths: np.ndarray | None = None  #: (n,) degrees, NaN for one that sees all around; None: none given
    fov_deg: float | None = None  #: the field of view the file records (an export's column, a result's)


def _table_columns(path: Path) -> dict | None:
    """The columns of a vector or CSV sensors file, as lists (None when it has none)."""
    if path.suffix.lower() == ".csv":
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = [r for r in csv.reader(f) if any(c.strip() for c in r)]
        if not rows:
            return None
        head = [c.strip() for c in rows[0]]
        return {h: [r[i].strip() if i < len(r) else "" for r in rows[1:]] for i, h in enumerate(head)}
    import geopandas as gpd

    try:
        df = gpd.read_file(path)
    except Exception:  # noqa: BLE001 - read_fixed already read it; nothing more to carry
        return None
    if "geometry" in df.columns:
        df = df[df.geometry.notna() & ~df.geometry.is_empty]
    return {str(c): df[c].tolist() for c in df.columns if c != "geometry"}


def _json_value(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(float(v)) else None
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    return v if isinstance(v, (int, str)) or v is None else str(v)


def _read_sensor_path(path, bundle: MapBundle, what: str) -> SensorInput:
    p = input_file(path, what)
    ext = p.suffix.lower()
    is_geojson = False
    if ext not in (".geojson", ".gpkg", ".shp", ".csv", ".npy"):  # JSON under any other name, as always
        try:
            obj = json.loads(p.read_text())
            is_geojson = isinstance(obj, dict) and obj.get("type") in ("FeatureCollection", "Feature")
        except (OSError, ValueError, UnicodeDecodeError, RecursionError):
            is_geojson = False
    if ext not in (".geojson", ".gpkg", ".shp", ".csv", ".npy") and not is_geojson:  # a result, {"sensors": ...}
        cells, meta = load_sensors(p)
        fp = file_parameters(meta, p)
        if "fixed_sensors" in meta:  # a result with existing sensors: its coverage is that of the union
            fx = meta["fixed_sensors"]
            if not (isinstance(fx, list) and all(isinstance(c, list) and len(c) == 2 and all(
                    is_number(v) and v == int(v) and abs(v) < 2**62 for v in c) for c in fx)):
                raise ReproError(f"'fixed_sensors' in {str(p)!r} must be a list of integer [row, col] pairs")
            cells = np.concatenate([np.asarray(fx, dtype=np.int64).reshape(-1, 2), cells])
        az = _result_azimuths(meta, len(cells), repr(str(p)))
        return SensorInput(cells, fp, meta=meta, label=repr(str(p)), azimuths=az, fov_deg=fp.get("fov_deg"))
    if ext not in (".csv", ".npy"):  # GeoJSON, GeoPackage, Shapefile
        bundle.need_georeferenced(f"{what} {str(p)!r} (a vector file)")
        return _from_frame(read_vector_frame(p, what, bundle.meta), bundle, what, repr(str(p)))
    cols = (_table_columns(p) or {}) if ext == ".csv" else {}
    keys = azimuth_values(cols["azimuth_deg"], what, repr(str(p))) if "azimuth_deg" in cols else None
    cells, dropped, keep = read_fixed(p, bundle.shape, bundle.meta, what, return_index=True, keys=keys)
    return _with_columns(cells, keep, dropped, cols, what, repr(str(p)))


def _result_azimuths(meta: dict, n: int, label: str) -> np.ndarray | None:
    """A result's azimuths, fixed sensors first (as its cells are read), or None (all around)."""
    if "azimuths_deg" not in meta:
        return None
    vals = list(meta.get("fixed_azimuths_deg") or []) if meta.get("fixed_sensors") else []
    new = meta["azimuths_deg"]
    if not isinstance(new, list) or not isinstance(vals, list):
        raise ReproError(f"'azimuths_deg' in {label} must be a list of degrees, one per sensor")
    vals = vals + new
    if len(vals) != n:
        raise ReproError(f"{label} holds {n} sensors but {len(vals)} azimuths ('fixed_azimuths_deg' and "
                         "'azimuths_deg' give one per sensor)")
    return azimuth_values(vals, "the sensors", label)


def _with_columns(cells, keep, dropped, cols: dict, what: str, label: str) -> SensorInput:
    """Sensors with the columns of their file or frame (``cols``: name -> values, one per row of
    the file, ``keep`` the rows kept): attributes carried, ``mount_m`` and ``range_m`` read, k from
    the ``cov1..covk`` columns of an export."""
    n_all = max((len(v) for v in cols.values()), default=0)
    attrs, mount_m, range_m, k = {}, None, None, None
    if n_all and len(keep) and int(np.max(keep)) < n_all:
        for name, values in cols.items():
            if name.lower() in _COMPUTED or (name.lower().startswith("cov") and name[3:].isdigit()):
                continue
            attrs[name] = [_json_value(values[i]) for i in keep]
        for name in ("mount_m", "range_m"):
            if name in cols:
                try:
                    vals = np.asarray([float(cols[name][i]) for i in keep], dtype=np.float64)
                except (TypeError, ValueError):
                    raise ReproError(f"{what} {label}: the column {name!r} must hold numbers (metres)") from None
                if not (np.all(np.isfinite(vals)) and np.all(vals >= 0)):
                    raise ReproError(f"{what} {label}: the column {name!r} must hold finite metres >= 0")
                if name == "mount_m":
                    mount_m = vals
                elif len(vals):
                    if not np.all(vals == vals[0]) or not vals[0] > 0:
                        raise ReproError(f"{what} {label}: the column 'range_m' must hold one range > 0 for every "
                                         "sensor; give --max-range-m instead")
                    range_m = float(vals[0])
        ks = sorted(int(c[3:]) for c in cols if c.lower().startswith("cov") and c[3:].isdigit())
        if ks and ks == list(range(1, len(ks) + 1)):
            k = len(ks)
    az = fov = None
    if n_all and len(keep) and int(np.max(keep)) < n_all:
        if "azimuth_deg" in cols:
            az = azimuth_values([cols["azimuth_deg"][i] for i in keep], what, label)
        if "fov_deg" in cols:
            fov = _one_fov([cols["fov_deg"][i] for i in keep], what, label)
    fp = {"k": k} if k else {}
    return SensorInput(np.ascontiguousarray(cells), fp, attrs, mount_m, range_m, repeats=dropped, label=label,
                       azimuths=az, fov_deg=fov)


def _from_frame(df, bundle: MapBundle, what: str, label: str) -> SensorInput:
    """Sensors from a GeoDataFrame in the map's CRS (one Point a sensor), with its columns."""
    kinds = np.asarray(df.geom_type)
    if len(df) and not (kinds == "Point").all():
        raise ReproError(f"{what} {label} holds {', '.join(sorted(set(kinds[kinds != 'Point'].tolist())))} features; "
                         "sensors are Point features (one a sensor)")
    cells = cells_of_points(np.asarray(df.geometry.x, dtype=np.float64), np.asarray(df.geometry.y, dtype=np.float64),
                            bundle.meta) if len(df) else np.zeros((0, 2), dtype=np.int64)
    cols = {str(c): df[c].tolist() for c in df.columns if c != df.geometry.name}
    keys = azimuth_values(cols["azimuth_deg"], what, label) if "azimuth_deg" in cols else None
    kept, keep = cells_on_map(cells, bundle.shape, what, label, keys=keys)
    return _with_columns(kept, keep, len(cells) - len(keep), cols, what, label)


def sensors_input(value, bundle: MapBundle, what: str = "--sensors") -> SensorInput:
    """Sensors from a path (a ``repro place`` result or ``{"sensors": [...]}`` JSON, GeoJSON,
    GeoPackage, Shapefile or CSV, the GIS exports included, ``.npy``), a GeoDataFrame or GeoSeries
    of Points, an (n, 2) array of [row, col], or a :class:`PlacementResult`."""
    if isinstance(value, (str, Path)):
        return _read_sensor_path(value, bundle, what)
    if isinstance(value, PlacementResult):
        d = value.to_dict()
        cells = np.asarray(value.result.fixed_sensors + value.result.sensors, dtype=np.int64).reshape(-1, 2)
        fp = file_parameters(d, "the placement")
        return SensorInput(cells, fp, meta=d, label="the placement",
                           azimuths=_result_azimuths(d, len(cells), "the placement"), fov_deg=fp.get("fov_deg"))
    if _is_geo(value):
        return _from_frame(_frame(value, bundle, what), bundle, what, "(geometries)")
    return SensorInput(_cells_input(value, bundle, what))


# ---------------------------------------------------------------------------------------------
# Coverage
# ---------------------------------------------------------------------------------------------


@dataclass
class Raster:
    """A raster on the map's grid: ``array`` (bands, M, N) float32, the ``transform`` (Affine) of
    the cell corners, the ``crs`` (pyproj), one ``descriptions`` string per band, ``nodata``."""

    array: np.ndarray
    transform: object
    crs: object
    descriptions: list
    nodata: float = float("nan")
    meta: object = None
    bundle: object = None  #: the map it lies on (its files are never written over)

    def to_geotiff(self, path) -> Path:
        """Write a GeoTIFF (DEFLATE, tiled when large; band descriptions as GDAL's)."""
        if self.bundle is not None:
            check_outputs([("the raster", path)], self.bundle.input_files())
        return georef.write_raster(path, self.array, self.meta, self.descriptions, self.nodata)


@dataclass
class CoverageResult:
    """Order-1..k coverage of a sensor set on a map: ``fractions`` of the free volume, the
    ``ceiling`` (every candidate at once), ``psi`` (k, M, N), and the JSON ``repro coverage`` prints
    (:meth:`to_dict`)."""

    bundle: MapBundle
    setup: Setup
    sensors: np.ndarray
    psi: np.ndarray
    fractions: np.ndarray
    ceiling: np.ndarray
    info: dict
    mounts: object = None
    region: np.ndarray | None = None
    azimuths: np.ndarray | None = None  #: (n,) each sensor's azimuth, degrees (NaN: all around); None: all around
    fov_deg: float = 360.0

    def to_dict(self) -> dict:
        return dict(self.info)

    def raster(self, pedestrian_m: float = 1.5) -> Raster:
        """Band i = the fraction of each column's free space seen by >= i sensors (i = 1..k),
        band k+1 = the sensors that see ``pedestrian_m`` above the street or roof."""
        b = self.bundle
        b.need_georeferenced("--raster")
        h, k = self.setup.heights, self.psi.shape[0]
        bands = georef.coverage_bands(h, self.psi, self.setup.top)
        if self.region is not None:
            bands[:, ~self.region] = np.nan  # outside the region nothing is counted
        ped = float(to_units(pedestrian_m, b.meta))
        counts = georef.pedestrian_counts(h, self.sensors, self.mounts, ped, max_range=self.setup.max_range,
                                          azimuths=self.azimuths, fov_deg=self.fov_deg)
        desc = [f"fraction of the column's free space seen by >= {i} sensor{'s' if i > 1 else ''}" for i in range(1, k + 1)]
        desc.append(f"sensors that see {pedestrian_m:g} m above the surface")
        return Raster(np.concatenate([bands, counts.astype(np.float32)[None]]).astype(np.float32), b.transform, b.crs,
                      desc, meta=b.meta, bundle=b)


def _mount_of_column(mount_m: np.ndarray, bundle: MapBundle, heights, cells):
    """Per-sensor mounts (metres, an export's column) in domain units, and the mount the ceiling
    takes: one number, or one per kind of place when each kind has one."""
    units = np.asarray(to_units(mount_m, bundle.meta), dtype=np.float64)
    roof = heights[cells[:, 0], cells[:, 1]] > 0 if len(cells) else np.zeros(0, dtype=bool)
    kinds = {}
    for name, sel in (("street", ~roof), ("roof", roof)):
        vals = np.unique(units[sel])
        if len(vals) > 1:
            return units, None
        if len(vals):
            kinds[name] = float(vals[0])
    if len(kinds) == 2 and kinds["street"] != kinds["roof"]:
        return units, kinds
    return units, (next(iter(kinds.values())) if kinds else None)


def coverage(city, sensors=None, *, k: int | None = None, weights=None, anywhere: bool = False, candidates=None,
             region=None, sensor_height=None, top=None, mount_m=None, top_m=None, max_range=None, max_range_m=None,
             progress: Progress | None = None, fov_deg: float | None = None, azimuth_deg=None,
             azimuths=None) -> CoverageResult:
    """Order-1..k coverage of ``sensors`` on a map and the ceiling; ``repro coverage``'s options.

    ``sensors``: None (the ceiling only), a :class:`PlacementResult`, a path (a result JSON, the
    GIS exports: GeoJSON, GeoPackage, CSV, Shapefile, or ``.npy``), Points (GeoDataFrame,
    GeoSeries) or an (n, 2) array of [row, col]. k, the weights, top, mount, range and candidates
    default to what the file records (a result's parameters; an export's ``mount_m`` and ``range_m``
    columns), else to ``repro place``'s defaults. Attributes of the file (an id or a name column)
    are carried into ``info["sensors"]``.

    Directional sensors: ``fov_deg`` (default the file's: a result's parameters, an export's
    ``fov_deg`` column; else 360) with each sensor's azimuth from the file (``azimuths_deg``, an
    ``azimuth_deg`` column; a blank one sees all around) or ``azimuth_deg`` (one per sensor);
    the ceiling is every candidate place with each of ``azimuths`` (as :func:`place`; default
    the result's, else ceil(360 / fov_deg) evenly spaced).
    """
    b = as_bundle(city)
    if isinstance(sensors, PlacementResult):  # a plan: its own candidates and region, unless given
        pp = sensors.problem
        if candidates is None and not anywhere and pp.where == "mask":
            candidates = np.zeros(b.shape, dtype=bool)
            candidates[pp.candidates[:, 0], pp.candidates[:, 1]] = True
        if region is None and pp.region is not None:
            region = pp.region
    if candidates is not None and anywhere:
        raise ReproError("give --candidates MASK or --anywhere (every cell), not both")
    si = sensors_input(sensors, b, "--sensors") if sensors is not None else SensorInput(np.zeros((0, 2), dtype=np.int64))
    fp = dict(si.parameters)
    cells = si.cells
    where = "anywhere" if anywhere else ("mask" if candidates is not None else fp.get("candidates", "street"))
    unknown_mask = where == "mask" and candidates is None
    if unknown_mask:  # the result does not hold the mask: the ceiling over the streets, the sensors as they are
        where = "street"
        warn(f"the sensors in {si.label} were placed among a --candidates mask; pass the "
             "same --candidates for their ceiling (this one is over the street cells)")
    if si.range_m is not None and max_range is None and max_range_m is None and b.meta is not None:
        max_range_m = si.range_m
    setup = b.setup(top=top, sensor_height=sensor_height, top_m=top_m, mount_m=mount_m, max_range=max_range,
                    max_range_m=max_range_m, anywhere=where == "anywhere", file_params=fp)
    h = setup.heights
    mask, reg = masks_for(b, setup, candidates, region)
    if reg is None and "region_cells" in (si.meta.get("parameters") or {}):
        warn(f"the sensors in {si.label} were placed for a region of {si.meta['parameters']['region_cells']} cells; "
             "pass the same --region to count it (this is the whole map)")
    file_k = fp.get("k", len(fp["weights"]) if "weights" in fp else None)
    k = k if k is not None else (file_k or 3)
    if weights is None:
        weights = fp["weights"] if ("weights" in fp and k == file_k) else cv.default_weights(k)
    weights = cv.check_weights(weights, k)
    top_u = float(cv.check_top(h, setup.top))
    fv = cv.free_volume(h, top_u, reg)
    cand = np.argwhere(mask).astype(np.int64) if mask is not None else candidate_cells(h, where)
    M, N = h.shape
    for r, c in cells:
        if not (0 <= r < M and 0 <= c < N):
            raise ReproError(f"sensor ({r}, {c}) in {si.label} is not inside the {M} x {N} map "
                             f"(rows 0..{M - 1}, columns 0..{N - 1})")
    fov = check_fov(fov_deg if fov_deg is not None else (si.fov_deg or fp.get("fov_deg") or 360.0))
    if fov >= 360 and azimuth_deg is not None:
        warn("azimuth_deg is ignored: the sensors see all around (give fov_deg below 360 for cameras)")
    az = None
    if fov < 360:
        if azimuth_deg is not None:
            az = azimuth_values(list(np.ravel(np.asarray(azimuth_deg, dtype=object))), "azimuth_deg", "(given)")
            if len(az) != len(cells):
                raise ReproError(f"need one azimuth per sensor ({len(cells)}), got {len(az)}")
        elif si.azimuths is not None:
            az = si.azimuths
        elif len(cells):
            raise ReproError(f"the sensors in {si.label} have no azimuth; with --fov-deg {fov:g} give each one (an "
                             "'azimuth_deg' column, or a result of repro place --fov-deg), or use --fov-deg 360")
        if az is None:
            az = np.zeros(0)
        az_set = fp.get("azimuth_set_deg") if azimuths is None else azimuths
        az_set = (azimuth_list(min(360, int(math.ceil(360.0 / fov - 1e-9)))) if az_set is None else
                  (azimuth_list(az_set) if np.ndim(az_set) == 0 else
                   np.asarray(sorted({check_azimuth(a) for a in np.ravel(az_set)}), dtype=np.float64)))
    keep = np.arange(len(cells))
    repeats = si.repeats
    if len(cells) and az is not None:  # a sensor is a place and an azimuth
        key = np.column_stack([cells.astype(np.float64), np.where(np.isnan(az), -np.inf, az)])
        _, first = np.unique(key, axis=0, return_index=True)
        if len(first) < len(cells):
            repeats += len(cells) - len(first)
            keep = np.sort(first)
            cells, az = cells[keep], az[keep]
    elif len(cells):
        _, first = np.unique(cells, axis=0, return_index=True)
        if len(first) < len(cells):
            repeats += len(cells) - len(first)
            keep = np.sort(first)
            cells = cells[keep]
    if mask is not None:
        out_of = [(int(r), int(c)) for r, c in cells if not mask[r, c]]
        if out_of:
            r, c = out_of[0]
            more = f" (and {len(out_of) - 1} more)" if len(out_of) > 1 else ""
            raise ReproError(f"sensor ({r}, {c}) in {si.label} is outside --candidates{more}; pass the mask the "
                             "sensors were placed with")
    if where == "street" and not unknown_mask:
        on_roof = [(int(r), int(c)) for r, c in cells if h[r, c] > 0]
        if on_roof:
            r, c = on_roof[0]
            more = f" (and {len(on_roof) - 1} more)" if len(on_roof) > 1 else ""
            raise ReproError(f"sensor ({r}, {c}) in {si.label} stands on a building (height "
                             f"{h[r, c]:g}){more}, not a street cell; pass --anywhere to allow rooftop sensors")
    if repeats:  # warned once every check has passed
        warn(f"{repeats} repeated sensor location(s) in {si.label} counted once (a sensor set has each location once)")
    sh = setup.sensor_height
    if si.mount_m is not None and mount_m is None and sensor_height is None and b.meta is not None:
        mounts, ceiling_mount = _mount_of_column(si.mount_m[keep], b, h, cells)
        if ceiling_mount is not None:
            sh = ceiling_mount
            setup.sensor_height = sh
    else:
        mounts = mount_for(sh, h, cells)
    prog = _check_progress(progress)
    with prog.phase("viewsheds"):
        psi = cv.psi_of(total_viewshed(h, cells, mounts, max_range=setup.max_range, azimuths=az, fov_deg=fov), k,
                        top_u, shape=h.shape)
    with prog.phase("ceiling"):
        cmount = mount_for(sh, h, cand)
        if az is None:
            ceiling = cv.ceiling_psi(h, cand, k, top_u, cmount, max_range=setup.max_range)
        else:  # every candidate place with each azimuth (as repro place offers them)
            n_az = len(az_set)
            ceiling = cv.ceiling_psi(h, np.repeat(cand, n_az, axis=0), k, top_u,
                                     np.repeat(cmount, n_az) if np.ndim(cmount) else cmount,
                                     max_range=setup.max_range, azimuths=np.tile(az_set, len(cand)), fov_deg=fov)
    if reg is not None:  # outside the region nothing counts: Psi there is the surface (see GainState)
        out_reg = ~reg
        psi[:, out_reg] = h.astype(np.float32)[out_reg]
    frac = cv.order_volumes(psi, top_u, reg) / fv
    ceil = cv.order_volumes(ceiling, top_u, reg) / fv
    info = {
        "n_sensors": int(len(cells)),
        "k": int(k),
        "coverage": [float(v) for v in frac],
        "ceiling": [float(v) for v in ceil],
        "coverage_of_ceiling": [float(a / c) if c > 0 else 0.0 for a, c in zip(frac, ceil)],
        "f_k": float(np.dot(weights, cv.order_volumes(psi, top_u, reg))),
        "weights": [float(w) for w in weights],
        "free_volume": fv,
        "top": float(top_u),
        "sensor_height": sh if isinstance(sh, dict) else float(sh),
        "candidates": where,
    }
    if setup.max_range is not None:
        info["max_range"] = setup.max_range
    if az is not None:
        info["fov_deg"] = fov
        info["azimuths_deg"] = [None if np.isnan(a) else float(a) for a in az]
        info["azimuth_set_deg"] = [float(a) for a in az_set]
    if reg is not None:
        info["region_cells"] = int(reg.sum())
    metric = metric_block(b, setup, fv, frac, ceil)
    if metric is not None:
        info["metric"] = metric
    if si.attributes:
        info["sensors"] = [{"row": int(r), "col": int(c), **{a: v[i] for a, v in si.attributes.items()}}
                           for i, (r, c) in zip(keep, cells)]
    return CoverageResult(b, setup, cells, psi, frac, ceil, info, mounts, reg, az, fov)


# ---------------------------------------------------------------------------------------------
# One viewshed
# ---------------------------------------------------------------------------------------------


@dataclass
class ViewshedResult:
    """g of one sensor: ``g`` (M, N) float32, the lowest visible height over each cell in domain
    units (``inf`` out of range), and the fraction of the free volume it sees."""

    bundle: MapBundle
    setup: Setup
    sensor: tuple
    g: np.ndarray
    seen_fraction: float
    free_volume: float
    model: str
    azimuth_deg: float | None = None
    fov_deg: float = 360.0

    def raster(self) -> Raster:
        """g in metres above street level as a one-band raster (out of range: nodata)."""
        b = self.bundle
        b.need_georeferenced("--raster")
        gm = np.asarray(self.g, dtype=np.float64) * b.meta.m_per_unit
        gm[~np.isfinite(gm)] = np.nan  # out of range: nodata
        desc = [f"lowest visible height (m above street level) from sensor {self.sensor[0]},{self.sensor[1]}"]
        return Raster(gm[None].astype(np.float32), b.transform, b.crs, desc, meta=b.meta, bundle=b)


def viewshed(city, sensor, *, model: str = "sweep", sensor_height=None, top=None, mount_m=None, top_m=None,
             max_range=None, max_range_m=None, azimuth_deg=None, fov_deg: float = 360.0) -> ViewshedResult:
    """g of the sensor at cell ``sensor`` = (row, col): ``repro viewshed``'s options as keywords
    (``azimuth_deg`` and ``fov_deg``: a directional sensor, see
    :func:`repro.engine.viewsheds.in_sector`)."""
    fov = check_fov(fov_deg)
    if fov < 360 and azimuth_deg is None:
        raise ReproError(f"--fov-deg {fov:g} needs --azimuth-deg (where the sensor looks, degrees clockwise from north)")
    if azimuth_deg is not None:
        check_azimuth(azimuth_deg)
    b = as_bundle(city)
    if model not in ("sweep", "r3"):
        raise ReproError(f"model is 'sweep' or 'r3', got {model!r}")
    setup = b.setup(top=top, sensor_height=sensor_height, top_m=top_m, mount_m=mount_m, max_range=max_range,
                    max_range_m=max_range_m, anywhere=True)
    h = setup.heights
    top_u = float(cv.check_top(h, setup.top))
    fv = cv.free_volume(h, top_u)
    cell = as_sensor(h, sensor)  # on the map, before its kind of place is looked up
    g = sweep_viewshed(h, cell, float(np.atleast_1d(mount_for(setup.sensor_height, h, [cell]))[0]),
                       model=model, max_range=setup.max_range, azimuth_deg=azimuth_deg, fov_deg=fov)
    seen = cv.cell_area(h.shape) * float(np.sum(top_u - np.minimum(g, top_u)))
    return ViewshedResult(b, setup, cell, g, seen / fv, fv, model,
                          None if azimuth_deg is None else check_azimuth(azimuth_deg), fov)
