"""HAM grid: templates against direct evaluation, the f function and CV recursion in closed form,
zones, octant symmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.sonar.config import default_config
from forkpilot.sonar.ham import HamGrid, HamTemplates, range_factor

HAM = default_config().ham.model_copy(update={"width_m": 12.0, "height_m": 12.0, "origin_x_m": -6.0, "origin_y_m": -6.0})
D_MIN, D_MAX, ALPHA = 0.3, 5.0, math.radians(15.0)
TPL = HamTemplates(HAM, D_MIN, D_MAX, ALPHA)
CENTRE = (0.025, 0.025)  # centre of cell (120, 120)


def _grid(fill=None, rng=None):
    g = HamGrid(HAM, TPL)
    if fill is not None:
        g.cv[:] = rng.uniform(-1, 1, g.cv.shape).astype(np.float32)
    return g


@settings(max_examples=40, deadline=None)
@given(
    heading=st.floats(-math.pi, math.pi),
    r=st.floats(0.35, 5.5),
    theta=st.one_of(st.none(), st.floats(-0.21, 0.21)),
    kind=st.sampled_from(["wall", "edge", "unknown"]),
    cx=st.integers(-100, 100),
    cy=st.integers(-100, 100),
)
def test_templates_equal_direct_evaluation(heading, r, theta, kind, cx, cy):
    """Second method: f evaluated for every cell directly (same quantised heading and angle), on a
    random prior map, also when the beam leaves the grid."""
    rng = np.random.default_rng((cx + 100) * 1000 + cy + 100)
    a, b = _grid(True, rng), None
    b = HamGrid(HAM, TPL)
    b.cv[:] = a.cv
    x, y = (cx + 0.5) * HAM.resolution_m, (cy + 0.5) * HAM.resolution_m
    a.update_end(x, y, heading, r, theta, kind)
    b.update_end_direct(x, y, heading, r, theta, kind)
    assert np.abs(a.cv - b.cv).max() < 1e-6


def test_f_and_first_update_closed_form():
    g = _grid()
    r, th = 3.0, math.radians(6.0)
    g.update_end(*CENTRE, 0.0, r, th, "edge")
    ix0, iy0 = g.cell_of(*CENTRE)
    # a full-zone cell on the listening direction, and a vacant one half-way
    for rho, m, sigma, sign in ((r, HAM.m_full, HAM.sigma_full_deg, 1.0), (1.5, HAM.m_vacant, HAM.sigma_vacant_deg, -1.0)):
        ix = ix0 + int(round(rho * math.cos(th) / HAM.resolution_m))
        iy = iy0 + int(round(rho * math.sin(th) / HAM.resolution_m))
        cx, cy = (ix - ix0) * HAM.resolution_m, (iy - iy0) * HAM.resolution_m
        rho_c, phi = math.hypot(cx, cy), math.atan2(cy, cx)
        f = (1 - (rho_c - D_MIN) / (2 * (D_MAX - D_MIN))) * math.exp(-((phi - th) ** 2) / (2 * math.radians(sigma) ** 2))
        assert g.cv[iy, ix] == pytest.approx(sign * m * f, rel=1e-5)


def test_cv_recursion_converges_geometrically():
    """CV(k) = m f + (1 - m) CV(k-1) from 0: CV(k) = f (1 - (1 - m)^k)."""
    g = _grid()
    ix0, iy0 = g.cell_of(*CENTRE)
    ix = ix0 + int(round(2.0 / HAM.resolution_m))
    vals = []
    for _ in range(6):
        g.update_end(*CENTRE, 0.0, 2.0, 0.0, "edge")
        vals.append(float(g.cv[iy0, ix]))
    f = float(range_factor(np.array(2.0), D_MIN, D_MAX))
    for k, v in enumerate(vals, 1):
        assert v == pytest.approx(f * (1 - (1 - HAM.m_full) ** k), rel=1e-5)


def test_unconfirmed_reading_is_centred_on_the_axis_with_less_certainty():
    g1, g2 = _grid(), _grid()
    g1.update_end(*CENTRE, 0.0, 2.0, 0.0, "edge")
    g2.update_end(*CENTRE, 0.0, 2.0, None, "unknown")
    assert np.allclose(g2.cv, HAM.unconfirmed_certainty * g1.cv, atol=1e-7)


def test_wall_full_zone_is_a_line_not_an_arc():
    g = _grid()
    r, th = 2.0, math.radians(9.0)
    g.update_end(*CENTRE, 0.0, r, th, "wall")
    occ = np.argwhere(g.cv > 0)
    ix0, iy0 = g.cell_of(*CENTRE)
    dx, dy = (occ[:, 1] - ix0) * HAM.resolution_m, (occ[:, 0] - iy0) * HAM.resolution_m
    dist_to_line = dx * math.cos(th) + dy * math.sin(th) - r
    assert np.abs(dist_to_line).max() <= HAM.full_thickness_m + 1e-9
    # the line reaches the beam edge, where an arc at r would be 2(1/cos(15°)-1)r ≈ 7 cm off
    assert np.degrees(np.arctan2(dy, dx)).min() < -14.0


def test_no_echo_and_beyond_max_range():
    g = _grid()
    g.update_end(*CENTRE, 0.3, math.inf, None)
    assert not g.cv.any()
    g.update_end(*CENTRE, 0.3, 6.0, None)  # beyond d_max: vacant only
    assert g.cv.max() == 0.0 and g.cv.min() < 0.0


def test_octant_symmetry_rotates_the_update():
    """A reading at heading ψ + 90° is the reading at ψ rotated by 90° about the end's cell."""
    a, b = _grid(), _grid()
    psi = math.radians(21.0)
    a.update_end(*CENTRE, psi, 2.5, math.radians(3.0), "edge")
    b.update_end(*CENTRE, psi + math.pi / 2, 2.5, math.radians(3.0), "edge")
    # the grid is square with the end at the exact centre cell (120, 120) of 240: np.rot90 maps it
    assert a.cv.shape[0] == a.cv.shape[1] == 240 and a.cell_of(*CENTRE) == (120, 120)
    rot = np.zeros_like(a.cv)
    rot[1:, 1:] = np.rot90(a.cv[1:, 1:], k=-1)  # (x, y) -> (-y, x) about cell 120 of 1..239 (rows = y)
    assert np.allclose(rot, b.cv, atol=1e-6)


def test_mirror_symmetry_flips_the_listening_angle():
    """Heading 90° − ψ with −θ is the mirror image (about the diagonal) of heading ψ with θ."""
    a, b = _grid(), _grid()
    a.update_end(*CENTRE, math.radians(12.0), 2.5, math.radians(6.0), "edge")
    b.update_end(*CENTRE, math.radians(78.0), 2.5, math.radians(-6.0), "edge")
    assert np.allclose(a.cv.T, b.cv, atol=1e-6)


def test_follow_scrolls_the_grid_by_whole_cells():
    g = _grid()
    g.update_end(*CENTRE, 0.0, 2.0, 0.0, "edge")
    before = g.cv.copy()
    ix, iy = g.cell_of(2.025, 0.025)
    assert not g.follow(0.0, 0.0, 5.0)  # already well inside
    assert g.follow(4.0, -1.0, 5.0)  # 2 m from the edge: recentred
    # the same world cell holds the same value after the shift
    jx, jy = g.cell_of(2.025, 0.025)
    assert g.cv[jy, jx] == before[iy, ix] != 0.0
    # the shift (80 cells in x, -20 in y) keeps the whole reading (x 0..2.1 m, |y| < 0.6 m) inside
    assert g.origin == pytest.approx((HAM.origin_x_m + 4.0, HAM.origin_y_m - 1.0))
    assert np.abs(g.cv).sum() == pytest.approx(np.abs(before).sum(), rel=1e-6)
    cx, cy = g.cell_of(4.0, -1.0)
    assert (cx, cy) == (g.nx // 2, g.ny // 2)
