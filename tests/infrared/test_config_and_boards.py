"""The room's config validation, and the symmetric circle grid."""

from __future__ import annotations

import numpy as np
import pytest

from forkpilot.errors import ConfigError
from forkpilot.infrared.calibration import BoardSpec, calibrate_camera, find_board
from forkpilot.infrared.config import config_from_dict, default_config, load_config, with_overrides
from forkpilot.infrared.synthetic import render_circles
from forkpilot.infrared.triangulate import CameraModel
from infrared.conftest import rig_poses


def test_shipped_config_is_valid_and_bad_values_name_the_key(tmp_path):
    cfg = default_config()
    assert cfg.stripe.method in ("gauss", "cog", "steger")
    data = cfg.model_dump()
    data["virtual_space"]["safety_distance_m"] = -1.0
    with pytest.raises(ConfigError, match=r"virtual_space\.safety_distance_m.*> 0"):
        config_from_dict(data)
    data = cfg.model_dump()
    data["stripe"]["method"] = "magic"
    with pytest.raises(ConfigError, match=r"stripe\.method"):
        config_from_dict(data)
    data = cfg.model_dump()
    data["node"]["surprise"] = 1
    with pytest.raises(ConfigError, match=r"node\.surprise"):
        config_from_dict(data)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("stripe: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(tmp_path / "bad.yaml")
    assert with_overrides(cfg, "stripe", method="cog").stripe.method == "cog"


def test_symmetric_circle_grid_calibration():
    cam = CameraModel(620.0, 620.0, 322.0, 238.0, (-0.08, 0.01, 0.0, 0.0, 0.0), (640, 480))
    board = BoardSpec.parse("circles:7x7:0.0375")
    rng = np.random.default_rng(11)
    images = []
    for i, (rvec, tvec) in enumerate(rig_poses(rng, 8)):
        # the 7x7 grid spans 0.225 m: centre it like the chessboard rig, a little further away
        tvec = tvec + np.array([0.0, -0.04, 0.25])
        images.append((f"circles{i}.png", render_circles(cam, rvec, tvec, 7, 7, 0.0375, 0.01, rng=rng)))
    found = find_board(images[0][1], board)
    assert found is not None and found.shape == (49, 2)
    cal = calibrate_camera(images, board)
    assert len(cal.images_used) >= 6
    assert cal.fx == pytest.approx(cam.fx, rel=5e-3)
    assert cal.cx == pytest.approx(cam.cx, abs=3.0)
    assert cal.rms_px < 0.3
