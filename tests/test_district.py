"""Constraints engineers place under (issue 14): fixed sensors, candidate masks, a region, a
budget, a mount per kind of place; each against brute force on small maps."""

import numpy as np
import pytest

from repro.engine import objective as cv
from repro.maps.environments import sample_environment
from repro.base.errors import ReproError
from repro.placement.problem import Problem, place
from repro.engine.viewsheds import candidate_cells, total_viewshed, viewshed

W = cv.default_weights(3)


@pytest.fixture(scope="module")
def h():
    return sample_environment(32, seed=1).heights


def _region(shape):
    reg = np.zeros(shape, dtype=bool)
    reg[4:14, 6:22] = True
    return reg


def _fk_region(psi, top, reg):
    """f_k and the coverage fractions counted over ``reg`` only, by numpy from Psi."""
    t = np.float64(np.float32(top))
    dx2 = cv.cell_area(psi.shape[1:])
    A = dx2 * np.array([np.sum(t - psi[i][reg].astype(np.float64)) for i in range(psi.shape[0])])
    return A


def _brute_psi(h, cells, sh=0.0, max_range=None, k=3):
    return cv.psi_of(total_viewshed(h, np.asarray(cells, dtype=np.int64).reshape(-1, 2), sh, max_range=max_range),
                     k, 1.0, shape=h.shape)


@pytest.mark.parametrize("method", ["lazy", "greedy", "random", "parallel", "stochastic"])
def test_fixed_sensors_coverage_is_that_of_the_union(h, method):
    street = candidate_cells(h)
    fixed = street[[5, 200, 400]]
    p = Problem.build(h, 3, fixed=fixed)
    r = place(p, method, target=0.8, seed=1)
    assert r.fixed_sensors == fixed.tolist()
    assert not set(map(tuple, r.sensors)) & set(map(tuple, fixed.tolist()))  # never placed again
    fv = cv.free_volume(h)
    base = cv.order_volumes(_brute_psi(h, fixed), 1.0) / fv
    np.testing.assert_allclose(r.fixed_coverage, base, rtol=0, atol=1e-12)
    for j in range(len(r.sensors)):
        psi = _brute_psi(h, np.concatenate([fixed, np.asarray(r.sensors[: j + 1])]))
        np.testing.assert_allclose(r.coverage[j], cv.order_volumes(psi, 1.0) / fv, rtol=0, atol=1e-12)
    # the recorded gains are what the new sensors add to f_k, from the fixed sensors' f_k
    f_all = W @ (np.asarray(r.coverage[-1]) * fv)
    f_fixed = W @ (np.asarray(r.fixed_coverage) * fv)
    assert sum(r.gains) == pytest.approx(f_all - f_fixed, rel=1e-9)
    d = r.to_dict()
    assert d["n_fixed"] == 3 and d["n_sensors"] == len(r.sensors) and d["parameters"]["n_fixed"] == 3


def test_fixed_sensors_lazy_equals_greedy(h):
    fixed = candidate_cells(h)[[10, 300]]
    p = Problem.build(h, 3, fixed=fixed)
    a = place(p, "lazy", target=0.85, seed=2)
    b = place(p, "greedy", target=0.85, seed=2)
    assert a.sensors == b.sensors and a.coverage == b.coverage


def test_without_constraints_no_new_keys(h):
    d = place(Problem.build(h, 3), "lazy", target=0.5).to_dict()
    assert "fixed_sensors" not in d and "n_fixed" not in d
    assert not {"n_fixed", "region_cells", "budget"} & set(d["parameters"])


def test_fixed_reaching_the_target_places_nothing(h):
    street = candidate_cells(h)
    full = place(Problem.build(h, 3), "lazy", target=0.6, seed=0)
    p = Problem.build(h, 3, fixed=np.asarray(full.sensors))
    r = place(p, "lazy", target=0.6)
    assert r.sensors == [] and r.stop_reason == "target" and r.fixed_coverage[-1] >= 0.6
    assert len(street) > 0


def test_region_coverage_counts_the_region_only(h):
    reg = _region(h.shape)
    p = Problem.build(h, 3, region=reg)
    r = place(p, "lazy", target=0.9, seed=0)
    fv_reg = cv.cell_area(h.shape) * np.sum(1.0 - h.astype(np.float32).astype(np.float64)[reg])
    assert p.free_volume == pytest.approx(fv_reg, rel=1e-12)
    for j in (0, len(r.sensors) // 2, len(r.sensors) - 1):
        A = _fk_region(_brute_psi(h, r.sensors[: j + 1]), 1.0, reg)
        np.testing.assert_allclose(r.coverage[j], A / fv_reg, rtol=0, atol=1e-12)
    assert r.coverage[-1][-1] >= 0.9
    # the ceiling is the region's too
    Ac = _fk_region(_brute_psi(h, candidate_cells(h)), 1.0, reg)
    np.testing.assert_allclose(p.ceiling, Ac / fv_reg, rtol=0, atol=1e-12)
    # a region needs fewer sensors than the whole map for the same target
    assert len(r.sensors) < place(Problem.build(h, 3), "lazy", target=0.9).n_sensors


@pytest.mark.parametrize("max_range", [None, 0.25])
def test_region_greedy_picks_the_brute_force_best(h, max_range):
    """eps = 0: each step's sensor has the largest f_k(region) increase, computed by numpy."""
    reg = _region(h.shape)
    cand = candidate_cells(h)
    tab = total_viewshed(h, cand, 0.0, max_range=max_range)
    p = Problem.build(h, 3, region=reg, max_range=max_range)
    r = place(p, "greedy", eps=0.0, target=1.0, max_sensors=4)
    chosen = []
    for s in r.sensors:
        base = W @ _fk_region(cv.psi_of([tab[i] for i in chosen], 3, 1.0, shape=h.shape), 1.0, reg)
        G = np.array([W @ _fk_region(cv.psi_of([tab[i] for i in chosen + [x]], 3, 1.0), 1.0, reg) - base
                      for x in range(len(cand))])
        x = int(np.flatnonzero((cand[:, 0] == s[0]) & (cand[:, 1] == s[1]))[0])
        assert G[x] >= G.max() * (1 - 1e-6)
        chosen.append(x)


def test_region_table_and_streamed_agree(h):
    reg = _region(h.shape)
    for mr in (None, 0.3):
        a = place(Problem.build(h, 3, region=reg, max_range=mr, table=True), "lazy", target=0.9)
        b = place(Problem.build(h, 3, region=reg, max_range=mr, table=False), "lazy", target=0.9)
        assert a.sensors == b.sensors and a.coverage == b.coverage


def test_candidate_mask_equals_the_cell_list(h):
    mask = (h == 0) & (np.arange(h.shape[1])[None, :] % 2 == 0)
    a = Problem.build(h, 3, candidates=mask)
    b = Problem.build(h, 3, candidates=np.argwhere(mask))
    ra, rb = place(a, "lazy", target=0.7), place(b, "lazy", target=0.7)
    assert ra.sensors == rb.sensors
    assert all(mask[r, c] for r, c in ra.sensors)


def test_budget_places_that_many_in_all(h):
    fixed = candidate_cells(h)[[7, 70]]
    p = Problem.build(h, 3, fixed=fixed)
    r = place(p, "lazy", budget=6)
    assert len(r.sensors) == 4 and r.stop_reason == "budget" and r.parameters["budget"] == 6
    # greedy at a fixed count: at least the f_k of the first sensors of a target run, and of random
    rand = place(p, "random", budget=6, seed=0)
    assert len(rand.sensors) == 4 and W @ r.coverage[-1] >= W @ rand.coverage[-1]
    none = place(p, "lazy", budget=2)
    assert none.sensors == [] and none.stop_reason == "budget"
    np.testing.assert_allclose(none.fixed_coverage, r.fixed_coverage)
    with pytest.raises(ReproError, match="below the 2 fixed sensors"):
        place(p, "lazy", budget=1)
    # a target given with the budget stops first when reached
    t = place(Problem.build(h, 3), "lazy", budget=500, target=0.5)
    assert t.stop_reason == "target" and len(t.sensors) < 500


def test_mount_per_kind_of_place(h):
    p = Problem.build(h, 3, where="anywhere", sensor_height={"street": 0.02, "roof": 0.005}, table=True)
    cand = p.candidates
    for i in (0, np.flatnonzero(h[cand[:, 0], cand[:, 1]] > 0)[0], len(cand) - 1):
        r, c = cand[i]
        sh = 0.005 if h[r, c] > 0 else 0.02
        np.testing.assert_array_equal(p.table[i], viewshed(h, (r, c), sh).astype(np.float32))
    s = Problem.build(h, 3, where="anywhere", sensor_height={"street": 0.02, "roof": 0.005}, table=False)
    assert place(p, "lazy", target=0.8).sensors == place(s, "lazy", target=0.8).sensors
    # one kind given: the other takes the same mount, the same as a scalar
    one = Problem.build(h, 3, sensor_height={"street": 0.02}, table=True)
    np.testing.assert_array_equal(one.table, Problem.build(h, 3, sensor_height=0.02, table=True).table)
    assert p.parameters()["sensor_height"] == {"street": 0.02, "roof": 0.005}


@pytest.mark.parametrize("kwargs, msg", [
    ({"fixed": np.array([[0, 99]])}, "off the 32 x 32 map"),
    ({"fixed": np.array([[-1, 0]])}, "off the 32 x 32 map"),
    ({"fixed": np.array([[0.5, 1.0]])}, "integer"),
    ({"region": np.zeros((32, 32), dtype=bool)}, "selects no cell"),
    ({"region": np.ones((16, 32), dtype=bool)}, "map's shape"),
    ({"sensor_height": {"pole": 1.0}}, "'street' and 'roof'"),
    ({"sensor_height": {"street": -1.0}}, "street mount"),
    ({"sensor_height": {"roof": float("nan")}}, "roof mount"),
])
def test_bad_constraints(h, kwargs, msg):
    with pytest.raises(ReproError, match=msg):
        Problem.build(h, 3, **kwargs)


def test_fixed_on_an_excluded_cell(h):
    roof = np.argwhere(h > 0)[:1]
    with pytest.raises(ReproError, match="candidates exclude"):
        Problem.build(h, 3, fixed=roof)
    assert len(Problem.build(h, 3, where="anywhere", fixed=roof).fixed) == 1


def test_region_without_free_volume():
    h = np.zeros((8, 8))
    h[:2, :2] = 1.0
    reg = np.zeros((8, 8), dtype=bool)
    reg[:2, :2] = True
    with pytest.raises(ReproError, match="region has no free volume"):
        Problem.build(h, 2, region=reg)


# --------------------------------------------------------------------------------------------
# The command line
# --------------------------------------------------------------------------------------------


def _run(argv, capsys):
    from repro.interfaces.cli import main

    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_fixed_region_budget_plain_map(tmp_path, capsys):
    import json

    h = sample_environment(48, seed=4).heights
    np.save(tmp_path / "m.npy", h)
    reg = np.zeros(h.shape, dtype=bool)
    reg[5:25, 10:40] = True
    np.save(tmp_path / "reg.npy", reg)
    street = candidate_cells(h)
    np.save(tmp_path / "fx.npy", street[[3, 300]])
    rc, out, err = _run(["place", "--heights", tmp_path / "m.npy", "--fixed", tmp_path / "fx.npy", "--region",
                         tmp_path / "reg.npy", "--quiet", "--out", tmp_path / "r.json"], capsys)
    assert rc == 0 and "beside 2 fixed" in out and "region's free volume" in out
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["fixed_sensors"] == street[[3, 300]].tolist() and r["n_fixed"] == 2
    assert r["parameters"]["region_cells"] == int(reg.sum())
    # repro coverage of the result: the union, over the region, is the result's last step
    rc, out, err = _run(["coverage", "--heights", tmp_path / "m.npy", "--sensors", tmp_path / "r.json", "--region",
                         tmp_path / "reg.npy"], capsys)
    c = json.loads(out)
    assert rc == 0 and c["n_sensors"] == 2 + r["n_sensors"]
    np.testing.assert_allclose(c["coverage"], r["coverage"][-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(c["ceiling"], r["ceiling"], rtol=0, atol=1e-12)
    # without the region: a warning, and the whole map's (lower) coverage
    rc, out, err = _run(["coverage", "--heights", tmp_path / "m.npy", "--sensors", tmp_path / "r.json"], capsys)
    assert rc == 0 and "placed for a region" in err and json.loads(out)["coverage"][-1] < c["coverage"][-1]
    # a previous result as --fixed: its whole set is kept, and a budget adds to it
    rc, out, err = _run(["place", "--heights", tmp_path / "m.npy", "--fixed", tmp_path / "r.json", "--budget",
                         2 + r["n_sensors"] + 3, "--quiet", "--out", tmp_path / "b.json"], capsys)
    b = json.loads((tmp_path / "b.json").read_text())
    assert rc == 0 and b["n_sensors"] == 3 and b["stop_reason"] == "budget"
    assert b["fixed_sensors"] == r["fixed_sensors"] + r["sensors"]
    # nothing written on bad input
    rc, out, err = _run(["place", "--heights", tmp_path / "m.npy", "--fixed", tmp_path / "r.json", "--budget", 3,
                         "--out", tmp_path / "bad.json"], capsys)
    assert rc == 2 and "below the" in err and not (tmp_path / "bad.json").exists()


def test_cli_metric_constraints_and_exports(tmp_path, capsys):
    import json

    import geopandas as gpd

    npy = tmp_path / "k.npy"
    rc, _, _ = _run(["import", "bundled:helsinki", "--bbox", "24.940,60.165,24.945,60.168", "--cell-m", "4",
                     "--out", npy], capsys)
    assert rc == 0
    sq = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": {
        "type": "Polygon", "coordinates": [[[24.941, 60.166], [24.943, 60.166], [24.943, 60.167], [24.941, 60.167],
                                            [24.941, 60.166]]]}}]}
    (tmp_path / "sq.geojson").write_text(json.dumps(sq))
    (tmp_path / "fx.csv").write_text("lon,lat\n24.9420,60.1665\n")
    rc, out, err = _run(["place", "--heights", npy, "--anywhere", "--mount-m", "street=4,roof=2", "--max-range-m", 60,
                         "--region", tmp_path / "sq.geojson", "--fixed", tmp_path / "fx.csv", "--quiet",
                         "--geojson", tmp_path / "s.geojson", "--out", tmp_path / "r.json"], capsys)
    assert rc == 0, err
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["metric"]["mount_m"] == {"street": 4.0, "roof": 2.0}
    g = gpd.read_file(tmp_path / "s.geojson")
    assert len(g) == 1 + r["n_sensors"] and g["fixed"].tolist() == [True] + [False] * r["n_sensors"]
    roof = g["ground_m"] > 0
    np.testing.assert_allclose(g.loc[roof, "mount_m"], 2.0, atol=1e-6)
    np.testing.assert_allclose(g.loc[~roof, "mount_m"], 4.0, atol=1e-6)
    assert g["gain"].sum() == pytest.approx(
        r["metric"]["free_volume_m3"] / (r["metric"]["m_per_unit"] ** 3) * (W @ np.asarray(r["coverage"][-1])),
        rel=1e-9)
    # the region as a polygon: the cells whose centres are inside, counted alone
    from repro.geodata.constraints import read_mask
    from repro.geodata.metric import load_meta

    reg = read_mask(tmp_path / "sq.geojson", np.load(npy).shape, load_meta(npy, np.load(npy).shape), "--region")
    assert r["parameters"]["region_cells"] == int(reg.sum()) > 0


def test_parallel_with_fixed_sensors_keeps_its_sequences_apart(h):
    """Algorithm 2 with existing sensors: each sequence starts empty and never takes a fixed
    sensor (shared by all k, they would count k times towards the sequences' goals but once in
    the union); the union starts from them and still reaches the target."""
    street = candidate_cells(h)
    fixed = street[np.random.default_rng(1).choice(len(street), 8, replace=False)]
    p = Problem.build(h, 3, fixed=fixed)
    r = place(p, "parallel", target=0.9, seed=0)
    assert r.stop_reason == "target" and r.coverage[-1][-1] >= 0.9
    fx = set(map(tuple, fixed.tolist()))
    for seq in r.extra["sequences"]:
        assert not fx & set(map(tuple, seq))
    assert place(p, "parallel", target=0.9, seed=0, stop_at_target=False).coverage[-1][-1] >= 0.9


def test_budget_greedy_picks_the_brute_force_best(h):
    """--budget with fixed sensors, eps = 0: each new sensor has the largest f_k increase of the
    union, computed by numpy from the viewsheds."""
    cand = candidate_cells(h)
    tab = total_viewshed(h, cand, 0.0)
    fixed = [10, 400]
    p = Problem.build(h, 3, fixed=cand[fixed], table=True)
    r = place(p, "greedy", eps=0.0, budget=5)
    assert len(r.sensors) == 3 and r.stop_reason == "budget"
    chosen = list(fixed)
    for s in r.sensors:
        f0 = W @ cv.order_volumes(cv.psi_of([tab[i] for i in chosen], 3, 1.0), 1.0)
        G = np.array([W @ cv.order_volumes(cv.psi_of([tab[i] for i in chosen + [x]], 3, 1.0), 1.0) - f0
                      for x in range(len(cand))])
        x = int(np.flatnonzero((cand[:, 0] == s[0]) & (cand[:, 1] == s[1]))[0])
        assert G[x] >= G.max() * (1 - 1e-6) and x not in chosen
        chosen.append(x)
    assert r.sensors_needed(0.5, order=1) == 0  # the fixed sensors alone see half of the free volume
    assert r.sensors_needed(0.01) == 1  # order 3 needs a third sensor


def test_mount_per_kind_coverage_is_brute_force(h):
    mounts = {"street": 0.03, "roof": 0.004}
    fixed = np.array([np.argwhere(h == 0)[40], np.argwhere(h > 0)[7]])  # one of each kind, kept
    p = Problem.build(h, 3, where="anywhere", sensor_height=mounts, table=False, fixed=fixed)
    r = place(p, "lazy", target=0.9, seed=0)
    every = r.fixed_sensors + r.sensors
    gs = [viewshed(h, (a, b), mounts["roof"] if h[a, b] > 0 else mounts["street"]) for a, b in every]
    np.testing.assert_allclose(r.coverage[-1], cv.coverage_fractions(cv.psi_of(gs, 3), h), rtol=0, atol=1e-12)


def test_budget_spent_on_fixed_keeps_the_parameters(h):
    p = Problem.build(h, 3, fixed=candidate_cells(h)[[3, 5]])
    r = place(p, "lazy", budget=2, eps=0.02, seed=7)
    assert r.sensors == [] and r.parameters["eps"] == 0.02 and r.parameters["seed"] == 7
    with pytest.raises(ReproError, match="unknown method"):
        place(p, "nope", budget=2)
    with pytest.raises(ReproError, match="pass repro.learned.net_greedy.surrogate_greedy"):
        place(p, "surrogate", budget=2)  # placement knows no network: the network greedy is passed as the method
    from repro.learned.net_greedy import surrogate_greedy

    with pytest.raises(ReproError, match="needs a trained network"):
        place(p, surrogate_greedy, budget=2)


def test_cli_bad_constraint_files_are_one_line_errors(tmp_path, capsys):
    import json

    h = sample_environment(32, seed=1).heights
    np.save(tmp_path / "m.npy", h)
    rc, _, err = _run(["viewshed", "--heights", tmp_path / "m.npy", "--sensor", "200,200", "--sensor-height",
                       "street=0.1,roof=0.01", "--out", tmp_path / "g.npy"], capsys)
    assert rc == 2 and "outside the 32 x 32 map" in err and "Traceback" not in err
    for bad in ([[1e300, 1]], [[10**30, 1]], [[1.5, 2]], "x"):
        (tmp_path / "r.json").write_text(json.dumps({"sensors": [[0, 0]], "fixed_sensors": bad}))
        rc, _, err = _run(["coverage", "--heights", tmp_path / "m.npy", "--sensors", tmp_path / "r.json"], capsys)
        assert rc == 2 and "'fixed_sensors'" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "r.json").write_text(json.dumps({"sensors": [[0, 0]], "parameters": {"sensor_height": {"street": 10**400}}}))
    rc, _, err = _run(["coverage", "--heights", tmp_path / "m.npy", "--sensors", tmp_path / "r.json"], capsys)
    assert rc == 2 and "sensor_height" in err
    # a fixed sensor on a roof names the file and the fix
    np.save(tmp_path / "fx.npy", np.argwhere(h > 0)[:1])
    rc, _, err = _run(["place", "--heights", tmp_path / "m.npy", "--fixed", tmp_path / "fx.npy", "--out",
                       tmp_path / "o.json"], capsys)
    assert rc == 2 and "fx.npy" in err and "--anywhere" in err and not (tmp_path / "o.json").exists()


def test_cli_target_of_the_ceiling(tmp_path, capsys):
    import json

    h = sample_environment(48, seed=4).heights
    np.save(tmp_path / "m.npy", h)
    rc, out, _ = _run(["place", "--heights", tmp_path / "m.npy", "--target", "0.95", "--target-of", "ceiling",
                       "--max-range", "12", "--quiet", "--out", tmp_path / "r.json"], capsys)
    r = json.loads((tmp_path / "r.json").read_text())
    assert rc == 0 and r["parameters"]["target_of_ceiling"] == 0.95
    assert r["parameters"]["target"] == pytest.approx(0.95 * r["ceiling"][-1], rel=1e-15)
    assert r["stop_reason"] == "target" and r["coverage"][-1][-1] >= 0.95 * r["ceiling"][-1]
    assert r["coverage"][-2][-1] < 0.95 * r["ceiling"][-1]
