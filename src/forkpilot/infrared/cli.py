"""``forkpilot ir ...``: calibrate the IR camera and the laser plane, extract stripes, triangulate.

List options (``--board-images``, ``--laser-images``, ``--laser-off``) take any number of values
after them, like a shell glob expands (``--board-images b/*.png --laser-images l/*.png``); each
value may also be a folder (its images, sorted by name) or a quoted glob pattern.
"""

from __future__ import annotations

import glob as globmod
import json
from pathlib import Path

import typer

app = typer.Typer(help="Infrared module (paper §6): laser-stripe calibration, extraction, 3D points.", no_args_is_help=True)

_EXTRA = {"allow_extra_args": True, "ignore_unknown_options": True}
_IMAGE_EXT = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp"}
ConfigOpt = typer.Option(None, "--config", help="Infrared config YAML (default: the shipped infrared.yaml).")
JsonOpt = typer.Option(False, "--json", help="Print one JSON document instead of a table.")
OrientOpt = typer.Option("auto", "--orientation", help="Stripe direction: horizontal (one point per column), vertical (per row) or auto.")
ChannelOpt = typer.Option("auto", "--channel", help="Laser colour in colour images: gray, red, green, blue or auto.")


def _split(tokens: list[str], names: tuple[str, ...], what: str) -> dict[str, list[str]]:
    """Assign the free tokens to the list options before them ('' = positional)."""
    from forkpilot.errors import InputError

    out: dict[str, list[str]] = {n: [] for n in ("",) + names}
    current = ""
    for tok in tokens:
        if tok.startswith("--"):
            key, _, value = tok.partition("=")
            if key not in names:
                raise InputError(f"{what}: unknown option {key} (see --help)")
            current = key
            if value:
                out[key].append(value)
        else:
            out[current].append(tok)
    return out


def _expand(values: list[str], option: str) -> list[Path]:
    """Image paths from files, folders and glob patterns, in the order given."""
    from forkpilot.errors import InputError

    paths: list[Path] = []
    for v in values:
        for part in [p for p in v.split(",") if p] if "," in v and not Path(v).exists() else [v]:
            p = Path(part)
            if p.is_dir():
                found = sorted(q for q in p.iterdir() if q.suffix.lower() in _IMAGE_EXT)
                if not found:
                    raise InputError(f"{option}: folder {p} holds no images")
                paths.extend(found)
            elif any(ch in part for ch in "*?["):
                found = sorted(Path(q) for q in globmod.glob(part))
                if not found:
                    raise InputError(f"{option}: pattern {part!r} matches no file")
                paths.extend(found)
            else:
                if not p.is_file():
                    raise InputError(f"{option}: image {p} not found")
                paths.append(p)
    return paths


def _read_all(paths: list[Path]) -> list[tuple[str, "object"]]:
    from forkpilot.infrared.calibration import read_image

    return [(str(p), read_image(p)) for p in paths]


def _write(path: Path, data: dict) -> None:
    from forkpilot.errors import InputError

    if path.parent and not path.parent.exists():
        raise InputError(f"cannot write {path}: folder {path.parent} does not exist")
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        path.write_text(yaml.safe_dump(json.loads(json.dumps(data)), sort_keys=False))
    else:
        path.write_text(json.dumps(data, indent=2) + "\n")


def _print_table(title: str, rows: list[tuple[str, str]]) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=title)
    t.add_column("key")
    t.add_column("value")
    for k, v in rows:
        t.add_row(k, v)
    Console().print(t)


@app.command("calibrate-camera")
def calibrate_camera_cmd(
    images: list[str] = typer.Argument(..., help="Board images (files, folders or glob patterns)."),
    board: str = typer.Option(..., "--board", help="Board: chessboard:COLSxROWS:SQUARE_M (inner corners) or circles:COLSxROWS:SPACING_M."),
    out: Path = typer.Option(..., "--out", help="Camera file to write (.json, or .yaml/.yml)."),
    fix_aspect: bool = typer.Option(False, "--fix-aspect", help="Keep fx = fy (OpenCV CALIB_FIX_ASPECT_RATIO)."),
    config: Path = ConfigOpt,
    as_json: bool = JsonOpt,
) -> None:
    """Camera intrinsics and distortion from board images (sub-pixel corners); writes fx, fy, cx,
    cy, dist, rms_px, image_size and the per-image reprojection errors."""
    from forkpilot.infrared.calibration import BoardSpec, calibrate_camera
    from forkpilot.infrared.config import load_config

    cfg = load_config(config)
    spec = BoardSpec.parse(board)
    imgs = _read_all(_expand(images, "IMAGES"))
    cal = calibrate_camera(imgs, spec, fix_aspect=fix_aspect, corner_window_px=cfg.calibration.corner_window_px)
    data = cal.to_dict()
    _write(out, data)
    summary = {"out": str(out), **{k: data[k] for k in ("fx", "fy", "cx", "cy", "dist", "rms_px", "image_size")}}
    summary["images_used"] = len(cal.images_used)
    summary["images_without_board"] = cal.images_without_board
    summary["per_image_rms_px"] = dict(zip(cal.images_used, cal.per_image_rms_px))
    if as_json:
        typer.echo(json.dumps(summary))
        return
    if cal.images_without_board:
        typer.echo(f"warning: board {spec} not found in {', '.join(cal.images_without_board)} (skipped)", err=True)
    _print_table(
        f"camera calibration ({len(cal.images_used)} images, board {spec})",
        [("fx, fy [px]", f"{cal.fx:.3f}, {cal.fy:.3f}"), ("cx, cy [px]", f"{cal.cx:.3f}, {cal.cy:.3f}"), ("dist", ", ".join(f"{v:.5f}" for v in cal.dist)), ("rms [px]", f"{cal.rms_px:.4f}")]
        + [(Path(n).name, f"{e:.3f} px") for n, e in zip(cal.images_used, cal.per_image_rms_px)]
        + [("written", str(out))],
    )


@app.command("calibrate-laser", context_settings=_EXTRA)
def calibrate_laser_cmd(
    ctx: typer.Context,
    camera: Path = typer.Option(..., "--camera", help="Camera file from calibrate-camera (or an OpenCV YAML)."),
    board: str = typer.Option(..., "--board", help="Board spec, as for calibrate-camera."),
    out: Path = typer.Option(..., "--out", help="Laser file to write (.json, or .yaml/.yml)."),
    orientation: str = OrientOpt,
    channel: str = ChannelOpt,
    strict: bool = typer.Option(False, "--strict", help="Refuse the fit when any pose is unusable (default: skip it and say so)."),
    config: Path = ConfigOpt,
    as_json: bool = JsonOpt,
) -> None:
    """Laser plane A·x + B·y + C·z + 1 = 0 (camera frame, m) from board and laser images at the same
    poses, in the same order: --board-images IMG... --laser-images IMG... (one of each per pose; the
    same files for both when the stripe is shot over the visible board)."""
    from forkpilot.errors import InputError
    from forkpilot.infrared.calibration import BoardSpec, calibrate_laser, load_camera
    from forkpilot.infrared.config import load_config

    lists = _split(list(ctx.args), ("--board-images", "--laser-images"), "calibrate-laser")
    if lists[""]:
        raise InputError(f"calibrate-laser: unexpected argument {lists[''][0]!r}; give images after --board-images and --laser-images")
    if not lists["--board-images"] or not lists["--laser-images"]:
        raise InputError("calibrate-laser needs --board-images IMG... and --laser-images IMG... (same poses, same order)")
    _check_choice(orientation, ("auto", "horizontal", "vertical"), "--orientation")
    _check_choice(channel, ("auto", "gray", "red", "green", "blue"), "--channel")
    cfg = load_config(config)
    spec = BoardSpec.parse(board)
    cam = load_camera(camera)
    boards = _read_all(_expand(lists["--board-images"], "--board-images"))
    lasers = _read_all(_expand(lists["--laser-images"], "--laser-images"))
    cal = calibrate_laser(cam, spec, boards, lasers, cfg.calibration, cfg.stripe, orientation, channel, strict)
    data = cal.to_dict()
    data["camera_file"] = str(camera)
    _write(out, data)
    summary = {
        "out": str(out),
        "plane": cal.plane,
        "normal": cal.normal,
        "distance_m": cal.distance_m,
        "rms_m": cal.rms_m,
        "n_points": cal.n_points,
        "n_points_total": cal.n_points_total,
        "n_poses": cal.n_poses,
        "poses": [{"laser_image": p.laser_image, "points": p.n_points, "inliers": p.inliers, "rms_m": p.rms_m, "stripe": p.stripe} for p in cal.poses],
        "skipped": cal.skipped,
    }
    if as_json:
        typer.echo(json.dumps(summary))
        return
    for s in cal.skipped:
        typer.echo(f"warning: pose skipped: {s['reason']}", err=True)
    a, b, c = cal.plane
    _print_table(
        f"laser plane ({cal.n_poses} poses, {cal.n_points} of {cal.n_points_total} points)",
        [("plane A, B, C [1/m]", f"{a:.6f}, {b:.6f}, {c:.6f}"), ("normal", ", ".join(f"{v:.6f}" for v in cal.normal)), ("distance [m]", f"{cal.distance_m:.5f}"), ("rms [mm]", f"{cal.rms_m * 1000:.3f}")]
        + [(Path(p.laser_image).name, f"{p.inliers}/{p.n_points} points, rms " + (f"{p.rms_m * 1000:.3f} mm" if p.rms_m is not None else "-") + f" ({p.stripe})") for p in cal.poses]
        + [("written", str(out))],
    )


def _check_choice(value: str, choices: tuple[str, ...], option: str) -> None:
    from forkpilot.errors import InputError

    if value not in choices:
        raise InputError(f"{option} must be one of {', '.join(choices)}, got {value!r}")


@app.command("points", context_settings=_EXTRA)
def points_cmd(
    ctx: typer.Context,
    camera: Path = typer.Option(..., "--camera", help="Camera file from calibrate-camera."),
    laser: Path = typer.Option(..., "--laser", help="Laser file from calibrate-laser."),
    out: Path = typer.Option(..., "--out", help="CSV to write: image, x_m, y_m, z_m (camera frame), u_px, v_px."),
    orientation: str = OrientOpt,
    channel: str = ChannelOpt,
    config: Path = ConfigOpt,
    as_json: bool = JsonOpt,
) -> None:
    """3D stripe points of laser images: IMAGES... [--laser-off IMAGES...] (one laser-off image per
    laser image, or a single one for all)."""
    import numpy as np

    from forkpilot.errors import InputError
    from forkpilot.infrared.calibration import best_stripe, load_camera, load_laser
    from forkpilot.infrared.config import load_config
    from forkpilot.infrared.triangulate import triangulate

    lists = _split(list(ctx.args), ("--laser-off",), "points")
    if not lists[""]:
        raise InputError("points needs laser images: forkpilot ir points --camera CAM --laser LASER IMAGES... --out points.csv")
    _check_choice(orientation, ("auto", "horizontal", "vertical"), "--orientation")
    _check_choice(channel, ("auto", "gray", "red", "green", "blue"), "--channel")
    cfg = load_config(config)
    cam = load_camera(camera)
    plane = load_laser(laser)
    images = _read_all(_expand(lists[""], "IMAGES"))
    offs = _read_all(_expand(lists["--laser-off"], "--laser-off")) if lists["--laser-off"] else []
    if offs and len(offs) not in (1, len(images)):
        raise InputError(f"{len(images)} laser images but {len(offs)} laser-off images: give one per laser image or a single one")
    if out.parent and not out.parent.exists():
        raise InputError(f"cannot write {out}: folder {out.parent} does not exist")
    rows = []
    per_image = []
    empty = []
    for i, (name, img) in enumerate(images):
        off = offs[0][1] if len(offs) == 1 else (offs[i][1] if offs else None)
        if off is not None and off.shape != img.shape:
            raise InputError(f"laser-off image {offs[0 if len(offs) == 1 else i][0]} is {off.shape}, laser image {name} is {img.shape}")
        reading, stripe, uv = best_stripe(img, cfg.stripe, off, orientation, channel)
        pts = triangulate(cam, plane, uv)
        ok = np.all(np.isfinite(pts), axis=1)
        for (x, y, z), (u, v) in zip(pts[ok], uv[ok]):
            rows.append(f"{name},{x:.6f},{y:.6f},{z:.6f},{u:.3f},{v:.3f}")
        entry = {"image": name, "points": int(ok.sum()), "stripe": reading}
        if ok.any():
            rng_m = np.linalg.norm(pts[ok], axis=1)
            entry.update(range_min_m=float(rng_m.min()), range_max_m=float(rng_m.max()))
        else:
            empty.append(name)
            entry["reason"] = stripe.reason if stripe is not None and stripe.reason else "no stripe point meets the laser plane"
        per_image.append(entry)
    if len(empty) == len(images):
        raise InputError(f"no laser stripe found in {', '.join(empty[:8])}{' ...' if len(empty) > 8 else ''}")
    out.write_text("image,x_m,y_m,z_m,u_px,v_px\n" + "\n".join(rows) + "\n")
    summary = {"out": str(out), "images": len(images), "points": len(rows), "images_without_stripe": empty, "per_image": per_image}
    if as_json:
        typer.echo(json.dumps(summary))
        return
    for name in empty:
        typer.echo(f"warning: no laser stripe found in {name}", err=True)
    _print_table(
        f"stripe points ({len(rows)} from {len(images)} images)",
        [(Path(e["image"]).name, f"{e['points']} points" + (f", {e['range_min_m']:.3f}-{e['range_max_m']:.3f} m" if "range_min_m" in e else "")) for e in per_image] + [("written", str(out))],
    )


@app.command("stripe", context_settings=_EXTRA)
def stripe_cmd(
    ctx: typer.Context,
    orientation: str = OrientOpt,
    channel: str = ChannelOpt,
    method: str = typer.Option(None, "--method", help="Sub-pixel centre: gauss, cog or steger (default: the config's)."),
    overlay: Path = typer.Option(None, "--overlay", help="Write the image with the stripe points drawn in red (PNG)."),
    csv: Path = typer.Option(None, "--csv", help="Write the stripe pixels (u_px, v_px, contrast) as CSV."),
    config: Path = ConfigOpt,
    as_json: bool = JsonOpt,
) -> None:
    """Show the stripe extraction of one laser image: IMAGE [--laser-off IMAGE]."""
    import numpy as np

    from forkpilot.errors import InputError
    from forkpilot.infrared.calibration import best_stripe, read_image
    from forkpilot.infrared.config import load_config, with_overrides

    lists = _split(list(ctx.args), ("--laser-off",), "stripe")
    if len(lists[""]) != 1:
        raise InputError("stripe needs exactly one laser image: forkpilot ir stripe IMAGE [--laser-off IMAGE]")
    _check_choice(orientation, ("auto", "horizontal", "vertical"), "--orientation")
    _check_choice(channel, ("auto", "gray", "red", "green", "blue"), "--channel")
    cfg = load_config(config)
    if method is not None:
        _check_choice(method, ("gauss", "cog", "steger"), "--method")
        cfg = with_overrides(cfg, "stripe", method=method)
    name = lists[""][0]
    img = read_image(name)
    off = read_image(lists["--laser-off"][0]) if lists["--laser-off"] else None
    if off is not None and off.shape != img.shape:
        raise InputError(f"laser-off image {lists['--laser-off'][0]} is {off.shape}, laser image {name} is {img.shape}")
    reading, stripe, uv = best_stripe(img, cfg.stripe, off, orientation, channel)
    n_lines = img.shape[1] if stripe.orientation == "horizontal" else img.shape[0]
    summary = {
        "image": name,
        "reading": reading,
        "orientation": stripe.orientation,
        "method": cfg.stripe.method,
        "points": len(stripe),
        "coverage": len(stripe) / n_lines,
        "along_range": [int(stripe.along.min()), int(stripe.along.max())] if len(stripe) else None,
        "contrast_median": float(np.median(stripe.peak)) if len(stripe) else None,
        "reason": stripe.reason,
    }
    if overlay is not None:
        import cv2

        vis = img.copy() if img.ndim == 3 else np.repeat(img[..., None], 3, axis=2)
        for u, v in uv:
            vis[int(round(v)), int(round(u))] = (0, 0, 255)
        if not cv2.imwrite(str(overlay), vis):
            raise InputError(f"cannot write overlay {overlay}")
        summary["overlay"] = str(overlay)
    if csv is not None:
        csv.write_text("u_px,v_px,contrast\n" + "\n".join(f"{u:.3f},{v:.3f},{c:.1f}" for (u, v), c in zip(uv, stripe.peak)) + "\n")
        summary["csv"] = str(csv)
    if as_json:
        typer.echo(json.dumps(summary))
        return
    _print_table(f"stripe of {name}", [(k, str(v)) for k, v in summary.items()])


@app.command("evaluate")
def evaluate_cmd(
    seed: int = typer.Option(0, "--seed", help="Seed of the synthetic noise and poses."),
    quick: bool = typer.Option(False, "--quick", help="One frame per case and no plane recovery (a smoke run)."),
    config: Path = ConfigOpt,
    as_json: bool = JsonOpt,
) -> None:
    """Synthetic accuracy: sub-pixel error of gauss / cog / steger, 3D error against range, laser
    plane from 6 rendered board poses (the figures of docs/infrared.md)."""
    from forkpilot.infrared.config import load_config
    from forkpilot.infrared.evaluate import run_all

    res = run_all(load_config(config), seed, quick)
    if as_json:
        typer.echo(json.dumps(res))
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title="sub-pixel stripe centre error, px: std (bias)")
    for col in ("sigma px", "noise", "gauss", "cog", "steger"):
        t.add_column(col)
    cells: dict = {}
    for r in res["subpixel"]:
        cells.setdefault((r["sigma_px"], r["noise"]), {})[r["method"]] = f"{r['std_px']:.3f} ({r['bias_px']:+.3f})"
    for (sig, noise), m in cells.items():
        t.add_row(f"{sig:g}", f"{noise:g}", m["gauss"], m["cog"], m["steger"])
    Console().print(t)
    t2 = Table(title="3D error against range (stripe sigma 1.5 px, noise 2)")
    for col in ("rig", "range m", "rms mm", "% of range"):
        t2.add_column(col)
    for name in ("range_bench_rig", "range_spec_rig"):
        for r in res[name]:
            t2.add_row(name.replace("range_", ""), f"{r['range_m']:g}", f"{r['rms_mm']:.3f}", f"{r['percent_of_range']:.3f}")
    Console().print(t2)
    if "plane_6_poses" in res:
        p = res["plane_6_poses"]
        typer.echo(f"laser plane from {p['poses']} rendered poses: angle error {p['angle_error_deg']:.4f} deg, offset error {p['offset_error_mm']:.3f} mm, fit rms {p['rms_mm']:.3f} mm")


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="ir")
