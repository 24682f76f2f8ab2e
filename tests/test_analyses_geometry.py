"""The geometry report's module: the views against an explicit SVD, the draws, the fullness
verdict flipping with the evidence, the network table, the paper-scale cost, the maps note and
the figures. Tiny synthetic datasets (4 x 4 x 4 = 64 numbers a sample)."""

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from repro.analyses import geometry as A
from repro.learned.data import PAPER_SIZES, Manifest, SampleRef

SHAPE = (4, 4, 4)  # channels, rows, cols
F = int(np.prod(SHAPE))


def _refs(tmp_path, name, X):
    """Write X (n, 64) as one chunk of (n, 4, 4, 4) samples (inputs and labels alike)."""
    p = tmp_path / f"{name}.npy"
    np.save(p, X.reshape(len(X), *SHAPE).astype(np.float32))
    return [SampleRef(str(p), str(p), str(p), i, (name, 0)) for i in range(len(X))]


def _sets(tmp_path, dplus_full=True, n=60):
    """D_+ (and D_eps) with standard deviations falling over two decades along the axes; D_0 on
    D_+'s three leading axes only (``dplus_full``: D_+ is the fuller), or round, every axis
    alike (D_0 is the fuller)."""
    rng = np.random.default_rng(0)
    steep = lambda m: rng.normal(size=(m, F)) * np.geomspace(1, 1e-2, F)  # noqa: E731
    d0 = rng.normal(size=(n, F)) * 0.1
    if dplus_full:
        d0[:, 3:] = 0
    data = {"dplus": steep(n), "d0": d0, "deps": steep(n)}
    return {k: _refs(tmp_path, k, v) for k, v in data.items()}


def test_paper_view_spectra_match_an_explicit_svd_and_reruns_are_identical(tmp_path):
    refs = _sets(tmp_path)
    g = A.analyse(refs, n_samples=20, n_boot=20, seed=3, labels_view=True, shape=SHAPE[1:])
    assert list(g.views) == [A.PAPER_VIEW, A.HELD_VIEW, A.LABELS_VIEW]
    v = g.views[A.PAPER_VIEW]
    Xf = np.load(refs["dplus"][0].x).reshape(60, -1).astype(np.float64)
    mu = Xf.mean(0)
    _, s, Vt = np.linalg.svd(Xf - mu, full_matrices=False)
    r = int((s > 1e-6 * s[0]).sum())
    assert v.rank == r == 59  # centring removes one dimension
    assert v.start == round(11000 / 24697 * r)
    for k in A.DATASETS:
        assert len(v.samples[k]) == 20 == v.stats[k]["X"]
        Y = np.stack([np.load(q.x)[q.row].ravel() for q in v.samples[k]]).astype(np.float64)
        ref = np.sort(((Y - mu) @ Vt[:r].T).var(axis=0))[::-1]
        np.testing.assert_allclose(v.spectra[k], ref, rtol=1e-5, atol=1e-9)
    again = A.analyse(refs, n_samples=20, n_boot=20, seed=3, labels_view=True, shape=SHAPE[1:])
    for name in g.views:
        for k in A.DATASETS:
            assert np.array_equal(g.views[name].spectra[k], again.views[name].spectra[k])
            assert g.views[name].stats[k]["effective_rank_ci"] == again.views[name].stats[k]["effective_rank_ci"]
    other = A.analyse(refs, n_samples=20, n_boot=20, seed=4, labels_view=False, shape=SHAPE[1:])
    assert list(other.views) == [A.PAPER_VIEW, A.HELD_VIEW]
    assert [q.row for q in other.views[A.PAPER_VIEW].samples["d0"]] != [q.row for q in v.samples["d0"]]


def test_the_held_out_view_draws_nothing_from_its_frame(tmp_path):
    refs = _sets(tmp_path)
    g = A.analyse(refs, n_samples=40, n_boot=5, seed=0, labels_view=False, shape=SHAPE[1:])
    h = g.views[A.HELD_VIEW]
    frame = {(q.x, q.row) for q in h.frame_refs}
    assert len(frame) == h.n_frame == 30
    drawn = {(q.x, q.row) for q in h.samples["dplus"]}
    assert len(drawn) == 30 and not drawn & frame  # only 30 left outside the frame
    assert len(g.views[A.PAPER_VIEW].samples["dplus"]) == 40


def test_draw_is_uniform_without_replacement_and_honours_exclusions(tmp_path):
    refs = _refs(tmp_path, "a", np.zeros((10, F)))
    rng = np.random.default_rng(1)
    d = A.draw(refs, 4, rng, exclude=refs[:3])
    rows = [q.row for q in d]
    assert rows == sorted(rows) and len(set(rows)) == 4 and min(rows) >= 3
    assert len(A.draw(refs, 99, np.random.default_rng(1))) == 10


def test_verdict_flips_with_the_evidence_on_the_held_out_view(tmp_path):
    (tmp_path / "a").mkdir()
    full = A.analyse(_sets(tmp_path / "a"), 20, 40, 0, False, SHAPE[1:])
    assert A.JUDGED_VIEW == A.HELD_VIEW
    assert A.fuller_than(full.views[A.HELD_VIEW]) == (True, True)
    row = A.claims(full, pd.DataFrame())[0]
    assert row["id"] == "geometry" and row["status"] == "reproduced at reduced scale"  # 60 of 24,697 samples
    assert row["report"] == "geometry.html" and "judged on the held-out view" in row["note"]
    assert row["reproduced"].startswith("held-out view") and "paper's view (descriptive" in row["reproduced"]
    (tmp_path / "b").mkdir()
    thin = A.analyse(_sets(tmp_path / "b", dplus_full=False), 20, 40, 0, False, SHAPE[1:])
    assert A.fuller_than(thin.views[A.HELD_VIEW]) == (False, False)
    assert A.fuller_than(thin.views[A.HELD_VIEW], "d0", "dplus") != (False, False)  # D_0 fuller: contrary
    row = A.claims(thin, pd.DataFrame(), maps="synthetic generator, map seeds 1-2")[0]
    assert row["status"] == "contrary at reduced scale" and "below the half" in row["note"]
    assert row["maps"] == "synthetic generator, map seeds 1-2"
    big = dataclasses.replace(thin, sizes={**thin.sizes, "dplus": 20000})
    assert A.claims(big, pd.DataFrame())[0]["status"] == "not reproduced"
    assert A.claims(dataclasses.replace(full, sizes={**full.sizes, "dplus": 20000}), pd.DataFrame())[0]["status"] \
        == "reproduced"


def test_the_verdict_reads_the_held_out_view_not_the_papers(tmp_path):
    g = A.analyse(_sets(tmp_path), 20, 40, 0, False, SHAPE[1:])
    args = A.status_inputs(g)
    hv = g.views[A.HELD_VIEW].stats
    assert args["dplus_rank"] == tuple(hv["dplus"]["effective_rank_ci"]) and args["drawn"] == 20
    # the paper's view swapped for its opposite changes nothing; the held-out view's does
    pv = g.views[A.PAPER_VIEW]
    flipped = {"dplus": pv.stats["d0"], "d0": pv.stats["dplus"], "deps": pv.stats["deps"]}
    g2 = dataclasses.replace(g, views={**g.views, A.PAPER_VIEW: dataclasses.replace(pv, stats=flipped)})
    assert A.claims(g2, pd.DataFrame())[0]["status"] == A.claims(g, pd.DataFrame())[0]["status"]
    hvv = g.views[A.HELD_VIEW]
    flipped = {"dplus": hvv.stats["d0"], "d0": hvv.stats["dplus"], "deps": hvv.stats["deps"]}
    g3 = dataclasses.replace(g, views={**g.views, A.HELD_VIEW: dataclasses.replace(hvv, stats=flipped)})
    assert A.claims(g3, pd.DataFrame())[0]["status"] == "contrary at reduced scale"


# The plan's rule (repro.analyses.geometry:geometry_status): one case per status of its decision table.
_HI, _LO = (0.30, 0.40), (0.10, 0.20)  # disjoint: _HI above _LO
_MID = (0.15, 0.35)  # overlaps both
_R = dict(dplus_rank=(30.0, 32.0), d0_rank=(20.0, 22.0))  # D_+ above on the effective rank
RULE_CASES = {"geometry": [
    ("reproduced", dict(dplus_tail=_HI, d0_tail=_LO, **_R, ratio=0.6, drawn=40)),
    ("reproduced at reduced scale", dict(dplus_tail=_HI, d0_tail=_LO, **_R, ratio=0.01, drawn=40)),
    ("not reproduced", dict(dplus_tail=_LO, d0_tail=_HI, dplus_rank=_LO, d0_rank=_MID, ratio=0.5, drawn=40)),
    # overlapping intervals at the paper's scale: the effect did not show
    ("not reproduced", dict(dplus_tail=_MID, d0_tail=_LO, dplus_rank=_MID, d0_rank=_HI, ratio=1.0, drawn=40)),
    ("contrary at reduced scale", dict(dplus_tail=_LO, d0_tail=_HI, dplus_rank=_MID, d0_rank=_LO, ratio=0.49,
                                       drawn=40)),
    ("inconclusive", dict(dplus_tail=_MID, d0_tail=_LO, dplus_rank=_MID, d0_rank=_HI, ratio=0.1, drawn=40)),
    ("inconclusive", dict(dplus_tail=_HI, d0_tail=_LO, dplus_rank=_LO, d0_rank=_HI, ratio=0.1, drawn=40)),  # mixed
    ("inconclusive", dict(dplus_tail=_HI, d0_tail=_LO, **_R, ratio=0.9, drawn=1)),  # the validity check
]}

# RULE_CASES: tests/test_plan.py calls each plan's rule with each case and checks that the cases reach every
# status of its decision table.


def _view(stats):
    return A.View("v", "x", 10, 4, 10, 64, {}, {}, stats)


def test_fuller_than_needs_disjoint_intervals():
    a = {"tail_energy_ci": [0.3, 0.4], "effective_rank_ci": [5.0, 6.0]}
    b = {"tail_energy_ci": [0.1, 0.29], "effective_rank_ci": [4.0, 5.5]}
    assert A.fuller_than(_view({"dplus": a, "d0": b})) == (True, False)
    assert A.fuller_than(_view({"dplus": b, "d0": a})) == (False, False)


def test_network_table_and_the_explanation(tmp_path):
    g = A.analyse(_sets(tmp_path), 20, 10, 0, False, SHAPE[1:])
    hist = {k: [{"val_loss": 9.0, "val_argmax_in_set_G": 0.0, "val_gain_ratio_G": 0.0},
                {"val_loss": 1.0 + i, "val_argmax_in_set_G": 0.5, "val_gain_ratio_G": 0.7}]
            for i, k in enumerate(A.DATASETS)}
    summary = pd.DataFrame({"method": ["surrogate:d0"] * 3 + ["surrogate:dplus"] * 3,
                            "n90": pd.array([10, None, 30, 5, 6, 7], dtype="Int64")})
    side = A.network_table(g, hist, summary, max_sensors=200)
    assert list(side.index) == ["D_0", "D_eps", "D_+"]
    assert side.loc["D_0", "greedy: median sensors for 90%"] == 30.0  # 10, 201 (never), 30
    assert side.loc["D_+", "greedy: median sensors for 90%"] == 6.0
    assert np.isnan(side.loc["D_eps", "greedy: median sensors for 90%"])
    assert side.loc["D_eps", "validation loss"] == 2.0  # the last epoch
    assert side.loc["D_+", "effective rank (held-out view)"] == g.views[A.HELD_VIEW].stats["dplus"]["effective_rank"]
    assert A.explanation_of(g, side).startswith("yes")  # fuller here, and fewer sensors
    worse = summary.assign(n90=pd.array([1, 1, 1, 5, 6, 7], dtype="Int64"))
    assert A.explanation_of(g, A.network_table(g, hist, worse, 200)).startswith("no: D_+ is fuller but")
    assert "greedy: median sensors for 90%" not in A.network_table(g, hist, pd.DataFrame(), 200)
    assert A.explanation_of(g, A.network_table(g, hist, pd.DataFrame(), 200)) == "not measured (no greedy runs)"
    assert A.explanation(False, True) == "no: D_+ is not measurably fuller here"
    assert A.network_table(g, {}, summary, 200).empty


def test_paper_scale_cost_by_hand():
    c = A.paper_scale_cost(gram_s=2.0, eigh_s=0.5, n=100, features=400)
    assert c["gram_h"] == pytest.approx(2.0 * (24697 / 100) ** 2 * (65536 / 400) / 3600)
    assert c["eigh_min"] == pytest.approx(0.5 * (24697 / 100) ** 3 / 60)
    assert c["mem_gib"] == pytest.approx(max(2 * 24697 ** 2 * 8 + 24697 * 128 * 128 * 12, 3 * 24697 ** 2 * 8) / 2 ** 30)
    assert A.paper_scale_cost(1.0, 0.0, 100, 400)["eigh_min"] == pytest.approx(1e-3 * 246.97 ** 3 / 60)


def test_paper_scale_text_says_whether_it_fits(tmp_path):
    g = A.analyse(_sets(tmp_path), 10, 5, 0, False, SHAPE[1:])
    assert "does not fit this machine's 4 GiB" in A.paper_scale_text(g, machine_gib=4)
    assert "fits this machine's 64 GiB" in A.paper_scale_text(g, machine_gib=64)


def test_maps_note_and_scale_ratios():
    def man(name, data):
        return Manifest(Path(f"/nowhere/{name}/manifest.json"), data)

    params = {"size": 32, "crop_px": 64, "source": "synthetic"}
    mans = {"d0": man("d0", {"params": params, "chunks": [{"map_seed": s, "split": "train"} for s in (5000, 5001, 5003)]}),
            "deps": man("deps", {"params": {**params, "source": "osm:kotka"}, "chunks": [{"map_seed": 6000, "split": "val"}]}),
            "dplus": man("dplus", {"params": {"fraction_of_d0": 0.507, "seed": 4}, "chunks": []})}
    note = A.maps_note(mans)
    assert "D_0: synthetic generator, map seeds 5000-5001, 5003 (3 maps, 32 x 32 cells" in note
    assert "2 m per cell" in note and "D_eps: OpenStreetMap extracts kotka, map seeds 6000 (1 map," in note
    assert "50.7% of D_0's samples" in note and "draw seed 4" in note
    assert A.maps_short(mans) == ("D_0: synthetic generator, map seeds 5000-5001, 5003; D_eps: OpenStreetMap extracts "
                                  "kotka, map seeds 6000 (D_+ a view of both)")
    mans["deps"].data["params"]["source"] = "synthetic"
    assert A.maps_short(mans) == ("synthetic generator: D_0 map seeds 5000-5001, 5003, D_eps map seeds 6000 (D_+ a view "
                                  "of both)")
    r = A.scale_ratios({"d0": 2520.2, "deps": 1192.4, "dplus": 24697}, (64, 64))
    assert r["d0"] == pytest.approx(0.1) and r["deps"] == pytest.approx(0.1) and r["dplus"] == 1
    assert r["features"] == pytest.approx(0.25)
    assert PAPER_SIZES["dplus"] == 24697


def test_figures_have_labelled_axes(tmp_path):
    g = A.analyse(_sets(tmp_path), 20, 10, 0, True, SHAPE[1:])
    fig = A.spectra_figure(g)
    axes = fig.get_axes()
    assert len(axes) == 6
    for ax in axes:
        assert ax.get_yscale() == "log" and ax.get_xlabel() and "units$^2$" in ax.get_ylabel() and ax.get_title()
        assert [t.get_text() for t in ax.get_legend().get_texts()] == [A.TEX[k] for k in A.DATASETS]
    assert "volume" in axes[-1].get_ylabel() and "volume" not in axes[0].get_ylabel()
    assert "$D_+$" in axes[0].get_title() and "D_+" not in axes[0].get_title().replace("$D_+$", "")
    assert axes[0].get_lines()[0].get_xdata()[0] == g.views[A.PAPER_VIEW].start + 1
    f2 = A.fullness_figure(g)
    a2 = f2.get_axes()
    assert len(a2) == 2 and all(ax.get_ylabel() and ax.get_xlabel() == "view" for ax in a2)
    assert len(a2[0].get_xticklabels()) == 3
