"""The examples report's module (repro.analyses.examples): the map and where it came from, the runs
read at the paper's snapshot counts, the street ceiling, the verdicts (which flip with the
evidence), the figures' axes and marks, and the interactive 3D view's traces and size."""

import json
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from conftest import blocky_map
from repro.analyses import REGISTRY, method_label
from repro.analyses import examples as A
from repro.maps.environments import sample_environment
from repro.placement.problem import Problem, place
from repro.analyses.plots import order_at_height
from repro.engine.viewsheds import viewshed

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def ex():
    """Both algorithms on a 24 x 24 map (street sensors), small enough for every test to share."""
    h = blocky_map(24, seed=3)
    m = A.ExampleMap(h, "synthetic", 3)
    return A.compute(m, k=3, eps=0.01, target=0.9, max_sensors=40, place_seed=0, z=0.2)


# ------------------------------------------------------------------------------------------
# The map: where it came from
# ------------------------------------------------------------------------------------------


def test_a_sampled_map_is_the_first_seed_with_enough_buildings_and_says_so():
    m = A.load_map(None, map_size=32, crop_px=64, seed=0, min_building_fraction=0.05)
    first = next(s for s in range(0, 50) if sample_environment(32, s, crop_px=64).building_fraction >= 0.05)
    assert m.seed == first and m.path is None and m.crop_px == 64
    assert np.array_equal(m.heights, sample_environment(32, first, crop_px=64).heights)
    text = m.describe()
    assert f"seed {first}" in text and "synthetic generator" in text and "32 x 32 cells" in text
    assert m.short() == f"synthetic, seed {first}"
    with pytest.raises(Exception, match="no seed"):
        A.load_map(None, map_size=32, crop_px=64, seed=0, min_building_fraction=1.0, max_tries=2)


def test_a_map_file_states_its_seed_only_when_sampling_it_again_gives_the_same_heights(tmp_path):
    env = sample_environment(32, 5, crop_px=64)
    path = tmp_path / "map.npy"
    np.save(path, env.heights)
    good = A.load_map(path, crop_px=64, seed=5)
    assert good.checked is True and "seed 5 (checked" in good.describe() and good.short() == "synthetic, seed 5"
    assert str(path) in good.describe() and "2 m per cell" in good.describe()
    wrong = A.load_map(path, crop_px=64, seed=6)
    assert wrong.checked is False and "seed is unknown" in wrong.describe()
    assert wrong.short() == "synthetic, seed unknown"
    silent = A.load_map(path, crop_px=64, seed=None)
    assert silent.checked is None and "seed not stated" in silent.describe()
    assert silent.short() == "synthetic, seed unknown"
    misfit = A.load_map(path, crop_px=48, seed=5)  # 48 px cannot be resampled to 32 cells
    assert misfit.checked is None and "not checked" in misfit.describe() and "m per cell" not in misfit.describe()


# ------------------------------------------------------------------------------------------
# Small pure functions against hand-computed values
# ------------------------------------------------------------------------------------------


def test_slice_row_is_the_middle_row_with_the_most_building_volume():
    h = np.zeros((8, 4))
    h[0, :] = 0.9    # volume 3.6, but at the edge (rows 2..5 are the middle half)
    h[3, :2] = 0.5   # volume 1.0
    h[5, :] = 0.3    # volume 1.2
    assert A.slice_row(h) == 5
    h[4, :] = 0.3    # a tie: the first
    assert A.slice_row(h) == 4


def test_hidden_depth_and_fraction_by_hand():
    h = np.array([[0.0, 0.5], [0.25, 0.0]])
    psi1 = np.array([[0.0, 0.75], [0.25, 0.0]], dtype=np.float32)
    d = A.hidden_depth(psi1, h)
    assert d.tolist() == [[0.0, 0.25], [0.0, 0.0]]
    # V_free = (1/2)^2 * (1 + 0.5 + 0.75 + 1) = 0.8125; unseen = (1/2)^2 * 0.25
    assert A.hidden_fraction(d, h) == pytest.approx(0.0625 / 0.8125, rel=1e-12)


def test_hidden_fraction_is_one_minus_the_street_ceiling(ex):
    assert ex.hidden.shape == ex.map.heights.shape and ex.hidden.min() >= 0
    assert ex.hidden_fraction == pytest.approx(1 - ex.ceiling[0], abs=1e-9)
    assert ex.hidden_fraction > 0  # a blocky map has rooftops no street cell sees
    assert ex.hidden_r3.shape == ex.map.heights.shape and ex.hidden_r3.min() >= 0 and ex.hidden_fraction_r3 > 0
    assert (ex.hidden_r3[ex.map.heights == 0] == 0).all()  # a street column holds a sensor: seen from its floor
    assert f"{100 * ex.hidden_fraction_r3:.3f}%" in A.rooftop_text(ex) and "R3" in A.rooftop_text(ex)


@pytest.mark.parametrize("sensor_height, every, sampled", [(0.0, 1, False), (0.05, 3, False), (0.0, 2, True)])
def test_r3_ceiling_equals_the_minimum_of_every_candidates_r3_viewshed(sensor_height, every, sampled):
    h = sample_environment(24, 5, crop_px=48).heights if sampled else blocky_map(20, seed=4)
    cand = np.argwhere(h == 0)[::every]  # every third street cell: some street columns hold no sensor
    ref = np.min([np.minimum(viewshed(h, c, sensor_height, model="r3"), 1.0) for c in cand], axis=0)
    got = A.r3_ceiling_psi1(h, cand, sensor_height)
    assert got.dtype == np.float64 and got.shape == h.shape
    np.testing.assert_array_equal(got, ref)
    # both models hide some roof space from these sensors
    sweep = np.min([np.minimum(viewshed(h, c, sensor_height), 1.0) for c in cand], axis=0)
    assert ((got - h) > 0).any() and ((sweep - h) > 0).any()


def test_r3_ceiling_without_candidates_sees_nothing_and_an_open_map_is_all_seen():
    h = np.zeros((6, 6))
    assert (A.r3_ceiling_psi1(h, np.argwhere(h == 0)) == 0).all()
    h[2:4, 2:4] = 0.5
    out = A.r3_ceiling_psi1(h, np.zeros((0, 2), dtype=np.int64))
    assert (out == 1.0).all()


def test_order_of_points_counts_the_sensors_that_see_each_free_point_brute_force():
    h = blocky_map(16, seed=2)
    streets = np.argwhere(h == 0)
    gs = [viewshed(h, s) for s in streets[[0, 40, 90]]]
    R, C, Z, order = A.order_of_points(h, gs, stride=3, levels=5)
    zs = (np.arange(5) + 0.5) / 5
    rows = list(range(1, 16, 3))
    expect = [(r, c, z) for r in rows for c in rows for z in zs if z > h[r, c]]
    assert len(R) == len(expect)
    assert all(Z > h[R, C])
    for (r, c, z, o) in zip(R, C, Z, order):
        assert o == sum(z > g[r, c] for g in gs)
    # the same count as the horizontal slice of repro.analyses.plots at one of the heights
    z0 = zs[2]
    sl = order_at_height(gs, h, z0)
    at = Z == z0
    assert np.array_equal(order[at], sl[R[at], C[at]])


# ------------------------------------------------------------------------------------------
# The runs
# ------------------------------------------------------------------------------------------


def test_compute_reads_each_run_at_the_paper_snapshot_count(ex):
    assert set(ex.runs) == {"lazy", "parallel"}
    pr = Problem.build(ex.map.heights, 3)
    for method, r in ex.runs.items():
        p = A.PAPER[method]
        assert r.n_early <= p.n_early
        assert r.coverage_early == r.early.coverage[r.n_early - 1][-1]
        if r.extended:  # met the target early: the rerun to the snapshot starts with the same sensors
            assert r.run.n_sensors < p.n_early and r.run.stop_reason == "target"
            assert r.early.sensors[:r.run.n_sensors] == r.run.sensors
        ref = place(pr, method, eps=0.01, target=1.0, max_sensors=p.n_early, seed=0)
        assert ref.coverage[r.n_early - 1][-1] == r.coverage_early
        assert r.needed() == r.run.sensors_needed(0.9)
        for s in r.run.sensors:
            assert np.array_equal(r.gs[tuple(s)], viewshed(ex.map.heights, s))
    assert ex.row == A.slice_row(ex.map.heights) and ex.z == 0.2


def test_compute_is_bit_identical_on_a_rerun_and_checks_its_slice(ex):
    again = A.compute(ex.map, k=3, eps=0.01, target=0.9, max_sensors=40, place_seed=0, z=0.2)
    for m in ex.runs:
        assert again.runs[m].run.sensors == ex.runs[m].run.sensors
        assert again.runs[m].run.coverage == ex.runs[m].run.coverage
        assert again.runs[m].coverage_early == ex.runs[m].coverage_early
    assert np.array_equal(again.hidden, ex.hidden)
    with pytest.raises(Exception, match="slice row"):
        A.compute(ex.map, row=24)
    with pytest.raises(Exception, match="slice height"):
        A.compute(ex.map, z=1.0)


def test_summary_puts_the_paper_beside_ours(ex):
    t = A.summary_table(ex)
    assert list(t.index) == [method_label("lazy"), method_label("parallel")]
    assert t.loc[method_label("lazy"), "sensors for 90%: paper"] == "24"
    assert t.loc[method_label("parallel"), "order-3 coverage there: paper"] == "43%"
    assert f"row {ex.row}" in A.summary_text(ex) and "weights (1, 0.5, 0.25)" in A.summary_text(ex)
    assert f"{100 * ex.hidden_fraction:.3f}%" in A.rooftop_text(ex)


# ------------------------------------------------------------------------------------------
# Verdicts: the one rule for example numbers, and the rooftop criterion
# ------------------------------------------------------------------------------------------


def test_verdicts_flip_at_the_rule_boundaries():
    assert A.coverage_verdict(54.9, 45) == "reproduced" and A.coverage_verdict(55.1, 45) == "differs"
    assert A.coverage_verdict(35.1, 45) == "reproduced" and A.coverage_verdict(34.9, 45) == "differs"
    assert A.count_verdict(30, 24) == "reproduced" and A.count_verdict(31, 24) == "differs"
    assert A.count_verdict(18, 24) == "reproduced" and A.count_verdict(17, 24) == "differs"
    assert A.count_verdict(None, 24) == "not reproduced"
    assert A.rooftop_status(1e-6, 1e-6) == "reproduced" and A.rooftop_status(0.0, 0.0) == "not reproduced"
    assert A.rooftop_status(1e-6, 0.0) == A.rooftop_status(0.0, 1e-6) == "inconclusive"


def test_order1_rules_flip_at_their_bars():
    assert A.majority_order1_status(50.1, 45.0) == "reproduced"
    assert A.majority_order1_status(50.1, 50.0) == "reproduced"  # order 3 at 50% is not a majority
    assert A.majority_order1_status(50.1, 50.1) == "differs"  # order 3 a majority too: not "only order 1"
    assert A.majority_order1_status(50.0, 10.0) == "differs"  # exactly half is not a majority
    assert A.majority_order1_status(40.1, 10.0) == "differs" and A.majority_order1_status(40.0, 10.0) == "not reproduced"
    assert A.covered_order1_status(90.0) == "reproduced" and A.covered_order1_status(89.9) == "differs"
    assert A.covered_order1_status(80.0) == "differs" and A.covered_order1_status(79.9) == "not reproduced"


def _numbers(cov1=45.0, n1=24, cov2=43.0, n2=18, o1=60.0, o2=95.0):
    return {"lazy": A.RunNumbers(10, cov1, n1, 92.0, n1 or 200, o1),
            "parallel": A.RunNumbers(9, cov2, n2, 91.0, n2 or 200, o2)}


_MAP_IDS = [c.id for c in REGISTRY["examples"].claims if c.id != "spaced-out"]


def test_claim_rows_are_the_registered_ones_and_follow_the_evidence():
    rows = A.claim_rows(_numbers(), 0.001, "synthetic, seed 7", (128, 128), hidden_r3=0.002)
    assert [r["id"] for r in rows] == _MAP_IDS
    assert all(r["status"] == "reproduced" for r in rows)
    assert all(r["maps"] == "synthetic, seed 7" and r["report"] == "examples.html" for r in rows)
    by = {r["id"]: r for r in A.claim_rows(_numbers(cov1=74.0, n2=None, o1=45.0, o2=85.0), 0.0, "synthetic, seed 7",
                                           (128, 128), hidden_r3=0.0)}
    assert by["example-alg1-10"]["status"] == "differs" and by["example-alg1-10"]["reproduced"] == "74.0% at 10"
    assert by["example-alg2-90"]["status"] == "not reproduced"
    assert by["example-alg2-90"]["reproduced"] == "not reached (91.0% at 200)"
    assert by["rooftop"]["status"] == "not reproduced" and "R3: 0.000%" in by["rooftop"]["reproduced"]
    assert by["example-alg1-90"]["status"] == by["example-alg2-9"]["status"] == "reproduced"
    assert by["example-alg1-10-order1"]["status"] == "differs"
    assert by["example-alg1-10-order1"]["reproduced"] == "order 1 45.0%, order 3 74.0% at 10"
    assert by["example-alg2-9-order1"]["status"] == "differs"
    sat = A.claim_rows({**_numbers(), "lazy": A.RunNumbers(6, 50.0, None, 50.0, 6, 70.0)}, 0.001, "m", (8, 8))
    assert "saturated before 10" in sat[0]["reproduced"]
    by = {r["id"]: r for r in sat}
    assert by["rooftop"]["status"] == "not yet" and "R3 not measured" in by["rooftop"]["reproduced"]
    assert by["example-alg1-10-order1"]["status"] == "reproduced"
    disagree = {r["id"]: r for r in A.claim_rows(_numbers(), 0.001, "m", (8, 8), hidden_r3=0.0)}
    assert disagree["rooftop"]["status"] == "inconclusive"
    shared = {r["id"]: r for r in A.claim_rows(_numbers(), 0.001, "m", (8, 8), hidden_r3=0.002,
                                               shares={"example-alg1-10-order1": (3, 4)})}
    assert "Over the study's 4 maps: 3 (75%) satisfy it" in shared["example-alg1-10-order1"]["note"]


def test_claims_of_a_run_use_its_numbers(ex):
    rows = {r["id"]: r for r in A.claims(ex)}
    assert list(rows) == _MAP_IDS
    r1, r2 = ex.runs["lazy"], ex.runs["parallel"]
    assert rows["example-alg1-10"]["status"] == A.coverage_verdict(100 * r1.coverage_early, 45.0)
    assert rows["example-alg1-90"]["status"] == A.count_verdict(r1.needed(), 24)
    assert rows["rooftop"]["status"] == "reproduced" and rows["rooftop"]["maps"] == "synthetic, seed 3"
    o1 = 100 * r1.early.coverage[r1.n_early - 1][0]
    assert rows["example-alg1-10-order1"]["status"] == A.majority_order1_status(o1, 100 * r1.coverage_early)
    assert rows["example-alg2-9-order1"]["status"] == \
        A.covered_order1_status(100 * r2.early.coverage[r2.n_early - 1][0])
    with pytest.raises(ValueError, match="plan"):
        A.claims(ex, spacing_result=object())
    low = A.Examples(**{**ex.__dict__, "target": 0.7})
    with pytest.raises(ValueError, match="90%"):
        A.claims(low)


# ------------------------------------------------------------------------------------------
# Figures
# ------------------------------------------------------------------------------------------


def _main_axes(fig):
    return [a for a in fig.axes if a.get_label() != "<colorbar>"]


def test_both_algorithms_are_sliced_at_the_same_row_and_the_slice_is_marked_in_3d(ex):
    for method in ("lazy", "parallel"):
        fig = A.snapshots(ex, method, "early")
        assert isinstance(fig, Figure)
        ax3, axv, axh = _main_axes(fig)
        assert (ax3.get_xlabel(), ax3.get_ylabel(), ax3.get_zlabel()) == \
            ("column (cells)", "row (cells)", "height (domain units)")
        assert (axv.get_xlabel(), axv.get_ylabel()) == ("column (cells)", "height (domain units)")
        assert (axh.get_xlabel(), axh.get_ylabel()) == ("column (cells)", "row (cells)")
        assert f"row {ex.row}" in axv.get_title() and f"height {ex.z:g}" in axh.get_title()
        # the vertical slice in 3D: a plane at the row's centre, drawn in the slices' colour
        orange = matplotlib.colors.to_rgb(A.SLICE)
        planes = [c for c in ax3.collections if np.allclose(c.get_facecolor()[0][:3], orange)]
        assert planes
        ys = [line.get_data_3d()[1] for line in ax3.lines if line.get_color() == A.SLICE]
        assert any(np.allclose(y, ex.row + 0.5) for y in ys)
        # the horizontal panel marks the same row; the vertical one the same height
        assert any(np.allclose(line.get_ydata(), ex.row + 0.5) for line in axh.lines if line.get_color() == A.SLICE)
        assert any(np.allclose(line.get_ydata(), ex.z) for line in axv.lines if line.get_color() == A.SLICE)
        assert "$G_" in fig.get_suptitle()  # mathtext, not raw G_k
    end = A.snapshots(ex, "lazy", "end")
    assert f"{ex.runs['lazy'].run.n_sensors} sensors" in end.get_suptitle()


def test_coverage_curves_mark_the_paper_numbers(ex):
    fig = A.coverage_figure(ex)
    axes = _main_axes(fig)
    assert len(axes) == 2
    for ax, method in zip(axes, ("lazy", "parallel")):
        p = A.PAPER[method]
        paper = [line for line in ax.lines if line.get_label() == "paper"]
        assert len(paper) == 1
        assert list(paper[0].get_xdata()) == [p.n_early, p.n_target]
        assert list(paper[0].get_ydata()) == [p.coverage_early_pct, 90.0]
        assert "paper" in [t.get_text() for t in ax.get_legend().get_texts()]
        assert ax.get_xlabel() and "%" in ax.get_ylabel()
        assert ax.get_xlim()[1] > p.n_target


def test_rooftop_colour_scale_is_the_data_and_its_label_does_not_overlap():
    h = np.zeros((16, 16))
    h[4:8, 4:8] = 0.5
    d = np.zeros_like(h)
    d[5, 5], d[6, 6] = 0.002, 0.001  # a quantity far below 1
    fig = A.rooftop_figure(h, d, 0.01)
    reds = [im for a in fig.axes for im in a.images if im.get_cmap().name == "Reds"]
    assert len(reds) == 1 and reds[0].get_clim() == (0, 0.002)
    assert "0.002" in _main_axes(fig)[0].get_title()
    ax, ax2 = _main_axes(fig)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("column (cells)", "row (cells)")
    assert (ax2.get_xlabel(), ax2.get_ylabel()) == ("column (cells)", "height (domain units)")
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    cbar = [a for a in fig.axes if a.get_label() == "<colorbar>"][0]
    cb_box = cbar.get_tightbbox(r)
    assert not cb_box.overlaps(ax2.yaxis.label.get_window_extent(r))
    assert not cb_box.overlaps(ax2.get_window_extent(r))


# ------------------------------------------------------------------------------------------
# The interactive 3D view
# ------------------------------------------------------------------------------------------


def test_view_3d_has_buildings_sensors_and_one_trace_per_order(ex):
    r = ex.runs["lazy"]
    fig = A.run_view_3d(ex, "lazy")
    types = [t.type for t in fig.data]
    assert types == ["surface"] + ["scatter3d"] * (ex.k + 1) + ["scatter3d", "scatter3d"]
    assert fig.data[0].name == "buildings"
    sensors = fig.data[ex.k + 2]
    assert len(sensors.x) == r.run.n_sensors
    assert np.allclose(sensors.x, np.asarray(r.run.sensors)[:, 1] + 0.5)
    R, C, Z, order = A.order_of_points(ex.map.heights, r.viewsheds(r.run.sensors), 1, 16)
    counts = [len(t.x) for t in fig.data[1:ex.k + 2]]
    assert counts == [int((order == o).sum()) for o in range(ex.k)] + [int((order >= ex.k).sum())]
    assert fig.layout.title.text and "Algorithm 1" in fig.layout.title.text
    sc = fig.layout.scene
    assert "(cells)" in sc.xaxis.title.text and "(cells)" in sc.yaxis.title.text
    assert "(domain units)" in sc.zaxis.title.text


def test_view_3d_stays_light_on_a_128_map():
    h = blocky_map(128, seed=5)
    rng = np.random.default_rng(0)
    gs = [h + rng.uniform(0, 0.5, h.shape) for _ in range(40)]
    streets = np.argwhere(h == 0)
    sensors = streets[rng.choice(len(streets), 40, replace=False)]
    fig = A.view_3d(h, sensors, gs, k=3)
    size = len(fig.to_json())
    assert size < 1.5e6, size
    assert sum(len(t.x) for t in fig.data[1:5]) <= 32 * 32 * 16
    json.loads(fig.to_json())  # valid JSON
    big = A.view_3d(np.pad(h, ((0, 128), (0, 128))), sensors, [np.pad(g, ((0, 128), (0, 128))) for g in gs[:3]])
    assert len(big.to_json()) < 1.5e6  # a 256 map is drawn at the block maximum


def test_the_paper_numbers_fall_at_a_percentile_of_the_study_maps():
    import pandas as pd

    assert A.percentile_of(5, [1, 2, 3, 4]) == 100 and A.percentile_of(0, [1, 2]) == 0
    assert A.percentile_of(2, [1, 2, 3, 4]) == 37.5  # one below, one equal: (1 + 0.5) / 4
    assert np.isnan(A.percentile_of(1, []))
    n90 = [20, 30, None, 40]  # map 2 never reaches 90% within the cap: counts as 201
    summary = pd.DataFrame({"map": range(4), "method": "lazy", "where": "street", "seed": 0,
                            "n90": pd.array(n90, dtype="Int64")})
    traces = pd.DataFrame([{"map": m, "method": "lazy", "where": "street", "seed": 0, "step": s,
                            "order3": min(1.0, 0.05 * s * (m + 1))} for m in range(4) for s in range(1, 13)])
    t = A.percentile_table(summary, traces, 200, {"example-alg1-90": 24.0},
                           {"example-alg1-90": ("lazy", "sensors", 24.0, "count", 10),
                            "example-alg1-10": ("lazy", "coverage", 45.0, "coverage", 10)})
    assert t.loc["example-alg1-90", "paper's percentile"] == 25.0 and t.loc["example-alg1-90", "study median"] == 35
    # coverage at 10 sensors per map: 50%, 100%, 100%, 100%; the paper's 45% is below all of them
    assert t.loc["example-alg1-10", "paper's percentile"] == 0 and t.loc["example-alg1-10", "study median"] == 100
    assert "the paper's coverage is at percentile 0 of our maps, its count at percentile 25" in A.scale_conflict_text(t)
    assert A.scale_conflict_text(t.iloc[0:0]) == "no study maps to compare with"



# ------------------------------------------------------------------------------------------
# Order 1 over the study's maps
# ------------------------------------------------------------------------------------------


def test_order1_shares_count_the_study_maps_that_meet_each_criterion():
    import pandas as pd

    summary = pd.DataFrame({"map": list(range(3)) * 2, "method": ["lazy"] * 3 + ["parallel"] * 3, "where": "street",
                            "seed": 0, "n90": pd.array([20, 30, 40] * 2, dtype="Int64")})
    # order 1 after step s on map m: 0.06 * s * (m + 1), capped at 1
    traces = pd.DataFrame([{"map": m, "method": meth, "where": "street", "seed": 0, "step": s,
                            "order1": min(1.0, 0.06 * s * (m + 1)), "order3": 0.0}
                           for meth in ("lazy", "parallel") for m in range(3) for s in range(1, 13)])
    sh = A.order1_shares(summary, traces, 200)
    # at 10 sensors: 60%, 100%, 100% (all > 50%); at 9: 54%, 100%, 100% (two >= 90%)
    assert sh == {"example-alg1-10-order1": (3, 3), "example-alg2-9-order1": (2, 3)}


# ------------------------------------------------------------------------------------------
# Spaced-out sensors (Section 3.1)
# ------------------------------------------------------------------------------------------


def test_nearest_neighbour_median_by_hand():
    # (0,0)-(0,1): 1; (0,5): nearest (0,1) at 4; (3,5): nearest (0,5) at 3 -> distances 1, 1, 4, 3: median 2
    assert A.nearest_neighbour_median([(0, 0), (0, 1), (0, 5), (3, 5)]) == 2.0
    assert A.nearest_neighbour_median([(0, 0), (3, 4)]) == 5.0
    with pytest.raises(ValueError, match="at least 2"):
        A.nearest_neighbour_median([(1, 1)])


def _mapset(seeds):
    hs = [blocky_map(20, seed=s) for s in seeds]
    return SimpleNamespace(heights=tuple(hs), seeds=np.asarray(seeds), size=20, crop_px=40, source="synthetic",
                           building_fraction=np.array([float(np.mean(h > 0)) for h in hs]))


@pytest.fixture(scope="module")
def sp():
    ms = _mapset([1, 2, 3])
    ms.heights = (np.zeros((20, 20)),) + ms.heights  # a map without any building comes first: left out
    ms.seeds = np.concatenate([[0], ms.seeds])
    ms.building_fraction = np.concatenate([[0.0], ms.building_fraction])
    return A.spacing(ms, n_maps=2, n_sensors=5, eps=0.0)


def test_spacing_runs_both_weightings_on_the_first_maps_with_a_building(sp):
    assert list(sp.table.index) == [1, 2] and sp.excluded == {0: "no building"}
    assert sp.n_maps == 2 and list(sp.table["map_seed"]) == [1, 2]
    ms = _mapset([1])
    pr = Problem.build(ms.heights[0], 3, weights=(1, 1, 1))
    run = place(pr, "lazy", eps=0.0, target=1.0, max_sensors=5, seed=0)
    assert sp.table.loc[1, "nn constant"] == A.nearest_neighbour_median(run.sensors)
    pr = Problem.build(ms.heights[0], 3)
    run = place(pr, "lazy", eps=0.0, target=1.0, max_sensors=5, seed=0)
    assert sp.table.loc[1, "nn non-increasing"] == A.nearest_neighbour_median(run.sensors)
    np.testing.assert_allclose(sp.table["ratio"], sp.table["nn non-increasing"] / sp.table["nn constant"])
    np.testing.assert_allclose(sp.table["log ratio"], np.log(sp.table["ratio"]))
    assert sp.maps == "synthetic, seeds 1-2 (2 study maps, 20^2 at 2 m per cell)"
    again = A.spacing(_mapset([1, 2]), n_maps=2, n_sensors=5, eps=0.0)
    # same maps, same seed: the same result (the map indices shift by the empty map left out above)
    assert again.table.reset_index(drop=True).equals(sp.table.reset_index(drop=True))


def test_spacing_leaves_out_a_map_whose_run_saturates():
    h = np.zeros((12, 12))
    h[5:7, 5:7] = 0.3  # one small building: a few sensors see everything
    ms = SimpleNamespace(heights=(h,), seeds=np.array([9]), size=12, crop_px=24, source="synthetic",
                         building_fraction=np.array([float(np.mean(h > 0))]))
    out = A.spacing(ms, n_maps=1, n_sensors=30)
    assert out.n_maps == 0 and "saturated" in out.excluded[0]


def test_spacing_rule_and_row_follow_the_evidence(sp):
    plan = {"alpha": 0.05, "min_untied": 6, "spacing_ratio": 1}
    wide = np.log(np.linspace(1.5, 3.0, 8))
    assert A.spacing_status(wide, 1, 0.05, 6) == "reproduced"
    assert A.spacing_status(-wide, 1, 0.05, 6) == "not reproduced"
    assert A.spacing_status(wide, 4.0, 0.05, 6) == "not reproduced"  # a bar above every ratio
    assert A.spacing_status(wide[:5], 1, 0.05, 6) == "inconclusive"  # too few untied maps
    row = A.spacing_claim(sp, plan)
    assert row["id"] == "spaced-out" and row["status"] == "inconclusive" and "fewer than 6 untied" in row["note"]
    assert row["maps"] == sp.maps and f"{sp.table['ratio'].median():.2f}" in row["reproduced"]
    many = A.Spacing(pd_table(wide), {}, 20, 0.01, 0, 3, "m")
    assert A.spacing_claim(many, plan)["status"] == "reproduced"
    assert A.spacing_claim(many, {**plan, "spacing_ratio": 4.0})["status"] == "not reproduced"
    assert "8 of 8 untied maps" in A.spacing_text(many, plan)
    fig = A.spacing_figure(many)
    ax = fig.axes[0]
    assert "(cells)" in ax.get_xlabel() and "(cells)" in ax.get_ylabel()
    assert len(ax.collections[0].get_offsets()) == 8


def pd_table(log_ratios):
    import pandas as pd

    r = np.exp(log_ratios)
    return pd.DataFrame({"map_seed": range(len(r)), "building_fraction": 0.2, "nn non-increasing": 2.0 * r,
                         "nn constant": 2.0, "ratio": r, "log ratio": log_ratios},
                        index=pd.RangeIndex(len(r), name="map"))


def test_claims_with_spacing_follow_the_registry(ex, sp):
    rows = A.claims(ex, spacing_result=sp, plan={"alpha": 0.05, "min_untied": 6, "spacing_ratio": 1})
    assert [r["id"] for r in rows] == [c.id for c in REGISTRY["examples"].claims]


# ------------------------------------------------------------------------------------------
# The plan's rules: one case for every status of each decision table
# ------------------------------------------------------------------------------------------

_WIDE = [float(x) for x in np.log(np.linspace(1.5, 3.0, 8))]

RULE_CASES = {
    "example-alg1-10": [("reproduced", dict(reproduced=50.0, paper=45.0, kind="coverage")),
                        ("differs", dict(reproduced=60.0, paper=45.0, kind="coverage"))],
    "example-alg1-90": [("reproduced", dict(reproduced=28, paper=24, kind="count")),
                        ("differs", dict(reproduced=40, paper=24, kind="count")),
                        ("not reproduced", dict(reproduced=None, paper=24, kind="count"))],
    "example-alg2-9": [("reproduced", dict(reproduced=38.0, paper=43.0, kind="coverage")),
                       ("differs", dict(reproduced=20.0, paper=43.0, kind="coverage"))],
    "example-alg2-90": [("reproduced", dict(reproduced=18, paper=18, kind="count")),
                        ("differs", dict(reproduced=13, paper=18, kind="count")),
                        ("not reproduced", dict(reproduced=None, paper=18, kind="count"))],
    "example-alg1-10-order1": [("reproduced", dict(order1_pct=60.0, order3_pct=45.0)),
                               ("differs", dict(order1_pct=60.0, order3_pct=55.0)),
                               ("differs", dict(order1_pct=45.0, order3_pct=30.0)),
                               ("not reproduced", dict(order1_pct=30.0, order3_pct=20.0))],
    "example-alg2-9-order1": [("reproduced", dict(order1_pct=95.0)), ("differs", dict(order1_pct=85.0)),
                              ("not reproduced", dict(order1_pct=70.0))],
    "rooftop": [("reproduced", dict(sweep_unseen=0.01, r3_unseen=0.02)),
                ("not reproduced", dict(sweep_unseen=0.0, r3_unseen=0.0)),
                ("inconclusive", dict(sweep_unseen=0.01, r3_unseen=0.0))],
    "spaced-out": [("reproduced", dict(log_ratios=_WIDE, spacing_ratio=1, alpha=0.05, min_untied=6)),
                   ("not reproduced", dict(log_ratios=[-x for x in _WIDE], spacing_ratio=1, alpha=0.05, min_untied=6)),
                   ("inconclusive", dict(log_ratios=_WIDE[:4], spacing_ratio=1, alpha=0.05, min_untied=6))],
}

# RULE_CASES: tests/test_plan.py calls each plan's rule with each case and checks that the cases reach every
# status of its decision table.
