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


def _interleaved(ours, base, rounds: int, repeat: int) -> tuple[list[float], list[float]]:
    """Per-call samples of both, measured in alternating short rounds so that a load change on a
    shared machine hits both alike."""
    a, b = [], []
    for _ in range(rounds):
        a += time_call(ours, repeat=repeat)
        b += time_call(base, repeat=repeat)
    return a, b


def _cpu_per_call(fn, calls: int, rounds: int) -> float:
    """Median over rounds of the process CPU time per call [s]: on a loaded shared machine the
    wall-clock medians above include time spent waiting for a core; CPU time does not."""
    import time

    fn()
    out = []
    for _ in range(rounds):
        t0 = time.process_time()
        for _ in range(calls):
            fn()
        out.append((time.process_time() - t0) / calls)
    return median(out)


def _extra(ours, base, quick: bool) -> dict:
    calls, rounds = (20, 3) if quick else (40, 7)
    a, b = _cpu_per_call(ours, calls, rounds), _cpu_per_call(base, calls, rounds)
    return {"cpu_ms": round(a * 1e3, 4), "baseline_cpu_ms": round(b * 1e3, 4), "cpu_speedup": round(b / a, 3) if a > 0 else None}


def run(quick: bool) -> list[BenchRow]:
    import cv2

    from forkpilot.vision.baseline import hough_verge
    from forkpilot.vision.pipeline import VergeTracker, to_working

    frames, origin = _frames(12 if quick else 40)
    big = [cv2.resize(f, (480, 360), interpolation=cv2.INTER_LINEAR) for f in frames]
    rounds, repeat = (3, 3) if quick else (8, 5)
    rows: list[BenchRow] = []
    for method in ("enhanced", "paper"):
        tracker = VergeTracker("right", method)
        fo, fb = _cycle(tracker.process, frames), _cycle(lambda f: hough_verge(f, "right"), frames)
        ours, base = _interleaved(fo, fb, rounds, repeat)
        t, tb = median(ours), median(base)
        extra = _extra(fo, fb, quick)
        rows.append(BenchRow(
            stage="vision", case=f"320x240 frame -> verge ({method}, {origin})", median_s=t, p99_s=percentile(ours, 99),
            baseline="OpenCV Canny+Hough", baseline_median_s=tb,
            goal=f"<= {GOAL_MS} ms and >= 2x baseline", goal_met=bool(t <= GOAL_MS * 1e-3 and tb >= 2 * t), extra=extra,
        ))
        tracker = VergeTracker("right", method)
        # ours scales only the active zone, the part of the frame the tracker reads (identical to
        # scaling the whole frame and cropping: tests); the baseline is the classic lane finder,
        # which scales and edge-detects the whole frame (docs/vision.md gives both figures)
        fo, fb = _cycle(tracker.process_scaled, big), _cycle(lambda f: hough_verge(to_working(f), "right"), big)
        ours, base = _interleaved(fo, fb, rounds, repeat)
        t, tb = median(ours), median(base)
        extra = _extra(fo, fb, quick)
        rows.append(BenchRow(
            stage="vision", case=f"480x360 frame incl. scaling -> verge ({method}, {origin})", median_s=t,
            p99_s=percentile(ours, 99), baseline="OpenCV Canny+Hough (same scaling)", baseline_median_s=tb,
            goal=">= 2x baseline", goal_met=bool(tb >= 2 * t), extra=extra,
        ))
    return rows
