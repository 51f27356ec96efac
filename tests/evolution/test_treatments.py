"""Several treatments in one tensor batch: each trial equals its run alone (SPEC section 4)."""

import json

import pytest

from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import Treatment, treatments_of, validate

from .test_config import _compose

MIXED = ["none", {"protection": "morph", "threshold": 0.1}, "control"]
SINGLE = [("none", 0.0), ("morph", 0.1), ("control", 0.0)]


def _rows_of(h, protection, seed):
    rows = [i for i, (p, t) in enumerate(zip(h["protection"], h["trial"], strict=True))
            if p == protection and t == seed]
    return {k: [v[i] for i in rows] for k, v in h.items()}


@pytest.fixture(scope="module")
def mixed(tmp_path_factory, toy, settings, history):
    d = tmp_path_factory.mktemp("mixed")
    run_evolution(settings(treatments=MIXED, seed=3, trials=2, generations=8), d, evaluate=toy)
    return d, history(d)


def test_each_trial_of_a_mixed_run_equals_its_run_alone(mixed, tmp_path, toy, settings, history):
    _, batch = mixed
    assert len(batch["trial"]) == 3 * 2 * (6 + 8 * 12)
    for protection, threshold in SINGLE:
        d = tmp_path / protection
        run_evolution(settings(protection=protection, threshold=threshold, seed=3, trials=2,
                               generations=8), d, evaluate=toy)
        single = history(d)
        for seed in (3, 4):
            assert _rows_of(batch, protection, seed) == _rows_of(single, protection, seed)
    assert set(batch["threshold"]) == {0.0, 0.1}


def test_seeds_give_the_same_initial_population_in_every_treatment(mixed):
    _, h = mixed

    def init(protection):
        return [(t, i, m, f) for p, g, t, i, m, f in zip(
            h["protection"], h["generation"], h["trial"], h["id"], h["morph_id"], h["fitness"],
            strict=True) if g == 0 and p == protection]

    assert init("none") == init("morph") == init("control")
    assert len(init("none")) == 2 * 6
    # ...and the treatments then diverge.
    assert _rows_of(h, "none", 3)["age"] != _rows_of(h, "control", 3)["age"]


def test_a_mixed_run_records_its_treatments_and_names_files_by_treatment(mixed):
    d, _ = mixed
    run = json.loads((d / "run.json").read_text())
    assert run["protection"] is None and run["threshold"] is None
    assert [(t["protection"], t["threshold"], t["seeds"]) for t in run["treatments"]] == \
        [("none", 0.0, [3, 4]), ("morph", 0.1, [3, 4]), ("control", 0.0, [3, 4])]
    assert run["seeds"] == [3, 4] * 3
    names = {p.name for p in (d / "champions").iterdir()}
    assert {"none-trial-3-final.npz", "morph-t0.1-trial-4-final.npz",
            "control-trial-3-final.npz"} <= names


def test_a_mixed_run_resumes_bit_identically(mixed, tmp_path, toy, settings, history):
    _, whole = mixed
    d = tmp_path / "resumed"
    run_evolution(settings(treatments=MIXED, seed=3, trials=2, generations=5), d, evaluate=toy)
    run_evolution(settings(treatments=MIXED, seed=3, trials=2, generations=8), d, evaluate=toy)
    assert history(d) == whole
    with pytest.raises(ValueError, match="treatments: the checkpoint"):
        run_evolution(settings(treatments=["none", "morph"], seed=3, trials=2, generations=9),
                      d, evaluate=toy)


def test_a_mixed_run_equals_single_runs_with_the_physics(tmp_path, settings, history):
    sim = {"settle_time": 0.02, "cycles": 1.0}
    small = dict(seed=2, resolution=3, population=3, generations=2, sim=sim)
    run_evolution(settings(treatments=["none", "morph", "control"], **small), tmp_path / "mix")
    batch = history(tmp_path / "mix")
    for protection in ("none", "morph", "control"):
        run_evolution(settings(protection=protection, **small), tmp_path / protection)
        single = history(tmp_path / protection)
        assert _rows_of(batch, protection, 2) == single


def test_treatments_from_the_command_line():
    s = _compose(["treatments=[none,morph,control]", "threshold=0.2", "trials=10"])
    assert treatments_of(s) == (Treatment("none", 0.2), Treatment("morph", 0.2),
                                Treatment("control", 0.2))
    s = _compose(["treatments=[{protection:morph,threshold:0.2},{protection:morph},none]"])
    assert [t.label for t in treatments_of(s)] == ["morph-t0.2", "morph-t0", "none"]
    assert treatments_of(_compose(["protection=control"])) == (Treatment("control", 0.0),)


def test_repro_full_is_one_batch_of_the_three_treatments():
    s = validate(_compose(["+experiment=repro_full"]))
    assert [t.label for t in s.treatments] == ["none", "morph-t0", "control"]
    assert (s.resolution, s.trials, s.seed, s.population, s.checkpoint_every) == \
        (5, 10, 1, 25, 10)
    assert (s.sim["settle_time"], s.sim["cycles"]) == (0.5, 20.0)
    assert len(s.treatments) * s.trials * s.population == 750


@pytest.mark.parametrize(("treatments", "match"), [
    (["none", "both"], r"treatments\[1\]: must be one of none, morph, control, got 'both'"),
    ([{"protection": "morph", "threshold": 2}],
     r"treatments\[0\].threshold: must be a fraction in \[0, 1\]"),
    ([{"protection": "morph", "thresh": 0.2}], r"treatments\[0\]: a mapping needs the key"),
    ([{"threshold": 0.2}], r"treatments\[0\]: a mapping needs the key protection"),
    (["morph", {"protection": "morph", "threshold": 0.0}], r"treatments\[1\]: morph-t0 is alre"),
    (["none", {"protection": "none", "threshold": 0.3}], r"treatments\[1\]: none is already"),
    ([3], r"treatments\[0\]: must be a protection name"),
    ("morph", r"treatments: must be a list"),
])
def test_bad_treatments_name_the_entry(settings, treatments, match):
    with pytest.raises(ValueError, match=match):
        validate(settings(treatments=treatments))
