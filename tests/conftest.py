"""Shared fixtures: small urban-like height maps, seeded; a read-only folder that also stops root."""

import contextlib
import errno
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from repro.base.isa import pin_cpu_isa

pin_cpu_isa()  # before any test module imports torch: the kernels' instruction set (repro.base.isa)


def blocky_map(size: int, seed: int, block: int = 4, density: float = 0.3) -> np.ndarray:
    """Rectangular buildings on a grid of ``block``-cell lots, heights U(0, 1) rounded to float32."""
    rng = np.random.default_rng(seed)
    n = -(-size // block)
    lots = rng.uniform(size=(n, n)) < density
    mask = lots.repeat(block, 0).repeat(block, 1)[:size, :size]
    # carve streets between lots so buildings stay separate
    mask[::block, :] = False
    mask[:, ::block] = False
    labels, nb = ndimage.label(mask)
    h = np.concatenate([[0.0], rng.uniform(0.05, 1, nb)]).astype(np.float32).astype(np.float64)
    return h[labels]


@pytest.fixture
def small_map():
    return blocky_map(24, seed=3)


@pytest.fixture
def map32():
    return blocky_map(32, seed=11)


@contextlib.contextmanager
def read_only_folder(folder: Path):
    """``folder`` read-only. root ignores permission bits, so for root every attempt to create
    something inside fails the way it would for anyone else (EACCES)."""
    os.chmod(folder, 0o555)
    real_open, real_mkdir = os.open, os.mkdir
    root = os.path.abspath(folder) + os.sep

    def inside(path):
        return os.path.abspath(os.fspath(path)).startswith(root)

    def fake_open(path, flags, mode=0o777, *, dir_fd=None):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and inside(path):
            raise PermissionError(errno.EACCES, "Permission denied", os.fspath(path))
        return real_open(path, flags, mode, dir_fd=dir_fd)

    def fake_mkdir(path, mode=0o777, *, dir_fd=None):
        if inside(path):
            raise PermissionError(errno.EACCES, "Permission denied", os.fspath(path))
        return real_mkdir(path, mode, dir_fd=dir_fd)

    try:
        if os.geteuid() == 0:
            os.open, os.mkdir = fake_open, fake_mkdir
        yield folder
    finally:
        os.open, os.mkdir = real_open, real_mkdir
        os.chmod(folder, 0o755)


GDAL_VIEWSHED = shutil.which("gdal_viewshed")


@pytest.fixture
def needs_gdal():
    """Skip without gdal_viewshed, except in CI, where its absence is a failure."""
    if GDAL_VIEWSHED is None:
        if os.environ.get("CI") == "true":
            pytest.fail("gdal_viewshed is missing in CI: .ci/run must install gdal-bin")
        pytest.skip("gdal_viewshed not installed (apt-get install gdal-bin); GDAL cross-check skipped")
