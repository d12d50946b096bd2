"""Laser-stripe extraction (paper §6.1): from an image of the infrared camera to one sub-pixel
stripe point per column.

The paper's steps, in order: keep the very bright laser points (after subtracting a laser-off
frame when one is given), a "kernelling" that stresses horizontal or near-horizontal lines, a
threshold, removal of everything that is not a narrow beam, and a stripe one pixel thick.

Interpretation: the kernel is separable, a Gaussian along the line (``along_sigma_px``) times the
negated second derivative of a Gaussian across it (``line_sigma_px``), with zero sum so uniform
light and gentle gradients give no response and a line of the expected width gives its height in
grey levels. The strongest ridge in each column is the candidate; it is kept when its ridge
response passes an absolute and a relative threshold, its contrast over the local background
passes ``min_intensity``, and its run above half its height is at most ``max_width_px`` wide
("narrow beams"). Pieces of the stripe shorter than ``min_segment_px`` along the line are specks
and dropped. A vertical stripe (``orientation="vertical"``) is the same problem transposed: one
point per row.

Sub-pixel centre, three estimators (see ``docs/infrared.md`` for which wins on synthetic stripes):

- ``gauss``: the log-parabola through the peak and its two neighbours, exact for a Gaussian profile;
- ``cog``: centre of gravity of the samples within ``window_px`` above the window's minimum;
- ``steger``: the zero of the first derivative of the Gaussian-smoothed profile, -r'/r'' (Steger 1998),
  evaluated at the peak pixel.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from forkpilot.errors import InputError
from forkpilot.infrared.config import StripeConfig

ORIENTATIONS = ("horizontal", "vertical")
METHODS = ("gauss", "cog", "steger")


@dataclass(frozen=True)
class Stripe:
    """Stripe points of one image. ``along``: the column (horizontal stripe) or row (vertical) of
    each point, integer; ``across``: its sub-pixel row (resp. column); ``peak``: contrast over the
    local background [grey]. ``reason`` says why no point was found."""

    along: np.ndarray
    across: np.ndarray
    peak: np.ndarray
    orientation: str
    shape: tuple[int, int]
    reason: str | None = None

    def __len__(self) -> int:
        return int(self.along.size)

    @property
    def uv(self) -> np.ndarray:
        """(N, 2) pixel coordinates [u = column, v = row], float64."""
        a = self.along.astype(np.float64)
        if self.orientation == "horizontal":
            return np.stack([a, self.across], axis=1)
        return np.stack([self.across, a], axis=1)


def _empty(orientation: str, shape: tuple[int, int], reason: str) -> Stripe:
    z = np.zeros(0)
    return Stripe(np.zeros(0, dtype=np.int64), z, z, orientation, shape, reason)


@lru_cache(maxsize=32)
def _kernels(line_sigma: float, along_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """(kernel along the line, kernel across it), float32, the latter scaled so that a Gaussian
    line of sigma ``line_sigma`` and height 1 responds with 1 at its centre."""
    h = int(np.ceil(3.0 * line_sigma))
    y = np.arange(-h, h + 1, dtype=np.float64)
    g = np.exp(-0.5 * (y / line_sigma) ** 2)
    ridge = (1.0 - (y / line_sigma) ** 2) * g  # -G'' up to a constant
    ridge -= ridge.mean()
    profile = np.exp(-0.5 * (y / line_sigma) ** 2)
    ridge /= float(ridge[::-1] @ profile)
    if along_sigma > 0:
        ha = int(np.ceil(3.0 * along_sigma))
        x = np.arange(-ha, ha + 1, dtype=np.float64)
        ga = np.exp(-0.5 * (x / along_sigma) ** 2)
        ga /= ga.sum()
    else:
        ga = np.ones(1)
    return ga.astype(np.float32), ridge.astype(np.float32)


@lru_cache(maxsize=32)
def _steger_kernels(sigma: float, half: int) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivative of a unit Gaussian sampled at -half..half (correlation form:
    value at offset k multiplies sample p + k)."""
    y = np.arange(-half, half + 1, dtype=np.float64)
    g = np.exp(-0.5 * (y / sigma) ** 2)
    g /= g.sum()
    # derivative of the smoothed signal at p: sum_k s[p+k] * g'(-k)
    d1 = (y / sigma**2) * g  # g'(-y) = y/σ² g(y)
    d2 = (y**2 / sigma**4 - 1.0 / sigma**2) * g
    return d1, d2


def to_float_image(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 2:
        raise InputError(f"stripe extraction needs a single-channel image, got shape {a.shape}")
    if a.size == 0:
        raise InputError("stripe extraction got an empty image")
    return a.astype(np.float32, copy=False)


def laser_intensity(image: np.ndarray, laser_off: np.ndarray | None = None, channel: str = "gray") -> np.ndarray:
    """A single-channel float32 laser image: ``image`` minus ``laser_off`` (clipped at 0) when given,
    reduced to one channel. ``channel``: ``gray`` (mean), ``red``/``green``/``blue`` (the colour's
    excess over the mean of the other two, which keeps a coloured laser and drops white light).
    Colour images are BGR (OpenCV order).

    Interpretation (saturation): where the laser's colour channel is saturated in ``image`` the
    excess is meaningless (the channel clips while the others still rise, so the excess dips at
    the stripe's centre); those pixels (unless every channel clips: white light) are set to full
    scale, which gives the stripe a flat top centred on the saturated run, and flat tops are
    centred by their half-height midpoint."""
    raw = np.asarray(image)
    a = raw.astype(np.float32)
    if laser_off is not None:
        off = np.asarray(laser_off).astype(np.float32)
        if off.shape != a.shape:
            raise InputError(f"laser-off frame has shape {off.shape}, the laser image {a.shape}")
        a = np.maximum(a - off, 0.0)
    if a.ndim == 2:
        return a
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise InputError(f"expected a grey or BGR image, got shape {a.shape}")
    b, g, r = a[..., 0], a[..., 1], a[..., 2]
    if channel == "gray":
        return (b + g + r) / 3.0
    index = {"blue": 0, "green": 1, "red": 2}.get(channel)
    if index is None:
        raise InputError(f"unknown laser channel {channel!r}; choose gray, red, green or blue")
    chans = (b, g, r)
    others = [chans[i] for i in range(3) if i != index]
    out = np.maximum(chans[index] - 0.5 * (others[0] + others[1]), 0.0)
    if raw.dtype == np.uint8:
        # clipped in the laser's colour but not white (white light clips every channel)
        sat = (raw[..., index] >= 255) & (np.minimum(raw[..., (index + 1) % 3], raw[..., (index + 2) % 3]) < 250)
        out[sat] = 255.0
    return out


def extract_stripe(
    image: np.ndarray,
    cfg: StripeConfig,
    laser_off: np.ndarray | None = None,
    orientation: str | None = None,
    method: str | None = None,
) -> Stripe:
    """Stripe points of a single-channel image (see the module docstring for the steps)."""
    import cv2

    orientation = orientation or cfg.orientation
    method = method or cfg.method
    if orientation not in ORIENTATIONS:
        raise InputError(f"unknown stripe orientation {orientation!r}; choose {' or '.join(ORIENTATIONS)}")
    if method not in METHODS:
        raise InputError(f"unknown sub-pixel method {method!r}; choose {', '.join(METHODS)}")
    img = np.asarray(image)
    if img.ndim != 2 or img.size == 0:
        raise InputError(f"stripe extraction needs a non-empty single-channel image, got shape {img.shape}")
    if laser_off is not None:
        img = to_float_image(img)
        off = to_float_image(laser_off)
        if off.shape != img.shape:
            raise InputError(f"laser-off frame has shape {off.shape}, the laser image {img.shape}")
        img = np.maximum(img - off, 0.0)
    elif img.dtype not in (np.uint8, np.float32):
        img = img.astype(np.float32)  # OpenCV filters uint8 and float32 directly; the rest converts
    shape = (int(img.shape[0]), int(img.shape[1]))
    # work on "lines" (one row per along-position, contiguous across it): every later pass is then
    # a contiguous row pass, several times faster than strided column passes
    lines = cv2.transpose(img) if orientation == "horizontal" else np.ascontiguousarray(img)
    n_along, n_across = lines.shape
    k_along, k_across = _kernels(cfg.line_sigma_px, cfg.along_sigma_px)
    resp = cv2.sepFilter2D(lines, cv2.CV_32F, k_across, k_along, borderType=cv2.BORDER_REPLICATE)
    ridx = np.argmax(resp, axis=1)
    cols = np.arange(n_along)
    rmax = resp[cols, ridx]
    top = float(rmax.max())
    if not np.isfinite(top) or top <= 0.0:
        return _empty(orientation, shape, "no bright line in the image")
    # relative to the stripe's typical strength (upper quartile of the columns' best responses), not
    # to its single brightest column: a few saturated or glinting columns must not raise the bar
    # for the rest of the stripe
    q = (3 * (len(rmax) - 1)) // 4
    thr = max(cfg.min_response, cfg.relative_response * float(np.partition(rmax, q)[q]))
    keep = rmax >= thr
    if not keep.any():
        return _empty(orientation, shape, "no line passes the ridge threshold")
    min_contrast = max(cfg.min_intensity, cfg.noise_factor * noise_sigma(lines))
    cols = cols[keep]
    ridx = ridx[keep]
    w = cfg.max_width_px + 2
    padded = _padded_lines(lines, w)
    ok, win, centre, contrast, floor = _judge(lines, cols, ridx, w, cfg, min_contrast, padded)
    parts = [(cols[ok], ridx[ok], win[ok], centre[ok], contrast[ok], floor[ok])]
    # a rejected candidate (the edge of a wide bright blob often out-responds the beam) hides the
    # stripe in its column: mask it and look again, a few times, in those columns only
    retry_cols, retry_r = cols[~ok], ridx[~ok]
    if retry_cols.size:
        sub = resp[retry_cols].copy()
        pos = np.arange(n_across)
        for _ in range(3):
            sub[np.abs(pos[None, :] - retry_r[:, None]) <= w] = -np.inf
            r2 = np.argmax(sub, axis=1)
            strong = sub[np.arange(len(retry_cols)), r2] >= thr
            if not strong.any():
                break
            sub, retry_cols, r2 = sub[strong], retry_cols[strong], r2[strong]
            ok2, win2, c2, con2, fl2 = _judge(lines, retry_cols, r2, w, cfg, min_contrast, padded)
            parts.append((retry_cols[ok2], r2[ok2], win2[ok2], c2[ok2], con2[ok2], fl2[ok2]))
            sub, retry_cols, retry_r = sub[~ok2], retry_cols[~ok2], r2[~ok2]
            if not retry_cols.size:
                break
    if len(parts) == 1:
        cols, ridx, win, centre, contrast, floor = parts[0]  # already in column order
    else:
        cols, ridx, win, centre, contrast, floor = (np.concatenate(a) for a in zip(*parts))
        order = np.argsort(cols, kind="stable")
        cols, ridx, win, centre, contrast, floor = cols[order], ridx[order], win[order], centre[order], contrast[order], floor[order]
    if cols.size == 0:
        return _empty(orientation, shape, "no narrow bright beam (everything bright is too wide or too faint)")
    idx = np.arange(len(cols))
    p = ridx + centre - w  # integer row of the peak

    if method == "gauss":
        lo = np.maximum(win[idx, centre - 1] - floor, 0.0) + 1e-3
        mid = np.maximum(win[idx, centre] - floor, 0.0) + 1e-3
        hi = np.maximum(win[idx, centre + 1] - floor, 0.0) + 1e-3
        ll, lm, lh = np.log(lo), np.log(mid), np.log(hi)
        den = ll - 2.0 * lm + lh
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = np.where(den < 0, 0.5 * (ll - lh) / den, 0.0)
    elif method == "cog":
        k = cfg.window_px
        sub_offs = np.arange(-k, k + 1)
        pos = np.minimum(np.maximum(centre[:, None] + sub_offs[None, :], 0), 2 * w)
        vals = np.take_along_axis(win, pos, axis=1)
        wts = np.maximum(vals - vals.min(axis=1, keepdims=True), 0.0)
        tot = wts.sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = np.where(tot > 0, (wts * (pos - centre[:, None])).sum(axis=1) / tot, 0.0)
    else:
        k = min(w, int(np.ceil(3.0 * cfg.line_sigma_px)))
        d1, d2 = _steger_kernels(cfg.line_sigma_px, k)
        if k <= w - 1:
            # the peak is within one sample of the window's middle, so the 2k + 1 samples around
            # it never leave the window: one gather from the three possible sub-windows
            wc = np.ascontiguousarray(win)
            first = idx * wc.shape[1] + centre - k
            vals = wc.reshape(-1).take(first[:, None] + np.arange(2 * k + 1)[None, :]).astype(np.float64)
        else:
            pos = np.minimum(np.maximum(centre[:, None] + np.arange(-k, k + 1)[None, :], 0), 2 * w)
            vals = np.take_along_axis(win, pos, axis=1).astype(np.float64)
        r1 = vals @ d1
        r2 = vals @ d2
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = np.where(r2 < 0, -r1 / r2, 0.0)
    delta = np.minimum(np.maximum(delta, -1.0), 1.0)  # NaN-free: every division above is guarded
    across = p.astype(np.float64) + delta
    # a saturated (flat-topped) profile defeats all three estimators, which need a curved peak:
    # there the centre is the midpoint of the two half-height crossings, interpolated linearly
    top = win[idx, centre]
    near = win[:, max(w - 3, 0) : w + 4]
    # samples within half a grey level of the top, counted by a product with ones (exact small
    # integers; numpy's sum over a short inner axis of booleans costs several times more)
    level = (near >= top[:, None] - 0.5).astype(np.float32) @ np.ones(near.shape[1], np.float32)
    flat = (level >= 3) | ((level >= 2) & (top >= 254.5))
    if flat.any():
        across[flat] = ridx[flat] - w + _half_height_midpoint(win[flat], centre[flat], floor[flat])

    keep = _long_segments(cols, across, cfg.min_segment_px)
    if not keep.any():
        return _empty(orientation, shape, "only specks shorter than min_segment_px")
    return Stripe(cols[keep].astype(np.int64), across[keep], contrast[keep].astype(np.float64), orientation, shape)


def noise_sigma(image: np.ndarray) -> float:
    """Robust noise level [grey] of an image: the MAD of differences of horizontally adjacent
    pixel pairs on a sparse grid (every 16th row, every 4th pair: a few thousand samples are plenty
    and the frame budget is tight)."""
    a = image[::16]
    n = (a.shape[1] // 2) * 2
    if a.dtype == np.uint8:
        # 8-bit samples: the differences are integers 0..255, so their k-th smallest comes from a
        # histogram (the value np.partition gives on the float differences, at a third of the cost)
        d = np.abs(a[:, 1:n:4].astype(np.int16) - a[:, 0 : n - 1 : 4]).ravel()
        if d.size == 0:
            return 0.0
        k = d.size // 2
        kth = int(np.searchsorted(np.cumsum(np.bincount(d, minlength=256)), k, side="right"))
        return float(1.4826 * np.float32(kth) / np.sqrt(2.0))
    d = np.abs(a[:, 1:n:4].astype(np.float32) - a[:, 0 : n - 1 : 4]).ravel()
    if d.size == 0:
        return 0.0
    k = d.size // 2
    # a difference of two samples has sqrt(2) times the noise of one
    return float(1.4826 * np.partition(d, k)[k] / np.sqrt(2.0))


def _padded_lines(lines: np.ndarray, w: int) -> np.ndarray:
    """``lines`` with ``w`` samples replicated at both ends of every line: a window gathered from
    it needs no clamping (the replicated samples are the clamped ones)."""
    import cv2

    if lines.dtype in (np.uint8, np.float32) and lines.shape[1] >= 2:
        return cv2.copyMakeBorder(lines, 0, 0, w, w, cv2.BORDER_REPLICATE)
    return np.pad(lines, ((0, 0), (w, w)), mode="edge")


def judge_windows(wt: np.ndarray, centre: np.ndarray, ridx: np.ndarray, w: int, n_across: int, cfg: StripeConfig, min_contrast: float):
    """The beam test on gathered windows ``wt`` (2W + 1, candidates) with peak index ``centre``:
    enough contrast over the window floor, a run above half height narrower than the beam's
    maximum width that does not reach the window's ends, and a peak inside the line. Returns the
    mask, the contrast and the floor of every candidate."""
    idx = np.arange(wt.shape[1])
    floor = wt.min(axis=0)
    contrast = wt[centre, idx] - floor
    above = wt > (floor + 0.5 * contrast)[None, :]
    # run above half height through the window's middle (the ridge peak, next to the intensity
    # peak): samples up to the first one below half on each side; a run reaching the window's end
    # is wider than the window
    n_fwd = np.argmin(above[w:], axis=0)
    n_back = np.argmin(above[w::-1], axis=0)
    # a side with no sample below half: argmin finds no False (0) while its first sample is above
    mid = above[w]
    touches = mid & ((n_fwd == 0) | (n_back == 0))
    width = np.where(mid, n_fwd + n_back - 1, 1)
    ok = (contrast >= min_contrast) & (width <= cfg.max_width_px) & ~touches
    ok &= (ridx + centre - w >= 1) & (ridx + centre - w <= n_across - 2)
    return ok, contrast, floor


def _judge(lines: np.ndarray, cols: np.ndarray, ridx: np.ndarray, w: int, cfg: StripeConfig, min_contrast: float, padded: np.ndarray | None = None):
    """Is the candidate at (cols, ridx) a narrow bright beam? Returns the mask and, for every
    candidate, its window of 2W + 1 samples across the line, the peak's index in it, its contrast
    and the window floor. ``padded``: :func:`_padded_lines` of ``lines`` with this ``w``."""
    n_along, n_across = lines.shape
    if padded is None:
        padded = _padded_lines(lines, w)
    # windows gathered sample-major, (2W + 1, candidates): every reduction below then runs along
    # the long axis, several times faster than along rows of 2W + 1 samples; ``win`` is its
    # (candidates, 2W + 1) view, the same values. In the padded lines the window of the sample at
    # ridx starts at ridx (the clamped window of the lines themselves)
    n_pad = padded.shape[1]
    start = cols * n_pad + ridx
    wt = padded.reshape(-1).take(start[None, :] + np.arange(2 * w + 1)[:, None]).astype(np.float32)
    win = wt.T
    # the intensity peak next to the ridge peak (they coincide for a symmetric stripe): the first
    # of the largest of three, as argmax over them gives (8-bit samples hold no NaN)
    if lines.dtype == np.uint8:
        a, b, c = wt[w - 1], wt[w], wt[w + 1]
        centre = np.where((a >= b) & (a >= c), w - 1, np.where(b >= c, w, w + 1))
    else:
        centre = w + np.argmax(wt[w - 1 : w + 2], axis=0) - 1
    ok, contrast, floor = judge_windows(wt, centre, ridx, w, n_across, cfg, min_contrast)
    return ok, win, centre, contrast, floor


def _half_height_midpoint(win: np.ndarray, centre: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Window position of the midpoint between the half-height crossings on either side of the
    peak (linear interpolation between the samples that straddle the level)."""
    idx = np.arange(len(win))
    n = win.shape[1]
    half = floor + 0.5 * (win[idx, centre] - floor)
    above = win > half[:, None]
    # the run above half height through the centre: the first sample below it on each side (a
    # sentinel column stands for the window's ends)
    pos = np.arange(n)[None, :]
    c = centre[:, None]
    stop_r = np.ones((len(win), n + 1), dtype=bool)
    stop_r[:, :n] = ~above & (pos > c)
    stop_l = np.ones((len(win), n + 1), dtype=bool)
    stop_l[:, :n] = (~above & (pos < c))[:, ::-1]  # column j holds sample n - 1 - j
    hi = np.argmax(stop_r, axis=1) - 1  # last sample of the run on the right
    lo = n - np.argmax(stop_l, axis=1)  # ... and on the left
    lo_out = _clamp(lo - 1, 0, n - 1)
    hi_out = _clamp(hi + 1, 0, n - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        fl = (half - win[idx, lo_out]) / (win[idx, lo] - win[idx, lo_out])
        fr = (win[idx, hi] - half) / (win[idx, hi] - win[idx, hi_out])
    left_x = lo_out + _clamp(np.where(np.isnan(fl), 1.0, fl), 0.0, 1.0)
    right_x = hi + _clamp(np.where(np.isnan(fr), 0.0, fr), 0.0, 1.0)
    return 0.5 * (left_x + right_x)


def _clamp(a, lo, hi):
    # np.clip's Python wrapper costs more than the work on these small arrays; same values
    return np.minimum(np.maximum(a, lo), hi)


def _long_segments(along: np.ndarray, across: np.ndarray, min_len: int) -> np.ndarray:
    """Mask of points belonging to runs of consecutive ``along`` indices whose ``across`` moves by at
    most 2 px per step, that are at least ``min_len`` long."""
    if along.size == 0:
        return np.zeros(0, dtype=bool)
    brk = np.ones(along.size, dtype=bool)
    brk[1:] = (np.diff(along) > 2) | (np.abs(np.diff(across)) > 2.0)
    seg = np.cumsum(brk) - 1
    first = np.flatnonzero(brk)
    last = np.append(first[1:], along.size) - 1
    span = along[last] - along[first] + 1
    return span[seg] >= min_len


def argmax_baseline(image: np.ndarray, min_intensity: float) -> tuple[np.ndarray, np.ndarray]:
    """The naive extractor the bench compares against: the brightest row of each column
    (integer), kept where it reaches ``min_intensity``. Returns (columns, rows)."""
    img = np.asarray(image)
    rows = np.argmax(img, axis=0)
    cols = np.arange(img.shape[1])
    keep = img[rows, cols] >= min_intensity
    return cols[keep], rows[keep].astype(np.float64)
