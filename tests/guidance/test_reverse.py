"""The bounded reverse manoeuvre: a truck held for good before an obstacle backs along its own
track, then skirts (path generation's ``reverse_check``, the tracker's reverse proposal, the safety
node's field of a truck moving backwards)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forkpilot.bus import schema as s
from forkpilot.guidance.config import default_config
from forkpilot.guidance.path import PathGenerationNode
from forkpilot.guidance.safety import SafetyNode
from forkpilot.guidance.tracking import PathTrackingNode
from forkpilot.vehicle.spec import default_spec

from guidance_harness import MS, straight_verge, verge_estimate

SPEC = default_spec()
CFG = default_config()
G = SPEC.geometry


def box(cx: float, cy: float, side_m: float = 0.6) -> np.ndarray:
    h = side_m / 2.0
    return np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])


def odo(t_ns: int, x: float, y: float = 0.0, th: float = 0.0, v: float = 0.0, dist: float = 0.0, steer: float = 0.0) -> s.Odometry:
    return s.Odometry(t_ns=t_ns, pose=s.Pose2D(x, y, th), speed_mps=v, yaw_rate_radps=0.0, steer_rad=steer, distance_m=dist)


def drive_then_stand(gen: PathGenerationNode, box_xy: np.ndarray, drive_m: float, stand_s: float, extra=None, lost_from_m: float | None = None) -> list[s.PathMsg]:
    """Drive the planner's inputs along y = 0 at 1 m/s from x = −drive_m to 0 (odometry every
    10 ms, a verge every 0.1 s, the box's outline as the stripe's while it is within 5 m), then
    stand at x = 0 for ``stand_s``. ``extra(gen, t_ns)`` runs before each update while standing.
    From x = ``lost_from_m`` on, the vision node reports the verge lost (invalid)."""
    verge = straight_verge(-1.5)
    outs = []
    t = 0
    steps = int(round(drive_m / 0.1))
    for k in range(steps + int(stand_s / 0.1) + 1):
        x = -drive_m + min(k, steps) * 0.1
        moving = k < steps
        odos = [odo(t + j * 10 * MS, x - (0.1 - 0.01 * (j + 1)) * moving, v=1.0 if moving else 0.0, dist=x + drive_m - (0.1 - 0.01 * (j + 1)) * moving) for j in range(10)]
        p = box_xy - [x, 0.0]
        ir = s.VirtualObstacles(t_ns=t, obstacles=(s.Polygon(xs=tuple(p[:, 0]), ys=tuple(p[:, 1])),) if p[:, 0].min() < 5.0 else ())
        if not moving and extra is not None:
            extra(gen, t)
        ve = verge_estimate(t, (x, 0.0, 0.0), verge)
        if lost_from_m is not None and x >= lost_from_m:
            ve = s.VergeEstimate(t_ns=t, valid=False, side=ve.side, reason="verge lost: too few verge points (0 < 3)")
        outs.append(gen.update(t, {"vision/verge": ve, "vehicle/odometry": odos, "ir/obstacles": ir, "sonar/grid": None, "sonar/reflectors": [], "sonar/echoes": []})["guidance/path"])
        t += 100 * MS
    return outs


# the box's near face 0.4 m ahead of the front edge, across the truck's right half
BOX = box(G.front_m + 0.4 + 0.3, -0.3)


def test_a_truck_held_before_a_box_backs_along_its_own_track():
    """Standing for ``reverse_after_s`` 0.4 m before the box: the path becomes the way back, which
    is the driven track (y = 0, x from 0 to −reverse_m: closed form), with the speed profile
    min(v_rev, √(2·a·(L − u))) along it; with the manoeuvre off, the truck never reverses."""
    p = CFG.path
    gen = PathGenerationNode(SPEC, CFG)
    outs = drive_then_stand(gen, BOX, drive_m=4.0, stand_s=p.reverse_after_s + 0.5)
    rev = [o for o in outs if o.reason.startswith("reversing")]
    assert rev and gen.reversals == 1
    first = outs.index(rev[0])
    stand_k = int(round(4.0 / 0.1))
    assert (first - stand_k) * 0.1 == pytest.approx(p.reverse_after_s, abs=0.11)  # not before it has stood that long
    xy = np.stack([rev[0].xs, rev[0].ys], axis=1)
    assert np.abs(xy[:, 1]).max() < 1e-9 and xy[0, 0] == pytest.approx(0.0, abs=1e-9)
    assert xy[-1, 0] == pytest.approx(-p.reverse_m, abs=1e-9) and (np.diff(xy[:, 0]) < 0).all()
    u = -xy[:, 0]
    expected = np.minimum(p.reverse_speed_mps, np.sqrt(2.0 * p.decel_mps2 * np.maximum(p.reverse_m - u, 0.0)))
    assert np.allclose(rev[0].speeds_mps, expected, atol=1e-9)

    control = PathGenerationNode(SPEC, CFG, overrides={"path": {"reverse": False}})
    outs = drive_then_stand(control, BOX, drive_m=4.0, stand_s=p.reverse_after_s + 3.0)
    assert control.reversals == 0 and not any(o.reason.startswith("reversing") for o in outs)


@pytest.mark.parametrize(
    "case, drive_m, extra, why",
    [
        ("track too short", 1.0, None, "of track driven"),
        ("obstacle on the way back", 4.0, lambda g, t: g._obs_ir.__setitem__((-10, 0), [t, 0.3]), "on the way back"),
        ("a mover heard", 4.0, lambda g, t: g._sonar_movers.__setitem__(4, {"t": t, "pts": np.zeros((1, 2)), "dir": np.array([0.0, 1.0]), "speed": 0.6, "side": -1.0}), "a mover is about"),
    ],
)
def test_no_reverse_without_driven_free_ground_or_with_a_mover_about(case, drive_m, extra, why):
    """Refused, saying why: less than reverse_m of track behind; a remembered cell (0.1 m cell at
    x −1.0..−0.9 m, on the track) in the widened footprint along the way back; a mover about."""
    gen = PathGenerationNode(SPEC, CFG)
    outs = drive_then_stand(gen, BOX, drive_m=drive_m, stand_s=CFG.path.reverse_after_s + 1.0, extra=extra)
    assert gen.reversals == 0 and not any(o.reason.startswith("reversing") for o in outs), case
    assert why in gen.last_reverse_refusal


def test_tracker_sets_the_wheel_then_backs_and_pursues_the_track():
    """Standing with the wheel at 0.4 rad: a stop with curvature 0 (the wheel is set straight
    first); with it straight: the path's speed at P, negative; moving backwards 0.1 m left of
    the track: pure pursuit on the target reverse_lookahead_m back, κ = 2·y_t/(x_t² + y_t²)."""
    trk = PathTrackingNode(SPEC, CFG)
    u = np.arange(0.0, 1.5 + 1e-9, 0.25)
    v = np.minimum(0.3, np.sqrt(2 * 0.8 * (1.5 - u)))
    path = s.PathMsg(t_ns=0, xs=tuple(-u), ys=tuple(0.0 * u), speeds_mps=tuple(v), reason="reversing (0.00 of 1.5 m back)")
    p = trk.update(0, {"guidance/path": path, "vehicle/odometry": odo(0, 0.0, steer=0.4)})["guidance/proposal"]
    assert p.stop and p.speed_mps == 0.0 and p.curvature_1pm == 0.0 and "setting the wheel" in p.reason
    p = trk.update(0, {"guidance/path": path, "vehicle/odometry": odo(0, 0.0, steer=0.0)})["guidance/proposal"]
    assert p.speed_mps == pytest.approx(-0.3) and p.curvature_1pm == 0.0 and not p.stop
    assert p.preeminence == int(s.Preeminence.INFRARED)
    p = trk.update(0, {"guidance/path": path, "vehicle/odometry": odo(0, -0.5, 0.1, v=-0.3, steer=0.0)})["guidance/proposal"]
    look = CFG.tracking.reverse_lookahead_m
    # P projects to x = −0.5 on the track; the target lies `look` further back, at (−0.5 − look, 0)
    xt, yt = -look, -0.1
    assert p.curvature_1pm == pytest.approx(2 * yt / (xt * xt + yt * yt), rel=1e-6)
    assert p.speed_mps == pytest.approx(-float(np.interp(0.5, u, v)), abs=1e-9)


def test_safety_field_of_a_truck_backing_lies_behind_it():
    """A point 0.30 m behind the rear edge on the axis: backing straight, the swept gap is that
    distance (within the 5 cm steps) and inside the stop field at 0.3 m/s (d = v²/2a + v·t + m),
    so the node stops it; driving forwards it is behind and does not count. A point 0.30 m ahead of
    the front edge: the other way round."""
    node = SafetyNode(SPEC, CFG, required_inputs=("vehicle/odometry",))
    d_stop = node.fields(0.3)[1]
    assert d_stop == pytest.approx(0.3**2 / (2 * SPEC.drive.max_decel_mps2) + 0.3 * SPEC.safety.response_time_s + SPEC.safety.margin_m)
    behind = np.array([[-G.rear_overhang_m - 0.30, 0.0]])
    ahead = np.array([[G.front_m + 0.30, 0.0]])
    assert node.nearest_gap_m(0, 0.3, 0.0, [(behind, 0)], reverse=True) == pytest.approx(0.30, abs=0.05)
    assert node.nearest_gap_m(0, 0.3, 0.0, [(behind, 0)]) == math.inf
    assert node.nearest_gap_m(0, 0.3, 0.0, [(ahead, 0)], reverse=True) == math.inf

    def level(v, pts):  # a fresh node each time: a stop's clear_hold_s would carry over
        ir = s.VirtualObstacles(t_ns=0, obstacles=(s.Polygon(xs=(float(pts[0, 0]),), ys=(float(pts[0, 1]),)),))
        fresh = SafetyNode(SPEC, CFG, required_inputs=("vehicle/odometry",))
        return fresh.update(0, {"vehicle/odometry": odo(0, 0.0, v=v), "ir/obstacles": ir, "sonar/echoes": None})["safety/demand"].level

    assert level(0.3, ahead) == "stop" and level(-0.3, ahead) != "stop"
    assert level(-0.3, behind) == "stop" and level(0.3, behind) == "clear"


def test_no_reverse_once_the_camera_has_lost_the_road():
    """The same stand with the verge reported lost from 3 m before it: after ``reverse_verge_age_s``
    without a valid verge the truck does not back off (it would have no road to rejoin); with the
    verge lost only for less than that, it does."""
    p = CFG.path
    stand_s = p.reverse_after_s + 0.5
    late = PathGenerationNode(SPEC, CFG)
    # lost 3 m (3 s at 1 m/s) before the stand: older than reverse_verge_age_s by the time it would reverse
    assert 3.0 + p.reverse_after_s > p.reverse_verge_age_s
    outs = drive_then_stand(late, BOX, drive_m=4.0, stand_s=stand_s, lost_from_m=-3.0)
    assert late.reversals == 0 and not any(o.reason.startswith("reversing") for o in outs)
    assert late.last_reverse_refusal.startswith("no usable verge for")
    fresh = PathGenerationNode(SPEC, CFG)
    # lost only at the stand, reversing is checked after reverse_after_s < reverse_verge_age_s
    assert p.reverse_after_s + 0.1 < p.reverse_verge_age_s
    drive_then_stand(fresh, BOX, drive_m=4.0, stand_s=stand_s, lost_from_m=0.0)
    assert fresh.reversals == 1
    # and it is the verge's age that refuses: the same lost verge with the age limit lifted reverses
    lifted = CFG.model_copy(update={"path": p.model_copy(update={"reverse_verge_age_s": 600.0})})
    unguarded = PathGenerationNode(SPEC, lifted)
    drive_then_stand(unguarded, BOX, drive_m=4.0, stand_s=stand_s, lost_from_m=-3.0)
    assert unguarded.reversals == 1


def test_the_run_summary_counts_the_reverses_from_the_bus():
    """`forkpilot run` (and `forkpilot launch`, whose planner runs in another process) counts the
    back-offs from the paths on the bus: equal to the planner's own count, here one, and none in
    the control case."""
    from forkpilot.guidance.run import Scorer

    for on in (True, False):
        cfg = CFG if on else CFG.model_copy(update={"path": CFG.path.model_copy(update={"reverse": False})})
        gen = PathGenerationNode(SPEC, cfg)
        outs = drive_then_stand(gen, BOX, drive_m=4.0, stand_s=CFG.path.reverse_after_s + 3.0)
        sc = Scorer(route_m=100.0, closed=False)
        for o in outs:
            sc("guidance/path", o, o.t_ns)
        assert sc.reversals == gen.reversals == (1 if on else 0)
