"""`forkpilot sonar` commands: the exact JSON of `echoes`, real-capture artefacts, bad input, the map."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from forkpilot.sonar.signal import speed_of_sound_mps


def fp(*args):
    return subprocess.run([sys.executable, "-m", "forkpilot", "sonar", *args], capture_output=True, text=True)


def _echoes(path, *extra):
    r = fp("echoes", str(path), "--json", *extra)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # exactly one JSON document
    assert list(doc) == ["echoes", "fs_hz", "reason"]
    for e in doc["echoes"]:
        assert list(e) == ["tof_s", "range_m", "amplitude"]
    return doc


def test_echoes_of_a_real_style_capture(tmp_path):
    """ADC counts, DC offset, saturated ringing, 40 kHz parking-sensor bursts: the three echoes only."""
    f = tmp_path / "cap.csv"
    r = fp("synth", str(f), "--ranges", "0.8,2.0,3.3", "--dc", "2048", "--counts-per-unit", "200", "--clip", "2000", "--interferer-hz", "40000")
    assert r.returncode == 0, r.stderr
    doc = _echoes(f)
    assert doc["reason"] is None and doc["fs_hz"] == pytest.approx(500000.0, rel=1e-9)
    assert [e["range_m"] for e in doc["echoes"]] == pytest.approx([0.8, 2.0, 3.3], abs=0.5e-3)
    c = speed_of_sound_mps(20.0)
    for e in doc["echoes"]:
        assert e["range_m"] == pytest.approx(0.5 * c * e["tof_s"], rel=1e-12)
        assert e["amplitude"] == pytest.approx(200.0, rel=0.1)  # in ADC counts


def test_40khz_burst_sampled_at_125khz_and_temperature(tmp_path):
    f = tmp_path / "park.npy"
    assert fp("synth", str(f), "--ranges", "1.5", "--fs", "125000", "--carrier", "40000", "--code", "burst:8", "--dc", "500", "--clip", "400", "--counts-per-unit", "100", "--temperature", "0").returncode == 0
    doc = _echoes(f, "--fs", "125000", "--carrier", "40000", "--code", "burst:8", "--temperature", "0")
    assert [e["range_m"] for e in doc["echoes"]] == pytest.approx([1.5], abs=2e-3)
    # the same capture read at 30 °C: same TOF, range scaled by c(30)/c(0)
    hot = _echoes(f, "--fs", "125000", "--carrier", "40000", "--code", "burst:8", "--temperature", "30")
    assert hot["echoes"][0]["tof_s"] == pytest.approx(doc["echoes"][0]["tof_s"], rel=1e-12)
    assert hot["echoes"][0]["range_m"] / doc["echoes"][0]["range_m"] == pytest.approx(speed_of_sound_mps(30) / speed_of_sound_mps(0), rel=1e-12)


def test_header_row_and_no_echo_reason(tmp_path):
    f = tmp_path / "noise.csv"
    rng = np.random.default_rng(0)
    t = np.arange(5000) / 500000.0
    np.savetxt(f, np.stack([t, rng.normal(0, 1, t.size)], axis=1), delimiter=",", header="time,volts", comments="")
    doc = _echoes(f)
    assert doc["echoes"] == [] and "no echo" in doc["reason"]


def test_nan_samples_give_an_empty_list_with_reason(tmp_path):
    f = tmp_path / "nan.npy"
    x = np.zeros(4000)
    x[10] = np.nan
    np.save(f, x)
    doc = _echoes(f, "--fs", "500000")
    assert doc["echoes"] == [] and "NaN" in doc["reason"]


@pytest.mark.parametrize(
    "content, args, words",
    [
        ("", (), "no samples"),
        ("time,sample\n0,a\n1e-6,b\n2e-6,c\n", (), "not numeric"),
        (None, ("--fs", "400000"), "wrong sampling rate"),
        (None, ("--fs", "100000"), "wrong sampling rate"),
        ("0,1,2\n1,2,3\n", (), "columns"),
    ],
)
def test_bad_files_fail_with_one_line(tmp_path, content, args, words):
    f = tmp_path / "bad.csv"
    if content is None:
        t = np.arange(1000) / 500000.0
        np.savetxt(f, np.stack([t, np.sin(t)], axis=1), delimiter=",")
    else:
        f.write_text(content)
    r = fp("echoes", str(f), *args)
    assert r.returncode == 2
    assert r.stderr.startswith("error: ") and words in r.stderr and "Traceback" not in r.stderr


def test_npy_needs_fs_and_low_fs_is_refused(tmp_path):
    f = tmp_path / "x.npy"
    np.save(f, np.zeros(1000))
    r = fp("echoes", str(f))
    assert r.returncode == 2 and "--fs" in r.stderr
    r = fp("echoes", str(f), "--fs", "100000")  # 50 kHz carrier needs >= 125 kHz
    assert r.returncode == 2 and "too low" in r.stderr


def test_map_from_an_mcap_log(tmp_path):
    from forkpilot.bus import schema as s
    from forkpilot.bus.recorder import Recorder
    from forkpilot.sonar import corridor as cw
    from forkpilot.sonar.config import default_config
    from forkpilot.sonar.signal import synthesize_sweep
    from forkpilot.vehicle.spec import default_spec

    spec, cfg = default_spec(), default_config()
    world = cw.default_corridor()
    rng = np.random.default_rng(2)
    log = tmp_path / "run.mcap"
    with Recorder(log, viz=False) as rec:
        for k, x in enumerate(np.arange(2.0, 4.0, 0.25)):
            t = int((k + 1) * 1e8)
            pose = s.Pose2D(float(x), 0.0, 0.3)
            rec.write("vehicle/odometry", s.Odometry(t_ns=t, pose=pose, speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=float(x)), t)
            wf = synthesize_sweep(cw.sweep_arrivals(world, (pose.x_m, pose.y_m, pose.theta_rad), spec, 343.2), 20, 0.03, rng, cfg.signal)
            rec.write("sensors/sonar", s.SonarSweep(t_ns=t, waveforms=s.Array.from_numpy(wf), fs_hz=cfg.signal.fs_hz), t)
    out = tmp_path / "map.png"
    r = fp("map", "--log", str(log), "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["source"] == "rebuilt from 8 sweeps" and info["occupied_cells"] > 0 and info["free_cells"] > 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = fp("map", "--log", str(tmp_path / "missing.mcap"))
    assert r.returncode == 2 and "no such file" in r.stderr


def test_help_of_every_command():
    for cmd in ("echoes", "synth", "map", "corridor", "eval"):
        r = fp(cmd, "--help")
        assert r.returncode == 0 and "Usage" in r.stdout


def test_corridor_npz_dump_feeds_the_map(tmp_path):
    npz, png = tmp_path / "grid.npz", tmp_path / "m.png"
    r = fp("corridor", "--step-m", "1.0", "--npz", str(npz), "--json")
    assert r.returncode == 0, r.stderr
    metrics = json.loads(r.stdout)
    r = fp("map", "--log", str(npz), "--out", str(png), "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["source"] == "npz" and info["occupied_cells"] == metrics["occupied_cells"]
