"""City scale with directional sensors: exact lazy greedy (eps 0.01, k = 3), streamed (no full
table; a table of windows within ``--max-memory-gib``), to ``--target`` (0.9) of the street
ceiling's order-3 coverage, on N x N synthetic maps at 2 m per cell with a range (default 100 m
= 50 cells), for each N two kinds of sensor: all-round (fov 360, one azimuth per cell) and
``--azimuths`` (8) of ``--fov-deg`` (90) per cell (a candidate is a cell and an azimuth; a cell's
azimuths share one sweep).

The maps are bench_range.py's district maps: ``sample_environment(N, 0, crop_px=2 N)`` (seed 0,
footprints drawn at 1 m, 2 m per cell), beyond 1024 cells a mosaic of 1024^2 maps (seeds 0, 1, ...
row by row; N a multiple of 1024); the range in units of the map side is ``cells / N``, street
sensors at 0, top 1, as there. Each map is made once, in its own process, and saved, so every case
(and the previous engine) reads the same heights.

Each case runs in a fresh process (its peak RSS is its own: the parent reads the child's
``ru_maxrss`` through ``os.wait4``, and the child reports its VmHWM), after a warm-up on a 64^2
corner of the same map (the kernels loaded from numba's cache, outside the timings; a first
process per engine and kind of sensor fills that cache), and the high-water mark is reset after
the warm-up (``/proc/self/clear_refs``), so the peak is the case's own.
Prints per case: candidates, build (viewsheds + ceiling pass), placement, end to end, sensors,
evaluations, evaluations per sensor, placement time over one ceiling pass's time, peak RSS; then a
markdown table for benchmarks/README.md with the machine.

``--baseline-ref GITREF``: also run the all-round cases with the engine of that commit (its
``src`` extracted once with ``git archive`` under the system's temp folder, the child run with
``PYTHONPATH`` on it), each back to back with the new engine's; the table gives previous / new.
The previous engine has no field of view, so the directional cases run with the new one only.

    python benchmarks/bench_city.py [--sizes 256 512 1024 2048] [--range-m 100 | --cells 50]
        [--fov-deg 90] [--azimuths 8] [--target 0.9] [--max-sensors 20000] [--timeout S]
        [--repeats 1] [--max-memory-gib 4] [--baseline-ref GITREF] [--json OUT]
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import io
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import cpu_model  # noqa: E402

HERE = Path(__file__).resolve()
ROOT = HERE.parents[1]
CELL_M = 2.0  # metres per cell of the synthetic maps (footprints drawn at 1 m, crop of 2 N px)
WARM = 64  # side of the warm-up crop


# ---------------------------------------------------------------- child processes


def make_map(n: int, seed: int):
    """bench_range.py's synthetic district map of side ``n`` (2 m per cell)."""
    import numpy as np

    from repro.maps.environments import sample_environment

    if n <= 1024:
        return sample_environment(n, seed, crop_px=2 * n).heights
    if n % 1024:
        raise SystemExit(f"synthetic maps beyond 1024 cells are mosaics of 1024^2 maps: N must be a multiple of 1024, got {n}")
    t = n // 1024
    return np.block([[sample_environment(1024, seed + i * t + j, crop_px=2048).heights for j in range(t)]
                     for i in range(t)])


def child_map(spec: dict) -> None:
    import numpy as np

    t = time.perf_counter()
    h = np.ascontiguousarray(make_map(spec["n"], spec["seed"]), dtype=np.float64)
    np.save(spec["path"], h)
    print(json.dumps({"shape": list(h.shape), "map_s": time.perf_counter() - t,
                      "building_fraction": float((h > 0).mean()),
                      "sha256": hashlib.sha256(h.tobytes()).hexdigest()}))


def vm_hwm_gib() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 2**20
    except OSError:
        pass
    return float("nan")


def child_case(spec: dict) -> None:
    import resource

    import numba
    import numpy as np

    import repro
    from repro.placement.problem import Problem, place

    h = np.load(spec["map"])
    rc = spec["range_cells"]
    directional = spec["fov_deg"] < 360

    def build(hh):
        kw = dict(table=False, max_range=None if rc <= 0 else rc / max(hh.shape), max_table_gib=spec["gib"])
        if directional:  # the previous engine has no such options: all-round cases call it as before
            kw.update(fov_deg=spec["fov_deg"], azimuths=spec["azimuths"])
        return Problem.build(hh, 3, **kw)

    def run(p, max_sensors):
        return place(p, "lazy", eps=0.01, target=spec["target"] * float(p.ceiling[-1]), max_sensors=max_sensors, seed=0)

    t = time.perf_counter()
    w = min(WARM, h.shape[0], h.shape[1])
    run(build(np.ascontiguousarray(h[:w, :w])), 5)
    warm = time.perf_counter() - t
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    if spec.get("prime"):  # only the warm-up: numba's cache filled for the cases after it
        print(json.dumps({"warmup_s": warm, "warmup_peak_gib": rss_before}))
        return
    try:  # the high-water mark from here on (VmHWM and the ru_maxrss the parent reads): the case's own
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        hwm_reset = True
    except OSError:
        hwm_reset = False

    t0 = time.perf_counter()
    p = build(h)
    t1 = time.perf_counter()
    r = run(p, spec["max_sensors"])
    t2 = time.perf_counter()
    az = getattr(r, "azimuths_deg", None)
    key = json.dumps([r.sensors, az])
    ceil = p.timings.get("ceiling_s", float("nan"))
    print(json.dumps({
        "engine": str(Path(repro.__file__).resolve().parents[1]),
        "numba_threads": numba.get_num_threads(),
        "shape": list(h.shape), "candidates": int(len(p.candidates)), "cells": int(len(p.candidates) // (spec["azimuths"] if directional else 1)),
        "warmup_s": warm, "warmup_peak_gib": rss_before,
        "build_s": t1 - t0, "viewsheds_s": p.timings.get("viewsheds_s", float("nan")), "ceiling_s": ceil,
        "place_s": t2 - t1, "placement_s": r.timings.get("placement_s", float("nan")), "total_s": t2 - t0,
        "place_over_ceiling": (t2 - t1) / ceil if ceil and ceil == ceil else float("nan"),
        "sensors": r.n_sensors, "stop": r.stop_reason, "evaluations": int(r.n_evaluations),
        "evals_per_sensor": r.n_evaluations / max(1, r.n_sensors),
        "ceiling3": float(p.ceiling[-1]), "final3": float(r.final()[-1]),
        "result_sha": hashlib.sha256(key.encode()).hexdigest()[:16],
        "hwm_reset": hwm_reset,
        "peak_self_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, "vmhwm_gib": vm_hwm_gib(),
    }))


# ---------------------------------------------------------------- the parent


def spawn(spec: dict, timeout: float | None, pythonpath: Path | None = None) -> tuple[dict | None, str, float, float]:
    """Run this script as a child on ``spec``; returns (its JSON or None, error text, wall seconds,
    the child's peak RSS in GiB from wait4). Error text 'timeout' when it ran past ``timeout``."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t = time.perf_counter()
        p = subprocess.Popen([sys.executable, str(HERE), "--child", json.dumps(spec)], stdout=out, stderr=err,
                             env=env, cwd=str(ROOT), start_new_session=True)
        deadline = None if timeout is None else t + timeout
        timed_out = False
        while True:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                break
            if deadline is not None and time.perf_counter() > deadline:
                timed_out = True
                os.killpg(p.pid, signal.SIGKILL)  # its own session: the child and nothing else
                pid, status, ru = os.wait4(p.pid, 0)
                break
            time.sleep(0.05)
        wall = time.perf_counter() - t
        p.returncode = os.waitstatus_to_exitcode(status)  # reaped here: tell Popen
        peak = ru.ru_maxrss / 2**20
        if timed_out:
            return None, "timeout", wall, peak
        out.seek(0)
        err.seek(0)
        text = out.read().strip()
        if p.returncode:
            return None, f"exit {p.returncode}: {err.read().strip()[-800:]}", wall, peak
        try:
            return json.loads(text.splitlines()[-1]), "", wall, peak
        except (ValueError, IndexError):
            return None, f"no result: {text[-400:]} {err.read().strip()[-400:]}", wall, peak


def baseline_src(ref: str) -> tuple[Path, str]:
    """The ``src`` folder of commit ``ref``, extracted once (git archive) under the temp folder."""
    sha = subprocess.run(["git", "rev-parse", "--verify", f"{ref}^{{commit}}"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.strip()
    base = Path(tempfile.gettempdir()) / f"bench_city_base_{sha[:12]}"
    if not (base / ".complete").exists():
        tar = subprocess.run(["git", "archive", "--format=tar", sha, "src"], cwd=ROOT, capture_output=True,
                             check=True).stdout
        with tarfile.open(fileobj=io.BytesIO(tar)) as tf:
            tf.extractall(base)
        (base / ".complete").write_text(sha + "\n")
    return base / "src", sha


def machine_info() -> dict:
    import numba

    cpu = cpu_model()
    mem = float("nan")
    try:
        with open("/proc/meminfo") as f:
            mem = next(int(line.split()[1]) for line in f if line.startswith("MemTotal")) / 2**20
    except (OSError, StopIteration):
        pass
    try:
        nproc = len(os.sched_getaffinity(0))
    except AttributeError:
        nproc = os.cpu_count()
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()
    return {"cpu": cpu, "nproc": nproc, "mem_gib": mem, "numba": numba.__version__,
            "numba_threads": numba.get_num_threads(), "python": platform.python_version(),
            "commit": head + (" + uncommitted changes in src" if dirty else ""),
            "date": datetime.date.today().isoformat()}


def med(vals):
    vals = [v for v in vals if v == v]
    return statistics.median(vals) if vals else float("nan")


def summarise(runs: list[dict], peaks: list[float]) -> dict:
    """Medians over the repeats of one case (counts from the first; ``same`` says whether every
    repeat placed the same sensors)."""
    out = dict(runs[0])
    for k in ("warmup_s", "build_s", "viewsheds_s", "ceiling_s", "place_s", "placement_s", "total_s",
              "place_over_ceiling", "peak_self_gib", "vmhwm_gib"):
        out[k] = med([r[k] for r in runs])
    out["peak_gib"] = med(peaks)
    out["total_all_s"] = [r["total_s"] for r in runs]
    out["repeats"] = len(runs)
    out["same"] = len({r["result_sha"] for r in runs}) == 1
    return out


def fmt_s(s: float) -> str:
    return f"{s:.2f} s" if s < 10 else f"{s:,.1f} s"


def table(rows: list[dict], info: dict, args) -> str:
    rng = "none" if args.cells <= 0 else f"{args.cells * CELL_M:g} m ({args.cells:g} cells)"
    lines = [
        f"`python benchmarks/bench_city.py {' '.join(args.argv)}`".replace("`python benchmarks/bench_city.py `",
                                                                          "`python benchmarks/bench_city.py`"),
        "",
        f"Machine: {info['cpu']}, `nproc` = {info['nproc']}, {info['mem_gib']:.0f} GiB, numba {info['numba']} with "
        f"{info['numba_threads']} threads, Python {info['python']}; code {info['commit']}; {info['date']}. "
        f"Synthetic maps (bench_range.py's: seed 0, 2 m per cell), range {rng}, exact lazy greedy (eps 0.01, k = 3), "
        f"streamed (windows table within {args.max_memory_gib:g} GiB), to {args.target:g} of the order-3 ceiling; "
        f"each case in a fresh process after a warm-up; "
        + (f"medians of {args.repeats} runs." if args.repeats > 1 else "one run each."),
        "",
        "| N (cells) | sensors | engine | candidates | build (ceiling pass) | placement | end to end | sensors placed "
        "| evaluations | evaluations / sensor | placement / ceiling pass | peak RSS | previous / new |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    new = {(r["n"], r["kind"]): r for r in rows if r["engine_name"] == "new" and "error" not in r}
    for r in rows:
        kind = "all-round" if r["fov_deg"] >= 360 else f"{r['azimuths']} x {r['fov_deg']:g} deg"
        eng = "new" if r["engine_name"] == "new" else f"previous (`{r['engine_name']}`)"
        if "error" in r:
            lines.append(f"| {r['n']} | {kind} | {eng} | | | | {r['error']} | | | | | | |")
            continue
        cand = f"{r['candidates']:,}" if r["candidates"] == r["cells"] else f"{r['candidates']:,} ({r['cells']:,} cells)"
        ratio = ""
        b = new.get((r["n"], r["kind"]))
        if r["engine_name"] != "new" and b is not None:
            ratio = (f"{r['total_s'] / b['total_s']:.2f}x time, {r['peak_gib'] / b['peak_gib']:.2f}x peak, "
                     + ("same sensors" if r["result_sha"] == b["result_sha"] else "**different sensors**"))
        lines.append(
            f"| {r['n']} | {kind} | {eng} | {cand} | {fmt_s(r['build_s'])} ({fmt_s(r['ceiling_s'])}) | "
            f"{fmt_s(r['place_s'])} | {fmt_s(r['total_s'])} | {r['sensors']:,}"
            + ("" if r["stop"] == "target" else f" ({r['stop']})")
            + f" | {r['evaluations']:,} | {r['evals_per_sensor']:,.0f} | {r['place_over_ceiling']:.1f}x | "
            f"{r['peak_gib']:.2f} GiB | {ratio} |")
    return "\n".join(lines)


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        spec = json.loads(sys.argv[2])
        (child_map if spec["what"] == "map" else child_case)(spec)
        return
    ap = argparse.ArgumentParser(description="City scale: all-round against directional sensors, lazy greedy, streamed")
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024, 2048], help="map sides N, in cells")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--range-m", type=float, default=None, help=f"sensor range in metres (default 100; {CELL_M:g} m per cell; 0: none)")
    g.add_argument("--cells", type=float, default=None, help="sensor range in cells (default 50; 0: none)")
    ap.add_argument("--fov-deg", type=float, default=90.0, help="the directional sensors' field of view")
    ap.add_argument("--azimuths", type=int, default=8, help="azimuths offered per cell to the directional sensors")
    ap.add_argument("--kinds", default="all-round,directional",
                    help="which kinds of sensor to run, comma-separated (default both)")
    ap.add_argument("--target", type=float, default=0.9, help="fraction of the order-3 ceiling to reach")
    ap.add_argument("--max-sensors", type=int, default=20000)
    ap.add_argument("--max-memory-gib", type=float, default=4.0, help="the table / window budget (as repro place)")
    ap.add_argument("--seed", type=int, default=0, help="the maps' seed (bench_range.py: 0)")
    ap.add_argument("--timeout", type=float, default=None, help="seconds per case process (its warm-up included); past it the case is killed, "
                    "reported as 'timeout after S s', and larger N of that kind and engine skipped")
    ap.add_argument("--repeats", type=int, default=1, help="runs per case (fresh processes); medians when > 1")
    ap.add_argument("--baseline-ref", default=None, help="also run the all-round cases with this commit's engine")
    ap.add_argument("--json", default=None, metavar="OUT", help="write the rows (and the machine) here")
    args = ap.parse_args()
    args.argv = sys.argv[1:]
    args.cells = args.cells if args.cells is not None else (100.0 if args.range_m is None else args.range_m) / CELL_M
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    if not 0 < args.fov_deg < 360:
        ap.error("--fov-deg must be below 360 (the all-round case runs anyway)")

    info = machine_info()
    print(f"machine: {info['cpu']}, nproc {info['nproc']}, {info['mem_gib']:.0f} GiB, numba {info['numba']} with "
          f"{info['numba_threads']} threads, Python {info['python']}; code {info['commit']}", flush=True)
    engines = [("new", ROOT / "src")]
    if args.baseline_ref:
        src, sha = baseline_src(args.baseline_ref)
        engines.append((sha[:7], src))
        print(f"previous engine: {args.baseline_ref} = {sha[:12]}, from {src}", flush=True)
    kinds = [kd for kd in [("all-round", 360.0, 1), ("directional", args.fov_deg, args.azimuths)]
             if kd[0] in args.kinds.split(",")]
    rows, timed_out, primed = [], set(), set()
    with tempfile.TemporaryDirectory(prefix="bench_city_") as tmp:
        for n in args.sizes:
            mp = str(Path(tmp) / f"map_{n}.npy")
            m, err, wall, _ = spawn({"what": "map", "n": n, "seed": args.seed, "path": mp}, None, ROOT / "src")
            if m is None:
                print(f"N={n}: no map ({err})", flush=True)
                continue
            print(f"N={n}: map {m['shape'][0]} x {m['shape'][1]} in {m['map_s']:.1f} s, "
                  f"{100 * m['building_fraction']:.1f}% building cells, sha256 {m['sha256'][:16]}", flush=True)
            for kind, fov, naz in kinds:
                # the previous engine has no field of view: directional cases run with the new one only;
                # with several engines the repeats alternate (new, previous, new, ...), back to back
                todo = [(name, src) for name, src in engines if name == "new" or fov >= 360]
                spec = {"what": "case", "map": mp, "range_cells": args.cells, "fov_deg": fov, "azimuths": naz,
                        "target": args.target, "max_sensors": args.max_sensors, "gib": args.max_memory_gib}
                runs = {name: ([], []) for name, _ in todo}
                fail = {}
                for name, src in todo:
                    head = f"N={n:5d} {kind:>11} {name:>7}"
                    if (kind, name) in timed_out:
                        fail[name] = "skipped (a smaller N timed out)"
                        print(f"{head}: {fail[name]}", flush=True)
                    elif (kind, name) not in primed:  # compile (or load) every kernel once, into numba's cache
                        primed.add((kind, name))
                        r, err, wall, _ = spawn({**spec, "prime": True}, args.timeout, src)
                        print(f"{head}: kernels compiled or loaded in {wall:.1f} s (a 64^2 warm-up in its own process)"
                              + (f": {err}" if r is None else ""), flush=True)
                for _ in range(args.repeats):
                    for name, src in todo:
                        if name in fail:
                            continue
                        r, err, wall, peak = spawn(spec, args.timeout, src)
                        if r is None:
                            fail[name] = f"timeout after {args.timeout:g} s" if err == "timeout" else err
                            print(f"N={n:5d} {kind:>11} {name:>7}: {fail[name]}", flush=True)
                            if err == "timeout":
                                timed_out.add((kind, name))
                            continue
                        runs[name][0].append(r)
                        runs[name][1].append(peak)
                for name, src in todo:
                    head = f"N={n:5d} {kind:>11} {name:>7}"
                    row = {"n": n, "kind": kind, "fov_deg": fov, "azimuths": naz, "engine_name": name,
                           "range_cells": args.cells, "map_sha256": m["sha256"]}
                    if name in fail:
                        f = fail[name]
                        rows.append({**row, "error": f if f.startswith(("timeout", "skipped")) else "failed", "detail": f})
                        continue
                    s = {**row, **summarise(*runs[name])}
                    rows.append(s)
                    print(f"{head}: {s['candidates']:9,d} candidates, build {s['build_s']:7.2f} s (ceiling "
                          f"{s['ceiling_s']:.2f} s), lazy {s['place_s']:7.2f} s, total {s['total_s']:7.2f} s"
                          + (f" (runs {', '.join(f'{t:.1f}' for t in s['total_all_s'])})" if s["repeats"] > 1 else "")
                          + f", {s['sensors']:5d} sensors ({s['stop']}, order-3 {100 * s['final3']:.1f}%, ceiling "
                          f"{100 * s['ceiling3']:.1f}%), {s['evaluations']:,} evaluations "
                          f"({s['evals_per_sensor']:,.0f} per sensor), placement / ceiling {s['place_over_ceiling']:.1f}x, "
                          f"peak {s['peak_gib']:.2f} GiB (VmHWM {s['vmhwm_gib']:.2f}), warm-up {s['warmup_s']:.1f} s"
                          + ("" if s["same"] else "; repeats placed DIFFERENT sensors")
                          + ("" if Path(s["engine"]) == Path(src).resolve() else f"; engine from {s['engine']}!"),
                          flush=True)
    print()
    for n in args.sizes:
        a = next((r for r in rows if r["n"] == n and r["kind"] == "all-round" and r["engine_name"] == "new" and "error" not in r), None)
        d = next((r for r in rows if r["n"] == n and r["kind"] == "directional" and "error" not in r), None)
        if a and d:
            print(f"N={n}: {d['azimuths']} x {d['fov_deg']:g} deg / all-round: {d['total_s'] / a['total_s']:.2f}x end to "
                  f"end, {d['ceiling_s'] / a['ceiling_s']:.2f}x ceiling pass, {d['sensors'] / a['sensors']:.2f}x sensors, "
                  f"{d['peak_gib'] / a['peak_gib']:.2f}x peak")
    print()
    print(table(rows, info, args))
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": info, "args": {k: v for k, v in vars(args).items()},
                                               "rows": rows}, indent=1) + "\n")
        print(f"\nrows written to {args.json}")


if __name__ == "__main__":
    main()
