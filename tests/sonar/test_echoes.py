"""Echo processing: sub-sample TOF against the synthesiser's known truth, detection, blind zone,
rejection of other codes and of uncoded bursts, robustness to DC, scaling, NaN."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.sonar import signal as sg
from forkpilot.sonar.config import default_config
from forkpilot.sonar.echoes import EchoProcessor, processor_for
from forkpilot.sonar.evaluate import ranging_curve

CFG = default_config()
SIG = CFG.signal
N = int(0.03 * SIG.fs_hz)
C = sg.speed_of_sound_mps(20.0)


def _proc():
    return processor_for(SIG, CFG.processing, N)


@settings(max_examples=25, deadline=None)
@given(tof=st.floats(0.003, 0.025), amp=st.floats(0.05, 20.0))
def test_noise_free_tof_is_exact(tof, amp):
    """Noise-free: the carrier-phase refinement recovers the synthesised TOF to < 1 ns (0.17 µm)."""
    x = sg.synthesize_sweep([sg.EchoArrival(0, tof, amp)], 1, 0.03, np.random.default_rng(0), SIG, noise_rms=0.0, ringing=False)
    det = _proc().process(x, codes_per_channel=[(0,)])
    assert len(det) == 1
    assert abs(det.tof_s[0] - tof) < 1e-9
    assert det.amplitude[0] == pytest.approx(amp, rel=1e-3)


def test_range_bias_and_std_at_20db_meet_the_target(rng):
    """Issue target: bias <= 0.5 mm and std <= 0.2 mm at 0.5-4 m, 20 dB post-filter SNR."""
    (row,) = ranging_curve([20.0], rng, trials=150)
    assert row["detected"] >= 0.99
    assert abs(row["bias_mm"]) <= 0.5
    assert row["std_mm"] <= 0.2


def test_range_std_follows_the_snr(rng):
    """Coherent estimation: std scales as 1/sqrt(SNR) (10 dB more SNR -> ~3.16x less std)."""
    lo, hi = ranging_curve([20.0, 30.0], rng, trials=120)
    ratio = lo["std_mm"] / hi["std_mm"]
    assert 2.2 < ratio < 4.5


def test_first_four_echoes_nearest_first(rng):
    tofs = [0.004, 0.007, 0.0095, 0.013, 0.017, 0.021]
    x = sg.synthesize_sweep([sg.EchoArrival(0, t, 1.0) for t in tofs], 1, 0.03, rng, SIG, noise_rms=0.01, ringing=False)
    det = _proc().process(x, codes_per_channel=[(0,)])
    assert len(det) == CFG.processing.max_echoes == 4
    assert np.allclose(det.tof_s, tofs[:4], atol=1e-7)


def test_close_echoes_resolved(rng):
    """Two echoes 0.5 ms apart (8.6 cm of range) are both found: the code compresses to ~2 chips."""
    x = sg.synthesize_sweep([sg.EchoArrival(0, 0.010, 1.0), sg.EchoArrival(0, 0.0105, 0.7)], 1, 0.03, rng, SIG, noise_rms=0.005, ringing=False)
    det = _proc().process(x, codes_per_channel=[(0,)])
    assert np.allclose(det.tof_s, [0.010, 0.0105], atol=2e-7)


def test_blind_zone_covers_ringing_and_no_false_echo(rng):
    x = sg.synthesize_sweep([], 4, 0.03, rng, SIG)
    det = _proc().process(x)
    assert len(det) == 0
    # the emitter's ringing (30 × noise... decays with 0.15 ms) ends well before 0.3 m of range
    drive = len(SIG.codes[0]) * SIG.cycles_per_bit / SIG.carrier_hz + max(SIG.emitter_delays_s)
    assert np.all(det.blind_s[[0, 3]] > drive)
    assert np.all(det.blind_s < 2 * 0.45 / C)


def test_echo_right_after_the_ringing_is_found(rng):
    tof = 2 * 0.45 / C
    x = sg.synthesize_sweep([sg.EchoArrival(0, tof, 0.5)], 4, 0.03, rng, SIG)
    det = _proc().process(x, codes_per_channel=[(0,), (), (), ()])
    assert len(det) == 1 and abs(det.tof_s[0] - tof) < 2e-7


def test_saturated_ringing_with_clipping(rng):
    cfg = SIG.model_copy(update={"clip_level": 3.0})
    tof = 2 * 1.2 / C
    x = sg.synthesize_sweep([sg.EchoArrival(0, tof, 1.0)], 4, 0.03, rng, cfg)
    assert np.abs(x[0]).max() == pytest.approx(3.0)
    det = EchoProcessor(cfg, CFG.processing, N).process(x, codes_per_channel=[(0,), (), (), ()])
    assert len(det) == 1 and abs(det.tof_s[0] - tof) < 2e-7


def test_other_emitters_code_is_rejected(rng):
    """An echo of code 2 (a neighbouring sensor's emitter) on channel 0 is not reported as ours,
    even 10x stronger than our own echo."""
    ours, theirs = 0.008, 0.012
    x = sg.synthesize_sweep([sg.EchoArrival(0, ours, 0.3), sg.EchoArrival(0, theirs, 3.0, emitter=4)], 1, 0.03, rng, SIG, noise_rms=0.01, ringing=False)
    assert sg.code_index(4, SIG) == 2
    det = _proc().process(x, codes_per_channel=[(0,)])
    assert det.tof_s.tolist() == pytest.approx([ours], abs=2e-7)
    both = _proc().process(x, codes_per_channel=[(0, 2)])
    assert sorted(zip(both.code.tolist(), both.tof_s.tolist())) == [(0, pytest.approx(ours, abs=2e-7)), (2, pytest.approx(theirs, abs=2e-7))]


def test_uncoded_burst_at_another_carrier_is_rejected(rng):
    from forkpilot.sonar.recording import Waveform, find_echoes, synth_recording

    x, cfg = synth_recording([1.0, 2.2], 30.0, 500_000.0, 50_000.0, "barker13", rng, interferer_hz=40_000.0)
    res = find_echoes(Waveform(x, 500_000.0, 0.0), cfg)
    assert [round(e["range_m"], 3) for e in res["echoes"]] == [1.0, 2.2]


def test_dc_offset_and_adc_scale_change_nothing_but_amplitude(rng):
    tof = 0.0091
    x = sg.synthesize_sweep([sg.EchoArrival(0, tof, 1.0)], 1, 0.03, rng, SIG, noise_rms=0.02, ringing=False).astype(float)
    a = _proc().process(x, codes_per_channel=[(0,)])
    b = _proc().process(x * 512.0 + 2048.0, codes_per_channel=[(0,)])
    assert a.tof_s == pytest.approx(b.tof_s, abs=1e-10)
    assert b.amplitude == pytest.approx(512.0 * a.amplitude, rel=1e-4)


def test_nan_channel_dropped_with_reason(rng):
    x = sg.synthesize_sweep([sg.EchoArrival(1, 0.01, 1.0), sg.EchoArrival(2, 0.01, 1.0)], 4, 0.03, rng, SIG)
    x[2, 500] = np.nan
    det = _proc().process(x)
    assert det.reasons and "[2]" in det.reasons[0]
    assert 2 not in det.channel.tolist() and 1 in det.channel.tolist()


def test_speed_of_sound_enters_the_range():
    """Same TOF, 0 °C vs 30 °C: ranges scale by c(30)/c(0) = sqrt(303.15/273.15)."""
    assert sg.speed_of_sound_mps(30.0) / sg.speed_of_sound_mps(0.0) == pytest.approx(math.sqrt(303.15 / 273.15))


@pytest.mark.parametrize("sep_s", [0.0001, 0.0002, 0.0003])
def test_unresolved_pair_still_reports_the_first(rng, sep_s):
    """Below the range resolution the nearer of two echoes is kept (never both lost)."""
    x = sg.synthesize_sweep([sg.EchoArrival(0, 0.010, 1.0), sg.EchoArrival(0, 0.010 + sep_s, 0.8)], 1, 0.03, rng, SIG, noise_rms=0.005, ringing=False)
    det = _proc().process(x, codes_per_channel=[(0,)])
    assert len(det) >= 1 and abs(det.tof_s[0] - 0.010) < 3e-6


def test_float16_sweeps_widen_exactly():
    """Every float16 value (all 65 536 bit patterns) widens to numpy's float32 value (NaNs stay
    NaN), for whole sweeps and for strided views of them."""
    from forkpilot.sonar.echoes import as_float32

    h = np.arange(65536, dtype=np.uint16).view(np.float16).reshape(256, 256)
    want = h.astype(np.float32)
    got = as_float32(h)
    assert got.dtype == np.float32 and got.shape == h.shape
    nan = np.isnan(want)
    assert np.array_equal(np.isnan(got), nan)
    assert np.array_equal(got[~nan].view(np.uint32), want[~nan].view(np.uint32))
    for view in (h[::3], h[:, 1::2], h.T):
        assert np.array_equal(as_float32(view), view.astype(np.float32), equal_nan=True)
    f = want[:2]
    assert as_float32(f) is f  # float32 passes through untouched


def _peak_candidates_whole_mask(pw, floor, start, last_lag):
    """The reference peak_candidates replaces: every test on the whole (rows, lags) mask."""
    n = pw.shape[1]
    idx = np.arange(n)
    peak = np.zeros(pw.shape, dtype=bool)
    peak[:, 1:-1] = (pw[:, 1:-1] >= pw[:, :-2]) & (pw[:, 1:-1] > pw[:, 2:])
    peak &= pw > floor[:, None]
    peak &= idx[None, :] >= start[:, None]
    peak[:, max(0, last_lag) :] = False
    return np.divmod(np.flatnonzero(peak), n)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), rows=st.integers(1, 6), n=st.integers(1, 300), quantised=st.booleans())
def test_peak_candidates_equal_the_whole_mask_form(seed, rows, n, quantised):
    from forkpilot.sonar.echoes import peak_candidates

    rng = np.random.default_rng(seed)
    pw = rng.exponential(1.0, (rows, n)).astype(np.float32)
    if quantised:  # plateaus and ties between neighbours
        pw = np.round(pw * 2).astype(np.float32)
    floor = rng.uniform(0.0, 3.0, rows).astype(np.float32)
    start = rng.integers(0, n + 2, rows)
    last_lag = int(rng.integers(-2, n + 3))
    r, m = peak_candidates(pw, floor, start, last_lag)
    r_ref, m_ref = _peak_candidates_whole_mask(pw, floor, start, last_lag)
    assert np.array_equal(r, r_ref) and np.array_equal(m, m_ref)


def test_peak_candidates_on_a_sweep_equal_the_whole_mask_form(rng):
    """On the filter outputs of a simulated sweep (echoes, ringing, noise): the same pairs."""
    proc = _proc()
    x = sg.synthesize_sweep([sg.EchoArrival(channel=0, tof_s=0.006, amplitude=1.0), sg.EchoArrival(channel=1, tof_s=0.011, amplitude=0.3)], 4, 0.03, rng, SIG)
    band = proc.spectra(x)
    y = proc.filter_rows(band, np.arange(4), np.zeros(4, int))
    pw = (y.real**2 + y.imag**2).astype(np.float32)
    noise = np.median(pw, axis=1) / math.log(2.0)
    floor = (noise * 0.5 * 10.0 ** (CFG.processing.min_snr_db / 10.0)).astype(np.float32)
    start = np.full(4, 20)
    from forkpilot.sonar.echoes import peak_candidates

    r, m = peak_candidates(pw, floor, start, proc.last_lag)
    r_ref, m_ref = _peak_candidates_whole_mask(pw, floor, start, proc.last_lag)
    assert len(r) > 0
    assert np.array_equal(r, r_ref) and np.array_equal(m, m_ref)
