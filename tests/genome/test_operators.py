"""Invariants of the six mutation operators on host-side networks."""

import random

import pytest

from tests.genome.genome_reference import has_cycle
from torchsoft.genome import GenomeConfig
from torchsoft.genome.cppn import EMPTY_SLOT, INPUT_SLOT, N_FUNCTIONS, SIGMOID
from torchsoft.genome.draws import random_network
from torchsoft.genome.operators import (
    ADD_LINK,
    ADD_NODE,
    MUTATE_FUNCTION,
    MUTATE_WEIGHT,
    OPERATORS,
    REMOVE_LINK,
    REMOVE_NODE,
    HostNet,
    descendants,
    f32,
)

CFG = GenomeConfig(node_capacity=24, edge_capacity=48)


def random_net(rng: random.Random, n_outputs: int = 2) -> HostNet:
    u = [[rng.random() for _ in range(3)] for _ in range(CFG.n_init_ops)]
    z = [[rng.gauss(0, 1) for _ in range(4)] for _ in range(CFG.init_weight)]
    return random_network(u, z, n_outputs, CFG)


def check_invariants(net: HostNet) -> None:
    c = len(net.func)
    assert net.func[:5] == [INPUT_SLOT] * 5
    assert all(0 <= f < N_FUNCTIONS for f in net.func[5:5 + net.n_outputs])
    assert not has_cycle(net)
    assert len(net.edges) <= net.edge_capacity
    pairs = [(s, d) for s, d, _ in net.edges]
    assert len(set(pairs)) == len(pairs), "duplicate link"
    for s, d, w in net.edges:
        assert 0 <= s < c and 0 <= d < c and s != d
        assert net.func[s] != EMPTY_SLOT and net.func[d] != EMPTY_SLOT
        assert d >= 5, "a link into an input"
        assert not 5 <= s < 5 + net.n_outputs, "a link out of an output"
        assert -CFG.weight_bound <= w <= CFG.weight_bound and w == f32(w)
    hidden = net.hidden()
    ins = {d for _, d, _ in net.edges}
    outs = {s for s, _, _ in net.edges}
    assert all(j in ins and j in outs for j in hidden), "dangling hidden node"


def test_random_walks_of_every_operator_keep_the_invariants():
    rng = random.Random(0)
    for _ in range(40):
        net = random_net(rng, n_outputs=rng.choice([2, 3]))
        check_invariants(net)
        for _ in range(60):
            op = rng.randrange(6)
            OPERATORS[op](net, rng.random(), rng.random(), [rng.gauss(0, 1) for _ in range(4)],
                          CFG)
            check_invariants(net)


def test_remove_node_bridges_with_the_product_of_the_weights():
    net = HostNet.minimal(12, 40, 2)
    net.edges = [(0, 7, 0.5), (1, 7, -0.25), (7, 5, 0.75), (7, 6, -1.0), (2, 6, 0.3)]
    net.func[7] = SIGMOID
    net.edges = [(s, d, f32(w)) for s, d, w in net.edges]
    assert OPERATORS[REMOVE_NODE](net, 0.0, 0.0, [], CFG)
    got = {(s, d): w for s, d, w in net.edges}
    assert net.func[7] == EMPTY_SLOT
    assert got == {(0, 5): f32(0.5 * 0.75), (0, 6): f32(0.5 * -1.0), (1, 5): f32(-0.25 * 0.75),
                   (1, 6): f32(-0.25 * -1.0), (2, 6): f32(0.3)}


def test_remove_node_bridge_replaces_an_existing_link():
    net = HostNet.minimal(12, 40, 2)
    net.func[7] = SIGMOID
    net.edges = [(0, 7, 0.5), (7, 5, 0.5), (0, 5, 0.25)]
    assert OPERATORS[REMOVE_NODE](net, 0.0, 0.0, [], CFG)
    assert net.edges == [(0, 5, 0.25)]


def test_add_node_splits_a_link_keeping_the_old_weight_in_and_one_out():
    net = HostNet.minimal(12, 40, 2)
    net.edges = [(3, 6, f32(-0.4))]
    assert OPERATORS[ADD_NODE](net, 0.0, 0.0, [], CFG)
    assert net.edges == [(3, 7, f32(-0.4)), (7, 6, 1.0)]
    assert net.func[7] == SIGMOID


def test_add_node_is_a_no_op_at_capacity():
    net = HostNet.minimal(8, 40, 2)  # 5 inputs + 2 outputs + 1 free slot
    assert OPERATORS[ADD_NODE](net, 0.5, 0.0, [], CFG)
    before = (list(net.func), list(net.edges))
    assert not OPERATORS[ADD_NODE](net, 0.5, 0.0, [], CFG)
    assert (net.func, net.edges) == before


def test_add_link_keeps_the_network_acyclic_and_uses_the_small_weight():
    rng = random.Random(1)
    for _ in range(200):
        net = random_net(rng)
        n = len(net.edges)
        if OPERATORS[ADD_LINK](net, rng.random(), rng.random(), [], CFG):
            assert len(net.edges) == n + 1
            assert abs(net.edges[-1][2]) == f32(CFG.add_link_weight)
        check_invariants(net)


def test_add_link_reaches_every_valid_pair():
    net = HostNet.minimal(10, 40, 2)
    net.func[7] = SIGMOID
    net.edges = [(0, 7, 0.1), (7, 5, 0.1)]
    seen = set()
    for k in range(400):
        trial = net.copy()
        assert OPERATORS[ADD_LINK](trial, (k + 0.5) / 400, 0.9, [], CFG)
        seen.add(trial.edges[-1][:2])
    desc = descendants(net)
    expected = {(a, b) for a in [0, 1, 2, 3, 4, 7] for b in [5, 6, 7]
                if a != b and (a, b) not in {(0, 7), (7, 5)} and not desc[b] >> a & 1}
    assert seen == expected


def test_mutate_weight_changes_the_weight_within_bounds():
    rng = random.Random(2)
    net = HostNet.minimal(10, 40, 2)
    net.edges = [(0, 5, 1.0)]
    for _ in range(200):
        trial = net.copy()
        z = [rng.gauss(0, 1) for _ in range(4)]
        if OPERATORS[MUTATE_WEIGHT](trial, 0.0, 0.0, z, CFG):
            w = trial.edges[0][2]
            assert w != 1.0 and -1.0 <= w <= 1.0
            expected = next(f32(min(max(1.0 + 0.5 * x, -1), 1)) for x in z
                            if f32(min(max(1.0 + 0.5 * x, -1), 1)) != 1.0)
            assert w == expected
        else:
            assert all(x >= 0 for x in z)  # every draw clipped back to 1.0


@pytest.mark.parametrize("u2", [0.0, 0.3, 0.99])
def test_mutate_function_picks_a_different_function_of_a_non_input(u2):
    rng = random.Random(3)
    for _ in range(50):
        net = random_net(rng)
        before = list(net.func)
        assert OPERATORS[MUTATE_FUNCTION](net, rng.random(), u2, [], CFG)
        diff = [j for j in range(len(before)) if before[j] != net.func[j]]
        assert len(diff) == 1 and diff[0] >= 5 and 0 <= net.func[diff[0]] < N_FUNCTIONS


def test_remove_link_removes_exactly_one_link_then_prunes():
    rng = random.Random(4)
    for _ in range(100):
        net = random_net(rng)
        n = len(net.edges)
        if OPERATORS[REMOVE_LINK](net, rng.random(), 0.0, [], CFG):
            assert len(net.edges) <= n - 1
        check_invariants(net)


def test_initial_network_counts():
    rng = random.Random(5)
    for _ in range(30):
        net = random_net(rng)
        check_invariants(net)
        assert len(net.hidden()) <= CFG.init_add_node
        assert len(net.edges) <= 10 + CFG.init_add_node + CFG.init_add_link
