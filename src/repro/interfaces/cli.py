"""The command line, one tree: ``repro map | import | viewshed | place | coverage | tiles plan|place|merge
| study batch | surrogate data|plus|train | report index|digest|plotly-js|city-figure``.

Every command is a thin layer over the Python API (:mod:`repro.city`, :mod:`repro.analyses`): it
parses its flags (declared once, :mod:`repro.interfaces.options`), checks its outputs, calls the
library and writes. Bad input gets one line on stderr (``repro: error: ...``) and exit code 2;
outputs are written to a temporary name and renamed, so a failed run never leaves a half-written
file; ``python -m repro`` is the same program.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import warnings
from pathlib import Path

from repro.base.errors import ReproError, ReproWarning
from repro.base.files import check_outputs, save_json, save_npy
from repro.base.progress import Progress
from repro.city import tiles
from repro.city.bundle import MapBundle, import_map
from repro.city.design import EXPORTS, coverage, place, setup_text, viewshed, volumes_text
from repro.geodata.metric import sidecar_path
from repro.interfaces import workflow
from repro.interfaces.options import (EXPORT_FLAGS, SETUP, Parser, add, azimuth_arg, bbox_arg, check_map_args, commands, number,
                                      parse_args, positive_int, run, sensor_arg, setup_options, target_arg,
                                      top_m_arg, whole_number)
from repro.maps.environments import sample_environment, source_files
from repro.placement.problem import CLI_METHODS

PROG = "repro"


# --------------------------------------------------------------------------------------------
# Outputs: checked before any work, never an input, written all or nothing
# --------------------------------------------------------------------------------------------


def map_inputs(heights) -> list[tuple[str, str]]:
    """The map a command reads: ``--heights`` and its sidecar (``city.npy`` -> ``city.json``)."""
    if heights is None:
        return []
    return [("--heights", heights), ("the map's sidecar", str(sidecar_path(heights)))]


def outputs_of(a, outputs, inputs=()) -> list[Path]:
    """Every command's outputs, checked in one place before any work (:func:`repro.base.files.check_outputs`):
    none is one of its inputs (the map and its sidecar included) or another output, and each can be
    written. ``outputs``, ``inputs``: (flag, path) pairs; None paths are skipped."""
    return check_outputs(outputs, map_inputs(getattr(a, "heights", None)) + list(inputs))


class all_or_nothing:
    """Outputs written in the block (paths appended to the yielded list) are removed again if
    the block fails, so a failed command leaves none of them behind."""

    def __enter__(self):
        self.written = []
        return self.written

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            for p in self.written:
                try:
                    os.remove(p)
                except OSError:
                    pass
        return False


def _exports(a) -> list[tuple[str, str]]:
    return [(fmt, getattr(a, fmt)) for fmt in EXPORTS if getattr(a, fmt, None) is not None]


def _check_exports(a, exports, inputs=()) -> None:
    outputs_of(a, [("--out", a.out)] + [(f"--{f}", p) for f, p in exports], inputs)


def _progress(a) -> Progress:
    return Progress(PROG, quiet=getattr(a, "quiet", False))


# --------------------------------------------------------------------------------------------
# map | import | viewshed | place | coverage
# --------------------------------------------------------------------------------------------


def _cmd_map(a) -> int:
    crop_px = check_map_args(a.size, a.crop_px, a.source)
    outputs_of(a, [("--out", a.out)], [("--source", str(p)) for p in source_files(a.source)])
    env = sample_environment(a.size, a.seed, a.source, crop_px)
    save_npy(a.out, env.heights)
    m = env.meta
    print(f"wrote {a.out}: {a.size} x {a.size} cells at {m['metres_per_cell']:g} m per cell "
          f"(crop of {m['crop_px']} px, {m['source']}), {env.n_buildings} buildings, "
          f"{100 * env.building_fraction:.1f}% building cells")
    return 0


def _cmd_import(a) -> int:
    if Path(a.out).suffix.lower() != ".npy":
        raise ReproError(f"--out {a.out!r} must end in .npy (the heights; the sidecar goes beside it as .json)")
    source = None if a.source.startswith("bundled:") else a.source
    out, side, _ = outputs_of(a, [("--out", a.out), ("the sidecar of --out", str(sidecar_path(a.out))),
                                  ("--geotiff", a.geotiff)], [("SOURCE", source), ("--dtm", a.dtm)])
    b = import_map(a.source, bbox=a.bbox, cell_m=a.cell_m, height_column=a.height_column, layer=a.layer, dtm=a.dtm,
                   storey_m=a.storey_m, default_height_m=a.default_height_m, top_m=a.top_m, crs=a.crs, band=a.band)
    b.write(out, geotiff=a.geotiff)
    meta, facts = b.meta, b.facts
    M, N = meta.shape
    src = ", ".join(v for v in (facts["source"]["file"], meta.attribution, meta.licence) if v)
    bld = f"{meta.n_buildings} buildings, " if meta.n_buildings is not None else ""
    clipped = meta.heights.get("clipped_to_top_cells", 0)
    print(f"wrote {out} and {side.name}: {M} x {N} cells at {meta.cell_m:g} m per cell in {meta.crs or 'its CRS'} "
          f"({src}); {bld}{100 * meta.heights['building_cells'] / (M * N):.1f}% building cells, heights up to "
          f"{meta.heights['max_m']:.1f} m, "
          f"top {meta.top_m:g} m{f' ({clipped} cells clipped to it)' if clipped else ''}; 1 domain unit = "
          f"{meta.m_per_unit:g} m" + (f"; wrote {a.geotiff}" if a.geotiff else ""))
    for line in meta.assumptions:  # every default or repair the import applied, one line each
        print(f"  assumed: {line}")
    return 0


def _cmd_viewshed(a) -> int:
    outputs_of(a, [("--out", a.out), ("--raster", a.raster)])
    b = MapBundle.read(a.heights)
    if a.raster is not None:
        b.need_georeferenced("--raster")
    v = viewshed(b, a.sensor, model=a.model, azimuth_deg=a.azimuth_deg, fov_deg=a.fov_deg, **setup_options(a))
    with all_or_nothing() as written:
        save_npy(a.out, v.g)
        written.append(a.out)
        if a.raster is not None:
            v.raster().to_geotiff(a.raster)
    look = "" if v.fov_deg >= 360 else f", looking {v.azimuth_deg:g} deg with a {v.fov_deg:g} deg field of view"
    print(f"wrote {a.out}: g of sensor {a.sensor[0]},{a.sensor[1]} ({a.model}{look}); it sees "
          f"{100 * v.seen_fraction:.1f}% of the free volume{volumes_text(b, v.free_volume, v.seen_fraction)} "
          f"({setup_text(b, v.setup)})" + (f"; wrote {a.raster} (metres)" if a.raster else ""))
    return 0


def _cmd_place(a) -> int:
    exports = _exports(a)
    _check_exports(a, exports, [(f, getattr(a, f[2:].replace("-", "_"))) for f in ("--candidates", "--region", "--fixed",
                                                                                   "--model")])
    b = MapBundle.read(a.heights)
    if exports:
        b.need_georeferenced(f"--{exports[0][0]}")
    plan = place(b, k=a.k, target=a.target, target_of=a.target_of, method=a.method, eps=a.eps, weights=a.weights,
                 max_sensors=a.max_sensors, seed=a.seed, anywhere=a.anywhere, candidates=a.candidates,
                 region=a.region, fixed=a.fixed, budget=a.budget, sample_eps=a.sample_eps, memory=a.memory,
                 max_memory_gib=a.max_table_gib, model=a.model, gain=a.gain, device=a.device,
                 progress=_progress(a), fov_deg=a.fov_deg, azimuths=a.azimuths, **setup_options(a))
    with all_or_nothing() as written:
        for fmt, path in exports:
            plan.to_file(path, fmt)
            written.append(path)
        save_json(a.out, plan.to_dict())
    print(plan.summary([a.out] + [p for _, p in exports]))
    return 0


def _cmd_coverage(a) -> int:
    outputs_of(a, [("--raster", a.raster)], [("--sensors", a.sensors), ("--candidates", a.candidates),
                                             ("--region", a.region)])
    b = MapBundle.read(a.heights)
    if a.raster is not None:
        b.need_georeferenced("--raster")
    prog = _progress(a)
    cov = coverage(b, a.sensors, k=a.k, weights=a.weights, anywhere=a.anywhere, candidates=a.candidates,
                   region=a.region, progress=prog, fov_deg=a.fov_deg, azimuths=a.azimuths, **setup_options(a))
    out = cov.to_dict()
    if a.raster is not None:
        with prog.phase("raster"):
            r = cov.raster(a.pedestrian_m)
            r.to_geotiff(a.raster)
        out["raster"] = {"path": str(a.raster), "bands": r.descriptions, "pedestrian_m": a.pedestrian_m}
    print(json.dumps(out))
    return 0


# --------------------------------------------------------------------------------------------
# tiles plan | place | merge
# --------------------------------------------------------------------------------------------


def _tile_options(a) -> dict:
    return dict(k=a.k, weights=a.weights, target=a.target, target_of=a.target_of, tile_target=a.tile_target,
                method=a.method, eps=a.eps, seed=a.seed, mount_m=a.mount_m, top_m=a.top_m,
                max_range_m=a.max_range_m, anywhere=a.anywhere, candidates=a.candidates, fixed=a.fixed,
                max_memory_gib=a.max_table_gib)


def _cmd_tiles_plan(a) -> int:
    outputs_of(a, [("--out", a.out)])
    plan = tiles.make_plan(MapBundle.read(a.heights), a.tile_m, a.max_range_m)
    save_json(a.out, plan)
    m, n = plan["map"]["shape"]
    print(f"planned {len(plan['tiles'])} tiles of at most {plan['tile_cells']} x {plan['tile_cells']} cells "
          f"({a.tile_m:g} m) with a halo of {plan['halo_cells']} cells ({a.max_range_m:g} m range) on a {m} x {n} map; "
          f"wrote {a.out}")
    return 0


def _cmd_tiles_place(a) -> int:
    outputs_of(a, [("--out", a.out)], [("--plan", a.plan), ("--candidates", a.candidates), ("--fixed", a.fixed)])
    plan = tiles.load_plan(a.plan)
    out = tiles.place_tile(MapBundle.read(a.heights), plan, a.tile, progress=_progress(a), plan_path=a.plan,
                           **_tile_options(a))
    save_json(a.out, out)
    print(f"tile {a.tile}: {len(out['sensors'])} sensors for its core (stopped: {out['stop_reason']}) in "
          f"{out['timings']['total_s']:.1f} s; wrote {a.out}")
    return 0


def _cmd_tiles_merge(a) -> int:
    exports = _exports(a)
    _check_exports(a, exports, [("--plan", a.plan), ("--candidates", a.candidates), ("--fixed", a.fixed)]
                   + [("--tiles", p) for p in a.tiles])
    plan = tiles.load_plan(a.plan)
    merged = tiles.merge(MapBundle.read(a.heights), plan, a.tiles, progress=_progress(a), plan_path=a.plan,
                         **_tile_options(a))
    with all_or_nothing() as written:
        for fmt, path in exports:
            merged.to_file(path, fmt)
            written.append(path)
        save_json(a.out, merged.to_dict())
    info = merged.options["tiles_info"]
    r = merged.result
    final, ceil = r.final(), r.ceiling[-1]
    also = "".join(f", {path}" for _, path in exports)
    print(f"merged {info['n_tiles']} tiles: {r.n_sensors} sensors of the {info['n_union']} the tiles placed "
          f"(sum {sum(info['tile_sensors'])}): order-{a.k} coverage {100 * final[-1]:.1f}% of the free volume "
          f"({100 * final[-1] / ceil if ceil > 0 else 0:.1f}% of the {100 * ceil:.1f}% that the candidates can reach; "
          f"{setup_text(merged.bundle, merged.setup)}); stopped: {r.stop_reason}; wrote {a.out}{also}")
    return 0


# --------------------------------------------------------------------------------------------
# The tree
# --------------------------------------------------------------------------------------------


def _placement_options(p, **overrides) -> None:
    add(p, "--heights", "--k", "--weights", "--target", "--target-of", **overrides)


def _add_tiles(sub) -> None:
    t = sub.add_parser("tiles", help="a whole city in tiles: plan, place each tile, merge (two-round greedy)",
                       description="A whole city in tiles: each tile placed on its own, then merged by two-round "
                                   "greedy (GreeDi).")
    t.set_defaults(prog="repro tiles")
    ts = commands(t, "tiles_command")
    pl = ts.add_parser("plan", help="cut a map bundle into tiles with a halo of the sensors' range")
    add(pl, "--heights")
    pl.add_argument("--tile-m", type=number(0, lo_open=True, what="--tile-m (metres)", float32=False), default=1000.0,
                    help="a tile's core side in metres, at most (default 1000)")
    add(pl, "--max-range-m", **{"--max-range-m": {"required": True, "help": "the sensors' range in metres: the halo"}})
    pl.add_argument("--out", required=True, help="the plan (JSON)")
    pl.set_defaults(func=_cmd_tiles_plan)
    for name, helptext, func in (("place", "round 1: place one tile for its core", _cmd_tiles_place),
                                 ("merge", "round 2: greedy over the union of the tiles' sensors, on the whole map",
                                  _cmd_tiles_merge)):
        s = ts.add_parser(name, help=helptext)
        s.add_argument("--plan", required=True, help="the plan (repro tiles plan)")
        if name == "place":
            s.add_argument("--tile", type=whole_number(0, what="--tile"), required=True, help="the tile's index in the plan")
        else:
            s.add_argument("--tiles", nargs="+", required=True, help="every tile's result")
        _placement_options(s, **{"--target": {"default": 0.9, "help": "order-k coverage to reach (default 0.9)"}})
        s.add_argument("--tile-target", type=target_arg, default=None,
                       help="the tiles' own target, at least --target (default: --target)")
        s.add_argument("--method", choices=["lazy", "greedy", "stochastic"], default="lazy",
                       help="the greedy of both rounds: lazy (default), greedy (the same sensors, slower), stochastic")
        add(s, "--eps", "--seed", "--mount-m", "--top-m", "--anywhere", "--candidates", "--fixed", "--max-memory-gib",
            "--max-range-m", **{"--max-range-m": {"required": True, "help": "the sensors' range in metres (the "
                                                                            "tiles' halo)"},
                                "--max-memory-gib": {"help": "memory for viewsheds per job (default 4 GiB)"}})
        if name == "merge":
            add(s, *EXPORT_FLAGS)
        add(s, "--quiet")
        s.add_argument("--out", required=True, help="the tile's result (JSON)" if name == "place" else
                       "the merged result (JSON, as repro place writes)")
        s.set_defaults(func=func)



def build_parser() -> Parser:
    p = Parser(prog=PROG, description="Multiple-coverage sensor placement on urban height maps (Taus & Tsai, "
                                      "reproduced).")
    sub = commands(p)

    m = sub.add_parser("map", help="sample a height map (synthetic or from footprint masks) into a .npy")
    add(m, "--size", "--seed", "--source", "--crop-px", **{
        "--size": {"type": positive_int, "help": "cells per side M (default 128; synthetic: 16..1024 with the default "
                                                 "crop, else 2..4096)"},
        "--source": {"help": "'synthetic' (default), 'masks:DIR' (PNG/TIFF masks, 1 m per pixel) or 'osm:SPEC' (real "
                             "footprints rasterized at 1 m: comma-separated .osm.pbf / GeoJSON / GeoPackage files or "
                             "the bundled helsinki, kotka, bubenec; e.g. osm:helsinki,kotka)"},
        "--crop-px": {"type": positive_int, "default": None,
                      "help": "source pixels per side, a multiple of --size (default 2 x size; synthetic: 32..2048)"}})
    m.add_argument("--out", required=True, help="output .npy height map")
    m.set_defaults(func=_cmd_map)

    im = sub.add_parser("import", help="a real city (OSM .osm.pbf, footprints, GeoTIFF surface model) into a map bundle")
    im.add_argument("source", metavar="SOURCE",
                    help="an .osm.pbf extract, footprints (.geojson, .gpkg, .shp), a GeoTIFF DSM, or bundled:helsinki, "
                         "bundled:kotka, bundled:bubenec (data that installs with the packages)")
    im.add_argument("--bbox", type=bbox_arg, default=None, help="W,S,E,N in degrees (lon/lat, WGS84); default: the whole file")
    im.add_argument("--cell-m", type=number(0, lo_open=True, what="--cell-m"), default=None,
                    help="cell size in metres (default 2 for footprints; a raster's own cell size)")
    im.add_argument("--height-column", default=None, help="footprints: the column of heights in metres")
    im.add_argument("--layer", default=None, help="footprints: the layer of a multi-layer file (GeoPackage)")
    im.add_argument("--dtm", default=None, help="surface models: a DTM on the DSM's grid (heights = DSM - DTM)")
    im.add_argument("--band", type=whole_number(1, what="--band"), default=None,
                    help="surface models: the band that holds the surface (1-based; required when the raster has "
                         "more than one)")
    im.add_argument("--storey-m", type=number(0, lo_open=True, what="--storey-m"), default=3.0,
                    help="OSM: metres per building:levels (default 3)")
    im.add_argument("--default-height-m", type=number(0, lo_open=True, what="--default-height-m"), default=9.0,
                    help="a building with no height (OSM: no height or building:levels; footprints: no value) (default 9)")
    im.add_argument("--top-m", type=top_m_arg, default=None,
                    help="the top of the space to cover in metres (default: the tallest building, rounded up)")
    im.add_argument("--crs", default=None, help="the metric CRS to grid in, e.g. EPSG:25835 (default: the input's if "
                                               "it is projected in metres and not Mercator, else the local UTM zone)")
    im.add_argument("--geotiff", default=None, help="also write the heights (metres above ground) as a GeoTIFF")
    im.add_argument("--out", required=True, help="output heights .npy; the sidecar goes beside it (city.npy -> city.json)")
    im.set_defaults(func=_cmd_import)

    v = sub.add_parser("viewshed", help="g (lowest visible height per cell) of one sensor into a .npy")
    add(v, "--heights")
    v.add_argument("--sensor", required=True, type=sensor_arg, help="sensor cell ROW,COL")
    v.add_argument("--model", choices=["sweep", "r3"], default="sweep", help="sweep (GDAL-exact, default) or r3")
    add(v, *SETUP)
    v.add_argument("--azimuth-deg", type=azimuth_arg, default=None,
                   help="where a directional sensor looks, degrees clockwise from north (with --fov-deg)")
    add(v, "--fov-deg", **{"--fov-deg": {"help": "horizontal field of view in degrees about --azimuth-deg (default "
                                                 "360: all around); a column outside it is not seen"}})
    v.add_argument("--raster", default=None, help="also write g in metres as a GeoTIFF in the map's CRS (metric maps)")
    v.add_argument("--out", required=True, help="output .npy")
    v.set_defaults(func=_cmd_viewshed)

    pl = sub.add_parser("place", help="place sensors for order-k coverage; writes a result JSON")
    _placement_options(pl)
    pl.add_argument("--method", choices=CLI_METHODS, default="lazy",
                    help="greedy (Algorithm 1, brute force), lazy (the same sensors, faster; default), "
                         "stochastic, parallel (Algorithm 2), random, surrogate (Algorithm 1 choosing by a "
                         "trained network, --model)")
    add(pl, "--eps", "--max-sensors", "--seed", "--anywhere", "--candidates", "--region", "--fixed")
    pl.add_argument("--budget", type=whole_number(0, what="--budget (sensors in all, fixed included)"), default=None,
                    help="place this many sensors in all, fixed ones included, for the best order-k coverage "
                         "(instead of the fewest for --target; --max-sensors does not apply)")
    add(pl, *SETUP, "--fov-deg", "--azimuths", *EXPORT_FLAGS)
    pl.add_argument("--sample-eps", type=number(0, 1, True, True, what="sample eps"), default=0.01,
                    help="stochastic: sample ln(1/eps') n/K candidates")
    pl.add_argument("--memory", choices=["auto", "table", "streamed"], default="auto",
                    help="keep every viewshed in memory (table) or sweep on demand (streamed); auto: table if it fits")
    add(pl, "--max-memory-gib", **{"--max-memory-gib": {"aliases": ("--max-table-gib",)}})
    pl.add_argument("--model", default=None, help="surrogate: a trained network (model.pt)")
    pl.add_argument("--gain", choices=["auto", "G", "V"], default="auto",
                    help="surrogate: the network's G channel, or its V_i recombined with --weights (auto: G when "
                         "the weights are the training ones)")
    add(pl, "--device", "--quiet", **{"--device": {"help": "surrogate: torch device, auto (GPU if any), cpu, cuda or "
                                                           "cuda:N"}})
    pl.add_argument("--out", required=True, help="output result JSON")
    pl.set_defaults(func=_cmd_place)

    c = sub.add_parser("coverage", help="order-1..k coverage of a sensor set, and the ceiling, as JSON")
    add(c, "--heights")
    c.add_argument("--sensors", default=None,
                   help="the sensors: a repro place result, {'sensors': [[row, col], ...]}, or points (GeoJSON, "
                        "GeoPackage, Shapefile, CSV: repro place's exports too); none: the ceiling only")
    add(c, "--k", "--weights", *SETUP, **{
        "--k": {"default": None, "help": "order of coverage (default: the file's, else 3)"},
        "--top": {"help": "domain top (default: the file's, else 1; plain maps)"},
        "--sensor-height": {"help": "sensor height, domain units (default: the file's, else 0; plain maps)"},
        "--mount-m": {"help": "sensor mount in metres, or street=4,roof=1.5 (default: the file's, else 4)"},
        "--top-m": {"help": "top of the space to cover in metres (default: the file's, else the sidecar's)"}})
    add(c, "--fov-deg", "--azimuths", **{
        "--fov-deg": {"default": None, "help": "the sensors' horizontal field of view in degrees (default: the file's, "
                                               "else 360); each sensor's azimuth comes from the file (azimuth_deg)"},
        "--azimuths": {"help": "with --fov-deg: the azimuths the ceiling offers each place (default: the result's, "
                               "else ceil(360 / fov))"}})
    c.add_argument("--raster", default=None,
                   help="also write a GeoTIFF in the map's CRS: band i = fraction of each column's free space seen by "
                        ">= i sensors (i = 1..k), band k+1 = sensors that see --pedestrian-m above the surface")
    c.add_argument("--pedestrian-m", type=number(0, what="--pedestrian-m"), default=1.5,
                   help="the height above the street or roof at which --raster counts sensors (default 1.5 m)")
    add(c, "--anywhere", "--candidates", "--region", "--quiet", **{
        "--anywhere": {"help": "ceiling over all cells, not only streets"},
        "--candidates": {"help": "the ceiling over these cells (a .npy, GeoTIFF or vector mask; as repro place "
                                 "--candidates)"}})
    c.set_defaults(func=_cmd_coverage)

    _add_tiles(sub)
    workflow.add_commands(sub)
    return p


class _Warnings:
    """Every warning, ours and the libraries', as one ``repro: warning: ...`` line, each message
    once. They are held until the command ends: a command that succeeds prints them after its
    own output; one that fails prints only its error line (the one line of bad input)."""

    def __init__(self):
        self.lines: list[str] = []

    def show(self, message, category, filename, lineno, file=None, line=None) -> None:
        text = f"{PROG}: warning: {' '.join(str(message).split())}"
        if text not in self.lines:
            self.lines.append(text)

    def flush(self) -> None:
        for text in self.lines:
            print(text, file=sys.stderr)
        self.lines = []


@functools.lru_cache(maxsize=1)
def _parser() -> Parser:
    """The command tree, built once a process (it takes about 10 ms: ``main`` may run many times
    in one process, as the tests and the API's callers do)."""
    return build_parser()


def main(argv: list[str] | None = None) -> int:
    args = parse_args(_parser(), argv)
    held = _Warnings()
    with warnings.catch_warnings():
        warnings.simplefilter("always", ReproWarning)
        warnings.showwarning = held.show
        rc = run(getattr(args, "prog", PROG), args.func, args)
    if rc == 0:
        held.flush()
    return rc


if __name__ == "__main__":
    sys.exit(main())
