"""Self-collision of the beam model: a body that folds onto itself comes to rest on itself."""

from __future__ import annotations

import math

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import PRESETS, L, robots
from torchsoft.physics.beam import collision
from torchsoft.physics.beam.model import BeamModel
from torchsoft.physics.config import SWING, WATCH_RADIUS, max_amplitude


def hairpin(length: int = 7) -> torch.Tensor:
    """Two arms one voxel apart, joined at x = 0: the upper one flops onto the lower one."""
    material = torch.zeros(length, 1, 3, dtype=torch.long)
    material[:, 0, 0] = 1
    material[:, 0, 2] = 1
    material[0, 0, 1] = 1
    return material


def arm_gap(self_collision: bool, preset: str = "vx1") -> float:
    """The smallest centre distance between the two arms' voxels (x >= 3) at the end."""
    cfg = PRESETS[preset](model="beam", self_collision=self_collision, settle_time=0.4,
                          cycles=0.0, dtype="float64")
    res = ts.simulate(robots(hairpin()), cfg)
    upper = res.voxel_centers[0, 3:, 0, 2]  # [n, 3]
    lower = res.voxel_centers[0, 3:, 0, 0]
    return float(torch.cdist(upper, lower).min())


@pytest.mark.parametrize("preset", list(PRESETS))
def test_a_folding_body_rests_on_itself_with_self_collision_and_passes_through_without(preset):
    # held apart at about the contact distance 2 * envelope L: 1.5 L (VX1, measured 1.479 L)
    # or 1.25 L (VX2, 1.238 L)
    contact = 2 * PRESETS[preset]().preset.contact_envelope * L
    assert 0.95 * contact < arm_gap(True, preset) < contact
    assert arm_gap(False, preset) < 0.3 * L  # the upper arm falls through the lower one


def reference_pairs(material: torch.Tensor, depth: int) -> set[tuple[tuple, tuple]]:
    """Surface-voxel pairs more than ``depth`` links apart, by breadth-first search."""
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
            if a < b and a in surface and b in surface and dist.get(b, 10**9) > depth:
                out.add((a, b))
    return out


# VX2 excludes pairs within 5 links (twice its watch radius 2.5), VX1 within 3
# (int(1.5 * CollisionHorizon 2), CVX_Sim::CalcL1Bonds).
@pytest.mark.parametrize(("preset", "depth"), [("vx1", 3), ("vx2", 5)])
def test_candidate_pairs_are_surface_voxels_more_than_the_excluded_links_apart(preset, depth):
    g = torch.Generator().manual_seed(3)
    bodies = [hairpin(), (torch.rand((6, 5, 4), generator=g) < 0.6).long(),
              torch.ones(5, 5, 5, dtype=torch.long)]
    cfg = PRESETS[preset]()
    assert cfg.preset.link_exclusion_depth == depth
    for material in bodies:
        pairs = collision.candidate_pairs(robots(material), cfg)
        X, Y, Z = material.shape
        cells = torch.stack(torch.meshgrid(*(torch.arange(n + 1) for n in (X, Y, Z)),
                                           indexing="ij"), -1).reshape(-1, 3)
        got = {(tuple(cells[i].tolist()), tuple(cells[j].tolist()))
               for i, j, ok in zip(pairs.first[:, 0], pairs.second[:, 0], pairs.valid[:, 0],
                                   strict=True) if ok}
        assert got == reference_pairs(material, depth)
    # the hairpin's facing voxels (i, 0, 0) and (i, 0, 2) are 2 i + 2 links apart: VX1
    # lets more of them collide
    assert len(reference_pairs(hairpin(), 3)) > len(reference_pairs(hairpin(), 5)) > 0


def two_voxels(gap: int, material: int = 1) -> ts.Robots:
    """Two voxels ``gap`` cells apart on x (no path of links between them)."""
    m = torch.zeros(gap + 1, 1, 1, dtype=torch.long)
    m[0], m[gap] = 1, material
    return robots(m)


@pytest.mark.parametrize("preset", list(PRESETS))
def test_contact_force_is_each_voxelyzes_spring_and_damper(preset):
    # Two free voxels pushed together, approaching at 0.3 m/s: VX1 (CVXS_BondCollision)
    # pushes with E L (the pair's series modulus) times the overlap of its 0.75 s L radii
    # and no damping; VX2 with 2 / (1/k_i + 1/k_j), k = 2 E L, on the overlap of 0.625 s L
    # radii, plus the floor's damping on the approach speed.
    cfg = PRESETS[preset](dtype="float64", floor=False, backend="eager")
    E, Eh, m = cfg.youngs_modulus, cfg.hard_modulus, cfg.density * L**3
    for material, e_pair in ((1, E), (3, 2 * E * Eh / (E + Eh))):
        bots = two_voxels(2, material)
        model = BeamModel.build(bots, cfg)
        pairs = model.pairs
        assert int(pairs.valid.sum()) == 1
        state = model.rest_state()
        x = state.x.clone()
        x[0, 2, 0, 0] = x[0, 0, 0, 0] + 1.2 * L  # centres 1.2 L apart
        v = torch.zeros_like(state.v)
        v[0, 0, 0, 0], v[0, 2, 0, 0] = 0.15, -0.15
        size = torch.ones_like(x[0])
        size[2, 0, 0] = 1.1  # the second voxel actuated to 1.1 L
        near = collision.near_list(pairs, x, cfg)
        force = collision.contact_forces(near, x, v, size, cfg)
        if preset == "vx1":
            expected = e_pair * L * (0.75 * L * 2.1 - 1.2 * L)
        else:
            e2 = E if material == 1 else Eh
            k = 2 / (1 / (2 * E * L) + 1 / (2 * e2 * L))
            c = 0.5 * cfg.floor_damping * 2 * (math.sqrt(m * E * L) + math.sqrt(m * e2 * L))
            expected = k * (0.625 * L * 2.1 - 1.2 * L) + c * 0.3
        assert float(force[0, 2, 0, 0]) == pytest.approx(expected, rel=1e-12)
        assert float(force[0, 0, 0, 0]) == pytest.approx(-expected, rel=1e-12)
        assert float(force[1:].abs().max()) == 0.0
        if preset == "vx1":
            assert float(pairs.damping.abs().max()) == 0.0
            assert float(pairs.stiffness[0, 0]) == pytest.approx(e_pair * L, rel=1e-12)
        # just beyond the contact distance envelope L (s_a + s_b) = 2.1 envelope L: nothing
        x[0, 2, 0, 0] = x[0, 0, 0, 0] + 2.1 * cfg.preset.contact_envelope * L + 1e-6
        assert float(collision.contact_forces(near, x, v, size, cfg).abs().max()) == 0.0


def test_compact_lists_each_robots_true_entries_in_order():
    mask = torch.tensor([[1, 0, 1], [0, 0, 1], [1, 0, 0], [1, 0, 1]], dtype=torch.bool)
    slot, valid = collision.compact(mask)
    assert valid.sum(0).tolist() == [3, 0, 3]
    assert slot[:, 0].tolist() == [0, 2, 3] and slot[:, 2].tolist() == [0, 1, 3]


@pytest.mark.parametrize(("preset", "radius"), [("vx1", 0.75), ("vx2", 0.625)])
def test_the_near_list_margin_follows_the_actuation_and_its_box_ignores_translation(preset,
                                                                                   radius):
    from torchsoft.physics.beam.body import build_body

    cfg = PRESETS[preset](model="beam", dtype="float64")
    assert cfg.preset.contact_envelope == radius
    muscled = 2 * hairpin()  # MUSCLE everywhere
    phase = torch.full(muscled.shape, 0.125, dtype=torch.float64)[None]  # sin = cos = 0.707

    def margin2(amplitude: float) -> float:
        body = build_body(robots(muscled, phase=phase), cfg.replace(amplitude=amplitude))
        return float(collision.near_margin(body, cfg)[0])

    W, envelope = WATCH_RADIUS * L, radius * L
    for a in (0.0, 0.14, 0.3, 0.6):  # a size factor is at most 1 + a, whatever the phase
        expected = (0.98 * (W - 2 * envelope * (1 + a * SWING))) ** 2
        assert abs(margin2(a) - expected) < 1e-9 * expected
    # The largest amplitude whose contacts stay within the watch radius: VX1's is refused
    # beyond it (a contact could start off the near list), VX2's envelope allows any.
    top = max_amplitude(cfg.preset)
    assert 2 * envelope * (1 + top * SWING) == pytest.approx(W)
    if preset == "vx1":
        assert top == pytest.approx(2 / 3, rel=1e-5)
        with pytest.raises(ValueError, match="amplitude: with self_collision=True"):
            cfg.replace(amplitude=0.7)
        assert cfg.replace(amplitude=0.7, self_collision=False).amplitude == 0.7
    else:
        assert top > 0.999 and margin2(0.99) > 0
    # the box of displacements: a common translation never counts, a stretch does
    body = build_body(robots(muscled, phase=phase), cfg)
    x0 = body.rest_x
    limit = torch.tensor([margin2(0.14)], dtype=x0.dtype)
    shift = torch.tensor([3.0, -2.0, 0.5], dtype=x0.dtype).view(3, 1, 1, 1, 1) * L
    assert not bool(collision.moved_off(x0, x0 + shift, body.present, limit)[0])
    stretched = x0.clone()
    stretched[0] = x0[0] * 1.2  # the 7-voxel arms lengthen by 1.2 L
    assert bool(collision.moved_off(x0, stretched, body.present, limit)[0])
