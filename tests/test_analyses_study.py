"""repro.analyses.study: the study's statistics on all and on non-empty maps, the verdicts of its
claims (fed synthetic evidence, so that each one is seen to flip), and its figures."""

import functools

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest
from scipy.stats import wilcoxon

from repro.analyses import batches as runner
from repro.analyses import REGISTRY, method_label
from repro.analyses import study as A
from repro.analyses import study_claims as C

PLAN = {"alpha": 0.05, "equivalence_ratio": 1.25, "chance_factor": 2, "min_untied": 6, "stall_margin": 0.05,
        "majority": 0.5, "under_limit": 100, "timing_factor": 18, "spacing_ratio": 1}


# ---------------------------------------------------------------------------------------------
# Synthetic study tables, in the schema of repro.analyses.batches.run_batch
# ---------------------------------------------------------------------------------------------


def fake_maps(fractions, seed0=100, size=16):
    """A MapSet with the given building fractions (no generator involved)."""
    n = len(fractions)
    heights = []
    for f in fractions:
        h = np.zeros((size, size))
        h.ravel()[: int(round(f * size * size))] = 0.5
        heights.append(h)
    bf = np.array([float(np.mean(h > 0)) for h in heights])
    return A.MapSet(seeds=np.arange(seed0, seed0 + n), heights=tuple(heights), building_fraction=bf,
                    n_buildings=(bf > 0).astype(np.int64), size=size, crop_px=2 * size, source="synthetic",
                    map_seed=seed0)


def fake_tables(maps, n90, n70=None, where="street", seed=0, ceiling=None, final=None, stop=None):
    """(summary, traces) for ``n90[method]`` = per-map counts (None: never reached); a trace per run
    that reaches 90% exactly at the count (or stays at ``final`` up to 200 sensors)."""
    rows, trs = [], []
    for m, counts in n90.items():
        for i, c in enumerate(counts):
            c70 = (n70 or {}).get(m, [None] * len(counts))[i]
            if c70 is None and c is not None:
                c70 = max(1, c - 1)
            fin = 0.95 if c is not None else (final[i] if final is not None else 0.85)
            rows.append({"map": i, "map_seed": int(maps.seeds[i]), "method": m, "seed": seed, "where": where,
                         "size": maps.size, "crop_px": maps.crop_px, "source": "synthetic",
                         "n_sensors": c if c is not None else 200,
                         "stop_reason": "target" if c is not None else (stop[i] if stop else "max_sensors"),
                         "final": fin, "ceiling": 1.0 if ceiling is None else ceiling[i],
                         "building_fraction": float(maps.building_fraction[i]),
                         "n_buildings": int(maps.n_buildings[i]), "n_candidates": 10, "evaluations": 0, "error": "",
                         "n70": c70, "n90": c, "build_s": 0.1, "run_s": 0.2})
            n = c if c is not None else 200
            for s in range(1, n + 1):
                o3 = 0.95 * s / n if c is not None else fin * s / n
                trs.append({"map": i, "method": m, "seed": seed, "where": where, "step": s, "order1": o3,
                            "order2": o3, "order3": o3})
    summary = pd.DataFrame(rows)
    for col in ("n70", "n90"):
        summary[col] = summary[col].astype("Int64")
    return summary, pd.DataFrame(trs)


def both(*parts):
    return (pd.concat([p[0] for p in parts], ignore_index=True), pd.concat([p[1] for p in parts], ignore_index=True))


# ---------------------------------------------------------------------------------------------
# Maps
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_maps():
    return A.study_maps(4, 1000, 16, 32)


def test_study_maps_are_the_runners_maps_and_state_their_seeds_and_source(tiny_maps):
    m = tiny_maps
    assert m.n == 4 and list(m.seeds) == runner.map_seeds(4, 1000)
    for i, s in enumerate(m.seeds):
        env = runner.study_map(int(s), 16, 32)
        assert np.array_equal(m.heights[i], env.heights)
        assert m.building_fraction[i] == pytest.approx(np.mean(env.labels > 0), abs=0)
        assert m.heights[i].shape == (16, 16) and m.heights[i].dtype == np.float64
    again = A.study_maps(4, 1000, 16, 32)
    assert all(np.array_equal(a, b) for a, b in zip(m.heights, again.heights))
    line = A.maps_line(m)
    assert "synthetic generator" in line and "seeds 1000-1003" in line and "16 x 16" in line and "2 m per cell" in line
    assert f"{int((~m.nonempty).sum())} of them without any building" in line
    assert "footprint masks from file (x/y)" in A.maps_line(A.MapSet(m.seeds, m.heights, m.building_fraction,
                                                                     m.n_buildings, 16, 32, "masks:x/y", 1000))
    assert list(A.MapSet.subset(m, "all maps")) == [0, 1, 2, 3]
    assert list(m.subset("non-empty maps")) == list(np.flatnonzero(m.building_fraction > 0))
    with pytest.raises(ValueError, match="subset"):
        m.subset("some maps")


def test_check_maps_refuses_tables_of_other_maps():
    maps = fake_maps([0.0, 0.2, 0.3])
    summary, _ = fake_tables(maps, {"lazy": [3, 5, 6]})
    A.check_maps(summary, maps)
    with pytest.raises(ValueError, match="map_seed differs"):
        A.check_maps(summary.assign(map_seed=summary["map_seed"] + 1), maps)
    with pytest.raises(ValueError, match="building fraction"):
        A.check_maps(summary.assign(building_fraction=0.5), maps)
    with pytest.raises(ValueError, match="n_maps differs"):
        A.check_maps(summary.assign(map=summary["map"] + 1), maps)


# ---------------------------------------------------------------------------------------------
# Statistics against hand-computed references
# ---------------------------------------------------------------------------------------------


def test_censored_counts_and_quartiles_by_hand():
    maps = fake_maps([0.0, 0.1, 0.2, 0.3])
    summary, _ = fake_tables(maps, {"lazy": [3, 5, 7, None], "random": [3, 6, 9, 12]})
    c = A.censored_counts(summary, "n90", ["lazy", "random"], 201)
    assert c.shape == (4, 2) and c.dtypes.eq(np.float64).all()
    assert list(c["lazy"]) == [3, 5, 7, 201]
    q = A.quartiles(c)
    assert q.loc["lazy"].tolist() == [4.5, 6.0, 55.5]  # numpy's linear percentiles of 3, 5, 7, 201
    assert q.loc["random"].tolist() == [5.25, 7.5, 9.75]
    sub = A.censored_counts(summary, "n90", ["lazy"], 201, maps=maps.subset("non-empty maps"))
    assert list(sub.index) == [1, 2, 3]
    # the other placement rule and the spread seeds do not leak in
    other, _ = fake_tables(maps, {"lazy": [1, 1, 1, 1]}, where="anywhere")
    seeds, _ = fake_tables(maps, {"lazy": [2, 2, 2, 2]}, seed=1)
    c2 = A.censored_counts(pd.concat([summary, other, seeds]), "n90", ["lazy"], 201)
    assert list(c2["lazy"]) == [3, 5, 7, 201]


def test_paired_tests_match_scipy_and_the_matrix_is_symmetric():
    maps = fake_maps([0.1] * 8)
    a = [10, 12, 9, 14, 11, 10, 13, 12]
    b = [12, 15, 9, 20, 15, 16, 13, 19]
    summary, _ = fake_tables(maps, {"lazy": a, "random": b, "parallel": a})
    t = A.tests_on(summary, "n90", ["lazy", "parallel", "random"], 201, maps.subset("all maps"))
    r = t[(t["a"] == "lazy") & (t["b"] == "random")].iloc[0]
    assert r["p"] == pytest.approx(wilcoxon(a, b, zero_method="wilcox").pvalue)
    assert r["untied"] == 6 and r["min_p"] == 2.0 ** -5
    same = t[(t["a"] == "lazy") & (t["b"] == "parallel")].iloc[0]
    assert same["p"] == 1.0 and same["untied"] == 0 and same["min_p"] == 1.0
    p, d = A.pvalue_matrix(t, ["lazy", "parallel", "random"])
    assert p.shape == (3, 3) and np.isnan(np.diag(p.to_numpy())).all()
    assert np.allclose(p.to_numpy(), p.to_numpy().T, equal_nan=True)
    assert np.allclose(d.to_numpy(), -d.to_numpy().T, equal_nan=True)
    assert d.loc["lazy", "random"] == np.median(np.subtract(a, b)) and d.loc["random", "lazy"] > 0


def test_min_p_is_the_exact_tests_floor():
    assert A.min_p(0) == 1.0
    assert A.min_p(4, "one") == 1 / 16 and A.min_p(4, "two") == 1 / 8
    # all differences of one sign on n pairs: the exact one-sided p is 2^-n
    assert wilcoxon(np.arange(1, 7), alternative="greater").pvalue == pytest.approx(A.min_p(6, "one"))


# ---------------------------------------------------------------------------------------------
# The whole analysis on synthetic tables
# ---------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _study(saturate: bool, random_worse: bool = True, alg2_worse: bool = False):
    """10 maps, 2 without a building; Algorithm 1 on the streets short of 90% on map 9 when
    ``saturate``, while sensors anywhere reach it; Algorithm 2 6 sensors worse on the non-empty
    maps when ``alg2_worse``."""
    fr = [0.0, 0.0, 0.1, 0.15, 0.2, 0.2, 0.25, 0.3, 0.3, 0.35]
    maps = fake_maps(fr)
    lazy = [3, 3, 8, 10, 12, 11, 14, 15, 13, 16]
    if saturate:
        lazy[9] = None
    par = [3, 3, 8, 11, 12, 12, 14, 15, 14, 16]
    if alg2_worse:
        par = [3, 3] + [c + 6 for c in lazy[2:9]] + [22]
    rnd = [3, 3, 14, 19, 22, 18, 25, 27, 24, 30] if random_worse else lazy[:9] + [16]
    # the stalled map's street ceiling below 90%: it can stall (a run short of 90% under a 100% ceiling ran out of
    # sensors: budget-limited, not a stall)
    street = fake_tables(maps, {"lazy": lazy, "parallel": par, "random": rnd},
                         ceiling=[1.0] * 9 + [0.88] if saturate else None)
    anyw = fake_tables(maps, {"lazy": [3, 3, 5, 6, 7, 6, 8, 9, 8, 10], "parallel": par, "random": rnd},
                       where="anywhere")
    spread = fake_tables(maps, {"lazy": [3, 3, 9, 10, 12, 12, 14, 15, 13, 17], "random": [3, 3] + [20] * 8}, seed=1)
    summary, traces = both(street, anyw, spread)
    return maps, A.analyse(summary, traces, maps, max_sensors=200, alpha=0.05)


def test_analysis_gives_all_and_non_empty_maps_side_by_side():
    maps, res = _study(saturate=False)
    assert res.methods == ["lazy", "parallel", "random"] and res.anywhere
    assert res.n_maps("all maps") == 10 and res.n_maps("non-empty maps") == 8
    q = A.quartile_table(res)
    assert list(q.columns.levels[0]) == ["all maps (10)", "non-empty maps (8)"]
    assert q.loc[("90%", method_label("lazy")), ("all maps (10)", "median")] == 11.5
    assert q.loc[("90%", method_label("lazy")), ("non-empty maps (8)", "median")] == 12.5
    tt = A.tests_table(res)
    assert ("all maps", "n untied") in tt.columns and len(tt) == 6
    sat = A.saturation_summary(res)
    assert sat.loc["median sensors for 90%, anywhere", "all maps (10)"] == 6.5
    ov = A.overview_table(res)["value"]
    assert ov["maps without any building"] == 2 and ov["maps"] == 10
    sp = A.spread_table(res)
    assert sp.loc[method_label("random"), ("", "seeds")] == 2
    assert sp.loc[method_label("lazy"), ("all maps", "max")] == 1.0  # map 2: 8 vs 9, map 9: 16 vs 17


def test_claims_are_the_registered_ones_with_test_alpha_and_population_stated():
    _, res = _study(saturate=False)
    rows = C.claims(res, PLAN)
    real = C.claims(res, PLAN, real=True)  # the same evidence as if from real footprints: the "-real" rows
    assert {r["id"] for r in rows + real} == {c.id for c in REGISTRY["study"].claims}
    assert [r["id"] for r in real] == [r["id"] + "-real" for r in rows]
    assert [r["status"] for r in real] == [r["status"] for r in rows]
    side = C.side_by_side(rows + real)
    assert list(side.index) == [r["id"] for r in rows] and (side["synthetic"] == side["real footprints"]).all()
    assert (C.side_by_side(rows)["real footprints"] == "not run").all()
    by = {r["id"]: r for r in rows}
    for cid in ("study-70", "study-90-random", "study-alg2", "street-restriction"):
        assert "Holm" in by[cid]["reproduced"], cid
    for r in rows:
        assert "10 maps, 8 of them with buildings" in r["note"] and "seeds 100-109" in r["maps"], r["id"]
    # 10 maps: a fifth of the paper's 50, so a decided row is 'at reduced scale'
    assert by["study-90-random"]["status"] == "reproduced at reduced scale"
    assert "scale 0.20 of the paper's 50 maps" in by["study-90-random"]["note"]
    # random needs far more at 70% too, but on 8 maps the smallest beyond-the-margin p (2^-8 x 2 sides x 3 pairs =
    # 0.023) does not survive Holm over the population's family: the measurement cannot decide
    assert by["study-70"]["status"] == "inconclusive"
    assert by["study-alg2"]["status"] == "reproduced at reduced scale"  # within one sensor on every map
    assert by["premature-saturation"]["status"] == "inconclusive"  # every street ceiling 100%: no map can stall
    assert by["street-restriction"]["status"] == "reproduced at reduced scale"
    assert C.claims(res, PLAN) == rows  # a pure function of the result


def test_claims_flip_when_the_evidence_flips():
    _, res = _study(saturate=True, random_worse=False)
    by = {r["id"]: r for r in C.claims(res, PLAN)}
    assert by["premature-saturation"]["status"] == "reproduced"
    assert "on 1 of 10 maps, lifted by sensors anywhere on 1" in by["premature-saturation"]["reproduced"]
    un = A.unreached_table(res.summary, 200)
    assert list(un["map"]) == [9] and un["why"].iloc[0] == A.unreached_kind("max_sensors", un["final (%)"].iloc[0] / 100,
                                                                           un["ceiling (%)"].iloc[0] / 100)
    _, worse = _study(saturate=False, alg2_worse=True)
    # 6 sensors worse on 8 maps: never 'as competitive' (too few maps to show it beyond the margin after Holm; the
    # 30-map case in test_analyses_study_claims.py does)
    assert {r["id"]: r for r in C.claims(worse, PLAN)}["study-alg2"]["status"] == "inconclusive"
    assert by["study-90-random"]["status"] in ("not reproduced", "inconclusive")
    assert res.saturation.loc[9, "saturated"] and res.saturation.loc[9, "lifted"]
    # without the anywhere runs the street claims cannot be judged
    summary = res.summary[res.summary["where"] == "street"]
    res2 = A.analyse(summary, res.traces, res.maps, max_sensors=200, alpha=0.05)
    by2 = {r["id"]: r for r in C.claims(res2, PLAN)}
    assert by2["premature-saturation"]["status"] == "not yet" and by2["street-restriction"]["status"] == "not yet"


def test_why_a_run_stops_short_each_kind():
    assert A.unreached_kind("max_sensors", 0.85, 0.88) == "ceiling below the target"
    assert A.unreached_kind("saturated", 0.95, 0.95) == "saturated at the ceiling"
    assert A.unreached_kind("saturated", 0.80, 0.95) == "saturated below the ceiling"
    assert A.unreached_kind("sequences_done", 0.80, 0.95).startswith("Algorithm 2's sequences ended")
    assert A.unreached_kind("max_sensors", 0.89, 0.97) == "plateau at the cap"
    assert A.unreached_kind("budget", 0.5, 0.97) == "budget"


def test_grid_maps_are_regenerated_and_checked_against_their_tables():
    maps = A.study_maps(3, 3000, 16, 32, "osm:helsinki", crops="grid")
    assert len(maps.squares) == 3 and len(set(maps.squares)) == 3
    item, r0, c0 = maps.squares[0]
    assert item == "bundled:helsinki" and r0 % 32 == 0 and c0 % 32 == 0
    assert "non-overlapping 32 m squares" in A.maps_line(maps) and "3 of helsinki" in A.maps_line(maps)
    summary, traces = A.study_tables(None, None, maps, spread_seeds=(), where=("street",))
    assert set(summary["extract"]) == {"bundled:helsinki"}
    A.check_maps(summary, maps)
    moved = summary.copy()
    moved["crop_row"] = moved["crop_row"] + 32
    with pytest.raises(ValueError, match="square"):
        A.check_maps(moved, maps)
    with pytest.raises(ValueError, match="random crops"):
        A.check_maps(summary.drop(columns=["extract", "crop_row", "crop_col"]), maps)
    with pytest.raises(ValueError, match="not 100000"):
        A.study_maps(100000, 3000, 16, 32, "osm:helsinki", crops="grid")


def test_a_tiny_study_in_place_runs_both_placement_rules(tiny_maps):
    summary, traces = A.study_tables(None, None, tiny_maps, max_sensors=40, spread_seeds=(1,))
    assert set(summary["where"]) == {"street", "anywhere"} and set(traces["where"]) == {"street", "anywhere"}
    res = A.analyse(summary, traces, tiny_maps, max_sensors=40, alpha=0.05)
    rows = C.claims(res, PLAN)
    assert len(rows) == len(C.STUDY_IDS) and all(r["status"] in ("reproduced", "not reproduced", "inconclusive")
                                                 for r in rows)
    lazy = summary[(summary["method"] == "lazy") & (summary["seed"] == 0)]
    assert lazy.groupby("where")["map"].nunique().to_dict() == {"anywhere": 4, "street": 4}
    assert res.saturation["ran"].all() and res.saturation["anywhere ceiling"].notna().all()


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------


def _labelled(ax):
    return bool(ax.get_xlabel()) and bool(ax.get_ylabel())


def test_figures_have_their_panels_labels_and_titles():
    maps, res = _study(saturate=True)
    fig = A.fig_scatter(res)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title().rsplit(" (", 1)[0] for ax in panels] == [method_label(m, math=True) for m in res.methods]
    assert all(_labelled(ax) for ax in panels) and "%" in panels[0].get_ylabel()
    assert any("building fraction" in ax.get_ylabel() for ax in fig.axes)  # the colour bar
    fig = A.fig_pvalues(res)
    heat = [ax for ax in fig.axes if ax.get_title().startswith("sensors for")]
    assert len(heat) == 4 and all(len(ax.texts) == 3 * 2 for ax in heat)
    assert "Wilcoxon" in fig._suptitle.get_text() and "alpha = 0.05" in fig._suptitle.get_text()
    assert {t.get_text() for t in heat[0].get_xticklabels()} == {method_label(m, math=True) for m in res.methods}
    fig = A.fig_sensors_needed(res)
    assert len(fig.axes) == 2 and all(_labelled(ax) for ax in fig.axes)
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["all maps (10)", "non-empty maps (8)"]
    assert any("1 short" in t.get_text() for t in fig.axes[0].texts)
    fig = A.fig_saturation(res)
    assert all(_labelled(ax) for ax in fig.axes[:3])
    fig = A.fig_spread(res)
    assert _labelled(fig.axes[0]) and len(fig.axes[0].get_legend().get_texts()) == 2
    fig = A.fig_map_gallery(maps)
    titled = [ax for ax in fig.axes if ax.get_title()]
    assert len(titled) == 10 and titled[0].get_title() == "seed 100\n0.0% buildings"
    assert any("height" in ax.get_ylabel() for ax in fig.axes)
    fig = A.fig_building_fractions(maps)
    ax = fig.axes[0]
    assert "%" in ax.get_xlabel() and ax.get_ylabel() == "maps" and "2 without a building" in ax.get_title()


def test_mathtext_labels_render():
    fig = A._figure((3, 1))
    for m in ("lazy", "parallel", "surrogate:d0", "surrogate:deps", "surrogate:dplus"):
        fig.text(0.1, 0.5, method_label(m, math=True))
    fig.canvas.draw()  # a mathtext error raises here


def test_incomplete_or_foreign_tables_are_refused():
    maps = fake_maps([0.0, 0.2, 0.3])
    summary, traces = fake_tables(maps, {"lazy": [3, 5, 6], "random": [3, 7, 9]})
    with pytest.raises(ValueError, match="incomplete"):
        A.analyse(summary.drop(index=4), traces, maps)  # random's run on map 1 is missing
    with pytest.raises(ValueError, match="source differs"):
        A.check_maps(summary.assign(source="masks"), maps)
