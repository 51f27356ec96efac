"""Evolve voxel soft robots: the Hydra entry point of torchsoft (README "Evolving robots").

    python scripts/evolve.py protection=morph                # the demo, a few minutes
    python scripts/evolve.py -m seed='range(1,4)' protection=none,morph,control
    python scripts/evolve.py -m +experiment=paper_low        # the paper, R=5
    python scripts/evolve.py treatments=[none,morph,control] trials=10   # one batch of 30

This file is a thin edge: it registers the structured config (the plain dataclasses of
``torchsoft.evolution.settings``), turns the composed config into ``EvolveSettings`` and
calls ``torchsoft.evolution.run.run_evolution`` in the Hydra output directory.
User errors (a bad or misspelt key, an unreadable checkpoint) exit with status 2 and one
line; a launch rejected so leaves no run directory behind, and a refused relaunch leaves
its run's directory (``.hydra/`` included) as it was. A run in which no new
robot can be scored for several generations stops with status 1; Ctrl-C stops with
status 130 and one line saying how to resume; SIGTERM, SIGUSR1 or SIGUSR2 (scancel, a
SLURM time limit) checkpoint the last whole generation and stop with 128 + the signal and
one line (under submitit, SIGUSR2 then requeues the job).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import logging
import math
import shutil
import signal
import sys
from pathlib import Path
from typing import Any

import hydra
from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import (
    ConfigCompositionException,
    HydraException,
    MissingConfigException,
    OverrideParseException,
)
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from torchsoft.evolution.checkpoint import load_checkpoint
from torchsoft.evolution.settings import (
    EvolveSchema,
    EvolveSettings,
    to_settings,
    treatments_of,
)
from torchsoft.evolution.stops import Interrupted, RunFailed, Stopped
from torchsoft.threads import allowed_cpus

CONF = str(Path(__file__).resolve().parent.parent / "conf")
ConfigStore.instance().store(name="evolve_schema", node=EvolveSchema)
log = logging.getLogger("torchsoft.evolution")


def treatments_name(protection: str, threshold: float, treatments: Any) -> str:
    """The treatment part of a run directory's name (conf/config.yaml): the labels of the
    run's treatments joined by ``+`` (``none``, ``morph-t0.2``, ``none+morph-t0``), a
    threshold only where it applies (morph)."""
    entries = OmegaConf.to_container(treatments) if OmegaConf.is_config(treatments) \
        else treatments
    try:
        return "+".join(t.label for t in treatments_of(
            EvolveSettings(protection=protection, threshold=threshold,
                           treatments=entries or [])))
    except ValueError:
        return "treatments"  # refused with the reason once the run starts


OmegaConf.register_new_resolver("treatments_name", treatments_name, replace=True)

# Overrides left out of a sweep's name: they do not change results, or (generations) a
# relaunch with more extends the same runs
NO_EFFECT = ("threads", "generations", "log.progress", "log.line_every_s", "log.viewer")


def sweep_name(overrides: Any) -> str:
    """The sweep directory's name (conf/config.yaml: ``multirun/NAME``): the command's
    overrides, sorted, without ``+``/``~`` and those in NO_EFFECT (``experiment=paper_low``,
    ``protection=none,morph,seed=range(1,4)``; ``defaults`` when there are none), so that
    relaunching the same command finds the same sweep and resumes it. Names past 120
    characters are cut and end in a hash of the whole. ``overrides`` is
    ``${hydra.overrides.task}``; the resolver is cached under that text, and Hydra copies
    the sweep's cache into each job's config, so a job (whose overrides are its own
    point's) gets the sweep's name."""
    given = [str(o).lstrip("+~") for o in overrides]
    kept = sorted(o for o in given if o.partition("=")[0] not in NO_EFFECT)
    name = ",".join(kept).replace("/", "-") or "defaults"
    if len(name) > 120:
        name = f"{name[:100]}-{hashlib.sha1(name.encode()).hexdigest()[:10]}"
    return name


OmegaConf.register_new_resolver("sweep_name", sweep_name, replace=True, use_cache=True)


def _known_keys() -> dict[str, set[str] | None]:
    """{top-level key: its sub-keys (None: a plain value)}, from the schema and conf/ groups."""
    keys: dict[str, set[str] | None] = {}
    for f in dataclasses.fields(EvolveSchema):
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else None
        keys[f.name] = ({g.name for g in dataclasses.fields(default)}
                        if dataclasses.is_dataclass(default) else None)
    for group in Path(CONF).iterdir():
        if group.is_dir():
            keys.setdefault(group.name, None)
    return keys


def unknown_key(overrides: list[str]) -> str | None:
    """The first command-line override whose key the config does not have, as one line
    naming it and the closest valid key (Hydra's own advice, a ``+``, leads to a
    traceback). Overrides Hydra cannot parse are left to Hydra."""
    keys = _known_keys()
    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException:
        return None
    for o in parsed:
        key = o.key_or_group
        if o.is_delete() or key.split(".")[0].split("/")[0] == "hydra":
            continue
        top, _, sub = key.partition(".")
        if top not in keys:
            wrong, candidates = top, sorted(keys)
        elif sub and keys[top] is not None and sub.split(".")[0] not in keys[top]:
            wrong, candidates = key, [f"{top}.{k}" for k in sorted(keys[top])]
        else:
            continue
        close = difflib.get_close_matches(wrong, candidates, n=1)
        hint = f"did you mean {close[0]}?" if close else f"the keys are {', '.join(candidates)}"
        return f"{wrong}: unknown key; {hint}"
    return None


def composition_error(overrides: list[str]) -> str | None:
    """Hydra's own refusals of these overrides (an override it cannot parse, a value of the
    wrong type, a config group option that does not exist) as one line naming the
    override, where Hydra prints 5 to 13; None when the config composes. Sweep overrides
    (``a,b``, ``range(...)``) are left out: Hydra checks each job's values."""
    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except OverrideParseException as err:
        return f"cannot parse the overrides: {str(err).splitlines()[0]}"
    plain = [o.input_line for o in parsed if not o.is_sweep_override()]
    try:
        with initialize_config_dir(version_base="1.3", config_dir=CONF, job_name="evolve"):
            compose("config", overrides=plain)
    except MissingConfigException as err:
        group, _, name = (err.missing_cfg_file or "").rpartition("/")
        if group and err.options:
            return (f"{group}={name}: no such {group} config; choose one of "
                    f"{', '.join(sorted(err.options))}")
        return str(err).splitlines()[0]
    except ConfigCompositionException as err:
        cause = err.__cause__
        if isinstance(cause, OmegaConfBaseException) and getattr(cause, "full_key", None):
            given = next((o for o in plain if o.lstrip("+~").partition("=")[0]
                          == cause.full_key), cause.full_key)
            return f"{given}: {str(cause.msg).splitlines()[0]}"
        return str(err).splitlines()[0]
    except HydraException as err:
        return str(err).splitlines()[0]
    return None


def without_plus(args: list[str]) -> list[str]:
    """``+sim.dtype=...`` as ``sim.dtype=...``: every sim.* and genome.* key has a default
    in the schema, and Hydra refuses to add (``+``) a key that exists."""
    keys = _known_keys()
    out = []
    for arg in args:
        key = arg[1:].partition("=")[0]
        top, _, sub = key.partition(".")
        known = top in ("sim", "genome") and sub in (keys[top] or ())
        out.append(arg[1:] if arg.startswith("+") and arg[1:2] != "+" and known else arg)
    return out


def ignored_threshold(s: EvolveSettings) -> str | None:
    """A warning when a threshold is set for protections that ignore it and no morph
    treatment of the run uses it."""
    treatments = treatments_of(s)
    used = {t.threshold for t in treatments if t.protection == "morph"}
    unused = [t for t in treatments if t.protection != "morph" and t.threshold != 0
              and t.threshold not in used]
    if not unused:
        return None
    return (f"threshold={unused[0].threshold:g} only applies to protection=morph; "
            f"protection={', '.join(sorted({t.protection for t in unused}))} ignores it")


def remove_unused_run_dir(run_dir: Path, job_name: str) -> None:
    """Undo what this rejected launch wrote: a run directory that holds only that (Hydra's
    log, empty until the launch is accepted, and .hydra/), and the folders above it that
    it leaves empty, up to the working directory; a run it refused keeps its files."""
    log_file = run_dir / f"{job_name}.log"
    if log_file.is_file() and log_file.stat().st_size == 0:
        log_file.unlink()
    cwd = Path.cwd().resolve()
    if run_dir.is_dir() and run_dir.resolve() != cwd and \
            {p.name for p in run_dir.iterdir()} <= {".hydra"}:
        shutil.rmtree(run_dir, ignore_errors=True)
    for folder in run_dir.resolve().parents:
        if folder == cwd or cwd not in folder.parents:
            break
        try:
            folder.rmdir()  # only when empty
        except OSError:
            break


def save_hydra_files(cfg: DictConfig, run_dir: Path) -> None:
    """Hydra's ``.hydra/`` files (config, hydra, overrides), written once the launch is
    accepted; conf/config.yaml turns Hydra's own writing off, since it would rewrite the
    files of a run whose relaunch is then refused."""
    hydra_cfg = HydraConfig.instance().cfg
    out = run_dir / ".hydra"
    out.mkdir(parents=True, exist_ok=True)
    for name, node in (("config.yaml", cfg), ("hydra.yaml", hydra_cfg),
                       ("overrides.yaml", hydra_cfg.hydra.overrides.task)):
        (out / name).write_text(OmegaConf.to_yaml(node), encoding="utf-8")


def where_best(settings: EvolveSettings, best: tuple[float, ...], seeds: tuple[int, ...]) -> str:
    """``morph-t0.2, trial 3``: the treatment and trial of the best final fitness."""
    labels = [t.label for t in treatments_of(settings) for _ in range(settings.trials)]
    finite = [b if b == b else -math.inf for b in best]  # NaN: no valid survivor
    i = finite.index(max(finite))
    return f"{labels[i]}, trial {seeds[i]}"


def interrupted(err: KeyboardInterrupt, run_dir: Path, checkpoint_every: int) -> str:
    """One line for Ctrl-C or a stop signal: where the run was, its last checkpoint, how to
    resume."""
    hc = HydraConfig.get()
    if hc.mode == RunMode.MULTIRUN:  # the sweep directory is the command's (conf/config.yaml)
        relaunch = "relaunch the same command"
    else:
        relaunch = "relaunch the same command" + (
            "" if "hydra.run.dir=" in " ".join(hc.overrides.hydra)
            else f" with hydra.run.dir={run_dir}")
    if isinstance(err, Stopped):
        name = signal.Signals(err.signal).name
        if err.checkpoint < 0:
            return f"stopped by {name} while starting, before generation 0; {relaunch} " \
                   "to start again"
        return (f"stopped by {name} after generation {err.generation}; checkpoint written "
                f"at generation {err.checkpoint}; {relaunch} to resume from it")
    if isinstance(err, Interrupted):
        where, last = f"after generation {err.generation}", err.checkpoint
    else:  # before the generation loop began
        try:
            ckpt = load_checkpoint(run_dir)
        except ValueError:
            ckpt = None
        where, last = "while starting", -1 if ckpt is None else int(ckpt["generation"])
    if last < 0:
        return (f"interrupted {where}, before the first checkpoint (generation "
                f"{checkpoint_every}); {relaunch} to start again")
    return (f"interrupted {where}; last checkpoint at generation {last}; {relaunch} to resume "
            "from it")


def _threads(cfg: DictConfig) -> int:
    """Torch threads for this job: 1 per joblib job, else the CPUs it is given (a SLURM
    job's SLURM_CPUS_PER_TASK, else its CPU affinity)."""
    if int(cfg.get("threads", 0) or 0) > 0:
        return int(cfg.threads)
    try:
        if "joblib" in str(HydraConfig.get().launcher.get("_target_", "")):
            return 1
    except ValueError:
        pass
    return allowed_cpus()


@hydra.main(version_base="1.3", config_path=CONF, config_name="config")
def main(cfg: DictConfig) -> float:
    import torch

    from torchsoft.evolution.run import check_launch, run_evolution

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    job_name = HydraConfig.get().job.name
    try:  # a refused launch leaves the run directory as it was, and says so before any log
        settings = to_settings(cfg)
        sim = check_launch(settings, run_dir)
    except ValueError as err:
        remove_unused_run_dir(run_dir, job_name)
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    save_hydra_files(cfg, run_dir)
    torch.set_num_threads(_threads(cfg))
    try:
        treatments = ", ".join(t.label for t in treatments_of(settings))
        log.info("run dir %s, treatments %s, seeds %d..%d each, physics %s, torch threads %d",
                 run_dir, treatments, cfg.seed, cfg.seed + cfg.trials - 1, sim.physics,
                 torch.get_num_threads())
        if note := ignored_threshold(settings):
            log.warning(note)
        summary = run_evolution(settings, run_dir)
    except ValueError as err:
        remove_unused_run_dir(run_dir, job_name)
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except RunFailed as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(1)
    except Stopped as err:
        print(interrupted(err, run_dir, cfg.checkpoint_every), file=sys.stderr)
        handler = signal.getsignal(err.signal)  # the one before the run's, now back
        if err.signal != signal.SIGTERM and callable(handler):
            handler(err.signal, None)  # submitit's requeue (SIGUSR2); it exits
        sys.exit(128 + err.signal)
    except KeyboardInterrupt as err:
        print(interrupted(err, run_dir, cfg.checkpoint_every), file=sys.stderr)
        sys.exit(130)
    best = max(summary.best)
    log.info("done: %s  best fitness %.4g (%s)  (%d evaluations, %.1fs, %.0f%% in physics)",
             run_dir, best, where_best(settings, summary.best, summary.seeds),
             summary.evaluations, summary.seconds,
             100 * summary.physics_seconds / max(summary.seconds, 1e-9))
    if cfg.log.viewer == "web":
        from torchsoft.telemetry import hold_web_viewer

        hold_web_viewer()
    return best


if __name__ == "__main__":
    if problem := unknown_key([a for a in sys.argv[1:] if "=" in a and not a.startswith("-")]):
        print(f"error: {problem}", file=sys.stderr)
        sys.exit(2)
    sys.argv[1:] = without_plus(sys.argv[1:])
    if problem := composition_error([a for a in sys.argv[1:]
                                     if "=" in a and not a.startswith("-")]):
        print(f"error: {problem}", file=sys.stderr)
        sys.exit(2)
    main()
