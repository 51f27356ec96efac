"""What a non-editable install ships: every file of the package that is not Python
(the C++ kernels' sources and headers) matches a package-data glob of pyproject.toml.

A missed header (beam/neural_step.h once) makes a wheel that installs but fails on its
first simulate. .ci/run also builds the wheel, installs it in a fresh venv and simulates.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "torchsoft"


def shipped_data() -> set[Path]:
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]["torchsoft"]
    return {p for g in globs for p in PACKAGE.glob(g) if p.is_file()}


def data_files() -> set[Path]:
    return {p for p in PACKAGE.rglob("*") if p.is_file() and p.suffix not in (".py", ".pyc")
            and "__pycache__" not in p.parts}


def test_package_data_covers_every_kernel_source():
    files = data_files()
    assert {p.name for p in files} >= {"native_step.cpp", "neural_step.h", "robot_clock.h"}
    missing = sorted(str(p.relative_to(ROOT)) for p in files - shipped_data())
    assert not missing, f"not in pyproject's package-data, so not in a wheel: {missing}"


def test_the_kernels_read_only_shipped_files():
    """Every file a kernel's build and source digest read is shipped."""
    from torchsoft.physics import cpu_kernel
    from torchsoft.physics.beam import native as beam
    from torchsoft.physics.lattice import native as lattice

    read = {p.resolve() for k in (beam, lattice) for p in cpu_kernel.local_sources(k.SOURCE)}
    assert {p.name for p in read} >= {"native_step.cpp", "neural_step.h", "robot_clock.h"}
    assert read <= {p.resolve() for p in shipped_data()}
