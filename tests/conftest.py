import numpy as np
import pytest

from blfquad.models.quadrotor import QuadrotorPlant


@pytest.fixture(scope="session")
def pelican():
    return QuadrotorPlant("pelican")


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)
