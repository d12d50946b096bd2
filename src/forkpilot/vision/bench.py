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


def _cpu_per_call(fn, calls: int, rounds: int) -> tuple[float, float, float]:
    """CPU time per call [s] over rounds of ``calls`` calls: the median of the process CPU time
    (which adds up OpenCV's worker threads) and the minimum and median of the calling thread's
    CPU time. On a loaded shared machine the wall-clock medians include time spent waiting for a
    core; CPU time does not."""
    import time

    fn()
    proc, thread = [], []
    for _ in range(rounds):
        t0, c0 = time.process_time_ns(), time.thread_time_ns()
        for _ in range(calls):
            fn()
        c1, t1 = time.thread_time_ns(), time.process_time_ns()
        proc.append((t1 - t0) * 1e-9 / calls)
        thread.append((c1 - c0) * 1e-9 / calls)
    return median(proc), min(thread), median(thread)


def _extra(ours, base, quick: bool) -> dict:
    calls, rounds = (20, 3) if quick else (40, 9)
    a, a_min, a_med = _cpu_per_call(ours, calls, rounds)
    b, b_min, b_med = _cpu_per_call(base, calls, rounds)
    return {
        "cpu_ms": round(a * 1e3, 4), "baseline_cpu_ms": round(b * 1e3, 4), "cpu_speedup": round(b / a, 3) if a > 0 else None,
        "thread_cpu_ms_min": round(a_min * 1e3, 4), "thread_cpu_ms_median": round(a_med * 1e3, 4),
        "baseline_thread_cpu_ms_median": round(b_med * 1e3, 4),
    }


def _one_thread(ours, base, rounds: int, repeat: int) -> dict:
    """The same interleaved wall-clock medians with OpenCV limited to one thread (both sides):
    its parallel loops wake a worker thread even for a 12x32 output, which costs wall time when
    the machine is loaded. The thread count is restored afterwards."""
    import cv2

    n = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        a, b = _interleaved(ours, base, rounds, repeat)
    finally:
        cv2.setNumThreads(n)
    return {"cv_threads": n, "one_thread_median_ms": round(median(a) * 1e3, 4), "one_thread_baseline_median_ms": round(median(b) * 1e3, 4)}


def _reinit_fraction(method: str, frames: list[np.ndarray]) -> float:
    """Share of the cycled frames on which the tracker re-initialises (a second attempt): the
    bench's frames lie far apart in time, so about half of them do."""
    from forkpilot.vision.pipeline import VergeTracker

    tracker = VergeTracker("right", method)
    for f in frames:
        tracker.process(f)
    return round(sum(tracker.process(f).reinitialised for f in frames) / len(frames), 3)


def _jit_note(tracker) -> str:
    """What the timed calls include of numba's compile: nothing, since the kernels were compiled
    or loaded and run once on a small zone (``kernels.warm_up``) before any timing."""
    from forkpilot.vision.pipeline import _KERNELS

    if not tracker._compiled:
        return "none: this method runs no compiled kernels"
    if _KERNELS and _KERNELS[0] is not None:
        return "excluded: numba kernels compiled or loaded from cache and warmed up before timing"
    return "none: numba unavailable, numpy path timed"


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
        # the constructor of an enhanced tracker compiles (or loads from numba's cache) and warms up
        # the kernels; the bench says so, and checks it, so that no reader takes the compile as timed
        jit = _jit_note(tracker)
        fo, fb = _cycle(tracker.process, frames), _cycle(lambda f: hough_verge(f, "right"), frames)
        ours, base = _interleaved(fo, fb, rounds, repeat)
        t, tb = median(ours), median(base)
        extra = {**_extra(fo, fb, quick), **_one_thread(fo, fb, rounds, repeat), "reinitialised_fraction": _reinit_fraction(method, frames), "jit_compile": jit}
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
        extra = {**_extra(fo, fb, quick), **_one_thread(fo, fb, rounds, repeat), "jit_compile": jit}
        rows.append(BenchRow(
            stage="vision", case=f"480x360 frame incl. scaling -> verge ({method}, {origin})", median_s=t,
            p99_s=percentile(ours, 99), baseline="OpenCV Canny+Hough (same scaling)", baseline_median_s=tb,
            goal=">= 2x baseline", goal_met=bool(tb >= 2 * t), extra=extra,
        ))
    return rows
