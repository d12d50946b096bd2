"""Signal model of the ultrasonic module (paper §5, low level) and the geometry of its transducers.

Emission: a 13-chip binary code, BPSK on the carrier (``cycles_per_bit`` carrier cycles per chip),
through the transducer's resonance once at emission and once at reception, modelled as a
second-order band-pass ``H(f) = 1 / (1 + jQ (f/fc − fc/f))`` applied ``bandpass_passes`` times. The
received echo of a reflector is that template scaled to its peak envelope ``amplitude`` and delayed
by its time of flight with exact (band-limited) fractional delay, done in the frequency domain.

Interpretation (sensor layout, Figure 10 and Ureña et al. 1998): the four transducers R1..R4 of a
sensor lie on its lateral axis at equal spacing d, R1 leftmost: lateral offsets +1.5d, +0.5d, −0.5d,
−1.5d (left positive), all facing the sensor's yaw. R1 and R2 are close enough to see the same zone
and their midpoint is point **A** (+d); R3, R4 and their midpoint **B** (−d) likewise.

Interpretation (emitters and codes): the outer transducers R1 and R4 emit (``emitter_slots``) and all
four receive. A wall and an edge can only be told apart from the crossed paths of two emitters
(R1→reflector→R4 against the two direct paths), so both emit in the same sweep and must carry
different codes: R1 of even sensors carries the paper's Barker-13, the others 13-chip codes of
peak sidelobe 2 whose cross-correlation with every other code of the set is <= 5/13
(``codes`` in ``sonar.yaml``). Emitter slot i of sensor s uses code ``(n_slots·s + i) mod n_codes``,
so adjacent sensors never share a code and sensors two apart (60° apart, beams ±15°) reuse one.
Emitter slot i fires ``emitter_delays_s[i]`` after the sweep starts (R4 0.8 ms after R1): the two
echoes of one reflector at a receiver differ by at most b·sin α in path, so with the stagger they
never overlap and each is measured free of the other code's leakage. ``EchoArrival.tof_s`` is
always counted from the arrival's own emitter firing; the synthesiser adds the delay.

Interpretation (ringing): each emitter's channel sees its own drive (the code at
``ringing_amplitude``) followed by the transducer's exponentially decaying ringing at the carrier;
the other three transducers of the sensor see ``ringing_coupling`` of it. ``clip_level`` models ADC
saturation. The blind zone of the receiver follows from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np

from forkpilot.errors import InputError
from forkpilot.sonar.config import SonarSignalConfig

#: lateral offsets of R1..R4 along a sensor's left-pointing axis, in units of the spacing d
SLOT_OFFSETS_D = (1.5, 0.5, -0.5, -1.5)
#: lateral offsets of the points A (R1-R2) and B (R3-R4), in units of d
POINT_OFFSETS_D = {"A": 1.0, "B": -1.0}
TRANSDUCERS_PER_SENSOR = 4


@dataclass(frozen=True)
class EchoArrival:
    """One echo to synthesise on one channel."""

    channel: int  # receiving channel, 4*sensor + transducer
    tof_s: float  # time of flight from emission (the start of the code reaches the receiver)
    amplitude: float  # peak envelope of the received echo (linear, arbitrary units)
    emitter: int = -1  # emitting channel (selects its code/carrier for crosstalk); -1 = own sensor's R1


def speed_of_sound_mps(temperature_c: float) -> float:
    """Speed of sound in dry air [m/s]: c = 331.3 · sqrt(1 + T/273.15) (ideal gas, T in °C)."""
    t = float(temperature_c)
    if not math.isfinite(t) or t < -60.0 or t > 90.0:
        raise InputError(f"air temperature {temperature_c} °C is out of range (allowed -60..90 °C)")
    return 331.3 * math.sqrt(1.0 + t / 273.15)


# ---------------------------------------------------------------- geometry


def transducer_poses(spec=None) -> np.ndarray:
    """Pose of every transducer in the truck frame: float64 (n_sensors·4, 3) rows [x_m, y_m, yaw_rad],
    channel order 4·sensor + slot. ``spec`` is a vehicle spec (default: the paper's truck)."""
    if spec is None:
        from forkpilot.vehicle.spec import default_spec

        spec = default_spec()
    sonar = spec.sensors.sonar
    d = sonar.transducer_spacing_m
    out = np.empty((len(sonar.mounts) * TRANSDUCERS_PER_SENSOR, 3))
    for s, m in enumerate(sonar.mounts):
        lat = np.array([-math.sin(m.yaw_rad), math.cos(m.yaw_rad)])
        for k, off in enumerate(SLOT_OFFSETS_D):
            out[4 * s + k, :2] = (m.x_m, m.y_m) + off * d * lat
            out[4 * s + k, 2] = m.yaw_rad
    return out


def point_poses(spec=None) -> np.ndarray:
    """Poses of the points A and B of every sensor, truck frame: (n_sensors, 2, 3) [x_m, y_m, yaw_rad]."""
    if spec is None:
        from forkpilot.vehicle.spec import default_spec

        spec = default_spec()
    sonar = spec.sensors.sonar
    d = sonar.transducer_spacing_m
    out = np.empty((len(sonar.mounts), 2, 3))
    for s, m in enumerate(sonar.mounts):
        lat = np.array([-math.sin(m.yaw_rad), math.cos(m.yaw_rad)])
        for j, key in enumerate(("A", "B")):
            out[s, j, :2] = (m.x_m, m.y_m) + POINT_OFFSETS_D[key] * d * lat
            out[s, j, 2] = m.yaw_rad
    return out


def emitter_channels(n_channels: int, config: SonarSignalConfig | None = None) -> tuple[int, ...]:
    """Channels that emit in a sweep (the ``emitter_slots`` of every sensor)."""
    cfg = config or SonarSignalConfig.default()
    return tuple(c for c in range(n_channels) if c % TRANSDUCERS_PER_SENSOR in cfg.emitter_slots)


def code_index(emitter: int, config: SonarSignalConfig | None = None) -> int:
    """Index in ``config.codes`` of the code that emitter channel ``emitter`` sends."""
    cfg = config or SonarSignalConfig.default()
    s, k = divmod(int(emitter), TRANSDUCERS_PER_SENSOR)
    if k not in cfg.emitter_slots:
        raise ValueError(f"channel {emitter} (slot R{k + 1}) is not an emitter (emitter slots {cfg.emitter_slots})")
    return (len(cfg.emitter_slots) * s + cfg.emitter_slots.index(k)) % len(cfg.codes)


def emitter_delay_s(emitter: int, config: SonarSignalConfig | None = None) -> float:
    """When emitter channel ``emitter`` fires, after the start of the sweep [s]."""
    cfg = config or SonarSignalConfig.default()
    k = int(emitter) % TRANSDUCERS_PER_SENSOR
    if k not in cfg.emitter_slots:
        raise ValueError(f"channel {emitter} (slot R{k + 1}) is not an emitter (emitter slots {cfg.emitter_slots})")
    return float(cfg.emitter_delays_s[cfg.emitter_slots.index(k)])


def code_delays_s(config: SonarSignalConfig | None = None, n_channels: int = 64) -> dict[int, float]:
    """Firing delay [s] of the emitters that send each code (codes nobody sends: 0)."""
    cfg = config or SonarSignalConfig.default()
    out: dict[int, float] = {}
    for e in emitter_channels(n_channels, cfg):
        out.setdefault(code_index(e, cfg), emitter_delay_s(e, cfg))
    return {c: out.get(c, 0.0) for c in range(len(cfg.codes))}


def own_emitter(channel: int, config: SonarSignalConfig | None = None) -> int:
    """The default emitter of a receiving channel: the first emitter slot of its own sensor."""
    cfg = config or SonarSignalConfig.default()
    return (channel // TRANSDUCERS_PER_SENSOR) * TRANSDUCERS_PER_SENSOR + cfg.emitter_slots[0]


# ---------------------------------------------------------------- waveforms


def code_chips(code: str) -> np.ndarray:
    return np.array([1.0 if ch == "+" else -1.0 for ch in code])


def code_duration_s(code: str, config: SonarSignalConfig) -> float:
    return len(code) * config.cycles_per_bit / config.carrier_hz


def drive_waveform(code: str, config: SonarSignalConfig) -> np.ndarray:
    """The emitted BPSK code sampled at fs (before the transducer), float64."""
    fs, fc = config.fs_hz, config.carrier_hz
    n = int(math.ceil(code_duration_s(code, config) * fs))
    t = np.arange(n) / fs
    chip = np.minimum((t * fc / config.cycles_per_bit).astype(int), len(code) - 1)
    return code_chips(code)[chip] * np.sin(2.0 * np.pi * fc * t)


def bandpass_response(freqs_hz: np.ndarray, config: SonarSignalConfig) -> np.ndarray:
    """Complex response of the transducer chain (``bandpass_passes`` resonators) at ``freqs_hz``."""
    f = np.asarray(freqs_hz, dtype=float)
    fc, q = config.carrier_hz, config.bandpass_q
    with np.errstate(divide="ignore", invalid="ignore"):
        h = 1.0 / (1.0 + 1j * q * (f / fc - fc / f))
    h = np.where(f > 0, h, 0.0)
    return h**config.bandpass_passes


def analytic_envelope(x: np.ndarray) -> np.ndarray:
    """|analytic signal| along the last axis (FFT Hilbert transform)."""
    n = x.shape[-1]
    spec = np.fft.fft(x, axis=-1)
    h = np.zeros(n)
    h[0] = 1.0
    if n % 2 == 0:
        h[n // 2] = 1.0
        h[1 : n // 2] = 2.0
    else:
        h[1 : (n + 1) // 2] = 2.0
    return np.abs(np.fft.ifft(spec * h, axis=-1))


def _tail_s(config: SonarSignalConfig) -> float:
    # a resonator's envelope decays with τ = Q/(π fc); cascaded passes lengthen it
    tau = config.bandpass_q / (math.pi * config.carrier_hz)
    return 14.0 * tau * max(1, config.bandpass_passes)


@lru_cache(maxsize=64)
def _template_cached(code: str, config: SonarSignalConfig) -> np.ndarray:
    drive = drive_waveform(code, config)
    n = len(drive) + int(math.ceil(_tail_s(config) * config.fs_hz))
    nfft = 1 << int(math.ceil(math.log2(4 * n)))
    spec = np.fft.rfft(drive, nfft) * bandpass_response(np.fft.rfftfreq(nfft, 1.0 / config.fs_hz), config)
    x = np.fft.irfft(spec, nfft)[:n]
    env = analytic_envelope(np.concatenate([x, np.zeros(n)]))[:n]
    peak = float(env.max())
    if peak <= 0:
        raise ValueError("the transducer band-pass removes the whole code (check carrier_hz and bandpass_q)")
    keep = int(np.nonzero(env > 1e-4 * peak)[0][-1]) + 1
    out = x[:keep] / peak
    out.setflags(write=False)
    return out


def echo_template(code: str | int = 0, config: SonarSignalConfig | None = None) -> np.ndarray:
    """The received echo shape of a code at unit peak envelope, starting at its time of flight
    (sample 0 = arrival of the code's first chip). ``code`` is a code string or an index in
    ``config.codes``. Read-only float64 array."""
    cfg = config or SonarSignalConfig.default()
    c = cfg.codes[code] if isinstance(code, (int, np.integer)) else code
    return _template_cached(c, cfg)


def post_filter_snr_db(amplitude: float, noise_rms: float, code: str | int = 0, config: SonarSignalConfig | None = None) -> float:
    """SNR [dB] at the matched filter's output peak for an echo of peak envelope ``amplitude`` in
    white noise of ``noise_rms``: (a·‖s‖/σ)² with s the unit-peak template (the filter gain ‖s‖²
    on the echo over the noise gain ‖s‖)."""
    s = echo_template(code, config)
    return 20.0 * math.log10(amplitude * float(np.linalg.norm(s)) / noise_rms)


def noise_rms_for_snr(snr_db: float, amplitude: float, code: str | int = 0, config: SonarSignalConfig | None = None) -> float:
    """Inverse of :func:`post_filter_snr_db`: the white-noise rms giving ``snr_db`` after the filter."""
    s = echo_template(code, config)
    return amplitude * float(np.linalg.norm(s)) / 10.0 ** (snr_db / 20.0)


def _ringing(n: int, config: SonarSignalConfig, code: str, delay_s: float) -> np.ndarray:
    drive = drive_waveform(code, config)
    k0 = int(round(delay_s * config.fs_hz))
    if k0 >= n:
        return np.zeros(n)
    out = np.zeros(n)
    out[k0:] = _ringing_from_zero(n - k0, config, drive)
    return out


def _ringing_from_zero(n: int, config: SonarSignalConfig, drive: np.ndarray) -> np.ndarray:
    t = np.arange(n) / config.fs_hz
    t_end = len(drive) / config.fs_hz
    out = np.sin(2.0 * np.pi * config.carrier_hz * t) * np.exp(-np.maximum(t - t_end, 0.0) / config.ringing_decay_s)
    m = min(n, len(drive))
    out[:m] = drive[:m]
    return config.ringing_amplitude * out


def synthesize_sweep(
    arrivals: Sequence[EchoArrival],
    n_channels: int,
    duration_s: float,
    rng: np.random.Generator,
    config: SonarSignalConfig | None = None,
    noise_rms: float | None = None,
    ringing: bool = True,
) -> np.ndarray:
    """The received waveforms of one sweep, float32 (n_channels, n_samples), sample 0 = emission.

    Each arrival adds its emitter's echo template (code chosen by :func:`code_index`; ``emitter=-1``
    means the receiving sensor's first emitter) at peak envelope ``amplitude`` delayed by ``tof_s``
    (fractional, band-limited). Adds the emitters' ringing when ``ringing``, white Gaussian noise of
    ``noise_rms`` (default ``config.noise_rms``) from ``rng``, then clips at ``config.clip_level``.
    Arrivals beyond the record are dropped (their tails are cut at the end, never wrapped)."""
    cfg = config or SonarSignalConfig.default()
    if n_channels < 1:
        raise ValueError(f"n_channels must be >= 1, got {n_channels}")
    n = int(round(duration_s * cfg.fs_hz))
    if n < 1:
        raise ValueError(f"duration_s = {duration_s} gives no samples at fs = {cfg.fs_hz} Hz")
    sigma = cfg.noise_rms if noise_rms is None else float(noise_rms)
    out = np.zeros((n_channels, n))

    by_channel: dict[int, list[EchoArrival]] = {}
    for a in arrivals:
        if not 0 <= a.channel < n_channels:
            raise ValueError(f"arrival on channel {a.channel} but the sweep has {n_channels} channels")
        if not (math.isfinite(a.tof_s) and math.isfinite(a.amplitude)):
            raise ValueError(f"arrival with non-finite tof or amplitude: {a}")
        if 0.0 <= a.tof_s and a.tof_s + (emitter_delay_s(own_emitter(a.channel, cfg) if a.emitter < 0 else a.emitter, cfg)) < duration_s and a.amplitude != 0.0:
            by_channel.setdefault(a.channel, []).append(a)

    if by_channel:
        tmpl_len = max(len(echo_template(i, cfg)) for i in range(len(cfg.codes)))
        nfft = 1 << int(math.ceil(math.log2(n + tmpl_len + 1)))
        freqs = np.fft.rfftfreq(nfft, 1.0 / cfg.fs_hz)
        spectra = [np.fft.rfft(echo_template(i, cfg), nfft) for i in range(len(cfg.codes))]
        for ch, arr in by_channel.items():
            acc = np.zeros(len(freqs), dtype=complex)
            for a in arr:
                em = own_emitter(ch, cfg) if a.emitter < 0 else a.emitter
                t_arr = a.tof_s + emitter_delay_s(em, cfg)
                acc += a.amplitude * spectra[code_index(em, cfg)] * np.exp(-2j * np.pi * freqs * t_arr)
            out[ch] = np.fft.irfft(acc, nfft)[:n]

    if ringing and cfg.ringing_amplitude > 0:
        rings = {e: _ringing(n, cfg, cfg.codes[code_index(e, cfg)], emitter_delay_s(e, cfg)) for e in emitter_channels(n_channels, cfg)}
        for ch in range(n_channels):
            for e, ring in rings.items():
                if e // TRANSDUCERS_PER_SENSOR == ch // TRANSDUCERS_PER_SENSOR:
                    out[ch] += (1.0 if e == ch else cfg.ringing_coupling) * ring
    if sigma > 0:
        out += rng.normal(0.0, sigma, size=out.shape)
    if cfg.clip_level is not None:
        np.clip(out, -cfg.clip_level, cfg.clip_level, out=out)
    return out.astype(np.float32)
