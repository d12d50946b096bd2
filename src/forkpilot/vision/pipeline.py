"""The road-verge tracker of paper §4: pre-processing, active zone, window features, Gaussian Bayes
segmentation adapted every frame, high-pass verge candidates inside a search margin, and weighted RLS
of x = a·y² + b·y + c.

Coordinates: the 320x240 working image, x = column, y = row, pixel centres at integers; the active
zone is rows 120..239, cut into 12x32 windows of 10x10 pixels. A verge position is the boundary
between the last non-road pixel and the first road pixel, so a road that starts at column j has its
left verge at x = j − 0.5.

Interpretation (pre-processing): P = B/255 + B/(R+G+B) is the shadow-attenuated blue band; the
paper's features are "the mean of the R and B values" of each window, so the paper method uses the
window means of R/255 and of P (the pre-processed B). Where R+G+B = 0, P = 0.

Interpretation (side): the tracker always works as if it tracked a LEFT verge (road to the right of
it). For the right verge the feature grids are mirrored (column u = 319 − x) and the result mirrored
back, so both sides run the identical code path.

Interpretation (candidates): the "simple high-pass filter" is the horizontal difference [−1, +1] of
the binary 12x32 segmented image restricted to the ego-road component (the connected road region
seeded at the bottom centre); a non-road -> road step is a candidate. When tracking, only candidates
within ``margin_px`` of the predicted verge count (the nearest per window row); at initialisation the
outermost step of each row is taken and a robust (trimmed) fit replaces the margin.

Interpretation (loss): the track is lost when fewer than ``min_points`` points are found, when the
weighted residual RMS exceeds ``max_rms_px``, when |a| exceeds ``max_abs_curvature``, when the
curve leaves the image by more than ``max_outside_px`` at the bottom row, or when the two classes are
not separated (Bhattacharyya distance below ``min_contrast``: a frame with no road in it). An
unusable frame (black, saturated, uniform) is a dropout: it is reported lost and the state kept.

Interpretation (verge beyond the image border; ``beyond_border``, the paper method): a row whose
ego road reaches the verge-side border has its verge at or beyond the border, so it gives no
point; the rows of that kind nearer than every point hold the fit beyond the border
(:meth:`VergeTracker._hold_beyond`); and a tracked frame without enough points keeps its
prediction when enough rows show road up to the border where the prediction lies beyond it
(:meth:`VergeTracker._beyond_border`), as in a tight bend towards the tracked verge.

Interpretation (coasting): a frame without enough support while tracking does not end the track at
once: for up to ``coast_frames`` consecutive frames the tracker reports its predicted verge (no
points, confidence halved per frame, ``reason`` "coasting: ...") and keeps its state, as a tracker's
predict-only step does; after that the verge is reported lost (null) and re-initialised. A lost track re-initialises
in the same frame from the road prior; only when that also fails is the frame reported lost.

Interpretation (forgetting): λ weighs a frame's points k frames back by λ^k. It is a property of
the frame spacing as much as of the road, so a method may set its own (``methods.*.forgetting``,
else ``tracker.forgetting``): the enhanced method's value was fitted leave one sequence out on
real frames a second apart, where the view moves metres between frames (docs/vision.md, sixth
accuracy round); the paper method and the node keep the tracker's.

Interpretation (confidence): q = (points/12) · exp(−(rms/max_rms)²) · (1 − exp(−B)) with B the
Bhattacharyya separation of the two classes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forkpilot.vision.classifier import GaussianBayes, inverse
from forkpilot.vision.config import MethodConfig, VisionConfig, default_config
from forkpilot.vision.rls import VergeRLS, regressor

WIDTH, HEIGHT = 320, 240
ZONE_TOP = 120
WIN = 10
GRID_ROWS, GRID_COLS = (HEIGHT - ZONE_TOP) // WIN, WIDTH // WIN  # 12, 32
ROW_CENTRES = ZONE_TOP + WIN * np.arange(GRID_ROWS) + (WIN - 1) / 2.0
COL_CENTRES = WIN * np.arange(GRID_COLS) + (WIN - 1) / 2.0
BOTTOM_ROW = HEIGHT - 1


@dataclass(frozen=True)
class Verge:
    """A verge estimate in the 320x240 working image."""

    coeffs: tuple[float, float, float]  # a, b, c of x = a·y² + b·y + c
    rows: tuple[int, int]  # row span supported by points
    points: np.ndarray  # (N, 2) float: x, y
    confidence: float
    rms_px: float

    def x_at(self, y: np.ndarray | float) -> np.ndarray:
        a, b, c = self.coeffs
        y = np.asarray(y, dtype=float)
        return a * y * y + b * y + c


@dataclass(frozen=True)
class FrameResult:
    verge: Verge | None
    windows: np.ndarray  # (12, 32) bool, road
    reason: str | None = None
    reinitialised: bool = False


def to_working(rgb: np.ndarray) -> np.ndarray:
    """Scale an (H, W, 3) uint8 RGB image to the 320x240 working image (area averaging down)."""
    import cv2

    h, w = rgb.shape[:2]
    if (w, h) == (WIDTH, HEIGHT):
        return rgb
    interp = cv2.INTER_AREA if (w >= WIDTH and h >= HEIGHT) else cv2.INTER_LINEAR
    return cv2.resize(rgb, (WIDTH, HEIGHT), interpolation=interp)


def to_working_zone(rgb: np.ndarray) -> np.ndarray:
    """The active zone (rows 120..239) of the 320x240 working image of an (H, W, 3) uint8 RGB
    frame, scaling only the lower half of the frame, which is all the tracker reads.

    When shrinking a frame of even height, area averaging of the lower half alone gives exactly
    the lower half of the scaled frame (the boundary between output rows 119 and 120 falls on
    source row H/2), at half the cost. At a non-integer ratio, for frames up to 1280x720, the
    zone is float32 levels in [0, 255]: the exact area means, not rounded to 8 bits, because
    OpenCV's float area resampling is faster there than its 8-bit one (480x360: 0.25 against
    0.36 ms). At integer ratios OpenCV's 8-bit path is much faster (640x480: 0.04 against
    0.24 ms), and so it is for larger frames, where converting to float costs more than it
    saves (3840x2160: 3.2 against 11 ms). Those frames, a 320x240 frame and enlarged frames give
    the uint8 zone of :func:`to_working`."""
    import cv2

    h, w = rgb.shape[:2]
    if (w, h) == (WIDTH, HEIGHT):
        return rgb[ZONE_TOP:]
    if w >= WIDTH and h >= HEIGHT and h % 2 == 0:
        half = rgb[h // 2 :]
        if (w % WIDTH or h % HEIGHT) and w * h <= 1280 * 720:
            half = half.astype(np.float32)
        return cv2.resize(half, (WIDTH, HEIGHT - ZONE_TOP), interpolation=cv2.INTER_AREA)
    return to_working(rgb)[ZONE_TOP:]


def to_working_zone_u8(rgb: np.ndarray, kern=None, scratch: "Scratch | None" = None) -> np.ndarray:
    """The active zone of :func:`to_working` (uint8, bit for bit ``to_working(rgb)[120:]``),
    scaling only the lower half of a frame of even height that is shrunk. Interpretation: the
    enhanced method's compiled passes take 8-bit zones, so a 480x360 frame goes through them
    rounded to 8 bits, as ``detect`` and ``eval`` feed it, instead of through the float path of
    :func:`to_working_zone`. A 3:2 shrink (480x360) runs the compiled
    :func:`forkpilot.vision.kernels.area_3to2_u8` when ``kern`` is given (OpenCV's 8-bit area
    resampling of the half frame costs about 0.36 ms there); ``scratch`` holds its zone."""
    import cv2

    h, w = rgb.shape[:2]
    if (w, h) == (WIDTH, HEIGHT):
        return rgb[ZONE_TOP:]
    if not (w >= WIDTH and h >= HEIGHT and h % 2 == 0):
        return to_working(rgb)[ZONE_TOP:]
    half = rgb[h // 2 :]
    if kern is not None and 2 * w == 3 * WIDTH and 2 * h == 3 * HEIGHT and rgb.dtype == np.uint8:
        scratch = scratch or Scratch()
        out = scratch("zone_u8", (HEIGHT - ZONE_TOP, WIDTH, 3), np.uint8)
        kern.area_3to2_u8(np.ascontiguousarray(half), out, scratch("area_v0", (3 * w,), np.uint16), scratch("area_v1", (3 * w,), np.uint16))
        return out
    return cv2.resize(half, (WIDTH, HEIGHT - ZONE_TOP), interpolation=cv2.INTER_AREA)


def preprocess(rgb: np.ndarray) -> np.ndarray:
    """The paper's P = B/255 + B/(R+G+B) per pixel, float32 in [0, 2]."""
    f = rgb.astype(np.float32)
    s = f.sum(axis=2)
    b = f[..., 2]
    return b / 255.0 + b / np.maximum(s, 1.0)


def _ratio_planes(zone: np.ndarray, features: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The zone as float32 RGB, the non-linear per-pixel planes (H, W, K) float32 the features need
    besides R, G, B: B/S, R/S, G/S (S = max(R+G+B, 1), so 0 for a black pixel), (S/765)² and the
    texture energy |∂I/∂x| + |∂I/∂y| of I = S/765 (central differences, reflected border), and
    their names."""
    import cv2

    f = zone if zone.dtype == np.float32 else zone.astype(np.float32)
    names = [n for k, n in (("p", "b/s"), ("rn", "r/s"), ("gn", "g/s"), ("std", "i2"), ("grad", "grad")) if k in features]
    if not names:
        return f, np.zeros(zone.shape[:2] + (1,), np.float32), names
    s = cv2.transform(f, np.ones((1, 3), np.float32))  # R+G+B in one SIMD pass
    i2 = cv2.multiply(s, s, scale=1.0 / (765.0 * 765.0)) if "i2" in names else None
    grad = None
    if "grad" in names:
        # texture energy: |dI/dx| + |dI/dy| of the intensity (S/765), one-pixel differences
        gx = cv2.Sobel(s, cv2.CV_32F, 1, 0, ksize=1, scale=1.0 / 765.0)
        gy = cv2.Sobel(s, cv2.CV_32F, 0, 1, ksize=1, scale=1.0 / 765.0)
        grad = np.abs(gx, out=gx)  # in place: the same sum without two temporaries
        grad += np.abs(gy, out=gy)
    cv2.max(s, 1.0, dst=s)  # a black pixel: float 0/0 would be NaN; its ratios are 0 (B = 0)
    planes = []
    for name in names:
        if name == "i2":
            planes.append(i2)
        elif name == "grad":
            planes.append(grad)
        else:
            # a contiguous channel divides 4x faster than the strided view f[..., c]
            ch = cv2.extractChannel(f, {"r/s": 0, "g/s": 1, "b/s": 2}[name])
            planes.append(np.divide(ch, s, out=ch))
    out = planes[0][..., None] if len(planes) == 1 else cv2.merge(planes)
    return f, out, names


def _rb_ratio_planes(zone: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 planes R, B/S, B of the zone (S = max(R+G+B, 1)): the B/S plane of
    :func:`_ratio_planes` written over G, so that one area resize gives every mean that R and P
    need. Area means are computed per channel, so each mean equals that of the separate planes
    (a test compares them)."""
    import cv2

    f = zone.astype(np.float32)  # always a copy: G is overwritten below
    s = cv2.transform(f, np.ones((1, 3), np.float32))
    cv2.max(s, 1.0, dst=s)
    b = cv2.extractChannel(f, 2)
    np.divide(b, s, out=b)
    cv2.insertChannel(b, f, 1)
    return f


def _assemble(rgb_mean: np.ndarray, ratio_mean: np.ndarray, names: list[str], features: tuple[str, ...]) -> np.ndarray:
    """Window features (..., D) from area means of R, G, B [0, 255] and of the ratio planes.

    Means are linear, so mean(P) = mean(B)/255 + mean(B/S) and mean(I) = (mean R + G + B)/765; the
    window std of intensity is sqrt(mean(I²) − mean(I)²)."""
    out = np.empty(rgb_mean.shape[:-1] + (len(features),))
    k255 = 1.0 / 255.0
    for k, name in enumerate(features):
        if name == "r":
            np.multiply(rgb_mean[..., 0], k255, out=out[..., k])
        elif name == "g":
            np.multiply(rgb_mean[..., 1], k255, out=out[..., k])
        elif name == "b":
            np.multiply(rgb_mean[..., 2], k255, out=out[..., k])
        elif name == "p":
            np.multiply(rgb_mean[..., 2], k255, out=out[..., k])
            out[..., k] += ratio_mean[..., names.index("b/s")]
        elif name == "rn":
            out[..., k] = ratio_mean[..., names.index("r/s")]
        elif name == "gn":
            out[..., k] = ratio_mean[..., names.index("g/s")]
        elif name == "grad":
            out[..., k] = ratio_mean[..., names.index("grad")]
        elif name == "std":
            i = rgb_mean.sum(axis=-1) * (1.0 / 765.0)
            out[..., k] = np.sqrt(np.maximum(ratio_mean[..., names.index("i2")] - i * i, 0.0))
    return out


def _area_mean(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    import cv2

    out = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    return out[..., None] if out.ndim == 2 else out


_RATIO_NAMES = (("p", "b/s"), ("rn", "r/s"), ("gn", "g/s"), ("std", "i2"), ("grad", "grad"))

_ASSEMBLE_ARGS: dict = {}  # the feature codes and ratio planes of assemble_bands per (features, ratio names)
_KERNELS: list = []  # [module] once loaded, [None] when numba failed: tried once per process


def compiled_kernels():
    """The compiled 8-bit passes (:mod:`forkpilot.vision.kernels`), imported, compiled or loaded
    from numba's cache and run once on a small zone at the first call; None, with one logged
    warning, when numba cannot be imported or a kernel cannot be compiled: the numpy path then
    gives the same arrays."""
    if not _KERNELS:
        try:
            from forkpilot.vision import kernels

            kernels.warm_up()
        except Exception as exc:  # any failure of an optional accelerator leaves the numpy path
            import logging

            logging.getLogger(__name__).warning("compiled vision kernels unavailable (%s: %s); using the numpy path", type(exc).__name__, exc)
            kernels = None
        _KERNELS.append(kernels)
    return _KERNELS[0]


class CompiledRef:
    """A handle on the compiled kernels that classifiers and the RLS of a compiled tracker hold
    (``kern``): it forwards attribute reads to :mod:`forkpilot.vision.kernels`, and a copy, a
    deep copy or a pickle of a tracker takes the handle along (a module itself cannot be deep
    copied, and the oracle evaluation and the scenarios deep-copy trackers)."""

    def __getattr__(self, name: str):
        return getattr(compiled_kernels(), name)

    def __deepcopy__(self, memo) -> "CompiledRef":
        return self

    def __copy__(self) -> "CompiledRef":
        return self

    def __reduce__(self):
        return (_compiled_ref, ())


def _compiled_ref() -> "CompiledRef | None":
    """The shared handle, None when the kernels are unavailable."""
    if compiled_kernels() is None:
        return None
    if not _REF:
        _REF.append(CompiledRef())
    return _REF[0]


_REF: list = []


def _compiled_features8(kern, zone: np.ndarray, names: list[str], paint: tuple[int, float], scratch: "Scratch", sums: np.ndarray):
    """The band means (3 + K, 12, 320) into ``sums`` of a paint-suppressed 8-bit zone, and the
    original pixels' uint16 band sums and band means, by the compiled kernels: the same arrays as
    the numpy path of :class:`ZoneFeatures` (tests compare them)."""
    zone = np.ascontiguousarray(zone)
    shape = zone.shape
    painted = scratch("paint_out", shape, np.uint8)
    kern.paint_open_u8(zone, int(paint[0]), int(paint[0]) // 2, float(paint[1]), painted, scratch("paint_row", (3 * shape[1],), np.uint8))
    ints, scaled = scratch("rgb_band_ints", (GRID_ROWS, WIDTH, 3), np.uint16), scratch("rgb_band", (GRID_ROWS, WIDTH, 3))
    kern.band_sums_u8(painted, ints, scaled)
    sums[:3] = scaled.transpose(2, 0, 1)
    if names:
        codes = np.array([kern.RATIO_CODES[n] for n in names], np.int64)
        kern.ratio_band_sums_u8(painted, codes, scratch("sum16", shape[:2], np.int16), scratch("ratio_row", (shape[1],)), sums[3:])
    raw_sums, raw_band = scratch("raw_band_sums16", (GRID_ROWS, WIDTH, 3), np.uint16), scratch("raw_band", (GRID_ROWS, WIDTH, 3))
    kern.band_sums_u8(zone, raw_sums, raw_band)
    return raw_sums, raw_band


class Scratch:
    """Arrays reused from frame to frame, one per name (reallocated when the shape or type
    changes). A fresh 0.15-0.5 MB plane per frame is fresh memory from the allocator, and the
    page faults of its first touch cost more than the arithmetic on it (the ratio planes: 724
    against 157 µs per frame); the tracker keeps one of these and nothing read from a frame's
    planes outlives that frame."""

    def __init__(self) -> None:
        self._arrays: dict[str, np.ndarray] = {}

    def __call__(self, name: str, shape: tuple[int, ...], dtype=np.float32) -> np.ndarray:
        a = self._arrays.get(name)
        if a is None or a.shape != shape or a.dtype != dtype:
            a = self._arrays[name] = np.empty(shape, dtype)
        return a


def _band_sums(img: np.ndarray, out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sums over each window row's 10 pixel rows of an (120, W, C) image into ``out`` (12, W, C)
    float32, and the same sums in 16-bit integers for an 8-bit image (exact: at most 2550; else
    ``out`` again)."""
    flat = img.reshape(GRID_ROWS, WIN, -1)
    o = out.reshape(GRID_ROWS, -1)
    if img.dtype == np.uint8:
        ints = flat.sum(axis=1, dtype=np.uint16)
        np.copyto(o, ints)
        return out, ints.reshape(out.shape)
    flat.sum(axis=1, dtype=np.float32, out=o)
    return out, out


def _ratio_stack(zone: np.ndarray, names: list[str], scratch: Scratch) -> np.ndarray:
    """The non-linear planes of :func:`_ratio_planes` (B/S, R/S, G/S, (S/765)², texture energy) of
    a float32 zone as one planar float32 stack (K, 120, 320), each plane written in place."""
    import cv2

    hw = zone.shape[:2]
    out = scratch("ratio", (len(names),) + hw)
    if not names:
        return out
    if zone.dtype == np.float32:
        f = zone
    else:
        f = scratch("f32", zone.shape)
        np.copyto(f, zone)
    s = cv2.transform(f, np.ones((1, 3), np.float32), dst=scratch("sum", hw))
    for k, name in enumerate(names):
        if name == "i2":
            cv2.multiply(s, s, dst=out[k], scale=1.0 / (765.0 * 765.0))
        elif name == "grad":
            gx = cv2.Sobel(s, cv2.CV_32F, 1, 0, dst=scratch("gx", hw), ksize=1, scale=1.0 / 765.0)
            gy = cv2.Sobel(s, cv2.CV_32F, 0, 1, dst=scratch("gy", hw), ksize=1, scale=1.0 / 765.0)
            np.abs(gx, out=out[k])
            out[k] += np.abs(gy, out=gy)
    cv2.max(s, 1.0, dst=s)  # a black pixel: its ratios are 0 (B = 0), not NaN
    ch = scratch("channel", hw)
    for k, name in enumerate(names):
        if name in ("r/s", "g/s", "b/s"):
            np.divide(cv2.extractChannel(f, {"r/s": 0, "g/s": 1, "b/s": 2}[name], dst=ch), s, out=out[k])
    return out


def _ratio_band_sums8(zone: np.ndarray, names: list[str], scratch: Scratch, out: np.ndarray) -> None:
    """10-row band sums (K, 12, 320) of the planes of :func:`_ratio_stack` for an 8-bit zone, in
    integers where they are integers: S = R+G+B in int16, the texture energy as the integer
    |ΔS| sums scaled by 1/765 once per band (not per pixel), the ratios divided from the 8-bit
    planes without a float copy of the zone."""
    import cv2

    hw = zone.shape[:2]
    r8, g8, b8 = cv2.split(zone)
    s = np.add(r8, g8, out=scratch("sum16", hw, np.int16), dtype=np.int16)  # numpy: OpenCV's mixed-depth add costs 2.5x
    s += b8
    planes = scratch("ratio", (len(names),) + hw)
    sf = None
    for k, name in enumerate(names):
        if name == "grad":
            # central differences with OpenCV's default reflected border: 0 on the border rows and columns
            g, gy = scratch("grad16", hw, np.int16), scratch("grad16y", hw, np.int16)
            g[:, 0] = 0
            g[:, -1] = 0
            np.subtract(s[:, 2:], s[:, :-2], out=g[:, 1:-1])
            np.abs(g, out=g)
            gy[0] = 0
            gy[-1] = 0
            np.subtract(s[2:], s[:-2], out=gy[1:-1])
            np.abs(gy, out=gy)
            g += gy  # at most 2·765, so a band sums to at most 15300: int16 still
            out[k] = g.reshape(GRID_ROWS, WIN, hw[1]).sum(axis=1, dtype=np.int16)
            out[k] *= np.float32(1.0 / 765.0)
            continue
        if sf is None:
            sf = scratch("sum", hw)
            np.copyto(sf, s)
        if name == "i2":
            cv2.multiply(sf, sf, dst=planes[k], scale=1.0 / (765.0 * 765.0))
    if any(n in ("r/s", "g/s", "b/s") for n in names):
        cv2.max(sf, 1.0, dst=sf)  # a black pixel: its ratios are 0 (B = 0), not NaN
        for k, name in enumerate(names):
            if name in ("r/s", "g/s", "b/s"):
                np.divide({"r/s": r8, "g/s": g8, "b/s": b8}[name], sf, out=planes[k])
    for k, name in enumerate(names):
        if name != "grad":
            planes[k].reshape(GRID_ROWS, WIN, hw[1]).sum(axis=1, out=out[k])


class ZoneFeatures:
    """Window features of one active zone, and (lazily) the 10-row band profile at given columns.

    With band profiles (the enhanced method) every mean comes from one pass of row sums: the
    10-row band sums of R, G, B and of the ratio planes, and the window sums as the sums of 10
    band columns. Interpretation: a window mean is then the mean of its band means, equal to the
    direct mean up to float32 rounding (a test compares them with float64 means)."""

    def __init__(self, zone: np.ndarray, features: tuple[str, ...], bands: bool = True, paint: tuple[int, float] = (0, 0.0), scratch: Scratch | None = None, compiled: bool = False) -> None:
        """``bands`` = False: the band profiles will not be asked for, which lets the paper's
        features (R and P, which need neither G nor a band) come from a single area resize.
        ``paint`` = (kernel px, contrast): lane paint is taken out of the features and the band
        profiles first (:func:`forkpilot.vision.paint.suppress_paint`; kernel < 2: off), while
        :meth:`band_rgb` keeps the original pixels. ``scratch``: the caller's reused arrays
        (band profiles only), which the next frame's features overwrite. ``compiled``: an 8-bit
        zone with band profiles and paint suppression goes through the compiled kernels
        (:func:`compiled_kernels`) when they are available; the arrays are the same."""
        self.features = features
        self._band_cache: tuple[np.ndarray, np.ndarray] | None = None
        self._band_feats: np.ndarray | None = None
        self._kern = False  # True when this zone went through the compiled kernels (a flag: a module does not copy)
        raw = zone
        if compiled and bands and paint[0] >= 2 and zone.dtype == np.uint8 and zone.shape == (HEIGHT - ZONE_TOP, WIDTH, 3) and "std" not in features and (kern := compiled_kernels()) is not None:
            import cv2

            scratch = scratch or Scratch()
            self._names = [n for k, n in _RATIO_NAMES if k in features]
            self._kern = True
            sums = scratch("band_sums", (3 + len(self._names), GRID_ROWS, WIDTH))
            self._raw_sums, self._raw_band = _compiled_features8(kern, zone, self._names, paint, scratch, sums)
            self._finish(sums, len(self._names), scratch, cv2)
            return
        if paint[0] >= 2:
            from forkpilot.vision.paint import suppress_paint

            zone = suppress_paint(zone, paint[0], paint[1], scratch if bands else None)
        if not bands and "p" in features and set(features) <= {"r", "b", "p"}:
            self._names = ["b/s"]
            m = _area_mean(_rb_ratio_planes(zone), (GRID_COLS, GRID_ROWS))  # R, B/S, B
            self.windows = _assemble(m, m[..., 1:2], self._names, features)
            return
        if not bands:
            f, ratio, self._names = _ratio_planes(zone, features)
            self.windows = _assemble(_area_mean(f, (GRID_COLS, GRID_ROWS)), _area_mean(ratio, (GRID_COLS, GRID_ROWS)), self._names, features)
            return
        import cv2

        scratch = scratch or Scratch()
        self._names = [n for k, n in _RATIO_NAMES if k in features]
        k = len(self._names)
        rgb_sum, rgb_ints = _band_sums(zone, scratch("rgb_band", (GRID_ROWS, WIDTH, 3)))
        sums = scratch("band_sums", (3 + k, GRID_ROWS, WIDTH))
        sums[:3] = rgb_sum.transpose(2, 0, 1)
        if k and zone.dtype == np.uint8:
            _ratio_band_sums8(zone, self._names, scratch, sums[3:])
        elif k:
            _ratio_stack(zone, self._names, scratch).reshape(k, GRID_ROWS, WIN, WIDTH).sum(axis=2, out=sums[3:])
        sums *= np.float32(1.0 / WIN)
        planes = sums.transpose(1, 2, 0)  # (12, 320, 3 + K) views: R, G, B, then the ratio planes
        if raw is zone:
            self._raw_sums, self._raw_band = rgb_ints, planes[..., :3]
        else:
            raw_sums, self._raw_sums = _band_sums(raw, scratch("raw_band_sums", (GRID_ROWS, WIDTH, 3)))
            self._raw_band = np.multiply(raw_sums, np.float32(1.0 / WIN), out=scratch("raw_band", (GRID_ROWS, WIDTH, 3)))
        self._finish(sums, k, scratch, cv2)

    def _finish(self, sums: np.ndarray, k: int, scratch: "Scratch", cv2) -> None:
        """The window features from the band means (3 + K, 12, 320)."""
        # the window means as the means of 10 band means: one float area resize of the stacked bands
        # (one call: each output is the mean of 10 adjacent columns of one band row)
        win = cv2.resize(sums.reshape(-1, WIDTH), (GRID_COLS, (3 + k) * GRID_ROWS), dst=scratch("window_means", ((3 + k) * GRID_ROWS, GRID_COLS)), interpolation=cv2.INTER_AREA).reshape(3 + k, GRID_ROWS, GRID_COLS)
        planes = sums.transpose(1, 2, 0)
        self._band_cache = (planes[..., :3], planes[..., 3:])
        self._band_stack = sums
        if self._kern:
            self.windows = self._assemble_compiled(win)
            return
        w = win.transpose(1, 2, 0)
        features = self.features
        self.windows = _assemble(w[..., :3], w[..., 3:], self._names, features)

    def _assemble_compiled(self, sums: np.ndarray) -> np.ndarray:
        """:func:`_assemble` of the means (3 + K, H, W) by the compiled kernel: the same array."""
        kern = compiled_kernels()
        key = (tuple(self.features), tuple(self._names))
        if (args := _ASSEMBLE_ARGS.get(key)) is None:
            ratio = dict(_RATIO_NAMES)
            args = _ASSEMBLE_ARGS[key] = (np.array([kern.ASSEMBLE_CODES[n] for n in self.features], np.int64), np.array([self._names.index(ratio[n]) if n in ratio else 0 for n in self.features], np.int64))
        codes, planes = args
        out = np.empty(sums.shape[1:] + (len(self.features),))
        kern.assemble_bands(sums, codes, planes, out)
        return out

    def _bands(self) -> tuple[np.ndarray, np.ndarray]:
        """Band means (12, 320, ·) of the RGB and ratio planes, computed once per frame."""
        if self._band_cache is None:
            raise RuntimeError("these zone features were built without band profiles (bands=False)")
        return self._band_cache

    def band_rgb(self, rows: np.ndarray | None, cols: np.ndarray | None) -> np.ndarray:
        """Mean R, G, B [0, 255] (K, M, 3) over the 10 pixel rows of window row ``rows[k]`` at pixel
        columns ``cols[k, :]``, of the original pixels (before any paint suppression); all
        (12, 320, 3) when ``rows`` is None."""
        if self._band_cache is None:
            raise RuntimeError("these zone features were built without band profiles (bands=False)")
        if rows is None:
            return self._raw_band  # every row and column (read only: the tracker's reused arrays)
        return self._raw_band[rows[:, None], cols]

    def band_rgb_sums(self) -> np.ndarray:
        """The sums (12, 320, 3) over each band's 10 pixel rows of the original R, G, B: uint16
        for an 8-bit zone, else float32 (read only: the tracker's reused arrays)."""
        if self._band_cache is None:
            raise RuntimeError("these zone features were built without band profiles (bands=False)")
        return self._raw_sums

    def band(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Features (K, M, D) of the 10-row band of window row ``rows[k]`` at pixel columns
        ``cols[k, :]``, each the mean over the band's 10 pixel rows of one pixel column."""
        return self.band_features()[rows[:, None], cols]

    def band_features(self) -> np.ndarray:
        """Features (12, 320, D) of every band column (read only)."""
        if self._band_feats is None:
            # the features of every band column at once: _assemble is elementwise, so a gather from
            # it equals _assemble of the gathered means (a test compares them), and the tracked
            # attempt and the rival gather from one array
            rgb, ratio = self._bands()
            if self._kern:
                self._band_feats = self._assemble_compiled(self._band_stack)
            else:
                self._band_feats = _assemble(rgb, ratio, self._names, self.features)
        return self._band_feats


def window_features(zone: np.ndarray, features: tuple[str, ...]) -> np.ndarray:
    """Window means (12, 32, D) of the active zone (120, 320, 3) uint8."""
    return ZoneFeatures(zone, features).windows


def frame_problem(rgb: np.ndarray, zone_only: bool = False) -> str | None:
    """Why a frame (or, with ``zone_only``, its active zone) cannot be used (None when it can)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        return f"expected a colour image (H, W, 3), got shape {tuple(rgb.shape)}"
    import cv2

    zone = rgb if zone_only else rgb[ZONE_TOP:]
    mean_c, std_c = cv2.meanStdDev(zone)
    mean = sum(mean_c.ravel().tolist()) / 3.0
    if mean < 4.0:
        return "frame is black (mean level below 4/255)"
    if mean > 251.0:
        return "frame is saturated (mean level above 251/255)"
    if max(std_c.ravel().tolist()) < 1.0:
        return "frame is uniform (no contrast in the active zone)"
    return None


def _ego_component(road: np.ndarray, prior: np.ndarray, fill_holes: bool) -> np.ndarray:
    """The road component seeded by the prior region (a mask, or its flat window indices), or the
    largest touching the bottom rows."""
    import cv2

    n, labels = cv2.connectedComponents(road.view(np.uint8), connectivity=4)  # a bool array is 0/1 bytes
    if n <= 1:
        return np.zeros_like(road)
    counts = np.bincount(labels[prior] if prior.dtype == bool else labels.ravel().take(prior), minlength=n)
    counts[0] = 0
    best = int(counts.argmax())
    if counts[best] == 0:
        bottom = np.bincount(labels[-3:].ravel(), minlength=n)
        bottom[0] = 0
        best = int(bottom.argmax())
        if bottom[best] == 0:
            return np.zeros_like(road)
    comp = labels == best
    if fill_holes:
        # a hole is a 4-connected non-road region that does not reach the grid's border
        nh, holes = cv2.connectedComponents((~comp).astype(np.uint8), connectivity=4)
        if nh > 2:
            inner = np.ones(nh, dtype=bool)
            # labels on the border are not holes (indexing with repeats: no np.unique needed)
            inner[holes[0]] = False
            inner[holes[-1]] = False
            inner[holes[:, 0]] = False
            inner[holes[:, -1]] = False
            inner[0] = False
            comp = comp | inner[holes]
    return comp


_TRIPLES: dict[int, np.ndarray] = {}
_TRIPLE_COLS: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_RIDGE3 = 1e-9 * np.eye(3)
_PHI_CENTRES = regressor(ROW_CENTRES).T  # (12, 3): the regressor of the window-row centres, fixed
_PHI_BOTTOM = regressor(np.array([float(BOTTOM_ROW)]))[:, 0]  # keeps the 3x3 normal equations solvable for degenerate point sets
_LEAN_BOTTOM = np.diff(regressor(np.array([BOTTOM_ROW - 0.5, BOTTOM_ROW + 0.5])), axis=1)[:, 0]  # dx/dy at the bottom row = this · θ (exact: φ is quadratic)
_X_STEP = WIN * np.arange(1, GRID_COLS) - 0.5  # boundary left of window column j = 1..31
_GRID_ROW_INDEX = np.arange(GRID_ROWS)
_STEP_PAIR = np.array([[0], [1]])  # flat offsets of the two windows across a step
_SPAN_OFFS = np.arange(2 * WIN)[None, :]  # the 20 columns around a window boundary
_SNAP_H = 3  # half width of the edge snap's step detector [px]
_NO_PREDICTION = np.zeros(GRID_ROWS)  # the compiled step search's argument when it takes the first step


def _triples(n: int) -> np.ndarray:
    """All index triples of n points, (C(n, 3), 3)."""
    if n not in _TRIPLES:
        from itertools import combinations

        _TRIPLES[n] = np.array(list(combinations(range(n), 3)), dtype=np.intp)
    return _TRIPLES[n]


def _triple_cols(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three columns of :func:`_triples` as contiguous arrays (a gather from a strided column
    costs more than the arithmetic it feeds)."""
    if n not in _TRIPLE_COLS:
        t = _triples(n)
        _TRIPLE_COLS[n] = (t[:, 0].copy(), t[:, 1].copy(), t[:, 2].copy())
    return _TRIPLE_COLS[n]


def _hypotheses(s: np.ndarray, x: np.ndarray, i: np.ndarray, j: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(γ, β, α) (3, m) of the quadratic x = γ + β·s + α·s² through the points i, j, k of (s, x),
    from Newton's divided differences: the closed form of the 3x3 Vandermonde solve, without a
    LAPACK call per triple. Repeated s give non-finite columns; a finite α implies finite γ, β."""
    si, sj, sk = s[i], s[j], s[k]
    xi = x[i]
    fij = x[j] - xi
    fij /= sj - si
    fjk = x[k] - x[j]
    fjk /= sk - sj
    out = np.empty((3, len(i)))
    alpha = np.subtract(fjk, fij, out=out[2])
    alpha /= sk - si
    beta = np.multiply(alpha, si + sj, out=out[1])
    np.subtract(fij, beta, out=beta)
    fij *= si
    np.subtract(xi, fij, out=out[0])
    si *= alpha
    si *= sj
    out[0] += si
    return out


def _interpolants(s: np.ndarray, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """:func:`_hypotheses` of the index triples ``idx`` (m, 3), as (m, 3) rows (γ, β, α)."""
    return _hypotheses(s, x, idx[:, 0], idx[:, 1], idx[:, 2]).T


class VergeTracker:
    """One verge track over a sequence of frames. ``process`` takes a 320x240 RGB uint8 frame."""

    def __init__(self, side: str = "right", method: str = "enhanced", config: VisionConfig | None = None) -> None:
        if side not in ("right", "left"):
            raise ValueError(f"side must be 'right' or 'left', got {side!r}")
        self.config = config or default_config()
        self.side = side
        self.method_name = method
        self.method: MethodConfig = self.config.method(method)
        t = self.config.tracker
        self.rls = VergeRLS(t.forgetting if self.method.forgetting is None else self.method.forgetting, t.initial_variance)
        p = self.config.prior
        prior = np.zeros((GRID_ROWS, GRID_COLS), dtype=bool)
        half = max(1, int(round(GRID_COLS * p.centre_fraction / 2)))
        prior[GRID_ROWS - p.rows :, GRID_COLS // 2 - half : GRID_COLS // 2 + half] = True
        self.prior = prior
        # the road seed's window indices, the other windows' and how many of those seed non-road
        others = np.nonzero(~prior.ravel())[0]
        k = max(self.config.classifier.min_samples, int(round(p.nonroad_fraction * len(others))))
        self._seed = (np.nonzero(prior.ravel())[0], others, min(k, len(others) - 1))
        self._scratch = Scratch()
        # the compiled passes serve only the band profiles with paint suppression (the enhanced
        # method); built here, so that the first frame does not pay for numba's import and compile
        self._compiled = bool(self.method.refine_subwindow and self.method.paint_open_px >= 2)
        if self._compiled:
            self.rls.kern = _compiled_ref()
        self.reset()

    def reset(self) -> None:
        self.rls.reset()
        self.tracking = False
        self.classifier = self._new_classifier()
        self._supervised: np.ndarray | None = None
        self._coasted = 0
        self._beyond = 0
        self._last: Verge | None = None

    def _new_classifier(self) -> GaussianBayes:
        """An unfitted classifier of the method, with the compiled kernels when this tracker runs
        them (every classifier of the track descends from one of these or from the prior's)."""
        c = GaussianBayes(self.method.classifier, self.config.classifier.regularisation)
        if self._compiled:
            c.kern = _compiled_ref()
        return c

    def supervise(self, road_mask: np.ndarray) -> None:
        """A supervised indication for the next (re-)initialisation: a 320x240 road mask (non-zero =
        road). The classifier's first discriminant functions are then fitted on the windows it marks
        (≥ 50 % road) instead of the bottom-centre prior. Raises ValueError on a NaN or a mask of the
        wrong shape, or one that marks no road or only road."""
        m = np.asarray(road_mask)
        if m.shape != (HEIGHT, WIDTH):
            raise ValueError(f"supervision mask must be {WIDTH}x{HEIGHT}, got shape {m.shape}")
        if np.issubdtype(m.dtype, np.floating) and not np.isfinite(m).all():
            raise ValueError("supervision mask contains NaN or infinite values")
        frac = (m[ZONE_TOP:] != 0).reshape(GRID_ROWS, WIN, GRID_COLS, WIN).mean(axis=(1, 3))
        road = frac >= 0.5
        n = self.config.classifier.min_samples
        if road.sum() < n or (~road).sum() < n:
            raise ValueError(f"supervision mask must mark at least {n} road and {n} non-road windows in the active zone")
        self._supervised = road
        self.tracking = False

    # -------------------------------------------------------------- classification

    def _prior_classifier(self, feats: np.ndarray) -> GaussianBayes:
        """Initial discriminant functions from the road prior: the bottom-centre windows are road;
        the ``nonroad_fraction`` of the other windows farthest (Mahalanobis) from them are non-road.

        Interpretation: this is the paper's "alternative algorithm" for the first iteration; a
        fraction rather than a fixed distance threshold adapts to each image's contrast."""
        c = self._new_classifier()
        x = feats.reshape(-1, feats.shape[-1])
        seed, others, k = self._seed
        n1 = len(seed)
        if self._compiled and (kern := compiled_kernels()) is not None:
            means, covs = np.empty((2, x.shape[1])), np.empty((2, x.shape[1], x.shape[1]))
            kern.prior_stats(np.ascontiguousarray(x), seed, others, k, float(self.config.classifier.regularisation), means, covs)
            c.set_stats(means, covs, np.array([k / (k + n1), n1 / (k + n1)]))
            return c
        m1, c1 = GaussianBayes.class_stats(x.take(seed, axis=0))
        d = x.take(others, axis=0)
        d -= m1
        maha = ((d @ inverse(c1 + self.config.classifier.regularisation * np.eye(len(m1)))) * d) @ np.ones(len(m1))
        m0, c0 = GaussianBayes.class_stats(x.take(others[np.argpartition(-maha, k)[:k]], axis=0))
        # what fit() would give on the seed (road) and the k farthest windows (non-road)
        c.set_stats(np.array([m0, m1]), np.array([c0, c1]), np.array([k / (k + n1), n1 / (k + n1)]))
        return c

    def _frame_prior(self, feats: np.ndarray) -> GaussianBayes:
        """:meth:`_prior_classifier` of the current frame, computed at most once per frame (the
        blend, the rival and a re-initialisation all use it). The attempts only read it."""
        if self._prior_cache is None:
            self._prior_cache = self._prior_classifier(feats)
        return self._prior_cache

    def _segment(self, feats: np.ndarray, classifier: GaussianBayes) -> tuple[np.ndarray, np.ndarray]:
        score = classifier.score(feats)
        road = score > 0
        if self._compiled and (kern := compiled_kernels()) is not None:
            comp = np.empty((GRID_ROWS, GRID_COLS), bool)
            kern.ego_component(np.ascontiguousarray(road), self._seed[0], bool(self.method.fill_holes), comp)
            return comp, score
        comp = _ego_component(road, self._seed[0], self.method.fill_holes)
        return comp, score

    # -------------------------------------------------------------- verge points

    def _candidates(self, comp: np.ndarray, score: np.ndarray, band_score: np.ndarray | None, predicted: np.ndarray | None, min_rows: int = 0):
        """Verge points (rows y, columns x, weights) from the high-pass filtered segmented image;
        None when fewer than ``min_rows`` window rows have a candidate (before any refinement)."""
        if self._compiled and (kern := compiled_kernels()) is not None:
            rows, jj = np.empty(GRID_ROWS, np.int64), np.empty(GRID_ROWS, np.int64)
            n = kern.step_candidates(np.ascontiguousarray(comp), bool(self.method.beyond_border), predicted is not None, _NO_PREDICTION if predicted is None else predicted, float(self.config.tracker.margin_px), rows, jj)
            if n < min_rows:
                return None
            rows, jj = rows[:n], jj[:n]
        else:
            rows, jj = self._steps(comp, predicted)
            if len(rows) < min_rows:
                return None
        return self._refined(rows, jj, score, band_score)

    def _steps(self, comp: np.ndarray, predicted: np.ndarray | None):
        """The numpy form of the step search (the reference of the compiled one)."""
        steps = comp[:, 1:] & ~comp[:, :-1]  # [-1, +1] along each row: non-road -> road at column j+1
        if self.method.beyond_border:
            # a row whose ego road reaches the border on the verge's side has its verge at or
            # beyond that border: a step inside it is the edge of a hole in the road, not the verge
            steps &= ~comp[:, :1]
        if predicted is None:
            # outermost step of each row (the ego road's edge)
            valid = steps.any(axis=1)
            j = steps.argmax(axis=1)
        else:
            dist = _X_STEP[None, :] - predicted[:, None]
            np.abs(dist, out=dist)
            steps &= dist <= self.config.tracker.margin_px  # a NaN prediction finds no step
            dist[~steps] = np.inf
            j = dist.argmin(axis=1)
            valid = steps.any(axis=1)
        rows = np.nonzero(valid)[0]
        return rows, j[rows] + 1  # window column where the road starts

    def _refined(self, rows: np.ndarray, jj: np.ndarray, score: np.ndarray, band_score):
        x = WIN * jj - 0.5
        if band_score is not None and len(rows) and (fast := self._refined_compiled(rows, jj, band_score)) is not None:
            x = fast
        elif band_score is not None and len(rows):
            # place the step inside the 20 px span around the window boundary: the number of
            # non-road columns of the 10-row band profile in that span (a robust step fit)
            span = (WIN * jj - WIN)[:, None] + _SPAN_OFFS  # np.clip's dispatch costs more than the two ufuncs
            np.minimum(np.maximum(span, 0, out=span), WIDTH - 1, out=span)
            nonroad = band_score(rows, span) <= 0
            x = (WIN * jj - WIN).astype(float) + nonroad.sum(axis=1) - 0.5
        if self.method.edge_snap_px > 0 and band_score is not None and len(rows):
            x = self._edge_snap(rows, x)
        # weight: the posterior contrast across the step (sigmoid of the two windows' scores)
        # |σ(a) − σ(b)| = |tanh(a/2) − tanh(b/2)| / 2, bounded for any score
        t = score.ravel().take(GRID_COLS * rows + jj - _STEP_PAIR)  # (2, K): the road window, then its left neighbour
        t *= 0.5
        np.tanh(t, out=t)
        w = t[0] - t[1]
        np.abs(w, out=w)
        w *= 0.5
        return ROW_CENTRES[rows], x, np.where(w >= 0.1, w, 0.1)  # also for a NaN contrast

    def _refined_compiled(self, rows: np.ndarray, jj: np.ndarray, band_score) -> np.ndarray | None:
        """The sub-window step positions of :meth:`_refined` by the compiled kernel, for a linear
        classifier; None (the numpy form runs) otherwise or without the kernels."""
        source = getattr(band_score, "source", None)
        if source is None or not self._compiled or (kern := compiled_kernels()) is None:
            return None
        classifier, zf = source
        c = classifier._prepared()
        if c[0] != "linear":
            return None
        x = np.empty(len(rows))
        kern.refine_points(zf.band_features(), c[1], float(c[2]), rows.astype(np.int64, copy=False), jj.astype(np.int64, copy=False), bool(self._mirrored), WIN, x, np.empty((len(rows), 2 * WIN)))
        return x

    def _consensus(self, y: np.ndarray, x: np.ndarray, w: np.ndarray, phi: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """Indices of the points that agree with the best quadratic through any three of them
        (exhaustive RANSAC: at most C(12, 3) = 220 hypotheses, solved at once); hypotheses with an
        implausible curvature are not considered. With ``min_lean`` > 0 neither are hypotheses
        whose direction at the bottom row is implausible (:meth:`_lean_ok`), unless no hypothesis
        is plausible, when the screen is dropped. Returns (indices, screened): whether the
        direction screen was applied, so that the fit may then be held to it as well."""
        import cv2

        n = len(y)
        if n <= 3:
            return np.arange(n), False
        phi = regressor(y).T if phi is None else phi  # (n, 3)
        if self._compiled and (kern := compiled_kernels()) is not None:
            keep = np.empty(n, np.int64)
            count, screened = kern.consensus(np.ascontiguousarray(phi.T), np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(w, dtype=float), float(self.config.tracker.max_abs_curvature * 3600.0), float(self.method.min_lean), _LEAN_BOTTOM, float(self.config.tracker.inlier_px), keep)
            return keep[:count], bool(screened)
        pw = phi.T * w
        a_max = self.config.tracker.max_abs_curvature * 3600.0
        lean = self.method.min_lean
        tol = self.config.tracker.inlier_px
        # shortcut: when the weighted least-squares fit of all points already has every point
        # within the inlier tolerance (and passes the same screens), all points are the consensus
        with np.errstate(all="ignore"):
            solved, th = cv2.solve(pw @ phi + _RIDGE3, (pw @ x)[:, None], flags=cv2.DECOMP_CHOLESKY)  # weighted normal equations
            th = th[:, 0]
            fits = solved and abs(th[2]) <= a_max and np.abs(phi @ th - x).max() <= tol  # NaN fails both
            if fits and (lean <= 0 or bool(self._lean_ok(th))):
                return np.arange(n), lean > 0
            theta = _hypotheses(phi[:, 1], x, *_triple_cols(n))  # (3, m)
        ok = np.abs(theta[2]) <= a_max  # also drops the non-finite hypotheses
        screened = False
        if lean > 0:
            plausible = ok & self._lean_ok(theta)
            if plausible.any():
                ok, screened = plausible, True
            elif fits:
                return np.arange(n), False  # nothing plausible: the unscreened shortcut
        if not ok.any():
            return np.arange(n), screened
        res = phi @ theta[:, ok]  # (n, m)
        res -= x[:, None]
        np.abs(res, out=res)
        inl = res <= tol
        res *= inl
        score = w @ inl - 1e-3 * res.sum(axis=0)
        return np.nonzero(inl[:, int(score.argmax())])[0], screened

    def _lean_ok(self, theta: np.ndarray) -> np.ndarray:
        """Whether each state (3,) or (3, m) leans towards the road by at least ``min_lean`` at the bottom
        row: dx/dy ≤ −min_lean in the tracker's left-verge frame.

        Interpretation (geometry): the truck drives on the road, so the verge passes beside it,
        at least half the truck's width from the camera's axis. On flat ground a straight line
        parallel to the truck axis at lateral distance d projects to an image line of slope
        −d·cos(pitch)/h (camera height h); ``min_lean`` is that slope for d = half the truck width
        through the vehicle's camera mount (a test checks it). A point set that implies a verge
        leaning less, or the other way, runs under the truck: a pole, a parked car's flank or a
        lane line seen across. The bound assumes the truck roughly parallel to the verge: with
        this mount a line at d = 0.55 m converging at 10° (20°) leans 0.25 (0.20), so a verge
        that close and that steep is screened out too. The bottom row is the nearest to the
        truck, where a bend changes the direction least."""
        return _LEAN_BOTTOM @ theta <= -self.method.min_lean

    def _check(self, y: np.ndarray, x: np.ndarray, w: np.ndarray, phi: np.ndarray | None = None) -> tuple[str | None, float]:
        t = self.config.tracker
        if len(y) < t.min_points:
            return f"too few verge points ({len(y)} < {t.min_points})", float("nan")
        r = (self.rls.predict(y) if phi is None else phi.T @ self.rls.theta) - x
        r *= r
        rms = math.sqrt(float(w @ r) / float(w.sum()))  # NaN stays NaN
        a = float(self.rls.theta[2]) / 3600.0  # the pixel-row a of theta_to_coeffs, (1/60)² α
        if not np.isfinite(rms) or rms > t.max_rms_px:
            return f"verge residual RMS {rms:.1f} px above {t.max_rms_px:g} px", rms
        if abs(a) > t.max_abs_curvature:
            return f"implausible verge curvature |a| = {abs(a):.4f} above {t.max_abs_curvature:g}", rms
        xb = float(_PHI_BOTTOM @ self.rls.theta)
        if xb < -t.max_outside_px or xb > WIDTH - 1 + t.max_outside_px:
            return f"verge leaves the image at the bottom row (x = {xb:.0f} px)", rms
        return None, rms

    # -------------------------------------------------------------- one frame

    def _attempt(self, feats, band, classifier: GaussianBayes, tracking: bool, min_rows: int = 0):
        """Segment, find points, update the state. Returns (comp, score, points, problem, rms, clf).
        ``min_rows`` (tracking only): give up, with no points and the state untouched, when fewer
        window rows than this have a candidate: at most one point per row survives, so such an
        attempt cannot reach that many points."""
        m = self.method
        comp, score = self._segment(feats, classifier)
        x_flat = feats.reshape(-1, feats.shape[-1])
        for _ in range(m.self_train_iters):
            c2 = classifier.copy()
            if not c2.fit(x_flat, comp.ravel(), self.config.classifier.min_samples):
                break
            classifier = c2
            comp, score = self._segment(feats, classifier)
        if not comp.any():
            return comp, score, None, "no road region found", float("nan"), classifier
        band_score = (lambda rows, cols: classifier.score(self._band(band, rows, cols))) if band is not None else None
        if band_score is not None:
            band_score.source = (classifier, band)  # for the compiled refinement (_refined_compiled)
        t = self.config.tracker
        # the regressor of the points, computed once for the consensus, the update and the check
        if tracking:
            predicted = _PHI_CENTRES @ self.rls.theta
            cand = self._candidates(comp, score, band_score, predicted, min_rows)
            if cand is None:
                return comp, score, None, f"fewer than {min_rows} window rows with a verge candidate", float("nan"), classifier
            y, x, w = cand
            phi = regressor(y)
            keep, screened = self._consensus(y, x, w, phi.T)
            if len(keep) < len(y):
                y, x, w, phi = y[keep], x[keep], w[keep], phi[:, keep]
            if len(y) >= t.min_points:
                self.rls.update(y, x, w, straight_weight=m.straight_weight, phi=phi)
                if screened:
                    self.rls.constrain(_LEAN_BOTTOM, -m.min_lean)
                if m.beyond_border:
                    self._hold_beyond(comp, y)
        else:
            y, x, w = self._candidates(comp, score, band_score, None)
            phi = None
            if len(y) >= t.min_points:
                phi = regressor(y)
                keep, screened = self._consensus(y, x, w, phi.T)
                if len(keep) < len(y):
                    y, x, w, phi = y[keep], x[keep], w[keep], phi[:, keep]
                self.rls.reset()
                self.rls.update(y, x, w, forgetting=1.0, straight_weight=m.straight_weight, phi=phi)
                if screened:
                    self.rls.constrain(_LEAN_BOTTOM, -m.min_lean)
        problem, rms = self._check(y, x, w, phi)
        if problem is None:
            sep = classifier.separation()
            if sep < t.min_contrast:
                problem = f"no road / non-road contrast (Bhattacharyya {sep:.2f} < {t.min_contrast:g})"
        return comp, score, (y, x, w), problem, rms, classifier

    def process(self, rgb: np.ndarray) -> FrameResult:
        """Track the verge in one 320x240 RGB uint8 frame."""
        if rgb.shape[:2] != (HEIGHT, WIDTH):
            empty = np.zeros((GRID_ROWS, GRID_COLS), dtype=bool)
            return FrameResult(None, empty, f"expected a {WIDTH}x{HEIGHT} frame, got {rgb.shape[1]}x{rgb.shape[0]}")
        return self.process_zone(rgb[ZONE_TOP:])

    def process_scaled(self, rgb: np.ndarray) -> FrameResult:
        """Track the verge in an RGB uint8 frame of any size, scaling only its active zone
        (:func:`to_working_zone`). This is ``process(to_working(rgb))`` without rounding the
        scaled levels to 8 bits; for a method that runs the compiled passes it is exactly
        ``process(to_working(rgb))`` (:func:`to_working_zone_u8`), since those passes take 8-bit
        zones only."""
        if self._compiled and (kern := compiled_kernels()) is not None:
            return self.process_zone(to_working_zone_u8(rgb, kern, self._scratch))
        return self.process_zone(to_working_zone(rgb))

    def process_zone(self, zone: np.ndarray) -> FrameResult:
        """Track the verge in the active zone (120, 320, 3) of a 320x240 RGB frame, uint8 or
        float32 levels in [0, 255]."""
        problem = frame_problem(zone, zone_only=True)
        if problem is None and zone.shape[:2] != (HEIGHT - ZONE_TOP, WIDTH):
            problem = f"expected a {WIDTH}x{HEIGHT - ZONE_TOP} active zone, got {zone.shape[1]}x{zone.shape[0]}"
        if problem is not None:
            return FrameResult(None, np.zeros((GRID_ROWS, GRID_COLS), dtype=bool), problem)
        zf = ZoneFeatures(zone, self.method.features, bands=self.method.refine_subwindow, paint=(self.method.paint_open_px, self.method.paint_min_contrast), scratch=self._scratch, compiled=self._compiled)
        feats = zf.windows
        if not math.isfinite(feats.sum()):  # defence in depth: features are finite (and below 3) by construction
            return FrameResult(None, np.zeros((GRID_ROWS, GRID_COLS), dtype=bool), "non-finite window features")
        mirrored = self.side == "right"
        if mirrored:
            feats = np.ascontiguousarray(feats[:, ::-1])  # one copy instead of one per reshape below
        band = zf if self.method.refine_subwindow else None
        self._zf = zf
        self._mirrored = mirrored

        reinit = False
        result = None
        self._prior_cache = None
        self._snap: tuple[np.ndarray, int] | None = None
        was_tracking = self.tracking and self.classifier.fitted
        saved = (self.rls.theta, self.rls.P, self.rls.updates)  # VergeRLS replaces its arrays, never writes into them
        if was_tracking:
            clf = self.classifier
            if self.method.prior_weight > 0:
                # trust this frame's bottom-centre prior only when its seed looks like the tracked
                # road (a shadow or a vehicle over the seed would otherwise flip the classes)
                d = feats.reshape(-1, feats.shape[-1])[self.prior.ravel()].mean(axis=0) - clf.means[1]
                cov = clf.covs[1] + self.config.classifier.regularisation * np.eye(len(d))
                if float(d @ inverse(cov) @ d) <= self.config.prior.agree_chi2:
                    clf = clf.blended(self._frame_prior(feats), self.method.prior_weight)
            result = self._attempt(feats, band, clf, tracking=True)
            if result[3] is not None:
                self.rls.theta, self.rls.P, self.rls.updates = saved
                held = self._beyond_border(feats, result, windows_of=lambda c: c[:, ::-1] if mirrored else c)
                if held is not None:
                    return held
                result = None
            elif self.method.rival_prior:
                result = self._rival(feats, band, result, saved)
        if result is None:
            reinit = True
            if self._supervised is not None:
                sup = self._supervised[:, ::-1] if mirrored else self._supervised
                self._supervised = None
                init = self._new_classifier()
                init.fit(feats.reshape(-1, feats.shape[-1]), sup.ravel(), 2)
            else:
                init = self._frame_prior(feats)
            result = self._attempt(feats, band, init, tracking=False)
        comp, score, pts, problem, rms, classifier = result
        windows = comp[:, ::-1] if mirrored else comp
        if problem is not None:
            if was_tracking and self._coasted < self.config.tracker.coast_frames and self._last is not None:
                # no support in this frame: keep the state and report its prediction, with a
                # confidence halved for every frame without support
                self.rls.theta, self.rls.P, self.rls.updates = saved
                self._coasted += 1
                last = self._last
                v = Verge(last.coeffs, last.rows, np.zeros((0, 2)), last.confidence * 0.5**self._coasted, float("nan"))
                return FrameResult(v, windows.copy(), f"coasting: {problem}", reinit)
            self.tracking = False
            self._last = None
            return FrameResult(None, windows.copy(), problem, reinit)
        self._coasted = 0
        self._beyond = 0

        y, x, w = pts
        self.tracking = True
        self.classifier = self._adapted(classifier, feats, comp)
        coeffs = self.rls.coeffs()
        pts_xy = np.empty((len(y), 2))
        pts_xy[:, 1] = y
        if mirrored:
            a, b, c = coeffs
            coeffs = (-a, -b, (WIDTH - 1) - c)
            np.subtract(WIDTH - 1, x, out=pts_xy[:, 0])
        else:
            pts_xy[:, 0] = x
        sep = classifier.separation() if classifier.fitted else 0.0
        t = self.config.tracker
        confidence = (len(y) / GRID_ROWS) * math.exp(-((rms / t.max_rms_px) ** 2)) * (1.0 - math.exp(-max(sep, 0.0)))
        y_lo, y_hi = float(y.min()), float(y.max())
        rows = (int(ZONE_TOP + WIN * ((y_lo - ZONE_TOP) // WIN)), int(ZONE_TOP + WIN * ((y_hi - ZONE_TOP) // WIN) + WIN - 1))
        verge = Verge(coeffs, rows, pts_xy, min(max(confidence, 0.0), 1.0), rms)
        self._last = verge
        return FrameResult(verge, windows.copy(), None, reinit)

    @property
    def holding(self) -> bool:
        """Whether the last frame reported the prediction held beyond the image border."""
        return self.tracking and self._beyond > 0 and self._last is not None

    def drop(self) -> None:
        """End the track on a contradiction found outside the tracker (the node's road-edge
        check): the next frame re-initialises from the road prior."""
        self.tracking = False
        self._last = None
        self._coasted = 0
        self._beyond = 0

    def warp_prediction(self, warp) -> bool:
        """Move the held prediction by ``warp``, a map of (N, 2) points of the 320x240 image (x, y,
        unmirrored) from the previous frame to this one (NaN: no image point), before the frame is
        processed. Only while :attr:`holding`; the quadratic is refitted (least squares) to the
        warped curve sampled every 5 rows a little beyond the active zone, where the warped rows
        fall inside it. Returns whether the state was moved."""
        if not self.holding:
            return False
        ys = np.arange(ZONE_TOP - 20.0, HEIGHT + 20.0, 5.0)
        x = regressor(ys).T @ self.rls.theta
        if self._mirrored:
            x = (WIDTH - 1) - x
        p = np.asarray(warp(np.stack([x, ys], axis=1)), dtype=float)
        ok = np.isfinite(p).all(axis=1) & (p[:, 1] >= ZONE_TOP) & (p[:, 1] <= BOTTOM_ROW)
        if ok.sum() < 6:
            return False
        xn, yn = p[ok, 0], p[ok, 1]
        if self._mirrored:
            xn = (WIDTH - 1) - xn
        theta, *_ = np.linalg.lstsq(regressor(yn).T, xn, rcond=None)
        self.rls.theta = theta
        return True

    def _hold_beyond(self, comp: np.ndarray, y: np.ndarray) -> None:
        """Hold the fitted verge at or beyond the verge-side border in the rows nearer than every
        point whose ego road reaches that border: x ≤ −0.5 there (tracker frame), each row an
        inequality of :meth:`VergeRLS.constrain` (two passes of the row projections).

        Interpretation: such a row shows road up to the edge of the view, so its verge is beyond
        the edge; a fit that puts it inside the image there contradicts the frame. Entering a
        bend towards the verge the lower rows lose it first, and without this the quadratic of
        the upper rows, extrapolated down, swings back into the image."""
        rows = comp[:, 0].copy()
        if len(y):
            rows[: int((y.max() - ZONE_TOP) // WIN) + 1] = False  # only the rows nearer than every point
        idx = np.nonzero(rows)[0]
        for _ in range(2):
            for r in idx:
                self.rls.constrain(_PHI_CENTRES[r], -0.5)

    def _beyond_border(self, feats: np.ndarray, result, windows_of) -> FrameResult | None:
        """The predicted verge kept when the image agrees that it lies beyond the image border.

        Interpretation: in a tight bend towards the verge's side the verge leaves the camera's
        view: with the vehicle's camera (60° wide, 1.8 m up, 15° down) and the truck 1.5 m from the
        inner verge of an R 12 m road bend (verge radius about 9 m), no part of that verge is in the
        image for most of the bend. The tracked quadratic then predicts the verge beyond the border.
        A window row counts as support when the prediction lies in the verge-side border window
        or beyond it and the ego road reaches the border in that row: the image shows road where the
        prediction says road, up to the edge of the view. When at least ``beyond_border_rows``
        rows support the prediction, more than contradict it (prediction beyond the border but
        non-road at the border), and the classes are separated, the prediction is reported as the
        frame's verge and the state is kept (no RLS update, so no row outside the image is
        penalised); the classifier adapts as usual. On a circular bend driven at a constant
        offset the verge is fixed in the truck frame, so the held prediction stays right through
        the bend. Confidence: (supporting rows + in-image points within ``inlier_px`` of the
        prediction)/12 · (1 − exp(−B)). At most ``beyond_border_frames`` consecutive frames are
        held this way; then the track is lost as before."""
        t = self.config.tracker
        if not self.method.beyond_border or self._beyond >= t.beyond_border_frames or self._last is None:
            return None
        comp, _, pts, _, _, classifier = result
        if not comp.any() or not classifier.fitted:
            return None
        x_pred = _PHI_CENTRES @ self.rls.theta
        beyond = x_pred < WIN - 0.5  # tracker frame: the verge side is the left border; in its window or beyond
        support = beyond & comp[:, 0]
        n_support, n_against = int(support.sum()), int((beyond & ~comp[:, 0]).sum())
        if n_support < t.beyond_border_rows or n_against >= n_support:
            return None
        sep = classifier.separation()
        if not sep >= t.min_contrast:
            return None
        if pts is not None and len(pts[0]):
            y, x = pts[0], pts[1]
            agree = np.abs(self.rls.predict(y) - x) <= t.inlier_px
            y, x = y[agree], x[agree]
        else:
            y = x = np.zeros(0)
        self._beyond += 1
        self._coasted = 0
        self.tracking = True
        self.classifier = self._adapted(classifier, feats, comp)
        coeffs = self.rls.coeffs()
        pts_xy = np.stack([x, y], axis=1) if len(y) else np.zeros((0, 2))
        if self._mirrored:
            a, b, c = coeffs
            coeffs = (-a, -b, (WIDTH - 1) - c)
            pts_xy[:, 0] = (WIDTH - 1) - pts_xy[:, 0]
        used = np.nonzero(support)[0]
        if len(y):
            used = np.union1d(used, ((y - ZONE_TOP) // WIN).astype(int))
        rows = (int(ZONE_TOP + WIN * used.min()), int(ZONE_TOP + WIN * used.max() + WIN - 1))
        confidence = min((n_support + len(y)) / GRID_ROWS, 1.0) * (1.0 - math.exp(-max(sep, 0.0)))
        verge = Verge(coeffs, rows, pts_xy, confidence, 0.0)
        self._last = verge
        reason = f"verge beyond the image border: prediction held on {n_support} border rows, {len(y)} points"
        return FrameResult(verge, windows_of(comp).copy(), reason, False)

    def _rival(self, feats, band, tracked, saved):
        """The tracked classifier against this frame's road-prior classifier, both searched within
        the margin of the same predicted verge: the one whose verge has more consensus points
        wins, then the one with the lower residual RMS; the tracked one on a tie.

        Interpretation: the classifier a track carries can lock it on an inner lane line once it
        has learnt the road beyond the line (a cycle lane, a strip in shadow) as non-road, and its
        own adaptation then keeps it there. The bottom-centre prior of the current frame has not
        learnt that. Searched around the same prediction, the classifier that explains more of the
        verge is kept, and it is adapted from as usual. No threshold is involved. A fresh start
        that also drops the prediction was tried and did not hold up on held-out frames
        (docs/vision.md)."""
        kept = (self.rls.theta, self.rls.P, self.rls.updates)
        self.rls.theta, self.rls.P, self.rls.updates = saved
        # with fewer candidate rows than the tracked attempt has points the rival cannot win: it
        # stops before its refinement, snap, consensus and update
        rival = self._attempt(feats, band, self._frame_prior(feats), tracking=True, min_rows=len(tracked[2][0]))
        if rival[3] is None and (len(rival[2][0]), -rival[4]) > (len(tracked[2][0]), -tracked[4]):
            return rival
        self.rls.theta, self.rls.P, self.rls.updates = kept
        return tracked

    def _edge_snap(self, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Move each verge point to a colour step of its 10-row band on the non-road side: the
        outermost step at least ``edge_snap_rel`` times the strongest within the span. The span
        grows linearly from a third of ``edge_snap_px`` at the top window row to ``edge_snap_px`` at
        the bottom one, as a strip of constant ground width does in perspective (a gutter, kerb
        paint or a verge strip that the windows straddle). The step strengths are read from
        :meth:`_snap_table`, built once per frame."""
        s_max = int(self.method.edge_snap_px)
        n_b = s_max + 5  # boundaries between the span's first road column and 4 columns beyond
        table, pad = self._snap_table()
        # a start farther out than this reads only replicated border columns, where every step is 0
        lo, hi = _SNAP_H - pad, table.shape[1] - _SNAP_H - pad - n_b + 1
        if table.dtype == np.int16 and self._compiled and (kern := compiled_kernels()) is not None:
            rows = rows.astype(np.int64, copy=False)
            span, start = np.empty(len(rows), np.int64), np.empty(len(rows), np.int64)
            kern.snap_spans(rows, np.ascontiguousarray(x, dtype=np.float64), s_max, GRID_ROWS, span, start)
            out = np.empty(len(rows))
            kern.edge_snap_i16(table, rows, start, span, pad, lo, hi, n_b, float(self.method.edge_snap_rel), out)
            return out
        span = np.round(s_max * (1.0 + 2.0 * rows / (GRID_ROWS - 1)) / 3.0).astype(int)  # (K,)
        start = np.round(x + 0.5).astype(int) - span  # first road column minus the span
        idx = np.minimum(np.maximum(start, lo), hi)[:, None] + (pad + np.arange(n_b))[None, :]
        mag = table[rows[:, None], idx]  # (K, n_b): the step at the boundary left of column start + i
        mag[np.arange(n_b)[None, :] > (span + 4)[:, None]] = 0.0  # only boundaries within this row's span
        strong = mag >= self.method.edge_snap_rel * mag.max(axis=1, keepdims=True)
        k = strong.argmax(axis=1)  # outermost (leftmost) strong step ...
        after = np.arange(n_b)[None, :] >= k[:, None]
        run = np.logical_and.accumulate(strong | ~after, axis=1)
        run &= after
        k = np.where(run, mag, -1.0).argmax(axis=1)  # ... at the peak of its run (a slanted edge is a ramp)
        return np.minimum(np.maximum(start + k, 0), WIDTH - 1) - 0.5

    def _snap_table(self) -> tuple[np.ndarray, int]:
        """Step strength (12, 320 + 2·pad) at every column boundary of every band of the frame's
        original pixels (tracker frame): |sum of the 3 columns right of it − sum of the 3 left of
        it| summed over R, G, B, of the 10-row band sums, so 30 times the step of the band means
        (the snap compares strengths only with each other). The band is extended by ``pad``
        replicated border columns on each side, as the clipped columns of a span near the border
        read. For an 8-bit zone every value is an integer of at most 9·2550, so int16 arithmetic
        is exact (and moves a quarter of the bytes of float64) and a boundary's strength does not
        depend on the span that asks for it; a float zone is summed in float32."""
        if self._snap is None:
            h, pad = _SNAP_H, int(self.method.edge_snap_px) + 4 + 2 * _SNAP_H
            band = self._zf.band_rgb_sums()  # (12, 320, 3)
            n = WIDTH + 2 * pad
            if band.dtype == np.uint16 and self._compiled and (kern := compiled_kernels()) is not None:
                table = self._scratch("snap_table", (GRID_ROWS, n), np.int16)
                kern.snap_table_i16(band, self._mirrored, pad, h, table)
                self._snap = (table, pad)
                return self._snap
            if self._mirrored:
                band = band[:, ::-1]
            n = WIDTH + 2 * pad
            work = self._scratch
            dt = np.float32 if band.dtype == np.float32 else np.int16
            p = work("snap_profile", (GRID_ROWS, n, 3), dt)
            p[:, pad : pad + WIDTH] = band
            p[:, :pad] = band[:, :1]
            p[:, pad + WIDTH :] = band[:, -1:]
            pf = p.reshape(GRID_ROWS, 3 * n)  # columns interleaved with channels: contiguous slices
            box = np.add(pf[:, :-6], pf[:, 3:-3], out=work("snap_box", (GRID_ROWS, 3 * (n - 2)), dt))
            box += pf[:, 6:]  # box[t] = sum of columns t .. t+2 (h = 3), per channel
            d = np.subtract(box[:, 3 * h :], box[:, : -3 * h], out=work("snap_step", (GRID_ROWS, 3 * (n - 2 - h)), dt))
            np.abs(d, out=d)  # boundary left of column t = h .. : right box minus left box
            d = d.reshape(GRID_ROWS, n - 2 - h, 3)
            table = work("snap_table", (GRID_ROWS, n), dt)
            table[:, :h] = 0.0
            table[:, h + d.shape[1] :] = 0.0
            m = table[:, h : h + d.shape[1]]
            np.add(d[..., 0], d[..., 1], out=m)
            m += d[..., 2]
            self._snap = (table, pad)
        return self._snap

    def _band(self, zf: "ZoneFeatures", rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        return zf.band(rows, (WIDTH - 1) - cols if self._mirrored else cols)

    def _adapted(self, classifier: GaussianBayes, feats: np.ndarray, comp: np.ndarray) -> GaussianBayes:
        """Discriminant functions for the next frame from the road the verge implies: component
        windows on the road side of the fitted verge are road, every other window non-road."""
        x_verge = _PHI_CENTRES @ self.rls.theta
        road_side = COL_CENTRES[None, :] > x_verge[:, None]
        road = (comp & road_side).ravel()
        x = feats.reshape(-1, feats.shape[-1])
        gate = self.method.adapt_gate
        if not self.method.adapt_clear_px and self._compiled and (kern := compiled_kernels()) is not None:
            return self._adapted_compiled(kern, classifier, x, road, gate)
        if gate > 0 and classifier.fitted and road.any():
            # only windows that the current road model explains: a shadow band or a vehicle inside
            # the road component must not drag the road statistics towards it
            m, cov = classifier.means[1], classifier.covs[1] + self.config.classifier.regularisation * np.eye(x.shape[1])
            d = x - m
            road &= ((d @ inverse(cov)) * d).sum(axis=1) <= gate * x.shape[1]
        c = classifier.successor()
        cc = self.config.classifier
        # windows that the verge crosses are mixed; when the verge runs along the image border they
        # would be nearly all the non-road sample and drag it onto the road
        if m_clear := self.method.adapt_clear_px:
            clear = (np.abs(COL_CENTRES[None, :] - x_verge[:, None]) >= m_clear).ravel()
            x, road = x[clear], road[clear]
        c.fit(x, road, cc.min_samples, cc.adapt_rate)
        return c

    def _adapted_compiled(self, kern, classifier: GaussianBayes, x: np.ndarray, road: np.ndarray, gate: float) -> GaussianBayes:
        """:meth:`_adapted` (without ``adapt_clear_px``) by the compiled kernel: the gate and
        :meth:`GaussianBayes.fit` in one call, the same statistics to rounding."""
        cc = self.config.classifier
        c = classifier.successor()
        d = x.shape[1]
        gated = gate > 0 and classifier.fitted and road.any()
        m_road, c_road = (classifier.means[1], classifier.covs[1]) if gated else (np.zeros(d), np.zeros((d, d)))
        old = (classifier.means, classifier.covs, classifier.priors) if classifier.fitted else (np.zeros((2, d)), np.zeros((2, d, d)), np.zeros(2))
        means, covs, priors = np.empty((2, d)), np.empty((2, d, d)), np.empty(2)
        blend = classifier.fitted and cc.adapt_rate < 1.0
        if kern.adapt_stats(np.ascontiguousarray(x), road, float(gate * d) if gated else 0.0, m_road, c_road, float(cc.regularisation), int(cc.min_samples), float(cc.adapt_rate), *old, bool(blend), means, covs, priors):
            c.set_stats(means, covs, priors)
        return c
