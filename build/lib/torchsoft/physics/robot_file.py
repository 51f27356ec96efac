"""Robot files: a documented, NumPy-readable format for saving and re-simulating robots.

A robot file is an uncompressed NumPy ``.npz`` archive holding:

    format     str      "torchsoft-robots"
    version    int      1
    material   uint8    [B, X, Y, Z]  0 empty, 1 passive, 2 muscle, 3 hard
    phase      float32/64 [B, X, Y, Z]  actuation phase, cycles
    frequency  float32/64 [B]          actuation frequency, Hz
    fixed      bool     [B, X, Y, Z]  optional, voxels clamped in place
    synapses   int8     [B, X, Y, Z, 16]  optional, the closed-loop controller's synapse
                                      matrix (-1, 0, +1; torchsoft.control.neural); a
                                      file without it holds phase-offset robots
    metadata   str      optional JSON object (e.g. recorded fitness, generation, seed)

It can be read without torchsoft: ``numpy.load(path)``.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchsoft.durable import write_atomically
from torchsoft.physics.robots import Robots

FORMAT = "torchsoft-robots"
VERSION = 1
HOLDS = (f"a robot file is a NumPy .npz archive written by torchsoft.save_robots, holding "
         f"format={FORMAT!r}, version={VERSION}, material [B, X, Y, Z] uint8, "
         f"phase [B, X, Y, Z] and frequency [B]")


def save_robots(path: str | os.PathLike, robots: Robots,
                metadata: dict[str, Any] | None = None) -> Path:
    """Write robots (and optional JSON-serialisable metadata) atomically to ``path``."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT),
        "version": np.array(VERSION),
        "material": robots.material.detach().cpu().numpy().astype(np.uint8),
        "phase": robots.phase.detach().cpu().numpy(),
        "frequency": robots.frequency.detach().cpu().numpy(),
    }
    if robots.fixed is not None:
        arrays["fixed"] = robots.fixed.detach().cpu().numpy()
    if robots.synapses is not None:  # entries -1, 0, +1: exact in int8
        arrays["synapses"] = robots.synapses.detach().cpu().numpy().astype(np.int8)
    if metadata is not None:
        arrays["metadata"] = np.array(json.dumps(metadata))
    return write_atomically(path, lambda f: np.savez(f, **arrays))


def load_robots(path: str | os.PathLike, device: str | torch.device = "cpu") -> Robots:
    """Read a robot file written by :func:`save_robots`; errors name the bad field."""
    robots, _ = load_robots_with_metadata(path, device)
    return robots


def load_robots_with_metadata(
    path: str | os.PathLike, device: str | torch.device = "cpu"
) -> tuple[Robots, dict[str, Any]]:
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"robot file: {str(path)!r} is a directory, not a file")
    if not path.is_file():
        raise ValueError(f"robot file: {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            fields = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        # numpy's own message (about pickles) says nothing useful about robot files
        with open(path, "rb") as f:
            zipped = f.read(4) in (b"PK\x03\x04", b"PK\x05\x06")  # a zip's first bytes
        what = "a truncated or corrupt .npz archive" if zipped else "not a .npz archive"
        raise ValueError(f"robot file: {str(path)!r} is {what}; {HOLDS}") from err
    if str(fields.get("format", "")) != FORMAT:
        raise ValueError(f"robot file: {str(path)!r} lacks format={FORMAT!r}; {HOLDS}")
    version = int(fields.get("version", -1))
    if version != VERSION:
        raise ValueError(f"robot file: version must be {VERSION}, got {version}")
    for key in ("material", "phase", "frequency"):
        if key not in fields:
            raise ValueError(f"robot file: {str(path)!r} has no array {key!r}; {HOLDS}")
    fixed = fields.get("fixed")
    synapses = fields.get("synapses")
    robots = Robots(
        material=torch.from_numpy(fields["material"].astype(np.int64)),
        phase=torch.from_numpy(np.asarray(fields["phase"])),
        frequency=torch.from_numpy(np.asarray(fields["frequency"])),
        fixed=None if fixed is None else torch.from_numpy(fixed.astype(bool)),
        synapses=None if synapses is None else torch.from_numpy(synapses.astype(np.float32)),
    ).to(device)
    metadata = json.loads(str(fields["metadata"])) if "metadata" in fields else {}
    return robots, metadata
