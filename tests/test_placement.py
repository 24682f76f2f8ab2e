"""Placement: lazy equals brute force, Algorithm 2, random, stopping rules, the result."""

import json

import numpy as np
import pytest

from conftest import blocky_map
from repro.engine import objective as cv
from repro.maps.environments import sample_environment
from repro.base.errors import ReproError
from repro.placement.problem import Problem, place


@pytest.fixture(scope="module")
def maps():
    dense = (e for s in range(100) if (e := sample_environment(48, s, crop_px=96)).building_fraction > 0.12)
    out = [next(dense).heights for _ in range(3)]  # urban maps (a fifth of crops are open fields)
    out.append(blocky_map(40, 4))
    return out


@pytest.fixture(scope="module")
def problems(maps):
    return [Problem.build(h, 3) for h in maps]


@pytest.mark.parametrize("eps", [0.0, 0.01, 0.05, 0.2])
def test_lazy_places_the_same_sensors_as_brute_force(problems, eps):
    saved = 0
    for pr in problems:
        for seed in range(3):
            a = place(pr, "greedy", eps=eps, seed=seed, target=0.95)
            b = place(pr, "lazy", eps=eps, seed=seed, target=0.95)
            assert a.sensors == b.sensors and a.gains == b.gains and a.coverage == b.coverage
            assert a.stop_reason == b.stop_reason
            assert b.n_evaluations <= a.n_evaluations
            saved += a.n_evaluations - b.n_evaluations
    assert saved > 0


def test_lazy_streamed_equals_table(maps):
    h = maps[1]
    a = place(Problem.build(h, 3, table=True), "lazy", eps=0.01, seed=4)
    b = place(Problem.build(h, 3, table=False), "lazy", eps=0.01, seed=4)
    assert a.sensors == b.sensors and a.gains == b.gains
    assert b.parameters["streamed"] and not a.parameters["streamed"]


def test_eps_changes_choices_with_the_seed(problems):
    pr = problems[1]
    runs = {tuple(map(tuple, place(pr, "lazy", eps=0.3, seed=s).sensors)) for s in range(6)}
    assert len(runs) > 1  # a wide choice set and different seeds: different sequences
    again = place(pr, "lazy", eps=0.3, seed=2)
    assert again.sensors == place(pr, "lazy", eps=0.3, seed=2).sensors


def test_greedy_follows_the_gain(problems):
    """eps = 0: each chosen sensor has the largest G_k; trace and gains agree with a replay."""
    pr = problems[2]
    r = place(pr, "greedy", eps=0.0, seed=0)
    st = pr.state()
    index = {tuple(c): i for i, c in enumerate(pr.candidates.tolist())}
    f_prev = 0.0
    for j, cell in enumerate(r.sensors):
        G = st.evaluate(np.arange(len(pr.candidates))) @ pr.weights
        x = index[tuple(cell)]
        assert G[x] == pytest.approx(G.max(), rel=1e-12)
        st.add(x)
        f = float(pr.weights @ st.volumes())
        # the recorded gain is the f_k increase (float64 from Psi); G_k sums rows in float32
        assert r.gains[j] == pytest.approx(f - f_prev, rel=1e-9, abs=1e-15)
        assert r.gains[j] == pytest.approx(G[x], rel=1e-5)
        f_prev = f
        assert np.allclose(r.coverage[j], st.fractions(), rtol=1e-12)
    assert r.stop_reason == "target" and r.final()[-1] >= 0.9
    assert np.all(np.diff(np.array(r.coverage), axis=0) >= -1e-12)  # monotone
    assert np.all(np.diff(r.gains) <= 1e-6 * max(r.gains))  # eps = 0 on a submodular f: gains never increase


def test_stopping_rules(problems):
    pr = problems[3]
    r = place(pr, "lazy", target=1.0, max_sensors=4, seed=0)
    assert r.stop_reason == "max_sensors" and r.n_sensors == 4
    full = place(pr, "lazy", target=1.0, max_sensors=5000, seed=0, eps=0.0)
    assert full.stop_reason == "saturated"
    assert full.final()[-1] == pytest.approx(pr.ceiling[-1], abs=1e-6)  # saturated = the ceiling
    assert len(set(map(tuple, full.sensors))) == full.n_sensors  # no location twice


def _round_robin(seqs):
    """Algorithm 2's processing order: the j-th pick of every sequence, for j = 0, 1, ..."""
    return [s[j] for j in range(max(map(len, seqs))) for s in seqs if j < len(s)]


def _union(picks, stop_after=None):
    """Replay the union: (distinct locations in order, duplicates, picks processed). A duplicate is
    a pick already in the union; with ``stop_after`` the replay stops right after the pick that
    brings the union to that many locations (where a run that stops at its target breaks)."""
    union, dup = [], 0
    for pos, c in enumerate(picks):
        if c in union:
            dup += 1
            continue
        union.append(c)
        if len(union) == stop_after:
            return union, dup, pos + 1
    return union, dup, len(picks)


def _check_parallel_accounting(pr, seed):
    r = place(pr, "parallel", eps=0.01, seed=seed, target=0.9)
    paper = place(pr, "parallel", eps=0.01, seed=seed, target=0.9, stop_at_target=False)
    assert len(r.extra["sequences"]) == len(paper.extra["sequences"]) == 3
    # the paper's termination: every sequence runs to its goal; the union lists them round-robin
    full = _round_robin(paper.extra["sequences"])
    union, dup, _ = _union(full)
    assert paper.sensors == union and paper.extra["duplicates"] == dup
    assert all(s in ("goal", "saturated") for s in paper.extra["sequence_stop"])
    # stopping at the target breaks mid-round, right after the pick that reached it: the same
    # sequences (their seeds do not depend on the union), cut there, and only the duplicates before it
    assert r.stop_reason == "target" and r.final()[-1] >= 0.9 > r.coverage[-2][-1]
    union, dup, used = _union(full, stop_after=r.n_sensors)
    assert r.sensors == union and r.extra["duplicates"] == dup
    assert _round_robin(r.extra["sequences"]) == full[:used]
    assert paper.sensors[: r.n_sensors] == r.sensors
    return r, paper


def test_parallel_greedy(problems):
    pr = problems[1]
    r, paper = _check_parallel_accounting(pr, 3)
    assert paper.extra["duplicates"] > 0  # the sequences meet: duplicates are counted once
    # each sequence is a single-coverage greedy run: replay the longest one, each sensor after
    # the random first must be within (1 - eps) of the best G_1 given its own predecessors
    seq = max(r.extra["sequences"], key=len)
    assert len(seq) >= 3
    st = pr.state(k=1)
    index = {tuple(c): i for i, c in enumerate(pr.candidates.tolist())}
    st.add(index[tuple(seq[0])])
    for cell in seq[1:]:
        G1 = st.evaluate(np.arange(len(pr.candidates)))[:, 0]
        assert G1[index[tuple(cell)]] >= 0.99 * G1.max()
        st.add(index[tuple(cell)])


def test_parallel_duplicates_before_the_target(problems):
    """A run that stops at the target with duplicates before its last sensor."""
    r, _ = _check_parallel_accounting(problems[0], 3)
    assert r.extra["duplicates"] > 0


def test_random_placement(problems):
    pr = problems[0]
    a = place(pr, "random", seed=1)
    assert a.sensors == place(pr, "random", seed=1).sensors
    assert a.sensors != place(pr, "random", seed=2).sensors
    cells = {tuple(c) for c in pr.candidates.tolist()}
    assert all(tuple(c) in cells for c in a.sensors)
    psi = cv.psi_of([pr.table[[tuple(c) for c in pr.candidates.tolist()].index(tuple(s))] for s in a.sensors], 3)
    assert np.allclose(cv.coverage_fractions(psi, pr.heights), a.final(), rtol=1e-12)


def _close_to(counts, reference):
    """Sensors for the target within 3 of the reference's on every run, and within 15% in total."""
    return all(c <= r + 3 for c, r in zip(counts, reference)) and sum(counts) <= 1.15 * sum(reference)


def test_stochastic_is_seeded_and_close(problems):
    pr = problems[2]
    a = place(pr, "stochastic", seed=0)
    assert a.sensors == place(pr, "stochastic", seed=0).sensors
    assert a.sensors != place(pr, "stochastic", seed=1).sensors
    assert a.parameters["sample_size"] < len(pr.candidates) / 20
    assert a.n_evaluations < place(pr, "lazy", seed=0).n_evaluations
    # close to exact greedy: on every map and seed it reaches the target with about greedy's count
    # (measured: at most 2 more, 4% more in total); random placement needs 1.8x in total
    lazy, sto, rand = [], [], []
    for pr in problems:
        n_lazy = place(pr, "lazy", seed=0).n_sensors
        for seed in range(3):
            b = place(pr, "stochastic", seed=seed)
            assert b.stop_reason == "target" and b.final()[-1] >= 0.9
            assert b.sensors_needed(0.9) == b.n_sensors
            lazy.append(n_lazy)
            sto.append(b.n_sensors)
            rand.append(place(pr, "random", seed=seed).n_sensors)
    assert _close_to(sto, lazy), (sto, lazy)
    assert not _close_to(rand, lazy), (rand, lazy)  # the bound tells greedy from random placement


def test_result_json_round_trip(problems, tmp_path):
    r = place(problems[1], "lazy", seed=0)
    d = json.loads(json.dumps(r.to_dict()))
    assert d["sensors"] == r.sensors and d["stop_reason"] == "target"
    for key in ("coverage", "coverage_of_ceiling", "gains", "ceiling", "parameters", "timings"):
        assert key in d
    assert d["parameters"]["eps"] == 0.01 and d["parameters"]["k"] == 3
    assert all(abs(a / c - b) < 1e-12 for a, b, c in zip(d["coverage"][-1], d["coverage_of_ceiling"][-1], d["ceiling"]))


def test_errors(maps):
    h = maps[0]
    pr = Problem.build(h, 2)
    with pytest.raises(ReproError, match="target"):
        place(pr, "lazy", target=1.5)
    with pytest.raises(ReproError, match="target"):
        place(pr, "lazy", target=0.0)
    with pytest.raises(ReproError, match="eps"):
        place(pr, "lazy", eps=1.0)
    with pytest.raises(ReproError, match="max sensors"):
        place(pr, "lazy", max_sensors=0)
    with pytest.raises(ReproError, match="unknown method"):
        place(pr, "annealing")
    with pytest.raises(ReproError, match="k"):
        Problem.build(h, 0)
    with pytest.raises(ReproError, match="need 3 weights"):
        Problem.build(h, 3, weights=[1, 0.5])
    with pytest.warns(UserWarning, match="not submodular"):
        Problem.build(h, 2, weights=[0.5, 1.0])
    with pytest.raises(ReproError, match="no street cell"):
        Problem.build(np.full((8, 8), 0.5), 3)


@pytest.mark.parametrize("method", ["greedy", "lazy", "stochastic", "parallel", "random"])
def test_recorded_gains_sum_to_the_objective(method):
    """Each recorded gain is the increase of f_k its sensor made (not the best candidate's G_k,
    which the (1 - eps) rule may pass over, nor Algorithm 2's order-1 score): they sum to f_k."""
    from repro.engine import objective as cv
    from repro.engine.viewsheds import total_viewshed

    env = sample_environment(48, 3, crop_px=96)
    p = Problem.build(env.heights, 3)
    r = place(p, method, target=0.9, seed=0, **({} if method == "random" else {"eps": 0.05}))
    f = cv.objective(cv.psi_of(total_viewshed(env.heights, np.array(r.sensors)), 3), p.weights)
    assert sum(r.gains) == pytest.approx(f, rel=1e-9)
    assert all(g >= 0 for g in r.gains)


def test_top_order_is_a_prefix_of_the_stable_order():
    """The lazy step sorts only the top of its candidates: that prefix must be the full stable
    order's (ties by increasing id), ties at the cut included, whatever k."""
    from repro.placement.problem import _top_order

    rng = np.random.default_rng(0)
    for trial in range(50):
        n = int(rng.integers(1, 400))
        pool = np.sort(rng.choice(1000, n, replace=False))
        vals = rng.integers(0, 6, n).astype(float) if trial % 2 else rng.uniform(size=n)  # many ties, or none
        full = pool[np.argsort(-vals, kind="stable")]
        for k in (1, 3, 17, n, n + 5):
            got = _top_order(vals, pool, k)
            assert len(got) >= min(k, n)
            np.testing.assert_array_equal(got, full[: len(got)])
