"""The simulator as a bus node: it consumes the drive command and publishes what real drivers
would (encoders, wheel state, camera, laser-stripe camera, sonar sweeps) plus ground truth.

Timing: the node runs every 10 ms. Each update advances the truck from the previous update's time
to ``t_ns`` under the latest drive command, then publishes encoder ticks, wheel state, truth and
the clock; each camera and the sonar publish when their period has elapsed (first frames at
staggered phases, 0 / 30 / 60 ms, so one update never carries all three). A missing, invalid or
non-finite drive command means the drives are told to stop (the truck coasts down under its speed
loop). Every frame carries the time of its exposure; the sonar sweep also carries the true pose at
emission (``pose``; drivers that know odometry would fill it in — the sonar node records its own).
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.sim.config import SimConfig, default_config
from forkpilot.sim.scenario import Scenario, load_scenario
from forkpilot.sim.truck import CollisionChecker, TruckModel
from forkpilot.sim.world import World
from forkpilot.vehicle.spec import VehicleSpec, default_spec


def to_float16(a: np.ndarray) -> np.ndarray:
    """``a.astype(np.float16)``, bit for bit (IEEE round to nearest even), through OpenCV's
    vectorised half-float conversion: numpy's cast costs ~1.8 ms for a 20 x 16000 sweep, a tenth
    of the simulator's budget per simulated second; OpenCV's ~0.15 ms."""
    import cv2

    a = np.ascontiguousarray(a, np.float32)
    if a.ndim == 2 and a.shape[1] >= 8:  # OpenCV reads tiny arrays as scalars
        out = cv2.multiply(a, 1.0, dtype=cv2.CV_16F)
        if out.shape == a.shape:
            return out
    with np.errstate(over="ignore"):  # beyond 65504: inf, as OpenCV gives
        return a.astype(np.float16)


def start_pose(world: World) -> s.Pose2D:
    st = world.scenario.start
    x, y, h = world.lane.point_at(st.s_m, st.lateral_offset_m)
    return s.Pose2D(x, y, h + math.radians(st.heading_error_deg))


class SimulatorNode(NodeCore):
    name = "simulator"
    period_s = 0.01
    inputs = {"vehicle/drive_command": "latest"}
    outputs = (
        "sensors/encoders",
        "vehicle/wheel_state",
        "sensors/camera",
        "sensors/laser",
        "sensors/sonar",
        "sim/truth",
        "sim/clock",
    )

    def __init__(
        self,
        scenario: Scenario | str = "campus",
        spec: VehicleSpec | str | None = None,
        seed: int | None = 0,
        rng: np.random.Generator | None = None,
        config: SimConfig | str | None = None,
        world: World | None = None,
        pose: s.Pose2D | None = None,
        sensors: list[str] | tuple[str, ...] | None = None,
        rates: dict | None = None,
        whole_frames: bool = False,
    ):
        """``scenario``: a Scenario, a built-in name, ``random:<seed>`` or a YAML path; ``spec`` and
        ``config``: objects or YAML paths (default: the paper's truck, the shipped sim.yaml);
        ``sensors``: which of camera / ir / sonar to run (default: those enabled in the config);
        ``rates``: overrides of the config's ``rates`` section, e.g. ``{"camera_hz": 5}``;
        ``whole_frames``: publish whole camera frames whatever ``camera.render_from_row_fraction``
        says (for a log that people look at: the rows the road tracker reads are the same bytes
        either way). Plain values, so a graph file can set them as node params."""
        from forkpilot.errors import ConfigError
        from forkpilot.sim.config import load_config, with_overrides
        from forkpilot.vehicle.spec import load_spec

        self.spec = load_spec(spec) if isinstance(spec, str) else (spec or default_spec())
        cfg = load_config(config) if isinstance(config, str) else (config or default_config())
        over = dict(rates or {})
        if sensors is not None:
            unknown = [x for x in sensors if x not in ("camera", "ir", "sonar")]
            if unknown:
                raise ConfigError(f"simulator sensors: unknown sensor {unknown[0]!r} (choose from camera, ir, sonar)")
            over.update({k: k in sensors for k in ("camera", "ir", "sonar")})
        self.config = with_overrides(cfg, rates=over) if over else cfg
        if world is None:
            sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
            world = World(sc, self.config)
        self.world = world
        self.rng = rng if rng is not None else np.random.default_rng(seed)
        self.truck = TruckModel(self.spec, self.config.truck, pose or start_pose(world), self.rng)
        self.collisions = CollisionChecker(world)
        from forkpilot.sim.road import RoadTracker

        self.lane_tracker = RoadTracker(world.lane)
        rates = self.config.rates
        self._sensors = []  # (name, period_ns, next_ns)
        from forkpilot.sim.camera import ColourCamera
        from forkpilot.sim.ir import IrCamera
        from forkpilot.sim.ultrasonic import SweepSynthesizer

        if rates.camera or rates.ir:
            world.albedo_maps  # bake the maps now, not in the first frame
        # the frames on the bus: only the rows from render_from_row_fraction on (the road
        # tracker's active zone by default), see sim.yaml
        from_row = 0.0 if whole_frames else self.config.camera.render_from_row_fraction
        self.camera = ColourCamera(world, self.spec.sensors.camera, self.spec, from_row) if rates.camera else None
        self.ir = IrCamera(world, self.spec) if rates.ir else None
        self.sonar = None
        if rates.sonar:
            from forkpilot.sonar import signal as sig

            self.n_channels = len(sig.transducer_poses(self.spec))
            self.sonar = SweepSynthesizer(self.n_channels, self.config.sonar.duration_s)
            self.sonar_fs = self.sonar.cfg.fs_hz
            self.sonar_emitters = tuple(sig.emitter_channels(self.n_channels, self.sonar.cfg))
        # noise banks drawn now, in a fixed order, so the running loop never pays for them
        for sensor in (self.camera, self.ir, self.sonar):
            if sensor is not None:
                sensor.prime_noise(self.rng)
        self._periods = {
            "camera": int(round(1e9 / rates.camera_hz)),
            "ir": int(round(1e9 / rates.ir_hz)),
            "sonar": int(round(1e9 / rates.sonar_hz)),
        }
        self._phase = {"camera": 0, "ir": 30_000_000, "sonar": 60_000_000}
        self._next: dict[str, int] = {}
        self._t0: int | None = None
        self._last: int | None = None
        self._seq = {"camera": 0, "ir": 0, "sonar": 0, "enc": 0}
        self.collided = False
        self.min_clearance_m = math.inf
        self._step = 0
        self._clear = (False, math.inf)

    # ------------------------------------------------------------------ truth

    def truth(self, t_ns: int) -> s.GroundTruth:
        st = self.truck.state
        route_s, lat = self.lane_tracker.project(st.x_m, st.y_m)
        collision, clearance = self._clear
        return s.GroundTruth(
            t_ns=t_ns,
            pose=st.pose,
            speed_mps=self.truck.speed_mps(),
            cross_track_m=lat,
            route_s_m=route_s,
            collision=collision,
            min_clearance_m=clearance,
        )

    # ------------------------------------------------------------------ update

    def update(self, t_ns: int, inputs) -> dict:
        cmd = inputs.get("vehicle/drive_command") if inputs else None
        if self._t0 is None:
            self._t0 = self._last = t_ns
            for k in self._periods:
                self._next[k] = t_ns + self._phase[k]
            if self.camera is not None:
                self.camera.settle_exposure(self.truck.state.pose, 0.0)
        dt = (t_ns - self._last) * 1e-9
        self._last = t_ns
        steer, wheel = self.truck.state.steer_ref_rad, 0.0
        if cmd is not None and getattr(cmd, "valid", False) and math.isfinite(cmd.steer_rad) and math.isfinite(cmd.wheel_radps):
            steer, wheel = cmd.steer_rad, cmd.wheel_radps
        self.truck.step(dt, steer, wheel)
        t_s = (t_ns - self._t0) * 1e-9
        self._step += 1
        if self._step % self.config.truck.collision_every == 0 or self._step == 1:
            self._clear = self.collisions.check(self.truck.footprint_world(), t_s)
            self.collided = self.collided or self._clear[0]
            self.min_clearance_m = min(self.min_clearance_m, self._clear[1])
        st = self.truck.state
        drive, steer_count = self.truck.encoder_counts()
        self._seq["enc"] += 1
        out: dict = {
            "sensors/encoders": s.EncoderTicks(t_ns=t_ns, drive_count=drive, steer_count=steer_count, seq=self._seq["enc"]),
            "vehicle/wheel_state": s.WheelState(t_ns=t_ns, steer_rad=st.steer_rad, wheel_radps=st.wheel_radps),
            "sim/truth": self.truth(t_ns),
            "sim/clock": s.Clock(t_ns=t_ns),
        }
        pose = st.pose
        if self.camera is not None and t_ns >= self._next["camera"]:
            self._next["camera"] += self._periods["camera"]
            img = self.camera.render(pose, t_s, self.rng)
            self._seq["camera"] += 1
            out["sensors/camera"] = s.CameraFrame(t_ns=t_ns, image=s.Array.from_numpy(img), encoding="rgb8", seq=self._seq["camera"])
        if self.ir is not None and t_ns >= self._next["ir"]:
            self._next["ir"] += self._periods["ir"]
            img = self.ir.render(pose, t_s, self.rng)
            self._seq["ir"] += 1
            out["sensors/laser"] = s.LaserImage(t_ns=t_ns, image=s.Array.from_numpy(img), laser_on=True, seq=self._seq["ir"])
        if self.sonar is not None and t_ns >= self._next["sonar"]:
            self._next["sonar"] += self._periods["sonar"]
            from forkpilot.sim.ultrasonic import sonar_arrivals

            arr = sonar_arrivals(self.world, pose, t_s, self.spec, self.sonar.cfg)
            wf = self.sonar.synthesize(arr, self.rng)
            self._seq["sonar"] += 1
            out["sensors/sonar"] = s.SonarSweep(
                t_ns=t_ns,
                # float16 carries ~11 bits of mantissa, more than a sonar ADC's 12-bit counts give,
                # and halves the bus and log traffic (a sweep is 20 x 16000 samples at 10 Hz)
                waveforms=s.Array.from_numpy(to_float16(wf)),
                fs_hz=self.sonar_fs,
                emitters=self.sonar_emitters,
                temperature_c=self.config.sonar.temperature_c,
                pose=pose,
                seq=self._seq["sonar"],
            )
        return out
