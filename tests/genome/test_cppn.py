"""Batched CPPN evaluation against a per-network reference; grids; Genomes containers."""

import random

import numpy as np
import pytest
import torch

from tests.genome.genome_reference import generators, reference_outputs
from torchsoft.genome import CPPN, GenomeConfig, Genomes, evaluate, grid_inputs
from torchsoft.genome.draws import draw_networks, random_network
from torchsoft.genome.operators import OPERATORS
from torchsoft.genome.rows import HostRows

CFG = GenomeConfig(node_capacity=32, edge_capacity=96)


def random_nets(seed: int, count: int, n_outputs: int, extra_ops: int = 40) -> list:
    rng = random.Random(seed)
    nets = []
    for _ in range(count):
        u = [[rng.random() for _ in range(3)] for _ in range(CFG.n_init_ops)]
        z = [[rng.gauss(0, 1) for _ in range(4)] for _ in range(CFG.init_weight)]
        net = random_network(u, z, n_outputs, CFG)
        for _ in range(rng.randrange(extra_ops)):  # deeper, more varied networks
            OPERATORS[rng.randrange(6)](net, rng.random(), rng.random(),
                                        [rng.gauss(0, 1) for _ in range(4)], CFG)
        nets.append(net)
    return nets


def pack(nets: list, n_outputs: int, cfg: GenomeConfig = CFG) -> CPPN:
    return HostRows.from_nets(nets, cfg, n_outputs).to_cppn("cpu")


def drawn_genomes(seeds: list[int], per_trial: int) -> Genomes:
    """Initial networks as `draws` gives them, with no viability redraws."""
    cfg, rows = GenomeConfig(), list(range(len(seeds) * per_trial))
    body = draw_networks(rows, per_trial, generators(seeds), cfg.n_body_outputs, cfg)
    control = draw_networks(rows, per_trial, generators(seeds), cfg.n_control_outputs, cfg)
    return Genomes(pack([body[i] for i in rows], cfg.n_body_outputs, cfg),
                   pack([control[i] for i in rows], cfg.n_control_outputs, cfg))


@pytest.mark.parametrize("n_outputs", [2, 3])
def test_batched_evaluation_equals_the_per_network_reference(n_outputs):
    """In float64 the two agree to rounding; in float32 to float32 accuracy."""
    nets = random_nets(n_outputs, 60, n_outputs)
    cppn = pack(nets, n_outputs)
    got64 = evaluate(cppn, grid_inputs(5).double(), n_outputs).numpy()
    got32 = evaluate(cppn, grid_inputs(5), n_outputs).double().numpy()
    for i, net in enumerate(nets):
        ref = reference_outputs(net, 5)
        np.testing.assert_allclose(got64[i], ref, atol=1e-12, rtol=0)
        np.testing.assert_allclose(got32[i], ref, atol=1e-4, rtol=0)


def test_outputs_lie_in_the_squash_range():
    nets = random_nets(7, 40, 2)
    out = evaluate(pack(nets, 2), grid_inputs(6), 2)
    assert out.shape == (40, 2, 216)
    assert bool((out > -1).all() and (out < 1).all())


def test_a_network_gives_bit_identical_outputs_alone_or_in_any_batch():
    nets = random_nets(11, 30, 2)
    batch = evaluate(pack(nets, 2), grid_inputs(5), 2)
    for i in (0, 7, 29):
        alone = evaluate(pack([nets[i]], 2), grid_inputs(5), 2)
        assert torch.equal(alone[0], batch[i])
    order = list(reversed(range(30)))
    shuffled = evaluate(pack([nets[i] for i in order], 2), grid_inputs(5), 2)
    assert torch.equal(shuffled, batch[order])


def test_grid_inputs_are_scaled_coordinates_distance_and_bias():
    x = grid_inputs(5).view(5, 5, 5, 5)
    axis = torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0])
    assert torch.equal(x[0][:, 0, 0], axis) and torch.equal(x[1][0, :, 0], axis)
    assert torch.equal(x[2][0, 0, :], axis)
    assert x[3].min() == -1 and x[3].max() == 1 and x[3][2, 2, 2] == -1
    assert bool((x[4] == 1).all())
    with pytest.raises(ValueError, match="resolution"):
        grid_inputs(1)


def test_resolution_independence_shared_cells_get_the_same_outputs():
    """Every cell centre of the R=5 grid is a cell centre of the R=9 grid."""
    nets = pack(random_nets(13, 20, 2), 2)
    coarse = evaluate(nets, grid_inputs(5), 2).view(20, 2, 5, 5, 5)
    fine = evaluate(nets, grid_inputs(9), 2).view(20, 2, 9, 9, 9)
    torch.testing.assert_close(fine[:, :, ::2, ::2, ::2], coarse, atol=1e-6, rtol=0)


def test_a_cycle_is_reported():
    net = random_nets(17, 1, 2)[0]
    net.edges = net.edges + [(5, 5 + 1, 0.5), (6, 5, 0.5)]  # out -> out -> out
    cppn = pack([net], 2)
    with pytest.raises(ValueError, match="cycle"):
        evaluate(cppn, grid_inputs(3), 2)


def test_genomes_index_cat_and_state_dict_round_trip_exactly():
    g = drawn_genomes([1, 2], 3)
    assert len(g) == 6
    idx = torch.tensor([5, 0, 0, 3])
    sub = g[idx]
    assert len(sub) == 4 and torch.equal(sub.body.weight[1], g.body.weight[0])
    both = Genomes.cat([g, sub])
    assert len(both) == 10 and torch.equal(both.control.func[6:], sub.control.func)
    back = Genomes.from_state_dict(both.state_dict())
    for a, b in zip(both.state_dict().values(), back.state_dict().values(), strict=True):
        assert torch.equal(a, b) and a.dtype == b.dtype
    assert len(g[2]) == 1 and len(g[-1]) == 1
    with pytest.raises(ValueError, match="version"):
        Genomes.from_state_dict({})


def test_the_cuda_summation_path_gives_the_same_outputs(monkeypatch):
    """The padded in-link table (used on CUDA) sums in the same order as index_add_."""
    import torchsoft.genome.cppn as cppn

    nets = pack(random_nets(19, 40, 3), 3)
    serial = evaluate(nets, grid_inputs(5), 3)
    monkeypatch.setattr(cppn, "FORCE_PADDED", True)
    assert torch.equal(evaluate(nets, grid_inputs(5), 3), serial)
