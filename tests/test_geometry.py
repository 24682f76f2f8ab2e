"""Dataset geometry: the Gram-matrix principal frame against an explicit SVD; the fullness measures."""

import numpy as np
import pytest

from repro.learned import spectrum as geo
from repro.base.errors import ReproError
from repro.learned.data import SampleRef


def _refs(tmp_path, name, X):
    """Write X (n, C, M, N) as one chunk and return its sample refs."""
    p = tmp_path / f"{name}.x.npy"
    np.save(p, X.astype(np.float32))
    return [SampleRef(str(p), str(p), str(p), i, (name, 0)) for i in range(len(X))]


def test_frame_and_projections_match_an_explicit_svd(tmp_path):
    rng = np.random.default_rng(0)
    # anisotropic cloud: 30 samples of 4 x 3 x 5 = 60 numbers
    A = rng.normal(size=(30, 60)) * np.geomspace(3, 0.01, 60)
    X = A.reshape(30, 4, 3, 5).astype(np.float32)
    Y = (rng.normal(size=(12, 60)) * np.geomspace(3, 0.01, 60)).reshape(12, 4, 3, 5).astype(np.float32)
    fr = geo.build_frame(_refs(tmp_path, "f", X))
    Xf = X.reshape(30, -1).astype(np.float64)
    mu = Xf.mean(0)
    _, s, Vt = np.linalg.svd(Xf - mu, full_matrices=False)
    assert fr.rank == 29  # centring removes one dimension
    np.testing.assert_allclose(fr.s, s[:29], rtol=1e-6)
    P = geo.project(fr, _refs(tmp_path, "y", Y))
    ref = (Y.reshape(12, -1).astype(np.float64) - mu) @ Vt[:29].T
    signs = np.sign((P * ref).sum(0))
    np.testing.assert_allclose(P * signs, ref, rtol=1e-5, atol=1e-6)
    # in-sample: the variance of each projection is s^2 / n, already sorted
    Pin = geo.project(fr, fr.refs)
    np.testing.assert_allclose(geo.spectrum(Pin), s[:29] ** 2 / 30, rtol=1e-6)
    with pytest.raises(ReproError):
        geo.build_frame(fr.refs[:1])


def test_fullness_measures():
    assert geo.effective_rank(np.ones(7)) == pytest.approx(7)
    assert geo.effective_rank(np.array([2.0, 0, 0])) == pytest.approx(1)
    v = np.array([4.0, 3, 2, 1])
    assert geo.tail_energy(v, 2) == pytest.approx(0.3)
    rng = np.random.default_rng(1)
    round_cloud, flat_cloud = rng.normal(size=(200, 6)), rng.normal(size=(200, 6)) * [5, 1, .1, .1, .1, .1]
    a, b = geo.bootstrap(round_cloud, 3, 50, seed=2), geo.bootstrap(flat_cloud, 3, 50, seed=2)
    assert a["effective_rank_ci"][0] > b["effective_rank_ci"][1] and a["tail_energy_ci"][0] > b["tail_energy_ci"][1]
    assert geo.bootstrap(round_cloud, 3, 50, seed=2)["effective_rank_ci"] == a["effective_rank_ci"]
