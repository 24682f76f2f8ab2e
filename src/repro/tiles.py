"""A whole city in tiles: each tile placed on its own, then merged by two-round greedy (GreeDi).

A map bundle too big for one machine is cut into tiles. A tile's *core* is its share of the map
(the cores partition it); its *crop* is the core with a halo of the sensors' range on every side
(clipped to the map). Round 1 places each tile on its own: lazy greedy on the crop, the sensors
standing anywhere in it (core or halo), counting only the free space above the core (a region,
:class:`repro.placement.Problem`), until the core's order-k coverage reaches the target. With a
range R this is exact: a sensor farther than R from the core sees nothing of it, and the sight line
from a sensor in the crop to a point above the core runs inside the crop (the crop is convex), so
the crop holds every cell that decides what a sensor sees of the core. Round 2 (Mirzasoleiman et
al., *Distributed submodular maximization*, NIPS 2013, GreeDi) runs lazy greedy once more, on the
whole map, over the union of the tiles' sensors only, to the target of the whole map.

The union always reaches the target: each core is covered to the target by its own tile's sensors
(other sensors only add), and the cores partition the map. The ceiling of the whole map (what every
candidate can see at best) is the sum of the cores' ceilings, measured in round 1, so ``--target-of
ceiling`` means the same as for ``repro place`` on the whole map. Each tile is a job of its own
(``rules/tiles.smk``): a tile needs memory for its crop only, and the tiles run side by side, on
one machine's cores or a cluster's nodes. Round 2 needs the whole map, with few candidates.

Entry points (``python -m repro.tiles``)::

    plan  --heights city.npy --tile-m 1000 --max-range-m 100 --out plan.json
    place --plan plan.json --tile I [the placement options] --out tiles/I.json
    merge --plan plan.json --tiles tiles/*.json [the placement options] --out result.json
          [--geojson F] [--gpkg F] [--csv F]

The placement options are ``repro place``'s: ``--k``, ``--weights``, ``--target``, ``--target-of``,
``--eps``, ``--seed``, ``--mount-m``, ``--top-m``, ``--max-range-m``, ``--anywhere``,
``--candidates``, ``--fixed``, ``--max-memory-gib``; ``--tile-target`` (default: the target) lets the
tiles run further than the merge, which gives round 2 more to choose from. Bad input: one line on
stderr, exit code 2, nothing written.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from repro.errors import ReproError, error_line

__all__ = ["PLAN_FORMAT", "TILE_FORMAT", "plan_tiles", "halo_cells", "crop_map", "run_tile", "merge_tiles", "main"]

PLAN_FORMAT = "repro-tiles/1"
TILE_FORMAT = "repro-tile/1"
#: the parameters every tile and the merge must share (a tile placed with others is refused)
SHARED = ("k", "weights", "target", "tile_target", "target_of", "eps", "seed", "method", "mount", "top", "max_range",
          "candidates", "fixed")


# --------------------------------------------------------------------------------------------
# The plan
# --------------------------------------------------------------------------------------------


def halo_cells(range_m: float, cell_m: float) -> int:
    """The halo, in cells, that holds every sensor seeing into a core: a sensor d cells from a core
    cell (centre to centre) sees it only if ``d * cell_m <= range_m``, so ``floor(range_m /
    cell_m)`` cells; one more guards a range that is a whole number of cells against rounding."""
    if not (range_m > 0 and math.isfinite(range_m)):
        raise ReproError(f"tiles need a finite sensor range > 0 (--max-range-m), got {range_m!r}: without one a "
                         "sensor sees the whole city and no halo bounds a tile")
    return int(math.floor(range_m / cell_m + 1e-9)) + 1


def _cuts(n: int, size: int) -> list[int]:
    """Boundaries of ``ceil(n / size)`` near-equal parts of ``0..n``."""
    parts = max(1, -(-n // size))
    return [round(i * n / parts) for i in range(parts + 1)]


def plan_tiles(shape: tuple[int, int], tile_cells: int, halo: int) -> list[dict]:
    """The tiles of an (M, N) map: cores of at most ``tile_cells`` per side (near-equal, so no thin
    last row of tiles), each with its crop (the core grown by ``halo`` cells, clipped to the map).
    Each tile is ``{"index", "core": [r0, r1, c0, c1], "crop": [r0, r1, c0, c1]}``, half-open,
    row-major from the north-west."""
    M, N = (int(v) for v in shape)
    if tile_cells < 1:
        raise ReproError(f"a tile must be at least one cell, got {tile_cells}")
    rows, cols = _cuts(M, tile_cells), _cuts(N, tile_cells)
    out = []
    for i in range(len(rows) - 1):
        for j in range(len(cols) - 1):
            r0, r1, c0, c1 = rows[i], rows[i + 1], cols[j], cols[j + 1]
            out.append({"index": len(out), "core": [r0, r1, c0, c1],
                        "crop": [max(0, r0 - halo), min(M, r1 + halo), max(0, c0 - halo), min(N, c1 + halo)]})
    return out


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def load_plan(path) -> dict:
    from repro.io import load_json

    plan = load_json(path, "tile plan")
    if not isinstance(plan, dict) or plan.get("format") != PLAN_FORMAT or not isinstance(plan.get("tiles"), list):
        raise ReproError(f"{str(path)!r} is not a tile plan ({PLAN_FORMAT}); write one with python -m repro.tiles plan")

    def ints(v, n):
        return isinstance(v, list) and len(v) == n and all(isinstance(x, int) and not isinstance(x, bool) for x in v)

    m = plan.get("map")
    ok = (isinstance(m, dict) and ints(m.get("shape"), 2) and isinstance(plan.get("digest"), str)
          and all(isinstance(plan.get(key), (int, float)) for key in ("max_range_m", "tile_m", "tile_cells", "halo_cells"))
          and plan["tiles"] and all(isinstance(t, dict) and ints(t.get("core"), 4) and ints(t.get("crop"), 4)
                                    for t in plan["tiles"]))
    if not ok:
        raise ReproError(f"the tile plan {str(path)!r} is damaged (its map, sizes, digest or tiles' boxes); write it again "
                         "with python -m repro.tiles plan")
    return plan


def _tile_result_ok(t) -> bool:
    """A tile result's own fields, as run_tile writes them."""
    return (isinstance(t, dict) and t.get("format") == TILE_FORMAT and isinstance(t.get("tile"), int)
            and isinstance(t.get("sensors"), list) and isinstance(t.get("ceiling_units3"), list)
            and isinstance(t.get("n_candidates"), int) and isinstance(t.get("timings"), dict))


# --------------------------------------------------------------------------------------------
# A tile's problem: the crop, in its own domain units
# --------------------------------------------------------------------------------------------


def _scaled(v, ratio: float):
    if v is None:
        return None
    if isinstance(v, dict):
        return {kind: float(x) * ratio for kind, x in v.items()}
    return float(v) * ratio


def crop_map(heights: np.ndarray, top: float, mount, max_range: float, box) -> tuple[np.ndarray, float, object, float]:
    """The crop ``box = [r0, r1, c0, c1]`` of a map in domain units (side 1 = the map's longest
    side), rescaled to the crop's own units (its longest side 1): the engine measures distances in
    cells of ``1 / max(M, N)``, so every length (heights, top, mount, range) is multiplied by
    ``max(M, N) / max(m, n)``. The same factor on every length keeps every angle, so the crop sees
    exactly what the map sees there; a height at the top stays at the top. Returns (heights, top,
    mount, range) of the crop."""
    r0, r1, c0, c1 = box
    ratio = max(heights.shape) / max(r1 - r0, c1 - c0)
    top_c = float(np.float32(float(top) * ratio))  # the engine rounds heights to float32: so is the top
    h = np.minimum(np.asarray(heights[r0:r1, c0:c1], dtype=np.float64) * ratio, top_c)  # (a roof at the top: 1 ulp)
    return h, top_c, _scaled(mount, ratio), float(max_range) * ratio


def _allowed(h: np.ndarray, where: str, mask) -> np.ndarray:
    if where == "anywhere":
        return np.ones(h.shape, dtype=bool)
    if where == "mask":
        return np.asarray(mask, dtype=bool)
    return h == 0


def run_tile(heights, top, mount, max_range, tile, *, k=3, weights=None, target=0.9, target_of="ceiling", eps=0.01,
             seed=0, method="lazy", where="street", mask=None, fixed=None, max_table_gib=4.0, progress=None) -> dict:
    """Round 1 on one tile: place on its crop for the free space above its core, until the core's
    order-k coverage reaches ``target`` (of the core's ceiling or free volume, ``target_of``).

    ``heights`` (M, N) domain units of the whole map, ``top``, ``mount`` (a float or per kind of
    place), ``max_range`` in the same units; ``tile`` a :func:`plan_tiles` entry; ``mask`` (M, N)
    bool of allowed cells (``where="mask"``); ``fixed`` (m, 2) cells of existing sensors on the
    whole map (those in the crop are kept). Returns the tile's result: its sensors in the whole
    map's rows and columns, in placement order, and its core's free volume, ceiling and coverage
    in the whole map's domain units^3 (``*_units3``)."""
    from repro import coverage as cv
    from repro.placement import Problem, place

    t0 = time.perf_counter()
    r0, r1, c0, c1 = tile["crop"]
    R0, R1, C0, C1 = tile["core"]
    h, top_c, mount_c, range_c = crop_map(heights, top, mount, max_range, tile["crop"])
    ratio3 = (max(r1 - r0, c1 - c0) / max(np.shape(heights))) ** 3  # crop units^3 -> map units^3
    region = np.zeros(h.shape, dtype=bool)
    region[R0 - r0:R1 - r0, C0 - c0:C1 - c0] = True
    allowed = _allowed(h, where, None if mask is None else np.asarray(mask)[r0:r1, c0:c1])
    fx = np.zeros((0, 2), dtype=np.int64)
    if fixed is not None and len(fixed):
        f = np.asarray(fixed, dtype=np.int64).reshape(-1, 2)
        f = f[(f[:, 0] >= r0) & (f[:, 0] < r1) & (f[:, 1] >= c0) & (f[:, 1] < c1)] - [r0, c0]
        fx = f
        allowed = allowed.copy()
        allowed[fx[:, 0], fx[:, 1]] = True  # a fixed sensor is a candidate (checked on the whole map)
    out = {"format": TILE_FORMAT, "tile": int(tile["index"]), "core": list(tile["core"]), "crop": list(tile["crop"]),
           "sensors": [], "n_candidates": int(allowed.sum()), "n_fixed_in_crop": int(len(fx)), "stop_reason": "empty",
           "free_volume_units3": 0.0, "ceiling_units3": [0.0] * k, "covered_units3": [0.0] * k,
           "n_evaluations": 0, "timings": {}}
    fv = float(cv.free_volume(h, top_c, region)) if np.any(h[region] < top_c) else 0.0
    out["free_volume_units3"] = fv * ratio3
    if fv == 0.0 or not allowed.any():
        out["timings"]["total_s"] = time.perf_counter() - t0
        return out  # nothing to cover above the core, or nowhere to stand: no sensor
    problem = Problem.build(h, k, weights, top_c, mount_c, where, candidates=allowed, table=None,
                            max_table_gib=max_table_gib, max_range=range_c, region=region,
                            fixed=fx if len(fx) else None)
    ceiling = np.asarray(problem.ceiling)
    out["ceiling_units3"] = [float(v) * fv * ratio3 for v in ceiling]
    goal = float(target * ceiling[-1]) if target_of == "ceiling" else float(target)
    if goal <= 0:
        out["stop_reason"] = "unseen"  # the candidates see nothing of the core
        out["covered_units3"] = [0.0] * k
    else:
        kwargs = {"target": min(goal, 1.0), "max_sensors": int(len(problem.candidates)), "seed": int(seed), "eps": eps}
        result = place(problem, method, progress=progress, **kwargs)
        out["sensors"] = [[int(r) + r0, int(c) + c0] for r, c in result.sensors]
        out["covered_units3"] = [float(v) * fv * ratio3 for v in result.final()]
        out["stop_reason"] = result.stop_reason
        out["n_evaluations"] = int(result.n_evaluations)
        out["timings"].update({key: float(v) for key, v in result.timings.items()})
    out["timings"].update({key: float(v) for key, v in problem.timings.items()})
    out["timings"]["total_s"] = time.perf_counter() - t0
    return out


# --------------------------------------------------------------------------------------------
# Round 2: greedy over the union of the tiles' sensors, on the whole map
# --------------------------------------------------------------------------------------------


def union_of(tiles: list[dict]) -> np.ndarray:
    """The tiles' sensors, each cell once, in tile order then placement order: (n, 2) int64."""
    seen, cells = set(), []
    for t in sorted(tiles, key=lambda t: t["tile"]):
        for r, c in t["sensors"]:
            if (r, c) not in seen:
                seen.add((r, c))
                cells.append((r, c))
    return np.asarray(cells, dtype=np.int64).reshape(-1, 2)


def merge_tiles(heights, top, mount, max_range, tiles: list[dict], *, k=3, weights=None, target=0.9,
                target_of="ceiling", eps=0.01, seed=0, method="lazy", where="street", fixed=None, max_table_gib=4.0,
                progress=None):
    """Round 2: lazy greedy on the whole map over the union of the tiles' sensors (and the fixed
    ones), until order-k coverage reaches ``target`` of the whole map's ceiling (the sum of the
    cores' ceilings) or of its free volume. Returns (Placement, Problem, info): the placement's
    ``ceiling`` and ``coverage_of_ceiling`` are the whole map's (not the union's, which ``info``
    gives as ``union_ceiling``)."""
    from repro import coverage as cv
    from repro.placement import Problem, place

    union = union_of(tiles)
    fx = np.zeros((0, 2), dtype=np.int64) if fixed is None else np.asarray(fixed, dtype=np.int64).reshape(-1, 2)
    cand = union if not len(fx) else np.unique(np.vstack([union, fx]), axis=0)
    info = {"n_tiles": len(tiles), "n_union": int(len(union)),
            "tile_sensors": [len(t["sensors"]) for t in sorted(tiles, key=lambda t: t["tile"])]}
    fv = float(cv.free_volume(heights, top))
    ceiling = np.sum([t["ceiling_units3"] for t in tiles], axis=0) / fv
    if len(cand) == 0:
        raise ReproError("no tile placed a sensor (nothing to see, or nowhere to stand): there is nothing to merge")
    # streamed with a table of windows: a ranged sensor's g lives in its window, and the whole map's
    # table (every candidate x the whole city) would hold mostly cells out of range
    problem = Problem.build(heights, k, weights, top, mount, where, candidates=cand, table=False,
                            max_table_gib=max_table_gib, max_range=max_range, fixed=fx if len(fx) else None)
    info["union_ceiling"] = [float(v) for v in problem.ceiling]
    goal = float(target * ceiling[-1]) if target_of == "ceiling" else float(target)
    kwargs = {"target": min(max(goal, 1e-300), 1.0), "max_sensors": int(len(cand)), "seed": int(seed), "eps": eps}
    result = place(problem, method, progress=progress, **kwargs)
    result.ceiling = [float(v) for v in ceiling]
    result.coverage_of_ceiling = [[float(v / c) if c > 0 else 0.0 for v, c in zip(row, ceiling)]
                                  for row in result.coverage]
    return result, problem, info


# --------------------------------------------------------------------------------------------
# The command line (python -m repro.tiles plan | place | merge)
# --------------------------------------------------------------------------------------------


def _placement_args(p) -> None:
    from repro.cli import _weights_arg, eps_arg, k_arg, mount_m_arg, number, seed_arg, target_arg, top_m_arg

    p.add_argument("--heights", required=True, help="the city's map bundle (repro import): heights .npy with its sidecar")
    p.add_argument("--k", type=k_arg, default=3, help="order of coverage (default 3)")
    p.add_argument("--weights", type=_weights_arg, default=None, help="w_1..w_k (default 1,1/2,1/4,...)")
    p.add_argument("--target", type=target_arg, default=0.9, help="order-k coverage to reach (default 0.9)")
    p.add_argument("--target-of", choices=["free", "ceiling"], default="ceiling",
                   help="of the ceiling, what street sensors can see at best (default), or of the free volume")
    p.add_argument("--tile-target", type=target_arg, default=None,
                   help="the tiles' own target, at least --target (default: --target)")
    p.add_argument("--method", choices=["lazy", "greedy", "stochastic"], default="lazy",
                   help="the greedy of both rounds: lazy (default), greedy (the same sensors, slower), stochastic")
    p.add_argument("--eps", type=eps_arg, default=0.01, help="choose among gains >= (1 - eps) max (default 0.01)")
    p.add_argument("--seed", type=seed_arg, default=0, help="random seed (default 0)")
    p.add_argument("--mount-m", type=mount_m_arg, default=None, help="sensor mount in metres (default 4), or street=4,roof=1.5")
    p.add_argument("--top-m", type=top_m_arg, default=None, help="top of the space to cover (default: the sidecar's)")
    p.add_argument("--max-range-m", type=number(0, lo_open=True, what="--max-range-m (metres)", float32=False),
                   required=True, help="the sensors' range in metres (the tiles' halo)")
    p.add_argument("--anywhere", action="store_true", help="sensors on any cell, rooftops included (default: streets)")
    p.add_argument("--candidates", default=None, metavar="MASK", help="where a sensor may stand (as repro place)")
    p.add_argument("--fixed", default=None, metavar="FILE", help="existing sensors, kept (as repro place)")
    p.add_argument("--max-memory-gib", dest="max_table_gib", type=number(0, what="--max-memory-gib", float32=False),
                   default=4.0, help="memory for viewsheds per job (default 4 GiB)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _load(a) -> dict:
    """The map and the options, resolved as repro place resolves them (one conversion of metres)."""
    from repro.cli import _masks, load_map

    ns = argparse.Namespace(heights=a.heights, top_m=a.top_m, mount_m=a.mount_m, max_range_m=a.max_range_m,
                            max_range=None, top=None, sensor_height=None, candidates=a.candidates, region=None)
    if a.candidates is not None and a.anywhere:
        raise ReproError("give --candidates MASK or --anywhere (every cell), not both")
    mp = load_map(ns, anywhere=a.anywhere)
    if mp.meta is None or not mp.meta.georeferenced:
        raise ReproError(f"{str(a.heights)!r} has no georeferenced sidecar; tiles take a map bundle from repro import")
    mask, _ = _masks(ns, mp)
    where = "anywhere" if a.anywhere else ("mask" if mask is not None else "street")
    fixed = None
    if a.fixed is not None:
        from repro.constraints import read_fixed

        fixed, _ = read_fixed(a.fixed, mp.heights.shape, mp.meta, "--fixed")
        allowed = _allowed(mp.heights, where, mask)
        off = [j for j, (r, c) in enumerate(fixed) if not allowed[r, c]]
        if off:
            r, c = fixed[off[0]]
            raise ReproError(f"--fixed {a.fixed!r}: sensor {off[0] + 1} at row {r}, col {c} is not on a candidate cell; "
                             "add it to --candidates or pass --anywhere")
    tile_target = a.target if a.tile_target is None else a.tile_target
    if tile_target < a.target:
        raise ReproError(f"--tile-target {tile_target:g} is below --target {a.target:g}: the tiles' union would not "
                         "reach the target; give a --tile-target at least the target")
    from repro import coverage as cv

    weights = cv.check_weights(a.weights if a.weights is not None else cv.default_weights(a.k), a.k)
    shared = {"k": a.k, "weights": [float(v) for v in weights], "target": a.target, "tile_target": tile_target,
              "target_of": a.target_of, "eps": a.eps, "seed": a.seed, "method": a.method,
              "mount": mp.sensor_height, "top": mp.top, "max_range": mp.max_range, "candidates": where,
              "fixed": None if fixed is None else _digest(np.asarray(fixed).tolist())}
    return {"mp": mp, "mask": mask, "where": where, "fixed": fixed, "weights": weights, "shared": shared,
            "tile_target": tile_target}


def _bar(a, total, desc):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="sensor", disable=a.quiet or None, file=sys.stderr, leave=False)


def _cmd_plan(a) -> int:
    from repro.io import check_output, load_heights, save_json
    from repro.metric import load_meta

    check_output(a.out)
    h = load_heights(a.heights)
    meta = load_meta(a.heights, h.shape)
    if meta is None or not meta.georeferenced:
        raise ReproError(f"{str(a.heights)!r} has no georeferenced sidecar; tiles take a map bundle from repro import")
    halo = halo_cells(a.max_range_m, meta.cell_m)
    tile_cells = max(1, int(round(a.tile_m / meta.cell_m)))
    tiles = plan_tiles(h.shape, tile_cells, halo)
    plan = {"format": PLAN_FORMAT, "map": {"path": str(a.heights), "shape": list(h.shape), "cell_m": meta.cell_m,
                                            "crs": meta.crs},
            "tile_m": a.tile_m, "tile_cells": tile_cells, "max_range_m": a.max_range_m, "halo_cells": halo,
            "tiles": tiles}
    plan["digest"] = _digest([list(h.shape), tile_cells, halo, tiles])
    save_json(a.out, plan)
    print(f"planned {len(tiles)} tiles of at most {tile_cells} x {tile_cells} cells ({a.tile_m:g} m) with a halo of "
          f"{halo} cells ({a.max_range_m:g} m range) on a {h.shape[0]} x {h.shape[1]} map; wrote {a.out}")
    return 0


def _check_plan(plan, mp, a):
    if list(mp.heights.shape) != plan["map"]["shape"]:
        raise ReproError(f"the plan {str(a.plan)!r} is for a {plan['map']['shape'][0]} x {plan['map']['shape'][1]} map "
                         f"but {str(a.heights)!r} is {mp.heights.shape[0]} x {mp.heights.shape[1]}; plan it again")
    if not math.isclose(plan["max_range_m"], a.max_range_m):
        raise ReproError(f"the plan's halo is for a {plan['max_range_m']:g} m range, not --max-range-m "
                         f"{a.max_range_m:g}; plan it again with that range")


def _cmd_place(a) -> int:
    from repro.io import check_output, save_json

    check_output(a.out)
    plan = load_plan(a.plan)
    if not 0 <= a.tile < len(plan["tiles"]):
        raise ReproError(f"--tile {a.tile} is not in the plan {str(a.plan)!r} (tiles 0..{len(plan['tiles']) - 1})")
    s = _load(a)
    mp = s["mp"]
    _check_plan(plan, mp, a)
    sh = s["shared"]
    with _bar(a, None, f"tile {a.tile}") as bar:
        out = run_tile(mp.heights, mp.top, mp.sensor_height, mp.max_range, plan["tiles"][a.tile], k=a.k,
                       weights=s["weights"], target=s["tile_target"], target_of=a.target_of, eps=a.eps, seed=a.seed,
                       method=a.method, where=s["where"], mask=s["mask"], fixed=s["fixed"],
                       max_table_gib=a.max_table_gib, progress=bar)
    out["plan"] = plan["digest"]
    out["parameters"] = sh
    save_json(a.out, out)
    print(f"tile {a.tile}: {len(out['sensors'])} sensors for its core (stopped: {out['stop_reason']}) in "
          f"{out['timings']['total_s']:.1f} s; wrote {a.out}")
    return 0


def _cmd_merge(a) -> int:
    from repro.cli import all_or_nothing, distinct_outputs, mount_for
    from repro.io import check_output, load_json, save_json
    from repro.metric import sidecar_path, volume_m3

    check_output(a.out)
    exports = [(fmt, getattr(a, fmt)) for fmt in ("geojson", "gpkg", "csv") if getattr(a, fmt) is not None]
    distinct_outputs(a.heights, [("--out", a.out)] + [(f"--{f}", p) for f, p in exports])
    for fmt, path in exports:
        check_output(path, f"--{fmt}")
    plan = load_plan(a.plan)
    s = _load(a)
    mp = s["mp"]
    _check_plan(plan, mp, a)
    shared = json.loads(json.dumps(s["shared"]))  # as a tile's JSON holds it
    tiles = {}
    for path in a.tiles:
        t = load_json(path, "tile result")
        if not _tile_result_ok(t):
            raise ReproError(f"{str(path)!r} is not a tile result ({TILE_FORMAT}); place it with python -m repro.tiles place")
        if t.get("plan") != plan["digest"]:
            raise ReproError(f"{str(path)!r} was placed on another plan than {str(a.plan)!r}; place it again")
        if t.get("parameters") != shared:
            diff = sorted(key for key in SHARED if (t.get("parameters") or {}).get(key) != shared[key])
            raise ReproError(f"{str(path)!r} was placed with other options ({', '.join(diff)}) than this merge; place "
                             "it again with the same options")
        tiles[t["tile"]] = t
    missing = sorted(set(range(len(plan["tiles"]))) - set(tiles))
    if missing:
        raise ReproError(f"tile result(s) {', '.join(map(str, missing[:5]))}{' ...' if len(missing) > 5 else ''} missing "
                         f"of the plan's {len(plan['tiles'])}; place every tile first")
    t0 = time.perf_counter()
    with _bar(a, None, "merge") as bar:
        result, problem, info = merge_tiles(
            mp.heights, mp.top, mp.sensor_height, mp.max_range, list(tiles.values()), k=a.k, weights=s["weights"],
            target=a.target, target_of=a.target_of, eps=a.eps, seed=a.seed, method=a.method, where=s["where"],
            fixed=s["fixed"], max_table_gib=a.max_table_gib, progress=bar)
    out = result.to_dict()
    out["parameters"]["candidates"] = s["where"]  # the whole map's candidates (repro coverage's ceiling), not the union
    out["parameters"]["n_candidates_round2"] = out["parameters"].pop("n_candidates")
    if a.target_of == "ceiling":
        out["parameters"]["target_of_ceiling"] = a.target
    fv = problem.free_volume
    final = result.final()
    out["map"] = {"path": str(a.heights), "shape": list(mp.heights.shape), "sidecar": str(sidecar_path(a.heights))}
    metric = mp.metric(fv, final)
    metric["ceiling_m3"] = [metric["free_volume_m3"] * float(v) for v in result.ceiling]
    out["metric"] = metric
    round1 = [tiles[i]["timings"].get("total_s", 0.0) for i in sorted(tiles)]
    out["tiles"] = {"plan": str(a.plan), "n_tiles": info["n_tiles"], "tile_cells": plan["tile_cells"],
                    "halo_cells": plan["halo_cells"], "tile_m": plan["tile_m"], "max_range_m": plan["max_range_m"],
                    "tile_target": s["tile_target"], "tile_sensors": info["tile_sensors"], "n_union": info["n_union"],
                    "union_ceiling": info["union_ceiling"],
                    "tile_candidates": [tiles[i]["n_candidates"] for i in sorted(tiles)],
                    "round1_s": round1, "round1_total_s": float(sum(round1)), "round1_max_s": float(max(round1)),
                    "round2_s": time.perf_counter() - t0,
                    "tile_ceiling_m3": [volume_m3(tiles[i]["ceiling_units3"][-1], mp.meta) for i in sorted(tiles)]}
    table = None
    if exports:
        from repro.georef import sensor_table, write_sensors

        fcov, fgain = problem.fixed_steps()
        cells = np.asarray(result.fixed_sensors + result.sensors, dtype=np.int64).reshape(-1, 2)
        table = sensor_table(mp.meta, cells, mount_for(mp.sensor_height, mp.heights, cells),
                             np.asarray(fgain + result.gains, dtype=np.float64),
                             np.asarray(fcov + result.coverage, dtype=np.float64).reshape(-1, problem.k),
                             fixed=np.arange(len(cells)) < len(fcov), heights_units=mp.heights)
    with all_or_nothing() as written:
        for fmt, path in exports:
            write_sensors(path, table, mp.meta, fmt)
            written.append(path)
        save_json(a.out, out)
    ceil = result.ceiling[-1]
    also = "".join(f", {path}" for _, path in exports)
    print(f"merged {info['n_tiles']} tiles: {result.n_sensors} sensors of the {info['n_union']} the tiles placed "
          f"(sum {sum(info['tile_sensors'])}): order-{a.k} coverage {100 * final[-1]:.1f}% of the free volume "
          f"({100 * final[-1] / ceil if ceil > 0 else 0:.1f}% of the {100 * ceil:.1f}% that the candidates can reach); "
          f"stopped: {result.stop_reason}; wrote {a.out}{also}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from repro.cli import number, whole_number

    ap = argparse.ArgumentParser(prog="python -m repro.tiles", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="cut a map bundle into tiles with a halo of the sensors' range")
    p.add_argument("--heights", required=True, help="the city's map bundle (repro import)")
    p.add_argument("--tile-m", type=number(0, lo_open=True, what="--tile-m (metres)", float32=False), default=1000.0,
                   help="a tile's core side in metres, at most (default 1000)")
    p.add_argument("--max-range-m", type=number(0, lo_open=True, what="--max-range-m (metres)", float32=False),
                   required=True, help="the sensors' range in metres: the halo")
    p.add_argument("--out", required=True, help="the plan (JSON)")
    p.set_defaults(func=_cmd_plan)
    t = sub.add_parser("place", help="round 1: place one tile for its core")
    t.add_argument("--plan", required=True, help="the plan (python -m repro.tiles plan)")
    t.add_argument("--tile", type=whole_number(0, what="--tile"), required=True, help="the tile's index in the plan")
    _placement_args(t)
    t.add_argument("--out", required=True, help="the tile's result (JSON)")
    t.set_defaults(func=_cmd_place)
    m = sub.add_parser("merge", help="round 2: greedy over the union of the tiles' sensors, on the whole map")
    m.add_argument("--plan", required=True, help="the plan")
    m.add_argument("--tiles", nargs="+", required=True, help="every tile's result")
    _placement_args(m)
    m.add_argument("--geojson", default=None, help="also write the sensors as GeoJSON points in lon/lat")
    m.add_argument("--gpkg", default=None, help="also write the sensors as a GeoPackage in the map's CRS")
    m.add_argument("--csv", default=None, help="also write the sensors as CSV")
    m.add_argument("--out", required=True, help="the merged result (JSON, as repro place writes)")
    m.set_defaults(func=_cmd_merge)
    return ap


def main(argv=None) -> int:
    from repro.cli import parse_args

    ap = build_parser()
    a = parse_args(ap, argv)
    try:
        return a.func(a)
    except (ReproError, OSError, MemoryError) as err:
        print(error_line("python -m repro.tiles", err), file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
