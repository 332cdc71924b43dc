"""Small fixtures shared by the test modules."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import simpy
from hypothesis import settings
from shapely.geometry import box

from desmrta.spec.world import World

# In CI (the CI variable set) every property test draws the same examples on every run and
# keeps no example database: a failure there is reproducible from the log alone.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture
def env() -> simpy.Environment:
    return simpy.Environment()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20190101)


@pytest.fixture(scope="session")
def tiny_world() -> World:
    """An open 10 m × 6 m room."""
    free = box(0.0, 0.0, 10.0, 6.0)
    return World("tiny", Path("."), free, free.boundary)


@pytest.fixture(scope="session")
def walled_world() -> World:
    """The 10 m × 6 m room split by a 0.2 m wall at x = 5 from the floor to y = 4 (a gap above)."""
    room = box(0.0, 0.0, 10.0, 6.0)
    wall = box(5.0, 0.0, 5.2, 4.0)
    return World("walled", Path("."), room.difference(wall), room.boundary.union(wall))
