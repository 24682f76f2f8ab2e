"""Fuzzing the command lines with generated bad input (issue 7, deliverable 2).

Every ``repro`` command (map, import, viewshed, place, coverage, and the metric flags of a map
bundle) and every workflow command the
workflow's rules call (``repro study batch``, ``repro surrogate data | plus | train``,
``repro report index``) gets inputs with exactly one thing wrong: wrong shapes and dtypes, NaN,
inf, negative and huge values, empty, truncated and non-array files, malformed JSON and
manifests, missing or unreadable paths, outputs into missing or read-only folders. Each case
must end with exit code 2 and one line on stderr (argparse's usage block aside), no traceback,
and nothing new on disk: no output, no temporary file, no folder.

The cases run in-process (``main(argv)`` with stderr captured; argparse's ``SystemExit`` is the
exit code) so that hundreds fit in seconds; :func:`test_in_process_matches_real_processes` runs a
few as real processes to show that the harness sees what a shell sees. The last test checks and
prints how many bad inputs were tried.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import io
import json
import os
import pickle
import subprocess
import sys
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import read_only_folder
from repro.analyses import reporting as report
from repro.city import tiles as tiles_cli
from repro.interfaces import cli


def _entry(prog: str):
    """The command tree in-process, for the commands under ``prog`` (``repro study``: study ...)."""
    words = prog.split()[1:]
    return lambda argv: cli.main([*words, *argv])


PROGS = ("repro", "repro study", "repro surrogate", "repro report", "repro tiles")
ENTRY = {prog: _entry(prog) for prog in PROGS}
#: the same as real processes: python -m repro WORDS ...
MODULE = {prog: ["repro", *prog.split()[1:]] for prog in PROGS}
PLAIN_METHODS = ("greedy", "lazy", "stochastic", "parallel", "random")

TRIED: Counter = Counter()  # bad inputs tried, per entry point and command
FUZZ_TESTS = set()  # the fuzz tests that ran to the end (the count is checked when all did)
MIN_CASES = 900


def fuzz(n):
    return settings(max_examples=n, derandomize=True, deadline=None, database=None, print_blob=False,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                           HealthCheck.filter_too_much, HealthCheck.data_too_large])


# --------------------------------------------------------------------------------------------
# The harness
# --------------------------------------------------------------------------------------------

DIR = "<dir>"  # a file entry that is a folder


@dataclass
class Case:
    """One bad input: ``argv`` (``{d}`` is the case's folder), the files to lay out first (path ->
    bytes, or DIR), a folder to make read-only, what is wrong (for the report on failure), and
    files to make unreadable."""

    prog: str
    argv: list
    files: dict = field(default_factory=dict)
    read_only: str | None = None
    what: str = ""
    unreadable: tuple = ()  # files that cannot be read
    links: dict = field(default_factory=dict)  # link -> (target, "sym" | "hard"), made after the files


@contextlib.contextmanager
def unreadable(paths):
    """``paths`` cannot be read: mode 000 and, for root (whom that does not stop), every attempt to
    open one fails with EACCES."""
    import builtins

    real_builtin, real_io, real_os = builtins.open, io.open, os.open
    blocked = {os.path.abspath(p) for p in paths}

    def hit(f):
        return isinstance(f, (str, bytes, os.PathLike)) and os.path.abspath(os.fsdecode(os.fspath(f))) in blocked

    def fake_open(file, *args, **kwargs):
        if hit(file):
            raise PermissionError(errno.EACCES, "Permission denied", os.fsdecode(os.fspath(file)))
        return real_builtin(file, *args, **kwargs)

    def fake_os_open(path, flags, mode=0o777, *, dir_fd=None):
        if hit(path):
            raise PermissionError(errno.EACCES, "Permission denied", os.fsdecode(os.fspath(path)))
        return real_os(path, flags, mode, dir_fd=dir_fd)

    for p in paths:
        os.chmod(p, 0)
    try:
        if os.geteuid() == 0:
            builtins.open = io.open = fake_open
            os.open = fake_os_open
        yield
    finally:
        builtins.open, io.open, os.open = real_builtin, real_io, real_os
        for p in paths:
            os.chmod(p, 0o644)


def lay_out(case: Case, d: Path) -> list[str]:
    for rel, content in case.files.items():
        p = d / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if content is DIR or content == DIR:
            p.mkdir(exist_ok=True)
        else:
            p.write_bytes(content)
    for link, (target, kind) in case.links.items():
        (d / link).parent.mkdir(parents=True, exist_ok=True)
        if kind == "sym":
            (d / link).symlink_to(d / target)
        else:
            os.link(d / target, d / link)
    if case.read_only:
        (d / case.read_only).mkdir(parents=True, exist_ok=True)
    rel = os.path.relpath(d)
    return [a.replace("{d}", str(d)).replace("{rel}", rel) for a in case.argv]


def snapshot(d: Path) -> list[str]:
    """Every name under ``d`` with its content's digest: a file written over in place shows."""
    import hashlib

    def one(p: Path) -> str:
        name = str(p.relative_to(d))
        if p.is_symlink() or p.is_dir():
            return name + ("/" if p.is_dir() else " -> link")
        try:
            return f"{name} {hashlib.sha1(p.read_bytes()).hexdigest()[:12]}"
        except OSError:
            return f"{name} (unreadable)"
    return sorted(one(p) for p in d.rglob("*"))


def call(prog: str, argv: list[str]) -> tuple[int, str, str]:
    """Run an entry point in-process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = ENTRY[prog](argv)
        except SystemExit as e:  # argparse
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


def error_lines(stderr: str) -> list[str]:
    """stderr without argparse's usage block (``usage: ...`` and its indented continuation)."""
    lines = stderr.splitlines()
    if lines and lines[0].startswith("usage:"):
        i = 1
        while i < len(lines) and lines[i].startswith(" "):
            i += 1
        lines = lines[i:]
    return lines


def check_bad(case: Case, base: Path) -> str:
    """Run ``case`` in a fresh folder: exit 2, one error line, no traceback, nothing written."""
    d = Path(tempfile.mkdtemp(dir=base))
    argv = lay_out(case, d)
    before = snapshot(d)
    guard = read_only_folder(d / case.read_only) if case.read_only else contextlib.nullcontext()
    with guard, unreadable([d / p for p in case.unreadable]):
        rc, out, err = call(case.prog, argv)
    what = f"{case.what}: {case.prog} {argv}\nstdout: {out!r}\nstderr: {err!r}"
    assert "Traceback" not in err and "Traceback" not in out, what
    assert rc == 2, what
    lines = error_lines(err)
    assert len(lines) == 1 and lines[0].startswith(case.prog) and ": error: " in lines[0], what
    assert out == "", what
    assert snapshot(d) == before, what + f"\nleft behind: {sorted(set(snapshot(d)) - set(before))}"
    TRIED[f"{case.prog} {case.argv[0]}"] += 1
    return lines[0]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def kernel_signatures() -> int:
    """How many compiled signatures the numba kernels of the package have (in this process)."""
    import numba

    from repro.engine import objective as coverage
    from repro.placement import problem as placement
    from repro.engine import viewsheds as visibility

    return sum(len(f.signatures) for m in (visibility, coverage, placement) for f in vars(m).values()
               if isinstance(f, numba.core.registry.CPUDispatcher))


@pytest.fixture(scope="module", autouse=True)
def kernels_untouched():
    """No bad input may reach a numba kernel: every check comes before any work. (So the cases
    need no warm-up: a cold numba cache costs nothing here.) Checked when the module ends."""
    city_template()  # the library's own files, placed once (that compiles; the cases then must not)
    before = kernel_signatures()
    yield
    assert kernel_signatures() == before, "a bad input reached a numba kernel before it was rejected"


# --------------------------------------------------------------------------------------------
# Inputs: a good map, good files, and strategies for bad values and bad files
# --------------------------------------------------------------------------------------------


def base_map(m: int) -> np.ndarray:
    h = np.zeros((m, m))
    h[2:5, 2:5] = 0.6
    h[m - 3 :, 1:3] = 0.25
    return h


def npy(arr, allow_pickle=False) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=allow_pickle)
    return buf.getvalue()


def opts(d: dict) -> list[str]:
    """``--key=value`` for each item (the = form passes values such as ``-1`` or ``-x`` through)."""
    return [f"{k}={v}" for k, v in d.items() if v is not None]


TEXT = st.text(st.characters(min_codepoint=32, max_codepoint=0x2FF, blacklist_categories=("Cs",)), max_size=10)


def _float_ok(text, ok, float32=True) -> bool:
    try:
        v = float(text)
    except ValueError:
        return False
    return bool(np.isfinite(v)) and (not float32 or abs(v) <= 3.4e38) and ok(v)


def _int_ok(text, ok) -> bool:
    try:
        v = int(text)
    except ValueError:
        return False
    return ok(v)


SPECIAL = ["nan", "NaN", "inf", "-inf", "1e400", "-1e400", "", "abc", "1,2", "0x10", "1e", "--", " "]


def bad_float(ok, float32=True):
    """Text that is not a finite float (within float32's range) for which ``ok`` holds."""
    return st.one_of(
        st.sampled_from(SPECIAL),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.floats(min_value=-1e6, max_value=1e6).map(lambda v: f"{v:g}"),
        TEXT,
    ).filter(lambda t: not _float_ok(t, ok, float32))


def bad_int(ok):
    """Text that is not a whole number for which ``ok`` holds."""
    return st.one_of(
        st.sampled_from(SPECIAL + ["1.5", "2.0", "1e3", "10**3"]),
        st.integers(-(10**30), 10**30).map(str),
        st.integers(-5, 5000).map(str),
        TEXT,
    ).filter(lambda t: not _int_ok(t, ok))


def bad_choice(choices):
    return st.one_of(st.sampled_from(["", "X", "none", "Lazy", "sweep ", "auto2"]), TEXT).filter(
        lambda t: t not in choices)


HEIGHT_KINDS = ["shape", "dtype", "nan", "negative", "above-top", "full", "no-street", "empty-file", "cut",
                "random-bytes", "magic-junk", "huge-header", "npz", "pickle", "json", "dir", "missing",
                "through-file", "suffix", "unreadable"]


@st.composite
def bad_heights(draw, m, kinds=HEIGHT_KINDS):
    """(what, relative path, file content or None for no file) of a bad --heights."""
    kind = draw(st.sampled_from(kinds))
    good = base_map(m)
    r, c = draw(st.integers(0, m - 1)), draw(st.integers(0, m - 1))
    if kind == "shape":
        n = draw(st.integers(1, 10))
        shape = draw(st.sampled_from([(n,), (0,), (2, 2, n), (n, 3, 3), (1, n), (n, 1), (0, 0), (0, n), ()]))
        return kind, "h.npy", npy(np.zeros(shape))
    if kind == "dtype":
        arr = draw(st.sampled_from(["complex", "bool", "object", "str", "datetime", "timedelta", "struct"]))
        a = {"complex": good.astype(complex), "bool": good > 0, "object": good.astype(object),
             "str": good.astype(str), "datetime": np.zeros((m, m), "M8[s]"), "timedelta": np.zeros((m, m), "m8[s]"),
             "struct": np.zeros((m, m), dtype=[("h", "f8")])}[arr]
        return f"{kind} {arr}", "h.npy", npy(a, allow_pickle=True)
    if kind in ("nan", "negative", "above-top"):
        v = {"nan": st.sampled_from([np.nan, np.inf, -np.inf]),
             "negative": st.floats(max_value=-1e-300, min_value=-1e300),
             "above-top": st.floats(min_value=1.0, max_value=1e300, exclude_min=True)}[kind]
        h = good.copy()
        h[r, c] = draw(v)
        return kind, "h.npy", npy(h)
    if kind == "full":
        return kind, "h.npy", npy(np.ones((m, m)))
    if kind == "no-street":
        return kind, "h.npy", npy(np.full((m, m), draw(st.floats(1e-6, 1.0))))
    if kind == "empty-file":
        return kind, "h.npy", b""
    if kind == "cut":
        b = npy(good)
        return kind, "h.npy", b[: draw(st.integers(1, len(b) - 1))]
    if kind == "random-bytes":
        return kind, "h.npy", draw(st.binary(min_size=1, max_size=300))
    if kind == "magic-junk":
        return kind, "h.npy", b"\x93NUMPY" + draw(st.binary(max_size=200))
    if kind == "huge-header":
        shape = draw(st.sampled_from([(10**7, 10**7), (2**40, 2), (30000, 30000), (2**62, 4)]))
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
        return kind, "h.npy", buf.getvalue() + draw(st.binary(max_size=64))
    if kind == "npz":
        buf = io.BytesIO()
        np.savez(buf, heights=good)
        return kind, "h.npy", buf.getvalue()
    if kind == "pickle":
        return kind, "h.npy", pickle.dumps(good)
    if kind == "json":
        return kind, "h.npy", json.dumps(good.tolist()).encode()
    if kind == "dir":
        return kind, "h.npy", DIR
    if kind == "missing":
        return kind, "h.npy", None
    if kind == "through-file":
        return kind, "ok.npy/h.npy", None
    if kind == "unreadable":
        return kind, "h.npy", npy(good)
    return kind, draw(st.sampled_from(["h.png", "h.txt", "h", "h.npz", "h.NPY.json"])), npy(good)


OUT_KINDS = ["missing-folder", "is-folder", "parent-is-file", "read-only", "read-only-sub", "empty", "dot"]


def bad_out(kind: str, name: str) -> tuple[str, str | None]:
    """(an --out path, the folder to make read-only) that cannot be written."""
    return {
        "missing-folder": ("{d}/nope/" + name, None),
        "is-folder": ("{d}/out", None),
        "parent-is-file": ("{d}/ok.npy/" + name, None),
        "read-only": ("{d}/ro/" + name, "ro"),
        "read-only-sub": ("{d}/ro/sub/" + name, "ro"),
        "empty": ("", None),
        "dot": ("{d}/out/.", None),
    }[kind]


def with_heights(draw, case_files, args, m, kinds):
    what, rel, content = draw(bad_heights(m, kinds))
    if content is not None:
        case_files[rel] = content
    args["--heights"] = "{d}/" + rel
    return f"--heights {what}"


def blocked(case: Case) -> Case:
    """The case, with its --heights unreadable if that is what is wrong with it."""
    if case.what == "--heights unreadable":
        case.unreadable = ("h.npy",)
    return case


# --------------------------------------------------------------------------------------------
# repro map | viewshed | place | coverage
# --------------------------------------------------------------------------------------------


def _png(side: int) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    a = np.zeros((side, side), np.uint8)
    a[5:15, 5:15] = 255
    Image.fromarray(a).save(buf, format="PNG")
    return buf.getvalue()


def _size_ok(size, crop):
    if crop is None:
        return 16 <= size <= 1024
    return 2 <= size <= crop and crop % size == 0


@st.composite
def map_case(draw):
    files = {"ok.npy": npy(base_map(8)), "out": DIR}
    args = {"--size": "16", "--seed": "0", "--out": "{d}/out/m.npy"}
    which = draw(st.sampled_from(["size", "size-with-crop", "crop", "seed", "source", "masks", "out"]))
    ro = None
    if which == "size":
        args["--size"] = draw(bad_int(lambda v: _size_ok(v, None)))
    elif which == "size-with-crop":
        args["--crop-px"] = "64"
        args["--size"] = draw(bad_int(lambda v: _size_ok(v, 64)))
    elif which == "crop":
        args["--crop-px"] = draw(bad_int(lambda v: 32 <= v <= 2048 and v % 16 == 0))
    elif which == "seed":
        args["--seed"] = draw(bad_int(lambda v: v >= 0))
    elif which == "source":
        args["--source"] = draw(TEXT.filter(lambda t: t != "synthetic" and not t.startswith("masks:")))
    elif which == "masks":
        kind = draw(st.sampled_from(["empty", "missing", "no-masks", "not-image", "too-small", "unreadable"]))
        files.update({"masks": DIR, "masks/readme.txt": b"no masks here", "junk.png": b"\x89PNG not really",
                      "small.png": _png(40)})
        args["--source"] = {"empty": "masks:", "missing": "masks:{d}/nope", "no-masks": "masks:{d}/masks",
                            "not-image": "masks:{d}/junk.png", "too-small": "masks:{d}/small.png",
                            "unreadable": "masks:{d}/small.png"}[kind]
        args["--size"] = "32"  # a crop of 64 px: larger than small.png
        which = f"masks {kind}"
    else:
        kind = draw(st.sampled_from(OUT_KINDS))
        args["--out"], ro = bad_out(kind, "m.npy")
        which = f"out {kind}"
    return Case("repro", ["map", *opts(args)], files, ro, which, ("small.png",) if which == "masks unreadable" else ())


@st.composite
def viewshed_case(draw):
    m = draw(st.integers(8, 16))
    files = {"ok.npy": npy(base_map(m)), "out": DIR}
    args = {"--heights": "{d}/ok.npy", "--sensor": "0,0", "--out": "{d}/out/g.npy"}
    which = draw(st.sampled_from(["heights", "sensor", "sensor-text", "sensor-height", "top", "top-low", "model",
                                  "out"]))
    ro = None
    if which == "heights":  # a map with no street is a fine map for one sensor's viewshed
        which = with_heights(draw, files, args, m, [k for k in HEIGHT_KINDS if k != "no-street"])
    elif which == "sensor":
        big = st.integers(m, 10**12)
        r, c = draw(st.one_of(st.tuples(big, st.integers(0, m - 1)), st.tuples(st.integers(0, m - 1), big),
                              st.tuples(st.integers(-(10**6), -1), st.integers(-5, m - 1))))
        args["--sensor"] = f"{r},{c}"
    elif which == "sensor-text":
        args["--sensor"] = draw(st.one_of(st.sampled_from(["", "1", "1,2,3", "1.5,2", "a,b", ",", "0, x", "0;0"]),
                                          TEXT.filter(lambda t: t.count(",") != 1)))
    elif which == "sensor-height":
        args["--sensor-height"] = draw(bad_float(lambda v: v >= 0))
    elif which == "top":
        args["--top"] = draw(bad_float(lambda v: v > 0))
    elif which == "top-low":  # below the tallest building (0.6)
        args["--top"] = repr(draw(st.floats(min_value=1e-6, max_value=0.6, exclude_max=True)))
    elif which == "model":
        args["--model"] = draw(bad_choice(("sweep", "r3")))
    else:
        kind = draw(st.sampled_from(OUT_KINDS))
        args["--out"], ro = bad_out(kind, "g.npy")
        which = f"out {kind}"
    return blocked(Case("repro", ["viewshed", *opts(args)], files, ro, which))


def _weights_ok(t, k):
    try:
        w = [float(v) for v in t.split(",")]
    except ValueError:
        return False
    return len(w) == k and all(np.isfinite(v) and v >= 0 for v in w) and any(v > 0 for v in w)


@st.composite
def place_case(draw):
    m = draw(st.integers(8, 14))
    files = {"ok.npy": npy(base_map(m)), "out": DIR, "junk.pt": b"not a model", "res.json": b'{"sensors": []}',
             "adir.pt": DIR}
    args = {"--heights": "{d}/ok.npy", "--quiet": None, "--out": "{d}/out/r.json"}
    which = draw(st.sampled_from(["heights", "heights-anywhere", "k", "target", "eps", "weights", "max-sensors",
                                  "seed", "sensor-height", "top", "sample-eps", "memory", "max-table-gib", "method",
                                  "model", "gain", "device", "out"]))
    ro = None
    argv_extra = ["--quiet"]
    if which == "heights":
        which = with_heights(draw, files, args, m, HEIGHT_KINDS)
    elif which == "heights-anywhere":
        argv_extra.append("--anywhere")
        which = with_heights(draw, files, args, m, [k for k in HEIGHT_KINDS if k != "no-street"])
    elif which == "k":
        args["--k"] = draw(bad_int(lambda v: 1 <= v <= 100))
    elif which == "target":
        args["--target"] = draw(bad_float(lambda v: 0 < v <= 1))
    elif which == "eps":
        args["--eps"] = draw(bad_float(lambda v: 0 <= v < 1))
    elif which == "weights":
        args["--weights"] = draw(st.one_of(
            st.lists(st.floats(0, 2).map(lambda v: f"{v:g}"), min_size=0, max_size=6).map(",".join),
            st.lists(st.sampled_from(["1", "0.5", "nan", "inf", "-1", "", "x", "0"]), min_size=1, max_size=4).map(
                ",".join),
            TEXT).filter(lambda t: not _weights_ok(t, 3)))
    elif which == "max-sensors":
        args["--max-sensors"] = draw(bad_int(lambda v: v >= 1))
    elif which == "seed":
        args["--seed"] = draw(bad_int(lambda v: v >= 0))
    elif which == "sensor-height":
        args["--sensor-height"] = draw(bad_float(lambda v: v >= 0))
    elif which == "top":
        args["--top"] = draw(bad_float(lambda v: v >= 0.6))  # below 0.6: the buildings stick out
    elif which == "sample-eps":
        args["--method"] = "stochastic"
        args["--sample-eps"] = draw(bad_float(lambda v: 0 < v < 1))
    elif which == "memory":
        args["--memory"] = draw(bad_choice(("auto", "table", "streamed")))
    elif which == "max-table-gib":
        args["--max-table-gib"] = draw(bad_float(lambda v: v >= 0, float32=False))
    elif which == "method":
        args["--method"] = draw(bad_choice(PLAIN_METHODS + ("surrogate",)) | st.just("surrogate"))
    elif which == "model":
        kind = draw(st.sampled_from(["junk", "json", "npy", "folder", "missing", "no-surrogate"]))
        args["--model"] = {"junk": "{d}/junk.pt", "json": "{d}/res.json", "npy": "{d}/ok.npy", "folder": "{d}/adir.pt",
                           "missing": "{d}/nope.pt", "no-surrogate": "{d}/junk.pt"}[kind]
        args["--device"] = "cpu"
        if kind != "no-surrogate":
            args["--method"] = "surrogate"
        which = f"model {kind}"
    elif which == "gain":
        args["--gain"] = draw(bad_choice(("auto", "G", "V")))
    elif which == "device":
        args["--device"] = draw(TEXT.filter(lambda t: t not in ("auto", "cpu") and not t.startswith("cuda")))
    else:
        kind = draw(st.sampled_from(OUT_KINDS))
        args["--out"], ro = bad_out(kind, "r.json")
        which = f"out {kind}"
    args.pop("--quiet")
    return blocked(Case("repro", ["place", *opts(args), *argv_extra], files, ro, which))


def _json_bad(text: str) -> bool:
    try:
        json.loads(text)
    except (ValueError, RecursionError):
        return True
    return False


BAD_K = st.one_of(st.sampled_from(["3", [3], True, None, 2.5, float("nan"), float("inf"), 0, -1, 101, 10**30,
                                   {}]),
                  st.integers(max_value=0), st.integers(min_value=101))
BAD_WEIGHTS = st.one_of(
    st.sampled_from(["1,0.5,0.25", 1, None, {}, [], True]),
    st.lists(st.one_of(st.floats(0, 1), st.sampled_from([float("nan"), float("inf"), -1, "1", None, True, [1]])),
             min_size=1, max_size=3).filter(
        lambda w: not all(isinstance(v, float) and np.isfinite(v) and v >= 0 for v in w)),
)
BAD_TOP = st.one_of(st.sampled_from(["1", None, True, [1], float("nan"), float("inf"), 0, -1]),
                    st.floats(max_value=0.6, exclude_max=True, allow_nan=False))
BAD_SH = st.one_of(st.sampled_from(["0", None, True, [0], float("nan"), float("inf")]),
                   st.floats(max_value=-1e-300, allow_nan=False))
BAD_CAND = st.one_of(st.sampled_from([None, 1, ["street"], True]), TEXT).filter(
    lambda v: v not in ("street", "anywhere"))


@st.composite
def bad_sensors_file(draw, m):
    """(what, file content) of a sensors file that is bad for the map (street sensors)."""
    kind = draw(st.sampled_from(["not-json", "truncated", "deep", "bad-utf8", "empty", "not-pairs", "pair-shape",
                                 "pair-type", "off-map", "on-building", "parameters", "parameters-type",
                                 "weights-for-k", "no-sensors"]))
    good = {"sensors": [[0, 0], [m - 1, m - 1]], "parameters": {"k": 3, "weights": [1, 0.5, 0.25]}}
    enc = lambda o: json.dumps(o).encode()  # noqa: E731 - NaN and Infinity are written as JSON's extension
    if kind == "not-json":
        return kind, draw(TEXT.filter(_json_bad)).encode()
    if kind == "truncated":
        t = json.dumps(good)
        return kind, t[: draw(st.integers(0, len(t) - 1))].encode()
    if kind == "deep":
        return kind, (draw(st.sampled_from(["[", "{\"a\":"])) * draw(st.integers(3000, 200000))).encode()
    if kind == "bad-utf8":
        return kind, b"\xff\xfe" + draw(st.binary(max_size=50))
    if kind == "empty":
        return kind, b""
    if kind == "not-pairs":
        v = draw(st.sampled_from([5, "abc", {"a": 1}, True, 1.5, [1, 2]]))
        return kind, enc(v if draw(st.booleans()) and not isinstance(v, list) else {"sensors": v})
    if kind == "pair-shape":
        return kind, enc({"sensors": [[0, 0], draw(st.sampled_from([[0], [0, 0, 0], [], [[0, 0]], 0]))]})
    if kind == "pair-type":
        v = draw(st.sampled_from([1.5, "1", True, None, float("nan"), float("inf"), 1e30, 10**30, [0], {}]))
        return kind, enc({"sensors": [[0, 0], [v, 0] if draw(st.booleans()) else [0, v]]})
    if kind == "off-map":
        big = st.integers(m, 10**15)
        rc = draw(st.one_of(st.tuples(big, st.integers(0, m - 1)), st.tuples(st.integers(0, m - 1), big),
                            st.tuples(st.integers(-(10**6), -1), st.integers(0, m - 1))))
        return kind, enc({"sensors": [[0, 0], list(rc)]})
    if kind == "on-building":
        return kind, enc({"sensors": [[0, 0], [draw(st.integers(2, 4)), draw(st.integers(2, 4))]]})
    if kind == "parameters":
        key = draw(st.sampled_from(["k", "weights", "top", "sensor_height", "candidates"]))
        val = draw({"k": BAD_K, "weights": BAD_WEIGHTS, "top": BAD_TOP, "sensor_height": BAD_SH,
                    "candidates": BAD_CAND}[key])
        params = {} if key in ("k", "weights") else dict(good["parameters"])
        params[key] = val
        return f"parameters.{key}", enc({"sensors": good["sensors"], "parameters": params})
    if kind == "parameters-type":
        return kind, enc({"sensors": good["sensors"], "parameters": draw(st.sampled_from([[], "k=3", 3, True]))})
    if kind == "weights-for-k":
        return kind, enc({"sensors": good["sensors"], "parameters": {"k": 3, "weights": [1.0] * draw(
            st.sampled_from([1, 2, 4, 5]))}})
    return kind, enc(draw(st.sampled_from([{"other": []}, None, {"sensors": None}])))


@st.composite
def coverage_case(draw):
    m = draw(st.integers(8, 14))
    files = {"ok.npy": npy(base_map(m)), "good.json": json.dumps({"sensors": [[0, 0], [m - 1, 0]]}).encode(),
             "adir.json": DIR}
    args = {"--heights": "{d}/ok.npy", "--sensors": "{d}/good.json"}
    extra = []
    which = draw(st.sampled_from(["heights", "heights-anywhere", "sensors", "sensors-path", "k", "weights", "top",
                                  "sensor-height"]))
    if which == "heights":
        which = with_heights(draw, files, args, m, HEIGHT_KINDS)
    elif which == "heights-anywhere":
        extra.append("--anywhere")
        which = with_heights(draw, files, args, m, [k for k in HEIGHT_KINDS if k != "no-street"])
    elif which == "sensors":
        what, content = draw(bad_sensors_file(m))
        files["s.json"] = content
        args["--sensors"] = "{d}/s.json"
        which = f"--sensors {what}"
    elif which == "sensors-path":
        args["--sensors"] = draw(st.sampled_from(["{d}/nope.json", "{d}/adir.json", "{d}/ok.npy/s.json", "{d}/ok.npy",
                                                  "unreadable"]))
        if args["--sensors"] == "unreadable":
            args["--sensors"], which = "{d}/good.json", "--sensors unreadable"
    elif which == "k":
        args["--k"] = draw(bad_int(lambda v: 1 <= v <= 100))
    elif which == "weights":
        args["--weights"] = draw(st.one_of(
            st.lists(st.floats(0, 2).map(lambda v: f"{v:g}"), min_size=0, max_size=6).map(",".join),
            st.lists(st.sampled_from(["1", "nan", "-inf", "-0.5", "", "w"]), min_size=1, max_size=4).map(",".join),
            TEXT).filter(lambda t: not _weights_ok(t, 3)))
    elif which == "top":
        args["--top"] = draw(bad_float(lambda v: v >= 0.6))
    else:
        args["--sensor-height"] = draw(bad_float(lambda v: v >= 0))
    case = blocked(Case("repro", ["coverage", *opts(args), *extra], files, None, which))
    if which == "--sensors unreadable":
        case.unreadable = ("good.json",)
    return case


@fuzz(60)
@given(case=map_case())
def test_fuzz_map(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("map")


@fuzz(70)
@given(case=viewshed_case())
def test_fuzz_viewshed(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("viewshed")


@fuzz(90)
@given(case=place_case())
def test_fuzz_place(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("place")


@fuzz(90)
@given(case=coverage_case())
def test_fuzz_coverage(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("coverage")


# --------------------------------------------------------------------------------------------
# repro import, and the metric flags of a map bundle
# --------------------------------------------------------------------------------------------

# one building near Helsinki (lon/lat), with a height property: a footprint file that imports
GOOD_FP = json.dumps({"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {"h": 12.0},
    "geometry": {"type": "Polygon", "coordinates": [[[24.9400, 60.1650], [24.9405, 60.1650], [24.9405, 60.1653],
                                                    [24.9400, 60.1653], [24.9400, 60.1650]]]}}]}).encode()


def _bbox_ok(text) -> bool:
    try:
        w, s_, e, n = (float(v) for v in text.split(","))
    except ValueError:
        return False
    return all(np.isfinite(v) for v in (w, s_, e, n)) and -180 <= w < e <= 180 and -90 <= s_ < n <= 90


@st.composite
def import_case(draw):
    files = {"fp.geojson": GOOD_FP, "adir": DIR, "junk.tif": draw(st.binary(max_size=64)),
             "junk.pbf": draw(st.binary(max_size=64)), "junk.geojson": draw(st.binary(max_size=64))}
    args = {"--out": "{d}/city.npy"}
    src = "{d}/fp.geojson"
    which = draw(st.sampled_from(["bbox", "bbox-outside", "cell", "cell-huge", "source", "column", "storey",
                                  "default-height", "top", "crs", "out", "out-ext", "dtm"]))
    if which == "bbox":
        args["--bbox"] = draw(st.one_of(TEXT, st.lists(st.floats(-400, 400).map(lambda v: f"{v:g}"), min_size=0,
                                                       max_size=6).map(",".join)).filter(lambda t: not _bbox_ok(t)))
    elif which == "bbox-outside":
        w = draw(st.floats(-170, 20))
        s_ = draw(st.floats(-80, 50))
        args["--bbox"] = f"{w:.4f},{s_:.4f},{w + 1:.4f},{s_ + 1:.4f}"
    elif which == "cell":
        args["--cell-m"] = draw(bad_float(lambda v: v > 0))
    elif which == "cell-huge":
        args["--cell-m"] = draw(st.sampled_from(["0.0001", "1e-5", "0.00003"]))
    elif which == "source":
        src = draw(st.sampled_from(["{d}/nope.pbf", "{d}/adir", "{d}/junk.tif", "{d}/junk.pbf", "{d}/junk.geojson",
                                    "{d}/fp.txt", "bundled:", "bundled:nowhere"]))
        if src == "{d}/fp.txt":
            files["fp.txt"] = GOOD_FP
    elif which == "column":
        args["--height-column"] = draw(st.sampled_from(["height", "H", "", "geometry2", "levels"]))
    elif which == "storey":
        args["--storey-m"] = draw(bad_float(lambda v: v > 0))
    elif which == "default-height":
        args["--default-height-m"] = draw(bad_float(lambda v: v > 0))
    elif which == "top":
        args["--top-m"] = draw(bad_float(lambda v: v > 0))
    elif which == "crs":
        args["--crs"] = draw(st.sampled_from(["EPSG:4326", "EPSG:99999999", "nonsense", "EPSG:3857", "+proj=longlat"]))
    elif which == "out":
        args["--out"] = draw(st.sampled_from(["{d}/missing/city.npy", "{d}/adir", "{d}/ro/city.npy", ""]))
    elif which == "out-ext":
        args["--out"] = draw(st.sampled_from(["{d}/city.tif", "{d}/city", "{d}/city.json"]))
    else:
        files["a.tif"] = b""
        args["--dtm"] = "{d}/a.tif"
    ro = "ro" if args["--out"] == "{d}/ro/city.npy" else None
    return Case("repro", ["import", src, *opts(args)], files, ro, which)


@st.composite
def metric_flag_case(draw):
    """A map bundle, and one metric flag wrong (or a metric flag on a plain map, or a domain flag
    on a metric one)."""
    t = city_template()
    side = json.loads(t["city.json"])
    files = {"city.npy": t["city.npy"], "city.json": t["city.json"], "plain.npy": npy(base_map(12))}
    cmd = draw(st.sampled_from(["place", "coverage", "viewshed"]))
    args = {"--heights": "{d}/city.npy"}
    which = draw(st.sampled_from(["mount", "top", "plain", "domain", "sidecar-shape", "sidecar-junk", "top-low",
                                  "range", "range-m", "range-both"]))
    if which == "range":
        args["--max-range"] = draw(bad_float(lambda v: v > 0, float32=False))
    elif which == "range-m":
        args["--max-range-m"] = draw(bad_float(lambda v: v > 0, float32=False))
    elif which == "range-both":
        args["--max-range"], args["--max-range-m"] = "5", "10"
    elif which == "mount":
        args["--mount-m"] = draw(bad_float(lambda v: v >= 0))
    elif which == "top":
        args["--top-m"] = draw(bad_float(lambda v: v > 0))
    elif which == "plain":
        args["--heights"] = "{d}/plain.npy"
        args[draw(st.sampled_from(["--mount-m", "--top-m"]))] = "4"
    elif which == "domain":
        args[draw(st.sampled_from(["--top", "--sensor-height"]))] = "0.5"
    elif which == "sidecar-shape":
        side["shape"] = [draw(st.integers(1, 30)), 13]
        files["city.json"] = json.dumps(side).encode()
    elif which == "sidecar-junk":
        key = draw(st.sampled_from(["cell_m", "top_m", "transform", "shape"]))
        # (a transform of None with a crs_wkt is refused too: a georeferenced map has both)
        side[key] = draw(st.sampled_from([None, -1, 0, "x", [1, 2], float("nan")]))
        files["city.json"] = json.dumps(side).encode()
    else:  # a top below the buildings (6 m here) clips them, which is exact only for sensors below it
        args["--top-m"], args["--mount-m"] = "1", "5"
    tail = {"place": ["--out", "{d}/r.json"], "coverage": [], "viewshed": ["--sensor", "0,0", "--out", "{d}/g.npy"]}
    return Case("repro", [cmd, *opts(args), *tail[cmd]], files, None, f"{cmd} {which}")


@st.composite
def constraint_case(draw):
    """repro place / coverage with one constraint wrong (issue 14): masks of another shape, empty,
    junk or not 0/1; fixed sensors off the map, on a building, junk or none; a budget below the
    fixed sensors; --candidates with --anywhere; a mount per kind of place that is not one."""
    h = base_map(12)
    good = np.zeros((12, 12), dtype=bool)
    good[6:9, 6:9] = True
    files = {"m.npy": npy(h), "good.npy": npy(good), "fx.npy": npy(np.array([[0, 0], [11, 11]])), "adir": DIR}
    cmd = draw(st.sampled_from(["place", "coverage"]))
    args = {"--heights": "{d}/m.npy"}
    flags = ["candidates", "region"] if cmd == "coverage" else ["candidates", "region", "fixed", "budget", "both",
                                                                 "mount"]
    which = draw(st.sampled_from(flags))
    if which in ("candidates", "region"):
        bad = draw(st.sampled_from(["shape", "empty", "values", "nan", "3d", "junk", "missing", "dir", "ext",
                                    "vector-plain"]))
        arr = {"shape": np.ones((12, 11), dtype=bool), "empty": np.zeros((12, 12), dtype=bool),
               "values": np.full((12, 12), 2.0), "nan": np.full((12, 12), np.nan),
               "3d": np.ones((2, 12, 12), dtype=bool)}.get(bad)
        path = {"missing": "{d}/nope.npy", "dir": "{d}/adir", "ext": "{d}/mask.png",
                "vector-plain": "{d}/mask.geojson"}.get(bad, "{d}/mask.npy")
        if arr is not None:
            files["mask.npy"] = npy(arr)
        elif bad == "junk":
            files["mask.npy"] = draw(st.binary(max_size=40))
        elif bad == "ext":
            files["mask.png"] = b"png"
        elif bad == "vector-plain":
            files["mask.geojson"] = GOOD_FP
        args[f"--{which}"] = path
        which = f"{which} {bad}"
    elif which == "fixed":
        bad = draw(st.sampled_from(["off", "negative", "building", "none", "junk", "csv-cols", "csv-xy", "float"]))
        content = {"off": npy(np.array([[0, 0], [12, 3]])), "negative": npy(np.array([[-1, 0]])),
                   "building": npy(np.array([[3, 3]])), "none": npy(np.zeros((0, 2), dtype=np.int64)),
                   "float": npy(np.array([[1.5, 2.0]]))}
        if bad in content:
            files["f.npy"] = content[bad]
            args["--fixed"] = "{d}/f.npy"
        elif bad == "junk":
            files["f.json"] = draw(st.binary(max_size=40))
            args["--fixed"] = "{d}/f.json"
        else:
            files["f.csv"] = b"a,b\n1,2\n" if bad == "csv-cols" else b"x,y\n1,2\n"
            args["--fixed"] = "{d}/f.csv"
        which = f"fixed {bad}"
    elif which == "budget":
        args["--fixed"] = "{d}/fx.npy"
        args["--budget"] = draw(st.one_of(st.sampled_from(["0", "1", "-1", "1.5", "x", "nan", ""]),
                                          st.integers(-5, 1).map(str)))
    elif which == "both":
        args["--candidates"] = "{d}/good.npy"
        args["--anywhere"] = None
    else:
        args["--sensor-height"] = draw(st.sampled_from(["pole=1", "street=-1", "street=1,street=2", "roof=x",
                                                        "street=1,", "=1", "street=nan", "roof=inf"]))
    argv = [cmd, *opts(args)]
    if which == "both":
        argv.append("--anywhere")
    tail = {"place": ["--out", "{d}/r.json"], "coverage": []}
    return Case("repro", argv + tail[cmd], files, None, f"{cmd} {which}")


@fuzz(60)
@given(case=constraint_case())
def test_fuzz_constraints(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("constraints")


@fuzz(60)
@given(case=import_case())
def test_fuzz_import(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("import")


@fuzz(50)
@given(case=metric_flag_case())
def test_fuzz_metric_flags(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("metric")


# --------------------------------------------------------------------------------------------
# repro study batch
# --------------------------------------------------------------------------------------------


def _items(text):
    out = [v.strip() for v in text.split(",")]
    return None if text.strip() and not all(out) else [v for v in out if v]


def _methods_ok(text, empty_ok):
    items = _items(text)
    return items is not None and (empty_ok or items) and all(v in PLAIN_METHODS for v in items)


def _seeds_ok(text, empty_ok):
    items = _items(text)
    return items is not None and (empty_ok or items) and all(_int_ok(v, lambda s: s >= 0) for v in items)


def _thresholds_ok(text):
    items = _items(text)
    return items is not None and all(_float_ok(v, lambda t: 0 < t <= 1) for v in items)


LIST_TEXT = st.text(st.sampled_from("lazyrndomgpstich,:- 0123456789.x"), max_size=14)


@st.composite
def study_case(draw):
    files = {"out": DIR, "afile": b"x", "adir.pt": DIR}
    args = {"--batch": "0", "--n-batches": "1", "--n-maps": "2", "--size": "16", "--crop-px": "32",
            "--methods": "lazy", "--summary": "{d}/out/s.parquet", "--traces": "{d}/out/t.parquet"}
    which = draw(st.sampled_from(["batch", "batch-range", "n-batches", "n-maps", "map-seed", "size", "crop-px",
                                  "source", "methods", "seeds", "spread-methods", "spread-seeds", "where", "k", "eps",
                                  "target", "thresholds", "max-sensors", "models", "table", "outputs"]))
    ro = None
    if which == "batch":
        args["--batch"] = draw(bad_int(lambda v: v >= 0))
    elif which == "batch-range":
        n = draw(st.integers(1, 5))
        args["--n-batches"], args["--batch"] = str(n), str(draw(st.integers(n, 10**6)))
    elif which in ("n-batches", "n-maps"):
        args[f"--{which}"] = draw(bad_int(lambda v: v >= 1))
    elif which == "map-seed":
        args["--map-seed"] = draw(bad_int(lambda v: v >= 0))
    elif which == "size":
        args["--size"] = draw(bad_int(lambda v: _size_ok(v, 32)))
    elif which == "crop-px":
        args["--crop-px"] = draw(bad_int(lambda v: 32 <= v <= 2048 and v % 16 == 0))
    elif which == "source":
        args["--source"] = draw(st.one_of(st.sampled_from(["masks:", "masks:{d}/nope", "osm"]),
                                          TEXT.filter(lambda t: t != "synthetic" and not t.startswith("masks:"))))
    elif which in ("methods", "spread-methods"):
        args[f"--{which}"] = draw(st.one_of(st.sampled_from(["surrogate", "surrogate:nn", "lazy,,random", ",", "Lazy"]),
                                            LIST_TEXT).filter(lambda t: not _methods_ok(t, which != "methods")))
    elif which in ("seeds", "spread-seeds"):
        args[f"--{which}"] = draw(st.one_of(st.sampled_from(["-1", "a", "1,,2", "1.5", "0,-3"]), LIST_TEXT).filter(
            lambda t: not _seeds_ok(t, which != "seeds")))
    elif which == "where":
        args["--where"] = draw(bad_choice(("street", "anywhere")))
    elif which == "k":
        args["--k"] = draw(bad_int(lambda v: 1 <= v <= 100))
    elif which == "eps":
        args["--eps"] = draw(bad_float(lambda v: 0 <= v < 1))
    elif which == "target":
        args["--target"] = draw(bad_float(lambda v: 0 < v <= 1))
    elif which == "thresholds":
        args["--thresholds"] = draw(st.one_of(st.sampled_from(["0", "1.5", "nan", "0.7,,0.9", "-0.1", "x"]),
                                              LIST_TEXT).filter(lambda t: not _thresholds_ok(t)))
    elif which == "max-sensors":
        args["--max-sensors"] = draw(bad_int(lambda v: v >= 1))
    elif which == "models":
        args["--methods"] = "lazy,surrogate:nn"
        args["--models"] = draw(st.sampled_from(["nn", "=x", "nn=", "nn={d}/nope.pt", "nn={d}/adir.pt", "other=x.pt",
                                                 ","]))
    elif which == "table":
        args["--table"] = draw(bad_choice(("auto", "no")))
    else:
        kind = draw(st.sampled_from(["same", "summary-dir", "traces-parent-file", "read-only", "read-only-sub",
                                     "empty"]))
        if kind == "same":
            args["--traces"] = args["--summary"]
        elif kind == "summary-dir":
            args["--summary"] = "{d}/out"
        elif kind == "traces-parent-file":
            args["--traces"] = "{d}/afile/t.parquet"
        elif kind == "empty":
            args[draw(st.sampled_from(["--summary", "--traces"]))] = ""
        else:
            key = draw(st.sampled_from(["--summary", "--traces"]))
            args[key], ro = bad_out(kind, "x.parquet")
        which = f"outputs {kind}"
    return Case("repro study", ["batch", *opts(args)], files, ro, which)


@fuzz(60)
@given(case=study_case())
def test_fuzz_study_batch(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("study")


# --------------------------------------------------------------------------------------------
# repro surrogate data | plus | train
# --------------------------------------------------------------------------------------------


def manifest(name, seeds, eps=0.0, size=16, complete=True, with_files=False):
    """(manifest dict, chunk files) of a small dataset; the files hold arrays of the right shapes."""
    chunks, files = [], {}
    for i, s in enumerate(seeds):
        fs = {}
        for key, arr in (("x", np.zeros((2, 4, size, size), np.float32)),
                         ("y", np.zeros((2, 4, size, size), np.float32)),
                         ("mask", np.zeros((2, size, size), np.uint8))):
            rel = f"map{i:05d}.{key}.npy"
            b = npy(arr)
            if with_files:
                files[rel] = b
            fs[key] = {"path": rel, "sha256": "0" * 64, "bytes": len(b)}
        chunks.append({"map": i, "map_seed": s, "split": "val" if i == 0 else "train", "n": 2, "files": fs})
    params = {"eps": eps, "n_maps": len(seeds), "map_seed": seeds[0], "size": size, "crop_px": 2 * size,
              "source": "synthetic", "val_fraction": 0.15, "split_seed": 0, "k": 3, "target": 0.5,
              "max_sensors": 5, "label_weights": [1.0, 0.5, 0.25], "where": "street"}
    return {"format": 1, "name": name, "kind": "greedy", "params": params, "chunks": chunks,
            "complete": complete}, files


MANIFEST_KINDS = ["missing", "no-manifest", "not-json", "truncated", "not-object", "format", "drop-key",
                  "key-type", "chunk", "skipped", "bad-utf8", "manifest-is-folder", "unreadable"]


@st.composite
def bad_manifest(draw, folder, good):
    """Files (relative to the case folder) of a dataset at ``folder`` whose manifest is bad."""
    data, chunk_files = good
    kind = draw(st.sampled_from(MANIFEST_KINDS))
    files = {f"{folder}/{k}": v for k, v in chunk_files.items()}
    mp = f"{folder}/manifest.json"
    data = json.loads(json.dumps(data))
    if kind == "missing":
        return kind, {}
    if kind == "unreadable":  # the caller makes the manifest unreadable
        return kind, {**files, mp: json.dumps(data).encode()}
    if kind == "no-manifest":
        return kind, {folder: DIR}
    if kind == "manifest-is-folder":
        return kind, {mp: DIR}
    if kind == "not-json":
        return kind, {**files, mp: draw(TEXT.filter(_json_bad)).encode()}
    if kind == "truncated":
        t = json.dumps(data)
        return kind, {**files, mp: t[: draw(st.integers(0, len(t) - 1))].encode()}
    if kind == "bad-utf8":
        return kind, {**files, mp: b"\xff\xfe\x00" + draw(st.binary(max_size=30))}
    if kind == "not-object":
        return kind, {**files, mp: json.dumps(draw(st.sampled_from([[], [data], 1, "x", None]))).encode()}
    if kind == "format":
        data["format"] = draw(st.one_of(st.sampled_from([None, "1", 2, 0, [1], True]), st.integers(2, 10**9)))
        if data["format"] is None:
            del data["format"]
    elif kind == "drop-key":
        del data[draw(st.sampled_from(["name", "params", "chunks"]))]
    elif kind == "key-type":
        key = draw(st.sampled_from(["name", "params", "chunks"]))
        data[key] = draw(st.sampled_from([3, None, [], "x", {}]).filter(
            lambda v: not (key == "name" and isinstance(v, str)) and not (key == "params" and isinstance(v, dict))
            and not (key == "chunks" and isinstance(v, list))))
    elif kind == "chunk":
        c = data["chunks"][draw(st.integers(0, len(data["chunks"]) - 1))]
        what = draw(st.sampled_from(["drop", "split", "n", "files", "file-entry", "indices", "not-dict", "map"]))
        if what == "drop":
            del c[draw(st.sampled_from(["map_seed", "split", "n", "files"]))]
        elif what == "split":
            c["split"] = draw(st.sampled_from(["test", "", None, 1, "Train"]))
        elif what == "n":
            c["n"] = draw(st.sampled_from([-1, "2", None, 1.5, True]))
        elif what == "files":
            del c["files"][draw(st.sampled_from(["x", "y", "mask"]))]
        elif what == "file-entry":
            f = c["files"][draw(st.sampled_from(["x", "y", "mask"]))]
            key = draw(st.sampled_from(["path", "sha256", "bytes"]))
            f[key] = draw(st.sampled_from([None, 3, [], -1, "12"]).filter(
                lambda v: not (key == "bytes" and isinstance(v, int) and v >= 0)
                and not (key != "bytes" and isinstance(v, str))))
        elif what == "indices":
            c["indices"] = draw(st.sampled_from([[5], [-1], "0", [0.5], [True, 1]]))
        elif what == "map":
            c["map"] = draw(st.sampled_from([None, "0", -1, 1.5]))
        else:
            data["chunks"][0] = draw(st.sampled_from([[], 1, "chunk", None]))
        kind = f"chunk {what}"
    else:
        data["skipped"] = draw(st.sampled_from([{}, 1, [1], [{"why": "x"}], [{"map": "0"}]]))
    return kind, {**files, mp: json.dumps(data).encode()}


@st.composite
def data_case(draw):
    files = {"out": DIR, "afile": b"x"}
    args = {"--out": "{d}/out/ds", "--name": "d0", "--eps": "0", "--n-maps": "2", "--map-seed": "0",
            "--size": "16", "--crop-px": "32", "--target": "0.5", "--max-sensors": "5"}
    which = draw(st.sampled_from(["eps", "n-maps", "map-seed", "size", "crop-px", "source", "val-fraction",
                                  "split-seed", "target", "max-sensors", "out", "existing"]))
    ro, unread = None, ()
    if which == "eps":
        args["--eps"] = draw(bad_float(lambda v: 0 <= v < 1))
    elif which == "n-maps":
        args["--n-maps"] = draw(bad_int(lambda v: v >= 2))
    elif which in ("map-seed", "split-seed"):
        args[f"--{which}"] = draw(bad_int(lambda v: v >= 0))
    elif which == "size":
        args["--size"] = draw(bad_int(lambda v: _size_ok(v, 32)))
    elif which == "crop-px":
        args["--crop-px"] = draw(bad_int(lambda v: 32 <= v <= 2048 and v % 16 == 0))
    elif which == "source":
        args["--source"] = draw(st.one_of(st.sampled_from(["masks:", "osm"]),
                                          TEXT.filter(lambda t: t != "synthetic" and not t.startswith("masks:"))))
    elif which == "val-fraction":
        args["--val-fraction"] = draw(bad_float(lambda v: 0 < v < 1))
    elif which == "target":
        args["--target"] = draw(bad_float(lambda v: 0 < v <= 1))
    elif which == "max-sensors":
        args["--max-sensors"] = draw(bad_int(lambda v: v >= 1))
    elif which == "out":
        kind = draw(st.sampled_from(["is-file", "read-only", "read-only-sub", "empty", "through-file"]))
        args["--out"], ro = {"is-file": ("{d}/afile", None), "read-only": ("{d}/ro", "ro"),
                             "read-only-sub": ("{d}/ro/ds", "ro"), "empty": ("", None),
                             "through-file": ("{d}/afile/ds", None)}[kind]
        which = f"out {kind}"
    else:  # a dataset folder already there, with a bad manifest or one of another setup
        kind = draw(st.sampled_from(["bad", "other-params"]))
        if kind == "bad":
            what, mfiles = draw(bad_manifest("out/ds", manifest("d0", [0, 1])))
            if what in ("missing", "no-manifest"):  # nothing to resume: not a bad input
                what, mfiles = "not-object", {"out/ds/manifest.json": b"[]"}
            files.update(mfiles)
            if what == "unreadable":
                unread = ("out/ds/manifest.json",)
            which = f"existing {what}"
        else:
            data, _ = manifest("d0", [0, 1])
            data["params"]["eps"] = draw(st.sampled_from([0.5, 0.1]))
            files["out/ds/manifest.json"] = json.dumps(data).encode()
            which = "existing other-params"
    return Case("repro surrogate", ["data", *opts(args)], files, ro, which, unread)


@st.composite
def plus_case(draw):
    files = {"out": DIR, "afile": b"x"}
    d0, deps = manifest("d0", [0, 1]), manifest("deps", [100, 101], eps=0.05)
    args = {"--out": "{d}/out/dplus", "--d0": "{d}/d0", "--deps": "{d}/deps"}
    which = draw(st.sampled_from(["d0", "deps", "fraction", "seed", "out", "shared", "differ", "incomplete",
                                  "not-a-manifest"]))
    ro, unread = None, ()
    good = {"d0": d0, "deps": deps}
    if which in ("d0", "deps"):
        what, mfiles = draw(bad_manifest(which, good[which]))
        files.update(mfiles)
        other = "deps" if which == "d0" else "d0"
        files[f"{other}/manifest.json"] = json.dumps(good[other][0]).encode()
        if what == "unreadable":
            unread = (f"{which}/manifest.json",)
        which = f"--{which} {what}"
    else:
        if which == "shared":
            deps = manifest("deps", [1, 101], eps=0.05)
        elif which == "differ":
            deps = manifest("deps", [100, 101], eps=0.05, size=draw(st.sampled_from([32, 64])))
        elif which == "incomplete":
            d0 = manifest("d0", [0, 1], complete=False)
        files["d0/manifest.json"] = json.dumps(d0[0]).encode()
        files["deps/manifest.json"] = json.dumps(deps[0]).encode()
        if which == "fraction":
            args["--fraction"] = draw(bad_float(lambda v: 0 <= v <= 1))
        elif which == "seed":
            args["--seed"] = draw(bad_int(lambda v: v >= 0))
        elif which == "not-a-manifest":
            files["ok.npy"] = npy(base_map(8))
            args[draw(st.sampled_from(["--d0", "--deps"]))] = draw(st.sampled_from(["{d}/ok.npy", "{d}/afile"]))
        elif which == "out":
            kind = draw(st.sampled_from(["is-file", "read-only", "read-only-sub", "is-d0", "is-deps", "empty"]))
            args["--out"], ro = {"is-file": ("{d}/afile", None), "read-only": ("{d}/ro", "ro"),
                                 "read-only-sub": ("{d}/ro/dplus", "ro"), "is-d0": ("{d}/d0", None),
                                 "is-deps": ("{d}/deps/", None), "empty": ("", None)}[kind]
            which = f"out {kind}"
    return Case("repro surrogate", ["plus", *opts(args)], files, ro, which, unread)


BAD_CONFIG = st.one_of(
    st.sampled_from(["", "{", "[1, 2]", "3", "null", '"paper"', "Paper", "{'growth_rate': 8}",
                     '{"down_blocks": [2, 2], "up_blocks": [2]}', '{"down_blocks": [], "up_blocks": []}',
                     '{"in_channels": 3}', '{"n_classes": 1}', '{"growth_rate": 0}', '{"growth_rate": 10000}',
                     '{"dropout": 1.5}', '{"dropout": NaN}', '{"bottleneck_layers": -1}', '{"nope": 1}',
                     '{"down_blocks": "2,2"}', '{"down_blocks": [2, 0], "up_blocks": [2, 2]}',
                     '{"out_chans_first_conv": true}', '{"growth_rate": 8.0}']),
    TEXT.filter(lambda t: t not in ("paper", "reduced") and _json_bad(t)),
)


@st.composite
def train_case(draw):
    files = {"out": DIR, "afile": b"x"}
    good = manifest("d", [0, 1], with_files=True)
    args = {"--data": "{d}/ds", "--out": "{d}/out/net", "--epochs": "1"}
    which = draw(st.sampled_from(["config", "epochs", "batch-size", "lr", "seed", "val-eps", "max-train", "device",
                                  "norm", "data", "chunk-file", "out", "checkpoint"]))
    ro, unread = None, ()
    if which == "data":
        what, mfiles = draw(bad_manifest("ds", good))
        files.update(mfiles)
        if what == "unreadable":
            unread = ("ds/manifest.json",)
        which = f"--data {what}"
    else:
        files["ds/manifest.json"] = json.dumps(good[0]).encode()
        files.update({f"ds/{k}": v for k, v in good[1].items()})
        if which == "config":
            args["--config"] = draw(BAD_CONFIG)
        elif which in ("epochs", "batch-size"):
            args[f"--{which}"] = draw(bad_int(lambda v: v >= 1))
        elif which == "max-train":
            args["--max-train"] = draw(bad_int(lambda v: v >= 2))
        elif which == "lr":
            args["--lr"] = draw(bad_float(lambda v: v > 0))
        elif which == "seed":
            args["--seed"] = draw(bad_int(lambda v: v >= 0))
        elif which == "val-eps":
            args["--val-eps"] = draw(bad_float(lambda v: 0 <= v < 1))
        elif which == "device":
            args["--device"] = draw(st.one_of(st.sampled_from(["gpu", "meta", "mps", "cuda:x", "CPU", ""]),
                                              TEXT).filter(lambda t: t not in ("auto", "cpu")
                                                           and not t.startswith("cuda") or t == "cuda:x"))
        elif which == "norm":
            args["--norm"] = draw(bad_choice(("sample", "global")))
        elif which == "chunk-file":
            key = draw(st.sampled_from(["map00000.x.npy", "map00001.y.npy", "map00001.mask.npy"]))
            kind = draw(st.sampled_from(["missing", "size", "garbage", "dtype", "shape", "folder", "unreadable"]))
            b = good[1][key]
            if kind == "missing":
                del files[f"ds/{key}"]
            elif kind == "folder":
                files[f"ds/{key}"] = DIR
            elif kind == "unreadable":
                unread = (f"ds/{key}",)
            elif kind == "size":
                files[f"ds/{key}"] = b[: draw(st.integers(0, len(b) - 1))]
            else:  # the manifest's size, wrong content
                if kind == "garbage":
                    content = draw(st.binary(min_size=len(b), max_size=len(b)))
                else:
                    arr = np.load(io.BytesIO(b))
                    arr = arr.astype(np.float64)[..., : arr.shape[-1] // 2] if kind == "dtype" else arr[:1]
                    content = npy(arr)
                files[f"ds/{key}"] = content
                data = json.loads(json.dumps(good[0]))
                i = int(key[3:8])
                data["chunks"][i]["files"][key.split(".")[1]]["bytes"] = len(content)
                files["ds/manifest.json"] = json.dumps(data).encode()
            which = f"chunk file {key} {kind}"
        elif which == "out":
            kind = draw(st.sampled_from(["is-file", "read-only", "read-only-sub", "empty"]))
            args["--out"], ro = {"is-file": ("{d}/afile", None), "read-only": ("{d}/ro", "ro"),
                                 "read-only-sub": ("{d}/ro/net", "ro"), "empty": ("", None)}[kind]
            which = f"out {kind}"
        else:
            files["out/net/checkpoint.pt"] = draw(st.one_of(st.just(DIR), st.binary(max_size=100)))
            which = "damaged checkpoint"
    return Case("repro surrogate", ["train", *opts(args)], files, ro, which, unread)


@fuzz(45)
@given(case=data_case())
def test_fuzz_surrogate_data(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("data")


@fuzz(45)
@given(case=plus_case())
def test_fuzz_surrogate_plus(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("plus")


@fuzz(50)
@given(case=train_case())
def test_fuzz_surrogate_train(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("train")


# --------------------------------------------------------------------------------------------
# repro report index
# --------------------------------------------------------------------------------------------

ROW = {"id": "x", "claim": "c", "paper": "p", "reproduced": "r", "status": "reproduced", "report": "a.html",
       "note": ""}


@st.composite
def report_case(draw):
    files = {"out": DIR, "afile": b"x", "good.json": json.dumps([ROW]).encode(), "adir.json": DIR}
    args = {"--profile": "ci", "--commit": "abc", "--out": "{d}/out/index.html"}
    claims = ["{d}/good.json"]
    which = draw(st.sampled_from(["claims", "claims-path", "out", "missing-profile"]))
    ro, unread = None, ()
    if which == "claims":
        kind = draw(st.sampled_from(["not-json", "truncated", "bad-utf8", "empty", "not-list", "row-type", "drop",
                                     "field-type", "status", "optional-type", "deep"]))
        rows = [dict(ROW), dict(ROW, id="y")]
        r = rows[draw(st.integers(0, 1))]
        if kind == "not-json":
            content = draw(TEXT.filter(_json_bad)).encode()
        elif kind == "truncated":
            t = json.dumps(rows)
            content = t[: draw(st.integers(0, len(t) - 1))].encode()
        elif kind == "bad-utf8":
            content = b"\xff" + draw(st.binary(max_size=20))
        elif kind == "empty":
            content = b""
        elif kind == "deep":
            content = b"[" * draw(st.integers(5000, 100000))
        elif kind == "not-list":
            content = json.dumps(draw(st.sampled_from([ROW, 1, "x", None, True]))).encode()
        elif kind == "row-type":
            rows[1] = draw(st.sampled_from([1, "row", None, [ROW]]))
            content = json.dumps(rows).encode()
        else:
            if kind == "drop":
                del r[draw(st.sampled_from(["id", "claim", "paper", "reproduced", "status"]))]
            elif kind == "field-type":
                r[draw(st.sampled_from(["id", "claim", "paper", "reproduced", "status"]))] = draw(
                    st.sampled_from([1, None, ["x"], {"a": 1}, True, 1.5]))
            elif kind == "status":
                r["status"] = draw(TEXT.filter(lambda t: t not in report.STATUSES))
            else:
                r[draw(st.sampled_from(["report", "note"]))] = draw(st.sampled_from([1, ["a"], {"b": 2}, True]))
            content = json.dumps(rows).encode()
        files["c.json"] = content
        claims.insert(draw(st.integers(0, 1)), "{d}/c.json")
        which = f"claims {kind}"
    elif which == "claims-path":
        claims.append(draw(st.sampled_from(["{d}/nope.json", "{d}/adir.json", "{d}/afile/c.json", "unreadable"])))
        if claims[-1] == "unreadable":
            claims[-1], unread = "{d}/good.json", ("good.json",)
    elif which == "out":
        kind = draw(st.sampled_from(OUT_KINDS))
        args["--out"], ro = bad_out(kind, "index.html")
        if kind == "parent-is-file":
            args["--out"] = "{d}/afile/index.html"
        which = f"out {kind}"
    else:
        del args["--profile"]
    argv = ["index", "--claims", *claims, *opts(args)]
    return Case("repro report", argv, files, ro, which, unread)


@fuzz(45)
@given(case=report_case())
def test_fuzz_report_index(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("report")


# --------------------------------------------------------------------------------------------
# The harness against real processes, and the count
# --------------------------------------------------------------------------------------------

REAL = [
    Case("repro", ["viewshed", "--heights", "{d}/h.npy", "--sensor", "0,0", "--out", "{d}/out/g.npy"],
         {"h.npy": b"", "out": DIR}, None, "empty .npy"),
    Case("repro", ["map", "--size", "32", "--seed", "-1", "--out", "{d}/out/m.npy"], {"out": DIR}, None,
         "negative seed (argparse)"),
    Case("repro study", ["batch", "--batch", "0", "--n-batches", "1", "--n-maps", "2", "--size", "16",
                                   "--crop-px", "32", "--thresholds", "0.7,x", "--summary", "{d}/out/s.parquet",
                                   "--traces", "{d}/out/t.parquet"], {"out": DIR}, None, "bad thresholds"),
    Case("repro surrogate", ["plus", "--out", "{d}/out/p", "--d0", "{d}/d0", "--deps", "{d}/d0"],
         {"out": DIR, "d0/manifest.json": b"{corrupt"}, None, "corrupt manifest"),
    Case("repro report", ["index", "--claims", "{d}/c.json", "--profile", "ci", "--commit", "x",
                                    "--out", "{d}/out/i.html"], {"out": DIR, "c.json": b'{"id": 1}'}, None,
         "claims not a list"),
]


def test_in_process_matches_real_processes(base):
    """A few cases as real processes (started together), then in-process in the same folder: the
    same exit code and the same error line, no traceback, nothing written by either."""
    runs = []
    for case in REAL:
        d = Path(tempfile.mkdtemp(dir=base))
        argv = lay_out(case, d)
        proc = subprocess.Popen([sys.executable, "-m", *MODULE[case.prog], *argv], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        runs.append((case, argv, d, snapshot(d), proc))
    for case, argv, d, before, proc in runs:
        out, err = proc.communicate(timeout=120)
        what = (case.what, err)
        assert "Traceback" not in err and proc.returncode == 2, what
        lines = error_lines(err)
        assert len(lines) == 1 and lines[0].startswith(case.prog) and ": error: " in lines[0], what
        assert out == "" and snapshot(d) == before, what
        rc, out2, err2 = call(case.prog, argv)
        assert (rc, out2, error_lines(err2)) == (proc.returncode, out, lines), (case.what, err, err2)
        assert snapshot(d) == before
        TRIED[f"{case.prog} {case.argv[0]}"] += 1


# --------------------------------------------------------------------------------------------
# repro tiles plan | place | merge (the city in tiles)
# --------------------------------------------------------------------------------------------


def _tile_bundle():
    t = city_template()
    return {"city.npy": t["city.npy"], "city.json": t["city.json"], "plain.npy": npy(base_map(12)),
            "plan.json": t["plan.json"], "afile": b"x", "sub": DIR}


@st.composite
def tiles_case(draw):
    files = _tile_bundle()
    cmd = draw(st.sampled_from(["plan", "place", "merge"]))
    args = {"--heights": "{d}/city.npy", "--max-range-m": "6"}
    if cmd == "place":
        args.update({"--plan": "{d}/plan.json", "--tile": "0"})
    elif cmd == "merge":
        args.update({"--plan": "{d}/plan.json", "--tiles": "{d}/afile"})
    which = draw(st.sampled_from(["range", "heights", "out", "plan", "tile", "target", "tile-target", "tiles",
                                  "both", "plan-range"]))
    if which == "range":
        args["--max-range-m"] = draw(bad_float(lambda v: v > 0, float32=False))
    elif which == "heights":
        args["--heights"] = draw(st.sampled_from(["{d}/plain.npy", "{d}/afile", "{d}/nothing.npy", "{d}/sub"]))
    elif which == "out":
        out = draw(st.sampled_from(["{d}/sub", "{d}/missing/r.json", ""]))
        return Case("repro tiles", [cmd, *opts(args), f"--out={out}"], files, None, f"{cmd} out {out}")
    elif which == "plan" and cmd != "plan":
        args["--plan"] = draw(st.sampled_from(["{d}/afile", "{d}/city.json", "{d}/nothing.json", "{d}/sub",
                                               "{d}/damaged.json"]))
        plan = json.loads(files["plan.json"])
        key = draw(st.sampled_from(["tiles", "crop", "map", "digest", "max_range_m"]))
        if key == "crop":
            plan["tiles"][0]["crop"] = draw(st.sampled_from([None, [0, 1], ["a", 1, 2, 3], [True, 1, 2, 3]]))
        else:
            plan[key] = draw(st.sampled_from([None, [], "x", {}]))
        files["damaged.json"] = json.dumps(plan).encode()
    elif which == "tile" and cmd == "place":
        args["--tile"] = draw(st.one_of(bad_int(lambda v: v >= 0), st.sampled_from(["4", "99"])))
    elif which == "target" and cmd != "plan":
        args["--target"] = draw(bad_float(lambda v: 0 < v <= 1))
    elif which == "tile-target" and cmd != "plan":
        args["--target"], args["--tile-target"] = "0.9", draw(st.sampled_from(["0.5", "0.89"]))
    elif which == "both" and cmd != "plan":
        args["--anywhere"], args["--candidates"] = None, "{d}/plain.npy"
    elif which == "plan-range" and cmd != "plan":
        args["--max-range-m"] = "9"  # the plan's halo is for 6 m
    elif cmd == "plan":
        args["--tile-m"] = draw(bad_float(lambda v: v > 0, float32=False))
    else:  # merge: tile results that are not, or not all
        args["--tiles"] = draw(st.sampled_from(["{d}/afile", "{d}/plan.json", "{d}/nothing.json"]))
    argv = [cmd] + [k if v is None else f"{k}={v}" for k, v in args.items()]
    return Case("repro tiles", argv + ["--out", "{d}/r.json"], files, None, f"{cmd} {which}")


@fuzz(50)
@given(case=tiles_case())
def test_fuzz_tiles(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("tiles")


# --------------------------------------------------------------------------------------------
# Nothing lost, nothing trusted blindly (issue 25): outputs that alias an input, however spelt;
# the tool's own files edited (sidecars, plans, tile results); odd geometries, heights, rasters
# --------------------------------------------------------------------------------------------

CELL, X0, Y0 = 2.0, 385412.0, 6673150.0


def _meta(shape=(12, 12), top_m=10.0):
    from pyproj import CRS

    from repro.geodata.metric import MapMeta

    return MapMeta(shape=shape, cell_m=CELL, top_m=top_m, crs="EPSG:32635", crs_wkt=CRS.from_epsg(32635).to_wkt(),
                   transform=[CELL, 0.0, X0, 0.0, -CELL, Y0])


@functools.lru_cache(maxsize=None)
def _template() -> tuple:
    """Files the library writes, made once: a georeferenced 12 x 12 bundle (``city``) and another
    of the same shape (``other``), a plan of ``city`` in 4 tiles with a 6 m range and each tile
    placed, a plan of ``other``, a footprint file, a DSM GeoTIFF, fixed sensors as CSV, a mask,
    a result and a claims file. (Made before the module's kernel check: placing compiles.)"""
    from repro.city.bundle import MapBundle

    import atexit
    import shutil

    d = Path(tempfile.mkdtemp(prefix="fuzz-template-"))
    atexit.register(shutil.rmtree, d, True)  # (the bytes are kept; the folder goes with the process)
    h = base_map(12) * 10.0  # metres: 6 m and 2.5 m buildings
    MapBundle.from_metres(h, _meta()).write(d / "city.npy")
    h2 = h.copy()
    h2[7:9, 7:9] = 4.0
    MapBundle.from_metres(h2, _meta()).write(d / "other.npy")
    quiet = ["--quiet"]
    for argv in (["tiles", "plan", "--heights", f"{d}/city.npy", "--tile-m", "12", "--max-range-m", "6",
                  "--out", f"{d}/plan.json"],
                 ["tiles", "plan", "--heights", f"{d}/other.npy", "--tile-m", "12", "--max-range-m", "6",
                  "--out", f"{d}/plan_other.json"],
                 *[["tiles", "place", "--plan", f"{d}/plan.json", "--tile", str(i), "--heights", f"{d}/city.npy",
                    "--max-range-m", "6", "--out", f"{d}/t{i}.json", *quiet] for i in range(4)],
                 ["tiles", "place", "--plan", f"{d}/plan_other.json", "--tile", "0", "--heights", f"{d}/other.npy",
                  "--max-range-m", "6", "--out", f"{d}/o0.json", *quiet],
                 ["place", "--heights", f"{d}/city.npy", "--out", f"{d}/result.json", *quiet]):
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli.main(argv) == 0, argv
    from repro.geodata.georef import write_heights_tif

    write_heights_tif(d / "dsm.tif", h, _meta())
    mask = np.zeros((12, 12), dtype=bool)
    mask[6:9, 6:11] = True
    np.save(d / "cand.npy", mask)
    (d / "fixed.csv").write_text("row,col\n0,0\n11,11\n")
    (d / "fp.json").write_bytes(GOOD_FP)
    (d / "claims.json").write_text(json.dumps([ROW]))
    names = ("city.npy", "city.json", "other.npy", "other.json", "plan.json", "plan_other.json", "t0.json", "t1.json",
             "t2.json", "t3.json", "o0.json", "result.json", "dsm.tif", "cand.npy", "fixed.csv", "fp.json",
             "claims.json")
    return tuple((n, (d / n).read_bytes()) for n in names)


def city_template() -> dict:
    return dict(_template())


def _spell(draw, target: str, files: dict, links: dict) -> tuple[str, str]:
    """(a path that names the file ``target`` of the case's folder, how it is spelt)."""
    how = draw(st.sampled_from(["same", "dot", "parent", "double-slash", "symlink", "hardlink", "relative"]))
    if how == "symlink":
        links[f"link-{target}"] = (target, "sym")
        return "{d}/link-" + target, how
    if how == "hardlink":
        links[f"hard-{target}"] = (target, "hard")
        return "{d}/hard-" + target, how
    return {"same": "{d}/" + target, "dot": "{d}/./" + target, "parent": "{d}/sub/../" + target,
            "double-slash": "{d}//" + target, "relative": "{rel}/" + target}[how], how


#: (command, the input it reads, the output flag pointed at it, the rest of the argv)
ALIASES = [
    ("import-sidecar", "fp.json", None, None),
    ("import-geotiff", "dsm.tif", "--geotiff", ["import", "{d}/dsm.tif", "--out", "{d}/new.npy"]),
    ("coverage-raster", "result.json", "--raster", ["coverage", "--heights", "{d}/city.npy", "--sensors",
                                                    "{d}/result.json"]),
    ("place-csv-fixed", "fixed.csv", "--csv", ["place", "--heights", "{d}/city.npy", "--fixed", "{d}/fixed.csv",
                                               "--quiet", "--out", "{d}/r.json"]),
    ("place-out-candidates", "cand.npy", "--out", ["place", "--heights", "{d}/city.npy", "--candidates",
                                                   "{d}/cand.npy", "--quiet"]),
    ("place-out-map", "city.npy", "--out", ["place", "--heights", "{d}/city.npy", "--quiet"]),
    ("place-geojson-sidecar", "city.json", "--geojson", ["place", "--heights", "{d}/city.npy", "--quiet", "--out",
                                                         "{d}/r.json"]),
    ("viewshed-out-map", "city.npy", "--out", ["viewshed", "--heights", "{d}/city.npy", "--sensor", "0,0"]),
    ("viewshed-raster-sidecar", "city.json", "--raster", ["viewshed", "--heights", "{d}/city.npy", "--sensor", "0,0",
                                                          "--out", "{d}/g.npy"]),
    ("plan-out-sidecar", "city.json", "--out", ["tiles", "plan", "--heights", "{d}/city.npy", "--max-range-m", "6"]),
    ("tile-out-plan", "plan.json", "--out", ["tiles", "place", "--plan", "{d}/plan.json", "--tile", "0", "--heights",
                                             "{d}/city.npy", "--max-range-m", "6", "--quiet"]),
    ("merge-out-tile", "t2.json", "--out", ["tiles", "merge", "--plan", "{d}/plan.json", "--tiles", "{d}/t0.json",
                                            "{d}/t1.json", "{d}/t2.json", "{d}/t3.json", "--heights", "{d}/city.npy",
                                            "--max-range-m", "6", "--quiet"]),
    ("merge-csv-plan", "plan.json", "--csv", ["tiles", "merge", "--plan", "{d}/plan.json", "--tiles", "{d}/t0.json",
                                              "{d}/t1.json", "{d}/t2.json", "{d}/t3.json", "--heights", "{d}/city.npy",
                                              "--max-range-m", "6", "--quiet", "--out", "{d}/m.json"]),
    ("index-out-claims", "claims.json", "--out", ["report", "index", "--claims", "{d}/claims.json", "--profile", "ci",
                                                  "--commit", "x"]),
]


@st.composite
def alias_case(draw):
    """An output pointed at one of the command's inputs (or a file beside one it reads), spelt
    in one of seven ways: refused, and the input's bytes unchanged (the snapshot holds digests)."""
    name, target, flag, argv = draw(st.sampled_from(ALIASES))
    files = {**city_template(), "sub": DIR}
    links = {}
    if name == "import-sidecar":  # --out fp.npy: its sidecar fp.json is the footprint file
        how = draw(st.sampled_from(["same", "dot", "parent", "relative"]))
        out = {"same": "{d}/fp.npy", "dot": "{d}/./fp.npy", "parent": "{d}/sub/../fp.npy", "relative": "{rel}/fp.npy"}[how]
        argv = ["import", "{d}/fp.json", "--out", out]
    else:
        path, how = _spell(draw, target, files, links)
        argv = [*argv, flag, path]
    prog = "repro report" if argv[0] == "report" else "repro tiles" if argv[0] == "tiles" else "repro"
    if prog != "repro":
        argv = argv[1:]
    return Case(prog, argv, files, None, f"alias {name} ({how})", (), links)


def _edit(draw, side: dict) -> str:
    """Edit a sidecar in one of the ways a damaged, foreign or hand-made one differs."""
    kind = draw(st.sampled_from(["digest", "digest-gone", "digest-type", "old-format", "format", "a", "e", "south-up",
                                 "rotated", "cell", "cell-tiny", "cell-huge", "crs-other", "crs-unknown", "crs-type",
                                 "wkt-geographic", "wkt-junk", "wkt-gone", "transform-gone", "shape", "top-huge",
                                 "huge-int"]))
    if kind == "digest":
        side["heights_sha256"] = draw(st.text("0123456789abcdef", min_size=64, max_size=64))
    elif kind == "digest-gone":
        del side["heights_sha256"]
    elif kind == "digest-type":
        side["heights_sha256"] = draw(st.sampled_from([None, 1, "", "xyz", ["a"], "A" * 64]))
    elif kind == "old-format":
        side["format"] = "repro-map/1"
    elif kind == "format":
        side["format"] = draw(st.sampled_from(["repro-map/3", "repro-map/", "repro-map/2.0"]))
    elif kind in ("a", "e"):
        v = draw(st.floats(0.05, 50).filter(lambda v: abs(v - CELL) > 1e-6))
        side["transform"][0 if kind == "a" else 4] = v if kind == "a" else -v
    elif kind == "south-up":
        side["transform"][4] = CELL
    elif kind == "rotated":
        side["transform"][draw(st.sampled_from([1, 3]))] = draw(st.floats(1e-6, 1.0))
    elif kind == "cell":
        side["cell_m"] = draw(st.floats(0.05, 50).filter(lambda v: abs(v - CELL) > 1e-6))
    elif kind == "cell-tiny":
        side["cell_m"] = side["transform"][0] = draw(st.sampled_from([1e-310, 1e-9, 0.001]))
        side["transform"][4] = -side["cell_m"]
    elif kind == "cell-huge":
        side["cell_m"] = side["transform"][0] = draw(st.sampled_from([1e9, 1e300, 20000.0]))
        side["transform"][4] = -side["cell_m"]
    elif kind == "crs-other":
        side["crs"] = draw(st.sampled_from(["EPSG:32634", "EPSG:3067", "EPSG:25835", "EPSG:32636"]))
    elif kind == "crs-unknown":
        side["crs"] = draw(st.sampled_from(["EPSG:999999", "nonsense", "EPSG:"]))
    elif kind == "crs-type":
        side["crs"] = draw(st.sampled_from([1, ["EPSG:32635"], {"a": 1}, True]))
    elif kind == "wkt-geographic":
        from pyproj import CRS

        side["crs_wkt"], side["crs"] = CRS.from_epsg(4326).to_wkt(), "EPSG:4326"
    elif kind == "wkt-junk":
        side["crs_wkt"] = draw(st.sampled_from(["junk", "PROJCS[", "", 5]))
    elif kind == "wkt-gone":
        side["crs_wkt"] = None
    elif kind == "transform-gone":
        side["transform"] = None
    elif kind == "shape":
        side["shape"] = [12, draw(st.integers(1, 30).filter(lambda v: v != 12))]
    elif kind == "huge-int":  # beyond float's range: no OverflowError may escape
        key = draw(st.sampled_from(["top_m", "cell_m", "transform"]))
        if key == "transform":
            side["transform"][draw(st.integers(0, 5))] = 10 ** draw(st.integers(309, 500))
        else:
            side[key] = 10 ** draw(st.integers(309, 500))
    else:
        side["top_m"] = draw(st.sampled_from([1e6, 1e300]))
    return kind


@st.composite
def sidecar_case(draw):
    """A bundle whose sidecar is not the one repro import wrote for its heights: refused by every
    command that reads it, with one line naming the sidecar and what disagrees."""
    files = city_template()
    side = json.loads(files["city.json"])
    how = draw(st.sampled_from(["edited", "edited", "edited", "other-map", "heights-changed"]))
    if how == "edited":
        what = _edit(draw, side)
        files["city.json"] = json.dumps(side).encode()
    elif how == "other-map":  # another map's sidecar of the same shape beside these heights
        files["city.json"], what = files["other.json"], "another map's sidecar"
    else:
        h = np.load(io.BytesIO(files["city.npy"]))
        h[draw(st.integers(0, 11)), draw(st.integers(0, 11))] += np.float32(draw(st.sampled_from([0.01, 0.1, 1e-3])))
        files["city.npy"], what = npy(h), "heights edited after the import"
    cmd = draw(st.sampled_from(["place", "coverage", "viewshed", "plan", "tile"]))
    argv = {"place": ["place", "--heights", "{d}/city.npy", "--quiet", "--out", "{d}/r.json"],
            "coverage": ["coverage", "--heights", "{d}/city.npy"],
            "viewshed": ["viewshed", "--heights", "{d}/city.npy", "--sensor", "0,0", "--out", "{d}/g.npy"],
            "plan": ["plan", "--heights", "{d}/city.npy", "--max-range-m", "6", "--out", "{d}/p.json"],
            "tile": ["place", "--plan", "{d}/plan.json", "--tile", "0", "--heights", "{d}/city.npy",
                     "--max-range-m", "6", "--quiet", "--out", "{d}/t.json"]}[cmd]
    prog = "repro tiles" if cmd in ("plan", "tile") else "repro"
    return Case(prog, argv, files, None, f"sidecar {what} ({cmd})")


def _replan(plan: dict) -> None:
    """Give an edited plan the digest of its new content (a forged plan, not a damaged one)."""
    plan["digest"] = tiles_cli.plan_digest(plan)


def _reresult(t: dict) -> None:
    t["digest"] = tiles_cli.result_digest(t)


TILES = ["{d}/t0.json", "{d}/t1.json", "{d}/t2.json", "{d}/t3.json"]


@st.composite
def tiles_trust_case(draw):
    """A plan or tile result that is not what repro tiles wrote for this map: edited (digest
    kept), forged (digest recomputed), of another map or plan, missing, duplicated or misplaced."""
    files = city_template()
    plan = json.loads(files["plan.json"])
    tiles = [json.loads(files[f"t{i}.json"]) for i in range(4)]
    which = draw(st.sampled_from(["plan", "plan", "result", "result", "result", "set", "map"]))
    forge = draw(st.booleans())
    tiles_args = list(TILES)
    heights = "{d}/city.npy"
    if which == "plan":
        kind = draw(st.sampled_from(["tile-deleted", "halo-gone", "crop-past-edge", "core-shifted", "halo-cells",
                                     "range", "map-digest", "tile-cells", "index", "order"]))
        if kind == "tile-deleted":
            del plan["tiles"][draw(st.integers(0, 3))]
        elif kind == "halo-gone":
            t = plan["tiles"][draw(st.integers(0, 3))]
            t["crop"] = list(t["core"])
        elif kind == "crop-past-edge":
            t = plan["tiles"][draw(st.integers(0, 3))]
            t["crop"] = [t["crop"][0] - draw(st.integers(1, 5)), t["crop"][1] + 3, t["crop"][2], t["crop"][3] + 2]
        elif kind == "core-shifted":
            t = plan["tiles"][draw(st.integers(0, 3))]
            t["core"] = [v + 1 for v in t["core"]]
        elif kind == "halo-cells":
            plan["halo_cells"] = draw(st.sampled_from([0, 1, 2, 3, 5, 9]))
        elif kind == "range":
            plan["max_range_m"] = draw(st.sampled_from([1.0, 3.0, 12.0, 100.0]))
        elif kind == "map-digest":
            plan["map"]["heights_sha256"] = json.loads(files["plan_other.json"])["map"]["heights_sha256"]
        elif kind == "tile-cells":
            plan["tile_cells"] = draw(st.sampled_from([3, 4, 5, 12]))  # (7..11 cut 12 cells as 6 does)
        elif kind == "index":
            plan["tiles"][1]["index"] = 3
        else:
            plan["tiles"].reverse()
        if forge:
            _replan(plan)
        files["plan.json"] = json.dumps(plan).encode()
        what = f"plan {kind}{' (forged digest)' if forge else ''}"
        if draw(st.booleans()):  # round 1 refuses it, or the merge does
            argv = ["place", "--plan", "{d}/plan.json", "--tile", "0", "--heights", heights, "--max-range-m", "6",
                    "--quiet", "--out", "{d}/x.json"]
            return Case("repro tiles", argv, files, None, what)
    elif which == "result":
        i = draw(st.integers(0, 3))
        t = tiles[i]
        h = np.load(io.BytesIO(files["city.npy"]))
        kind = draw(st.sampled_from(["on-roof", "off-crop", "sensor-gone", "sensor-added", "index", "core", "plan",
                                     "tile-digest", "parameters", "coverage", "sensor-type"]))
        if kind == "on-roof":  # a building cell of the crop
            r0, r1, c0, c1 = t["crop"]
            roofs = [[int(r), int(c)] for r, c in zip(*np.nonzero(h[r0:r1, c0:c1] > 0))]
            rc = draw(st.sampled_from(roofs))
            cell = [rc[0] + r0, rc[1] + c0]
            if t["sensors"]:
                t["sensors"][draw(st.integers(0, len(t["sensors"]) - 1))] = cell
            else:
                t["sensors"].append(cell)
        elif kind == "off-crop":
            r0, r1, c0, c1 = t["crop"]
            outside = [[r, c] for r in range(12) for c in range(12) if not (r0 <= r < r1 and c0 <= c < c1)
                       and h[r, c] == 0]
            t["sensors"].append(draw(st.sampled_from(outside)))
        elif kind == "sensor-gone" and t["sensors"]:
            t["sensors"].pop(draw(st.integers(0, len(t["sensors"]) - 1)))
        elif kind in ("sensor-gone", "sensor-added"):
            kind = "sensor-added"
            t["sensors"].append([11, 0])
        elif kind == "index":
            t["tile"] = draw(st.sampled_from([j for j in range(4) if j != i] + [4, 9]))
        elif kind == "core":
            t["core"] = [v + 1 for v in t["core"]]
        elif kind == "plan":
            t["plan"] = json.loads(files["plan_other.json"])["digest"]
        elif kind == "tile-digest":
            t["tile_digest"] = tiles[(i + 1) % 4]["tile_digest"]
        elif kind == "parameters":
            t["parameters"]["seed"] = 7
        elif kind == "coverage":
            t["ceiling_units3"] = [v * 1.5 for v in t["ceiling_units3"]]
        else:
            t["sensors"].append(draw(st.sampled_from([[1.5, 2], ["1", 2], [True, 0], [1, 2, 3], [None, 1]])))
        if forge:
            _reresult(t)
        files[f"t{i}.json"] = json.dumps(t).encode()
        what = f"tile result {kind}{' (forged digest)' if forge else ''}"
        if kind in ("coverage", "sensor-gone", "sensor-added") and forge:
            # a forged result that stays possible is not caught by its content: use the digest kept
            files[f"t{i}.json"] = json.dumps({**t, "digest": tiles[(i + 1) % 4]["digest"]}).encode()
    elif which == "set":
        kind = draw(st.sampled_from(["missing", "duplicate", "foreign", "twice"]))
        if kind == "missing":
            tiles_args.pop(draw(st.integers(0, 3)))
        elif kind == "duplicate":
            files["copy.json"] = files[f"t{draw(st.integers(0, 3))}.json"]
            tiles_args.append("{d}/copy.json")
        elif kind == "twice":
            tiles_args.append(tiles_args[draw(st.integers(0, 3))])
        else:
            tiles_args[0] = "{d}/o0.json"
        what = f"tile results {kind}"
    else:
        kind = draw(st.sampled_from(["other", "plain"]))
        heights = "{d}/other.npy"
        if kind == "plain":
            files["other.json"] = b'{"not": "a sidecar"}'
        what = f"merge with --heights of {'another map' if kind == 'other' else 'a plain map'}"
    argv = ["merge", "--plan", "{d}/plan.json", "--tiles", *tiles_args, "--heights", heights, "--max-range-m", "6",
            "--quiet", "--out", "{d}/m.json"]
    return Case("repro tiles", argv, files, None, what)


@fuzz(100)
@given(case=alias_case())
def test_fuzz_outputs_never_an_input(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("alias")


@fuzz(110)
@given(case=sidecar_case())
def test_fuzz_edited_sidecars(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("sidecar")


@fuzz(110)
@given(case=tiles_trust_case())
def test_fuzz_edited_plans_and_tile_results(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("tiles-trust")


def _tif(bands, georef=True, nodata=None) -> bytes:
    """A GeoTIFF's bytes: ``bands`` (k, M, N), on the template map's grid when ``georef``."""
    import rasterio
    from rasterio.io import MemoryFile
    from rasterio.transform import Affine

    b = np.asarray(bands)
    b = b[None] if b.ndim == 2 else b
    prof = dict(driver="GTiff", width=b.shape[2], height=b.shape[1], count=b.shape[0], dtype=str(b.dtype),
                nodata=nodata)
    if georef:
        prof.update(crs=rasterio.crs.CRS.from_epsg(32635), transform=Affine(CELL, 0, X0, 0, -CELL, Y0))
    with MemoryFile() as mf:
        with mf.open(**prof) as dst:
            dst.write(b)
        return mf.read()


def _fc(features, crs=None) -> bytes:
    fc = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": g}
                                                    for g in features]}
    if crs is not None:
        fc["crs"] = {"type": "name", "properties": {"name": crs}}
    return json.dumps(fc).encode()


def _box(c0, r0, c1, r1):
    """A ring around cells [r0, r1) x [c0, c1) of the template map, in its CRS's metres."""
    x0, x1, y0, y1 = X0 + c0 * CELL, X0 + c1 * CELL, Y0 - r0 * CELL, Y0 - r1 * CELL
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]


@st.composite
def mask_trust_case(draw):
    """A mask or fixed-sensor file that a .npy would be refused for, in another format, or a
    likely mistake in coordinates: refused with one line (and the hint)."""
    files = city_template()
    kind = draw(st.sampled_from(["tif-values", "tif-float", "tif-bands", "geojson-crs", "csv-degrees",
                                 "csv-lonlat-metres", "vector-nan-only"]))
    flag, name = "--candidates", "m.tif"
    good = np.zeros((12, 12), dtype=np.uint8)
    good[6:9, 6:11] = 1
    if kind == "tif-values":
        v = draw(st.integers(2, 255))
        files[name] = _tif(good * v, georef=draw(st.booleans()))
    elif kind == "tif-float":
        files[name] = _tif(good.astype(np.float32) * draw(st.sampled_from([0.5, 2.0, -1.0, 1e30, np.inf])))
    elif kind == "tif-bands":
        files[name] = _tif(np.stack([good] * draw(st.integers(2, 4))))
    elif kind == "geojson-crs":
        name = "m.geojson"
        code = draw(st.sampled_from(["urn:ogc:def:crs:EPSG::999999", "EPSG:999999", "urn:ogc:def:crs:EPSG::0",
                                     "nonsense"]))
        files[name] = _fc([{"type": "Polygon", "coordinates": [_box(6, 6, 11, 9)]}], crs=code)
    elif kind == "csv-degrees":  # lon/lat given as x,y on a map in metres
        flag, name = "--fixed", "f.csv"
        files[name] = f"x,y\n{draw(st.floats(-179, 179)):.6f},{draw(st.floats(-89, 89)):.6f}\n".encode()
    elif kind == "csv-lonlat-metres":  # metres given as lon,lat
        flag, name = "--fixed", "f.csv"
        files[name] = f"lon,lat\n{X0 + draw(st.floats(1, 23)):.3f},{Y0 - draw(st.floats(1, 23)):.3f}\n".encode()
    else:
        name = "m.geojson"
        files[name] = (b'{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": '
                       b'{"type": "Polygon", "coordinates": [[[NaN, 6673130.0], [385440.0, 6673130.0], '
                       b'[385440.0, 6673120.0], [NaN, 6673130.0]]]}}], "crs": {"type": "name", "properties": '
                       b'{"name": "urn:ogc:def:crs:EPSG::32635"}}}')
    cmd = draw(st.sampled_from(["place", "coverage"]) if flag == "--candidates" else st.just("place"))
    tail = ["--quiet", "--out", "{d}/r.json"] if cmd == "place" else []
    argv = [cmd, "--heights", "{d}/city.npy", flag, "{d}/" + name, *tail]
    return Case("repro", argv, files, None, f"{kind} ({cmd})")


@fuzz(60)
@given(case=mask_trust_case())
def test_fuzz_masks_as_strict_as_npy(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("masks")


def check_warned(case: Case, base: Path, expect: str) -> list[str]:
    """Run ``case``: exit 0, its outputs written, and stderr only ``repro: warning:`` lines, one
    of them matching ``expect`` (a regular expression). Returns the warning lines."""
    import re

    d = Path(tempfile.mkdtemp(dir=base))
    argv = lay_out(case, d)
    rc, out, err = call(case.prog, argv)
    lines = err.splitlines()
    what = f"{case.what}: {argv}\nstdout: {out!r}\nstderr: {err!r}"
    assert rc == 0 and "Traceback" not in err, what
    assert lines and all(ln.startswith("repro: warning: ") for ln in lines), what
    assert any(re.search(expect, ln) for ln in lines), what
    TRIED[f"{case.prog} {case.argv[0]} (warned)"] += 1
    return lines


@st.composite
def repaired_case(draw):
    """Input the tool repairs or reads with a stated assumption: the right answer, and its warning."""
    files = city_template()
    kind = draw(st.sampled_from(["bowtie", "outside", "max-range-cells"]))
    if kind == "max-range-cells":
        cells = draw(st.integers(1, 8))
        argv = ["place", "--heights", "{d}/city.npy", "--max-range", str(cells), "--quiet", "--out", "{d}/r.json"]
        return Case("repro", argv, files, None, kind), rf"--max-range {cells} is in cells: {2 * cells} m"
    ring = _box(6, 6, 11, 9)
    if kind == "bowtie":  # a self-intersecting ring over the allowed cells: repaired by make_valid
        (a, b, c, d, _) = ring
        feats = [{"type": "Polygon", "coordinates": [[a, c, b, d, a]]}]
        expect = r"invalid polygon.* repaired"
    else:
        n = draw(st.integers(1, 4))
        feats = [{"type": "Polygon", "coordinates": [ring]}] + [
            {"type": "Polygon", "coordinates": [_box(40 + 3 * i, 40, 42 + 3 * i, 42)]} for i in range(n)]
        expect = rf"{n} of {n + 1} features .* lie outside the map"
    files["m.geojson"] = _fc(feats, crs="urn:ogc:def:crs:EPSG::32635")
    argv = ["place", "--heights", "{d}/city.npy", "--candidates", "{d}/m.geojson", "--quiet", "--out", "{d}/r.json"]
    return Case("repro", argv, files, None, kind), expect


@fuzz(30)
@given(case=repaired_case())
def test_fuzz_repaired_input_gives_the_answer_and_says_so(base, case):
    c, expect = case
    lines = check_warned(c, base, expect)
    FUZZ_TESTS.add("repaired")
    assert len(lines) == 1, lines


LON, LAT, DEG = 24.94, 60.165, 0.0003


def _sq(lon=LON, lat=LAT, d=DEG):
    return [[lon, lat], [lon + d, lat], [lon + d, lat + d], [lon, lat + d], [lon, lat]]


def _fp(rings, props=None, crs=None, allow_nan=False) -> bytes:
    fc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": (props[i] if props else {}), "geometry": {"type": "Polygon",
                                                                                  "coordinates": [r]}}
        for i, r in enumerate(rings)]}
    if crs is not None:
        fc["crs"] = {"type": "name", "properties": {"name": crs}}
    return json.dumps(fc, allow_nan=allow_nan).encode()


def _dsm(data, pixel=1.0, crs=32635, nodata=None) -> bytes:
    """A DSM's bytes: ``data`` (k, M, N) or (M, N) float32 metres, ``pixel`` in the CRS's units."""
    import rasterio
    from rasterio.io import MemoryFile
    from rasterio.transform import Affine

    b = np.asarray(data, dtype=np.float32)
    b = b[None] if b.ndim == 2 else b
    x0, y0 = (385400.0, 6673200.0) if crs != 4326 else (LON, LAT + 0.001)
    with MemoryFile() as mf:
        with mf.open(driver="GTiff", width=b.shape[2], height=b.shape[1], count=b.shape[0], dtype="float32",
                     crs=rasterio.crs.CRS.from_epsg(crs), transform=Affine(pixel, 0, x0, 0, -pixel, y0),
                     nodata=nodata) as dst:
            dst.write(b)
        return mf.read()


def _surface(m=24):
    h = np.zeros((m, m), dtype=np.float32)
    h[5:12, 5:12] = 15.0
    h[15:20, 3:9] = 8.0
    return h


@st.composite
def import_trust_case(draw):
    """Odd geometries, heights and rasters that repro import must refuse, in one line."""
    files = {}
    kind = draw(st.sampled_from(["bool-heights", "geometry-column", "huge-heights", "negative-heights",
                                 "unknown-crs", "all-nan", "multiband", "band-range", "tiny-pixels", "cell-range",
                                 "dtm-above", "bbox-west-east", "bbox-swapped", "dtm-bands"]))
    src, extra = "{d}/fp.geojson", []
    rings = [_sq(LON + 2 * DEG * i) for i in range(3)]
    if kind == "bool-heights":
        files["fp.geojson"] = _fp(rings, [{"h": draw(st.booleans())} for _ in rings])
        extra = ["--height-column", "h"]
    elif kind == "geometry-column":
        files["fp.geojson"] = _fp(rings, [{"h": 10} for _ in rings])
        extra = ["--height-column", "geometry"]
    elif kind in ("huge-heights", "negative-heights"):
        v = draw(st.floats(1000.5, 1e12) if kind == "huge-heights" else st.floats(-1e9, -0.01))
        props = [{"h": 12.0}, {"h": v}, {"h": 9.0}]
        draw(st.randoms(use_true_random=False)).shuffle(props)
        files["fp.geojson"] = _fp(rings, props)
        extra = ["--height-column", "h"]
    elif kind == "unknown-crs":
        code = draw(st.sampled_from(["urn:ogc:def:crs:EPSG::999999", "EPSG:999999", "urn:ogc:def:crs:EPSG::1"]))
        files["fp.geojson"] = _fp(rings, crs=code)
    elif kind == "all-nan":
        bad = [[[LON, float("nan")], [LON + DEG, LAT], [LON + DEG, LAT + DEG], [LON, LAT]] for _ in range(2)]
        files["fp.geojson"] = _fp(bad, allow_nan=True)
    elif kind == "bbox-west-east":
        files["fp.geojson"] = _fp(rings)
        w = draw(st.floats(-179, 179))
        extra = [f"--bbox={w:.4f},{LAT - 0.01:.4f},{w - draw(st.floats(0.001, 1)):.4f},{LAT + 0.01:.4f}"]
    elif kind == "bbox-swapped":  # lat,lon,lat,lon: outside the data, inside it if swapped
        files["fp.geojson"] = _fp(rings)
        extra = ["--bbox", f"{LAT - 0.001:.4f},{LON - 0.001:.4f},{LAT + 0.001:.4f},{LON + 0.002:.4f}"]
    else:
        src = "{d}/dsm.tif"
        s = _surface()
        if kind == "multiband":
            files["dsm.tif"] = _dsm(np.stack([s] * draw(st.integers(2, 4))))
        elif kind == "band-range":
            files["dsm.tif"] = _dsm(np.stack([s] * 3))
            extra = ["--band", str(draw(st.integers(4, 40)))]
        elif kind == "tiny-pixels":
            files["dsm.tif"] = _dsm(s, pixel=draw(st.sampled_from([1e-9, 1e-8, 5e-8])), crs=4326)
        elif kind == "cell-range":
            files["dsm.tif"] = _dsm(s)
            extra = ["--cell-m", draw(st.sampled_from(["1e-310", "1e-5", "0.009", "20000", "1e30"]))]
        elif kind == "dtm-above":  # the DTM above the surface: the two swapped
            ground = np.full_like(s, 20.0)
            files["dsm.tif"] = _dsm(ground + s * 0)
            files["dtm.tif"] = _dsm(ground + s + draw(st.floats(1, 50)))
            extra = ["--dtm", "{d}/dtm.tif"]
        else:  # dtm-bands
            files["dsm.tif"] = _dsm(s + 20)
            files["dtm.tif"] = _dsm(np.stack([np.full_like(s, 20.0)] * 2))
            extra = ["--dtm", "{d}/dtm.tif"]
    return Case("repro", ["import", src, *extra, "--out", "{d}/city.npy"], files, None, f"import {kind}")


@fuzz(80)
@given(case=import_trust_case())
def test_fuzz_import_odd_geometries_heights_and_rasters(base, case):
    check_bad(case, base)
    FUZZ_TESTS.add("import-trust")


@st.composite
def import_assumed_case(draw):
    """Input repro import repairs or completes: it imports, and says so in an ``assumed:`` line."""
    files = {}
    kind = draw(st.sampled_from(["unclosed", "nan-vertex", "bowtie", "text-height", "no-column", "missing-values",
                                 "nodata", "negatives", "bbox-clipped"]))
    n = draw(st.integers(2, 5))
    rings = [_sq(LON + 2 * DEG * i) for i in range(n)]
    props = [{"h": 12.0, "levels": 4} for _ in rings]
    src, extra = "{d}/fp.geojson", []
    if kind == "unclosed":
        rings[0] = rings[0][:-1]
        expect, extra = r"repaired", ["--height-column", "h"]
    elif kind == "nan-vertex":
        rings[-1][1] = [float("nan"), LAT]
        expect, extra = r"dropped", ["--height-column", "h"]
    elif kind == "bowtie":
        a, b, c, d, _ = rings[0]
        rings[0] = [a, c, b, d, a]
        expect, extra = r"repaired", ["--height-column", "h"]
    elif kind == "text-height":
        props[0]["h"] = draw(st.sampled_from(["tall", "n/a", "?", "many"]))
        expect, extra = r"1 of \d+ .*(text|not a height|unreadable)", ["--height-column", "h"]
    elif kind == "no-column":
        expect = rf"{n} of {n} footprints have no height .*levels"
    elif kind == "missing-values":
        props[1] = {"levels": 2}
        expect, extra = r"1 of \d+ footprints .*no value", ["--height-column", "h"]
    elif kind == "bbox-clipped":
        extra = ["--height-column", "h", "--bbox", f"{LON - 0.01:.4f},{LAT - 0.01:.4f},{LON + 0.01:.4f},{LAT + 0.01:.4f}"]
        expect = r"--bbox .*clipped"
    if kind in ("nodata", "negatives"):
        src = "{d}/dsm.tif"
        s = _surface()
        if kind == "nodata":
            k = draw(st.integers(1, 30))
            s.flat[-k:] = -9999.0
            files["dsm.tif"] = _dsm(s, nodata=-9999.0)
            expect = rf"^  assumed: {k} of \d+ cells .*nodata"
        else:
            s[0, :draw(st.integers(1, 6))] = -0.2
            files["dsm.tif"] = _dsm(s)
            expect = r"negative|below"
    else:
        files["fp.geojson"] = _fp(rings, props, allow_nan=True)
    return Case("repro", ["import", src, *extra, "--out", "{d}/city.npy"], files, None, f"import {kind}"), expect


def check_assumed(case: Case, base: Path, expect: str) -> None:
    """Run ``case``: exit 0, the bundle written, an ``assumed:`` line of the summary matching
    ``expect``, stderr only ``repro: warning:`` lines."""
    import re

    d = Path(tempfile.mkdtemp(dir=base))
    argv = lay_out(case, d)
    rc, out, err = call(case.prog, argv)
    what = f"{case.what}: {argv}\nstdout: {out!r}\nstderr: {err!r}"
    assert rc == 0 and "Traceback" not in err, what
    assert all(ln.startswith("repro: warning: ") for ln in err.splitlines()), what
    assumed = [ln for ln in out.splitlines() if ln.startswith("  assumed: ")]
    assert any(re.search(expect, ln) for ln in assumed), what
    assert (d / "city.npy").is_file() and (d / "city.json").is_file(), what
    side = json.loads((d / "city.json").read_text())
    assert side["assumptions"] == [ln[len("  assumed: "):] for ln in assumed], what
    TRIED[f"{case.prog} {case.argv[0]} (assumed)"] += 1


@fuzz(40)
@given(case=import_assumed_case())
def test_fuzz_import_repairs_and_defaults_are_said(base, case):
    c, expect = case
    check_assumed(c, base, expect)
    FUZZ_TESTS.add("import-assumed")


def test_zz_count(capsys):
    """How many bad inputs were tried (all of them ended with exit 2 and one line)."""
    total = sum(TRIED.values())
    with capsys.disabled():
        print(f"\n{total} bad inputs tried: " + ", ".join(f"{k} {v}" for k, v in sorted(TRIED.items())))
    if FUZZ_TESTS >= {"map", "import", "metric", "constraints", "viewshed", "place", "coverage", "study", "data", "plus", "train",
                      "report", "tiles", "alias", "sidecar", "tiles-trust", "masks", "repaired", "import-trust", "import-assumed"}:
        assert total >= MIN_CASES, TRIED
    else:
        pytest.skip("not every fuzz test ran")
