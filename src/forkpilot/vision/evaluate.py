"""Scoring of the verge tracker on folders of frames with road masks (``vision eval``).

Layout: ``<dataset>/<sequence>/images/*.jpg|png`` and ``<sequence>/masks/*.png`` (same stem). The
tracker state carries over between the frames of a sequence (name order) and resets between
sequences. Ground truth: :mod:`forkpilot.vision.truth`.

Interpretation (pooling): the verge errors are pooled over every scored row of every frame (a frame
with more verge rows weighs more); a row is scored when it has ground truth and lies in the row span
the estimate reports; row coverage = scored rows / ground-truth rows; window F1 pools true and false
positives over every non-skipped window of every frame. Lost = frames whose verge is null.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from forkpilot.errors import InputError
from forkpilot.vision.config import VisionConfig
from forkpilot.vision.frames import IMAGE_SUFFIXES, read_image_file, read_mask_file
from forkpilot.vision.pipeline import VergeTracker, to_working
from forkpilot.vision.truth import verge_truth, window_truth, working_mask


@dataclass
class Score:
    errors: list[np.ndarray] = field(default_factory=list)
    gt_rows: int = 0
    frames: int = 0
    lost: int = 0
    tp: int = 0
    fp: int = 0
    fn: int = 0
    points: int = 0
    seconds: float = 0.0

    def add(self, other: "Score") -> None:
        self.errors += other.errors
        for k in ("gt_rows", "frames", "lost", "tp", "fp", "fn", "points"):
            setattr(self, k, getattr(self, k) + getattr(other, k))
        self.seconds += other.seconds

    def summary(self) -> dict:
        e = np.concatenate(self.errors) if self.errors else np.zeros(0)
        prec = self.tp / (self.tp + self.fp) if self.tp + self.fp else 0.0
        rec = self.tp / (self.tp + self.fn) if self.tp + self.fn else 0.0
        f1 = 2 * prec * rec / (prec + rec) if prec + rec else 0.0
        found = self.frames - self.lost

        def stat(fn):
            return round(float(fn(e)), 3) if len(e) else None

        return {
            "frames": self.frames,
            "verge_mean_px": stat(np.mean),
            "verge_median_px": stat(np.median),
            "verge_p95_px": stat(lambda v: np.percentile(v, 95)),
            "within_5px": stat(lambda v: np.mean(v <= 5.0)),
            "row_coverage": round(len(e) / self.gt_rows, 4) if self.gt_rows else None,
            "scored_rows": int(len(e)),
            "lost_frames": self.lost,
            "lost_fraction": round(self.lost / self.frames, 4) if self.frames else None,
            "window_precision": round(prec, 4),
            "window_recall": round(rec, 4),
            "window_f1": round(f1, 4),
            "points_per_frame": round(self.points / found, 3) if found else None,
            "ms_per_frame": round(1e3 * self.seconds / self.frames, 3) if self.frames else None,
        }


def score_frame(verge, windows: np.ndarray, mask: np.ndarray, side: str) -> Score:
    s = Score(frames=1)
    rows, x_gt = verge_truth(mask, side)
    s.gt_rows = len(rows)
    if verge is None:
        s.lost = 1
    else:
        s.points = len(verge.points)
        sel = (rows >= verge.rows[0]) & (rows <= verge.rows[1])
        s.errors.append(np.abs(verge.x_at(rows[sel]) - x_gt[sel]))
    wt = window_truth(mask)
    ok = wt >= 0
    pred = windows.astype(bool)
    truth = wt == 1
    s.tp = int((pred & truth & ok).sum())
    s.fp = int((pred & ~truth & ok).sum())
    s.fn = int((~pred & truth & ok).sum())
    return s


def sequences(dataset: Path) -> list[tuple[str, list[tuple[Path, Path]]]]:
    """(name, [(image, mask), ...]) per sequence, in name order."""
    if not dataset.is_dir():
        raise InputError(f"dataset {dataset} is not a folder")
    found = []
    for seq in sorted(p for p in dataset.iterdir() if p.is_dir()):
        img_dir, mask_dir = seq / "images", seq / "masks"
        if not img_dir.is_dir() or not mask_dir.is_dir():
            continue
        pairs = []
        for img in sorted(p for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
            mask = mask_dir / (img.stem + ".png")
            if mask.exists():
                pairs.append((img, mask))
        if pairs:
            found.append((seq.name, pairs))
    if not found:
        raise InputError(f"dataset {dataset} has no <sequence>/images + <sequence>/masks folders with matching frames")
    return found


ORACLES = ("truth-trained", "best-of-two")


def _frame_error(verge, mask: np.ndarray, side: str) -> float:
    """Mean verge error [px] of one frame's estimate over its scored rows (inf when lost)."""
    if verge is None:
        return float("inf")
    rows, x_gt = verge_truth(mask, side)
    sel = (rows >= verge.rows[0]) & (rows <= verge.rows[1])
    return float(np.mean(np.abs(verge.x_at(rows[sel]) - x_gt[sel]))) if sel.any() else float("inf")


def _oracle_step(tracker: VergeTracker, rgb: np.ndarray, mask: np.ndarray, side: str, oracle: str):
    """One frame of a diagnostic ceiling that looks at the ground truth (never a method):

    - ``truth-trained``: the classifier is fitted on this frame's own ground-truth windows (the
      supervised start, before every frame), so only the features and the classifier's form limit
      the segmentation;
    - ``best-of-two``: the tracked estimate and a fresh start from the road prior are both
      computed, and the one with the lower error against the ground truth is kept, state included.

    Returns (result, tracker to continue with)."""
    import copy

    if oracle == "truth-trained":
        tracker.reset()
        try:
            tracker.supervise(np.where(mask == 255, 1, 0))
        except ValueError:
            pass  # too few road or non-road windows: the road prior starts this frame
        return tracker.process(rgb), tracker
    memo = {id(tracker.config): tracker.config}
    fresh = copy.deepcopy(tracker, memo)
    fresh.reset()
    tracked = tracker.process(rgb)
    started = fresh.process(rgb)
    if _frame_error(started.verge, mask, side) < _frame_error(tracked.verge, mask, side):
        return started, fresh
    return tracked, tracker


def evaluate(dataset: str | Path, side: str = "left", method: str = "enhanced", config: VisionConfig | None = None, independent: bool = False, oracle: str | None = None) -> dict:
    """Score the tracker on every sequence; returns {"overall": {...}, "sequences": {name: {...}}}.
    ``oracle`` (one of :data:`ORACLES`) scores a diagnostic ceiling instead (:func:`_oracle_step`)."""
    if oracle is not None and oracle not in ORACLES:
        raise InputError(f"--oracle must be one of {', '.join(ORACLES)}, got {oracle!r}")
    total = Score()
    per_seq = {}
    for name, pairs in sequences(Path(dataset)):
        tracker = VergeTracker(side, method, config)
        s = Score()
        for img_path, mask_path in pairs:
            rgb = read_image_file(img_path)
            mask = working_mask(read_mask_file(mask_path))
            if independent:
                tracker.reset()
            t0 = time.perf_counter()
            if oracle is None:
                res = tracker.process(to_working(rgb))
            else:
                res, tracker = _oracle_step(tracker, to_working(rgb), mask, side, oracle)
            s.seconds += time.perf_counter() - t0
            s.add(score_frame(res.verge, res.windows, mask, side))
        per_seq[name] = s.summary()
        total.add(s)
    out = {"method": method, "side": side, "overall": total.summary(), "sequences": per_seq}
    if oracle is not None:
        out["oracle"] = oracle
    return out
