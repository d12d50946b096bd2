"""The vision room's validated configuration (``vision.yaml`` shipped in the package).

Every tunable of the pipeline, the tracker and the node lives in that file; a bad value is refused
with a :class:`~forkpilot.errors.ConfigError` naming the key and its allowed range.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from forkpilot.errors import ConfigError

_STRICT = ConfigDict(extra="forbid", frozen=True)

#: features a method may use, each a window statistic in [0, ~2]
FEATURES = ("r", "g", "b", "p", "rn", "gn", "std", "grad")


class MethodConfig(BaseModel):
    model_config = _STRICT
    features: tuple[str, ...] = Field(min_length=1, max_length=len(FEATURES))
    classifier: Literal["linear", "quadratic"]
    self_train_iters: int = Field(ge=0, le=10)
    refine_subwindow: bool
    fill_holes: bool
    edge_snap_px: int = Field(ge=0, le=100)
    edge_snap_rel: float = Field(gt=0.0, le=1.0)
    prior_weight: float = Field(ge=0.0, le=1.0)
    adapt_gate: float = Field(ge=0.0, le=1e6)
    straight_weight: float = Field(default=0.0, ge=0.0, le=1e6)
    rival_prior: bool = False
    min_lean: float = Field(default=0.0, ge=0.0, le=20.0)
    beyond_border: bool = False
    adapt_clear_px: float = Field(default=0.0, ge=0.0, le=320.0)
    paint_open_px: int = Field(default=0, ge=0, le=31)
    paint_min_contrast: float = Field(default=60.0, ge=0.0, le=765.0)
    forgetting: float | None = Field(default=None, gt=0.0, le=1.0)  # None: tracker.forgetting

    @field_validator("features")
    @classmethod
    def _known(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        for f in v:
            if f not in FEATURES:
                raise ValueError(f"unknown feature {f!r}; choose from {', '.join(FEATURES)}")
        if len(set(v)) != len(v):
            raise ValueError("features must not repeat")
        return v


class ClassifierConfig(BaseModel):
    model_config = _STRICT
    regularisation: float = Field(gt=0.0, le=1.0)
    adapt_rate: float = Field(gt=0.0, le=1.0)
    min_samples: int = Field(ge=2, le=200)


class PriorConfig(BaseModel):
    model_config = _STRICT
    rows: int = Field(ge=1, le=12)
    centre_fraction: float = Field(gt=0.0, le=1.0)
    nonroad_fraction: float = Field(gt=0.0, lt=1.0)
    agree_chi2: float = Field(gt=0.0, le=1e6)


class TrackerConfig(BaseModel):
    model_config = _STRICT
    forgetting: float = Field(gt=0.0, le=1.0)
    initial_variance: tuple[float, float, float]
    margin_px: float = Field(gt=0.0, le=320.0)
    min_points: int = Field(ge=3, le=12)
    max_rms_px: float = Field(gt=0.0, le=320.0)
    inlier_px: float = Field(gt=0.0, le=320.0)
    max_abs_curvature: float = Field(gt=0.0, le=1.0)
    max_outside_px: float = Field(ge=0.0, le=2000.0)
    min_contrast: float = Field(ge=0.0, le=100.0)
    coast_frames: int = Field(ge=0, le=100)
    beyond_border_rows: int = Field(default=3, ge=1, le=12)
    beyond_border_frames: int = Field(default=600, ge=0, le=100000)

    @field_validator("initial_variance")
    @classmethod
    def _positive(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(not (0.0 < x <= 1e12) for x in v):
            raise ValueError("every entry must be in (0, 1e12]")
        return v


class NodeConfig(BaseModel):
    model_config = _STRICT
    side: Literal["right", "left"]
    method: Literal["paper", "enhanced"]
    lookahead_m: tuple[float, ...] = Field(min_length=1, max_length=8)
    offset_m: float = Field(ge=0.0, le=20.0)
    pursuit_lookahead_m: float = Field(gt=0.5, le=50.0)
    speed_mps: float = Field(ge=0.0, le=10.0)
    min_speed_mps: float = Field(ge=0.0, le=10.0)
    expiry_s: float = Field(gt=0.0, le=10.0)
    stale_s: float = Field(gt=0.0, le=10.0)
    max_curvature_1pm: float = Field(gt=0.0, le=10.0)
    beyond_border: bool | None = None  # None: the method's own setting

    @field_validator("lookahead_m")
    @classmethod
    def _lookahead(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(not (0.5 <= x <= 100.0) for x in v):
            raise ValueError("every look-ahead must be in [0.5, 100] m")
        return v


class RoadCheckConfig(BaseModel):
    """The node's road-edge check (:mod:`forkpilot.vision.roadcheck`)."""

    model_config = _STRICT
    enabled: bool = True
    clearance_m: float = Field(default=0.55, ge=0.0, le=5.0)
    clearance_at_m: float = Field(default=4.0, ge=0.5, le=50.0)
    min_road_width_m: float = Field(default=3.0, ge=0.0, le=20.0)
    width_rows: int = Field(default=3, ge=1, le=12)
    memory_m: float = Field(default=0.0, ge=0.0, le=200.0)
    memory_frames: int = Field(default=300, ge=1, le=5000)
    memory_tol_m: float = Field(default=0.5, gt=0.0, le=10.0)
    reacquire_tol_m: float = Field(default=1.0, gt=0.0, le=10.0)
    reacquire_inward_m: float = Field(default=1.0, gt=0.0, le=20.0)
    reacquire_points: int = Field(default=3, ge=1, le=12)


class MotionConfig(BaseModel):
    """The held prediction moved with the truck's odometry (``VisionNode``)."""

    model_config = _STRICT
    enabled: bool = True
    max_step_m: float = Field(default=1.0, gt=0.0, le=10.0)


class VisionConfig(BaseModel):
    model_config = _STRICT
    methods: dict[Literal["paper", "enhanced"], MethodConfig]
    classifier: ClassifierConfig
    prior: PriorConfig
    tracker: TrackerConfig
    node: NodeConfig
    road_check: RoadCheckConfig = RoadCheckConfig()
    motion: MotionConfig = MotionConfig()

    @field_validator("methods")
    @classmethod
    def _both(cls, v: dict) -> dict:
        missing = {"paper", "enhanced"} - set(v)
        if missing:
            raise ValueError(f"missing method(s): {', '.join(sorted(missing))}")
        return v

    def method(self, name: str) -> MethodConfig:
        if name not in self.methods:
            raise ConfigError(f"unknown vision method {name!r}; choose from {', '.join(self.methods)}")
        return self.methods[name]  # type: ignore[index]


def _format(exc: ValidationError) -> str:
    e = exc.errors()[0]
    key = ".".join(str(p) for p in e["loc"]) or "<root>"
    return f"vision config: {key}: {e['msg']}"


def parse_config(data: object) -> VisionConfig:
    try:
        return VisionConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format(exc)) from None


def load_config(path: str | Path) -> VisionConfig:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read vision config {p}: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"vision config {p} is not valid YAML: {exc}") from None
    return parse_config(data)


@lru_cache(maxsize=1)
def default_config() -> VisionConfig:
    text = resources.files("forkpilot.vision").joinpath("vision.yaml").read_text()
    return parse_config(yaml.safe_load(text))
