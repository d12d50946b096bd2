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

Timestamps (``camera.timestamps: capture``): a frame is stamped with the time it was captured,
mapped into the bus clock, not with the time the node happened to step. The capture clock is a
video file's media time (``CAP_PROP_POS_MSEC`` of the frame just grabbed) or, for a device, the
monotonic clock read when ``grab()`` returned. The first frame fixes the offset bus − capture
(logged as ``camera_clock``); every later frame is stamped capture + offset. A stamp later than the
bus time, or older than ``camera.max_clock_lag_s``, re-fixes the offset (``camera_clock_resync``,
logged with the lag): a device whose clock jumped, a file paused. A file plays in real time: frames
whose media time has passed are skipped (a 30 fps file gives the frame due at each 10 Hz step) and
a period whose next frame is not due yet publishes nothing (a 5 fps file).

Interpretation: a device's own V4L2 buffer timestamps are not portable across OpenCV backends, so
the driver uses the moment the frame reached it; a backend that buffers frames makes them look
younger than they are (Known limits in docs/deploy.md).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Protocol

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


class Capture:
    """A ``cv2.VideoCapture`` (or anything with ``grab``/``retrieve``/``get``) with the capture's
    own clock: :meth:`read_stamped` returns (ok, image, capture time [ns]); ``ok`` is None when a
    file's next frame is not due yet."""

    def __init__(self, cap, kind: str, what: str, monotonic_ns: Callable[[], int] = time.monotonic_ns):
        import cv2

        if kind not in ("file", "device"):
            raise ValueError(f"capture kind must be file or device, got {kind!r}")
        self.cap, self.kind, self.what = cap, kind, what
        self._pos = cv2.CAP_PROP_POS_MSEC
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0) if kind == "file" else 0.0
        self.frame_interval_ms = 1000.0 / fps if fps > 0 and fps < 1e4 else None
        self._clock = monotonic_ns
        self._last_ms: float | None = None
        self.skipped = 0

    def read(self):
        return self.cap.read()

    def release(self) -> None:
        self.cap.release()

    def read_stamped(self, due_ms: float | None) -> tuple[bool | None, np.ndarray | None, int | None]:
        """The frame due at capture time ``due_ms`` (None: the next one)."""
        if self.kind == "device":
            if not self.cap.grab():
                return False, None, None
            t_ns = int(self._clock())
            ok, img = self.cap.retrieve()
            return bool(ok), img, t_ns
        # a file in real time: never a frame before its media time; a frame up to half an interval
        # short of it is the one due (the next would be nearer the step after)
        tol = 0.5 * self.frame_interval_ms if self.frame_interval_ms else 0.0
        if due_ms is not None and self._last_ms is not None and self.frame_interval_ms and self._last_ms + self.frame_interval_ms > due_ms + 1e-3:
            return None, None, None
        while True:
            if not self.cap.grab():
                return False, None, None
            pos = float(self.cap.get(self._pos))
            self._last_ms = pos
            if due_ms is None or pos >= due_ms - tol:
                break
            self.skipped += 1
        ok, img = self.cap.retrieve()
        return bool(ok), img, int(round(pos * 1e6))


def open_capture(device: int | None = None, video: str | Path | None = None) -> Capture:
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
    return Capture(cap, "file" if video is not None else "device", what)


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
        #: bus time - capture time [ns], fixed by the first frame (None until then, or with bus stamps)
        self.clock_offset_ns: int | None = None
        self.max_lag_ns = int(round(self.cfg.max_clock_lag_s * 1e9))
        self.max_lag_seen_ns = 0

    def _stamp(self, t_ns: int, capture_ns: int | None) -> int:
        """The bus time of a frame captured at ``capture_ns`` of the capture's clock."""
        if capture_ns is None or self.cfg.timestamps == "bus":
            return t_ns
        what = getattr(self.source, "what", "capture")
        clock = "media time" if getattr(self.source, "kind", "") == "file" else "monotonic capture time"
        if self.clock_offset_ns is None:
            self.clock_offset_ns = t_ns - capture_ns
            self.log.record(t_ns, "camera_clock", f"{what}: {clock} + {self.clock_offset_ns / 1e6:.3f} ms = bus time", level=20)
            return t_ns
        stamp = capture_ns + self.clock_offset_ns
        lag = t_ns - stamp
        if lag < 0 or lag > self.max_lag_ns:
            old = self.clock_offset_ns
            self.clock_offset_ns = t_ns - capture_ns
            self.log.record(t_ns, "camera_clock_resync", f"{what}: frame {lag / 1e6:.1f} ms {'old' if lag > 0 else 'in the future'}; offset {old / 1e6:.3f} -> {self.clock_offset_ns / 1e6:.3f} ms")
            return t_ns
        self.max_lag_seen_ns = max(self.max_lag_seen_ns, lag)
        return stamp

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
        capture_ns = None
        try:
            if hasattr(self.source, "read_stamped"):
                due_ms = None if self.clock_offset_ns is None else (t_ns - self.clock_offset_ns) / 1e6
                ok, bgr, capture_ns = self.source.read_stamped(due_ms)
                if ok is None:
                    return {}  # a file slower than the node: its next frame is not due yet
            else:
                ok, bgr = self.source.read()
        except Exception as exc:  # a driver must keep publishing whatever the backend does
            ok, bgr, why = False, None, f"capture raised {type(exc).__name__}: {exc}"
        else:
            why = "end of video or no frame from the device"
        frame = None
        if ok and bgr is not None:
            try:
                self.seq += 1
                frame = to_camera_frame(self._stamp(t_ns, capture_ns), bgr, self.mount, self.seq)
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
