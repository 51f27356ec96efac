"""One torch thread for these tests: their tensors are small, and on a shared machine
thread hand-offs cost far more than they save."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
