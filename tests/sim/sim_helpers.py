"""Worlds built for the tests: a straight road on flat ground, with or without things on it."""

from __future__ import annotations

from forkpilot.sim.config import default_config, with_overrides
from forkpilot.sim.scenario import scenario_from_dict
from forkpilot.sim.world import World


def straight_scenario(obstacles=(), width_m=5.5, length_m=300.0, sun=None, sky=None, trees=(), kerb=None, patches=()):
    data = {
        "name": "test-straight",
        "road": {"start_x_m": -50.0, "start_y_m": 0.0, "width_m": width_m, "closed": False, "segments": [{"straight_m": length_m}]},
        "sun": sun or {"azimuth_deg": 200.0, "elevation_deg": 45.0, "irradiance": 1.0},
        "sky": sky or {"irradiance": 0.25},
        "obstacles": list(obstacles),
        "trees": list(trees),
        "patches": list(patches),
    }
    if kerb:
        data["road"]["kerb"] = kerb
    return scenario_from_dict(data, "test")


def quiet_config(**sections):
    """The shipped config without sensor noise (for exact geometry checks), plus overrides."""
    base = {
        "camera": {"noise_std": 0.0, "shot_noise": 0.0, "exposure": "fixed"},
        "ir": {"noise_std": 0.0, "sun_gain": 0.0, "speckle_looks": 1e4},
        "truck": {"slip_std": 0.0},
    }
    for k, v in sections.items():
        base.setdefault(k, {}).update(v)
    return with_overrides(default_config(), **base)
