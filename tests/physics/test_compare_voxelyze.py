"""scripts/compare_voxelyze.py end to end against a stand-in reference, and its statistics."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import torchsoft as ts

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
from compare_voxelyze import agreement, caveats, vx2_input  # noqa: E402

# A stand-in for vx2_driver: reads the driver's input format, reports the voxel count.
FAKE_DRIVER = """#!{python}
import json, sys
tokens = sys.stdin.read().split()
assert tokens[:2] == ["torchsoft-vx2", "1"], tokens[:2]
n = int(tokens[2 + 10 + 8])
cells = tokens[2 + 10 + 8 + 1:]
assert len(cells) == 6 * n
assert min(int(cells[6 * i + 2]) for i in range(n)) == 0  # lowered to the floor
print(json.dumps({{"fitness": float(n), "dt": 1e-4, "diverged": False}}))
"""


def run(*args):
    return subprocess.run([sys.executable, str(ROOT / "scripts/compare_voxelyze.py"), *args],
                          capture_output=True, text=True, cwd=ROOT)


def test_without_a_reference_it_says_how_to_build_one():
    proc = run("-n", "2")
    assert proc.returncode == 2 and "build_vx2_driver.sh" in proc.stderr
    proc = run("--vx2", "/nonexistent/vx2_driver")
    assert proc.returncode == 2 and "not an executable" in proc.stderr


def test_reports_per_robot_pairs_and_agreement_against_a_reference(tmp_path):
    driver = tmp_path / "fake_driver"
    driver.write_text(FAKE_DRIVER.format(python=sys.executable))
    driver.chmod(0o755)
    out = tmp_path / "report.json"
    # the Voxelyze library's physics (SimConfig.voxelyze2) against its driver
    proc = run("--vx2", str(driver), "-n", "4", "--workers", "2", "-o", str(out), "cycles=0.5",
               "settle_time=0.05", "voxelyze=vx2", "volumetric=true")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    from torchsoft.body.legged import legged_robots
    robots = legged_robots(4, 5, generator=torch.Generator().manual_seed(0))
    counts = (robots.material > 0).flatten(1).sum(1).tolist()
    assert report["vx2"]["fitness"] == [float(c) for c in counts]
    assert len(report["torchsoft"]["fitness"]) == 4
    assert report["vx2"]["agreement"]["robots_compared"] == 4
    assert report["sim"]["cycles"] == 0.5
    assert report["sim"]["voxelyze"] == "vx2" and report["sim"]["volumetric"] is True
    assert report["vx2"]["evaluations_per_s_2_processes"] > 0
    assert "note:" not in proc.stderr  # nothing the reference cannot follow


def test_a_robot_file_is_compared_under_the_settings_it_stores(tmp_path):
    """A champion is compared as it was evaluated (its stored ``sim``), as simulate.py and
    export_vxa.py read it; a command-line field=value still wins."""
    from torchsoft.body.legged import legged_robots

    driver = tmp_path / "fake_driver"
    driver.write_text(FAKE_DRIVER.format(python=sys.executable))
    driver.chmod(0o755)
    robots = legged_robots(2, 4, generator=torch.Generator().manual_seed(1))
    stored = ts.SimConfig.voxelyze2().replace(cycles=0.5, settle_time=0.05, amplitude=0.1)
    champions = tmp_path / "champions.npz"
    ts.save_robots(champions, robots, metadata={"sim": stored.record()})
    out = tmp_path / "report.json"
    proc = run("--vx2", str(driver), "--robots", str(champions), "-o", str(out),
               "--workers", "1", "amplitude=0.2")
    assert proc.returncode == 0, proc.stderr
    sim = json.loads(out.read_text())["sim"]
    assert (sim["cycles"], sim["settle_time"], sim["voxelyze"]) == (0.5, 0.05, "vx2")
    assert sim["amplitude"] == 0.2  # the override
    assert "compare_voxelyze: the file's stored settings, overridden by amplitude=0.2" \
        in proc.stderr


def test_it_notes_a_setting_voxelyze_cannot_follow():
    cfg = ts.SimConfig.voxelyze2()
    assert caveats("vx2", cfg) == [] and caveats("vx2", cfg.replace(model="lattice")) == []
    (note,) = caveats("vx2", cfg.replace(volumetric=False))
    assert note.startswith("volumetric=false has no Voxelyze counterpart") and "0.35" in note
    assert caveats("vx2", cfg.replace(volumetric=False, poisson_ratio=0.0)) == []
    assert caveats("vx1", ts.SimConfig()) == []  # the default is VX1's physics
    # the default against the library: another Voxelyze, and without its volume effects
    mismatch, volume = caveats("vx2", ts.SimConfig())
    assert mismatch.startswith("comparing voxelyze=vx1 with VX2") and "voxelyze=vx2" in mismatch
    assert volume.startswith("volumetric=false")
    (note,) = caveats("vx1", ts.SimConfig.voxelyze2())
    assert note.startswith("comparing voxelyze=vx2 with VX1")


def test_agreement_statistics():
    a = agreement([1.0, 2.0, 3.0, None, 8.0], [2.0, 4.0, 6.0, 1.0, 16.0])
    assert a["robots_compared"] == 4 and a["spearman"] == pytest.approx(1.0)
    assert a["median_ratio"] == pytest.approx(0.5) and a["ratio_of_means"] == pytest.approx(0.5)
    b = agreement([3.0, 2.0, 1.0], [1.0, 2.0, 3.0])
    assert b["spearman"] == pytest.approx(-1.0)


def test_driver_input_lowers_the_body_and_lists_each_voxel():
    material = torch.zeros(1, 2, 2, 3, dtype=torch.long)
    material[0, 0, 0, 1:] = 2
    material[0, 1, 0, 2] = 1
    robots = ts.Robots(material=material, phase=torch.full((1, 2, 2, 3), 0.25),
                       frequency=torch.tensor([6.0]))
    lines = vx2_input(robots, 0, ts.SimConfig()).splitlines()
    assert lines[0] == "torchsoft-vx2 1" and lines[3] == "3"
    assert sorted(lines[4:]) == ["0 0 0 2 0.25 0", "0 0 1 2 0.25 0", "1 0 1 1 0.25 0"]
    assert lines[2].split()[-1] == "6.0"
