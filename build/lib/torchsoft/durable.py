"""Crash-safe file writes: a temp file in the same folder, fsync, rename, fsync the folder.

A reader (or a resumed run after SIGKILL) sees either the old file or the complete new
one, never a torn write. Used for checkpoints, robot files, run metadata and the history.
Files get the mode an ordinary ``open()`` would give them (0666 less the umask), not the
0600 of ``tempfile.mkstemp``, so that collaborators on a shared machine can read them.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


def umask() -> int:
    """The process's file-creation mask.

    Read from /proc on Linux; elsewhere by setting it and restoring it at once (which
    another thread creating a file in between would see).
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def fsync_dir(path: str | os.PathLike) -> None:
    """Make a rename inside ``path`` durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def seal(tmp: str | os.PathLike, path: str | os.PathLike) -> Path:
    """fsync the finished temp file ``tmp`` and rename it over ``path`` durably."""
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(Path(path).parent)
    return Path(path)


def write_atomically(path: str | os.PathLike, write: Callable[[BinaryIO], None]) -> Path:
    """Create or replace ``path`` with what ``write`` writes to a binary file object."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~umask())
        with os.fdopen(fd, "wb") as f:
            write(f)
        return seal(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
