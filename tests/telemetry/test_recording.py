"""Each trial gets its own .rrd recording with fitness on a generation timeline."""

import numpy as np

from torchsoft.telemetry import FitnessRecordings


def test_one_recording_per_trial(tmp_path):
    rec = FitnessRecordings(tmp_path, [4, 5])
    for g in range(3):
        rec.log_fitness(g, np.array([g, 2.0 * g]), np.array([0.5 * g, np.nan]))
    rec.close()
    for seed in (4, 5):
        path = tmp_path / f"trial-{seed}.rrd"
        assert path.is_file() and path.stat().st_size > 0
