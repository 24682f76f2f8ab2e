#!/usr/bin/env python3
"""A real SLURM on this one machine, to try ``profiles/slurm`` before a cluster (and what the
``test_real_slurm_*`` tests run on).

    python profiles/slurm/single_node.py up /tmp/slurm      # prints the line to export, then returns
    export SLURM_CONF=/tmp/slurm/etc/slurm.conf
    snakemake --workflow-profile profiles/slurm --cores $(nproc) \
        --default-resources slurm_account=repro slurm_partition=repro
    python profiles/slurm/single_node.py down /tmp/slurm    # stops every daemon it started

Everything lives in the one folder it is given: a munge key, a MariaDB database for the accounting
(``sacct``: the jobs' recorded times), and the configuration, state and logs of slurmdbd, slurmctld
and slurmd. Two things stand at their standard places while it runs, because SLURM's clients look
there whatever the environment says: munged's socket (/run/munge; the machine's own munged is used
where one answers) and a link /etc/slurm/slurm.conf to the folder's (refused where another SLURM is
configured); ``down`` removes the link. One node (this machine's cores and
90% of its memory, memory a consumable: a job waits for what it asks), one partition, an account
every job must name (``AccountingStorageEnforce=associations``: a wrong account is refused at
``sbatch``), and a job over its ``--mem`` is killed by the scheduler (``OverMemoryKill``, polled
every second; its state is FAILED, its log says "exceeded memory limit"). No system service is
touched. Needs root (slurmd starts the jobs) and Debian's ``slurm-wlm``,
``slurmdbd``, ``munge`` and ``mariadb-server`` packages (``.ci/run`` installs them).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

PARTITION = "repro"
ACCOUNT = "repro"
CLUSTER = "repro"
MUNGE_SOCKET = Path("/run/munge/munge.socket.2")
ETC_CONF = Path("/etc/slurm/slurm.conf")
HEADER = "# written by profiles/slurm/single_node.py"
PROGRAMS = ("munge", "unmunge", "munged", "mungekey", "mariadb-install-db", "mariadbd", "slurmdbd", "slurmctld", "slurmd",
            "sbatch", "squeue", "sacct", "sacctmgr", "scontrol", "sinfo", "scancel")


class SlurmUnavailable(RuntimeError):
    """SLURM cannot start here (a program missing, not root, a daemon that did not come up); the
    message says which and how to fix it."""


def _which(name: str) -> str:
    for d in (*os.environ.get("PATH", "").split(os.pathsep), "/usr/sbin", "/usr/bin", "/sbin"):
        p = Path(d) / name
        if p.is_file() and os.access(p, os.X_OK):
            return str(p)
    raise SlurmUnavailable(f"{name} not found: install slurm-wlm, slurmdbd, munge and mariadb-server "
                           "(apt-get install slurm-wlm slurmdbd munge mariadb-server)")


def _free_ports(n: int) -> list[int]:
    """``n`` distinct free TCP ports on 127.0.0.1 (all held open until all are chosen)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _user() -> str:
    """The name of the user this runs as (its uid, not $USER: su keeps USER)."""
    import pwd

    return pwd.getpwuid(os.geteuid()).pw_name


def _munge_answers(prog: dict) -> bool:
    """Whether a munged at the standard socket encodes and decodes a credential."""
    if not MUNGE_SOCKET.exists():
        return False
    enc = subprocess.run([prog["munge"], "-n"], capture_output=True, timeout=10)
    return enc.returncode == 0 and subprocess.run([prog["unmunge"]], input=enc.stdout, capture_output=True,
                                                  timeout=10).returncode == 0


def _mem_mb() -> int:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemTotal:"):
            return int(line.split()[1]) // 1024
    raise SlurmUnavailable("cannot read MemTotal from /proc/meminfo")


@dataclass
class Cluster:
    """A running single-node SLURM: its folder, the environment its clients need
    (``SLURM_CONF``), the partition and the account jobs name, and the daemons' pids."""

    root: Path
    partition: str = PARTITION
    account: str = ACCOUNT
    cpus: int = 0
    mem_mb: int = 0
    pids: dict = field(default_factory=dict)
    linked: bool = False

    @property
    def conf(self) -> Path:
        return self.root / "etc" / "slurm.conf"

    @property
    def env(self) -> dict:
        """os.environ with SLURM_CONF pointing at this cluster (sbatch, squeue, sacct... read it)."""
        user = _user()
        return dict(os.environ, SLURM_CONF=str(self.conf), USER=user, LOGNAME=user)

    def run(self, *args: str, check: bool = True, timeout: float = 60) -> subprocess.CompletedProcess:
        """A SLURM client command against this cluster; its stdout and stderr as text."""
        return subprocess.run(list(args), env=self.env, capture_output=True, text=True, check=check, timeout=timeout)

    def node_state(self) -> str:
        r = self.run("sinfo", "-h", "-N", "-o", "%T", check=False, timeout=20)
        return r.stdout.strip() if r.returncode == 0 else ""

    def jobs(self, *fields: str, since: str = "now-1days") -> list[dict]:
        """Every job (and step) sacct recorded: a dict of ``fields`` for each line of
        ``sacct -a -P -S since -o FIELDS``."""
        r = self.run("sacct", "-a", "-P", "-n", "-S", since, "-o", ",".join(fields), timeout=30)
        return [dict(zip(fields, line.split("|"))) for line in r.stdout.splitlines() if line]

    def wait_idle(self, timeout: float = 300) -> None:
        """Until no job of this cluster is pending or running."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            r = self.run("squeue", "-h", "-o", "%i", check=False, timeout=20)
            if r.returncode == 0 and not r.stdout.strip():
                return
            time.sleep(1)
        raise TimeoutError(f"jobs still queued after {timeout} s: {r.stdout.split()}")


def _write(path: Path, text: str, mode: int = 0o644) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(mode)


def _configure(root: Path, cpus: int, mem_mb: int, ports: dict) -> None:
    host = socket.gethostname().split(".")[0]
    d = {k: root / k for k in ("etc", "munge", "db", "spool", "log", "run")}
    for p in d.values():
        p.mkdir(parents=True, exist_ok=True)
    (d["spool"] / "ctld").mkdir(exist_ok=True)
    (d["spool"] / "d").mkdir(exist_ok=True)
    d["munge"].chmod(0o700)
    _write(d["etc"] / "slurm.conf", f"""\
{HEADER}: one node, one partition, accounting in slurmdbd
ClusterName={CLUSTER}
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={ports['ctld']}
SlurmdPort={ports['d']}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation={d['spool'] / 'ctld'}
SlurmdSpoolDir={d['spool'] / 'd'}
SlurmctldPidFile={d['run'] / 'slurmctld.pid'}
SlurmdPidFile={d['run'] / 'slurmd.pid'}
SlurmctldLogFile={d['log'] / 'slurmctld.log'}
SlurmdLogFile={d['log'] / 'slurmd.log'}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
JobAcctGatherType=jobacct_gather/linux
JobAcctGatherFrequency=task=1
JobAcctGatherParams=OverMemoryKill
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=127.0.0.1
AccountingStoragePort={ports['dbd']}
AccountingStorageEnforce=associations
AccountingStoreFlags=job_comment
MinJobAge=600
KillWait=5
InactiveLimit=0
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
MessageTimeout=30
NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={mem_mb} State=UNKNOWN
PartitionName={PARTITION} Nodes={host} Default=YES MaxTime=INFINITE State=UP
""")
    _write(d["etc"] / "slurmdbd.conf", f"""\
AuthType=auth/munge
DbdHost={host}
DbdAddr=127.0.0.1
DbdPort={ports['dbd']}
SlurmUser=root
PidFile={d['run'] / 'slurmdbd.pid'}
LogFile={d['log'] / 'slurmdbd.log'}
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort={ports['db']}
StorageUser=root
StorageLoc=slurm_acct_db
""", mode=0o600)


def _spawn(cluster: Cluster, name: str, args: list[str], log: Path) -> None:
    with open(log, "ab") as out:
        p = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             env=cluster.env, start_new_session=True)
    cluster.pids[name] = p.pid
    _save(cluster)


def _link_conf(cluster: Cluster) -> None:
    """/etc/slurm/slurm.conf -> this folder's: the executor's job step (snakemake-executor-plugin-
    slurm-jobstep 0.6.1) drops SLURM_CONF from the environment of the ``srun`` it starts inside each
    job, so that srun reads the standard place. Refused where a slurm.conf of another SLURM is there;
    a link left by a cluster that is no longer running is replaced."""
    if ETC_CONF.is_symlink():
        target = Path(os.readlink(ETC_CONF))
        if target.exists() and not target.read_text(errors="replace").startswith(HEADER):
            raise SlurmUnavailable(f"{ETC_CONF} links to {target}, a SLURM configured already; run the profile on it, "
                                   "or move the link away to try the single-node cluster")
        if not target.exists() and not (target.name == "slurm.conf" and target.parent.name == "etc"):
            raise SlurmUnavailable(f"{ETC_CONF} links to {target}, which is missing: remove the link first")
        state = target.parent.parent / "state.json"
        running = state.exists() and any(_alive(p) for p in json.loads(state.read_text())["pids"].values())
        if target != cluster.conf and running:
            raise SlurmUnavailable(f"{ETC_CONF} is another running single-node cluster's ({target}): stop it first "
                                   f"(single_node.py down {target.parent.parent})")
        ETC_CONF.unlink()
    elif ETC_CONF.exists():
        raise SlurmUnavailable(f"{ETC_CONF} exists: this machine has a SLURM configured already; run the profile "
                               "on it, or move that file away to try the single-node cluster")
    ETC_CONF.parent.mkdir(parents=True, exist_ok=True)
    ETC_CONF.symlink_to(cluster.conf)
    cluster.linked = True
    _save(cluster)


def _save(cluster: Cluster) -> None:
    state = {"pids": cluster.pids, "partition": cluster.partition, "account": cluster.account,
             "cpus": cluster.cpus, "mem_mb": cluster.mem_mb, "linked": cluster.linked}
    tmp = cluster.root / "state.json.tmp"
    tmp.write_text(json.dumps(state))
    tmp.replace(cluster.root / "state.json")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie child of ours counts as gone
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def _wait(what: str, ok, timeout: float, cluster: Cluster, name: str | None = None, log: Path | None = None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            if ok():
                return
        except (OSError, subprocess.SubprocessError):
            pass  # not answering yet
        if name and not _alive(cluster.pids[name]):
            break
        time.sleep(0.25)
    died = bool(name) and not _alive(cluster.pids[name])
    tail = ""
    if log and log.exists():
        tail = " | ".join(log.read_text(errors="replace").strip().splitlines()[-3:])
    raise SlurmUnavailable(f"{what} " + ("exited" if died else f"did not come up within {timeout:.0f} s") + (f" ({log}: {tail})" if tail else ""))


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def up(root: str | Path) -> Cluster:
    """Start munge, MariaDB, slurmdbd, slurmctld and slurmd in ``root`` (created; must hold no
    running cluster), register the cluster, its account and this user in it, and wait until
    ``sinfo`` shows the node idle. Returns the Cluster; :func:`down` stops it. Raises
    SlurmUnavailable (and stops what it started) when any of it cannot start here."""
    root = Path(root).resolve()
    if (root / "state.json").exists() and any(_alive(p) for p in json.loads((root / "state.json").read_text())["pids"].values()):
        raise SlurmUnavailable(f"{root} already holds a running cluster: stop it with `single_node.py down {root}`")
    if os.geteuid() != 0:
        raise SlurmUnavailable("a single-node SLURM needs root here (slurmd starts the jobs as their users)")
    prog = {name: _which(name) for name in PROGRAMS}
    root.mkdir(parents=True, exist_ok=True)
    cluster = Cluster(root=root, cpus=len(os.sched_getaffinity(0)), mem_mb=int(_mem_mb() * 0.9))
    ports = dict(zip(("ctld", "d", "dbd", "db"), _free_ports(4)))
    _configure(root, cluster.cpus, cluster.mem_mb, ports)
    log = root / "log"
    try:
        _link_conf(cluster)
        # SLURM's clients (sacctmgr's connection to slurmdbd among them) ask munge at its standard
        # socket whatever AuthInfo says: use the machine's munged where one answers there, else
        # start one there with a key of this folder
        if not _munge_answers(prog):
            key = root / "munge" / "munge.key"
            if not key.exists():
                subprocess.run([prog["mungekey"], "--create", f"--keyfile={key}"], check=True, capture_output=True)
            key.chmod(0o400)
            MUNGE_SOCKET.parent.mkdir(parents=True, exist_ok=True)
            _spawn(cluster, "munged", [prog["munged"], "-F", "--force", f"--key-file={key}",
                                       f"--socket={MUNGE_SOCKET}", f"--pid-file={root / 'run' / 'munged.pid'}",
                                       f"--log-file={log / 'munged.log'}", f"--seed-file={root / 'munge' / 'munged.seed'}"],
                   log / "munged.out")
            _wait("munged", lambda: _munge_answers(prog), 30, cluster, "munged", log / "munged.log")

        db = root / "db"
        if not (db / "mysql").exists():
            r = subprocess.run([prog["mariadb-install-db"], f"--datadir={db}", "--user=root",
                                "--auth-root-authentication-method=normal", "--skip-test-db"],
                               capture_output=True, text=True)
            if r.returncode != 0:
                tail = " | ".join((r.stdout + r.stderr).strip().splitlines()[-3:])
                raise SlurmUnavailable(f"mariadb-install-db failed: {tail}")
        _spawn(cluster, "mariadbd", [prog["mariadbd"], "--no-defaults", f"--datadir={db}", "--user=root",
                                     f"--socket={root / 'run' / 'mysql.sock'}", f"--port={ports['db']}",
                                     "--bind-address=127.0.0.1", f"--pid-file={root / 'run' / 'mariadbd.pid'}",
                                     f"--log-error={log / 'mariadb.log'}", "--skip-grant-tables",
                                     "--innodb-buffer-pool-size=128M", "--innodb-lock-wait-timeout=900", "--skip-log-bin"], log / "mariadbd.out")
        _wait("MariaDB", lambda: _port_open(ports["db"]), 60, cluster, "mariadbd", log / "mariadb.log")

        # slurmdbd reads slurmdbd.conf beside SLURM_CONF
        _spawn(cluster, "slurmdbd", [prog["slurmdbd"], "-D"], log / "slurmdbd.out")
        _wait("slurmdbd", lambda: _port_open(ports["dbd"]), 90, cluster, "slurmdbd", log / "slurmdbd.log")
        for args in (("add", "cluster", CLUSTER), ("add", "account", cluster.account, "Description=single node",
                                                    "Organization=repro"),
                     ("add", "user", _user(), f"Account={cluster.account}",
                      f"DefaultAccount={cluster.account}")):
            r = cluster.run("sacctmgr", "-i", *args, check=False)
            if r.returncode != 0 and "already exists" not in (r.stdout + r.stderr).lower() \
                    and "nothing new added" not in (r.stdout + r.stderr).lower():
                raise SlurmUnavailable(f"sacctmgr {' '.join(args)} failed: {(r.stdout + r.stderr).strip()}")

        _spawn(cluster, "slurmctld", [prog["slurmctld"], "-D", "-i", "-f", str(cluster.conf)], log / "slurmctld.out")
        _wait("slurmctld", lambda: cluster.run("scontrol", "ping", check=False, timeout=20).stdout.count("UP") > 0,
              90, cluster, "slurmctld", log / "slurmctld.log")
        _spawn(cluster, "slurmd", [prog["slurmd"], "-D", "-f", str(cluster.conf)], log / "slurmd.out")
        _wait("the node (sinfo: idle)", lambda: cluster.node_state() == "idle", 90, cluster, "slurmd",
              log / "slurmd.log")
    except (OSError, subprocess.SubprocessError) as e:
        down(root)
        raise SlurmUnavailable(f"a SLURM daemon could not start here: {e}") from e
    except BaseException:
        down(root)
        raise
    return cluster


def down(root: str | Path, timeout: float = 30) -> list[str]:
    """Stop every daemon ``up`` started in ``root`` and wait until each has exited: jobs still
    running are cancelled first (and their processes killed, should they outlive slurmd), then
    slurmd, slurmctld, slurmdbd, MariaDB and munged (when it started it) in turn, whatever fails on
    the way; the link at /etc/slurm/slurm.conf is removed. Returns the names of the daemons that had
    to be killed."""
    root = Path(root).resolve()
    state_file = root / "state.json"
    if not state_file.exists():
        return []
    state = json.loads(state_file.read_text())
    pids = state["pids"]
    env = dict(os.environ, SLURM_CONF=str(root / "etc" / "slurm.conf"))
    if "slurmctld" in pids and _alive(pids["slurmctld"]):
        try:
            subprocess.run(["scancel", "--full", "-u", _user()], env=env, capture_output=True, timeout=30)
            end = time.monotonic() + 20  # KillWait is 5 s
            while time.monotonic() < end:
                r = subprocess.run(["squeue", "-h", "-o", "%i"], env=env, capture_output=True, text=True, timeout=20)
                if r.returncode != 0 or not r.stdout.strip():
                    break
                time.sleep(0.5)
        except (OSError, subprocess.SubprocessError):
            pass  # a controller that does not answer: its jobs' processes are killed below
    killed = []
    for name in ("slurmd", "slurmctld", "slurmdbd", "mariadbd", "munged"):
        pid = pids.get(name)
        if pid is None or not _alive(pid):
            continue
        try:
            os.killpg(pid, signal.SIGTERM)
            end = time.monotonic() + timeout
            while _alive(pid) and time.monotonic() < end:
                time.sleep(0.1)
                _reap(pid)
            if _alive(pid):
                os.killpg(pid, signal.SIGKILL)
                killed.append(name)
        except (ProcessLookupError, PermissionError):
            pass
        _reap(pid)
    _kill_jobs(root)
    if state.get("linked") and ETC_CONF.is_symlink() and Path(os.readlink(ETC_CONF)) == root / "etc" / "slurm.conf":
        ETC_CONF.unlink()
    state_file.unlink()
    return killed


def _reap(pid: int) -> None:
    try:
        os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        pass


def _kill_jobs(root: Path) -> None:
    """SIGKILL every process of a job of this cluster still there (slurmstepd, which renames itself
    ``slurmstepd: [1.batch]``, and the job's tasks: their environment names this cluster's
    slurm.conf and a SLURM_JOB_ID), until none is left."""
    conf = f"SLURM_CONF={root / 'etc' / 'slurm.conf'}".encode()
    me = os.getpid()
    for _ in range(5):
        found = False
        for proc in Path("/proc").glob("[0-9]*"):
            pid = int(proc.name)
            if pid == me:
                continue
            try:
                comm = (proc / "comm").read_bytes().strip()
                environ = (proc / "environ").read_bytes().split(b"\0")
            except OSError:
                continue
            ours = conf in environ
            if ours and (comm.startswith(b"slurmstepd") or any(v.startswith(b"SLURM_JOB_ID=") for v in environ)) \
                    and _alive(pid):
                found = True
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        if not found:
            return
        time.sleep(0.5)


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("up", "down"):
        print("usage: single_node.py up|down FOLDER", file=sys.stderr)
        return 2
    try:
        if argv[0] == "up":
            c = up(argv[1])
            print(f"export SLURM_CONF={c.conf}   # node: {c.cpus} CPUs, {c.mem_mb} MB; "
                  f"partition {c.partition}, account {c.account}")
        else:
            down(argv[1])
    except SlurmUnavailable as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
