"""``forkpilot vision``: detect the road verge in images and videos, score it on masked data, show
the pre-processing, render synthetic frames."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Optional

import typer

from forkpilot.errors import InputError

app = typer.Typer(help="Road-verge tracker of paper §4 (vision node).", no_args_is_help=True)

_VERGE_HELP = "Which verge to track: right (paper) or left (left-hand traffic)."
_METHOD_HELP = "paper (R and P means, linear classifier, window-grid points) or enhanced (default)."


def _side(value: str) -> str:
    if value not in ("right", "left"):
        raise InputError(f"--verge must be 'right' or 'left', got {value!r}")
    return value


def _config(path: Optional[Path]):
    from forkpilot.vision.config import default_config, load_config

    return load_config(path) if path is not None else default_config()


def frame_record(source: str, index: int, result, ms: float) -> dict:
    """The JSON line of one frame (format fixed by the vision issue)."""
    v = result.verge
    rec = {
        "source": source,
        "frame": index,
        "width": 320,
        "height": 240,
        "verge": None
        if v is None
        else {
            "coeffs": [float(c) for c in v.coeffs],
            "rows": [int(v.rows[0]), int(v.rows[1])],
            "points": [[round(float(x), 2), round(float(y), 2)] for x, y in v.points],
            "confidence": round(float(v.confidence), 4),
        },
        "windows": ["".join("1" if b else "0" for b in row) for row in result.windows],
        "ms": round(ms, 3),
    }
    if v is None:
        rec["reason"] = result.reason
    return rec


def _supervision(mask_path: Optional[Path], polygon: Optional[str]):
    """The supervised road indication as a 320x240 mask, or None."""
    import cv2
    import numpy as np

    if mask_path is not None and polygon is not None:
        raise InputError("give either --init-mask or --init-polygon, not both")
    if mask_path is not None:
        if not mask_path.exists() or mask_path.stat().st_size == 0:
            raise InputError(f"--init-mask {mask_path} is missing or empty")
        if mask_path.suffix.lower() == ".npy":
            try:
                m = np.load(mask_path, allow_pickle=False)
            except (ValueError, OSError) as exc:
                raise InputError(f"--init-mask {mask_path}: cannot read ({exc})") from None
            if m.ndim != 2:
                raise InputError(f"--init-mask {mask_path}: expected a 2-D array, got shape {m.shape}")
            if np.issubdtype(m.dtype, np.floating) and not np.isfinite(m).all():
                raise InputError(f"--init-mask {mask_path} contains NaN or infinite values")
            m = (m != 0).astype(np.uint8)
        else:
            m = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
            if m is None:
                raise InputError(f"--init-mask {mask_path}: cannot decode as an image")
            m = (m > 127).astype(np.uint8)
        m = cv2.resize(m, (320, 240), interpolation=cv2.INTER_NEAREST)
    elif polygon is not None:
        try:
            pts = np.array([[float(v) for v in p.split(",")] for p in polygon.split(";") if p.strip()])
        except ValueError:
            raise InputError(f"--init-polygon {polygon!r}: expected 'x,y;x,y;...' numbers") from None
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.isfinite(pts).all():
            raise InputError("--init-polygon needs at least 3 finite x,y vertices")
        m = np.zeros((240, 320), np.uint8)
        cv2.fillPoly(m, [np.round(pts).astype(np.int32)], 1)
    else:
        return None
    from forkpilot.vision.pipeline import VergeTracker

    try:
        VergeTracker().supervise(m)
    except ValueError as exc:
        raise InputError(f"supervised indication: {exc}") from None
    return m


@app.command("detect")
def detect(
    paths: list[Path] = typer.Argument(..., help="Images, folders of images (one sequence, name order) or video files."),
    verge: str = typer.Option("right", "--verge", help=_VERGE_HELP),
    method: str = typer.Option("enhanced", "--method", help=_METHOD_HELP),
    jsonl: Optional[Path] = typer.Option(None, "--jsonl", help="Write the JSON lines to this file instead of stdout."),
    overlay: Optional[Path] = typer.Option(None, "--overlay", help="Folder for overlay PNGs (one per frame)."),
    independent: bool = typer.Option(False, "--independent", help="Reset the tracker before every frame."),
    init_mask: Optional[Path] = typer.Option(None, "--init-mask", help="Supervised start: a road mask image or .npy (non-zero = road), any size."),
    init_polygon: Optional[str] = typer.Option(None, "--init-polygon", help="Supervised start: road polygon 'x,y;x,y;...' in 320x240 pixels."),
    config: Optional[Path] = typer.Option(None, "--config", help="Vision config YAML (default: the shipped vision.yaml)."),
) -> None:
    """One JSON line per frame: the verge x = a·y² + b·y + c of the 320x240 image, its points and
    confidence (or null with a reason), the 12 rows of road/non-road windows and the time."""
    import time

    import cv2

    from forkpilot.vision.frames import expand, frames
    from forkpilot.vision.overlay import draw_overlay
    from forkpilot.vision.pipeline import FrameResult, VergeTracker, to_working
    import numpy as np

    side = _side(verge)
    cfg = _config(config)
    cfg.method(method)
    supervision = _supervision(init_mask, init_polygon)
    for p in paths:
        expand(p)  # every PATH checked before any output
    if overlay is not None:
        overlay.mkdir(parents=True, exist_ok=True)
    out = open(jsonl, "w") if jsonl is not None else sys.stdout
    try:
        n_overlay = 0
        for p in paths:
            tracker = VergeTracker(side, method, cfg)
            if supervision is not None:
                tracker.supervise(supervision)
            for fr in frames(p):
                if independent:
                    tracker.reset()
                t0 = time.perf_counter()
                if fr.rgb is None:
                    res = FrameResult(None, np.zeros((12, 32), dtype=bool), fr.problem)
                    work = None
                else:
                    work = to_working(fr.rgb)
                    res = tracker.process(work)
                ms = 1e3 * (time.perf_counter() - t0)
                out.write(json.dumps(frame_record(fr.source, fr.index, res, ms)) + "\n")
                if overlay is not None and work is not None:
                    img = draw_overlay(work, res)
                    name = f"{n_overlay:06d}_{Path(fr.source.split('#')[0]).stem}.png"
                    cv2.imwrite(str(overlay / name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
                    n_overlay += 1
    finally:
        if jsonl is not None:
            out.close()


@app.command("eval")
def eval_cmd(
    dataset: Path = typer.Argument(..., help="Folder of <sequence>/images/*.jpg + <sequence>/masks/*.png (255 road, 0 not, 128 ignore)."),
    verge: str = typer.Option("left", "--verge", help=_VERGE_HELP),
    method: str = typer.Option("both", "--method", help="paper, enhanced or both (same frames)."),
    independent: bool = typer.Option(False, "--independent", help="Reset the tracker before every frame."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
    config: Optional[Path] = typer.Option(None, "--config", help="Vision config YAML."),
    oracle: Optional[str] = typer.Option(
        None, "--oracle", help="Score a diagnostic ceiling that looks at the ground truth: truth-trained (classifier fitted on each "
        "frame's own truth windows) or best-of-two (per frame the better of the tracked estimate and a fresh start)."),
) -> None:
    """Verge mean / median / p95 error [px], fraction within 5 px, row coverage, lost frames, window
    F1, verge points per frame and ms per frame, per method and per sequence."""
    from forkpilot.vision.evaluate import ORACLES, evaluate

    side = _side(verge)
    if oracle is not None and oracle not in ORACLES:
        raise InputError(f"--oracle must be one of {', '.join(ORACLES)}, got {oracle!r}")
    cfg = _config(config)
    methods = ["paper", "enhanced"] if method == "both" else [method]
    for m in methods:
        cfg.method(m)
    results = {m: evaluate(dataset, side, m, cfg, independent, oracle) for m in methods}
    if as_json:
        doc = {"dataset": str(dataset), "side": side, "independent": independent, "methods": results}
        if oracle is not None:
            doc["oracle"] = oracle
        typer.echo(json.dumps(doc))
        return
    from rich.console import Console
    from rich.table import Table

    keys = ["verge_mean_px", "verge_median_px", "verge_p95_px", "within_5px", "row_coverage", "lost_fraction", "window_f1", "points_per_frame", "ms_per_frame"]
    table = Table(title=f"vision eval {dataset} (verge {side})")
    cols = [(m, name, sc) for m, r in results.items() for name, sc in [("all", r["overall"])] + list(r["sequences"].items())]
    table.add_column("metric")
    for m, name, _ in cols:
        table.add_column(f"{m}\n{name}")
    for k in ["frames"] + keys:
        table.add_row(k, *[str(sc[k]) for _, _, sc in cols])
    Console().print(table)


@app.command("preprocess")
def preprocess_cmd(
    image: Path = typer.Argument(..., help="A colour image."),
    out: Path = typer.Option(..., "--out", help="PNG to write: the 320x240 frame, its intensity and P side by side."),
) -> None:
    """Show the paper's shadow-attenuating pre-processing P = B/255 + B/(R+G+B) next to the frame."""
    import cv2
    import numpy as np

    from forkpilot.vision.frames import read_image_file
    from forkpilot.vision.pipeline import preprocess, to_working

    rgb = to_working(read_image_file(image))
    p = preprocess(rgb)
    gray = rgb.mean(axis=2)
    # P spans [0, 2]; stretch its own range so the figure shows the attenuated shadows
    lo, hi = np.percentile(p, [1, 99])
    p8 = np.clip((p - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    tile = np.hstack([cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), cv2.cvtColor(gray.astype(np.uint8), cv2.COLOR_GRAY2BGR), cv2.cvtColor(p8, cv2.COLOR_GRAY2BGR)])
    if not cv2.imwrite(str(out), tile):
        raise InputError(f"cannot write {out}")
    typer.echo(f"wrote {out} (frame | intensity | P)")


@app.command("synth")
def synth_cmd(
    out: Path = typer.Option(..., "--out", help="Folder to write frames (images/*.png) and road masks (masks/*.png)."),
    frames_n: int = typer.Option(20, "--frames", min=1, max=10000, help="Number of frames of the sequence."),
    seed: int = typer.Option(0, "--seed", help="Seed of the texture noise and of the road's wander."),
    shadow: bool = typer.Option(True, "--shadow/--no-shadow", help="Draw a shadow band across the road."),
) -> None:
    """Render a synthetic road sequence through the vehicle's camera mount (publishable data for
    demos and tests), laid out like `vision eval` expects: OUT/synthetic/{images,masks}."""
    import cv2
    import numpy as np

    from forkpilot.vision.synth import RoadScene, render

    rng = np.random.default_rng(seed)
    img_dir, mask_dir = out / "synthetic" / "images", out / "synthetic" / "masks"
    img_dir.mkdir(parents=True, exist_ok=True)
    mask_dir.mkdir(parents=True, exist_ok=True)
    for i in range(frames_n):
        phase = 2 * np.pi * i / max(frames_n, 1)
        scene = RoadScene(
            offset_m=0.4 * np.sin(phase), curvature_1pm=0.03 * np.sin(0.5 * phase),
            shadow=(4.5 + 2.0 * np.cos(phase), 5.5 + 2.0 * np.cos(phase)) if shadow else None,
        )
        rgb, mask = render(scene, rng)
        cv2.imwrite(str(img_dir / f"frame_{i:05d}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(mask_dir / f"frame_{i:05d}.png"), mask)
    typer.echo(f"wrote {frames_n} frames to {out / 'synthetic'}")


@app.command("overlay-demo")
def overlay_demo(
    out: Path = typer.Option(Path("docs/img/vision_overlay.png"), "--out", help="PNG to write."),
    seed: int = typer.Option(3, "--seed", help="Seed of the synthetic frames."),
) -> None:
    """The README figure: the last of six synthetic frames (rendered through the vehicle's camera
    mount, with a shadow band), its P image, and the overlays of both methods tracking the right verge:
    road windows green, non-road red, verge points white, fitted curve cyan, ground truth magenta."""
    import cv2
    import numpy as np

    from forkpilot.vision.overlay import draw_overlay
    from forkpilot.vision.pipeline import VergeTracker, preprocess
    from forkpilot.vision.synth import RoadScene, render
    from forkpilot.vision.truth import verge_truth

    rng = np.random.default_rng(seed)
    trackers = {m: VergeTracker("right", m) for m in ("paper", "enhanced")}
    results = {}
    for k in range(6):
        scene = RoadScene(offset_m=0.3, curvature_1pm=-0.02 + 0.008 * k, shadow=(5.0 + 0.3 * k, 6.2 + 0.3 * k))
        rgb, mask = render(scene, rng)
        results = {m: t.process(rgb) for m, t in trackers.items()}
    p = preprocess(rgb)
    lo, hi = np.percentile(p, [1, 99])
    p8 = np.clip((p - lo) / max(hi - lo, 1e-6) * 255, 0, 255).astype(np.uint8)
    truth = verge_truth(mask, "right")
    tiles = [rgb, np.repeat(p8[..., None], 3, axis=2)] + [draw_overlay(rgb, results[m], truth) for m in ("paper", "enhanced")]
    for tile, label in zip(tiles, ("frame", "P = B/255 + B/(R+G+B)", "--method paper", "--method enhanced")):
        cv2.putText(tile, label, (4, 232), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    grid = np.vstack([np.hstack(tiles[:2]), np.hstack(tiles[2:])])
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR)):
        raise InputError(f"cannot write {out}")
    typer.echo(f"wrote {out} (frame | P / paper overlay | enhanced overlay; truth in magenta)")


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="vision")
