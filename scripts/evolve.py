"""Evolve voxel soft robots: the Hydra entry point of torchsoft (SPEC section 6).

    python scripts/evolve.py protection=morph                # the demo, a few minutes
    python scripts/evolve.py -m seed='range(1,4)' protection=none,morph,control
    python scripts/evolve.py -m +experiment=paper_low        # the paper, R=5
    python scripts/evolve.py treatments=[none,morph,control] trials=10   # one batch of 30

This file is a thin edge: it registers the structured config (the plain dataclasses of
``torchsoft.evolution.settings``), turns the composed config into ``EvolveSettings`` and
calls ``torchsoft.evolution.run.run_evolution`` in the Hydra output directory.
User errors (a bad key or an unreadable checkpoint) exit with status 2 and one line.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import hydra
from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from torchsoft.evolution.settings import (
    EvolveSchema,
    EvolveSettings,
    from_config,
    treatments_of,
)

CONF = str(Path(__file__).resolve().parent.parent / "conf")
ConfigStore.instance().store(name="evolve_schema", node=EvolveSchema)
log = logging.getLogger("torchsoft.evolution")


def to_settings(cfg: DictConfig) -> EvolveSettings:
    """The composed config as the library's plain dataclass (no omegaconf types inside)."""
    d = OmegaConf.to_container(cfg, resolve=True)
    d.pop("hydra", None)
    return from_config(d)


def _threads(cfg: DictConfig) -> int:
    """Torch threads for this job: 1 per joblib job, else the CPUs this process may use."""
    if int(cfg.get("threads", 0) or 0) > 0:
        return int(cfg.threads)
    try:
        if "joblib" in str(HydraConfig.get().launcher.get("_target_", "")):
            return 1
    except ValueError:
        pass
    return len(os.sched_getaffinity(0))


@hydra.main(version_base="1.3", config_path=CONF, config_name="config")
def main(cfg: DictConfig) -> float:
    import torch

    from torchsoft.evolution.run import run_evolution

    torch.set_num_threads(_threads(cfg))
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        settings = to_settings(cfg)
        treatments = ", ".join(t.label for t in treatments_of(settings))
        log.info("run dir %s, treatments %s, seeds %d..%d each, torch threads %d", run_dir,
                 treatments, cfg.seed, cfg.seed + cfg.trials - 1, torch.get_num_threads())
        summary = run_evolution(settings, run_dir)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    best = max(summary.best)
    log.info("done: %s  best fitness %.4g  (%d evaluations, %.1fs, %.0f%% in physics)",
             run_dir, best, summary.evaluations, summary.seconds,
             100 * summary.physics_seconds / max(summary.seconds, 1e-9))
    if cfg.log.viewer == "web":
        from torchsoft.telemetry import hold_web_viewer

        hold_web_viewer()
    return best


if __name__ == "__main__":
    main()
