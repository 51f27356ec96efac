"""conf/ composes into EvolveSettings; the user-facing keys of issue 4 exist."""

import dataclasses
import importlib.util
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from torchsoft.evolution.settings import EvolveSettings, validate
from torchsoft.genome import GenomeConfig
from torchsoft.physics.config import SimConfig

ROOT = Path(__file__).resolve().parents[2]


def _evolve_module():
    spec = importlib.util.spec_from_file_location("evolve_script", ROOT / "scripts" / "evolve.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _defaults(cls, *leave_out):
    """Every field's default as the composed config holds it (tuples become lists, a
    frozen dataclass such as the World a dict of its fields)."""
    def held(value):
        if dataclasses.is_dataclass(value):
            return dataclasses.asdict(value)
        return list(value) if isinstance(value, tuple) else value

    return {f.name: held(f.default) for f in dataclasses.fields(cls) if f.name not in leave_out}


def _compose(overrides):
    evolve = _evolve_module()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=evolve.without_plus(overrides))
    return evolve.to_settings(cfg)


def test_defaults_are_the_demo_with_morph_protection():
    s = _compose([])
    assert isinstance(s, EvolveSettings)
    assert (s.protection, s.threshold, s.resolution, s.population, s.trials) == \
        ("morph", 0.0, "low", 25, 1)
    assert validate(s).resolution == 5


@pytest.mark.parametrize("protection", ["none", "morph", "control"])
def test_protection_group_sets_the_key(protection):
    assert _compose([f"protection={protection}"]).protection == protection


@pytest.mark.parametrize(("value", "r"), [("low", 5), ("high", 10), ("7", 7)])
def test_resolution_accepts_names_and_ints(value, r):
    assert validate(_compose([f"resolution={value}"])).resolution == r


@pytest.mark.parametrize("name", ["paper_low", "paper_high"])
def test_experiments_compose(name):
    s = _compose([f"+experiment={name}"])
    assert (s.trials, s.generations, s.population) == (30, 5000, 25)
    assert validate(s).resolution == (5 if name == "paper_low" else 10)
    assert s.threshold == (0.0 if name == "paper_low" else 0.2)
    assert s.sim["cycles"] == 20.0


@pytest.mark.parametrize(("key", "value", "match"), [
    ("threshold", 1.5, "threshold: must be a fraction in \\[0, 1\\]"),
    ("threshold", -0.1, "threshold"),
    ("population", 0, "population: must be an int >= 1"),
    ("resolution", 1, "resolution: must be 'low' \\(R=5\\), 'high' \\(R=10\\) or an int >= 2"),
    ("resolution", "medium", "resolution"),
    ("device", "tpu", "device:"),
    ("protection", "both", "protection: must be one of none, morph, control"),
])
def test_bad_values_name_the_key(key, value, match):
    s = _compose([])
    setattr(s, key, value)
    with pytest.raises(ValueError, match=match):
        validate(s)


@pytest.mark.parametrize("plus", ["", "+"])
def test_any_sim_or_genome_field_can_be_set_with_or_without_a_plus(plus):
    s = _compose([f"{plus}sim.dtype=float64", f"{plus}sim.backend=eager",
                  f"{plus}genome.weight_sigma=0.3"])
    set_here = {"settle_time": 0.2, "cycles": 8.0, "dtype": "float64", "backend": "eager"}
    assert s.sim == {**_defaults(SimConfig, "device"), **set_here}  # device: the run's
    assert s.genome == {**_defaults(GenomeConfig), "weight_sigma": 0.3}


@pytest.mark.parametrize("override", ["sim.cylces=3", "genome.weigth_sigma=0.3"])
def test_a_misspelt_sim_or_genome_key_is_an_error_naming_it(override):
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match=override.split("=")[0]):
        _compose([override])


def test_a_misspelt_key_added_with_a_plus_is_refused_by_the_run(tmp_path):
    from torchsoft.evolution.run import run_evolution

    s = _compose(["+sim.cylces=3"])
    with pytest.raises(ValueError, match="^sim.cylces: unknown setting; allowed: "):
        run_evolution(s, tmp_path)
