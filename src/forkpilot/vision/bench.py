"""``forkpilot bench vision``: time from a frame to a verge estimate, ours against the OpenCV
Canny + Hough lane-finding baseline on the same frames in the same run.

Frames: synthetic roads rendered through the vehicle's camera mount (always available), and the
camvid-dev frames when ../shared/data is present (real textures)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from forkpilot.benchkit import BenchRow, median, percentile, time_call

GOAL_MS = 0.5


def _frames(n: int) -> tuple[list[np.ndarray], str]:
    """(320x240 RGB frames, their origin)."""
    shared = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "camvid-dev"
    if shared.is_dir():
        from forkpilot.vision.evaluate import sequences
        from forkpilot.vision.frames import read_image_file
        from forkpilot.vision.pipeline import to_working

        pairs = [p for _, ps in sequences(shared) for p in ps]
        step = max(1, len(pairs) // n)
        return [to_working(read_image_file(img)) for img, _ in pairs[::step][:n]], "camvid-dev"
    from forkpilot.vision.synth import RoadScene, render

    rng = np.random.default_rng(0)
    out = [render(RoadScene(offset_m=0.3 * np.sin(k), curvature_1pm=0.02 * np.cos(k), shadow=(5.0, 6.0)), rng)[0] for k in range(n)]
    return out, "synthetic"


def _cycle(fn, frames):
    state = {"i": 0}

    def call():
        f = frames[state["i"] % len(frames)]
        state["i"] += 1
        return fn(f)

    return call


def run(quick: bool) -> list[BenchRow]:
    import cv2

    from forkpilot.vision.baseline import hough_verge
    from forkpilot.vision.pipeline import VergeTracker, to_working

    frames, origin = _frames(12 if quick else 40)
    big = [cv2.resize(f, (480, 360), interpolation=cv2.INTER_LINEAR) for f in frames]
    repeat = 5 if quick else 15
    rows: list[BenchRow] = []
    base = time_call(_cycle(lambda f: hough_verge(f, "right"), frames), repeat=repeat)
    base_big = time_call(_cycle(lambda f: hough_verge(to_working(f), "right"), big), repeat=repeat)
    for method in ("enhanced", "paper"):
        tracker = VergeTracker("right", method)
        ours = time_call(_cycle(tracker.process, frames), repeat=repeat)
        t = median(ours)
        rows.append(BenchRow(
            stage="vision", case=f"320x240 frame -> verge ({method}, {origin})", median_s=t, p99_s=percentile(ours, 99),
            baseline="OpenCV Canny+Hough", baseline_median_s=median(base),
            goal=f"<= {GOAL_MS} ms and >= 2x baseline", goal_met=bool(t <= GOAL_MS * 1e-3 and median(base) >= 2 * t),
        ))
        tracker = VergeTracker("right", method)
        ours_big = time_call(_cycle(lambda f: tracker.process(to_working(f)), big), repeat=repeat)
        tb = median(ours_big)
        rows.append(BenchRow(
            stage="vision", case=f"480x360 frame incl. scaling -> verge ({method}, {origin})", median_s=tb,
            p99_s=percentile(ours_big, 99), baseline="OpenCV Canny+Hough (same scaling)", baseline_median_s=median(base_big),
            goal=">= 2x baseline", goal_met=bool(median(base_big) >= 2 * tb),
        ))
    return rows
