"""The paper's timing claim, measured: one G_k evaluation by the exact kernel against one forward pass.

The paper: a brute-force G_k on 128^2 took 1.44 s (C++, 24 cores of a Xeon Gold 6248R); a forward
pass of its network 0.08 s (V100). Here, on whatever machine runs it:

- exact, streamed: every candidate's viewshed swept and reduced against Psi (what a brute force
  without a stored table costs; the paper's setting, visibility recomputed);
- exact, from the table: the same G_k with every viewshed already in memory (0.8 GiB at 128^2);
- forward passes of a network (the paper's configuration and any other), batch 1, in float32 and
  with channels_last + bfloat16 autocast, on the CPU and on a GPU when torch sees one.
Every figure is the median of ``repeats`` runs after one warm-up.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from repro.engine import objective as cv
from repro.learned.infer import pad_to
from repro.learned.model import FCDenseNet, TiramisuConfig
from repro.placement.problem import Problem

__all__ = ["median_time", "exact_gain_times", "forward_times"]


def median_time(fn, repeats: int = 5, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeats`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def exact_gain_times(heights, k: int = 3, n_sensors: int = 10, repeats: int = 3, seed: int = 0) -> dict:
    """Seconds for one full G_k (every street candidate) after ``n_sensors`` random street sensors:
    streamed (viewsheds swept) and from the table; and the table's build time."""
    h = np.asarray(heights, dtype=np.float64)
    pr = Problem.build(h, k, table=True)
    rng = np.random.default_rng(seed)
    st = pr.state()
    for i in rng.choice(len(pr.candidates), min(n_sensors, len(pr.candidates)), replace=False):
        st.add(int(i))
    idx = np.arange(len(pr.candidates))
    table_s = median_time(lambda: cv.gains_from_table(pr.table, st.psi, pr.top), repeats)
    streamed_s = median_time(lambda: cv.gains_streamed(pr.heights, pr.candidates, st.psi, pr.top, idx=idx), repeats)
    return {"candidates": int(len(pr.candidates)), "exact_streamed_s": streamed_s, "exact_table_s": table_s,
            "table_build_s": float(pr.timings["viewsheds_s"])}


@torch.no_grad()
def forward_times(config: TiramisuConfig, size: int = 128, device: str = "cpu", repeats: int = 5,
                  batch: int = 1, layouts=("fp32", "cl+bf16")) -> dict:
    """Seconds per sample of a forward pass (eval mode) on a ``size``^2 map (padded to a multiple of
    64 as in use), per layout: 'fp32', 'cl' (channels_last) and 'cl+bf16' (channels_last and
    bfloat16 autocast); keys ``fp32_s``, ``cl_s``, ``cl_bf16_s``."""
    dev = torch.device(device)
    torch.manual_seed(0)
    model = FCDenseNet(config).to(dev).eval()
    side = pad_to((size, size), 2 ** len(config.down_blocks))[0]
    x = torch.rand(batch, config.in_channels, side, side, device=dev)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    out = {}
    if set(layouts) - {"fp32", "cl", "cl+bf16"}:
        raise ValueError(f"unknown layouts {sorted(set(layouts) - {'fp32', 'cl', 'cl+bf16'})}")
    # fp32 first: converting to channels_last changes the model in place
    for layout in [v for v in ("fp32", "cl", "cl+bf16") if v in layouts]:
        m, xx = model, x
        if layout != "fp32":
            m = model.to(memory_format=torch.channels_last)
            xx = x.contiguous(memory_format=torch.channels_last)

        def run(m=m, xx=xx, bf16=layout == "cl+bf16"):
            if bf16:
                with torch.autocast(device_type=dev.type, dtype=torch.bfloat16):
                    m(xx)
            else:
                m(xx)
            sync()

        out[layout.replace("+", "_") + "_s"] = median_time(run, repeats) / batch
    return out
