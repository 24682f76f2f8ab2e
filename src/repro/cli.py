"""The command line: ``repro map | viewshed | place | coverage``.

Bad input gets one line on stderr (``repro: error: ...``) and exit code 2; outputs are written to
a temporary name and renamed, so a failed run never leaves a half-written file.
"""

from __future__ import annotations

import argparse
import json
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
sensor_height_arg = number(0, what="sensor height")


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

    from repro.surrogate.train import pick_device

    dev = pick_device(device)
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ReproError(f"device {device!r}: torch sees {torch.cuda.device_count()} GPU(s), numbered from 0")
    return dev


def _check_source(source: str) -> None:
    if source == "synthetic":
        return
    if not source.startswith("masks:"):
        raise ReproError(f"unknown environment source {source!r}; use 'synthetic' or 'masks:DIR'")
    if not source[len("masks:"):]:
        raise ReproError("--source masks:DIR needs a folder (or a mask file) after 'masks:'")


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


def _cmd_viewshed(args) -> int:
    from repro import coverage as cv
    from repro.io import check_output, load_heights, save_npy
    from repro.visibility import viewshed

    check_output(args.out)
    h = load_heights(args.heights)
    top = float(cv.check_top(h, args.top))
    fv = cv.free_volume(h, top)
    g = viewshed(h, args.sensor, args.sensor_height, model=args.model)
    seen = cv.cell_area(h.shape) * float(np.sum(top - np.minimum(g, top)))
    save_npy(args.out, g)
    print(
        f"wrote {args.out}: g of sensor {args.sensor[0]},{args.sensor[1]} ({args.model}); it sees "
        f"{100 * seen / fv:.1f}% of the free volume"
    )
    return 0


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))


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
        if not (_is_number(sh) and sh >= 0):
            raise ReproError(f"'parameters.sensor_height' {where} must be a finite number >= 0, got {sh!r}"[:200])
        out["sensor_height"] = float(sh)
    if "candidates" in params:
        c = params["candidates"]
        if c not in ("street", "anywhere"):
            raise ReproError(f"'parameters.candidates' {where} must be 'street' or 'anywhere', got {c!r}"[:200])
        out["candidates"] = c
    return out


def _cmd_coverage(args) -> int:
    from repro import coverage as cv
    from repro.io import load_heights, load_sensors
    from repro.visibility import candidate_cells, total_viewshed

    h = load_heights(args.heights)
    if args.sensors:
        sensors, meta = load_sensors(args.sensors)
        fp = _file_parameters(meta, args.sensors)
    else:
        sensors, fp = np.zeros((0, 2), dtype=np.int64), {}
    file_k = fp.get("k", len(fp["weights"]) if "weights" in fp else None)
    k = args.k if args.k is not None else (file_k or 3)
    if args.weights is not None:
        weights = args.weights
    elif "weights" in fp and k == file_k:
        weights = fp["weights"]
    else:  # no weights given, or the file's are for another k: the paper's for this k
        weights = cv.default_weights(k)
    weights = cv.check_weights(weights, k)
    top = args.top if args.top is not None else fp.get("top", 1.0)
    sh = args.sensor_height if args.sensor_height is not None else fp.get("sensor_height", 0.0)
    where = "anywhere" if args.anywhere else fp.get("candidates", "street")
    top = float(cv.check_top(h, top))
    fv = cv.free_volume(h, top)
    cand = candidate_cells(h, where)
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
    if where == "street":
        on_roof = [(int(r), int(c)) for r, c in sensors if h[r, c] > 0]
        if on_roof:
            r, c = on_roof[0]
            more = f" (and {len(on_roof) - 1} more)" if len(on_roof) > 1 else ""
            raise ReproError(f"sensor ({r}, {c}) in {str(args.sensors)!r} stands on a building (height "
                             f"{h[r, c]:g}){more}, not a street cell; pass --anywhere to allow rooftop sensors")
    for w in warnings:
        print(f"repro: warning: {w}", file=sys.stderr)
    psi = cv.psi_of(total_viewshed(h, sensors, sh), k, top, shape=h.shape)
    ceiling = cv.ceiling_psi(h, cand, k, top, sh)
    frac = cv.order_volumes(psi, top) / fv
    ceil = cv.order_volumes(ceiling, top) / fv
    out = {
        "n_sensors": int(len(sensors)),
        "k": int(k),
        "coverage": [float(v) for v in frac],
        "ceiling": [float(v) for v in ceil],
        "coverage_of_ceiling": [float(a / b) if b > 0 else 0.0 for a, b in zip(frac, ceil)],
        "f_k": cv.objective(psi, weights, top),
        "weights": [float(w) for w in weights],
        "free_volume": fv,
        "top": float(top),
        "sensor_height": float(sh),
        "candidates": where,
    }
    print(json.dumps(out))
    return 0


def _cmd_place(args) -> int:
    import warnings

    from tqdm import tqdm

    from repro import coverage as cv
    from repro.io import check_output, load_heights, save_json
    from repro.placement import Problem, place

    if (args.method == "surrogate") != (args.model is not None):
        raise ReproError("--method surrogate needs --model PATH (a model.pt from python -m repro.surrogate train)"
                         if args.model is None else "--model is only used with --method surrogate")
    check_output(args.out)
    h = load_heights(args.heights)
    cv.check_top(h, args.top)
    cv.free_volume(h, args.top)
    weights = cv.check_weights(args.weights if args.weights is not None else cv.default_weights(args.k), args.k)
    net = None
    if args.model is not None:
        from repro.io import input_file
        from repro.surrogate.train import load_model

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
            h, args.k, args.weights, args.top, args.sensor_height, "anywhere" if args.anywhere else "street",
            # the surrogate sweeps only the sensors it places: no table unless asked for
            table=(False if net is not None else None) if args.memory == "auto" else args.memory == "table",
            max_table_gib=args.max_table_gib,
        )
    for w in caught:
        print(f"repro: warning: {w.message}", file=sys.stderr)
    kwargs = {"target": args.target, "max_sensors": args.max_sensors, "seed": args.seed}
    if args.method != "random":
        kwargs["eps"] = args.eps
    if args.method == "stochastic":
        kwargs["sample_eps"] = args.sample_eps
    if net is not None:
        kwargs.update(model=net, gain=args.gain)
    with tqdm(total=args.max_sensors, desc=f"{args.method} placement", unit="sensor", disable=args.quiet or None,
              file=sys.stderr, leave=False) as bar:
        result = place(problem, args.method, progress=bar, **kwargs)
    out = result.to_dict()
    out["map"] = {"path": str(args.heights), "shape": list(h.shape)}
    save_json(args.out, out)
    k = problem.k
    final = result.final()
    ceil = problem.ceiling[-1]
    of_ceiling = 100 * final[-1] / ceil if ceil > 0 else 0.0
    print(
        f"placed {result.n_sensors} sensors ({args.method}): order-{k} coverage {100 * final[-1]:.1f}% of the free "
        f"volume ({of_ceiling:.1f}% of the {100 * ceil:.1f}% that {problem.where} sensors can reach); "
        f"stopped: {result.stop_reason}; wrote {args.out}"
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
        "--source", default="synthetic", help="'synthetic' (default) or 'masks:DIR' (PNG/TIFF masks, 1 m per pixel)"
    )
    m.add_argument("--crop-px", type=_positive_int, default=None,
                   help="source pixels per side, a multiple of --size (default 2 x size; synthetic: 32..2048)")
    m.add_argument("--out", required=True, help="output .npy height map")
    m.set_defaults(func=_cmd_map)

    v = sub.add_parser("viewshed", help="g (lowest visible height per cell) of one sensor into a .npy")
    v.add_argument("--heights", required=True, help="2D .npy height map")
    v.add_argument("--sensor", required=True, type=_sensor_arg, help="sensor cell ROW,COL")
    v.add_argument("--sensor-height", type=sensor_height_arg, default=0.0,
                   help="height above the cell's top (default 0)")
    v.add_argument("--model", choices=["sweep", "r3"], default="sweep", help="sweep (GDAL-exact, default) or r3")
    v.add_argument("--top", type=top_arg, default=1.0, help="domain top (default 1)")
    v.add_argument("--out", required=True, help="output .npy")
    v.set_defaults(func=_cmd_viewshed)

    from repro.placement import METHODS

    pl = sub.add_parser("place", help="place sensors for order-k coverage; writes a result JSON")
    pl.add_argument("--heights", required=True, help="2D .npy height map")
    pl.add_argument("--k", type=k_arg, default=3, help="order of coverage (default 3)")
    pl.add_argument("--target", type=target_arg, default=0.9, help="order-k coverage to reach, in (0, 1] (default 0.9)")
    pl.add_argument("--method", choices=METHODS, default="lazy",
                    help="greedy (Algorithm 1, brute force), lazy (the same sensors, faster; default), "
                         "stochastic, parallel (Algorithm 2), random, surrogate (Algorithm 1 choosing by a "
                         "trained network, --model)")
    pl.add_argument("--eps", type=eps_arg, default=0.01, help="choose among gains >= (1 - eps) max (default 0.01)")
    pl.add_argument("--weights", type=_weights_arg, default=None, help="w_1..w_k (default 1,1/2,1/4,...)")
    pl.add_argument("--max-sensors", type=_positive_int, default=200, help="stop after this many (default 200)")
    pl.add_argument("--seed", type=seed_arg, default=0, help="random seed, a whole number >= 0 (default 0)")
    pl.add_argument("--anywhere", action="store_true", help="sensors on any cell, rooftops included (default: streets)")
    pl.add_argument("--sensor-height", type=sensor_height_arg, default=0.0,
                    help="sensor height above its cell (default 0)")
    pl.add_argument("--top", type=top_arg, default=1.0, help="domain top (default 1)")
    pl.add_argument("--sample-eps", type=number(0, 1, True, True, what="sample eps"), default=0.01,
                    help="stochastic: sample ln(1/eps') n/K candidates")
    pl.add_argument("--memory", choices=["auto", "table", "streamed"], default="auto",
                    help="keep every viewshed in memory (table) or sweep on demand (streamed); auto: table if it fits")
    pl.add_argument("--max-table-gib", type=number(0, what="max table GiB", float32=False), default=4.0,
                    help="auto: the largest table kept (default 4 GiB)")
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
    c.add_argument("--top", type=top_arg, default=None, help="domain top (default: the file's, else 1)")
    c.add_argument("--sensor-height", type=sensor_height_arg, default=None,
                   help="sensor height (default: the file's, else 0)")
    c.add_argument("--anywhere", action="store_true", help="ceiling over all cells, not only streets")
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
