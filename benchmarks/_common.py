"""Helpers shared by the benchmark scripts: timing, the machine, a representative map."""

from __future__ import annotations

import base64
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numba
import numpy as np


def timeit(fn, repeats: int) -> tuple[float, list[float]]:
    """Median wall time of ``fn()`` over ``repeats`` calls (after one warm-up call), and all times."""
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), else what platform knows."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return cpu


def machine() -> str:
    cpu = cpu_model()
    return f"{cpu}, {os.cpu_count()} cores, numba {numba.__version__} with {numba.get_num_threads()} threads"


def dense_map(size: int, seed: int = 0, crop_px: int | None = None, min_fraction: float = 0.15):
    """The first synthetic map from ``seed`` on with at least ``min_fraction`` building cells."""
    from repro.maps.environments import sample_environment

    for s in range(seed, seed + 1000):
        env = sample_environment(size, s, crop_px=crop_px)
        if env.building_fraction >= min_fraction:
            return env
    raise RuntimeError("no dense map found")


def rss_gib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


__all__ = ["timeit", "machine", "dense_map", "rss_gib", "np"]


def snakemake_jobs(root, results: str) -> list[dict]:
    """Snakemake's records of the last run of every output under ``results`` (and the reports) in
    the checkout ``root`` (``.snakemake/metadata``): one dict per job, ``rule``, ``start``, ``end``
    (epoch seconds) and ``log`` (its first log file, else the output), by start time."""
    seen = {}
    for f in (Path(root) / ".snakemake" / "metadata").iterdir():
        try:
            name = base64.b64decode(f.name.replace("@", "/") + "==").decode()
            m = json.loads(f.read_text())
        except (ValueError, UnicodeDecodeError):
            continue
        if not m.get("starttime") or not (name.startswith(results) or name.startswith("reports/")):
            continue
        key = (m["rule"], (m.get("log") or [name])[0])
        seen[key] = {"rule": m["rule"], "start": float(m["starttime"]), "end": float(m["endtime"]), "log": key[1]}
    return sorted(seen.values(), key=lambda j: j["start"])
