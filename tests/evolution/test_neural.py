"""controller=neural through evolution: genomes, the mutation's retry rule, the 5%
control-protection age rule, the experiment config, and an exact resume and replay."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from hydra import compose, initialize_config_dir

import torchsoft as ts
from tests.evolution.test_experiment_configs import EVOLVE, ROOT
from torchsoft.body import express
from torchsoft.evolution.ages import MorphologyTable, child_births, min_synapses_changed
from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import EvolveSettings, LogSettings, validate
from torchsoft.genome import GenomeConfig
from torchsoft.variation import KIND_BODY, KIND_CONTROL, init_population, mutate

NEURAL = GenomeConfig(controller="neural")


def _births(protection, changed, min_synapses, kind=KIND_CONTROL):
    n = len(changed)
    return child_births(
        protection=protection, generation=10, parent_birth=torch.full((1, n), 4),
        kind=torch.full((1, n), kind), voxels_changed=torch.zeros(1, n, dtype=torch.long),
        morph=torch.arange(n)[None], table=MorphologyTable.empty(1), min_changed=0.0,
        synapses_changed=torch.tensor([changed]), min_synapses=min_synapses)[0][0].tolist()


def test_control_protection_resets_a_neural_child_only_over_5_percent_of_the_entries():
    limit = min_synapses_changed(5)
    assert limit == 0.05 * 125 * 16 == 100.0
    # strictly more than 100 of the 2000 entries: 101 is reborn (birth 10), 100 is not
    assert _births("control", [0, 1, 100, 101, 2000], limit) == [4, 4, 4, 10, 10]
    assert _births("control", [0, 1, 100], None) == [10, 10, 10]  # phase: any change
    assert _births("none", [2000], limit) == [4]
    assert _births("morph", [2000], limit) == [4]
    assert _births("control", [2000], limit, kind=KIND_BODY) == [4]  # body children inherit
    assert min_synapses_changed(10) == 800.0


def test_neural_genomes_express_synapses_at_10_hz():
    gens = [torch.Generator().manual_seed(s) for s in (1, 2)]
    genomes = init_population(gens, 3, 4, NEURAL)
    bots = express(genomes, 4, NEURAL)
    assert bots.controller == "neural" and bots.synapses.shape == (6, 4, 4, 4, 16)
    assert torch.all(bots.frequency == 10.0)
    assert set(bots.synapses.unique().tolist()) <= {-1.0, 0.0, 1.0}
    assert torch.all(bots.synapses[..., 14:] != 0)  # hidden -> out always present
    again = express(init_population([torch.Generator().manual_seed(1)], 3, 4, NEURAL), 4,
                    NEURAL)
    assert torch.equal(again.synapses, bots.synapses[:3])  # a trial alone == in the batch


def test_a_neural_controller_mutation_changes_some_voxels_synapses():
    R = 4
    gens = [torch.Generator().manual_seed(s) for s in (5, 6)]
    parents = init_population(gens, 8, R, NEURAL)
    before = express(parents, R, NEURAL)
    children, report = mutate(parents, [torch.Generator().manual_seed(s) for s in (7, 8)], 8,
                              R, NEURAL)
    after = express(children, R, NEURAL)
    control = (report.kind == KIND_CONTROL) & report.success
    assert int(control.sum()) >= 3
    for i in torch.nonzero(control).flatten().tolist():
        changed = after.synapses[i] != before.synapses[i]  # [R, R, R, 16]
        assert bool((changed & (before.material[i] > 0)[..., None]).any())
        assert int(report.synapses_changed[i]) == int(changed.sum())
        assert torch.equal(after.material[i], before.material[i])
    assert torch.all(report.synapses_changed[report.kind != KIND_CONTROL] == 0)


def test_paper_high_neural_has_the_side_notes_settings():
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["+experiment=paper_high_neural"])
    s = validate(EVOLVE.to_settings(cfg))
    assert s.genome["controller"] == "neural"
    assert s.resolution == 10 and s.population == 25 and s.generations == 5000
    assert s.sim["settle_time"] == 0.3 and s.sim["cycles"] == 20.0
    assert s.sim["self_collision"] is True
    assert [t.label for t in s.treatments] == ["none", "control", "morph-t0", "morph-t0.2"]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        plain = compose(config_name="config", overrides=[])
        chosen = compose(config_name="config", overrides=["controller=neural"])
    assert plain.genome.controller == "phase" and chosen.genome.controller == "neural"


def _settings(generations: int) -> EvolveSettings:
    return EvolveSettings(
        treatments=["control", {"protection": "morph", "threshold": 0.2}], resolution=3,
        seed=2, trials=1, generations=generations, population=4, checkpoint_every=2,
        sim={"settle_time": 0.02, "cycles": 0.5, "backend": "eager"},
        genome={"controller": "neural"}, log=LogSettings(progress="off", rerun=False))


def _files(run_dir):
    history = pq.read_table(run_dir / "history.parquet").to_pydict()
    champions = {p.name: {k: v for k, v in np.load(p).items() if k != "metadata"}
                 for p in sorted((run_dir / "champions").iterdir())}
    return history, champions


@pytest.mark.slow
def test_a_neural_run_resumes_exactly_and_its_champions_replay(tmp_path):
    whole, split = tmp_path / "whole", tmp_path / "split"
    run_evolution(_settings(4), whole)
    run_evolution(_settings(2), split)
    run_evolution(_settings(4), split)  # resumed from the checkpoint at generation 2
    (h1, c1), (h2, c2) = _files(whole), _files(split)
    assert h1 == h2
    assert c1.keys() == c2.keys()
    for name in c1:
        assert c1[name].keys() == c2[name].keys() and "synapses" in c1[name]
        for key in c1[name]:
            assert np.array_equal(c1[name][key], c2[name][key]), (name, key)
    changed = [c for c, m in zip(h1["synapses_changed"], h1["mutation"], strict=True)
               if m == "control"]
    assert changed and all(c > 0 for c in changed)  # the history carries the controlDiff
    assert all(c == 0 for c, m in zip(h1["synapses_changed"], h1["mutation"], strict=True)
               if m != "control")
    for path in sorted((whole / "champions").glob("*-final.npz")):
        robots, meta = ts.load_robots_with_metadata(path)
        assert robots.controller == "neural"
        res = ts.simulate(robots, ts.SimConfig(**meta["sim"]))
        assert float(res.fitness[0]) == meta["fitness"]


def test_a_checkpoint_and_history_part_from_before_synapses_changed_still_load(tmp_path):
    import pyarrow as pa

    from torchsoft.evolution.population import Population
    from torchsoft.telemetry import SCHEMA, HistoryWriter

    gens = [torch.Generator().manual_seed(1)]
    genomes = init_population(gens, 2, 3, GenomeConfig())
    z = torch.zeros(1, 2, dtype=torch.long)
    pop = Population(generation=0, genomes=genomes, ids=z, parent_ids=z, morph=z, kind=z,
                     voxels_changed=z, birth=z, fitness=z.double(), diverged=z.bool(),
                     valid=z.bool(), table=MorphologyTable.empty(1))
    old = pop.state_dict()
    del old["synapses_changed"]
    assert torch.equal(Population.from_state_dict(old).synapses_changed, z)
    writer = HistoryWriter(tmp_path)
    writer.resume(0)
    names = [n for n in SCHEMA.names if n != "synapses_changed"]
    part = {n: ["control" if n in ("mutation", "protection")
                else False if n in ("diverged", "survived") else 0] for n in names}
    pq.write_table(pa.table({n: pa.array(part[n], SCHEMA.field(n).type) for n in names}),
                   tmp_path / "history" / "part-000000.parquet")
    writer.resume(1)
    writer.merge()
    merged = pq.read_table(tmp_path / "history.parquet")
    assert merged.schema.equals(SCHEMA) and merged["synapses_changed"].to_pylist() == [0]
