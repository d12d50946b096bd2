"""Signal model: codes, templates, exact fractional delay, ringing, geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.errors import InputError
from forkpilot.sonar import signal as sg
from forkpilot.sonar.config import default_config

CFG = default_config().signal


def test_barker13_is_the_first_code_and_has_unit_sidelobes():
    c = sg.code_chips(CFG.codes[0])
    ac = np.correlate(c, c, "full")
    assert len(c) == 13 and ac[12] == 13
    assert np.abs(np.delete(ac, 12)).max() == 1  # the defining property of a Barker code


def test_code_family_cross_correlation_at_most_5():
    chips = [sg.code_chips(c) for c in CFG.codes]
    for i, a in enumerate(chips):
        assert np.abs(np.delete(np.correlate(a, a, "full"), 12)).max() <= 2
        for b in chips[i + 1 :]:
            assert np.abs(np.correlate(a, b, "full")).max() <= 5


def test_speed_of_sound_published_values():
    assert sg.speed_of_sound_mps(0.0) == pytest.approx(331.3, abs=1e-9)
    assert sg.speed_of_sound_mps(20.0) == pytest.approx(343.2, abs=0.1)  # textbook dry air at 20 °C
    with pytest.raises(InputError):
        sg.speed_of_sound_mps(float("nan"))


def test_template_unit_peak_envelope_and_band():
    t = sg.echo_template(0, CFG)
    env = sg.analytic_envelope(np.concatenate([t, np.zeros(len(t))]))
    assert env.max() == pytest.approx(1.0, rel=1e-6)
    spec = np.abs(np.fft.rfft(t, 8192))
    f = np.fft.rfftfreq(8192, 1 / CFG.fs_hz)
    assert abs(f[spec.argmax()] - CFG.carrier_hz) < 5_000  # energy sits around the carrier


def test_integer_delay_equals_shifted_template(rng):
    t = sg.echo_template(0, CFG)
    k = 1234
    x = sg.synthesize_sweep([sg.EchoArrival(1, k / CFG.fs_hz, 0.7)], 4, 0.01, rng, CFG, noise_rms=0.0, ringing=False)
    ref = np.zeros(x.shape[1])
    ref[k : k + len(t)] = 0.7 * t
    assert np.abs(x[1] - ref).max() < 1e-5
    assert np.abs(x[0]).max() == 0.0


@settings(max_examples=20, deadline=None)
@given(frac=st.floats(0.0, 1.0), amp=st.floats(0.1, 5.0))
def test_fractional_delay_matches_band_limited_interpolation(frac, amp):
    # second method: delay = (integer k) + frac; the fractional part must equal sampling the
    # oversampled continuous template, obtained here by FFT zero-padding interpolation (x16)
    t = sg.echo_template(0, CFG)
    k = 1000
    x = sg.synthesize_sweep([sg.EchoArrival(0, (k + frac) / CFG.fs_hz, amp)], 1, 0.01, np.random.default_rng(0), CFG, noise_rms=0.0, ringing=False)[0]
    up = 16
    n = 4096
    spec = np.fft.rfft(t, n)
    fine = np.fft.irfft(spec, n * up) * up  # template sampled at fs·16
    idx = np.arange(len(t)) * up - int(round(frac * up))
    ok = (idx >= 0) & (idx < len(fine))
    ref = np.zeros(len(t))
    ref[ok] = fine[idx[ok]]
    # compare where frac·16 is an integer: the remaining sub-grid offset bounds the error
    sub = abs(frac * up - round(frac * up)) / up / CFG.fs_hz
    slope = 2 * math.pi * CFG.carrier_hz * 1.0
    assert np.abs(x[k : k + len(t)] - amp * ref).max() <= amp * (slope * sub + 2e-3)


def test_ringing_on_emitters_decays_and_clipping(rng):
    cfg = CFG.model_copy(update={"clip_level": 5.0})
    x = sg.synthesize_sweep([], 4, 0.01, rng, cfg, noise_rms=0.0)
    k4 = int(round(cfg.emitter_delays_s[1] * cfg.fs_hz))
    assert np.abs(x[0, :100]).max() == pytest.approx(5.0)  # saturated drive on R1
    assert np.abs(x[3, :k4]).max() <= cfg.ringing_coupling * cfg.ringing_amplitude * 1.001  # R4 not fired yet: R1 coupled only
    assert np.abs(x[3, k4 : k4 + 100]).max() == pytest.approx(5.0)  # then its own saturated drive
    # R2 sees the coupled ringing of R1 before R4 fires
    assert np.abs(x[1, :250]).max() == pytest.approx(cfg.ringing_coupling * cfg.ringing_amplitude, rel=0.05)
    # unclipped: R1's ringing decays as exp(-t/τ) after its drive ends (checked before R4 fires)
    y = sg.synthesize_sweep([], 4, 0.01, rng, CFG, noise_rms=0.0)
    t_end = len(sg.drive_waveform(CFG.codes[0], CFG))
    k = t_end + 100
    assert k + 30 < k4
    envelope = CFG.ringing_amplitude * math.exp(-(k - t_end) / (CFG.ringing_decay_s * CFG.fs_hz))
    assert np.abs(y[0, k : k + 30]).max() <= envelope * 1.001
    assert np.abs(y[0, k : k + 30]).max() >= envelope * math.exp(-30 / (CFG.ringing_decay_s * CFG.fs_hz)) * 0.95


def test_emitter_delay_shifts_the_arrival(rng):
    """An arrival of R4's code lands emitter_delays_s later in the record than its time of flight."""
    t = sg.echo_template(sg.code_index(3, CFG), CFG)
    k = 2000
    x = sg.synthesize_sweep([sg.EchoArrival(2, k / CFG.fs_hz, 1.0, emitter=3)], 4, 0.01, rng, CFG, noise_rms=0.0, ringing=False)
    k4 = int(round(CFG.emitter_delays_s[1] * CFG.fs_hz))
    assert np.abs(x[2, k + k4 : k + k4 + len(t)] - t).max() < 1e-5


def test_post_filter_snr_matches_measured_filter_output(rng):
    amp, sigma = 1.0, 0.05
    t = sg.echo_template(0, CFG)
    noise = rng.normal(0, sigma, 200_000)
    out_noise = np.correlate(noise, t, "valid")
    peak = amp * float(t @ t)
    measured = 20 * math.log10(peak / out_noise.std())
    assert measured == pytest.approx(sg.post_filter_snr_db(amp, sigma, 0, CFG), abs=0.1)
    assert sg.noise_rms_for_snr(sg.post_filter_snr_db(amp, sigma, 0, CFG), amp, 0, CFG) == pytest.approx(sigma)


def test_transducer_layout_geometry():
    from forkpilot.vehicle.spec import default_spec

    spec = default_spec()
    p = sg.transducer_poses(spec)
    d = spec.sensors.sonar.transducer_spacing_m
    assert p.shape == (20, 3)
    for s, m in enumerate(spec.sensors.sonar.mounts):
        q = p[4 * s : 4 * s + 4]
        gaps = np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1)
        assert np.allclose(gaps, d)
        assert np.allclose(q[:, :2].mean(axis=0), (m.x_m, m.y_m))
        lat = q[0, :2] - q[3, :2]  # R1 is on the sensor's left
        assert np.dot(lat, (-math.sin(m.yaw_rad), math.cos(m.yaw_rad))) == pytest.approx(3 * d)
    ab = sg.point_poses(spec)
    assert np.allclose(ab[:, 0, :2], (p[0::4, :2] + p[1::4, :2]) / 2)
    assert np.allclose(ab[:, 1, :2], (p[2::4, :2] + p[3::4, :2]) / 2)
    codes = [sg.code_index(e, CFG) for e in sg.emitter_channels(20, CFG)]
    # the two emitters of a sensor and adjacent sensors never share a code
    for s in range(4):
        assert len({codes[2 * s], codes[2 * s + 1], codes[2 * s + 2], codes[2 * s + 3]}) == 4
