"""Fixtures of the simulator tests (helpers live in sim_helpers.py)."""

from __future__ import annotations

import pytest
from sim_helpers import quiet_config, straight_scenario

from forkpilot.sim.world import World


@pytest.fixture
def flat_world():
    return World(straight_scenario(), quiet_config())
