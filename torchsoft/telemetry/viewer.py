"""Opening recordings: always to a file, and optionally to a live viewer (``log.viewer``).

* ``none``: headless, the ``.rrd`` file only (the default);
* ``spawn``: also stream to a desktop viewer started here (``rerun`` on the PATH), its
  gRPC server on 127.0.0.1 (:func:`spawn_desktop_viewer`; Rerun's own ``rr.spawn``
  listens on every interface);
* ``web``: also stream to a web viewer served on 127.0.0.1 by the rerun CLI, and log the
  URL to open. The server is a child process, so it can outlive the run's streams:
  :func:`hold_web_viewer` keeps it up after the run until Ctrl-C (on a terminal) or says
  that it stops.

The server must not outlive the run however it ends, or the next run finds its ports
taken. It is stopped at exit (a normal end, an error, Ctrl-C), by SIGTERM and SIGHUP
(which end Python without running ``atexit``: the handlers stop the server, then let the
signal do what it would have done), and on Linux by the kernel when the run dies of
SIGKILL (``PR_SET_PDEATHSIG`` on the viewer binary, started directly, not through the
``rerun`` wrapper script that would survive it).
"""

from __future__ import annotations

import atexit
import ctypes
import importlib.util
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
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
# Signals that end the run without atexit; SIGINT raises KeyboardInterrupt, which does.
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class WebViewer:
    """The rerun CLI serving the web viewer and a gRPC proxy on 127.0.0.1."""

    def __init__(self, grpc_port: int = GRPC_PORT, web_port: int = WEB_PORT) -> None:
        rerun = rerun_binary()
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
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
            preexec_fn=_die_with_parent)
        atexit.register(self.stop)
        self._handlers = _stop_on_signals(self.stop)
        if _await_start(self.process, lambda: _serves(f"http://{HOST}:{web_port}/"),
                        30.0) is not None:
            self.stop()
            raise ValueError("log.viewer: the rerun web viewer did not start")

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self) -> None:
        stop_process_group(self.process)
        for sig, previous in self._handlers.items():  # ours go with the server
            signal.signal(sig, previous)
        self._handlers = {}


def rerun_binary() -> str | None:
    """The rerun viewer binary itself, else the ``rerun`` command on the PATH.

    The ``rerun`` command of rerun-sdk is a Python script that runs the binary bundled in
    ``rerun_cli`` as its child; started directly, the binary is the process we signal.
    """
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        binary = Path(spec.origin).parent / "rerun"
        if binary.is_file() and os.access(binary, os.X_OK):
            return str(binary)
    return shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")


def _die_with_parent() -> None:
    """In the child, before exec: ask Linux for SIGTERM when the run dies (SIGKILL too)."""
    if sys.platform.startswith("linux"):
        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGTERM))


def _stop_on_signals(stop) -> dict:
    """Run ``stop`` on SIGTERM and SIGHUP, then the signal's previous handler (or its
    default action, re-raised). Returns the previous handlers. Signals that were ignored
    (``nohup``) stay ignored: the run goes on, and so does its viewer. Python lets only
    the main thread set handlers; elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for sig in STOP_SIGNALS:
        before = signal.getsignal(sig)
        if before == signal.SIG_IGN or before is None:
            continue

        def handler(signum, frame, before=before):
            stop()
            if callable(before):
                before(signum, frame)
            else:
                signal.signal(signum, signal.SIG_DFL)
                os.kill(os.getpid(), signum)

        signal.signal(sig, handler)
        previous[sig] = before
    return previous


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


class ViewerStartError(RuntimeError):
    """The desktop viewer did not start or died; the message is one line that says why."""


NO_VULKAN = ("the headless viewer found no Vulkan driver to draw with; install Mesa's "
             "software one: apt-get install mesa-vulkan-drivers")


def viewer_command(port: int, *, headless: bool = False) -> list[str]:
    """The desktop viewer's command line: its gRPC server bound to 127.0.0.1 on ``port``."""
    rerun = rerun_binary()
    if rerun is None:
        raise ViewerStartError("the rerun CLI (from rerun-sdk) is not installed")
    return [rerun, "--bind", HOST, "--port", str(port), "--hide-welcome-screen",
            *(["--headless"] if headless else [])]


def spawn_desktop_viewer(port: int, *, headless: bool = False, stderr=None,
                         timeout: float = 30.0) -> subprocess.Popen:
    """Start Rerun's desktop viewer listening on 127.0.0.1:``port`` and wait until it
    accepts connections. A windowed viewer runs in its own session, so it stays open
    after this program ends; stop a headless one with :func:`stop_process_group`.

    Args:
        stderr: where the viewer's log goes (a file object, ``subprocess.DEVNULL``); None
            inherits this process's.
    Raises:
        ViewerStartError: no rerun CLI, the port is taken, or the viewer exited or did not
            listen within ``timeout`` seconds.
    """
    if _in_use(port):
        raise ViewerStartError(f"port {port} on {HOST} is in use (another viewer?); use "
                               "--connect to drive it, or --port for another")
    process = subprocess.Popen(viewer_command(port, headless=headless),
                               stdout=subprocess.DEVNULL, stderr=stderr,
                               start_new_session=True)
    failed = _await_start(process, lambda: _in_use(port), timeout)
    if failed == "exited":
        raise ViewerStartError(f"the viewer exited at start (code {process.returncode})")
    if failed == "timeout":
        stop_process_group(process)
        raise ViewerStartError(f"the viewer did not listen on {HOST}:{port} within "
                               f"{timeout:.0f} s")
    return process


def _await_start(process: subprocess.Popen, ready, timeout: float) -> str | None:
    """Poll ``ready()`` until it holds (None), ``process`` exits ("exited") or ``timeout``
    seconds pass ("timeout")."""
    end = time.monotonic() + timeout
    while not ready():
        if process.poll() is not None:
            return "exited"
        if time.monotonic() > end:
            return "timeout"
        time.sleep(0.1)
    return None


def _serves(url: str) -> bool:
    try:
        urllib.request.urlopen(url, timeout=2).close()
        return True
    except OSError:
        return False


def viewer_failure(log: str) -> str | None:
    """The one-line reason a viewer's log gives for its death, if it names a known one."""
    if "Failed to get render context" in log or "No suitable GPU adapter" in log:
        return NO_VULKAN
    return None


_web: WebViewer | None = None


def _in_use(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex((HOST, port)) == 0


def check_viewer(viewer: str) -> str:
    if viewer not in VIEWERS:
        raise ValueError(f"log.viewer: must be one of {', '.join(VIEWERS)}, got {viewer!r}")
    return viewer


def open_streams(paths: list[Path], recording_ids: list[str],
                 blueprint: rrb.Blueprint | list[rrb.Blueprint] | None,
                 viewer: str = "none", *, ports: tuple[int, int] = (GRPC_PORT, WEB_PORT),
                 app_id: str = "torchsoft") -> list[rr.RecordingStream]:
    """One stream per path, each saved there with ``blueprint`` as its default.

    Args:
        paths: [T] ``.rrd`` files to write.
        recording_ids: [T] stable ids (the same seed gives the same recording).
        blueprint: the stored layout, one for every stream or one each (None: the caller
            sends it later, ``send_blueprint``).
        viewer: 'none', 'spawn' or 'web'.
        ports: (gRPC, HTTP) ports of the web viewer.
        app_id: the application (the viewer keeps one active blueprint per application).
    """
    global _web
    check_viewer(viewer)
    streams = []
    url = f"rerun+http://{HOST}:{GRPC_PORT}/proxy"
    if viewer == "spawn" and not _in_use(GRPC_PORT):  # else: a viewer is already there
        try:
            spawn_desktop_viewer(GRPC_PORT)
        except ViewerStartError as err:
            raise ValueError(f"log.viewer: 'spawn': {err}") from None
    if viewer == "web":
        if _web is None or not _web.running:
            _web = WebViewer(*ports)
        url = _web.grpc_url
    layouts = blueprint if isinstance(blueprint, list) else [blueprint] * len(paths)
    for path, rid, layout in zip(paths, recording_ids, layouts, strict=True):
        # Headless files are chunked only where we flush, never by the SDK's 200 ms tick,
        # so two runs of one seed write the same chunks (`rerun rrd compare` passes).
        batching = rr.ChunkBatcherConfig.NEVER() if viewer == "none" else None
        stream = rr.RecordingStream(app_id, recording_id=rid, batcher_config=batching)
        path.parent.mkdir(parents=True, exist_ok=True)
        if viewer == "none":
            stream.save(path, default_blueprint=layout)
        else:
            stream.set_sinks(rr.FileSink(path), rr.GrpcSink(url), default_blueprint=layout)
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
              "Open the recordings with `python scripts/view.py RUN_DIR`.", flush=True)
    _web.stop()
    _web = None
