"""Protection rules of child_births and the per-trial shape table (SPEC section 4)."""

import pytest
import torch

from torchsoft.evolution.ages import MorphologyTable, child_births
from torchsoft.variation import KIND_BODY, KIND_CONTROL


def _births(protection, kind, changed, morph, table, min_changed=0.0, generation=10,
            parent_birth=(4, 4, 4, 4)):
    return child_births(protection=protection, generation=generation,
                        parent_birth=torch.tensor([parent_birth]), kind=torch.tensor([kind]),
                        voxels_changed=torch.tensor([changed]), morph=torch.tensor([morph]),
                        table=table, min_changed=min_changed)


def _entry(table, shape, trial=0):
    seen, age = table.lookup(torch.tensor([[shape]] * len(table.keys)))
    return int(age[trial, 0]) if seen[trial, 0] else None


def test_table_keeps_latest_write_per_shape_and_trial():
    table = MorphologyTable.empty(2).record(torch.tensor([[5, 3], [5, 5]]),
                                            torch.tensor([[2, 1], [7, 6]]))
    table = table.record(torch.tensor([[3, 9], [1, 5]]), torch.tensor([[0, 4], [8, 9]]))
    seen, age = table.lookup(torch.tensor([[3, 5, 9, 1], [5, 1, 3, 9]]))
    assert seen.tolist() == [[True, True, True, False], [True, True, False, False]]
    # trial 0: 3 overwritten 1 -> 0, 5 = 2, 9 = 4; trial 1: 5 written 7, 6, then 9.
    assert age[seen].tolist() == [0, 2, 4, 9, 8]
    again = MorphologyTable.from_state_dict(table.state_dict())
    assert all(torch.equal(a, b) for a, b in zip(again.keys, table.keys, strict=True))
    assert all(torch.equal(a, b) for a, b in zip(again.ages, table.ages, strict=True))


def test_an_old_earliest_birth_table_is_refused():
    with pytest.raises(ValueError, match="birth generations"):
        MorphologyTable.from_state_dict({"counts": torch.tensor([0]),
                                         "keys": torch.zeros(0, dtype=torch.int64),
                                         "births": torch.zeros(0, dtype=torch.int64)})


def test_morph_resets_only_new_shapes_with_enough_change():
    table = MorphologyTable.empty(1).record(torch.tensor([[100]]), torch.tensor([[9]]))
    kind = [KIND_BODY, KIND_BODY, KIND_CONTROL, KIND_BODY]
    # new shape, enough change | recorded shape (entry 9 > inherited 6) | control | new,
    # too few changes
    births, _ = _births("morph", kind, [5, 5, 0, 2], [7, 100, 101, 8], table, min_changed=3)
    assert births.tolist() == [[10, 1, 4, 4]]


def test_a_remade_shape_takes_the_larger_of_inherited_age_and_entry():
    table = MorphologyTable.empty(1).record(torch.tensor([[100, 200]]), torch.tensor([[3, 8]]))
    # inherited ages 6, 6, 2, 9 at g=10; entries 3 (shape 100) and 8 (shape 200)
    births, after = _births("morph", [KIND_BODY] * 4, [9] * 4, [100, 300, 200, 400], table,
                            parent_birth=(4, 4, 8, 1))
    ages = 10 - births
    assert ages.tolist() == [[6, 0, 8, 0]]
    assert _entry(after, 100) == 6 and _entry(after, 200) == 8 and _entry(after, 300) == 0


def test_an_extinct_shapes_entry_does_not_grow():
    table = MorphologyTable.empty(1).record(torch.tensor([[100]]), torch.tensor([[5]]))
    # Shape 100 is not made for 40 generations: other shapes write, 100 stays at 5.
    for g in range(11, 51):
        _, table = _births("morph", [KIND_BODY] * 4, [9] * 4, [g, g + 1000, g + 2000, g + 3000],
                           table, generation=g, parent_birth=(g, g, g, g))
    assert _entry(table, 100) == 5
    # Re-made at generation 60 by a child of inherited age 2: max(2, 5), not 60 - birth.
    births, _ = _births("morph", [KIND_BODY] * 4, [9] * 4, [100, 1, 2, 3], table,
                        generation=60, parent_birth=(58, 58, 58, 58))
    assert 60 - int(births[0, 0]) == 5


@pytest.mark.parametrize("protection", ["none", "morph", "control"])
def test_a_controller_childs_evaluation_writes_its_shapes_entry(protection):
    table = MorphologyTable.empty(1).record(torch.tensor([[100]]), torch.tensor([[20]]))
    births, after = _births(protection, [KIND_CONTROL] + [KIND_BODY] * 3, [0, 9, 9, 9],
                            [100, 1, 2, 3], table, parent_birth=(7, 4, 4, 4))
    age = 10 - int(births[0, 0])
    assert age == (0 if protection == "control" else 3)  # a controller child ignores the table
    assert _entry(after, 100) == age  # and overwrites the older, larger entry 20


def test_two_same_shape_children_resolve_in_child_index_order():
    table = MorphologyTable.empty(1)
    # Children 0 and 2 make the new shape 50 (enough change); child 1 another shape.
    # Child 0 is reborn and writes 0; child 2 then finds 50 recorded and keeps
    # max(inherited 7, 0) = 7 instead of being reborn too.
    births, after = _births("morph", [KIND_BODY] * 4, [9] * 4, [50, 60, 50, 70], table,
                            parent_birth=(4, 4, 3, 4))
    assert (10 - births).tolist() == [[0, 0, 7, 0]]
    assert _entry(after, 50) == 7  # the last child of the shape wrote last


def test_same_shape_chain_carries_through_a_controller_child():
    table = MorphologyTable.empty(1).record(torch.tensor([[50]]), torch.tensor([[9]]))
    # Child 0 (body): max(6, 9) = 9. Child 1 (controller): inherits 2, writes 2.
    # Child 3 (body): max(1, 2) = 2, reading child 1's entry, not the table's 9.
    births, after = _births("morph", [KIND_BODY, KIND_CONTROL, KIND_BODY, KIND_BODY],
                            [9, 0, 9, 9], [50, 50, 60, 50], table, parent_birth=(4, 8, 4, 9))
    assert (10 - births).tolist() == [[9, 2, 0, 2]]
    assert _entry(after, 50) == 2


def test_control_resets_controller_children_and_none_never_resets():
    table = MorphologyTable.empty(1).record(torch.tensor([[1]]), torch.tensor([[30]]))
    kind = [KIND_BODY, KIND_CONTROL, KIND_CONTROL, KIND_BODY]
    assert _births("control", kind, [9] * 4, [1, 2, 3, 4], table)[0].tolist() == [[4, 10, 10, 4]]
    assert _births("none", kind, [9] * 4, [1, 2, 3, 4], table)[0].tolist() == [[4, 4, 4, 4]]


def test_per_trial_protections_equal_each_trial_alone():
    g = torch.Generator().manual_seed(3)
    t, c = 3, 25
    morph = torch.randint(6, (t, c), generator=g)
    kind = torch.randint(1, 3, (t, c), generator=g)
    changed = torch.randint(10, (t, c), generator=g)
    parent = torch.randint(30, (t, c), generator=g)
    table = MorphologyTable.empty(t).record(torch.randint(6, (t, 4), generator=g),
                                            torch.randint(20, (t, 4), generator=g))
    names, thresholds = ["none", "morph", "control"], torch.tensor([0.0, 4.0, 2.0])
    both, after = child_births(protection=names, generation=30, parent_birth=parent, kind=kind,
                               voxels_changed=changed, morph=morph, table=table,
                               min_changed=thresholds)
    for i in range(t):
        one = MorphologyTable(keys=(table.keys[i],), ages=(table.ages[i],))
        alone, after_one = child_births(
            protection=names[i], generation=30, parent_birth=parent[i:i + 1],
            kind=kind[i:i + 1], voxels_changed=changed[i:i + 1], morph=morph[i:i + 1],
            table=one, min_changed=float(thresholds[i]))
        assert torch.equal(both[i], alone[0])
        assert torch.equal(after.ages[i], after_one.ages[0])
    assert not torch.equal(both[0], both[1])  # the protections did differ


def test_sequential_reference_agrees():
    """The vectorised rule equals a plain one-child-at-a-time loop over a dict."""
    g = torch.Generator().manual_seed(11)
    t, c, gen = 4, 25, 40
    for _ in range(5):
        morph = torch.randint(8, (t, c), generator=g)
        kind = torch.randint(1, 3, (t, c), generator=g)
        changed = torch.randint(6, (t, c), generator=g)
        parent = torch.randint(gen, (t, c), generator=g)
        old_m = torch.randint(8, (t, 3), generator=g)
        old_a = torch.randint(50, (t, 3), generator=g)
        table = MorphologyTable.empty(t).record(old_m, old_a)
        births, after = child_births(protection="morph", generation=gen, parent_birth=parent,
                                     kind=kind, voxels_changed=changed, morph=morph,
                                     table=table, min_changed=3.0)
        for i in range(t):
            d = dict(zip(old_m[i].tolist(), old_a[i].tolist(), strict=True))
            for j in range(c):
                a = gen - int(parent[i, j])
                m = int(morph[i, j])
                if int(kind[i, j]) == KIND_BODY:
                    if m in d:
                        a = max(a, d[m])
                    elif int(changed[i, j]) >= 3:
                        a = 0
                d[m] = a
                assert gen - int(births[i, j]) == a
            keys = after.keys[i].tolist()
            assert dict(zip(keys, after.ages[i].tolist(), strict=True)) == d
