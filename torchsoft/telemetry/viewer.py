"""Opening recordings: always to a file, and optionally to a live viewer (``log.viewer``).

* ``none``: headless, the ``.rrd`` file only (the default);
* ``spawn``: also stream to a desktop viewer started here (``rerun`` on the PATH);
* ``web``: also stream to a web viewer served on 127.0.0.1 by the rerun CLI, and log the
  URL to open. The server is a child process, so it can outlive the run's streams:
  :func:`hold_web_viewer` keeps it up after the run until Ctrl-C (on a terminal) or says
  that it stops; it is stopped when Python exits.
"""

from __future__ import annotations

import atexit
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

log = logging.getLogger("torchsoft.telemetry")

VIEWERS = ("none", "spawn", "web")
GRPC_PORT = 9876
WEB_PORT = 9090
HOST = "127.0.0.1"


class WebViewer:
    """The rerun CLI serving the web viewer and a gRPC proxy on 127.0.0.1."""

    def __init__(self, grpc_port: int = GRPC_PORT, web_port: int = WEB_PORT) -> None:
        rerun = (shutil.which("rerun", path=str(Path(sys.executable).parent))
                 or shutil.which("rerun"))
        if rerun is None:
            raise ValueError("log.viewer: 'web' needs the rerun CLI (from rerun-sdk) on the PATH")
        for port in (grpc_port, web_port):
            if _in_use(port):
                raise ValueError(f"log.viewer: port {port} on {HOST} is in use (another "
                                 "viewer?); stop it or use log.viewer=none")
        self.grpc_url = f"rerun+http://{HOST}:{grpc_port}/proxy"
        self.link = f"http://{HOST}:{web_port}/?url={self.grpc_url}"
        self.process = subprocess.Popen(
            [rerun, "--serve-web", "--bind", HOST, "--port", str(grpc_port),
             "--web-viewer-port", str(web_port)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        atexit.register(self.stop)
        end = time.monotonic() + 30
        while True:
            try:
                urllib.request.urlopen(f"http://{HOST}:{web_port}/", timeout=2).close()
                break
            except OSError:
                if self.process.poll() is not None or time.monotonic() > end:
                    self.stop()
                    raise ValueError("log.viewer: the rerun web viewer did not start") from None
                time.sleep(0.2)

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self) -> None:
        stop_process_group(self.process)


def stop_process_group(process: subprocess.Popen) -> None:
    """Stop a process started with ``start_new_session=True`` and everything it spawned.

    The ``rerun`` command is a Python wrapper around the viewer binary, so terminating the
    wrapper alone would leave the binary serving (and spinning) with no parent.
    """
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(process.pid, sig)
        except (ProcessLookupError, PermissionError):
            break  # the whole group is gone
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            continue
        time.sleep(0.2)  # the wrapper is gone; give its children the signal's moment


_web: WebViewer | None = None


def _in_use(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex((HOST, port)) == 0


def check_viewer(viewer: str) -> str:
    if viewer not in VIEWERS:
        raise ValueError(f"log.viewer: must be one of {', '.join(VIEWERS)}, got {viewer!r}")
    return viewer


def open_streams(paths: list[Path], recording_ids: list[str], blueprint: rrb.Blueprint,
                 viewer: str = "none", *, ports: tuple[int, int] = (GRPC_PORT, WEB_PORT),
                 ) -> list[rr.RecordingStream]:
    """One stream per path, each saved there with ``blueprint`` as its default.

    Args:
        paths: [T] ``.rrd`` files to write.
        recording_ids: [T] stable ids (the same seed gives the same recording).
        blueprint: the stored layout.
        viewer: 'none', 'spawn' or 'web'.
        ports: (gRPC, HTTP) ports of the web viewer.
    """
    global _web
    check_viewer(viewer)
    streams = []
    url = f"rerun+http://{HOST}:{GRPC_PORT}/proxy"
    if viewer == "spawn":
        rr.spawn(port=GRPC_PORT, connect=False)
    if viewer == "web":
        if _web is None or not _web.running:
            _web = WebViewer(*ports)
        url = _web.grpc_url
    for path, rid in zip(paths, recording_ids, strict=True):
        # Headless files are chunked only where we flush, never by the SDK's 200 ms tick,
        # so two runs of one seed write the same chunks (`rerun rrd compare` passes).
        batching = rr.ChunkBatcherConfig.NEVER() if viewer == "none" else None
        stream = rr.RecordingStream("torchsoft", recording_id=rid, batcher_config=batching)
        path.parent.mkdir(parents=True, exist_ok=True)
        if viewer == "none":
            stream.save(path, default_blueprint=blueprint)
        else:
            stream.set_sinks(rr.FileSink(path), rr.GrpcSink(url), default_blueprint=blueprint)
        streams.append(stream)
    if viewer == "web":
        log.info("rerun web viewer: %s", _web.link)
        print(f"rerun web viewer: {_web.link}", flush=True)
    return streams


def hold_web_viewer(wait: bool | None = None) -> None:
    """After a run: keep a ``log.viewer=web`` server up until Ctrl-C, or stop it and say so.

    Args:
        wait: wait for Ctrl-C; ``None``: only when stdin is a terminal (a batch job or a
            launcher must not hang).
    """
    global _web
    if _web is None or not _web.running:
        return
    if wait is None:
        wait = sys.stdin is not None and sys.stdin.isatty()
    if wait:
        print(f"run finished; the web viewer stays up at {_web.link} until Ctrl-C",
              flush=True)
        try:
            while _web.running:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
    else:
        print("run finished; the web viewer stops with it (not a terminal). "
              "Open the recording with `rerun trial-<seed>.rrd`.", flush=True)
    _web.stop()
    _web = None
