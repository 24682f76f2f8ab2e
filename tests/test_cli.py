"""The command line: map -> viewshed -> coverage, one-line errors with exit 2, atomic outputs."""

import contextlib
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import read_only_folder
from repro.interfaces.cli import main
from repro.engine.objective import coverage_fractions, psi_of
from repro.engine.viewsheds import viewshed


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "repro", *args], capture_output=True, text=True, cwd=cwd)


def test_round_trip(tmp_path):
    m = tmp_path / "map.npy"
    r = run("map", "--size", "48", "--seed", "7", "--out", str(m))
    assert r.returncode == 0, r.stderr
    assert "48 x 48 cells at 2 m per cell" in r.stdout
    h = np.load(m)
    assert h.shape == (48, 48) and h.dtype == np.float64
    street = np.argwhere(h == 0)
    s = street[len(street) // 2]
    g = tmp_path / "g.npy"
    r = run("viewshed", "--heights", str(m), "--sensor", f"{s[0]},{s[1]}", "--sensor-height", "0.02", "--out", str(g))
    assert r.returncode == 0, r.stderr
    assert np.array_equal(np.load(g), viewshed(h, s, 0.02))
    sensors = [street[i].tolist() for i in (0, len(street) // 3, len(street) // 2, -1)]
    (tmp_path / "result.json").write_text(json.dumps({"sensors": sensors, "parameters": {"sensor_height": 0.02}}))
    r = run("coverage", "--heights", str(m), "--sensors", str(tmp_path / "result.json"), "--k", "2")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    psi = psi_of([viewshed(h, s_, 0.02) for s_ in sensors], 2)
    assert np.allclose(out["coverage"], coverage_fractions(psi, h), rtol=1e-12)
    assert out["n_sensors"] == 4 and out["k"] == 2 and out["sensor_height"] == 0.02
    assert all(0 < c <= ce <= 1 for c, ce in zip(out["coverage"], out["ceiling"]))


def test_bare_list_and_empty_sensors(tmp_path, capsys):
    h = np.zeros((8, 8))
    h[2:4, 2:4] = 0.5
    np.save(tmp_path / "m.npy", h)
    (tmp_path / "s.json").write_text("[[0, 0], [7, 7]]")
    assert main(["coverage", "--heights", str(tmp_path / "m.npy"), "--sensors", str(tmp_path / "s.json")]) == 0
    assert json.loads(capsys.readouterr().out)["n_sensors"] == 2
    (tmp_path / "e.json").write_text('{"sensors": []}')
    assert main(["coverage", "--heights", str(tmp_path / "m.npy"), "--sensors", str(tmp_path / "e.json")]) == 0
    assert json.loads(capsys.readouterr().out)["coverage"] == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(
    "args, match",
    [
        (["viewshed", "--heights", "{d}/nan.npy", "--sensor", "0,0", "--out", "{d}/o.npy"], "NaN"),
        (["viewshed", "--heights", "{d}/neg.npy", "--sensor", "0,0", "--out", "{d}/o.npy"], ">= 0"),
        (["viewshed", "--heights", "{d}/flat3d.npy", "--sensor", "0,0", "--out", "{d}/o.npy"], "2D"),
        (["viewshed", "--heights", "{d}/ok.npy", "--sensor", "9,0", "--out", "{d}/o.npy"], "outside"),
        (["viewshed", "--heights", "{d}/ok.npy", "--sensor", "0,0", "--out", "{d}/nodir/o.npy"], "does not exist"),
        (["viewshed", "--heights", "{d}/missing.npy", "--sensor", "0,0", "--out", "{d}/o.npy"], "does not exist"),
        (["viewshed", "--heights", "{d}/junk.npy", "--sensor", "0,0", "--out", "{d}/o.npy"], "cannot read"),
        (["viewshed", "--heights", "{d}/ok.png", "--sensor", "0,0", "--out", "{d}/o.npy"], "masks:"),
        (["coverage", "--heights", "{d}/ok.npy", "--sensors", "{d}/bad.json"], "valid JSON"),
        (["coverage", "--heights", "{d}/ok.npy", "--sensors", "{d}/off.json"], "inside"),
        (["coverage", "--heights", "{d}/ok.npy", "--sensors", "{d}/s.json", "--weights", "1,0.5"], "need 3 weights"),
        (["coverage", "--heights", "{d}/roof.npy", "--sensors", "{d}/s.json"], "no street cell"),
        (["map", "--size", "48", "--crop-px", "50", "--out", "{d}/o.npy"], "multiple"),
        (["map", "--size", "32", "--source", "masks:{d}/none", "--out", "{d}/o.npy"], "does not exist"),
    ],
)
def test_bad_input_one_line_exit_2_no_output(tmp_path, args, match):
    d = tmp_path
    np.save(d / "nan.npy", np.array([[0.0, np.nan], [0, 0]]))
    np.save(d / "neg.npy", np.array([[0.0, -1], [0, 0]]))
    np.save(d / "flat3d.npy", np.zeros((2, 2, 2)))
    np.save(d / "ok.npy", np.zeros((4, 4)))
    np.save(d / "roof.npy", np.ones((4, 4)) * 0.5)
    (d / "junk.npy").write_bytes(b"\x93NUMPY garbage")
    (d / "ok.png").write_bytes(b"png?")
    (d / "bad.json").write_text("{sensors: ")
    (d / "off.json").write_text('{"sensors": [[0, 0], [4, 1]]}')
    (d / "s.json").write_text('{"sensors": [[0, 0]]}')
    r = run(*[a.format(d=d) for a in args])
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("repro: error:") and match in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (d / "o.npy").exists()
    assert not [p for p in d.iterdir() if ".tmp-" in p.name]


def test_argparse_errors_exit_2(tmp_path):
    r = run("viewshed", "--heights", "x.npy", "--sensor", "a,b", "--out", "o.npy")
    assert r.returncode == 2 and "ROW,COL" in r.stderr
    r = run("map", "--size", "0", "--out", str(tmp_path / "o.npy"))
    assert r.returncode == 2 and ">= 1" in r.stderr


def test_failed_write_leaves_old_file(tmp_path, monkeypatch):
    from repro.base import files as io

    dest = tmp_path / "out.npy"
    np.save(dest, np.arange(3))

    def boom(f, arr):
        f.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(io.np, "save", boom)
    with pytest.raises(OSError):
        io.save_npy(dest, np.zeros(5))
    monkeypatch.undo()
    assert np.array_equal(np.load(dest), np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["out.npy"]


def test_place_round_trip(tmp_path):
    m = tmp_path / "map.npy"
    assert run("map", "--size", "48", "--seed", "2", "--out", str(m)).returncode == 0
    out = tmp_path / "result.json"
    r = run("place", "--heights", str(m), "--method", "lazy", "--k", "3", "--target", "0.9", "--seed", "1",
            "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "placed" in r.stdout and "stopped: target" in r.stdout
    res = json.loads(out.read_text())
    for key in ("sensors", "coverage", "coverage_of_ceiling", "ceiling", "stop_reason", "parameters", "gains", "timings"):
        assert key in res
    assert res["parameters"]["method"] == "lazy" and res["parameters"]["eps"] == 0.01
    r = run("coverage", "--heights", str(m), "--sensors", str(out))
    assert r.returncode == 0, r.stderr
    cov = json.loads(r.stdout)
    assert np.allclose(cov["coverage"], res["coverage"][-1], rtol=1e-12)
    assert np.allclose(cov["ceiling"], res["ceiling"], rtol=1e-12)
    assert cov["coverage"][-1] >= 0.9
    # every method runs from the command line
    for method in ("greedy", "stochastic", "parallel", "random"):
        o = tmp_path / f"{method}.json"
        r = run("place", "--heights", str(m), "--method", method, "--out", str(o), "--quiet")
        assert r.returncode == 0, (method, r.stderr)
        assert json.loads(o.read_text())["parameters"]["method"] == method


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--k", "0"], ">= 1"),
        (["--weights", "1,0.5"], "need 3 weights"),
        (["--target", "1.5"], "target"),
        (["--target", "0"], "target"),
        (["--eps", "1"], "eps"),
        (["--sensor-height", "-1"], "sensor height"),
    ],
)
def test_place_bad_input(tmp_path, extra, match):
    m = tmp_path / "map.npy"
    np.save(m, np.zeros((8, 8)))
    r = run("place", "--heights", str(m), "--out", str(tmp_path / "o.json"), *extra)
    assert r.returncode == 2 and match in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "o.json").exists()


def test_place_no_candidate_and_weights_warning(tmp_path):
    m = tmp_path / "roof.npy"
    np.save(m, np.full((8, 8), 0.5))
    r = run("place", "--heights", str(m), "--out", str(tmp_path / "o.json"))
    assert r.returncode == 2 and "no street cell" in r.stderr
    h = np.zeros((10, 10))
    h[3:6, 3:6] = 0.6
    np.save(m, h)
    r = run("place", "--heights", str(m), "--weights", "0.25,0.5,1", "--out", str(tmp_path / "o.json"), "--quiet")
    assert r.returncode == 0 and "repro: warning:" in r.stderr and "not submodular" in r.stderr


# --------------------------------------------------------------------------------------------
# Reliability (issue 7): every bad input ends with exit 2, one line on stderr, nothing written
# --------------------------------------------------------------------------------------------


def _small_map(tmp_path, name="m.npy"):
    h = np.zeros((8, 8))
    h[2:4, 2:4] = 0.5
    np.save(tmp_path / name, h)
    return h, str(tmp_path / name)


def _one_error(capsys, rc, *match, prefix="repro: error:"):
    """rc 2 (or argparse's SystemExit 2) and exactly one error line (after argparse's usage block)."""
    err = capsys.readouterr().err
    lines = err.splitlines()
    if lines and lines[0].startswith("usage:"):
        lines = [ln for ln in lines[1:] if not ln.startswith(" ")]
        prefix = prefix.split(":")[0]
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith(prefix), err
    assert "Traceback" not in err
    for m in match:
        assert m in lines[0], err
    return lines[0]


def _main_rc(argv, entry=main):
    try:
        return entry(argv)
    except SystemExit as e:
        return e.code


def _files(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.mark.parametrize("sh", ["nan", "-1", "inf", "-0.5"])
def test_coverage_rejects_sensor_heights_place_rejects(tmp_path, capsys, sh):
    _, m = _small_map(tmp_path)
    rc = _main_rc(["coverage", "--heights", m, f"--sensor-height={sh}"])
    _one_error(capsys, rc, "sensor height")


def test_coverage_counts_a_repeated_location_once(tmp_path, capsys):
    _, m = _small_map(tmp_path)
    (tmp_path / "dup.json").write_text('{"sensors": [[0, 0], [7, 7], [0, 0], [7, 7], [0, 0]]}')
    (tmp_path / "once.json").write_text('{"sensors": [[0, 0], [7, 7]]}')
    assert main(["coverage", "--heights", m, "--sensors", str(tmp_path / "dup.json")]) == 0
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("repro: warning:") and "3 repeated" in lines[0], out.err
    dup = json.loads(out.out)
    assert main(["coverage", "--heights", m, "--sensors", str(tmp_path / "once.json")]) == 0
    once = json.loads(capsys.readouterr().out)
    assert dup["n_sensors"] == 2 and dup["coverage"] == once["coverage"] and dup["f_k"] == once["f_k"]


def test_coverage_sensor_on_a_building_needs_anywhere(tmp_path, capsys):
    _, m = _small_map(tmp_path)
    s = tmp_path / "roof.json"
    s.write_text('{"sensors": [[0, 0], [2, 3]]}')
    rc = main(["coverage", "--heights", m, "--sensors", str(s)])
    _one_error(capsys, rc, "(2, 3)", "building", "--anywhere")
    assert main(["coverage", "--heights", m, "--sensors", str(s), "--anywhere"]) == 0
    assert json.loads(capsys.readouterr().out)["n_sensors"] == 2
    # a result placed anywhere says so in its parameters: accepted as it is
    s.write_text('{"sensors": [[0, 0], [2, 3]], "parameters": {"candidates": "anywhere"}}')
    assert main(["coverage", "--heights", m, "--sensors", str(s)]) == 0
    assert json.loads(capsys.readouterr().out)["candidates"] == "anywhere"


@pytest.mark.parametrize("cmd", ["coverage", "viewshed", "place"])
def test_no_free_volume_is_an_error(tmp_path, capsys, cmd):
    full = tmp_path / "full.npy"
    np.save(full, np.ones((6, 6)))
    args = {"coverage": ["--anywhere"], "viewshed": ["--sensor", "0,0", "--out", str(tmp_path / "g.npy")],
            "place": ["--anywhere", "--quiet", "--out", str(tmp_path / "r.json")]}[cmd]
    _one_error(capsys, main([cmd, "--heights", str(full), *args]), "no free volume", "--top")
    assert _files(tmp_path) == ["full.npy"]


def _npy_bytes(arr, allow_pickle=False):
    import io as _io

    buf = _io.BytesIO()
    np.save(buf, arr, allow_pickle=allow_pickle)
    return buf.getvalue()


@pytest.mark.parametrize(
    "content, match",
    [
        (b"", "empty"),
        (_npy_bytes(np.zeros((8, 8)))[:90], "cannot read"),
        (_npy_bytes(np.zeros((8, 8)))[:-5], "cannot read"),
        (_npy_bytes(np.array([[{"a": 1}, 2], [3, 4]], dtype=object), allow_pickle=True), "cannot read"),
        (_npy_bytes(np.zeros((4, 4), dtype=complex)), "real numbers"),
        (_npy_bytes(np.zeros((4, 4), dtype="m8[s]")), "real numbers"),
        (_npy_bytes(np.array([["a", "b"], ["c", "d"]])), "real numbers"),
        (b"\x93NUMPY\x01\x00\x76\x00{'descr': '<f8', 'fortran_order': False, 'shape': (10000000, 10000000), }"
         + b" " * 50 + b"\n", "cannot read"),
    ],
    ids=["empty", "header-cut", "data-cut", "pickled-objects", "complex", "timedelta", "strings", "huge-shape"],
)
def test_damaged_or_wrong_npy_is_one_line(tmp_path, capsys, content, match):
    p = tmp_path / "bad.npy"
    p.write_bytes(content)
    rc = main(["viewshed", "--heights", str(p), "--sensor", "0,0", "--out", str(tmp_path / "g.npy")])
    _one_error(capsys, rc, match, "bad.npy")
    assert _files(tmp_path) == ["bad.npy"]


def test_npz_under_a_npy_name(tmp_path, capsys):
    p = tmp_path / "z.npy"
    with open(p, "wb") as f:
        np.savez(f, a=np.zeros((4, 4)))
    _one_error(capsys, _main_rc(["coverage", "--heights", str(p)]), ".npz")


@pytest.mark.parametrize("cmd", ["map", "place"])
def test_negative_seed_rejected_by_the_parser(tmp_path, capsys, cmd):
    _, m = _small_map(tmp_path)
    args = ["map", "--size", "32"] if cmd == "map" else ["place", "--heights", m, "--quiet"]
    rc = _main_rc([*args, "--seed", "-1", "--out", str(tmp_path / "o")])
    line = _one_error(capsys, rc, "--seed", ">= 0")
    assert "Traceback" not in line and not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "params, key",
    [
        ({"k": "3"}, "k"), ({"k": [3]}, "k"), ({"k": -1}, "k"), ({"k": 0}, "k"), ({"k": 2.5}, "k"),
        ({"k": True}, "k"), ({"k": float("nan")}, "k"), ({"k": None}, "k"),
        ({"weights": "1,0.5,0.25"}, "weights"), ({"weights": [1, "a", 0.25]}, "weights"),
        ({"weights": [1, float("nan"), 0.25]}, "weights"), ({"weights": [1, -0.5, 0.25]}, "weights"),
        ({"weights": {"w": 1}}, "weights"), ({"weights": []}, "weights"), ({"k": 3, "weights": [1, 0.5]}, "weights"),
        ({"top": "1"}, "top"), ({"top": -1}, "top"), ({"top": float("inf")}, "top"),
        ({"sensor_height": float("nan")}, "sensor_height"), ({"sensor_height": -1}, "sensor_height"),
        ({"candidates": "roof"}, "candidates"), ("k=3", "parameters"),
    ],
)
def test_malformed_parameters_in_a_sensors_file(tmp_path, capsys, params, key):
    _, m = _small_map(tmp_path)
    s = tmp_path / "res.json"
    s.write_text(json.dumps({"sensors": [[0, 0]], "parameters": params}))
    rc = main(["coverage", "--heights", m, "--sensors", str(s)])
    _one_error(capsys, rc, "res.json", key)


def test_coverage_other_k_than_the_file_uses_default_weights(tmp_path, capsys):
    _, m = _small_map(tmp_path)
    s = tmp_path / "k3.json"
    s.write_text(json.dumps({"sensors": [[0, 0], [7, 7]], "parameters": {"k": 3, "weights": [1, 0.9, 0.8]}}))
    assert main(["coverage", "--heights", m, "--sensors", str(s), "--k", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["k"] == 2 and out["weights"] == [1.0, 0.5]
    assert main(["coverage", "--heights", m, "--sensors", str(s)]) == 0  # the file's own k: its weights
    assert json.loads(capsys.readouterr().out)["weights"] == [1.0, 0.9, 0.8]


@pytest.mark.parametrize(
    "args, match",
    [
        (["--size", "8"], ["--size", "16 and 1024"]),
        (["--size", "2000"], ["--size", "16 and 1024"]),
        (["--size", "10000000000"], ["--size"]),
        (["--size", "32", "--crop-px", "4096"], ["--crop-px", "32 and 2048"]),
        (["--size", "8", "--crop-px", "16"], ["--crop-px", "32 and 2048"]),
        (["--size", "48", "--crop-px", "50"], ["--crop-px", "multiple of --size"]),
        (["--size", "64", "--crop-px", "32"], ["--crop-px", "multiple of --size"]),
        (["--size", "32", "--source", "osm"], ["unknown environment source"]),
        (["--size", "32", "--source", "masks:"], ["masks:DIR"]),
    ],
)
def test_map_size_and_crop_state_the_real_range(tmp_path, capsys, args, match):
    rc = _main_rc(["map", *args, "--out", str(tmp_path / "o.npy")])
    _one_error(capsys, rc, *match)
    assert _files(tmp_path) == []


def test_map_size_range_holds_at_its_ends(tmp_path):
    assert main(["map", "--size", "16", "--out", str(tmp_path / "a.npy")]) == 0
    assert np.load(tmp_path / "a.npy").shape == (16, 16)
    assert main(["map", "--size", "4", "--crop-px", "32", "--out", str(tmp_path / "b.npy")]) == 0
    assert np.load(tmp_path / "b.npy").shape == (4, 4)


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--target=nan"], "target"), (["--target=inf"], "target"), (["--target=-0.5"], "target"),
        (["--eps=nan"], "eps"), (["--eps=-0.1"], "eps"), (["--eps=inf"], "eps"),
        (["--top=nan"], "top"), (["--top=-1"], "top"), (["--top=0"], "top"), (["--top=1e300"], "top"),
        (["--top=0.2"], "obstacles reach"),
        (["--sample-eps=0"], "sample eps"), (["--sample-eps=nan"], "sample eps"), (["--sample-eps=1"], "sample eps"),
        (["--max-table-gib=-1"], "max table"), (["--max-table-gib=nan"], "max table"),
        (["--weights=1,nan,0.25"], "weights"), (["--weights=1,-1,0.25"], "weights"), (["--weights=0,0,0"], "weight"),
        (["--weights=1,0.5,0.25,0.1"], "need 3 weights"), (["--weights="], "weights"),
        (["--k=1000"], "k"), (["--max-sensors=0"], ">= 1"),
        (["--method", "lazy", "--model", "x.pt"], "only used with --method surrogate"),
        (["--method", "surrogate"], "needs --model"),
    ],
)
def test_place_bad_numbers_one_line(tmp_path, capsys, extra, match):
    _, m = _small_map(tmp_path)
    rc = _main_rc(["place", "--heights", m, "--quiet", "--out", str(tmp_path / "o.json"), *extra])
    _one_error(capsys, rc, match)
    assert _files(tmp_path) == ["m.npy"]


@pytest.mark.parametrize("content", [b"not a model", b"{}", b"PK\x03\x04 zip?", None])
def test_place_model_not_a_model(tmp_path, capsys, content):
    _, m = _small_map(tmp_path)
    model = tmp_path / "net.pt"
    if content is None:
        model.mkdir()
    else:
        model.write_bytes(content)
    rc = main(["place", "--heights", m, "--method", "surrogate", "--model", str(model), "--device", "cpu",
               "--quiet", "--out", str(tmp_path / "o.json")])
    _one_error(capsys, rc, "net.pt")
    assert not (tmp_path / "o.json").exists()


@pytest.mark.parametrize("cmd", ["viewshed", "coverage"])
@pytest.mark.parametrize(
    "heights, match",
    [
        (np.zeros(8), "2D"), (np.zeros((2, 2, 2)), "2D"), (np.zeros((1, 8)), "2 x 2"), (np.zeros((0, 0)), "2 x 2"),
        (np.zeros((4, 4), dtype=bool), "real numbers"), (np.full((4, 4), np.nan), "NaN"),
        (np.full((4, 4), -0.5), ">= 0"), (np.full((4, 4), 1.5), "obstacles reach"),
    ],
)
def test_bad_height_maps(tmp_path, capsys, cmd, heights, match):
    p = tmp_path / "h.npy"
    np.save(p, heights)
    args = ["--sensor", "0,0", "--out", str(tmp_path / "g.npy")] if cmd == "viewshed" else []
    _one_error(capsys, main([cmd, "--heights", str(p), *args]), match)
    assert _files(tmp_path) == ["h.npy"]


def test_viewshed_sensor_off_the_map_and_bad_model(tmp_path, capsys):
    _, m = _small_map(tmp_path)
    for s in ("8,0", "0,8", "-1,0", "100000000000,0"):
        rc = _main_rc(["viewshed", "--heights", m, f"--sensor={s}", "--out", str(tmp_path / "g.npy")])
        _one_error(capsys, rc, "outside")
    _one_error(capsys, _main_rc(["viewshed", "--heights", m, "--sensor", "0,0", "--model", "x", "--out",
                                 str(tmp_path / "g.npy")]), "--model")
    assert _files(tmp_path) == ["m.npy"]


@pytest.mark.parametrize("cmd", ["map", "viewshed", "place"])
def test_outputs_that_cannot_be_written(tmp_path, capsys, cmd):
    _, m = _small_map(tmp_path)
    (tmp_path / "ro").mkdir()
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    args = {"map": ["map", "--size", "16"], "viewshed": ["viewshed", "--heights", m, "--sensor", "0,0"],
            "place": ["place", "--heights", m, "--quiet"]}[cmd]
    before = _files(tmp_path)
    for out, match in [("ro/o", "cannot write"), ("adir", "is a folder"), ("afile/o", "is a file"),
                       ("missing/o", "does not exist")]:
        with read_only_folder(tmp_path / "ro"):
            rc = main([*args, "--out", str(tmp_path / out)])
        _one_error(capsys, rc, match)
        assert _files(tmp_path) == before


def test_atomic_path_read_only_folder_is_a_repro_error(tmp_path):
    from repro.base import files as io
    from repro.base.errors import ReproError

    with read_only_folder(tmp_path):
        with pytest.raises(ReproError, match="cannot write"):
            io.save_npy(tmp_path / "a.npy", np.zeros(3))
        with pytest.raises(ReproError, match="cannot write"):
            io.check_output(tmp_path / "a.npy")
    assert _files(tmp_path) == []


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "valid JSON"), ("[" * 100000, "valid JSON"), ('{"sensors": 5}', "pairs"),
        ('{"sensors": {"a": 1}}', "pairs"), ('{"sensors": [[true, false]]}', "integer"),
        ('{"sensors": [[1.5, 0]]}', "integer"), ('{"sensors": [[NaN, 0]]}', "integer"),
        ('{"sensors": [[1e30, 0]]}', "integer"), ('{"sensors": [[0, 0, 0]]}', "pairs"),
        ('{"sensors": [[9, 0]]}', "inside"), ('{"sensors": [[0, -1]]}', "inside"), ('{"other": 1}', "no 'sensors'"),
        ("null", "no 'sensors'"),
    ],
)
def test_malformed_sensors_files(tmp_path, capsys, text, match):
    _, m = _small_map(tmp_path)
    s = tmp_path / "s.json"
    s.write_text(text)
    _one_error(capsys, main(["coverage", "--heights", m, "--sensors", str(s)]), match)


def test_sensors_file_not_utf8_or_a_folder(tmp_path, capsys):
    _, m = _small_map(tmp_path)
    (tmp_path / "b.json").write_bytes(b"\xff\xfe\x00garbage")
    _one_error(capsys, main(["coverage", "--heights", m, "--sensors", str(tmp_path / "b.json")]), "valid JSON")
    (tmp_path / "d.json").mkdir()
    _one_error(capsys, main(["coverage", "--heights", m, "--sensors", str(tmp_path / "d.json")]), "folder")
    _one_error(capsys, main(["coverage", "--heights", str(tmp_path / "d.json")]), "folder")


# ---- the python -m entry points the workflow calls ------------------------------------------


def _study(tmp_path, *extra):
    def _main(argv):
        return main(["study", *argv])

    base = {"--batch": "0", "--n-batches": "1", "--n-maps": "2", "--size": "16", "--crop-px": "32",
            "--methods": "lazy", "--summary": str(tmp_path / "out" / "s.parquet"),
            "--traces": str(tmp_path / "out" / "t.parquet")}
    for a in extra:
        k, v = a.split("=", 1)
        base[k] = v
    return _main_rc(["batch", *[f"{k}={v}" for k, v in base.items()]], _main)


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--n-maps=0"], "--n-maps"), (["--n-batches=0"], "--n-batches"), (["--batch=1"], "--batch"),
        (["--batch=-1"], "--batch"), (["--size=-4"], "--size"), (["--size=5"], "multiple of --size"),
        (["--crop-px=16"], "--crop-px"), (["--map-seed=-1"], "--map-seed"), (["--methods=lazy,foo"], "foo"),
        (["--methods="], "--methods"), (["--methods=surrogate:nn"], "needs a model"), (["--seeds=-1"], "--seeds"),
        (["--seeds=a"], "--seeds"), (["--spread-seeds=x"], "--spread-seeds"), (["--thresholds=0.7,x"], "--thresholds"),
        (["--thresholds=1.5"], "--thresholds"), (["--k=0"], "--k"), (["--eps=nan"], "--eps"),
        (["--target=2"], "--target"), (["--models=x"], "NAME=PATH"), (["--models=nn=/no/such.pt"], "does not exist"),
        (["--source=osm"], "unknown environment source"),
        (["--crops=grid"], "masks:DIR or osm:SPEC"), (["--crops=tiles"], "--crops"),
        (["--crops=grid", "--source=osm:helsinki", "--n-maps=100000"], "non-overlapping squares"),
    ],
)
def test_study_batch_bad_input(tmp_path, capsys, extra, match):
    rc = _study(tmp_path, *extra)
    _one_error(capsys, rc, match, prefix="repro study: error:")
    assert _files(tmp_path) == []


def test_study_batch_outputs_that_cannot_be_written(tmp_path, capsys):
    (tmp_path / "ro").mkdir()
    (tmp_path / "afile").write_text("x")
    same = str(tmp_path / "x.parquet")
    for extra, match in [([f"--summary={same}", f"--traces={same}"], "different"),
                         ([f"--traces={tmp_path / 'afile' / 't.parquet'}"], "afile"),
                         ([f"--summary={tmp_path / 'ro' / 'sub' / 's.parquet'}"], "cannot create"),
                         ([f"--summary={tmp_path / 'ro' / 's.parquet'}"], "cannot write")]:
        with read_only_folder(tmp_path / "ro"):
            rc = _study(tmp_path, *extra)
        _one_error(capsys, rc, match, prefix="repro study: error:")
        assert _files(tmp_path) == ["afile", "ro"]


def _surrogate(*argv):
    return _main_rc(list(argv), lambda a: main(["surrogate", *a]))


def _manifest(folder, name, seeds, complete=True, eps=0.0, files=False):
    folder.mkdir(parents=True, exist_ok=True)
    chunks = []
    for i, s in enumerate(seeds):
        fs = {}
        for key, arr in (("x", np.zeros((2, 4, 16, 16), np.float32)), ("y", np.zeros((2, 4, 16, 16), np.float32)),
                         ("mask", np.zeros((2, 16, 16), np.uint8))):
            rel = f"map{i:05d}.{key}.npy"
            if files:
                np.save(folder / rel, arr)
            fs[key] = {"path": rel, "sha256": "0" * 64, "bytes": (folder / rel).stat().st_size if files else 1}
        chunks.append({"map": i, "map_seed": s, "split": "train" if i else "val", "n": 2, "files": fs})
    params = {"eps": eps, "size": 16, "crop_px": 32, "source": "synthetic", "k": 3, "target": 0.5,
              "max_sensors": 200, "label_weights": [1.0, 0.5, 0.25], "where": "street"}
    data = {"format": 1, "name": name, "kind": "greedy", "params": params, "chunks": chunks, "complete": complete}
    (folder / "manifest.json").write_text(json.dumps(data))
    return data


def test_surrogate_data_bad_input(tmp_path, capsys):
    base = ["data", "--out", str(tmp_path / "ds"), "--name", "d0", "--eps", "0", "--map-seed", "0", "--size", "16",
            "--crop-px", "32"]
    for extra, match in [(["--n-maps", "0"], "--n-maps"), (["--n-maps", "1"], "--n-maps"),
                         (["--n-maps", "3", "--size", "-1"], "--size"),
                         (["--n-maps", "3", "--map-seed", "-5"], "--map-seed"),
                         (["--n-maps", "3", "--val-fraction", "1"], "val fraction"),
                         (["--n-maps", "3", "--split-seed", "-1"], "--split-seed"),
                         (["--n-maps", "3", "--crop-px", "4096"], "--crop-px"),
                         (["--n-maps", "3", "--eps", "nan"], "eps"),
                         (["--n-maps", "3", "--source", "masks:/no/such"], "does not exist")]:
        _one_error(capsys, _surrogate(*base, *extra), match, prefix="repro surrogate: error:")
        assert _files(tmp_path) == []
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "manifest.json").write_text("{corrupt")
    _one_error(capsys, _surrogate(*base, "--n-maps", "3"), "valid JSON", prefix="repro surrogate: error:")
    _manifest(tmp_path / "ds", "d0", [0, 1])  # another setup: built with other parameters
    _one_error(capsys, _surrogate(*base, "--n-maps", "3"), "other parameters",
               prefix="repro surrogate: error:")
    assert _files(tmp_path) == ["ds", "ds/manifest.json"]


@pytest.mark.parametrize(
    "corrupt, match",
    [
        ("missing", "does not exist"), ("{", "valid JSON"), ("[]", "malformed"), ('{"format": 2}', "format"),
        ('{"format": 1, "name": "d0", "params": {}, "chunks": 3}', "chunks"),
        ('{"format": 1, "name": "d0", "params": {}, "chunks": [{"map_seed": 0}]}', "chunk 0"),
        ("incomplete", "not complete"), ("shared", "share"),
    ],
)
def test_surrogate_plus_bad_manifests(tmp_path, capsys, corrupt, match):
    _manifest(tmp_path / "deps", "deps", [100, 101], eps=0.05)
    d0 = tmp_path / "d0"
    if corrupt == "incomplete":
        _manifest(d0, "d0", [0, 1], complete=False)
    elif corrupt == "shared":
        _manifest(d0, "d0", [100, 1])
    elif corrupt != "missing":
        d0.mkdir()
        (d0 / "manifest.json").write_text(corrupt)
    before = _files(tmp_path)
    rc = _surrogate("plus", "--out", str(tmp_path / "dplus"), "--d0", str(d0), "--deps", str(tmp_path / "deps"))
    _one_error(capsys, rc, match, prefix="repro surrogate: error:")
    assert _files(tmp_path) == before


def test_surrogate_train_bad_input(tmp_path, capsys):
    _manifest(tmp_path / "ds", "d", [0, 1], files=True)
    base = ["train", "--data", str(tmp_path / "ds"), "--out", str(tmp_path / "net"), "--epochs", "1"]
    before = _files(tmp_path)
    for extra, match in [(["--config", "{bad json"], "--config"), (["--config", "[1, 2]"], "--config"),
                         (["--config", '{"growth_rate": "x"}'], "growth_rate"), (["--config", '{"nope": 1}'], "nope"),
                         (["--config", '{"down_blocks": [2, 2], "up_blocks": [2]}'], "same length"),
                         (["--epochs", "0"], "--epochs"), (["--lr", "nan"], "learning rate"),
                         (["--max-train", "0"], "--max-train"), (["--device", "tpu9"], "device")]:
        _one_error(capsys, _surrogate(*base, *extra), match, prefix="repro surrogate: error:")
        assert _files(tmp_path) == before
    (tmp_path / "ds" / "map00001.x.npy").write_bytes(b"garbage")
    _one_error(capsys, _surrogate(*base), "map00001.x.npy", prefix="repro surrogate: error:")
    rc = _surrogate("train", "--data", str(tmp_path / "nothere"), "--out", str(tmp_path / "net"), "--epochs", "1")
    _one_error(capsys, rc, "does not exist", prefix="repro surrogate: error:")
    assert not (tmp_path / "net").exists()


@pytest.mark.parametrize(
    "text, match",
    [
        (None, "does not exist"), ("[", "valid JSON"), ('{"id": "x"}', "JSON list"), ("[1]", "row 0"),
        ('[{"id": "x", "claim": "c", "paper": "p", "reproduced": "r"}]', "status"),
        ('[{"id": "x", "claim": "c", "paper": "p", "reproduced": "r", "status": "maybe"}]', "maybe"),
        ('[{"id": 3, "claim": "c", "paper": "p", "reproduced": "r", "status": "reproduced"}]', "id"),
    ],
)
def test_report_index_bad_claims(tmp_path, capsys, text, match):
    def rmain(argv):
        return main(["report", *argv])

    c = tmp_path / "c.json"
    if text is not None:
        c.write_text(text)
    rc = _main_rc(["index", "--claims", str(c), "--profile", "ci", "--commit", "abc", "--out",
                   str(tmp_path / "index.html")], rmain)
    _one_error(capsys, rc, match, prefix="repro report: error:")
    assert not (tmp_path / "index.html").exists()
    rc = _main_rc(["index", "--profile", "ci", "--commit", "abc", "--out", str(tmp_path / "no" / "i.html")], rmain)
    _one_error(capsys, rc, "does not exist", prefix="repro report: error:")
