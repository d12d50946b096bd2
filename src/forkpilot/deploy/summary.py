"""The run summary computed from ground truth and actuator commands, for ``forkpilot launch``.

Cross-track statistics are over the ``sim/truth`` samples (the simulator's own scoring of the truck
against its route), so a distributed run and an in-process run are scored by the same numbers.
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.bus import schema as s


def summarise(truth: list[s.GroundTruth], commands: list[s.ActuatorCommand], duration_s: float) -> dict:
    if truth:
        ct = np.array([abs(m.cross_track_m) for m in truth], dtype=float)
        ct = ct[np.isfinite(ct)]
        speed = np.array([m.speed_mps for m in truth], dtype=float)
        route_s = [m.route_s_m for m in truth]
        clear = [m.min_clearance_m for m in truth if math.isfinite(m.min_clearance_m)]
        collisions = sum(1 for a, b in zip([False] + [m.collision for m in truth], [m.collision for m in truth]) if b and not a)
    else:
        ct = np.zeros(0)
        speed = np.zeros(0)
        route_s, clear, collisions = [], [], 0
    stops = [c for c in commands if "safety_stop" in c.limits or "safety_estop" in c.limits]
    return {
        "duration_s": float(duration_s),
        "samples": int(len(truth)),
        "cross_track_mean_m": float(ct.mean()) if ct.size else None,
        "cross_track_rms_m": float(np.sqrt((ct**2).mean())) if ct.size else None,
        "cross_track_p95_m": float(np.percentile(ct, 95)) if ct.size else None,
        "cross_track_max_m": float(ct.max()) if ct.size else None,
        "distance_m": float(route_s[-1] - route_s[0]) if len(route_s) > 1 else 0.0,
        "mean_speed_mps": float(speed.mean()) if speed.size else None,
        "final_speed_mps": float(speed[-1]) if speed.size else None,
        "collisions": int(collisions),
        "min_clearance_m": float(min(clear)) if clear else None,
        "commands": int(len(commands)),
        "safety_stop_commands": int(len(stops)),
    }
