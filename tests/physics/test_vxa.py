"""VXA export: the file parses, and its settings, layers, materials and phases are the robot's."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import torch

import torchsoft as ts

ROOT = Path(__file__).resolve().parents[2]
VXA_DIGIT_TO_CODE = {"0": 0, "1": 1, "3": 2, "2": 3}  # VXA palette ID -> torchsoft code


def sample_robots() -> ts.Robots:
    """Two robots; the first mixes every material, has a fixed voxel and an empty bottom layer."""
    g = torch.Generator().manual_seed(3)
    material = torch.zeros(2, 4, 3, 5, dtype=torch.long)
    material[0, :, :, 1:3] = torch.randint(1, 4, (4, 3, 2), generator=g)
    material[0, 0, 0, 3] = 2
    material[1, :2, :2, :2] = 1
    phase = torch.rand(2, 4, 3, 5, generator=g, dtype=torch.float64) * 2 - 1
    fixed = torch.zeros(2, 4, 3, 5, dtype=torch.bool)
    fixed[0, 3, 2, 1] = True
    return ts.Robots(material=material, phase=phase, frequency=torch.tensor([6.25, 8.0]),
                     fixed=fixed)


def parse(path: Path) -> ET.Element:
    root = ET.parse(path).getroot()
    assert root.tag == "VXA"
    return root


def number(root: ET.Element, path: str) -> float:
    text = root.findtext(path)
    assert text is not None, f"missing {path}"
    return float(text)


def decode_layers(root: ET.Element) -> tuple[np.ndarray, np.ndarray]:
    """Material codes and phases [X, Y, Z] from the authors' layer encoding."""
    s = root.find("VXC/Structure")
    nx, ny, nz = (int(s.findtext(k)) for k in ("X_Voxels", "Y_Voxels", "Z_Voxels"))
    layers = [e.text for e in s.findall("Data/Layer")]
    phases = [e.text for e in s.findall("PhaseOffset/Layer")]
    assert len(layers) == len(phases) == nz
    material = np.zeros((nx, ny, nz), dtype=np.int64)
    phase = np.zeros((nx, ny, nz))
    for z in range(nz):
        assert len(layers[z]) == nx * ny
        values = [v for v in phases[z].split(",") if v.strip()]
        assert len(values) == nx * ny
        for n in range(nx * ny):  # cell index x + X*y
            x, y = n % nx, n // nx
            material[x, y, z] = VXA_DIGIT_TO_CODE[layers[z][n]]
            phase[x, y, z] = float(values[n])
    return material, phase


def test_layers_and_phases_round_trip_with_empty_bottom_layers_dropped(tmp_path):
    robots = sample_robots()
    root = parse(ts.save_vxa(tmp_path / "r.vxa", robots, index=0))
    material, phase = decode_layers(root)
    want = robots.material[0].numpy()[:, :, 1:]  # layer z=0 is empty
    assert material.shape == (4, 3, 4)
    np.testing.assert_array_equal(material, want)
    np.testing.assert_array_equal(phase, robots.phase[0].numpy()[:, :, 1:])


def test_settings_follow_simconfig_and_the_robot(tmp_path):
    robots = sample_robots()
    cfg = ts.SimConfig(dt_fraction=0.5, internal_damping=0.7, global_damping=0.02,
                       floor_damping=0.6, settle_time=0.25, cycles=4.0, amplitude=0.2,
                       gravity=(0.0, 0.0, -3.0), voxel_size=0.02)
    root = parse(ts.save_vxa(tmp_path / "r.vxa", robots, cfg, index=1, fitness_file="fit.xml"))
    sim = "Simulator/"
    assert number(root, sim + "Integration/DtFrac") == 0.5
    assert number(root, sim + "Damping/BondDampingZ") == 0.7
    assert number(root, sim + "Damping/SlowDampingZ") == 0.02
    assert number(root, sim + "Damping/ColDampingZ") == 0.6
    assert number(root, sim + "Collisions/SelfColEnabled") == 1
    assert number(root, sim + "StopCondition/StopConditionType") == 2
    assert math.isclose(number(root, sim + "StopCondition/StopConditionValue"), 0.25 + 4 / 8.0)
    assert number(root, sim + "StopCondition/InitCmTime") == 0.25
    assert root.findtext(sim + "GA/FitnessFileName") == "fit.xml"
    assert number(root, sim + "GA/WriteFitnessFile") == 1
    env = "Environment/"
    assert number(root, env + "Gravity/GravAcc") == -3.0
    assert number(root, env + "Gravity/GravEnabled") == 1
    assert number(root, env + "Gravity/FloorEnabled") == 1
    assert math.isclose(number(root, env + "Thermal/TempPeriod"), 1 / 8.0)
    assert number(root, "VXC/Lattice/Lattice_Dim") == 0.02
    muscle = root.find("VXC/Palette/Material[@ID='3']/Mechanical")
    # VX1 runs a muscle at CTE (TempAmp - TempBase): the amplitude of the config
    swing = number(root, env + "Thermal/TempAmp") - number(root, env + "Thermal/TempBase")
    assert math.isclose(float(muscle.findtext("CTE")) * swing, 0.2)
    assert root.find("Environment/Fixed_Regions/NumFixed").text == "0"  # robot 1 has none
    off = parse(ts.save_vxa(tmp_path / "off.vxa", robots, cfg.replace(self_collision=False,
                                                                      floor=False), index=1))
    assert number(off, sim + "Collisions/SelfColEnabled") == 0
    assert number(off, env + "Gravity/FloorEnabled") == 0


def test_the_papers_amplitude_is_written_as_the_authors_files_have_it(tmp_path):
    # the authors' writer: TempAmp 39, TempBase 25, CTE 0.01, i.e. +-14% in VX1
    root = parse(ts.save_vxa(tmp_path / "r.vxa", sample_robots(), ts.SimConfig(), index=1))
    assert math.isclose(number(root, "Environment/Thermal/TempAmp"), 39.0)
    assert number(root, "Environment/Thermal/TempBase") == 25.0


def test_materials_carry_moduli_density_poisson_and_friction(tmp_path):
    cfg = ts.SimConfig(youngs_modulus=2e6, hard_modulus=3e8, density=5e5, static_friction=0.9,
                       kinetic_friction=0.4, poisson_ratio=0.3)
    root = parse(ts.save_vxa(tmp_path / "r.vxa", sample_robots(), cfg, index=0))
    mats = {m.get("ID"): m.find("Mechanical") for m in root.findall("VXC/Palette/Material")}
    assert set(mats) == {"1", "2", "3", "4", "5"}
    moduli = {mid: float(m.findtext("Elastic_Mod")) for mid, m in mats.items()}
    assert (moduli["1"], moduli["2"], moduli["3"]) == (2e6, 3e8, 2e6)
    for mid in ("1", "2", "3"):
        m = mats[mid]
        assert float(m.findtext("Density")) == 5e5
        assert float(m.findtext("Poissons_Ratio")) == 0.3
        assert float(m.findtext("uStatic")) == 0.9
        assert float(m.findtext("uDynamic")) == 0.4
    assert float(mats["1"].findtext("CTE")) == 0 and float(mats["2"].findtext("CTE")) == 0
    assert float(mats["3"].findtext("CTE")) > 0


def test_fixed_voxels_become_boxes_that_hold_only_their_centres(tmp_path):
    robots = sample_robots()
    root = parse(ts.save_vxa(tmp_path / "r.vxa", robots, index=0))
    regions = root.findall("Environment/Boundary_Conditions/FRegion")
    assert root.findtext("Environment/Boundary_Conditions/NumBCs") == "1"
    assert len(regions) == 1 and regions[0].findtext("DofFixed") == "63"
    shape = np.array([4, 3, 4])  # after dropping the empty bottom layer
    lo = np.array([float(regions[0].findtext(k)) for k in "XYZ"])
    hi = lo + np.array([float(regions[0].findtext("d" + k)) for k in "XYZ"])
    centres = (np.argwhere(np.ones(tuple(shape))) + 0.5) / shape
    inside = np.argwhere(np.all((centres >= lo) & (centres <= hi), axis=1)).ravel()
    assert [tuple(np.argwhere(np.ones(tuple(shape)))[i]) for i in inside] == [(3, 2, 0)]


@pytest.mark.parametrize("kwargs, field", [
    ({}, "index"),                                       # two robots, no index
    ({"index": 2}, "index"),
    ({"index": 0, "cfg": ts.SimConfig(gravity=(1.0, 0.0, -9.81))}, "gravity"),
    ({"index": 0, "cfg": ts.SimConfig(dt=1e-4)}, "dt"),
    ({"index": 0, "fitness_file": ""}, "fitness_file"),
])
def test_bad_input_names_the_field(tmp_path, kwargs, field):
    with pytest.raises(ValueError, match=field):
        ts.save_vxa(tmp_path / "r.vxa", sample_robots(), **kwargs)


def test_an_empty_robot_is_refused(tmp_path):
    robots = ts.Robots(material=torch.zeros(1, 2, 2, 2, dtype=torch.long),
                       phase=torch.zeros(1, 2, 2, 2), frequency=torch.tensor([5.0]))
    with pytest.raises(ValueError, match="no voxels"):
        ts.save_vxa(tmp_path / "r.vxa", robots)


def test_export_script_writes_one_file_per_robot(tmp_path):
    src = tmp_path / "robots.npz"
    ts.save_robots(src, sample_robots())
    proc = subprocess.run([sys.executable, str(ROOT / "scripts/export_vxa.py"), str(src),
                           "-o", str(tmp_path / "out.vxa"), "cycles=3"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    paths = [tmp_path / "out_0.vxa", tmp_path / "out_1.vxa"]
    assert proc.stdout.split() == [str(p) for p in paths]
    root = parse(paths[1])
    assert math.isclose(number(root, "Simulator/StopCondition/StopConditionValue"), 0.5 + 3 / 8)
    bad = subprocess.run([sys.executable, str(ROOT / "scripts/export_vxa.py"), str(src),
                          "--index", "5"], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "index" in bad.stderr


def test_export_script_uses_the_settings_the_file_stores(tmp_path):
    src = tmp_path / "champion.npz"
    robots = sample_robots()
    ts.save_robots(src, robots, metadata={"sim": {"settle_time": 0.2, "cycles": 8.0}})
    run = [sys.executable, str(ROOT / "scripts/export_vxa.py"), str(src), "--index", "1"]
    proc = subprocess.run(run + ["-o", str(tmp_path / "a.vxa")], capture_output=True,
                          text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "stored settings" in proc.stderr and "cycles=8.0" in proc.stderr
    root = parse(tmp_path / "a.vxa")
    assert math.isclose(number(root, "Simulator/StopCondition/InitCmTime"), 0.2)
    assert math.isclose(number(root, "Simulator/StopCondition/StopConditionValue"), 0.2 + 8 / 8)
    # an override still wins over the stored value
    proc = subprocess.run(run + ["-o", str(tmp_path / "b.vxa"), "cycles=4"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0 and "overridden by cycles=4.0" in proc.stderr, proc.stderr
    root = parse(tmp_path / "b.vxa")
    assert math.isclose(number(root, "Simulator/StopCondition/StopConditionValue"), 0.2 + 4 / 8)


VX1 = os.environ.get("TORCHSOFT_VX1") or shutil.which("voxelyze")


@pytest.mark.slow
@pytest.mark.skipif(not VX1, reason="set TORCHSOFT_VX1 to the paper-era voxelyze binary")
def test_the_paper_era_voxelyze_runs_the_file(tmp_path):
    robots = sample_robots()
    fit = tmp_path / "fit.xml"
    ts.save_vxa(tmp_path / "r.vxa", robots, ts.SimConfig(cycles=2.0), index=1,
                fitness_file=str(fit))
    subprocess.run([VX1, "-f", str(tmp_path / "r.vxa")], capture_output=True, cwd=tmp_path)
    distance = float(ET.parse(fit).getroot().findtext("Fitness/Distance"))
    assert math.isfinite(distance) and distance >= 0
