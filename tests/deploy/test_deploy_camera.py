"""Camera driver node on a video file the test writes itself with cv2.VideoWriter."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from forkpilot.deploy.camera import CameraDriverNode, open_capture, to_camera_frame
from forkpilot.errors import InputError
from forkpilot.vehicle.spec import default_spec

MOUNT = default_spec().sensors.camera  # 320 x 240
N_FRAMES = 6


def _pattern(i: int, rng: np.random.Generator) -> np.ndarray:
    """640x480 BGR frame of 8x8-pixel colour blocks (each block survives 2x decimation exactly)."""
    blocks = rng.integers(0, 256, size=(60, 80, 3), dtype=np.uint8)
    blocks[0, 0] = (i * 30, 0, 255 - i * 30)  # marks the frame index in the first block
    return np.repeat(np.repeat(blocks, 8, axis=0), 8, axis=1)


@pytest.fixture
def video(tmp_path, rng):
    path = tmp_path / "drive.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 10.0, (640, 480))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write FFV1 video")
    frames = [_pattern(i, rng) for i in range(N_FRAMES)]
    for f in frames:
        writer.write(f)
    writer.release()
    return path, frames


def _reference_rgb(bgr: np.ndarray) -> np.ndarray:
    """2x2 block mean (what area decimation by 2 is), then BGR -> RGB, computed without OpenCV."""
    h, w = bgr.shape[:2]
    mean = bgr.reshape(h // 2, 2, w // 2, 2, 3).astype(np.float64).mean(axis=(1, 3))
    return mean[..., ::-1]


def test_video_frames_become_rgb8_frames_of_the_mount_size_then_invalid_at_end(video):
    path, frames = video
    node = CameraDriverNode(open_capture(video=path), MOUNT)
    period_ns = node.period_ns
    outs = [node.update(k * period_ns, {})["sensors/camera"] for k in range(N_FRAMES + 3)]
    node.close()
    good, tail = outs[:N_FRAMES], outs[N_FRAMES:]
    for i, (msg, src) in enumerate(zip(good, frames)):
        assert msg.valid and msg.encoding == "rgb8" and msg.seq == i + 1 and msg.t_ns == i * period_ns
        img = msg.image.to_numpy()
        assert img.shape == (MOUNT.height, MOUNT.width, 3) and img.dtype == np.uint8
        # FFV1 is lossless; the decoded frame may differ from the source only by the codec's colour
        # conversion rounding, a couple of grey levels at most
        err = np.abs(img.astype(np.float64) - _reference_rgb(src))
        assert err.mean() < 1.0 and err.max() <= 4.0
        assert tuple(img[0, 0]) == pytest.approx((255 - i * 30, 0, i * 30), abs=4)
    # end of the video: invalid frames, never an exception, logged once
    assert all(not m.valid and m.image.to_numpy().size == 0 for m in tail)
    assert node.log.count("camera_read_failed") == 1
    assert node.frames_ok == N_FRAMES and node.failures == 3


class FlakySource:
    """A source that fails on chosen reads, raises on one, and returns a wrong dtype on another."""

    def __init__(self, script):
        self.script = list(script)

    def read(self):
        kind = self.script.pop(0)
        if kind == "ok":
            return True, np.full((480, 640, 3), 100, np.uint8)
        if kind == "raise":
            raise RuntimeError("USB reset")
        if kind == "float":
            return True, np.zeros((480, 640, 3), np.float32)
        return False, None

    def release(self):
        pass


def test_read_failures_degrade_to_invalid_frames_and_recover():
    script = ["ok", "fail", "raise", "float", "fail", "fail", "ok", "ok"]
    node = CameraDriverNode(FlakySource(script), MOUNT)
    cfg_limit = node.cfg.max_consecutive_failures
    valid = [node.update(k, {})["sensors/camera"].valid for k in range(len(script))]
    assert valid == [s == "ok" for s in script]
    assert node.log.count("camera_read_failed") == 1  # one outage
    assert node.log.count("camera_recovered") == 1
    assert cfg_limit == 5  # the shipped deploy.yaml: five failures in a row make a fault
    assert node.log.count("camera_fault") == 1
    assert node.state == "ok"


def test_grey_and_small_images_are_converted_and_upscaled():
    grey = np.tile(np.arange(160, dtype=np.uint8), (120, 1))
    msg = to_camera_frame(5, grey, MOUNT, 1)
    img = msg.image.to_numpy()
    assert img.shape == (240, 320, 3)
    assert np.array_equal(img[..., 0], img[..., 2])  # grey stays grey
    # linear upscaling by 2 keeps a ramp a ramp: column j of the output sits at source x = (j + 0.5)/2 - 0.5
    j = np.arange(2, 318)
    assert np.allclose(img[100, j, 1], (j + 0.5) / 2 - 0.5, atol=1.0)


def test_bad_arguments_are_user_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        open_capture(video=tmp_path / "missing.avi")
    with pytest.raises(InputError, match="exactly one"):
        open_capture()
    bogus = tmp_path / "not_a_video.avi"
    bogus.write_bytes(b"this is not a video")
    with pytest.raises(InputError, match="cannot open"):
        open_capture(video=bogus)
