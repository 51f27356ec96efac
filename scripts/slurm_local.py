"""A single-node SLURM on this (Debian) machine, for testing the cluster path.

    python scripts/slurm_local.py up               # install if needed; munged, slurmctld, slurmd
    python scripts/slurm_local.py up --accounting  # and slurmdbd over a local MariaDB (sacct)
    python scripts/slurm_local.py status           # the daemons, sinfo, the SLURM_CONF to export
    python scripts/slurm_local.py down             # stop what `up` started, by PID

Everything it writes (slurm.conf, the munge key and socket, pid files, logs, spool and
state) lives in one directory, ``--dir`` (default ``$TORCHSOFT_SLURM_DIR`` or
``/tmp/torchsoft-slurm``); the system's /etc/slurm and /etc/munge are left alone, and no
systemd is needed. The SLURM commands find this cluster through ``SLURM_CONF``:

    export SLURM_CONF=/tmp/torchsoft-slurm/slurm.conf

`up` must run as root (apt-get; the daemons run as root). The node is described by
``slurmd -C`` (its CPUs and memory); one partition, ``debug``, holds it, with a MaxTime of
``--max-time`` minutes. Jobs are not bound to CPUs (task/none), like many small clusters,
so a job's thread count is its own business (scripts/evolve.py reads SLURM_CPUS_PER_TASK).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

DEFAULT_DIR = Path(os.environ.get("TORCHSOFT_SLURM_DIR", "/tmp/torchsoft-slurm"))
PACKAGES = ["slurm-wlm", "munge"]
ACCOUNTING_PACKAGES = ["slurmdbd", "mariadb-server"]
PARTITION = "debug"
# the daemons, in start order; `down` stops them in reverse
DAEMONS = ("mysqld", "munged", "slurmdbd", "slurmctld", "slurmd")


class BringUpError(RuntimeError):
    """A step of `up` failed; the message is one line naming the step and the log."""


def paths(root: Path) -> dict[str, Path]:
    return {"conf": root / "slurm.conf", "dbd_conf": root / "slurmdbd.conf",
            "key": root / "munge" / "munge.key", "socket": root / "munge" / "munge.socket",
            "log": root / "log", "run": root / "run", "spool": root / "spool",
            "mysql": root / "mysql"}


def pid_file(root: Path, daemon: str) -> Path:
    return root / "run" / f"{daemon}.pid"


def running(root: Path, daemon: str) -> int | None:
    """The PID of ``daemon`` from its pid file, when that process is alive."""
    try:
        pid = int(pid_file(root, daemon).read_text().split()[0])
        os.kill(pid, 0)
    except (OSError, ValueError, IndexError):
        return None
    return pid


def install(packages: list[str]) -> None:
    missing = [p for p in packages if subprocess.run(
        ["dpkg-query", "-W", "-f=${Status}", p], capture_output=True, text=True
    ).stdout.strip() != "install ok installed"]
    if not missing:
        return
    if os.geteuid() != 0 or not shutil.which("apt-get"):
        raise BringUpError(f"packages {', '.join(missing)} are missing; install them as root "
                           f"(apt-get install {' '.join(missing)})")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    print(f"slurm_local: apt-get install {' '.join(missing)}", flush=True)
    cmd = ["apt-get", "install", "-y", "-q", "--no-install-recommends", *missing]
    if subprocess.run(cmd, env=env, capture_output=True).returncode != 0:
        subprocess.run(["apt-get", "update", "-q"], env=env, capture_output=True)
        res = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if res.returncode != 0:
            tail = (res.stderr.strip().splitlines() or ["?"])[-1]
            raise BringUpError(f"apt-get install {' '.join(missing)} failed: {tail}")


def node_line() -> tuple[str, dict[str, str]]:
    """``slurmd -C``'s NodeName line (this machine's CPUs, sockets, memory) and its fields."""
    out = subprocess.run(["slurmd", "-C"], capture_output=True, text=True, check=True).stdout
    line = next(x for x in out.splitlines() if x.startswith("NodeName="))
    return line, dict(f.split("=", 1) for f in line.split())


def slurm_conf(root: Path, max_time: int, accounting: bool) -> str:
    p = paths(root)
    line, fields = node_line()
    # leave the OS a little memory, so that a job's --mem can be checked against it
    line = line.replace(f"RealMemory={fields['RealMemory']}",
                        f"RealMemory={int(fields['RealMemory']) * 9 // 10}")
    host = fields["NodeName"]
    storage = (f"AccountingStorageType=accounting_storage/slurmdbd\n"
               f"AccountingStorageHost={host}\nAccountingStoragePort=6819\n"
               # the munge socket for slurmdbd connections (default: the system's)
               f"AccountingStoragePass={p['socket']}\n"
               "JobAcctGatherType=jobacct_gather/linux\n" if accounting else
               "AccountingStorageType=accounting_storage/none\n"
               "JobAcctGatherType=jobacct_gather/none\n")
    return f"""# written by scripts/slurm_local.py up; a single-node test cluster
ClusterName=torchsoft
SlurmctldHost={host}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket={p['socket']}
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation={p['spool']}/ctld
SlurmdSpoolDir={p['spool']}/d
SlurmctldPidFile={pid_file(root, 'slurmctld')}
SlurmdPidFile={pid_file(root, 'slurmd')}
SlurmctldLogFile={p['log']}/slurmctld.log
SlurmdLogFile={p['log']}/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
{storage}SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=300
KillWait=30
Waittime=0
{line}
PartitionName={PARTITION} Nodes={host} Default=YES MaxTime={max_time} State=UP
"""


def write_munge_key(key: Path) -> None:
    key.parent.mkdir(parents=True, exist_ok=True)
    os.chmod(key.parent, 0o700)
    if not key.exists():
        key.write_bytes(os.urandom(1024))
    os.chmod(key, 0o400)


def wait_for(check, what: str, log: Path, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if check():
            return
        time.sleep(0.5)
    raise BringUpError(f"{what} did not come up within {timeout:.0f} s; see {log}")


def start_munged(root: Path) -> None:
    p = paths(root)
    write_munge_key(p["key"])
    if running(root, "munged"):
        return
    log = p["log"] / "munged.log"
    subprocess.run(["munged", "--force", f"--key-file={p['key']}", f"--socket={p['socket']}",
                    f"--pid-file={pid_file(root, 'munged')}", f"--log-file={log}",
                    f"--seed-file={p['key'].parent / 'munged.seed'}"],
                   check=False, capture_output=True)
    wait_for(lambda: running(root, "munged") and p["socket"].exists(), "munged", log)


def start_mysql(root: Path) -> None:
    """A private MariaDB (socket and data in the state directory) for slurmdbd."""
    p = paths(root)
    if running(root, "mysqld"):
        return
    data, sock, log = p["mysql"] / "data", p["mysql"] / "mysqld.sock", p["log"] / "mysqld.log"
    if not data.exists():
        data.mkdir(parents=True)
        subprocess.run(["mariadb-install-db", "--user=root", f"--datadir={data}",
                        "--auth-root-authentication-method=socket"],
                       check=True, capture_output=True)
    subprocess.Popen(["mariadbd", "--user=root", f"--datadir={data}", f"--socket={sock}",
                      "--skip-networking=0", "--bind-address=127.0.0.1", "--port=3307",
                      f"--pid-file={pid_file(root, 'mysqld')}", f"--log-error={log}"],
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    wait_for(lambda: sock.exists() and running(root, "mysqld"), "mariadbd", log)
    sql = ("CREATE DATABASE IF NOT EXISTS slurm_acct_db; "
           "CREATE USER IF NOT EXISTS 'slurm'@'127.0.0.1' IDENTIFIED BY 'slurm'; "
           "GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1'; FLUSH PRIVILEGES;")
    subprocess.run(["mariadb", f"--socket={sock}", "-e", sql], check=True, capture_output=True)


def start_slurmdbd(root: Path) -> None:
    p = paths(root)
    host = socket.gethostname()
    p["dbd_conf"].write_text(f"""# written by scripts/slurm_local.py up --accounting
AuthType=auth/munge
AuthInfo=socket={p['socket']}
DbdHost={host}
DbdPort=6819
SlurmUser=root
PidFile={pid_file(root, 'slurmdbd')}
LogFile={p['log']}/slurmdbd.log
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StorageLoc=slurm_acct_db
StorageUser=slurm
StoragePass=slurm
StoragePort=3307
""")
    os.chmod(p["dbd_conf"], 0o600)
    if not running(root, "slurmdbd"):
        # slurmdbd reads the slurmdbd.conf next to $SLURM_CONF (it has no -f)
        subprocess.run(["slurmdbd"], check=False, capture_output=True,
                       env={**os.environ, "SLURM_CONF": str(p["conf"])})
        wait_for(lambda: running(root, "slurmdbd"), "slurmdbd", p["log"] / "slurmdbd.log")
    env = {**os.environ, "SLURM_CONF": str(p["conf"])}
    # the cluster must be known to the database before slurmctld registers
    for _ in range(20):
        res = subprocess.run(["sacctmgr", "-i", "add", "cluster", "torchsoft"], env=env,
                             capture_output=True, text=True)
        if res.returncode == 0 or "already exists" in res.stdout + res.stderr:
            return
        time.sleep(1)
    raise BringUpError(f"sacctmgr add cluster failed: {res.stderr.strip() or res.stdout.strip()}")


def sinfo_ok(root: Path) -> bool:
    env = {**os.environ, "SLURM_CONF": str(paths(root)["conf"])}
    res = subprocess.run(["sinfo", "-h", "-o", "%T"], env=env, capture_output=True, text=True)
    return res.returncode == 0 and res.stdout.strip() in ("idle", "mixed", "allocated")


def up(root: Path, max_time: int, accounting: bool) -> None:
    if os.geteuid() != 0:
        raise BringUpError("up: run as root (it installs packages and starts the daemons as "
                           "root)")
    install(PACKAGES + (ACCOUNTING_PACKAGES if accounting else []))
    p = paths(root)
    for d in ("log", "run", "spool"):
        p[d].mkdir(parents=True, exist_ok=True)
    (p["spool"] / "ctld").mkdir(exist_ok=True)
    (p["spool"] / "d").mkdir(exist_ok=True)
    start = time.monotonic()
    p["conf"].write_text(slurm_conf(root, max_time, accounting))
    start_munged(root)
    if accounting:
        start_mysql(root)
        start_slurmdbd(root)
    env = {**os.environ, "SLURM_CONF": str(p["conf"])}
    if not running(root, "slurmctld"):
        # -c: a clean start (no jobs from an earlier `up` in this directory)
        subprocess.run(["slurmctld", "-c", "-f", str(p["conf"])], env=env, check=False,
                       capture_output=True)
        wait_for(lambda: running(root, "slurmctld"), "slurmctld", p["log"] / "slurmctld.log")
    if not running(root, "slurmd"):
        subprocess.run(["slurmd", "-f", str(p["conf"])], env=env, check=False,
                       capture_output=True)
        wait_for(lambda: running(root, "slurmd"), "slurmd", p["log"] / "slurmd.log")
    wait_for(lambda: sinfo_ok(root), "the node (sinfo idle)", p["log"] / "slurmd.log", 60)
    print(f"slurm_local: up in {time.monotonic() - start:.0f} s "
          f"({'with' if accounting else 'without'} accounting); export SLURM_CONF={p['conf']}")


def down(root: Path) -> None:
    """Stop every daemon `up` started in ``root``, by the PID in its pid file."""
    for daemon in reversed(DAEMONS):
        pid = running(root, daemon)
        if pid is None:
            continue
        os.kill(pid, signal.SIGTERM)
        end = time.monotonic() + 20
        while time.monotonic() < end and running(root, daemon) == pid:
            time.sleep(0.2)
        if running(root, daemon) == pid:
            os.kill(pid, signal.SIGKILL)
        print(f"slurm_local: stopped {daemon} (PID {pid})")
        pid_file(root, daemon).unlink(missing_ok=True)


def status(root: Path) -> int:
    """Print the daemons' PIDs and sinfo; 0 when the cluster answers, else 1."""
    p = paths(root)
    if not p["conf"].exists():
        print(f"slurm_local: no cluster in {root} (run `up`)")
        return 1
    for daemon in DAEMONS:
        pid = running(root, daemon)
        if pid or daemon in ("munged", "slurmctld", "slurmd"):
            print(f"{daemon:10s} {'PID ' + str(pid) if pid else 'not running'}")
    env = {**os.environ, "SLURM_CONF": str(p["conf"])}
    res = subprocess.run(["sinfo"], env=env, capture_output=True, text=True)
    print(res.stdout.rstrip() or res.stderr.strip())
    print(f"export SLURM_CONF={p['conf']}")
    return 0 if sinfo_ok(root) else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("command", choices=["up", "down", "status"])
    parser.add_argument("--dir", type=Path, default=DEFAULT_DIR,
                        help=f"the cluster's state directory (default {DEFAULT_DIR})")
    parser.add_argument("--accounting", action="store_true",
                        help="up: also slurmdbd over a local MariaDB, so that sacct works")
    parser.add_argument("--max-time", type=int, default=60,
                        help="up: the partition's MaxTime in minutes (default 60)")
    args = parser.parse_args(argv)
    root = args.dir.resolve()
    try:
        if args.command == "up":
            up(root, args.max_time, args.accounting)
        elif args.command == "down":
            down(root)
        else:
            return status(root)
    except BringUpError as err:
        print(f"slurm_local: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
