"""Joint calibration of the IR camera and the laser emitter (paper §6.1, "Obtaining the plane
equation"): camera intrinsics from a planar board, then the laser plane from the stripe seen on
the board at several poses.

Camera: OpenCV's planar calibration (Zhang 2000) on chessboard corners refined to sub-pixel, or on
the centres of a symmetric circle grid; per-image reprojection RMS is reported.

Laser plane: at each pose the board's pose comes from solvePnP (then Levenberg-Marquardt
refinement) on the board image; the stripe pixels of the laser image that fall on the board are
undistorted, and their rays are intersected with the board plane. A single pose gives points on
one line, which do not fix a plane, so at least two poses are needed and the point cloud must not
be collinear. The plane is fitted with RANSAC (seeded, deterministic) and refined by least squares
(SVD) over the inliers, and reported in the paper's form A·x + B·y + C·z + 1 = 0 (camera frame, m).

Interpretation: the board image of a pose doubles as its laser-off frame when it differs from the
laser image (the usual protocol: one shot with the laser off, one with it on, board still); the
stripe is extracted with and without that subtraction and in every colour reduction, and the
reading with the most stripe points on the board wins. Stripe points are kept only inside the
board's outer inner-corner quadrilateral grown by ``board_margin_squares`` squares, so light on
the wall or the hand holding the board never enters the fit.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from forkpilot.errors import InputError
from forkpilot.infrared.config import CalibrationConfig, StripeConfig
from forkpilot.infrared.stripe import Stripe, extract_stripe, laser_intensity
from forkpilot.infrared.triangulate import CameraModel, normalized_coords, plane_from_normal_offset

BOARD_KINDS = ("chessboard", "circles")


# ---------------------------------------------------------------- boards


@dataclass(frozen=True)
class BoardSpec:
    """A planar target: ``chessboard:COLSxROWS:SQUARE`` (inner corners, square side [m]) or
    ``circles:COLSxROWS:SPACING`` (symmetric grid of circles, centre spacing [m])."""

    kind: str
    cols: int
    rows: int
    pitch_m: float

    @classmethod
    def parse(cls, text: str) -> "BoardSpec":
        hint = "expected KIND:COLSxROWS:SIZE_M, e.g. chessboard:9x6:0.025 or circles:7x7:0.0375"
        parts = str(text).strip().split(":")
        if len(parts) != 3:
            raise InputError(f"board spec {text!r}: {hint}")
        kind, dims, size = parts
        kind = kind.lower()
        if kind not in BOARD_KINDS:
            raise InputError(f"board spec {text!r}: kind must be chessboard or circles; {hint}")
        try:
            cols_s, rows_s = dims.lower().split("x")
            cols, rows, pitch = int(cols_s), int(rows_s), float(size)
        except ValueError:
            raise InputError(f"board spec {text!r}: {hint}") from None
        if cols < 2 or rows < 2 or cols * rows < 6:
            raise InputError(f"board spec {text!r}: need at least 2x2 points and 6 in all, got {cols}x{rows}")
        if not (0 < pitch < 10) or not math.isfinite(pitch):
            raise InputError(f"board spec {text!r}: size must be in metres, > 0 and < 10, got {size}")
        return cls(kind, cols, rows, pitch)

    def __str__(self) -> str:
        return f"{self.kind}:{self.cols}x{self.rows}:{self.pitch_m:g}"

    @property
    def pattern_size(self) -> tuple[int, int]:
        return (self.cols, self.rows)

    def object_points(self) -> np.ndarray:
        """(N, 3) float32 board points in the board frame [m], in OpenCV's detection order."""
        g = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2).astype(np.float32)
        return np.hstack([g * np.float32(self.pitch_m), np.zeros((len(g), 1), np.float32)])

    def region(self, margin: float) -> np.ndarray:
        """(4, 3) corners of the board region in the board frame: the outer points grown by
        ``margin`` pitches."""
        m = margin * self.pitch_m
        x1, y1 = (self.cols - 1) * self.pitch_m + m, (self.rows - 1) * self.pitch_m + m
        return np.array([[-m, -m, 0.0], [x1, -m, 0.0], [x1, y1, 0.0], [-m, y1, 0.0]])


def to_gray_candidates(image: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Single-channel uint8 views of an image to try detection on: grey first, then each colour
    (a coloured laser line across a corner can defeat detection in grey but not in the other
    colours)."""
    import cv2

    a = np.asarray(image)
    if a.ndim == 2:
        return [("gray", a)]
    out = [("gray", cv2.cvtColor(a, cv2.COLOR_BGR2GRAY))]
    for i, name in ((2, "red"), (0, "blue"), (1, "green")):
        out.append((name, np.ascontiguousarray(a[..., i])))
    return out


def find_board(image: np.ndarray, board: BoardSpec, corner_window_px: int = 11) -> np.ndarray | None:
    """Board points (N, 2) [px] detected and refined to sub-pixel (chessboard corners by
    cornerSubPix with a half-window of ``corner_window_px``), or ``None``."""
    import cv2

    for _, gray in to_gray_candidates(image):
        if board.kind == "chessboard":
            flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            ok, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=flags)
            if ok:
                c = corners.reshape(board.rows, board.cols, 2)
                spacing = min(
                    float(np.min(np.linalg.norm(np.diff(c, axis=1), axis=2))),
                    float(np.min(np.linalg.norm(np.diff(c, axis=0), axis=2))),
                )
                # OpenCV's customary half-window, shrunk only when a neighbouring corner would fall
                # inside it (a second corner's edges break cornerSubPix's orthogonality condition)
                half = int(np.clip(min(corner_window_px, int(spacing) - 2), 2, corner_window_px))
                crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3)
                corners = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), crit)
                return corners.reshape(-1, 2).astype(np.float64)
        else:
            for g in (gray, 255 - gray):
                ok, centres = cv2.findCirclesGrid(g, board.pattern_size, flags=cv2.CALIB_CB_SYMMETRIC_GRID)
                if ok:
                    return centres.reshape(-1, 2).astype(np.float64)
    if board.kind == "chessboard":
        for _, gray in to_gray_candidates(image):
            ok, corners = cv2.findChessboardCornersSB(gray, board.pattern_size, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
            if ok:
                return corners.reshape(-1, 2).astype(np.float64)
    return None


# ---------------------------------------------------------------- image files


def read_image(path: str | Path) -> np.ndarray:
    """An image file as uint8 grey (H, W) or BGR (H, W, 3); colour files whose channels are equal
    come back grey. 16-bit files are scaled to 8 bits."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise InputError(f"image {p} not found")
    a = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if a is None:
        raise InputError(f"image {p} cannot be read (not an image format OpenCV knows)")
    if a.dtype == np.uint16:
        a = (a / 257.0).round().astype(np.uint8)
    elif a.dtype != np.uint8:
        raise InputError(f"image {p}: unsupported pixel type {a.dtype}")
    if a.ndim == 3:
        if a.shape[2] == 4:
            a = a[..., :3]
        if a.shape[2] == 1:
            a = a[..., 0]
        elif np.array_equal(a[..., 0], a[..., 1]) and np.array_equal(a[..., 1], a[..., 2]):
            a = np.ascontiguousarray(a[..., 0])
    return np.ascontiguousarray(a)


# ---------------------------------------------------------------- camera calibration


@dataclass
class CameraCalibration:
    fx: float
    fy: float
    cx: float
    cy: float
    dist: list[float]
    rms_px: float
    image_size: list[int]  # width, height
    board: str = ""
    images_used: list[str] = field(default_factory=list)
    per_image_rms_px: list[float] = field(default_factory=list)
    images_without_board: list[str] = field(default_factory=list)
    flags: list[str] = field(default_factory=list)

    @property
    def model(self) -> CameraModel:
        return CameraModel(self.fx, self.fy, self.cx, self.cy, tuple(self.dist), (int(self.image_size[0]), int(self.image_size[1])))

    def to_dict(self) -> dict:
        return asdict(self)


def calibrate_camera(
    images: list[tuple[str, np.ndarray]],
    board: BoardSpec,
    fix_aspect: bool = False,
    zero_tangential: bool = False,
    corner_window_px: int = 11,
) -> CameraCalibration:
    """Intrinsics and distortion (k1, k2, p1, p2, k3) from board images; images without a
    detectable board are skipped and listed, fewer than 3 usable images is an error."""
    import cv2

    if not images:
        raise InputError("no calibration images given")
    sizes = {(a.shape[1], a.shape[0]) for _, a in images}
    if len(sizes) != 1:
        detail = ", ".join(f"{n}: {a.shape[1]}x{a.shape[0]}" for n, a in images[:6])
        raise InputError(f"calibration images differ in size ({detail})")
    size = sizes.pop()
    obj = board.object_points()
    used, pts, missing = [], [], []
    for name, img in images:
        c = find_board(img, board, corner_window_px)
        if c is None:
            missing.append(name)
        else:
            used.append(name)
            pts.append(c.astype(np.float32).reshape(-1, 1, 2))
    if len(used) < 3:
        raise InputError(
            f"board {board} found in {len(used)} of {len(images)} images, need at least 3; not found in: {_names(missing)}"
        )
    flags = 0
    names = []
    if fix_aspect:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
        names.append("fix_aspect_ratio")
    if zero_tangential:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST
        names.append("zero_tangent_dist")
    k0 = np.eye(3)
    rms, k, dist, rvecs, tvecs = cv2.calibrateCamera([obj] * len(pts), pts, size, k0, None, flags=flags)
    per = []
    for p, rv, tv in zip(pts, rvecs, tvecs):
        proj, _ = cv2.projectPoints(obj, rv, tv, k, dist)
        per.append(float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - p.reshape(-1, 2)) ** 2, axis=1)))))
    return CameraCalibration(
        fx=float(k[0, 0]),
        fy=float(k[1, 1]),
        cx=float(k[0, 2]),
        cy=float(k[1, 2]),
        dist=[float(v) for v in dist.ravel()],
        rms_px=float(rms),
        image_size=[int(size[0]), int(size[1])],
        board=str(board),
        images_used=used,
        per_image_rms_px=per,
        images_without_board=missing,
        flags=names,
    )


def _names(names: list[str], limit: int = 8) -> str:
    if not names:
        return "(none)"
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def save_json(path: str | Path, data: dict) -> None:
    p = Path(path)
    if p.parent and not p.parent.exists():
        raise InputError(f"cannot write {p}: folder {p.parent} does not exist")
    p.write_text(json.dumps(data, indent=2) + "\n")


def _load_mapping(path: str | Path, what: str) -> dict:
    import yaml

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} file {p} not found")
    text = p.read_text()
    if text.lstrip().startswith("%YAML"):
        return {"__opencv__": True}
    try:
        data = json.loads(text) if p.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{what} file {p} is neither valid JSON nor YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise InputError(f"{what} file {p} must hold a mapping")
    return data


def load_camera(path: str | Path) -> CameraModel:
    """A camera file written by ``forkpilot ir calibrate-camera`` (JSON or YAML with fx, fy, cx, cy,
    dist, image_size), or an OpenCV FileStorage YAML with ``camera_matrix`` and
    ``distortion_coefficients``."""
    p = Path(path)
    data = _load_mapping(p, "camera")
    if data.get("__opencv__"):
        return _load_opencv_camera(p)
    missing = [k for k in ("fx", "fy", "cx", "cy") if k not in data]
    if missing:
        raise InputError(f"camera file {p} lacks {', '.join(missing)} (write it with forkpilot ir calibrate-camera)")
    try:
        vals = [float(data[k]) for k in ("fx", "fy", "cx", "cy")]
        dist = tuple(float(v) for v in (data.get("dist") or []))
        size = data.get("image_size") or [0, 0]
        size_t = (int(size[0]), int(size[1]))
    except (TypeError, ValueError, IndexError):
        raise InputError(f"camera file {p}: fx, fy, cx, cy must be numbers, dist a list of numbers, image_size [width, height]") from None
    if vals[0] <= 0 or vals[1] <= 0 or not all(math.isfinite(v) for v in vals + list(dist)):
        raise InputError(f"camera file {p}: fx and fy must be positive and every value finite")
    return CameraModel(vals[0], vals[1], vals[2], vals[3], dist, size_t)


def _load_opencv_camera(p: Path) -> CameraModel:
    import cv2

    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    try:
        k = fs.getNode("camera_matrix").mat()
        d = fs.getNode("distortion_coefficients").mat()
        w = fs.getNode("image_width").real()
        h = fs.getNode("image_height").real()
    finally:
        fs.release()
    if k is None or k.shape != (3, 3):
        raise InputError(f"camera file {p}: OpenCV YAML without a 3x3 camera_matrix")
    dist = tuple(float(v) for v in (d.ravel() if d is not None else []))
    return CameraModel(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), dist, (int(w or 0), int(h or 0)))


# ---------------------------------------------------------------- laser plane


@dataclass
class LaserPose:
    board_image: str
    laser_image: str
    n_points: int
    rvec: list[float]
    tvec: list[float]
    board_reprojection_px: float
    stripe: str  # which reading of the laser image was used
    inliers: int = 0
    rms_m: float | None = None  # RMS of its inliers [m]; None when none of its points is an inlier


@dataclass
class LaserCalibration:
    plane: list[float]  # [A, B, C] of A x + B y + C z + 1 = 0, camera frame [1/m]
    normal: list[float]  # unit normal n with n·X + d = 0
    distance_m: float  # d: distance of the camera centre from the plane
    rms_m: float  # RMS distance of the inliers from the plane
    n_points: int  # inliers used in the final least-squares fit
    n_points_total: int
    n_poses: int
    poses: list[LaserPose]
    skipped: list[dict] = field(default_factory=list)
    board: str = ""
    camera: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        return d


def load_laser(path: str | Path) -> np.ndarray:
    """The plane [A, B, C] of a laser file written by ``forkpilot ir calibrate-laser``."""
    p = Path(path)
    data = _load_mapping(p, "laser")
    plane = data.get("plane")
    try:
        abc = np.array([float(v) for v in plane], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"laser file {p}: 'plane' must be [A, B, C] of Ax + By + Cz + 1 = 0 (metres, camera frame)") from None
    if abc.shape != (3,) or not np.all(np.isfinite(abc)) or not np.any(abc != 0):
        raise InputError(f"laser file {p}: 'plane' must be three finite numbers, not all zero, got {plane!r}")
    return abc


def board_pose(camera: CameraModel, board: BoardSpec, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(rvec, tvec, reprojection RMS [px]) of the board in the camera frame."""
    import cv2

    obj = board.object_points().astype(np.float64)
    img = corners.reshape(-1, 1, 2).astype(np.float64)
    k, d = camera.matrix, camera.dist_array
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, d, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise InputError("solvePnP failed")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, d, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, k, d)
    err = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - corners.reshape(-1, 2)) ** 2, axis=1))))
    return rvec.ravel(), tvec.ravel(), err


def board_region_px(camera: CameraModel, board: BoardSpec, rvec: np.ndarray, tvec: np.ndarray, margin: float) -> np.ndarray:
    import cv2

    proj, _ = cv2.projectPoints(board.region(margin), rvec, tvec, camera.matrix, camera.dist_array)
    return proj.reshape(-1, 2)


def inside_polygon(poly: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Mask of points strictly inside a convex polygon (either winding)."""
    if len(uv) == 0:
        return np.zeros(0, dtype=bool)
    a = poly
    b = np.roll(poly, -1, axis=0)
    cross = (b[:, 0] - a[:, 0])[None, :] * (uv[:, 1:2] - a[:, 1][None, :]) - (b[:, 1] - a[:, 1])[None, :] * (uv[:, 0:1] - a[:, 0][None, :])
    return np.all(cross > 0, axis=1) | np.all(cross < 0, axis=1)


def stripe_candidates(
    laser: np.ndarray,
    cfg: StripeConfig,
    laser_off: np.ndarray | None = None,
    orientation: str = "auto",
    channel: str = "auto",
) -> list[tuple[str, Stripe]]:
    """Every reading of a laser image worth trying: with and without the laser-off frame, each
    colour reduction, each orientation."""
    if channel == "auto":
        channels = ["gray"] if laser.ndim == 2 else ["gray", "red", "green", "blue"]
    else:
        channels = [channel]
    orients = ["horizontal", "vertical"] if orientation == "auto" else [orientation]
    offs: list[tuple[str, np.ndarray | None]] = [("", None)]
    if laser_off is not None:
        offs.insert(0, ("minus-off ", laser_off))
    out = []
    for off_name, off in offs:
        for ch in channels:
            if laser.ndim == 2 and ch != "gray":
                continue
            off_img = off
            if off is not None and off.ndim != laser.ndim:
                continue
            inten = laser_intensity(laser, off_img, ch if laser.ndim == 3 else "gray")
            for o in orients:
                out.append((f"{off_name}{ch} {o}", extract_stripe(inten, cfg, orientation=o)))
    return out


def _best_at(laser, cfg, laser_off, orientation, channel, region, tag=""):
    best = ("", None, np.zeros((0, 2)))
    best_score = -1.0
    for name, st in stripe_candidates(laser, cfg, laser_off, orientation, channel):
        uv = st.uv
        peak = st.peak
        if region is not None:
            keep = inside_polygon(region, uv)
            uv, peak = uv[keep], peak[keep]
        score = float(peak.sum())
        if best[1] is None or score > best_score:
            best, best_score = (tag + name, st, uv), score
    return best


def best_stripe(
    laser: np.ndarray,
    cfg: StripeConfig,
    laser_off: np.ndarray | None = None,
    orientation: str = "auto",
    channel: str = "auto",
    region: np.ndarray | None = None,
    wide_scale: float = 2.5,
) -> tuple[str, Stripe, np.ndarray]:
    """The reading with the most stripe light (sum of the points' contrasts, inside ``region``
    when given): (its name, the stripe, the (N, 2) pixels kept). Contrast, not the count, decides:
    a colour that holds the laser gives a few strong points where another gives many faint ones
    on coloured clutter.

    Interpretation: images from unknown cameras may show a stripe much wider than the IR camera's
    (a high-resolution sensor, a defocused line). The extraction is repeated with the widths scaled
    by ``wide_scale``, and that reading replaces the first only when it finds at least 1.5 times as
    many points: a wide stripe is then being rejected as a blob at the normal scale."""
    best = _best_at(laser, cfg, laser_off, orientation, channel, region)
    if wide_scale > 1.0:
        wide = cfg.model_copy(
            update={
                "line_sigma_px": cfg.line_sigma_px * wide_scale,
                "along_sigma_px": cfg.along_sigma_px * wide_scale,
                "max_width_px": int(round(cfg.max_width_px * wide_scale)),
                "window_px": int(round(cfg.window_px * wide_scale)),
            }
        )
        alt = _best_at(laser, wide, laser_off, orientation, channel, region, tag="wide ")
        if len(alt[2]) >= 1.5 * len(best[2]) and len(alt[2]) > 0:
            return alt
    return best


def board_plane_points(camera: CameraModel, rvec: np.ndarray, tvec: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Camera-frame points [m] where the rays of pixels ``uv`` meet the board plane."""
    import cv2

    r, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
    n = r[:, 2]
    t = np.asarray(tvec, dtype=np.float64)
    xy = normalized_coords(camera, uv)
    rays = np.hstack([xy, np.ones((len(xy), 1))])
    s = (n @ t) / (rays @ n)
    return rays * s[:, None]


def fit_plane_lsq(points: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Least-squares (orthogonal) plane: unit normal n, offset d (n·X + d = 0), singular values of
    the centred cloud (largest first)."""
    c = points.mean(axis=0)
    _, sv, vt = np.linalg.svd(points - c, full_matrices=False)
    n = vt[-1]
    return n, float(-n @ c), sv


def fit_plane_ransac(points: np.ndarray, threshold_m: float, iterations: int, rng: np.random.Generator) -> np.ndarray:
    """Inlier mask of the best plane through 3 random points (collinear samples are skipped),
    then least squares on the inliers and inliers re-selected at max(threshold, 3 robust sigma)."""
    n_pts = len(points)
    best_mask = np.ones(n_pts, dtype=bool)
    best_count = -1
    for _ in range(iterations):
        i = rng.choice(n_pts, size=3, replace=False)
        a, b, c = points[i]
        nrm = np.cross(b - a, c - a)
        k = np.linalg.norm(nrm)
        if k < 1e-12:
            continue
        nrm /= k
        dist = np.abs((points - a) @ nrm)
        mask = dist < threshold_m
        cnt = int(mask.sum())
        if cnt > best_count:
            best_count, best_mask = cnt, mask
    for _ in range(3):
        if best_mask.sum() < 3:
            break
        n, d, _ = fit_plane_lsq(points[best_mask])
        res = points @ n + d
        sigma = 1.4826 * float(np.median(np.abs(res[best_mask] - np.median(res[best_mask]))))
        new_mask = np.abs(res) < max(threshold_m, 3.0 * sigma)
        if np.array_equal(new_mask, best_mask):
            break
        best_mask = new_mask
    return best_mask


def calibrate_laser(
    camera: CameraModel,
    board: BoardSpec,
    board_images: list[tuple[str, np.ndarray]],
    laser_images: list[tuple[str, np.ndarray]],
    cfg: CalibrationConfig,
    stripe_cfg: StripeConfig,
    orientation: str = "auto",
    channel: str = "auto",
    strict: bool = False,
) -> LaserCalibration:
    """The laser plane from board and laser images taken at the same poses, in the same order.
    A pose whose board or stripe cannot be used is skipped and listed (``strict``: refused);
    fewer than 2 usable poses, a collinear set or an inconsistent fit is an error saying why."""
    if len(board_images) != len(laser_images):
        raise InputError(
            f"{len(board_images)} board images but {len(laser_images)} laser images: give one laser image per board pose, "
            f"in the same order (board: {_names([n for n, _ in board_images], 4)}; laser: {_names([n for n, _ in laser_images], 4)})"
        )
    if len(board_images) < 2:
        only = board_images[0][0] if board_images else "(none)"
        raise InputError(
            f"a laser plane needs at least 2 board poses, got {len(board_images)} ({only}): one pose puts the stripe on a single line, which fixes no plane"
        )
    poses: list[LaserPose] = []
    clouds: list[np.ndarray] = []
    skipped: list[dict] = []
    for (bname, bimg), (lname, limg) in zip(board_images, laser_images):
        if bimg.shape[:2] != limg.shape[:2]:
            skipped.append({"board_image": bname, "laser_image": lname, "reason": f"sizes differ ({bimg.shape[1]}x{bimg.shape[0]} vs {limg.shape[1]}x{limg.shape[0]})"})
            continue
        if camera.image_size[0] and (bimg.shape[1], bimg.shape[0]) != tuple(camera.image_size):
            skipped.append({"board_image": bname, "laser_image": lname, "reason": f"image is {bimg.shape[1]}x{bimg.shape[0]}, the camera was calibrated at {camera.image_size[0]}x{camera.image_size[1]}"})
            continue
        corners = find_board(bimg, board, cfg.corner_window_px)
        if corners is None:
            skipped.append({"board_image": bname, "laser_image": lname, "reason": f"board {board} not found in {bname}"})
            continue
        rvec, tvec, reproj = board_pose(camera, board, corners)
        region = board_region_px(camera, board, rvec, tvec, cfg.board_margin_squares)
        same = bname == lname or np.array_equal(bimg, limg)
        off = None if same else bimg
        name, _, uv = best_stripe(limg, stripe_cfg, off, orientation, channel, region)
        if len(uv) < cfg.min_points_per_pose:
            skipped.append({"board_image": bname, "laser_image": lname, "reason": f"no laser stripe on the board in {lname} ({len(uv)} points, need {cfg.min_points_per_pose})"})
            continue
        pts = board_plane_points(camera, rvec, tvec, uv)
        clouds.append(pts)
        poses.append(LaserPose(bname, lname, len(pts), [float(v) for v in rvec], [float(v) for v in tvec], reproj, name))
    if strict and skipped:
        raise InputError("; ".join(s["reason"] for s in skipped))
    if len(poses) < 2:
        why = "; ".join(s["reason"] for s in skipped) or "no usable pose"
        raise InputError(f"a laser plane needs at least 2 usable poses, got {len(poses)}: {why}")
    pts = np.vstack(clouds)
    pose_of = np.concatenate([np.full(len(c), i) for i, c in enumerate(clouds)])
    rng = np.random.default_rng(cfg.ransac_seed)
    mask = fit_plane_ransac(pts, cfg.ransac_threshold_m, cfg.ransac_iterations, rng)
    poses_in = np.unique(pose_of[mask])
    if len(poses_in) < 2:
        raise InputError(
            f"the stripe points of the poses do not share a plane: the best plane holds points of {len(poses_in)} pose only "
            f"(poses: {_names([p.laser_image for p in poses])})"
        )
    n, d, sv = fit_plane_lsq(pts[mask])
    if sv[1] < cfg.min_spread_ratio * sv[0]:
        raise InputError(
            f"degenerate laser poses: the stripe points are nearly collinear (spread ratio {sv[1] / sv[0]:.4f} < {cfg.min_spread_ratio}); "
            "tilt or move the board between poses so the stripe lines are not on one line"
        )
    res = pts @ n + d
    rms = float(np.sqrt(np.mean(res[mask] ** 2)))
    if rms > cfg.max_plane_rms_m:
        raise InputError(f"the laser points fit no plane: RMS {rms * 1000:.1f} mm > {cfg.max_plane_rms_m * 1000:.1f} mm")
    if d < 0:
        n, d = -n, -d
    plane = plane_from_normal_offset(n, d)
    for i, p in enumerate(poses):
        m = mask & (pose_of == i)
        p.inliers = int(m.sum())
        p.rms_m = float(np.sqrt(np.mean(res[m] ** 2))) if m.any() else None
    return LaserCalibration(
        plane=[float(v) for v in plane],
        normal=[float(v) for v in n],
        distance_m=float(d),
        rms_m=rms,
        n_points=int(mask.sum()),
        n_points_total=int(len(pts)),
        n_poses=len(poses_in),
        poses=poses,
        skipped=skipped,
        board=str(board),
        camera={"fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy, "dist": list(camera.dist)},
    )
