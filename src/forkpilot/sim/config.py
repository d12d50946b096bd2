"""The simulator's own parameters (``sim.yaml``): sensor rates, rendering, materials, sensor models.

Everything lives in the shipped YAML file; nothing has a hidden default in code. A bad value is
refused with a :class:`~forkpilot.errors.ConfigError` naming the key and the allowed range.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from forkpilot.configkit import ConfigLoader
from forkpilot.errors import ConfigError

_STRICT = ConfigDict(extra="forbid", frozen=True)
_RGB = tuple[float, float, float]


class Rates(BaseModel):
    model_config = _STRICT
    camera_hz: float = Field(gt=0.0, le=100.0)
    ir_hz: float = Field(gt=0.0, le=100.0)
    sonar_hz: float = Field(gt=0.0, le=100.0)
    camera: bool
    ir: bool
    sonar: bool


class WorldCfg(BaseModel):
    model_config = _STRICT
    offset_raster_m: float = Field(gt=0.01, le=2.0)
    shadow_raster_m: float = Field(gt=0.01, le=1.0)
    penumbra_m: float = Field(ge=0.0, le=2.0)
    margin_m: float = Field(ge=5.0, le=500.0)
    max_view_m: float = Field(gt=5.0, le=2000.0)
    texture_cell_m: float = Field(gt=0.001, le=0.5)
    albedo_raster_m: float = Field(gt=0.005, le=1.0)
    albedo_max_cells: int = Field(ge=10_000, le=200_000_000)
    occupancy_resolution_m: float = Field(gt=0.01, le=2.0)


class MaterialCfg(BaseModel):
    model_config = _STRICT
    rgb: _RGB
    ir: float = Field(ge=0.0, le=1.0)
    texture: float = Field(ge=0.0, le=1.0)


class ObjectCfg(BaseModel):
    model_config = _STRICT
    rgb: _RGB
    ir: float = Field(ge=0.0, le=1.0)


class CameraCfg(BaseModel):
    model_config = _STRICT
    exposure: Literal["auto", "fixed"]
    gain: float = Field(gt=0.0, le=1e5)
    target_mean: float = Field(gt=1.0, le=250.0)
    auto_rate: float = Field(gt=0.0, le=1.0)
    min_gain: float = Field(gt=0.0, le=1e5)
    max_gain: float = Field(gt=0.0, le=1e6)
    noise_std: float = Field(ge=0.0, le=50.0)
    shot_noise: float = Field(ge=0.0, le=5.0)
    k1: float = Field(ge=-1.0, le=1.0)
    k2: float = Field(ge=-1.0, le=1.0)
    render_from_row_fraction: float = Field(ge=0.0, le=0.9)


class IrCfg(BaseModel):
    model_config = _STRICT
    laser_peak: float = Field(gt=0.0, le=1e6)
    sheet_sigma_m: float = Field(gt=0.0, le=0.1)
    divergence_rad: float = Field(ge=0.0, le=0.1)
    min_sigma_px: float = Field(gt=0.1, le=10.0)
    speckle_looks: float = Field(ge=1.0, le=1e4)
    sun_gain: float = Field(ge=0.0, le=255.0)
    noise_std: float = Field(ge=0.0, le=50.0)
    background_scale: int = Field(ge=1, le=16)
    fan_samples: int = Field(ge=16, le=100000)
    max_range_m: float = Field(gt=0.5, le=100.0)


class SonarCfg(BaseModel):
    model_config = _STRICT
    absorption_db_per_m: float = Field(ge=0.0, le=20.0)
    reference_range_m: float = Field(gt=0.01, le=20.0)
    wall_reflectivity: float = Field(ge=0.0, le=1.0)
    edge_coefficient: float = Field(ge=0.0, le=1.0)
    cylinder_coefficient: float = Field(ge=0.0, le=1.0)
    min_reflector_height_m: float = Field(ge=0.0, le=5.0)
    duration_s: float = Field(gt=0.001, le=0.5)
    temperature_c: float = Field(ge=-40.0, le=60.0)
    max_paths: int = Field(ge=1, le=1000)


class TruckCfg(BaseModel):
    model_config = _STRICT
    slip_std: float = Field(ge=0.0, le=0.5)
    slip_tau_s: float = Field(gt=0.0, le=1000.0)
    collision_every: int = Field(ge=1, le=100)


class SimConfig(BaseModel):
    model_config = _STRICT
    rates: Rates
    world: WorldCfg
    materials: dict[str, MaterialCfg]
    objects: dict[str, ObjectCfg]
    camera: CameraCfg
    ir: IrCfg
    sonar: SonarCfg
    truck: TruckCfg


def _check_catalogues(cfg: SimConfig, source: str) -> None:
    """Every material a scenario can name, and every object kind, must have its parameters."""
    from forkpilot.sim.scenario import Material

    missing = [m for m in Material.__args__ if m not in cfg.materials]
    if missing:
        raise ConfigError(f"{source}: materials: missing {', '.join(missing)}")
    needed = ("box", "pallet", "vehicle", "wall", "building", "person", "post", "trunk", "canopy")
    missing = [m for m in needed if m not in cfg.objects]
    if missing:
        raise ConfigError(f"{source}: objects: missing {', '.join(missing)}")


LOADER = ConfigLoader(SimConfig, "forkpilot.sim", "sim.yaml", "sim config", "start from the shipped sim.yaml", check=_check_catalogues)


# The room's loaders are the shared loader's own (``ConfigLoader`` is generic, so each returns a
# ``SimConfig``): a mapping, the shipped text, the shipped defaults, a user's file (None: shipped).
config_from_dict = LOADER.from_dict
default_config_text = LOADER.default_text
default_config = LOADER.default
load_config = LOADER.load


def with_overrides(cfg: SimConfig, **sections: dict) -> SimConfig:
    """A copy of ``cfg`` with some keys of some sections replaced, validated again."""
    return LOADER.with_overrides(cfg, sections)
