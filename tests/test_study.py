"""The study: batches, per-map counts, paired tests, the batch command."""

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from repro.analyses import batches as study


def test_batches_partition_the_maps():
    b = study.batches(10, 3)
    assert sorted(sum(b, [])) == list(range(10)) and len(b) == 3
    assert study.map_seeds(3, 1000) == [1000, 1001, 1002]


def test_needed():
    cov = np.array([[0.5, 0.1], [0.8, 0.6], [0.95, 0.91]])
    assert study.needed(cov, 0.6) == 2 and study.needed(cov, 0.9) == 3 and study.needed(cov, 0.95) is None


@pytest.fixture(scope="module")
def tiny():
    return study.run_batch(range(3), n_maps=3, map_seed=1000, size=32, crop_px=64, spread_methods=["random"],
                           spread_seeds=[1])


def test_run_batch_tables(tiny):
    summary, traces, timings = tiny
    assert set(summary["method"]) == {"lazy", "parallel", "random"}
    assert len(summary) == 3 * 3 + 3  # three methods, plus random with a second seed, on three maps
    for _, row in summary.iterrows():
        t = traces[(traces["map"] == row["map"]) & (traces["method"] == row["method"]) & (traces["seed"] == row["seed"])]
        assert len(t) == row["n_sensors"] and t["step"].tolist() == list(range(1, len(t) + 1))
        assert np.all(np.diff(t["order3"]) >= -1e-12)
        if not pd.isna(row["n90"]):
            assert t["order3"].iloc[row["n90"] - 1] >= 0.9 and (row["n90"] == 1 or t["order3"].iloc[row["n90"] - 2] < 0.9)
        assert row["n70"] <= row["n90"]
    again, again_traces, again_timings = study.run_batch(range(3), n_maps=3, map_seed=1000, size=32, crop_px=64,
                                                         spread_methods=["random"], spread_seeds=[1])
    assert summary.equals(again) and traces.equals(again_traces)  # same seeds, same study, every column
    assert not {"build_s", "run_s"} & set(summary)  # what varies between runs lives apart
    assert len(timings) == len(summary) and (timings["run_s"] > 0).all()


def test_tables_are_the_same_bytes_on_a_rerun_and_timings_join_back(tiny, tmp_path):
    summary, traces, timings = tiny
    study.write_tables(summary, traces, tmp_path / "summary_0.parquet", tmp_path / "traces_0.parquet", timings)
    assert (tmp_path / "timings_0.parquet").exists()
    again = study.run_batch(range(3), n_maps=3, map_seed=1000, size=32, crop_px=64, spread_methods=["random"],
                            spread_seeds=[1])
    (tmp_path / "b").mkdir()
    study.write_tables(*again[:2], tmp_path / "b" / "summary_0.parquet", tmp_path / "b" / "traces_0.parquet", again[2])
    for name in ("summary_0.parquet", "traces_0.parquet"):
        assert (tmp_path / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    joined = study.load_summary([tmp_path / "summary_0.parquet"])
    assert len(joined) == len(summary) and joined["run_s"].notna().all()
    assert study.timings_path("x/surrogate_summary_1.parquet").name == "surrogate_timings_1.parquet"


def test_paired_tests():
    rows = []
    rng = np.random.default_rng(0)
    for m in range(30):
        base = int(rng.integers(10, 40))
        rows += [{"map": m, "method": "a", "n90": base}, {"map": m, "method": "b", "n90": base},
                 {"map": m, "method": "c", "n90": base + 5 + int(rng.integers(0, 3))}]
    df = pd.DataFrame(rows)
    df.loc[df.index[-1], "n90"] = pd.NA  # a map where c never got there: counts as the censor value
    t = study.paired_tests(df, "n90", ["a", "b", "c"], censor=201)
    ab = t[(t.a == "a") & (t.b == "b")].iloc[0]
    ac = t[(t.a == "a") & (t.b == "c")].iloc[0]
    assert ab["p"] == 1.0 and ab["median a - b"] == 0
    assert ac["p"] < 1e-5 and ac["median a - b"] < 0 and ac["a better on"] == 30


def test_non_inferiority_within_a_margin():
    rng = np.random.default_rng(1)
    rows = []
    for m in range(40):
        base = int(rng.integers(20, 60))
        rows += [{"map": m, "method": "ref", "n90": base},
                 {"map": m, "method": "same", "n90": base + int(rng.integers(-2, 3))},  # within +-2
                 {"map": m, "method": "worse", "n90": base + 8 + int(rng.integers(0, 3))}]
    df = pd.DataFrame(rows)
    ok = study.non_inferiority(df, "n90", "ref", "same", censor=201, margin=4)
    assert ok["p"] < 1e-4 and ok["maps"] == 40 and ok["margin"] == 4
    bad = study.non_inferiority(df, "n90", "ref", "worse", censor=201, margin=4)
    assert bad["p"] > 0.99 and bad["median other - ref"] >= 8
    # a margin the data sit on: no evidence either way
    assert study.non_inferiority(df, "n90", "ref", "worse", censor=201, margin=9)["p"] > 0.01
    with pytest.raises(ValueError, match="needs runs"):
        study.non_inferiority(df, "n90", "ref", "nobody", censor=201, margin=4)


def test_batch_command(tmp_path):
    s, t = tmp_path / "s.parquet", tmp_path / "t.parquet"
    r = subprocess.run([sys.executable, "-m", "repro", "study", "batch", "--batch", "1", "--n-batches", "2",
                        "--n-maps", "3", "--size", "32", "--crop-px", "64", "--methods", "lazy,random",
                        "--summary", str(s), "--traces", str(t)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    summary = pd.read_parquet(s)
    assert sorted(summary["map"].unique()) == [1] and set(summary["method"]) == {"lazy", "random"}
    assert len(pd.read_parquet(t)) == summary["n_sensors"].sum()
