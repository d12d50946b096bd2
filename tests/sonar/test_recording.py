"""Recorded-waveform reader: any file content gives a waveform or one InputError, never a crash."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forkpilot.errors import InputError
from forkpilot.sonar.config import default_config
from forkpilot.sonar.recording import Waveform, find_echoes, read_waveform, recording_config


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.one_of(st.binary(max_size=400), st.text(alphabet="0123456789.,-e \n\tnaNinf#;xyz", max_size=400)))
def test_any_file_content_reads_or_fails_cleanly(tmp_path, data):
    f = tmp_path / "x.csv"
    f.write_bytes(data if isinstance(data, bytes) else data.encode())
    try:
        w = read_waveform(f, None)
    except InputError:
        return
    assert isinstance(w, Waveform) and w.samples.ndim == 1 and w.fs_hz > 0
    try:
        cfg = recording_config(w.fs_hz, 50000.0, "barker13")
    except InputError:
        return
    doc = find_echoes(w, cfg)
    assert isinstance(doc["echoes"], list) and (doc["echoes"] or doc["reason"])


def test_time_column_gives_the_rate_and_offset(tmp_path):
    f = tmp_path / "t.csv"
    t = 0.001 + np.arange(2000) / 250000.0
    np.savetxt(f, np.stack([t, np.zeros_like(t)], axis=1), delimiter=";", header="t;v", comments="")
    w = read_waveform(f)
    assert w.fs_hz == pytest.approx(250000.0, rel=1e-9) and w.t0_s == pytest.approx(0.001)


def test_non_uniform_time_column_is_refused(tmp_path):
    f = tmp_path / "t.csv"
    t = np.cumsum(np.r_[0.0, np.full(500, 2e-6), np.full(500, 3e-6)])
    np.savetxt(f, np.stack([t, np.zeros_like(t)], axis=1), delimiter=",")
    with pytest.raises(InputError, match="not uniformly sampled"):
        read_waveform(f)


def test_tof_counts_from_the_time_origin(rng):
    """A record starting 2 ms after the emission: the echo's TOF includes those 2 ms."""
    from forkpilot.sonar.signal import EchoArrival, synthesize_sweep

    sig = default_config().signal.model_copy(update={"emitter_slots": (0,), "emitter_delays_s": (0.0,), "codes": (default_config().signal.codes[0],)})
    x = synthesize_sweep([EchoArrival(0, 0.006, 1.0)], 1, 0.02, rng, sig, noise_rms=0.01, ringing=False)[0]
    doc = find_echoes(Waveform(x.astype(float), sig.fs_hz, 0.002), recording_config(sig.fs_hz, sig.carrier_hz, "barker13"))
    assert [e["tof_s"] for e in doc["echoes"]] == pytest.approx([0.008], abs=1e-7)
