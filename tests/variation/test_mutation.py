"""Initial populations and mutation: viability, phenotype change, determinism."""

import dataclasses

import pytest
import torch

from tests.genome.genome_reference import generators
from torchsoft.body import develop, express, is_viable
from torchsoft.genome import OPERATOR_NAMES, GenomeConfig, Genomes, evaluate, grid_inputs
from torchsoft.types import HARD, MUSCLE
from torchsoft.variation import KIND_BODY, KIND_CONTROL, init_population, mutate

CFG = GenomeConfig()
R = 5


@pytest.fixture(scope="module")
def population() -> Genomes:
    return init_population(generators([3, 4]), 8, R, CFG)


def assert_same(a: Genomes, b: Genomes) -> None:
    for (k, x), y in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(x, y), k


def test_initial_bodies_are_viable_and_trial_major(population):
    assert len(population) == 16
    robots = express(population, R, CFG)
    assert bool(is_viable(robots.material).all())
    assert robots.material.shape == (16, R, R, R)
    assert bool(((robots.frequency >= 5) & (robots.frequency <= 10)).all())
    assert bool(((robots.phase > -1) & (robots.phase < 1)).all())


def test_init_is_deterministic_and_each_trial_independent_of_the_others(population):
    assert_same(init_population(generators([3, 4]), 8, R, CFG), population)
    alone = init_population(generators([4]), 8, R, CFG)
    assert_same(alone, population[torch.arange(8, 16)])
    shuffled = init_population(generators([9, 4, 3]), 8, R, CFG)
    assert_same(shuffled[torch.arange(8, 16)], alone)


def test_mutation_is_deterministic_and_each_trial_independent(population):
    kids, rep = mutate(population, generators([10, 11]), 8, R, CFG)
    kids2, rep2 = mutate(population, generators([10, 11]), 8, R, CFG)
    assert_same(kids, kids2)
    for f in dataclasses.fields(rep):
        assert torch.equal(getattr(rep, f.name), getattr(rep2, f.name))
    alone, rep_alone = mutate(population[torch.arange(8, 16)], generators([11]), 8, R, CFG)
    assert_same(alone, kids[torch.arange(8, 16)])
    assert torch.equal(rep_alone.tries, rep.tries[8:])


def check_children(parents: Genomes, kids: Genomes, rep, cfg: GenomeConfig) -> None:
    pm, pp, pf = develop(parents, R, cfg)
    cm, cp, cf = develop(kids, R, cfg)
    diff = (pm != cm).flatten(1).sum(1)
    for i in range(len(parents)):
        body = rep.kind[i] == KIND_BODY
        same = getattr(parents, "control" if body else "body")
        other = getattr(kids, "control" if body else "body")
        for f in ("func", "src", "dst", "weight", "edge_mask"):  # the other network is untouched
            assert torch.equal(getattr(same, f)[i], getattr(other, f)[i])
        if not rep.success[i]:
            assert_same(parents[i], kids[i])
            assert rep.tries[i] == cfg.max_retries
            continue
        assert 1 <= rep.tries[i] <= cfg.max_retries
        if body:
            assert diff[i] >= 1 and diff[i] == rep.voxels_changed[i]
            assert bool(is_viable(cm[i:i + 1]))
        else:
            assert rep.kind[i] == KIND_CONTROL and diff[i] == 0 and rep.voxels_changed[i] == 0
            muscle = pm[i] == MUSCLE
            assert bool((pp[i] != cp[i])[muscle].any()) or pf[i] != cf[i]


@pytest.mark.parametrize("op", range(6), ids=OPERATOR_NAMES)
@pytest.mark.parametrize("body_probability", [1.0, 0.0], ids=["body", "control"])
def test_every_retried_mutation_changes_the_phenotype(population, op, body_probability):
    weights = tuple(1.0 if k == op else 0.0 for k in range(6))
    cfg = dataclasses.replace(CFG, operator_weights=weights, body_probability=body_probability,
                              max_retries=50)
    kids, rep = mutate(population, generators([5, 6]), 8, R, cfg)
    assert bool((rep.kind == (KIND_BODY if body_probability else KIND_CONTROL)).all())
    # Without successes the checks below would see no child at all: with 50 retries most
    # tries succeed (9-16 of 16 per operator and kind with these seeds).
    assert int(rep.success.sum()) >= len(rep.success) // 4
    assert bool((rep.operator[rep.success] == op).all())
    check_children(population, kids, rep, cfg)


def test_mixed_mutations_over_generations(population):
    parents = population
    kinds = []
    for gen in range(3):
        kids, rep = mutate(parents, generators([20 + gen, 30 + gen]), 8, R, CFG)
        check_children(parents, kids, rep, CFG)
        kinds += rep.kind.tolist()
        parents = kids
    assert set(kinds) == {KIND_BODY, KIND_CONTROL}


def test_retries_are_bounded_and_failures_copy_the_parent(population):
    cfg = dataclasses.replace(CFG, max_retries=1, body_probability=1.0)
    kids, rep = mutate(population, generators([7, 8]), 8, R, cfg)
    assert bool((rep.tries == 1).all())
    assert not bool(rep.success.all()), "expected some single tries to fail"
    check_children(population, kids, rep, cfg)


def test_hard_output_is_a_third_body_output_that_selects_hard_material():
    cfg = GenomeConfig(hard_output=True)
    g = init_population(generators([1]), 12, R, cfg)
    assert bool(g.body.func[:, 5:8].ge(0).all())
    out = evaluate(g.body, grid_inputs(R), 3)
    material, _, _ = develop(g, R, cfg)
    hard = (out[:, 2] > 0).view(material.shape) & (material > 0)
    assert torch.equal(material == HARD, hard)
    kids, rep = mutate(g, generators([2]), 12, R, cfg)
    check_children(g, kids, rep, cfg)


def test_bad_batches_raise():
    g = init_population(generators([1]), 2, R, CFG)
    with pytest.raises(ValueError, match="parents"):
        mutate(g, generators([1, 2]), 2, R, CFG)
    with pytest.raises(ValueError, match="per_trial"):
        init_population(generators([1]), 0, R, CFG)
    with pytest.raises(ValueError, match="resolution"):
        init_population(generators([1]), 2, 1, CFG)
