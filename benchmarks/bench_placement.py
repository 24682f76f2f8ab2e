"""Placement benchmark: Algorithm 1 brute force against lazy (and stochastic) at 128^2; the
streamed path at 512^2.

    python benchmarks/bench_placement.py [--maps 5] [--size 128] [--big 512] [--big-methods lazy,stochastic]

For each synthetic map (the first dense maps from seed 0 on): Problem.build (the viewshed table
and the ceiling) then Algorithm 1 with eps = 0.01, k = 3, target 0.9, brute force and lazy in the
same process, end-to-end wall time including the viewsheds, gain evaluations, and the ratio; the
two must place the same sensors. Stochastic greedy on the same maps: its sensors needed and the
order-3 coverage it reaches against exact greedy's. With --big N, lazy and stochastic on an N^2 map
with no table (streamed), to 90% or saturation (no cap on sensors), each in a child process so
its peak memory is its own.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import dense_map, machine, np, rss_gib  # noqa: E402

from repro.placement.problem import Problem, place  # noqa: E402

RUN = dict(eps=0.01, target=0.9, max_sensors=200, seed=0)


def one_map(env):
    out = {}
    t = time.perf_counter()
    pr = Problem.build(env.heights, 3)
    build = time.perf_counter() - t
    out["build_s"] = build
    out["n_candidates"] = len(pr.candidates)
    for method in ("greedy_full", "greedy", "lazy", "stochastic"):
        t = time.perf_counter()
        r = place(pr, "greedy", incremental=False, **RUN) if method == "greedy_full" else place(pr, method, **RUN)
        out[method] = {"s": time.perf_counter() - t + build, "evals": r.n_evaluations, "n": r.n_sensors,
                       "final": r.final()[-1], "stop": r.stop_reason, "sensors": r.sensors}
    out["ceiling3"] = pr.ceiling[-1]
    return out


def summary(rows) -> None:
    def med(f):
        return statistics.median(f(r) for r in rows)

    print(f"median: brute {med(lambda r: r['greedy_full']['s']):.2f} s, brute with incremental rows "
          f"{med(lambda r: r['greedy']['s']):.2f} s, lazy {med(lambda r: r['lazy']['s']):.2f} s, ratio brute / lazy "
          f"{med(lambda r: r['greedy_full']['s'] / r['lazy']['s']):.1f}x, evaluations saved "
          f"{med(lambda r: r['greedy']['evals'] / r['lazy']['evals']):.1f}x")
    loss = [r["stochastic"]["n"] - r["lazy"]["n"] for r in rows]
    print(f"stochastic vs exact greedy: sensors needed {[r['stochastic']['n'] for r in rows]} vs "
          f"{[r['lazy']['n'] for r in rows]} (extra: median {statistics.median(loss)}, max {max(loss)}); "
          f"median time {med(lambda r: r['stochastic']['s']):.2f} s")


def big_child(size: int, method: str) -> None:
    env = dense_map(size, seed=0)
    t = time.perf_counter()
    pr = Problem.build(env.heights, 3, table=False)
    build = time.perf_counter() - t
    t = time.perf_counter()
    r = place(pr, method, **{**RUN, "max_sensors": 5000})  # to 90% or saturation
    run = time.perf_counter() - t
    print(json.dumps({"size": size, "method": method, "candidates": len(pr.candidates), "build_s": build,
                      "run_s": run, "n_sensors": r.n_sensors, "final3": r.final()[-1], "stop": r.stop_reason,
                      "evals": r.n_evaluations, "ceiling3": pr.ceiling[-1], "peak_rss_gib": rss_gib(),
                      "buildings": env.n_buildings}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=int, default=5)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--big", type=int, default=0, help="also run the streamed path at this size")
    ap.add_argument("--big-methods", default="stochastic,lazy")
    ap.add_argument("--big-child", nargs=2, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.big_child:
        big_child(int(args.big_child[0]), args.big_child[1])
        return
    print(f"machine: {machine()}")
    print(f"Algorithm 1, eps = {RUN['eps']}, k = 3, target {RUN['target']}, {args.size}^2 synthetic maps "
          f"(2 m per cell); times are end to end, viewshed table and ceiling included")
    rows = []
    seed = 0
    for j in range(args.maps):
        env = dense_map(args.size, seed=seed)
        seed = env.meta["seed"] + 1
        # warm-up: compile every kernel once, outside the timings
        if j == 0:
            one_map(dense_map(32, seed=0))
        r = one_map(env)
        same = r["greedy_full"]["sensors"] == r["greedy"]["sensors"] == r["lazy"]["sensors"]
        rows.append(r)
        print(f"map seed {env.meta['seed']:3d}: {r['n_candidates']} candidates, build {r['build_s']:.2f} s | "
              f"brute {r['greedy_full']['s']:.2f} s ({r['greedy']['evals']} evals), incremental rows "
              f"{r['greedy']['s']:.2f} s | lazy {r['lazy']['s']:.2f} s "
              f"({r['lazy']['evals']} evals) | speed-up {r['greedy_full']['s'] / r['lazy']['s']:.1f}x, evals saved "
              f"{r['greedy']['evals'] / r['lazy']['evals']:.1f}x | same sensors: {same} | {r['lazy']['n']} sensors, "
              f"stop {r['lazy']['stop']} | stochastic {r['stochastic']['s']:.2f} s, {r['stochastic']['n']} sensors")
    if rows:
        summary(rows)
    for method in [m for m in args.big_methods.split(",") if m] if args.big else []:
        p = subprocess.run([sys.executable, __file__, "--big-child", str(args.big), method], capture_output=True, text=True)
        if p.returncode:
            print(f"{method} at {args.big}^2 failed: {p.stderr.strip()[-400:]}")
            continue
        b = json.loads(p.stdout)
        print(f"{method} at {b['size']}^2 streamed, {b['candidates']} candidates, {b['buildings']} buildings: "
              f"build (ceiling) {b['build_s']:.0f} s + placement {b['run_s']:.0f} s = {b['build_s'] + b['run_s']:.0f} s; "
              f"{b['n_sensors']} sensors, order-3 {100 * b['final3']:.1f}% (ceiling {100 * b['ceiling3']:.1f}%), "
              f"stop {b['stop']}, {b['evals']} evaluations, peak RSS {b['peak_rss_gib']:.2f} GiB")


if __name__ == "__main__":
    main()
