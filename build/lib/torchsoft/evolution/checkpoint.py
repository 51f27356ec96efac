"""Atomic checkpoints of a run: write a temp file, fsync it, rename it over the old one.

A checkpoint holds everything the next generation depends on (population, shape tables,
every trial's generator states, the fitness curves so far) plus the settings that
define the run, so that a relaunch continues bit-identically or refuses clearly.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from torchsoft.durable import write_atomically

CHECKPOINT = "checkpoint.pt"
FORMAT = "torchsoft-evolution-checkpoint"
VERSION = 2  # 2: the shape table holds frozen ages (1: earliest births)


def save_checkpoint(run_dir: str | os.PathLike, state: dict[str, Any]) -> Path:
    """Write ``state`` (tensors, numbers, strings, nested dicts) to ``run_dir/checkpoint.pt``."""
    payload = {"format": FORMAT, "version": VERSION, **state}
    return write_atomically(Path(run_dir) / CHECKPOINT, lambda f: torch.save(payload, f))


def load_checkpoint(run_dir: str | os.PathLike) -> dict[str, Any] | None:
    """The checkpoint in ``run_dir``, or None when there is none.

    Raises:
        ValueError: the file exists but cannot be read as a torchsoft checkpoint.
    """
    path = Path(run_dir) / CHECKPOINT
    if not path.exists():
        return None
    hint = "delete it to start over, or choose another hydra.run.dir"
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError,
            zipfile.BadZipFile) as err:
        raise ValueError(f"checkpoint: {str(path)!r} is unreadable ({type(err).__name__}); "
                         f"{hint}") from err
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise ValueError(f"checkpoint: {str(path)!r} is not a torchsoft checkpoint; {hint}")
    if state.get("version") != VERSION:
        raise ValueError(f"checkpoint: {str(path)!r} has version {state.get('version')}, "
                         f"expected {VERSION}; {hint}")
    return state
