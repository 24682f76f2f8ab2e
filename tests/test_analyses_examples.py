"""The examples report's module (repro.analyses.examples): the map and where it came from, the runs
read at the paper's snapshot counts, the street ceiling, the verdicts (which flip with the
evidence), the figures' axes and marks, and the interactive 3D view's traces and size."""

import json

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
    assert A.rooftop_verdict(1e-6) == "reproduced" and A.rooftop_verdict(0.0) == "not reproduced"


def _numbers(cov1=45.0, n1=24, cov2=43.0, n2=18):
    return {"lazy": A.RunNumbers(10, cov1, n1, 92.0, n1 or 200),
            "parallel": A.RunNumbers(9, cov2, n2, 91.0, n2 or 200)}


def test_claim_rows_are_the_registered_ones_and_follow_the_evidence():
    rows = A.claim_rows(_numbers(), 0.001, "synthetic, seed 7", (128, 128))
    assert [r["id"] for r in rows] == [c.id for c in REGISTRY["examples"].claims]
    assert all(r["status"] == "reproduced" for r in rows)
    assert all(r["maps"] == "synthetic, seed 7" and r["report"] == "examples.html" for r in rows)
    by = {r["id"]: r for r in A.claim_rows(_numbers(cov1=74.0, n2=None), 0.0, "synthetic, seed 7", (128, 128))}
    assert by["example-alg1-10"]["status"] == "differs" and by["example-alg1-10"]["reproduced"] == "74.0% at 10"
    assert by["example-alg2-90"]["status"] == "not reproduced"
    assert by["example-alg2-90"]["reproduced"] == "not reached (91.0% at 200)"
    assert by["rooftop"]["status"] == "not reproduced"
    assert by["example-alg1-90"]["status"] == by["example-alg2-9"]["status"] == "reproduced"
    sat = A.claim_rows({**_numbers(), "lazy": A.RunNumbers(6, 50.0, None, 50.0, 6)}, 0.001, "m", (8, 8))
    assert "saturated before 10" in sat[0]["reproduced"]


def test_claims_of_a_run_use_its_numbers(ex):
    rows = {r["id"]: r for r in A.claims(ex)}
    r1 = ex.runs["lazy"]
    assert rows["example-alg1-10"]["status"] == A.coverage_verdict(100 * r1.coverage_early, 45.0)
    assert rows["example-alg1-90"]["status"] == A.count_verdict(r1.needed(), 24)
    assert rows["rooftop"]["status"] == "reproduced" and rows["rooftop"]["maps"] == "synthetic, seed 3"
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
