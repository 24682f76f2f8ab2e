"""A whole city in tiles: each tile placed on its own, then merged by two-round greedy (GreeDi).

A map bundle too big for one machine is cut into tiles. A tile's *core* is its share of the map
(the cores partition it); its *crop* is the core with a halo of the sensors' range on every side
(clipped to the map). Round 1 places each tile on its own: lazy greedy on the crop, the sensors
standing anywhere in it (core or halo), counting only the free space above the core (a region,
:class:`repro.placement.problem.Problem`), until the core's order-k coverage reaches the target. With a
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

Entry points (``repro tiles``)::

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

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np

from repro.base.checks import is_number
from repro.base.errors import ReproError
from repro.base.files import load_json
from repro.base.progress import Progress
from repro.city.bundle import MapBundle
from repro.city.design import PlacementResult, candidates_where, fixed_input, masks_for
from repro.engine import objective as cv
from repro.geodata.metric import volume_m3
from repro.placement.problem import Problem, place

__all__ = ["PLAN_FORMAT", "TILE_FORMAT", "plan_tiles", "halo_cells", "crop_map", "run_tile", "merge_tiles", "make_plan", "resolve", "load_plan", "plan_digest", "tile_digest", "result_digest",
           "place_tile", "merge"]

PLAN_FORMAT = "repro-tiles/2"
TILE_FORMAT = "repro-tile/2"
#: the parameters every tile and the merge must share (a tile placed with others is refused)
SHARED = ("k", "weights", "target", "tile_target", "target_of", "eps", "seed", "method", "mount", "top", "max_range",
          "candidates", "fixed")


# --------------------------------------------------------------------------------------------
# The plan
# --------------------------------------------------------------------------------------------


_NO_RANGE = ("tiles need a finite sensor range > 0 (--max-range-m): without one a sensor sees the whole city and no "
             "halo bounds a tile")


def _need_range(max_range_m):
    if max_range_m is None:
        raise ReproError(_NO_RANGE)
    return max_range_m


def halo_cells(range_cells: float) -> int:
    """The halo, in cells, that holds every sensor seeing into a core: a sensor d cells from a core
    cell (centre to centre) sees it only if ``d <= range_cells`` (the range in cells, from
    :meth:`repro.city.bundle.MapBundle.setup`'s range in domain units), so ``floor(range_cells)``
    cells; one more guards a range that is a whole number of cells against rounding."""
    if not (range_cells > 0 and math.isfinite(range_cells)):
        raise ReproError(_NO_RANGE)
    return int(math.floor(range_cells + 1e-9)) + 1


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
    """A tile plan read back and verified: its structure, its digest against its content, and its
    tiles against the ones :func:`plan_tiles` makes for its map, tile size and halo (cores that
    partition the map, each crop its core grown by the halo the range needs, clipped to the map).
    A damaged or edited plan is a one-line error naming the file and what disagrees."""
    plan = load_json(path, "tile plan")
    name = repr(str(path))
    if not isinstance(plan, dict) or plan.get("format") != PLAN_FORMAT or not isinstance(plan.get("tiles"), list):
        raise ReproError(f"{name} is not a tile plan ({PLAN_FORMAT}); write one with repro tiles plan")

    def ints(v, n):
        return isinstance(v, list) and len(v) == n and all(isinstance(x, int) and not isinstance(x, bool) for x in v)

    def num(v):
        return is_number(v)

    m = plan.get("map")
    ok = (isinstance(m, dict) and ints(m.get("shape"), 2) and isinstance(plan.get("digest"), str)
          and isinstance(m.get("heights_sha256"), str) and num(m.get("cell_m"))
          and all(num(plan.get(key)) for key in ("max_range_m", "tile_m", "tile_cells", "halo_cells"))
          and isinstance(plan.get("tile_cells"), int) and isinstance(plan.get("halo_cells"), int)
          and plan["tiles"] and all(isinstance(t, dict) and ints(t.get("core"), 4) and ints(t.get("crop"), 4)
                                    and isinstance(t.get("index"), int) for t in plan["tiles"]))
    if not ok:
        raise ReproError(f"the tile plan {name} is damaged (its map, sizes, digest or tiles' boxes); write it again "
                         "with repro tiles plan")
    again = "; write it again with repro tiles plan"
    if plan_digest(plan) != plan["digest"]:
        raise ReproError(f"the tile plan {name} was changed after repro tiles plan wrote it (its digest does not match "
                         f"its map, sizes and tiles){again}")
    shape = tuple(m["shape"])
    if plan["tile_cells"] < 1 or m["cell_m"] <= 0 or plan["max_range_m"] <= 0:
        raise ReproError(f"the tile plan {name} has a tile of {plan['tile_cells']} cells, cells of {m['cell_m']:g} m or "
                         f"a range of {plan['max_range_m']:g} m{again}")
    halo = halo_cells(plan["max_range_m"] / m["cell_m"])
    if plan["halo_cells"] != halo:
        raise ReproError(f"the tile plan {name} has a halo of {plan['halo_cells']} cells, but a {plan['max_range_m']:g} m "
                         f"range on {m['cell_m']:g} m cells needs {halo}{again}")
    want = plan_tiles(shape, plan["tile_cells"], halo)
    if len(want) != len(plan["tiles"]):
        raise ReproError(f"the tile plan {name} has {len(plan['tiles'])} tiles, but its {shape[0]} x {shape[1]} map in "
                         f"tiles of {plan['tile_cells']} cells has {len(want)}{again}")
    for got, exp in zip(plan["tiles"], want):
        if got.get("index") != exp["index"] or got["core"] != exp["core"] or got["crop"] != exp["crop"]:
            what = ("index" if got.get("index") != exp["index"] else "core" if got["core"] != exp["core"] else
                    "crop (the core with a halo of the range, clipped to the map)")
            raise ReproError(f"the tile plan {name}: tile {exp['index']} has the {what} {got.get(what.split()[0])}, not "
                             f"{exp[what.split()[0]]}{again}")
    return plan


def plan_digest(plan: dict) -> str:
    """The digest of a plan: its map's digest, shape and cell size, its tile size, range and halo,
    and every tile's core and crop."""
    m = plan.get("map") or {}
    return _digest([m.get("heights_sha256"), m.get("shape"), m.get("cell_m"), plan.get("tile_m"),
                    plan.get("tile_cells"), plan.get("max_range_m"), plan.get("halo_cells"), plan.get("tiles")])


def tile_digest(plan: dict, index: int) -> str:
    """The digest of tile ``index`` of ``plan``: the plan's digest and the tile's core and crop."""
    return _digest([plan["digest"], plan["tiles"][index]])


def result_digest(t: dict) -> str:
    """The digest of a tile result's content (every field but ``digest``)."""
    return _digest({k: v for k, v in t.items() if k != "digest"})


def _tile_result_ok(t) -> bool:
    """A tile result's own fields, as run_tile writes them."""
    return (isinstance(t, dict) and t.get("format") == TILE_FORMAT and isinstance(t.get("tile"), int)
            and isinstance(t.get("sensors"), list) and isinstance(t.get("ceiling_units3"), list)
            and isinstance(t.get("n_candidates"), int) and isinstance(t.get("timings"), dict))


def _check_tile_result(t, name: str, plan: dict, plan_path, shared: dict, allowed: np.ndarray) -> None:
    """A tile result read back, verified before the merge trusts it: its own fields, its digest
    against its content (edited since repro tiles place wrote it), its plan, its tile's place in
    the plan, its options, and every sensor on a cell of its crop where a sensor may stand."""
    again = "; place it again with repro tiles place"
    if not _tile_result_ok(t):
        raise ReproError(f"{name} is not a tile result ({TILE_FORMAT}); place it with repro tiles place")
    if t.get("digest") != result_digest(t):
        raise ReproError(f"{name} was changed after repro tiles place wrote it (its digest does not match its "
                         f"content){again}")
    if t.get("plan") != plan["digest"]:
        raise ReproError(f"{name} was placed on another plan than {str(plan_path) if plan_path else 'this one'!r}{again}")
    i = t["tile"]
    if not 0 <= i < len(plan["tiles"]):
        raise ReproError(f"{name} is tile {i}, which the plan does not have (tiles 0..{len(plan['tiles']) - 1}){again}")
    box = plan["tiles"][i]
    if t.get("core") != box["core"] or t.get("crop") != box["crop"] or t.get("tile_digest") != tile_digest(plan, i):
        raise ReproError(f"{name} does not hold tile {i} of the plan (its core, crop or tile digest differ from the "
                         f"plan's){again}")
    if t.get("parameters") != shared:
        diff = sorted(key for key in SHARED if (t.get("parameters") or {}).get(key) != shared[key])
        raise ReproError(f"{name} was placed with other options ({', '.join(diff)}) than this merge; place "
                         "it again with the same options")
    k = len(shared["weights"])

    def amounts(v, n=None):
        return isinstance(v, list) and (n is None or len(v) == n) and all(is_number(x) and x >= 0 for x in v)

    bad = [key for key, ok in (("ceiling_units3", amounts(t.get("ceiling_units3"), k)),
                               ("covered_units3", amounts(t.get("covered_units3"), k)),
                               ("free_volume_units3", amounts([t.get("free_volume_units3")])),
                               ("n_candidates", isinstance(t.get("n_candidates"), int) and t["n_candidates"] >= 0),
                               ("timings", all(is_number(v) and v >= 0 for v in t["timings"].values()))) if not ok]
    if not bad:
        fv = float(t["free_volume_units3"])
        if any(float(v) > fv * (1 + 1e-9) + 1e-300 for v in t["ceiling_units3"] + t["covered_units3"]):
            bad = ["ceiling_units3 or covered_units3 (above the free volume)"]
    if bad:
        raise ReproError(f"{name}: {', '.join(bad)} {'is' if len(bad) == 1 else 'are'} not what repro tiles place writes "
                         f"(order-1..{k} volumes >= 0, counts, seconds){again}")
    r0, r1, c0, c1 = box["crop"]
    for j, s in enumerate(t["sensors"]):
        if not (isinstance(s, list) and len(s) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in s)):
            raise ReproError(f"{name}: sensor {j + 1} is not a [row, col] pair of integers{again}")
        r, c = s
        if not (r0 <= r < r1 and c0 <= c < c1):
            raise ReproError(f"{name}: sensor {j + 1} at row {r}, col {c} lies outside its tile's crop "
                             f"(rows {r0}..{r1 - 1}, cols {c0}..{c1 - 1}){again}")
        if not allowed[r, c]:
            raise ReproError(f"{name}: sensor {j + 1} at row {r}, col {c} stands where no sensor may (a building, or "
                             f"off --candidates){again}")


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
# The files: a plan, a tile's result, the merge (repro tiles plan | place | merge call these)
# --------------------------------------------------------------------------------------------


def make_plan(bundle: MapBundle, tile_m: float = 1000.0, max_range_m: float | None = None) -> dict:
    """The plan of a map bundle in tiles of at most ``tile_m`` metres a side, with a halo of the
    sensors' range ``max_range_m``: a JSON-ready dict (``repro tiles plan`` writes it)."""
    bundle.need_georeferenced("tiles (a map bundle from repro import)")
    setup = bundle.setup(max_range_m=_need_range(max_range_m))
    halo = halo_cells(bundle.range_cells(setup.max_range))
    meta = bundle.meta
    tile_cells = max(1, int(round(tile_m / meta.cell_m)))
    tiles = plan_tiles(bundle.shape, tile_cells, halo)
    plan = {"format": PLAN_FORMAT, "map": {"path": str(bundle.path) if bundle.path else None,
                                           "shape": list(bundle.shape), "cell_m": meta.cell_m, "crs": meta.crs,
                                           "heights_sha256": bundle.digest},
            "tile_m": tile_m, "tile_cells": tile_cells, "max_range_m": max_range_m, "halo_cells": halo,
            "tiles": tiles}
    plan["digest"] = plan_digest(plan)
    return plan


def resolve(bundle: MapBundle, *, k=3, weights=None, target=None, target_of="free", tile_target=None, method="lazy",
            eps=0.01, seed=0, mount_m=None, top_m=None, max_range_m=None, anywhere=False, candidates=None,
            fixed=None, max_memory_gib=4.0) -> dict:
    """The map and the options of a tile run or a merge, resolved as ``repro place`` resolves them
    (:meth:`MapBundle.setup`: one conversion of metres)."""
    bundle.need_georeferenced("tiles (a map bundle from repro import)")
    _need_range(max_range_m)
    if candidates is not None and anywhere:
        raise ReproError("give --candidates MASK or --anywhere (every cell), not both")
    setup = bundle.setup(mount_m=mount_m, top_m=top_m, max_range_m=max_range_m, anywhere=anywhere)
    mask, _ = masks_for(bundle, setup, candidates, None)
    where = candidates_where(anywhere, mask)
    fx = None
    if fixed is not None:
        fx, _ = fixed_input(fixed, bundle, "--fixed")
        allowed = _allowed(setup.heights, where, mask)
        off = [j for j, (r, c) in enumerate(fx) if not allowed[r, c]]
        if off:
            r, c = fx[off[0]]
            name = f" {str(fixed)!r}" if isinstance(fixed, (str, Path)) else ""
            raise ReproError(f"--fixed{name}: sensor {off[0] + 1} at row {r}, col {c} is not on a candidate cell; "
                             "add it to --candidates or pass --anywhere")
    target = 0.9 if target is None else target  # repro place's default
    if not 0 < target <= 1 or (tile_target is not None and not 0 < tile_target <= 1):
        raise ReproError("--target and --tile-target are fractions in (0, 1]")
    if method not in ("lazy", "greedy", "stochastic"):
        raise ReproError(f"the tiles' method is lazy, greedy or stochastic, got {method!r}")
    tile_target = target if tile_target is None else tile_target
    if tile_target < target:
        raise ReproError(f"--tile-target {tile_target:g} is below --target {target:g}: the tiles' union would not "
                         "reach the target; give a --tile-target at least the target")
    if target_of not in ("free", "ceiling"):
        raise ReproError(f"target_of is 'free' or 'ceiling', got {target_of!r}")
    w = cv.check_weights(weights if weights is not None else cv.default_weights(k), k)
    shared = {"k": k, "weights": [float(v) for v in w], "target": target, "tile_target": tile_target,
              "target_of": target_of, "eps": eps, "seed": seed, "method": method,
              "mount": setup.sensor_height, "top": setup.top, "max_range": setup.max_range, "candidates": where,
              "fixed": None if fx is None else _digest(np.asarray(fx).tolist())}
    return {"setup": setup, "mask": mask, "where": where, "fixed": fx, "weights": w, "shared": shared,
            "tile_target": tile_target, "max_memory_gib": max_memory_gib}


def _check_plan(plan: dict, bundle: MapBundle, max_range_m: float, plan_path=None) -> None:
    name = repr(str(plan_path)) if plan_path is not None else "the plan"
    bundle.need_georeferenced("tiles (a map bundle from repro import)")
    if list(bundle.shape) != plan["map"]["shape"]:
        raise ReproError(f"the plan {name} is for a {plan['map']['shape'][0]} x {plan['map']['shape'][1]} map "
                         f"but {bundle.label} is {bundle.shape[0]} x {bundle.shape[1]}; plan it again")
    meta = bundle.meta
    if meta is not None and (not math.isclose(plan["map"]["cell_m"], meta.cell_m, rel_tol=1e-9)
                             or plan["map"].get("crs") != meta.crs):
        raise ReproError(f"the plan {name} is for cells of {plan['map']['cell_m']:g} m in {plan['map'].get('crs')}, but "
                         f"{bundle.label} has cells of {meta.cell_m:g} m in {meta.crs}; plan it again")
    if plan["map"].get("heights_sha256") != bundle.digest:
        raise ReproError(f"the plan {name} was made for another map than {bundle.label} (the heights' SHA-256 differs); "
                         "give the plan's map as --heights, or plan this map again")
    if not math.isclose(plan["max_range_m"], max_range_m):
        raise ReproError(f"the plan's halo is for a {plan['max_range_m']:g} m range, not --max-range-m "
                         f"{max_range_m:g}; plan it again with that range")


def place_tile(bundle: MapBundle, plan: dict, tile: int, *, progress=None, plan_path=None, **options) -> dict:
    """Round 1 on tile ``tile`` of ``plan``: its result, JSON-ready (``repro tiles place`` writes it).
    ``options``: :func:`resolve`'s."""
    if not 0 <= tile < len(plan["tiles"]):
        name = repr(str(plan_path)) if plan_path is not None else "the plan"
        raise ReproError(f"--tile {tile} is not in the plan {name} (tiles 0..{len(plan['tiles']) - 1})")
    _check_plan(plan, bundle, _need_range(options.get("max_range_m")), plan_path)
    s = resolve(bundle, **options)
    st, sh = s["setup"], s["shared"]
    prog = progress if progress is not None else Progress(quiet=True)
    with prog.phase(f"tile {tile}", order=sh["k"]):
        out = run_tile(st.heights, st.top, st.sensor_height, st.max_range, plan["tiles"][tile], k=sh["k"],
                       weights=s["weights"], target=s["tile_target"], target_of=sh["target_of"], eps=sh["eps"],
                       seed=sh["seed"], method=sh["method"], where=s["where"], mask=s["mask"], fixed=s["fixed"],
                       max_table_gib=s["max_memory_gib"], progress=prog)
    out["plan"] = plan["digest"]
    out["tile_digest"] = tile_digest(plan, tile)
    out["parameters"] = sh
    out["digest"] = result_digest(json.loads(json.dumps(out)))  # as the JSON file holds it
    return out


def merge(bundle: MapBundle, plan: dict, tile_results, *, progress=None, plan_path=None, **options) -> PlacementResult:
    """Round 2 over the tiles' results (paths or dicts): a :class:`~repro.city.design.PlacementResult`
    on the whole map whose :meth:`to_dict` is what ``repro tiles merge --out`` writes."""
    _check_plan(plan, bundle, _need_range(options.get("max_range_m")), plan_path)
    s = resolve(bundle, **options)
    shared = json.loads(json.dumps(s["shared"]))  # as a tile's JSON holds it
    found, names = {}, {}
    allowed = _allowed(s["setup"].heights, s["where"], s["mask"])
    if s["fixed"] is not None and len(s["fixed"]):
        allowed = allowed.copy()
        allowed[s["fixed"][:, 0], s["fixed"][:, 1]] = True
    for item in tile_results:
        path = item if isinstance(item, (str, Path)) else None
        t = load_json(path, "tile result") if path is not None else json.loads(json.dumps(item))
        name = repr(str(path)) if path is not None else f"tile result {t.get('tile') if isinstance(t, dict) else '?'}"
        _check_tile_result(t, name, plan, plan_path, shared, allowed)
        if t["tile"] in found:
            raise ReproError(f"{name} and {names[t['tile']]} are both results of tile {t['tile']}; give each tile's "
                             "result once")
        found[t["tile"]], names[t["tile"]] = t, name
    missing = sorted(set(range(len(plan["tiles"]))) - set(found))
    if missing:
        raise ReproError(f"tile result(s) {', '.join(map(str, missing[:5]))}{' ...' if len(missing) > 5 else ''} missing "
                         f"of the plan's {len(plan['tiles'])}; place every tile first")
    st, sh = s["setup"], s["shared"]
    t0 = time.perf_counter()
    prog = progress if progress is not None else Progress(quiet=True)
    with prog.phase("merge", order=sh["k"]):
        result, problem, info = merge_tiles(
            st.heights, st.top, st.sensor_height, st.max_range, list(found.values()), k=sh["k"], weights=s["weights"],
            target=sh["target"], target_of=sh["target_of"], eps=sh["eps"], seed=sh["seed"], method=sh["method"],
            where=s["where"], fixed=s["fixed"], max_table_gib=s["max_memory_gib"], progress=prog)
    info["round2_s"] = time.perf_counter() - t0
    tiles_block = {"plan": str(plan_path) if plan_path is not None else None, "n_tiles": info["n_tiles"],
                   "tile_cells": plan["tile_cells"], "halo_cells": plan["halo_cells"], "tile_m": plan["tile_m"],
                   "max_range_m": plan["max_range_m"], "tile_target": s["tile_target"],
                   "tile_sensors": info["tile_sensors"], "n_union": info["n_union"],
                   "union_ceiling": info["union_ceiling"],
                   "tile_candidates": [found[i]["n_candidates"] for i in sorted(found)]}
    round1 = [found[i]["timings"].get("total_s", 0.0) for i in sorted(found)]
    tiles_block.update({"round1_s": round1, "round1_total_s": float(sum(round1)), "round1_max_s": float(max(round1)),
                        "round2_s": info["round2_s"],
                        "tile_ceiling_m3": [volume_m3(found[i]["ceiling_units3"][-1], bundle.meta) for i in sorted(found)]})
    return PlacementResult(bundle, st, problem, result, {"target_of": sh["target_of"], "target_asked": sh["target"],
                                                        "method_name": sh["method"], "tiles_info": info,
                                                        "tiles": tiles_block, "where": s["where"]})
