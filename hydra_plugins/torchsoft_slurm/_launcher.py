"""torchsoft's SLURM launcher: Hydra's submitit SlurmLauncher, sized, watched and reported.

On top of ``hydra_submitit_launcher``'s SlurmLauncher (one array job per sweep) it

* refuses, before submitting, a request that no node of the partition can ever run
  (``_sizing.refusal``: CPUs, memory, nodes, MaxTime), in one line naming the setting;
* does not submit a sweep point whose run has finished already (a relaunch of the same
  command queues only the points left): its result is read from its run directory;
* while jobs wait, logs now and then how many are pending and why (squeue's reason);
* waits with ``squeue`` (which needs no accounting), so it returns once every job has
  ended, with or without slurmdbd; the results come from submitit's result files;
* reports each job that did not finish (cancelled, failed, timed out for good) in one
  line with its overrides and the job's own last word (scripts/evolve.py's one line),
  then ends the sweep with one line (no traceback) and exit status 1.

Timeouts are requeued (``max_num_timeout: 3``): SLURM sends SIGUSR2 ``signal_delay_s``
before the limit, the run checkpoints and submitit requeues it, and it resumes there.
"""

from __future__ import annotations

import dataclasses
import logging
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any, NoReturn

from hydra.core.config_store import ConfigStore
from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, filter_overrides
from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf, SlurmQueueConf
from hydra_plugins.hydra_submitit_launcher.submitit_launcher import SlurmLauncher
from omegaconf import OmegaConf, open_dict

from hydra_plugins.torchsoft_slurm._sizing import NEVER, find_partition, refusal

log = logging.getLogger(__name__)
LIVE = ("PENDING", "RUNNING", "CONFIGURING", "COMPLETING", "REQUEUED", "REQUEUE_HOLD",
        "REQUEUE_FED", "RESIZING", "SUSPENDED", "STOPPED", "SIGNALING", "STAGE_OUT")
OWN_KEYS = ("pending_report_s", "poll_s", "check_size")


@dataclasses.dataclass
class TorchsoftSlurmConf(SlurmQueueConf):
    """submitit_slurm's settings, plus: seconds between pending-reason lines, seconds
    between polls, and whether to check the request against the partition first."""

    _target_: str = "hydra_plugins.torchsoft_slurm._launcher.TorchsoftSlurmLauncher"
    max_num_timeout: int = 3
    pending_report_s: float = 120.0
    poll_s: float = 5.0
    check_size: bool = True


ConfigStore.instance().store(group="hydra/launcher", name="torchsoft_slurm",
                             node=TorchsoftSlurmConf(), provider="torchsoft")


def stop_sweep(message: str) -> NoReturn:
    """End the sweep with one line on stderr and exit status 1 (Hydra would add a hint
    about HYDRA_FULL_ERROR to any exception, even a compact one)."""
    print(message, file=sys.stderr, flush=True)
    sys.exit(1)


class TorchsoftSlurmLauncher(SlurmLauncher):
    def __init__(self, **params: Any) -> None:
        own = {k: params.pop(k) for k in OWN_KEYS if k in params}
        super().__init__(**params)
        self.pending_report_s = float(own.get("pending_report_s", 120.0))
        self.poll_s = float(own.get("poll_s", 5.0))
        self.check_size = bool(own.get("check_size", True))

    def _executor(self):
        """submitit's executor with this launcher's parameters (as the base class builds it)."""
        import submitit

        params = self.params
        executor = submitit.AutoExecutor(
            cluster=self._EXECUTOR, folder=params["submitit_folder"],
            **{f"{self._EXECUTOR}_max_num_timeout": params.get("max_num_timeout", 0)})
        base = set(OmegaConf.structured(BaseQueueConf).keys())
        executor.update_parameters(**{
            k if k in base else f"{self._EXECUTOR}_{k}": v for k, v in params.items()
            if k not in ("submitit_folder", "max_num_timeout")})
        return executor

    def launch(self, job_overrides, initial_job_idx: int) -> list[JobReturn]:
        assert self.config is not None
        if self.check_size:
            try:
                part = find_partition(self.params.get("partition"))
            except ValueError as err:
                stop_sweep(f"error: {err}")
            if part is not None and (why := refusal(self.params, part)):
                stop_sweep(f"error: {why}")
        sweep_dir = Path(str(self.config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        log.info("Submitit 'slurm' sweep output dir : %s", sweep_dir)
        params, labels, done = [], [], {}
        for idx, overrides in enumerate(job_overrides, start=initial_job_idx):
            label = f"#{idx} {' '.join(filter_overrides(overrides))}"
            if (ret := self._finished(list(overrides), idx)) is not None:
                done[idx - initial_job_idx] = ret
                log.info("\t%s: finished already in %s; not submitted", label, ret.working_dir)
                continue
            labels.append(label)
            log.info("\t%s", labels[-1])
            params.append((list(overrides), "hydra.sweep.dir", idx, f"job_id_for_{idx}",
                           Singleton.get_state()))
        if not params:
            log.info("every point of the sweep has finished already; nothing submitted")
            return [done[i] for i in range(len(job_overrides))]
        executor = self._executor()
        jobs = executor.map_array(self, *zip(*params, strict=True))
        log.info("submitted array job %s (%d jobs); watch it with squeue -j %s",
                 jobs[0].job_id.split("_")[0], len(jobs), jobs[0].job_id.split("_")[0])
        try:
            states = self._wait(jobs)
        except KeyboardInterrupt:
            ids = " ".join(sorted({j.job_id.split("_")[0] for j in jobs}))
            stop_sweep(
                f"interrupted: the jobs keep running (squeue -j {ids}; scancel {ids} stops "
                "them); relaunch the same command once they end to collect them")
        returns = iter(self._collect(jobs, labels, states))
        return [done[i] if i in done else next(returns) for i in range(len(job_overrides))]

    def _finished(self, overrides: list[str], idx: int) -> JobReturn | None:
        """The return of a sweep point whose run has finished already (its run directory
        holds a run at its generations, made with its settings), read from there instead
        of submitted; None for any other point, which is submitted. A point whose settings
        or run directory would be refused is submitted too, so that its job says why."""
        from torchsoft.evolution.run import finished_best
        from torchsoft.evolution.settings import to_settings

        assert self.hydra_context is not None and self.config is not None
        try:
            cfg = self.hydra_context.config_loader.load_sweep_config(self.config, overrides)
            with open_dict(cfg.hydra.job):
                cfg.hydra.job.num = idx
            run_dir = Path(str(cfg.hydra.sweep.dir)) / str(cfg.hydra.sweep.subdir)
            if not (run_dir / "checkpoint.pt").is_file():
                return None
            best = finished_best(to_settings(cfg), run_dir)
        except Exception as err:  # noqa: BLE001 (the job meets it again, and reports it)
            log.debug("#%d: submitted (not read as finished: %s)", idx, err)
            return None
        if best is None:
            return None
        task = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
        return JobReturn(overrides=overrides, cfg=task, hydra_cfg=cfg,
                         working_dir=str(run_dir), task_name=str(cfg.hydra.job.name),
                         status=JobStatus.COMPLETED, _return_value=max(best))

    def _wait(self, jobs) -> dict[str, str]:
        """Poll squeue until every job has ended; returns {job id: its last state}."""
        arrays = sorted({j.job_id.split("_")[0] for j in jobs})
        last: dict[str, str] = {}
        next_report = time.monotonic() + self.poll_s
        while True:
            shown = squeue(arrays)
            for j in jobs:
                if j.job_id in shown:
                    last[j.job_id] = shown[j.job_id][0]
            live = [j for j in jobs if j.job_id in shown and shown[j.job_id][0] in LIVE
                    or j.job_id not in shown and j.job_id not in last
                    and not j.paths.result_pickle.exists()]
            if not live:
                return last
            pending = [shown[j.job_id][1] for j in live
                       if j.job_id in shown and shown[j.job_id][0] == "PENDING"]
            if pending and time.monotonic() >= next_report:
                reasons = Counter(pending)
                never = [r for r in reasons if r.split(",")[0] in NEVER]
                log.warning("%d of %d jobs pending (%s)%s", len(pending), len(jobs),
                            ", ".join(f"{r}: {n}" for r, n in reasons.most_common()),
                            f"; {never[0]} never clears by itself: scancel and change the "
                            "request" if never else "")
                next_report = time.monotonic() + self.pending_report_s
            time.sleep(self.poll_s)

    def _collect(self, jobs, labels, states: dict[str, str]) -> list[JobReturn]:
        """The finished jobs' returns; one line per other job, then SweepIncomplete."""
        returns, failed = [], []
        for job, label in zip(jobs, labels, strict=True):
            result = job.paths.result_pickle
            for _ in range(10):  # a shared file system may show the file late
                if result.exists():
                    break
                time.sleep(1)
            outcome = None
            if result.exists():
                try:
                    ret = job.results()[0]
                    if ret.status == JobStatus.COMPLETED:
                        returns.append(ret)
                        continue
                    outcome = f"{type(ret._return_value).__name__}: {ret._return_value}"
                except Exception as err:  # the job raised: its traceback is in its log
                    outcome = str(err).strip().splitlines()[-1] if str(err).strip() else None
            state = states.get(job.job_id, "ENDED")
            word = last_word(job.paths.stderr) or outcome or "no result"
            log.error("job %s (%s): %s: %s", job.job_id, label, state, word)
            failed.append(state)
        if failed:
            counts = ", ".join(f"{n} {s}" for s, n in Counter(failed).most_common())
            stop_sweep(
                f"{len(failed)} of {len(jobs)} jobs did not finish ({counts}; their logs are "
                f"in {Path(str(self.params['submitit_folder'])).parent}); relaunch the same "
                "command to resume them (finished points are not submitted again)")
        return returns


def squeue(arrays: list[str]) -> dict[str, tuple[str, str]]:
    """{job id (``12_3``): (state, reason)} of the jobs of these array jobs that SLURM
    still shows (ended ones for MinJobAge, 5 minutes by default)."""
    res = subprocess.run(["squeue", "--array", "--noheader", "--states=all", "--jobs",
                          ",".join(arrays), "--format=%i|%T|%r"], capture_output=True,
                         text=True, timeout=60)
    out = {}
    for line in res.stdout.splitlines():
        job, state, reason = (line.split("|") + ["", ""])[:3]
        out[job.strip()] = (state.strip(), reason.strip())
    return out


def last_word(stderr: Path) -> str | None:
    """The job's own last one-line report (scripts/evolve.py's ``error:``, ``stopped by``
    or ``interrupted`` line, or SLURM's ``CANCELLED``/``TIME LIMIT`` notice)."""
    try:
        lines = stderr.read_text(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        text = line.strip()
        if text.startswith(("error: ", "stopped by ", "interrupted ")):
            return text
        if "slurmstepd" in text and "***" in text:
            return text.split("***")[1].strip()
    return None
