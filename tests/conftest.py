import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # torch is a runtime dependency; tolerate a partial dev install
    pass

from uav_secure_env import Scenario


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario.paper_default()
