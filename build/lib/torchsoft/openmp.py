"""OpenMP worker threads that sleep between torch's parallel regions instead of spinning.

torch's CPU build runs its intra-op parallelism on GNU OpenMP (libgomp). By default its
idle workers spin for a while after each parallel region, waiting for the next one. The
physics calls many short torch ops between its fused kernel steps, and the native kernel
itself runs on Python threads, so on a busy machine the spinning workers take CPU time
from the threads doing the work: 33 instead of 58 evaluations per CPU-second with 2
threads (issue 14). ``OMP_WAIT_POLICY=PASSIVE`` makes idle workers sleep.

libgomp reads the variable once, when it is loaded, that is at the first ``import torch``.
Importing this module (``import torchsoft`` does it first) sets it, unless the user has
set it already, and only takes effect when torch has not been imported yet: library
users who import torch before torchsoft should export ``OMP_WAIT_POLICY=PASSIVE``
themselves. Child processes (joblib workers, submitit jobs) inherit it.
"""

from __future__ import annotations

import os
import sys

VARIABLE = "OMP_WAIT_POLICY"
# Whether torch was imported before torchsoft, too early for the variable to matter.
TORCH_FIRST = "torch" in sys.modules
if not TORCH_FIRST:
    os.environ.setdefault(VARIABLE, "PASSIVE")
