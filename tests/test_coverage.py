"""The objective: Psi, A_i, f_k, V_i, G_k against brute force, and the paper's propositions."""

import contextlib

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import blocky_map
from repro.engine import objective as cv
from repro.base.errors import ReproError
from repro.engine.viewsheds import candidate_cells, total_viewshed


def _table(h, sensor_height=0.0):
    cells = candidate_cells(h)
    return cells, total_viewshed(h, cells, sensor_height)


# --------------------------------------------------------------------------------------------
# References written independently of the kernels
# --------------------------------------------------------------------------------------------


def f_reference(E, subset, weights, top=1.0):
    """f_k by sorting, float64: E (n, M, N) holds e_x = min(g_x, top)."""
    k = len(weights)
    shape = E.shape[1:]
    vals = np.full((max(k, len(subset)),) + shape, top)
    if len(subset):
        vals[: len(subset)] = E[list(subset)]
    psi = np.sort(vals, axis=0)[:k]
    area = 1.0 / max(shape) ** 2
    return float(np.dot(weights, area * np.sum(top - psi, axis=(1, 2))))


def voxel_volumes(h, gs, k, top, levels):
    """A_i by counting voxels: a voxel centre z in column (r, c) is seen by x iff z > g_x and z > h."""
    z = (np.arange(levels) + 0.5) * top / levels  # (L,)
    free = z[None, None, :] > h[:, :, None]
    count = np.zeros(h.shape + (levels,), dtype=np.int32)
    for g in gs:
        count += (z[None, None, :] > g[:, :, None]) & free
    vox = (1.0 / max(h.shape)) ** 2 * top / levels
    return np.array([vox * np.sum(count >= i) for i in range(1, k + 1)])


# --------------------------------------------------------------------------------------------


def test_psi_is_the_n_min(map32):
    cells, table = _table(map32)
    rng = np.random.default_rng(0)
    P = rng.choice(len(cells), 7, replace=False)
    psi = cv.psi_of(table[P], 3)
    expect = np.sort(np.minimum(table[P].astype(np.float64), 1.0), axis=0)[:3]
    assert np.array_equal(psi, expect.astype(np.float32))
    few = cv.psi_of(table[P[:2]], 3)  # fewer sensors than k: the rest is top
    assert np.all(few[2] == 1.0) and np.all(few[1] <= 1.0)
    assert np.array_equal(cv.psi_of([], 3, shape=map32.shape), cv.empty_psi(map32.shape, 3))


@pytest.mark.parametrize("seed", range(3))
def test_order_volumes_match_voxel_count(seed):
    h = blocky_map(16, seed)
    cells = candidate_cells(h)
    rng = np.random.default_rng(seed)
    P = cells[rng.choice(len(cells), 6, replace=False)]
    table = total_viewshed(h, P, 0.05)
    top, levels = 1.0, 4000
    A = cv.order_volumes(cv.psi_of(table, 4, top), top)
    V = voxel_volumes(h, table.astype(np.float64), 4, top, levels)
    # each column's set {z: seen >= i times} is one interval (Psi_i, top]: at most one voxel off
    assert np.all(np.abs(A - V) <= h.size * (1.0 / 16) ** 2 * top / levels)
    assert np.all(np.diff(A) <= 0)  # A_1 >= A_2 >= ...
    assert A[0] > 0.3 * cv.free_volume(h, top)


def test_gains_are_marginal_volumes(map32):
    cells, table = _table(map32)
    rng = np.random.default_rng(1)
    psi = cv.psi_of(table[rng.choice(len(cells), 12, replace=False)], 3)
    A0 = cv.order_volumes(psi)
    V = cv.gains_from_table(table, psi)
    assert V.shape == (len(cells), 3) and np.all(V >= 0)
    for x in rng.choice(len(cells), 25, replace=False):
        after = cv.insert(psi.copy(), table[x])
        assert np.allclose(cv.order_volumes(after) - A0, V[x], rtol=1e-5, atol=1e-12)
    G = V @ cv.default_weights(3)
    x = int(np.argmax(G))
    f0 = cv.objective(psi, cv.default_weights(3))
    f1 = cv.objective(cv.insert(psi.copy(), table[x]), cv.default_weights(3))
    assert f1 - f0 == pytest.approx(G[x], rel=1e-5)


def test_table_and_streamed_gains_are_identical(map32):
    cells, table = _table(map32, 0.02)
    psi = cv.psi_of(table[::50], 3)
    V = cv.gains_from_table(table, psi)
    assert np.array_equal(V, cv.gains_streamed(map32, cells, psi, sensor_height=0.02))
    sub = np.array([5, 0, 17])
    assert np.array_equal(cv.gains_from_table(table, psi, idx=sub), V[sub])


def test_ceiling_table_and_streamed(map32):
    cells, table = _table(map32)
    c_table = cv.ceiling_psi(map32, cells, 3, table=table)
    c_stream = cv.ceiling_psi(map32, cells, 3)
    assert np.array_equal(c_table, c_stream)
    frac = cv.coverage_fractions(c_table, map32)
    some = cv.coverage_fractions(cv.psi_of(table[:: 7], 3), map32)
    assert np.all(frac <= 1.0) and np.all(some <= frac + 1e-12)
    assert frac[0] > 0.9


def test_free_volume_and_fraction_bounds():
    h = np.zeros((10, 10))
    assert cv.free_volume(h) == pytest.approx(1.0)
    h[2:5, 2:5] = 0.5
    assert cv.free_volume(h, 2.0) == pytest.approx(2.0 - 9 * 0.5 / 100)
    cells, table = _table(h)
    assert np.all(cv.coverage_fractions(cv.ceiling_psi(h, cells, 2, table=table), h) <= 1.0)


def test_parameter_errors():
    h = np.zeros((4, 4))
    with pytest.raises(ReproError, match="k"):
        cv.default_weights(0)
    with pytest.raises(ReproError, match="need 3 weights"):
        cv.check_weights([1, 0.5], 3)
    with pytest.raises(ReproError, match=">= 0"):
        cv.check_weights([1, -1])
    with pytest.raises(ReproError, match="top"):
        cv.free_volume(h + 2.0, 1.0)
    with pytest.raises(ReproError, match="top"):
        cv.free_volume(h, 0.0)


# --------------------------------------------------------------------------------------------
# Propositions 1 and 2: monotone; submodular iff weights non-increasing (here: violations occur)
# --------------------------------------------------------------------------------------------

E_RANDOM = np.random.default_rng(42).uniform(0.0, 1.3, (14, 6, 6)).clip(max=1.0)
G_RANDOM = E_RANDOM.astype(np.float32)  # the same values as every kernel sees them (float32 g)
E_ROUNDED = G_RANDOM.astype(np.float64)
U32 = 2.0**-24


@contextlib.contextmanager
def one_thread():
    """Many tiny kernel calls: one numba thread spares the parallel launch (the bits do not
    depend on the thread count)."""
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def kernel_f_and_gain(table, subset, z, weights):
    """f_k(subset) and G_k(z, subset) by the production code: psi_of, objective, gains_from_table."""
    psi = cv.psi_of(table[list(subset)], len(weights), shape=table.shape[1:])
    g = float(cv.gains_from_table(table, psi, idx=[z])[0] @ np.asarray(weights, dtype=float))
    return cv.objective(psi, weights), g


def rounding(table, *gains):
    """What float32 row sums can move a gain: (N + 1) u relative, per gain (plus 1e-12)."""
    return (table.shape[2] + 1) * U32 * sum(abs(g) for g in gains) + 1e-12


@settings(max_examples=300, deadline=None)
@given(
    a=st.sets(st.integers(0, 13), max_size=6),
    extra=st.sets(st.integers(0, 13), max_size=6),
    z=st.integers(0, 13),
    w=st.lists(st.floats(0, 4), min_size=1, max_size=4).map(lambda v: sorted(v, reverse=True)),
)
def test_monotone_and_submodular_for_any_g(a, extra, z, w):
    """For ANY g (random values, not viewsheds) and non-increasing w, the production kernels give
    f(A) <= f(B) and G(z, A) >= G(z, B) for A within B (z may lie in B: a second sensor with the
    same g), with zero violations beyond their float rounding; the float64 reference agrees."""
    A, B = sorted(a), sorted(a | extra)
    with one_thread():
        (fA, gA), (fB, gB) = kernel_f_and_gain(G_RANDOM, A, z, w), kernel_f_and_gain(G_RANDOM, B, z, w)
    assert fA <= fB + 1e-12
    assert gA >= gB - rounding(G_RANDOM, gA, gB)
    # cross-check: production and the float64 reference agree to float rounding
    assert fA == pytest.approx(f_reference(E_ROUNDED, A, w), rel=1e-12, abs=1e-12)
    ref_gA = f_reference(E_ROUNDED, A + [z], w) - f_reference(E_ROUNDED, A, w)
    assert abs(gA - ref_gA) <= rounding(G_RANDOM, ref_gA)


def _violations(table, weights, trials, rng):
    """Submodularity violations of the production gain kernel on random A within B, z outside B;
    also checks each kernel gain against the float64 reference."""
    count = 0
    n = table.shape[0]
    E = np.minimum(table.astype(np.float64), 1.0)
    for _ in range(trials):
        B = rng.choice(n, int(rng.integers(1, 9)), replace=False)
        A = B[: int(rng.integers(0, len(B)))]
        z = int(rng.choice(np.setdiff1d(np.arange(n), B)))
        gA, gB = kernel_f_and_gain(table, A, z, weights)[1], kernel_f_and_gain(table, B, z, weights)[1]
        count += gA < gB - rounding(table, gA, gB)
        ref_gB = f_reference(E, list(B) + [z], weights) - f_reference(E, list(B), weights)
        assert abs(gB - ref_gB) <= rounding(table, ref_gB)
    return count


def test_submodularity_on_real_viewsheds_and_its_failure_with_increasing_weights(map32):
    cells, table = _table(map32)
    rng = np.random.default_rng(3)
    T = np.ascontiguousarray(table[rng.choice(len(cells), 40, replace=False)])
    with one_thread():
        assert _violations(T, [1.0, 0.5, 0.25], 200, np.random.default_rng(0)) == 0
        assert _violations(T, [1.0, 1.0, 1.0], 200, np.random.default_rng(0)) == 0
        # increasing weights: the proposition's condition fails and so does submodularity
        assert _violations(T, [0.25, 0.5, 1.0], 200, np.random.default_rng(0)) > 0


def test_kernel_gains_obey_submodularity(map32):
    """The fast kernel's gains: G(z, A) >= G(z, B) for A within B, up to float32 rounding."""
    cells, table = _table(map32)
    rng = np.random.default_rng(9)
    w = cv.default_weights(3)
    worst = 0.0
    for _ in range(20):
        B = rng.choice(len(cells), 15, replace=False)
        A = B[: int(rng.integers(0, 15))]
        GA = cv.gains_from_table(table, cv.psi_of(table[A], 3, shape=map32.shape)) @ w
        GB = cv.gains_from_table(table, cv.psi_of(table[B], 3)) @ w
        worst = max(worst, float(np.max(GB - GA)))
    assert worst <= 1e-6 * cv.free_volume(map32)


# --------------------------------------------------------------------------------------------
# GainState's shortcuts (row caches, unchanged tiles) against full evaluations
# --------------------------------------------------------------------------------------------


def _walled_map(size=36, seed=2):
    """Blocks split into rooms by walls up to the top, with one door: many candidates see only
    their own room (part of the map), so the unchanged-tiles shortcut has work to do."""
    h = blocky_map(size, seed)
    h[:, size // 3] = 1.0
    h[2 * size // 3, :] = 1.0
    h[5:7, size // 3] = 0.0  # a door between the two upper rooms
    return h


@pytest.fixture(scope="module")
def walled():
    h = _walled_map()
    cells, table = _table(h)
    tiles = cv.ceiling_pass(h, cells, 3, table=table)[2]
    return h, cells, table, tiles


def _random_access(make, table, seed, steps=36, k=3):
    """Drive a GainState through a seeded random sequence of evaluations (random subsets in random
    order, the same candidates again, full evaluations, candidates left alone for half the run)
    and additions; every evaluation must equal a full one on the same Psi bit for bit, and the
    state must equal a fresh one that replays the additions. Returns how many evaluations the
    tile shortcut skipped and how many row sums the row cache reused."""
    st = make()
    rng = np.random.default_rng(seed)
    n = len(st.candidates)
    ids = np.arange(n)
    held = rng.choice(n, n // 4, replace=False)  # not evaluated in the first half
    early = np.setdiff1d(ids, held)
    added, last = [], None
    skipped = reused = 0
    for step in range(steps):
        a = rng.uniform()
        if a < 0.3 and len(added) < 10:
            x = int(rng.choice(np.setdiff1d(ids, added)))
            st.add(x, st.g(x) if rng.uniform() < 0.5 else None)
            added.append(x)
            continue
        if a < 0.45 and last is not None:
            idx = last  # the same candidates again, nothing added in between or not
        else:
            pool = early if step < steps // 2 else ids
            idx = rng.choice(pool, int(rng.integers(1, len(pool) + 1)), replace=False)
        full = bool(rng.uniform() < 0.1)
        if st.cache_rows and not full:
            since = st.since[idx]
            if len(st.tiles):
                skipped += sum(not cv._stale(st.tiles, int(i), st.tile_stamp, int(s)) for i, s in zip(idx, since))
            reused += int(sum(np.sum(st.stamp <= s) for s in since if s >= 0))
        got = st.evaluate(idx, full=full)
        assert np.array_equal(got, cv.gains_from_table(table, st.psi, idx=idx)), (step, full)
        last = idx
    assert len(added) >= 5
    assert np.array_equal(st.psi, cv.psi_of(table[added], k))
    fresh = make()
    for x in added:
        fresh.add(x)
    assert np.array_equal(st.psi, fresh.psi)
    assert np.array_equal(st.evaluate(ids), fresh.evaluate(ids, full=True))
    assert np.array_equal(st.fractions(), fresh.fractions())
    return skipped, reused


VARIANTS = {
    "table, tiles": dict(table=True, tiles=True),
    "streamed, tiles": dict(table=False, tiles=True),
    "table, rows only": dict(table=True, tiles=False),
    "no row cache": dict(table=True, tiles=True, cache_rows=False),
    "streamed, no row cache": dict(table=False, tiles=False, cache_rows=False),
}


def _maker(walled, table=True, tiles=True, cache_rows=True, cls=cv.GainState):
    h, cells, tab, til = walled
    return lambda: cls(h, cells, 3, table=tab if table else None, tiles=til if tiles else None,
                       cache_rows=cache_rows)


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("seed", [0, 1])
def test_gain_state_shortcuts_equal_full_evaluation(walled, variant, seed):
    opts = VARIANTS[variant]
    skipped, reused = _random_access(_maker(walled, **opts), walled[2], seed)
    if opts.get("cache_rows", True):
        assert reused > 0  # the row cache was used
        if opts["tiles"]:
            assert skipped > 0  # and the tile shortcut skipped candidates that see nothing new
    else:
        assert skipped == reused == 0


def test_walled_map_confines_candidates(walled):
    """The map does what the shortcut test needs: candidates that see only part of it."""
    h, cells, table, tiles = walled
    seen_tiles = np.array([sum(bin(int(w)).count("1") for w in row) for row in tiles])
    n_tiles = len(cv.GainState(h, cells, 3, table=table, tiles=tiles).tile_stamp)
    assert np.mean(seen_tiles < n_tiles / 2) > 0.3


class _ForgetsTiles(cv.GainState):
    """A stale-cache bug: additions do not mark the tiles they change."""

    def add(self, i, g=None):
        keep = self.tile_stamp.copy()
        super().add(i, g)
        self.tile_stamp[:] = keep


class _ForgetsRows(cv.GainState):
    """A stale-cache bug: additions do not mark the rows they change."""

    def add(self, i, g=None):
        keep = self.stamp.copy()
        super().add(i, g)
        self.stamp[:] = keep


@pytest.mark.parametrize("cls, tiles", [(_ForgetsTiles, True), (_ForgetsRows, False)])
def test_random_access_catches_stale_caches(walled, cls, tiles):
    with pytest.raises(AssertionError):
        _random_access(_maker(walled, tiles=tiles, cls=cls), walled[2], 0)
