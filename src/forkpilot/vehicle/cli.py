"""``forkpilot vehicle ...``: inspect and exercise a truck's spec, kinematics and dead reckoning."""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer

app = typer.Typer(help="The truck: spec, kinematics (ik/fk) and dead reckoning.", no_args_is_help=True)

SpecOpt = typer.Option(None, "--spec", help="Vehicle spec YAML (default: the paper's fork-lift).", exists=False)


def _finite(name: str, value: float) -> float:
    from forkpilot.errors import InputError

    if not math.isfinite(value):
        raise InputError(f"--{name} must be a finite number, got {value}")
    return value


@app.command("show")
def show(spec: Path = SpecOpt, as_json: bool = typer.Option(False, "--json", help="Print the spec as JSON.")) -> None:
    """Print the vehicle spec (validated) with derived values."""
    from rich.console import Console
    from rich.table import Table

    from forkpilot.vehicle.spec import load_spec

    s = load_spec(spec)
    if as_json:
        typer.echo(json.dumps(s.model_dump(), indent=2))
        return
    t = Table(title=f"vehicle {s.name}")
    t.add_column("key")
    t.add_column("value")
    for section, values in s.model_dump().items():
        if isinstance(values, dict):
            for k, v in values.items():
                t.add_row(f"{section}.{k}", str(v))
        else:
            t.add_row(section, str(values))
    g = s.geometry
    t.add_row("derived.min_turn_radius_m (P)", f"{g.wheelbase_m / math.tan(s.steering.max_angle_rad) if s.steering.max_angle_rad < math.pi / 2 - 1e-9 else 0.0:.3f}")
    t.add_row("derived.footprint_m (truck frame)", str(g.footprint))
    t.add_row("derived.drive_m_per_count", f"{s.drive_rad_per_count * g.wheel_radius_m:.3e}")
    t.add_row("derived.steer_rad_per_count", f"{s.steer_rad_per_count:.3e}")
    Console().print(t)


@app.command("ik")
def ik(
    speed: float = typer.Option(..., "--speed", help="Speed of P [m/s] (negative: reverse)."),
    yaw_rate: float = typer.Option(None, "--yaw-rate", help="Yaw rate [rad/s], left positive."),
    curvature: float = typer.Option(None, "--curvature", help="Path curvature [1/m] instead of --yaw-rate."),
    spec: Path = SpecOpt,
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Inverse kinematics: body motion -> steering angle and drive-wheel speed."""
    from forkpilot.errors import InputError
    from forkpilot.vehicle.kinematics import inverse, inverse_curvature
    from forkpilot.vehicle.spec import load_spec

    s = load_spec(spec)
    _finite("speed", speed)
    if (yaw_rate is None) == (curvature is None):
        raise InputError("give exactly one of --yaw-rate or --curvature")
    g = s.geometry
    if yaw_rate is not None:
        steer, wheel = inverse(speed, _finite("yaw-rate", yaw_rate), g.wheelbase_m, g.wheel_radius_m)
    else:
        steer, wheel = inverse_curvature(speed, _finite("curvature", curvature), g.wheelbase_m, g.wheel_radius_m)
    warnings = []
    if abs(steer) > s.steering.max_angle_rad + 1e-12:
        warnings.append(f"steer {steer:.6f} rad exceeds steering.max_angle_rad {s.steering.max_angle_rad}")
    if abs(wheel) * g.wheel_radius_m > s.drive.max_speed_mps + 1e-12:
        warnings.append(f"wheel speed {wheel:.6f} rad/s exceeds drive.max_speed_mps {s.drive.max_speed_mps} at the wheel")
    out = {"steer_rad": steer, "wheel_radps": wheel, "warnings": warnings}
    if as_json:
        typer.echo(json.dumps(out))
    else:
        typer.echo(f"steer_rad   {steer:.6f}\nwheel_radps {wheel:.6f}")
        for w in warnings:
            typer.echo(f"warning: {w}")


@app.command("fk")
def fk(
    wheel: float = typer.Option(..., "--wheel", help="Drive-wheel angular speed [rad/s]."),
    steer: float = typer.Option(..., "--steer", help="Steering angle [rad], left positive."),
    spec: Path = SpecOpt,
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Forward kinematics: drive-wheel speed and steering angle -> speed, yaw rate and radius of P."""
    from forkpilot.vehicle.kinematics import forward
    from forkpilot.vehicle.spec import load_spec

    s = load_spec(spec)
    g = s.geometry
    t = forward(_finite("wheel", wheel), _finite("steer", steer), g.wheelbase_m, g.wheel_radius_m)
    r = t.radius_m
    out = {"speed_mps": t.speed_mps, "yaw_rate_radps": t.yaw_rate_radps, "radius_m": r if math.isfinite(r) else None}
    if as_json:
        typer.echo(json.dumps(out))
    else:
        typer.echo(f"speed_mps      {t.speed_mps:.6f}\nyaw_rate_radps {t.yaw_rate_radps:.6f}\nradius_m       {r:.6f}")


@app.command("odom")
def odom(
    wheel: float = typer.Option(..., "--wheel", help="Drive-wheel angular speed [rad/s]."),
    steer: float = typer.Option(..., "--steer", help="Steering angle [rad]."),
    duration: float = typer.Option(..., "--duration", help="Duration [s]."),
    dt: float = typer.Option(0.01, "--dt", help="Encoder period [s] (the paper's 10 ms)."),
    spec: Path = SpecOpt,
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Dead reckoning from simulated encoder ticks of constant inputs, from the origin.

    The main result uses ideal (2^40 counts/turn) encoders and equals the closed-form arc; the
    ``spec_encoders`` entry shows what the spec's encoder resolutions give."""
    from forkpilot.errors import InputError
    from forkpilot.vehicle.odometry import closed_form_pose
    from forkpilot.vehicle.sim_encoders import ideal_encoders, integrate_constant
    from forkpilot.vehicle.spec import load_spec

    s = load_spec(spec)
    for n, v in (("wheel", wheel), ("steer", steer), ("duration", duration), ("dt", dt)):
        _finite(n, v)
    if duration < 0 or dt <= 0:
        raise InputError(f"--duration must be >= 0 and --dt > 0, got {duration} and {dt}")
    if duration / dt > 1e7:
        raise InputError(f"--duration/--dt = {duration / dt:.0f} steps is too many (at most 1e7)")
    if abs(steer) > s.steering.max_angle_rad:
        raise InputError(f"--steer {steer} is outside steering.max_angle_rad ±{s.steering.max_angle_rad}")
    ideal = integrate_constant(ideal_encoders(s), wheel, steer, duration, dt)
    real = integrate_constant(s, wheel, steer, duration, dt)
    ref = closed_form_pose(wheel, steer, duration, s.geometry.wheelbase_m, s.geometry.wheel_radius_m)
    out = {
        "x_m": ideal.x_m,
        "y_m": ideal.y_m,
        "theta_rad": ideal.theta_rad,
        "distance_m": ideal.distance_m,
        "closed_form": {"x_m": ref[0], "y_m": ref[1], "theta_rad": math.remainder(ref[2], 2 * math.pi)},
        "spec_encoders": {
            "x_m": real.x_m,
            "y_m": real.y_m,
            "theta_rad": real.theta_rad,
            "position_error_m": math.hypot(real.x_m - ref[0], real.y_m - ref[1]),
            "sigma_xy_m": math.sqrt(max(real.covariance[0, 0] + real.covariance[1, 1], 0.0)),
        },
        "steps": int(round(duration / dt)),
    }
    if as_json:
        typer.echo(json.dumps(out))
    else:
        typer.echo(f"x_m       {ideal.x_m:.6f}\ny_m       {ideal.y_m:.6f}\ntheta_rad {ideal.theta_rad:.6f}")
        se = out["spec_encoders"]
        typer.echo(f"with the spec's encoders: x {se['x_m']:.6f}  y {se['y_m']:.6f}  θ {se['theta_rad']:.6f}  (error {se['position_error_m'] * 1e3:.3f} mm, 1σ {se['sigma_xy_m'] * 1e3:.2f} mm)")


@app.command("demo")
def demo(spec: Path = SpecOpt, duration: float = typer.Option(20.0, "--duration", help="Simulated time [s].")) -> None:
    """Drive a slalom on encoder ticks and compare dead reckoning with the exact path."""
    from rich.console import Console
    from rich.table import Table

    from forkpilot.vehicle.kinematics import forward
    from forkpilot.vehicle.odometry import DeadReckoning, arc_step
    from forkpilot.vehicle.sim_encoders import encoder_counts
    from forkpilot.vehicle.spec import load_spec

    s = load_spec(spec)
    g = s.geometry
    dt = s.odometry.period_s
    dr = DeadReckoning(s)
    x = y = th = 0.0
    wheel_angle = 0.0
    n = int(round(duration / dt))
    t = Table(title="dead reckoning on a slalom at 1 m/s (spec encoders)")
    for col in ("t (s)", "true x, y (m)", "odometry x, y (m)", "error (mm)", "1σ (mm)"):
        t.add_column(col)
    for k in range(n + 1):
        tk = k * dt
        phi = 0.35 * math.sin(2 * math.pi * tk / 10.0)
        omega = 1.0 / g.wheel_radius_m
        d, st = encoder_counts(s, wheel_angle, phi)
        dr.update_counts(int(round(tk * 1e9)), d, st)
        if k % int(round(2.0 / dt)) == 0:
            o = dr.state()
            t.add_row(f"{tk:.1f}", f"{x:7.3f}, {y:7.3f}", f"{o.x_m:7.3f}, {o.y_m:7.3f}", f"{math.hypot(o.x_m - x, o.y_m - y) * 1e3:.2f}", f"{math.sqrt(o.covariance[0, 0] + o.covariance[1, 1]) * 1e3:.1f}")
        # truth: integrate the same motion finely
        sub = 20
        for j in range(sub):
            ph = 0.35 * math.sin(2 * math.pi * (tk + (j + 0.5) * dt / sub) / 10.0)
            tw = forward(omega, ph, g.wheelbase_m, g.wheel_radius_m)
            x, y, th = arc_step(x, y, th, tw.speed_mps * dt / sub, tw.yaw_rate_radps * dt / sub)
        wheel_angle += omega * dt
    Console().print(t)


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="vehicle")
