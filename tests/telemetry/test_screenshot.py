"""A fresh recording opened in Rerun's web viewer in headless Chromium shows every panel.

The browser test is slow (a tiny run, then the viewer loads and draws under software
WebGL, up to two minutes; the screenshot is taken once the page has stopped changing).
Needs the ``viewer`` extra (playwright) and a Chromium at /usr/bin/chromium (or $CHROMIUM);
skipped without them.
"""

import importlib.util
import os
import shutil
import sys
from pathlib import Path

import pytest

from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import EvolveSettings, LogSettings

sys.path.insert(0, str(Path(__file__).parents[2] / "scripts"))
import screenshot_rrd  # noqa: E402

CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")
RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent))


def _missing() -> str | None:
    """Why the test cannot run here, naming the extra first, or None."""
    if importlib.util.find_spec("playwright") is None:
        return "playwright is not installed (pip install -e '.[viewer]')"
    if not Path(CHROMIUM).is_file():
        return f"no Chromium at {CHROMIUM}"
    if RERUN is None:
        return "the rerun CLI is not installed"
    return None


MISSING = _missing()


@pytest.mark.slow
@pytest.mark.skipif(MISSING is not None, reason=MISSING or "")
def test_every_panel_of_a_fresh_recording_renders_on_first_open(tmp_path):
    run_evolution(EvolveSettings(
        seed=2, trials=1, generations=6, population=10, checkpoint_every=6, resolution=4,
        sim={"settle_time": 0.05, "cycles": 2.0},
        log=LogSettings(progress="off", gait_every=3, gait_frames=20)), tmp_path)
    size = (1600, 1000)
    png = screenshot_rrd.screenshot(tmp_path / "trial-2.rrd", tmp_path / "shot.png",
                                    size=size, wait_s=120, chromium=CHROMIUM, rerun=RERUN)
    ink = screenshot_rrd.panel_ink(png, size)
    assert set(ink) == {"fitness", "waterfall", "pareto", "best", "gaits"}
    empty = {name: v for name, v in ink.items() if v < 0.0005}
    assert not empty, f"panels with nothing drawn: {empty} (all: {ink}); see {png}"


def test_panel_ink_is_zero_on_grey_and_counts_colour(tmp_path):
    from PIL import Image

    size = (400, 300)
    grey = Image.new("RGB", size, (240, 240, 240))
    grey.save(tmp_path / "grey.png")
    assert max(screenshot_rrd.panel_ink(tmp_path / "grey.png", size).values()) == 0.0
    grey.paste((215, 45, 35), (0, 0, size[0], size[1] // 2))  # the top row turns red
    grey.save(tmp_path / "half.png")
    ink = screenshot_rrd.panel_ink(tmp_path / "half.png", size)
    assert ink["fitness"] > 0.5 and ink["best"] == 0.0
