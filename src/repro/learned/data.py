"""Training data for the learned gain (the paper's "The training data sets").

Algorithm 1 with the exact gain runs on sampled maps (k = 3) until order-3 coverage reaches
``target`` (the paper: 99%), or nothing has a positive gain (saturated), or ``max_sensors``. Every
iteration stores one sample, before the sensor is chosen:

- ``x``: float32 ``(4, M, N)``: the height map, Psi_1, Psi_2, Psi_3 of the current set P;
- ``y``: float32 ``(4, M, N)``: G_3(x, P) with the label weights (1, 1/2, 1/4), then V_1, V_2, V_3
  (domain volume units), at every candidate cell; 0 elsewhere;
- ``mask``: uint8 ``(M, N)``: 1 on the cells the greedy chooses from (candidates not yet chosen).

A dataset is a folder: one chunk per map (three ``.npy`` files, memory-mapped on read, so the
paper's >10 GB streams from disk) and ``manifest.json`` listing every chunk with its map seed,
split (train / val, by map: a map is never in both), sample count and SHA-256 checksums. A chunk
is written to temporary names and renamed, then the manifest is rewritten atomically, so an
interrupted build resumes with the maps it has (checksums verified) and regenerates only the
rest; maps are generated from their own seeds, so nothing is duplicated or lost.

D_+ (the paper: D_eps plus 12,773 of D_0's 25,202 samples) is a *view*: a manifest that refers to
the two datasets' chunks with the indices it takes, drawn uniformly (seeded) per split.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from repro.base.errors import ReproError
from repro.base.files import atomic_path, sha256_file
from repro.maps.environments import map_seeds, study_map
from repro.placement.problem import Problem, check_run, greedy

__all__ = ["LABEL_WEIGHTS", "PAPER_SIZES", "PLUS_FRACTION", "greedy_samples", "build_dataset", "compose_plus",
           "Manifest", "load_manifest", "split_maps", "SampleRef", "sample_refs", "MemmapCache", "chunks_digest"]

LABEL_WEIGHTS = (1.0, 0.5, 0.25)
# the paper's sizes: D_0, D_eps, D_+ (of which 12,773 from D_0)
PAPER_SIZES = {"d0": 25202, "deps": 11924, "dplus": 24697, "dplus_from_d0": 12773}
PLUS_FRACTION = PAPER_SIZES["dplus_from_d0"] / PAPER_SIZES["d0"]
FORMAT = 1


def greedy_samples(heights, eps: float, seed: int, k: int = 3, target: float = 0.99, max_sensors: int = 200,
                   where: str = "street", weights=LABEL_WEIGHTS):
    """Run Algorithm 1 (exact gain, every candidate every step; :func:`repro.placement.problem.greedy`) and
    keep one sample per iteration, taken before the choice; the last sample of a saturated run
    (every gain 0) is kept.

    Returns ``(x, y, mask, info)``: x and y (n, 1 + k, M, N) float32, mask (n, M, N) uint8 as in the
    module docstring, and info: the sensors, the coverage after each, the stop reason, the ceiling.
    """
    problem = Problem.build(heights, k, weights, where=where)
    cand = problem.candidates
    w = problem.weights
    h32 = problem.heights.astype(np.float32)
    M, N = h32.shape
    xs, ys, ms = [], [], []

    def keep(st, pool, V):
        x = np.empty((1 + k, M, N), dtype=np.float32)
        x[0] = h32
        x[1:] = st.psi
        y = np.zeros((1 + k, M, N), dtype=np.float32)
        rr, cc = cand[pool, 0], cand[pool, 1]
        y[0, rr, cc] = V @ w
        y[1:, rr, cc] = V.T
        mask = np.zeros((M, N), dtype=np.uint8)
        mask[rr, cc] = 1
        xs.append(x)
        ys.append(y)
        ms.append(mask)

    r = greedy(problem, eps=eps, target=target, max_sensors=max_sensors, seed=seed, observer=keep)
    info = {"sensors": r.sensors, "stop_reason": r.stop_reason, "coverage": r.coverage, "ceiling": r.ceiling}
    return np.stack(xs), np.stack(ys), np.stack(ms), info


_sha256 = sha256_file


def split_maps(n_maps: int, val_fraction: float, seed: int) -> np.ndarray:
    """Boolean (n_maps,): True for the validation maps (at least one, at least one left to train)."""
    if n_maps < 2:
        raise ReproError(f"a dataset needs at least 2 maps (one to train, one to validate), got {n_maps}")
    if not 0 < val_fraction < 1:
        raise ReproError(f"val_fraction must be in (0, 1), got {val_fraction!r}")
    n_val = min(n_maps - 1, max(1, round(val_fraction * n_maps)))
    val = np.zeros(n_maps, dtype=bool)
    val[np.random.default_rng(seed).choice(n_maps, n_val, replace=False)] = True
    return val


class MemmapCache:
    """Memory maps of chunk files, at most ``size`` open at once (least recently used closed first:
    each open map holds a file descriptor, and the paper's D_+ spans over a thousand files)."""
    def __init__(self, size: int = 128):
        from collections import OrderedDict

        self.size = int(size)
        self._mm = OrderedDict()

    def __call__(self, path: str) -> np.ndarray:
        a = self._mm.get(path)
        if a is None:
            a = self._mm[path] = np.load(path, mmap_mode="r")
            while len(self._mm) > self.size:
                self._mm.popitem(last=False)
        else:
            self._mm.move_to_end(path)
        return a


def chunks_digest(chunks: list[dict]) -> str:
    """SHA-256 of what defines a dataset's samples: each chunk's map, split, files' checksums and
    (for a view) the rows it takes."""
    key = [[c.get("source"), c["map_seed"], c["split"], sorted((k, f["sha256"]) for k, f in c["files"].items()),
            c.get("indices")] for c in chunks]
    return hashlib.sha256(json.dumps(key).encode()).hexdigest()


@dataclass
class Manifest:
    """A dataset's manifest (``manifest.json``): its parameters and chunks."""
    path: Path
    data: dict

    @property
    def root(self) -> Path:
        return self.path.parent

    @property
    def name(self) -> str:
        return self.data["name"]

    def chunks(self, split: str | None = None) -> list[dict]:
        return [c for c in self.data["chunks"] if split is None or c["split"] == split]

    def n_samples(self, split: str | None = None) -> int:
        return int(sum(len(c["indices"]) if "indices" in c else c["n"] for c in self.chunks(split)))

    def n_maps(self, split: str | None = None) -> int:
        return len({c["map_seed"] for c in self.chunks(split)})

    def digest(self) -> str:
        return chunks_digest(self.data["chunks"])

    def save(self) -> None:
        with atomic_path(self.path) as tmp:
            Path(tmp).write_text(json.dumps(self.data, indent=1) + "\n")


def load_manifest(path) -> Manifest:
    """Read a dataset's manifest (``path``: the folder or its manifest.json)."""
    p = Path(path)
    if p.is_dir():
        p = p / "manifest.json"
    if not p.exists():
        raise ReproError(f"no dataset manifest at {str(p)!r}; build the dataset first (repro surrogate data)")
    try:
        data = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ReproError(f"dataset manifest {str(p)!r} is not valid JSON ({type(err).__name__}); rebuild it") from None
    except OSError as err:
        raise ReproError(f"cannot read dataset manifest {str(p)!r} ({err.strerror or type(err).__name__})") from None
    if not isinstance(data, dict) or not isinstance(data.get("chunks"), list):
        raise ReproError(f"dataset manifest {str(p)!r} is not a manifest (a JSON object with 'chunks'); rebuild it")
    if type(data.get("format")) is not int or data["format"] != FORMAT:  # true == 1 is not a format
        raise ReproError(f"dataset manifest {str(p)!r} has format {data.get('format')!r}, expected {FORMAT}; rebuild it")
    for name, src in data.get("params", {}).get("source_manifests", {}).items():  # a view: are its sources unchanged?
        sp = p.parent / src["path"]
        try:
            cur = chunks_digest(json.loads(sp.read_text())["chunks"])
        except (OSError, json.JSONDecodeError, KeyError):
            cur = None
        if cur != src["digest"]:
            raise ReproError(f"the view {str(p.parent)!r} is stale: its source {name!r} ({str(sp)!r}) was rebuilt or "
                             "removed since; compose it again (repro surrogate plus)")
    return Manifest(p, data)


def _chunk_ok(root: Path, chunk: dict) -> bool:
    for f in chunk["files"].values():
        p = root / f["path"]
        if not p.exists() or p.stat().st_size != f["bytes"] or _sha256(p) != f["sha256"]:
            return False
    return True


def build_dataset(out_dir, *, name: str, eps: float, n_maps: int, map_seed: int, size: int, crop_px: int,
                  source: str = "synthetic", val_fraction: float = 0.15, split_seed: int = 0, k: int = 3,
                  target: float = 0.99, max_sensors: int = 200, progress=None) -> Manifest:
    """Build (or resume) dataset ``name`` in ``out_dir``: Algorithm 1 with ``eps`` on maps
    ``map_seed .. map_seed + n_maps - 1`` (the study's map sampler), one chunk per map.

    Map i's greedy draws take seed ``map_seed + i`` too, so a chunk is a pure function of the
    parameters. Returns the manifest. A folder built with other parameters is an error.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = {"eps": float(eps), "n_maps": int(n_maps), "map_seed": int(map_seed), "size": int(size),
              "crop_px": int(crop_px), "source": source, "val_fraction": float(val_fraction),
              "split_seed": int(split_seed), "k": int(k), "target": float(target), "max_sensors": int(max_sensors),
              "label_weights": list(LABEL_WEIGHTS), "where": "street"}

    check_run(target, max_sensors, eps)
    if int(size) != size or size < 2 or int(crop_px) != crop_px or crop_px < size:
        raise ReproError(f"maps need size >= 2 and crop_px >= size (whole numbers), got {size!r} and {crop_px!r}")
    val = split_maps(n_maps, val_fraction, split_seed)
    mpath = out / "manifest.json"
    if mpath.exists():
        man = load_manifest(mpath)
        if man.data["params"] != params or man.data["name"] != name:
            raise ReproError(f"the dataset in {str(out)!r} was built with other parameters "
                             f"({man.data['params']}); remove the folder or choose another")
        kept = [c for c in man.data["chunks"] if _chunk_ok(out, c)]
        man.data["chunks"] = kept
    else:
        man = Manifest(mpath, {"format": FORMAT, "name": name, "kind": "greedy", "params": params, "chunks": [],
                               "complete": False})
    have = {c["map"] for c in man.data["chunks"]} | {c["map"] for c in man.data.get("skipped", [])}
    seeds = map_seeds(n_maps, map_seed)
    for i in range(n_maps):
        if i in have:
            if progress is not None:
                progress.update(1)
            continue
        env = study_map(seeds[i], size, crop_px, source)
        if not np.any(env.heights == 0):  # no street cell: nothing to learn from this map
            man.data.setdefault("skipped", []).append({"map": i, "map_seed": seeds[i], "why": "no street cell"})
            man.save()
            if progress is not None:
                progress.update(1)
            continue
        x, y, mask, info = greedy_samples(env.heights, eps, seeds[i], k, target, max_sensors)
        files = {}
        for key, arr in (("x", x), ("y", y), ("mask", mask)):
            rel = f"map{i:05d}.{key}.npy"
            with atomic_path(out / rel) as tmp:
                with open(tmp, "wb") as f:
                    np.save(f, arr)
            files[key] = {"path": rel, "sha256": _sha256(out / rel), "bytes": (out / rel).stat().st_size}
        man.data["chunks"].append({"map": i, "map_seed": seeds[i], "split": "val" if val[i] else "train",
                                   "n": int(len(x)), "files": files, "stop_reason": info["stop_reason"],
                                   "n_sensors": len(info["sensors"]),
                                   "final": info["coverage"][-1] if info["coverage"] else [0.0] * k})
        man.data["chunks"].sort(key=lambda c: c["map"])
        man.save()
        if progress is not None:
            progress.update(1)
            progress.set_postfix_str(f"{man.n_samples()} samples")
    man.data["complete"] = True
    man.save()
    return man


def compose_plus(out_dir, d0_dir, deps_dir, fraction: float = PLUS_FRACTION, seed: int = 0,
                 name: str = "dplus") -> Manifest:
    """D_+: every sample of D_eps plus ``fraction`` of D_0's samples (uniform, seeded), per split.

    Written as a manifest whose chunks point into the two datasets (relative paths) with the
    sample indices taken; no sample is copied."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    d0, de = load_manifest(d0_dir), load_manifest(deps_dir)
    for m in (d0, de):
        if not m.data.get("complete"):
            raise ReproError(f"dataset {str(m.root)!r} is not complete; finish building it first")
    if not 0 <= fraction <= 1:
        raise ReproError(f"fraction must be in [0, 1], got {fraction!r}")
    same = ("size", "crop_px", "source", "k", "target", "max_sensors", "label_weights", "where")
    diff = [k for k in same if d0.data["params"].get(k) != de.data["params"].get(k)]
    if diff:
        raise ReproError(f"D_0 and D_eps differ in {', '.join(diff)}; build both with the same map parameters")
    shared = {c["map_seed"] for c in d0.chunks()} & {c["map_seed"] for c in de.chunks()}
    if shared:
        raise ReproError(f"D_0 and D_eps share {len(shared)} map seeds (e.g. {min(shared)}): a map could train one "
                         "network and validate it; give them disjoint map_seed ranges")
    rng = np.random.default_rng(seed)
    chunks = []
    for src, take in ((de, None), (d0, fraction)):
        rel = os.path.relpath(src.root, out)
        for split in ("train", "val"):
            cs = src.chunks(split)
            if take is None:
                picks = [np.arange(c["n"]) for c in cs]
            else:
                total = sum(c["n"] for c in cs)
                chosen = np.sort(rng.choice(total, round(take * total), replace=False))
                starts = np.cumsum([0] + [c["n"] for c in cs])
                picks = [chosen[(chosen >= a) & (chosen < b)] - a for a, b in zip(starts[:-1], starts[1:])]
            for c, idx in zip(cs, picks):
                if len(idx) == 0:
                    continue
                files = {key: {**f, "path": os.path.join(rel, f["path"])} for key, f in c["files"].items()}
                chunks.append({**c, "files": files, "source": src.name, "indices": [int(v) for v in idx]})
    man = Manifest(out / "manifest.json", {
        "format": FORMAT, "name": name, "kind": "view", "complete": True, "chunks": chunks,
        "params": {"sources": [de.name, d0.name], "eps": [de.data["params"]["eps"], d0.data["params"]["eps"]],
                   "source_manifests": {m.name: {"path": os.path.relpath(m.path, out), "digest": m.digest()}
                                        for m in (de, d0)},
                   "fraction_of_d0": float(fraction), "seed": int(seed),
                   "paper_fraction": PLUS_FRACTION}})
    man.save()
    return man


@dataclass(frozen=True)
class SampleRef:
    """One sample: the chunk's three files and the row in them."""
    x: str
    y: str
    mask: str
    row: int
    map_key: tuple


def sample_refs(manifest: Manifest, split: str | None = None) -> list[SampleRef]:
    """Every sample of ``split`` (None: all), in manifest order."""
    refs = []
    for c in manifest.chunks(split):
        paths = {key: str((manifest.root / f["path"]).resolve()) for key, f in c["files"].items()}
        rows = c["indices"] if "indices" in c else range(c["n"])
        key = ("map", c["map_seed"])  # a map is its seed (every source samples maps the same way)
        refs.extend(SampleRef(paths["x"], paths["y"], paths["mask"], int(r), key) for r in rows)
    return refs
