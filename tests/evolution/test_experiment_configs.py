"""conf/experiment/ composes: every sweep point of every experiment is a valid run (issue 7).

Compose only: the sweeps are expanded with Hydra's own override parser, each point is
composed with ``hydra.compose`` and validated, and nothing is run.
"""

import importlib.util
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import open_dict

from torchsoft.evolution.settings import validate

ROOT = Path(__file__).resolve().parents[2]


def _evolve_module():
    spec = importlib.util.spec_from_file_location("evolve_script", ROOT / "scripts" / "evolve.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # registers the evolve_schema structured config
    return module


EVOLVE = _evolve_module()


def _compose(overrides, hydra_config=False):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=overrides,
                       return_hydra_config=hydra_config)


def _sweep_points(experiment: str) -> list[list[str]]:
    """The override lists that ``evolve.py -m +experiment=<experiment>`` launches."""
    cfg = _compose([f"+experiment={experiment}"], hydra_config=True)
    params = cfg.hydra.sweeper.params or {}
    parsed = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
    points = [[]]
    for o in parsed:
        values = list(o.sweep_string_iterator()) if o.is_sweep_override() else [o.value()]
        points = [[*p, f"{o.get_key_element()}={v}"] for p in points for v in values]
    return [[f"+experiment={experiment}", *p] for p in points]


def _settings(overrides):
    cfg = _compose(overrides, hydra_config=True)
    subdir = cfg.hydra.sweep.subdir  # e.g. morph-t0-s1-rlow
    with open_dict(cfg):
        del cfg["hydra"]
    return validate(EVOLVE.to_settings(cfg)), subdir


def _treatments(experiment):
    runs = [_settings(p) for p in _sweep_points(experiment)]
    subdirs = [d for _, d in runs]
    assert len(set(subdirs)) == len(subdirs), f"sweep subdirs collide: {subdirs}"
    return [s for s, _ in runs]


def test_paper_low_sweeps_the_three_protections_at_r5():
    runs = _treatments("paper_low")
    assert sorted(s.protection for s in runs) == ["control", "morph", "none"]
    for s in runs:
        assert (s.resolution, s.seed, s.trials, s.generations, s.population) == (5, 1, 30, 5000, 25)
        assert (s.sim["settle_time"], s.sim["cycles"]) == (0.5, 20.0)
        assert s.threshold == 0.0


def test_paper_high_sweeps_the_four_treatments_of_the_paper():
    runs = _treatments("paper_high")
    got = sorted((s.protection, s.threshold if s.protection == "morph" else None) for s in runs)
    assert got == [("control", None), ("morph", 0.0), ("morph", 0.2), ("none", None)]
    for s in runs:
        assert (s.resolution, s.trials, s.generations, s.population) == (10, 30, 5000, 25)
        assert s.sim["cycles"] == 20.0


def test_threshold_sweep_covers_the_seven_thresholds_with_morph():
    runs = _treatments("threshold_sweep")
    assert sorted(s.threshold for s in runs) == [0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert {s.protection for s in runs} == {"morph"}
    assert {(s.trials, s.generations) for s in runs} == {(30, 5000)}


def test_threshold_sweep_composes_at_low_resolution():
    s, _ = _settings(["+experiment=threshold_sweep", "resolution=low", "threshold=0.05"])
    assert (s.resolution, s.threshold) == (5, 0.05)


def test_small_is_a_reduced_reproduction_of_paper_low():
    runs = _treatments("small")
    assert sorted(s.protection for s in runs) == ["control", "morph", "none"]
    for s in runs:
        assert s.resolution == 5 and s.population == 25
        assert s.trials >= 10  # one tensor batch of >= 10 trials per treatment
        assert 0 < s.generations < 5000
        assert s.sim["cycles"] < 20.0 and s.sim["settle_time"] > 0
        assert s.generations % s.checkpoint_every == 0


@pytest.mark.parametrize("treatment", ["morph_t0.2", "morph_t0", "control", "none"])
def test_one_paper_high_treatment_can_be_run_alone(treatment):
    s, _ = _settings(["+experiment=paper_high", f"+experiment/high_treatment={treatment}"])
    assert s.protection == treatment.split("_")[0]
    if treatment.startswith("morph"):
        assert s.threshold == float(treatment.removeprefix("morph_t"))


@pytest.mark.parametrize("group, preset", [(None, "vx1"), ("vx1", "vx1"), ("vx2", "vx2")])
def test_the_physics_group_picks_the_beam_models_voxelyze(group, preset):
    import torchsoft as ts

    s, _ = _settings([] if group is None else [f"physics={group}"])
    sim = ts.SimConfig(**{k: v for k, v in s.sim.items() if v is not None})
    want = ts.SimConfig() if preset == "vx1" else ts.SimConfig.voxelyze2()
    assert (sim.voxelyze, sim.volumetric) == (want.voxelyze, want.volumetric)
    # a field set on the command line still wins over the group
    s, _ = _settings(["physics=vx2", "sim.volumetric=false"])
    assert (s.sim["voxelyze"], s.sim["volumetric"]) == ("vx2", False)
