"""The enhanced method's own forgetting factor (``methods.enhanced.forgetting``)."""

import numpy as np
import pytest

from forkpilot.vision.config import default_config, parse_config
from forkpilot.vision.evaluate import score_frame
from forkpilot.vision.pipeline import VergeTracker
from forkpilot.vision.rls import regressor
from forkpilot.vision.synth import RoadScene, render


def _with_forgetting(value):
    data = default_config().model_dump(mode="json")
    data["methods"]["enhanced"]["forgetting"] = value
    return parse_config(data)


def test_each_method_runs_its_own_forgetting_factor(rng):
    """The tracker's RLS, after two blocks, is the batch minimiser of
    λ·|x1 − Φθ|² + |x2 − Φθ|² + λ²·(θ − 0)ᵀ P0⁻¹ (θ − 0) with the method's λ."""
    cfg = default_config()
    assert cfg.methods["enhanced"].forgetting is not None and cfg.methods["paper"].forgetting is None
    for method, lam in (("paper", cfg.tracker.forgetting), ("enhanced", cfg.methods["enhanced"].forgetting)):
        tr = VergeTracker("left", method)
        y = np.array([125.0, 150.0, 175.0, 200.0, 225.0])
        x1 = 40.0 + 0.3 * y + rng.normal(0.0, 2.0, len(y))
        x2 = x1 + 25.0  # the verge a metre or so further out in the next frame
        tr.rls.update(y, x1)
        tr.rls.update(y, x2)
        phi = regressor(y).T
        p0_inv = np.linalg.inv(np.diag(cfg.tracker.initial_variance))
        h = (lam + 1.0) * phi.T @ phi + lam**2 * p0_inv
        theta = np.linalg.solve(h, phi.T @ (lam * x1 + x2))
        assert np.allclose(tr.rls.theta, theta, rtol=1e-9, atol=1e-8)
    # without a method value the tracker's applies
    assert VergeTracker("left", "enhanced", _with_forgetting(None)).rls.forgetting == cfg.tracker.forgetting


def test_a_shorter_memory_follows_a_road_that_moves_between_sparse_frames(rng):
    """Frames far apart (as labelled real sequences are, a second between frames): the road's
    offset and bend change a lot between frames, and the estimate lags behind the road by a
    fraction that grows with λ. The enhanced method's λ (0.35) must lag less than the tracker's
    0.6 on the same frames, and stay within a few pixels of the true verge."""
    errs = {}
    for lam in (0.35, 0.6):
        tr = VergeTracker("right", "enhanced", _with_forgetting(lam))
        local = np.random.default_rng(7)
        e = []
        for k in range(12):
            phase = 2 * np.pi * k / 20
            scene = RoadScene(width_m=3.5, offset_m=0.4 * np.sin(phase), curvature_1pm=0.03 * np.sin(0.5 * phase))
            rgb, mask = render(scene, local)
            res = tr.process(rgb)
            assert res.verge is not None, res.reason
            e.append(score_frame(res.verge, res.windows, mask, "right").summary()["verge_mean_px"])
        errs[lam] = float(np.mean(e[1:]))  # the first frame is a fresh start for both
    assert errs[0.35] < errs[0.6] - 1.0  # measured 2.9 against 6.7 px
    assert errs[0.35] < 4.0


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5])
def test_forgetting_is_validated(bad):
    from forkpilot.errors import ConfigError

    with pytest.raises(ConfigError, match="methods.enhanced.forgetting"):
        _with_forgetting(bad)
