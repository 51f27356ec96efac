"""Each trial gets its own .rrd recording with fitness on a generation timeline."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torchsoft.telemetry import FitnessRecordings

RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent))


def _rows(path: Path, entity: str) -> int:
    out = subprocess.run([RERUN, "rrd", "print", str(path)], capture_output=True, text=True,
                         timeout=60, cwd=path.parent).stdout
    pattern = rf"with (\d+) rows .* - {entity} - data columns: \[Scalars:scalars\]"
    return sum(int(n) for n in re.findall(pattern, out))


def test_one_recording_per_trial_with_best_and_median(tmp_path):
    rec = FitnessRecordings(tmp_path, [4, 5], flush_every=7)
    for g in range(20):
        rec.log_fitness(g, np.array([g, np.nan if g < 3 else 2.0 * g]), np.array([0.5 * g, 1.0]))
    rec.close()
    for seed in (4, 5):
        assert (tmp_path / f"trial-{seed}.rrd").stat().st_size > 0
    if RERUN is None:
        pytest.skip("the rerun CLI is not installed next to this Python")
    assert _rows(tmp_path / "trial-4.rrd", "/fitness/best") == 20
    assert _rows(tmp_path / "trial-5.rrd", "/fitness/best") == 17  # NaN generations skipped
    assert _rows(tmp_path / "trial-5.rrd", "/fitness/median") == 20
