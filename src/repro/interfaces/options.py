"""The command line's vocabulary: argument types, every shared option declared once, the parser.

An option several commands take (``--k``, ``--eps``, ``--target``, ``--max-range-m``, ...) is
declared once in :data:`OPTIONS` and added to each command by name (:func:`add`), so a new option
is written once and shows in every command that should have it. Parsers never take an abbreviated
flag (``--budg`` is not ``--budget``), and a mistyped flag answers with that subcommand's usage.
A bad value is an argparse error (usage, then one ``error:`` line, exit 2).
"""

from __future__ import annotations

import argparse
import re
import sys

import numpy as np

from repro.base.errors import ReproError, error_line
from repro.city.design import MAX_K
from repro.maps.environments import check_map_scale, check_source

# --------------------------------------------------------------------------------------------
# Argument types
# --------------------------------------------------------------------------------------------

def sensor_arg(text: str) -> tuple[int, int]:
    try:
        r, c = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a sensor is ROW,COL (two integers), got {text!r}") from None
    return r, c


def weights_arg(text: str) -> list[float]:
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


positive_int = whole_number(1)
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


sensor_height_arg = mount_arg("sensor height")


def bbox_arg(text: str) -> tuple[float, float, float, float]:
    try:
        w, s, e, n = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a bbox is W,S,E,N: four numbers in degrees (lon/lat), got {text!r}") from None
    if not all(np.isfinite(v) for v in (w, s, e, n)) or not (-180 <= w < e <= 180 and -90 <= s < n <= 90):
        hint = ""
        if all(np.isfinite(v) for v in (w, s, e, n)):
            if -180 <= s < n <= 180 and -90 <= w < e <= 90 and not (-90 <= s < n <= 90):
                hint = " (did you give lat,lon? --bbox is lon,lat,lon,lat)"
            elif w > e and -180 <= e and w <= 180 and -90 <= s < n <= 90:
                hint = (" (W > E: across the antimeridian? give no --bbox, for the data's own extent, or split the "
                        "area at longitude 180)")
        raise argparse.ArgumentTypeError(f"a bbox is W,S,E,N in degrees with W < E, S < N, lon in -180..180 and lat in "
                                         f"-90..90, got {text!r}{hint}")
    return w, s, e, n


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
    if not re.fullmatch(r"auto|cpu|cuda(:[0-9]+)?", text):
        raise argparse.ArgumentTypeError(f"a device is auto, cpu, cuda or cuda:N, got {text!r}")
    return text


def check_map_args(size: int, crop_px: int | None, source: str) -> int:
    """The checks of ``--size``, ``--crop-px`` and ``--source`` (named so); returns crop_px."""
    check_source(source)
    return check_map_scale(size, crop_px, source, names=("--size", "--crop-px"))


mount_m_arg = mount_arg("--mount-m (metres above the ground)")
top_m_arg = number(0, lo_open=True, what="--top-m (metres above the ground)")
range_arg = number(0, lo_open=True, what="--max-range (cells)", float32=False)
range_m_arg = number(0, lo_open=True, what="--max-range-m (metres)", float32=False)
memory_arg = number(0, what="--max-memory-gib (max table GiB)", float32=False)
fov_arg = number(0, 360, lo_open=True, what="--fov-deg (degrees)", float32=False)
azimuth_arg = number(what="--azimuth-deg (degrees clockwise from north)", float32=False)
azimuths_arg = whole_number(1, 360, what="--azimuths (orientations per place)")


# --------------------------------------------------------------------------------------------
# Options shared by several commands: declared once, added by name
# --------------------------------------------------------------------------------------------

OPTIONS: dict[str, dict] = {
    "--heights": dict(required=True, help="the map: a 2D .npy height map, with its sidecar (repro import) for metres"),
    "--k": dict(type=k_arg, default=3, help="order of coverage (default 3)"),
    "--weights": dict(type=weights_arg, default=None, help="w_1..w_k (default 1,1/2,1/4,...)"),
    "--target": dict(type=target_arg, default=None, help="order-k coverage to reach, in (0, 1] (default 0.9; with "
                                                          "--budget, 1)"),
    "--target-of": dict(choices=["free", "ceiling"], default="free",
                        help="--target as a fraction of the free volume (default), or of the ceiling: what the "
                             "candidates can see at best"),
    "--eps": dict(type=eps_arg, default=0.01, help="choose among gains >= (1 - eps) max (default 0.01)"),
    "--seed": dict(type=seed_arg, default=0, help="random seed, a whole number >= 0 (default 0)"),
    "--max-sensors": dict(type=positive_int, default=200, help="stop after this many (default 200)"),
    "--anywhere": dict(action="store_true", help="sensors on any cell, rooftops included (default: streets)"),
    "--candidates": dict(default=None, metavar="MASK",
                         help="where a sensor may be mounted: a .npy or GeoTIFF mask on the map's grid, or footprints "
                              "(GeoJSON, GeoPackage, Shapefile) of allowed places (default: the street cells)"),
    "--region": dict(default=None, metavar="MASK",
                     help="count only the free space above these cells (a .npy, GeoTIFF or vector mask, like "
                          "--candidates): V_free, coverage and gains restricted to it"),
    "--fixed": dict(default=None, metavar="FILE",
                    help="existing sensors, kept: a repro place result, a .npy of [row, col], a CSV (row,col | x,y | "
                         "lon,lat) or points (GeoJSON, GeoPackage, Shapefile); each must stand on a candidate cell"),
    "--sensor-height": dict(type=sensor_height_arg, default=None,
                            help="sensor height above its cell, domain units (default 0; plain maps)"),
    "--top": dict(type=top_arg, default=None, help="domain top (default 1; plain maps)"),
    "--mount-m": dict(type=mount_m_arg, default=None,
                      help="sensor mount above its ground in metres, or per kind of place, street=4,roof=1.5 "
                           "(default 4; metric maps)"),
    "--top-m": dict(type=top_m_arg, default=None,
                    help="top of the space to cover in metres (default the sidecar's; metric maps)"),
    "--max-range": dict(type=range_arg, default=None,
                        help="sensor range in cells: a column farther than this (centre to centre) is not seen, as "
                             "gdal_viewshed -md (default: unlimited)"),
    "--max-range-m": dict(type=range_m_arg, default=None,
                          help="sensor range in metres (metric maps; default: unlimited)"),
    "--max-memory-gib": dict(dest="max_table_gib", type=memory_arg, default=4.0,
                             help="memory for viewsheds (default 4 GiB): the table if it fits, else as many "
                                  "candidates' windows as fit"),
    "--fov-deg": dict(type=fov_arg, default=360.0,
                      help="horizontal field of view in degrees, in (0, 360]: a camera or sector antenna sees a column "
                           "whose azimuth lies within its azimuth +- fov/2 (default 360: all around)"),
    "--azimuths": dict(type=azimuths_arg, default=None,
                       help="with --fov-deg below 360: orientations offered at each place, N azimuths evenly spaced "
                            "clockwise from north, the first at 0 (default ceil(360 / fov))"),
    "--geojson": dict(default=None, help="also write the sensors as GeoJSON points in lon/lat (metric maps)"),
    "--gpkg": dict(default=None, help="also write the sensors as a GeoPackage in the map's CRS (metric maps); with "
                                      "--fov-deg, a second layer 'fov' of field-of-view wedges"),
    "--csv": dict(default=None, help="also write the sensors as CSV: x, y in the map's CRS and lon, lat"),
    "--device": dict(type=device_arg, default="auto", help="torch device: auto (GPU if any), cpu, cuda or cuda:N"),
    "--quiet": dict(action="store_true", help="no progress report (phases, bar, log lines)"),
    "--size": dict(type=whole_number(1), default=128, help="cells per side (default 128)"),
    "--crop-px": dict(type=whole_number(1), default=256, help="source pixels per side (default 256)"),
    "--source": dict(default="synthetic", help="'synthetic' (default), 'masks:DIR' or 'osm:SPEC'"),
}

#: the options of a sensor setup on a map (metres on a metric map, domain units on a plain one)
SETUP = ("--sensor-height", "--top", "--mount-m", "--top-m", "--max-range", "--max-range-m")
#: the GIS exports of a sensor set
EXPORT_FLAGS = ("--geojson", "--gpkg", "--csv")


def add(p: argparse.ArgumentParser, *flags: str, **overrides) -> None:
    """Add the shared options ``flags`` to ``p``; ``overrides`` maps a flag (``--target``) to the
    keywords that differ for this command (``{"default": 0.9}``)."""
    for flag in flags:
        kw = dict(OPTIONS[flag])
        kw.update(overrides.get(flag, {}))
        names = (flag, *kw.pop("aliases", ()))
        p.add_argument(*names, **kw)


def setup_options(a) -> dict:
    """The keywords of :meth:`repro.city.bundle.MapBundle.setup` from parsed arguments."""
    return {"top": getattr(a, "top", None), "sensor_height": getattr(a, "sensor_height", None),
            "top_m": getattr(a, "top_m", None), "mount_m": getattr(a, "mount_m", None),
            "max_range": getattr(a, "max_range", None), "max_range_m": getattr(a, "max_range_m", None)}


# --------------------------------------------------------------------------------------------
# The parser: no abbreviations, a mistyped flag answered by its own subcommand
# --------------------------------------------------------------------------------------------


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that takes no abbreviated flag (``--budg`` is not ``--budget``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)


class Subcommand(Parser):
    """A subcommand's parser: it rejects an unknown argument itself, with its own usage line (argparse
    leaves that to the tree's root, whose usage names no subcommand's flags)."""

    def parse_known_args(self, args=None, namespace=None):
        ns, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return ns, extras


def commands(p: argparse.ArgumentParser, dest: str = "command"):
    """The subcommands of ``p`` (each a :class:`Subcommand`)."""
    return p.add_subparsers(dest=dest, required=True, metavar="COMMAND", parser_class=Subcommand)


def run(prog: str, func, args) -> int:
    """The one error wrapper: bad input is one line on stderr and exit code 2; Ctrl-C is 130."""
    try:
        return func(args) or 0
    except (ReproError, OSError, MemoryError, Warning) as err:  # a warning made an error (python -W error)
        print(error_line(prog, err), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
