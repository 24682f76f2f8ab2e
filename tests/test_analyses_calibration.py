"""The calibration report's module: the scale inference on tables with hand-computed D, the maps
note, the sensitivity lines and the claims' statuses flipping with the evidence, the figures, and
one tiny sweep end to end (16 x 16 maps, synthetic and real)."""

import numpy as np
import pandas as pd
import pytest

from repro.analyses import scales as cal
from repro.analyses import calibration as A
from repro.analyses import method_label

REAL = "osm:helsinki,kotka"


def _runs_for(crop, n90, n70, rates, source="synthetic", n_maps=8, seed0=2000):
    """Study tables of one source and crop: ``n90`` / ``n70`` method -> per-map counts (None:
    never), ``rates`` method -> order-3 coverage gained per sensor (capped at 1)."""
    rows, trows = [], []
    for meth in A.METHODS:
        for m in range(n_maps):
            rows.append({"map": m, "map_seed": seed0 + m, "method": meth, "seed": 0, "where": "street",
                         "source": source, "crop_px": crop, "n90": n90[meth][m], "n70": n70[meth][m],
                         "ceiling": 0.99, "n_buildings": 5})
            for step in range(1, 31):
                trows.append({"map": m, "map_seed": seed0 + m, "method": meth, "seed": 0, "where": "street",
                              "source": source, "crop_px": crop, "step": step, "order3": min(1.0, rates[meth] * step)})
    s = pd.DataFrame(rows)
    for c in ("n90", "n70"):
        s[c] = s[c].astype("Int64")
    return s, pd.DataFrame(trows)


def _paper_like(crop, source="synthetic"):
    """The paper's four numbers exactly, and its four statements true: D = 0."""
    n90 = {"lazy": [24] * 7 + [None], "parallel": [18] * 7 + [None], "random": [60 + i for i in range(7)] + [None]}
    n70 = {m: [10] * 8 for m in A.METHODS}
    return _runs_for(crop, n90, n70, {"lazy": 0.045, "parallel": 0.43 / 9, "random": 0.02}, source)


def _far(crop, source="synthetic"):
    """Every method 5 sensors, 20% a sensor: two statements fail (random no worse, no stall)."""
    n = {m: [5] * 8 for m in A.METHODS}
    return _runs_for(crop, n, n, {m: 0.2 for m in A.METHODS}, source)


def _make(*parts, map_size=32):
    s = pd.concat([p[0] for p in parts], ignore_index=True)
    t = pd.concat([p[1] for p in parts], ignore_index=True)
    return A.make_runs(s, t, map_size)


def test_calibrate_picks_the_scale_nearest_the_paper_with_d_by_hand():
    runs = _make(_far(32), _paper_like(64), _far(128))
    assert runs.sources == ["synthetic"] and runs.crops["synthetic"] == [32, 64, 128] and runs.maps["synthetic"] == 8
    sc = A.calibrate(runs, max_sensors=200, alpha=0.05)
    assert sc.primary == "synthetic" and sc.best == 64 and sc.runner == 32  # 32 and 128 tie: the smaller crop
    assert sc.dists["synthetic"][64]["D"] == pytest.approx(0.0) and sc.dists["synthetic"][64]["fails"] == []
    far = (abs(1 - 0.45) / 0.45 + abs(5 - 24) / 24 + abs(1 - 0.43) / 0.43 + abs(5 - 18) / 18) / 4 + 0.25 * 2
    assert sc.dists["synthetic"][32]["D"] == pytest.approx(far)
    assert sc.dists["synthetic"][32]["fails"] == ["random_worse_90", "some_stall"]
    t = sc.tables["synthetic"]
    assert list(t.index) == [32, 64, 128] and t.loc[64, "m per cell"] == 2 and t.loc[64, "statements failed"] == "none"
    assert "crop_px 64 (2 m per cell, D = 0.000)" in A.scale_text(sc)
    # the evidence flips: the paper's numbers at 128 instead
    sc2 = A.calibrate(_make(_far(32), _far(64), _paper_like(128)))
    assert sc2.best == 128


def test_masks_decide_when_there_are_any_and_the_maps_note_names_seeds_and_sources():
    runs = _make(_far(64), _paper_like(64, "masks:/data/mass"), _far(64, REAL))
    assert runs.sources == ["synthetic", "masks", "real"] and runs.primary == "masks"
    assert runs.seeds["real"] == list(range(2000, 2008))
    note = A.maps_note(runs, sensitivity_maps=2, map_seed=2000)
    assert "synthetic generator: map seeds 2000-2007 (8 maps per scale, 32 x 32 cells, crops of 64 px (2 m per cell))" in note
    assert "mask files (masks:/data/mass)" in note
    assert "real OpenStreetMap extracts helsinki, kotka (osm:helsinki,kotka" in note
    assert note.endswith("sensitivity: synthetic generator, map seeds 2000-2001 at the chosen crop")
    assert "sensitivity" not in A.maps_note(runs)
    assert A._ranges([5, 1, 2, 3, 9]) == "1-3, 5, 9"


def test_scale_figures_show_the_data_with_labelled_axes():
    runs = _make(_far(32), _paper_like(64))
    sc = A.calibrate(runs)
    fig = A.n90_figure(runs, sc)
    axes = fig.get_axes()
    assert len(axes) == 3
    for ax, meth in zip(axes, A.METHODS):
        assert "metres per cell" in ax.get_xlabel() and "201" in ax.get_ylabel()
        assert method_label(meth, math=True) in ax.get_title()
    assert "$G_{k}$" in axes[0].get_title() and "G_k" not in axes[0].get_title()
    assert [line.get_ydata()[0] for line in axes[0].get_lines() if line.get_linestyle() == ":"] == [24]
    assert [t.get_text() for t in axes[1].get_xticklabels()] == ["1 m", "2 m"]
    # the boxes hold the censored counts: the map that never got there sits at 201
    assert max(float(np.max(line.get_ydata())) for line in axes[0].get_lines() if len(line.get_ydata())) == 201
    cfig = A.coverage_figure(sc)
    ax = cfig.get_axes()[0]
    assert "%" in ax.get_ylabel() and "metres per cell" in ax.get_xlabel()
    solid = [line for line in ax.get_lines() if line.get_linestyle() == "-"]
    assert len(solid) == 3 and list(solid[0].get_ydata()) == pytest.approx([100.0, 45.0])  # percent, not fractions
    assert len(ax.get_legend().get_texts()) == 3


def _sens(base, other):
    rows = [{"variant": v, "map_seed": s, "n90": n}
            for v, ns in [(A.BASELINE, base)] + [(v, other.get(v, base)) for v in A.SENTENCES] for s, n in zip((1, 2), ns)]
    df = pd.DataFrame(rows)
    df["n90"] = df["n90"].astype("Int64")
    return A.Sensitivity(df, [1, 2], 64, 32, 200, 1.0)


def test_sensitivity_medians_and_what_could_explain_the_gap():
    s = _sens([8, 8], {"storey heights": [16, 18], "R3 visibility": [4, None]})
    assert s.base == 8 and s.gap == pytest.approx(24 / 8 - 1)
    med = s.medians
    assert list(med.index)[0] == A.BASELINE and med["storey heights"] == 17 and med["R3 visibility"] == (4 + 201) / 2
    t = A.sensitivity_table(s)
    assert list(t["vs baseline"]) == ["+0%", "+1181%", "+0%", "+0%", "+112%"]
    text = A.sensitivity_text(s).splitlines()
    assert "could explain" in text[3] and "storey heights" in text[3]  # +112% against a +200% gap
    assert "does not explain" in text[1] and "does not explain" in text[2]
    # R3's +1181% is the gap's direction and over half of it: it could explain it too
    assert "could explain" in text[0]
    # by hand
    assert A.could_explain(1.0, 2.0) and not A.could_explain(0.9, 2.0) and not A.could_explain(-1.5, 2.0)
    assert not A.could_explain(0.05, 0.08)  # a gap under 10% needs no explaining
    fig = A.sensitivity_figure(s)
    ax = fig.get_axes()[0]
    assert ax.get_ylabel() and ax.get_xlabel() and "$G_{k}$" in ax.get_title()
    assert [x.get_text() for x in ax.get_xticklabels()][0] == "baseline"


def _cmp(adequate, crop=64):
    v = {"adequate": adequate, "short": "measured", "rule": "the rule", "text": "t"}
    g = {k: {"n90_median_built": 10.0, "n90_median_all": 9.0} for k in ("synthetic", "real")}
    return A.Comparison([crop], crop, {}, {crop: g}, {}, {crop: v}, v, None, {"synthetic": 8, "real": 8},
                        "real (helsinki, kotka)", 32)


def test_claims_statuses_follow_the_evidence():
    runs = _make(_far(32), _paper_like(64))
    sc = A.calibrate(runs)
    rows = A.claims(runs, sc, None, _sens([8, 8], {}))
    assert [r["id"] for r in rows] == ["map-scale"] and rows[0]["status"] == "assumption"
    assert "crop_px 64 (2 m per cell), D = 0.00" in rows[0]["reproduced"] and "seeds 1-2" in rows[0]["note"]
    assert rows[0]["maps"] == "synthetic generator, map seeds 2000-2007"
    runs = _make(_far(32), _paper_like(64), _paper_like(32, REAL), _far(64, REAL))
    sc = A.calibrate(runs)
    ok = {r["id"]: r for r in A.claims(runs, sc, _cmp(True), None)}
    assert list(ok) == ["map-scale", "map-scale-real", "synthetic-vs-real"]
    assert "best at crop_px 32 (1 m per cell), D = 0.00" in ok["map-scale-real"]["reproduced"]
    # measured, not judged (not a claim of the paper): the rule's outcome is in the note
    assert ok["synthetic-vs-real"]["status"] == "assumption" and ": reproduced (measured, not judged" in \
        ok["synthetic-vs-real"]["note"]
    assert ok["synthetic-vs-real"]["maps"] == ("synthetic generator, map seeds 2000-2007; real OpenStreetMap extracts "
                                               "helsinki, kotka, map seeds 2000-2007")
    assert ok["map-scale-real"]["maps"] == "real OpenStreetMap extracts helsinki, kotka, map seeds 2000-2007"
    bad = {r["id"]: r for r in A.claims(runs, sc, _cmp(False), None)}
    assert bad["synthetic-vs-real"]["status"] == "assumption" and ": differs (measured" in bad["synthetic-vs-real"]["note"]
    assert A.synthetic_vs_real_status({"adequate": True}) == "reproduced"


def test_no_real_source_means_no_comparison():
    runs = _make(_far(32), _paper_like(64))
    assert A.compare_sources(runs, A.calibrate(runs)) is None
    assert A.comparison_figures(None) == [] and len(A.comparison_report(None)) == 1


@pytest.fixture(scope="module")
def tiny():
    runs = A.load_runs(None, None, crops=[32, 64], n_maps=3, map_seed=2000, map_size=16, max_sensors=200, real=REAL)
    sc = A.calibrate(runs, 200, 0.05)
    return runs, sc, A.compare_sources(runs, sc, maps_needed=10)


def test_a_tiny_sweep_end_to_end(tiny):
    runs, sc, cmp = tiny
    assert runs.sources == ["synthetic", "real"] and runs.crops == {"synthetic": [32, 64], "real": [32, 64]}
    assert set(runs.summary["method"]) == set(A.METHODS) and runs.map_size == 16
    assert sc.best in (32, 64) and cmp.common == [32, 64] and cmp.crop == sc.best
    # the verdict at the chosen crop is repro.analyses.scales's rule on its table, with the capacity check
    v = cal.verdict(cmp.tables[cmp.crop], cal.REL_TOL, cal.KS_TOL, cmp.capacity, 10)
    assert v == cmp.verdict and cmp.capacity == cal.independent_crops(REAL, cmp.crop)
    ev = A.every_scale_table(cmp)
    assert list(ev["crop_px"]) == [32, 64] and ev["adequate for the study"].dtype == bool
    ex = A.extract_table(cmp)
    assert "synthetic" in ex.index and ex["maps"].sum() == 6
    rows = A.claims(runs, sc, cmp, None)
    assert [r["id"] for r in rows] == ["map-scale", "map-scale-real", "synthetic-vs-real"]
    assert rows[2]["status"] == "assumption" and f": {A.synthetic_vs_real_status(cmp.verdict)} (measured" in rows[2]["note"]
    assert len(A.comparison_report(cmp)) == 7
    again = A.make_runs(runs.summary.drop(columns="kind"), runs.traces.drop(columns="kind"), 16)
    assert A.calibrate(again).dists == sc.dists  # the same tables, the same numbers


def test_comparison_figures_have_labelled_axes(tiny):
    _, _, cmp = tiny
    morph, greedy = A.comparison_figures(cmp)
    axes = morph.get_axes()
    assert len(axes) == 4
    for ax in axes[:3]:
        assert ax.get_xscale() == "log" and ax.get_xlabel() == "open run length (m)" and ax.get_ylabel()
        assert all(0 <= y <= 1 for line in ax.get_lines() for y in line.get_ydata())
    assert "$1 - R_4$" in axes[3].get_ylabel()
    assert [t.get_text() for t in axes[0].get_legend().get_texts()][:2] == ["synthetic", "real (all extracts)"]
    ax = greedy.get_axes()[0]
    assert ax.get_yscale() == "log" and "201" in ax.get_ylabel() and len(ax.get_xticklabels()) == 4
