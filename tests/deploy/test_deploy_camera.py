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


def _marked_video(path, fps: float, n: int) -> None:
    """A video whose frame i is uniformly grey level 10·i (the frame index survives the codec)."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), fps, (64, 48))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write FFV1 video")
    for i in range(n):
        writer.write(np.full((48, 64, 3), 10 * i, np.uint8))
    writer.release()


def _play(node: CameraDriverNode, start_ns: int, periods: int) -> list[tuple[int, int, int]]:
    """(step time, stamp, frame index) of every valid frame published."""
    out = []
    for k in range(periods):
        t = start_ns + k * node.period_ns
        msg = node.update(t, {}).get("sensors/camera")
        if msg is not None and msg.valid:
            out.append((t, msg.t_ns, int(round(msg.image.to_numpy()[0, 0, 0] / 10))))
    return out


@pytest.mark.parametrize("fps, frames_used", [(10.0, [0, 1, 2, 3, 4, 5]), (20.0, [0, 2, 4, 6, 8, 10]), (5.0, [0, 1, 2])])
def test_a_video_plays_in_real_time_stamped_with_its_media_time(tmp_path, fps, frames_used):
    """Frame i of a file at `fps` was captured at i/fps s of media time; started on the bus at 7 s,
    it must be stamped 7 s + i/fps, whatever the file's rate against the node's 10 Hz: a faster
    file skips the frames whose time has passed, a slower one leaves periods without a frame."""
    path = tmp_path / f"clip{fps:g}.avi"
    _marked_video(path, fps, 12 if fps == 20.0 else 6 if fps == 10.0 else 3)
    node = CameraDriverNode(open_capture(video=path), MOUNT)
    start = 7_000_000_000
    got = _play(node, start, 6)
    node.close()
    assert [i for _, _, i in got] == frames_used
    for t_step, stamp, i in got:
        assert stamp == start + round(i / fps * 1e9)  # media time + the offset fixed by the first frame
        assert 0 <= t_step - stamp < node.period_ns  # never stamped in the future, never a period old
    (ev,) = [e for e in node.log.events if e.kind == "camera_clock"]
    assert "media time + 7000.000 ms" in ev.detail
    assert node.clock_offset_ns == start


class FakeDevice:
    """cv2.VideoCapture's grab/retrieve/get for a device, on a clock the test drives."""

    def __init__(self, clock):
        self.clock = clock

    def grab(self):
        self.clock["t"] += self.clock.pop("delay", 0) + 3_000_000  # each grab: 3 ms for the frame to arrive
        return True

    def retrieve(self):
        return True, np.full((480, 640, 3), 50, np.uint8)

    def get(self, prop):
        return 0.0

    def release(self):
        pass


def test_device_frames_carry_the_monotonic_capture_time_and_a_jump_resyncs():
    from forkpilot.deploy.camera import Capture

    clock = {"t": 123_000_000_000}  # the monotonic clock has nothing to do with the bus clock
    node = CameraDriverNode(Capture(FakeDevice(clock), "device", "camera device 0", monotonic_ns=lambda: clock["t"]), MOUNT)
    period = node.period_ns
    stamps = []
    for k in range(4):
        clock["t"] += period - 3_000_000 if k else 0  # the node steps every period (the wall clock)
        stamps.append(node.update(k * period, {})["sensors/camera"].t_ns)
    # offset fixed by the first frame (captured at monotonic 123.003 s, bus 0): stamps follow the capture clock
    assert node.clock_offset_ns == -123_003_000_000
    assert stamps == [0, period, 2 * period, 3 * period]
    clock["delay"] = 400_000_000  # a frame that arrives 0.4 s late (a USB stall): capture 0.4 s after its step
    clock["t"] += period - 3_000_000
    msg = node.update(4 * period, {})["sensors/camera"]
    # a stamp in the bus's future is impossible: the offset is re-fixed and logged
    assert msg.t_ns == 4 * period
    assert [e.kind for e in node.log.events] == ["camera_clock", "camera_clock_resync"]
    assert "in the future" in node.log.events[1].detail
