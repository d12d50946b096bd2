"""Ideal and quantised encoder readings for constant wheel inputs (demos, tests, CLI)."""

from __future__ import annotations

import math

from forkpilot.vehicle.spec import VehicleSpec

#: resolution of the "ideal" encoders: 2^40 counts per turn (quantisation below 1e-11 rad)
IDEAL_BITS = 40


def ideal_encoders(spec: VehicleSpec) -> VehicleSpec:
    """The same truck with (practically) unquantised encoders."""
    return spec.model_copy(
        update={
            "drive": spec.drive.model_copy(update={"encoder_counts_per_rev": 1 << IDEAL_BITS}),
            "steering": spec.steering.model_copy(update={"encoder_bits": IDEAL_BITS}),
        }
    )


def encoder_counts(spec: VehicleSpec, wheel_angle_rad: float, steer_rad: float) -> tuple[int, int]:
    """Counts an encoder pair reads: the drive count truncates towards −∞ like a quadrature
    counter, the absolute steering encoder rounds to the nearest code."""
    drive = math.floor(wheel_angle_rad / spec.drive_rad_per_count + 1e-9)
    steer = round(steer_rad / spec.steer_rad_per_count)
    return int(drive), int(steer)


def integrate_constant(spec: VehicleSpec, wheel_radps: float, steer_rad: float, duration_s: float, dt_s: float):
    """Dead reckoning fed with the encoder counts of constant (ω, φ) for ``duration_s``; returns the
    final :class:`~forkpilot.vehicle.odometry.OdometryState`."""
    from forkpilot.vehicle.odometry import DeadReckoning

    dr = DeadReckoning(spec)
    n = int(round(duration_s / dt_s))
    for k in range(n + 1):
        t = k * dt_s
        d, st = encoder_counts(spec, wheel_radps * t, steer_rad)
        dr.update_counts(int(round(t * 1e9)), d, st)
    return dr.state()
