"""Opening recordings paused at their last generation (torchsoft.telemetry.desktop).

The viewer test drives a real headless Rerun viewer; it needs a Vulkan driver (Mesa's
software one: ``apt install mesa-vulkan-drivers``) and is skipped without one.
"""

import os
import subprocess
import sys
from pathlib import Path

import psutil
import pytest

from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import EvolveSettings, LogSettings
from torchsoft.telemetry.desktop import open_paused, recording_files
from torchsoft.telemetry.steady import steady_screenshot
from torchsoft.telemetry.viewer import rerun_binary, spawn_desktop_viewer, stop_process_group

sys.path.insert(0, str(Path(__file__).parents[2] / "scripts"))
import screenshot_rrd  # noqa: E402  (free_port)
import view  # noqa: E402

ROOT = Path(__file__).parents[2]
VULKAN = any(Path(d).glob("*.json") for d in ("/usr/share/vulkan/icd.d",
                                                "/etc/vulkan/icd.d") if Path(d).is_dir())


def test_recording_files_expands_run_dirs_and_names_bad_paths(tmp_path):
    for name in ("replay-trial-1-best.rrd", "treatments.rrd", "trial-2.rrd", "trial-1.rrd"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "run.json").write_text("{}")
    assert [p.name for p in recording_files([tmp_path])] == [
        "trial-1.rrd", "trial-2.rrd", "treatments.rrd", "replay-trial-1-best.rrd"]
    with pytest.raises(ValueError, match="no such file"):
        recording_files([tmp_path / "nope"])
    with pytest.raises(ValueError, match="not a Rerun recording"):
        recording_files([tmp_path / "run.json"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no .rrd recordings"):
        recording_files([tmp_path / "empty"])


def test_view_script_says_error_and_starts_nothing_on_a_bad_path(tmp_path, capsys):
    assert view.main([str(tmp_path / "missing")]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_view_script_without_a_display_points_to_headless(tmp_path, capsys, monkeypatch):
    (tmp_path / "trial-1.rrd").write_bytes(b"")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert view.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: no display") and "--headless" in err


@pytest.mark.skipif(not VULKAN, reason="no Vulkan driver for a headless Rerun viewer "
                    "(apt install mesa-vulkan-drivers)")
@pytest.mark.skipif(rerun_binary() is None, reason="the rerun CLI is not installed")
def test_a_recording_opens_paused_at_its_last_generation(tmp_path):
    from rerun.experimental import ViewerClient

    generations = 5
    run_evolution(EvolveSettings(
        seed=3, trials=1, generations=generations, population=8, checkpoint_every=5,
        resolution=3, sim={"settle_time": 0.05, "cycles": 1.0},
        log=LogSettings(progress="off", gait_every=0)), tmp_path)
    client = ViewerClient.spawn(headless=True, port=screenshot_rrd.free_port(),
                                hide_welcome_screen=True)
    try:
        paused = open_paused(client, recording_files([tmp_path]))
        assert list(paused.values()) == [generations]
        (rec,) = [r for r in client.get_state().recordings if r.store_id in paused]
        assert (rec.current_timeline, rec.current_time) == ("generation", generations)
        panel = client.get_blueprint(store_id=rec.store_id).blueprint["/time_panel"]
        # The stored blueprint says Following (see torchsoft.telemetry.layout).
        assert panel["TimePanelBlueprint"]["play_state"] == "Paused"
    finally:
        client.quit()


def test_steady_screenshot_waits_for_identical_captures():
    frames = iter([b"empty", b"half", b"full", b"full", b"never"])
    calls = []

    def capture():
        calls.append(1)
        return next(frames)

    assert steady_screenshot(capture, interval=0) == (b"full", True)
    assert len(calls) == 4
    flicker = iter([b"a", b"b"] * 50)
    assert steady_screenshot(lambda: next(flicker), timeout=0.05, interval=0.01) [1] is False
    with pytest.raises(ValueError, match="repeats"):
        steady_screenshot(lambda: b"", repeats=1)


NEEDS_VIEWER = pytest.mark.skipif(rerun_binary() is None, reason="the rerun CLI is not installed")
NEEDS_VULKAN = pytest.mark.skipif(not VULKAN, reason="no Vulkan driver for a headless Rerun "
                                  "viewer (apt-get install mesa-vulkan-drivers)")


def listening_ips(port: int) -> set[str]:
    return {c.laddr.ip for c in psutil.net_connections("tcp")
            if c.status == psutil.CONN_LISTEN and c.laddr.port == port}


@NEEDS_VIEWER
def test_the_viewer_started_here_listens_on_loopback_only():
    """Rerun's own spawn binds 0.0.0.0, open to the network; ours binds 127.0.0.1."""
    port = screenshot_rrd.free_port()
    process = spawn_desktop_viewer(port, headless=True, stderr=subprocess.DEVNULL)
    try:
        assert listening_ips(port) == {"127.0.0.1"}
    finally:
        stop_process_group(process)


@NEEDS_VIEWER
def test_headless_view_without_vulkan_says_so_in_one_line(tmp_path):
    """No Vulkan driver: one line naming the package, not a Rust panic and a traceback."""
    run_evolution(EvolveSettings(
        seed=3, trials=1, generations=1, population=6, checkpoint_every=1, resolution=3,
        sim={"settle_time": 0.05, "cycles": 1.0}, log=LogSettings(progress="off", gait_every=0)),
        tmp_path)
    env = dict(os.environ, VK_ICD_FILENAMES=str(tmp_path / "none.json"),
               VK_DRIVER_FILES=str(tmp_path / "none.json"))
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "view.py"), str(tmp_path), "--headless",
         "--screenshot", str(tmp_path / "shot.png"), "--port", str(screenshot_rrd.free_port())],
        env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    assert lines[0].endswith("apt-get install mesa-vulkan-drivers"), out.stderr
    assert not (tmp_path / "shot.png").exists()


@NEEDS_VIEWER
@NEEDS_VULKAN
def test_headless_screenshot_shows_the_runs_drawn_panels(tmp_path):
    """After a replay (its recording opens last), the screenshot shows the run's own
    recording with every panel drawn, not the replay's or half-drawn panels."""
    import replay

    run_evolution(EvolveSettings(
        seed=2, trials=1, generations=4, population=8, checkpoint_every=2, resolution=4,
        sim={"settle_time": 0.05, "cycles": 2.0},
        log=LogSettings(progress="off", gait_every=2, gait_frames=10)), tmp_path)
    assert replay.main([str(tmp_path)]) == 0
    shot = tmp_path / "shot.png"
    assert view.main([str(tmp_path), "--headless", "--screenshot", str(shot),
                      "--port", str(screenshot_rrd.free_port())]) == 0
    from PIL import Image

    size = Image.open(shot).size
    ink = screenshot_rrd.panel_ink(shot, size)
    empty = {name: v for name, v in ink.items() if v < 0.0005}
    assert not empty, f"panels with nothing drawn: {empty} (all: {ink}); see {shot}"
