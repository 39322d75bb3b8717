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

from hypothesis import settings

from uav_secure_env import Scenario

# Property tests draw the same examples on every run ("ci", the default), so a run of the suite is
# reproducible; `pytest --hypothesis-profile=explore` (or HYPOTHESIS_PROFILE=explore) searches new ones.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario.paper_default()


@pytest.fixture(scope="session")
def small() -> Scenario:
    """16 slots, 2 GDs, P near D1, E crossing the area: every mechanism of the default, smaller."""
    return Scenario.paper_default().replace(
        duration_s=16.0, u_start_m=(-80.0, 0.0, 30.0), u_end_m=(80.0, 0.0, 30.0), j_start_m=(-80.0, 0.0, 50.0),
        j_end_m=(80.0, 0.0, 50.0), e_start_m=(-100.0, 80.0, 85.0), e_end_m=(100.0, -20.0, 85.0),
        gd_xy_m=((-40.0, 30.0), (40.0, -30.0)), pu_xy_m=(-40.0, 40.0))
