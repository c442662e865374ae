from __future__ import annotations

import pytest
from tests.sim.sim_test_scenes import make_scene

from sim.scene import Scene


@pytest.fixture
def scene() -> Scene:
    return make_scene()
