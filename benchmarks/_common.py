"""Helpers shared by the benchmark scripts: timing, the machine, a representative map."""

from __future__ import annotations

import os
import platform
import statistics
import time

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


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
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
