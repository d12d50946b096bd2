"""Validated parameters of the infrared module: one YAML file (``infrared.yaml``, shipped in the
package), one pydantic model. A bad value is refused with a :class:`~forkpilot.errors.ConfigError`
naming the key and its allowed range."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from forkpilot.configkit import ConfigLoader

_STRICT = ConfigDict(extra="forbid", frozen=True)


class StripeConfig(BaseModel):
    model_config = _STRICT
    orientation: Literal["horizontal", "vertical"]
    method: Literal["gauss", "cog", "steger"]
    line_sigma_px: float = Field(gt=0.3, le=20.0)
    along_sigma_px: float = Field(ge=0.0, le=20.0)
    min_intensity: float = Field(ge=0.0, le=255.0)
    noise_factor: float = Field(ge=0.0, le=100.0)
    min_response: float = Field(ge=0.0, le=1e4)
    relative_response: float = Field(ge=0.0, lt=1.0)
    max_width_px: int = Field(ge=1, le=200)
    min_segment_px: int = Field(ge=1, le=1000)
    window_px: int = Field(ge=1, le=30)


class CalibrationConfig(BaseModel):
    model_config = _STRICT
    corner_window_px: int = Field(ge=2, le=30)
    ransac_threshold_m: float = Field(gt=0.0, le=0.1)
    ransac_iterations: int = Field(ge=10, le=100000)
    ransac_seed: int = Field(ge=0)
    min_points_per_pose: int = Field(ge=2, le=100000)
    board_margin_squares: float = Field(ge=0.0, le=3.0)
    max_plane_rms_m: float = Field(gt=0.0, le=1.0)
    min_spread_ratio: float = Field(gt=0.0, lt=1.0)


class VirtualSpaceConfig(BaseModel):
    model_config = _STRICT
    obstacle_height_m: float = Field(gt=0.0, le=2.0)
    drop_depth_m: float = Field(gt=0.0, le=5.0)
    median_window: int = Field(ge=1, le=51)
    max_gap_m: float = Field(gt=0.0, le=5.0)
    min_obstacle_points: int = Field(ge=1, le=1000)
    merge_gap_m: float = Field(ge=0.0, le=10.0)
    max_range_m: float = Field(gt=0.1, le=100.0)
    safety_distance_m: float = Field(gt=0.0, le=50.0)
    sector_deg: float = Field(gt=0.1, le=90.0)
    footprint_pad_m: float = Field(ge=0.0, le=2.0)
    max_hull_vertices: int = Field(ge=4, le=256)
    arc_count: int = Field(ge=1, le=201)
    max_curvature_1pm: float = Field(ge=0.0, le=10.0)
    arc_step_m: float = Field(gt=0.005, le=2.0)
    clearance_cap_m: float = Field(gt=0.0, le=10.0)
    curvature_weight_m2: float = Field(ge=0.0, le=100.0)
    min_clearance_m: float = Field(ge=0.0, le=5.0)


class NodeConfig(BaseModel):
    model_config = _STRICT
    laser_mode: Literal["queue", "latest"]
    period_s: float = Field(gt=0.0, le=10.0)
    cruise_speed_mps: float = Field(gt=0.0, le=10.0)
    slow_speed_mps: float = Field(ge=0.0, le=10.0)
    expiry_s: float = Field(gt=0.0, le=60.0)
    memory_s: float = Field(ge=0.0, le=600.0)


class InfraredConfig(BaseModel):
    model_config = _STRICT
    stripe: StripeConfig
    calibration: CalibrationConfig
    virtual_space: VirtualSpaceConfig
    node: NodeConfig


LOADER = ConfigLoader(InfraredConfig, "forkpilot.infrared", "infrared.yaml", "infrared config", "copy the shipped infrared.yaml and edit it")


# The room's loaders are the shared loader's own (``ConfigLoader`` is generic, so each returns a
# ``InfraredConfig``): a mapping, the shipped text, the shipped defaults, a user's file (None: shipped).
config_from_dict = LOADER.from_dict
default_config_text = LOADER.default_text
default_config = LOADER.default
load_config = LOADER.load


def with_overrides(cfg: InfraredConfig, section: str, **values) -> InfraredConfig:
    """A copy of ``cfg`` with some keys of one section replaced, validated like the file."""
    data = cfg.model_dump()
    data[section].update({k: v for k, v in values.items() if v is not None})
    return config_from_dict(data, f"infrared config ({section} override)")
