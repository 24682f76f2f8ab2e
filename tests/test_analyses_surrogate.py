"""repro.analyses.surrogate: the surrogate report's computations, figures and verdicts, on tiny
maps (16-24 cells) and synthetic inputs; the trained networks' part runs in the notebook (nbval)."""

import io
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import torch

from conftest import blocky_map
from repro.engine import objective as cv
from repro.analyses import METHOD_LABELS, REGISTRY, method_label
from repro.analyses import surrogate as A
from repro.maps.environments import sample_environment
from repro.learned.data import LABEL_WEIGHTS, PAPER_SIZES, build_dataset, load_manifest
from repro.learned.infer import Surrogate
from repro.learned.model import FCDenseNet, TiramisuConfig
from repro.engine.viewsheds import viewshed

TINY = TiramisuConfig(down_blocks=(1,) * 6, up_blocks=(1,) * 6, bottleneck_layers=1, growth_rate=4,
                      out_chans_first_conv=8)


def _render(fig):
    """Draw the figure (mathtext parsed, layout done): a bad label raises here."""
    fig.savefig(io.BytesIO(), format="png", dpi=40)


@pytest.fixture(scope="module")
def tiny_net():
    torch.manual_seed(0)
    model = FCDenseNet(TINY)
    return Surrogate(model, [1.0] * 4, 3, LABEL_WEIGHTS, {"setup": {}, "n_parameters": 0}, torch.device("cpu"))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A real D_0 of two 16-cell maps (Algorithm 1 to 99%, every sample stored)."""
    root = tmp_path_factory.mktemp("d0")
    build_dataset(root, name="d0", eps=0.0, n_maps=2, map_seed=5000, size=16, crop_px=32, val_fraction=0.5)
    return load_manifest(root)


# ---------------------------------------------------------------------------------------------
# labels and words
# ---------------------------------------------------------------------------------------------


def test_tex_labels_are_mathtext_of_the_one_table_of_labels():
    from matplotlib.mathtext import MathTextParser

    parser = MathTextParser("path")
    assert method_label_math("surrogate:dplus") == r"Algorithm 1 with $G_{k}^{\theta}[D_{+}]$"
    assert method_label_math("surrogate:deps") == r"Algorithm 1 with $G_{k}^{\theta}[D_{\varepsilon}]$"
    assert method_label_math("parallel") == "Algorithm 2 ($G_{1}$ × 3)"
    assert method_label_math("lazy@anywhere") == "Algorithm 1 ($G_{k}$), anywhere"
    for m in METHOD_LABELS:
        t = method_label_math(m)
        assert t.count("$") % 2 == 0
        outside = "".join(t.split("$")[0::2])
        assert "θ" not in outside and "^" not in outside and "_" not in outside, t
        for seg in t.split("$")[1::2]:
            parser.parse(f"${seg}$")  # raises on bad mathtext
    assert method_label_math("random") == method_label("random") == "random"


def method_label_math(m):
    return method_label(m, math=True)


def test_dataset_labels_come_from_the_method_labels():
    assert [A.dataset_label(k) for k in A.DATASETS] == ["D_0", "D_ε", "D_+"]
    assert [A.dataset_label(k, tex=True) for k in A.DATASETS] == ["$D_{0}$", r"$D_{\epsilon}$", "$D_{+}$"]


def test_seed_ranges():
    assert A.seed_ranges([1002, 1000, 1001, 1005, 1007, 1006]) == "1000-1002, 1005-1007"
    assert A.seed_ranges([3]) == "3"
    assert A.seed_ranges([]) == "none"


def test_example_map_states_its_seed_only_when_the_generator_gives_it_again(tmp_path):
    h = sample_environment(16, 3, crop_px=32).heights
    p = tmp_path / "m.npy"
    np.save(p, h)
    got, text = A.example_map(str(p), map_size=16, crop_px=32, seed=3)
    assert np.array_equal(got, h) and "seed 3" in text and "checked" in text
    _, text = A.example_map(str(p), map_size=16, crop_px=32, seed=4)
    assert "unknown" in text
    h2 = h.copy()
    h2[0, 0] += 0.5
    np.save(p, h2)
    _, text = A.example_map(str(p), map_size=16, crop_px=32, seed=3)
    assert "unknown" in text
    _, text = A.example_map(None, map_size=16, crop_px=32, seed=3)
    assert "synthetic generator, seed 3" in text


# ---------------------------------------------------------------------------------------------
# surrogate-dplus: the comparison on the study's maps
# ---------------------------------------------------------------------------------------------


def _summary(dplus_offset: int, n_maps: int = 8, missing=None):
    """A study summary: every method of COMPARED on ``n_maps`` maps; D_+ needs ``dplus_offset``
    sensors more than D_0 on every map (negative: fewer); ``missing``: (method, map) not reached."""
    rows = []
    base = {"lazy": 10, "surrogate:d0": 20, "surrogate:deps": 18, "parallel": 11, "random": 30}
    for i in range(n_maps):
        for m in A.COMPARED:
            n90 = base.get(m, 20 + dplus_offset) + i
            rows.append({"map": i, "map_seed": 1000 + i, "method": m, "seed": 0, "where": "street", "size": 16,
                         "crop_px": 32, "source": "synthetic", "n90": n90, "n70": n90 // 2, "run_s": 0.1})
        rows.append({"map": i, "map_seed": 1000 + i, "method": "lazy", "seed": 1, "where": "street", "size": 16,
                     "crop_px": 32, "source": "synthetic", "n90": 999, "n70": 999, "run_s": 0.1})  # a spread seed
    s = pd.DataFrame(rows)
    for m, i in missing or []:
        s.loc[(s["method"] == m) & (s["map"] == i) & (s["seed"] == 0), "n90"] = pd.NA
    s["n90"] = s["n90"].astype("Int64")
    s["n70"] = s["n70"].astype("Int64")
    return s


def _scale(ratio):
    return A.Scale(pd.DataFrame(), ratio, ratio, ratio, "stub scale")


def _val():
    t = pd.DataFrame({"argmax_in_set_G": [0.5, 0.4]}, index=["D_+", "D_0"])
    return A.Validation(t, 10, 2)


def test_compare_counts_censors_and_orients_the_pairs():
    comp = A.compare(_summary(-5, missing=[("surrogate:d0", 0)]), max_sensors=200)
    assert comp.methods == list(A.COMPARED) and comp.n_maps == 8 and comp.censor == 201
    d0 = comp.counts["n90"]["surrogate:d0"]
    assert d0[0] == 201 and list(d0[1:]) == [20 + i for i in range(1, 8)]  # seed 1 rows left out
    assert comp.reached["n90"]["surrogate:d0"].tolist() == [False] + [True] * 7
    q = comp.quartiles.loc[("90%", method_label("surrogate:dplus"))]
    assert q["median"] == pytest.approx(np.median([15 + i for i in range(8)]))
    assert q["not reached"] == 0 and comp.quartiles.loc[("90%", method_label("surrogate:d0")), "not reached"] == 1
    r = comp.pair("90%", "surrogate:dplus", "surrogate:d0")
    assert r["a better on"] == 8 and r["b better on"] == 0 and r["median a - b"] < 0
    assert r["p"] == pytest.approx(2 / 2 ** 8)  # exact two-sided Wilcoxon: all 8 differences one way
    assert set(A.pairs_table(comp)["a"]) <= set(METHOD_LABELS.values())


def test_dplus_verdict_flips_with_the_evidence_and_the_scale():
    assert A.dplus_status(0.01, 30, 10, 0.05, 1.0, 1.0) == "reproduced"
    assert A.dplus_status(0.01, 30, 10, 0.05, 0.1, 0.1) == "reproduced"  # a significant result at any scale
    assert A.dplus_status(0.20, 30, 10, 0.05, 1.0, 1.0) == "not reproduced"
    assert A.dplus_status(0.01, 10, 30, 0.05, 1.0, 1.0) == "not reproduced"  # significant the other way
    assert A.dplus_status(0.01, 10, 30, 0.05, 0.4, 1.0) == "contrary at reduced scale"  # decided, the other way
    assert A.dplus_status(0.20, 30, 10, 0.05, 1.0, 0.49) == "inconclusive"  # undecided, at reduced scale
    better = A.dplus_claim(A.compare(_summary(-5), 200), _val(), _scale(1.0), 0.05)
    worse = A.dplus_claim(A.compare(_summary(+5), 200), _val(), _scale(1.0), 0.05)
    small = A.dplus_claim(A.compare(_summary(+5), 200), _val(), _scale(0.1), 0.05)
    assert (better["status"], worse["status"], small["status"]) == ("reproduced", "not reproduced",
                                                                    "contrary at reduced scale")
    assert "Wilcoxon" in better["reproduced"] and "alpha = 0.05" in better["reproduced"]
    assert "median 18.5 (" in better["reproduced"] and " vs 23.5 (" in better["reproduced"]  # not "18 vs 24"
    assert "significantly better" in worse["note"] and "cannot refute" in small["note"]


def test_box_figure_has_labelled_axes():
    fig = A.box_figure(A.compare(_summary(-5, missing=[("random", 2)]), 200))
    axes = fig.axes
    assert len(axes) == 2
    assert all(a.get_ylabel() == "sensors (count)" for a in axes)
    assert "90%" in axes[0].get_title() and "70%" in axes[1].get_title()
    assert any("$G_{k}^{\\theta}" in t.get_text() for t in axes[0].get_xticklabels())
    _render(fig)


def test_history_figure():
    hist = pd.DataFrame([{"network": n, "epoch": e, "train_loss": 1.0 / e, "val_loss": 1.2 / e,
                          "val_argmax_in_set_G": 0.1 * e, "val_gain_ratio_G": 0.5 + 0.1 * e}
                         for n in A.DATASETS for e in (1, 2, 3)])
    fig = A.history_figure(hist)
    assert len(fig.axes) == 3 and all(a.get_xlabel() == "epoch" for a in fig.axes)
    assert fig.axes[0].get_yscale() == "log" and all(a.get_ylabel() for a in fig.axes)
    assert len(fig.axes[0].lines) == 6 and len(fig.axes[1].lines) == 3
    _render(fig)


# ---------------------------------------------------------------------------------------------
# surrogate-example
# ---------------------------------------------------------------------------------------------


def test_run_example_and_its_figure(tiny_net):
    h = blocky_map(16, seed=2)
    ex = A.run_example(h, tiny_net, eps=0.01, max_sensors=12, place_seed=0)
    assert list(ex.runs) == list(A.EXAMPLE_METHODS)
    for m, r in ex.runs.items():
        e = ex.early[m]
        assert ex.n_early[m] == min(20, e.n_sensors)
        assert ex.coverage_early[m] == pytest.approx(e.coverage[ex.n_early[m] - 1][-1])
        if e is not r and m != "parallel":  # extended: the same seed gives the same first sensors
            assert [tuple(s) for s in e.sensors[:r.n_sensors]] == [tuple(s) for s in r.sensors]
        for s in list(r.sensors) + list(e.sensors[:ex.n_early[m]]):
            assert np.array_equal(ex.gs[tuple(s)], viewshed(h, s))
    t = A.example_table(ex)
    assert list(t.index) == [method_label(m) for m in A.EXAMPLE_METHODS]
    fig = A.example_figure(ex, z=0.25)
    maps = [a for a in fig.axes if a.get_xlabel() == "column (cells)"]
    assert len(maps) == 6
    clims = {a.images[0].get_clim() for a in maps}
    assert len(clims) == 1  # one colour scale for every panel
    for a in maps:
        assert a.get_ylabel() == "row (cells)" and "order-3 coverage" in a.get_title() and "sensors" in a.get_title()
        assert a.images[0].colorbar.ax.get_ylabel()
    assert "$G_{k}^{\\theta}[D_{+}]$" in maps[0].get_title()
    assert "height 0.25" in fig.get_suptitle()
    # the panels show the order at the slice height: count of sensors with z > g, obstacles -1
    r = ex.runs["lazy"]
    s = np.asarray(r.sensors)
    want = np.minimum(sum((0.25 > ex.gs[tuple(v)]).astype(int) for v in s), 3)
    want = np.where(h >= 0.25, -1, want)
    assert np.array_equal(np.asarray(maps[4].images[0].get_array()), want)
    _render(fig)


class _Run:
    def __init__(self, n90):
        self.n90 = n90

    def sensors_needed(self, target):
        return self.n90


def _example(c20, n90):
    runs = {m: _Run(n90) for m in A.EXAMPLE_METHODS}
    return A.Example(np.zeros((16, 16)), runs, {}, {m: 20 for m in runs}, {m: c20 for m in runs})


def test_example_verdict_is_the_one_rule():
    assert A.example_claim(_example(0.57, 47))["status"] == "reproduced"
    assert A.example_claim(_example(0.66, 36))["status"] == "reproduced"  # within 10 points, within 25%
    assert A.example_claim(_example(0.68, 47))["status"] == "differs"
    assert A.example_claim(_example(0.57, 35))["status"] == "differs"
    assert A.example_claim(_example(0.57, None))["status"] == "not reproduced"
    assert A.combined_status(["reproduced", "differs"]) == "differs"
    assert A.combined_status(["not reproduced", "differs"]) == "not reproduced"


# ---------------------------------------------------------------------------------------------
# surrogate-weights: the stored labels with other weights
# ---------------------------------------------------------------------------------------------


def _sample(man, i):
    from repro.maps.environments import study_map
    from repro.learned.data import sample_refs

    ref = sample_refs(man)[i]
    x, y, m = (np.load(getattr(ref, k), mmap_mode="r")[ref.row] for k in ("x", "y", "mask"))
    p = man.data["params"]
    return np.array(x), np.array(y), np.array(m), study_map(ref.map_key[1], p["size"], p["crop_px"]).heights


def test_labels_rebuild_the_exact_gain_of_other_weights(dataset):
    wc = A.check_label_weights({"d0": dataset}, n_samples=3, n_cells=20, seed=1, datasets=("d0",))
    assert wc.n_samples == 3 and wc.consistent and wc.errors.size > 0
    assert np.all(wc.errors <= wc.bounds) and wc.status == "reproduced"
    assert len(wc.table) == 3 * len(A.CHECK_WEIGHTS)
    row = A.weights_claim(wc)
    assert row["id"] == "surrogate-weights" and row["status"] == "reproduced"
    again = A.check_label_weights({"d0": dataset}, n_samples=3, n_cells=20, seed=1, datasets=("d0",))
    assert np.array_equal(again.errors, wc.errors)  # seeded: the same samples and cells


def test_exact_gain_against_a_hand_computed_visible_volume(dataset):
    x, y, mask, h = _sample(dataset, 0)  # the first sample of a map: P is empty
    cells = np.argwhere(mask > 0)[:5]
    r = A.label_gain_errors(x, y, mask, h, weights=((1.0, 0.0, 0.0),), cells=cells)
    assert r["n_sensors"] == 0 and r["psi_equal"] and r["heights_equal"]
    for i, (rr, cc) in enumerate(cells):  # V_1(x, {}) = dx^2 sum(top - min(max(g, h), top))
        e = np.minimum(np.maximum(viewshed(h, (rr, cc)).astype(np.float64), h), 1.0)
        assert r["exact"][i, 0] == pytest.approx(cv.cell_area(h.shape) * np.sum(1.0 - e), rel=1e-6)
    # the label weights' rebuild matches the stored G channel too
    r = A.label_gain_errors(x, y, mask, h, weights=(LABEL_WEIGHTS,), cells=cells)
    assert np.allclose(r["rebuilt"][:, 0], r["stored_g"], rtol=1e-6)


def test_weights_verdict_flips_when_the_labels_are_wrong(dataset):
    x, y, mask, h = _sample(dataset, 2)
    cells = np.argwhere(mask > 0)[::7]
    ok = A.label_gain_errors(x, y, mask, h, cells=cells)
    assert A.weights_status(np.abs(ok["rebuilt"] - ok["exact"]), ok["bound"]) == "reproduced"
    bad = y.copy()
    bad[1:] = y[0]  # labels that are G_3 in every channel: other weights cannot be rebuilt
    r = A.label_gain_errors(x, bad, mask, h, weights=((1.0, 1.0, 1.0),), cells=cells)
    assert A.weights_status(np.abs(r["rebuilt"] - r["exact"]), r["bound"]) == "not reproduced"
    wrong_map = A.label_gain_errors(x, y, mask, blocky_map(16, seed=4), cells=cells[:2])
    assert not (wrong_map["heights_equal"] and wrong_map["psi_equal"])
    assert A.weights_status([0.0], [1e-9], consistent=False) == "not reproduced"
    assert A.weights_status([2e-9], [1e-9]) == "not reproduced"
    assert A.weights_status([], []) == "inconclusive"


# ---------------------------------------------------------------------------------------------
# surrogate-scale and timing
# ---------------------------------------------------------------------------------------------


def test_paper_parameter_count():
    from repro.learned.model import PAPER, n_parameters

    assert n_parameters(FCDenseNet(PAPER)) == A.PAPER_PARAMETERS


def test_scale_ratios():
    class Man:
        def __init__(self, n, n_train):
            self.n, self.t = n, n_train

        def n_samples(self, split=None):
            return self.t if split == "train" else self.n

    man = {"d0": Man(2288, 2042), "deps": Man(1028, 907), "dplus": Man(2188, 1942)}
    nets = {k: SimpleNamespace(meta={"setup": {"n_train": 1200, "epochs": 4}, "n_parameters": 783140}) for k in man}
    sc = A.scale(SimpleNamespace(manifests=man, nets=nets), {"train": {"max_train": 1200}})
    assert sc.data_ratio == pytest.approx(min(2042 / 25202, 907 / 11924, 1942 / 24697))
    assert sc.param_ratio == pytest.approx(783140 / 12702628) and sc.epoch_ratio == pytest.approx(4 / 30)
    assert sc.table.loc["D_0: samples", "here"] == 2288 and sc.table.loc["D_0: samples", "paper"] == PAPER_SIZES["d0"]
    assert sc.table.loc["epochs", "paper"] == 30 and "at most 1200" in sc.text
    row = A.scale_claim(sc)
    assert row["status"] == "assumption" and row["class"] == "assumption"


def test_timing_verdict_and_row():
    def t(net_s):
        ex = {"exact_streamed_s": 2.0, "exact_table_s": 0.4, "table_build_s": 3.0, "candidates": 10}
        return A.Timing(ex, {("cpu", "paper network"): {"fp32_s": 2 * net_s, "cl_bf16_s": net_s},
                             ("cpu", "trained here"): {"fp32_s": 0.01, "cl_bf16_s": 0.001}}, 128, "stub", None)

    assert t(0.5).ratios == pytest.approx((4.0, 0.8))  # the trained network's time does not count
    # judged against the 18x the claim quotes, on the best exact path: 10x, 4x, 0.8x
    rows = [A.timing_claim(t(s)) for s in (0.04, 0.1, 0.5)]
    assert [r["status"] for r in rows] == ["reproduced", "differs", "not reproduced"]
    assert all(r["varies"] for r in rows) and "18x" in rows[0]["paper"]
    assert A.timing_status(20, 1.5) == "not reproduced"  # beating only the streamed brute force is not the claim
    assert A.timing_status(2, 9.0) == "reproduced" and A.timing_status(2, 8.9) == "differs"
    assert A.timing_status(2, 2.0) == "differs" and A.timing_status(0.5, 0.2) == "not reproduced"
    assert t(0.5).table.loc["exact G_3, streamed (viewsheds swept)", "seconds"] == 2.0
    # rounds of measurements: the median round's band; about 1x in every round is not the paper's 18x
    tm = t(0.5)
    tm.rounds = [(4.0, 0.8), (3.0, 1.2), (4.1, 0.9)]
    row = A.timing_claim(tm)
    assert row["status"] == "not reproduced" and "1.2x" in row["note"] and "inconclusive" not in row["note"]
    tm.rounds = [(40.0, 10.0), (3.0, 1.2), (41.0, 12.0)]  # the load decided: both sides of the bands
    row = A.timing_claim(tm)
    assert row["status"] == "inconclusive" and "both sides" in row["note"]
    assert A.timing_status(2, 1.5, [(2, 1.5), (3, 2.5), (3, 3)]) == "differs"


def test_measure_timing_runs_rounds_and_keeps_the_median_one():
    from repro.learned.model import TiramisuConfig

    tiny = TiramisuConfig(down_blocks=(1,) * 6, up_blocks=(1,) * 6, bottleneck_layers=1, growth_rate=4,
                          out_chans_first_conv=8)
    from repro.maps.environments import sample_environment

    tm = A.measure_timing(sample_environment(32, 1, crop_px=64).heights, tiny, repeats=1, rounds=3)
    assert len(tm.rounds) == 3 and tm.ratios[1] == sorted(r[1] for r in tm.rounds)[1]
    assert ("cpu", "trained here") in tm.forward and A.timing_claim(tm)["status"] in (
        "reproduced", "differs", "not reproduced", "inconclusive")


def test_the_module_writes_exactly_the_registered_claims(dataset):
    wc = A.check_label_weights({"d0": dataset}, n_samples=1, n_cells=4, datasets=("d0",))
    ex = {"exact_streamed_s": 2.0, "exact_table_s": 0.4, "table_build_s": 3.0, "candidates": 10}
    tm = A.Timing(ex, {("cpu", "paper network"): {"fp32_s": 1.0, "cl_bf16_s": 1.0}}, 16, "stub", None)
    rows = A.claims(A.compare(_summary(-5), 200), _val(), _example(0.57, 47), _scale(1.0), wc, tm, 0.05,
                    other_weights=_other_weights(40, 37))
    assert [r["id"] for r in rows] == [c.id for c in REGISTRY["surrogate"].claims]
    assert all(r["report"] == A.REPORT for r in rows)


def _other_weights(net, exact):
    return pd.DataFrame({"sensors for 90% order 3": [net, exact], "order-3 coverage at 20 sensors (%)": [1.0, 2.0]},
                        index=pd.MultiIndex.from_tuples([("(1.0, 0.0, 0.0)", "network, V channels recombined"),
                                                         ("(1.0, 0.0, 0.0)", "exact G_k (Algorithm 1)")],
                                                        names=["weights", "gain"]))


def test_other_weights_on_the_network_reach_every_status():
    st = A.weights_net_status
    assert st([(40, 37), (30, 28)], 0.06) == "reproduced"           # within 25% for every weight
    assert st([(113, 37), (30, 28)], 0.06) == "contrary at reduced scale"  # more than twice the exact count
    assert st([(113, 37)], 0.9) == "not reproduced"                  # ... at the paper's scale
    assert st([(None, 37)], 0.06) == "contrary at reduced scale"     # 90% never reached
    assert st([(60, 37)], 0.06) == "differs"                         # between 25% and twice
    assert st([(60, None)], 0.06) == "inconclusive" and st([], 0.06) == "inconclusive"
    t = pd.DataFrame({"sensors for 90% order 3": [113, 37, 30, 28], "order-3 coverage at 20 sensors (%)": [1, 2, 3, 4]},
                     index=pd.MultiIndex.from_tuples([("(1.0, 0.0, 0.0)", "network, V channels recombined"),
                                                      ("(1.0, 0.0, 0.0)", "exact G_k (Algorithm 1)"),
                                                      ("(1.0, 1.0, 1.0)", "network, V channels recombined"),
                                                      ("(1.0, 1.0, 1.0)", "exact G_k (Algorithm 1)")],
                                                     names=["weights", "gain"]))
    sc = A.Scale(pd.DataFrame(), 0.09, 0.062, 2 / 30, "")
    row = A.weights_net_claim(t, sc)
    assert row["id"] == "surrogate-weights-net" and row["status"] == "contrary at reduced scale"
    assert "w = (1.0, 0.0, 0.0): network 113, exact 37" in row["reproduced"]
