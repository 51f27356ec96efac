"""Vectorised age-fitness selection equals a plain O(P^2) reference."""

import pytest
import torch

from torchsoft.evolution.selection import dominates, domination_rank, select_survivors


def reference_rank(fitness, age, ids, valid):
    m = len(fitness)
    rank = []
    for i in range(m):
        if not valid[i]:
            rank.append(m)
            continue
        r = 0
        for j in range(m):
            if j == i or not valid[j]:
                continue
            weak = fitness[j] >= fitness[i] and age[j] <= age[i]
            tie = fitness[j] == fitness[i] and age[j] == age[i]
            if weak and (not tie or ids[j] > ids[i]):
                r += 1
        rank.append(r)
    return rank


def reference_survivors(fitness, age, ids, valid, k):
    rank = reference_rank(fitness, age, ids, valid)
    key = [(rank[i], -fitness[i] if valid[i] else float("inf"), age[i], -ids[i])
           for i in range(len(fitness))]
    return sorted(range(len(fitness)), key=lambda i: key[i])[:k]


def random_inputs(seed, t=4, m=20, tied=False):
    g = torch.Generator().manual_seed(seed)
    if tied:  # few distinct values so that exact ties are common
        fitness = torch.randint(0, 3, (t, m), generator=g).double()
        age = torch.randint(0, 3, (t, m), generator=g)
    else:
        fitness = torch.rand(t, m, generator=g, dtype=torch.float64)
        age = torch.randint(0, 50, (t, m), generator=g)
    ids = torch.stack([torch.randperm(m, generator=g) for _ in range(t)]) + 100
    valid = torch.rand(t, m, generator=g) > 0.15
    return fitness, age, ids, valid


@pytest.mark.parametrize("tied", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_rank_and_survivors_match_quadratic_reference(seed, tied):
    fitness, age, ids, valid = random_inputs(seed, tied=tied)
    rank = domination_rank(fitness, age, ids, valid)
    keep = select_survivors(fitness, age, ids, valid, survivors=10)
    for t in range(fitness.shape[0]):
        args = (fitness[t].tolist(), age[t].tolist(), ids[t].tolist(), valid[t].tolist())
        assert rank[t].tolist() == reference_rank(*args)
        assert keep[t].tolist() == reference_survivors(*args, 10)


def test_exact_tie_goes_to_the_newer_individual():
    f = torch.tensor([[1.0, 1.0]])
    a = torch.tensor([[3, 3]])
    ids = torch.tensor([[7, 9]])
    d = dominates(f, a, ids)
    assert d[0, 1, 0] and not d[0, 0, 1] and not d.diagonal(dim1=1, dim2=2).any()
    assert select_survivors(f, a, ids, torch.ones(1, 2, dtype=torch.bool),
                            survivors=1).tolist() == [[1]]


def test_invalid_individuals_rank_last_even_when_fit_and_young():
    f = torch.tensor([[100.0, 1.0, 2.0]])
    a = torch.tensor([[0, 5, 5]])
    ids = torch.tensor([[2, 0, 1]])
    valid = torch.tensor([[False, True, True]])
    assert domination_rank(f, a, ids, valid).tolist() == [[3, 1, 0]]
    assert select_survivors(f, a, ids, valid, survivors=2).tolist() == [[2, 1]]


def test_nonfinite_fitness_counts_as_invalid():
    f = torch.tensor([[float("nan"), -float("inf"), 0.5]])
    keep = select_survivors(f, torch.zeros(1, 3, dtype=torch.long), torch.tensor([[0, 1, 2]]),
                            torch.ones(1, 3, dtype=torch.bool), survivors=1)
    assert keep.tolist() == [[2]]


@pytest.mark.parametrize("seed", range(5))
def test_fittest_valid_individual_always_survives(seed):
    fitness, age, ids, valid = random_inputs(seed, t=8, m=50)
    keep = select_survivors(fitness, age, ids, valid, survivors=25)
    f = torch.where(valid, fitness, torch.full_like(fitness, -torch.inf))
    assert torch.equal(torch.gather(f, 1, keep).max(1).values, f.max(1).values)
    assert keep.shape == (8, 25)
    assert all(len(set(row)) == 25 for row in keep.tolist())


def test_without_age_selection_is_truncation_on_fitness():
    fitness, age, ids, valid = random_inputs(3, t=2, m=30)
    valid[:] = True
    keep = select_survivors(fitness, age, ids, valid, survivors=10, use_age=False)
    assert torch.equal(keep, torch.argsort(fitness, 1, descending=True)[:, :10])


def test_survivors_out_of_range_raises():
    f = torch.zeros(1, 4)
    with pytest.raises(ValueError, match="survivors"):
        select_survivors(f, f.long(), f.long(), f.bool(), survivors=5)
