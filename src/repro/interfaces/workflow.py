"""The workflow's commands: ``repro study batch``, ``repro surrogate data | plus | train`` and
``repro report index | digest | plotly-js | city-figure | plan`` (the rules call them; ``plan`` writes
the analysis plan, ``docs/analysis-plan.md``).

Errors are one line on stderr with exit code 2, as in every ``repro`` command; every argument and
every dataset manifest read is checked before any work, and a failed step leaves no folder it made.
"""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np

from repro.analyses.batches import batches, run_batch, timings_path, write_tables
from repro.analyses.plots import city_figure
from repro.analyses.reporting import (banner, checked_claims, facts_path, machine_words, read_facts, render_index,
                                      results_digest, stamp_path, varying_path,
                                      stale_reports, stamp, write_plotly_js)
from repro.base.checks import is_int
from repro.base.errors import ReproError
from repro.analyses.plan import plan_values
from repro.analyses.plan_doc import plan_markdown
from repro.base.files import atomic_path, check_output, check_outputs, input_file, load_json, made_dirs
from repro.base.progress import Progress
from repro.city.bundle import MapBundle
from repro.interfaces.options import add, check_map_args, commands, eps_arg, number, seed_arg, whole_number
from repro.learned.data import FORMAT, PLUS_FRACTION, build_dataset, compose_plus
from repro.maps.environments import source_files
from repro.maps.selection import study_squares
from repro.placement.problem import METHODS

PROG = "repro surrogate"

# Sane bounds on a network's shape (the paper's is well inside them).
_CONFIG_INTS = {"in_channels": (4, 4), "n_classes": (4, 4), "bottleneck_layers": (1, 64), "growth_rate": (1, 256),
                "out_chans_first_conv": (1, 1024)}
_MAX_LEVELS, _MAX_BLOCK = 8, 64


def _config(text: str):
    """--config: 'paper', 'reduced' or a JSON object of TiramisuConfig fields, checked."""
    from repro.learned import model as m  # torch: 2.5 s to import, only for training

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


def _check_manifest(path, opt: str, files: bool = False) -> Path:
    """Check the dataset at ``path`` (its folder or manifest.json) before any step reads it: valid
    JSON of the right format and structure and, with ``files``, its chunk files present at their
    recorded sizes. Returns the manifest's path."""

    p = Path(path)
    if not p.exists():
        raise ReproError(f"{opt} {str(p)!r} does not exist; build the dataset first (repro surrogate data)")
    mp = p / "manifest.json" if p.is_dir() else p
    if not mp.exists():
        raise ReproError(f"no dataset manifest at {str(mp)!r}; build the dataset first "
                         "(repro surrogate data)")
    data = load_json(mp, "dataset manifest")

    def bad(why):
        return ReproError(f"dataset manifest {str(mp)!r} is malformed ({why}); rebuild the dataset")

    if not isinstance(data, dict):
        raise bad("not a JSON object")
    if not is_int(data.get("format"), 0) or data["format"] != FORMAT:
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
        if not (is_int(c.get("map_seed"), 0) and c.get("split") in ("train", "val") and is_int(c.get("n"), 0)):
            raise bad(f"chunk {i} needs 'map_seed', 'split' (train or val) and 'n'")
        if "indices" in c and not (isinstance(c["indices"], list)
                                   and all(is_int(v, 0) and v < c["n"] for v in c["indices"])):
            raise bad(f"chunk {i}: 'indices' must be rows 0..n-1")
        fs = c.get("files")
        if not (isinstance(fs, dict) and set(fs) >= {"x", "y", "mask"} and all(
                isinstance(f, dict) and isinstance(f.get("path"), str) and isinstance(f.get("sha256"), str)
                and is_int(f.get("bytes"), 0) for f in fs.values())):
            raise bad(f"chunk {i}: 'files' must hold x, y and mask, each with path, sha256 and bytes")
        if data.get("kind") != "view" and not is_int(c.get("map"), 0):
            raise bad(f"chunk {i} has no 'map' index")
        if files:
            _check_chunk_files(mp, c, fs)
    for name, src in srcs.items():  # a view: its sources must be sound too (a missing one is "stale")
        sp = mp.parent / src["path"]
        if sp.exists() and sp.resolve() != mp.resolve():
            _check_manifest(sp, f"source {name!r} of {str(mp.parent)!r}", files=files)
    skipped = data.get("skipped", [])
    if not (isinstance(skipped, list) and all(isinstance(v, dict) and is_int(v.get("map"), 0) for v in skipped)):
        raise bad("'skipped' must be a list of {map, ...}")
    return mp


def _check_chunk_files(mp: Path, c: dict, fs: dict) -> None:
    """A chunk's x, y, mask files: present at their recorded sizes, and .npy arrays of the shapes
    training reads, (n, C, M, N) float32 twice and (n, M, N) uint8 (headers only: no data is read)."""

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
    check_map_args(a.size, a.crop_px, a.source)
    out = _check_folder(a.out, "--out")
    if (out / "manifest.json").exists():
        _check_manifest(out, "--out")
    with made_dirs(out):
        check_output(out / "manifest.json", "--out")
        with Progress("repro surrogate", every=30).phase(f"dataset {a.name}", total=a.n_maps, unit="maps") as bar:
            man = build_dataset(out, name=a.name, eps=a.eps, n_maps=a.n_maps, map_seed=a.map_seed, size=a.size,
                                crop_px=a.crop_px, source=a.source, val_fraction=a.val_fraction,
                                split_seed=a.split_seed, target=a.target, max_sensors=a.max_sensors, progress=bar)
    print(f"{a.name}: {man.n_samples('train')} training samples on {man.n_maps('train')} maps, "
          f"{man.n_samples('val')} validation samples on {man.n_maps('val')} maps in {a.out}")


def _plus(a) -> None:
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

    from repro.learned.infer import check_device  # torch: 2.5 s to import, only for training
    from repro.learned.train import train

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
              max_train=a.max_train, norm=a.norm, restart_if_changed=a.restart_if_changed, patience=a.patience)


# --------------------------------------------------------------------------------------------
# repro study batch
# --------------------------------------------------------------------------------------------


def _batch(a) -> int:

    def items(text, opt):
        out = [v.strip() for v in text.split(",")]
        if text.strip() and not all(out):
            raise ReproError(f"{opt} takes a comma-separated list without empty items, got {text!r}")
        return [v for v in out if v]

    def ints(text, opt):
        vals = []
        for v in items(text, opt):
            try:
                vals.append(int(v))
            except ValueError:
                raise ReproError(f"{opt} takes whole numbers >= 0 (comma-separated), got {v!r}") from None
            if vals[-1] < 0:
                raise ReproError(f"{opt} takes whole numbers >= 0 (comma-separated), got {v!r}")
        return vals

    if not 0 <= a.batch < a.n_batches:
        raise ReproError(f"--batch must be in 0..{a.n_batches - 1}, got {a.batch}")
    check_map_args(a.size, a.crop_px, a.source)
    if a.crops == "grid":  # checked before any map runs: too few squares (or a short selection) is one line
        study_squares(a.source, a.crop_px, a.size, a.n_maps, a.map_seed, a.select)
    elif a.select != "all":
        raise ReproError(f"--select {a.select} chooses among grid squares; give --crops grid")
    models = {}
    for item in items(a.models, "--models"):
        if "=" not in item or not item.split("=", 1)[0] or not item.split("=", 1)[1]:
            raise ReproError(f"--models takes NAME=PATH,..., got {item!r}")
        name, path = item.split("=", 1)
        models[name] = str(input_file(path, f"model {name!r}"))
    methods, spread = items(a.methods, "--methods"), items(a.spread_methods, "--spread-methods")
    if not methods:
        raise ReproError("--methods needs at least one method")
    plain = list(METHODS)
    for m in methods + spread:
        if m.startswith("surrogate:"):
            if m.split(":", 1)[1] not in models:
                raise ReproError(f"method {m!r} needs a model: --models {m.split(':', 1)[1]}=PATH")
        elif m not in plain:
            raise ReproError(f"unknown method {m!r}; choose among {', '.join(plain)} or surrogate:NAME")
    seeds, spread_seeds = ints(a.seeds, "--seeds"), ints(a.spread_seeds, "--spread-seeds")
    if not seeds:
        raise ReproError("--seeds needs at least one seed")
    thresholds = []
    for v in items(a.thresholds, "--thresholds"):
        try:
            th = float(v)
        except ValueError:
            th = float("nan")
        if not 0 < th <= 1:
            raise ReproError(f"--thresholds takes fractions in (0, 1] (comma-separated), got {v!r}")
        thresholds.append(th)
    summary_path, traces_path = Path(a.summary), Path(a.traces)
    for path, opt in ((summary_path, "--summary"), (traces_path, "--traces")):
        if path.name in ("", ".", ".."):
            raise ReproError(f"{opt} {str(path)!r} is not a file name")
    if summary_path.resolve() == traces_path.resolve():
        raise ReproError("--summary and --traces must be two different files")
    # (an output in a folder still to be made can be no input; its writability is checked below)
    check_outputs([(flag, p) if p.parent.is_dir() else (flag, None) for flag, p in (
                      ("--summary", summary_path), ("--traces", traces_path),
                      ("the timings of --summary", timings_path(summary_path)))],
                  [(f"--models {n}", pth) for n, pth in models.items()]
                  + [("--source", str(p)) for p in source_files(a.source)])
    existed = {p: p.exists() for p in (summary_path, traces_path, timings_path(summary_path))}
    idx = batches(a.n_maps, a.n_batches)[a.batch]
    with made_dirs(summary_path.parent, traces_path.parent):
        check_output(summary_path, "--summary")
        check_output(traces_path, "--traces")
        check_output(timings_path(summary_path), "--summary")
        try:
            with Progress("repro study", every=30).phase(f"study batch {a.batch} ({a.where})", total=len(idx), unit="maps") as bar:
                summary, traces, timings = run_batch(
                    idx, n_maps=a.n_maps, map_seed=a.map_seed, size=a.size, crop_px=a.crop_px, source=a.source,
                    methods=methods, seeds=seeds, spread_methods=spread, spread_seeds=spread_seeds, where=a.where,
                    k=a.k, eps=a.eps, target=a.target, thresholds=thresholds, max_sensors=a.max_sensors,
                    models=models, table=a.table != "no", progress=bar, crops=a.crops,
                    select=a.select)
            write_tables(summary, traces, summary_path, traces_path, timings)
        except BaseException:
            for p, was in existed.items():  # never leave one of the two tables without the other
                if not was and p.exists():
                    p.unlink()
            raise
    return 0



# --------------------------------------------------------------------------------------------
# repro report index | digest | plotly-js | city-figure
# --------------------------------------------------------------------------------------------


def _report(a) -> int:
    if a.cmd == "digest":
        if not Path(a.root).is_dir():
            raise ReproError(f"results folder {a.root!r} does not exist")
        d = results_digest(a.root)
        for rel, h in d["files"].items():
            print(f"{h}  {rel}")
        print(f"{d['digest']}  ({d['n_files']} files)")
        return 0
    inputs = []
    for c in list(getattr(a, "claims", None) or []) + list(getattr(a, "optional_claims", None) or []):
        p = Path(c)  # a claims file, and what the index reads beside it
        inputs += [("--claims", c)] + [("a file beside --claims", str(f)) for f in (
            stamp_path(p), facts_path(p), varying_path(p), p.with_suffix(".html"))]
    inputs += [("--reports", r) for r in getattr(a, "reports", None) or []]
    rd = getattr(a, "results_dir", None)
    if rd is not None and Path(rd).is_dir():
        inputs += [("a file of --results-dir", str(p)) for p in sorted(Path(rd).rglob("*")) if p.is_file()]
    check_outputs([("--out", a.out)], inputs)
    if a.cmd == "plotly-js":
        write_plotly_js(a.out)
        return 0
    present = [p for p in a.optional_claims if Path(p).is_file()]
    rows = checked_claims(list(a.claims) + present)
    reports = list(a.reports) + [str(Path(p).with_suffix(".html")) for p in present
                                 if Path(p).with_suffix(".html").is_file()]
    if a.results_dir is not None and not Path(a.results_dir).is_dir():
        raise ReproError(f"--results-dir {a.results_dir!r} does not exist")
    digest = results_digest(a.results_dir) if a.results_dir else None
    page_stamp = stamp(a.profile, a.commit)
    facts = read_facts(list(a.claims) + present)
    lines = banner(facts, machine_words())
    plans = [f["plan"] for f in facts.values() if isinstance(f, dict) and isinstance(f.get("plan"), dict)]
    render_index(rows, a.out, page_stamp, [Path(r).name for r in reports],
                 notes=a.note, digest=digest, stale=stale_reports(rows, page_stamp["commit"]), banner_lines=lines,
                 plan=plans[0] if plans else None)
    return 0


def _merged(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _plan(a) -> int:
    import yaml

    cfg = {}
    for f in a.params:
        input_file(f, "--params")
        try:
            data = yaml.safe_load(Path(f).read_text())
        except yaml.YAMLError as err:
            raise ReproError(f"--params {f!r} is not YAML: {str(err).splitlines()[0]}") from None
        if not isinstance(data, dict):
            raise ReproError(f"--params {f!r} must hold a mapping of profile keys")
        cfg = _merged(cfg, data)
    check_outputs([("--out", a.out)], [("--params", f) for f in a.params])
    try:
        text = plan_markdown(plan_values(cfg), cfg.get("profile", "default"))
    except ValueError as err:
        raise ReproError(f"--params: {err}") from None
    with atomic_path(a.out) as tmp:
        Path(tmp).write_text(text)
    return 0


def _city_figure(a) -> int:
    for flag, path in (("--heights", a.heights), ("--sensors", a.sensors), ("--raster", a.raster)):
        input_file(path, flag)
    check_outputs([("--out", a.out)], [("--heights", a.heights), ("the map's sidecar", str(Path(a.heights).with_suffix(".json"))),
                                       ("--sensors", a.sensors), ("--raster", a.raster)])
    _check_city_inputs(a)
    city_figure(a.heights, a.sensors, a.raster, a.out, k=a.k)
    return 0


def _check_city_inputs(a) -> None:
    """The figure's inputs read back and checked before drawing: a map in metres (its sidecar
    verified), a placement result with order-``--k`` coverage, a raster on the map's grid with a
    band ``--k``."""
    import rasterio

    b = MapBundle.read(a.heights)
    b.need_georeferenced("repro report city-figure")
    res = load_json(a.sensors, "--sensors")
    cov = res.get("coverage") if isinstance(res, dict) else None
    if not (isinstance(res, dict) and isinstance(res.get("sensors"), list) and isinstance(cov, list)
            and all(isinstance(row, list) for row in cov)):
        raise ReproError(f"--sensors {a.sensors!r} is not a repro place result (sensors and coverage); give one")
    if cov and len(cov[-1]) < a.k:
        raise ReproError(f"--sensors {a.sensors!r} holds order-{len(cov[-1])} coverage, not order {a.k}; give --k "
                         f"{len(cov[-1])} or less")
    try:
        with rasterio.open(a.raster) as src:
            count, shape = src.count, (src.height, src.width)
    except rasterio.errors.RasterioIOError as err:
        raise ReproError(f"cannot read --raster {a.raster!r} as a GeoTIFF ({str(err).splitlines()[0][:120]})") from None
    if count < a.k or shape != b.shape:
        raise ReproError(f"--raster {a.raster!r} is {shape[0]} x {shape[1]} with {count} bands, the map is "
                         f"{b.shape[0]} x {b.shape[1]} and --k {a.k} needs band {a.k}; give repro coverage --raster of "
                         "this map")


# --------------------------------------------------------------------------------------------
# The commands in the tree
# --------------------------------------------------------------------------------------------


def add_commands(sub) -> None:
    """Add ``study``, ``surrogate`` and ``report`` to the command tree ``sub``."""
    st = sub.add_parser("study", help="the study's steps: one batch of maps, every method on each")
    st.set_defaults(prog="repro study")
    b = commands(st, "study_command").add_parser("batch", help="one batch of the study into two parquet files")
    b.add_argument("--batch", type=whole_number(0), required=True)
    b.add_argument("--n-batches", type=whole_number(1), required=True)
    b.add_argument("--n-maps", type=whole_number(1), required=True)
    b.add_argument("--map-seed", type=seed_arg, default=1000)
    add(b, "--size", "--crop-px", "--source")
    b.add_argument("--methods", default="lazy,parallel,random")
    b.add_argument("--seeds", default="0")
    b.add_argument("--spread-methods", default="")
    b.add_argument("--spread-seeds", default="")
    b.add_argument("--where", default="street", choices=["street", "anywhere"])
    add(b, "--k", "--eps", "--target", **{"--target": {"default": 0.9, "help": "order-k coverage each run reaches "
                                                                               "(default 0.9)"}})
    b.add_argument("--thresholds", default="0.7,0.9")
    add(b, "--max-sensors")
    b.add_argument("--models", default="", help="NAME=PATH,... for methods surrogate:NAME")
    b.add_argument("--table", choices=["auto", "no"], default="auto", help="no: never build the viewshed table")
    b.add_argument("--crops", choices=["random", "grid"], default="random",
                   help="grid: map i is the i-th of the source's non-overlapping squares in a seeded order "
                        "(masks: and osm: sources; default random crops)")
    b.add_argument("--select", choices=["all", "paper"], default="all",
                   help="with --crops grid: all (the first --n-maps squares of the seeded order) or paper (the squares "
                        "whose building statistics are the paper's maps', repro.maps.selection)")
    b.add_argument("--summary", required=True)
    b.add_argument("--traces", required=True)
    b.set_defaults(func=_batch)

    sg = sub.add_parser("surrogate", help="the learned gain's steps: datasets, D_+, training")
    sg.set_defaults(prog="repro surrogate")
    ss = commands(sg, "surrogate_command")
    d = ss.add_parser("data", help="build (or resume) a dataset of Algorithm 1 iterations")
    d.add_argument("--out", required=True)
    d.add_argument("--name", required=True)
    add(d, "--eps", **{"--eps": {"required": True, "default": None}})
    d.add_argument("--n-maps", type=whole_number(2, what="--n-maps (one map to train, one to validate)"),
                   required=True)
    d.add_argument("--map-seed", type=seed_arg, required=True)
    add(d, "--size", "--crop-px", "--source")
    d.add_argument("--val-fraction", type=number(0, 1, True, True, what="val fraction"), default=0.15)
    d.add_argument("--split-seed", type=seed_arg, default=0)
    add(d, "--target", "--max-sensors", **{"--target": {"default": 0.99, "help": "order-3 coverage each map's run "
                                                                                 "reaches (default 0.99)"}})
    d.set_defaults(func=_data)
    p = ss.add_parser("plus", help="compose D_+ from D_eps and a fraction of D_0")
    p.add_argument("--out", required=True)
    p.add_argument("--d0", required=True)
    p.add_argument("--deps", required=True)
    p.add_argument("--fraction", type=number(0, 1, what="fraction"), default=None,
                   help="of D_0 (default: the paper's 12,773 / 25,202)")
    add(p, "--seed")
    p.set_defaults(func=_plus)
    t = ss.add_parser("train", help="train the FC-DenseNet on a dataset (resumes from its checkpoint)")
    t.add_argument("--data", required=True)
    t.add_argument("--out", required=True)
    t.add_argument("--config", default="reduced", help="paper, reduced, or a JSON object of TiramisuConfig fields")
    t.add_argument("--epochs", type=whole_number(1), required=True,
                   help="epochs to train; with --patience, the most it trains")
    t.add_argument("--patience", type=whole_number(1), default=None,
                   help="stop after this many epochs without a better held-out hit rate and keep the best epoch's "
                        "weights (the workflow's surrogate_full)")
    t.add_argument("--batch-size", type=whole_number(1), default=8)
    t.add_argument("--lr", type=number(0, lo_open=True, what="learning rate"), default=1e-3)
    add(t, "--seed")
    t.add_argument("--val-eps", type=eps_arg, default=0.01)
    t.add_argument("--max-train", type=whole_number(2), default=None)
    add(t, "--device")
    t.add_argument("--channels-last", action="store_true")
    t.add_argument("--bf16", action="store_true")
    t.add_argument("--restart-if-changed", action="store_true",
                   help="discard a checkpoint made with another setup instead of stopping")
    t.add_argument("--norm", choices=["sample", "global"], default="sample",
                   help="targets over each sample's RMS G_3 first (sample, default) or not (global)")
    t.set_defaults(func=_train)

    rp = sub.add_parser("report", help="the reports' steps: the claims table, the results digest, shared files")
    rp.set_defaults(prog="repro report")
    rs = commands(rp, "report_command")
    ix = rs.add_parser("index", help="render the claims table")
    ix.add_argument("--claims", nargs="*", default=[])
    ix.add_argument("--reports", nargs="*", default=[])
    ix.add_argument("--profile", required=True)
    ix.add_argument("--commit", default=None)
    ix.add_argument("--note", action="append", default=[])
    ix.add_argument("--results-dir", default=None,
                    help="print the digest of the results files under this folder (results/<profile>)")
    ix.add_argument("--optional-claims", nargs="*", default=[],
                    help="claims files of reports with targets of their own (the calibration): read, with their "
                         "report, when they exist; their stamps tell how old they are")
    ix.add_argument("--out", required=True)
    ix.set_defaults(func=_report, cmd="index")
    pj = rs.add_parser("plotly-js", help="write the plotly.js bundle the interactive figures load")
    pj.add_argument("--out", required=True)
    pj.set_defaults(func=_report, cmd="plotly-js")
    pl = rs.add_parser("plan", help="write the analysis plan (Markdown) with a profile's plan values")
    pl.add_argument("--params", nargs="+", default=["params/default.yaml"],
                    help="profile files merged key by key in order (default: params/default.yaml)")
    pl.add_argument("--out", required=True, help="the Markdown file (docs/analysis-plan.md for the default profile)")
    pl.set_defaults(func=_plan)
    dg = rs.add_parser("digest", help="print the results digest of a folder, and each file's")
    dg.add_argument("root")
    dg.set_defaults(func=_report, cmd="digest")
    cf = rs.add_parser("city-figure", help="the README's figure of a placement on a city")
    cf.add_argument("--heights", required=True)
    cf.add_argument("--sensors", required=True, help="the repro place result")
    cf.add_argument("--raster", required=True, help="the repro coverage --raster GeoTIFF")
    add(cf, "--k")
    cf.add_argument("--out", required=True, help="the figure (PNG)")
    cf.set_defaults(func=_city_figure)
