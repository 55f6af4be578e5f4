"""The clients' small networks on one torch thread: on a 2-core machine shared with other jobs,
torch's default thread pool makes AgileRL's updates about 5x slower (measured: 9.5 s against 46 s
of wall time for the same run)."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def one_torch_thread():
    try:
        import torch
    except ImportError:  # a client venv without torch: nothing to limit
        yield
        return
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
