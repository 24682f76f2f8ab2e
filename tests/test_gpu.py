"""GPU where torch sees one: training, and Algorithm 1 choosing by the network, pick CUDA by
themselves ('auto', the default of the CLI, the workflow and the library); on a machine without a
GPU (CI) everything runs on the CPU and the GPU checks are skipped."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from repro.base.errors import ReproError
from repro.learned.infer import pick_device

GPU = torch.cuda.is_available()


def test_auto_picks_cuda_exactly_when_torch_sees_a_gpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert pick_device("auto").type == "cuda" and pick_device(None).type == "cuda"
    assert pick_device("cuda:1") == torch.device("cuda:1")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert pick_device("auto").type == "cpu" and pick_device(None).type == "cpu"
    with pytest.raises(ReproError, match="sees no GPU"):
        pick_device("cuda")


def test_the_workflow_and_the_cli_leave_the_device_to_auto():
    """No rule pins a device: training and the network study take the GPU of the node they land on."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    rules = "".join(p.read_text() for p in (root / "rules").glob("*.smk"))
    assert "--device" not in rules
    from repro.interfaces.cli import build_parser

    a = build_parser().parse_args(["place", "--heights", "x.npy", "--out", "r.json"])
    assert a.device == "auto"


@pytest.mark.skipif(not GPU, reason="no GPU: torch.cuda.is_available() is False")
def test_training_and_the_network_greedy_run_on_the_gpu(tmp_path):
    from repro.maps.environments import sample_environment
    from repro.placement.problem import Problem, place
    from repro.learned.data import build_dataset
    from repro.learned.net_greedy import surrogate_greedy
    from repro.learned.infer import load_model
    from repro.learned.model import TiramisuConfig
    from repro.learned.train import train

    tiny = TiramisuConfig(down_blocks=(1,) * 6, up_blocks=(1,) * 6, bottleneck_layers=1, growth_rate=4,
                          out_chans_first_conv=8)
    build_dataset(tmp_path / "d0", name="d0", eps=0.0, n_maps=3, map_seed=5000, size=24, crop_px=48, val_fraction=0.34)
    r = train(tmp_path / "d0", tmp_path / "net", config=tiny, epochs=1, seed=0, device="auto", progress=False, log=str)
    assert "cuda" in r["environment"]["device"]
    net = load_model(tmp_path / "net" / "model.pt")
    assert net.device.type == "cuda"
    p = Problem.build(sample_environment(24, 3, crop_px=48).heights, 3, table=False)
    res = place(p, surrogate_greedy, model=net, target=0.9, max_sensors=20)
    assert res.n_sensors > 0 and np.all(np.diff(np.asarray(res.coverage)[:, -1]) >= -1e-12)
