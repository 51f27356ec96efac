"""Self-collision of the beam model: a body that folds onto itself comes to rest on itself."""

from __future__ import annotations

import torch

import torchsoft as ts
from tests.physics.helpers import L, robots
from torchsoft.physics.beam import collision


def hairpin(length: int = 7) -> torch.Tensor:
    """Two arms one voxel apart, joined at x = 0: the upper one flops onto the lower one."""
    material = torch.zeros(length, 1, 3, dtype=torch.long)
    material[:, 0, 0] = 1
    material[:, 0, 2] = 1
    material[0, 0, 1] = 1
    return material


def arm_gap(self_collision: bool) -> float:
    """The smallest centre distance between the two arms' voxels (x >= 3) at the end."""
    cfg = ts.SimConfig(model="beam", self_collision=self_collision, settle_time=0.4, cycles=0.0,
                       dtype="float64")
    res = ts.simulate(robots(hairpin()), cfg)
    upper = res.voxel_centers[0, 3:, 0, 2]  # [n, 3]
    lower = res.voxel_centers[0, 3:, 0, 0]
    return float(torch.cdist(upper, lower).min())


def test_a_folding_body_rests_on_itself_with_self_collision_and_passes_through_without():
    assert arm_gap(True) > 0.9 * L  # held apart near the 1.25 L envelope
    assert arm_gap(False) < 0.3 * L  # the upper arm falls through the lower one


def reference_pairs(material: torch.Tensor) -> set[tuple[tuple, tuple]]:
    """Surface-voxel pairs more than LINK_DEPTH links apart, by breadth-first search."""
    X, Y, Z = material.shape
    voxels = [tuple(c) for c in torch.nonzero(material > 0).tolist()]
    filled = set(voxels)
    steps = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]

    def neighbours(c):
        return [n for n in (tuple(a + b for a, b in zip(c, s, strict=True)) for s in steps)
                if n in filled]

    surface = {c for c in voxels if len(neighbours(c)) < 6}
    out = set()
    for a in voxels:
        dist, frontier = {a: 0}, [a]
        while frontier:
            grown = []
            for c in frontier:
                for n in neighbours(c):
                    if n not in dist:
                        dist[n] = dist[c] + 1
                        grown.append(n)
            frontier = grown
        for b in voxels:
            if a < b and a in surface and b in surface and dist.get(b, 10**9) > 5:
                out.add((a, b))
    return out


def test_candidate_pairs_are_surface_voxels_more_than_five_links_apart():
    g = torch.Generator().manual_seed(3)
    bodies = [hairpin(), (torch.rand((6, 5, 4), generator=g) < 0.6).long(),
              torch.ones(5, 5, 5, dtype=torch.long)]
    for material in bodies:
        pairs = collision.candidate_pairs(robots(material), ts.SimConfig(model="beam"))
        X, Y, Z = material.shape
        cells = torch.stack(torch.meshgrid(*(torch.arange(n + 1) for n in (X, Y, Z)),
                                           indexing="ij"), -1).reshape(-1, 3)
        got = {(tuple(cells[i].tolist()), tuple(cells[j].tolist()))
               for i, j, ok in zip(pairs.first[:, 0], pairs.second[:, 0], pairs.valid[:, 0],
                                   strict=True) if ok}
        assert got == reference_pairs(material)
    assert len(reference_pairs(hairpin())) > 0


def test_compact_lists_each_robots_true_entries_in_order():
    mask = torch.tensor([[1, 0, 1], [0, 0, 1], [1, 0, 0], [1, 0, 1]], dtype=torch.bool)
    slot, valid = collision.compact(mask)
    assert valid.sum(0).tolist() == [3, 0, 3]
    assert slot[:, 0].tolist() == [0, 2, 3] and slot[:, 2].tolist() == [0, 1, 3]


def test_the_near_list_margin_follows_the_actuation_and_its_box_ignores_translation():
    from torchsoft.physics.beam.body import build_body

    cfg = ts.SimConfig(model="beam", dtype="float64")
    muscled = 2 * hairpin()  # MUSCLE everywhere
    phase = torch.full(muscled.shape, 0.125, dtype=torch.float64)[None]  # sin = cos = 0.707

    def margin2(amplitude: float) -> float:
        body = build_body(robots(muscled, phase=phase), cfg.replace(amplitude=amplitude))
        return float(collision.near_margin(body, cfg)[0])

    W, envelope = collision.WATCH_RADIUS * L, collision.ENVELOPE * L
    for a in (0.0, 0.14, 0.3):  # the swing reaches s = 1 + a (|sin| + |cos|) = 1 + a sqrt 2
        expected = (0.98 * (W - 2 * envelope * (1 + a * 2**0.5))) ** 2
        assert abs(margin2(a) - expected) < 1e-9 * expected
    assert margin2(0.99) == -1.0  # contact reach beyond the watch radius: rebuild every step
    # the box of displacements: a common translation never counts, a stretch does
    body = build_body(robots(muscled, phase=phase), cfg)
    x0 = body.rest_x
    limit = torch.tensor([margin2(0.14)], dtype=x0.dtype)
    shift = torch.tensor([3.0, -2.0, 0.5], dtype=x0.dtype).view(3, 1, 1, 1, 1) * L
    assert not bool(collision.moved_off(x0, x0 + shift, body.present, limit)[0])
    stretched = x0.clone()
    stretched[0] = x0[0] * 1.2  # the 7-voxel arms lengthen by 1.2 L
    assert bool(collision.moved_off(x0, stretched, body.present, limit)[0])
