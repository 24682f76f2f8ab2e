"""The command line: ``repro map | viewshed | place | coverage``.

Bad input gets one line on stderr (``repro: error: ...``) and exit code 2; outputs are written to
a temporary name and renamed, so a failed run never leaves a half-written file.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from repro.errors import ReproError


def _sensor_arg(text: str) -> tuple[int, int]:
    try:
        r, c = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a sensor is ROW,COL (two integers), got {text!r}") from None
    return r, c


def _weights_arg(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"weights are comma-separated numbers like 1,0.5,0.25, got {text!r}") from None


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {v}")
    return v


def _cmd_map(args) -> int:
    from repro.environments import sample_environment
    from repro.io import save_npy

    if not 2 <= args.size <= 4096:
        raise ReproError(f"--size must be between 2 and 4096 cells, got {args.size}")
    env = sample_environment(args.size, args.seed, args.source, args.crop_px)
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
    from repro.io import load_heights, save_npy
    from repro.visibility import viewshed

    h = load_heights(args.heights)
    top = float(cv.check_top(h, args.top))
    g = viewshed(h, args.sensor, args.sensor_height, model=args.model)
    seen = cv.cell_area(h.shape) * float(np.sum(top - np.minimum(g, top)))
    save_npy(args.out, g)
    print(
        f"wrote {args.out}: g of sensor {args.sensor[0]},{args.sensor[1]} ({args.model}); it sees "
        f"{100 * seen / cv.free_volume(h, top):.1f}% of the free volume"
    )
    return 0


def _cmd_coverage(args) -> int:
    from repro import coverage as cv
    from repro.io import load_heights, load_sensors
    from repro.visibility import _as_candidates, candidate_cells, total_viewshed

    h = load_heights(args.heights)
    sensors, meta = load_sensors(args.sensors) if args.sensors else (np.zeros((0, 2), dtype=np.int64), {})
    params = meta.get("parameters", {}) if isinstance(meta.get("parameters"), dict) else {}
    k = args.k if args.k is not None else int(params.get("k", 3))
    top = args.top if args.top is not None else float(params.get("top", 1.0))
    sh = args.sensor_height if args.sensor_height is not None else float(params.get("sensor_height", 0.0))
    where = "anywhere" if args.anywhere else params.get("candidates", "street")
    weights = cv.check_weights(args.weights if args.weights is not None else params.get("weights", cv.default_weights(k)), k)
    cv.check_top(h, top)
    sensors = _as_candidates(h, sensors) if len(sensors) else np.zeros((0, 2), dtype=np.int64)
    psi = cv.psi_of(total_viewshed(h, sensors, sh), k, top, shape=h.shape)
    ceiling = cv.ceiling_psi(h, candidate_cells(h, where), k, top, sh)
    frac = cv.coverage_fractions(psi, h, top)
    ceil = cv.coverage_fractions(ceiling, h, top)
    out = {
        "n_sensors": int(len(sensors)),
        "k": int(k),
        "coverage": [float(v) for v in frac],
        "ceiling": [float(v) for v in ceil],
        "coverage_of_ceiling": [float(a / b) if b > 0 else 0.0 for a, b in zip(frac, ceil)],
        "f_k": cv.objective(psi, weights, top),
        "weights": [float(w) for w in weights],
        "free_volume": cv.free_volume(h, top),
        "top": float(top),
        "sensor_height": float(sh),
        "candidates": where,
    }
    print(json.dumps(out))
    return 0


def _cmd_place(args) -> int:
    import warnings

    from tqdm import tqdm

    from repro.io import load_heights, save_json
    from repro.placement import Problem, place

    h = load_heights(args.heights)
    if (args.method == "surrogate") != (args.model is not None):
        raise ReproError("--method surrogate needs --model PATH (a model.pt from python -m repro.surrogate train)"
                         if args.model is None else "--model is only used with --method surrogate")
    net = None
    if args.model is not None:
        from repro.surrogate.train import load_model

        net = load_model(args.model, args.device)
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
    print(
        f"placed {result.n_sensors} sensors ({args.method}): order-{k} coverage {100 * final[-1]:.1f}% of the free "
        f"volume ({100 * final[-1] / ceil:.1f}% of the {100 * ceil:.1f}% that {problem.where} sensors can reach); "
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
    m.add_argument("--size", type=_positive_int, default=128, help="cells per side M (default 128)")
    m.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    m.add_argument(
        "--source", default="synthetic", help="'synthetic' (default) or 'masks:DIR' (PNG/TIFF masks, 1 m per pixel)"
    )
    m.add_argument("--crop-px", type=_positive_int, default=None, help="source pixels per side (default 2 x size)")
    m.add_argument("--out", required=True, help="output .npy height map")
    m.set_defaults(func=_cmd_map)

    v = sub.add_parser("viewshed", help="g (lowest visible height per cell) of one sensor into a .npy")
    v.add_argument("--heights", required=True, help="2D .npy height map")
    v.add_argument("--sensor", required=True, type=_sensor_arg, help="sensor cell ROW,COL")
    v.add_argument("--sensor-height", type=float, default=0.0, help="height above the cell's top (default 0)")
    v.add_argument("--model", choices=["sweep", "r3"], default="sweep", help="sweep (GDAL-exact, default) or r3")
    v.add_argument("--top", type=float, default=1.0, help="domain top (default 1)")
    v.add_argument("--out", required=True, help="output .npy")
    v.set_defaults(func=_cmd_viewshed)

    from repro.placement import METHODS

    pl = sub.add_parser("place", help="place sensors for order-k coverage; writes a result JSON")
    pl.add_argument("--heights", required=True, help="2D .npy height map")
    pl.add_argument("--k", type=_positive_int, default=3, help="order of coverage (default 3)")
    pl.add_argument("--target", type=float, default=0.9, help="order-k coverage to reach, in (0, 1] (default 0.9)")
    pl.add_argument("--method", choices=METHODS, default="lazy",
                    help="greedy (Algorithm 1, brute force), lazy (the same sensors, faster; default), "
                         "stochastic, parallel (Algorithm 2), random, surrogate (Algorithm 1 choosing by a "
                         "trained network, --model)")
    pl.add_argument("--eps", type=float, default=0.01, help="choose among gains >= (1 - eps) max (default 0.01)")
    pl.add_argument("--weights", type=_weights_arg, default=None, help="w_1..w_k (default 1,1/2,1/4,...)")
    pl.add_argument("--max-sensors", type=_positive_int, default=200, help="stop after this many (default 200)")
    pl.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    pl.add_argument("--anywhere", action="store_true", help="sensors on any cell, rooftops included (default: streets)")
    pl.add_argument("--sensor-height", type=float, default=0.0, help="sensor height above its cell (default 0)")
    pl.add_argument("--top", type=float, default=1.0, help="domain top (default 1)")
    pl.add_argument("--sample-eps", type=float, default=0.01, help="stochastic: sample ln(1/eps') n/K candidates")
    pl.add_argument("--memory", choices=["auto", "table", "streamed"], default="auto",
                    help="keep every viewshed in memory (table) or sweep on demand (streamed); auto: table if it fits")
    pl.add_argument("--max-table-gib", type=float, default=4.0, help="auto: the largest table kept (default 4 GiB)")
    pl.add_argument("--model", default=None, help="surrogate: a trained network (model.pt)")
    pl.add_argument("--gain", choices=["auto", "G", "V"], default="auto",
                    help="surrogate: the network's G channel, or its V_i recombined with --weights (auto: G when "
                         "the weights are the training ones)")
    pl.add_argument("--device", default="auto", help="surrogate: torch device, auto (GPU if any), cpu or cuda")
    pl.add_argument("--quiet", action="store_true", help="no progress bar")
    pl.add_argument("--out", required=True, help="output result JSON")
    pl.set_defaults(func=_cmd_place)

    c = sub.add_parser("coverage", help="order-1..k coverage of a sensor set, and the ceiling, as JSON")
    c.add_argument("--heights", required=True, help="2D .npy height map")
    c.add_argument(
        "--sensors", default=None, help="JSON with 'sensors': [[row, col], ...] (e.g. repro place output); none: ceiling only"
    )
    c.add_argument("--k", type=_positive_int, default=None, help="order of coverage (default: the file's, else 3)")
    c.add_argument("--weights", type=_weights_arg, default=None, help="w_1..w_k for f_k (default 1,1/2,1/4,...)")
    c.add_argument("--top", type=float, default=None, help="domain top (default: the file's, else 1)")
    c.add_argument("--sensor-height", type=float, default=None, help="sensor height (default: the file's, else 0)")
    c.add_argument("--anywhere", action="store_true", help="ceiling over all cells, not only streets")
    c.set_defaults(func=_cmd_coverage)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ReproError as err:
        print(f"repro: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("repro: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
