"""A whole run: trials in one batch, history, champions, recordings, checkpoints, resume.

``run_evolution(settings, run_dir)`` either starts a run in ``run_dir`` or resumes the one
checkpointed there (a finished one too, when ``generations`` has grown). Relaunching
after a crash or SIGKILL at any moment gives the same files as an uninterrupted run,
bit-identical on the CPU:

* all randomness comes from per-trial generators whose states are checkpointed;
* history rows reach ``history/`` only as parts committed right before a checkpoint,
  and parts newer than the checkpoint are deleted on resume;
* champions and run.json are deterministic and written atomically, so rewriting them
  is harmless; the ``.rrd`` recordings are rebuilt from the fitness curves kept in the
  checkpoint.

Several treatments (protections and thresholds) may share the batch: ``trials`` seeds of
each, treatment by treatment. Each trial's rows carry its protection and threshold, and
its files are named ``<treatment>-trial-<seed>`` when the run holds more than one
treatment (``trial-<seed>`` otherwise).

Outputs in ``run_dir``: ``run.json``, ``history.parquet``, ``champions/``,
``trial-<seed>.rrd`` (and ``treatments.rrd`` comparing the treatments), ``checkpoint.pt``.
The run's files are :mod:`torchsoft.evolution.run_files`, the state it carries between
generations and checkpoints :mod:`torchsoft.evolution.run_state`.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import logging
import os
import time
from pathlib import Path

import numpy as np

import torchsoft as ts
from torchsoft.evolution.checkpoint import load_checkpoint, save_checkpoint
from torchsoft.evolution.population import Population
from torchsoft.evolution.run_files import RunFiles, best_ids, champions, trial_names
from torchsoft.evolution.run_lock import RunLock, check_free
from torchsoft.evolution.run_state import RunState, curve_point
from torchsoft.evolution.settings import EvolveSettings, validate
from torchsoft.evolution.step import (
    Evaluator,
    GenerationRecord,
    Rules,
    generation_step,
    simulate_evaluator,
)
from torchsoft.evolution.stops import (
    DeadGenerations,
    GenerationAbandoned,
    Interrupted,
    Stopped,
    StopSignals,
)
from torchsoft.genome import GenomeConfig
from torchsoft.physics.config import recorded_settings
from torchsoft.physics.model import physics_code
from torchsoft.telemetry import HistoryWriter, Progress, RecordingSettings, TrialRecordings

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class RunSummary:
    """What a finished run reports.

    Attributes:
        run_dir: where its files are.
        seeds: [T] trial seeds, in batch order (repeated once per treatment).
        treatments: [T] each trial's treatment label (``none``, ``morph-t0.2``, ...).
        best: [T] final best fitness per trial.
        generations: the last generation.
        seconds: wall time of this launch.
        evaluations: robots evaluated in this launch.
        physics_seconds: time spent inside the evaluator in this launch.
        resumed_from: the generation this launch started from (-1 for a fresh run).
    """

    run_dir: Path
    seeds: tuple[int, ...]
    treatments: tuple[str, ...]
    best: tuple[float, ...]
    generations: int
    seconds: float
    evaluations: int
    physics_seconds: float
    resumed_from: int


def _build(s: EvolveSettings) -> tuple[Rules, ts.SimConfig]:
    """The loop's rules (one protection and threshold per trial) and the evaluation."""
    try:
        genome = GenomeConfig(**s.genome)
    except TypeError as err:
        raise ValueError(f"genome: {err}") from err
    except ValueError as err:
        raise ValueError(f"genome.{err}") from err
    fields = {f.name for f in dataclasses.fields(ts.SimConfig)}
    unknown = sorted(set(s.sim) - fields)
    if unknown:
        raise ValueError(f"sim.{unknown[0]}: unknown setting; allowed: {', '.join(sorted(fields))}")
    if "device" in s.sim:
        raise ValueError(f"sim.device: the physics runs on the run's device; set "
                         f"device={s.sim['device']}, not sim.device")
    try:
        sim = ts.SimConfig(**{**s.sim, "device": s.device})
    except ValueError as err:
        raise ValueError(f"sim.{err}") from err
    if sim.cycles == 0:  # no actuation: every robot scores 0 and selection is blind
        raise ValueError("sim.cycles: must be > 0 to evolve (with 0 actuation cycles every "
                         "fitness is 0), got 0")
    per_trial = [t for t in s.treatments for _ in range(s.trials)]
    rules = Rules(protections=tuple(t.protection for t in per_trial),
                  thresholds=tuple(t.threshold for t in per_trial), resolution=s.resolution,
                  population=s.population, genome=genome)
    return rules, sim


def _identity(s: EvolveSettings, rules: Rules, sim: ts.SimConfig) -> dict:
    """The settings a resumed run must share with its checkpoint."""
    sim_fields = {k: v for k, v in dataclasses.asdict(sim).items() if k != "device"}
    return {"treatments": [dataclasses.asdict(t) for t in s.treatments], "task": s.task,
            "resolution": s.resolution, "seed": s.seed, "trials": s.trials,
            "population": s.population, "sim": sim_fields,
            "genome": dataclasses.asdict(rules.genome)}


def _recorded_genome(genome: str | dict) -> dict:
    """A checkpoint's genome settings as fields; checkpoints before 2026-12-18 hold
    ``repr(GenomeConfig(...))``, whose keyword values are Python literals."""
    if isinstance(genome, dict):
        return genome
    call = ast.parse(genome, mode="eval").body
    return {kw.arg: ast.literal_eval(kw.value) for kw in call.keywords}


def _flat(d: dict, prefix: str = "") -> dict:
    """{"sim": {"model": ...}} -> {"sim.model": ...}, so a mismatch names its exact key."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _resumable(s: EvolveSettings, identity: dict, run_dir: Path) -> dict | None:
    """The checkpoint in ``run_dir`` (None when there is none), which this launch resumes.

    Raises:
        ValueError: it is unreadable, or made with other settings (naming the first key
            that differs), or already past ``s.generations``.
    """
    ckpt = load_checkpoint(run_dir)
    if ckpt is None:
        return None
    old = json.loads(ckpt["identity"])
    # checkpoints before the task's name was recorded: their sim fields (world, fitness,
    # friction) still decide
    old.setdefault("task", identity["task"])
    if isinstance(old.get("sim"), dict):  # fields it predates ran as they were then
        old["sim"] = recorded_settings(old["sim"])
    if "genome" in old:
        old["genome"] = json.loads(json.dumps(_recorded_genome(old["genome"])))
    for key, value in _flat(json.loads(json.dumps(identity, default=list))).items():
        was = _flat(old).get(key)
        if was != value:
            raise ValueError(
                f"{key}: the checkpoint in {str(run_dir)!r} was made with "
                f"{key}={was!r}, not {value!r}; relaunch with the same settings "
                "or choose another hydra.run.dir")
    if ckpt["generation"] > s.generations:
        raise ValueError(f"generations: the run in {str(run_dir)!r} is already at generation "
                         f"{ckpt['generation']} > {s.generations}")
    return ckpt


def check_launch(settings: EvolveSettings, run_dir: str | os.PathLike) -> ts.SimConfig:
    """Raise the ValueError that ``run_evolution(settings, run_dir)`` would raise before
    its first step (a bad setting, a checkpoint of another run) without writing anything,
    so that a caller can leave a refused run directory as it was; returns the run's
    physics settings."""
    s = validate(settings)
    rules, sim = _build(s)
    check_free(run_dir)
    _resumable(s, _identity(s, rules, sim), Path(run_dir))
    return sim


def finished_best(settings: EvolveSettings, run_dir: str | os.PathLike) -> tuple[float, ...] | None:
    """Each trial's final best fitness, in batch order, when the run in ``run_dir`` has
    already finished ``settings.generations`` with these settings (a relaunch would return
    them at once, without a step); None when it has not (no run there, or one to resume
    or to extend). Reads only; raises the ValueError of :func:`check_launch` for a
    checkpoint of another run."""
    s = validate(settings)
    rules, sim = _build(s)
    return _final_best(s, _resumable(s, _identity(s, rules, sim), Path(run_dir)), run_dir)


def _final_best(s: EvolveSettings, ckpt: dict | None,
                run_dir: str | os.PathLike) -> tuple[float, ...] | None:
    """The trials' final bests when ``ckpt`` is a finished run's (at ``s.generations``,
    its history written whole, as a run's end writes it); else None."""
    if ckpt is None or ckpt["generation"] != s.generations \
            or not HistoryWriter(run_dir).path.is_file():
        return None
    return tuple(curve_point(Population.from_state_dict(ckpt["population"]))[0].tolist())


def run_evolution(
    settings: EvolveSettings, run_dir: str | os.PathLike, *, evaluate: Evaluator | None = None
) -> RunSummary:
    """Run (or resume) evolution in ``run_dir``, holding its lock (run_lock.RunLock) and
    catching SIGTERM, SIGUSR1 and SIGUSR2 (stops.StopSignals) while it runs.

    Args:
        settings: the run settings; validated here.
        run_dir: the output directory; a checkpoint there is resumed.
        evaluate: robots -> (fitness [B], diverged [B]); defaults to ``ts.simulate`` with
            ``settings.sim``.

    Raises:
        ValueError: a bad setting, an unreadable checkpoint, or a checkpoint of a
            different run; the message names the key.
        torchsoft.evolution.stops.RunFailed: a trial had no scorable new robot for
            ``stops.PATIENCE`` generations in a row (each such generation is logged
            as a warning).
        torchsoft.evolution.stops.Interrupted: Ctrl-C; it names the last checkpoint.
        torchsoft.evolution.stops.Stopped: a signal; the last whole generation was
            checkpointed.
        torchsoft.evolution.run_lock.RunBusy: another live process holds ``run_dir``.
    """
    _build(validate(settings))  # a bad setting is refused before the lock makes run_dir
    with RunLock(run_dir), StopSignals() as stop:
        return _evolve(settings, Path(run_dir), evaluate, stop)


def _evolve(settings: EvolveSettings, run_dir: Path, evaluate: Evaluator | None,
            stop: StopSignals) -> RunSummary:
    """run_evolution's body, in the locked ``run_dir`` with ``stop`` catching signals."""
    launch = time.perf_counter()
    s = validate(settings)
    rules, sim = _build(s)
    identity = _identity(s, rules, sim)
    ckpt = _resumable(s, identity, run_dir)  # refused before anything is written
    code = physics_code(sim)
    evaluate = evaluate or simulate_evaluator(sim)
    run_dir.mkdir(parents=True, exist_ok=True)
    seeds = tuple(seed for _ in s.treatments for seed in range(s.seed, s.seed + s.trials))
    names = trial_names(s)
    # The population (genomes, ages, selection: many small, branchy steps) lives on the
    # CPU; only the physics runs on s.device (sim.device).
    files = RunFiles(run_dir, seeds, names, rules, sim, code, s.task)
    files.prepare(s, identity)
    history = HistoryWriter(run_dir)

    if (best := _final_best(s, ckpt, run_dir)) is not None:  # finished: nothing to do
        return RunSummary(run_dir, seeds, names, best, s.generations,
                          time.perf_counter() - launch, 0, 0.0, int(ckpt["generation"]))
    if ckpt is not None and history.path.is_file() and not history.reopened():
        # A finished run relaunched with more generations: its final checkpoint goes on,
        # with the merged history as part 0. Checkpoint first, so that a crash in between
        # leaves a state that this branch completes.
        ckpt["history_parts"] = 1
        save_checkpoint(run_dir, ckpt)
        history.reopen()
    if s.task != "flat" or not sim.world.flat or sim.fitness != "xy":
        log.info("task %s: %s, fitness %s, friction %s", s.task, sim.world.describe(),
                 sim.fitness, sim.preset.floor_friction)
    recordings = _recordings(s, run_dir, seeds, names, sim) if s.log.rerun else None
    stats = {"evaluations": 0, "physics": 0.0}
    dead = DeadGenerations(names, s.population)

    def account(record: GenerationRecord, pop: Population) -> None:
        columns = record.columns()
        history.append(columns)
        stats["evaluations"] += record.evaluations
        stats["physics"] += record.physics_seconds
        dead.check(record)
        if recordings is not None:
            recordings.log_generation(columns, best_ids=best_ids(pop),
                                      champions=lambda: champions(pop, rules))

    if ckpt is not None:
        state = RunState.resume(seeds, ckpt)
        history.resume(int(ckpt["history_parts"]))
        if recordings is not None:
            recordings.resume(ckpt.get("recording"), history.committed_parts())
        log.info("resuming from generation %d (the checkpoint in %s)", state.resumed_from,
                 run_dir)
        if ckpt.get("physics_code", code) != code:
            log.warning("the checkpoint was made by physics code %s, this is %s: the same "
                        "model may round differently, so the resumed run will not be the "
                        "one an uninterrupted run on either code gives", ckpt["physics_code"],
                        code)
    else:
        history.resume(0)
        try:
            with stop.abortable():
                state, record = RunState.start(seeds, rules, evaluate)
        except GenerationAbandoned:
            history.close()
            raise Stopped(stop.received, -1, -1) from None
        account(record, state.pop)

    progress = Progress(s.generations, state.pop.generation, s.log.progress,
                        s.log.line_every_s)
    champion_every = s.log.champion_every or s.checkpoint_every

    def checkpoint() -> None:
        parts = history.commit()
        save_checkpoint(run_dir, state.checkpoint(
            identity, code, parts, None if recordings is None else recordings.state_dict()))

    last_checkpoint = state.pop.generation if ckpt is not None else -1
    try:
        if ckpt is None:
            files.save_champions(state.pop, "gen-000000")
        while state.pop.generation < s.generations:
            streams = state.streams.state_dict()
            try:
                with stop.abortable():
                    pop, record = generation_step(state.pop, state.streams, rules, evaluate)
            except GenerationAbandoned:  # a signal: keep the last whole generation
                state.streams.load_state_dict(streams)
                if last_checkpoint != state.pop.generation:
                    checkpoint()
                raise Stopped(stop.received, state.pop.generation,
                              state.pop.generation) from None
            account(record, pop)
            state.advanced(pop)
            b = state.best_curve[-1]
            progress.update(pop.generation, float(np.nanmax(b)) if np.isfinite(b).any()
                            else float("nan"), record.evaluations)
            if pop.generation % champion_every == 0:
                files.save_champions(pop, f"gen-{pop.generation:06d}")
            if pop.generation % s.checkpoint_every == 0:
                checkpoint()
                last_checkpoint = pop.generation
        if last_checkpoint != state.pop.generation:
            checkpoint()
        files.save_champions(state.pop, "final")
        if recordings is not None:
            recordings.finish(state.pop.generation, lambda: champions(state.pop, rules))
        history.merge()
    except Stopped:
        raise
    except KeyboardInterrupt as err:
        # Ctrl-C may land between a checkpoint's atomic write and last_checkpoint's update:
        # the file on disk is the truth
        try:
            on_disk = load_checkpoint(run_dir)
        except (ValueError, OSError):
            on_disk = None
        if on_disk is not None:
            last_checkpoint = int(on_disk["generation"])
        raise Interrupted(state.pop.generation, last_checkpoint) from err
    finally:
        history.close()
        progress.close()
        if recordings is not None:
            recordings.close()
    return RunSummary(run_dir, seeds, names, tuple(state.best_curve[-1].tolist()),
                      s.generations, time.perf_counter() - launch, stats["evaluations"],
                      stats["physics"], state.resumed_from)


def _recordings(s: EvolveSettings, run_dir: Path, seeds: tuple[int, ...],
                names: tuple[str, ...], sim: ts.SimConfig) -> TrialRecordings:
    """The run's Rerun recordings, one a trial (and treatments.rrd in a mixed run)."""
    return TrialRecordings(run_dir, seeds, sim, RecordingSettings(
        waterfall_every=s.log.waterfall_every, gait_every=s.log.gait_every,
        gait_frames=s.log.gait_frames), viewer=s.log.viewer, grid=s.resolution,
        generations=s.generations, names=names,
        treatments=[t.label for t in s.treatments for _ in range(s.trials)])
