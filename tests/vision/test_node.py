"""The vision node: ground-plane outputs against the synthetic scene, and bad inputs."""

import math

import numpy as np
import pytest

from forkpilot.bus.schema import Array, CameraFrame, Preeminence
from forkpilot.vision.config import default_config
from forkpilot.vision.ground import pursuit_curvature
from forkpilot.vision.node import PROPOSAL, VERGE, VisionNode
from forkpilot.vision.synth import RoadScene, render


def _frame(rgb, t_ns=1_000_000_000, seq=0, encoding="rgb8"):
    return CameraFrame(t_ns=t_ns, image=Array.from_numpy(rgb), encoding=encoding, seq=seq)


@pytest.mark.parametrize("method, lat_tol_m, head_tol_rad", [("enhanced", 0.1, 0.03), ("paper", 0.2, 0.06)])
def test_straight_road_lateral_heading_and_proposal(rng, method, lat_tol_m, head_tol_rad):
    """Tolerances: the enhanced points are pixel-accurate; the paper's sit on the 10 px window grid,
    and 10 px at the 8 m look-ahead is about 0.24 m on the ground."""
    width = 3.5
    node = VisionNode(side="right", method=method)
    scene = RoadScene(width_m=width, offset_m=0.0)
    out = {}
    for k in range(3):
        rgb, _ = render(scene, rng)
        out = node.update(1_000_000_000 + k * 100_000_000, {"sensors/camera": _frame(rgb, 1_000_000_000 + k * 100_000_000, k)})
    v = out[VERGE]
    assert v.valid and v.side == "right"
    # the right edge of a road centred on the truck is at y = -width/2, parallel to x
    assert np.allclose(v.lateral_m, -width / 2, atol=lat_tol_m)
    assert np.allclose(v.heading_rad, 0.0, atol=head_tol_rad)
    p = out[PROPOSAL]
    cfg = default_config().node
    assert p.valid and p.preeminence == int(Preeminence.VISION)
    expect = pursuit_curvature(cfg.pursuit_lookahead_m, -width / 2 + cfg.offset_m)
    assert math.isclose(p.curvature_1pm, expect, abs_tol=0.01 if method == "enhanced" else 0.02)
    assert cfg.min_speed_mps <= p.speed_mps <= cfg.speed_mps


def test_curved_road_turns_the_proposal_the_same_way(rng):
    node = VisionNode(side="right")
    for k in range(3):
        rgb, _ = render(RoadScene(width_m=3.5, curvature_1pm=0.06), rng)
        out = node.update(k * 100_000_000, {"sensors/camera": _frame(rgb, k * 100_000_000, k)})
    assert out[PROPOSAL].valid and out[PROPOSAL].curvature_1pm > 0.0  # a left bend: positive curvature
    assert out[VERGE].heading_rad[-1] > out[VERGE].heading_rad[0]


def test_any_frame_size_and_bgr(rng):
    import cv2

    rgb, _ = render(RoadScene(width_m=3.5), rng)
    big = cv2.resize(rgb, (640, 480), interpolation=cv2.INTER_LINEAR)
    a = VisionNode().update(0, {"sensors/camera": _frame(big)})
    b = VisionNode().update(0, {"sensors/camera": _frame(np.ascontiguousarray(big[..., ::-1]), encoding="bgr8")})
    assert a[VERGE].valid and np.allclose(a[VERGE].coeffs, b[VERGE].coeffs)


def test_bad_inputs_give_invalid_outputs_not_exceptions(rng):
    node = VisionNode()
    t = 5_000_000_000
    cases = [
        None,
        _frame(np.zeros((240, 320, 3), np.uint8), t),
        _frame(rng.integers(0, 255, (240, 320), dtype=np.uint8).astype(np.uint8)[..., None].repeat(1, 2), t, 1),
        _frame(np.zeros((10, 10, 3), np.uint8), t, 2),
        _frame(render(RoadScene(), rng)[0], t - 2_000_000_000, 3),  # stale
        _frame(render(RoadScene(), rng)[0], t, 5, encoding="yuv422"),
    ]
    for f in cases:
        out = node.update(t, {"sensors/camera": f})
        assert not out[VERGE].valid and out[VERGE].reason
        assert not out[PROPOSAL].valid and out[PROPOSAL].speed_mps == 0.0 and out[PROPOSAL].reason


def test_same_frame_twice_is_not_reprocessed(rng):
    node = VisionNode()
    f = _frame(render(RoadScene(width_m=3.5), rng)[0], 0, 7)
    first = node.update(0, {"sensors/camera": f})
    again = node.update(100_000_000, {"sensors/camera": f})
    assert again == first and node.tracker.rls.updates == 1
    assert again[PROPOSAL].expiry_ns == first[PROPOSAL].expiry_ns
