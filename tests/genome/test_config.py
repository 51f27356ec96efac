import pytest

from torchsoft.genome import GenomeConfig


def test_defaults_follow_the_original_code():
    cfg = GenomeConfig()
    assert (cfg.init_add_node, cfg.init_add_link, cfg.init_weight, cfg.init_remove_link,
            cfg.init_function) == (5, 10, 100, 5, 100)
    assert cfg.weight_sigma == 0.5 and cfg.body_probability == 0.5 and not cfg.hard_output
    assert cfg.n_body_outputs == 2 and GenomeConfig(hard_output=True).n_body_outputs == 3


@pytest.mark.parametrize(
    "field, value",
    [
        ("node_capacity", 7), ("edge_capacity", 5), ("max_retries", 0), ("init_weight", -1),
        ("weight_sigma", 0.0), ("weight_bound", float("nan")), ("body_probability", 1.5),
        ("min_filled", -0.1), ("new_node_function", "tanh"), ("operator_weights", (1, 1)),
        ("operator_weights", (0, 0, 0, 0, 0, 0)), ("add_link_weight", 2.0),
        ("hard_output", 1), ("min_voxels_changed", 0), ("frequency_gain", 20.0),
    ],
)
def test_invalid_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        GenomeConfig(**{field: value})
