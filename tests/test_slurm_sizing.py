"""The SLURM launcher's size check (hydra_plugins/torchsoft_slurm/_sizing.py), on the text
scontrol and sinfo print: no SLURM needed."""

import math

import pytest

from hydra_plugins.torchsoft_slurm._sizing import minutes, parse_partition, refusal

SCONTROL = ("PartitionName=debug AllowGroups=ALL Default=YES MaxNodes=UNLIMITED "
            "MaxTime=01:00:00 MinNodes=0 Nodes=vm State=UP TotalCPUs=2 TotalNodes=1")


@pytest.mark.parametrize(("text", "expect"), [
    ("UNLIMITED", math.inf), ("01:00:00", 60), ("2-00:00:00", 2880), ("1-12", 2160),
    ("30:00", 30), ("45", 45), ("00:00:30", 0.5)])
def test_slurm_times_read_as_minutes(text, expect):
    assert minutes(text) == expect


def test_a_partition_offers_its_largest_node():
    part = parse_partition(SCONTROL, "2 21691\n16 64000\n")
    assert (part.name, part.max_minutes, part.cpus, part.memory_mb, part.nodes) == \
        ("debug", 60, 16, 64000, 1)


@pytest.mark.parametrize(("params", "names"), [
    ({"cpus_per_task": 4, "timeout_min": 10}, ["cpus_per_task=4", "has 2 CPUs", "at most 2"]),
    ({"cpus_per_task": 1, "mem_gb": 32, "timeout_min": 10}, ["mem_gb=32", "at most 21"]),
    ({"cpus_per_task": 1, "timeout_min": 2880}, ["timeout_min=2880", "at most 60", "MaxTime"]),
    ({"cpus_per_task": 1, "nodes": 3, "timeout_min": 10}, ["nodes=3", "1 node"]),
])
def test_a_request_no_node_can_hold_is_refused_naming_the_setting(params, names):
    why = refusal(params, parse_partition(SCONTROL, "2 21691\n"))
    assert why is not None and "\n" not in why
    for name in names:
        assert name in why, why


def test_a_request_that_fits_passes():
    part = parse_partition(SCONTROL, "2 21691\n")
    assert refusal({"cpus_per_task": 2, "mem_gb": 4, "timeout_min": 60}, part) is None
