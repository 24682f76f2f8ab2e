"""The whole DAG on params/ci.yaml, in temporary directories: every report and the claims table;
the same results bytes from a second checkout whose run is killed three times and resumed; and the
config schema."""

import html
import json
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from repro.analyses import REGISTRY, method_label
from repro.analyses.reporting import PLOTLY_JS, results_digest

ROOT = Path(__file__).resolve().parents[1]
ANALYSES = [a.name for a in REGISTRY.values() if a.in_all]  # the reports of the default target

needs_snakemake = pytest.mark.skipif(shutil.which("snakemake") is None, reason="snakemake not installed")


def snakemake_cmd(snakefile: Path, workdir: Path, *extra: str) -> list[str]:
    return ["snakemake", "-s", str(snakefile), "-d", str(workdir), "--configfile",
            str(snakefile.parent / "params" / "ci.yaml"), "-j2", "--quiet", *extra]


@pytest.fixture(scope="module")
def ci_run(tmp_path_factory):
    """One uninterrupted run of the default target on the ci profile; its results digest is taken
    before anything else runs in that folder."""
    work = tmp_path_factory.mktemp("ci_a")
    r = subprocess.run(snakemake_cmd(ROOT / "Snakefile", work), capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    return work, results_digest(work / "results" / "ci")


@needs_snakemake
def test_dag_renders_every_report_on_the_ci_profile(ci_run):
    tmp_path, digest = ci_run
    reports = tmp_path / "results" / "ci" / "reports"
    for name in ANALYSES:
        page = (reports / f"{name}.html").read_text()
        assert "profile **ci**" not in page  # rendered markdown, not source
        assert re.search(r"profile <strong>ci</strong>", page), name  # the stamp
        assert "Traceback" not in page
    index = (reports / "index.html").read_text()
    for name in ANALYSES:
        assert f'href="{name}.html"' in index
    assert "profile <b>ci</b>" in index
    rows = re.findall(r"<tr class=([\w-]+)[ >]", index)
    assert len(rows) >= 18 and "reproduced" in rows and "not-yet" not in rows  # every analysis ran
    # the surrogate's and the geometry's claims are in (the timing row from its own file); the
    # networks joined the study's plots
    for cid in ("surrogate-dplus", "surrogate-example", "timing", "geometry"):
        row = re.search(rf"<tr class=([\w-]+) id={cid}>", index)
        assert row and row.group(1) != "not-yet", cid
    assert html.escape(method_label("surrogate:dplus")) in (reports / "study.html").read_text()
    # every report rendered at one commit, offline (nothing from a CDN), with the shared plotly.js
    stamps = {json.loads((tmp_path / "results" / "ci" / "claims" / f"{name}.stamp.json").read_text())["commit"]
              for name in ANALYSES}
    assert len(stamps) == 1, stamps
    for name in ANALYSES + ["index"]:
        assert not re.search(r"<script[^>]+src=\"https?:", (reports / f"{name}.html").read_text()), name
    assert (reports / PLOTLY_JS).stat().st_size > 1_000_000
    # the index prints the digest of the results files it was made from
    assert digest["digest"] in index and digest["n_files"] > 30
    # the committed default reports are not touched by a CI-profile run
    assert not (tmp_path / "reports").exists()
    # claims files are JSON lists with the expected fields; measured times live in their own file
    for name in ANALYSES:
        claims = json.loads((tmp_path / "results" / "ci" / "claims" / f"{name}.json").read_text())
        assert claims and all({"claim", "paper", "reproduced", "status", "report"} <= set(c) for c in claims)
        assert not any(c.get("varies") for c in claims)
    timing = json.loads((tmp_path / "results" / "ci" / "claims" / "surrogate.varying.json").read_text())
    assert [c["id"] for c in timing] == ["timing"]
    # what varies from run to run is apart from the results: no timing column in the study's tables
    import pandas as pd

    summary = pd.read_parquet(tmp_path / "results" / "ci" / "study" / "street" / "summary_0.parquet")
    assert not {"run_s", "build_s"} & set(summary)
    hist = json.loads((tmp_path / "results" / "ci" / "surrogate" / "nets" / "d0" / "history.json").read_text())
    assert not any(k.endswith("_s") for r in hist["history"] for k in r)
    assert hist["setup"]["torch_threads"] == 1 and hist["environment"]["torch_threads"] == 1
    # the calibration is its own target; once run, its inferred scale joins the claims table
    assert "inferred from the synthetic maps: crop_px" not in index
    cmd = snakemake_cmd(ROOT / "Snakefile", tmp_path)
    for target in ("calibration", "all"):
        r = subprocess.run([cmd[0], target] + cmd[1:], capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert (reports / "calibration.html").exists()
    index = (reports / "index.html").read_text()
    assert "inferred from the synthetic maps: crop_px" in index and 'href="calibration.html"' in index


# --------------------------------------------------------------------------------------------
# Repeatability and interruption
# --------------------------------------------------------------------------------------------


def _clone(dest: Path) -> Path:
    """A second checkout: the tracked and untracked-but-not-ignored files, copied (with their
    modification times, and numba's compiled kernels, which are keyed by them: the second run
    would otherwise spend minutes compiling again)."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    cached = [p.relative_to(ROOT).as_posix() for p in (ROOT / "src").rglob("__pycache__/*.nb[ic]")]
    for rel in filter(None, files + cached):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


def _processes() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, command line) of every process."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        ppid = int(stat[stat.rindex(")") + 2 :].split()[1])
        out[int(d.name)] = (ppid, cmd)
    return out


def _descendants(root: int, procs) -> list[int]:
    kids, todo = [], [root]
    while todo:
        p = todo.pop()
        for pid, (ppid, _) in procs.items():
            if ppid == p:
                kids.append(pid)
                todo.append(pid)
    return kids


def _kill_tree(proc: subprocess.Popen) -> None:
    """SIGKILL snakemake and every process under it at once (a crash, an OOM kill, a lost node)."""
    procs = _processes()
    for pid in [proc.pid] + _descendants(proc.pid, procs):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.wait(timeout=30)


def _run_until(cmd, env, job: str, ready, min_age: float = 0.0, timeout: float = 600) -> str:
    """Start ``cmd``; kill the whole tree once a job whose command line contains ``job`` has run
    ``min_age`` seconds and ``ready()`` holds (``min_age`` 0: as soon as ``ready()`` holds, which
    then tells from the job's files that it is midway). Returns what was running then."""
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    seen = {}
    try:
        while time.monotonic() - t0 < timeout:
            if proc.poll() is not None:
                raise AssertionError(f"the DAG finished before a {job!r} job could be interrupted")
            if not min_age:  # the files on disk tell: a scan of /proc is slower than a dataset chunk or
                if ready():  # an epoch on the ci profile, and the window between two would close
                    _kill_tree(proc)
                    return f"a {job!r} job (killed as soon as its files showed it midway)"
                time.sleep(0.005)
                continue
            procs = _processes()
            now = time.monotonic()
            running = [p for p in _descendants(proc.pid, procs) if job in procs[p][1] and "python" in procs[p][1]]
            for p in running:
                seen.setdefault(p, now)
            running = [procs[p][1] for p in running if now - seen[p] >= min_age]
            if running and ready():
                _kill_tree(proc)
                return running[0]
            time.sleep(0.05)
        raise AssertionError(f"no {job!r} job within {timeout} s")
    finally:
        if proc.poll() is None:
            _kill_tree(proc)


@needs_snakemake
def test_killed_three_times_and_resumed_gives_the_same_results_as_one_run(ci_run, tmp_path):
    """A second checkout runs the ci profile; SIGKILL hits the whole process tree during dataset
    generation (a chunk written, more to come), during training (a checkpoint written, epochs to
    go) and during the study batches; each time ``snakemake --unlock`` and ``-j2
    --rerun-incomplete`` resume. The results files are byte-identical to the uninterrupted run's
    (a separate folder and checkout: nothing depends on the path either)."""
    _, digest_a = ci_run
    clone = _clone(tmp_path / "clone")
    work = tmp_path / "work"
    work.mkdir()
    env = dict(os.environ, PYTHONPATH=str(clone / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = snakemake_cmd(clone / "Snakefile", work)
    res = work / "results" / "ci"

    def chunks_written():
        for m in (res / "surrogate" / "data").glob("*/manifest.json"):
            try:
                man = json.loads(m.read_text())
            except (OSError, ValueError):
                continue
            if man.get("kind") != "view" and 0 < len(man.get("chunks", [])) and not man.get("complete"):
                return True
        return False

    def checkpoint_written():
        return any(not (c.parent / "model.pt").exists() for c in (res / "surrogate" / "nets").glob("*/checkpoint.pt"))

    # the datasets come first: their jobs have no inputs and take about a second on the ci profile,
    # so a run killed elsewhere first would often find them done already
    killed = [_run_until(cmd, env, "repro surrogate data", chunks_written)]
    # training second and on its own (--until: the data and the nets, nothing beside them): run
    # beside the study batches, the ci profile's short training could finish while a batch ages
    # and leave the third run no training to interrupt
    for extra, job, ready, age in ((["--until", "surrogate_train"], "repro surrogate train", checkpoint_written, 0.0),
                                   ([], "repro study batch", lambda: True, 2.0)):
        subprocess.run(cmd + ["--unlock"], env=env, check=True, capture_output=True, timeout=120)
        killed.append(_run_until(cmd + ["--rerun-incomplete"] + extra, env, job, ready, min_age=age))
    subprocess.run(cmd + ["--unlock"], env=env, check=True, capture_output=True, timeout=120)
    r = subprocess.run(cmd + ["--rerun-incomplete"], env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    digest_b = results_digest(res)
    differ = sorted(set(digest_a["files"].items()) ^ set(digest_b["files"].items()))
    assert not differ, f"results differ after kills during {killed}: {differ[:10]}"
    assert digest_b["digest"] == digest_a["digest"]
    assert digest_b["digest"] in (res / "reports" / "index.html").read_text()


# --------------------------------------------------------------------------------------------
# The config schema
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("profile", ["default", "ci", "paper"])
def test_profiles_match_the_schema(profile):
    import yaml
    from snakemake.utils import update_config, validate

    config = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())
    update_config(config, yaml.safe_load((ROOT / "params" / f"{profile}.yaml").read_text()))
    validate(config, str(ROOT / "schemas" / "config.schema.yaml"))


@pytest.mark.parametrize("override, key", [
    ("surrogate:\n  train:\n    epochs: two\n", "two"),     # mistyped
    ("threds: 2\n", "threds"),                              # misspelt at the top
    ("notebooks:\n  bounds:\n    milp_time_limit: -1\n", "-1"),  # out of range
])
def test_the_schema_names_the_bad_key(override, key):
    import yaml
    from snakemake.exceptions import WorkflowError
    from snakemake.utils import update_config, validate

    config = yaml.safe_load((ROOT / "params" / "default.yaml").read_text())
    update_config(config, yaml.safe_load(override))
    with pytest.raises(WorkflowError) as err:
        validate(config, str(ROOT / "schemas" / "config.schema.yaml"))
    assert key in str(err.value) + str(err.value.__cause__ or "") + "".join(map(str, getattr(err.value, "args", ())))


@needs_snakemake
def test_a_bad_profile_fails_at_parse_time_naming_the_key(tmp_path):
    override, key = "study:\n  n_map: 3\n", "n_map"  # misspelt
    bad = tmp_path / "bad.yaml"
    bad.write_text(override)
    r = subprocess.run(["snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path), "-n", "--configfile",
                        str(ROOT / "params" / "ci.yaml"), str(bad)], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    out = r.stdout + r.stderr
    assert "Error validating config" in out and f"'{key}'" in out, out[-1500:]
    assert not (tmp_path / "results").exists()  # nothing ran


@needs_snakemake
def test_the_heavier_training_target_and_its_models_when_they_exist(tmp_path):
    """`surrogate_full` (not part of `all`) trains the three networks with early stopping in their
    own folder; once its three models exist, the network study (and the reports, through the same
    surrogate_models()) use them; until then the default run's (dry runs)."""
    def dry(*targets):
        r = subprocess.run(["snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path), "-n", "-p",
                            "--configfile", str(ROOT / "params" / "ci.yaml"), "--", *targets],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        return r.stdout + r.stderr

    out = dry("surrogate_full")
    runs = [r for r in re.findall(r"repro surrogate train (.*?) >", out) if "/full/" in r]
    assert len(runs) == 3 and all("--patience 1" in r and "--epochs 2" in r for r in runs)
    assert {re.search(r"--out (\S+)", r).group(1) for r in runs} == {f"results/ci/surrogate/full/{ds}"
                                                                    for ds in ("d0", "deps", "dplus")}
    assert "surrogate_full_train" not in dry()  # not part of the default target
    study = "results/ci/study/street/surrogate_summary_0.parquet"
    assert "d0=results/ci/surrogate/nets/d0/model.pt" in dry(study)
    for ds in ("d0", "deps"):
        (tmp_path / "results/ci/surrogate/full" / ds).mkdir(parents=True)
        (tmp_path / "results/ci/surrogate/full" / ds / "model.pt").write_bytes(b"")
    assert "d0=results/ci/surrogate/nets/d0/model.pt" in dry(study)  # two of three: still the default run's
    (tmp_path / "results/ci/surrogate/full/dplus").mkdir(parents=True)
    (tmp_path / "results/ci/surrogate/full/dplus/model.pt").write_bytes(b"")
    out = dry(study)
    assert all(f"{ds}=results/ci/surrogate/full/{ds}/model.pt" in out for ds in ("d0", "deps", "dplus"))
