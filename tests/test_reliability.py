"""Defects an outside review found in the numerical core, each pinned by a test that failed before
its fix: stochastic greedy's saturation, one (1 - eps) rule for every method, the lazy bound's
slack derived from the map, and the paired tests' pivot."""

import numpy as np
import pandas as pd
import pytest

from conftest import blocky_map
from repro.engine import objective as cv
from repro.placement.problem import Problem, bound_slack, choice_threshold, place
from repro.analyses.batches import paired_tests


# --------------------------------------------------------------------------------------------
# 1. stochastic greedy: saturation is a property of every candidate left, not of the sample
# --------------------------------------------------------------------------------------------


def courtyard_map(size: int = 40) -> np.ndarray:
    """An open map with one walled 4 x 4 courtyard: the last percent is only seen from inside."""
    h = np.zeros((size, size))
    c = size // 2
    h[c - 3 : c + 3, c - 3 : c + 3] = 1.0
    h[c - 2 : c + 2, c - 2 : c + 2] = 0.0
    return h


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stochastic_does_not_report_saturation_while_gains_remain(seed):
    pr = Problem.build(courtyard_map(), 3)
    assert pr.ceiling[-1] == 1.0  # street sensors inside the courtyard see it
    s = place(pr, "stochastic", eps=0.01, target=0.99, seed=seed)
    lazy = place(pr, "lazy", eps=0.01, target=0.99, seed=seed)
    assert lazy.stop_reason == "target"
    # before the fix: "saturated" at 98.99% (the sample held no courtyard cell)
    assert s.stop_reason == "target" and s.final()[-1] >= 0.99
    assert s.parameters.get("full_pool_steps", 0) >= 1


def test_stochastic_saturates_where_lazy_does():
    h = courtyard_map()
    h[18:22, 18:22] = 0.5  # a roofed courtyard: the space over its roof is hidden from every street cell
    pr = Problem.build(h, 3)
    assert pr.ceiling[-1] < 1
    s = place(pr, "stochastic", eps=0.0, target=1.0, seed=0, max_sensors=120)
    lazy = place(pr, "lazy", eps=0.0, target=1.0, seed=0, max_sensors=120)
    assert lazy.stop_reason == "saturated" and s.stop_reason == "saturated"
    np.testing.assert_allclose(s.final(), pr.ceiling, rtol=0, atol=1e-6)


# --------------------------------------------------------------------------------------------
# 5. one (1 - eps) rule
# --------------------------------------------------------------------------------------------


def test_choice_threshold_is_the_papers_rule():
    assert choice_threshold(2.0, 0.25) == 1.5
    assert choice_threshold(0.0, 0.5) == 0.0
    assert choice_threshold(-2.0, 0.25) == -2.5  # a band below a negative best, not above it
    b = 0.8575468723109818  # (1 - eps) * b and b - eps * |b| differ by an ulp here
    assert (1 - 0.01) * b < b - 0.01 * b
    assert choice_threshold(b, 0.01) == (1 - 0.01) * b


def test_network_greedy_uses_the_same_rule_as_placement():
    """A tie at the ulp where the two formulas differ: both candidates are in the choice set of
    Algorithm 1, so the network greedy must pick either, depending on the seed (before the fix it
    used ``best - eps * |best|`` and only ever picked the first)."""
    from repro.learned.net_greedy import surrogate_greedy
    from repro.learned.infer import Surrogate

    h = blocky_map(24, seed=3)
    pr = Problem.build(h, 3, table=True)
    b = 0.8575468723109818
    a_cell, b_cell = pr.candidates[5], pr.candidates[40]

    class Fixed(Surrogate):
        def __init__(self):
            self.k, self.label_weights, self.meta = 3, np.array([1, 0.5, 0.25]), {}

        def predict(self, heights, psi, top=1.0):
            out = np.zeros((4,) + heights.shape)
            out[0][tuple(a_cell)] = b
            out[0][tuple(b_cell)] = (1 - 0.01) * b
            return out

    firsts = {tuple(place(pr, surrogate_greedy, model=Fixed(), eps=0.01, seed=s, max_sensors=1).sensors[0])
              for s in range(12)}
    assert firsts == {tuple(a_cell), tuple(b_cell)}
    # and Algorithm 1's own chooser draws from the same set
    from repro.placement.problem import _choose

    picks = {_choose(np.array([b, (1 - 0.01) * b]), np.array([0, 1]), 0.01, np.random.default_rng(s))[0]
             for s in range(12)}
    assert picks == {0, 1}


# --------------------------------------------------------------------------------------------
# 6. the lazy bound's slack, derived from the map's width
# --------------------------------------------------------------------------------------------


def test_bound_slack_grows_with_the_row_length():
    assert bound_slack(128) == pytest.approx(2 * 129 * 2**-24, rel=1e-4)
    assert bound_slack(512) == pytest.approx(2 * 513 * 2**-24, rel=1e-3)
    assert bound_slack(512) > 1e-5  # the old fixed slack was too small beyond ~80 columns
    assert bound_slack(1024) > bound_slack(512) > bound_slack(128)


@pytest.fixture(scope="module")
def wide_problem():
    """512 x 512, streamed, with 160 street candidates spread over the map (the cost of brute
    force stays small; the rounding of 512-cell rows is what matters)."""
    h = blocky_map(512, seed=21, block=8, density=0.35)
    street = np.argwhere(h == 0)
    cand = street[np.random.default_rng(0).choice(len(street), 160, replace=False)]
    cand = cand[np.lexsort((cand[:, 1], cand[:, 0]))]
    return Problem.build(h, 3, candidates=cand, table=False)


def test_stale_gains_bound_fresh_ones_within_the_slack(wide_problem):
    """The property lazy evaluation relies on, measured on 512-cell rows: after each addition no
    candidate's computed gain exceeds its previous computed gain by more than the slack."""
    pr = wide_problem
    st = pr.state()
    w = pr.weights
    idx = np.arange(len(pr.candidates))
    prev = st.evaluate(idx, full=True) @ w
    np.testing.assert_allclose(prev, pr.visible * w[0], rtol=bound_slack(512), atol=0)
    rng = np.random.default_rng(1)
    slack = bound_slack(pr.heights.shape[1])
    worst = 0.0
    for x in rng.choice(len(idx), 6, replace=False):
        st.add(int(x))
        G = st.evaluate(idx, full=True) @ w
        pos = prev > 0
        worst = max(worst, float(np.max(G[pos] / prev[pos] - 1)))
        assert np.all(G <= prev * (1 + slack))
        prev = G
    assert worst < slack


def test_lazy_equals_brute_force_at_512_streamed(wide_problem):
    for eps, seed in ((0.0, 0), (0.01, 3)):
        a = place(wide_problem, "lazy", eps=eps, target=0.6, max_sensors=8, seed=seed)
        b = place(wide_problem, "greedy", eps=eps, target=0.6, max_sensors=8, seed=seed)
        assert a.sensors == b.sensors and a.gains == b.gains and a.coverage == b.coverage
        assert a.n_evaluations < b.n_evaluations


# --------------------------------------------------------------------------------------------
# 4. paired tests: one seed, censored maps kept
# --------------------------------------------------------------------------------------------


def test_paired_tests_pivot_on_one_seed_and_keep_censored_maps():
    na = pd.NA
    rows = [
        # map 0: lazy fails with seed 0 and succeeds with spread seed 1; the test is on seed 0
        (0, "lazy", 0, na), (0, "lazy", 1, 5), (0, "random", 0, 10),
        # map 1: every method fails: both censored, a tie, still a map of the comparison
        (1, "lazy", 0, na), (1, "random", 0, na),
        (2, "lazy", 0, 4), (2, "random", 0, 9),
        (3, "lazy", 0, 6), (3, "random", 0, 12),
    ]
    s = pd.DataFrame(rows, columns=["map", "method", "seed", "n90"])
    s["n90"] = s["n90"].astype("Int64")
    s = pd.concat([s, pd.DataFrame([{"map": 4, "method": "none", "error": "no street cell"}])], ignore_index=True)
    t = paired_tests(s, "n90", ["lazy", "random"], censor=201).iloc[0]
    assert t["maps"] == 4  # maps 0-3 (map 4 had no candidate at all)
    d = np.array([201 - 10, 0, 4 - 9, 6 - 12])
    assert t["median a - b"] == float(np.median(d))
    assert t["a better on"] == 2 and t["b better on"] == 1
    with pytest.raises(ValueError, match="seed 7"):
        paired_tests(s, "n90", ["lazy", "random"], censor=201, seed=7)


def test_gains_are_not_changed_by_the_slack(wide_problem):
    """The slack only decides what is re-evaluated: gains and sensors are brute force's (checked
    above); here, the first lazy step evaluates fewer candidates than there are."""
    r = place(wide_problem, "lazy", eps=0.0, target=0.6, max_sensors=1, seed=0)
    assert r.n_evaluations < len(wide_problem.candidates)
    V = cv.gains_streamed(wide_problem.heights, wide_problem.candidates, cv.empty_psi(wide_problem.heights.shape, 3))
    G = V @ wide_problem.weights
    x = [tuple(c) for c in wide_problem.candidates.tolist()].index(tuple(r.sensors[0]))
    assert G[x] == float(np.max(G))  # the first pick is the best, exactly
    assert r.gains[0] == pytest.approx(float(np.max(G)), rel=1e-6)  # recorded as the f_k increase (float64)


# --------------------------------------------------------------------------------------------
# 9. a network depends on its seed and setup only: same bytes after an interruption, and the
#    torch thread count (which changes the bits) fixed and recorded
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    from repro.learned.data import build_dataset

    root = tmp_path_factory.mktemp("tiny_data")
    build_dataset(root / "d0", name="d0", eps=0.0, n_maps=3, map_seed=5000, size=32, crop_px=64, val_fraction=0.34)
    return root / "d0"


def _tiny():
    from repro.learned.model import TiramisuConfig

    return TiramisuConfig(down_blocks=(1,) * 6, up_blocks=(1,) * 6, bottleneck_layers=1, growth_rate=4,
                          out_chans_first_conv=8)


def test_resumed_training_writes_the_same_bytes(tiny_dataset, tmp_path):
    """Before the fix the weights were equal but the files were not (pickle's memo of shared key
    strings, a TorchVersion object): the results digest of an interrupted workflow differed."""
    from repro.learned.train import train

    kw = dict(config=_tiny(), seed=0, max_train=16, torch_threads=1, progress=False, log=lambda s: None)
    train(tiny_dataset, tmp_path / "a", epochs=2, **kw)
    train(tiny_dataset, tmp_path / "b", epochs=1, **kw)
    (tmp_path / "b" / "model.pt").unlink()
    train(tiny_dataset, tmp_path / "b", epochs=2, **kw)
    for name in ("model.pt", "checkpoint.pt", "history.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    timings = __import__("json").loads((tmp_path / "b" / "timings.json").read_text())
    assert [t["epoch"] for t in timings["epochs"]] == [1, 2]  # the resumed run keeps epoch 1's time


def test_torch_threads_are_part_of_the_setup(tiny_dataset, tmp_path, monkeypatch):
    import torch

    from repro.base.errors import ReproError
    from repro.learned.train import TORCH_THREADS_ENV, load_model, set_torch_threads, train

    before = torch.get_num_threads()
    try:
        kw = dict(config=_tiny(), seed=0, max_train=16, epochs=1, progress=False, log=lambda s: None)
        monkeypatch.setenv(TORCH_THREADS_ENV, "2")
        r = train(tiny_dataset, tmp_path / "a", **kw)
        assert r["setup"]["torch_threads"] == 2 and r["environment"]["torch_threads"] == 2
        assert r["environment"]["torch"] == str(torch.__version__)
        monkeypatch.setenv(TORCH_THREADS_ENV, "1")
        with pytest.raises(ReproError, match="another setup"):  # not resumed as if it were the same run
            train(tiny_dataset, tmp_path / "a", **dict(kw, epochs=2))
        load_model(tmp_path / "a" / "model.pt", "cpu")
        assert torch.get_num_threads() == 1  # inference follows the profile's count too
        monkeypatch.setenv(TORCH_THREADS_ENV, "two")
        with pytest.raises(ReproError, match="REPRO_TORCH_THREADS"):
            set_torch_threads()
    finally:
        torch.set_num_threads(before)


class _Payload:
    """An object whose unpickling would run code (here: set a flag)."""

    ran = False

    def __reduce__(self):
        return (_mark_ran, ())


def _mark_ran():
    _Payload.ran = True
    return {}


def test_a_model_file_cannot_run_code(tmp_path):
    import torch

    from repro.base.errors import ReproError
    from repro.learned.train import load_model

    torch.save({"config": {}, "state": {}, "payload": _Payload()}, tmp_path / "model.pt")
    with pytest.raises(ReproError, match="not a model written by repro"):
        load_model(tmp_path / "model.pt", "cpu")
    assert not _Payload.ran


@pytest.mark.parametrize("text", ['[1, 2]', '{"format": true, "chunks": []}', '"x"', '{"format": 1}', '{"format'])
def test_a_malformed_manifest_is_one_error_for_library_callers_too(tmp_path, text):
    from repro.base.errors import ReproError
    from repro.learned.data import load_manifest

    (tmp_path / "manifest.json").write_text(text)
    with pytest.raises(ReproError, match="manifest"):
        load_manifest(tmp_path)
