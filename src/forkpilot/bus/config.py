"""The bus room's parameters: one YAML file shipped in the package (``bus.yaml``), validated here.

Every tunable of the bus, recorder, replay and ping lives in it; code takes its defaults from
:func:`bus_config` and never hides a number of its own. A bad value is refused with a
:class:`~forkpilot.errors.ConfigError` naming the key and the allowed range."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from forkpilot.configkit import ConfigLoader

_STRICT = ConfigDict(extra="forbid")


class ZenohParams(BaseModel):
    model_config = _STRICT
    listen_host: str = Field(min_length=1)
    reliable: bool
    block_when_congested: bool
    malloc_mmap_threshold_bytes: int = Field(ge=1 << 17, le=1 << 30)
    malloc_trim_threshold_bytes: int = Field(ge=1 << 17, le=1 << 34)


class RecorderParams(BaseModel):
    model_config = _STRICT
    chunk_size_bytes: int = Field(ge=1 << 10, le=1 << 30)
    compression: Literal["zstd", "lz4", "none"]
    foxglove: bool


class ReplayParams(BaseModel):
    model_config = _STRICT
    abs_tol: float = Field(ge=0.0, le=1e6)
    rel_tol: float = Field(ge=0.0, le=1.0)
    max_reported: int = Field(ge=0, le=100000)


class PingParams(BaseModel):
    model_config = _STRICT
    roundtrip_timeout_s: float = Field(gt=0.0, le=60.0)
    ready_timeout_s: float = Field(gt=0.0, le=300.0)
    burst_timeout_s: float = Field(gt=0.0, le=3600.0)
    startup_timeout_s: float = Field(gt=0.0, le=300.0)


class BusConfig(BaseModel):
    model_config = _STRICT
    zenoh: ZenohParams
    recorder: RecorderParams
    replay: ReplayParams
    ping: PingParams


LOADER = ConfigLoader(BusConfig, "forkpilot.bus", "bus.yaml", "bus config")


def config_from_dict(data: object, source: str = "bus config") -> BusConfig:
    return LOADER.from_dict(data, source)


def load_bus_config(path: str | Path | None = None) -> BusConfig:
    """The shipped ``bus.yaml`` (``path=None``) or another file of the same shape."""
    return LOADER.load(path)


def bus_config() -> BusConfig:
    return LOADER.default()
