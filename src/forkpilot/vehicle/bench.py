"""``forkpilot bench vehicle``: one odometry update and one ik call against plain-Python baselines.

Baselines: a forward-Euler pose update (the cheapest possible update, without exact arcs or
covariance) and the textbook ik written with ``atan2``/``sqrt`` on numpy scalars."""

from __future__ import annotations

import math

import numpy as np

from forkpilot.benchkit import BenchRow, median, percentile, time_call
from forkpilot.vehicle.kinematics import inverse
from forkpilot.vehicle.odometry import DeadReckoning
from forkpilot.vehicle.spec import default_spec


def run(quick: bool = False) -> list[BenchRow]:
    spec = default_spec()
    g = spec.geometry
    repeat = 5 if quick else 25
    dr = DeadReckoning(spec)
    state = {"k": 0}

    def ours_odom():
        k = state["k"] = state["k"] + 1
        dr.update_counts(k * 10_000_000, k * 65, 120)

    pose = [0.0, 0.0, 0.0]

    def euler_odom():
        ds = 0.01
        pose[0] += ds * math.cos(pose[2])
        pose[1] += ds * math.sin(pose[2])
        pose[2] += ds * 0.1

    ours = time_call(ours_odom, repeat)
    base = time_call(euler_odom, repeat)
    rows = [
        BenchRow("vehicle", "odometry update (exact arc + covariance)", median(ours), "forward Euler, no covariance", median(base), p99_s=percentile(ours, 99))
    ]

    def ours_ik():
        inverse(1.0, 0.5, g.wheelbase_m, g.wheel_radius_m)

    L, R = np.float64(g.wheelbase_m), np.float64(g.wheel_radius_m)

    def numpy_ik():
        v, w = np.float64(1.0), np.float64(0.5)
        np.arctan2(w * L, v), np.sqrt(v * v + (w * L) ** 2) / R

    ours = time_call(ours_ik, repeat)
    base = time_call(numpy_ik, repeat)
    rows.append(BenchRow("vehicle", "ik call", median(ours), "numpy-scalar ik", median(base), p99_s=percentile(ours, 99)))
    return rows
