"""scripts/bench.py and scripts/profile_beam.py print the figures the README and the docs quote,
as JSON."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench.py"


@pytest.mark.parametrize("model", ["beam", "lattice"])
def test_bench_prints_consistent_json(model):
    out = subprocess.run([sys.executable, str(SCRIPT), "--steps", "50", "--no-genome",
                          "--threads", "1", "--cases", "3x4", "--repeats", "1", "--model", model],
                         capture_output=True, text=True, check=True).stdout
    report = json.loads(out)
    assert report["settings"]["model"] == model
    assert report["settings"]["ran"] in ("native", "eager")
    (case,) = report["physics"]
    assert (case["R"], case["B"], case["diverged"]) == (3, 4, 0)
    assert case["evaluations_per_s"] > 0 and case["node_steps_per_s"] > 0
    # A full evaluation lasts the settle plus 20 cycles at 5-10 Hz: 2.5-4.5 s of steps.
    assert 2.5 <= case["steps_per_evaluation"] * case["dt_s"] <= 4.5 + 1e-3


@pytest.mark.parametrize("voxelyze", ["vx1", "vx2"])
def test_profile_beam_prints_every_stage_and_shares_of_the_wall_time(voxelyze):
    script = SCRIPT.with_name("profile_beam.py")
    out = subprocess.run([sys.executable, str(script), "--cases", "4x4", "--threads", "1",
                          "--cycles", "1", "--voxelyze", voxelyze],
                         capture_output=True, text=True, check=True).stdout
    report = json.loads(out)
    assert report["voxelyze"] == voxelyze
    (case,) = report["cases"]
    assert (case["R"], case["B"]) == (4, 4) and case["robot_steps"] > 0
    share = case["stage_share"]
    assert set(share) == {"clock", "links", "near_lists", "contacts", "voxels", "tile_copies",
                          "volume", "outside"}
    if voxelyze == "vx2":
        assert share["volume"] > 0.01  # the volumetric stress's per-voxel terms
    else:  # VX1 has none: its timer only opens and closes
        assert share["volume"] < 0.01
    assert sum(share.values()) == pytest.approx(1.0, abs=0.02)  # one thread: stages + rest
    assert share["links"] > 0 and case["stage_ns_per_robot_step"]["links"] > 0


def test_the_cpu_is_named_with_its_family_model_and_vector_width(monkeypatch):
    sys.path.insert(0, str(SCRIPT.parent))
    import bench

    cpuinfo = ("processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 23\nmodel\t\t: 1\n"
               "model name\t: AMD EPYC\nflags\t\t: fpu sse avx avx2 fma\n\n"
               "processor\t: 1\ncpu family\t: 23\nmodel\t\t: 1\nmodel name\t: AMD EPYC\n")

    class FakePath:
        def __init__(self, _):
            pass

        def read_text(self):
            return cpuinfo

    monkeypatch.setattr(bench, "Path", FakePath)
    assert bench._cpu_name() == "AMD EPYC (family 23 model 1, AVX2)"
    cpuinfo = cpuinfo.replace("avx2 fma", "avx2 avx512f fma")
    assert bench._cpu_name() == "AMD EPYC (family 23 model 1, AVX512F)"
