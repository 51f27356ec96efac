"""Atomic writes keep the mode an ordinary open() gives: 0666 less the umask."""

import os
import stat

import pytest

from torchsoft.durable import umask, write_atomically


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_atomic_write_respects_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        assert umask() == mask
        path = write_atomically(tmp_path / "run.json", lambda f: f.write(b"{}"))
        plain = tmp_path / "plain.json"
        plain.write_bytes(b"{}")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert stat.S_IMODE(path.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)
    assert path.read_bytes() == b"{}"
