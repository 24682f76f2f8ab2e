"""Tables for the surrogate report: datasets, training histories, a common validation set."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pandas as pd

from repro.placement.problem import choice_threshold
from repro.learned.data import PAPER_SIZES, Manifest, sample_refs
from repro.learned.data import build_dataset, compose_plus

__all__ = ["dataset_table", "history_frame", "common_validation_refs", "tiny_pipeline", "random_pick_metrics"]


def dataset_table(manifests: dict[str, Manifest]) -> pd.DataFrame:
    """One row per dataset: eps, maps and samples per split, samples per map, stop reasons, the paper's size."""
    rows = []
    for name, man in manifests.items():
        per_map = Counter()
        stops = Counter()
        for c in man.chunks():
            per_map[(c.get("source", name), c["map_seed"])] += len(c["indices"]) if "indices" in c else c["n"]
            stops[c["stop_reason"]] += 1
        eps = man.data["params"]["eps"]
        eps = " and ".join(str(v) for v in sorted(set(eps))) if isinstance(eps, list) else str(eps)
        rows.append({"dataset": name, "eps": eps, "maps (train)": man.n_maps("train"), "maps (val)": man.n_maps("val"),
                     "samples (train)": man.n_samples("train"), "samples (val)": man.n_samples("val"),
                     "samples per map (median)": float(np.median(list(per_map.values()))) if per_map else 0.0,
                     "runs: target / saturated / max_sensors": " / ".join(str(stops.get(s, 0)) for s in
                                                                        ("target", "saturated", "max_sensors")),
                     "paper size": PAPER_SIZES.get(name, np.nan)})
    return pd.DataFrame(rows).set_index("dataset")


def history_frame(models: dict) -> pd.DataFrame:
    """Training histories of loaded models (``name -> Surrogate``) as one long table, with the
    seconds per epoch from each model's ``timings.json`` (NaN where there is none)."""
    rows = []
    for name, net in models.items():
        times = {t["epoch"]: t for t in net.meta.get("timings", [])}
        for r in net.meta["history"]:
            t = times.get(r["epoch"], {})
            rows.append({"network": name, **r, "train_s": t.get("train_s", np.nan), "val_s": t.get("val_s", np.nan)})
    return pd.DataFrame(rows)


def common_validation_refs(manifests: dict[str, Manifest], names=("d0", "deps")):
    """The validation samples of the greedy datasets together (D_+'s are a subset of them):
    every network is scored on the same maps, none of which it trained on."""
    refs = []
    for n in names:
        refs.extend(sample_refs(manifests[n], "val"))
    return refs


def tiny_pipeline(folder, size: int = 32, crop_px: int = 64, maps: tuple = (4, 3), epochs: int = 1, seed: int = 0):
    """Datasets and networks at toy scale in ``folder`` (for the notebook's in-place run): returns
    (dataset folders, model paths), keyed d0 / deps / dplus."""
    from pathlib import Path

    from repro.learned.model import TiramisuConfig
    from repro.learned.train import train

    root = Path(folder)
    tiny = TiramisuConfig(down_blocks=(1,) * 6, up_blocks=(1,) * 6, bottleneck_layers=1, growth_rate=4,
                          out_chans_first_conv=8)
    data = {}
    for (name, eps, base), n in zip((("d0", 0.0, 5000), ("deps", 0.05, 6000)), maps):
        build_dataset(root / name, name=name, eps=eps, n_maps=n, map_seed=base, size=size, crop_px=crop_px,
                      val_fraction=0.3)
        data[name] = str(root / name)
    compose_plus(root / "dplus", root / "d0", root / "deps")
    data["dplus"] = str(root / "dplus")
    models = {}
    for name in ("d0", "deps", "dplus"):
        train(data[name], root / f"net_{name}", config=tiny, epochs=epochs, seed=seed, progress=False, log=lambda s: None)
        models[name] = str(root / f"net_{name}" / "model.pt")
    return data, models


def random_pick_metrics(samples, eps: float = 0.01) -> dict:
    """The choice metrics of a uniformly random pick among the masked cells (expected values), on
    ``samples`` (a :class:`repro.learned.train.GainSamples`): the floor a network must beat."""
    hits, ratio = [], []
    for i in range(len(samples)):
        _, y, m = samples.get([i])
        t = y[0, 0][m[0] > 0].astype(np.float64)
        if t.size == 0 or t.max() <= 0:
            continue
        hits.append(float((t >= choice_threshold(t.max(), eps)).mean()))
        ratio.append(float(t.mean() / t.max()))
    return {"argmax_in_set_G": float(np.mean(hits)) if hits else float("nan"),
            "gain_ratio_G": float(np.mean(ratio)) if ratio else float("nan"), "n_scored": len(hits)}
