"""repro.analyses.visibility: the maps it picks, Figures 1-3 and the sweep against R3, against
hand-computed and brute-force references on tiny maps."""

import numpy as np
import pandas as pd
import pytest

from repro.analyses import REGISTRY
from repro.analyses import visibility as A
from repro.engine.objective import free_volume
from repro.maps.environments import Environment, sample_environment
from repro.base.errors import ReproError
from repro.engine.viewsheds import candidate_cells, viewshed, viewshed_r3, visibility_2d


def _env(heights, seed=0):
    h = np.asarray(heights, dtype=np.float64)
    return Environment(heights=h, labels=(h > 0).astype(np.int32), n_buildings=int((h > 0).any()), meta={"seed": seed})


@pytest.fixture(scope="module")
def maps():
    return A.choose_maps(16, 16, 32, 5, 2)


def test_choose_maps_takes_the_first_seeds_with_enough_buildings(maps):
    seeds = maps.seeds
    assert len(maps.envs) == 2 and seeds[0] >= 5 and seeds[1] > seeds[0]
    # brute force: every seed skipped has too few buildings, every seed taken enough
    for s in range(5, seeds[1] + 1):
        frac = sample_environment(16, s, crop_px=32).building_fraction
        assert (frac > A.MIN_BUILDING_FRACTION) == (s in seeds)
    assert maps.obstacles.shape == (16, 16) and maps.obstacles.dtype == bool
    # reruns are bit-identical
    again = A.choose_maps(16, 16, 32, 5, 2)
    assert again.seeds == seeds and np.array_equal(again.envs[1].heights, maps.envs[1].heights)
    assert np.array_equal(again.obstacles, maps.obstacles)
    with pytest.raises(ReproError, match="n_maps"):
        A.choose_maps(16, 16, 32, 5, 0)


def test_describe_maps_states_source_and_every_seed(maps):
    line = A.describe_maps(maps)
    assert "synthetic" in line and "random_obstacles_2d" in line
    assert f"seeds {maps.seeds[0]}, {maps.seeds[1]}" in line and "seed 5" in line
    assert "32 px" in line and "2 m per cell" in line


def test_two_d_on_an_open_grid_every_sensor_sees_everything():
    obst = np.zeros((16, 16), dtype=bool)
    t = A.two_d(obst, seed=1)
    assert len(set(t.sensors)) == 3
    assert t.seen_fraction == 1.0
    np.testing.assert_array_equal(t.order_fractions, [0.0, 0.0, 0.0, 1.0])
    assert t.at_sensors == t.own == [3, 3, 3]


def test_two_d_matches_brute_force_on_a_map_with_obstacles(maps):
    t = A.two_d(maps.obstacles, seed=4)
    free = ~maps.obstacles
    assert all(free[s] for s in t.sensors)
    ref = sum(visibility_2d(maps.obstacles, s).astype(int) for s in t.sensors)
    np.testing.assert_array_equal(t.count[free], ref[free])
    assert (t.count[maps.obstacles] == -1).all()
    assert t.seen_fraction == pytest.approx(visibility_2d(maps.obstacles, t.sensors[0])[free].mean())
    assert t.order_fractions.sum() == pytest.approx(1.0)
    for i in range(4):
        assert t.order_fractions[i] == pytest.approx((ref[free] == i).mean())
    assert f"{100 * t.order_fractions[0]:.1f}%" in A.describe_order(t)
    assert str(t.sensors[0]) in A.describe_phi(t)


def test_two_d_is_seeded():
    obst = np.zeros((16, 16), dtype=bool)
    assert A.two_d(obst, 3).sensors == A.two_d(obst, 3).sensors
    assert A.two_d(obst, 3).sensors != A.two_d(obst, 4).sensors


def test_figures_have_labelled_axes_and_titles(maps):
    f1 = A.figure_environments(maps)
    ax2d, ax3d = f1.axes
    assert ax2d.get_xlabel() == "column (cells)" and ax2d.get_ylabel() == "row (cells)"
    assert ax3d.name == "3d" and "domain units" in ax3d.get_zlabel()
    assert f"seed {maps.seeds[0]}" in ax3d.get_title() and "Figure 1" in f1.get_suptitle()
    t = A.two_d(maps.obstacles, 1)
    f2 = A.figure_phi(t)
    assert len(f2.axes) == 1 and r"$\phi_x$" in f2.axes[0].get_title() and "cells" in f2.axes[0].get_xlabel()
    f3 = A.figure_order(t)
    ax, cb = f3.axes  # the map and its colour bar
    assert "Figure 3" in ax.get_title() and ax.get_ylabel() == "row (cells)"
    assert cb.get_ylabel() == "sensors that see the cell"


def test_sensor_sample_draws_distinct_street_cells_per_map():
    h = np.zeros((16, 16))
    h[4:8, 4:8] = 0.5
    a = A.sensor_sample(h, 5, seed=7, map_seed=1)
    assert a.shape == (5, 2) and a.dtype == np.int64
    assert len({tuple(x) for x in a}) == 5 and (h[a[:, 0], a[:, 1]] == 0).all()
    np.testing.assert_array_equal(a, A.sensor_sample(h, 5, seed=7, map_seed=1))
    assert not np.array_equal(a, A.sensor_sample(h, 5, seed=7, map_seed=2))
    assert len(A.sensor_sample(h, 10_000, 0, 0)) == len(candidate_cells(h))


def test_sweep_accuracy_on_a_flat_map_both_models_see_everything():
    acc = A.sweep_accuracy([_env(np.zeros((16, 16)), seed=3)], 4, seed=0)
    t = acc.table
    assert len(t) == 4 and list(t["map seed"]) == [3] * 4
    np.testing.assert_allclose(t["sweep"], 1.0)
    np.testing.assert_allclose(t["R3"], 1.0)
    np.testing.assert_allclose(t[["gained", "lost", "sweep - R3"]], 0.0)
    assert acc.summary["median relative difference (sweep / R3 - 1)"] == pytest.approx(0.0)
    assert acc.summary["sensors where the sweep sees less than R3"] == 0


def test_sweep_accuracy_matches_the_viewsheds(maps):
    acc = A.sweep_accuracy(maps.envs, 3, seed=2)
    t = acc.table
    assert len(t) == 6 and acc.n_maps == 2
    for _, row in t.iterrows():
        e = maps.envs[maps.seeds.index(row["map seed"])]
        gs = np.minimum(viewshed(e.heights, row["sensor"]), 1.0)
        gr = np.minimum(viewshed_r3(e.heights, row["sensor"]), 1.0)
        cell = 1.0 / 16**2
        fv = free_volume(e.heights)
        assert row["sweep"] == pytest.approx(cell * np.sum(1 - gs) / fv)
        assert row["R3"] == pytest.approx(cell * np.sum(1 - gr) / fv)
        assert row["lost"] == pytest.approx(cell * np.sum(np.maximum(gs - gr, 0)) / fv)
    np.testing.assert_allclose(t["sweep - R3"], t["gained"] - t["lost"], atol=1e-12)
    assert (t[["sweep", "R3"]] <= 1 + 1e-12).all().all() and (t[["gained", "lost"]] >= 0).all().all()
    frame = A.summary_frame(acc)
    assert frame.loc["street sensors (on all maps)", "value"] == "6"
    fig = A.figure_sweep_vs_r3(acc)
    left, right = fig.axes
    assert "% of free volume" in left.get_xlabel() and "percentage points" in left.get_ylabel()
    assert right.get_ylabel() == "sensors" and "% of free volume" in right.get_xlabel()
    assert len(left.collections[0].get_offsets()) == 6


def test_accuracy_summary_against_hand_values():
    t = pd.DataFrame({"sweep": [0.5, 0.9, 0.4], "R3": [0.5, 1.0, 0.2], "gained": [0.0, 0.0, 0.2],
                      "lost": [0.0, 0.1, 0.0]})
    s = A.accuracy_summary(t)
    assert s["sensors"] == 3
    assert s["median relative difference (sweep / R3 - 1)"] == pytest.approx(0.0)  # of 0, -0.1, +1
    assert s["sensors where the sweep sees less than R3"] == 1 and s["sensors where the sweep sees more than R3"] == 1
    assert s["mean lost"] == pytest.approx(0.1 / 3) and s["median gained"] == 0.0


def test_the_guard_stops_a_broken_kernel_and_passes_a_close_one():
    A.check_accuracy({"median relative difference (sweep / R3 - 1)": -0.149})
    for bad in (0.15, -0.3, float("nan")):
        with pytest.raises(ReproError, match="kernel"):
            A.check_accuracy({"median relative difference (sweep / R3 - 1)": bad})


def test_claims_row_is_registered_and_states_the_measurement(maps):
    acc = A.sweep_accuracy(maps.envs, 2, seed=0)
    (row,) = A.claims(acc)
    assert row["id"] in {c.id for c in REGISTRY["visibility"].claims}
    assert row["status"] == "assumption" and row["class"] == "assumption"
    assert "4 street sensors on 2 maps" in row["reproduced"]
    assert row["maps"] == f"synthetic, seeds {maps.seeds[0]}, {maps.seeds[1]}"
    assert A.claims(A.sweep_accuracy(maps.envs, 2, seed=0)) == [row]  # bit-identical reruns


# The plan's rules: the visibility report's one claim (visibility-model) is an assumption row,
# measured and not judged: it states no plan of its own and gets the registry's assumption plan,
# whose rule (repro.analyses.plan:measured) takes nothing and says 'assumption'.
RULE_CASES = {"visibility-model": [("assumption", {})]}

# RULE_CASES: tests/test_plan.py calls each plan's rule with each case and checks that the cases reach every
# status of its decision table.
