"""The deploy room's parameters, in one validated file (``deploy.yaml`` ships the defaults).

Nothing here has a hidden default in code: every value comes from the YAML file, and a bad value
is refused with a :class:`~forkpilot.errors.ConfigError` naming the key and its allowed range.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from forkpilot.configkit import ConfigLoader

_STRICT = ConfigDict(extra="forbid", frozen=True)


class CameraConfig(BaseModel):
    model_config = _STRICT
    period_s: float = Field(gt=0.0, le=10.0)
    max_consecutive_failures: int = Field(ge=1, le=1000)
    timestamps: Literal["capture", "bus"]
    max_clock_lag_s: float = Field(gt=0.0, le=60.0)


class CanopenConfig(BaseModel):
    model_config = _STRICT
    master_node_id: int = Field(ge=1, le=127)
    traction_node_id: int = Field(ge=1, le=127)
    steering_node_id: int = Field(ge=1, le=127)
    sync_period_s: float = Field(gt=0.0, le=1.0)
    heartbeat_period_s: float = Field(gt=0.0, le=10.0)
    heartbeat_timeout_s: float = Field(gt=0.0, le=30.0)
    tpdo_timeout_s: float = Field(gt=0.0, le=5.0)
    command_timeout_s: float = Field(gt=0.0, le=5.0)
    nmt_retry_s: float = Field(gt=0.0, le=60.0)
    steer_rate_tolerance: float = Field(ge=0.0, le=1.0)
    configure_drives: bool
    sdo_timeout_s: float = Field(gt=0.0, le=10.0)
    drive_heartbeat_period_s: float = Field(ge=0.001, le=65.535)
    drive_master_timeout_s: float = Field(ge=0.001, le=65.535)

    @model_validator(mode="after")
    def _distinct(self) -> "CanopenConfig":
        ids = (self.master_node_id, self.traction_node_id, self.steering_node_id)
        if len(set(ids)) != 3:
            raise ValueError(f"canopen: master_node_id, traction_node_id and steering_node_id must differ, got {ids}")
        if self.tpdo_timeout_s < self.sync_period_s:
            raise ValueError("canopen.tpdo_timeout_s must be >= canopen.sync_period_s (a TPDO arrives once per SYNC)")
        if self.drive_master_timeout_s <= self.heartbeat_period_s:
            raise ValueError("canopen.drive_master_timeout_s must be > canopen.heartbeat_period_s (the drive would quick-stop between two master heartbeats)")
        if self.heartbeat_timeout_s <= self.drive_heartbeat_period_s:
            raise ValueError("canopen.heartbeat_timeout_s must be > canopen.drive_heartbeat_period_s (the master would lose a drive between two of its heartbeats)")
        return self


class HealthConfig(BaseModel):
    model_config = _STRICT
    stale_periods: float = Field(gt=1.0, le=100.0)
    liveliness_prefix: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$")


class LaunchConfig(BaseModel):
    model_config = _STRICT
    restart: Literal["on-failure", "never"]
    restart_nodes: dict[str, Literal["on-failure", "never"]] = Field(default_factory=dict)
    max_restarts: int = Field(ge=0, le=100)
    restart_backoff_s: float = Field(ge=0.0, le=60.0)
    startup_timeout_s: float = Field(gt=0.0, le=600.0)

    def policy(self, node: str) -> str:
        return self.restart_nodes.get(node, self.restart)


class DeployConfig(BaseModel):
    model_config = _STRICT
    camera: CameraConfig
    canopen: CanopenConfig
    health: HealthConfig
    launch: LaunchConfig


LOADER = ConfigLoader(DeployConfig, "forkpilot.deploy", "deploy.yaml", "deploy config", "pass a YAML file like the shipped deploy.yaml")


# The room's loaders are the shared loader's own (``ConfigLoader`` is generic, so each returns a
# ``DeployConfig``): a mapping, the shipped text, the shipped defaults, a user's file (None: shipped).
config_from_dict = LOADER.from_dict
default_config_text = LOADER.default_text
default_config = LOADER.default
load_config = LOADER.load
