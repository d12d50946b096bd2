"""Compiled passes of the enhanced method (numba, ``cache=True``): the per-pixel passes of an
8-bit zone (paint suppression, band sums, ratio band sums, the edge snap's step table) and the
per-window loops of the step search, the edge snap and the ego component; and the 3:2 area
shrink that gives a 480x360 frame's 8-bit zone.

Each kernel produces exactly the arrays of the numpy/OpenCV code it replaces in
:mod:`forkpilot.vision.pipeline` (tests compare them): integer results bit for bit, and float32
results in the same operations and the same order (float32 products and quotients, sums over
the 10 rows of a band from the top row down), so bit for bit as well. The numpy path stays the
reference and the fallback when numba cannot be imported or compiled.

Why compiled: after the sixth speed round the enhanced frame's cost was numpy's per-call
dispatch on small arrays and the memory traffic of full-size temporaries, not arithmetic
(docs/vision.md, seventh speed round).

Importing this module imports numba; :func:`forkpilot.vision.pipeline.compiled_kernels` does it
only when a tracker of a method that needs these passes is built.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

# plane codes of the ratio band sums, in the order of the tracker's ratio names
RATIO_CODES = {"r/s": 0, "g/s": 1, "b/s": 2, "grad": 3}


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _min_run(a, b, d):
    """``d`` = the elementwise minimum of ``a`` and ``b`` (views of equal length, indexed from 0)."""
    for j in range(d.shape[0]):
        x, y = a[j], b[j]
        d[j] = x if x < y else y


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _max_run(a, b, d):
    """``d`` = the elementwise maximum of ``a`` and ``b``."""
    for j in range(d.shape[0]):
        x, y = a[j], b[j]
        d[j] = x if x > y else y


@numba.njit(cache=True, nogil=True, error_model="numpy")
def paint_open_u8(src, kernel_px, anchor, min_contrast, out, ero):
    """``out`` = the zone (H, W, 3) uint8 with each pixel whose white top-hat (summed over R, G,
    B) is at least ``min_contrast`` replaced by its row-wise grey opening: the 8-bit case of
    :func:`forkpilot.vision.paint.suppress_paint`. The opening follows OpenCV's erode-then-dilate
    with a 1 x ``kernel_px`` kernel anchored at ``anchor``: element i reads column x + i − anchor,
    and columns outside the image are left out of the min and the max (OpenCV's default border
    value for morphology). ``ero``: a (W·3,) uint8 work row.

    How: each row is padded with ``kernel_px`` pixels of 255 (erosion) or 0 (dilation), which
    leave the outside columns out exactly; the minimum (maximum) over windows of 1, 2, 4 ...
    pixels by doubling, and over ``kernel_px`` pixels as that of two overlapping power-of-two
    windows (min and max are idempotent, so the overlap changes nothing): 3 passes a row for
    7 px instead of 7. Every loop reads and writes contiguous views indexed from 0, so that
    numba vectorises it; a slice assignment (``a[i:j] = b``) is not, and a copy loop is."""
    h, w = src.shape[0], src.shape[1]
    n = 3 * w
    pad = 3 * kernel_px
    size = n + 2 * pad
    s2 = src.reshape(h, n)  # views: channels interleaved along the row, neighbours 3 apart
    o2 = out.reshape(h, n)
    row = np.empty(size, np.uint8)  # the source row padded with 255
    eroded = np.empty(size, np.uint8)  # the eroded row padded with 0
    work = (np.empty(size, np.uint8), np.empty(size, np.uint8))
    row[:pad] = 255
    row[pad + n :] = 255
    eroded[:pad] = 0
    eroded[pad + n :] = 0
    # the reference compares a float32 top-hat with the threshold, which numpy casts to float32;
    # the top-hat is an integer of at most 765, so that is top >= ceil(threshold) (none for NaN)
    c32 = np.float32(min_contrast)
    thr = np.uint16(0) if c32 <= 0 else (np.uint16(766) if not c32 <= 765 else np.uint16(np.ceil(c32)))
    top3 = np.empty(n, np.uint16)
    flag = np.zeros(n + 2, np.uint8)  # 1 at the first byte of a paint pixel, behind two zeros
    first = np.zeros(n, np.uint8)
    for x in range(w):
        first[3 * x] = 1
    lo = pad - 3 * anchor  # the window of column x starts at x − anchor
    width = 1
    while 2 * width <= kernel_px:
        width *= 2
    last = 3 * (kernel_px - width)  # the second power-of-two window starts this far after the first
    for y in range(h):
        srow, orow = s2[y], o2[y]
        mid = row[pad : pad + n]
        for j in range(n):
            mid[j] = srow[j]
        for op in range(2):
            cur = row if op == 0 else eroded
            span, k = 1, 0
            while 2 * span <= kernel_px:
                cnt = size - 3 * (2 * span - 1)
                nxt = work[k]
                if op == 0:
                    _min_run(cur[:cnt], cur[3 * span : 3 * span + cnt], nxt[:cnt])
                else:
                    _max_run(cur[:cnt], cur[3 * span : 3 * span + cnt], nxt[:cnt])
                cur = nxt
                k ^= 1
                span *= 2
            if op == 0:
                _min_run(cur[lo : lo + n], cur[lo + last : lo + last + n], eroded[pad : pad + n])
            else:
                _max_run(cur[lo : lo + n], cur[lo + last : lo + last + n], orow)
        # orow now holds the opening; keep it only where the pixel stands far enough above it.
        # The top-hat, saturating as cv2.subtract (an opening with an even kernel may exceed its
        # input), elementwise into ero, summed over each byte and the next two (a pixel's sum at
        # its first byte), flagged there and spread to the pixel's other two bytes
        for j in range(n):
            a, o = srow[j], orow[j]
            ero[j] = a - o if a > o else 0
        e0, e1, e2 = ero[: n - 2], ero[1 : n - 1], ero[2:n]
        for j in range(n - 2):
            top3[j] = np.uint16(e0[j]) + np.uint16(e1[j]) + np.uint16(e2[j])
        top3[n - 2] = 0
        top3[n - 1] = 0
        f2 = flag[2:]
        for j in range(n):
            f2[j] = first[j] if top3[j] >= thr else np.uint8(0)
        f0, f1 = flag[:n], flag[1 : n + 1]
        # a select as a byte mask (0 or 255): the branch-free form vectorises
        for j in range(n):
            m = np.uint8(0) - (f2[j] | f1[j] | f0[j])
            orow[j] = (orow[j] & m) | (srow[j] & ~m)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def band_sums_u8(img, ints, scaled):
    """10-row band sums (12, W, 3) uint16 of an (120, W, 3) uint8 image into ``ints`` (exact: at
    most 2550) and ``ints`` · float32(1/10) into ``scaled`` (float32, one product each)."""
    bands, w = ints.shape[0], ints.shape[1]
    n = 3 * w
    tenth = np.float32(0.1)
    for b in range(bands):
        acc = ints[b].ravel()
        for j in range(n):
            acc[j] = 0
        for r in range(10):
            row = img[10 * b + r].ravel()
            for j in range(n):
                acc[j] += row[j]
        sc = scaled[b].ravel()
        for j in range(n):
            sc[j] = np.float32(acc[j]) * tenth


@numba.njit(cache=True, nogil=True, error_model="numpy")
def ratio_band_sums_u8(zone, codes, s16, plane, out):
    """Band means (K, 12, W) float32 of the ratio planes of an 8-bit zone into ``out``, as
    :func:`forkpilot.vision.pipeline._ratio_band_sums8` followed by the features' scaling by
    float32(1/10). Codes: 0 R/S, 1 G/S, 2 B/S (S = max(R+G+B, 1) in float32, one float32
    quotient per pixel, the band's 10 rows summed from the top down in float32), 3 the texture
    energy: the integer band sum of |S(x+1) − S(x−1)| + |S(y+1) − S(y−1)| (0 on the border rows
    and columns, OpenCV's reflected border), times float32(1/765) once per band. ``s16``:
    (120, W) int16 work plane; ``plane``: a (W,) float32 work row (max(S, 1) of one row)."""
    h, w = zone.shape[0], zone.shape[1]
    bands = h // 10
    tenth = np.float32(0.1)
    k765 = np.float32(1.0 / 765.0)
    one = np.float32(1.0)
    z2 = zone.reshape(h, 3 * w)
    n_k = codes.shape[0]
    # one row's R, G, B as float32 and each plane's band sum: contiguous rows, indexed from 0 (see
    # paint_open_u8: the loops vectorise), accumulated here and scaled into ``out`` once per band
    chans = np.empty((3, w), np.float32)
    acc = np.empty((n_k, w), np.float32)
    for y in range(h):
        zr, sr = z2[y], s16[y]
        for x in range(w):
            sr[x] = np.int16(zr[3 * x]) + np.int16(zr[3 * x + 1]) + np.int16(zr[3 * x + 2])
    for b in range(bands):
        for k in range(n_k):
            a = acc[k]
            for x in range(w):
                a[x] = 0.0
        for r in range(10):
            y = 10 * b + r
            sr, zr = s16[y], z2[y]
            c0, c1, c2 = chans[0], chans[1], chans[2]
            for x in range(w):
                c0[x] = np.float32(zr[3 * x])
                c1[x] = np.float32(zr[3 * x + 1])
                c2[x] = np.float32(zr[3 * x + 2])
            for x in range(w):
                sf = np.float32(sr[x])
                plane[x] = sf if sf > one else one
            for k in range(n_k):
                code = codes[k]
                dst = acc[k]
                if code < 3:
                    # the quotients of the band's rows summed from the top down in float32 (from 0:
                    # exact, every quotient is >= 0), as numpy sums the reshaped planes' axis 1
                    ch = chans[code]
                    for x in range(w):
                        dst[x] += ch[x] / plane[x]
                else:
                    # integer sums (at most 15300) held exactly in float32 until the one scaling
                    if 0 < y < h - 1:
                        below, above = s16[y + 1], s16[y - 1]
                        for x in range(w):
                            dst[x] += np.float32(abs(np.int32(below[x]) - np.int32(above[x])))
                    right, left, mid = sr[2:], sr[: w - 2], dst[1 : w - 1]
                    for x in range(w - 2):
                        mid[x] += np.float32(abs(np.int32(right[x]) - np.int32(left[x])))
        for k in range(n_k):
            src, dst = acc[k], out[k, b]
            if codes[k] == 3:
                for x in range(w):
                    dst[x] = (src[x] * k765) * tenth
            else:
                for x in range(w):
                    dst[x] = src[x] * tenth


@numba.njit(cache=True, nogil=True, error_model="numpy")
def snap_table_i16(band, mirrored, pad, h, table):
    """The edge snap's step strengths (12, W + 2·pad) int16 of
    :meth:`forkpilot.vision.pipeline.VergeTracker._snap_table` for the uint16 band sums (12, W,
    3): the band extended by ``pad`` replicated border columns (mirrored: read right to left),
    the box sums of 3 columns, |right box − left box| at every boundary summed over R, G, B,
    0 where a box would leave the extended band. Every value is an integer of at most
    9·2550, so the int32 arithmetic stored as int16 equals the former int16 arithmetic."""
    rows, w = band.shape[0], band.shape[1]
    n = table.shape[1]
    m = 3 * n
    # one row at a time on the interleaved columns (channels 3 apart), in views indexed from 0
    ext = np.empty(m, np.int32)
    box = np.empty(m, np.int32)
    dif = np.empty(m, np.int32)
    for r in range(rows):
        src = band[r].ravel()
        mid = ext[3 * pad : 3 * (pad + w)]
        if mirrored:
            for q in range(w):
                for c in range(3):
                    mid[3 * q + c] = src[3 * (w - 1 - q) + c]
        else:
            for j in range(3 * w):
                mid[j] = src[j]
        for t in range(pad):
            for c in range(3):
                ext[3 * t + c] = mid[c]
                ext[3 * (pad + w + t) + c] = mid[3 * (w - 1) + c]
        cnt = m - 6
        e0, e1, e2, bx = ext[:cnt], ext[3 : 3 + cnt], ext[6 : 6 + cnt], box[:cnt]
        for j in range(cnt):
            bx[j] = e0[j] + e1[j] + e2[j]
        cnt2 = cnt - 3 * h
        right, left, d = box[3 * h : 3 * h + cnt2], box[:cnt2], dif[:cnt2]
        for j in range(cnt2):
            d[j] = abs(right[j] - left[j])
        trow = table[r]
        for t in range(h):
            trow[t] = 0
        for t in range(n - 2, n):
            trow[t] = 0
        for t in range(h, n - 2):
            j = 3 * (t - h)
            trow[t] = dif[j] + dif[j + 1] + dif[j + 2]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def edge_snap_i16(table, rows, start, span, pad, lo, hi, n_b, rel, out):
    """The edge snap of :meth:`forkpilot.vision.pipeline.VergeTracker._edge_snap` from its int16
    step table, per point k: the strengths at the ``n_b`` boundaries from the clipped start (0
    beyond the row's span + 4), the first at least ``rel`` times the strongest (float64
    comparison, as numpy's), and the first maximum of the run of strong steps that begins
    there; ``out`` = the column clipped to the image, − 0.5 (float64)."""
    width = table.shape[1] - 2 * pad
    for k in range(rows.shape[0]):
        st = min(max(start[k], lo), hi)
        base = st + pad
        row = rows[k]
        limit = span[k] + 4
        mx = 0
        for t in range(n_b):
            if t <= limit:
                v = np.int64(table[row, base + t])
                if v > mx:
                    mx = v
        thr = rel * np.float64(mx)
        first = -1
        for t in range(n_b):
            v = np.int64(table[row, base + t]) if t <= limit else 0
            if np.float64(v) >= thr:
                first = t
                break
        best = 0
        if first >= 0:
            # numpy's argmax of the run's strengths (−1 elsewhere): the first maximum of the run
            best_v = -1
            for t in range(first, n_b):
                v = np.int64(table[row, base + t]) if t <= limit else 0
                if not np.float64(v) >= thr:
                    break
                if v > best_v:
                    best_v = v
                    best = t
        out[k] = np.float64(min(max(start[k] + best, 0), width - 1)) - 0.5


@numba.njit(cache=True, nogil=True, error_model="numpy")
def step_candidates(comp, beyond_border, tracking, predicted, margin_px, rows_out, jj_out):
    """The verge candidates of :meth:`forkpilot.vision.pipeline.VergeTracker._candidates` before
    their refinement: per window row, the non-road -> road steps of the (12, 32) component (none
    in a row whose road reaches column 0 when ``beyond_border``); the first step (not
    ``tracking``) or the step nearest the prediction within ``margin_px`` (the first of equals;
    a NaN prediction finds none). Writes the rows that have one and the window column where
    the road starts; returns their number."""
    n_rows, n_cols = comp.shape
    count = 0
    for r in range(n_rows):
        if beyond_border and comp[r, 0]:
            continue
        best_j = -1
        best_d = np.inf
        for j in range(n_cols - 1):
            if comp[r, j + 1] and not comp[r, j]:
                if not tracking:
                    best_j = j
                    break
                d = abs((10.0 * (j + 1) - 0.5) - predicted[r])
                if d <= margin_px and d < best_d:
                    best_d = d
                    best_j = j
        if best_j >= 0:
            rows_out[count] = r
            jj_out[count] = best_j + 1
            count += 1
    return count


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _label4(mask, labels, stack):
    """4-connected components of a bool grid, labelled 1, 2, ... in the raster order of their
    first cell (0 outside the mask), as ``cv2.connectedComponents`` numbers them; returns the
    number of labels including 0, as it does."""
    h, w = mask.shape
    labels[:] = 0
    n = 1
    for r0 in range(h):
        for c0 in range(w):
            if mask[r0, c0] and labels[r0, c0] == 0:
                labels[r0, c0] = n
                stack[0] = r0 * w + c0
                top = 1
                while top > 0:
                    top -= 1
                    r, c = divmod(stack[top], w)
                    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                        rr, cc = r + dr, c + dc
                        if 0 <= rr < h and 0 <= cc < w and mask[rr, cc] and labels[rr, cc] == 0:
                            labels[rr, cc] = n
                            stack[top] = rr * w + cc
                            top += 1
                n += 1
    return n


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _first_max_label(counts):
    """The road label (1..) with the most counts, the first of equals; label 0 (not road) is
    cleared first. ``counts[best]`` is 0 when no road label counted."""
    counts[0] = 0
    best = 0
    for k in range(1, counts.shape[0]):
        if counts[k] > counts[best]:
            best = k
    return best


@numba.njit(cache=True, nogil=True, error_model="numpy")
def ego_component(road, seed, fill_holes, out):
    """:func:`forkpilot.vision.pipeline._ego_component` for flat seed indices: the road component
    holding most seed cells (the first label of equals), else the one with most cells in the
    3 bottom rows, else none; with ``fill_holes``, when the non-road cells form at least two
    components, those not touching the border become road."""
    h, w = road.shape
    labels = np.empty((h, w), np.int64)
    stack = np.empty(h * w, np.int64)
    n = _label4(road, labels, stack)
    out[:] = False
    if n <= 1:
        return
    counts = np.zeros(n, np.int64)
    flat = labels.ravel()
    for i in range(seed.shape[0]):
        counts[flat[seed[i]]] += 1
    best = _first_max_label(counts)
    if counts[best] == 0:
        counts[:] = 0
        for r in range(max(h - 3, 0), h):
            for c in range(w):
                counts[labels[r, c]] += 1
        best = _first_max_label(counts)
        if counts[best] == 0:
            return
    for r in range(h):
        for c in range(w):
            out[r, c] = labels[r, c] == best
    if fill_holes:
        other = ~out
        nh = _label4(other, labels, stack)
        if nh > 2:
            inner = np.ones(nh, np.bool_)
            inner[0] = False
            for c in range(w):
                inner[labels[0, c]] = False
                inner[labels[h - 1, c]] = False
            for r in range(h):
                inner[labels[r, 0]] = False
                inner[labels[r, w - 1]] = False
            for r in range(h):
                for c in range(w):
                    if inner[labels[r, c]]:
                        out[r, c] = True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def area_3to2_u8(src, out, v0, v1):
    """OpenCV's 8-bit ``INTER_AREA`` shrink by 3:2 of ``src`` (3·H/2, 3·W/2, 3) uint8 into ``out``
    (H, W, 3): each output pixel covers 1.5 x 1.5 source pixels, so a block of 3 x 3 source pixels
    gives 2 x 2 outputs with the area weights 4, 2, 2, 1 (/9). The exact mean t/9 of integer
    levels is never half way between two levels, so rounding it, (2t + 9) // 18, gives OpenCV's
    result whatever the float error of its weights (a test compares them). Vertical pairs first
    (2a + b and b + 2c into the (3·W,) uint16 rows ``v0``, ``v1``), then the horizontal ones."""
    ho, wo = out.shape[0], out.shape[1]
    n = 3 * src.shape[1]
    m = wo // 2
    two, four, nine, k18 = np.uint32(2), np.uint32(4), np.uint32(9), np.uint32(18)
    for yp in range(ho // 2):
        a, b, c = src[3 * yp].ravel(), src[3 * yp + 1].ravel(), src[3 * yp + 2].ravel()
        for j in range(n):
            bj = np.uint16(b[j])
            v0[j] = np.uint16(2) * np.uint16(a[j]) + bj
            v1[j] = bj + np.uint16(2) * np.uint16(c[j])
        for r in range(2):
            v = (v0 if r == 0 else v1).reshape(m, 9)
            o = out[2 * yp + r].reshape(m, 6)
            # unsigned division by a constant: a multiply and a shift, no sign fix-up
            for k in range(m):
                vk, ok = v[k], o[k]
                for ch in range(3):
                    p0, p1, p2 = np.uint32(vk[ch]), np.uint32(vk[3 + ch]), np.uint32(vk[6 + ch])
                    ok[ch] = (four * p0 + two * p1 + nine) // k18
                    ok[3 + ch] = (two * p1 + four * p2 + nine) // k18


# feature codes of :func:`assemble_bands`: one of R, G, B scaled to [0, 1], P, or a ratio plane
ASSEMBLE_CODES = {"r": 0, "g": 1, "b": 2, "p": 3, "rn": 4, "gn": 4, "grad": 4}


@numba.njit(cache=True, nogil=True, error_model="numpy")
def assemble_bands(sums, codes, planes, out):
    """``pipeline._assemble`` of the band or window means ``sums`` (3 + K, H, W) float32 into
    ``out`` (H, W, D) float64: feature d is R, G or B (code 0-2) times 1/255 as numpy computes
    it (a float32 product, then widened), P (code 3: B times 1/255 in float32, widened, plus the
    ratio plane ``planes[d]``), or the ratio plane ``planes[d]`` widened (code 4)."""
    k255 = np.float32(1.0 / 255.0)
    h, w = sums.shape[1], sums.shape[2]
    for d in range(codes.shape[0]):
        code = codes[d]
        q = 3 + planes[d]
        for r in range(h):
            for c in range(w):
                if code < 3:
                    out[r, c, d] = np.float64(sums[code, r, c] * k255)
                elif code == 3:
                    out[r, c, d] = np.float64(sums[2, r, c] * k255) + np.float64(sums[q, r, c])
                else:
                    out[r, c, d] = np.float64(sums[q, r, c])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def refine_points(feats, w, k, rows, jj, mirrored, win, out_x, out_score):
    """The sub-window refinement of ``VergeTracker._refined`` with a linear classifier: for point
    i, the 2·win band columns from ``win``·(jj[i] − 1) on (clipped to the image; read mirrored
    when the tracker's frame is), each scored x·w + k on the band features ``feats`` (12, W, D)
    float64 into ``out_score`` (K, 2·win), and ``out_x[i]`` = the span's first column + the
    number of non-road (score ≤ 0) columns − 0.5.

    Interpretation of the dot product's order: numpy's product of the gathered (K, 2·win, D)
    features with w goes through BLAS, which here sums the even and the odd terms in two lanes
    and adds the lanes; the same order is kept, so the scores are bit-identical on this build
    (a test checks them to 1e-9 relative against numpy, and the points bit for bit)."""
    n_w = feats.shape[1]
    d_n = w.shape[0]
    for i in range(rows.shape[0]):
        base = win * jj[i] - win
        r = rows[i]
        nonroad = 0
        for o in range(2 * win):
            c = min(max(base + o, 0), n_w - 1)
            if mirrored:
                c = n_w - 1 - c
            even = feats[r, c, 0] * w[0]
            odd = feats[r, c, 1] * w[1] if d_n > 1 else 0.0
            for d in range(2, d_n, 2):
                even += feats[r, c, d] * w[d]
            for d in range(3, d_n, 2):
                odd += feats[r, c, d] * w[d]
            sc = (even + odd if d_n > 1 else even) + k
            out_score[i, o] = sc
            if sc <= 0:
                nonroad += 1
        out_x[i] = np.float64(base) + np.float64(nonroad) - 0.5


@numba.njit(cache=True, nogil=True, error_model="numpy")
def snap_spans(rows, x, s_max, grid_rows, span, start):
    """The per-point span and start of ``VergeTracker._edge_snap``: span = round(s_max·(1 + 2·row
    /(grid_rows − 1))/3), start = round(x + 0.5) − span, both rounded half to even as
    ``np.round`` does, in numpy's operation order."""
    for k in range(rows.shape[0]):
        sp = np.int64(np.rint(s_max * (1.0 + 2.0 * rows[k] / (grid_rows - 1)) / 3.0))
        span[k] = sp
        start[k] = np.int64(np.rint(x[k] + 0.5)) - sp


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _partial_pivot(m, c):
    """Partial pivoting at column ``c``: swap into row ``c`` the first row at or below it with the
    largest |m[r, c]|, over all of ``m``'s columns; returns whether rows were swapped."""
    p = c
    for r in range(c + 1, m.shape[0]):
        if abs(m[r, c]) > abs(m[p, c]):
            p = r
    if p == c:
        return False
    for j in range(m.shape[1]):
        m[c, j], m[p, j] = m[p, j], m[c, j]
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _inverse_into(a, out):
    """``out`` = the inverse of the small square matrix ``a`` by Gauss-Jordan elimination with
    partial pivoting (the classifier's regularised covariances, never singular; a singular one
    gives non-finite entries, as a zero pivot divides)."""
    d = a.shape[0]
    m = np.empty((d, 2 * d))
    for i in range(d):
        for j in range(d):
            m[i, j] = a[i, j]
            m[i, d + j] = 1.0 if i == j else 0.0
    for c in range(d):
        _partial_pivot(m, c)
        piv = m[c, c]
        for j in range(2 * d):
            m[c, j] /= piv
        for r in range(d):
            if r != c:
                f = m[r, c]
                if f != 0.0:
                    for j in range(2 * d):
                        m[r, j] -= f * m[c, j]
    for i in range(d):
        for j in range(d):
            out[i, j] = m[i, d + j]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _row_stats(x, idx, mean, cov):
    """Mean and unbiased covariance (divisor max(n − 1, 1)) of the rows ``x[idx]``, summed in
    the order of ``idx``: :meth:`forkpilot.vision.classifier.GaussianBayes.class_stats`."""
    n, d = idx.shape[0], x.shape[1]
    for j in range(d):
        mean[j] = 0.0
    for i in range(n):
        for j in range(d):
            mean[j] += x[idx[i], j]
    for j in range(d):
        mean[j] /= n
    for j in range(d):
        for l in range(d):
            cov[j, l] = 0.0
    for i in range(n):
        r = idx[i]
        for j in range(d):
            dj = x[r, j] - mean[j]
            for l in range(j, d):
                cov[j, l] += dj * (x[r, l] - mean[l])
    div = max(n - 1, 1)
    for j in range(d):
        for l in range(j, d):
            cov[j, l] /= div
            cov[l, j] = cov[j, l]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _mahalanobis(x, r, mean, inv):
    """(x[r] − mean)ᵀ inv (x[r] − mean), as ((d @ inv) * d).sum() orders it."""
    d = x.shape[1]
    total = 0.0
    for l in range(d):
        acc = 0.0
        for j in range(d):
            acc += (x[r, j] - mean[j]) * inv[j, l]
        total += acc * (x[r, l] - mean[l])
    return total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def prior_stats(x, seed, others, k, reg, means, covs):
    """``VergeTracker._prior_classifier`` of the window features ``x`` (N, D): the road class
    from the ``seed`` rows, the non-road class from the ``k`` rows of ``others`` farthest
    (Mahalanobis, covariance + ``reg``·I) from it, into ``means`` (2, D) and ``covs`` (2, D, D)
    (index 0 non-road). Of equal distances at the k-th the first in index order is taken;
    numpy's ``argpartition`` leaves that open and sums the k in its own order, and BLAS sums in
    its own: the statistics agree to rounding (tests: 1e-9 relative)."""
    d = x.shape[1]
    _row_stats(x, seed, means[1], covs[1])
    a = covs[1].copy()
    for j in range(d):
        a[j, j] += reg
    inv = np.empty((d, d))
    _inverse_into(a, inv)
    n_o = others.shape[0]
    maha = np.empty(n_o)
    for i in range(n_o):
        maha[i] = -_mahalanobis(x, others[i], means[1], inv)
    # the k smallest of −distance: those below the k-th smallest, then those equal to it in
    # index order (the set of a stable sort's first k, without the sort)
    kth = np.partition(maha, k - 1)[k - 1]
    far = np.empty(k, np.int64)
    t = 0
    for i in range(n_o):
        if maha[i] < kth:
            far[t] = others[i]
            t += 1
    for i in range(n_o):
        if t < k and maha[i] == kth:
            far[t] = others[i]
            t += 1
    _row_stats(x, far[:t], means[0], covs[0])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def adapt_stats(x, road, gate, road_mean, road_cov, reg, min_samples, rate, old_means, old_covs, old_priors, blend, means, covs, priors):
    """The adaptation of ``VergeTracker._adapted`` after the road side of the verge: with
    ``gate`` > 0, road rows farther than ``gate`` (squared Mahalanobis from ``road_mean`` with
    ``road_cov`` + ``reg``·I) leave the road class (``road`` is written); then
    :meth:`forkpilot.vision.classifier.GaussianBayes.fit` at ``rate``, blended with the old
    statistics when ``blend``. Returns False (outputs unset) when a class has fewer than
    ``min_samples`` rows. Sums in row order (BLAS's order differs: tests, 1e-9 relative)."""
    n, d = x.shape[0], x.shape[1]
    if gate > 0:
        a = road_cov.copy()
        for j in range(d):
            a[j, j] += reg
        inv = np.empty((d, d))
        _inverse_into(a, inv)
        for i in range(n):
            if road[i] and not _mahalanobis(x, i, road_mean, inv) <= gate:
                road[i] = False
    n1 = 0
    for i in range(n):
        if road[i]:
            n1 += 1
    n0 = n - n1
    if n1 < min_samples or n0 < min_samples:
        return False
    idx1 = np.empty(n1, np.int64)
    idx0 = np.empty(n0, np.int64)
    i0 = i1 = 0
    for i in range(n):
        if road[i]:
            idx1[i1] = i
            i1 += 1
        else:
            idx0[i0] = i
            i0 += 1
    _row_stats(x, idx0, means[0], covs[0])
    _row_stats(x, idx1, means[1], covs[1])
    priors[0] = n0 / n
    priors[1] = n1 / n
    if blend:
        # (1 − rate)·old + rate·new, as GaussianBayes.fit does in place
        keep = 1 - rate
        for c in range(2):
            for j in range(d):
                means[c, j] = means[c, j] * rate + keep * old_means[c, j]
                for l in range(d):
                    covs[c, j, l] = covs[c, j, l] * rate + keep * old_covs[c, j, l]
            priors[c] = priors[c] * rate + keep * old_priors[c]
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _log_det(a):
    """log |a| of a small symmetric positive-definite matrix, from the pivots of an LU
    decomposition with partial pivoting (NaN when the determinant is not positive)."""
    d = a.shape[0]
    m = a.copy()
    det = 1.0
    for c in range(d):
        if _partial_pivot(m, c):
            det = -det
        piv = m[c, c]
        det *= piv
        if piv == 0.0:
            break
        for r in range(c + 1, d):
            f = m[r, c] / piv
            for j in range(c, d):
                m[r, j] -= f * m[c, j]
    return np.log(det) if det > 0 else np.nan


@numba.njit(cache=True, nogil=True, error_model="numpy")
def linear_discriminant(means, covs, priors, reg, w):
    """The linear classifier of :meth:`forkpilot.vision.classifier.GaussianBayes._prepared`:
    ``w`` = C⁻¹ (m1 − m0) for the pooled C = p0·C0 + p1·C1 + reg·I (the same elementwise
    operations), returns k = −½ wᵀ(m1 + m0). The inverse and the products are summed in loop
    order, not OpenCV's and BLAS's: the same to rounding (tests: 1e-9 relative)."""
    d = means.shape[1]
    pooled = np.empty((d, d))
    for i in range(d):
        for j in range(d):
            pooled[i, j] = priors[0] * covs[0, i, j] + priors[1] * covs[1, i, j] + (reg if i == j else 0.0)
    inv = np.empty((d, d))
    _inverse_into(pooled, inv)
    for i in range(d):
        acc = 0.0
        for j in range(d):
            acc += inv[i, j] * (means[1, j] - means[0, j])
        w[i] = acc
    k = 0.0
    for i in range(d):
        k += w[i] * (means[1, i] + means[0, i])
    return -0.5 * k


@numba.njit(cache=True, nogil=True, error_model="numpy")
def bhattacharyya(means, covs, reg):
    """The Bhattacharyya distance of :meth:`forkpilot.vision.classifier.GaussianBayes._bhattacharyya`
    (covariances + reg·I): ⅛ Δmᵀ C⁻¹ Δm + ½ (log|C| − ½ (log|C0| + log|C1|)), C = ½ (C0 + C1)."""
    d = means.shape[1]
    c0, c1, c = np.empty((d, d)), np.empty((d, d)), np.empty((d, d))
    for i in range(d):
        for j in range(d):
            e = reg if i == j else 0.0
            c0[i, j] = covs[0, i, j] + e
            c1[i, j] = covs[1, i, j] + e
            c[i, j] = 0.5 * (c0[i, j] + c1[i, j])
    inv = np.empty((d, d))
    _inverse_into(c, inv)
    quad = 0.0
    for j in range(d):
        acc = 0.0
        for i in range(d):
            acc += 0.125 * (means[1, i] - means[0, i]) * inv[i, j]
        quad += acc * (means[1, j] - means[0, j])
    return quad + 0.5 * (_log_det(c) - 0.5 * (_log_det(c0) + _log_det(c1)))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cholesky_solve(s, b, out):
    """``out`` = s⁻¹ b for a symmetric positive-definite ``s`` (m, m) and ``b`` (m, q) by the
    Cholesky factor; returns False (``out`` unset) when a pivot falls below the machine epsilon,
    as OpenCV's ``DECOMP_CHOLESKY`` does."""
    m, q = s.shape[0], b.shape[1]
    low = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = s[i, j]
            for t in range(j):
                acc -= low[i, t] * low[j, t]
            if i == j:
                # OpenCV's test (a NaN passes, as there): a pivot below the machine epsilon fails
                if acc < 2.220446049250313e-16:
                    return False
                low[i, i] = np.sqrt(acc)
            else:
                low[i, j] = acc / low[j, j]
    for c in range(q):
        for i in range(m):
            acc = b[i, c]
            for t in range(i):
                acc -= low[i, t] * out[t, c]
            out[i, c] = acc / low[i, i]
        for i in range(m - 1, -1, -1):
            acc = out[i, c]
            for t in range(i + 1, m):
                acc -= low[t, i] * out[t, c]
            out[i, c] = acc / low[i, i]
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def rls_update(phi_pts, x, w, straight_weight, lam, theta, p_old, theta_out, p_out):
    """:meth:`forkpilot.vision.rls.VergeRLS.update` for the block of points with regressor
    ``phi_pts`` (3, n), targets ``x``, weights ``w`` (floored at 1e-6) and, with
    ``straight_weight`` > 0, the pseudo-measurement α = 0 last: equations (a)-(c), the gain by
    a Cholesky solve, P symmetrised. Writes ``theta_out`` and ``p_out``; returns False (outputs
    unset) when the innovation matrix is not positive definite (the numpy form then takes the
    least-squares solution). Loop-order sums: the same to rounding (tests: 1e-9 relative)."""
    n = x.shape[0]
    m = n + 1 if straight_weight > 0 else n
    phi = np.zeros((3, m))
    xb = np.empty(m)
    wb = np.empty(m)
    for i in range(n):
        for r in range(3):
            phi[r, i] = phi_pts[r, i]
        xb[i] = x[i]
        wb[i] = 1e-6 if w[i] < 1e-6 else w[i]  # np.maximum: a NaN stays NaN
    if m > n:
        phi[2, n] = 1.0
        xb[n] = 0.0
        wb[n] = straight_weight
    pphi = np.empty((3, m))
    for r in range(3):
        for i in range(m):
            acc = 0.0
            for t in range(3):
                acc += p_old[r, t] * phi[t, i]
            pphi[r, i] = acc
    s = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for t in range(3):
                acc += phi[t, i] * pphi[t, j]
            s[i, j] = acc
        s[i, i] += lam / wb[i]
    pphi_t = np.ascontiguousarray(pphi.T)
    sol = np.empty((m, 3))
    if not _cholesky_solve(s, pphi_t, sol):
        return False
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for i in range(m):
                acc += sol[i, r] * pphi_t[i, c]
            p_out[r, c] = (p_old[r, c] - acc) / lam
    for r in range(3):
        for c in range(r + 1, 3):
            v = (p_out[r, c] + p_out[c, r]) * 0.5
            p_out[r, c] = v
            p_out[c, r] = v
    for i in range(m):
        xh = phi[0, i] * theta[0] + phi[1, i] * theta[1] + phi[2, i] * theta[2]
        xb[i] = (xb[i] - xh) * wb[i]
    g = np.zeros(3)
    for r in range(3):
        for i in range(m):
            g[r] += phi[r, i] * xb[i]
    for r in range(3):
        theta_out[r] = theta[r] + (p_out[r, 0] * g[0] + p_out[r, 1] * g[1] + p_out[r, 2] * g[2])
    return True


@intrinsic
def _fma(typingctx, a, b, c):
    """a·b + c rounded once (LLVM's fma): what OpenBLAS's kernels compute."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _residual(phi, i, hyp, t, x):
    """|φᵢ·θ_t − xᵢ| with the product as numpy's (n, 3) @ (3, m) computes it on this build:
    OpenBLAS's kernel chains fused multiply-adds over the 3 terms, fma(φ2, θ2, fma(φ1, θ1,
    φ0·θ0)) (a test checks it against numpy bit for bit). The points lie on a half-pixel
    lattice, so a hypothesis through three of them often puts another exactly at the inlier
    tolerance: the rounding decides, and it must be the same."""
    return abs(_fma(phi[2, i], hyp[t, 2], _fma(phi[1, i], hyp[t, 1], phi[0, i] * hyp[t, 0])) - x[i])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def consensus(phi, x, w, a_max, lean, lean_row, tol, keep):
    """``VergeTracker._consensus`` for the points' regressor ``phi`` (3, n) (rows 1, s, s²),
    targets ``x`` and weights ``w``: the weighted least-squares fit of all points when every
    point lies within ``tol`` of it and it passes the screens (|α| ≤ ``a_max``; with ``lean``
    > 0, ``lean_row``·θ ≤ −``lean``), else the quadratic through three points (every triple, in
    itertools.combinations order, by the same divided differences as ``_hypotheses``) with the
    largest inlier weight less 1e-3 of the inliers' residuals, the first of equals. Writes the
    consensus indices into ``keep`` and returns (their number, whether the direction screen
    was applied). The fit's solve and the residual products are summed in loop order (the
    numpy form: OpenCV's Cholesky and BLAS), so only a residual or a score within rounding of
    a threshold or of another could decide otherwise (camvid-dev: none, docs/vision.md)."""
    n = x.shape[0]
    if n <= 3:
        for i in range(n):
            keep[i] = i
        return n, False
    # the weighted normal equations with the 1e-9 ridge of the numpy form
    a = np.empty((3, 3))
    b = np.empty((3, 1))
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for i in range(n):
                acc += phi[r, i] * w[i] * phi[c, i]
            a[r, c] = acc + (1e-9 if r == c else 0.0)
        acc = 0.0
        for i in range(n):
            acc += phi[r, i] * w[i] * x[i]
        b[r, 0] = acc
    th = np.empty((3, 1))
    fits = _cholesky_solve(a, b, th) and abs(th[2, 0]) <= a_max
    if fits:
        for i in range(n):
            if not abs(phi[0, i] * th[0, 0] + phi[1, i] * th[1, 0] + phi[2, i] * th[2, 0] - x[i]) <= tol:
                fits = False  # also for a NaN, as numpy's max of the residuals
                break
    if fits and (lean <= 0 or lean_row[0] * th[0, 0] + lean_row[1] * th[1, 0] + lean_row[2] * th[2, 0] <= -lean):
        for i in range(n):
            keep[i] = i
        return n, lean > 0
    m = n * (n - 1) * (n - 2) // 6
    hyp = np.empty((m, 3))
    ok = np.empty(m, np.bool_)
    plausible = np.empty(m, np.bool_)
    s = phi[1]
    t = 0
    any_ok = any_plausible = False
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                si, sj, sk, xi = s[i], s[j], s[k], x[i]
                fij = (x[j] - xi) / (sj - si)
                fjk = (x[k] - x[j]) / (sk - sj)
                alpha = (fjk - fij) / (sk - si)
                beta = fij - alpha * (si + sj)
                gamma = (xi - fij * si) + (si * alpha) * sj
                hyp[t, 0], hyp[t, 1], hyp[t, 2] = gamma, beta, alpha
                ok[t] = abs(alpha) <= a_max
                plausible[t] = ok[t] and lean_row[0] * gamma + lean_row[1] * beta + lean_row[2] * alpha <= -lean
                any_ok |= ok[t]
                any_plausible |= plausible[t]
                t += 1
    screened = False
    if lean > 0:
        if any_plausible:
            ok, screened = plausible, True
        elif fits:
            for i in range(n):
                keep[i] = i
            return n, False
    if not any_ok:
        for i in range(n):
            keep[i] = i
        return n, screened
    best, best_score = -1, -np.inf
    for t in range(m):
        if not ok[t]:
            continue
        inl_w = 0.0
        res_sum = 0.0
        for i in range(n):
            e = _residual(phi, i, hyp, t, x)
            if e <= tol:
                inl_w += w[i]
                res_sum += e
        score = inl_w - 1e-3 * res_sum
        if best < 0 or score > best_score:
            best, best_score = t, score
    count = 0
    for i in range(n):
        if _residual(phi, i, hyp, best, x) <= tol:
            keep[count] = i
            count += 1
    return count, screened


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel for the argument types the tracker
    passes, on a small zone, so that no frame pays for it."""
    comp = np.zeros((12, 32), np.bool_)
    comp[:, 10:] = True
    step_candidates(comp, True, True, np.full(12, 95.0), 30.0, np.empty(12, np.int64), np.empty(12, np.int64))
    ego_component(comp, np.arange(300, 310, dtype=np.int64), True, np.empty((12, 32), np.bool_))
    rng = np.random.default_rng(0)
    zone = rng.integers(0, 256, (20, 16, 3), dtype=np.uint8)
    out = np.empty_like(zone)
    paint_open_u8(zone, 7, 3, 60.0, out, np.empty(48, np.uint8))
    ints, scaled = np.empty((2, 16, 3), np.uint16), np.empty((2, 16, 3), np.float32)
    band_sums_u8(out, ints, scaled)
    sums = np.empty((5, 2, 16), np.float32)
    ratio_band_sums_u8(out, np.array([2, 0, 3], np.int64), np.empty((20, 16), np.int16), np.empty(16, np.float32), sums[2:])
    table = np.zeros((2, 56), np.int16)
    snap_table_i16(ints, True, 20, 3, table)
    edge_snap_i16(table, np.array([0, 1], np.int64), np.array([3, 30], np.int64), np.array([2, 3], np.int64), 20, 3, 40, 8, 0.5, np.empty(2))
    assemble_bands(sums, np.array([0, 3, 4, 4], np.int64), np.array([0, 0, 1, 2], np.int64), np.empty((2, 16, 4)))
    snap_spans(np.array([0, 11], np.int64), np.array([3.5, 200.5]), 30, 12, np.empty(2, np.int64), np.empty(2, np.int64))
    area_3to2_u8(rng.integers(0, 256, (6, 12, 3), dtype=np.uint8), np.empty((4, 8, 3), np.uint8), np.empty(36, np.uint16), np.empty(36, np.uint16))
    feats = rng.random((40, 4))
    means, covs = np.empty((2, 4)), np.empty((2, 4, 4))
    prior_stats(feats, np.arange(10, dtype=np.int64), np.arange(10, 40, dtype=np.int64), 8, 1e-4, means, covs)
    road = np.arange(40) % 3 == 0
    adapt_stats(feats, road, 9.0, means[1], covs[1], 1e-4, 4, 0.7, means.copy(), covs.copy(), np.array([0.5, 0.5]), True, np.empty((2, 4)), np.empty((2, 4, 4)), np.empty(2))
    linear_discriminant(means, covs, np.array([0.4, 0.6]), 1e-4, np.empty(4))
    bhattacharyya(means, covs, 1e-4)
    rls_update(rng.random((3, 5)), rng.random(5), rng.random(5), 1.0, 0.35, np.zeros(3), np.eye(3), np.empty(3), np.empty((3, 3)))
    ys = np.array([124.5, 144.5, 164.5, 184.5, 204.5, 234.5])
    ph = np.stack([np.ones(6), (ys - 180.0) / 60.0, ((ys - 180.0) / 60.0) ** 2])
    consensus(ph, np.array([100.0, 90.0, 80.0, 300.0, 60.0, 45.0]), np.full(6, 0.3), 72.0, 0.295, np.array([0.0, 1.0 / 60.0, 2.0 / 60.0]), 8.0, np.empty(6, np.int64))
    refine_points(np.zeros((2, 16, 4)), np.ones(4), -1.0, np.array([0, 1], np.int64), np.array([1, 2], np.int64), True, 4, np.empty(2), np.empty((2, 8)))
