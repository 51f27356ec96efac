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


# The run as launched from a terminal: SIGHUP at its default even when the tests themselves
# run under nohup, whose ignored SIGHUP every child inherits (and an ignored SIGHUP is kept
# on purpose: the run goes on, and so does its viewer).
CHILD = """
import signal, sys, time
signal.signal(signal.SIGHUP, signal.SIG_DFL)
from pathlib import Path
import rerun.blueprint as rrb
from torchsoft.telemetry import viewer
grpc, web = int(sys.argv[1]), int(sys.argv[2])
viewer.open_streams([Path(sys.argv[3])], ["a"], rrb.Blueprint(), "web", ports=(grpc, web))
print("pid", viewer._web.process.pid, flush=True)
time.sleep(600)  # a long run, ended by the test's signal
"""


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by init, does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


@pytest.mark.skipif(RERUN is None or not Path("/proc/net/tcp").exists(),
                    reason="needs the rerun CLI and Linux's /proc")
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP", "SIGKILL"])
def test_web_viewer_stops_when_the_run_is_killed(tmp_path, sig):
    """SIGTERM and SIGHUP end Python without atexit, SIGKILL without anything: the
    server (in its own session, so the terminal's SIGHUP misses it) must stop anyway."""
    import signal
    import subprocess

    grpc, web = free_port(), free_port()
    run = subprocess.Popen([sys.executable, "-c", CHILD, str(grpc), str(web),
                            str(tmp_path / "a.rrd")], stdout=subprocess.PIPE, text=True)
    try:
        server = int(next(line for line in run.stdout if line.startswith("pid")).split()[1])
        assert alive(server) and listening(web)
        run.send_signal(getattr(signal, sig))
        assert run.wait(30) == -getattr(signal, sig)  # the run still dies of its signal
        end = time.monotonic() + 15
        while (alive(server) or listening(grpc) or listening(web)) and time.monotonic() < end:
            time.sleep(0.2)
        assert not alive(server), f"the viewer (pid {server}) outlived a {sig}"
        assert not listening(grpc) and not listening(web)
    finally:
        run.kill()
        run.wait()
