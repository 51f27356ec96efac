"""Will a SLURM request ever start? The partition's limits against the job's request.

SLURM queues a job that no node of its partition can hold (more CPUs or memory than its
largest node, a time limit past MaxTime) and leaves it pending for ever, with the reason
``PartitionConfig``, ``PartitionTimeLimit`` or ``Resources`` in squeue. The launcher asks
``scontrol`` and ``sinfo`` first and refuses such a sweep in one line naming the setting.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess

# squeue reasons of a job that waits for something that will never change by itself
NEVER = ("PartitionConfig", "PartitionTimeLimit", "PartitionNodeLimit", "BadConstraints",
         "ReqNodeNotAvail", "InvalidAccount", "InvalidQOS", "PartitionDown",
         "PartitionInactive")


@dataclasses.dataclass(frozen=True)
class Partition:
    """What a partition offers a one-node job.

    Attributes:
        name: the partition.
        max_minutes: its MaxTime (inf: UNLIMITED).
        cpus: CPUs of its largest node.
        memory_mb: memory of its largest node (SLURM's RealMemory), MB.
        nodes: how many nodes it has.
    """

    name: str
    max_minutes: float
    cpus: int
    memory_mb: int
    nodes: int


def minutes(slurm_time: str) -> float:
    """``UNLIMITED``, ``[days-]hours:minutes:seconds``, ``minutes:seconds`` or ``minutes``
    as minutes."""
    if slurm_time in ("UNLIMITED", "INFINITE", "NONE"):
        return math.inf
    days, _, clock = slurm_time.rpartition("-")
    parts = [int(p) for p in clock.split(":")]
    if days:
        parts += [0] * (3 - len(parts))  # days-hours[:minutes[:seconds]]
        h, m, s = parts
    elif len(parts) == 3:
        h, m, s = parts
    elif len(parts) == 2:
        h, (m, s) = 0, parts
    else:
        h, m, s = 0, parts[0], 0
    return int(days or 0) * 1440 + h * 60 + m + s / 60


def parse_partition(scontrol_line: str, sinfo_lines: str) -> Partition:
    """A Partition from ``scontrol -o show partition P`` and ``sinfo -h -N -p P -o '%c %m'``."""
    fields = dict(f.split("=", 1) for f in scontrol_line.split() if "=" in f)
    nodes = [line.split() for line in sinfo_lines.splitlines() if line.strip()]
    cpus = max((int(c.rstrip("+")) for c, _ in nodes), default=0)
    memory = max((int(m.rstrip("+")) for _, m in nodes), default=0)
    return Partition(fields["PartitionName"], minutes(fields.get("MaxTime", "UNLIMITED")),
                     cpus, memory, int(fields.get("TotalNodes", len(nodes))))


def find_partition(name: str | None) -> Partition | None:
    """The partition ``name`` (None: the default one) as SLURM describes it now; None when
    SLURM does not answer (the submission then says why).

    Raises:
        ValueError: no such partition (naming the ones there are).
    """
    try:
        shown = subprocess.run(["scontrol", "-o", "show", "partition"], capture_output=True,
                               text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if shown.returncode != 0:
        return None
    lines = [line for line in shown.stdout.splitlines() if line.startswith("PartitionName=")]
    names = [line.split()[0].partition("=")[2] for line in lines]
    if name is None:
        chosen = next((line for line in lines if " Default=YES" in line), None)
        if chosen is None:
            raise ValueError("hydra.launcher.partition: this cluster has no default "
                             f"partition; choose one of {', '.join(names)}")
    else:
        chosen = next((line for line, n in zip(lines, names, strict=True) if n == name), None)
        if chosen is None:
            raise ValueError(f"hydra.launcher.partition={name}: no such partition; choose "
                             f"one of {', '.join(names)}")
    part = chosen.split()[0].partition("=")[2]
    nodes = subprocess.run(["sinfo", "-h", "-N", "-p", part, "-o", "%c %m"],
                           capture_output=True, text=True, timeout=30).stdout
    return parse_partition(chosen, nodes)


def refusal(params: dict, part: Partition) -> str | None:
    """One line saying why a job of the launcher's ``params`` can never start in ``part``,
    naming the setting and what the partition allows; None when it fits."""
    cpus = (params.get("cpus_per_task") or 1) * (params.get("tasks_per_node") or 1)
    mem_gb, timeout = params.get("mem_gb"), params.get("timeout_min") or 0
    where = f"partition {part.name}"
    if (params.get("nodes") or 1) > part.nodes:
        return (f"hydra.launcher.nodes={params['nodes']}: {where} has {part.nodes} node(s); "
                "the job could never start")
    if cpus > part.cpus:
        return (f"hydra.launcher.cpus_per_task={params.get('cpus_per_task')}: the largest node "
                f"of {where} has {part.cpus} CPUs; set at most {part.cpus} (and threads=0 or "
                "fewer), or choose another hydra.launcher.partition")
    if mem_gb and mem_gb * 1024 > part.memory_mb:
        return (f"hydra.launcher.mem_gb={mem_gb}: the largest node of {where} has "
                f"{part.memory_mb / 1024:.1f} GB; set at most {part.memory_mb // 1024}")
    if timeout > part.max_minutes:
        return (f"hydra.launcher.timeout_min={timeout}: {where} allows at most "
                f"{part.max_minutes:g} minutes (MaxTime); set at most {part.max_minutes:g} "
                "(a timed-out job is requeued and resumes: hydra.launcher.max_num_timeout)")
    return None
