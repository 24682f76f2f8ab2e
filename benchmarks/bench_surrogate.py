"""Surrogate benchmark: one exact G_3 against one forward pass; training throughput; layouts and precision.

    python benchmarks/bench_surrogate.py [--size 128] [--repeats 5] [--device auto]

On a dense synthetic map (the first from seed 0 on with >= 15% building cells, crop 2 x size):
the exact G_3 of every street candidate (10 random sensors placed), streamed (viewsheds swept, the
paper's brute force) and from the in-memory table; forward passes of the paper's FC-DenseNet
(12.7 M parameters) and of the reduced one (0.78 M), batch 1 and 8, in float32, channels_last,
and channels_last + bfloat16 autocast; a training step (forward, masked loss, backward, Adam) per
sample at batch 8, float32 and channels_last. The GPU too when torch sees one (``--device auto``).
Ratios are against the exact streamed G_3 measured in the same process. The paper: 1.44 s (C++, 24
cores) and 0.08 s (V100).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import dense_map, machine, timeit  # noqa: E402

import torch  # noqa: E402

from repro.learned.model import PAPER, REDUCED, FCDenseNet  # noqa: E402
from repro.learned.timing import exact_gain_times, forward_times  # noqa: E402
from repro.learned.train import masked_mse  # noqa: E402


def train_step(config, size, device, batch, channels_last, repeats):
    torch.manual_seed(0)
    model = FCDenseNet(config).to(device)
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    x, y = torch.rand(batch, 4, size, size, device=device), torch.rand(batch, 4, size, size, device=device)
    m = (torch.rand(batch, size, size, device=device) > 0.3).float()
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
        x = x.contiguous(memory_format=torch.channels_last)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)

    def run():
        loss = masked_mse(model(x), y, m)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sync()

    return timeit(run, repeats)[0] / batch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--device", default="auto")
    a = ap.parse_args()
    devices = [torch.device("cpu")]
    if a.device in ("auto", "cuda") and torch.cuda.is_available():
        devices.append(torch.device("cuda"))
    print(machine(), f"| torch {torch.__version__}, {torch.get_num_threads()} threads"
          + (f" | GPU {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else " | no GPU"))
    env = dense_map(a.size, seed=0, crop_px=2 * a.size)
    ex = exact_gain_times(env.heights, repeats=a.repeats)
    base = ex["exact_streamed_s"]
    print(f"{a.size}^2, {ex['candidates']} street candidates: exact G_3 streamed {base:.3f} s, from the table "
          f"{ex['exact_table_s']:.4f} s (table built in {ex['table_build_s']:.2f} s)  [paper: 1.44 s]")
    for dev in devices:
        for name, cfg in (("paper", PAPER), ("reduced", REDUCED)):
            for batch in (1, 8):
                times = forward_times(cfg, a.size, dev.type, a.repeats, batch, ("fp32", "cl", "cl+bf16"))
                for layout in ("fp32", "cl", "cl+bf16"):
                    t = times[layout.replace("+", "_") + "_s"]
                    print(f"forward {name:7s} {dev.type} batch {batch} {layout:8s}: {t:.4f} s per sample "
                          f"(exact streamed / this = {base / t:.1f}x)  [paper: 0.08 s on a V100]")
        for name, cfg in (("paper", PAPER), ("reduced", REDUCED)):
            for cl in (False, True):
                t = train_step(cfg, a.size, dev, 8, cl, max(2, a.repeats // 2))
                print(f"train step {name:7s} {dev.type} batch 8 {'channels_last' if cl else 'fp32':13s}: "
                      f"{t:.3f} s per sample")


if __name__ == "__main__":
    main()
