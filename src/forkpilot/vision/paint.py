"""Lane paint taken out of the window features (enhanced method, ``paint_open_px``).

Road masks count lane markings as road, but a window that holds a painted line (an edge line, a
cycle-lane line, double yellow lines along the kerb) is brighter and more textured than the asphalt
round it, so the window classifier calls it non-road. The ego road then ends at the paint, and the
verge locks on the line instead of the kerb beyond it: this was the largest failure mode on real
urban frames (docs/vision.md, fifth accuracy round).

Interpretation: a painted line is a bright structure that is narrow across the image rows. A grey
opening of each row with a horizontal segment of ``kernel_px`` pixels (erosion, then dilation)
removes every bright structure narrower than the segment and keeps wider ones, whatever their
colour. A pixel takes its opened value only when it stands above it by at least ``min_contrast``
levels summed over R, G and B (the white top-hat), so that the opening does not also flatten
the fine texture of asphalt and pavement. The cleaned zone feeds the window features and the
classifier's band profiles; the edge snap still looks at the original pixels, whose colour steps
are where the verge is.

``kernel_px`` and ``min_contrast`` were fitted leave one sequence out on camvid-dev
(docs/vision.md); a 0.15 m line seen across the rows through the vehicle's camera mount is
6–15 px wide from the top to the bottom of the active zone, so a 7 px segment removes the far
lines whole and narrows the near ones.
"""

from __future__ import annotations

import numpy as np


def suppress_paint(zone: np.ndarray, kernel_px: int, min_contrast: float, scratch=None) -> np.ndarray:
    """The zone (H, W, 3), uint8 or float32 levels in [0, 255], with its narrow bright structures
    (lane paint) replaced by the row-wise grey opening of width ``kernel_px``; an array of the
    input's dtype, new unless ``scratch`` (a :class:`forkpilot.vision.pipeline.Scratch`, whose
    arrays the next call overwrites) is given. ``kernel_px`` < 2 returns the zone unchanged."""
    import cv2

    if kernel_px < 2:
        return zone
    src = np.ascontiguousarray(zone)
    if scratch is None:
        from forkpilot.vision.pipeline import Scratch

        scratch = Scratch()
    shape, hw = src.shape, src.shape[:2]
    # OpenCV's default border for morphology leaves the outside of the image out of the min and
    # the max, so a line at the image edge is judged on the pixels inside only
    opened = cv2.morphologyEx(src, cv2.MORPH_OPEN, np.ones((1, int(kernel_px)), np.uint8), dst=scratch("paint_opened", shape, src.dtype))
    # the white top-hat summed over the bands: how far each pixel stands above its opening (an
    # opening never exceeds its input, so the difference is never negative); the float sum is
    # exact and, on this machine, eight times faster than OpenCV's 8-bit transform
    diff = cv2.subtract(src, opened, dst=scratch("paint_diff", shape, src.dtype))
    if diff.dtype != np.float32:
        diff_f = scratch("paint_diff_f32", shape)
        np.copyto(diff_f, diff)
        diff = diff_f
    tophat = cv2.transform(diff, np.ones((1, 3), np.float32), dst=scratch("paint_tophat", hw))
    paint = (tophat >= min_contrast).view(np.uint8)
    out = scratch("paint_out", shape, src.dtype)
    np.copyto(out, src)
    cv2.copyTo(opened, paint, out)
    return out
