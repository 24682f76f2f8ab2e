"""The command line: ``repro map | import | viewshed | place | coverage``.

Bad input gets one line on stderr (``repro: error: ...``) and exit code 2; outputs are written to
a temporary name and renamed, so a failed run never leaves a half-written file.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from repro.errors import ReproError, error_line


# --------------------------------------------------------------------------------------------
# Argument types: a bad value is an argparse error (usage, then one "error:" line, exit 2).
# The entry points of the workflow (python -m repro.study | repro.surrogate) use them too.
# --------------------------------------------------------------------------------------------

MAX_K = 100  # the largest order of coverage accepted (Psi is k x M x N; the paper uses k = 3)


def _sensor_arg(text: str) -> tuple[int, int]:
    try:
        r, c = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a sensor is ROW,COL (two integers), got {text!r}") from None
    return r, c


def _weights_arg(text: str) -> list[float]:
    try:
        w = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"weights are comma-separated numbers like 1,0.5,0.25, got {text!r}") from None
    if not all(np.isfinite(v) and v >= 0 for v in w):
        raise argparse.ArgumentTypeError(f"weights must be finite numbers >= 0, got {text!r}")
    if not any(v > 0 for v in w):
        raise argparse.ArgumentTypeError(
            f"at least one weight must be > 0 (all zero: nothing to maximise), got {text!r}")
    return w


def whole_number(lo: int = 0, hi: int | None = None, what: str | None = None):
    """An argparse type: an integer in [lo, hi] (hi None: no upper bound)."""
    rng = f">= {lo}" if hi is None else f">= {lo} and <= {hi}"
    head = "expected a whole number" if what is None else f"{what} must be a whole number"

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{head} {rng}, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"{head} {rng}, got {v}")
        return v

    return parse


def number(lo: float | None = None, hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
           what: str = "the value", float32: bool = True):
    """An argparse type: a finite float in the interval given (open or closed at either end) and,
    with ``float32``, one that float32 holds (heights, sensor heights, the top: maps are float32)."""
    lb = "" if lo is None else ("(" if lo_open else "[") + f"{lo:g}"
    ub = "" if hi is None else f"{hi:g}" + (")" if hi_open else "]")
    if lo is not None and hi is not None:
        rng = f"in {lb}, {ub}"
    elif lo is not None:
        rng = f"{'>' if lo_open else '>='} {lo:g}"
    elif hi is not None:
        rng = f"{'<' if hi_open else '<='} {hi:g}"
    else:
        rng = ""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
        ok = bool(np.isfinite(v))
        if ok and lo is not None:
            ok = v > lo if lo_open else v >= lo
        if ok and hi is not None:
            ok = v < hi if hi_open else v <= hi
        if not ok:
            raise argparse.ArgumentTypeError(f"{what} must be a finite number{' ' + rng if rng else ''}, got {text!r}")
        if float32 and abs(v) > float(np.finfo(np.float32).max):
            raise argparse.ArgumentTypeError(f"{what} {text!r} is too large (at most 3.4e38: maps are float32)")
        return v

    return parse


_positive_int = whole_number(1)
seed_arg = whole_number(0, what="a seed")
k_arg = whole_number(1, MAX_K, what="k (the order of coverage)")
target_arg = number(0, 1, lo_open=True, what="target (a fraction of the free volume)")
eps_arg = number(0, 1, hi_open=True, what="eps")
top_arg = number(0, lo_open=True, what="top (the domain top)")
def mount_arg(what: str):
    """An argparse type for a mount: one number >= 0 for every sensor, or one per kind of place,
    ``street=4,roof=1.5`` (street cells, heights 0, and rooftops; a kind left out takes the other's)."""
    one = number(0, what=what)

    def parse(text: str):
        if "=" not in text:
            return one(text)
        out = {}
        for part in text.split(","):
            kind, _, value = part.partition("=")
            kind = kind.strip()
            if kind not in ("street", "roof"):
                raise argparse.ArgumentTypeError(f"{what} per kind of place is street=M,roof=M, got the kind {kind!r}")
            if kind in out:
                raise argparse.ArgumentTypeError(f"{what} gives the {kind} mount twice in {text!r}")
            out[kind] = one(value.strip())
        return out

    return parse


def mount_for(mount, heights, cells) -> np.ndarray | float:
    """The mount of each sensor at ``cells`` ((n, 2)): a number as it is, a per-kind mount
    ({"street": s, "roof": r}) as an (n,) array by the kind of each cell (heights > 0: roof)."""
    from repro.visibility import kind_mounts

    return kind_mounts(mount, heights, cells) if isinstance(mount, dict) else mount


sensor_height_arg = mount_arg("sensor height")


def _bbox_arg(text: str) -> tuple[float, float, float, float]:
    try:
        w, s, e, n = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a bbox is W,S,E,N: four numbers in degrees (lon/lat), got {text!r}") from None
    if not all(np.isfinite(v) for v in (w, s, e, n)) or not (-180 <= w < e <= 180 and -90 <= s < n <= 90):
        raise argparse.ArgumentTypeError(f"a bbox is W,S,E,N in degrees with W < E, S < N, lon in -180..180 and lat in "
                                         f"-90..90, got {text!r}")
    return w, s, e, n


def _metric_args(p, default_top: str = "") -> None:
    """``--mount-m`` and ``--top-m``: metres, for maps with a sidecar (``repro import``); and the
    sensors' range, ``--max-range`` in cells or ``--max-range-m`` in metres."""
    p.add_argument("--mount-m", type=mount_m_arg, default=None,
                   help=f"sensor mount above its ground in metres, or per kind of place, street=4,roof=1.5 "
                        f"(default {default_top}4; metric maps)")
    p.add_argument("--top-m", type=top_m_arg, default=None,
                   help=f"top of the space to cover in metres (default {default_top}the sidecar's; metric maps)")
    p.add_argument("--max-range", type=number(0, lo_open=True, what="--max-range (cells)", float32=False), default=None,
                   help="sensor range in cells: a column farther than this (centre to centre) is not seen, as "
                        "gdal_viewshed -md (default: unlimited)")
    p.add_argument("--max-range-m", type=number(0, lo_open=True, what="--max-range-m (metres)", float32=False),
                   default=None, help="sensor range in metres (metric maps; default: unlimited)")


def _is_empty_list(v) -> bool:
    return isinstance(v, list) and not v


def parse_args(parser: argparse.ArgumentParser, argv=None) -> argparse.Namespace:
    """``parser.parse_args(argv)``, and no option left without its value: argparse (before Python
    3.12) turns ``--opt=--`` into an empty list without calling the option's type."""
    args = parser.parse_args(argv)

    def walk(p):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                name = getattr(args, a.dest, None)
                if name in a.choices:
                    walk(a.choices[name])
            elif isinstance(a, argparse._StoreAction) and a.nargs is None and _is_empty_list(getattr(args, a.dest)):
                p.error(f"argument {'/'.join(a.option_strings) or a.dest}: expected one argument")

    walk(parser)
    return args


def device_arg(text: str) -> str:
    """An argparse type: a torch device, ``auto``, ``cpu``, ``cuda`` or ``cuda:N``."""
    import re

    if not re.fullmatch(r"auto|cpu|cuda(:[0-9]+)?", text):
        raise argparse.ArgumentTypeError(f"a device is auto, cpu, cuda or cuda:N, got {text!r}")
    return text


def check_device(device: str):
    """The torch device for ``device`` (``device_arg``'s values): a GPU asked for must exist."""
    import torch

    from repro.surrogate.infer import pick_device

    dev = pick_device(device)
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ReproError(f"device {device!r}: torch sees {torch.cuda.device_count()} GPU(s), numbered from 0")
    return dev


def _check_source(source: str) -> None:
    from repro.environments import check_source

    check_source(source)


def check_map_args(size: int, crop_px: int | None, source: str) -> int:
    """The checks of ``--size``, ``--crop-px`` and ``--source`` (named so); returns crop_px."""
    from repro.environments import check_map_scale

    _check_source(source)
    return check_map_scale(size, crop_px, source, names=("--size", "--crop-px"))


class LazyBar:
    """A tqdm progress bar that appears at its first update: an error raised before any progress
    (bad input found while starting) leaves stderr with its one line and no bar. ``tqdm`` keywords
    as usual; the bar's clock starts when this object is made."""

    def __init__(self, **kwargs):
        import time

        self._kwargs = kwargs
        self._bar = None
        self._t0 = time.time()

    def _get(self):
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(**self._kwargs)
            self._bar.start_t = self._t0
        return self._bar

    def update(self, n=1):
        self._get().update(n)

    def set_postfix_str(self, s="", refresh=True):
        self._get().set_postfix_str(s, refresh)

    def close(self):
        if self._bar is not None:
            self._bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


# --------------------------------------------------------------------------------------------
# Commands: every check comes before any work, and the output is written last
# --------------------------------------------------------------------------------------------


def _cmd_map(args) -> int:
    from repro.environments import sample_environment
    from repro.io import check_output, save_npy

    crop_px = check_map_args(args.size, args.crop_px, args.source)
    check_output(args.out)
    env = sample_environment(args.size, args.seed, args.source, crop_px)
    save_npy(args.out, env.heights)
    m = env.meta
    print(
        f"wrote {args.out}: {args.size} x {args.size} cells at {m['metres_per_cell']:g} m per cell "
        f"(crop of {m['crop_px']} px, {m['source']}), {env.n_buildings} buildings, "
        f"{100 * env.building_fraction:.1f}% building cells"
    )
    return 0


# --------------------------------------------------------------------------------------------
# Map bundles: a heights .npy and, beside it, the sidecar of repro import (then metres are spoken)
# --------------------------------------------------------------------------------------------

mount_m_arg = mount_arg("--mount-m (metres above the ground)")
top_m_arg = number(0, lo_open=True, what="--top-m (metres above the ground)")


class MapInput:
    """A height map as a command uses it: ``heights`` (domain units, clipped to the top on a
    metric map), ``meta`` (the sidecar's :class:`repro.metric.MapMeta`, None for a plain map), and
    the ``top`` and ``sensor_height`` in domain units after the metric flags are converted."""

    def __init__(self, heights, meta, top, sensor_height, clipped=0, max_range=None):
        self.heights, self.meta, self.top, self.sensor_height, self.clipped = heights, meta, top, sensor_height, clipped
        self.max_range = max_range  # domain units, None: unlimited

    def metric(self, free_volume: float, fractions) -> dict | None:
        from repro.metric import metric_summary

        if self.meta is None:
            return None
        out = metric_summary(self.meta, free_volume, fractions, self.sensor_height, self.top)
        out["clipped_to_top_cells"] = int(self.clipped)
        return out

    def volumes_text(self, free_volume: float, fraction: float) -> str:
        """``, 1.23 M m^3 of 1.40 M m^3`` on a metric map, else empty."""
        from repro.metric import volume_m3

        if self.meta is None:
            return ""
        fv = volume_m3(free_volume, self.meta)
        return f", {_m3(fv * fraction)} of {_m3(fv)}"


def _m3(v: float) -> str:
    return f"{v / 1e6:.3g} M m^3" if v >= 1e6 else f"{v:,.0f} m^3"


def distinct_outputs(heights, outputs) -> None:
    """No two outputs may be one file, and none may be the map or its sidecar (``outputs``: (flag,
    path) pairs; None paths are skipped)."""
    from pathlib import Path

    from repro.metric import sidecar_path

    seen = {Path(heights).resolve(): "the map (--heights)", sidecar_path(heights).resolve(): "the map's sidecar"}
    for flag, path in outputs:
        if path is None:
            continue
        p = Path(path).resolve()
        if p in seen:
            raise ReproError(f"{flag} {str(path)!r} is {seen[p]}; give each output its own file name")
        seen[p] = f"also {flag}"


class all_or_nothing:
    """Outputs written in the block (paths appended to the yielded list) are removed again if
    the block fails, so a failed command leaves none of them behind."""

    def __enter__(self):
        self.written = []
        return self.written

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            import os

            for p in self.written:
                try:
                    os.remove(p)
                except OSError:
                    pass
        return False


def load_map(args, anywhere: bool = False, file_params: dict | None = None) -> MapInput:
    """Read ``args.heights`` and its sidecar, and resolve the top and the sensor height: on a
    metric map from ``--top-m`` / ``--mount-m`` (defaults: the sidecar's top, a 4 m mount), else
    from ``--top`` / ``--sensor-height`` (defaults 1 and 0), else from ``file_params`` (a sensors
    file's parameters, domain units). A metric top below the tallest building clips the buildings
    to it, which changes no sight line inside the space to cover as long as every sensor stands
    below the top (street sensors with a mount under the top)."""
    from repro.io import load_heights
    from repro.metric import DEFAULT_MOUNT_M, load_meta, sidecar_path, to_units

    h = load_heights(args.heights)
    meta = load_meta(args.heights, h.shape)
    fp = file_params or {}
    max_range = _resolve_range(args, meta, h.shape, fp)
    top_d, sh_d = getattr(args, "top", None), getattr(args, "sensor_height", None)
    top_m, mount_m = getattr(args, "top_m", None), getattr(args, "mount_m", None)
    if meta is None:
        for flag, v in (("--top-m", top_m), ("--mount-m", mount_m)):
            if v is not None:
                raise ReproError(f"{flag} needs a map in metres: {str(args.heights)!r} has no sidecar "
                                 f"{str(sidecar_path(args.heights))!r} (repro import writes one); on a plain map "
                                 f"use {'--top' if flag == '--top-m' else '--sensor-height'} in domain units")
        top = top_d if top_d is not None else fp.get("top", 1.0)
        sh = sh_d if sh_d is not None else fp.get("sensor_height", 0.0)
        return MapInput(h, None, top, sh, max_range=max_range)
    for flag, v, alt in (("--top", top_d, "--top-m"), ("--sensor-height", sh_d, "--mount-m")):
        if v is not None:
            raise ReproError(f"{str(args.heights)!r} is a map in metres (its sidecar {str(sidecar_path(args.heights))!r}); "
                             f"give {alt} in metres instead of {flag}")
    top = float(to_units(top_m, meta)) if top_m is not None else fp.get("top", float(to_units(meta.top_m, meta)))
    top = float(np.float32(top))  # the .npy holds float32 heights clipped to float32(top)
    if isinstance(mount_m, dict):
        sh = {kind: float(to_units(v, meta)) for kind, v in mount_m.items()}
    else:
        sh = float(to_units(mount_m, meta)) if mount_m is not None else fp.get(
            "sensor_height", float(to_units(DEFAULT_MOUNT_M, meta)))
    top32 = np.float32(top)
    clipped = int(np.sum(h > top32))
    if clipped:
        if anywhere:
            raise ReproError(f"--top-m {top_m if top_m is not None else meta.top_m:g} is below the tallest building "
                             f"({float(np.max(h)) * meta.m_per_unit:.1f} m), which would move a sensor on a roof (--anywhere, or "
                             "repro viewshed); give a --top-m at least that tall")
        # the mounts that stand on the street (rooftop ones are refused with a clipped top anyway)
        hi = (max(sh.values()) if anywhere else sh.get("street", sh.get("roof"))) if isinstance(sh, dict) else sh
        if hi > top:
            raise ReproError(f"the mount ({hi * meta.m_per_unit:g} m) is above the top ({top * meta.m_per_unit:g} m); "
                             "raise --top-m or lower --mount-m")
        h = np.minimum(h, np.float64(top32))
    return MapInput(h, meta, top, sh, clipped, max_range)


def _resolve_range(args, meta, shape, fp: dict):
    """The sensors' range in domain units (None: unlimited) from ``--max-range`` (cells) or
    ``--max-range-m`` (metres, metric maps), else a sensors file's ``parameters.max_range``."""
    from repro.metric import to_units

    cells, metres = getattr(args, "max_range", None), getattr(args, "max_range_m", None)
    if cells is not None and metres is not None:
        raise ReproError("give the range once: --max-range in cells or --max-range-m in metres")
    if metres is not None:
        if meta is None:
            raise ReproError(f"--max-range-m needs a map in metres: {str(args.heights)!r} has no sidecar (repro import "
                             "writes one); on a plain map give --max-range in cells")
        return float(to_units(metres, meta))
    if cells is not None:
        return float(cells) / max(int(shape[0]), int(shape[1]))  # cells x dx, dx = 1 / max(M, N)
    return fp.get("max_range")


def _cmd_import(args) -> int:
    from repro import cities
    from repro.io import check_output
    from repro.metric import save_bundle, sidecar_path

    out = check_output(args.out)
    if out.suffix.lower() != ".npy":
        raise ReproError(f"--out {args.out!r} must end in .npy (the heights; the sidecar goes beside it as .json)")
    side = check_output(sidecar_path(out), "sidecar")
    if args.geotiff is not None:
        check_output(args.geotiff, "--geotiff")
        from pathlib import Path

        if Path(args.geotiff).resolve() in (out.resolve(), side.resolve()):
            raise ReproError(f"--geotiff {args.geotiff!r} is the bundle's own file; give it its own name")
    heights_m, facts = cities.import_map(
        args.source, bbox=args.bbox, cell_m=args.cell_m, height_column=args.height_column, layer=args.layer,
        dtm=args.dtm, storey_m=args.storey_m, default_height_m=args.default_height_m, crs=args.crs)
    meta = cities.bundle_meta(heights_m, facts, args.top_m)
    h = np.minimum(heights_m, meta.top_m)
    if not np.any(h <= 0):
        raise ReproError("the imported map has no ground cell (every cell under a building or surface); choose a larger "
                         "--bbox")
    with all_or_nothing() as written:
        written += [out, side]  # a bundle is whole or gone
        save_bundle(out, heights_m, meta)
        if args.geotiff is not None:
            from repro.georef import write_heights_tif

            write_heights_tif(args.geotiff, h, meta)
    M, N = meta.shape
    src = ", ".join(v for v in (facts["source"]["file"], meta.attribution, meta.licence) if v)
    bld = f"{meta.n_buildings} buildings, " if meta.n_buildings is not None else ""
    clipped = meta.heights.get("clipped_to_top_cells", 0)
    print(
        f"wrote {out} and {side.name}: {M} x {N} cells at {meta.cell_m:g} m per cell in {meta.crs or 'its CRS'} ({src}); "
        f"{bld}{100 * float(np.mean(heights_m > 0)):.1f}% building cells, heights up to {float(heights_m.max()):.1f} m, "
        f"top {meta.top_m:g} m{f' ({clipped} cells clipped to it)' if clipped else ''}; 1 domain unit = "
        f"{meta.m_per_unit:g} m" + (f"; wrote {args.geotiff}" if args.geotiff else "")
    )
    return 0


def _cmd_viewshed(args) -> int:
    from repro import coverage as cv
    from repro.io import check_output, save_npy
    from repro.visibility import viewshed

    check_output(args.out)
    distinct_outputs(args.heights, [("--out", args.out), ("--raster", args.raster)])
    if args.raster is not None:
        check_output(args.raster, "--raster")
    mp = load_map(args, anywhere=True)
    h = mp.heights
    if args.raster is not None and (mp.meta is None or not mp.meta.georeferenced):
        raise ReproError(f"--raster needs a georeferenced map: {str(args.heights)!r} has no sidecar from repro import")
    top = float(cv.check_top(h, mp.top))
    fv = cv.free_volume(h, top)
    from repro.visibility import _as_sensor

    _as_sensor(h, args.sensor)  # on the map, before its kind of place is looked up
    g = viewshed(h, args.sensor, float(np.atleast_1d(mount_for(mp.sensor_height, h, [args.sensor]))[0]),
                 model=args.model, max_range=mp.max_range)
    seen = cv.cell_area(h.shape) * float(np.sum(top - np.minimum(g, top)))
    save_npy(args.out, g)
    if args.raster is not None:
        from repro.georef import write_raster
        from repro.metric import to_metres

        gm = to_metres(g, mp.meta)
        gm[~np.isfinite(gm)] = np.nan  # out of range: nodata
        write_raster(args.raster, gm[None].astype(np.float32), mp.meta,
                     [f"lowest visible height (m above street level) from sensor {args.sensor[0]},{args.sensor[1]}"])
    print(
        f"wrote {args.out}: g of sensor {args.sensor[0]},{args.sensor[1]} ({args.model}); it sees "
        f"{100 * seen / fv:.1f}% of the free volume{mp.volumes_text(fv, seen / fv)}"
        + (f"; wrote {args.raster} (metres)" if args.raster else "")
    )
    return 0


def _is_number(v) -> bool:
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:  # an int beyond float's range
        return False


def _file_parameters(meta: dict, path) -> dict:
    """The ``parameters`` of a sensors file (a ``repro place`` result) that ``coverage`` reuses,
    checked: k, weights, top, sensor_height, candidates. A malformed one is an error naming the
    file and the key."""
    if "parameters" not in meta:
        return {}
    params = meta["parameters"]
    where = f"in {str(path)!r}"
    if not isinstance(params, dict):
        raise ReproError(f"'parameters' {where} must be a JSON object, got {type(params).__name__}")
    out = {}
    if "k" in params:
        k = params["k"]
        if not (_is_number(k) and k == int(k) and 1 <= k <= MAX_K):
            raise ReproError(f"'parameters.k' {where} must be a whole number in 1..{MAX_K}, got {k!r}"[:200])
        out["k"] = int(k)
    if "weights" in params:
        w = params["weights"]
        if not (isinstance(w, list) and w and all(_is_number(v) and v >= 0 for v in w)):
            raise ReproError(f"'parameters.weights' {where} must be a list of finite numbers >= 0, got {w!r}"[:200])
        if "k" in out and len(w) != out["k"]:
            raise ReproError(f"'parameters.weights' {where} has {len(w)} weights but 'parameters.k' is {out['k']}")
        out["weights"] = [float(v) for v in w]
    if "top" in params:
        t = params["top"]
        if not (_is_number(t) and t > 0):
            raise ReproError(f"'parameters.top' {where} must be a finite number > 0, got {t!r}"[:200])
        out["top"] = float(t)
    if "sensor_height" in params:
        sh = params["sensor_height"]
        per_kind = isinstance(sh, dict) and sh and set(sh) <= {"street", "roof"} and all(
            _is_number(v) and v >= 0 for v in sh.values())
        if not (per_kind or (_is_number(sh) and sh >= 0)):
            raise ReproError(f"'parameters.sensor_height' {where} must be a finite number >= 0 or "
                             f"{{\"street\": s, \"roof\": r}}, got {sh!r}"[:200])
        out["sensor_height"] = {k: float(v) for k, v in sh.items()} if per_kind else float(sh)
    if "max_range" in params:
        mr = params["max_range"]
        if not (_is_number(mr) and mr > 0):
            raise ReproError(f"'parameters.max_range' {where} must be a finite number > 0, got {mr!r}"[:200])
        out["max_range"] = float(mr)
    if "candidates" in params:
        c = params["candidates"]
        if c not in ("street", "anywhere", "mask"):
            raise ReproError(f"'parameters.candidates' {where} must be 'street', 'anywhere' or 'mask', got {c!r}"[:200])
        out["candidates"] = c
    return out


def _cmd_coverage(args) -> int:
    from repro import coverage as cv
    from repro.io import check_output, load_sensors
    from repro.visibility import candidate_cells, total_viewshed

    if args.raster is not None:
        distinct_outputs(args.heights, [("--raster", args.raster)])
        check_output(args.raster, "--raster")
    if args.candidates is not None and args.anywhere:
        raise ReproError("give --candidates MASK or --anywhere (every cell), not both")
    if args.sensors:
        sensors, meta = load_sensors(args.sensors)
        fp = _file_parameters(meta, args.sensors)
        if "fixed_sensors" in meta:  # a result with existing sensors: its coverage is that of the union
            fx = meta["fixed_sensors"]
            if not (isinstance(fx, list) and all(isinstance(c, list) and len(c) == 2 and all(
                    _is_number(v) and v == int(v) and abs(v) < 2**62 for v in c) for c in fx)):
                raise ReproError(f"'fixed_sensors' in {str(args.sensors)!r} must be a list of integer [row, col] pairs")
            sensors = np.concatenate([np.asarray(fx, dtype=np.int64).reshape(-1, 2), sensors])
    else:
        sensors, fp, meta = np.zeros((0, 2), dtype=np.int64), {}, {}
    where = "anywhere" if args.anywhere else ("mask" if args.candidates is not None else fp.get("candidates", "street"))
    unknown_mask = where == "mask" and args.candidates is None
    if unknown_mask:  # the result does not hold the mask: the ceiling over the streets, the sensors as they are
        where = "street"
        print(f"repro: warning: the sensors in {str(args.sensors)!r} were placed among a --candidates mask; pass the "
              "same --candidates for their ceiling (this one is over the street cells)", file=sys.stderr)
    mp = load_map(args, anywhere=where == "anywhere", file_params=fp)
    h = mp.heights
    if args.raster is not None and (mp.meta is None or not mp.meta.georeferenced):
        raise ReproError(f"--raster needs a georeferenced map: {str(args.heights)!r} has no sidecar from repro import")
    mask, region = _masks(args, mp)
    if region is None and isinstance(meta, dict) and "region_cells" in meta.get("parameters", {}):
        print(f"repro: warning: the sensors in {str(args.sensors)!r} were placed for a region of "
              f"{meta['parameters']['region_cells']} cells; pass the same --region to count it (this is the whole map)",
              file=sys.stderr)
    file_k = fp.get("k", len(fp["weights"]) if "weights" in fp else None)
    k = args.k if args.k is not None else (file_k or 3)
    if args.weights is not None:
        weights = args.weights
    elif "weights" in fp and k == file_k:
        weights = fp["weights"]
    else:  # no weights given, or the file's are for another k: the paper's for this k
        weights = cv.default_weights(k)
    weights = cv.check_weights(weights, k)
    sh = mp.sensor_height
    top = float(cv.check_top(h, mp.top))
    fv = cv.free_volume(h, top, region)
    cand = np.argwhere(mask).astype(np.int64) if mask is not None else candidate_cells(h, where)
    M, N = h.shape
    warnings = []
    for r, c in sensors:
        if not (0 <= r < M and 0 <= c < N):
            raise ReproError(f"sensor ({r}, {c}) in {str(args.sensors)!r} is not inside the {M} x {N} map "
                             f"(rows 0..{M - 1}, columns 0..{N - 1})")
    if len(sensors):
        _, first = np.unique(sensors, axis=0, return_index=True)
        if len(first) < len(sensors):
            warnings.append(f"{len(sensors) - len(first)} repeated sensor location(s) in {str(args.sensors)!r} "
                            "counted once (a sensor set has each location once)")
            sensors = sensors[np.sort(first)]
    if mask is not None:
        out_of = [(int(r), int(c)) for r, c in sensors if not mask[r, c]]
        if out_of:
            r, c = out_of[0]
            more = f" (and {len(out_of) - 1} more)" if len(out_of) > 1 else ""
            raise ReproError(f"sensor ({r}, {c}) in {str(args.sensors)!r} is outside --candidates "
                             f"{str(args.candidates)!r}{more}; pass the mask the sensors were placed with")
    if where == "street" and not unknown_mask:
        on_roof = [(int(r), int(c)) for r, c in sensors if h[r, c] > 0]
        if on_roof:
            r, c = on_roof[0]
            more = f" (and {len(on_roof) - 1} more)" if len(on_roof) > 1 else ""
            raise ReproError(f"sensor ({r}, {c}) in {str(args.sensors)!r} stands on a building (height "
                             f"{h[r, c]:g}){more}, not a street cell; pass --anywhere to allow rooftop sensors")
    for w in warnings:
        print(f"repro: warning: {w}", file=sys.stderr)
    psi = cv.psi_of(total_viewshed(h, sensors, mount_for(sh, h, sensors), max_range=mp.max_range), k, top,
                    shape=h.shape)
    ceiling = cv.ceiling_psi(h, cand, k, top, mount_for(sh, h, cand), max_range=mp.max_range)
    if region is not None:  # outside the region nothing counts: Psi there is the surface (see GainState)
        out_reg = ~region
        psi[:, out_reg] = h.astype(np.float32)[out_reg]
    frac = cv.order_volumes(psi, top, region) / fv
    ceil = cv.order_volumes(ceiling, top, region) / fv
    out = {
        "n_sensors": int(len(sensors)),
        "k": int(k),
        "coverage": [float(v) for v in frac],
        "ceiling": [float(v) for v in ceil],
        "coverage_of_ceiling": [float(a / b) if b > 0 else 0.0 for a, b in zip(frac, ceil)],
        "f_k": float(np.dot(weights, cv.order_volumes(psi, top, region))),
        "weights": [float(w) for w in weights],
        "free_volume": fv,
        "top": float(top),
        "sensor_height": sh if isinstance(sh, dict) else float(sh),
        "candidates": where,
    }
    if mp.max_range is not None:
        out["max_range"] = mp.max_range
    if region is not None:
        out["region_cells"] = int(region.sum())
    metric = mp.metric(fv, frac)
    if metric is not None:
        metric["ceiling_m3"] = [metric["free_volume_m3"] * float(v) for v in ceil]
        out["metric"] = metric
    if args.raster is not None:
        from repro.georef import coverage_bands, pedestrian_counts, write_raster
        from repro.metric import to_units

        bands = coverage_bands(h, psi, top)
        if region is not None:
            bands[:, ~region] = np.nan  # outside the region nothing is counted
        ped = float(to_units(args.pedestrian_m, mp.meta))
        counts = pedestrian_counts(h, sensors, mount_for(sh, h, sensors), ped, max_range=mp.max_range).astype(np.float32)
        desc = [f"fraction of the column's free space seen by >= {i} sensor{'s' if i > 1 else ''}" for i in range(1, k + 1)]
        desc.append(f"sensors that see {args.pedestrian_m:g} m above the surface")
        write_raster(args.raster, np.concatenate([bands, counts[None]]).astype(np.float32), mp.meta, desc)
        out["raster"] = {"path": str(args.raster), "bands": desc, "pedestrian_m": args.pedestrian_m}
    print(json.dumps(out))
    return 0


def _masks(args, mp):
    """``--candidates`` and ``--region`` read onto the map's grid (None where not given); a
    candidate mask that lets a sensor stand on a building clipped to the top is refused, as
    --anywhere is."""
    from repro.constraints import read_mask

    shape = mp.heights.shape
    mask = None if getattr(args, "candidates", None) is None else read_mask(args.candidates, shape, mp.meta, "--candidates")
    region = None if getattr(args, "region", None) is None else read_mask(args.region, shape, mp.meta, "--region")
    if mask is not None and mp.clipped and np.any(mask & (mp.heights > 0)):
        raise ReproError(f"--top-m is below the tallest building, which would move a sensor on a roof that "
                         f"--candidates {str(args.candidates)!r} allows; give a --top-m at least as tall as the buildings")
    return mask, region


def _cmd_place(args) -> int:
    import warnings

    from tqdm import tqdm

    from repro import coverage as cv
    from repro.io import check_output, save_json
    from repro.placement import Problem, place

    if (args.method == "surrogate") != (args.model is not None):
        raise ReproError("--method surrogate needs --model PATH (a model.pt from python -m repro.surrogate train)"
                         if args.model is None else "--model is only used with --method surrogate")
    check_output(args.out)
    from pathlib import Path

    from repro.metric import sidecar_path

    exports = [(fmt, getattr(args, fmt)) for fmt in ("geojson", "gpkg", "csv") if getattr(args, fmt) is not None]
    distinct_outputs(args.heights, [("--out", args.out)] + [(f"--{f}", p) for f, p in exports])
    for fmt, path in exports:
        check_output(path, f"--{fmt}")
    if args.candidates is not None and args.anywhere:
        raise ReproError("give --candidates MASK or --anywhere (every cell), not both")
    if args.method == "surrogate" and (args.region is not None or isinstance(args.mount_m or args.sensor_height, dict)):
        raise ReproError("--method surrogate takes neither --region nor a mount per kind of place (the networks were "
                         "trained without them); use --method lazy")
    mp = load_map(args, anywhere=args.anywhere)
    h = mp.heights
    mask, region = _masks(args, mp)
    fixed = None
    if args.fixed is not None:
        from repro.constraints import read_fixed

        fixed, dup = read_fixed(args.fixed, h.shape, mp.meta, "--fixed")
        if dup:
            print(f"repro: warning: {dup} repeated fixed sensor cell(s) in {args.fixed!r} counted once", file=sys.stderr)
        allowed = mask if mask is not None else (np.ones(h.shape, dtype=bool) if args.anywhere else h == 0)
        off = [j for j, (r, c) in enumerate(fixed) if not allowed[r, c]]
        if off:
            r, c = fixed[off[0]]
            more = f" (and {len(off) - 1} more)" if len(off) > 1 else ""
            why = "outside --candidates" if mask is not None else "on a building (height > 0), not a street cell"
            fix = "add it to --candidates" if mask is not None else "pass --anywhere to allow rooftop sensors"
            raise ReproError(f"--fixed {args.fixed!r}: sensor {off[0] + 1} at row {r}, col {c} stands {why}{more}; {fix}")
        if args.budget is not None and args.budget < len(fixed):
            raise ReproError(f"--budget {args.budget} is below the {len(fixed)} fixed sensors in {args.fixed!r} it "
                             f"includes; give a --budget of at least {len(fixed)}")
    if exports and (mp.meta is None or not mp.meta.georeferenced):
        raise ReproError(f"--{exports[0][0]} needs a georeferenced map: {str(args.heights)!r} has no sidecar "
                         "from repro import (a plain map has no coordinates)")
    cv.check_top(h, mp.top)
    fv = cv.free_volume(h, mp.top, region)
    weights = cv.check_weights(args.weights if args.weights is not None else cv.default_weights(args.k), args.k)
    net = None
    if args.model is not None:
        from repro.io import input_file
        from repro.surrogate.infer import load_model

        input_file(args.model, "model file")
        check_device(args.device)
        net = load_model(args.model, args.device)
        if net.k != args.k:
            raise ReproError(f"the network {str(args.model)!r} was trained for order {net.k}; run with --k {net.k}")
        same = len(weights) == len(net.label_weights) and np.allclose(weights, net.label_weights)
        if args.gain == "G" and not same:
            raise ReproError(f"the network's G channel is for weights {list(net.label_weights)}; use --gain V for "
                             f"weights {list(weights)}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem = Problem.build(
            h, args.k, args.weights, mp.top, mp.sensor_height,
            "anywhere" if args.anywhere else ("mask" if mask is not None else "street"), candidates=mask,
            # the surrogate sweeps only the sensors it places: no table unless asked for
            table=(False if net is not None else None) if args.memory == "auto" else args.memory == "table",
            max_table_gib=args.max_table_gib, max_range=mp.max_range, region=region, fixed=fixed,
        )
    for w in caught:
        print(f"repro: warning: {w.message}", file=sys.stderr)
    target = args.target if args.target is not None else (1.0 if args.budget is not None else 0.9)
    if args.target_of == "ceiling":  # a fraction of what the candidates can see at best
        target = float(target * problem.ceiling[-1])
        if not target > 0:
            raise ReproError("the candidates see nothing of the free volume (their ceiling is 0); --target-of ceiling "
                             "has no target to reach")
    kwargs = {"target": target, "max_sensors": args.max_sensors, "seed": args.seed, "budget": args.budget}
    if args.method != "random":
        kwargs["eps"] = args.eps
    if args.method == "stochastic":
        kwargs["sample_eps"] = args.sample_eps
    if net is not None:
        kwargs.update(model=net, gain=args.gain)
    total = args.max_sensors if args.budget is None else args.budget - len(problem.fixed)
    with tqdm(total=total, desc=f"{args.method} placement", unit="sensor", disable=args.quiet or None,
              file=sys.stderr, leave=False) as bar:
        if net is not None:  # the network greedy is called directly (repro.placement knows no network)
            from repro.surrogate.greedy import surrogate_greedy

            result = place(problem, surrogate_greedy, progress=bar, **kwargs)
        else:
            result = place(problem, args.method, progress=bar, **kwargs)
    out = result.to_dict()
    if args.target_of == "ceiling":
        out["parameters"]["target_of_ceiling"] = args.target if args.target is not None else (
            1.0 if args.budget is not None else 0.9)
    out["map"] = {"path": str(args.heights), "shape": list(h.shape)}
    final = result.final()
    metric = mp.metric(fv, final)
    if metric is not None:
        metric["ceiling_m3"] = [metric["free_volume_m3"] * float(v) for v in problem.ceiling]
        out["metric"] = metric
        from repro.metric import sidecar_path

        out["map"]["sidecar"] = str(sidecar_path(args.heights))
    table = None
    if exports:
        from repro.georef import sensor_table, write_sensors

        # the fixed sensors first (fixed = True, their coverage and gains as each was added), then the new
        fcov, fgain = problem.fixed_steps()
        cells = np.asarray(result.fixed_sensors + result.sensors, dtype=np.int64).reshape(-1, 2)
        table = sensor_table(mp.meta, cells, mount_for(mp.sensor_height, h, cells),
                             np.asarray(fgain + result.gains, dtype=np.float64),
                             np.asarray(fcov + result.coverage, dtype=np.float64).reshape(-1, problem.k),
                             fixed=np.arange(len(cells)) < len(fcov), heights_units=h)
    with all_or_nothing() as written:
        for fmt, path in exports:
            write_sensors(path, table, mp.meta, fmt)
            written.append(path)
        save_json(args.out, out)
    k = problem.k
    ceil = problem.ceiling[-1]
    of_ceiling = 100 * final[-1] / ceil if ceil > 0 else 0.0
    also = "".join(f", {path}" for _, path in exports)
    beside = f" beside {len(result.fixed_sensors)} fixed" if result.fixed_sensors else ""
    where = {"mask": "allowed", "anywhere": "anywhere"}.get(problem.where, problem.where)
    space = "of the region's free volume" if region is not None else "of the free volume"
    print(
        f"placed {result.n_sensors} sensors{beside} ({args.method}): order-{k} coverage {100 * final[-1]:.1f}% {space}"
        f"{mp.volumes_text(fv, final[-1])} ({of_ceiling:.1f}% of the {100 * ceil:.1f}% that {where} "
        f"sensors can reach); stopped: {result.stop_reason}; wrote {args.out}{also}"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="repro",
        description="Multiple-coverage sensor placement on urban height maps (Taus & Tsai, reproduced).",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    m = sub.add_parser("map", help="sample a height map (synthetic or from footprint masks) into a .npy")
    m.add_argument("--size", type=_positive_int, default=128,
                   help="cells per side M (default 128; synthetic: 16..1024 with the default crop, else 2..4096)")
    m.add_argument("--seed", type=seed_arg, default=0, help="random seed, a whole number >= 0 (default 0)")
    m.add_argument(
        "--source", default="synthetic",
        help="'synthetic' (default), 'masks:DIR' (PNG/TIFF masks, 1 m per pixel) or 'osm:SPEC' (real footprints "
             "rasterized at 1 m: comma-separated .osm.pbf / GeoJSON / GeoPackage files or the bundled helsinki, "
             "kotka, bubenec; e.g. osm:helsinki,kotka)"
    )
    m.add_argument("--crop-px", type=_positive_int, default=None,
                   help="source pixels per side, a multiple of --size (default 2 x size; synthetic: 32..2048)")
    m.add_argument("--out", required=True, help="output .npy height map")
    m.set_defaults(func=_cmd_map)

    im = sub.add_parser("import", help="a real city (OSM .osm.pbf, footprints, GeoTIFF surface model) into a map bundle")
    im.add_argument("source", metavar="SOURCE",
                    help="an .osm.pbf extract, footprints (.geojson, .gpkg, .shp), a GeoTIFF DSM, or bundled:helsinki, "
                         "bundled:kotka, bundled:bubenec (data that installs with the packages)")
    im.add_argument("--bbox", type=_bbox_arg, default=None, help="W,S,E,N in degrees (lon/lat, WGS84); default: the whole file")
    im.add_argument("--cell-m", type=number(0, lo_open=True, what="--cell-m"), default=None,
                    help="cell size in metres (default 2 for footprints; a raster's own cell size)")
    im.add_argument("--height-column", default=None, help="footprints: the column of heights in metres")
    im.add_argument("--layer", default=None, help="footprints: the layer of a multi-layer file (GeoPackage)")
    im.add_argument("--dtm", default=None, help="surface models: a DTM on the DSM's grid (heights = DSM - DTM)")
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
    v.add_argument("--heights", required=True, help="2D .npy height map")
    v.add_argument("--sensor", required=True, type=_sensor_arg, help="sensor cell ROW,COL")
    v.add_argument("--sensor-height", type=sensor_height_arg, default=None,
                   help="height above the cell's top, domain units (default 0; plain maps)")
    v.add_argument("--model", choices=["sweep", "r3"], default="sweep", help="sweep (GDAL-exact, default) or r3")
    v.add_argument("--top", type=top_arg, default=None, help="domain top (default 1; plain maps)")
    _metric_args(v)
    v.add_argument("--raster", default=None, help="also write g in metres as a GeoTIFF in the map's CRS (metric maps)")
    v.add_argument("--out", required=True, help="output .npy")
    v.set_defaults(func=_cmd_viewshed)

    from repro.placement import CLI_METHODS

    pl = sub.add_parser("place", help="place sensors for order-k coverage; writes a result JSON")
    pl.add_argument("--heights", required=True, help="2D .npy height map")
    pl.add_argument("--k", type=k_arg, default=3, help="order of coverage (default 3)")
    pl.add_argument("--target", type=target_arg, default=None,
                    help="order-k coverage to reach, in (0, 1] (default 0.9; with --budget, 1)")
    pl.add_argument("--target-of", choices=["free", "ceiling"], default="free",
                    help="--target as a fraction of the free volume (default), or of the ceiling: what the "
                         "candidates can see at best (0.9 of the ceiling)")
    pl.add_argument("--method", choices=CLI_METHODS, default="lazy",
                    help="greedy (Algorithm 1, brute force), lazy (the same sensors, faster; default), "
                         "stochastic, parallel (Algorithm 2), random, surrogate (Algorithm 1 choosing by a "
                         "trained network, --model)")
    pl.add_argument("--eps", type=eps_arg, default=0.01, help="choose among gains >= (1 - eps) max (default 0.01)")
    pl.add_argument("--weights", type=_weights_arg, default=None, help="w_1..w_k (default 1,1/2,1/4,...)")
    pl.add_argument("--max-sensors", type=_positive_int, default=200, help="stop after this many (default 200)")
    pl.add_argument("--seed", type=seed_arg, default=0, help="random seed, a whole number >= 0 (default 0)")
    pl.add_argument("--anywhere", action="store_true", help="sensors on any cell, rooftops included (default: streets)")
    pl.add_argument("--candidates", default=None, metavar="MASK",
                    help="where a sensor may be mounted: a .npy or GeoTIFF mask on the map's grid, or footprints "
                         "(GeoJSON, GeoPackage, Shapefile) of allowed places (default: the street cells)")
    pl.add_argument("--region", default=None, metavar="MASK",
                    help="count only the free space above these cells (a .npy, GeoTIFF or vector mask, like "
                         "--candidates): V_free, coverage and gains restricted to it")
    pl.add_argument("--fixed", default=None, metavar="FILE",
                    help="existing sensors, kept: a repro place result, a .npy of [row, col], a CSV (row,col | x,y | "
                         "lon,lat) or points (GeoJSON, GeoPackage, Shapefile); each must stand on a candidate cell")
    pl.add_argument("--budget", type=whole_number(0, what="--budget (sensors in all, fixed included)"), default=None,
                    help="place this many sensors in all, fixed ones included, for the best order-k coverage "
                         "(instead of the fewest for --target; --max-sensors does not apply)")
    pl.add_argument("--sensor-height", type=sensor_height_arg, default=None,
                    help="sensor height above its cell, domain units (default 0; plain maps)")
    pl.add_argument("--top", type=top_arg, default=None, help="domain top (default 1; plain maps)")
    _metric_args(pl)
    pl.add_argument("--geojson", default=None, help="also write the sensors as GeoJSON points in lon/lat (metric maps)")
    pl.add_argument("--gpkg", default=None, help="also write the sensors as a GeoPackage in the map's CRS (metric maps)")
    pl.add_argument("--csv", default=None, help="also write the sensors as CSV: x, y in the map's CRS and lon, lat")
    pl.add_argument("--sample-eps", type=number(0, 1, True, True, what="sample eps"), default=0.01,
                    help="stochastic: sample ln(1/eps') n/K candidates")
    pl.add_argument("--memory", choices=["auto", "table", "streamed"], default="auto",
                    help="keep every viewshed in memory (table) or sweep on demand (streamed); auto: table if it fits")
    pl.add_argument("--max-memory-gib", "--max-table-gib", dest="max_table_gib",
                    type=number(0, what="--max-memory-gib (max table GiB)", float32=False), default=4.0,
                    help="memory for viewsheds (default 4 GiB): auto keeps the table if it fits; streamed keeps as "
                         "many candidates' windows (their range's square, or the map) as fit (--max-table-gib: the same)")
    pl.add_argument("--model", default=None, help="surrogate: a trained network (model.pt)")
    pl.add_argument("--gain", choices=["auto", "G", "V"], default="auto",
                    help="surrogate: the network's G channel, or its V_i recombined with --weights (auto: G when "
                         "the weights are the training ones)")
    pl.add_argument("--device", type=device_arg, default="auto",
                    help="surrogate: torch device, auto (GPU if any), cpu, cuda or cuda:N")
    pl.add_argument("--quiet", action="store_true", help="no progress bar")
    pl.add_argument("--out", required=True, help="output result JSON")
    pl.set_defaults(func=_cmd_place)

    c = sub.add_parser("coverage", help="order-1..k coverage of a sensor set, and the ceiling, as JSON")
    c.add_argument("--heights", required=True, help="2D .npy height map")
    c.add_argument(
        "--sensors", default=None, help="JSON with 'sensors': [[row, col], ...] (e.g. repro place output); none: ceiling only"
    )
    c.add_argument("--k", type=k_arg, default=None, help="order of coverage (default: the file's, else 3)")
    c.add_argument("--weights", type=_weights_arg, default=None, help="w_1..w_k for f_k (default 1,1/2,1/4,...)")
    c.add_argument("--top", type=top_arg, default=None, help="domain top (default: the file's, else 1; plain maps)")
    c.add_argument("--sensor-height", type=sensor_height_arg, default=None,
                   help="sensor height, domain units (default: the file's, else 0; plain maps)")
    _metric_args(c, "the file's, else ")
    c.add_argument("--raster", default=None,
                   help="also write a GeoTIFF in the map's CRS: band i = fraction of each column's free space seen by "
                        ">= i sensors (i = 1..k), band k+1 = sensors that see --pedestrian-m above the surface")
    c.add_argument("--pedestrian-m", type=number(0, what="--pedestrian-m"), default=1.5,
                   help="the height above the street or roof at which --raster counts sensors (default 1.5 m)")
    c.add_argument("--anywhere", action="store_true", help="ceiling over all cells, not only streets")
    c.add_argument("--candidates", default=None, metavar="MASK",
                   help="the ceiling over these cells (a .npy, GeoTIFF or vector mask; as repro place --candidates)")
    c.add_argument("--region", default=None, metavar="MASK",
                   help="count only the free space above these cells (as repro place --region)")
    c.set_defaults(func=_cmd_coverage)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parse_args(parser, argv)
    try:
        return args.func(args)
    except (ReproError, OSError, MemoryError) as err:
        print(error_line("repro", err), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("repro: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
