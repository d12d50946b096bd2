"""Real frames (camvid-dev, left-hand traffic, left verge); skipped when ../shared/data is absent."""

import pytest

from forkpilot.vision.evaluate import evaluate


@pytest.mark.slow
def test_camvid_dev_scores(shared_data):
    data = shared_data / "camvid-dev"
    if not data.is_dir():
        pytest.skip(f"{data} is absent")
    enh = evaluate(data, "left", "enhanced")["overall"]
    paper = evaluate(data, "left", "paper")["overall"]
    assert enh["frames"] == 468
    # issue targets met on these frames: window F1 >= 0.85, <= 2 % lost
    assert enh["window_f1"] >= 0.85 and enh["lost_fraction"] <= 0.02
    # the tracker must beat the naive per-frame classifier the issue quotes (about 30 px, F1 0.65)
    # and the paper's own configuration
    assert enh["verge_mean_px"] < 25.0 and enh["verge_mean_px"] < paper["verge_mean_px"]
    # the rival classifier (rival_prior) took the enhanced method from 16.6 to 14.6 px, the
    # direction screen to 14.1, the lane-paint suppression (paint_open_px) to 12.5 px and the
    # method's own forgetting factor (0.35 against 0.6) to 11.55 px: the 12 px target is met
    assert enh["verge_mean_px"] <= 12.0
    assert paper["window_f1"] > 0.65
