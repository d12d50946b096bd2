"""The road-edge check of the vision node: a verge estimate is trusted only while it is consistent
with being the edge of the road the truck drives on.

Two tests, both on the flat ground plane through the camera mount:

- *The verge passes beside the truck.* The truck drives on the road, so the verge it follows lies
  at least half the truck's width to the side of its axis at the nearest look-ahead
  (``clearance_at_m``, on the verge's side). A verge nearer than that, or on the other side, runs
  under the truck: either the estimate follows another edge (a shadow boundary sweeping across
  the road, a lane line seen across) or the truck is already heading over the verge. In both
  cases following it is wrong; stopping is safe.
- *The road implied by a held verge has a plausible width.* While the verge is held beyond the
  image border (or coasted) it is a prediction, not a measurement. The road it implies lies on
  the road side of it; in a window row where the ego road component ends before the opposite
  image border, that end is the road's other edge, and the ground distance between the two
  edges is the road's width there. When at least ``width_rows`` rows measure a width below
  ``min_road_width_m`` the prediction contradicts the frame: the truck has drifted towards the
  opposite verge while the held verge stayed where it was.

Interpretation: the paper tracks the verge in the image alone and does not say when an estimate
stops being the road's edge; these tests use only the frame's own segmentation, the camera mount
and the truck's width, and a failed test ends the track (the next frame re-initialises).
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.vehicle.mounts import pixel_to_ground
from forkpilot.vehicle.spec import CameraMount
from forkpilot.vision.config import RoadCheckConfig
from forkpilot.vision.ground import lateral_heading, working_mount
from forkpilot.vision.pipeline import GRID_COLS, ROW_CENTRES, WIN

#: prefixes of the tracker's reasons for a valid verge that is a prediction, not a measurement
PREDICTED_REASONS = ("verge beyond the image border", "coasting")


def road_widths_m(coeffs: tuple[float, float, float], windows: np.ndarray, side: str, mount: CameraMount) -> np.ndarray:
    """Per window row (12,), the ground width [m] of the road between the verge and the far end of
    the ego road component on the road side of it; inf where that component reaches the opposite
    image border (the width is at least what is visible), NaN where the row has no road on the road
    side of the verge."""
    a, b, c = coeffs
    xv = a * ROW_CENTRES * ROW_CENTRES + b * ROW_CENTRES + c
    centres = WIN * np.arange(GRID_COLS) + (WIN - 1) / 2.0
    m = working_mount(mount)
    out = np.full(len(ROW_CENTRES), np.nan)
    for i, (y, x) in enumerate(zip(ROW_CENTRES, xv)):
        if not math.isfinite(x):
            continue
        road_side = centres < x if side == "right" else centres > x
        cols = np.nonzero(windows[i] & road_side)[0]
        if not len(cols):
            continue
        if side == "right":
            j = int(cols.min())
            if j == 0:
                out[i] = math.inf
                continue
            x_edge = WIN * j - 0.5
        else:
            j = int(cols.max())
            if j == GRID_COLS - 1:
                out[i] = math.inf
                continue
            x_edge = WIN * (j + 1) - 0.5
        g = pixel_to_ground(m, np.array([[x_edge, y], [x, y]]))
        if np.isfinite(g).all():
            out[i] = float(np.hypot(*(g[0] - g[1])))
    return out


def road_edge_problem(
    coeffs: tuple[float, float, float], windows: np.ndarray, side: str, mount: CameraMount, cfg: RoadCheckConfig, predicted: bool
) -> str | None:
    """Why the verge ``coeffs`` (320x240 working image) is not the road's edge, or None.
    ``windows`` is the frame's ego road component (12, 32), ``predicted`` whether the estimate is a
    prediction (held beyond the border or coasted) rather than a measurement."""
    (y_near,), _ = lateral_heading(coeffs, mount, (cfg.clearance_at_m,))
    beside = -y_near if side == "right" else y_near  # distance to the verge's side of the axis
    if math.isfinite(beside) and beside < cfg.clearance_m:
        return f"verge runs under the truck ({beside:+.2f} m beside its axis at {cfg.clearance_at_m:g} m, below {cfg.clearance_m:g} m)"
    if predicted and cfg.min_road_width_m > 0:
        w = road_widths_m(coeffs, windows, side, mount)
        narrow = np.isfinite(w) & (w < cfg.min_road_width_m)
        if int(narrow.sum()) >= cfg.width_rows:
            return f"held verge implies a road {float(np.median(w[narrow])):.1f} m wide on {int(narrow.sum())} rows (below {cfg.min_road_width_m:g} m)"
    return None
