"""Shared helpers: a cheap deterministic stand-in for the physics, and history readers."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest
import torch

from torchsoft.evolution.settings import EvolveSettings, LogSettings


def toy_fitness(robots):
    """A per-robot function of the phenotype (batch invariant, like the physics)."""
    present = (robots.material > 0).flatten(1).double()
    muscle = (robots.material == 2).flatten(1).double()
    z = torch.arange(present.shape[1], dtype=torch.float64) % 7
    f = (present * z).mean(1) + (muscle * robots.phase.double().flatten(1)).mean(1) \
        + 0.01 * robots.frequency.double()
    return f, torch.zeros(len(robots), dtype=torch.bool)


def tiny(**overrides) -> EvolveSettings:
    base = dict(protection="morph", resolution=4, seed=3, trials=1, generations=5,
                population=6, checkpoint_every=2, log=LogSettings(progress="off", rerun=False))
    base.update(overrides)
    return EvolveSettings(**base)


def read_history(run_dir) -> dict[str, list]:
    return pq.read_table(run_dir / "history.parquet").to_pydict()


@pytest.fixture(scope="session")
def toy():
    return toy_fitness


@pytest.fixture(scope="session")
def settings():
    return tiny


@pytest.fixture(scope="session")
def history():
    return read_history
