import pytest

from omnimpc import TABLE_I
from omnimpc.discretize import discretize
from omnimpc.model import continuous_model


@pytest.fixture(scope="session")
def dmodel():
    """A_d, B_d, K_d of Table I at T_s = 50 ms."""
    return discretize(continuous_model(TABLE_I))
