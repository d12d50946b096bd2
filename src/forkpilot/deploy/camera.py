"""Camera driver node on OpenCV's VideoCapture (a device index or a video file).

Produces ``sensors/camera`` exactly as the simulator does: an rgb8 :class:`CameraFrame` of the camera
mount's size (``sensors.camera.width`` x ``height`` of the vehicle spec), so the vision node cannot
tell a real camera from a simulated one.

Interpretation: the paper's camera images are processed at 320x240 (§4). A device or file of
another size is resized with area interpolation (the right filter for decimation; it averages the
pixels that a smaller pixel covers, like the paper's 10x10 window means). A different aspect ratio
is resized without cropping, so the image keeps its full field of view; the mount's intrinsics must
then describe the resized image, which is the user's calibration to make (docs/deploy.md).

End of a video or a read failure never raises mid-sequence: the node publishes a frame with
``valid=False`` (an empty image) and logs the event once per outage; it reports ``fault`` in
:attr:`state` after ``camera.max_consecutive_failures`` failures in a row.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.deploy.config import CameraConfig, default_config
from forkpilot.deploy.events import EventLog
from forkpilot.errors import InputError
from forkpilot.vehicle.spec import CameraMount, default_spec


class FrameSource(Protocol):
    """What the node needs of ``cv2.VideoCapture``."""

    def read(self) -> tuple[bool, np.ndarray | None]: ...

    def release(self) -> None: ...


def open_capture(device: int | None = None, video: str | Path | None = None) -> FrameSource:
    """Open a camera device or a video file; a user's mistake raises :class:`InputError`."""
    import cv2

    if (device is None) == (video is None):
        raise InputError("give exactly one of a camera device index (--device) or a video file (--video)")
    if video is not None:
        p = Path(video)
        if not p.is_file():
            raise InputError(f"video file {p} not found")
        cap = cv2.VideoCapture(str(p))
        what = f"video file {p}"
    else:
        if device < 0:
            raise InputError(f"camera device index must be >= 0, got {device}")
        cap = cv2.VideoCapture(int(device))
        what = f"camera device {device}"
    if not cap.isOpened():
        cap.release()
        raise InputError(f"cannot open {what} with OpenCV (unsupported format, missing codec or device busy)")
    return cap


def to_camera_frame(t_ns: int, bgr: np.ndarray, mount: CameraMount, seq: int) -> s.CameraFrame:
    """A BGR (or grey) OpenCV image as an rgb8 frame of the mount's size."""
    import cv2

    img = np.asarray(bgr)
    if img.dtype != np.uint8:
        raise ValueError(f"camera image must be uint8, got {img.dtype}")
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    elif img.ndim == 3 and img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    elif img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    else:
        raise ValueError(f"camera image must be (h, w), (h, w, 3) or (h, w, 4), got shape {img.shape}")
    if img.shape[1] != mount.width or img.shape[0] != mount.height:
        shrink = img.shape[1] >= mount.width and img.shape[0] >= mount.height
        img = cv2.resize(img, (mount.width, mount.height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return s.CameraFrame(t_ns=t_ns, image=s.Array.from_numpy(img), encoding="rgb8", camera="camera", seq=seq)


_EMPTY = s.Array.from_numpy(np.zeros((0, 0, 3), np.uint8))


class CameraDriverNode(NodeCore):
    """One frame per period from a :class:`FrameSource` -> ``sensors/camera``.

    The only node besides the CAN drive allowed to touch hardware: the source is injected, so tests
    and replays give it any object with ``read()``."""

    name = "camera_driver"
    inputs: dict = {}
    outputs = ("sensors/camera",)

    def __init__(self, source: FrameSource | None = None, mount: CameraMount | None = None, config: CameraConfig | None = None, device: int | None = None, video: str | None = None):
        # from a graph file: params {device: 0} or {video: path}
        self.source = source if source is not None else open_capture(device=device, video=video)
        self.mount = mount or default_spec().sensors.camera
        self.cfg = config or default_config().camera
        self.period_s = self.cfg.period_s
        self.log = EventLog(self.name)
        self.seq = 0
        self.frames_ok = 0
        self.failures = 0
        self.consecutive_failures = 0
        self.state = "ok"

    def _fail(self, t_ns: int, why: str) -> s.CameraFrame:
        self.failures += 1
        self.consecutive_failures += 1
        if self.consecutive_failures == 1:
            self.log.record(t_ns, "camera_read_failed", why)
        if self.consecutive_failures == self.cfg.max_consecutive_failures:
            self.state = "fault"
            self.log.record(t_ns, "camera_fault", f"{self.consecutive_failures} reads failed in a row ({why})")
        return s.CameraFrame(t_ns=t_ns, valid=False, image=_EMPTY, encoding="rgb8", camera="camera", seq=self.seq)

    def update(self, t_ns, inputs):
        try:
            ok, bgr = self.source.read()
        except Exception as exc:  # a driver must keep publishing whatever the backend does
            ok, bgr, why = False, None, f"capture raised {type(exc).__name__}: {exc}"
        else:
            why = "end of video or no frame from the device"
        frame = None
        if ok and bgr is not None:
            try:
                self.seq += 1
                frame = to_camera_frame(t_ns, bgr, self.mount, self.seq)
            except ValueError as exc:
                why = str(exc)
        if frame is None:
            return {"sensors/camera": self._fail(t_ns, why)}
        if self.consecutive_failures:
            self.log.record(t_ns, "camera_recovered", f"after {self.consecutive_failures} failed reads", level=20)
        self.consecutive_failures = 0
        self.state = "ok"
        self.frames_ok += 1
        return {"sensors/camera": frame}

    def close(self) -> None:
        self.source.release()
