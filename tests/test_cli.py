"""The command line: map -> viewshed -> coverage, one-line errors with exit 2, atomic outputs."""

import json
import subprocess
import sys

import numpy as np
import pytest

from repro.cli import main
from repro.coverage import coverage_fractions, psi_of
from repro.visibility import viewshed


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "repro.cli", *args], capture_output=True, text=True, cwd=cwd)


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
    from repro import io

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
