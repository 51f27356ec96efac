"""Every test runs on one torch thread: the tensors are small, and on a shared 2-core
machine thread hand-offs cost far more than they save (see torchsoft/threads.py).

Without a GPU, the Triton kernel's tests run it in Triton's CPU interpreter, which has
to be chosen before triton is first imported: hence the variable is set here.
"""

import os

import pytest
import torch

from torchsoft.threads import one_thread

if not torch.cuda.is_available():
    os.environ.setdefault("TRITON_INTERPRET", "1")


@pytest.fixture(autouse=True)
def _one_torch_thread():
    with one_thread():
        yield
