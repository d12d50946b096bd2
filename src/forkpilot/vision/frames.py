"""Reading frames for the vision commands: image files, folders of images (one sequence, name
order) and video files, with every problem turned into a reason instead of a crash."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from forkpilot.errors import InputError

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".ppm", ".pgm", ".webp"}
VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg"}
MIN_SIDE = (32, 24)  # smaller than one row of windows is meaningless
MAX_PIXELS = 100_000_000


@dataclass(frozen=True)
class Frame:
    source: str
    index: int
    rgb: np.ndarray | None  # uint8 (H, W, 3) RGB, or None with ``problem``
    problem: str | None = None


def _to_rgb8(img: np.ndarray) -> tuple[np.ndarray | None, str | None]:
    """A decoded OpenCV image (BGR/BGRA/gray, 8 or 16 bit) -> RGB uint8, or a reason."""
    import cv2

    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        if np.issubdtype(img.dtype, np.floating) and not np.isfinite(img).all():
            return None, "image contains NaN or infinite values"
        img = np.clip(img, 0, 255).astype(np.uint8)
    h, w = img.shape[:2]
    if w < MIN_SIDE[0] or h < MIN_SIDE[1]:
        return None, f"image too small ({w}x{h}; at least {MIN_SIDE[0]}x{MIN_SIDE[1]})"
    if w * h > MAX_PIXELS:
        return None, f"image too large ({w}x{h}; at most {MAX_PIXELS // 1_000_000} Mpixel)"
    if img.ndim == 2 or img.shape[2] == 1:
        return None, "grayscale image: the road classifier needs colour (R, G, B)"
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB), None
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB), None


def decode_image(path: Path) -> tuple[np.ndarray | None, str | None]:
    import cv2

    try:
        size = path.stat().st_size
    except OSError as exc:
        return None, f"cannot read {path}: {exc.strerror}"
    if size == 0:
        return None, f"empty file {path}"
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        return None, f"cannot decode {path} as an image"
    return _to_rgb8(img)


def read_image_file(path: Path) -> np.ndarray:
    """RGB uint8 image or :class:`InputError`."""
    rgb, problem = decode_image(Path(path))
    if problem is not None:
        raise InputError(problem)
    return rgb


def read_mask_file(path: Path) -> np.ndarray:
    import cv2

    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        raise InputError(f"mask {path} is missing or empty")
    m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if m is None:
        raise InputError(f"cannot decode mask {path}")
    if m.ndim == 3:
        m = m[..., 0]
    return m


def _video_frames(path: Path) -> Iterator[Frame]:
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        yield Frame(str(path), 0, None, f"cannot open {path} as a video")
        return
    announced = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    i = 0
    try:
        while True:
            ok, img = cap.read()
            if not ok or img is None:
                break
            rgb, problem = _to_rgb8(img)
            yield Frame(f"{path}#{i}", i, rgb, problem)
            i += 1
    finally:
        cap.release()
    if i == 0:
        yield Frame(str(path), 0, None, f"video {path} has no decodable frame")
    elif announced > 0 and i < announced:
        print(f"warning: video {path} ended early: {i} of {announced} announced frames decoded", file=sys.stderr)


def expand(path: str | Path) -> list[Path]:
    """Check a PATH argument exists (InputError otherwise)."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"no such file or folder: {p}")
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise InputError(f"folder {p} holds no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
        return files
    return [p]


def frames(path: str | Path) -> Iterator[Frame]:
    """Every frame of one PATH: an image, a folder of images (name order) or a video."""
    p = Path(path)
    files = expand(p)
    if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES:
        yield from _video_frames(p)
        return
    for i, f in enumerate(files):
        rgb, problem = decode_image(f)
        yield Frame(str(f), i, rgb, problem)
