"""profiles/slurm on a real scheduler: a single-node SLURM (profiles/slurm/single_node.py: munge,
MariaDB, slurmdbd, slurmctld, slurmd, started here and stopped at the end) runs the ci profile's study
batches, one dataset and its training, and the city in tiles through ``--workflow-profile
profiles/slurm``. Every job goes through ``sbatch`` and the queue and asks what the profile gives it
(read back from ``sacct``); the training is ``scancel``led while it runs and the dataset is killed by
the scheduler for exceeding its memory, and both are retried with twice the memory and time; and the
results equal those of the same targets run locally. A wrong account or partition ends the run with
the scheduler's error within seconds. The tests skip where SLURM cannot start (not root, packages
missing, a SLURM configured already) and fail instead with ``REPRO_REQUIRE_SLURM=1`` (``.ci/run``
installs the packages and sets it)."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from repro.analyses.reporting import results_digest

ROOT = Path(__file__).resolve().parents[1]
PROFILE = ROOT / "profiles" / "slurm"
_spec = importlib.util.spec_from_file_location("single_node", PROFILE / "single_node.py")
single_node = importlib.util.module_from_spec(_spec)
sys.modules["single_node"] = single_node  # dataclasses look their module up there
_spec.loader.exec_module(single_node)

# the study batches (street and anywhere, synthetic and real maps), one dataset and its network, the
# city in tiles: every kind of job the profile groups or sizes, in about 3 minutes through SLURM
TARGETS = [*(f"results/ci/study/{w}/summary_{b}.parquet" for w in ("street", "anywhere") for b in (0, 1)),
           *(f"results/ci/study_real/{w}/summary_0.parquet" for w in ("street", "anywhere")),
           "results/ci/surrogate/nets/d0/model.pt", "city"]
OOM_RULE, OOM_MB = "surrogate_data", 400  # its job step holds about 530 MB: killed at 400, fits the retry's 800
CANCEL_RULE = "surrogate_train"


def _config() -> dict:
    from snakemake.utils import update_config

    config = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())
    update_config(config, yaml.safe_load((ROOT / "params" / "ci.yaml").read_text()))
    return config


def _want(rule: str) -> dict:
    res = _config()["resources"]
    return dict(res["default"], **res.get(rule, {}))


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    try:
        cluster = single_node.up(tmp_path_factory.mktemp("slurm"))
    except single_node.SlurmUnavailable as e:
        if os.environ.get("REPRO_REQUIRE_SLURM") == "1":
            pytest.fail(f"REPRO_REQUIRE_SLURM=1 but SLURM cannot start here: {e}")
        pytest.skip(f"SLURM cannot start here: {e}")
    # the largest ask of the run: the training's retry (twice its memory) and the coverage raster
    need = max(2 * _want(CANCEL_RULE)["mem_mb"], _want("city_coverage")["mem_mb"])
    if cluster.mem_mb < need:
        single_node.down(cluster.root)
        msg = f"the node has {cluster.mem_mb} MB, the run asks up to {need} MB in one job"
        if os.environ.get("REPRO_REQUIRE_SLURM") == "1":
            pytest.fail(f"REPRO_REQUIRE_SLURM=1 but {msg}")
        pytest.skip(msg)
    yield cluster
    single_node.down(cluster.root)


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    d = tmp_path_factory.mktemp("kamppi")
    r = subprocess.run(["repro", "import", "bundled:helsinki", "--bbox", "24.940,60.165,24.945,60.168", "--cell-m", "2",
                        "--out", str(d / "kamppi.npy")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return d / "kamppi.npy"


def _cmd(work: Path, bundle: Path, *extra: str, config: str = "") -> list[str]:
    city = f"city_tiles={{heights: {bundle}, tile_m: 200, max_range_m: 40, max_memory_gib: 1, merge_memory_gib: 1}}"
    return ["snakemake", *TARGETS, "-s", str(ROOT / "Snakefile"), "-d", str(work), "--configfile",
            str(ROOT / "params" / "ci.yaml"), *extra, "--config", city, *([config] if config else [])]


def _slurm_args(cluster, account: str | None = None, partition: str | None = None) -> list[str]:
    """The profile, this cluster's account and partition, and its node's cores (a group job asks at
    most --cores: more than a node has would wait in the queue for ever)."""
    return ["--workflow-profile", str(PROFILE), "--cores", str(cluster.cpus), "--default-resources",
            f"slurm_account={account or cluster.account}", f"slurm_partition={partition or cluster.partition}",
            "--slurm-init-seconds-before-status-checks", "1"]


@pytest.fixture(scope="module")
def local_run(bundle, tmp_path_factory):
    work = tmp_path_factory.mktemp("local")
    r = subprocess.run(_cmd(work, bundle, "-j2", "--quiet"), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    return work / "results" / "ci"


class _Queue(threading.Thread):
    """Polls ``squeue`` while the run goes: every job id seen (any state), and the faults: the
    dataset's job is submitted with too little memory (by config) and killed by the scheduler; the
    training's job is ``scancel``led once its command has started (its log is there)."""

    def __init__(self, cluster, work: Path):
        super().__init__(daemon=True)
        self.cluster, self.work = cluster, work
        self.seen: set[str] = set()
        self.cancelled: dict = {}
        self.error: Exception | None = None
        self.stop = threading.Event()

    def run(self):
        try:
            self._watch()
        except Exception as e:  # noqa: BLE001 - re-raised by the fixture
            self.error = e

    def _watch(self):
        log = self.work / "results" / "ci" / "logs" / "surrogate_train_d0.log"
        while not self.stop.is_set():
            # every state: a job that started and ended between two polls is still listed (MinJobAge)
            r = self.cluster.run("squeue", "-h", "-t", "all", "-o", "%i|%T|%k", check=False, timeout=30)
            for line in r.stdout.splitlines():
                jid, state, comment = line.split("|", 2)
                self.seen.add(jid)
                if not self.cancelled and comment.startswith(f"rule_{CANCEL_RULE}") and state == "RUNNING" \
                        and log.exists():
                    time.sleep(1.0)  # into the training
                    if self.cluster.run("scancel", jid, check=False).returncode == 0:
                        self.cancelled = {"job": jid}
            time.sleep(0.3)


@pytest.fixture(scope="module")
def slurm_run(slurm, bundle, tmp_path_factory):
    """The targets through the profile on the cluster, with the two faults; returns the workdir,
    the run's output, the queue watcher and sacct's records of every job and step."""
    work = tmp_path_factory.mktemp("slurm_run")
    queue = _Queue(slurm, work)
    queue.start()
    try:
        r = subprocess.run(_cmd(work, bundle, *_slurm_args(slurm),
                                config=f"resources={{{OOM_RULE}: {{mem_mb: {OOM_MB}}}}}"),
                           env=slurm.env, capture_output=True, text=True, timeout=600)
    except subprocess.TimeoutExpired as e:
        out = (e.stdout or b"").decode(errors="replace") + (e.stderr or b"").decode(errors="replace")
        pytest.fail(f"the run through SLURM did not end within 600 s; squeue: "
                    f"{slurm.run('squeue', check=False).stdout!r}; its output ends: {out[-3000:]}")
    finally:
        queue.stop.set()
        queue.join(timeout=30)
    assert queue.error is None, f"the queue watcher failed: {queue.error!r}"
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-4000:]
    slurm.wait_idle(60)
    fields = ("JobID", "State", "ReqMem", "Timelimit", "AllocCPUS", "Elapsed", "TotalCPU", "Comment", "ExitCode")
    end = time.monotonic() + 60  # slurmctld hands each job's end to slurmdbd on its own time
    while True:
        jobs = slurm.jobs(*fields)
        if not any(j["State"] in ("PENDING", "RUNNING", "COMPLETING") for j in _allocations(jobs)) \
                or time.monotonic() > end:
            break
        time.sleep(1)
    return {"work": work, "out": r.stdout + r.stderr, "queue": queue, "jobs": jobs}


def _allocations(jobs: list[dict]) -> list[dict]:
    return [j for j in jobs if "." not in j["JobID"]]


def _mb(req: str) -> int:
    m = re.fullmatch(r"(\d+)([MG])n?", req)
    assert m, req
    return int(m.group(1)) * (1024 if m.group(2) == "G" else 1)


def _minutes(limit: str) -> int:
    days, _, hms = limit.rpartition("-")
    h, m, s = (int(v) for v in hms.split(":"))
    return (int(days) if days else 0) * 1440 + h * 60 + m + math.ceil(s / 60)


def test_real_slurm_every_job_went_through_the_queue_with_the_profiles_resources(slurm_run, slurm):
    jobs = _allocations(slurm_run["jobs"])
    assert jobs, "sacct recorded no job"
    # every job sacct recorded was seen in the queue by squeue (and none ran outside SLURM: each rule
    # of the targets has its job)
    assert {j["JobID"] for j in jobs} <= slurm_run["queue"].seen
    by_rule: dict[str, list[dict]] = {}
    for j in jobs:
        by_rule.setdefault(j["Comment"], []).append(j)
    assert set(by_rule) == {"rule_city_plan", "rule_city_tiles_city_tile", "rule_city_merge", "rule_city_coverage",
                            "rule_per_map_real_study_batch_study_batch", f"rule_{OOM_RULE}_wildcards_d0",
                            f"rule_{CANCEL_RULE}_wildcards_d0"}, sorted(by_rule)
    factor = _config()["resources"]["retry_factor"]
    # single jobs: the profile's memory and runtime (the first attempt), one CPU each (threads: 1)
    for rule in ("city_plan", "city_merge", "city_coverage", CANCEL_RULE, OOM_RULE):
        want = _want(rule)
        if rule == OOM_RULE:
            want["mem_mb"] = OOM_MB
        attempts = sorted(by_rule[next(k for k in by_rule if k.startswith(f"rule_{rule}"))], key=lambda j: int(j["JobID"]))
        for n, j in enumerate(attempts):
            assert _mb(j["ReqMem"]) == math.ceil(want["mem_mb"] * factor ** n), (rule, n, j)
            assert _minutes(j["Timelimit"]) == math.ceil(want["runtime"] * factor ** n), (rule, n, j)
            assert j["AllocCPUS"] == "1", j
        assert len(attempts) == (2 if rule in (CANCEL_RULE, OOM_RULE) else 1), (rule, attempts)
    # the grouped jobs (profiles/slurm: groups, group-components): one SLURM job for the six study
    # batches, one for the four tiles, each as wide as the node's cores, its layers one after another
    cores = slurm.cpus
    for comment, members, rule in (("rule_per_map_real_study_batch_study_batch", 6, "study_batch"),
                                   ("rule_city_tiles_city_tile", 4, "city_tile")):
        (j,) = by_rule[comment]
        want = _want(rule)
        width, layers = min(members, cores), math.ceil(members / min(members, cores))
        assert j["AllocCPUS"] == str(width) and _mb(j["ReqMem"]) == width * want["mem_mb"], j
        assert _minutes(j["Timelimit"]) == layers * want["runtime"], j
    steps = [s for s in slurm_run["jobs"] if s["JobID"].startswith(by_rule["rule_per_map_real_study_batch_study_batch"][0]["JobID"] + ".")
             and s["JobID"].split(".")[1].isdigit()]
    assert len(steps) == 6  # one srun step per study batch inside the group's job
    # the executor logged each submission with its SLURM job id
    assert len(re.findall(r"has been submitted with SLURM jobid (\d+)", slurm_run["out"])) == len(jobs)


def test_real_slurm_results_equal_the_local_runs(slurm_run, local_run):
    res = slurm_run["work"] / "results" / "ci"
    a, b = results_digest(local_run), results_digest(res)
    # the study, the dataset and the network: byte for byte (the digest of the workflow's results)
    city = "city_tiles/"
    fa = {k: v for k, v in a["files"].items() if not k.startswith(city)}
    fb = {k: v for k, v in b["files"].items() if not k.startswith(city)}
    assert fa == fb, sorted(set(fa.items()) ^ set(fb.items()))[:10]
    assert any(k.startswith("surrogate/nets/d0/") for k in fa) and sum(k.startswith("study") for k in fa) == 12  # 6 batches: summary, traces
    # the city: its rasters and GeoJSON byte for byte; the tiles' and the result's JSON but for their
    # measured seconds (timings, *_s; and the digest over them); the GeoPackage's features (its file
    # holds a date)
    ca = {k: v for k, v in a["files"].items() if k.startswith(city)}
    cb = {k: v for k, v in b["files"].items() if k.startswith(city)}
    assert set(ca) == set(cb) and len(ca) >= 8
    for rel in ca:
        pa, pb = local_run / rel, res / rel
        if rel.endswith(".json"):
            assert _untimed(json.loads(pa.read_text())) == _untimed(json.loads(pb.read_text())), rel
        elif rel.endswith(".gpkg"):
            import geopandas as gpd

            ga, gb = gpd.read_file(pa), gpd.read_file(pb)
            assert len(ga) > 0 and ga.equals(gb), rel
        else:
            assert ca[rel] == cb[rel], rel


def _untimed(d):
    if isinstance(d, dict):
        return {k: _untimed(v) for k, v in d.items() if k not in ("timings", "digest") and not k.endswith("_s")}
    if isinstance(d, list):
        return [_untimed(v) for v in d]
    return d


def test_real_slurm_a_scancelled_job_is_retried_to_the_same_result(slurm_run, local_run):
    cancelled = slurm_run["queue"].cancelled
    assert cancelled, "the training's job was never seen running: nothing was cancelled"
    jobs = {j["JobID"]: j for j in _allocations(slurm_run["jobs"])}
    assert jobs[cancelled["job"]]["State"].startswith("CANCELLED"), jobs[cancelled["job"]]
    retry = [j for j in jobs.values() if j["Comment"].startswith(f"rule_{CANCEL_RULE}") and j["JobID"] != cancelled["job"]]
    assert len(retry) == 1 and retry[0]["State"] == "COMPLETED" and int(retry[0]["JobID"]) > int(cancelled["job"])
    assert re.search(rf"SLURM-job '{cancelled['job']}' failed, SLURM status is: 'CANCELLED", slurm_run["out"])
    net = "surrogate/nets/d0"
    for name in ("model.pt", "history.json"):
        assert (local_run / net / name).read_bytes() == (slurm_run["work"] / "results" / "ci" / net / name).read_bytes()


def test_real_slurm_a_job_over_its_memory_is_killed_and_retried_with_more(slurm_run, local_run):
    jobs = sorted((j for j in _allocations(slurm_run["jobs"]) if j["Comment"].startswith(f"rule_{OOM_RULE}")),
                  key=lambda j: int(j["JobID"]))
    assert [j["State"] for j in jobs] == ["FAILED", "COMPLETED"], jobs
    assert _mb(jobs[0]["ReqMem"]) == OOM_MB and _mb(jobs[1]["ReqMem"]) == 2 * OOM_MB
    # the scheduler killed it (its log says so), and the executor reported it failed before the retry
    log = next((slurm_run["work"] / ".snakemake" / "slurm_logs").rglob(f"{jobs[0]['JobID']}.log"))
    assert "exceeded memory limit" in log.read_text()
    assert re.search(rf"SLURM-job '{jobs[0]['JobID']}' failed", slurm_run["out"])
    data = local_run / "surrogate" / "data"
    got = slurm_run["work"] / "results" / "ci" / "surrogate" / "data"
    files = sorted(p.relative_to(data) for p in data.rglob("*") if p.is_file() and p.parts[-2].startswith("d0"))
    assert files and all((data / f).read_bytes() == (got / f).read_bytes() for f in files)


@pytest.mark.parametrize("bad", ["account", "partition"])
def test_real_slurm_a_wrong_account_or_partition_fails_fast_with_its_error(slurm, bundle, tmp_path, bad):
    args = _slurm_args(slurm, **{bad: "nosuch"})
    t0 = time.monotonic()
    r = subprocess.run(["snakemake", "results/ci/maps/example.npy", "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path),
                        "--configfile", str(ROOT / "params" / "ci.yaml"), *args], env=slurm.env, capture_output=True,
                       text=True, timeout=180)
    out = r.stdout + r.stderr
    assert r.returncode != 0 and time.monotonic() - t0 < 120
    want = ("The given account nosuch appears to be invalid" if bad == "account"
            else "Invalid partition name specified")
    assert want in out, out[-3000:]
    assert not (tmp_path / "results" / "ci" / "maps" / "example.npy").exists()
    r = slurm.run("squeue", "-h", "-o", "%i")
    assert r.stdout.strip() == ""  # nothing left waiting in the queue


def test_real_slurm_down_stops_every_daemon_and_job(slurm):
    pids = dict(slurm.pids)
    assert pids and all(single_node._alive(p) for p in pids.values())
    # a job still running when the cluster goes down: cancelled, its processes gone with it
    jid = slurm.run("sbatch", "--parsable", "-A", slurm.account, "-t", "5", "--mem", "100", "--wrap",
                    "sleep 300", "-o", "/dev/null").stdout.strip()
    end = time.monotonic() + 60
    while slurm.run("squeue", "-h", "-j", jid, "-o", "%T").stdout.strip() != "RUNNING":
        assert time.monotonic() < end, "the sleep job never ran"
        time.sleep(0.5)
    single_node.down(slurm.root)
    assert not [n for n, p in pids.items() if single_node._alive(p)]
    assert not single_node.ETC_CONF.is_symlink() or Path(os.readlink(single_node.ETC_CONF)) != slurm.conf
    left = []
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            cmd = (proc / "cmdline").read_bytes()
        except OSError:
            continue
        try:
            environ = (proc / "environ").read_bytes()
        except OSError:
            environ = b""
        if (str(slurm.root).encode() in cmd + environ or cmd.startswith(b"sleep\0300")) \
                and single_node._alive(int(proc.name)):
            left.append(cmd.replace(b"\0", b" ").decode(errors="replace"))
    assert not left, left
