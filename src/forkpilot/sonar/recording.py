"""Real (recorded) single-transducer waveforms: reading them and finding their echoes.

Accepted files: CSV with a time column in seconds and a sample column (a header row allowed; extra
columns refused), a single-column CSV or ``.npy`` with ``--fs``. Captures come in ADC counts with a
DC offset, with saturated ringing right after the emission and with uncoded bursts of other sensors
at other carriers: the band-limited matched filter ignores DC and out-of-band energy, the blind
zone covers the ringing, amplitudes stay in the file's units.

Interpretation: times of flight are counted from t = 0 of the time column (the emission instant in
the usual capture set-up; a ``.npy`` file starts at t = 0) and ranges assume the monostatic path,
r = c·tof/2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from forkpilot.errors import InputError
from forkpilot.sonar.config import SonarConfig, default_config


@dataclass(frozen=True)
class Waveform:
    samples: np.ndarray  # float64 (n,)
    fs_hz: float
    t0_s: float  # time of the first sample from the emission


def read_waveform(path: str | Path, fs_hz: float | None = None) -> Waveform:
    """Read a recorded waveform; raises :class:`InputError` with one line on any problem."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    if fs_hz is not None and (not math.isfinite(fs_hz) or fs_hz <= 0):
        raise InputError(f"--fs must be a positive sampling rate in Hz, got {fs_hz}")
    if p.suffix.lower() == ".npy":
        try:
            a = np.load(p, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise InputError(f"{p}: not a readable .npy array ({exc})") from None
        if a.ndim != 1 or a.size == 0:
            raise InputError(f"{p}: expected a non-empty 1-D array of samples, got shape {a.shape}")
        if not np.issubdtype(a.dtype, np.number):
            raise InputError(f"{p}: samples must be numeric, got dtype {a.dtype}")
        if fs_hz is None:
            raise InputError(f"{p}: a .npy file has no time column; pass --fs HZ")
        return Waveform(a.astype(float), float(fs_hz), 0.0)
    return _read_csv(p, fs_hz)


def _read_csv(p: Path, fs_hz: float | None) -> Waveform:
    try:
        text = p.read_text(errors="strict")
    except (UnicodeDecodeError, OSError) as exc:
        raise InputError(f"{p}: not a text CSV file ({exc.__class__.__name__})") from None
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = [x.strip() for x in line.replace(";", ",").replace("\t", ",").split(",") if x.strip() != ""]
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            if not rows and n <= 2:
                continue  # a header row
            raise InputError(f"{p}: line {n} is not numeric: {line[:60]!r}") from None
    if not rows:
        raise InputError(f"{p}: no samples (empty file or header only)")
    widths = {len(r) for r in rows}
    if len(widths) != 1 or widths.pop() not in (1, 2):
        raise InputError(f"{p}: expected 2 columns (time in s, sample) or 1 column with --fs, got rows of {sorted({len(r) for r in rows})} columns")
    a = np.array(rows, dtype=float)
    if a.shape[1] == 1:
        if fs_hz is None:
            raise InputError(f"{p}: a single-column CSV has no time column; pass --fs HZ")
        return Waveform(a[:, 0], float(fs_hz), 0.0)
    t, x = a[:, 0], a[:, 1]
    if x.size < 2:
        raise InputError(f"{p}: only {x.size} sample")
    if not np.isfinite(t).all():
        raise InputError(f"{p}: the time column holds NaN or infinite values")
    dt = np.diff(t)
    step = float(np.median(dt))
    if step <= 0 or np.any(dt <= 0):
        raise InputError(f"{p}: the time column must increase strictly")
    if np.abs(dt - step).max() > 0.01 * step:
        raise InputError(f"{p}: the time column is not uniformly sampled (steps {dt.min():.3g}..{dt.max():.3g} s)")
    fs_file = 1.0 / step
    if fs_hz is not None and abs(fs_hz - fs_file) > 0.01 * fs_file:
        raise InputError(f"{p}: --fs {fs_hz:g} Hz disagrees with the time column ({fs_file:.6g} Hz): wrong sampling rate")
    return Waveform(x, fs_file, float(t[0]))


def recording_config(fs_hz: float, carrier_hz: float, code: str, base: SonarConfig | None = None) -> SonarConfig:
    """The sonar config for one recorded transducer: ``code`` is ``barker13`` or ``burst:N``."""
    cfg = base or default_config()
    if code == "barker13":
        codes, cpb = (cfg.signal.codes[0],), cfg.signal.cycles_per_bit
    elif code.startswith("burst:"):
        try:
            n = int(code.split(":", 1)[1])
        except ValueError:
            raise InputError(f"--code burst:N needs an integer number of cycles, got {code!r}") from None
        if not 1 <= n <= 64:
            raise InputError(f"--code burst:N needs 1 <= N <= 64 cycles, got {n}")
        codes, cpb = ("+",), n
    else:
        raise InputError(f"--code must be barker13 or burst:N, got {code!r}")
    if not math.isfinite(carrier_hz) or carrier_hz <= 0:
        raise InputError(f"--carrier must be a positive frequency in Hz, got {carrier_hz}")
    if fs_hz < 2.5 * carrier_hz:
        raise InputError(f"sampling rate {fs_hz:g} Hz is too low for a {carrier_hz:g} Hz carrier (needs >= 2.5 × carrier): wrong --fs or --carrier")
    if fs_hz > 10e6:
        raise InputError(f"sampling rate {fs_hz:g} Hz is above the supported 10 MHz")
    sig = cfg.signal.model_copy(update={"fs_hz": float(fs_hz), "carrier_hz": float(carrier_hz), "codes": codes, "cycles_per_bit": cpb, "emitter_slots": (0,), "emitter_delays_s": (0.0,)})
    return cfg.model_copy(update={"signal": sig})


def find_echoes(wave: Waveform, cfg: SonarConfig, temperature_c: float = 20.0) -> dict:
    """The echoes of one recorded transducer, nearest first, as the CLI's JSON document."""
    from forkpilot.sonar.echoes import EchoProcessor
    from forkpilot.sonar.signal import echo_template, speed_of_sound_mps

    c = speed_of_sound_mps(temperature_c)
    out = {"echoes": [], "fs_hz": float(wave.fs_hz), "reason": None}
    x = wave.samples
    if not np.isfinite(x).all():
        bad = int((~np.isfinite(x)).sum())
        out["reason"] = f"{bad} NaN or infinite samples in the record: no echo measured"
        return out
    tmpl = len(echo_template(0, cfg.signal))
    if x.size < 2 * tmpl:
        out["reason"] = f"record of {x.size} samples is shorter than two code lengths ({2 * tmpl} samples)"
        return out
    if float(np.ptp(x)) == 0.0:
        out["reason"] = "constant signal: no echo"
        return out
    proc = EchoProcessor(cfg.signal, cfg.processing, int(x.size))
    det = proc.process(x[None, :].astype(np.float64))
    order = np.argsort(det.tof_s)
    for i in order:
        tof = float(det.tof_s[i] + wave.t0_s)
        if tof <= 0:
            continue
        out["echoes"].append({"tof_s": tof, "range_m": 0.5 * c * tof, "amplitude": float(det.amplitude[i])})
    if not out["echoes"]:
        blind = float(det.blind_s[0])
        out["reason"] = "no echo above the detection threshold" + (f" after the blind zone ({blind * 1e3:.2f} ms of ringing)" if blind > 0 else "")
    return out


def synth_recording(ranges_m: list[float], snr_db: float, fs_hz: float, carrier_hz: float, code: str, rng: np.random.Generator, duration_s: float = 0.03, temperature_c: float = 20.0, dc: float = 0.0, counts_per_unit: float = 1.0, clip: float | None = None, interferer_hz: float | None = None, ringing: bool = True) -> tuple[np.ndarray, SonarConfig]:
    """A synthetic capture of one transducer with echoes at ``ranges_m`` (unit amplitude, each at
    ``snr_db`` after the filter), optional DC offset, ADC scaling, clipping and an uncoded 8-cycle
    interfering burst at ``interferer_hz`` every 7 ms."""
    from forkpilot.sonar.signal import EchoArrival, noise_rms_for_snr, speed_of_sound_mps, synthesize_sweep

    cfg = recording_config(fs_hz, carrier_hz, code)
    c = speed_of_sound_mps(temperature_c)
    sig = cfg.signal.model_copy(update={"clip_level": None})
    sigma = noise_rms_for_snr(snr_db, 1.0, 0, sig)
    arr = [EchoArrival(0, 2 * r / c, 1.0) for r in ranges_m]
    x = synthesize_sweep(arr, 1, duration_s, rng, sig, noise_rms=sigma, ringing=ringing)[0].astype(float)
    if interferer_hz:
        n = x.size
        t = np.arange(n) / fs_hz
        burst = np.zeros(n)
        period = int(0.007 * fs_hz)
        length = int(8 / interferer_hz * fs_hz)
        for k0 in range(int(0.0031 * fs_hz), n - length, period):
            burst[k0 : k0 + length] = np.sin(2 * np.pi * interferer_hz * t[k0 : k0 + length])
        x = x + 2.0 * burst
    x = x * counts_per_unit + dc
    if clip is not None:
        x = np.clip(x, dc - clip, dc + clip)
    return x, cfg
