"""Lane paint taken out of the window features (``paint_open_px``, :mod:`forkpilot.vision.paint`)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.vehicle.mounts import pixel_to_ground
from forkpilot.vehicle.spec import default_spec
from forkpilot.vision.config import default_config
from forkpilot.vision.evaluate import score_frame
from forkpilot.vision.ground import working_mount
from forkpilot.vision.paint import suppress_paint
from forkpilot.vision.pipeline import VergeTracker
from forkpilot.vision.synth import RoadScene, render


@settings(max_examples=30, deadline=None)
@given(
    line_px=st.integers(1, 6),
    wide_px=st.integers(8, 40),
    base=st.integers(20, 150),
    bump=st.integers(30, 100),
    col=st.integers(10, 250),
)
def test_a_narrow_bright_line_is_removed_and_a_wide_region_kept(line_px, wide_px, base, bump, col):
    """Closed form on a flat zone: a bright vertical line narrower than the 7 px segment takes
    the background level; a bright band wider than it and a step edge stay exactly as they were."""
    zone = np.full((20, 320, 3), base, np.uint8)
    zone[:, 300:] = base + 40  # a step edge (a kerb)
    zone[:, col : col + line_px] = base + bump  # paint
    wide = col + line_px + 10
    zone[:, wide : wide + wide_px] = base + bump  # a surface wider than the segment
    out = suppress_paint(zone, 7, 60.0)
    want = zone.copy()
    want[:, col : col + line_px] = base
    assert out.dtype == zone.dtype
    assert np.array_equal(out, want)


def test_contrast_threshold_and_float_zone():
    """A line whose top-hat (summed over R, G, B) is below the threshold stays; the float32
    zone of the scaled path gives the same result as the uint8 one."""
    zone = np.full((10, 64, 3), 100, np.uint8)
    zone[:, 20:23] = 115  # 45 levels summed: texture, below 60
    zone[:, 40:43] = (160, 160, 100)  # yellow paint: 120 levels summed
    out = suppress_paint(zone, 7, 60.0)
    assert np.array_equal(out[:, 20:23], zone[:, 20:23])
    assert (out[:, 40:43] == 100).all()
    out_f = suppress_paint(zone.astype(np.float32), 7, 60.0)
    assert out_f.dtype == np.float32 and np.array_equal(out_f, out.astype(np.float32))
    assert suppress_paint(zone, 0, 60.0) is zone  # off


def _painted(scene: RoadScene, rng: np.random.Generator, side: str, inset_m: float, width_m: float):
    """A rendered road with a white line of ``width_m`` painted ``inset_m`` inside the verge, as
    a cycle-lane or edge line; the mask keeps the paint as road, as road labels do."""
    rgb, mask = render(scene, rng)
    if width_m <= 0:
        return rgb, mask
    m = working_mount(default_spec().sensors.camera)
    vv, uu = np.mgrid[0:240, 0:320]
    g = pixel_to_ground(m, np.stack([uu.ravel(), vv.ravel()], axis=1).astype(float)).reshape(240, 320, 2)
    gx, gy = g[..., 0], g[..., 1]
    ok = np.isfinite(gx) & (gx < 200.0)
    centre = scene.offset_m + 0.5 * scene.curvature_1pm * np.where(ok, gx, 0.0) ** 2
    sign = 1.0 if side == "left" else -1.0
    inside = sign * (centre + sign * scene.width_m / 2 - np.where(ok, gy, 0.0))  # distance from the verge into the road
    line = ok & (inside >= inset_m) & (inside <= inset_m + width_m)
    rgb = rgb.copy()
    rgb[line] = np.clip(rng.normal(225.0, 8.0, size=(int(line.sum()), 3)), 0, 255).astype(np.uint8)
    return rgb, mask


def _track_error(side: str, kernel_px: int, width_m: float) -> float:
    cfg = default_config()
    enh = cfg.methods["enhanced"].model_copy(update={"paint_open_px": kernel_px})
    cfg = cfg.model_copy(update={"methods": {**cfg.methods, "enhanced": enh}})
    rng = np.random.default_rng(7)
    tracker = VergeTracker(side, "enhanced", cfg)
    errors = []
    for f in range(12):
        scene = RoadScene(width_m=4.0, offset_m=0.3 * np.sin(0.5 * f), curvature_1pm=0.01 * np.cos(0.4 * f))
        rgb, mask = _painted(scene, rng, side, inset_m=0.35, width_m=width_m)
        res = tracker.process(rgb)
        s = score_frame(res.verge, res.windows, mask, side)
        assert s.lost == 0
        errors.append(s.errors[0])
    return float(np.concatenate(errors).mean())


@pytest.mark.parametrize("side", ["left", "right"])
def test_tracker_finds_the_verge_beyond_a_painted_line(side):
    """A line 0.35 m inside the verge, narrower than the segment in every row (0.05 m: 2–5 px
    through the mount), splits the ego road and the verge locks on it without the suppression
    (> 10 px); with it the error is that of the same road without paint (within 1 px), and on
    the unpainted road the suppression changes the error by less than 0.5 px."""
    clean_off, clean_on = _track_error(side, 0, 0.0), _track_error(side, 7, 0.0)
    painted_off, painted_on = _track_error(side, 0, 0.05), _track_error(side, 7, 0.05)
    assert painted_off > 10.0
    assert painted_on <= clean_off + 1.0
    assert abs(clean_on - clean_off) < 0.5


def test_paint_config_is_validated():
    from forkpilot.errors import ConfigError
    from forkpilot.vision.config import parse_config

    for key, bad in (("paint_open_px", 40), ("paint_open_px", -1), ("paint_min_contrast", 800.0)):
        data = default_config().model_dump(mode="json")
        data["methods"]["enhanced"][key] = bad
        with pytest.raises(ConfigError, match=f"methods.enhanced.{key}"):
            parse_config(data)
