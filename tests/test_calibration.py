"""Calibration: the distance to the paper, per-scale statistics, sensitivity variants."""

import numpy as np
import pandas as pd
import pytest

from repro import calibration as cal
from repro import study
from repro.environments import STOREY_M, sample_environment
from repro.errors import ReproError
from repro.placement import Problem, place
from repro.visibility import candidate_cells, total_viewshed, viewshed_r3


def test_distance_is_zero_at_the_paper():
    s = dict(cal.PAPER, alg1_under_100=True, no_gap_70=True, random_worse_90=True, some_stall=True)
    d = cal.distance(s)
    assert d["D"] == 0 and d["fails"] == []
    s2 = dict(s, alg1_n90=48, no_gap_70=False)  # one number off by 100%, one statement failed
    d2 = cal.distance(s2)
    assert d2["D"] == pytest.approx(1.0 / 4 + 0.25) and d2["fails"] == ["no_gap_70"]


def test_scale_statistics_and_coverage_at():
    summary, traces, _ = study.run_batch(range(4), n_maps=4, map_seed=2000, size=32, crop_px=64)
    s = cal.scale_statistics(summary, traces)
    assert s["maps"] == 4 and 0 < s["alg1_cov10"] <= 1 and s["alg1_n90"] >= 1
    assert set(summary["crop_px"]) == {64} and set(traces["crop_px"]) == {64}
    assert set(summary["source"]) == {"synthetic"} and set(traces["source"]) == {"synthetic"}
    cov = cal.coverage_at(traces, "lazy", 2)
    t = traces[(traces["method"] == "lazy")]
    for m, v in cov.items():
        g = t[t["map"] == m].sort_values("step")
        expect = g[g["step"] == 2]["order3"].iloc[0] if len(g) >= 2 else g["order3"].iloc[-1]
        assert v == expect


def test_storey_heights_are_storeys_in_domain_units():
    env = sample_environment(64, 3, crop_px=128, heights="storeys")
    vals = np.unique(env.heights[env.heights > 0])
    metres = vals * 128
    assert np.allclose(metres / STOREY_M, np.round(metres / STOREY_M), atol=1e-4)
    assert env.meta["heights"] == "storeys"
    with pytest.raises(ReproError, match="heights must be"):
        sample_environment(32, 0, heights="gaussian")


def test_r3_table_and_problem():
    env = sample_environment(32, 5, crop_px=64)
    cells = candidate_cells(env.heights)[::25]
    table = total_viewshed(env.heights, cells, 0.01, model="r3")
    for i in range(0, len(cells), 7):
        assert np.array_equal(table[i], viewshed_r3(env.heights, cells[i], 0.01).astype(np.float32))
    pr = Problem.build(env.heights, 3, model="r3")
    r = place(pr, "lazy", seed=0)
    assert r.stop_reason == "target"
    with pytest.raises(ReproError, match="needs the in-memory table"):
        Problem.build(env.heights, 3, model="r3", table=False)


def test_sensitivity_rows():
    df = cal.sensitivity([2000, 2001], 32, 64, {"base": {}, "top": {"top": 1.5}, "high": {"sensor_height": 0.1}})
    assert len(df) == 6 and set(df["variant"]) == {"base", "top", "high"}
    assert isinstance(df["n90"].dtype, pd.Int64Dtype)
