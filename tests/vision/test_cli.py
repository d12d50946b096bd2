"""`forkpilot vision` commands: the exact JSON line, sequences and videos, bad input."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from forkpilot.vision.synth import RoadScene, render

KEYS = ["source", "frame", "width", "height", "verge", "windows", "ms"]


def fp(*args):
    return subprocess.run([sys.executable, "-m", "forkpilot", "vision", *args], capture_output=True, text=True)


def _write_seq(folder, n, rng, side_mask=False):
    (folder / "images").mkdir(parents=True)
    (folder / "masks").mkdir()
    for i in range(n):
        rgb, mask = render(RoadScene(width_m=3.5, offset_m=0.1 * i, curvature_1pm=0.01), rng)
        cv2.imwrite(str(folder / "images" / f"f{i:03d}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(folder / "masks" / f"f{i:03d}.png"), mask)


@pytest.fixture
def seq(tmp_path, rng):
    _write_seq(tmp_path / "data" / "s1", 4, rng)
    return tmp_path / "data"


def test_detect_lines_are_exact(seq, tmp_path):
    out = tmp_path / "out.jsonl"
    single = seq / "s1" / "images" / "f000.png"
    r = fp("detect", str(seq / "s1" / "images"), str(single), "--jsonl", str(out), "--overlay", str(tmp_path / "ov"))
    assert r.returncode == 0, r.stderr
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    assert [d["frame"] for d in lines] == [0, 1, 2, 3, 0]  # the second PATH starts a new sequence
    for d in lines:
        assert list(d) == KEYS
        assert (d["width"], d["height"]) == (320, 240)
        assert len(d["windows"]) == 12 and all(len(w) == 32 and set(w) <= {"0", "1"} for w in d["windows"])
        v = d["verge"]
        assert list(v) == ["coeffs", "rows", "points", "confidence"]
        a, b, c = v["coeffs"]
        for x, y in v["points"]:
            assert 120 <= y <= 239 and abs(a * y * y + b * y + c - x) < 10
        assert 120 <= v["rows"][0] <= v["rows"][1] <= 239 and 0.0 <= v["confidence"] <= 1.0
    assert len(list((tmp_path / "ov").glob("*.png"))) == 5


def test_video_frames_and_early_end(seq, tmp_path):
    video = tmp_path / "road.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (480, 360))
    for f in sorted((seq / "s1" / "images").iterdir()):
        w.write(cv2.resize(cv2.imread(str(f)), (480, 360)))
    w.release()
    r = fp("detect", str(video))
    assert r.returncode == 0, r.stderr
    lines = [json.loads(s) for s in r.stdout.splitlines()]
    assert [d["source"] for d in lines] == [f"{video}#{i}" for i in range(4)]
    assert all(d["verge"] is not None for d in lines)
    cut = tmp_path / "cut.avi"
    cut.write_bytes(video.read_bytes()[: video.stat().st_size * 2 // 3])
    r = fp("detect", str(cut))
    assert r.returncode == 0 and "Traceback" not in r.stderr
    assert all(list(json.loads(s))[:7] == KEYS for s in r.stdout.splitlines())


def test_bad_files_inside_a_sequence(tmp_path, rng):
    d = tmp_path / "mixed"
    d.mkdir()
    good, _ = render(RoadScene(width_m=3.5), rng)
    (d / "a_empty.png").write_bytes(b"")
    (d / "b_text.png").write_text("not an image")
    cv2.imwrite(str(d / "c_gray.png"), cv2.cvtColor(good, cv2.COLOR_RGB2GRAY))
    cv2.imwrite(str(d / "d_tiny.png"), good[:10, :10])
    cv2.imwrite(str(d / "e_black.png"), np.zeros((240, 320, 3), np.uint8))
    cv2.imwrite(str(d / "f_white.png"), np.full((480, 640, 3), 255, np.uint8))
    cv2.imwrite(str(d / "g_good.png"), cv2.cvtColor(good, cv2.COLOR_RGB2BGR))
    r = fp("detect", str(d))
    assert r.returncode == 0, r.stderr
    lines = [json.loads(s) for s in r.stdout.splitlines()]
    words = ["empty", "decode", "grayscale", "too small", "black", "saturated"]
    assert len(lines) == 7
    for line, word in zip(lines, words):
        assert line["verge"] is None and word in line["reason"]
    assert lines[-1]["verge"] is not None and "reason" not in lines[-1]


@pytest.mark.parametrize(
    "args, needle",
    [
        (("detect", "/nonexistent/frame.png"), "no such file"),
        (("detect", "x.png", "--verge", "middle"), "--verge must be"),
        (("eval", "/nonexistent"), "not a folder"),
        (("eval", ".", "--oracle", "crystal-ball"), "--oracle must be"),
        (("detect", "x.png", "--init-polygon", "1,2;3"), "--init-polygon"),
    ],
)
def test_user_mistakes_exit_2_with_one_line(args, needle, tmp_path):
    r = fp(*args)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr


def test_nan_in_supervised_mask(seq, tmp_path):
    m = cv2.imread(str(seq / "s1" / "masks" / "f000.png"), cv2.IMREAD_GRAYSCALE).astype(float) / 255
    m[200, 5] = np.nan
    np.save(tmp_path / "m.npy", m)
    r = fp("detect", str(seq / "s1" / "images"), "--init-mask", str(tmp_path / "m.npy"))
    assert r.returncode == 2 and "NaN" in r.stderr
    m[200, 5] = 1
    np.save(tmp_path / "m.npy", m)
    r = fp("detect", str(seq / "s1" / "images"), "--init-mask", str(tmp_path / "m.npy"))
    assert r.returncode == 0 and all(json.loads(s)["verge"] is not None for s in r.stdout.splitlines())


def test_eval_json_agrees_with_the_library(seq):
    from forkpilot.vision.evaluate import evaluate

    r = fp("eval", str(seq), "--verge", "right", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for m in ("paper", "enhanced"):
        o = d["methods"][m]["overall"]
        ref = evaluate(seq, "right", m)["overall"]
        assert o["frames"] == 4 and o["lost_frames"] == 0
        assert o["verge_mean_px"] == ref["verge_mean_px"] and o["window_f1"] == ref["window_f1"]
        assert o["verge_mean_px"] < 8.0 and o["window_f1"] > 0.9


def test_preprocess_figure(seq, tmp_path):
    out = tmp_path / "p.png"
    r = fp("preprocess", str(seq / "s1" / "images" / "f000.png"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert cv2.imread(str(out)).shape == (240, 960, 3)


def test_huge_and_16bit_images_are_handled(monkeypatch, rng):
    from forkpilot.vision import frames

    monkeypatch.setattr(frames, "MAX_PIXELS", 1000)
    rgb, problem = frames._to_rgb8(np.zeros((100, 100, 3), np.uint8))
    assert rgb is None and "too large" in problem
    monkeypatch.setattr(frames, "MAX_PIXELS", 100_000_000)
    img16 = (rng.integers(0, 65535, (240, 320, 3))).astype(np.uint16)
    rgb, problem = frames._to_rgb8(img16)
    assert problem is None and rgb.dtype == np.uint8 and np.array_equal(rgb[..., ::-1], (img16 >> 8).astype(np.uint8))


def test_synth_sequence_is_scored_by_eval(tmp_path):
    r = fp("synth", "--out", str(tmp_path), "--frames", "20", "--seed", "4")
    assert r.returncode == 0, r.stderr
    assert len(list((tmp_path / "synthetic" / "images").glob("*.png"))) == 20
    d = json.loads(fp("eval", str(tmp_path), "--verge", "right", "--method", "paper", "--json").stdout)
    o = d["methods"]["paper"]["overall"]
    # a road that swings through a full period in 20 frames: the RLS lags a few pixels behind it
    assert o["frames"] == 20 and o["lost_frames"] == 0 and o["verge_mean_px"] < 8.0 and o["window_f1"] > 0.9


def test_oracles_are_ceilings_against_the_ground_truth(tmp_path, rng):
    """best-of-two keeps, frame by frame, the better of the tracked and the fresh estimate by the
    ground truth, so it scores no worse than either alone; truth-trained fits each frame's
    classifier on that frame's truth windows, so its window F1 is near perfect on clean roads."""
    from forkpilot.vision.evaluate import evaluate

    (tmp_path / "s1" / "images").mkdir(parents=True)
    (tmp_path / "s1" / "masks").mkdir()
    for i in range(6):
        rgb, mask = render(RoadScene(width_m=3.5, offset_m=0.4 * np.sin(1.3 * i), curvature_1pm=0.02 * np.cos(i)), rng)
        cv2.imwrite(str(tmp_path / "s1" / "images" / f"f{i:03d}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(tmp_path / "s1" / "masks" / f"f{i:03d}.png"), mask)
    for m in ("paper", "enhanced"):
        tracked = evaluate(tmp_path, "right", m)["overall"]
        fresh = evaluate(tmp_path, "right", m, independent=True)["overall"]
        best = evaluate(tmp_path, "right", m, oracle="best-of-two")
        assert best["oracle"] == "best-of-two" and best["overall"]["frames"] == 6
        assert best["overall"]["verge_mean_px"] <= min(tracked["verge_mean_px"], fresh["verge_mean_px"]) + 0.5
        truth = evaluate(tmp_path, "right", m, oracle="truth-trained")["overall"]
        assert truth["window_f1"] > 0.95 and truth["lost_frames"] == 0
    r = fp("eval", str(tmp_path), "--verge", "right", "--method", "paper", "--oracle", "best-of-two", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["oracle"] == "best-of-two"
