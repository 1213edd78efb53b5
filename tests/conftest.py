import os

import numpy as np
import pytest

# Every test computes what it checks: no result kept by an earlier run (or an earlier test, or
# a command a test starts) stands in for it.  tests/test_kept.py turns keeping on where it tests it.
os.environ["BLFQUAD_RESULT_CACHE"] = "0"

from blfquad.models.quadrotor import QuadrotorPlant


@pytest.fixture(scope="session")
def pelican():
    return QuadrotorPlant("pelican")


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)
