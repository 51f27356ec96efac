"""One process at a time in a run directory: ``run.lock``, held for the whole run.

Two processes in one directory (the same sweep launched twice, a SLURM job requeued while
its first copy still runs) would interleave history parts and checkpoints and lose
both runs. :class:`RunLock` refuses the second one in one line naming the holder.

The lock is ``run.lock``: an ``flock`` held on it for the run's lifetime, and in it the
holder's host, PID and SLURM job. The kernel drops an flock when its holder dies, so on
one host a lock left by a killed run (SIGKILL, OOM) is taken over at once. Where the file
names another host, whose PIDs this one cannot see (and on file systems whose flocks are
node-local), the record decides: the holder is taken to be alive unless it is this same
SLURM job (a requeued job runs again, perhaps on another node, under its old job ID).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import os
import socket
import time
from pathlib import Path

LOCK = "run.lock"
log = logging.getLogger(__name__)


class RunBusy(ValueError):
    """Another live process holds the run directory."""


def _slurm_job() -> str | None:
    """This process's SLURM job (``123`` or ``123_4`` for an array task), if any."""
    array, task = os.environ.get("SLURM_ARRAY_JOB_ID"), os.environ.get("SLURM_ARRAY_TASK_ID")
    if array and task:
        return f"{array}_{task}"
    return os.environ.get("SLURM_JOB_ID")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def read_holder(run_dir: str | os.PathLike) -> dict | None:
    """The record in ``run_dir/run.lock`` (host, pid, slurm_job, since), or None."""
    try:
        record = json.loads((Path(run_dir) / LOCK).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and "pid" in record else None


def describe(record: dict) -> str:
    job = f", SLURM job {record['slurm_job']}" if record.get("slurm_job") else ""
    since = time.strftime("%Y-%m-%d %H:%M", time.localtime(record.get("since", 0)))
    return f"PID {record.get('pid')} on host {record.get('host')}{job}, since {since}"


class RunLock:
    """``with RunLock(run_dir):`` holds ``run_dir`` for this process.

    Raises:
        RunBusy: on entering, when another live process holds it (the message names its
            host and PID, and what to do).
    """

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.path = Path(run_dir) / LOCK
        self.fd: int | None = None

    def _busy(self, record: dict | None, note: str = "") -> RunBusy:
        who = describe(record) if record else "another process"
        return RunBusy(f"run directory {str(self.path.parent)!r} is in use by {who}{note}; "
                       "wait for it to end or choose another hydra.run.dir / hydra.sweep.dir")

    def _open_locked(self) -> tuple[int, bool]:
        """An fd of the current lock file and whether this process holds its flock (False:
        the file system has no flock; the record alone decides)."""
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                flocked = True
            except BlockingIOError:
                os.close(fd)
                raise self._busy(read_holder(self.path.parent)) from None
            except OSError as err:
                if err.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                    os.close(fd)
                    raise
                flocked = False
            try:  # the holder may have unlinked the file between our open and flock
                if os.fstat(fd).st_ino == os.stat(self.path).st_ino:
                    return fd, flocked
            except FileNotFoundError:
                pass
            os.close(fd)

    def __enter__(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, flocked = self._open_locked()
        try:
            record = read_holder(self.path.parent)
            me = {"host": socket.gethostname(), "pid": os.getpid(), "slurm_job": _slurm_job(),
                  "since": time.time()}
            if record and record.get("pid") != me["pid"]:
                same_job = me["slurm_job"] and record.get("slurm_job") == me["slurm_job"]
                if record.get("host") == me["host"]:
                    if not flocked and _alive(int(record["pid"])):
                        raise self._busy(record)
                elif not same_job:
                    raise self._busy(record, f" (if it no longer runs, delete {self.path})")
                log.warning("took over the lock of %s, which no longer runs", describe(record))
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
            os.fsync(fd)
        except BaseException:
            os.close(fd)
            raise
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()  # before the flock goes, so that no one locks a dead file
        os.close(self.fd)
        self.fd = None


def check_free(run_dir: str | os.PathLike) -> None:
    """Raise :class:`RunBusy` when another live process holds ``run_dir``, without taking
    it (a front end's check before it writes anything there)."""
    if not (Path(run_dir) / LOCK).exists():
        return
    with RunLock(run_dir):
        pass
