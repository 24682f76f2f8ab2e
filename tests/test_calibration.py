"""Calibration: the distance to the paper, per-scale statistics, sensitivity variants."""

import numpy as np
import pandas as pd
import pytest

from repro.analyses import scales as cal
from repro.analyses import batches as study
from repro.maps.environments import STOREY_M, sample_environment
from repro.base.errors import ReproError
from repro.placement.problem import Problem, place
from repro.engine.viewsheds import candidate_cells, total_viewshed, viewshed_r3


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


def test_source_kinds_and_notes():
    assert [cal.source_kind(s) for s in ("synthetic", "masks", "masks:/x", "osm:kotka")] == ["synthetic", "masks", "masks",
                                                                                            "real"]
    assert cal.source_label("osm:helsinki,kotka") == "real (helsinki, kotka)"
    note = cal.maps_note("osm:helsinki,kotka", 30, 128, [256, 512])
    assert note.startswith("real (helsinki, kotka) maps: 30 per scale, 128 x 128 cells") and "512 px (4 m per cell)" in note
    with pytest.raises(ValueError):
        cal.source_kind("elsewhere")


def test_synthetic_against_real_and_the_verdict():
    seeds = [2000, 2001, 2002, 2003]
    syn = cal.map_morphology("synthetic", seeds, 32, 64)
    real = cal.map_morphology("osm:helsinki,kotka", seeds, 32, 64)
    t, pooled = real
    assert list(t["map_seed"]) == seeds and set(t["extract"]) <= {"helsinki", "kotka"}
    assert set(pooled["by_extract"]) == set(t["extract"])
    for s, env_src in ((2000, "osm:helsinki,kotka"),):
        env = sample_environment(32, s, source=env_src, crop_px=64)
        assert t.loc[0, "building_fraction"] == pytest.approx(env.building_fraction)
    same = cal.compare_morphology(syn, syn)
    assert same["matches"].all() and (same["relative difference"] == 0).all()
    assert (same["KS distance"].fillna(0) == 0).all()
    cmp = cal.compare_morphology(syn, real)
    assert len(cmp) == len(same) and set(cmp["group"]) == {"morphology"}
    su, tr, _ = study.run_batch(range(4), n_maps=4, map_seed=2000, size=32, crop_px=64)
    g = cal.greedy_statistics(su, tr)
    assert g["maps"] == 4 and g["n90_q1_all"] <= g["n90_median_all"] <= g["n90_q3_all"]
    ga = cal.compare_greedy(g, g)
    v = cal.verdict(pd.concat([same, ga], ignore_index=True))
    assert v["within"] and v["adequate"] and v["recommendation"] == "synthetic" and "within 25%" in v["text"]
    worse = dict(g, n90_median_built=2 * g["n90_median_built"] + 1, n90_built=g["n90_built"] * 2 + 1)
    v2 = cal.verdict(pd.concat([cmp, cal.compare_greedy(worse, g)], ignore_index=True))
    assert not v2["adequate"] and v2["recommendation"] == "real" and "recommended" in v2["text"]
    assert "sensors for 90% order 3, maps with buildings (median)" in v2["differs"]
    only_morph = cal.verdict(pd.concat([cmp.assign(matches=[False] + [True] * (len(cmp) - 1)), ga], ignore_index=True))
    assert only_morph["adequate"] and not only_morph["within"] and only_morph["differs"] == [cmp.loc[0, "statistic"]]


def test_verdict_keeps_the_generator_when_the_extracts_are_too_small():
    """Real footprints are recommended only when their extracts hold a crop per map the profile
    draws; otherwise the generator stays the default and the outcome says what is missing."""
    import pandas as pd

    rows = pd.DataFrame([
        {"group": "greedy", "statistic": "sensors for 90% order 3, maps with buildings (median)", "synthetic": 30.0,
         "real": 18.0, "relative difference": 0.67, "KS distance": 0.5, "matches": False},
        {"group": "morphology", "statistic": "building fraction", "synthetic": 0.2, "real": 0.2,
         "relative difference": 0.0, "KS distance": 0.05, "matches": True},
    ])
    free = cal.verdict(rows)
    assert free["recommendation"] == "real" and free["feasible"]
    small = cal.verdict(rows, capacity=88, needed=94)
    assert small["recommendation"] == "synthetic" and not small["feasible"]
    assert "88 non-overlapping crops" in small["short"] and "94 maps" in small["short"]
    assert "no two maps share ground" in small["rule"]
    assert cal.verdict(rows, capacity=94, needed=94)["recommendation"] == "real"


def test_independent_crops_of_the_bundled_extracts():
    # Helsinki 1698 x 1065 px and Kotka 2230 x 2199 px at 1 m: 6 x 4 + 8 x 8 crops of 256 px
    assert cal.independent_crops("osm:helsinki,kotka", 256) == 24 + 64
    assert cal.independent_crops("osm:helsinki", 512) == 3 * 2
