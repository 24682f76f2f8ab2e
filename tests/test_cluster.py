"""The SLURM profile (profiles/slurm): a dry run of the paper's scale and of the city in tiles with
the profile and the executor plugin installed (no cluster needed); every job carries the threads,
memory, runtime and GPUs the params profiles give it."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PROFILE = ROOT / "profiles" / "slurm"


def _config(profile: str) -> dict:
    from snakemake.utils import update_config

    config = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())
    if profile != "default":
        update_config(config, yaml.safe_load((ROOT / "params" / f"{profile}.yaml").read_text()))
    return config


def _dry_run(tmp_path: Path, *args: str) -> str:
    r = subprocess.run(["snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path), "-n", "--profile", str(PROFILE),
                        *args], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    return r.stdout + r.stderr


def _jobs(out: str) -> list[dict]:
    """Each job of a dry run's listing: rule, threads, resources (a dict of str), the group it
    was put in (its lines indented under a "Group job NAME" line) and the group job's number."""
    jobs, group, n_group = [], None, 0
    for line in out.splitlines():
        g = re.match(r"^\[.*\] Group job (\w+)", line)
        if g:
            group, n_group = g.group(1), n_group + 1
            continue
        m = re.match(r"^(\s*)(local)?(?:rule|checkpoint) (\w+):$", line)
        if m:
            inner = len(m.group(1)) > 0
            jobs.append({"rule": m.group(3), "threads": 1, "resources": {}, "local": bool(m.group(2)),
                         "group": group if inner else None, "group_job": n_group if inner else None})
            continue
        if jobs and (t := re.match(r"^\s+threads: (\d+)$", line)):
            jobs[-1]["threads"] = int(t.group(1))
        elif jobs and (r := re.match(r"^\s+resources: (.*)$", line)):
            jobs[-1]["resources"] = dict(kv.split("=", 1) for kv in r.group(1).split(", "))
    return jobs


def test_the_executor_plugin_is_installed_at_2_8():
    from importlib.metadata import version

    import snakemake_executor_plugin_slurm  # noqa: F401 - the profile's executor

    assert version("snakemake-executor-plugin-slurm").startswith("2.8.")
    prof = yaml.safe_load((PROFILE / "config.yaml").read_text())
    assert prof["executor"] == "slurm" and prof["rerun-incomplete"] is True


def test_the_paper_profile_dry_runs_on_slurm_with_every_jobs_resources(tmp_path):
    config = _config("paper")
    out = _dry_run(tmp_path, "--configfile", str(ROOT / "params" / "paper.yaml"))
    jobs = _jobs(out)
    rules = {j["rule"] for j in jobs}
    assert {"study_batch", "surrogate_data", "surrogate_train", "surrogate_study", "analysis", "render", "index"} <= rules
    res = config["resources"]
    for j in jobs:
        if j["rule"] in ("all",):
            continue
        want = dict(res["default"], **res.get(j["rule"], {}))
        got = j["resources"]
        for key in ("mem_mb", "runtime", "gpu"):
            assert got.get(key) == str(want[key]), (j["rule"], key, got)
    train = [j for j in jobs if j["rule"] == "surrogate_train"]
    assert len(train) == 3 and all(j["resources"]["gpu"] == "1" and j["threads"] == config["threads"] == 16
                                   for j in train)
    assert all(j["resources"]["gpu"] == "0" for j in jobs if j["rule"] not in ("surrogate_train", "all"))
    # the paper's study fanned out per map (each where), then grouped ten maps to a SLURM job
    study = [j for j in jobs if j["rule"] == "study_batch"]
    assert len(study) == config["study"]["n_maps"] * len(config["study"]["where"])
    assert all(j["group"] == "per_map" for j in study)
    from collections import Counter

    sizes = Counter(j["group_job"] for j in jobs if j["group"] == "per_map")
    assert max(sizes.values()) == 10  # ten per-map jobs to a SLURM job
    assert len([j for j in jobs if j["rule"] == "surrogate_study"]) == config["surrogate"]["study_batches"]


def test_the_city_in_tiles_dry_runs_on_slurm(tmp_path):
    config = _config("default")
    out = _dry_run(tmp_path, "city")
    jobs = {j["rule"]: j for j in _jobs(out)}
    assert {"city_import", "city_plan", "city_merge", "city_coverage"} <= set(jobs)
    res = config["resources"]
    for name in ("city_import", "city_plan", "city_merge", "city_coverage"):
        want = dict(res["default"], **res.get(name, {}))
        assert jobs[name]["resources"]["mem_mb"] == str(want["mem_mb"]), name
        assert jobs[name]["resources"]["runtime"] == str(want["runtime"]), name
    assert "checkpoint" in out  # the tiles join the DAG once the plan is written


@pytest.mark.parametrize("override", ["resources:\n  studybatch: {mem_mb: 10}\n",
                                      "resources:\n  study_batch: {mem: 10}\n",
                                      "resources:\n  surrogate_train: {gpu: -1}\n"])
def test_the_schema_refuses_a_bad_resource(override):
    from snakemake.exceptions import WorkflowError
    from snakemake.utils import update_config, validate

    config = _config("default")
    update_config(config, yaml.safe_load(override))
    with pytest.raises(WorkflowError):
        validate(config, str(ROOT / "schemas" / "config.schema.yaml"))
