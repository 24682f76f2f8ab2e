"""Files: height maps in, results out. Every output is written to a temporary name and renamed.

Every problem with a path or a file's content is a :class:`ReproError` with one line that names
the file: a missing or unreadable input, a damaged ``.npy``, malformed JSON, an output folder
that is missing or cannot be written.
"""

from __future__ import annotations

import json
import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from repro.base.checks import as_heights, is_integral
from repro.base.errors import ReproError

__all__ = ["atomic_path", "check_output", "check_outputs", "same_file", "companions", "made_dirs", "save_npy", "save_json", "sha256_file", "load_heights", "load_json",
           "load_sensors", "input_file"]


def _tmp_name(dest: Path) -> Path:
    return dest.with_name(f".{dest.name}.tmp-{os.getpid()}")


def _probe(tmp: Path, dest: Path) -> None:
    """Create ``tmp`` (empty): the test that ``dest``'s folder can be written, which also holds for
    root, whom a read-only permission does not stop (a read-only file system does)."""
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
    except OSError as err:
        raise ReproError(
            f"cannot write {str(dest)!r}: {err.strerror or type(err).__name__} in folder {str(dest.parent)!r}; "
            "choose a folder you can write to"
        ) from None
    os.close(fd)


def check_output(path, what: str = "output") -> Path:
    """Check, before any work, that ``path`` can be written: not a folder, its folder exists and
    takes a new file. Leaves nothing behind. Returns ``Path(path)``."""
    dest = Path(path)
    if str(path) == "" or dest.name in ("", ".", ".."):
        raise ReproError(f"{what} {str(path)!r} is not a file name")
    if dest.is_dir():
        raise ReproError(f"{what} {str(dest)!r} is a folder; give a file name")
    parent = dest.parent
    if not parent.exists():
        raise ReproError(f"{what} folder {str(parent)!r} does not exist; create it first")
    if not parent.is_dir():
        raise ReproError(f"{what} folder {str(parent)!r} is a file, not a folder")
    tmp = _tmp_name(dest)
    _probe(tmp, dest)
    tmp.unlink()
    return dest


#: Files a GIS format keeps beside its main file: a command that reads ``roads.shp`` reads these too.
_COMPANIONS = {".shp": (".shx", ".dbf", ".prj", ".cpg", ".qix", ".sbn", ".sbx"), ".gpkg": ("-wal", "-shm"),
               ".tif": (".aux.xml", ".ovr"), ".tiff": (".aux.xml", ".ovr")}


def companions(path) -> list[Path]:
    """The files a format keeps beside ``path`` (a Shapefile's ``.shx``, ``.dbf``, ``.prj``, ...;
    a GeoPackage's ``-wal`` and ``-shm``; a GeoTIFF's ``.aux.xml`` and ``.ovr``), existing or not."""
    p = Path(path)
    ext = p.suffix.lower()
    out = []
    for c in _COMPANIONS.get(ext, ()):
        for spelt in dict.fromkeys((c, c.upper())):  # ROADS.SHP keeps ROADS.SHX beside it
            if spelt.startswith("-") or c in (".aux.xml", ".ovr"):
                out.append(p.with_name(p.name + spelt))
            else:
                out.append(p.with_suffix(spelt))
    return out


def _identity(path) -> tuple[Path, tuple[int, int] | None]:
    """(the absolute path with every symlink resolved, (device, inode) if the file exists)."""
    p = Path(path)
    try:
        real = p.resolve()
    except (OSError, RuntimeError):  # a symlink loop: compare as spelt
        real = Path(os.path.abspath(p))
    try:
        st = os.stat(p)
        ino = (st.st_dev, st.st_ino)
    except OSError:
        ino = None
    return real, ino


def same_file(a, b) -> bool:
    """Are ``a`` and ``b`` one file, however spelt: relative or absolute, through a symlink, or
    two hard links of the same inode?"""
    ra, ia = _identity(a)
    rb, ib = _identity(b)
    return ra == rb or (ia is not None and ia == ib)


def check_outputs(outputs, inputs=()) -> list[Path]:
    """The one check of a command's outputs, before any work: no two outputs are one file, none is
    one of the inputs (nor a file a format keeps beside one: :func:`companions`), however the paths
    are spelt (:func:`same_file`), and each can be written (:func:`check_output`).

    ``outputs``: (label, path) pairs, the label how messages name it (``--out``, ``the sidecar of
    --out``); ``inputs``: (label, path) pairs, the map's sidecar among them where the command reads
    one. None paths are skipped. Returns the outputs' paths (None for None), in order; raises a one-line :class:`ReproError`."""
    seen: list[tuple[Path, tuple | None, str]] = []

    def clash(path):
        real, ino = _identity(path)
        for r, i, label in seen:
            if r == real or (ino is not None and i == ino):
                return label
        return None

    for label, path in inputs:
        if path is None or str(path) == "":
            continue
        for q in [Path(path)] + companions(path):
            if q != Path(path) and not q.exists():
                continue
            real, ino = _identity(q)
            name = f"{label} {str(path)!r}" if q == Path(path) else f"{str(q)!r}, a file of {label} {str(path)!r}"
            seen.append((real, ino, f"an input ({name})"))
    outs = []
    for label, path in outputs:
        if path is None:
            outs.append(None)
            continue
        for q in [Path(path)] + companions(path):
            hit = clash(q)
            if hit is not None:
                also = "" if q == Path(path) else f" (it writes {str(q)!r})"
                raise ReproError(f"{label} {str(path)!r}{also} is {hit}; a command never writes over its inputs: give "
                                 "each output its own file name")
        real, ino = _identity(path)
        seen.append((real, ino, f"also {label}"))
        outs.append(Path(path))
    for (label, _), p in zip(outputs, outs):
        if p is not None:
            check_output(p, label)
    return outs


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.

    The temporary file is created (empty) before the block runs, so an output folder that cannot
    be written is a :class:`ReproError` up front; it never outlives the block."""
    dest = Path(path)
    if dest.is_dir():
        raise ReproError(f"output {str(dest)!r} is a folder; give a file name")
    if not dest.parent.exists():
        raise ReproError(f"output folder {str(dest.parent)!r} does not exist; create it first")
    if not dest.parent.is_dir():
        raise ReproError(f"output folder {str(dest.parent)!r} is a file, not a folder")
    tmp = _tmp_name(dest)
    _probe(tmp, dest)
    try:
        yield tmp
        os.replace(tmp, dest)
    finally:
        if tmp.exists():
            tmp.unlink()


@contextmanager
def made_dirs(*paths):
    """Create the missing folders ``paths`` (and their parents); if the block fails, remove again
    those it created that are still empty, so a failed run leaves no trace."""
    created = []
    try:
        for p in paths:
            missing = []
            q = Path(p)
            while not q.exists() and q != q.parent:
                missing.append(q)
                q = q.parent
            for m in reversed(missing):
                try:
                    m.mkdir()
                except FileExistsError:
                    continue
                except OSError as err:
                    raise ReproError(f"cannot create folder {str(m)!r}: {err.strerror or type(err).__name__}; "
                                     "choose a folder you can write to") from None
                created.append(m)
        yield
    except BaseException:
        for m in reversed(created):
            try:
                m.rmdir()
            except OSError:
                pass
        raise


def save_npy(path, array: np.ndarray) -> None:
    """Write ``array`` as .npy atomically (the name is kept as given)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.save(f, array)


def sha256_file(path) -> str:
    """SHA-256 of a file's bytes, as hex (read in 4 MiB blocks)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def save_json(path, obj) -> None:
    """Write ``obj`` as indented JSON atomically."""
    text = json.dumps(obj, indent=1)
    with atomic_path(path) as tmp:
        tmp.write_text(text + "\n")


def input_file(path, what: str) -> Path:
    """``Path(path)`` if it is a readable regular file, else a one-line :class:`ReproError`."""
    p = Path(path)
    try:
        if not p.exists():
            raise ReproError(f"{what} {str(p)!r} does not exist")
        if p.is_dir():
            raise ReproError(f"{what} {str(p)!r} is a folder, not a file")
        if not p.is_file():
            raise ReproError(f"{what} {str(p)!r} is not a regular file")
    except OSError as err:
        raise ReproError(f"cannot access {what} {str(p)!r}: {err.strerror or type(err).__name__}") from None
    return p


def _short(err: BaseException) -> str:
    msg = " ".join(str(err).split())
    return f"{type(err).__name__}: {msg[:120]}" if msg else type(err).__name__


def load_heights(path) -> np.ndarray:
    """Read a 2D .npy height map (float, >= 0, 0 = street) as float64; checks its values."""
    p = input_file(path, "height map")
    if p.suffix.lower() == ".json" and p.with_suffix(".npy").is_file():
        try:
            head = p.read_text(errors="replace")[:4096]
        except OSError:
            head = ""
        if '"repro-map/' in head:
            raise ReproError(f"{str(p)!r} is the sidecar of the map {str(p.with_suffix('.npy'))!r}; give the heights: "
                             f"--heights {str(p.with_suffix('.npy'))}")
    if p.suffix.lower() in (".tif", ".tiff", ".geojson", ".gpkg", ".shp", ".pbf", ".json"):
        raise ReproError(f"{str(p)!r} is not a .npy height map; turn real data into one with 'repro import {p} --out "
                         f"{p.with_suffix('.npy').name}'")
    if p.suffix.lower() != ".npy":
        raise ReproError(
            f"{str(p)!r} is not a .npy height map; convert a footprint mask with 'repro map --source masks:{p}'"
        )
    try:
        if p.stat().st_size == 0:
            raise ReproError(f"cannot read {str(p)!r} as a .npy array: the file is empty (0 bytes)")
        with open(p, "rb") as f:
            arr = np.load(f, allow_pickle=False)
            if not isinstance(arr, np.ndarray):  # an .npz archive under a .npy name
                raise ReproError(f"cannot read {str(p)!r} as a .npy array: it is an .npz archive; save one array")
    except ReproError:
        raise
    except PermissionError as err:
        raise ReproError(f"cannot read {str(p)!r}: {err.strerror}") from None
    except Exception as err:  # noqa: BLE001 - a damaged file: whatever numpy raises (EOFError, ValueError, ...)
        raise ReproError(f"cannot read {str(p)!r} as a .npy array ({_short(err)})") from None
    if arr.dtype.kind not in "biuf":
        raise ReproError(f"heights in {str(p)!r} must be real numbers, got dtype {arr.dtype}")
    return as_heights(arr)


def load_json(path, what: str = "JSON file"):
    """Parse the JSON file ``path``; a missing, unreadable or malformed file is a one-line error."""
    p = input_file(path, what)
    try:
        return json.loads(p.read_text())
    except ReproError:
        raise
    except OSError as err:
        raise ReproError(f"cannot read {what} {str(p)!r}: {err.strerror or type(err).__name__}") from None
    except (ValueError, UnicodeDecodeError, RecursionError) as err:  # JSONDecodeError is a ValueError
        raise ReproError(f"{str(p)!r} is not valid JSON ({type(err).__name__})") from None




def load_sensors(path) -> tuple[np.ndarray, dict]:
    """Read sensors from JSON: ``{"sensors": [[row, col], ...], ...}`` or a bare list.

    Returns ((n, 2) int64, the whole object or {} for a bare list).
    """
    obj = load_json(path, "sensor file")
    p = str(Path(path))
    meta = obj if isinstance(obj, dict) else {}
    sensors = obj.get("sensors") if isinstance(obj, dict) else obj
    if sensors is None:
        raise ReproError(f"{p!r} has no 'sensors' list; expected {{\"sensors\": [[row, col], ...]}}")
    if not isinstance(sensors, list) or not all(isinstance(s, list) and len(s) == 2 for s in sensors):
        raise ReproError(f"'sensors' in {p!r} must be a list of [row, col] pairs")
    if not all(is_integral(v) for s in sensors for v in s):
        raise ReproError(f"'sensors' in {p!r} must be integer [row, col] pairs")
    arr = np.array([[int(v) for v in s] for s in sensors], dtype=np.int64).reshape(-1, 2)
    return arr, meta
