"""Run directories: find them, and read which treatment each one ran.

A run directory is what one ``scripts/evolve.py`` launch writes (a Hydra run dir, or one
numbered sub-directory of a Hydra multirun dir). Analysis needs two things from it:

    history.parquet       a Parquet file, or a directory of Parquet part files
                          (see :mod:`torchsoft.analysis.history` for its columns);
                          if absent, the committed parts ``history/*.parquet`` of a
                          running or interrupted run (torchsoft.telemetry's layout)
    run.json              {"protection": str, "threshold": float, "resolution": int,
                           "seeds": [int, ...], ...}; preferred. A run that held several
                          treatments in one batch has "protection": null and
                          "treatments": [{"protection", "threshold", "seeds"}, ...]; its
                          history rows carry ``protection`` and ``threshold`` columns, and
                          :func:`read_run_infos` gives one :class:`RunInfo` per treatment
    .hydra/config.yaml    fallback when run.json is missing: keys ``protection`` (a string,
                          or a group such as ``{name: morph, threshold: 0.2}``),
                          ``threshold`` and ``resolution`` (an int, ``low``/``high``, or
                          a group holding one of those)

A *treatment* is the triple (protection, threshold, resolution) that the paper compares
(Cheney et al. 2018, tables 1-2). The threshold only changes what ``protection=morph``
does, so it is dropped (``None``) for the other protections: runs of
``none`` that differ only in an unused threshold are one treatment.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HISTORY_NAME = "history.parquet"
HISTORY_PARTS = "history"  # committed part-*.parquet files of a run not yet merged
RUN_JSON = "run.json"
HYDRA_CONFIG = Path(".hydra") / "config.yaml"
CHAMPIONS_DIR = "champions"

PROTECTIONS = ("none", "morph", "control")
RESOLUTION_NAMES = {"low": 5, "high": 10}


@dataclass(frozen=True, slots=True, order=True)
class Treatment:
    """One experimental condition.

    Fields:
        protection: ``"none"``, ``"morph"`` or ``"control"``.
        threshold: the morph-protection threshold (fraction of grid cells); ``None``
            unless ``protection == "morph"``.
        resolution: the grid edge R (5 low, 10 high).
    """

    protection: str
    threshold: float | None
    resolution: int

    @property
    def label(self) -> str:
        """A short human name, e.g. ``morph t=0.2 R=10`` or ``none R=5``."""
        thr = "" if self.threshold is None else f" t={self.threshold:g}"
        return f"{self.protection}{thr} R={self.resolution}"


@dataclass(frozen=True, slots=True)
class RunInfo:
    """What analysis knows about one run directory.

    Fields:
        path: the run directory.
        treatment: its :class:`Treatment`.
        seeds: the seeds (trials) it declares; empty when only config.yaml was found.
        source: ``"run.json"`` or ``".hydra/config.yaml"``.
        mixed: the run holds other treatments too; only this treatment's rows of its
            history belong to this RunInfo (see :func:`read_run_infos`).
    """

    path: Path
    treatment: Treatment
    seeds: tuple[int, ...] = field(default=())
    source: str = RUN_JSON
    mixed: bool = False

    @property
    def history(self) -> Path:
        """``history.parquet`` if the run wrote it, else its part directory ``history/``."""
        return history_path(self.path)


def history_path(run_dir: Path) -> Path:
    """Where a run directory's history is: the merged file, else its committed parts."""
    merged = run_dir / HISTORY_NAME
    if merged.exists() or not _has_parts(run_dir / HISTORY_PARTS):
        return merged
    return run_dir / HISTORY_PARTS


def _has_parts(path: Path) -> bool:
    return path.is_dir() and any(path.glob("*.parquet"))


def find_run_dirs(paths: Iterable[str | Path]) -> list[Path]:
    """Every run directory at or below ``paths`` (a run dir, or a multirun dir).

    A run directory is a directory holding ``history.parquet`` (file or directory), or
    Parquet parts in ``history/`` next to a run.json or .hydra/config.yaml.
    Raises ValueError if a path does not exist or holds no run directory.
    """
    found: list[Path] = []
    for raw in paths:
        root = Path(raw)
        if not root.exists():
            raise ValueError(f"paths: {str(root)!r} does not exist")
        if _is_run_dir(root):
            hits = [root]
        else:
            hits = sorted({
                p.parent for p in [*root.rglob(HISTORY_NAME), *root.rglob(HISTORY_PARTS)]
                if HISTORY_NAME not in p.parent.parts and _is_run_dir(p.parent)
            })
        if not hits:
            raise ValueError(f"analysis: no {HISTORY_NAME} at or below {str(root)!r}")
        found.extend(h for h in hits if h not in found)
    return found


def _is_run_dir(path: Path) -> bool:
    if (path / HISTORY_NAME).exists():
        return True
    has_config = (path / RUN_JSON).is_file() or (path / HYDRA_CONFIG).is_file()
    return has_config and _has_parts(path / HISTORY_PARTS)


def read_run_infos(run_dir: str | Path) -> list[RunInfo]:
    """One :class:`RunInfo` per treatment of a run directory: a single one for a run of one
    treatment, one per entry of run.json's ``treatments`` (``mixed=True``) for a run that
    held several in one batch."""
    run_dir = Path(run_dir)
    run_json = run_dir / RUN_JSON
    if run_json.is_file():
        with open(run_json) as f:
            cfg = json.load(f)
        entries = cfg.get("treatments") if isinstance(cfg, Mapping) else None
        if isinstance(entries, list) and len(entries) > 1:
            where = str(run_json)
            out = []
            for entry in entries:
                if not isinstance(entry, Mapping):
                    raise ValueError(f"analysis: {where}: a treatments entry is not a mapping")
                treatment = treatment_from_config(
                    {**entry, "resolution": cfg.get("resolution")}, where=where)
                seeds = tuple(int(x) for x in entry.get("seeds", ()))
                out.append(RunInfo(run_dir, treatment, seeds, RUN_JSON, mixed=True))
            return out
    return [read_run_info(run_dir)]


def read_run_info(run_dir: str | Path) -> RunInfo:
    """Read a run directory's treatment from run.json, else from .hydra/config.yaml.

    Raises ValueError for a run of several treatments (use :func:`read_run_infos`).
    """
    run_dir = Path(run_dir)
    run_json = run_dir / RUN_JSON
    if run_json.is_file():
        with open(run_json) as f:
            cfg = json.load(f)
        source = RUN_JSON
    elif (run_dir / HYDRA_CONFIG).is_file():
        cfg = _read_yaml(run_dir / HYDRA_CONFIG)
        source = str(HYDRA_CONFIG)
    else:
        raise ValueError(f"analysis: {str(run_dir)!r} has neither {RUN_JSON} nor {HYDRA_CONFIG}")
    if not isinstance(cfg, Mapping):
        raise ValueError(f"analysis: {str(run_dir / source)!r} is not a mapping")
    if isinstance(cfg.get("treatments"), list) and len(cfg["treatments"]) > 1:
        raise ValueError(f"analysis: {str(run_dir / source)!r} holds several treatments; "
                         "read it with read_run_infos")
    treatment = treatment_from_config(cfg, where=str(run_dir / source))
    seeds = cfg.get("seeds", cfg.get("seed", ()))
    if isinstance(seeds, int | str):
        seeds = [seeds]
    return RunInfo(run_dir, treatment, tuple(int(s) for s in seeds), source)


def treatment_from_config(cfg: Mapping[str, Any], *, where: str = "config") -> Treatment:
    """The treatment a run.json or Hydra config describes, tolerant of nested groups."""
    prot_cfg = cfg.get("protection")
    threshold = cfg.get("threshold")
    if isinstance(prot_cfg, Mapping):
        threshold = prot_cfg.get("threshold", threshold)
        prot_cfg = _first(prot_cfg, ("name", "kind", "type", "protection"))
    if threshold is None:
        threshold = _find_nested(cfg, "threshold")  # e.g. evo.threshold
    if prot_cfg is None:
        raise ValueError(f"analysis: {where} has no 'protection'")
    protection = str(prot_cfg).lower()
    if protection not in PROTECTIONS:
        raise ValueError(
            f"analysis: {where}: protection must be one of {PROTECTIONS}, got {protection!r}"
        )
    if protection == "morph":
        threshold = 0.0 if threshold is None else float(threshold)
    else:
        threshold = None
    resolution = cfg.get("resolution")
    if resolution is None:
        resolution = _find_nested(cfg, "resolution")
    return Treatment(protection, threshold, _resolution(resolution, where))


def _resolution(value: Any, where: str) -> int:
    if isinstance(value, Mapping):
        value = _first(value, ("size", "R", "r", "edge", "resolution", "value", "name"))
    if isinstance(value, str):
        value = RESOLUTION_NAMES.get(value.lower(), value)
    try:
        res = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"analysis: {where}: cannot read a resolution from {value!r}") from None
    if res < 2:
        raise ValueError(f"analysis: {where}: resolution must be >= 2, got {res}")
    return res


def _first(mapping: Mapping[str, Any], keys: tuple[str, ...]) -> Any:
    for key in keys:
        if key in mapping:
            return mapping[key]
    return None


def _find_nested(cfg: Mapping[str, Any], key: str) -> Any:
    """The first value of ``key`` in nested mappings, breadth first; None if absent."""
    level = [cfg]
    while level:
        for m in level:
            if key in m and m[key] is not None:
                return m[key]
        level = [v for m in level for v in m.values() if isinstance(v, Mapping)]
    return None


def _read_yaml(path: Path) -> Any:
    try:
        import yaml  # PyYAML, installed with hydra-core; analysis never imports hydra
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ValueError(f"analysis: reading {str(path)!r} needs PyYAML; write run.json") from err
    with open(path) as f:
        return yaml.safe_load(f)
