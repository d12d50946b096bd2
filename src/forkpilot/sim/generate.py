"""Seeded random scenarios (``random:<seed>``): a road of 300-400 m of random straights and
bends, random light, trees, patches and obstacles on the road that always leave the far half free.

The same seed gives the same scenario on every machine (numpy's PCG64 through
``np.random.default_rng(seed)``). The road never turns more than 150 deg away from its start
heading, so it cannot cross itself.
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.sim.scenario import Scenario, scenario_from_dict


def random_scenario(seed: int) -> Scenario:
    rng = np.random.default_rng(seed)
    width = float(rng.uniform(4.5, 6.5))
    segments = []
    total, heading = 0.0, 0.0
    while total < 330.0:
        length = float(rng.uniform(15.0, 60.0))
        segments.append({"straight_m": round(length, 2)})
        total += length
        radius = float(rng.uniform(12.0, 40.0))
        angle = float(rng.uniform(30.0, 100.0)) * (1 if rng.random() < 0.5 else -1)
        if abs(heading + angle) > 150.0:
            angle = -angle
        segments.append({"radius_m": round(radius, 2), "angle_deg": round(angle, 2)})
        heading += angle
        total += radius * math.radians(abs(angle))
    segments.append({"straight_m": 30.0})
    total += 30.0
    verges = ["grass", "grass", "grass_dry", "gravel", "earth"]
    road = {
        "width_m": round(width, 2),
        "closed": False,
        "segments": segments,
        "surface": str(rng.choice(["asphalt", "asphalt", "asphalt_dark"])),
        "verge_left": str(rng.choice(verges)),
        "verge_right": str(rng.choice(verges)),
        "traffic": "right",
    }
    if rng.random() < 0.3:
        road["kerb"] = {"width_m": 0.15}
    el = float(rng.uniform(8.0, 70.0))
    sun = {"azimuth_deg": float(rng.uniform(-180.0, 180.0)), "elevation_deg": el, "irradiance": float(rng.uniform(0.5, 1.2))}
    rows = []
    for _ in range(int(rng.integers(1, 5))):
        s0 = float(rng.uniform(0.0, total - 40.0))
        side = 1 if rng.random() < 0.5 else -1
        rows.append(
            {
                "s_from_m": round(s0, 1),
                "s_to_m": round(s0 + float(rng.uniform(20.0, 80.0)), 1),
                "spacing_m": round(float(rng.uniform(7.0, 15.0)), 1),
                "lateral_m": round(side * (width / 2 + float(rng.uniform(1.5, 4.0))), 2),
            }
        )
    obstacles = []
    kinds = ["box", "pallet", "person"]
    for _ in range(int(rng.integers(2, 7))):
        kind = str(rng.choice(kinds))
        s = float(rng.uniform(20.0, total - 20.0))
        # on the right lane, leaving at least the left half of the road free
        lat = -width / 4 + float(rng.uniform(-0.3, 0.3))
        ob = {"kind": kind, "at": {"s_m": round(s, 1), "lateral_m": round(lat, 2)}}
        if kind == "person":
            ob.update({"radius_m": 0.25, "height_m": round(float(rng.uniform(1.5, 1.9)), 2)})
        else:
            size = float(rng.uniform(0.5, 1.2))
            ob.update({"length_m": round(size, 2), "width_m": round(size, 2), "height_m": round(float(rng.uniform(0.3, 1.2)), 2)})
        obstacles.append(ob)
    if rng.random() < 0.6:
        s = float(rng.uniform(30.0, total - 30.0))
        side = 1 if rng.random() < 0.5 else -1
        obstacles.append({"kind": "building", "at": {"s_m": round(s, 1), "lateral_m": round(side * (width / 2 + 10.0), 1)}, "length_m": 20.0, "width_m": 10.0, "height_m": round(float(rng.uniform(5.0, 12.0)), 1)})
    patches = []
    for _ in range(int(rng.integers(0, 4))):
        patches.append(
            {
                "material": str(rng.choice(["asphalt_worn", "asphalt_dark", "gravel", "concrete"])),
                "s_m": round(float(rng.uniform(0.0, total - 10.0)), 1),
                "lateral_m": round(float(rng.uniform(-width / 3, width / 3)), 2),
                "length_m": round(float(rng.uniform(2.0, 10.0)), 1),
                "width_m": round(float(rng.uniform(1.0, width / 2)), 2),
            }
        )
    data = {
        "name": f"random:{seed}",
        "description": f"seeded random road of {total:.0f} m",
        "road": road,
        "sun": sun,
        "sky": {"irradiance": float(rng.uniform(0.15, 0.35))},
        "clouds": {"cover": float(rng.uniform(0.0, 0.6)), "period_s": 40.0, "seed": int(seed % 1000)},
        "tree_rows": rows,
        "obstacles": obstacles,
        "patches": patches,
        "start": {"s_m": 2.0},
        "texture_seed": int(seed % 100000),
    }
    return scenario_from_dict(data, f"random:{seed}")
