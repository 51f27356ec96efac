"""log.viewer=web: the rerun CLI serves on 127.0.0.1 only, outlives the streams, and stops."""

import shutil
import socket
import sys
import time
import urllib.request
from pathlib import Path

import pytest
import rerun as rr
import rerun.blueprint as rrb

from torchsoft.telemetry import viewer

RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening(port: int) -> set[str]:
    """Local addresses (hex, as /proc/net/tcp spells them) listening on ``port``."""
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if state == "0A" and int(hex_port, 16) == port:  # 0A: LISTEN
                out.add(address)
    return out


@pytest.mark.skipif(RERUN is None or not Path("/proc/net/tcp").exists(),
                    reason="needs the rerun CLI and Linux's /proc/net/tcp")
def test_web_viewer_binds_localhost_and_outlives_the_streams(tmp_path):
    grpc, web = free_port(), free_port()
    (stream,) = viewer.open_streams([tmp_path / "a.rrd"], ["a"], rrb.Blueprint(), "web",
                                    ports=(grpc, web))
    try:
        stream.log("x", rr.Scalars(1.0))
        stream.flush()
        stream.disconnect()  # the run ends
        server = viewer._web
        assert server is not None and server.running
        for port in (grpc, web):
            assert listening(port) == {"0100007F"}, port  # 127.0.0.1, not 0.0.0.0
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10) as page:
            assert page.status == 200
        assert (tmp_path / "a.rrd").stat().st_size > 0
    finally:
        viewer.hold_web_viewer(wait=False)
    assert not server.running and viewer._web is None
    # Nothing of the viewer outlives it: the rerun wrapper's binary child is stopped too.
    time.sleep(0.5)
    assert not listening(grpc) and not listening(web)


@pytest.mark.skipif(RERUN is None, reason="needs the rerun CLI")
def test_web_viewer_refuses_a_port_in_use():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        with pytest.raises(ValueError, match="log.viewer: port"):
            viewer.WebViewer(s.getsockname()[1], free_port())
