"""Files: height maps in, results out. Every output is written to a temporary name and renamed."""

from __future__ import annotations

import json
import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from repro.errors import ReproError

__all__ = ["atomic_path", "save_npy", "save_json", "load_heights", "load_sensors"]


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds."""
    dest = Path(path)
    if dest.is_dir():
        raise ReproError(f"output {str(dest)!r} is a folder; give a file name")
    if not dest.parent.exists():
        raise ReproError(f"output folder {str(dest.parent)!r} does not exist; create it first")
    tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, dest)
    finally:
        if tmp.exists():
            tmp.unlink()


def save_npy(path, array: np.ndarray) -> None:
    """Write ``array`` as .npy atomically (the name is kept as given)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.save(f, array)


def save_json(path, obj) -> None:
    """Write ``obj`` as indented JSON atomically."""
    text = json.dumps(obj, indent=1)
    with atomic_path(path) as tmp:
        tmp.write_text(text + "\n")


def load_heights(path) -> np.ndarray:
    """Read a 2D .npy height map (float, >= 0, 0 = street) as float64; checks its values."""
    from repro.visibility import _as_heights

    p = Path(path)
    if not p.is_file():
        raise ReproError(f"height map {str(p)!r} does not exist")
    if p.suffix.lower() != ".npy":
        raise ReproError(
            f"{str(p)!r} is not a .npy height map; convert a footprint mask with 'repro map --source masks:{p}'"
        )
    try:
        arr = np.load(p, allow_pickle=False)
    except (ValueError, OSError) as err:
        raise ReproError(f"cannot read {str(p)!r} as a .npy array ({err.__class__.__name__})") from None
    return _as_heights(arr)


def load_sensors(path) -> tuple[np.ndarray, dict]:
    """Read sensors from JSON: ``{"sensors": [[row, col], ...], ...}`` or a bare list.

    Returns ((n, 2) int64, the whole object or {} for a bare list).
    """
    p = Path(path)
    if not p.is_file():
        raise ReproError(f"sensor file {str(p)!r} does not exist")
    try:
        obj = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ReproError(f"{str(p)!r} is not valid JSON ({err.__class__.__name__})") from None
    meta = obj if isinstance(obj, dict) else {}
    sensors = obj.get("sensors") if isinstance(obj, dict) else obj
    if sensors is None:
        raise ReproError(f"{str(p)!r} has no 'sensors' list; expected {{\"sensors\": [[row, col], ...]}}")
    try:
        arr = np.asarray(sensors, dtype=np.float64) if len(sensors) else np.zeros((0, 2))
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim != 2 or arr.shape[1] != 2:
        raise ReproError(f"'sensors' in {str(p)!r} must be a list of [row, col] pairs")
    if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
        raise ReproError(f"'sensors' in {str(p)!r} must be integer [row, col] pairs")
    return arr.astype(np.int64), meta
