"""Every test runs on one torch thread: the tensors are small, and on a shared 2-core
machine thread hand-offs cost far more than they save (see torchsoft/threads.py).

Without a GPU, the Triton kernel's tests run it in Triton's CPU interpreter, which has
to be chosen before triton is first imported: hence the variable is set here.

The suite runs on one worker per CPU (pytest-xdist, `-n logical` in pyproject.toml); the
interpreter's tests are the longest (minutes together), so they are collected first and
start at once instead of keeping one worker busy after the other has finished.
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


LONGEST_FIRST = ("test_triton.py",)


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: item.path.name not in LONGEST_FIRST)  # stable: others keep order
