"""Run settings as plain dataclasses: the schema of ``conf/`` and the library's input.

``scripts/evolve.py`` registers :class:`EvolveSettings` with Hydra's ConfigStore; the
library itself never imports hydra or omegaconf. :func:`validate` turns the settings into
checked values and raises ``ValueError`` naming the key and the allowed values.
"""

import dataclasses
import math
from typing import Any

from torchsoft.evolution.ages import PROTECTIONS
from torchsoft.genome.config import GenomeConfig
from torchsoft.physics.config import SimConfig
from torchsoft.physics.robots import resolve_device

RESOLUTIONS = {"low": 5, "high": 10}


@dataclasses.dataclass(frozen=True)
class Treatment:
    """One protection rule with its threshold; ``trials`` seeds of it share the run's batch.

    Attributes:
        protection: 'none', 'morph' or 'control'.
        threshold: the morph threshold (fraction of R**3 cells); kept as given for the
            other protections, which ignore it.
    """

    protection: str
    threshold: float

    @property
    def label(self) -> str:
        """``none``, ``control`` or ``morph-t0.2``: a file-name-safe name."""
        return f"morph-t{self.threshold:g}" if self.protection == "morph" else self.protection


@dataclasses.dataclass
class LogSettings:
    """Outputs besides the history.

    Attributes:
        progress: 'auto' (a bar on a TTY, log lines otherwise), 'bar', 'lines' or 'off'.
        line_every_s: seconds between plain progress lines.
        champion_every: generations between champion files; 0 means at every checkpoint.
        rerun: write a ``trial-<seed>.rrd`` recording per trial.
        viewer: 'none' (headless), 'spawn' (a desktop viewer) or 'web' (serve the web
            viewer on 127.0.0.1 and print its URL; after the run it stays up until
            Ctrl-C on a terminal).
        waterfall_every: generations between rainbow-waterfall and Pareto snapshots; 0: none.
        gait_every: generations between champion gaits (from 0); 0: only the final gait.
        gait_frames: frames per gait; 0: no gaits.
    """

    progress: str = "auto"
    line_every_s: float = 10.0
    champion_every: int = 0
    rerun: bool = True
    viewer: str = "none"
    waterfall_every: int = 1
    gait_every: int = 100
    gait_frames: int = 100


@dataclasses.dataclass
class EvolveSettings:
    """Everything that defines a run (the user-facing keys of issue 4).

    Attributes:
        protection: 'none', 'morph' or 'control'.
        threshold: fraction in [0, 1] of the R**3 cells a body mutation must change for
            morphological protection to reset its age.
        treatments: several treatments in one tensor batch, replacing ``protection``:
            each entry a protection name (with ``threshold``) or a mapping
            ``{protection: ..., threshold: ...}``; empty means ``[protection]``.
        resolution: 'low' (R=5), 'high' (R=10) or an int R >= 2.
        seed: the first trial's seed (>= 0).
        trials: consecutive seeds from ``seed`` per treatment; all trials of all
            treatments run in one tensor batch, treatment by treatment.
        generations: selection generations after the initial population.
        population: P, parents per trial and children per generation.
        checkpoint_every: generations between checkpoints.
        device: 'cpu', 'cuda' or 'cuda:N', where the physics runs (genomes, ages and
            selection always run on the CPU).
        task: the task's name (conf/task/: a world and a fitness, set in ``sim``), a label
            recorded in run.json.
        sim: ``torchsoft.SimConfig`` fields (the evaluation).
        genome: ``torchsoft.genome.GenomeConfig`` fields.
        log: outputs besides the history.
        threads: torch threads for scripts/evolve.py; 0 means automatic (1 per joblib
            job, else every CPU the process may use). The library ignores it.
    """

    protection: str = "morph"
    threshold: float = 0.0
    treatments: list[Any] = dataclasses.field(default_factory=list)
    resolution: Any = "low"
    seed: int = 0
    trials: int = 1
    generations: int = 40
    population: int = 25
    checkpoint_every: int = 10
    device: str = "cpu"
    task: str = "flat"
    sim: dict[str, Any] = dataclasses.field(default_factory=dict)
    genome: dict[str, Any] = dataclasses.field(default_factory=dict)
    log: LogSettings = dataclasses.field(default_factory=LogSettings)
    threads: int = 0


def resolve_resolution(value: Any) -> int:
    """R from 'low', 'high' or an int >= 2."""
    if isinstance(value, str) and value in RESOLUTIONS:
        return RESOLUTIONS[value]
    try:
        r = int(value)
        ok = not isinstance(value, bool) and float(value) == r and r >= 2
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"resolution: must be 'low' (R=5), 'high' (R=10) or an int >= 2, "
                         f"got {value!r}")
    return r


def _int_at_least(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name}: must be an int >= {low}, got {value!r}")
    return value


def _protection(name: str, value: Any) -> str:
    if not isinstance(value, str) or value not in PROTECTIONS:
        raise ValueError(f"{name}: must be one of {', '.join(PROTECTIONS)}, got {value!r}")
    return value


def _threshold(name: str, t: Any) -> float:
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) \
            or not 0 <= t <= 1:
        raise ValueError(f"{name}: must be a fraction in [0, 1], got {t!r}")
    return float(t)


def treatments_of(s: EvolveSettings) -> tuple[Treatment, ...]:
    """The run's treatments, checked: ``s.treatments``, or ``[s.protection]`` when empty.

    Raises:
        ValueError: naming the entry (``treatments[i]``) and the allowed values.
    """
    threshold = _threshold("threshold", s.threshold)
    entries = s.treatments
    if entries is None or (isinstance(entries, (list, tuple)) and len(entries) == 0):
        return (Treatment(_protection("protection", s.protection), threshold),)
    if not isinstance(entries, (list, tuple)):
        raise ValueError(f"treatments: must be a list of protection names or of "
                         f"{{protection, threshold}} mappings, got {entries!r}")
    out: list[Treatment] = []
    for i, entry in enumerate(entries):
        name = f"treatments[{i}]"
        if isinstance(entry, Treatment):
            entry = dataclasses.asdict(entry)
        if isinstance(entry, str):
            t = Treatment(_protection(name, entry), threshold)
        elif isinstance(entry, dict):
            unknown = sorted(set(entry) - {"protection", "threshold"})
            if unknown or "protection" not in entry:
                raise ValueError(f"{name}: a mapping needs the key protection and may have "
                                 f"threshold, got {entry!r}")
            t = Treatment(_protection(f"{name}.protection", entry["protection"]),
                          _threshold(f"{name}.threshold", entry.get("threshold", threshold)))
        else:
            raise ValueError(f"{name}: must be a protection name ({', '.join(PROTECTIONS)}) "
                             f"or a {{protection, threshold}} mapping, got {entry!r}")
        same = [u for u in out if u.protection == t.protection
                and (t.protection != "morph" or u.threshold == t.threshold)]
        if same:
            raise ValueError(f"{name}: {t.label} is already a treatment (the threshold only "
                             "matters to morph)")
        out.append(t)
    return tuple(out)


def validate(s: EvolveSettings) -> EvolveSettings:
    """Check every key; returns ``s`` with ``resolution`` resolved to an int, ``threshold``
    a float and ``treatments`` a tuple of :class:`Treatment`.

    Raises:
        ValueError: naming the first bad key and its allowed values.
    """
    treatments = treatments_of(s)
    t = s.threshold
    resolution = resolve_resolution(s.resolution)
    _int_at_least("seed", s.seed, 0)
    _int_at_least("trials", s.trials, 1)
    _int_at_least("generations", s.generations, 0)
    _int_at_least("population", s.population, 1)
    _int_at_least("checkpoint_every", s.checkpoint_every, 1)
    _int_at_least("threads", s.threads, 0)
    _int_at_least("log.champion_every", s.log.champion_every, 0)
    _int_at_least("log.waterfall_every", s.log.waterfall_every, 0)
    _int_at_least("log.gait_every", s.log.gait_every, 0)
    _int_at_least("log.gait_frames", s.log.gait_frames, 0)
    if s.log.viewer not in ("none", "spawn", "web"):
        raise ValueError(f"log.viewer: must be one of none, spawn, web, got {s.log.viewer!r}")
    if s.log.progress not in ("auto", "bar", "lines", "off"):
        raise ValueError(f"log.progress: must be one of auto, bar, lines, off, "
                         f"got {s.log.progress!r}")
    if not isinstance(s.task, str) or not s.task:
        raise ValueError(f"task: must be a task's name (conf/task/), got {s.task!r}")
    resolve_device(s.device)
    return dataclasses.replace(s, resolution=resolution, threshold=float(t),
                               treatments=treatments)


def _every_field_of(cls: type, name: str, **defaults: Any) -> type:
    """A schema with every field of ``cls`` and its default (``defaults`` override some), so
    that ``--help`` and ``--cfg job`` show the values a run uses. Values are left untyped
    here: ``cls`` checks them, with errors that name the field."""
    def field(f: dataclasses.Field) -> dataclasses.Field:
        value = defaults.get(f.name, f.default)
        if dataclasses.is_dataclass(value):  # a frozen one (World) as a plain, editable dict
            return dataclasses.field(default_factory=lambda: dataclasses.asdict(value))
        return dataclasses.field(default=value)

    schema = dataclasses.make_dataclass(
        name, [(f.name, Any, field(f)) for f in dataclasses.fields(cls)])
    schema.__module__ = __name__  # importable by name, so that configs pickle (joblib)
    schema.__doc__ = f"Every ``{cls.__name__}`` field, for ``conf/``, with its default."
    return schema


# sim.device: null; the physics runs on the run's top-level ``device``.
SimSettings = _every_field_of(SimConfig, "SimSettings", device=None)
GenomeSettings = _every_field_of(GenomeConfig, "GenomeSettings")


@dataclasses.dataclass
class EvolveSchema(EvolveSettings):
    """The Hydra schema of ``conf/``: :class:`EvolveSettings` with ``sim`` and ``genome``
    spelled out with their defaults, so that ``sim.dtype=float64`` or
    ``genome.weight_sigma=0.3`` work on the command line without a ``+``, and a misspelt
    key is an error naming it."""

    sim: Any = dataclasses.field(default_factory=SimSettings)
    genome: Any = dataclasses.field(default_factory=GenomeSettings)


def to_settings(cfg: Any) -> EvolveSettings:
    """The composed Hydra config (an omegaconf DictConfig) as plain settings, its
    ``hydra`` node left out before anything is resolved (no run setting refers to it)."""
    from omegaconf import OmegaConf

    task = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
    return from_config(OmegaConf.to_container(task, resolve=True))


def from_config(d: dict) -> EvolveSettings:
    """Plain settings from the composed config as a dict (``sim.device: null`` left out:
    the run's ``device`` holds it)."""
    d = dict(d)
    for group in ("sim", "genome"):
        d[group] = dict(d.get(group) or {})
    if d["sim"].get("device", "") is None:
        del d["sim"]["device"]
    d["log"] = LogSettings(**d.get("log", {}))
    d["treatments"] = list(d.get("treatments") or [])
    return EvolveSettings(**d)
