"""A test-only kinematic world for the guidance cores: a verge polyline, a perfect verge "sensor"
(truck-frame lateral offset and heading at the vision node's look-ahead distances, computed from the
geometry), and the tricycle integrated exactly with the vehicle room's forward kinematics. It
checks path generation, tracking and the central unit together without the simulator."""

from __future__ import annotations

import math

import numpy as np

from forkpilot.bus import schema as s
from forkpilot.guidance.geometry import project_on_polyline, truck_from_world
from forkpilot.vehicle.kinematics import forward

MS = 1_000_000


def verge_estimate(t_ns: int, pose, verge_xy: np.ndarray, lookahead=(4.0, 6.0, 8.0), side="right", noise=None) -> s.VergeEstimate:
    p = truck_from_world(pose, verge_xy)
    lat, head, look = [], [], []
    for xq in lookahead:
        cross = np.nonzero((p[:-1, 0] - xq) * (p[1:, 0] - xq) <= 0)[0]
        if len(cross) == 0:
            continue
        i = cross[np.argmin(np.abs(p[cross, 1]))]
        a, b = p[i], p[i + 1]
        u = (xq - a[0]) / (b[0] - a[0]) if b[0] != a[0] else 0.0
        y = a[1] + u * (b[1] - a[1])
        if noise is not None:
            y += noise
        lat.append(float(y))
        head.append(float(math.atan2(b[1] - a[1], b[0] - a[0])))
        look.append(float(xq))
    return s.VergeEstimate(t_ns=t_ns, valid=bool(look), side=side, confidence=0.9 if look else 0.0, lookahead_m=tuple(look), lateral_m=tuple(lat), heading_rad=tuple(head))


def straight_verge(y_m: float, length_m: float = 200.0) -> np.ndarray:
    x = np.arange(-20.0, length_m, 0.5)
    return np.stack([x, np.full_like(x, y_m)], axis=1)


def circle_verge(radius_m: float, centre=(0.0, 0.0), start=-math.pi / 2, arc=2 * math.pi, step_m=0.2) -> np.ndarray:
    n = int(radius_m * arc / step_m)
    a = start + np.linspace(0.0, arc, n)
    return np.stack([centre[0] + radius_m * np.cos(a), centre[1] + radius_m * np.sin(a)], axis=1)


class Truck:
    """Exact arc integration of the tricycle model at 10 ms, commanded (φ, ω) applied at once
    except a steering rate limit."""

    def __init__(self, spec, x=0.0, y=0.0, th=0.0):
        self.spec = spec
        self.x, self.y, self.th = x, y, th
        self.steer = 0.0
        self.wheel = 0.0
        self.distance = 0.0

    def step(self, dt: float, steer_cmd: float, wheel_cmd: float) -> None:
        rate = self.spec.steering.max_rate_radps * dt
        self.steer += max(-rate, min(rate, steer_cmd - self.steer))
        self.wheel = wheel_cmd
        tw = forward(self.wheel, self.steer, self.spec.geometry.wheelbase_m, self.spec.geometry.wheel_radius_m)
        ds, dth = tw.speed_mps * dt, tw.yaw_rate_radps * dt
        if abs(dth) < 1e-9:
            self.x += ds * math.cos(self.th + dth / 2)
            self.y += ds * math.sin(self.th + dth / 2)
        else:
            r = ds / dth
            self.x += r * (math.sin(self.th + dth) - math.sin(self.th))
            self.y -= r * (math.cos(self.th + dth) - math.cos(self.th))
        self.th += dth
        self.distance += abs(ds)
        self.speed = tw.speed_mps
        self.yaw_rate = tw.yaw_rate_radps

    def odometry(self, t_ns: int) -> s.Odometry:
        return s.Odometry(
            t_ns=t_ns, pose=s.Pose2D(self.x, self.y, self.th), speed_mps=getattr(self, "speed", 0.0),
            yaw_rate_radps=getattr(self, "yaw_rate", 0.0), steer_rad=self.steer, distance_m=self.distance,
        )


def stripe_sees(spec, outline_truck: np.ndarray) -> bool:
    """Whether the laser stripe meets a tall object whose outline (truck frame) has this centroid:
    inside the fan (± its half angle from the emitter) and short of where the plane meets flat
    ground (beyond it the plane runs under the ground)."""
    laser = spec.sensors.laser
    cx, cy = outline_truck.mean(axis=0)
    reach = laser.z_m / math.tan(laser.pitch_rad)
    return 0.0 < cx - laser.x_m <= reach and abs(math.atan2(cy - laser.y_m, cx - laser.x_m)) <= laser.fan_half_angle_rad


def run_loop(spec, cfg, verge_xy, ref_xy, duration_s, start=(0.0, 0.0, 0.0), method=None, obstacles=(), side="right", speed=None, verge_drop_s=None, movers=(), overrides=None, statuses=None):
    """Path generation + tracking + central unit against the kinematic truck. ``obstacles``: list of
    (N, 2) world outlines given to path generation as IR virtual obstacles (truck frame, when
    within 5 m ahead). ``movers``: callables t_s -> (N, 2) world outline of a moving object, given
    as IR outlines when the stripe sees it (:func:`stripe_sees`). ``statuses``: a list that gets
    (t_s, path generation's status) after every path update. ``verge_drop_s`` = (t0, t1): no new verge message in that window (the vision
    node dead: a "latest" input keeps handing over its last message). Returns arrays of t, pose, cross-track from ``ref_xy`` and clearance."""
    from forkpilot.guidance.central import CentralUnitNode
    from forkpilot.guidance.path import PathGenerationNode
    from forkpilot.guidance.tracking import PathTrackingNode

    over = {"path": {"cruise_speed_mps": speed}} if speed else None
    if overrides:
        over = {**(over or {}), **{k: {**(over or {}).get(k, {}), **v} for k, v in overrides.items()}}
    gen = PathGenerationNode(spec, cfg, overrides=over, verge_side=side)
    trk = PathTrackingNode(spec, cfg, method=method)
    cu = CentralUnitNode(spec, cfg)
    truck = Truck(spec, *start)
    latest_path = latest_prop = last_verge = None
    cmd = None
    odo_queue = []
    rows = []
    dt_ns = 10 * MS
    for k in range(int(duration_s / 0.01)):
        t = k * dt_ns
        od = truck.odometry(t)
        odo_queue.append(od)
        if k % 10 == 0:
            pose = (truck.x, truck.y, truck.th)
            dropped = verge_drop_s is not None and verge_drop_s[0] <= t * 1e-9 < verge_drop_s[1]
            if not dropped or last_verge is None:
                last_verge = verge_estimate(t, pose, verge_xy, side=side)
            inputs = {"vision/verge": last_verge, "vehicle/odometry": odo_queue, "ir/obstacles": None, "sonar/grid": None}
            if obstacles or movers:
                polys = []
                for o in obstacles:
                    p = truck_from_world(pose, o)
                    if (p[:, 0] > 0).all() and (p[:, 0] < 5.0).any():
                        polys.append(s.Polygon(xs=tuple(p[:, 0]), ys=tuple(p[:, 1])))
                for m in movers:
                    p = truck_from_world(pose, m(t * 1e-9))
                    if stripe_sees(spec, p):
                        polys.append(s.Polygon(xs=tuple(p[:, 0]), ys=tuple(p[:, 1])))
                inputs["ir/obstacles"] = s.VirtualObstacles(t_ns=t, obstacles=tuple(polys))
            latest_path = gen.update(t, inputs)["guidance/path"]
            if statuses is not None:
                statuses.append((t * 1e-9, gen.last_status))
            odo_queue = []
        if k % 5 == 0:
            latest_prop = trk.update(t, {"guidance/path": latest_path, "vehicle/odometry": od})["guidance/proposal"]
        if k % 2 == 0:
            demand = s.SafetyDemand(t_ns=t, level="clear", speed_limit_mps=2.0)
            cmd = cu.update(t, {"guidance/proposal": latest_prop, "safety/demand": demand, "vehicle/odometry": od})["vehicle/actuator_command"]
        truck.step(0.01, cmd.steer_rad, cmd.wheel_radps)
        _, d, _, _ = project_on_polyline(ref_xy, (truck.x, truck.y))
        clr = math.inf
        if obstacles or movers:
            from shapely.geometry import Polygon

            c, sn = math.cos(truck.th), math.sin(truck.th)
            fp = [(truck.x + c * fx - sn * fy, truck.y + sn * fx + c * fy) for fx, fy in spec.geometry.footprint]
            body = Polygon(fp)
            clr = min(body.distance(Polygon(o)) for o in list(obstacles) + [m(t * 1e-9) for m in movers])
        rows.append((t * 1e-9, truck.x, truck.y, truck.th, d, truck.speed, clr))
    return np.array(rows), gen, cu
