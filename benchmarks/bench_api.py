"""The Python API for real cities against the engine's own calls: what the layer costs.

    python benchmarks/bench_api.py [--repeats 3]

On the README's Kamppi neighbourhood (bundled Helsinki, 173 x 145 cells at 2 m): ``repro.place``
(metres, the sidecar, checks, the result's conversions) against the same placement through the
domain-unit API (``Problem.build`` and ``place`` with the converted setup), in the same process,
medians and their ratio; both must place the same sensors. Then ``repro.coverage`` read back from
the GeoPackage export against the same from the plan, and the command tree's start-up
(``repro --help``, a fresh process each time).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine, timeit  # noqa: E402

import repro  # noqa: E402
from repro.placement.problem import Problem, place  # noqa: E402

BBOX = (24.940, 60.165, 24.945, 60.168)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print(machine())
    with tempfile.TemporaryDirectory() as d:
        city = repro.import_map("bundled:helsinki", bbox=BBOX, cell_m=2)
        city.write(Path(d) / "kamppi.npy")
        city = repro.read_map(Path(d) / "kamppi.npy")
        out = {}

        def api():
            out["api"] = repro.place(city, k=3, target=0.9, mount_m=4)

        def engine():
            s = city.setup(mount_m=4)
            p = Problem.build(s.heights, 3, None, s.top, s.sensor_height)
            out["engine"] = place(p, "lazy", eps=0.01, target=0.9, max_sensors=200, seed=0)

        t_api, _ = timeit(api, a.repeats)
        t_eng, _ = timeit(engine, a.repeats)
        same = out["api"].result.sensors == out["engine"].sensors
        print(f"place, Kamppi {city.shape[0]} x {city.shape[1]}: API {t_api:.3f} s, engine {t_eng:.3f} s, "
              f"ratio {t_api / t_eng:.2f}x; same sensors: {same} ({out['api'].n_sensors})")
        gpkg = Path(d) / "s.gpkg"
        out["api"].to_file(gpkg)
        t_file, _ = timeit(lambda: repro.coverage(city, gpkg), a.repeats)
        t_plan, _ = timeit(lambda: repro.coverage(city, out["api"]), a.repeats)
        same = (repro.coverage(city, gpkg).to_dict()["coverage"] == repro.coverage(city, out["api"]).to_dict()["coverage"])
        print(f"coverage: from the GeoPackage {t_file:.3f} s, from the plan {t_plan:.3f} s, ratio {t_file / t_plan:.2f}x; "
              f"same numbers: {same}")
    starts = []
    for _ in range(a.repeats):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "repro", "--help"], capture_output=True, check=True)
        starts.append(time.perf_counter() - t)
    print(f"repro --help: median {sorted(starts)[len(starts) // 2]:.2f} s over {a.repeats} fresh processes")


if __name__ == "__main__":
    main()
