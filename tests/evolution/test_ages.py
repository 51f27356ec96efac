"""Protection rules of child_births and the per-trial shape table."""

import torch

from torchsoft.evolution.ages import KIND_BODY, KIND_CONTROL, MorphologyTable, child_births


def _births(protection, kind, changed, morph, table, min_changed=0.0, generation=10):
    return child_births(protection=protection, generation=generation,
                        parent_birth=torch.tensor([[4, 4, 4, 4]]), kind=torch.tensor([kind]),
                        voxels_changed=torch.tensor([changed]), morph=torch.tensor([morph]),
                        table=table, min_changed=min_changed)


def test_table_keeps_earliest_birth_per_shape_and_trial():
    table = MorphologyTable.empty(2).record(torch.tensor([[5, 3], [5, 5]]),
                                            torch.tensor([[2, 1], [7, 6]]))
    table = table.record(torch.tensor([[3, 9], [1, 5]]), torch.tensor([[0, 4], [8, 9]]))
    seen, birth = table.lookup(torch.tensor([[3, 5, 9, 1], [5, 1, 3, 9]]))
    assert seen.tolist() == [[True, True, True, False], [True, True, False, False]]
    assert birth[seen].tolist() == [0, 2, 4, 6, 8]
    again = MorphologyTable.from_state_dict(table.state_dict())
    assert all(torch.equal(a, b) for a, b in zip(again.keys, table.keys, strict=True))


def test_morph_resets_only_new_shapes_with_enough_change():
    table = MorphologyTable.empty(1).record(torch.tensor([[100]]), torch.tensor([[1]]))
    kind = [KIND_BODY, KIND_BODY, KIND_CONTROL, KIND_BODY]
    # new shape, enough change | seen shape (older record wins) | control | new, too few
    births = _births("morph", kind, [5, 5, 0, 2], [7, 100, 100, 8], table, min_changed=3)
    assert births.tolist() == [[10, 1, 4, 4]]


def test_seen_shape_keeps_own_age_when_older_than_the_record():
    table = MorphologyTable.empty(1).record(torch.tensor([[100]]), torch.tensor([[9]]))
    births = _births("morph", [KIND_BODY] * 4, [1] * 4, [100] * 4, table)
    assert births.tolist() == [[4, 4, 4, 4]]


def test_control_resets_controller_children_and_none_never_resets():
    table = MorphologyTable.empty(1)
    kind = [KIND_BODY, KIND_CONTROL, KIND_CONTROL, KIND_BODY]
    assert _births("control", kind, [9] * 4, [1, 2, 3, 4], table).tolist() == [[4, 10, 10, 4]]
    assert _births("none", kind, [9] * 4, [1, 2, 3, 4], table).tolist() == [[4, 4, 4, 4]]
