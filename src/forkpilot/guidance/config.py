"""The guidance room's parameters: one YAML file (``guidance.yaml``), validated here.

A bad value is refused with a :class:`~forkpilot.errors.ConfigError` naming the key and the allowed
range; there are no hidden defaults in code (every field is required in the file).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from forkpilot.configkit import ConfigLoader
from forkpilot.errors import ConfigError

_STRICT = ConfigDict(extra="forbid", frozen=True)


def _check_periods(section: str, counts: dict[str, float], allowed: set[str] | None = None) -> None:
    """``<section>.slow_after_periods``: every key a known topic (of ``allowed`` when given), every count in (0, 100]."""
    from forkpilot.bus.registry import TOPICS

    for topic, n in counts.items():
        if topic not in TOPICS or (allowed is not None and topic not in allowed):
            ok = sorted(allowed) if allowed is not None else "a topic of the registry"
            raise ValueError(f"{section}.slow_after_periods: {topic!r} is not an input watched here (allowed: {ok})")
        if not (0.0 < n <= 100.0):
            raise ValueError(f"{section}.slow_after_periods.{topic}: {n} out of range (allowed: > 0 and <= 100 periods)")


class CentralConfig(BaseModel):
    model_config = _STRICT
    period_s: float = Field(gt=0.0, le=1.0)
    proposal_topics: tuple[str, ...] = Field(min_length=1)
    advisory_reasons: tuple[str, ...]
    safety_timeout_s: float = Field(gt=0.0, le=5.0)
    odometry_timeout_s: float = Field(gt=0.0, le=5.0)
    proposal_max_age_s: float = Field(gt=0.0, le=10.0)
    stop_decel_mps2: float = Field(gt=0.0, le=15.0)
    estop_decel_mps2: float = Field(gt=0.0, le=15.0)
    steer_align_rad: float = Field(gt=0.0, le=math.pi / 2)
    slow_after_periods: dict[str, float]

    @model_validator(mode="after")
    def _periods(self) -> "CentralConfig":
        _check_periods("central", self.slow_after_periods, {"vehicle/odometry", "safety/demand", *self.proposal_topics})
        return self


class SafetyConfig(BaseModel):
    model_config = _STRICT
    period_s: float = Field(gt=0.0, le=1.0)
    required_inputs: tuple[str, ...]
    watchdog_timeout_s: dict[str, float]
    corridor_margin_m: float = Field(ge=0.0, le=2.0)
    slow_speed_mps: float = Field(ge=0.0, le=5.0)
    estop_margin_m: float = Field(ge=0.0, le=2.0)
    estop_corroborate_m: float = Field(ge=0.0, le=5.0)
    clear_hold_s: float = Field(ge=0.0, le=30.0)
    min_field_m: float = Field(ge=0.0, le=5.0)
    sonar_arc_samples: int = Field(ge=1, le=101)
    slow_after_periods: dict[str, float]

    @model_validator(mode="after")
    def _timeouts(self) -> "SafetyConfig":
        allowed = {"vehicle/odometry", "sonar/echoes", "ir/obstacles"}
        for topic in self.required_inputs:
            if topic not in allowed:
                raise ValueError(f"safety.required_inputs: {topic!r} is not a safety input (allowed: {sorted(allowed)})")
            if topic not in self.watchdog_timeout_s:
                raise ValueError(f"safety.watchdog_timeout_s: missing a timeout for required input {topic!r}")
        for topic, timeout in self.watchdog_timeout_s.items():
            if not (0.0 < timeout <= 5.0):
                raise ValueError(f"safety.watchdog_timeout_s.{topic}: {timeout} out of range (allowed: > 0 and <= 5)")
        _check_periods("safety", self.slow_after_periods, allowed)
        return self


class PathConfig(BaseModel):
    model_config = _STRICT
    period_s: float = Field(gt=0.0, le=1.0)
    verge_side: Literal["right", "left"]
    verge_offset_m: float = Field(ge=0.0, le=10.0)
    min_confidence: float = Field(ge=0.0, le=1.0)
    memory_s: float = Field(gt=0.0, le=60.0)
    half_life_s: float = Field(gt=0.0, le=60.0)
    fit_back_m: float = Field(ge=0.0, le=20.0)
    fit_ahead_m: float = Field(gt=0.0, le=50.0)
    fit_bandwidth_m: float = Field(gt=0.05, le=20.0)
    curvature_prior: float = Field(ge=0.0, le=1e6)
    horizon_m: float = Field(gt=0.5, le=50.0)
    spacing_m: float = Field(gt=0.01, le=2.0)
    min_path_m: float = Field(ge=0.0, le=20.0)
    gate_m: float = Field(gt=0.0, le=10.0)
    gate_curvature_1pm: float = Field(ge=0.0, le=2.0)
    reacquire_s: float = Field(gt=0.0, le=60.0)
    extrapolate_m: float = Field(ge=0.0, le=20.0)
    verge_stale_periods: float = Field(gt=0.0, le=300.0)
    verge_stop_s: float = Field(gt=0.0, le=60.0)
    verge_blind_m: float = Field(gt=0.0, le=50.0)
    skirt_blind_m: float = Field(gt=0.0, le=50.0)
    skirt_curve_driven_m: float = Field(gt=0.0, le=40.0)
    skirt_gate_curvature_1pm: float = Field(ge=0.0, le=2.0)
    skirt_verge_hidden_m: float = Field(ge=0.0, le=10.0)
    skirt_verge_span_m: float = Field(gt=0.0, le=20.0)
    skirt_hidden_blind_m: float = Field(gt=0.0, le=50.0)
    verge_inside_max_m: float = Field(ge=0.0, le=5.0)
    tight_speed_mps: float = Field(ge=0.0, le=5.0)
    tight_ramp_m: float = Field(gt=0.1, le=50.0)
    skirt_speed_mps: float = Field(gt=0.0, le=10.0)
    cruise_speed_mps: float = Field(gt=0.0, le=10.0)
    lateral_accel_mps2: float = Field(gt=0.0, le=10.0)
    decel_mps2: float = Field(gt=0.0, le=10.0)
    clearance_m: float = Field(ge=0.0, le=5.0)
    max_shift_left_m: float = Field(ge=0.0, le=10.0)
    max_shift_right_m: float = Field(ge=0.0, le=10.0)
    shift_step_m: float = Field(gt=0.0, le=2.0)
    ramp_m: float = Field(gt=0.1, le=50.0)
    ir_forget_s: float = Field(ge=0.0, le=120.0)
    sonar_clear_sweeps: int = Field(ge=1, le=100)
    sonar_clear_margin_m: float = Field(ge=0.0, le=5.0)
    sonar_clear_beam_frac: float = Field(ge=0.0, le=1.0)
    skirt_keep_ahead_m: float = Field(ge=0.0, le=20.0)
    reverse: bool
    reverse_after_s: float = Field(gt=0.0, le=600.0)
    reverse_trigger_m: float = Field(ge=0.0, le=5.0)
    reverse_m: float = Field(gt=0.0, le=10.0)
    reverse_speed_mps: float = Field(gt=0.0, le=1.0)
    reverse_margin_m: float = Field(ge=0.0, le=2.0)
    reverse_recent_s: float = Field(gt=0.0, le=3600.0)
    reverse_heading_max_rad: float = Field(ge=0.0, le=math.pi)
    reverse_max: int = Field(ge=0, le=100)
    reverse_reset_m: float = Field(ge=0.0, le=100.0)
    reverse_verge_age_s: float = Field(ge=0.0, le=600.0)
    obstacle_forget_behind_m: float = Field(ge=0.0, le=20.0)
    sonar_reflectors: bool
    sonar_max_range_m: float = Field(gt=0.0, le=20.0)
    grid_occupied_cv: float = Field(gt=-1.0, lt=1.0)
    grid_radius_m: float = Field(gt=0.0, le=50.0)
    grid_period_s: float = Field(ge=0.0, le=60.0)
    track_gate_m: float = Field(gt=0.0, le=5.0)
    track_alpha: float = Field(gt=0.0, le=1.0)
    track_forget_s: float = Field(gt=0.0, le=10.0)
    track_min_hits: int = Field(ge=2, le=100)
    track_min_speed_mps: float = Field(ge=0.0, le=10.0)
    track_predict_s: float = Field(ge=0.0, le=20.0)
    sonar_track_sensors: tuple[int, ...] = Field(max_length=16)
    sonar_track_window_s: float = Field(gt=0.0, le=5.0)
    sonar_track_min_sweeps: int = Field(ge=2, le=100)
    sonar_track_jump_m: float = Field(gt=0.0, le=5.0)
    sonar_track_margin_mps: float = Field(gt=0.0, le=5.0)
    sonar_track_hold_s: float = Field(ge=0.0, le=30.0)
    sonar_track_predict_s: float = Field(ge=0.0, le=20.0)
    sonar_track_max_speed_mps: float = Field(gt=0.0, le=10.0)
    mover_zone_hold_s: float = Field(ge=0.0, le=120.0)
    mover_zone_min_speed_mps: float = Field(ge=0.0, le=10.0)
    mover_zone_extend_m: float = Field(ge=0.0, le=10.0)
    escape_shift_m: float = Field(ge=0.0, le=5.0)
    from_truck_candidates: bool
    mover_yield: bool
    yield_clearance_m: float = Field(ge=0.0, le=5.0)
    yield_hold_m: float = Field(ge=0.0, le=50.0)
    mover_overlap_max: float = Field(ge=0.0, le=1.0)
    track_coast_s: float = Field(ge=0.0, le=10.0)
    track_trail_min_m: float = Field(ge=0.0, le=20.0)
    walker_echo_radius_m: float = Field(ge=0.0, le=2.0)
    walker_reid_m: float = Field(ge=0.0, le=5.0)
    walker_reid_s: float = Field(ge=0.0, le=120.0)
    gap_accept: bool
    gap_return_fraction: float = Field(ge=0.0, le=1.0)
    gap_accel_mps2: float = Field(gt=0.0, le=5.0)
    gap_speed_mps: float = Field(gt=0.0, le=5.0)
    gap_delay_s: float = Field(ge=0.0, le=5.0)
    gap_line_m: float = Field(gt=0.0, le=20.0)
    slow_band_m: float = Field(ge=0.0, le=10.0)
    slow_factor_min: float = Field(ge=0.0, le=1.0)

    @model_validator(mode="after")
    def _order(self) -> "PathConfig":
        if self.min_path_m >= self.horizon_m:
            raise ValueError(f"path.min_path_m = {self.min_path_m} must be < path.horizon_m = {self.horizon_m}")
        if self.track_coast_s > self.track_forget_s:
            raise ValueError(f"path.track_coast_s = {self.track_coast_s} must be <= path.track_forget_s = {self.track_forget_s} (a track is dropped then)")
        from forkpilot.guidance.health import period_s

        stale_s = self.verge_stale_periods * period_s("vision/verge")
        if self.verge_stop_s <= stale_s:
            raise ValueError(f"path.verge_stop_s = {self.verge_stop_s} must be > path.verge_stale_periods x the verge period = {stale_s:g} s")
        return self


class TrackingConfig(BaseModel):
    model_config = _STRICT
    period_s: float = Field(gt=0.0, le=1.0)
    preeminence: Literal["mission", "vision"]
    method: Literal["pure_pursuit", "stanley"]
    lookahead_min_m: float = Field(gt=0.05, le=20.0)
    lookahead_gain_s: float = Field(ge=0.0, le=10.0)
    stanley_gain: float = Field(gt=0.0, le=50.0)
    stanley_soft_mps: float = Field(gt=0.0, le=10.0)
    proposal_lifetime_s: float = Field(gt=0.0, le=10.0)
    path_timeout_s: float = Field(gt=0.0, le=10.0)
    min_speed_mps: float = Field(ge=0.0, le=2.0)
    path_slow_after_periods: float = Field(gt=0.0, le=100.0)
    reverse_steer_rad: float = Field(gt=0.0, le=1.0)
    reverse_lookahead_m: float = Field(gt=0.05, le=5.0)


class GuidanceConfig(BaseModel):
    model_config = _STRICT
    central: CentralConfig
    safety: SafetyConfig
    path: PathConfig
    tracking: TrackingConfig


LOADER = ConfigLoader(GuidanceConfig, "forkpilot.guidance", "guidance.yaml", "guidance config", "start from the shipped guidance.yaml")


# The room's loaders are the shared loader's own (``ConfigLoader`` is generic, so each returns a
# ``GuidanceConfig``): a mapping, the shipped text, the shipped defaults, a user's file (None: shipped).
config_from_dict = LOADER.from_dict
default_config_text = LOADER.default_text
default_config = LOADER.default
load_config = LOADER.load


def with_overrides(cfg: GuidanceConfig, **sections: dict) -> GuidanceConfig:
    """A copy of ``cfg`` with some fields of some sections replaced, validated again."""
    return LOADER.with_overrides(cfg, sections)


def resolve(config: "GuidanceConfig | str | Path | None" = None, overrides: dict | None = None) -> GuidanceConfig:
    """A node's configuration from what a graph file can carry: a file path (or nothing for the
    shipped defaults) plus ``{section: {field: value}}`` overrides, validated together."""
    cfg = config if isinstance(config, GuidanceConfig) else load_config(config)
    if overrides:
        if not isinstance(overrides, dict) or not all(isinstance(v, dict) for v in overrides.values()):
            raise ConfigError("guidance overrides must be a mapping {section: {field: value}}")
        cfg = with_overrides(cfg, **overrides)
    return cfg


def resolve_spec(spec=None):
    """The vehicle spec from a :class:`VehicleSpec`, a YAML path, or None (the paper's truck)."""
    from forkpilot.vehicle.spec import VehicleSpec, load_spec

    return spec if isinstance(spec, VehicleSpec) else load_spec(spec)
