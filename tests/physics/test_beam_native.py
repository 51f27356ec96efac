"""The beam model's fused CPU kernel against the eager tensor path (the reference)."""

from __future__ import annotations

import ctypes
import dataclasses
import time

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import PRESETS, L, random_robots
from torchsoft.physics.beam import collision, native
from torchsoft.physics.beam import model as beam_model
from torchsoft.physics.beam.model import BeamModel

pytestmark = pytest.mark.skipif(not native.available(), reason="needs a C++ compiler")

FIELDS = ("x", "v", "q", "w")


def with_fixed(bots: ts.Robots) -> ts.Robots:
    """The robots with the voxels of their lowest layer's first row clamped."""
    fixed = torch.zeros_like(bots.material, dtype=torch.bool)
    fixed[:, :, 0, 0] = bots.material[:, :, 0, 0] > 0
    return dataclasses.replace(bots, fixed=fixed)


def run_both(bots: ts.Robots, cfg: ts.SimConfig, calls: list[int]):
    """Advance eager and native models by the same calls; yield both states after each."""
    models = {b: BeamModel.build(bots, cfg.replace(backend=b)) for b in ("eager", "native")}
    assert models["native"].backend == "native" and models["eager"].backend == "eager"
    states = {b: m.rest_state() for b, m in models.items()}
    frozen = torch.zeros(bots.batch_size, dtype=torch.bool)
    frozen[-1] = True  # a diverged robot stands still in both
    k = 0
    for n in calls:
        for b in states:
            states[b] = models[b].advance(states[b], frozen, k, n)
        k += n
        yield states["eager"], states["native"]


WORLDS = {
    "floor": {},
    "no-collision": {"self_collision": False},
    "vacuum": {"floor": False, "gravity": (0.0, 0.0, 0.0)},
    "no-floor-gravity": {"floor": False, "global_damping": 0.05},
    "fixed": {"fixed": True},
}


# Cycles that end the robots (at 6-10 Hz) inside the last call of CALLS at either step
# (VX1's is 1.57x longer).
CALLS = [1, 30, 97, 250]
CYCLES = {"vx1": 1.0, "vx2": 0.6}


@pytest.mark.parametrize("preset", list(PRESETS))
@pytest.mark.parametrize("world", list(WORLDS))
def test_native_equals_eager_in_float64(world, preset):
    changes = dict(WORLDS[world])
    bots = random_robots(4, (3, 3, 3), seed=11, fill=0.8)
    if changes.pop("fixed", False):
        bots = with_fixed(bots)
    # short settle, high frequency: the actuation starts within the run, and the robots'
    # own ends fall inside a call, at different steps
    cfg = PRESETS[preset](model="beam", dtype="float64", settle_time=0.02,
                          cycles=CYCLES[preset], **changes)
    ends = BeamModel.build(bots, cfg).end_steps.tolist()
    last = sum(CALLS[:-1])
    assert all(last < e < last + CALLS[-1] for e in ends) and len(set(ends)) > 2, ends
    for eager, fused in run_both(bots, cfg, CALLS):
        for f in FIELDS:
            a, b = getattr(eager, f), getattr(fused, f)
            scale = float(a.abs().max()) + 1e-30
            assert float((a - b).abs().max()) <= 1e-10 * scale, f
    moved = (fused.x - BeamModel.build(bots, cfg).body.rest_x).abs().max()
    assert float(moved) > 1e-3 * L  # the comparison saw motion


@pytest.mark.parametrize("preset", list(PRESETS))
def test_native_equals_eager_with_size_factors_at_their_floor(preset):
    # amplitude 0.95: a voxel's size 1 + a sin(...) dips to 0.05 and is held at
    # step.MIN_SIZE = 0.1 by both backends
    bots = random_robots(2, (3, 3, 2), seed=21, fill=0.9)
    cfg = PRESETS[preset](model="beam", dtype="float64", settle_time=0.0, cycles=1.0,
                          amplitude=0.95, floor=False, gravity=(0.0, 0.0, 0.0),
                          internal_damping=1.0, global_damping=0.05,
                          # at 1.95 L a VX1 muscle's contacts pass the watch radius
                          self_collision=False)
    model = BeamModel.build(bots, cfg)
    body = model.body
    angle = (2 * torch.pi * torch.arange(-1, 200, dtype=torch.float64)[:, None] * body.dt
             * body.frequency).view(-1, 1, 1, 1, bots.batch_size)  # [steps, 1, 1, 1, B]
    raw = 1 + body.actuation * (body.sin_phase * angle.cos() + body.cos_phase * angle.sin())
    assert float(raw.min()) < 0.06  # sizes the clamp holds at 0.1 occur in the run
    for eager, fused in run_both(bots, cfg, [1, 60, 139]):
        for f in FIELDS:
            a, b = getattr(eager, f), getattr(fused, f)
            assert bool(torch.isfinite(a).all()), f
            scale = float(a.abs().max()) + 1e-30
            assert float((a - b).abs().max()) <= 1e-10 * scale, f


@pytest.mark.parametrize("preset", list(PRESETS))
def test_native_follows_eager_in_float32(preset):
    bots = random_robots(4, (3, 3, 3), seed=12, fill=0.8)
    cfg = PRESETS[preset](model="beam", settle_time=0.02, cycles=0.6)
    for call, (eager, fused) in enumerate(run_both(bots, cfg, [5, 45, 250])):
        assert fused.x.dtype == torch.float32
        if call == 0:  # the same float32 operations: equal bit for bit at first
            for f in FIELDS:
                assert torch.equal(getattr(eager, f), getattr(fused, f)), f
            assert float(fused.w.abs().max()) > 0  # with rotations to turn into vectors
        # contact switches (stick/slip) amplify rounding: agreement to 1% of a voxel
        torch.testing.assert_close(fused.x, eager.x, rtol=0, atol=1e-2 * L)


@pytest.mark.parametrize("preset", list(PRESETS))
def test_simulate_native_equals_eager_with_events(preset):
    bots = random_robots(3, (3, 3, 2), seed=13, fill=0.9)
    cfg = PRESETS[preset](model="beam", dtype="float64", settle_time=0.03, cycles=1.0,
                          check_every=100)
    eager = ts.simulate(bots, cfg.replace(backend="eager"), record_every=70)
    fused = ts.simulate(bots, cfg.replace(backend="native"), record_every=70)
    assert len(set(fused.steps.tolist())) == 3
    torch.testing.assert_close(fused.fitness, eager.fitness, rtol=0, atol=1e-9)
    torch.testing.assert_close(fused.trace.positions, eager.trace.positions, rtol=0,
                               atol=1e-10 * L)
    torch.testing.assert_close(fused.trace.orientations, eager.trace.orientations, rtol=0,
                               atol=1e-9)


@pytest.mark.parametrize("preset", list(PRESETS))
def test_a_robot_is_bit_identical_alone_and_in_a_large_batch(preset):
    crowd = random_robots(70, (3, 3, 3), seed=14, fill=0.8)  # more than two tiles
    cfg = PRESETS[preset](model="beam", settle_time=0.02, cycles=0.3)
    for dtype in ("float32", "float64"):
        together = ts.simulate(crowd, cfg.replace(dtype=dtype, backend="native"))
        # 13 robots: a tile of 13 lanes, whole vectors and a remainder
        few = ts.simulate(crowd[28:41], cfg.replace(dtype=dtype, backend="native"))
        assert torch.equal(few.fitness, together.fitness[28:41])
        for b in (0, 41, 69):
            alone = ts.simulate(crowd[b], cfg.replace(dtype=dtype, backend="native"))
            assert torch.equal(alone.fitness, together.fitness[b:b + 1])
            assert torch.equal(alone.voxel_centers.nan_to_num(),
                               together.voxel_centers[b:b + 1].nan_to_num())


def hairpins() -> ts.Robots:
    """Two hairpins (as in test_beam_collision) that fold onto themselves under gravity."""
    material = torch.zeros(2, 7, 1, 3, dtype=torch.long)
    material[:, :, 0, 0] = 1
    material[:, :, 0, 2] = 1
    material[:, 0, 0, 1] = 1
    return ts.Robots(material=material, phase=torch.zeros(material.shape, dtype=torch.float64),
                     frequency=torch.tensor([2.0, 3.0], dtype=torch.float64))


@pytest.mark.parametrize("preset", list(PRESETS))
def test_lazy_near_lists_give_the_contacts_of_lists_rebuilt_every_step(monkeypatch, preset):
    bots = hairpins()
    cfg = PRESETS[preset](model="beam", dtype="float64", settle_time=0.4, cycles=0.0)
    builds = []
    near_list = collision.near_list

    def counted(*args):
        builds.append(1)
        return near_list(*args)

    monkeypatch.setattr(collision, "near_list", counted)

    def run(backend: str) -> torch.Tensor:
        model = BeamModel.build(bots, cfg.replace(backend=backend))
        state = model.rest_state()
        frozen = torch.zeros(2, dtype=torch.bool)
        for k in range(0, 900, 50):
            state = model.advance(state, frozen, k, 50)
        return state.x

    lazy = {b: run(b) for b in ("eager", "native")}
    lazy_builds = len(builds)
    # a margin of -1: every robot rebuilds its list at every step
    monkeypatch.setattr(collision, "near_margin",
                        lambda body, cfg: torch.full((body.batch_size,), -1.0,
                                                     dtype=body.rest_x.dtype))
    every = {b: run(b) for b in ("eager", "native")}
    assert 1 < lazy_builds < 900 // 10 and len(builds) - lazy_builds == 900
    assert torch.equal(lazy["eager"], every["eager"])  # the same contacts, bit for bit
    assert torch.equal(lazy["native"], every["native"])
    torch.testing.assert_close(lazy["native"], lazy["eager"], rtol=0, atol=1e-10 * L)
    # the fold brought candidate pairs into contact
    model = BeamModel.build(bots, cfg)
    pairs = model.pairs
    flat = lazy["native"].flatten(1, 3)  # [3, cells, B]

    def ends(index: torch.Tensor) -> torch.Tensor:
        return torch.gather(flat, 1, index.long().unsqueeze(0).expand(3, *index.shape))

    gap = (ends(pairs.second) - ends(pairs.first)).norm(dim=0)  # [P, B]
    touching = pairs.valid & (gap < 2 * cfg.preset.contact_envelope * L)
    assert bool(touching.any(0).all())


@pytest.mark.parametrize("preset", list(PRESETS))
def test_contacts_do_not_depend_on_the_watch_radius(monkeypatch, preset):
    # The kernel tests only the near pairs whose slack (distance when the list was built,
    # less the contact reach) is within the diagonal of the robot's displacement box. A
    # wider watch radius rebuilds less often, so that box grows larger and more pairs
    # with more slack sit on the list: the contacts must be the same, bit for bit.
    bots = hairpins()
    cfg = PRESETS[preset](model="beam", dtype="float64", settle_time=0.4, cycles=0.0)

    def run() -> torch.Tensor:
        model = BeamModel.build(bots, cfg.replace(backend="native"))
        state = model.rest_state()
        for k in range(0, 900, 50):
            state = model.advance(state, torch.zeros(2, dtype=torch.bool), k, 50)
        return state.x

    default = run()
    monkeypatch.setattr(collision, "WATCH_RADIUS", 4.0)
    wide = run()
    assert torch.equal(default, wide)


@pytest.mark.parametrize("margin", [0.1, 6.0])
def test_far_lists_of_any_margin_give_the_eager_paths_contacts(monkeypatch, margin):
    # A far list holds the candidates within watch + FAR_MARGIN and is rescanned from all
    # candidates (by the runs of candidate_runs) once the robot's displacements span
    # 0.98 FAR_MARGIN: with a thin margin the folding hairpins rescan often, with a wide
    # one never; either way the near lists, and so the contacts, are the eager path's.
    monkeypatch.setattr(native, "FAR_MARGIN", margin)
    bots = hairpins()
    cfg = ts.SimConfig(model="beam", dtype="float64", settle_time=0.4, cycles=0.0)

    def run(backend: str) -> torch.Tensor:
        model = BeamModel.build(bots, cfg.replace(backend=backend))
        state = model.rest_state()
        for k in range(0, 900, 50):
            state = model.advance(state, torch.zeros(2, dtype=torch.bool), k, 50)
        return state.x

    torch.testing.assert_close(run("native"), run("eager"), rtol=0, atol=1e-10 * L)


def test_candidate_runs_bound_each_first_voxels_candidates():
    bots = ts.Robots.cat([random_robots(4, (4, 3, 3), seed=18, fill=0.7),
                          random_robots(1, (4, 3, 3), seed=19, fill=0.0)])  # one empty
    pairs = native.candidate_pairs(bots, ts.SimConfig(model="beam"))
    first = pairs.first.T.contiguous()  # [B, P]
    count = pairs.valid.sum(0).int().contiguous()
    B, P = first.shape
    cells = 5 * 4 * 4
    runs = torch.full((B, cells + 1), -1, dtype=torch.int32)
    native.library().torchsoft_beam_candidate_runs(first.data_ptr(), count.data_ptr(), B, P,
                                                   cells, runs.data_ptr())
    for b in range(B):
        mine = first[b, : int(count[b])].long()
        assert bool((mine[1:] >= mine[:-1]).all())  # sorted by first voxel
        expected = torch.searchsorted(mine, torch.arange(cells + 1))  # candidates below c
        assert torch.equal(runs[b].long(), expected)
    assert int(count[-1]) == 0 and bool((runs[-1] == 0).all())
    assert int(count[:-1].min()) > 0


def test_auto_falls_back_to_eager_with_a_warning_when_the_kernel_does_not_build(monkeypatch):
    monkeypatch.setattr(native, "available", lambda: False)
    beam_model._warn_fallback.cache_clear()
    bots = random_robots(1, (2, 2, 2), seed=15, fill=1.0)
    with pytest.warns(RuntimeWarning, match="native CPU kernel did not build"):
        res = ts.simulate(bots, ts.SimConfig(model="beam", settle_time=0.01, cycles=0.1))
    assert bool(torch.isfinite(res.fitness).all())
    assert BeamModel.build(bots, ts.SimConfig(model="beam")).backend == "eager"
    with pytest.raises(ValueError, match="^backend: 'native' needs a C\\+\\+ compiler"):
        ts.simulate(bots, ts.SimConfig(model="beam", backend="native"))
    beam_model._warn_fallback.cache_clear()


@pytest.mark.parametrize("preset", list(PRESETS))
def test_the_kernel_finds_the_same_candidate_pairs_as_the_tensor_search(preset):
    bots = ts.Robots.cat([random_robots(5, (4, 3, 3), seed=16, fill=0.7),
                          random_robots(1, (4, 3, 3), seed=17, fill=0.0)])  # one empty
    cfg = PRESETS[preset](model="beam")
    ours, reference = native.candidate_pairs(bots, cfg), collision.candidate_pairs(bots, cfg)
    assert int(reference.valid.sum()) > 0
    assert ours.first.dtype == ours.second.dtype == torch.int32  # half the memory
    for f in dataclasses.fields(reference):
        mine, theirs = getattr(ours, f.name), getattr(reference, f.name)
        if f.name in ("first", "second"):
            mine = mine.long()
        assert torch.equal(mine, theirs), f.name


@pytest.mark.parametrize("preset", list(PRESETS))
def test_the_profiled_kernel_times_every_stage_and_changes_no_result(monkeypatch, preset):
    bots = random_robots(3, (4, 4, 3), seed=5, fill=0.9)
    cfg = PRESETS[preset](model="beam", settle_time=0.02, cycles=0.5)
    plain = ts.simulate(bots, cfg)
    monkeypatch.setenv(native.PROFILE_ENV, "1")
    native.library.cache_clear()
    try:
        native.stage_seconds()  # reset the timers
        start = time.perf_counter()
        timed = ts.simulate(bots, cfg)
        wall = time.perf_counter() - start
        stages = native.stage_seconds()
    finally:
        monkeypatch.delenv(native.PROFILE_ENV)
        native.library.cache_clear()
    assert torch.equal(timed.fitness, plain.fitness)
    assert list(stages) == list(native.STAGES)
    assert all(t > 0 for t in stages.values()), stages  # self-collision stages included
    # the stages are disjoint spans of the kernel's threads (no shares asserted: which
    # stage is largest depends on the machine and its load)
    assert sum(stages.values()) <= wall * torch.get_num_threads() * 1.001, (stages, wall)
    assert native.stage_seconds() is None  # the plain build has no timers


def test_the_kernels_divergence_checks_flag_what_contain_flags_and_halt_those_robots():
    bots = random_robots(5, (3, 3, 2), seed=3, fill=0.9)
    cfg = ts.SimConfig(model="beam", backend="native")
    model = BeamModel.build(bots, cfg)
    state = model.advance(model.rest_state(), torch.zeros(5, dtype=torch.bool), 0, 20)
    x, v = state.x.clone(), state.v.clone()
    v[2, 0, 1, 0, 1] = torch.nan  # robot 1: a non-finite entry
    x[0, 0, 0, 0, 3] += 10 * L  # robot 3: a link strained past max_strain (2), far
    bad = dataclasses.replace(state, x=x, v=v)
    expected = [False, True, False, True, False]
    _, flagged = model.contain(dataclasses.replace(bad, x=x.clone(), v=v.clone()),
                               torch.zeros(5, dtype=torch.bool))
    assert flagged.tolist() == expected  # the reference: Python's test

    def run(frozen, n, check_every):  # the kernel advances the state in place: a copy,
        # and a fresh stepper (it keeps near lists between calls)
        copy = dataclasses.replace(
            bad, x=x.clone(), v=v.clone(), q=bad.q.clone(), w=bad.w.clone(),
            static=bad.static.clone(), history=type(bad.history)(
                *(t.clone() for t in dataclasses.astuple(bad.history))))
        stepper = native.NativeStepper(model.body, cfg, model.pairs)
        return stepper.run(copy, frozen, 20, n, check_every=check_every,
                           max_strain=cfg.max_strain)

    _, halted = run(torch.zeros(5, dtype=torch.bool), 7, 1000)
    assert not halted.any()  # no multiple of 1000 in steps 21..27, no robot's end
    frozen = torch.tensor([True, False, False, False, False])
    # checked at steps 21 and 42 (the link snaps back to half its strain a step)
    after, halted = run(frozen, 30, 21)
    assert halted.tolist() == [True, *expected[1:]]  # the frozen stay frozen
    once, _ = run(torch.zeros(5, dtype=torch.bool), 1, 21)  # a halted robot stops at 21
    assert torch.equal(after.x[..., 3], once.x[..., 3])
    assert not torch.equal(after.x[..., 2], once.x[..., 2])  # the others went on


def test_native_and_eager_runs_flag_the_same_unstable_robots():
    soft = random_robots(4, (3, 3, 2), seed=6, fill=0.9)
    hard = torch.where(soft.material > 0, 3, 0)
    mixed = torch.where(torch.tensor([0, 1, 0, 1]).view(4, 1, 1, 1).bool(), hard, soft.material)
    bots = dataclasses.replace(soft, material=mixed)
    base = ts.SimConfig(model="beam", cycles=1.0, settle_time=0.05, check_every=64,
                        dtype="float64")
    cfg = base.replace(dt=float(ts.simulate(soft[0], base.replace(cycles=0.0)).dt[0]))
    eager = ts.simulate(bots, cfg.replace(backend="eager"))
    fused = ts.simulate(bots, cfg.replace(backend="native"))
    assert fused.diverged.tolist() == eager.diverged.tolist() == [False, True, False, True]
    torch.testing.assert_close(fused.fitness, eager.fitness, rtol=0, atol=1e-9)


def test_the_kernels_parameters_are_passed_by_name():
    """native.py fills the kernel's Params by field name from the kernel's own layout; a
    field that either side lacks is an error naming it, never a value in the wrong slot."""
    lib = native.library()
    cls = native.params_type(lib)
    names = [name for name, _ in cls._fields_]
    assert ctypes.sizeof(cls) == lib.torchsoft_beam_params_size()
    assert names[:5] == ["X", "Y", "Z", "B", "P"] and "friction" in names
    assert len(set(names)) == len(names)
    values = dict.fromkeys(names, 0)
    params = native.make_params(cls, {**values, "L": 0.01, "friction": 2})
    assert (params.L, params.friction) == (0.01, 2)
    with pytest.raises(ValueError, match=r"missing \['L'\]"):
        native.make_params(cls, {k: v for k, v in values.items() if k != "L"})
    with pytest.raises(ValueError, match=r"unknown \['Ll'\]"):
        native.make_params(cls, {**values, "Ll": 0.01})
