"""The engine's exact speedups of issue [15]: the tile bound (a second upper bound on a candidate's
gain, from what each tile can still gain), the batch size, the blocks' kept sweep buffers and the
table of windows' slot policy change no sensor, gain or coverage."""

import numpy as np
import pytest
from conftest import blocky_map

from repro.engine import objective as cv
from repro.placement.problem import Problem, _batch, bound_slack, greedy, lazy_greedy, place


def _states(h, max_range, **kw):
    p = Problem.build(h, 3, table=False, max_range=max_range, **kw)
    return p, p.state()


@pytest.mark.parametrize("max_range", [None, 0.25])
@pytest.mark.parametrize("directional", [False, True])
def test_the_tile_bound_bounds_every_gain_as_sensors_are_added(max_range, directional):
    h = blocky_map(40, seed=5)
    kw = dict(fov_deg=90, azimuths=4) if directional else {}
    p, st = _states(h, max_range, **kw)
    w = p.weights
    idx = np.arange(len(p.candidates))
    rng = np.random.default_rng(1)
    slack = bound_slack(h.shape[1])
    tight = []
    for _ in range(8):
        G = st.evaluate(idx, full=True) @ w
        tb = st.tile_bound(idx, w)
        assert np.all(G <= tb * (1 + slack)), "the tile bound fell below a fresh gain"
        pos = G > 0
        tight.append(float(np.median(tb[pos] / G[pos])))
        st.add(int(rng.integers(len(p.candidates))))
    # before any sensor the bound is the candidate's visible volume: its gain
    assert tight[0] == pytest.approx(1.0, abs=1e-5)
    # and it stays a useful bound (not a loose constant): within 3x of the gain at the median
    assert max(tight) < 3.0


def test_the_tiles_deficits_are_what_each_order_can_still_gain():
    """Summed over the tiles, order 1's deficit is V_free - A_1 and order i's A_{i-1} - A_i (the
    deficits telescope), within a region too; and the bound holds there."""
    h = blocky_map(32, seed=2)
    region = np.zeros(h.shape, dtype=bool)
    region[:12, :12] = True
    p, st = _states(h, 0.3, region=region)
    w = p.weights
    idx = np.arange(len(p.candidates))
    rng = np.random.default_rng(4)
    for _ in range(6):
        A = st.volumes()
        want = np.array([st.free_volume - A[0], A[0] - A[1], A[1] - A[2]])
        np.testing.assert_allclose(st._tdef.sum(axis=1) * st.area, want, rtol=1e-9, atol=1e-12)
        G = st.evaluate(idx, full=True) @ w
        assert np.all(G <= st.tile_bound(idx, w) * (1 + bound_slack(h.shape[1])))
        st.add(int(rng.integers(len(p.candidates))))


def test_without_tile_volumes_there_is_no_tile_bound():
    h = blocky_map(24, seed=3)
    st = cv.GainState(h, [[0, 0], [5, 5]], 3)
    assert st.tile_bound([0, 1], [1, 0.5, 0.25]) is None
    tv = np.zeros((2, 3), dtype=np.float32)
    with pytest.raises(Exception, match="tile_volumes must come from ceiling_pass"):
        cv.GainState(h, [[0, 0], [5, 5]], 3, tile_volumes=tv)


@pytest.mark.parametrize("max_range", [None, 0.2])
def test_lazy_with_the_tile_bound_places_what_it_placed_without(max_range, monkeypatch):
    h = blocky_map(48, seed=9)
    p = Problem.build(h, 3, table=False, max_range=max_range)
    with_tb = lazy_greedy(p, eps=0.01, target=0.8, max_sensors=60)
    bare = Problem.build(h, 3, table=False, max_range=max_range)
    bare.tile_volumes = None  # the stale bound alone, as before
    without = lazy_greedy(bare, eps=0.01, target=0.8, max_sensors=60)
    brute = greedy(bare, eps=0.01, target=0.8, max_sensors=60)
    assert with_tb.sensors == without.sensors == brute.sensors
    assert with_tb.coverage == without.coverage == brute.coverage
    assert with_tb.gains == without.gains
    assert with_tb.n_evaluations <= without.n_evaluations


def test_every_method_and_batch_gives_the_same_sensors():
    h = blocky_map(40, seed=4)
    p = Problem.build(h, 3, table=False, max_range=0.3, fov_deg=120, azimuths=3)
    ref = {m: place(p, m, target=0.7, max_sensors=40) for m in ("lazy", "stochastic", "parallel")}
    for batch in (8, 64, 1024):
        r = lazy_greedy(p, target=0.7, max_sensors=40, batch=batch)
        assert r.sensors == ref["lazy"].sensors and r.azimuths_deg == ref["lazy"].azimuths_deg
    assert place(p, "greedy", target=0.7, max_sensors=40).sensors == ref["lazy"].sensors


def test_the_batch_grows_with_the_map_within_its_bounds():
    assert _batch(1000) == 64
    assert _batch(244_098) == 953
    assert _batch(10_000_000) == 1024


def test_a_state_keeps_its_sweep_buffers_and_slots_on_the_second_meeting():
    h = blocky_map(40, seed=6)
    p = Problem.build(h, 3, table=False, max_range=0.25)
    p.window_cache_gib = 1e-5  # a few windows of 21 x 21 cells
    st = p.state()
    assert st.slot_on_second  # the table holds fewer windows than there are cells
    idx = np.arange(0, len(p.candidates), 3)
    st.evaluate(idx)
    bufs = st._bufs
    assert bufs is not None and st._hand[0] == 0  # met once: no slot taken yet
    st.add(int(idx[0]))
    first = st.evaluate(idx)
    assert st._bufs is bufs  # the same buffers, not new ones a call
    assert st._hand[0] > 0  # met again (and stale): slots taken
    again = st.evaluate(idx, full=True)
    assert np.array_equal(first, again)
    p.window_cache_gib = 4.0
    assert not p.state().slot_on_second  # every cell fits: a slot at the first meeting, as before
