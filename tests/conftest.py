import os
import tempfile

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# solver results cached by the tests go to a fresh folder, not the user's cache
os.environ["UAV_SECURE_ENV_CACHE"] = tempfile.mkdtemp(prefix="uav-secure-env-test-cache-")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # torch is a runtime dependency; tolerate a partial dev install
    pass

from uav_secure_env import Scenario


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario.paper_default()
