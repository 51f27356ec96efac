"""Screenshot a Rerun recording as a new user sees it: Rerun's web viewer in headless Chromium.

    python scripts/screenshot_rrd.py RUN_DIR/trial-1.rrd [--out shot.png] [--size 1600x1000]
        [--wait 45] [--chromium /usr/bin/chromium]

It serves the file with the rerun CLI's web viewer on 127.0.0.1 (free ports), opens it
in Chromium with software WebGL (SwiftShader), waits until the viewer has drawn (the page
has stopped changing, at most ``--wait`` seconds) and writes a PNG. Needs the ``viewer``
extra (playwright's Python package) and a Chromium; playwright's own browser download is
not used. ``--crop`` writes smaller PNGs of named panels too (see :data:`PANELS`), e.g.
for the README. It prints JSON with the PNG's path and each panel's "ink"
(:func:`panel_ink`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

from torchsoft.telemetry.steady import steady_screenshot
from torchsoft.telemetry.viewer import stop_process_group

# The stored blueprint's panels as fractions (left, top, right, bottom) of the viewport
# area between the top bar and the collapsed time panel (torchsoft/telemetry/layout.py).
PANELS = {
    "fitness": (0.0, 0.0, 1 / 3, 0.5),
    "waterfall": (1 / 3, 0.0, 2 / 3, 0.5),
    "pareto": (2 / 3, 0.0, 1.0, 0.5),
    "best": (0.0, 0.5, 1 / 3, 1.0),
    "gaits": (1 / 3, 0.5, 1.0, 1.0),
}
TOP_BAR, TIME_PANEL, TITLE = 32, 34, 26  # pixels at device scale 1
SWIFTSHADER = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]


def panel_boxes(width: int, height: int, inset: int = 6) -> dict[str, tuple[int, int, int, int]]:
    """Pixel boxes (left, top, right, bottom) of each panel's content, title bars excluded."""
    h = height - TOP_BAR - TIME_PANEL
    out = {}
    for name, (l, t, r, b) in PANELS.items():
        out[name] = (round(l * width) + inset, TOP_BAR + round(t * h) + TITLE,
                     round(r * width) - inset, TOP_BAR + round(b * h) - inset)
    return out


def panel_ink(png: Path, size: tuple[int, int]) -> dict[str, float]:
    """The fraction of each panel's pixels that are drawn in colour (saturation > 0.35):
    curves, points, voxels and trails, but not the grey grid, axes and text of an empty
    view. ~0 means the panel shows nothing of the recording."""
    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB"), dtype=np.float64)  # [H, W, 3]
    hi, lo = img.max(axis=2), img.min(axis=2)
    colour = (hi > 60) & ((hi - lo) > 0.35 * hi)  # [H, W]
    return {name: float(colour[t:b, l:r].mean())
            for name, (l, t, r, b) in panel_boxes(*size).items()}


def free_port() -> int:
    with contextlib.closing(socket.socket()) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, timeout: float) -> None:
    end = time.monotonic() + timeout
    while True:
        try:
            urllib.request.urlopen(url, timeout=2).close()
            return
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.3)


@contextlib.contextmanager
def serve(rrd: Path, rerun: str):
    """Serve ``rrd`` with the rerun CLI's web viewer on 127.0.0.1; yields the page URL."""
    grpc, web = free_port(), free_port()
    proc = subprocess.Popen(
        [rerun, "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc),
         "--web-viewer-port", str(web), str(rrd)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        wait_http(f"http://127.0.0.1:{web}/", 60)
        source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
        yield f"http://127.0.0.1:{web}/?url={source}"
    finally:
        stop_process_group(proc)  # the rerun wrapper and the viewer binary it spawned


def screenshot(rrd: Path, out: Path, *, size: tuple[int, int] = (1600, 1000),
               wait_s: float = 90.0, chromium: str = "/usr/bin/chromium",
               rerun: str | None = None) -> Path:
    """Write a PNG of ``rrd`` opened fresh in the web viewer; returns ``out``."""
    from playwright.sync_api import sync_playwright

    rerun = rerun or shutil.which("rerun", path=str(Path(sys.executable).parent)) \
        or shutil.which("rerun")
    if rerun is None:
        raise FileNotFoundError("rerun: the rerun CLI (rerun-sdk) is not on the PATH")
    if not Path(rrd).is_file():
        raise FileNotFoundError(f"rrd: no file {str(rrd)!r}")
    with serve(Path(rrd), rerun) as url, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=SWIFTSHADER)
        try:
            # A fresh context: no stored viewer state from an earlier open.
            page = browser.new_context(viewport={"width": size[0], "height": size[1]}).new_page()
            page.goto(url)
            page.wait_for_selector("canvas", timeout=60_000)
            # Steady for 3 s: under software WebGL the viewer loads, then draws, in bursts.
            png, steady = steady_screenshot(page.screenshot, timeout=wait_s, interval=1.0,
                                            repeats=4)
            if not steady:
                print(f"screenshot: the page was still changing after {wait_s:g} s",
                      file=sys.stderr)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(png)
        finally:
            browser.close()
    return out


def crop(png: Path, names: list[str], out_dir: Path, size: tuple[int, int],
         scale: float = 1.0) -> list[Path]:
    """Write ``<png stem>-<name>.png`` for each named panel (title bar included)."""
    from PIL import Image

    img = Image.open(png)
    paths = []
    for name in names:
        l, t, r, b = panel_boxes(*size, inset=0)[name]
        part = img.crop((l, t - TITLE, r, b))
        if scale != 1.0:
            part = part.resize((round(part.width * scale), round(part.height * scale)),
                               Image.LANCZOS)
        path = out_dir / f"{png.stem}-{name}.png"
        part.save(path, optimize=True)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("rrd", type=Path)
    p.add_argument("--out", type=Path, default=None, help="PNG path (default: next to the rrd)")
    p.add_argument("--size", default="1600x1000", help="viewport WIDTHxHEIGHT in pixels")
    p.add_argument("--wait", type=float, default=90.0,
                   help="seconds to wait at most for the viewer to draw")
    p.add_argument("--chromium", default="/usr/bin/chromium")
    p.add_argument("--crop", nargs="*", default=[], choices=sorted(PANELS),
                   help="also write these panels as separate PNGs")
    args = p.parse_args(argv)
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        p.error(f"--size: expected WIDTHxHEIGHT, got {args.size!r}")
    out = args.out or args.rrd.with_suffix(".png")
    try:
        screenshot(args.rrd, out, size=(w, h), wait_s=args.wait, chromium=args.chromium)
    except (FileNotFoundError, ImportError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps({"png": str(out), "ink": {k: round(v, 4) for k, v in
                                               panel_ink(out, (w, h)).items()}}))
    for path in crop(out, args.crop, out.parent, (w, h)):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
