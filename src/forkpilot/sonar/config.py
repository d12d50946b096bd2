"""The validated parameters of the ultrasonic module, loaded from ``sonar.yaml``.

Every tunable lives in that file; a bad value is refused with a :class:`~forkpilot.errors.ConfigError`
naming the key and the allowed range (same format as the vehicle spec).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from forkpilot.configkit import ConfigLoader

_STRICT = ConfigDict(extra="forbid", frozen=True)


class SonarSignalConfig(BaseModel):
    """Emission and reception model: BPSK of 13-chip codes on a carrier through the transducer's
    resonance (applied once at emission and once at reception)."""

    model_config = _STRICT
    fs_hz: float = Field(ge=10_000.0, le=10_000_000.0)
    carrier_hz: float = Field(ge=1_000.0, le=1_000_000.0)
    cycles_per_bit: int = Field(ge=1, le=64)
    codes: tuple[str, ...] = Field(min_length=1, max_length=16)
    bandpass_q: float = Field(gt=0.3, le=100.0)
    bandpass_passes: int = Field(ge=0, le=4)
    ringing_amplitude: float = Field(ge=0.0, le=1e6)
    ringing_decay_s: float = Field(gt=0.0, le=0.1)
    ringing_coupling: float = Field(ge=0.0, le=1.0)
    clip_level: float | None = Field(default=None, gt=0.0)
    noise_rms: float = Field(ge=0.0, le=1e6)
    emitter_slots: tuple[int, ...] = Field(min_length=1, max_length=4)
    emitter_delays_s: tuple[float, ...] = Field(min_length=1, max_length=4)

    @model_validator(mode="after")
    def _delays(self) -> "SonarSignalConfig":
        if len(self.emitter_delays_s) != len(self.emitter_slots):
            raise ValueError(f"signal.emitter_delays_s needs one delay per emitter slot ({len(self.emitter_slots)}), got {len(self.emitter_delays_s)}")
        if any(d < 0 or d > 0.05 for d in self.emitter_delays_s):
            raise ValueError(f"signal.emitter_delays_s = {list(self.emitter_delays_s)} must lie in 0..0.05 s")
        return self

    @field_validator("emitter_slots")
    @classmethod
    def _slots(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(s < 0 or s > 3 for s in v) or len(set(v)) != len(v):
            raise ValueError(f"signal.emitter_slots = {list(v)} must be distinct transducer slots in 0..3")
        return v

    @field_validator("codes")
    @classmethod
    def _codes(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        for i, c in enumerate(v):
            if not c or set(c) - {"+", "-"}:
                raise ValueError(f"signal.codes[{i}] = {c!r} must be a non-empty string of '+' and '-'")
        return v

    @model_validator(mode="after")
    def _nyquist(self) -> "SonarSignalConfig":
        if self.carrier_hz * 2.5 > self.fs_hz:
            raise ValueError(
                f"signal.carrier_hz = {self.carrier_hz} needs signal.fs_hz >= 2.5 × carrier (got fs {self.fs_hz})"
            )
        return self

    @classmethod
    def default(cls) -> "SonarSignalConfig":
        return default_config().signal


class ProcessingConfig(BaseModel):
    model_config = _STRICT
    max_echoes: int = Field(ge=1, le=64)
    cfar_window_s: float = Field(gt=0.0, le=0.1)
    cfar_guard_s: float = Field(ge=0.0, le=0.05)
    cfar_factor: float = Field(gt=1.0, le=100.0)
    min_snr_db: float = Field(ge=0.0, le=60.0)
    min_separation_s: float = Field(ge=0.0, le=0.05)
    blind_margin_s: float = Field(ge=0.0, le=0.05)
    leakage_margin: float = Field(ge=1.0, le=3.0)
    leakage_noise_sigmas: float = Field(ge=0.0, le=10.0)
    compression_margin: float = Field(ge=0.0, le=2.0)


class SensorConfig(BaseModel):
    model_config = _STRICT
    grouping_margin: float = Field(ge=1.0, le=10.0)
    max_angle_rad: float = Field(gt=0.0, le=1.5)


class HamConfig(BaseModel):
    model_config = _STRICT
    resolution_m: float = Field(ge=0.005, le=1.0)
    width_m: float = Field(gt=0.5, le=2000.0)
    height_m: float = Field(gt=0.5, le=2000.0)
    origin_x_m: float = Field(ge=-1e5, le=1e5)
    origin_y_m: float = Field(ge=-1e5, le=1e5)
    follow_truck: bool
    m_full: float = Field(gt=0.0, le=1.0)
    m_vacant: float = Field(gt=0.0, le=1.0)
    sigma_full_deg: float = Field(gt=0.0, le=90.0)
    sigma_wall_deg: float = Field(gt=0.0, le=90.0)
    sigma_vacant_deg: float = Field(gt=0.0, le=90.0)
    full_thickness_m: float = Field(gt=0.0, le=1.0)
    angles_deg: tuple[float, ...] = Field(min_length=1, max_length=64)
    heading_step_deg: float = Field(gt=0.05, le=15.0)
    unconfirmed_certainty: float = Field(gt=0.0, le=1.0)
    occupied_threshold: float = Field(ge=0.0, lt=1.0)

    @field_validator("angles_deg")
    @classmethod
    def _symmetric(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(b <= a for a, b in zip(v, v[1:])) or any(abs(a + b) > 1e-9 for a, b in zip(v, reversed(v))):
            raise ValueError(f"ham.angles_deg = {list(v)} must be increasing and symmetric about 0 (the octant symmetry mirrors them)")
        return v

    @field_validator("heading_step_deg")
    @classmethod
    def _step(cls, v: float) -> float:
        n = 45.0 / v
        if abs(n - round(n)) > 1e-9:
            raise ValueError(f"ham.heading_step_deg = {v} must divide 45° exactly")
        return v

    @model_validator(mode="after")
    def _size(self) -> "HamConfig":
        n = (self.width_m / self.resolution_m) * (self.height_m / self.resolution_m)
        if n > 4e7:
            raise ValueError(f"ham: {n:.0f} cells is too many (allowed <= 4e7: enlarge ham.resolution_m or shrink the grid)")
        return self


class NodeConfig(BaseModel):
    model_config = _STRICT
    period_s: float = Field(gt=0.0, le=10.0)
    grid_period_s: float = Field(gt=0.0, le=60.0)
    sector_edges_deg: tuple[float, ...] = Field(min_length=2, max_length=64)
    stop_distance_m: float = Field(ge=0.0, le=20.0)
    avoid_distance_m: float = Field(gt=0.0, le=50.0)
    avoid_speed_mps: float = Field(ge=0.0, le=10.0)
    max_curvature_1pm: float = Field(gt=0.0, le=10.0)
    proposal_ttl_s: float = Field(gt=0.0, le=10.0)
    odometry_timeout_s: float = Field(gt=0.0, le=60.0)

    @field_validator("sector_edges_deg")
    @classmethod
    def _edges(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(b <= a for a, b in zip(v, v[1:])):
            raise ValueError(f"node.sector_edges_deg = {list(v)} must be strictly increasing")
        return v


class SonarConfig(BaseModel):
    model_config = _STRICT
    signal: SonarSignalConfig
    processing: ProcessingConfig
    sensor: SensorConfig
    ham: HamConfig
    node: NodeConfig


LOADER = ConfigLoader(SonarConfig, "forkpilot.sonar", "sonar.yaml", "sonar config", "pass a YAML file like the shipped sonar.yaml")


# The room's loaders are the shared loader's own (``ConfigLoader`` is generic, so each returns a
# ``SonarConfig``): a mapping, the shipped text, the shipped defaults, a user's file (None: shipped).
config_from_dict = LOADER.from_dict
default_config_text = LOADER.default_text
default_config = LOADER.default
load_config = LOADER.load
