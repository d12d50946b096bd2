"""Every message type of forkpilot, in one place (the paper's "network variables").

Each message is a frozen, typed :class:`msgspec.Struct` with a timestamp ``t_ns`` [ns, simulated or
sensor clock] and a validity flag ``valid``. Arrays travel as :class:`Array` (dtype, shape, raw bytes)
so a camera frame is one memcpy, not a JSON list. Frames: ``world`` (map, x east, y north, θ from x),
``truck`` (origin at P, the midpoint of the rear axle; x forward, y left, z up), ``camera`` (OpenCV:
x right, y down, z forward).

The encoding (version envelope, msgpack) lives in :mod:`forkpilot.bus.codec`; the topics in
:mod:`forkpilot.bus.registry`.
"""

from __future__ import annotations

from enum import IntEnum

import msgspec
import numpy as np

#: bump when any message changes incompatibly; decoders refuse other versions
SCHEMA_VERSION = 1

_NUMERIC_KINDS = frozenset("biufc")


class Array(msgspec.Struct, frozen=True):
    """An n-dimensional numeric array: dtype string (numpy, e.g. ``"<f4"``), shape, C-order bytes."""

    dtype: str
    shape: tuple[int, ...]
    data: bytes

    def __post_init__(self) -> None:
        # runs on construction and on decode: a corrupt payload is refused here, not deep in a node
        if any(d < 0 for d in self.shape):
            raise ValueError(f"array shape {self.shape} has a negative dimension")
        try:
            dt = np.dtype(self.dtype)
        except TypeError:
            raise ValueError(f"array dtype {self.dtype!r} is not a numpy dtype") from None
        if dt.kind not in _NUMERIC_KINDS or dt.hasobject:
            raise ValueError(f"array dtype {self.dtype!r} is not numeric")
        n = 1
        for d in self.shape:
            n *= d
        if n * dt.itemsize != len(self.data):
            raise ValueError(f"array of shape {self.shape} and dtype {self.dtype} needs {n * dt.itemsize} bytes, got {len(self.data)}")

    @classmethod
    def from_numpy(cls, a: np.ndarray) -> "Array":
        a = np.ascontiguousarray(a)
        return cls(dtype=a.dtype.str, shape=tuple(int(s) for s in a.shape), data=a.tobytes())

    def to_numpy(self) -> np.ndarray:
        """A read-only view of the bytes; raises ValueError when size and shape disagree."""
        dt = np.dtype(self.dtype)
        n = int(np.prod(self.shape)) if self.shape else 1
        if n * dt.itemsize != len(self.data):
            raise ValueError(f"array of shape {self.shape} and dtype {self.dtype} needs {n * dt.itemsize} bytes, got {len(self.data)}")
        return np.frombuffer(self.data, dtype=dt).reshape(self.shape)


class Message(msgspec.Struct, frozen=True, kw_only=True, tag=True):
    """Base of every message: timestamp [ns] and validity flag."""

    t_ns: int
    valid: bool = True


class Preeminence(IntEnum):
    """Pre-eminence of a command proposal at the central unit (paper §2 d): higher wins."""

    MISSION = 10
    VISION = 20
    ULTRASONIC = 30
    INFRARED = 40
    SAFETY = 50


class Pose2D(msgspec.Struct, frozen=True):
    x_m: float
    y_m: float
    theta_rad: float


# ---------------------------------------------------------------- sensors (drivers or simulator)


class CameraFrame(Message, frozen=True, kw_only=True):
    """A colour image. ``image``: uint8 array (height, width, 3), channel order given by ``encoding``."""

    image: Array
    encoding: str = "rgb8"
    camera: str = "camera"
    seq: int = 0


class LaserImage(Message, frozen=True, kw_only=True):
    """An image of the infrared camera behind its band-pass filter: uint8 (height, width)."""

    image: Array
    laser_on: bool = True
    seq: int = 0


class SonarSweep(Message, frozen=True, kw_only=True):
    """One sweep of the ultrasonic module: received waveforms, float16 or float32 (channels, samples), one channel
    per transducer (sensor-major: sensor s, transducer k -> channel 4 s + k), sampled at ``fs_hz``
    from ``t_ns`` (the emission instant). ``emitters`` lists the channels that emitted in this sweep.
    ``pose`` is the odometry pose at emission when the driver knows it."""

    waveforms: Array
    fs_hz: float
    emitters: tuple[int, ...] = ()
    temperature_c: float = 20.0
    pose: Pose2D | None = None
    seq: int = 0


class EncoderTicks(Message, frozen=True, kw_only=True):
    """Drive-wheel incremental encoder (cumulative count, wraps never in practice: int64) and the
    absolute steering encoder (signed count, 0 = straight ahead)."""

    drive_count: int
    steer_count: int
    seq: int = 0


# ---------------------------------------------------------------- vehicle


class WheelState(Message, frozen=True, kw_only=True):
    """What motor control measures: steering angle [rad] and drive-wheel angular speed [rad/s]."""

    steer_rad: float
    wheel_radps: float


class Odometry(Message, frozen=True, kw_only=True):
    """Dead-reckoning pose of P in the world frame, speeds, and the 3x3 pose covariance (x, y, θ),
    row-major."""

    pose: Pose2D
    speed_mps: float
    yaw_rate_radps: float
    steer_rad: float
    distance_m: float
    covariance: tuple[float, ...] = (0.0,) * 9


class ActuatorCommand(Message, frozen=True, kw_only=True):
    """The central unit's low-level command: steering angle [rad] and drive-wheel speed [rad/s].
    ``source`` names the proposal that won; ``limits`` the limits that fired."""

    steer_rad: float
    wheel_radps: float
    source: str = ""
    limits: tuple[str, ...] = ()


# ---------------------------------------------------------------- vision


class VergeEstimate(Message, frozen=True, kw_only=True):
    """The tracked road verge. Image model x = a·y² + b·y + c in the 320x240 working image;
    ground-plane summary in the truck frame at the look-ahead distances."""

    side: str  # "right" | "left"
    coeffs: tuple[float, float, float] = (0.0, 0.0, 0.0)  # a, b, c
    rows: tuple[int, int] = (120, 239)
    points: Array | None = None  # float32 (N, 2): x, y pixels of the verge points used
    confidence: float = 0.0
    lookahead_m: tuple[float, ...] = ()
    lateral_m: tuple[float, ...] = ()  # verge y in truck frame at each look-ahead [m], left positive
    heading_rad: tuple[float, ...] = ()  # verge direction relative to the truck's x axis
    reason: str | None = None  # why invalid / lost


# ---------------------------------------------------------------- ultrasonic


class Echo(msgspec.Struct, frozen=True):
    channel: int
    tof_s: float
    range_m: float
    amplitude: float
    emitter: int = -1  # emitting channel whose code this echo carries (-1: not known)


class Echoes(Message, frozen=True, kw_only=True):
    echoes: tuple[Echo, ...]
    pose: Pose2D | None = None
    seq: int = 0


class Reflector(msgspec.Struct, frozen=True):
    """One reading of a sensor of four transducers (paper Table 2): distances from the end points
    A and B, listening angles when obtained, and the reflector type when determined."""

    sensor: int
    r_a_m: float
    r_b_m: float
    theta_a_rad: float | None = None
    theta_b_rad: float | None = None
    kind: str = "unknown"  # "wall" | "edge" | "unknown"


class Reflectors(Message, frozen=True, kw_only=True):
    reflectors: tuple[Reflector, ...]
    pose: Pose2D | None = None  # odometry pose at emission
    seq: int = 0


class OccupancyGrid(Message, frozen=True, kw_only=True):
    """A world-frame grid of certainty values CV in [-1, 1] (negative vacant, positive full) as float32
    (rows = y, cols = x); cell (0, 0) has its corner at the origin."""

    origin_x_m: float
    origin_y_m: float
    resolution_m: float
    cells: Array


# ---------------------------------------------------------------- infrared


class Points3D(Message, frozen=True, kw_only=True):
    """3D points of the laser stripe, float32 (N, 3), in ``frame``."""

    points: Array
    frame: str = "truck"


class Polygon(msgspec.Struct, frozen=True):
    xs: tuple[float, ...]
    ys: tuple[float, ...]


class VirtualObstacles(Message, frozen=True, kw_only=True):
    """Obstacle outlines (convex) and their configuration-space growth, truck frame [m]; the free
    sectors within the safety distance."""

    obstacles: tuple[Polygon, ...]
    grown: tuple[Polygon, ...] = ()
    safety_distance_m: float = 0.0
    nearest_m: float = float("inf")
    # float32 (K, 4) per sector of bearings from the middle of the truck's front edge: start_rad,
    # end_rad, state (0 vacant, 1 obstructed within the safety distance), nearest obstacle [m]
    sectors: Array | None = None


# ---------------------------------------------------------------- guidance


class CommandProposal(Message, frozen=True, kw_only=True):
    """A node's proposal to the central unit: curvature [1/m, left positive] and speed [m/s], with its
    pre-eminence and expiry (absolute time [ns]); ``stop`` asks for a halt."""

    source: str
    preeminence: int
    curvature_1pm: float
    speed_mps: float
    expiry_ns: int
    stop: bool = False
    reason: str = ""


class SafetyDemand(Message, frozen=True, kw_only=True):
    """The safety node's demand: ``clear``, ``slow`` (cap speed at ``speed_limit_mps``), ``stop``
    (controlled stop, may resume) or ``estop`` (latched until reset)."""

    level: str
    speed_limit_mps: float
    reason: str = ""


class PathMsg(Message, frozen=True, kw_only=True):
    """A path to follow: points in ``frame`` [m] with a target speed per point [m/s]."""

    xs: tuple[float, ...]
    ys: tuple[float, ...]
    speeds_mps: tuple[float, ...] = ()
    frame: str = "world"
    reason: str = ""  # what path generation is doing: "road", "skirting ...", "blocked ...", "no free path", why none


class NodeStatus(Message, frozen=True, kw_only=True):
    node: str
    state: str  # "ok" | "degraded" | "fault"
    heartbeat: int
    detail: str = ""


class Clock(Message, frozen=True, kw_only=True):
    """The simulated clock, for processes paced by a simulator."""


class GroundTruth(Message, frozen=True, kw_only=True):
    """What only the simulator knows, for scoring."""

    pose: Pose2D
    speed_mps: float
    cross_track_m: float
    route_s_m: float
    collision: bool = False
    min_clearance_m: float = float("inf")


class BusProbe(Message, frozen=True, kw_only=True):
    """A bus measurement message (``forkpilot bus ping``, benchmarks): sequence number, the sender's
    monotonic send time [ns] and an opaque payload of the size under test."""

    seq: int
    sent_ns: int
    payload: bytes = b""


#: every message type, by its tag (the class name)
MESSAGE_TYPES: dict[str, type[Message]] = {
    cls.__name__: cls
    for cls in (
        CameraFrame,
        LaserImage,
        SonarSweep,
        EncoderTicks,
        WheelState,
        Odometry,
        ActuatorCommand,
        VergeEstimate,
        Echoes,
        Reflectors,
        OccupancyGrid,
        Points3D,
        VirtualObstacles,
        CommandProposal,
        SafetyDemand,
        PathMsg,
        NodeStatus,
        Clock,
        GroundTruth,
        BusProbe,
    )
}
