"""``python -m repro.surrogate data | plus | train``: the workflow's steps for the learned gain.

Errors are one line on stderr with exit code 2, as in ``repro``; every argument and every
dataset manifest read is checked before any work, and a failed step leaves no folder it made.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from repro.errors import ReproError

PROG = "python -m repro.surrogate"

# Sane bounds on a network's shape (the paper's is well inside them).
_CONFIG_INTS = {"in_channels": (4, 4), "n_classes": (4, 4), "bottleneck_layers": (1, 64), "growth_rate": (1, 256),
                "out_chans_first_conv": (1, 1024)}
_MAX_LEVELS, _MAX_BLOCK = 8, 64


def _config(text: str):
    """--config: 'paper', 'reduced' or a JSON object of TiramisuConfig fields, checked."""
    from dataclasses import fields

    from repro.surrogate import model as m

    named = {"paper": m.PAPER, "reduced": m.REDUCED}
    if text in named:
        return named[text]
    usage = "--config must be 'paper', 'reduced' or a JSON object of TiramisuConfig fields"
    try:
        d = json.loads(text)
    except (ValueError, RecursionError) as err:
        raise ReproError(f"{usage} ({type(err).__name__})") from None
    if not isinstance(d, dict):
        raise ReproError(f"{usage}, got {type(d).__name__}")
    known = {f.name for f in fields(m.TiramisuConfig)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ReproError(f"{usage}: unknown field(s) {', '.join(map(repr, unknown))}; "
                         f"known: {', '.join(sorted(known))}")

    def whole(v):
        return isinstance(v, int) and not isinstance(v, bool)

    for key, (lo, hi) in _CONFIG_INTS.items():
        if key in d and not (whole(d[key]) and lo <= d[key] <= hi):
            raise ReproError(f"--config field {key!r} must be a whole number in {lo}..{hi}, got {d[key]!r}"[:200])
    for key in ("down_blocks", "up_blocks"):
        if key in d:
            v = d[key]
            if not (isinstance(v, list) and 1 <= len(v) <= _MAX_LEVELS and all(whole(n) and 1 <= n <= _MAX_BLOCK
                                                                                 for n in v)):
                raise ReproError(f"--config field {key!r} must be a list of 1..{_MAX_LEVELS} whole numbers in "
                                 f"1..{_MAX_BLOCK}, got {v!r}"[:200])
    if "dropout" in d:
        v = d["dropout"]
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v < 1):
            raise ReproError(f"--config field 'dropout' must be a number in [0, 1), got {v!r}"[:200])
    cfg = m.TiramisuConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
    if len(cfg.down_blocks) != len(cfg.up_blocks):
        raise ReproError(f"--config down_blocks and up_blocks must have the same length, got {len(cfg.down_blocks)} "
                         f"and {len(cfg.up_blocks)}")
    return cfg


def _whole(v, lo=0) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


def _check_manifest(path, opt: str, files: bool = False) -> Path:
    """Check the dataset at ``path`` (its folder or manifest.json) before any step reads it: valid
    JSON of the right format and structure and, with ``files``, its chunk files present at their
    recorded sizes. Returns the manifest's path."""
    from repro.io import load_json
    from repro.surrogate.data import FORMAT

    p = Path(path)
    if not p.exists():
        raise ReproError(f"{opt} {str(p)!r} does not exist; build the dataset first (python -m repro.surrogate data)")
    mp = p / "manifest.json" if p.is_dir() else p
    if not mp.exists():
        raise ReproError(f"no dataset manifest at {str(mp)!r}; build the dataset first "
                         "(python -m repro.surrogate data)")
    data = load_json(mp, "dataset manifest")

    def bad(why):
        return ReproError(f"dataset manifest {str(mp)!r} is malformed ({why}); rebuild the dataset")

    if not isinstance(data, dict):
        raise bad("not a JSON object")
    if not _whole(data.get("format")) or data["format"] != FORMAT:
        raise ReproError(f"dataset manifest {str(mp)!r} has format {data.get('format')!r}, expected {FORMAT}; "
                         "rebuild it"[:300])
    if not isinstance(data.get("name"), str):
        raise bad("no 'name'")
    if not isinstance(data.get("params"), dict):
        raise bad("no 'params' object")
    if not isinstance(data.get("chunks"), list):
        raise bad("no 'chunks' list")
    srcs = data["params"].get("source_manifests", {})
    if not (isinstance(srcs, dict)
            and all(isinstance(v, dict) and isinstance(v.get("path"), str) for v in srcs.values())):
        raise bad("'params.source_manifests' must map names to {path, digest}")
    for i, c in enumerate(data["chunks"]):
        if not isinstance(c, dict):
            raise bad(f"chunk {i} is not an object")
        if not (_whole(c.get("map_seed")) and c.get("split") in ("train", "val") and _whole(c.get("n"))):
            raise bad(f"chunk {i} needs 'map_seed', 'split' (train or val) and 'n'")
        if "indices" in c and not (isinstance(c["indices"], list)
                                   and all(_whole(v) and v < c["n"] for v in c["indices"])):
            raise bad(f"chunk {i}: 'indices' must be rows 0..n-1")
        fs = c.get("files")
        if not (isinstance(fs, dict) and set(fs) >= {"x", "y", "mask"} and all(
                isinstance(f, dict) and isinstance(f.get("path"), str) and isinstance(f.get("sha256"), str)
                and _whole(f.get("bytes")) for f in fs.values())):
            raise bad(f"chunk {i}: 'files' must hold x, y and mask, each with path, sha256 and bytes")
        if data.get("kind") != "view" and not _whole(c.get("map")):
            raise bad(f"chunk {i} has no 'map' index")
        if files:
            _check_chunk_files(mp, c, fs)
    for name, src in srcs.items():  # a view: its sources must be sound too (a missing one is "stale")
        sp = mp.parent / src["path"]
        if sp.exists() and sp.resolve() != mp.resolve():
            _check_manifest(sp, f"source {name!r} of {str(mp.parent)!r}", files=files)
    skipped = data.get("skipped", [])
    if not (isinstance(skipped, list) and all(isinstance(v, dict) and _whole(v.get("map")) for v in skipped)):
        raise bad("'skipped' must be a list of {map, ...}")
    return mp


def _check_chunk_files(mp: Path, c: dict, fs: dict) -> None:
    """A chunk's x, y, mask files: present at their recorded sizes, and .npy arrays of the shapes
    training reads, (n, C, M, N) float32 twice and (n, M, N) uint8 (headers only: no data is read)."""
    import numpy as np

    shapes = {}
    for key in ("x", "y", "mask"):
        fp = mp.parent / fs[key]["path"]

        def damaged(why):
            return ReproError(f"dataset {str(mp.parent)!r}: chunk file {str(fp)!r} {why}; rebuild the dataset")

        try:
            if not fp.is_file():
                raise damaged("is missing")
            if fp.stat().st_size != fs[key]["bytes"]:
                raise damaged("is damaged (its size differs from the manifest)")
            a = np.load(fp, mmap_mode="r", allow_pickle=False)
        except ReproError:
            raise
        except Exception as err:  # noqa: BLE001 - a damaged file: whatever numpy raises
            raise damaged(f"is not a readable .npy array ({type(err).__name__})") from None
        want = (np.uint8, 3) if key == "mask" else (np.float32, 4)
        if not isinstance(a, np.ndarray) or a.dtype != want[0] or a.ndim != want[1]:
            raise damaged(f"is not a {want[1]}D {np.dtype(want[0])} array")
        shapes[key] = a.shape
    n = c["n"]
    ok = (shapes["x"][0] == shapes["y"][0] == shapes["mask"][0] == n and shapes["x"][2:] == shapes["y"][2:]
          == shapes["mask"][1:])
    if not ok:
        raise ReproError(f"dataset {str(mp.parent)!r}: the files of chunk map_seed {c['map_seed']} do not match "
                         f"each other or its n = {n}; rebuild the dataset")


def _check_folder(path, opt: str) -> Path:
    p = Path(path)
    if str(path) == "":
        raise ReproError(f"{opt} needs a folder name")
    if p.exists() and not p.is_dir():
        raise ReproError(f"{opt} {str(p)!r} is a file, not a folder")
    return p


def _data(a) -> None:
    from repro.cli import LazyBar, check_map_args
    from repro.io import check_output, made_dirs
    from repro.surrogate.data import build_dataset

    check_map_args(a.size, a.crop_px, a.source)
    out = _check_folder(a.out, "--out")
    if (out / "manifest.json").exists():
        _check_manifest(out, "--out")
    with made_dirs(out):
        check_output(out / "manifest.json", "--out")
        with LazyBar(total=a.n_maps, desc=f"dataset {a.name}", unit="map",
                     mininterval=0.5 if sys.stderr.isatty() else 30) as bar:
            man = build_dataset(out, name=a.name, eps=a.eps, n_maps=a.n_maps, map_seed=a.map_seed, size=a.size,
                                crop_px=a.crop_px, source=a.source, val_fraction=a.val_fraction,
                                split_seed=a.split_seed, target=a.target, max_sensors=a.max_sensors, progress=bar)
    print(f"{a.name}: {man.n_samples('train')} training samples on {man.n_maps('train')} maps, "
          f"{man.n_samples('val')} validation samples on {man.n_maps('val')} maps in {a.out}")


def _plus(a) -> None:
    from repro.io import check_output, made_dirs
    from repro.surrogate.data import PLUS_FRACTION, compose_plus

    out = _check_folder(a.out, "--out")
    d0, de = _check_manifest(a.d0, "--d0"), _check_manifest(a.deps, "--deps")
    if out.resolve() in (d0.parent.resolve(), de.parent.resolve()):
        raise ReproError("--out must be a folder of its own, not the folder of --d0 or --deps")
    with made_dirs(out):
        check_output(out / "manifest.json", "--out")
        man = compose_plus(out, a.d0, a.deps, PLUS_FRACTION if a.fraction is None else a.fraction, a.seed)
    print(f"{man.name}: {man.n_samples('train')} training and {man.n_samples('val')} validation samples")


def _train(a) -> None:
    import zipfile

    from repro.io import check_output, made_dirs
    from repro.cli import check_device
    from repro.surrogate.train import train

    config = _config(a.config)
    out = _check_folder(a.out, "--out")
    _check_manifest(a.data, "--data", files=True)
    check_device(a.device)
    ck = out / "checkpoint.pt"
    if ck.exists() and not (ck.is_file() and zipfile.is_zipfile(ck)):
        raise ReproError(f"the checkpoint {str(ck)!r} is damaged (not a torch file); remove it")
    with made_dirs(out):
        check_output(out / "model.pt", "--out")
        train(a.data, a.out, config=config, epochs=a.epochs, batch_size=a.batch_size, lr=a.lr,
              seed=a.seed, val_eps=a.val_eps, device=a.device, channels_last=a.channels_last, bf16=a.bf16,
              max_train=a.max_train, norm=a.norm, restart_if_changed=a.restart_if_changed)


def build_parser() -> argparse.ArgumentParser:
    from repro.cli import device_arg, eps_arg, number, seed_arg, target_arg, whole_number

    ap = argparse.ArgumentParser(prog=PROG)
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("data", help="build (or resume) a dataset of Algorithm 1 iterations")
    d.add_argument("--out", required=True)
    d.add_argument("--name", required=True)
    d.add_argument("--eps", type=eps_arg, required=True)
    d.add_argument("--n-maps", type=whole_number(2, what="--n-maps (one map to train, one to validate)"),
                   required=True)
    d.add_argument("--map-seed", type=seed_arg, required=True)
    d.add_argument("--size", type=whole_number(1), default=128)
    d.add_argument("--crop-px", type=whole_number(1), default=256)
    d.add_argument("--source", default="synthetic")
    d.add_argument("--val-fraction", type=number(0, 1, True, True, what="val fraction"), default=0.15)
    d.add_argument("--split-seed", type=seed_arg, default=0)
    d.add_argument("--target", type=target_arg, default=0.99)
    d.add_argument("--max-sensors", type=whole_number(1), default=200)
    p = sub.add_parser("plus", help="compose D_+ from D_eps and a fraction of D_0")
    p.add_argument("--out", required=True)
    p.add_argument("--d0", required=True)
    p.add_argument("--deps", required=True)
    p.add_argument("--fraction", type=number(0, 1, what="fraction"), default=None,
                   help="of D_0 (default: the paper's 12,773 / 25,202)")
    p.add_argument("--seed", type=seed_arg, default=0)
    t = sub.add_parser("train", help="train the FC-DenseNet on a dataset (resumes from its checkpoint)")
    t.add_argument("--data", required=True)
    t.add_argument("--out", required=True)
    t.add_argument("--config", default="reduced", help="paper, reduced, or a JSON object of TiramisuConfig fields")
    t.add_argument("--epochs", type=whole_number(1), required=True)
    t.add_argument("--batch-size", type=whole_number(1), default=8)
    t.add_argument("--lr", type=number(0, lo_open=True, what="learning rate"), default=1e-3)
    t.add_argument("--seed", type=seed_arg, default=0)
    t.add_argument("--val-eps", type=eps_arg, default=0.01)
    t.add_argument("--max-train", type=whole_number(2), default=None)
    t.add_argument("--device", type=device_arg, default="auto", help="auto (GPU if any), cpu, cuda or cuda:N")
    t.add_argument("--channels-last", action="store_true")
    t.add_argument("--bf16", action="store_true")
    t.add_argument("--restart-if-changed", action="store_true",
                   help="discard a checkpoint made with another setup instead of stopping")
    t.add_argument("--norm", choices=["sample", "global"], default="sample",
                   help="targets over each sample's RMS G_3 first (sample, default) or not (global)")
    return ap


def main(argv=None) -> int:
    from repro.errors import error_line

    from repro.cli import parse_args

    a = parse_args(build_parser(), argv)
    try:
        {"data": _data, "plus": _plus, "train": _train}[a.cmd](a)
    except (ReproError, OSError, MemoryError) as err:
        print(error_line(PROG, err), file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
