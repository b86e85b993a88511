import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from omnimpc import TABLE_I  # noqa: E402
from omnimpc.discretize import discretize  # noqa: E402
from omnimpc.model import continuous_model  # noqa: E402


@pytest.fixture(scope="session")
def dmodel():
    """A_d, B_d, K_d of Table I at T_s = 50 ms."""
    return discretize(continuous_model(TABLE_I))
