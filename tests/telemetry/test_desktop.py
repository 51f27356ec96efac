"""Opening recordings paused at their last generation (torchsoft.telemetry.desktop).

The viewer test drives a real headless Rerun viewer; it needs a Vulkan driver (Mesa's
software one: ``apt install mesa-vulkan-drivers``) and is skipped without one.
"""

import sys
from pathlib import Path

import pytest

from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import EvolveSettings, LogSettings
from torchsoft.telemetry.desktop import open_paused, recording_files
from torchsoft.telemetry.viewer import rerun_binary

sys.path.insert(0, str(Path(__file__).parents[2] / "scripts"))
import screenshot_rrd  # noqa: E402  (free_port)
import view  # noqa: E402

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
