"""The vehicle spec: one validated YAML file per truck.

Every parameter lives in the file (``forklift.yaml`` ships the paper's truck); none has a hidden
default in code. A bad value is refused with a :class:`~forkpilot.errors.ConfigError` that names the
key and the allowed range.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from forkpilot.configkit import load_model, model_from_dict, packaged_text

_STRICT = ConfigDict(extra="forbid", frozen=True)


class Geometry(BaseModel):
    model_config = _STRICT
    wheelbase_m: float = Field(gt=0.1, le=10.0)
    wheel_radius_m: float = Field(gt=0.01, le=1.0)
    width_m: float = Field(gt=0.1, le=5.0)
    length_m: float = Field(gt=0.1, le=20.0)
    height_m: float = Field(gt=0.1, le=10.0)
    rear_overhang_m: float = Field(ge=0.0, le=5.0)
    rear_track_m: float = Field(gt=0.0, le=5.0)

    @model_validator(mode="after")
    def _fits(self) -> "Geometry":
        if self.rear_overhang_m + self.wheelbase_m > self.length_m + 1e-9:
            raise ValueError(
                f"geometry.rear_overhang_m + geometry.wheelbase_m = {self.rear_overhang_m + self.wheelbase_m} m "
                f"must not exceed geometry.length_m = {self.length_m} m (the front wheel is inside the footprint)"
            )
        if self.rear_track_m > self.width_m:
            raise ValueError(f"geometry.rear_track_m = {self.rear_track_m} must be <= geometry.width_m = {self.width_m}")
        return self

    @property
    def front_m(self) -> float:
        """x of the footprint's front edge in the truck frame [m]."""
        return self.length_m - self.rear_overhang_m

    @property
    def footprint(self) -> tuple[tuple[float, float], ...]:
        """Footprint rectangle corners in the truck frame [m], counter-clockwise."""
        r, f, h = -self.rear_overhang_m, self.front_m, self.width_m / 2
        return ((r, -h), (f, -h), (f, h), (r, h))


class Steering(BaseModel):
    model_config = _STRICT
    max_angle_rad: float = Field(gt=0.0, le=math.pi / 2 + 1e-9)
    max_rate_radps: float = Field(gt=0.0, le=20.0)
    lag_s: float = Field(ge=0.0, le=2.0)
    encoder_bits: int = Field(ge=6, le=40)


class Drive(BaseModel):
    model_config = _STRICT
    max_speed_mps: float = Field(gt=0.0, le=10.0)
    typical_speed_mps: float = Field(gt=0.0, le=10.0)
    max_reverse_mps: float = Field(ge=0.0, le=10.0)
    max_accel_mps2: float = Field(gt=0.0, le=10.0)
    max_decel_mps2: float = Field(gt=0.0, le=10.0)
    emergency_decel_mps2: float = Field(gt=0.0, le=15.0)
    max_jerk_mps3: float = Field(gt=0.0, le=100.0)
    encoder_counts_per_rev: int = Field(ge=16, le=1 << 40)
    time_constant_s: float = Field(ge=0.0, le=5.0)

    @model_validator(mode="after")
    def _order(self) -> "Drive":
        if self.typical_speed_mps > self.max_speed_mps:
            raise ValueError(f"drive.typical_speed_mps = {self.typical_speed_mps} must be <= drive.max_speed_mps = {self.max_speed_mps}")
        if self.emergency_decel_mps2 < self.max_decel_mps2:
            raise ValueError("drive.emergency_decel_mps2 must be >= drive.max_decel_mps2")
        return self


class Odometry(BaseModel):
    model_config = _STRICT
    period_s: float = Field(gt=0.0, le=1.0)
    speed_window: int = Field(ge=1, le=1000)
    var_distance_m2_per_m: float = Field(ge=0.0, le=1.0)
    var_steer_rad2: float = Field(ge=0.0, le=1.0)


class CameraMount(BaseModel):
    """Pinhole camera on the truck: intrinsics [px] and mount (position in the truck frame [m],
    pitch down positive [rad], yaw left positive [rad])."""

    model_config = _STRICT
    width: int = Field(ge=16, le=8192)
    height: int = Field(ge=16, le=8192)
    fx: float = Field(gt=1.0, le=1e5)
    fy: float = Field(gt=1.0, le=1e5)
    cx: float = Field(ge=0.0, le=8192)
    cy: float = Field(ge=0.0, le=8192)
    x_m: float = Field(ge=-20, le=20)
    y_m: float = Field(ge=-10, le=10)
    z_m: float = Field(gt=0.0, le=10)
    pitch_rad: float = Field(ge=-math.pi / 2, le=math.pi / 2)
    yaw_rad: float = Field(ge=-math.pi, le=math.pi)


class LaserMount(BaseModel):
    model_config = _STRICT
    x_m: float = Field(ge=-20, le=20)
    y_m: float = Field(ge=-10, le=10)
    z_m: float = Field(gt=0.0, le=10)
    pitch_rad: float = Field(gt=0.0, le=math.pi / 2)
    fan_half_angle_rad: float = Field(gt=0.0, le=math.pi / 2)


class SonarMount(BaseModel):
    model_config = _STRICT
    x_m: float = Field(ge=-20, le=20)
    y_m: float = Field(ge=-10, le=10)
    yaw_rad: float = Field(ge=-math.pi, le=math.pi)


class Sonar(BaseModel):
    model_config = _STRICT
    transducer_spacing_m: float = Field(gt=0.005, le=1.0)
    beam_half_angle_rad: float = Field(gt=0.0, le=math.pi / 2)
    max_range_m: float = Field(gt=0.1, le=20.0)
    min_range_m: float = Field(ge=0.0, le=5.0)
    mounts: tuple[SonarMount, ...] = Field(min_length=1, max_length=16)


class Sensors(BaseModel):
    model_config = _STRICT
    camera: CameraMount
    ir_camera: CameraMount
    laser: LaserMount
    sonar: Sonar


class Safety(BaseModel):
    model_config = _STRICT
    response_time_s: float = Field(ge=0.0, le=5.0)
    margin_m: float = Field(ge=0.0, le=5.0)
    slow_zone_factor: float = Field(ge=1.0, le=10.0)


class VehicleSpec(BaseModel):
    """A whole truck. Load with :func:`load_spec` (or :func:`default_spec` for the paper's)."""

    model_config = _STRICT
    name: str = Field(min_length=1)
    geometry: Geometry
    steering: Steering
    drive: Drive
    odometry: Odometry
    sensors: Sensors
    safety: Safety

    @property
    def drive_rad_per_count(self) -> float:
        return 2.0 * math.pi / self.drive.encoder_counts_per_rev

    @property
    def steer_rad_per_count(self) -> float:
        return 2.0 * math.pi / (1 << self.steering.encoder_bits)


def spec_from_dict(data: object, source: str = "vehicle spec") -> VehicleSpec:
    return model_from_dict(VehicleSpec, data, source)


def load_spec(path: str | Path | None = None) -> VehicleSpec:
    """Load and validate a vehicle spec YAML file; ``None`` gives the paper's truck."""
    if path is None:
        return default_spec()
    return load_model(VehicleSpec, path, "vehicle spec", "pass a YAML file like the shipped forklift.yaml")


def default_spec_text() -> str:
    return packaged_text("forkpilot.vehicle", "forklift.yaml")


@lru_cache(maxsize=1)
def default_spec() -> VehicleSpec:
    return spec_from_dict(yaml.safe_load(default_spec_text()), "forklift.yaml")
