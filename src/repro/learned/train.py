"""Training the FC-DenseNet on a gain dataset (loading and running a trained network is
:mod:`repro.learned.infer`, re-exported here).

Targets are normalized in two steps. With ``norm="sample"`` (the default) each sample's four
channels are first divided by one number, the RMS of its G_3 over its candidate cells: gains
shrink by orders of magnitude as coverage grows, and without this the late iterations (most of
the samples) weigh nothing in the loss; one factor for all channels changes no ranking and no
recombination of the V_i, which is all that greedy uses. Then each channel is divided by its RMS
over the masked cells of the training split. ``norm="global"`` skips the first step, so that
predictions are volumes. The loss is the mean squared error over the candidate cells only; the
optimizer is Adam. Inputs are the height map and Psi_1..3 (datasets are built with the domain top 1, the paper's;
:meth:`Surrogate.predict` divides a map's values by its ``top`` to match), padded to a multiple
of 64 with 1 (walls of full height, which hide nothing inside the map and are never candidates). Every epoch ends with a checkpoint (model, optimizer, history, the torch
random state), written atomically; a run that finds a checkpoint with the same setup resumes
after its epoch and gives the same bits as an uninterrupted run (CPU). The shuffling of epoch e
takes seed (seed, e).

Repeatability: on the CPU the trained weights depend on the number of torch threads (a
convolution's reductions are split by thread), so training sets it explicitly: ``torch_threads``,
else the environment variable ``REPRO_TORCH_THREADS`` (the workflow's rules set it from the
profile, whatever ``-j`` gives the rule), else torch's default. The thread count is part of the
setup (a checkpoint made with another count is not resumed as if it were the same run), and the
model file records what else the bits depend on (``environment``: torch version, CPU capability,
device). Timings (seconds per epoch) are not part of the history: they go to ``timings.json``
beside the model, so that the model, its checkpoint and ``history.json`` are the same bytes on
every rerun.

Early stopping (``patience``, the workflow's ``surrogate_full`` target): ``epochs`` is then the
most epochs; after each one the held-out hit rate (``val_argmax_in_set_G``, :data:`MONITOR`) is
compared with the best so far (:func:`early_stop`: a strictly higher rate is an improvement, NaN
none); the checkpoint keeps the best epoch's weights beside the last one's, training stops after
``patience`` epochs without improvement, and ``model.pt`` holds the best epoch's weights with the
whole history and ``early_stopping`` (its record: best epoch, epochs run, why it stopped). A resumed
run finds the stop already reached and writes the model without training.

Validation metrics, per epoch, on the validation maps: the loss; per channel the relative RMSE
(RMSE / RMS of the target); and the greedy-relevant ones: how often the network's argmax over the
candidates lies in the true (1 - eps) choice set of G_3, and the ratio G_3(argmax) / max G_3
(the fraction of the best exact gain the network's pick gets), both for the G channel and for
the V channels recombined with the label weights.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from repro.base.errors import ReproError
from repro.base.files import atomic_path, save_json
from repro.placement.problem import choice_threshold
from repro.learned.data import LABEL_WEIGHTS, MemmapCache, SampleRef, load_manifest, sample_refs
from repro.learned.infer import (TORCH_THREADS_ENV, Surrogate, net_forward, pad_input, read_timings, environment, load_model, pad_to,
                                   pick_device, set_torch_threads)
from repro.learned.model import FCDenseNet, TiramisuConfig, n_parameters

__all__ = ["TORCH_THREADS_ENV", "set_torch_threads", "environment", "pad_to", "GainSamples", "sample_scale", "choice_metrics", "target_scales", "masked_mse", "train", "evaluate", "load_model", "Surrogate",
           "pick_device", "MONITOR", "Stopping", "early_stop"]

#: The validation metric early stopping follows: the held-out hit rate (the network's argmax inside
#: the true (1 - val_eps) choice set of G_3).
MONITOR = "val_argmax_in_set_G"


class GainSamples:
    """Samples of a dataset split as padded float32 arrays, read from memory-mapped chunks."""

    def __init__(self, refs: list[SampleRef], levels: int):
        if not refs:
            raise ReproError("the dataset split has no samples")
        self.refs = refs
        self.levels = levels
        self._arr = MemmapCache()
        first = self._arr(refs[0].x)
        self.shape = tuple(first.shape[-2:])
        self.padded = pad_to(self.shape, levels)

    def __len__(self) -> int:
        return len(self.refs)

    def get(self, idx) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Samples ``idx``: x (B, 4, H, W), y (B, 4, H, W), mask (B, H, W) float32, padded."""
        xs, ys, ms = [], [], []
        for i in idx:
            r = self.refs[int(i)]
            xs.append(pad_input(np.asarray(self._arr(r.x)[r.row], dtype=np.float32), self.padded, 1.0))
            ys.append(pad_input(np.asarray(self._arr(r.y)[r.row], dtype=np.float32), self.padded, 0.0))
            ms.append(pad_input(np.asarray(self._arr(r.mask)[r.row], dtype=np.float32), self.padded, 0.0))
        return np.stack(xs), np.stack(ys), np.stack(ms)


NORMS = ("sample", "global")


def sample_scale(y, m):
    """Per-sample factor of ``norm="sample"``: the RMS of G_3 (channel 0) over the masked cells, 1
    where that is 0. y (B, C, H, W), m (B, H, W), numpy or torch; returns shape (B, 1, 1, 1)."""
    if isinstance(y, torch.Tensor):
        ms = (y[:, 0] ** 2 * m).sum(dim=(1, 2)) / m.sum(dim=(1, 2)).clamp_min(1.0)
        r = ms.sqrt()
        return torch.where(r > 0, r, torch.ones_like(r))[:, None, None, None]
    ms = (y[:, 0].astype(np.float64) ** 2 * m).sum(axis=(1, 2)) / np.maximum(m.sum(axis=(1, 2)), 1.0)
    r = np.sqrt(ms)
    return np.where(r > 0, r, 1.0)[:, None, None, None]


def target_scales(samples: GainSamples, max_samples: int = 512, norm: str = "sample") -> np.ndarray:
    """Per-channel RMS of the targets over masked cells (evenly spaced samples; after the per-sample
    factor when ``norm="sample"``); float64 (C,)."""
    idx = np.unique(np.linspace(0, len(samples) - 1, min(len(samples), max_samples)).round().astype(int))
    sq, cnt = None, 0.0
    for i0 in range(0, len(idx), 32):
        _, y, m = samples.get(idx[i0:i0 + 32])
        y = y.astype(np.float64)
        if norm == "sample":
            y = y / sample_scale(y, m)
        s = (y ** 2 * m[:, None]).sum(axis=(0, 2, 3))
        sq = s if sq is None else sq + s
        cnt += float(m.sum())
    scales = np.sqrt(sq / max(cnt, 1.0))
    return np.where(scales > 0, scales, 1.0)


def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the cells where ``mask`` is 1, all channels. pred/target (B, C, H, W)."""
    m = mask[:, None]
    return ((pred - target) ** 2 * m).sum() / (m.sum() * pred.shape[1]).clamp_min(1.0)


class Stopping(NamedTuple):
    """:func:`early_stop`'s answer: ``stop`` (no improvement for ``patience`` epochs), ``best``
    (0-based index of the best epoch so far), ``since`` (epochs after it)."""
    stop: bool
    best: int
    since: int


def early_stop(scores, patience: int) -> Stopping:
    """Early stopping on a history of held-out hit rates ``scores`` (one per epoch, in order; NaN
    where no validation sample could be scored). The best epoch is the first one with the highest
    rate (a later epoch must be strictly higher to replace it; NaN never improves, and with no rate
    at all the first epoch is the best); ``stop`` when ``patience`` (>= 1) epochs have followed the
    best one. A pure function: the same history gives the same answer, however often it is asked
    (a resumed run asks it of the checkpoint's history)."""
    if int(patience) != patience or patience < 1:
        raise ReproError(f"patience must be a whole number >= 1, got {patience!r}")
    vals = [float(v) for v in scores]
    if not vals:
        raise ReproError("early stopping needs the rate of at least one epoch")
    best, top = 0, -np.inf
    for i, v in enumerate(vals):
        if np.isfinite(v) and v > top:
            best, top = i, v
    since = len(vals) - 1 - best
    return Stopping(since >= patience, best, since)


def _setup_key(setup: dict) -> str:
    return json.dumps(setup, sort_keys=True)


def _canonical(obj):
    """``obj`` rebuilt so that its pickle depends on its content only: pickle writes a string or a
    tuple once and refers back to it when the *same object* recurs, so a history loaded from a
    checkpoint (fresh objects) and one built in memory (shared key strings) would give different
    bytes for equal content. Strings are interned, containers rebuilt; tensors are left as they are."""
    if isinstance(obj, torch.Tensor):
        return obj
    if type(obj) is str:
        return sys.intern(obj)
    if isinstance(obj, dict):
        return {_canonical(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_canonical(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_canonical(v) for v in obj)
    return obj


def _save_atomic(obj, path: Path) -> None:
    """``torch.save`` to a temporary name, then rename: the same content gives the same bytes
    (:func:`_canonical`), whether the run was interrupted and resumed or not."""
    with atomic_path(path) as tmp:
        torch.save(_canonical(obj), tmp)


def choice_metrics(g_hat: np.ndarray, g_true: np.ndarray, mask: np.ndarray, eps: float):
    """For one sample: (is the predicted argmax over the masked cells in the true (1 - eps) choice
    set, G_true(argmax) / max G_true); None when no masked cell has a positive true gain."""
    on = mask > 0
    t = g_true[on]
    if t.size == 0 or t.max() <= 0:
        return None
    a = int(np.argmax(g_hat[on]))
    best = float(t.max())
    return bool(t[a] >= choice_threshold(best, eps)), float(t[a]) / best


@torch.no_grad()
def evaluate(model, samples: GainSamples, scales, device, eps: float = 0.01, batch_size: int = 8,
             channels_last: bool = False, bf16: bool = False, weights=LABEL_WEIGHTS, norm: str = "sample") -> dict:
    """Validation metrics (see the module docstring) of ``model`` on ``samples``."""
    model.eval()
    sc = torch.as_tensor(np.asarray(scales), dtype=torch.float32)
    C = len(sc)
    loss_sum, n_cells = 0.0, 0.0
    se = np.zeros(C)
    ss = np.zeros(C)
    hits = {"G": [], "V": []}
    ratio = {"G": [], "V": []}
    w = torch.as_tensor(np.asarray(weights, dtype=np.float32))
    for i0 in range(0, len(samples), batch_size):
        x, y, m = (torch.from_numpy(a) for a in samples.get(range(i0, min(i0 + batch_size, len(samples)))))
        yn = y / sc[None, :, None, None] / (sample_scale(y, m) if norm == "sample" else 1.0)
        pred = net_forward(model, x, device, channels_last, bf16).float().cpu()
        mm = m[:, None]
        err = (((pred - yn) ** 2) * mm).sum(dim=(0, 2, 3)).double().numpy()
        loss_sum += float(err.sum())
        n_cells += float(m.sum()) * C
        se += err
        ss += ((yn ** 2) * mm).sum(dim=(0, 2, 3)).double().numpy()
        p = pred * sc[None, :, None, None]
        pg = {"G": p[:, 0], "V": (p[:, 1:] * w[None, :, None, None]).sum(1)}
        for b in range(len(x)):
            for key, g_hat in pg.items():
                r = choice_metrics(g_hat[b].numpy(), y[b, 0].numpy(), m[b].numpy(), eps)
                if r is not None:
                    hits[key].append(r[0])
                    ratio[key].append(r[1])
    rel = np.sqrt(se / np.where(ss > 0, ss, 1.0))
    out = {"loss": loss_sum / max(n_cells, 1.0)}
    for c, name in enumerate(["G3"] + [f"V{i + 1}" for i in range(C - 1)]):
        out[f"rel_rmse_{name}"] = float(rel[c])
    for key in ("G", "V"):
        out[f"argmax_in_set_{key}"] = float(np.mean(hits[key])) if hits[key] else float("nan")
        out[f"gain_ratio_{key}"] = float(np.mean(ratio[key])) if ratio[key] else float("nan")
    out["n_scored"] = len(hits["G"])
    return out


def train(dataset, out_dir, *, config: TiramisuConfig, epochs: int, batch_size: int = 8, lr: float = 1e-3,
          seed: int = 0, val_eps: float = 0.01, device: str | None = None, channels_last: bool = False,
          bf16: bool = False, max_train: int | None = None, norm: str = "sample", restart_if_changed: bool = False,
          torch_threads: int | None = None, patience: int | None = None, progress: bool = True, log=print) -> dict:
    """Train a network on ``dataset`` (a dataset folder or manifest); write ``out_dir/model.pt``.

    ``max_train``: use at most this many training samples (evenly spaced over the split).
    ``patience``: early stopping on the held-out hit rate (:func:`early_stop`; ``epochs`` is then the
    most): the model keeps the best epoch's weights; None trains ``epochs`` epochs and keeps the last.
    Resumes from ``out_dir/checkpoint.pt`` when its setup matches (the number of epochs and the
    patience may grow); a checkpoint of another setup is an error, or with ``restart_if_changed`` is
    discarded. Returns the model file's dict.
    """
    from tqdm import tqdm

    if int(epochs) != epochs or epochs < 1:
        raise ReproError(f"epochs must be a whole number >= 1, got {epochs!r}")
    if int(batch_size) != batch_size or batch_size < 1:
        raise ReproError(f"batch size must be a whole number >= 1, got {batch_size!r}")
    if not lr > 0:
        raise ReproError(f"learning rate must be > 0, got {lr!r}")
    if norm not in NORMS:
        raise ReproError(f"norm must be one of {NORMS}, got {norm!r}")
    if patience is not None and (int(patience) != patience or patience < 1):
        raise ReproError(f"patience must be a whole number >= 1, got {patience!r}")
    man = load_manifest(dataset)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    levels = 2 ** len(config.down_blocks)
    train_refs = sample_refs(man, "train")
    if max_train is not None and len(train_refs) > max_train:
        keep = np.unique(np.linspace(0, len(train_refs) - 1, int(max_train)).round().astype(int))
        train_refs = [train_refs[i] for i in keep]
    tr = GainSamples(train_refs, levels)
    if len(tr) < 2:
        raise ReproError(f"dataset {man.name} has {len(tr)} training sample; training needs at least 2")
    va = GainSamples(sample_refs(man, "val"), levels)
    train_maps = {r.map_key for r in tr.refs}
    if train_maps & {r.map_key for r in va.refs}:
        raise ReproError(f"dataset {man.name}: a map is in both splits; rebuild it")
    dev = pick_device(device)
    n_threads = set_torch_threads(torch_threads)
    setup = {"dataset": man.name, "dataset_digest": man.digest(), "n_train": len(tr), "n_val": len(va),
             "config": config.to_dict(),
             "epochs": int(epochs), "batch_size": int(batch_size), "lr": float(lr), "seed": int(seed),
             "val_eps": float(val_eps), "channels_last": bool(channels_last), "bf16": bool(bf16), "norm": norm,
             "torch_threads": int(n_threads) if dev.type == "cpu" else None}
    if patience is not None:  # only then: a run without early stopping keeps its setup, and its bits
        setup["early_stopping"] = MONITOR
    key = _setup_key({k: v for k, v in setup.items() if k != "epochs"})
    env = environment(dev)
    timings_path = out / "timings.json"
    torch.manual_seed(seed)
    model = FCDenseNet(config).to(dev)
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    ck_path = out / "checkpoint.pt"
    history, start = [], 0
    best_state = None  # with patience: the best epoch's weights (CPU)
    times = []
    scales = None
    ck = torch.load(ck_path, map_location=dev, weights_only=True) if ck_path.exists() else None
    if ck is not None and ck["setup_key"] != key:
        if not restart_if_changed:
            raise ReproError(f"the checkpoint in {str(out)!r} was made with another setup; remove it, use "
                             "another output folder, or pass --restart-if-changed")
        log(f"the checkpoint in {out} was made with another setup: starting afresh")
        ck = None
    if ck is not None:
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        history, start, scales = ck["history"], ck["epoch"] + 1, np.asarray(ck["scales"])
        if ck.get("best_state") is not None:  # on the CPU, as it was saved, whatever device resumes
            best_state = {k: v.cpu() for k, v in ck["best_state"].items()}
        times = read_timings(timings_path)[:start]
        if start > epochs:
            raise ReproError(f"the checkpoint in {str(out)!r} is at epoch {start}, past the {epochs} asked for; ask "
                             f"for at least {start} epochs or use another output folder")
        torch.set_rng_state(ck["torch_rng"].cpu())
        if ck.get("cuda_rng") is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all([t.cpu() for t in ck["cuda_rng"]])
        log(f"resuming {man.name} after epoch {start} of {epochs}")
    if scales is None:
        scales = target_scales(tr, norm=norm)
    sc = torch.as_tensor(scales, dtype=torch.float32, device=dev)[None, :, None, None]
    log(f"{man.name}: {len(tr)} training samples ({len(train_maps)} maps), {len(va)} validation "
        f"({len({r.map_key for r in va.refs})} maps), {n_parameters(model):,} parameters, device {dev}")
    stopping = early_stop([r[MONITOR] for r in history], patience) if patience is not None and history else None
    if stopping is not None and stopping.stop:
        log(f"{man.name}: stopped early already (best epoch {stopping.best + 1} of {len(history)})")
    for epoch in range(start, int(epochs)):
        if stopping is not None and stopping.stop:
            break
        model.train()
        order = np.random.default_rng([seed, epoch]).permutation(len(tr))
        t0 = time.perf_counter()
        total, nb = 0.0, 0
        # near-equal batches (never one of a single sample: batch norm needs two)
        parts = np.array_split(order, -(-len(order) // batch_size))
        if len(parts) > 1 and len(parts[-1]) == 1:
            parts = parts[:-2] + [np.concatenate(parts[-2:])]
        bar = tqdm(parts, desc=f"{man.name} epoch {epoch + 1}/{epochs}", unit="batch", disable=not progress,
                   leave=False, mininterval=0.5 if sys.stderr.isatty() else 30)
        for part in bar:
            x, y, m = (torch.from_numpy(a) for a in tr.get(part))
            y, m = y.to(dev), m.to(dev)
            pred = net_forward(model, x, dev, channels_last, bf16).float()
            loss = masked_mse(pred, y / sc / (sample_scale(y, m) if norm == "sample" else 1.0), m)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach())
            nb += 1
            bar.set_postfix_str(f"loss {total / nb:.4f}")
        train_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        val = evaluate(model, va, scales, dev, val_eps, batch_size, channels_last, bf16, norm=norm)
        row = {"epoch": epoch + 1, "train_loss": total / max(nb, 1), **{f"val_{k}": v for k, v in val.items()}}
        history.append(row)
        times.append({"epoch": epoch + 1, "train_s": train_s, "val_s": time.perf_counter() - t1})
        log(f"{man.name} epoch {epoch + 1}: train loss {row['train_loss']:.4f}, val loss {val['loss']:.4f}, "
            f"argmax in choice set {val['argmax_in_set_G']:.2f}, gain ratio {val['gain_ratio_G']:.3f} "
            f"({train_s:.0f} s)")
        ck_data = {"setup_key": key, "model": model.state_dict(), "optimizer": opt.state_dict(), "history": history,
                   "epoch": epoch, "scales": list(map(float, scales)), "torch_rng": torch.get_rng_state(),
                   "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None}
        if patience is not None:
            stopping = early_stop([r[MONITOR] for r in history], patience)
            if stopping.best == epoch:
                best_state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
            ck_data["best_state"] = best_state
            log(f"{man.name} epoch {epoch + 1}: best epoch {stopping.best + 1} (hit rate "
                f"{history[stopping.best][MONITOR]:.3f}), {stopping.since} of {patience} without improvement")
        _save_atomic(ck_data, ck_path)
        save_json(timings_path, {"epochs": times, "environment": env})
    state = {k: v.cpu() for k, v in model.state_dict().items()}
    record = None
    if patience is not None:
        if not history:
            raise ReproError(f"{man.name}: early stopping trained no epoch")
        stopping = early_stop([r[MONITOR] for r in history], patience)
        if best_state is None:
            raise ReproError(f"the checkpoint in {str(out)!r} has no best epoch's weights; remove it")
        state = best_state
        record = {"monitor": MONITOR, "patience": int(patience), "max_epochs": int(epochs),
                  "best_epoch": stopping.best + 1, "best": float(history[stopping.best][MONITOR]),
                  "epochs_run": len(history), "stopped": "patience" if stopping.stop else "max_epochs"}
        log(f"{man.name}: best epoch {record['best_epoch']} of {record['epochs_run']} (hit rate {record['best']:.3f}), "
            f"stopped by {record['stopped']}")
    result = {"config": config.to_dict(), "state": state,
              "scales": list(map(float, scales)), "k": config.n_classes - 1, "label_weights": list(LABEL_WEIGHTS),
              "levels": levels, "history": history, "setup": setup, "map_shape": list(tr.shape), "norm": norm,
              "n_parameters": n_parameters(model), "environment": env}
    extra = {} if record is None else {"early_stopping": record}
    result.update(extra)
    _save_atomic(result, out / "model.pt")
    save_json(out / "history.json", {"setup": setup, "environment": env, "history": history, **extra})
    return result
