"""Engine benchmark: total viewshed and one full G_k evaluation at 128^2, GDAL as the baseline.

    python benchmarks/bench_engine.py [--size 128] [--repeats 5] [--big 512]

(a) the total viewshed (g of every street cell into a float32 table), against GDAL's viewshed
    run one observer at a time in-process (python3-gdal under Debian's /usr/bin/python3, the MEM
    driver, "Edge" mode, DEM output), in the same run;
(b) one full G_k evaluation (k = 3) for all candidates with |P| = 20, from the cached table, and
    the same evaluation streamed (sweep and reduce, no table);
(c) with --big N: the streamed path at N^2 (ceiling and one G_k evaluation) in a child process,
    its peak memory reported.
Prints medians and ratios; targets live in benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import dense_map, machine, np, rss_gib, timeit  # noqa: E402

from repro.engine import objective as cv  # noqa: E402
from repro.engine.viewsheds import candidate_cells, total_viewshed  # noqa: E402

GDAL_SCRIPT = r"""
import json, sys, time
import numpy as np
from osgeo import gdal
gdal.UseExceptions()
h = np.load(sys.argv[1]); cand = np.load(sys.argv[2]); repeats = int(sys.argv[3])
m, n = h.shape; dx = 1.0 / max(m, n)
src = gdal.GetDriverByName("MEM").Create("", n, m, 1, gdal.GDT_Float64)
src.SetGeoTransform((0.0, dx, 0.0, m * dx, 0.0, -dx))
band = src.GetRasterBand(1); band.WriteArray(h)
out = np.empty((len(cand), m, n), dtype=np.float32)
def run():
    for i, (r, c) in enumerate(cand):
        ds = gdal.ViewshedGenerate(band, "MEM", "", [], (c + 0.5) * dx, m * dx - (r + 0.5) * dx, 0.0, 0.0,
                                   255, 0, 0, -1, 0.0, gdal.GVM_Edge, 0.0,
                                   heightMode=gdal.GVOT_MIN_TARGET_HEIGHT_FROM_DEM)
        out[i] = np.maximum(ds.GetRasterBand(1).ReadAsArray(), h)
        ds = None
times = []
for _ in range(repeats):
    t = time.perf_counter(); run(); times.append(time.perf_counter() - t)
np.save(sys.argv[4], out[:: max(1, len(cand) // 50)])
print(json.dumps({"times": times, "version": gdal.__version__}))
"""


def gdal_baseline(h, cand, repeats):
    py = "/usr/bin/python3"
    if not Path(py).exists() or subprocess.run([py, "-c", "import osgeo.gdal"], capture_output=True).returncode:
        return None
    with tempfile.TemporaryDirectory() as d:
        np.save(f"{d}/h.npy", h)
        np.save(f"{d}/c.npy", cand)
        r = subprocess.run(
            [py, "-c", GDAL_SCRIPT, f"{d}/h.npy", f"{d}/c.npy", str(repeats), f"{d}/g.npy"],
            capture_output=True,
            text=True,
            env={**os.environ, "OMP_NUM_THREADS": "1"},
        )
        if r.returncode:
            print("GDAL baseline failed:", r.stderr.strip().splitlines()[-1:])
            return None
        res = json.loads(r.stdout)
        res["sample"] = np.load(f"{d}/g.npy")
    return res


def big_child(size: int) -> None:
    env = dense_map(size, seed=0)
    h = env.heights
    cand = candidate_cells(h)
    t = time.perf_counter()
    ceil = cv.ceiling_psi(h, cand, 3)
    t_ceil = time.perf_counter() - t
    rng = np.random.default_rng(0)
    psi = cv.psi_of(total_viewshed(h, cand[rng.choice(len(cand), 20, replace=False)]), 3)
    t = time.perf_counter()
    V = cv.gains_streamed(h, cand, psi)
    t_gain = time.perf_counter() - t
    print(json.dumps({
        "size": size, "candidates": int(len(cand)), "ceiling_s": t_ceil, "gains_s": t_gain,
        "peak_rss_gib": rss_gib(), "ceiling_order3": float(cv.coverage_fractions(ceil, h)[2]),
        "max_gain": float(V.max()), "table_would_be_gib": len(cand) * h.size * 4 / 2**30,
    }))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--big", type=int, default=512, help="streamed run at this size (0: skip)")
    ap.add_argument("--big-child", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.big_child:
        big_child(args.big_child)
        return

    print(f"machine: {machine()}")
    env = dense_map(args.size, seed=0)
    h = env.heights
    cand = candidate_cells(h)
    print(f"map: synthetic {args.size}^2 (seed {env.meta['seed']}, crop {env.meta['crop_px']} px), "
          f"{len(cand)} street candidates, {100 * env.building_fraction:.1f}% buildings")

    t = time.perf_counter()
    table = total_viewshed(h, cand)
    t_first = time.perf_counter() - t
    t_total, times = timeit(lambda: total_viewshed(h, cand, out=table), args.repeats)
    print(f"(a) total viewshed: median {t_total:.3f} s into the allocated table "
          f"(first call incl. allocation and page faults {t_first:.3f} s); table {table.nbytes / 2**30:.2f} GiB")

    gd = gdal_baseline(h, cand, max(1, min(3, args.repeats)))
    if gd is None:
        print("    GDAL baseline: python3-gdal under /usr/bin/python3 not available (apt-get install python3-gdal)")
    else:
        t_gdal = float(np.median(gd["times"]))
        step = max(1, len(cand) // 50)
        err = float(np.max(np.abs(gd["sample"] - table[::step])))
        print(f"    GDAL {gd['version']} one observer at a time: median {t_gdal:.3f} s; "
              f"ratio GDAL / ours = {t_gdal / t_total:.1f}x; max |diff| on {len(gd['sample'])} observers {err:.1e}")

    rng = np.random.default_rng(1)
    P = rng.choice(len(cand), 20, replace=False)
    psi = cv.psi_of(table[P], 3)
    w = cv.default_weights(3)
    t_gain, _ = timeit(lambda: cv.gains_from_table(table, psi) @ w, max(args.repeats, 10))
    print(f"(b) full G_3 for all {len(cand)} candidates, |P| = 20, from the table: median {t_gain:.4f} s")
    t_stream, _ = timeit(lambda: cv.gains_streamed(h, cand, psi) @ w, max(1, args.repeats // 2))
    print(f"    the same streamed (sweep + reduce, no table): median {t_stream:.3f} s")
    t_ceil, _ = timeit(lambda: cv.ceiling_psi(h, cand, 3, table=table), 3)
    print(f"    ceiling (k-min of all candidates) from the table: median {t_ceil:.3f} s")

    if args.big:
        r = subprocess.run([sys.executable, __file__, "--big-child", str(args.big)], capture_output=True, text=True)
        if r.returncode:
            print("(c) streamed run failed:", r.stderr.strip()[-500:])
        else:
            b = json.loads(r.stdout)
            print(f"(c) streamed at {b['size']}^2, {b['candidates']} candidates (a table would be "
                  f"{b['table_would_be_gib']:.0f} GiB): ceiling {b['ceiling_s']:.1f} s, one full G_3 "
                  f"{b['gains_s']:.1f} s, peak RSS {b['peak_rss_gib']:.2f} GiB")


if __name__ == "__main__":
    main()
