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


def _val(rates=(0.5, 0.4, 0.45), chance=0.01, n=200):
    """A validation table: D_+, D_0, D_eps hit rates on ``n`` samples, a random pick's ``chance``."""
    t = pd.DataFrame({"argmax_in_set_G": list(rates) + [chance], "n_scored": [n] * len(rates) + [n]},
                     index=["D_+", "D_0", "D_ε"][:len(rates)] + [A.RANDOM_ROW])
    return A.Validation(t, n, 2)


PLAN = {"alpha": 0.05, "equivalence_ratio": 1.25, "chance_factor": 2, "min_untied": 6, "stall_margin": 0.05,
        "majority": 0.5, "under_limit": 100, "timing_factor": 18, "spacing_ratio": 1}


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


def test_dplus_verdict_flips_with_the_evidence_the_scale_and_the_networks():
    st = A.dplus_status
    assert st(0.01, 0.99, 8, 0.05, 6, 1.0) == "reproduced"
    assert st(0.01, 0.99, 8, 0.05, 6, 0.1) == "reproduced at reduced scale"
    assert st(0.20, 0.80, 8, 0.05, 6, 1.0) == "inconclusive"  # no effect shown: low power is not contrary
    assert st(0.99, 0.01, 8, 0.05, 6, 1.0) == "not reproduced"  # significant the other way
    assert st(0.99, 0.01, 8, 0.05, 6, 0.4) == "contrary at reduced scale"
    assert st(0.20, 0.80, 8, 0.05, 6, 0.49) == "inconclusive"  # undecided, at reduced scale
    assert st(0.01, 0.99, 5, 0.05, 6, 1.0) == "inconclusive"  # too few untied maps
    assert st(0.01, 0.99, 8, 0.05, 6, 1.0, dplus_valid=False) == "inconclusive"
    assert st(0.01, 0.99, 8, 0.05, 6, 1.0, d0_valid=False) == "inconclusive"
    ok = A.hit_rates(_val(), 2)
    better = A.dplus_claim(A.compare(_summary(-5), 200), _scale(1.0), PLAN, ok)
    worse = A.dplus_claim(A.compare(_summary(+5), 200), _scale(1.0), PLAN, ok)
    small = A.dplus_claim(A.compare(_summary(+5), 200), _scale(0.1), PLAN, ok)
    few = A.dplus_claim(A.compare(_summary(-5, n_maps=5), 200), _scale(1.0), PLAN, ok)
    assert (better["status"], worse["status"], small["status"], few["status"]) == (
        "reproduced", "not reproduced", "contrary at reduced scale", "inconclusive")
    assert "Wilcoxon" in better["reproduced"] and "alpha = 0.05" in better["reproduced"]
    assert "median 18.5 (" in better["reproduced"] and " vs 23.5 (" in better["reproduced"]  # not "18 vs 24"
    assert "p = 0.0039 for fewer" in better["reproduced"]  # one-sided exact: 2^-8
    assert "significantly better" in worse["note"] and "cannot refute" in small["note"]
    assert "5 untied maps" in few["note"]
    # a D_0 network at chance: the same maps are inconclusive, with the reason
    bad = A.hit_rates(_val(rates=(0.5, 0.012, 0.45), chance=0.0085, n=1000), 2)
    row = A.dplus_claim(A.compare(_summary(-5), 200), _scale(1.0), PLAN, bad)
    assert row["status"] == "inconclusive" and "did not learn" in row["note"] and "D_0's argmax" in row["note"]
    assert "D_+'s argmax" not in row["note"]


def test_dplus_tests_are_one_sided_on_the_per_map_differences():
    comp = A.compare(_summary(-5, missing=[("surrogate:d0", 0)]), max_sensors=200)
    t = A.dplus_tests(comp)
    assert t["untied"] == 8 and t["dplus_fewer"] == 8 and t["d0_fewer"] == 0 and t["maps"] == 8
    assert t["p_for"] == pytest.approx(2 ** -8) and t["p_against"] == pytest.approx(1.0)
    assert t["location"] < 0


# ---------------------------------------------------------------------------------------------
# the check before a verdict: hit rate against chance
# ---------------------------------------------------------------------------------------------


def test_a_network_is_valid_only_clearly_above_a_random_pick():
    from scipy.stats import beta

    assert A.network_valid(100, 200, 0.01, 2)  # 0.5 against 0.02
    # the referee's numbers: 0.016 of 1,000 samples against 0.0085 x 2 = 0.017 is not clearly above
    assert not A.network_valid(16, 1000, 0.0085, 2)
    assert not A.network_valid(0, 0, 0.01, 2) and not A.network_valid(5, 10, float("nan"), 2)
    # the bar is the Clopper-Pearson one-sided 95% lower bound, not the rate itself
    lb = beta.ppf(0.05, 30, 1000 - 30 + 1)
    assert A.network_valid(30, 1000, lb / 2 * 0.999, 2) and not A.network_valid(30, 1000, lb / 2 * 1.001, 2)
    h = A.hit_rates(_val(rates=(0.5, 0.012, 0.45), chance=0.0085, n=1000), 2)
    assert set(h) == set(A.DATASETS)
    assert h["dplus"]["valid"] and not h["d0"]["valid"] and h["d0"]["hits"] == 12
    assert h["d0"]["lower"] == pytest.approx(beta.ppf(0.05, 12, 989)) and h["d0"]["chance"] == 0.0085
    t = A.hit_rate_table(h, 2)
    assert list(t.index) == ["D_0", "D_ε", "D_+"] and t.loc["D_0", "valid for a verdict"] is False
    assert A.invalid_reason(h, ("dplus",)) == "" and A.invalid_reason(None, ("d0",)) == ""
    assert "12 of 1000" in A.invalid_reason(h, ("dplus", "d0"))
    assert A.val_eps({"train": {"val_eps": 0.05}}) == 0.05 and A.val_eps(None) == 0.01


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


def test_example_verdict_needs_a_valid_network_and_states_the_scale():
    ok = A.hit_rates(_val(), 2)
    bad = A.hit_rates(_val(rates=(0.012, 0.4, 0.45), chance=0.0085, n=1000), 2)
    assert A.example_claim(_example(0.57, 47), sc=_scale(0.1), hits=ok)["status"] == "reproduced at reduced scale"
    assert A.example_claim(_example(0.57, 47), sc=_scale(0.9), hits=ok)["status"] == "reproduced"
    assert A.example_claim(_example(0.57, None), sc=_scale(0.1), hits=ok)["status"] == "contrary at reduced scale"
    row = A.example_claim(_example(0.57, 47), sc=_scale(0.1), hits=bad)
    assert row["status"] == "inconclusive" and "did not learn" in row["note"]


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


def _timing(net_s, brute_s=2.0, gpu=None):
    ex = {"brute_s": brute_s, "streamed_s": 0.8, "table_s": 0.05, "table_build_s": 3.0, "table_total_s": 3.05,
          "candidates": 10}
    fw = {("cpu", "paper network"): {"fp32_s": 2 * net_s, "cl_bf16_s": net_s},
          ("cpu", "trained here"): {"fp32_s": 0.05, "cl_bf16_s": 0.04}}
    return A.Timing(ex, fw, 128, "stub", gpu, hardware="Some CPU, 2 cores, Linux x86_64; no GPU")


def test_timing_verdict_is_on_the_paper_network_against_the_brute_force():
    st = A.timing_status
    assert st([9.0], 18) == "reproduced" and st([8.9], 18) == "differs"
    assert st([2.0], 18) == "differs" and st([1.9], 18) == "not reproduced"
    assert st([20.0, 3.0, 21.0], 18) == "reproduced"  # the median round
    assert st([10.0, 1.2, 12.0], 18) == "inconclusive"  # the load decided: both sides of the bands
    assert st([], 18) == "inconclusive" and st([4.0], 8) == "reproduced"  # the bar is timing_factor / 2
    t = _timing(0.1)
    assert t.speedup == pytest.approx(20.0) and t.network_s("trained here") == 0.04
    m = t.matrix  # rows: networks, columns: exact paths; entries: exact / network's best
    assert list(m.index) == ["network trained here", "the paper's size"] and list(m.columns) == list(
        A.EXACT_PATHS.values())
    assert m.loc["network trained here", A.EXACT_PATHS["streamed_s"]] == pytest.approx(20.0)  # the referee's pair
    assert m.loc["the paper's size", A.EXACT_PATHS["table_total_s"]] == pytest.approx(30.5)
    # the trained network is 20x faster than the streamed path, but the claim's pair is not that one
    slow = _timing(1.35)
    row = A.timing_claim(slow, PLAN)
    assert slow.speedup == pytest.approx(2.0 / 1.35) and row["status"] == "not reproduced"
    assert "Some CPU, 2 cores" in row["note"] and "no GPU" in row["note"] and row["varies"]
    assert "18x" in row["paper"] and "brute-force" in row["reproduced"]
    assert A.timing_claim(_timing(0.1), PLAN)["status"] == "reproduced"
    tm = _timing(0.1)
    tm.rounds = [20.0, 1.5, 22.0]
    row = A.timing_claim(tm, PLAN)
    assert row["status"] == "inconclusive" and "both sides" in row["note"]
    assert t.table.loc[f"exact G_3, {A.EXACT_PATHS['brute_s']}", "seconds"] == 2.0


def test_brute_force_is_the_definition_and_matches_the_kernels():
    from repro.placement.problem import Problem

    h = blocky_map(16, seed=2)
    pr, psi = A.exact_setup(h, n_sensors=2, seed=1)
    g = A.brute_force_gains(pr.heights, pr.candidates, psi, pr.weights, pr.top, pr.sensor_height)
    v = cv.gains_streamed(pr.heights, pr.candidates, psi, pr.top)
    assert np.allclose(g, v @ pr.weights, rtol=1e-6, atol=1e-9)
    assert np.allclose(cv.gains_from_table(pr.table, psi, pr.top) @ pr.weights, g, rtol=1e-6, atol=1e-9)
    assert isinstance(pr, Problem) and (g >= -1e-12).all() and g.max() > 0
    ex = A.exact_times(pr, psi, repeats=1)
    assert set(A.EXACT_PATHS) <= set(ex) and ex["table_total_s"] == pytest.approx(ex["table_s"] + ex["table_build_s"])
    assert ex["candidates"] == len(pr.candidates)


def test_measure_timing_runs_rounds_and_keeps_the_median_one():
    tm = A.measure_timing(sample_environment(32, 1, crop_px=64).heights, TINY, repeats=1, rounds=3)
    assert len(tm.rounds) == 3 and tm.speedup == pytest.approx(sorted(tm.rounds)[1])
    assert ("cpu", "trained here") in tm.forward and A.timing_claim(tm, PLAN)["status"] in (
        "reproduced", "differs", "not reproduced", "inconclusive")
    assert tm.matrix.shape == (2, 4) and "cores" in tm.hardware and len(tm.round_times) == 3
    assert ("GPU" in tm.hardware) == torch.cuda.is_available() or "no GPU" in tm.hardware


def test_the_module_writes_exactly_the_registered_claims(dataset):
    wc = A.check_label_weights({"d0": dataset}, n_samples=1, n_cells=4, datasets=("d0",))
    rows = A.claims(A.compare(_summary(-5), 200), _val(), _example(0.57, 47), _scale(1.0), wc, _timing(0.1), PLAN,
                    other_weights=_other_weights(40, 37))
    assert [r["id"] for r in rows] == [c.id for c in REGISTRY["surrogate"].claims]
    assert all(r["report"] == A.REPORT for r in rows)
    # every row's status is one its plan's decision table names
    for r, c in zip(rows, REGISTRY["surrogate"].claims):
        assert c.plan is not None and r["status"] in c.plan.statuses(), (r["id"], r["status"])
    # networks at chance: every row that judges through one is inconclusive, the others are not
    bad = A.claims(A.compare(_summary(-5), 200), _val(rates=(0.012, 0.012, 0.012), chance=0.0085, n=1000),
                   _example(0.57, 47), _scale(1.0), wc, _timing(0.1), PLAN, other_weights=_other_weights(40, 37))
    st = {r["id"]: r["status"] for r in bad}
    assert st["surrogate-dplus"] == st["surrogate-example"] == st["surrogate-weights-net"] == "inconclusive"
    assert st["timing"] == "reproduced" and st["surrogate-scale"] == "assumption"


def test_facts_for_the_banner():
    meta = lambda n: {"setup": {"n_train": n, "epochs": 2}, "n_parameters": 783140, "environment": {}}  # noqa: E731
    nets = {k: SimpleNamespace(meta=meta(n)) for k, n in zip(A.DATASETS, (1200, 907, 1200))}
    inputs = SimpleNamespace(nets=nets, model_paths={k: f"results/surrogate/nets/{k}/model.pt" for k in nets},
                             built_here=False)
    hits = A.hit_rates(_val(rates=(0.5, 0.012, 0.45), chance=0.0085, n=1000), 2)
    f = A.facts(inputs, _scale(0.05), hits, _timing(0.1))
    assert f["samples_per_network"] == {"d0": 1200, "deps": 907, "dplus": 1200} and f["samples_trained"] == 1200
    assert set(f["hit_rate"]) == set(A.DATASETS) and set(f["hit_rate"]["d0"]) == {"rate", "lower", "chance", "valid"}
    assert f["hit_rate"]["d0"]["valid"] is False and f["hit_rate"]["dplus"]["valid"] is True
    assert f["timing_hardware"] == "Some CPU, 2 cores, Linux x86_64; no GPU" and f["networks_from"] == "default"
    assert A.networks_from({"d0": "results/surrogate/nets_full/d0/model.pt"}) == "full"
    assert A.networks_from({"d0": "x/model.pt"}, built_here=True) == "built here"
    assert "hit_rate" not in A.facts(inputs, _scale(0.05))


# ---------------------------------------------------------------------------------------------
# the plan's rules: one case for every status of each decision table
# ---------------------------------------------------------------------------------------------

_DP = {"alpha": 0.05, "min_untied": 6, "untied": 8}
RULE_CASES = {
    "surrogate-dplus": [
        ("inconclusive", {**_DP, "p_for": 0.001, "p_against": 0.99, "ratio": 1.0, "d0_valid": False}),
        ("inconclusive", {**_DP, "p_for": 0.001, "p_against": 0.99, "ratio": 1.0, "untied": 5}),
        ("reproduced", {**_DP, "p_for": 0.001, "p_against": 0.99, "ratio": 1.0}),
        ("reproduced at reduced scale", {**_DP, "p_for": 0.001, "p_against": 0.99, "ratio": 0.06}),
        ("not reproduced", {**_DP, "p_for": 0.99, "p_against": 0.001, "ratio": 1.0}),
        ("contrary at reduced scale", {**_DP, "p_for": 0.99, "p_against": 0.001, "ratio": 0.06}),
        ("inconclusive", {**_DP, "p_for": 0.3, "p_against": 0.7, "ratio": 0.5}),  # low power is not contrary
        ("inconclusive", {**_DP, "p_for": 0.3, "p_against": 0.7, "ratio": 0.49}),
    ],
    "surrogate-example": [
        ("inconclusive", {"coverage_early_pct": 57.0, "n_target": 47, "ratio": 1.0, "valid": False}),
        ("reproduced", {"coverage_early_pct": 60.0, "n_target": 40, "ratio": 1.0, "valid": True}),
        ("reproduced at reduced scale", {"coverage_early_pct": 60.0, "n_target": 40, "ratio": 0.06, "valid": True}),
        ("not reproduced", {"coverage_early_pct": 40.0, "n_target": None, "ratio": 1.0, "valid": True}),
        ("contrary at reduced scale", {"coverage_early_pct": 40.0, "n_target": None, "ratio": 0.06, "valid": True}),
        ("differs", {"coverage_early_pct": 70.0, "n_target": 47, "ratio": 0.06, "valid": True}),
    ],
    "surrogate-scale": [("assumption", {})],
    "surrogate-weights": [
        ("inconclusive", {"errors": [], "bounds": []}),
        ("reproduced", {"errors": [1e-10, 0.0], "bounds": [1e-9, 1e-9], "consistent": True}),
        ("not reproduced", {"errors": [2e-9], "bounds": [1e-9], "consistent": True}),
        ("not reproduced", {"errors": [0.0], "bounds": [1e-9], "consistent": False}),
    ],
    "surrogate-weights-net": [
        ("inconclusive", {"counts": [(40, 37)], "ratio": 1.0, "valid": False}),
        ("inconclusive", {"counts": [(40, None)], "ratio": 1.0, "valid": True}),
        ("reproduced", {"counts": [(40, 37), (30, 28)], "ratio": 1.0, "valid": True}),
        ("reproduced at reduced scale", {"counts": [(40, 37)], "ratio": 0.06, "valid": True}),
        ("not reproduced", {"counts": [(113, 37)], "ratio": 1.0, "valid": True}),
        ("contrary at reduced scale", {"counts": [(None, 37)], "ratio": 0.06, "valid": True}),
        ("differs", {"counts": [(60, 37)], "ratio": 0.06, "valid": True}),
    ],
    "timing": [
        ("inconclusive", {"speedups": [20.0, 1.5, 20.0], "timing_factor": 18}),
        ("inconclusive", {"speedups": [], "timing_factor": 18}),
        ("reproduced", {"speedups": [9.5, 12.0, 10.0], "timing_factor": 18}),
        ("differs", {"speedups": [3.0, 4.0, 8.0], "timing_factor": 18}),
        ("not reproduced", {"speedups": [1.1, 1.5, 1.2], "timing_factor": 18}),
    ],
}

# RULE_CASES: tests/test_plan.py calls each plan's rule with each case and checks that the cases reach every
# status of its decision table.


def _other_weights(net, exact):
    return pd.DataFrame({"sensors for 90% order 3": [net, exact], "order-3 coverage at 20 sensors (%)": [1.0, 2.0]},
                        index=pd.MultiIndex.from_tuples([("(1.0, 0.0, 0.0)", "network, V channels recombined"),
                                                         ("(1.0, 0.0, 0.0)", "exact G_k (Algorithm 1)")],
                                                        names=["weights", "gain"]))


def test_other_weights_on_the_network_reach_every_status():
    st = A.weights_net_status
    assert st([(40, 37), (30, 28)], 0.06) == "reproduced at reduced scale"  # within 25% for every weight
    assert st([(40, 37), (30, 28)], 0.6) == "reproduced"
    assert st([(40, 37)], 0.6, valid=False) == "inconclusive"        # the network at chance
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
    bad = A.hit_rates(_val(rates=(0.012, 0.4, 0.45), chance=0.0085, n=1000), 2)
    row = A.weights_net_claim(t, sc, hits=bad)
    assert row["status"] == "inconclusive" and "D_+'s argmax" in row["note"]
