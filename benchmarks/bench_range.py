"""Sensors with a range: exact lazy greedy (eps 0.01, k = 3) to 90% of the street ceiling on
maps of side N at 2 m per cell, with a range of ``--range`` cells (default 50 = 100 m) and, as the
baseline in the same run, without a range where that finishes in minutes. Each case runs in its
own process, so that its peak memory is its own. Prints, per N: build (ceiling pass) and
placement seconds, sensors, gain evaluations, peak RSS, and the slope of log time against log N.

``--source synthetic`` (default): the synthetic generator (seed 0, footprints drawn at 1 m); beyond
1024 cells (the generator's crops stop at 2048 px) a mosaic of 1024^2 maps, seeds 0, 1, ... row by
row (N a multiple of 1024).
``--source bundled:kotka`` or ``bundled:helsinki``: real OSM footprints imported at 2 m per cell
(repro.geodata.cities.import_map), the N x N crop at the extract's centre (sizes larger than
the extract are skipped; N = 0: the whole extract), street sensors on ``--mount-m`` poles (4 m)
under a top at the tallest building.

    python benchmarks/bench_range.py [--sizes 128,256,512] [--range 50] [--unranged-max 256]
        [--source synthetic|bundled:kotka|bundled:helsinki] [--max-memory-gib 4] [--mount-m 4]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

CASE = r"""
import json, resource, sys, time
import numpy as np
from repro.maps.environments import sample_environment
from repro.placement.problem import Problem, place
n, rc, source, gib, mount_m = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], float(sys.argv[4]), float(sys.argv[5])
top, sh = 1.0, 0.0
if source == "synthetic" and n <= 1024:
    h = sample_environment(n, 0, crop_px=2 * n).heights
elif source == "synthetic":  # the generator's crops stop at 2048 px: a mosaic of 1024^2 maps (seeds 0, 1, ...)
    if n % 1024:
        sys.exit(f"synthetic maps beyond 1024 cells are mosaics of 1024^2 maps: N must be a multiple of 1024, got {n}")
    t = n // 1024
    h = np.block([[sample_environment(1024, i * t + j, crop_px=2048).heights for j in range(t)] for i in range(t)])
else:
    from repro.geodata.cities import import_map
    from repro.geodata.metric import default_top_m
    hm, _ = import_map(source, cell_m=2.0)
    if n:
        if min(hm.shape) < n:
            print(json.dumps({"skip": f"{source} is {hm.shape[0]} x {hm.shape[1]} cells at 2 m, smaller than {n}"}))
            sys.exit(0)
        r0, c0 = (hm.shape[0] - n) // 2, (hm.shape[1] - n) // 2  # the centre of the extract
        hm = hm[r0:r0 + n, c0:c0 + n]
    m_per_unit = 2.0 * max(hm.shape)
    top = default_top_m(hm) / m_per_unit
    h, sh = hm / m_per_unit, mount_m / m_per_unit
side = max(h.shape)
t0 = time.perf_counter()
p = Problem.build(h, 3, top=top, sensor_height=sh, table=False, max_range=None if rc <= 0 else rc / side,
                  max_table_gib=gib)
t1 = time.perf_counter()
r = place(p, "lazy", eps=0.01, target=0.9 * float(p.ceiling[-1]), max_sensors=20000, seed=0)
t2 = time.perf_counter()
print(json.dumps({"n": n, "shape": list(h.shape), "range": rc, "candidates": int(len(p.candidates)), "build_s": t1 - t0, "place_s": t2 - t1,
                  "sensors": r.n_sensors, "stop": r.stop_reason, "evaluations": int(r.n_evaluations),
                  "peak_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20}))
"""


def run(n: int, rc: float, source: str = "synthetic", gib: float = 4.0, mount_m: float = 4.0) -> dict:
    out = subprocess.run([sys.executable, "-c", CASE, str(n), str(rc), source, str(gib), str(mount_m)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def slope(rows):
    pts = [(math.log(math.sqrt(r["shape"][0] * r["shape"][1])), math.log(r["build_s"] + r["place_s"])) for r in rows]
    if len(pts) < 2:
        return float("nan")
    mx = sum(x for x, _ in pts) / len(pts)
    my = sum(y for _, y in pts) / len(pts)
    return sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)


def main() -> None:
    from _common import machine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="128,256,512")
    ap.add_argument("--range", type=float, default=50.0, help="range in cells (50 = 100 m at 2 m per cell)")
    ap.add_argument("--unranged-max", type=int, default=256, help="largest N also run without a range")
    ap.add_argument("--source", default="synthetic", help="synthetic, or bundled:kotka / bundled:helsinki footprints")
    ap.add_argument("--max-memory-gib", type=float, default=4.0, help="the table / window budget (as repro place)")
    ap.add_argument("--mount-m", type=float, default=4.0, help="real footprints: the street poles' height")
    args = ap.parse_args()
    print(f"machine: {machine()}; source {args.source}; memory budget {args.max_memory_gib:g} GiB")
    ranged, unranged = [], []
    for n in (int(v) for v in args.sizes.split(",")):
        for rc, rows in ((args.range, ranged), (0.0, unranged)):
            if rc <= 0 and n > args.unranged_max:
                continue
            r = run(n, rc, args.source, args.max_memory_gib, args.mount_m)
            if "skip" in r:
                print(f"N={n}: skipped ({r['skip']})")
                continue
            rows.append(r)
            what = f"range {rc:g} cells" if rc > 0 else "no range"
            print(f"N={n:5d} ({r['shape'][0]} x {r['shape'][1]}) {what:>16}: {r['candidates']:8d} candidates, build {r['build_s']:7.1f} s, lazy "
                  f"{r['place_s']:7.1f} s, {r['sensors']:5d} sensors ({r['stop']}), {r['evaluations']:9d} evaluations, "
                  f"peak {r['peak_gib']:.2f} GiB", flush=True)
    for a in ranged:
        b = next((u for u in unranged if u["n"] == a["n"]), None)
        if b is not None:
            ta, tb = a["build_s"] + a["place_s"], b["build_s"] + b["place_s"]
            print(f"N={a['n']}: no range / range = {tb / ta:.2f}x in time (different problems: the ranged one needs "
                  f"{a['sensors']} sensors, the unranged {b['sensors']})")
    print(f"slope of log time against log N: range {slope(ranged):.2f}, no range {slope(unranged):.2f} "
          "(the area is N^2: 2 = linear in the area)")


if __name__ == "__main__":
    main()
