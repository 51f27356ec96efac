"""Every test runs on one torch thread: the tensors are small, and on a shared 2-core
machine thread hand-offs cost far more than they save (see torchsoft/threads.py)."""

import pytest

from torchsoft.threads import one_thread


@pytest.fixture(autouse=True)
def _one_torch_thread():
    with one_thread():
        yield
