"""The instruction set torch's kernels dispatch to (repro.base.isa): pinned, a network trained on
a machine that offers more (AVX-512) or less (no vector extensions) than the pin comes out the
same bytes; without the pin, it does not."""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from repro.base.errors import ReproError
from repro.base.isa import CPU_ISA_ENV, ISA_LEVELS, PINNED_VARS, isa_env, pin_cpu_isa, pinned_env


def offered() -> list[str]:
    """The levels this machine offers, lowest first (Linux /proc/cpuinfo flags)."""
    try:
        flags = next(line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags")).split()
    except (OSError, StopIteration):
        return ["default"]
    out = ["default"]
    if "avx2" in flags:
        out.append("avx2")
        if {"avx512f", "avx512bw", "avx512vl", "avx512dq"} <= set(flags):
            out.append("avx512")
    return out


def test_isa_env_names_each_library_and_refuses_unknown_levels(monkeypatch):
    assert isa_env("avx2") == {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_CBWR": "AVX2"}
    assert isa_env("native") == {} and set(isa_env("AVX512")) == set(PINNED_VARS)
    with pytest.raises(ReproError, match="cpu_isa must be one of"):
        isa_env("sse9")
    for var in (CPU_ISA_ENV,) + PINNED_VARS:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("MKL_CBWR", "COMPATIBLE")  # the default fills only what is not set ...
    assert pin_cpu_isa() == "avx2" and os.environ["MKL_CBWR"] == "COMPATIBLE"
    assert os.environ["ATEN_CPU_CAPABILITY"] == "avx2"
    monkeypatch.setenv(CPU_ISA_ENV, "avx2")  # ... a level named overrides
    pin_cpu_isa()
    assert os.environ["MKL_CBWR"] == "AVX2" and pinned_env()["MKL_CBWR"] == "AVX2"


_TRAIN = r"""
import hashlib, json, sys
import repro.learned  # pins (repro.base.isa) before torch is imported
import torch
from repro.learned.model import TiramisuConfig
from repro.learned.train import train
cfg = TiramisuConfig(down_blocks=(1,) * 6, up_blocks=(1,) * 6, bottleneck_layers=1, growth_rate=4, out_chans_first_conv=8)
train(sys.argv[1], sys.argv[2], config=cfg, epochs=2, seed=0, torch_threads=1, progress=False, log=lambda s: None)
sd = torch.load(sys.argv[2] + "/model.pt", map_location="cpu", weights_only=False)["state"]
h = hashlib.sha256(b"".join(v.numpy().tobytes() for v in sd.values())).hexdigest()
print(json.dumps({"hash": h, "capability": torch.backends.cpu.get_cpu_capability()}))
"""


def _train(data, out, env):
    full = {k: v for k, v in os.environ.items() if k not in (CPU_ISA_ENV,) + PINNED_VARS}
    r = subprocess.run([sys.executable, "-c", _TRAIN, str(data), str(out)], env=full | env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def ci_data(tmp_path_factory):
    from repro.learned.data import build_dataset

    root = tmp_path_factory.mktemp("isa_data")
    build_dataset(root / "d0", name="d0", eps=0.0, n_maps=3, map_seed=5000, size=32, crop_px=64, val_fraction=0.34)
    return root / "d0"


def test_the_ci_network_is_the_same_bytes_under_every_capability_the_machine_offers(ci_data, tmp_path):
    levels = offered()
    if "avx2" not in levels:
        pytest.skip("this machine has no AVX2: the pin (avx2) cannot be met here")
    # a machine that offers at most level L, emulated by capping each library at L (no pin) ...
    native = {lv: _train(ci_data, tmp_path / f"native-{lv}", {CPU_ISA_ENV: "native", **isa_env(lv)}) for lv in levels}
    # ... and the same machines with the profile's pin, which overrides the caps
    pinned = {lv: _train(ci_data, tmp_path / f"pinned-{lv}", {**isa_env(lv), CPU_ISA_ENV: "avx2"}) for lv in levels}
    assert {p["capability"] for p in pinned.values()} == {"AVX2"}
    assert len({p["hash"] for p in pinned.values()}) == 1, pinned
    # pinned, every machine trains what an AVX2 machine trains natively
    assert pinned["avx2"]["hash"] == native["avx2"]["hash"]
    # and the pin is needed: without it the vector-free kernels give other weights
    assert native["default"]["hash"] != native["avx2"]["hash"], native
