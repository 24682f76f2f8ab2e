"""What verifying the tool's own files costs: reading a map bundle with its sidecar checked (the
heights' SHA-256, transform, CRS) against reading its heights alone, and the check of a command's
output paths against its inputs.

    python benchmarks/bench_verify.py [--side 4096] [--repeats 5]

A synthetic georeferenced bundle of ``--side`` x ``--side`` cells (float32, 64 MiB at 4096) is
written by the library; ``MapBundle.read`` (load, checks, digest) is timed against
``repro.base.files.load_heights`` (load and value checks only), medians in the same process, and
their ratio. Then the checks every command runs on its output paths
(``repro.base.files.check_outputs`` with six inputs), per call.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine, timeit  # noqa: E402

from repro.base.files import check_outputs, load_heights  # noqa: E402
from repro.city.bundle import MapBundle  # noqa: E402
from repro.geodata.metric import MapMeta, load_meta  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    print(machine())
    from pyproj import CRS

    rng = np.random.default_rng(0)
    h = np.where(rng.random((a.side, a.side)) < 0.3, rng.uniform(3, 40, (a.side, a.side)), 0.0)
    meta = MapMeta(shape=(a.side, a.side), cell_m=1.0, top_m=40.0, crs="EPSG:32635",
                   crs_wkt=CRS.from_epsg(32635).to_wkt(), transform=[1.0, 0.0, 385000.0, 0.0, -1.0, 6673000.0])
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "city.npy"
        MapBundle.from_metres(h, meta).write(path)
        mib = path.stat().st_size / 2**20
        base, _ = timeit(lambda: load_heights(path), a.repeats)
        full, _ = timeit(lambda: MapBundle.read(path), a.repeats)
        side, _ = timeit(lambda: load_meta(path, (a.side, a.side), verify=False), a.repeats)
        print(f"map {a.side} x {a.side} ({mib:.0f} MiB .npy)")
        print(f"  load_heights (baseline)        {base * 1e3:8.1f} ms")
        print(f"  MapBundle.read (verified)      {full * 1e3:8.1f} ms   ratio {full / base:.2f}x")
        print(f"  the sidecar's checks, no digest {side * 1e3:7.1f} ms")
        for name in ("a.json", "b.csv", "c.shp", "d.npy", "e.tif", "f.gpkg"):
            (Path(d) / name).write_bytes(b"x")
        ins = [("--in", Path(d) / n) for n in ("a.json", "b.csv", "c.shp", "d.npy", "e.tif", "f.gpkg")]
        outs = [("--out", Path(d) / "r.json"), ("--csv", Path(d) / "r.csv"), ("--gpkg", Path(d) / "r.gpkg")]
        chk, _ = timeit(lambda: check_outputs(outs, ins), a.repeats * 20)
        print(f"  check_outputs (3 outputs, 6 inputs) {chk * 1e3:6.2f} ms per command")


if __name__ == "__main__":
    main()
