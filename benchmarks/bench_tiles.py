"""A city in tiles (repro.city.tiles, GreeDi's two rounds) against single-machine lazy greedy on the same
map, in the same run: exact lazy greedy (eps 0.01, k = 3, seed 0) to 90% of the street ceiling,
street sensors on 4 m poles with a range of ``--range-m`` (100 m), on the N x N centre crop of a
real extract at 2 m per cell (Kotka by default: 1024^2 is 2 km x 2 km, nearly the whole extract).

Each case runs in its own process (its peak memory is its own): ``single`` (the baseline: one
Problem on the whole map, as ``repro place --target-of ceiling`` builds it) and ``tiled`` for each
``--tile-m`` (round 1: every tile one after the other, each timed, as a Snakemake job would run it;
round 2 on the whole map over the union). Prints sensors, times and peak memory, the ratio of the
tiled count to the single-machine one (the target: within 5%) and of the times (every case with
numba's threads, 2 here: the tiles one after the other are this machine's wall time for them), and
the wall time with every tile on a node of its own (the longest tile, then round 2).

    python benchmarks/bench_tiles.py [--source bundled:kotka] [--size 1024] [--range-m 100]
        [--tile-m 512,1024] [--tile-target 0.9,0.95] [--max-memory-gib 4] [--skip-single]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

CASE = r"""
import json, resource, sys, time
import numpy as np
from repro.geodata.cities import import_map
from repro.geodata.metric import default_top_m
from repro.placement.problem import Problem, place
from repro.city.tiles import halo_cells, merge_tiles, plan_tiles, run_tile
source, n, range_m, gib, mode, tile_m, tile_target = (sys.argv[1], int(sys.argv[2]), float(sys.argv[3]),
                                                      float(sys.argv[4]), sys.argv[5], float(sys.argv[6]), float(sys.argv[7]))
cell = 2.0
hm, _ = import_map(source, cell_m=cell)
if n:
    r0, c0 = max(0, (hm.shape[0] - n) // 2), max(0, (hm.shape[1] - n) // 2)
    hm = hm[r0:r0 + n, c0:c0 + n]
mpu = cell * max(hm.shape)
top_m = default_top_m(hm)
h = np.minimum(hm, top_m) / mpu
top, mount, rng = float(np.float32(top_m / mpu)), 4.0 / mpu, range_m / mpu
h = np.minimum(h, top)
out = {"shape": list(h.shape), "street": int((h == 0).sum())}
t0 = time.perf_counter()
if mode == "single":
    p = Problem.build(h, 3, top=top, sensor_height=mount, table=False, max_range=rng, max_table_gib=gib)
    t1 = time.perf_counter()
    r = place(p, "lazy", eps=0.01, target=0.9 * float(p.ceiling[-1]), max_sensors=100000, seed=0)
    out.update(build_s=t1 - t0, place_s=time.perf_counter() - t1, sensors=r.n_sensors, stop=r.stop_reason,
               coverage=float(r.final()[-1]), ceiling=float(p.ceiling[-1]))
else:
    tiles = plan_tiles(h.shape, int(round(tile_m / cell)), halo_cells(range_m / cell))
    results = []
    for t in tiles:
        results.append(run_tile(h, top, mount, rng, t, k=3, target=tile_target, target_of="ceiling", eps=0.01, seed=0,
                                max_table_gib=gib))
    t1 = time.perf_counter()
    r, p, info = merge_tiles(h, top, mount, rng, results, k=3, target=0.9, target_of="ceiling", eps=0.01, seed=0,
                             max_table_gib=gib)
    out.update(n_tiles=len(tiles), crop=max(t["crop"][1] - t["crop"][0] for t in tiles),
               tile_s=[x["timings"]["total_s"] for x in results], tile_sensors=info["tile_sensors"],
               tile_candidates=[x["n_candidates"] for x in results], union=info["n_union"], round2_s=time.perf_counter() - t1,
               sensors=r.n_sensors, stop=r.stop_reason, coverage=float(r.final()[-1]), ceiling=float(r.ceiling[-1]))
out["peak_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
print(json.dumps(out))
"""


def run(source, n, range_m, gib, mode, tile_m=0.0, tile_target=0.9) -> dict:
    out = subprocess.run([sys.executable, "-c", CASE, source, str(n), str(range_m), str(gib), mode, str(tile_m),
                          str(tile_target)],
                         capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"{mode} case failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    from _common import machine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", default="bundled:kotka")
    ap.add_argument("--size", type=int, default=1024, help="the centre crop's side in cells (0: the whole extract)")
    ap.add_argument("--range-m", type=float, default=100.0)
    ap.add_argument("--tile-m", default="512,1024", help="tile cores' sides in metres, comma-separated")
    ap.add_argument("--tile-target", default="0.9",
                    help="the tiles' own targets (of their cores' ceilings), comma-separated; the merge's is 0.9")
    ap.add_argument("--max-memory-gib", type=float, default=4.0)
    ap.add_argument("--skip-single", action="store_true", help="no baseline (it takes the longest)")
    a = ap.parse_args()
    print(f"machine: {machine()}; {a.source}, centre {a.size or 'whole'}, 2 m per cell, range {a.range_m:g} m, "
          f"4 m poles, 90% of the ceiling, budget {a.max_memory_gib:g} GiB", flush=True)
    single = None
    if not a.skip_single:
        single = run(a.source, a.size, a.range_m, a.max_memory_gib, "single")
        t = single["build_s"] + single["place_s"]
        print(f"single machine: {single['shape'][0]} x {single['shape'][1]}, {single['street']} street cells: "
              f"{single['sensors']} sensors ({single['stop']}, {100 * single['coverage'] / single['ceiling']:.2f}% of the "
              f"ceiling) in {t:.1f} s (build {single['build_s']:.1f} s), peak {single['peak_gib']:.2f} GiB", flush=True)
    cases = [(float(m), float(t)) for m in a.tile_m.split(",") for t in a.tile_target.split(",")]
    for tile_m, tile_target in cases:
        r = run(a.source, a.size, a.range_m, a.max_memory_gib, "tiled", tile_m, tile_target)
        total, longest = sum(r["tile_s"]), max(r["tile_s"])
        wall = longest + r["round2_s"]
        print(f"tiles of {tile_m:g} m, tile target {tile_target:g}: {r['n_tiles']} tiles (crops up to {r['crop']} cells), {sum(r['tile_sensors'])} "
              f"sensors placed in round 1 ({r['union']} distinct), round 2 keeps {r['sensors']} ({r['stop']}, "
              f"{100 * r['coverage'] / r['ceiling']:.2f}% of the ceiling); round 1 {total:.1f} s in all (longest tile "
              f"{longest:.1f} s), round 2 {r['round2_s']:.1f} s; a node per tile: {wall:.1f} s; peak {r['peak_gib']:.2f} GiB "
              "(the largest tile or round 2)", flush=True)
        if single is not None:
            t = single["build_s"] + single["place_s"]
            print(f"  tiled / single: {r['sensors'] / single['sensors']:.3f}x the sensors (target <= 1.05), "
                  f"{(total + r['round2_s']) / t:.2f}x the time here, {wall / t:.2f}x with a node per tile; "
                  f"ceilings {r['ceiling']:.6f} / {single['ceiling']:.6f}", flush=True)


if __name__ == "__main__":
    main()
