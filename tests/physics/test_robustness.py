"""Divergence is contained; bad input gets an error that names the field."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import block, random_robots, robots

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("backend", ["eager", "native"])
def test_an_unstable_robot_is_marked_diverged_and_the_others_are_untouched(backend):
    soft = random_robots(3, (3, 3, 3), seed=6, fill=0.9)
    hard = soft[1].material.clone()
    hard[hard > 0] = 3  # 100x stiffer: the soft robots' time step is 10x too long for it
    batch = ts.Robots.cat([soft[0], ts.Robots(material=hard, phase=soft[1].phase,
                                              frequency=soft[1].frequency), soft[2]])
    base = ts.SimConfig(model="lattice", cycles=2.0, settle_time=0.1, backend=backend)
    dt = float(ts.simulate(soft[0], base).dt[0])
    cfg = base.replace(dt=dt)
    res = ts.simulate(batch, cfg)
    assert res.diverged.tolist() == [False, True, False]
    assert res.fitness[1] == -torch.inf
    assert torch.isfinite(res.fitness[[0, 2]]).all()
    alone = ts.simulate(ts.Robots.cat([soft[0], soft[2]]), cfg)
    assert torch.equal(res.fitness[[0, 2]], alone.fitness)


def mixed_body(seed: int, index: int, R: int = 8) -> ts.Robots:
    """One of 8 random connected R^3 bodies, 60% full, 10% of it hard, the rest muscle or
    passive, unactuated (largest component, as evolution's bodies)."""
    from torchsoft.body import largest_component

    g = torch.Generator().manual_seed(seed)
    present = largest_component(torch.rand(8, R, R, R, generator=g) < 0.6)
    kind = torch.rand(8, R, R, R, generator=g)
    material = torch.where(kind < 0.1, 3, torch.where(kind < 0.55, 2, 1)) * present
    return ts.Robots(material=material[index:index + 1], phase=torch.zeros(1, R, R, R),
                     frequency=torch.full((1,), 8.0))


@pytest.mark.parametrize("preset", ["vx1", "vx2"])
def test_a_resting_body_of_hard_and_soft_voxels_does_not_diverge(preset):
    # body 2 of seed 1 diverged within 0.5 s under VX2's volumetric stress before its
    # strain split was capped (body.strain_weights), at any dt and in either dtype
    body = mixed_body(1, 2)
    assert bool((body.material == 3).any()) and bool((body.material == 1).any())
    make = ts.SimConfig if preset == "vx1" else ts.SimConfig.voxelyze2
    res = ts.simulate(body, make(amplitude=0.0, settle_time=0.5, cycles=0.0001,
                                 dtype="float64"))
    assert not bool(res.diverged.any())
    rest = float(np.nanmax(np.abs(res.voxel_centers[..., 2].numpy() - 0)))  # still a body
    assert rest > 0.01 * 2  # it did not collapse flat


def test_every_robot_gets_a_stable_step_of_its_own():
    soft = random_robots(1, (3, 3, 3), seed=6, fill=0.9)
    hard = ts.Robots(material=torch.where(soft.material > 0, 3, 0), phase=soft.phase,
                     frequency=soft.frequency)
    res = ts.simulate(ts.Robots.cat([soft, hard]), ts.SimConfig(model="lattice",
                                                                cycles=1.0, settle_time=0.1))
    assert not res.diverged.any()
    assert float(res.dt[0] / res.dt[1]) == pytest.approx(10.0, rel=0.05)  # dt ~ 1/sqrt(E)


def test_an_empty_robot_is_harmless_but_warned_about():
    material = torch.stack([block(2, 2, 2), torch.zeros(2, 2, 2, dtype=torch.long)])
    with pytest.warns(UserWarning, match=r"^robots: 1 without voxels \(index 1\); their fitness"):
        res = ts.simulate(robots(material), ts.SimConfig(model="lattice", cycles=1.0,
                                                         settle_time=0.05))
    assert res.fitness[1] == 0 and not res.diverged.any()
    assert torch.isnan(res.voxel_centers[1]).all()


def test_an_integer_frequency_is_called_an_integer_not_a_non_positive_one():
    with pytest.raises(ValueError, match=r"^frequency: expected a floating-point tensor \(Hz\), "
                                         r"got torch.int64"):
        ts.Robots(material=torch.ones(1, 2, 2, 2, dtype=torch.long),
                  phase=torch.zeros(1, 2, 2, 2), frequency=torch.tensor([7]))


@pytest.mark.parametrize("change, field", [
    (dict(material=torch.full((1, 2, 2, 2), 7)), "material"),
    (dict(material=torch.ones(2, 2, 2, dtype=torch.long)), "material"),
    (dict(material=torch.ones(1, 2, 2, 2)), "material"),
    (dict(phase=torch.zeros(1, 2, 2, 3)), "phase"),
    (dict(phase=torch.full((1, 2, 2, 2), float("nan"))), "phase"),
    (dict(frequency=torch.zeros(1)), "frequency"),
    (dict(frequency=torch.tensor([-2.0])), "frequency"),
    (dict(frequency=torch.ones(2)), "frequency"),
    (dict(fixed=torch.zeros(1, 2, 2, 2)), "fixed"),
])
def test_bad_robots_raise_errors_naming_the_field(change, field):
    args = dict(material=torch.ones(1, 2, 2, 2, dtype=torch.long), phase=torch.zeros(1, 2, 2, 2),
                frequency=torch.ones(1))
    args.update(change)
    with pytest.raises(ValueError, match=f"^{field}:"):
        ts.Robots(**args)


@pytest.mark.parametrize("change, field", [
    (dict(youngs_modulus=-1.0), "youngs_modulus"),
    (dict(density=0.0), "density"),
    (dict(gravity=(0.0, -9.81)), "gravity"),
    (dict(gravity=(0.0, 0.0, float("inf"))), "gravity"),
    (dict(kinetic_friction=2.0), "kinetic_friction"),
    (dict(internal_damping=-0.1), "internal_damping"),
    (dict(dt_fraction=0.0), "dt_fraction"),
    (dict(dt_fraction=5.0), "dt_fraction"),
    (dict(dt_fraction=1.0001), "dt_fraction"),
    (dict(dt=-1e-4), "dt"),
    (dict(amplitude=1.5), "amplitude"),
    (dict(fitness="z"), "fitness"),
    (dict(dtype="float16"), "dtype"),
    (dict(device="tpu"), "device"),
    (dict(device="banana"), "device"),
    (dict(backend="fast"), "backend"),
    (dict(check_every=0), "check_every"),
])
def test_bad_settings_raise_errors_naming_the_field(change, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        ts.SimConfig(model="lattice", **change)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_a_torch_dtype_is_accepted_and_recorded_by_name(dtype):
    cfg = ts.SimConfig(dtype=dtype)
    assert cfg.torch_dtype == dtype and cfg.dtype == str(dtype).removeprefix("torch.")
    assert json.loads(json.dumps(dataclasses.asdict(cfg)))["dtype"] == cfg.dtype
    with pytest.raises(ValueError, match=r"^dtype: must be one of \['float32', 'float64'\], "
                                         r"got 'float16'"):
        ts.SimConfig(dtype=torch.float16)


def test_dt_fraction_is_a_fraction_of_the_stability_limit():
    assert ts.SimConfig(dt_fraction=1.0).dt_fraction == 1.0
    with pytest.raises(ValueError, match=r"^dt_fraction: must be in \(0, 1\].* got 5"):
        ts.SimConfig(dt_fraction=5)


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message without CUDA")
def test_cuda_without_a_gpu_is_a_clear_error():
    with pytest.raises(ValueError, match="^device: 'cuda' requested but CUDA is not available"):
        ts.SimConfig(model="lattice", device="cuda")


def test_record_every_must_be_positive():
    with pytest.raises(ValueError, match="^record_every:"):
        ts.simulate(robots(block(1, 1, 1)), ts.SimConfig(model="lattice"), record_every=0)


def test_robot_file_round_trip(tmp_path):
    bots = random_robots(3, (3, 4, 2), seed=9)
    fixed = torch.zeros_like(bots.material, dtype=torch.bool)
    fixed[0, 0] = True
    bots = ts.Robots(material=bots.material, phase=bots.phase, frequency=bots.frequency,
                     fixed=fixed)
    path = ts.save_robots(tmp_path / "r.npz", bots, metadata={"fitness": [1.5, 2.0, 3.0]})
    back, meta = ts.load_robots_with_metadata(path)
    assert torch.equal(back.material, bots.material)
    assert torch.equal(back.phase, bots.phase)
    assert torch.equal(back.frequency, bots.frequency)
    assert torch.equal(back.fixed, bots.fixed)
    assert meta == {"fitness": [1.5, 2.0, 3.0]}
    with np.load(path) as z:  # readable without torchsoft
        assert z["material"].dtype == np.uint8 and str(z["format"]) == "torchsoft-robots"


def test_bad_robot_files_raise_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="^robot file: .* does not exist"):
        ts.load_robots(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="^robot file: .* is a directory") as err:
        ts.load_robots(tmp_path)
    assert "does not exist" not in str(err.value)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="^robot file: .* is not a .npz archive") as err:
        ts.load_robots(junk)
    assert "pickle" not in str(err.value)  # numpy's hint is no help to the user
    # ... but what a robot file must hold is
    for word in ("save_robots", "format='torchsoft-robots'", "material [B, X, Y, Z]",
                 "phase", "frequency [B]"):
        assert word in str(err.value)
    good = ts.save_robots(tmp_path / "good.npz", robots(block(2, 2, 2)))
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:200])
    corrupt = tmp_path / "corrupt.npz"
    data = bytearray(good.read_bytes())
    data[100:400] = bytes(300)
    corrupt.write_bytes(bytes(data))
    for bad in (cut, corrupt):
        with pytest.raises(ValueError, match="^robot file: .* is a truncated or corrupt .npz "
                                             "archive; a robot file is"):
            ts.load_robots(bad)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(ValueError, match="^robot file: .* lacks format='torchsoft-robots'; a "):
        ts.load_robots(other)
    partial = tmp_path / "partial.npz"
    np.savez(partial, format=np.array("torchsoft-robots"), version=np.array(1),
             material=np.ones((1, 2, 2, 2), np.uint8), frequency=np.ones(1))
    with pytest.raises(ValueError, match="^robot file: .* has no array 'phase'"):
        ts.load_robots(partial)
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, format=np.array("torchsoft-robots"), version=np.array(1),
             material=np.full((1, 2, 2, 2), 9, np.uint8), phase=np.zeros((1, 2, 2, 2)),
             frequency=np.ones(1))
    with pytest.raises(ValueError, match="^material: unknown material code 9"):
        ts.load_robots(wrong)


def test_simulate_script_prints_each_robots_result_as_json(tmp_path):
    bots = random_robots(2, (3, 3, 3), seed=1)
    path = ts.save_robots(tmp_path / "r.npz", bots)
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), str(path),
                          "settle_time=0.05", "cycles=1"],
                         capture_output=True, text=True, check=True, cwd=ROOT)
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    expected = ts.simulate(bots, ts.SimConfig(settle_time=0.05, cycles=1.0))  # the default model
    assert [r["robot"] for r in rows] == [0, 1]
    assert [r["fitness"] for r in rows] == pytest.approx(expected.fitness.tolist(), rel=1e-6)
    assert all(r["diverged"] is False and len(r["displacement"]) == 3 for r in rows)


def test_simulate_script_uses_the_files_stored_settings_and_overrides_win(tmp_path):
    bots = random_robots(1, (3, 3, 3), seed=4)
    stored = ts.SimConfig(settle_time=0.05, cycles=1.0, amplitude=0.3, dtype="float64")
    recorded = float(ts.simulate(bots, stored).fitness[0])
    path = ts.save_robots(tmp_path / "champion.npz", bots, metadata={
        "fitness": recorded, "sim": {**dataclasses.asdict(stored), "device": "cuda:7"}})

    def run(*overrides):
        out = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), str(path),
                              *overrides], capture_output=True, text=True, check=True, cwd=ROOT)
        return json.loads(out.stdout), out.stderr

    row, note = run()
    assert row["fitness"] == pytest.approx(recorded, rel=1e-9)
    assert row["recorded_fitness"] == recorded
    assert "stored settings" in note and "amplitude=0.3" in note and "dtype=float64" in note
    assert "world=" not in note  # the default flat world is not called a change
    default = float(ts.simulate(bots, ts.SimConfig(settle_time=0.05, cycles=1.0)).fitness[0])
    assert abs(default - recorded) > 1e-3 * abs(recorded)  # the stored settings matter
    row, note = run("cycles=2")
    expected = float(ts.simulate(bots, stored.replace(cycles=2.0)).fitness[0])
    assert row["fitness"] == pytest.approx(expected, rel=1e-9)
    assert abs(expected - recorded) > 1e-3 * abs(recorded)
    assert "overridden by cycles=2.0" in note


def test_a_file_that_predates_a_setting_replays_as_it_was_made(tmp_path):
    # A champion saved before SimConfig.voxelyze existed records no "voxelyze": it ran the
    # Voxelyze library's physics (VX2), and simulate.py must re-simulate it so
    # (config.UNRECORDED), not with today's default (VX1). One saved before the volumetric
    # stress existed records neither: VX2 without it.
    bots = random_robots(1, (3, 3, 3), seed=6)
    today = ts.SimConfig(settle_time=0.05, cycles=1.0)
    default = float(ts.simulate(bots, today).fitness[0])
    vx2 = ts.SimConfig.voxelyze2
    eras = {"before voxelyze": (True, ("voxelyze",)),
            "before volumetric": (False, ("voxelyze", "volumetric"))}
    for era, (volumetric, unrecorded) in eras.items():
        made = vx2(settle_time=0.05, cycles=1.0, volumetric=volumetric)
        recorded = float(ts.simulate(bots, made).fitness[0])
        assert abs(default - recorded) > 1e-4 * abs(recorded), era  # the settings matter
        sim = dataclasses.asdict(made)
        for name in unrecorded:
            del sim[name]
        path = ts.save_robots(tmp_path / "old.npz", bots,
                              metadata={"fitness": recorded, "sim": sim})
        out = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), str(path)],
                             capture_output=True, text=True, check=True, cwd=ROOT)
        assert json.loads(out.stdout)["fitness"] == pytest.approx(recorded, rel=1e-9), era
        assert "voxelyze=vx2" in out.stderr, era
        assert ("volumetric=True" in out.stderr) == made.volumetric, era


def test_simulate_script_reports_bad_input_without_a_traceback(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"),
                          str(tmp_path / "nope.npz")], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 2
    assert "does not exist" in out.stderr and "Traceback" not in out.stderr
    path = ts.save_robots(tmp_path / "r.npz", random_robots(1, (2, 2, 2)))
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), str(path),
                          "dt_fraction=-1"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 2 and "dt_fraction:" in out.stderr


def test_simulate_script_says_when_the_file_was_evaluated_by_other_physics_code(tmp_path):
    from torchsoft.physics.model import physics_code

    bots = random_robots(1, (3, 3, 3), seed=2)
    cfg = ts.SimConfig(settle_time=0.05, cycles=1.0)
    sim = dataclasses.asdict(cfg)

    def note_for(code):
        path = ts.save_robots(tmp_path / "c.npz", bots,
                              metadata={"sim": sim, "physics_code": code})
        out = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), str(path)],
                             capture_output=True, text=True, check=True, cwd=ROOT)
        return out.stderr

    assert "physics code" not in note_for(physics_code(cfg))
    note = note_for("beam:000000000000")
    assert "evaluated by physics code beam:000000000000, this is " + physics_code(cfg) in note


def test_the_physics_code_follows_the_kernel_source_and_its_headers(tmp_path):
    from torchsoft.physics import cpu_kernel

    (tmp_path / "part.h").write_text("int f();\n")
    source = tmp_path / "k.cpp"
    source.write_text('#include "part.h"\nint g() { return f(); }\n')
    before = cpu_kernel.source_digest(source)
    assert before == cpu_kernel.source_digest(source) and len(before) == 12
    (tmp_path / "part.h").write_text("int f(int);\n")
    assert cpu_kernel.source_digest(source) != before
