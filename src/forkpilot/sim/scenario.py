"""Scenario files: the world the simulated truck drives in (YAML, validated, errors name the key).

A scenario gives the road (a centre-line of straights and arcs with a width, kerbs and verges), the
light (sun direction and irradiance, sky tint, clouds over time), the things that stand on or beside
the road (trees, buildings, walls, pallets, boxes, people, parked vehicles, moving or static) and
surface patches (worn asphalt, gravel, concrete). Objects may be placed in road coordinates
(``s_m`` along the centre-line, ``lateral_m`` left positive) or in world coordinates.

Built in: ``campus``, ``shadows``, ``obstacles``, ``narrow``, ``dusk`` (YAML files shipped in
``forkpilot/sim/scenarios``) and ``random:<seed>`` (generated, see :mod:`forkpilot.sim.generate`).
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from forkpilot.configkit import model_from_dict
from forkpilot.errors import ConfigError

_STRICT = ConfigDict(extra="forbid", frozen=True)

Material = Literal["asphalt", "asphalt_dark", "asphalt_worn", "grass", "grass_dry", "gravel", "concrete", "earth"]


class Segment(BaseModel):
    """A straight (``straight_m``) or an arc (``radius_m`` and ``angle_deg``, left positive)."""

    model_config = _STRICT
    straight_m: float | None = Field(default=None, gt=0.0, le=5000.0)
    radius_m: float | None = Field(default=None, ge=3.0, le=5000.0)
    angle_deg: float | None = Field(default=None, ge=-360.0, le=360.0)

    @model_validator(mode="after")
    def _one_kind(self) -> "Segment":
        arc = self.radius_m is not None or self.angle_deg is not None
        if (self.straight_m is not None) == arc:
            raise ValueError("a segment is either {straight_m} or {radius_m, angle_deg}")
        if arc and (self.radius_m is None or self.angle_deg is None or self.angle_deg == 0):
            raise ValueError("an arc needs radius_m and a non-zero angle_deg")
        return self

    @property
    def length_m(self) -> float:
        if self.straight_m is not None:
            return self.straight_m
        return self.radius_m * math.radians(abs(self.angle_deg))

    @property
    def curvature_1pm(self) -> float:
        if self.straight_m is not None:
            return 0.0
        return math.copysign(1.0 / self.radius_m, self.angle_deg)


class Kerb(BaseModel):
    model_config = _STRICT
    width_m: float = Field(default=0.15, gt=0.0, le=1.0)
    left: bool = True
    right: bool = True


class RoadSpec(BaseModel):
    model_config = _STRICT
    start_x_m: float = Field(default=0.0, ge=-1e4, le=1e4)
    start_y_m: float = Field(default=0.0, ge=-1e4, le=1e4)
    start_heading_deg: float = Field(default=0.0, ge=-360.0, le=360.0)
    width_m: float = Field(gt=2.0, le=20.0)
    closed: bool = False
    segments: tuple[Segment, ...] = Field(min_length=1, max_length=500)
    surface: Material = "asphalt"
    verge_left: Material = "grass"
    verge_right: Material = "grass"
    kerb: Kerb | None = None
    traffic: Literal["right", "left"] = "right"


class Sun(BaseModel):
    """Direction towards the sun (azimuth from world x counter-clockwise, elevation above the
    horizon), irradiance on a surface facing it (relative units) and its colour (linear RGB)."""

    model_config = _STRICT
    azimuth_deg: float = Field(ge=-360.0, le=360.0)
    elevation_deg: float = Field(gt=0.5, le=90.0)
    irradiance: float = Field(ge=0.0, le=10.0)
    colour: tuple[float, float, float] = (1.0, 0.95, 0.85)


class Sky(BaseModel):
    """Diffuse sky light on a horizontal surface (relative units) and its tint (linear RGB): the
    only light in a shadow."""

    model_config = _STRICT
    irradiance: float = Field(ge=0.0, le=10.0)
    colour: tuple[float, float, float] = (0.65, 0.8, 1.2)
    zenith_colour: tuple[float, float, float] = (0.35, 0.55, 1.0)
    horizon_colour: tuple[float, float, float] = (0.8, 0.85, 1.0)


class Clouds(BaseModel):
    """Clouds crossing the sun: the sun's irradiance is multiplied by 1 − cover·c(t), c in [0, 1]
    a smooth deterministic signal of period ~``period_s``."""

    model_config = _STRICT
    cover: float = Field(default=0.0, ge=0.0, le=1.0)
    period_s: float = Field(default=30.0, gt=0.5, le=3600.0)
    seed: int = Field(default=0, ge=0)


class Placement(BaseModel):
    """Where an object stands: world (``x_m``, ``y_m``) or road (``s_m``, ``lateral_m``)."""

    model_config = _STRICT
    x_m: float | None = Field(default=None, ge=-1e4, le=1e4)
    y_m: float | None = Field(default=None, ge=-1e4, le=1e4)
    s_m: float | None = Field(default=None, ge=-1e4, le=1e5)
    lateral_m: float | None = Field(default=None, ge=-200.0, le=200.0)

    @model_validator(mode="after")
    def _one_frame(self) -> "Placement":
        world = self.x_m is not None or self.y_m is not None
        road = self.s_m is not None or self.lateral_m is not None
        if world == road:
            raise ValueError("place an object with {x_m, y_m} or with {s_m, lateral_m}")
        if world and (self.x_m is None or self.y_m is None):
            raise ValueError("world placement needs both x_m and y_m")
        if road and (self.s_m is None or self.lateral_m is None):
            raise ValueError("road placement needs both s_m and lateral_m")
        return self


class Obstacle(BaseModel):
    """A solid thing: ``box``/``pallet``/``vehicle``/``wall``/``building`` are oriented boxes
    (length along ``yaw_deg``, relative to the road direction when placed in road coordinates),
    ``person`` and ``post`` are vertical cylinders (``radius_m``). ``waypoints`` (road or world
    placements) make it move back and forth along them at ``speed_mps``."""

    model_config = _STRICT
    kind: Literal["box", "pallet", "vehicle", "wall", "building", "person", "post"]
    at: Placement
    length_m: float = Field(default=1.0, gt=0.0, le=200.0)
    width_m: float = Field(default=1.0, gt=0.0, le=200.0)
    height_m: float = Field(default=1.0, gt=0.0, le=100.0)
    radius_m: float = Field(default=0.25, gt=0.0, le=10.0)
    yaw_deg: float = Field(default=0.0, ge=-360.0, le=360.0)
    colour: tuple[float, float, float] | None = None
    waypoints: tuple[Placement, ...] = ()
    speed_mps: float = Field(default=0.0, ge=0.0, le=10.0)


class Tree(BaseModel):
    model_config = _STRICT
    at: Placement
    trunk_radius_m: float = Field(default=0.15, gt=0.0, le=2.0)
    canopy_radius_m: float = Field(default=2.5, gt=0.0, le=20.0)
    canopy_height_m: float = Field(default=5.0, gt=0.0, le=50.0)


class TreeRow(BaseModel):
    """Trees every ``spacing_m`` along the road from ``s_from_m`` to ``s_to_m`` at ``lateral_m``."""

    model_config = _STRICT
    s_from_m: float = Field(ge=0.0, le=1e5)
    s_to_m: float = Field(ge=0.0, le=1e5)
    spacing_m: float = Field(gt=1.0, le=1000.0)
    lateral_m: float = Field(ge=-200.0, le=200.0)
    canopy_radius_m: float = Field(default=2.5, gt=0.0, le=20.0)
    canopy_height_m: float = Field(default=5.0, gt=0.0, le=50.0)
    trunk_radius_m: float = Field(default=0.15, gt=0.0, le=2.0)


class Patch(BaseModel):
    """A rectangle of another surface (worn asphalt, gravel, concrete, earth) in road coordinates."""

    model_config = _STRICT
    material: Material
    s_m: float = Field(ge=0.0, le=1e5)
    lateral_m: float = Field(ge=-200.0, le=200.0)
    length_m: float = Field(gt=0.0, le=1000.0)
    width_m: float = Field(gt=0.0, le=200.0)


class Start(BaseModel):
    """Where the truck starts: arc length on the lane centre and heading error."""

    model_config = _STRICT
    s_m: float = Field(default=0.0, ge=0.0, le=1e5)
    lateral_offset_m: float = Field(default=0.0, ge=-10.0, le=10.0)
    heading_error_deg: float = Field(default=0.0, ge=-90.0, le=90.0)


class Scenario(BaseModel):
    model_config = _STRICT
    name: str = Field(min_length=1)
    description: str = ""
    road: RoadSpec
    sun: Sun
    sky: Sky
    clouds: Clouds = Clouds()
    trees: tuple[Tree, ...] = ()
    tree_rows: tuple[TreeRow, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    patches: tuple[Patch, ...] = ()
    start: Start = Start()
    texture_seed: int = Field(default=0, ge=0)

    @model_validator(mode="after")
    def _loop_closes(self) -> "Scenario":
        if self.road.closed:
            from forkpilot.sim.road import Road

            road = Road.from_segments(
                self.road.start_x_m,
                self.road.start_y_m,
                math.radians(self.road.start_heading_deg),
                [(s.length_m, s.curvature_1pm) for s in self.road.segments],
                closed=False,
            )
            x, y, h = road.end_pose()
            gap = math.hypot(x - self.road.start_x_m, y - self.road.start_y_m)
            dh = abs(math.remainder(h - math.radians(self.road.start_heading_deg), 2 * math.pi))
            if gap > 0.5 or dh > math.radians(1.0):
                raise ValueError(
                    f"road.closed is true but the segments end {gap:.2f} m and {math.degrees(dh):.1f} deg away from the start "
                    "(allowed: <= 0.5 m and <= 1 deg)"
                )
        for seg in self.road.segments:
            if seg.radius_m is not None and seg.radius_m <= self.road.width_m / 2 + 0.5:
                raise ValueError(f"road.segments: radius_m = {seg.radius_m} must exceed road.width_m / 2 + 0.5 m")
        return self


BUILTIN = ("campus", "shadows", "obstacles", "narrow", "dusk")


def scenario_from_dict(data: object, source: str = "scenario") -> Scenario:
    return model_from_dict(Scenario, data, source)


def builtin_text(name: str) -> str:
    return resources.files("forkpilot.sim").joinpath("scenarios").joinpath(f"{name}.yaml").read_text()


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in name, ``random:<seed>``, or a path to a YAML file."""
    key = str(name_or_path)
    if key in BUILTIN:
        return scenario_from_dict(yaml.safe_load(builtin_text(key)), f"{key}.yaml")
    if key.startswith("random:"):
        seed_text = key.split(":", 1)[1]
        try:
            seed = int(seed_text)
        except ValueError:
            raise ConfigError(f"scenario {key!r}: the seed after 'random:' must be a non-negative integer") from None
        if seed < 0:
            raise ConfigError(f"scenario {key!r}: the seed after 'random:' must be a non-negative integer")
        from forkpilot.sim.generate import random_scenario

        return random_scenario(seed)
    p = Path(key)
    if not p.is_file():
        raise ConfigError(f"unknown scenario {key!r}: use one of {', '.join(BUILTIN)}, random:<seed>, or a YAML file path")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    return scenario_from_dict(data, str(p))
