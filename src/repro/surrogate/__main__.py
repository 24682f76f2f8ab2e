"""``python -m repro.surrogate data | plus | train``: the workflow's steps for the learned gain.

Errors are one line on stderr with exit code 2, as in ``repro``.
"""

from __future__ import annotations

import argparse
import json
import sys

from repro.errors import ReproError


def _config(text: str):
    from repro.surrogate import model as m

    named = {"paper": m.PAPER, "reduced": m.REDUCED}
    if text in named:
        return named[text]
    try:
        d = json.loads(text)
        return m.TiramisuConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
    except (json.JSONDecodeError, TypeError) as err:
        raise ReproError(f"--config must be 'paper', 'reduced' or a JSON object of TiramisuConfig fields ({err})") from None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m repro.surrogate")
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("data", help="build (or resume) a dataset of Algorithm 1 iterations")
    d.add_argument("--out", required=True)
    d.add_argument("--name", required=True)
    d.add_argument("--eps", type=float, required=True)
    d.add_argument("--n-maps", type=int, required=True)
    d.add_argument("--map-seed", type=int, required=True)
    d.add_argument("--size", type=int, default=128)
    d.add_argument("--crop-px", type=int, default=256)
    d.add_argument("--source", default="synthetic")
    d.add_argument("--val-fraction", type=float, default=0.15)
    d.add_argument("--split-seed", type=int, default=0)
    d.add_argument("--target", type=float, default=0.99)
    d.add_argument("--max-sensors", type=int, default=200)
    p = sub.add_parser("plus", help="compose D_+ from D_eps and a fraction of D_0")
    p.add_argument("--out", required=True)
    p.add_argument("--d0", required=True)
    p.add_argument("--deps", required=True)
    p.add_argument("--fraction", type=float, default=None, help="of D_0 (default: the paper's 12,773 / 25,202)")
    p.add_argument("--seed", type=int, default=0)
    t = sub.add_parser("train", help="train the FC-DenseNet on a dataset (resumes from its checkpoint)")
    t.add_argument("--data", required=True)
    t.add_argument("--out", required=True)
    t.add_argument("--config", default="reduced", help="paper, reduced, or a JSON object of TiramisuConfig fields")
    t.add_argument("--epochs", type=int, required=True)
    t.add_argument("--batch-size", type=int, default=8)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--val-eps", type=float, default=0.01)
    t.add_argument("--max-train", type=int, default=None)
    t.add_argument("--device", default="auto")
    t.add_argument("--channels-last", action="store_true")
    t.add_argument("--bf16", action="store_true")
    t.add_argument("--restart-if-changed", action="store_true",
                   help="discard a checkpoint made with another setup instead of stopping")
    t.add_argument("--norm", choices=["sample", "global"], default="sample",
                   help="targets over each sample's RMS G_3 first (sample, default) or not (global)")
    a = ap.parse_args(argv)
    try:
        if a.cmd == "data":
            from tqdm import tqdm

            from repro.surrogate.data import build_dataset

            with tqdm(total=a.n_maps, desc=f"dataset {a.name}", unit="map",
                      mininterval=0.5 if sys.stderr.isatty() else 30) as bar:
                man = build_dataset(a.out, name=a.name, eps=a.eps, n_maps=a.n_maps, map_seed=a.map_seed, size=a.size,
                                    crop_px=a.crop_px, source=a.source, val_fraction=a.val_fraction,
                                    split_seed=a.split_seed, target=a.target, max_sensors=a.max_sensors, progress=bar)
            print(f"{a.name}: {man.n_samples('train')} training samples on {man.n_maps('train')} maps, "
                  f"{man.n_samples('val')} validation samples on {man.n_maps('val')} maps in {a.out}")
        elif a.cmd == "plus":
            from repro.surrogate.data import PLUS_FRACTION, compose_plus

            man = compose_plus(a.out, a.d0, a.deps, PLUS_FRACTION if a.fraction is None else a.fraction, a.seed)
            print(f"{man.name}: {man.n_samples('train')} training and {man.n_samples('val')} validation samples")
        else:
            from repro.surrogate.train import train

            train(a.data, a.out, config=_config(a.config), epochs=a.epochs, batch_size=a.batch_size, lr=a.lr,
                  seed=a.seed, val_eps=a.val_eps, device=a.device, channels_last=a.channels_last, bf16=a.bf16,
                  max_train=a.max_train, norm=a.norm, restart_if_changed=a.restart_if_changed)
    except ReproError as err:
        print(f"python -m repro.surrogate: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
