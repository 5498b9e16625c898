"""Detection tests run torch on one thread: on a shared 2-core machine, two threads that
wait on each other made a tiny training step ~10x slower (measured 40-60 s against 3 s)."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
