"""A trained network as a gain function: loading ``model.pt`` and the forward pass.

Apart from training (:mod:`repro.learned.train`) so that the network greedy, the study and the
CLI run a network without importing the training code, its datasets or the study. Inputs are the
height map and Psi_1..k, padded to a multiple of 2^levels with 1 (walls of full height, which hide
nothing inside the map and are never candidates). On the CPU a network's outputs depend on torch's
thread count: :func:`set_torch_threads` sets it from ``$REPRO_TORCH_THREADS`` when the workflow
gives one.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch

from repro.base.errors import ReproError
from repro.base.isa import pinned_env
from repro.learned.model import FCDenseNet, TiramisuConfig

__all__ = ["TORCH_THREADS_ENV", "set_torch_threads", "environment", "pick_device", "pad_to", "Surrogate", "load_model"]


TORCH_THREADS_ENV = "REPRO_TORCH_THREADS"


def set_torch_threads(threads: int | None = None) -> int:
    """Set torch's intra-op threads: ``threads``, else ``$REPRO_TORCH_THREADS``, else leave torch's
    default. Returns the count in force. Results on the CPU depend on it (see the module docstring)."""
    if threads is None:
        env = os.environ.get(TORCH_THREADS_ENV, "").strip()
        if env:
            try:
                threads = int(env)
            except ValueError:
                raise ReproError(f"{TORCH_THREADS_ENV} must be a whole number >= 1, got {env!r}") from None
    if threads is not None:
        if int(threads) != threads or threads < 1:
            raise ReproError(f"torch threads must be a whole number >= 1, got {threads!r}")
        if torch.get_num_threads() != int(threads):
            torch.set_num_threads(int(threads))
    return torch.get_num_threads()


def environment(device) -> dict:
    """What a network's bits depend on besides its setup: torch, the CPU's vector capability, the
    device, the thread count and the instruction-set pin (:func:`repro.base.isa.pinned_env`)."""
    return {"torch": str(torch.__version__), "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "device": str(device), "torch_threads": torch.get_num_threads(), "cpu_isa": pinned_env()}


def pick_device(device: str | None = None) -> torch.device:
    """``None``/'auto': the GPU when there is one, else the CPU."""
    if device in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise ReproError(f"unknown torch device {device!r}; use auto, cpu, cuda or cuda:N") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ReproError(f"device {device!r} asked for but torch sees no GPU; use --device cpu or auto")
    return dev


def check_device(device: str) -> torch.device:
    """The torch device for ``device`` (``auto``, ``cpu``, ``cuda`` or ``cuda:N``): a GPU asked for
    must exist."""
    dev = pick_device(device)
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ReproError(f"device {device!r}: torch sees {torch.cuda.device_count()} GPU(s), numbered from 0")
    return dev


def pad_to(shape: tuple[int, int], levels: int) -> tuple[int, int]:
    """The padded (rows, cols): each side rounded up to a multiple of ``levels``."""
    return tuple(-(-int(s) // levels) * levels for s in shape)


def pad_input(a: np.ndarray, shape, value) -> np.ndarray:
    M, N = a.shape[-2:]
    if (M, N) == tuple(shape):
        return a
    pad = [(0, 0)] * (a.ndim - 2) + [(0, shape[0] - M), (0, shape[1] - N)]
    return np.pad(a, pad, constant_values=value)


def net_forward(model, x, device, channels_last, bf16):
    x = x.to(device)
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last)
    if bf16:
        with torch.autocast(device_type=device.type, dtype=torch.bfloat16):
            return model(x).float()
    return model(x)


def read_timings(path: Path) -> list:
    """The per-epoch timings of an earlier (interrupted) run, [] when absent or unreadable."""
    try:
        return list(json.loads(Path(path).read_text())["epochs"])
    except (OSError, ValueError, KeyError, TypeError):
        return []


class Surrogate:
    """A trained network as a gain function: :meth:`predict` gives G_k and V_1..V_k on a map."""

    def __init__(self, model: FCDenseNet, scales, k: int, label_weights, meta: dict, device: torch.device,
                 channels_last: bool = False, bf16: bool = False):
        self.model = model.eval()
        self.scales = np.asarray(scales, dtype=np.float64)
        self.k = int(k)
        self.label_weights = np.asarray(label_weights, dtype=np.float64)
        self.meta = meta
        self.device = device
        self.levels = 2 ** len(model.config.down_blocks)
        self.channels_last = channels_last
        self.bf16 = bf16

    @classmethod
    def load(cls, path, device: str | None = None, channels_last: bool | None = None, bf16: bool = False) -> "Surrogate":
        return load_model(path, device, channels_last, bf16)

    @torch.no_grad()
    def predict(self, heights: np.ndarray, psi: np.ndarray, top: float = 1.0) -> np.ndarray:
        """Predicted [G_k, V_1..V_k] on every cell: (1 + k, M, N) float64.

        Domain volume units for a network trained with ``norm="global"``; with ``norm="sample"``
        relative units (the volumes over one unknown factor per call, common to all channels,
        which is all a ranking needs). heights (M, N); psi (k, M, N) float32 (the current
        Psi_1..k); ``top`` scales the inputs to the training maps' [0, 1] and the outputs back."""
        M, N = heights.shape
        if psi.shape != (self.k, M, N):
            raise ReproError(f"the network predicts order {self.k}; Psi must be ({self.k}, {M}, {N}), got {psi.shape}")
        x = np.empty((1, 1 + self.k, M, N), dtype=np.float32)
        x[0, 0] = heights / top
        x[0, 1:] = psi / top
        shape = pad_to((M, N), self.levels)
        xt = torch.from_numpy(pad_input(x, shape, 1.0))
        pred = net_forward(self.model, xt, self.device, self.channels_last, self.bf16).float().cpu().numpy()[0]
        return pred[:, :M, :N].astype(np.float64) * self.scales[:, None, None] * top


def load_model(path, device: str | None = None, channels_last: bool | None = None, bf16: bool = False) -> Surrogate:
    """Load ``model.pt`` written by :func:`train` as a :class:`Surrogate` (``channels_last``: by
    default the layout it was trained in)."""
    p = Path(path)
    if not p.is_file():
        raise ReproError(f"no model file at {str(p)!r}; train one first (repro surrogate train)")
    dev = pick_device(device)
    set_torch_threads()  # $REPRO_TORCH_THREADS, when set: predictions depend on the thread count too
    try:
        d = torch.load(p, map_location=dev, weights_only=True)  # tensors and plain data only: a file cannot run code
        config = TiramisuConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in d["config"].items()})
        model = FCDenseNet(config)
        model.load_state_dict(d["state"])
    except Exception as err:  # noqa: BLE001 - a wrong or damaged file, whatever torch raises
        raise ReproError(f"{str(p)!r} is not a model written by repro's training ({type(err).__name__}: {err})"[:300]) from None
    model = model.to(dev)
    if channels_last is None:
        channels_last = bool(d.get("setup", {}).get("channels_last", False))
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
    meta = {k: v for k, v in d.items() if k != "state"}
    meta["timings"] = read_timings(p.with_name("timings.json"))
    return Surrogate(model, d["scales"], d["k"], d["label_weights"], meta, dev, channels_last, bf16)
