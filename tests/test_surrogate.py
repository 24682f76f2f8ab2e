"""The learned gain: datasets (labels, resume, splits, D_+), training (masking, resume), greedy with a network."""

import json
import shutil

import numpy as np
import pytest
import torch

from repro.engine import objective as cv
from repro.interfaces.cli import main as cli
from repro.base.errors import ReproError
from repro.placement.problem import Problem, place
from repro.learned.net_greedy import surrogate_greedy
from repro.learned.data import (PLUS_FRACTION, MemmapCache, build_dataset, compose_plus, greedy_samples,
                                  load_manifest, sample_refs, split_maps)
from repro.learned.model import TiramisuConfig
from repro.learned.train import (GainSamples, Surrogate, choice_metrics, load_model, masked_mse, pad_to, pick_device,
                                   sample_scale, train)

from conftest import blocky_map

TINY = TiramisuConfig(down_blocks=(1,) * 6, up_blocks=(1,) * 6, bottleneck_layers=1, growth_rate=4,
                      out_chans_first_conv=8)
DATA = dict(size=24, crop_px=48, val_fraction=0.3)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("sur")
    build_dataset(root / "d0", name="d0", eps=0.0, n_maps=4, map_seed=5000, **DATA)
    build_dataset(root / "deps", name="deps", eps=0.05, n_maps=3, map_seed=6000, **DATA)
    compose_plus(root / "dplus", root / "d0", root / "deps", seed=1)
    return root


def test_samples_hold_the_exact_gains_of_each_iteration():
    h = blocky_map(24, seed=5)
    x, y, mask, info = greedy_samples(h, 0.0, seed=0, target=0.99, max_sensors=30)
    pr = Problem.build(h, 3, table=True)
    cand = pr.candidates
    extra = 1 if info["stop_reason"] == "saturated" else 0
    assert len(x) == len(info["sensors"]) + extra
    sensors = [tuple(s) for s in info["sensors"]]
    index = {tuple(c): i for i, c in enumerate(cand)}
    for j in range(len(x)):
        chosen = [index[s] for s in sensors[:j]]
        psi = cv.psi_of([pr.table[i] for i in chosen], 3, shape=h.shape) if chosen else cv.empty_psi(h.shape, 3)
        np.testing.assert_array_equal(x[j, 0], h.astype(np.float32))
        np.testing.assert_array_equal(x[j, 1:], psi)
        V = cv.gains_from_table(pr.table, psi)
        free = np.ones(len(cand), dtype=bool)
        free[chosen] = False
        exp = np.zeros((4,) + h.shape, dtype=np.float32)
        exp[0, cand[free, 0], cand[free, 1]] = V[free] @ np.array([1, 0.5, 0.25])
        for i in range(3):
            exp[1 + i, cand[free, 0], cand[free, 1]] = V[free, i]
        np.testing.assert_allclose(y[j], exp, rtol=1e-5, atol=1e-7)
        m = np.zeros(h.shape, dtype=np.uint8)
        m[cand[free, 0], cand[free, 1]] = 1
        np.testing.assert_array_equal(mask[j], m)
        if j < len(sensors):  # the greedy (eps = 0) picks a maximum of the stored G
            assert y[j, 0][sensors[j]] == y[j, 0].max()


def test_dataset_manifest_splits_by_map(datasets):
    for name in ("d0", "deps", "dplus"):
        man = load_manifest(datasets / name)
        tr = {r.map_key for r in sample_refs(man, "train")}
        va = {r.map_key for r in sample_refs(man, "val")}
        assert tr and va and not tr & va
    assert split_maps(10, 0.2, 0).sum() == 2
    with pytest.raises(ReproError):
        split_maps(1, 0.2, 0)


def test_build_resumes_after_interrupt_and_damage(datasets, tmp_path):
    class Stop(Exception):
        pass

    class Bar:
        n = 0

        def update(self, _):
            self.n += 1
            if self.n == 2:
                raise Stop

        def set_postfix_str(self, _):
            pass

    with pytest.raises(Stop):
        build_dataset(tmp_path / "d0", name="d0", eps=0.0, n_maps=4, map_seed=5000, progress=Bar(), **DATA)
    assert len(load_manifest(tmp_path / "d0").chunks()) == 2 and not load_manifest(tmp_path / "d0").data["complete"]
    # damage one finished chunk: it is regenerated, the other kept
    (tmp_path / "d0" / "map00001.y.npy").write_bytes(b"garbage")
    man = build_dataset(tmp_path / "d0", name="d0", eps=0.0, n_maps=4, map_seed=5000, **DATA)
    ref = load_manifest(datasets / "d0")
    assert man.data["complete"]
    assert [c["files"] for c in man.chunks()] == [c["files"] for c in ref.chunks()]  # same bytes, same checksums
    assert man.n_samples() == ref.n_samples()
    with pytest.raises(ReproError, match="other parameters"):
        build_dataset(tmp_path / "d0", name="d0", eps=0.05, n_maps=4, map_seed=5000, **DATA)


def test_dplus_is_deps_plus_the_papers_share_of_d0(datasets):
    plus, d0, de = (load_manifest(datasets / n) for n in ("dplus", "d0", "deps"))
    for split in ("train", "val"):
        from_d0 = sum(len(c["indices"]) for c in plus.chunks(split) if c["source"] == "d0")
        from_de = sum(len(c["indices"]) for c in plus.chunks(split) if c["source"] == "deps")
        assert from_de == de.n_samples(split)
        assert from_d0 == round(PLUS_FRACTION * d0.n_samples(split))
    refs = sample_refs(plus)
    assert len({(r.x, r.row) for r in refs}) == len(refs)  # no sample twice
    again = compose_plus(datasets / "dplus2", datasets / "d0", datasets / "deps", seed=1)
    assert [c["indices"] for c in again.chunks()] == [c["indices"] for c in plus.chunks()]


def test_samples_stream_padded(datasets):
    s = GainSamples(sample_refs(load_manifest(datasets / "dplus"), "train"), 64)
    x, y, m = s.get([0, len(s) - 1])
    assert x.shape == (2, 4, 64, 64) and y.shape == (2, 4, 64, 64) and m.shape == (2, 64, 64)
    assert np.all(x[:, :, 24:, :] == 1.0) and np.all(m[:, 24:, :] == 0) and np.all(y[:, :, :, 24:] == 0)
    assert pad_to((24, 70), 64) == (64, 128)


def test_masked_loss_ignores_cells_outside_the_mask():
    torch.manual_seed(0)
    p, t = torch.rand(2, 4, 8, 8), torch.rand(2, 4, 8, 8)
    m = (torch.rand(2, 8, 8) > 0.5).float()
    p2 = p.clone()
    p2[m[:, None].expand_as(p2) == 0] += 100
    assert torch.equal(masked_mse(p, t, m), masked_mse(p2, t, m))
    assert float(masked_mse(t, t, m)) == 0.0


def test_training_learns_and_resumes_bit_identically(datasets, tmp_path):
    a = train(datasets / "dplus", tmp_path / "a", config=TINY, epochs=4, lr=3e-3, seed=2, progress=False, log=str)
    h = a["history"]
    assert h[-1]["train_loss"] < h[0]["train_loss"]
    assert {"val_loss", "val_rel_rmse_G3", "val_argmax_in_set_G", "val_gain_ratio_V"} <= set(h[-1])
    train(datasets / "dplus", tmp_path / "b", config=TINY, epochs=2, lr=3e-3, seed=2, progress=False, log=str)
    b = train(datasets / "dplus", tmp_path / "b", config=TINY, epochs=4, lr=3e-3, seed=2, progress=False, log=str)
    assert all(torch.equal(a["state"][k], b["state"][k]) for k in a["state"])
    assert [r["train_loss"] for r in a["history"]] == [r["train_loss"] for r in b["history"]]
    with pytest.raises(ReproError, match="another setup"):
        train(datasets / "dplus", tmp_path / "b", config=TINY, epochs=4, lr=1e-2, seed=2, progress=False, log=str)


class Oracle(Surrogate):
    """A 'network' that predicts the exact gains: greedy with it must be Algorithm 1."""

    def __init__(self, problem):
        self.pr = problem
        self.k = problem.k
        self.label_weights = np.array([1, 0.5, 0.25])
        self.meta = {}

    def predict(self, heights, psi, top=1.0):
        V = cv.gains_from_table(self.pr.table, psi, top)
        out = np.zeros((1 + self.k,) + heights.shape)
        c = self.pr.candidates
        out[0, c[:, 0], c[:, 1]] = V @ self.label_weights
        out[1:, c[:, 0], c[:, 1]] = V.T
        return out


@pytest.mark.parametrize("weights", [None, (1.0, 1.0, 1.0)])
def test_greedy_with_an_exact_oracle_is_algorithm_1(weights):
    h = blocky_map(32, seed=8)
    pr = Problem.build(h, 3, weights=weights, table=True)
    a = place(pr, surrogate_greedy, model=Oracle(pr), eps=0.01, seed=4, target=0.95, max_sensors=40)
    b = place(pr, "greedy", eps=0.01, seed=4, target=0.95, max_sensors=40)
    assert a.parameters["gain"] == ("G" if weights is None else "V")
    assert a.sensors == b.sensors
    np.testing.assert_allclose(a.coverage, b.coverage, rtol=0, atol=1e-12)


def test_surrogate_coverage_is_exact_and_cli(datasets, tmp_path):
    net_dir = tmp_path / "net"
    train(datasets / "d0", net_dir, config=TINY, epochs=1, seed=0, progress=False, log=str)
    net = load_model(net_dir / "model.pt")
    h = blocky_map(24, seed=9)
    pr = Problem.build(h, 3, table=True)
    r = place(pr, surrogate_greedy, model=net, eps=0.01, target=0.9, max_sensors=15)
    index = {tuple(c): i for i, c in enumerate(pr.candidates)}
    psi = cv.psi_of([pr.table[index[tuple(s)]] for s in r.sensors], 3, shape=h.shape)
    np.testing.assert_allclose(r.coverage[-1], cv.coverage_fractions(psi, h), rtol=0, atol=1e-9)
    assert len(set(map(tuple, r.sensors))) == len(r.sensors)
    np.save(tmp_path / "m.npy", h)
    out = tmp_path / "r.json"
    assert cli(["place", "--heights", str(tmp_path / "m.npy"), "--method", "surrogate", "--model",
                str(net_dir / "model.pt"), "--max-sensors", "15", "--quiet", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["sensors"] == r.sensors
    assert cli(["place", "--heights", str(tmp_path / "m.npy"), "--method", "surrogate", "--out",
                str(tmp_path / "x.json")]) == 2
    assert cli(["place", "--heights", str(tmp_path / "m.npy"), "--method", "surrogate", "--model",
                str(tmp_path / "m.npy"), "--out", str(tmp_path / "x.json")]) == 2
    assert cli(["place", "--heights", str(tmp_path / "m.npy"), "--k", "2", "--method", "surrogate", "--model",
                str(net_dir / "model.pt"), "--out", str(tmp_path / "x.json")]) == 2
    assert not (tmp_path / "x.json").exists()
    with pytest.raises(ReproError, match="G channel"):
        place(Problem.build(h, 3, weights=(1, 1, 1)), surrogate_greedy, model=net, gain="G")


def test_choice_metrics_and_sample_scale():
    t = np.array([[0.0, 5.0], [4.96, 1.0]])
    m = np.array([[1, 1], [1, 1]])
    assert choice_metrics(t, t, m, 0.01) == (True, 1.0)
    assert choice_metrics(np.array([[0, 0], [1.0, 0]]), t, m, 0.01) == (True, 4.96 / 5)  # within 1% of the best
    assert choice_metrics(np.array([[0, 0], [0, 1.0]]), t, m, 0.01) == (False, 1.0 / 5)
    assert choice_metrics(t, t, np.array([[1, 0], [1, 1]]), 0.01) == (True, 1.0)  # 5.0 masked out: best is 4.96
    assert choice_metrics(t, np.zeros((2, 2)), m, 0.01) is None
    y = np.zeros((2, 4, 2, 2))
    y[0, 0] = [[3.0, 4.0], [0.0, 0.0]]
    mm = np.array([[[1, 1], [0, 0]], [[1, 1], [1, 1]]], dtype=float)
    s = sample_scale(y, mm)
    assert s.shape == (2, 1, 1, 1) and np.isclose(s[0, 0, 0, 0], np.sqrt(12.5)) and s[1, 0, 0, 0] == 1.0
    assert torch.allclose(sample_scale(torch.from_numpy(y), torch.from_numpy(mm)), torch.from_numpy(s))


def test_views_and_datasets_refuse_what_would_mislead(datasets, tmp_path):
    # D_0 and D_eps on the same maps: a map could train one network and validate another
    build_dataset(tmp_path / "twin", name="twin", eps=0.05, n_maps=2, map_seed=5000, **DATA)
    with pytest.raises(ReproError, match="share"):
        compose_plus(tmp_path / "p", datasets / "d0", tmp_path / "twin")
    build_dataset(tmp_path / "big", name="big", eps=0.05, n_maps=2, map_seed=7000, size=32, crop_px=64,
                  val_fraction=0.3)
    with pytest.raises(ReproError, match="differ in size"):
        compose_plus(tmp_path / "p", datasets / "d0", tmp_path / "big")
    with pytest.raises(ReproError):
        build_dataset(tmp_path / "zero", name="z", eps=0.0, n_maps=2, map_seed=1, max_sensors=0, **DATA)
    # a view whose source was rebuilt is stale
    shutil.copytree(datasets / "d0", tmp_path / "d0")
    shutil.copytree(datasets / "deps", tmp_path / "deps")
    compose_plus(tmp_path / "dplus", tmp_path / "d0", tmp_path / "deps")
    load_manifest(tmp_path / "dplus")
    shutil.rmtree(tmp_path / "d0")
    build_dataset(tmp_path / "d0", name="d0", eps=0.0, n_maps=3, map_seed=5000, **DATA)
    with pytest.raises(ReproError, match="stale"):
        load_manifest(tmp_path / "dplus")
    with pytest.raises(ReproError, match="device"):
        pick_device("gpu")


def test_checkpoint_of_other_samples_or_more_epochs_is_not_resumed(datasets, tmp_path):
    train(datasets / "dplus", tmp_path / "n", config=TINY, epochs=2, seed=0, progress=False, log=str)
    with pytest.raises(ReproError, match="past the 1"):
        train(datasets / "dplus", tmp_path / "n", config=TINY, epochs=1, seed=0, progress=False, log=str)
    # the same counts, other samples (D_+ drawn with another seed): another setup
    compose_plus(datasets / "dplus_s2", datasets / "d0", datasets / "deps", seed=2)
    with pytest.raises(ReproError, match="another setup"):
        train(datasets / "dplus_s2", tmp_path / "n", config=TINY, epochs=2, seed=0, progress=False, log=str)
    r = train(datasets / "dplus_s2", tmp_path / "n", config=TINY, epochs=2, seed=0, restart_if_changed=True,
              progress=False, log=str)
    assert len(r["history"]) == 2 and r["setup"]["dataset_digest"] == load_manifest(datasets / "dplus_s2").digest()


def test_memmap_cache_closes_the_least_recent(tmp_path):
    paths = []
    for i in range(5):
        paths.append(str(tmp_path / f"a{i}.npy"))
        np.save(paths[-1], np.full(3, i))
    c = MemmapCache(size=2)
    for p in paths:
        assert c(p)[0] == int(p[-5])
    assert len(c._mm) == 2 and list(c._mm) == paths[-2:]


def test_study_cli_one_line_errors(tmp_path, capsys):
    def _main(argv):
        return cli(["study", *argv])

    out = ["--summary", str(tmp_path / "s.parquet"), "--traces", str(tmp_path / "t.parquet")]
    assert _main(["batch", "--batch", "0", "--n-batches", "1", "--n-maps", "1", "--size", "24", "--crop-px", "48",
                  "--methods", "surrogate:x", "--models", "x"] + out) == 2
    assert "NAME=PATH" in capsys.readouterr().err
    assert _main(["batch", "--batch", "0", "--n-batches", "1", "--n-maps", "1", "--size", "24", "--crop-px", "48",
                  "--methods", "surrogate:x"] + out) == 2
    assert not (tmp_path / "s.parquet").exists()
