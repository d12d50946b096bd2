"""The deploy room's parameters, in one validated file (``deploy.yaml`` ships the defaults).

Nothing here has a hidden default in code: every value comes from the YAML file, and a bad value
is refused with a :class:`~forkpilot.errors.ConfigError` naming the key and its allowed range.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path

import yaml
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from forkpilot.errors import ConfigError

_STRICT = ConfigDict(extra="forbid", frozen=True)


class CameraConfig(BaseModel):
    model_config = _STRICT
    period_s: float = Field(gt=0.0, le=10.0)
    max_consecutive_failures: int = Field(ge=1, le=1000)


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

    @model_validator(mode="after")
    def _distinct(self) -> "CanopenConfig":
        ids = (self.master_node_id, self.traction_node_id, self.steering_node_id)
        if len(set(ids)) != 3:
            raise ValueError(f"canopen: master_node_id, traction_node_id and steering_node_id must differ, got {ids}")
        if self.tpdo_timeout_s < self.sync_period_s:
            raise ValueError("canopen.tpdo_timeout_s must be >= canopen.sync_period_s (a TPDO arrives once per SYNC)")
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


def _format_error(exc: ValidationError, source: str) -> str:
    err = exc.errors()[0]
    key = ".".join(str(p) for p in err["loc"]) or "(top level)"
    ctx = err.get("ctx") or {}
    bounds = [f"{sym} {ctx[k]}" for k, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")) if k in ctx]
    allowed = f" (allowed: {' and '.join(bounds)})" if bounds else ""
    got = f", got {err['input']!r}" if "input" in err and not isinstance(err["input"], dict) else ""
    return f"{source}: {key}: {err['msg']}{allowed}{got}"


def config_from_dict(data: object, source: str = "deploy config") -> DeployConfig:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        return DeployConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_error(exc, source)) from None


def default_config_text() -> str:
    return resources.files("forkpilot.deploy").joinpath("deploy.yaml").read_text()


@lru_cache(maxsize=1)
def default_config() -> DeployConfig:
    return config_from_dict(yaml.safe_load(default_config_text()), "deploy.yaml")


def load_config(path: str | Path | None = None) -> DeployConfig:
    """Load and validate a deploy YAML file; ``None`` gives the shipped defaults."""
    if path is None:
        return default_config()
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"deploy config {p} not found (pass a YAML file like the shipped deploy.yaml)")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    return config_from_dict(data, str(p))
