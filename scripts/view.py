#!/usr/bin/env python
"""Open a run's recordings in Rerun's desktop viewer, paused at the last generation.

    python scripts/view.py RUN_DIR [MORE.rrd ...] [--connect [URL]] [--port 9876]
        [--headless --screenshot shot.png]

A run directory stands for its recordings (``trial-<seed>.rrd``, ``treatments.rrd``,
replays). ``rerun trial-1.rrd`` opens a recording too, but playing: a stored blueprint
cannot place the time cursor, and this can (torchsoft.telemetry.desktop). By default it
starts a desktop viewer that stays open after this command ends; ``--connect`` uses one
already running (``rerun`` started with its default port, or ``log.viewer=spawn``).
The viewer started here listens on 127.0.0.1 only. ``--headless`` runs it without a
window (it needs a Vulkan driver, e.g. Mesa's software one, ``apt-get install
mesa-vulkan-drivers``) and, with ``--screenshot``, writes what it shows to a PNG once the
panels have drawn (the picture has stopped changing), then quits. The first recording
given (a run's first trial) is the one shown.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # this checkout's torchsoft

from rerun.experimental import ViewerClient  # noqa: E402

from torchsoft.telemetry.desktop import open_paused, recording_files  # noqa: E402
from torchsoft.telemetry.steady import steady_screenshot  # noqa: E402
from torchsoft.telemetry.viewer import (  # noqa: E402
    GRPC_PORT,
    HOST,
    ViewerStartError,
    spawn_desktop_viewer,
    stop_process_group,
    viewer_failure,
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="+", help="run directories or .rrd files")
    ap.add_argument("--connect", nargs="?", const=f"rerun+http://127.0.0.1:{GRPC_PORT}/proxy",
                    metavar="URL", help="drive a running viewer (default URL: %(const)s)")
    ap.add_argument("--port", type=int, default=GRPC_PORT,
                    help="the gRPC port of a viewer started here (default %(default)s)")
    ap.add_argument("--headless", action="store_true", help="a viewer without a window")
    ap.add_argument("--screenshot", type=Path, help="with --headless: write a PNG, then quit")
    args = ap.parse_args(argv)
    if args.screenshot is not None and not args.headless:
        ap.error("--screenshot needs --headless (a windowed viewer is for looking at)")
    if args.headless and args.connect:
        ap.error("--headless starts its own viewer; it cannot be combined with --connect")
    try:
        files = recording_files(args.paths)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    if (not args.headless and not args.connect and sys.platform.startswith("linux")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))):
        print("error: no display (DISPLAY and WAYLAND_DISPLAY are unset) for a desktop "
              "viewer; use --headless --screenshot PNG here, or open the files on a "
              "machine with a screen (`rerun --web-viewer FILE.rrd` serves a browser one)",
              file=sys.stderr)
        return 2
    process, log = None, None
    try:
        if args.connect:
            client = ViewerClient.connect(args.connect)
        else:
            log = tempfile.TemporaryFile() if args.headless else None
            process = spawn_desktop_viewer(args.port, headless=args.headless, stderr=log)
            client = ViewerClient.connect(f"rerun+http://{HOST}:{args.port}/proxy")
    except ViewerStartError as err:
        print(f"error: no viewer: {_reason(log) or err}", file=sys.stderr)
        return 1
    except Exception as err:  # noqa: BLE001 (the viewer's own message says why)
        print(f"error: no viewer: {err}", file=sys.stderr)
        return 1
    try:
        paused = open_paused(client, files)
        for f in files:
            print(f"opened {f}")
        last = sorted(set(paused.values()))
        if last:
            print(f"paused at generation {', '.join(map(str, last))}; press play or click "
                  "the timeline to move")
        if args.screenshot is not None:
            png, steady = steady_screenshot(client.take_screenshot, timeout=90)
            args.screenshot.parent.mkdir(parents=True, exist_ok=True)
            args.screenshot.write_bytes(png)
            note = "" if steady else " (still changing after 90 s)"
            print(f"wrote {args.screenshot}{note}")
    except (TimeoutError, RuntimeError, ValueError, ConnectionError) as err:
        print(f"error: {_reason(log) or err}", file=sys.stderr)
        return 1
    finally:
        if process is not None and args.headless:
            stop_process_group(process)
    return 0


def _reason(log) -> str | None:
    """What the headless viewer's log says killed it, in one line (None if unknown)."""
    if log is None:
        return None
    log.seek(0)
    return viewer_failure(log.read().decode(errors="replace"))

if __name__ == "__main__":
    sys.exit(main())
