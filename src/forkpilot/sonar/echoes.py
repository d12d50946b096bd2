"""Echo processing of a sweep (the FPGA's job, paper §5 low level).

One real FFT per channel gives everything: the band around the carrier is cut out of the spectrum,
multiplied by the conjugate spectrum of each code's echo template and inverse-transformed at a
reduced length, which yields the *complex baseband* output of every matched filter (envelope and
carrier phase) already decimated, in one pass. Out-of-band interference never enters and a DC
offset is removed in the spectrum. All the codes of the sweep form a filter bank, so that the
echoes of other emitters can be told from ours.

Detection, per transducer and code: local maxima above an absolute SNR floor (robust median noise
estimate) and a smallest-of cell-averaging CFAR (leading and lagging reference windows beyond
guard cells); after the blind zone (ringing / saturation after the emissions: until the filter
outputs fall back to within 12 dB of the noise) and a minimum time of flight; the strongest
within ``min_separation_s``; not *explained* by a stronger echo nearby — an echo of code j answers in filter i, δ lags away, with a
known fraction profile[j, i, δ] of its amplitude (range sidelobes for i = j, cross-code leakage
otherwise, precomputed from the templates), so a peak within ``leakage_margin`` × that plus
``leakage_noise_sigmas`` noise sigmas is that echo's, not a new one; and pulse-compressed (the
envelope two chips away at most the code's own autocorrelation there plus ``compression_margin``:
an uncoded burst at another carrier fails this). The first ``max_echoes`` are kept.

Sub-sample time of flight: the envelope peak (parabolic fit) places the echo within a fraction of a
carrier cycle; the carrier phase of the matched filter output then refines it. For a known echo
shape in white noise the filter output is y(τ) = a·Σ|S(f)|² e^{j2πf(τ − tof)}, whose phase vanishes
at τ = tof and grows as 2π f̄ (τ − tof) around it (f̄ the centroid frequency of |S|²), so
tof = τ − arg y(τ) / (2π f̄), iterated twice on y interpolated exactly (windowed sinc on the
oversampled baseband). Interpretation: a refinement that moves the estimate by more than half a
carrier cycle from the envelope peak is refused and the envelope estimate kept (real transducers
whose phase response differs from the model then degrade to envelope precision instead of jumping
by a cycle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.fft as sfft

from forkpilot.sonar.config import ProcessingConfig, SonarSignalConfig
from forkpilot.sonar.signal import analytic_envelope, code_delays_s, echo_template

_INTERP_HALF = 10  # windowed-sinc half length on the baseband (oversampled ~3x: error < 1e-4)


@dataclass(frozen=True)
class DetectedEchoes:
    """Echoes of one sweep, as parallel arrays sorted by (channel, code, tof)."""

    channel: np.ndarray  # int
    code: np.ndarray  # int, index in the signal config's codes
    tof_s: np.ndarray  # float64 [s] from the firing of the code's emitter to the arrival of the code's start
    amplitude: np.ndarray  # float64 peak envelope estimate (input units)
    snr_db: np.ndarray  # float64 post-filter SNR estimate
    blind_s: np.ndarray  # float64 (n_channels,) end of the blind zone of each channel [s]
    reasons: tuple[str, ...] = ()  # why channels were dropped (non-finite samples, ...)

    def __len__(self) -> int:
        return int(self.tof_s.shape[0])

    def select(self, channel: int, code: int | None = None) -> np.ndarray:
        m = self.channel == channel
        if code is not None:
            m &= self.code == code
        return np.nonzero(m)[0]


class EchoProcessor:
    """Matched-filter bank for sweeps of a fixed length. Build once, call :meth:`process` per sweep."""

    def __init__(self, signal: SonarSignalConfig, processing: ProcessingConfig, n_samples: int, codes: tuple[int, ...] | None = None):
        if n_samples < 16:
            raise ValueError(f"a sweep needs at least 16 samples, got {n_samples}")
        self.signal = signal
        self.processing = processing
        self.n_samples = int(n_samples)
        self.codes = tuple(range(len(signal.codes))) if codes is None else tuple(codes)
        fs, fc = signal.fs_hz, signal.carrier_hz
        templates = [echo_template(c, signal) for c in self.codes]
        self.template_len = max(len(t) for t in templates)
        # circular correlation wraps only at lags whose template runs past the record's end, and
        # those lags are never searched (last_lag), so the FFT needs no padding
        self.nfft = sfft.next_fast_len(self.n_samples, real=True)
        # band kept around the carrier: ±fc/2 (the chip rate at 2 cycles/bit; the transducer pair
        # passes < 1% of the power beyond), never past DC or fs/2
        half_hz = min(0.5 * fc, 0.98 * (fs / 2 - fc))
        k_lo = max(1, int(math.floor((fc - half_hz) * self.nfft / fs)))
        k_hi = min(self.nfft // 2, int(math.ceil((fc + half_hz) * self.nfft / fs)))
        self.m = sfft.next_fast_len(k_hi - k_lo + 1)
        k_hi = min(self.nfft // 2 + 1, k_lo + self.m)
        self.k0 = k_lo
        self.n_bins = k_hi - k_lo
        self.dt_s = self.nfft / (self.m * fs)  # decimated sample period
        spectra = np.stack([sfft.rfft(t, self.nfft)[k_lo:k_hi] for t in templates])
        energy = np.array([float(t @ t) for t in templates])
        self.conj_spec = np.conj(spectra).astype(np.complex64)
        self.energy = energy
        freqs = (k_lo + np.arange(self.n_bins)) * fs / self.nfft
        w = np.abs(spectra) ** 2
        self.f_centroid = (w @ freqs) / w.sum(axis=1)  # per code
        # baseband re-centred on the carrier bin before interpolation, so the echo's energy sits in
        # the middle of the decimated band (oversampled ~3x) where a short sinc kernel is exact
        self.kc = int(round(fc * self.nfft / fs))
        self.f_shift = self.kc * fs / self.nfft
        # analytic output scale: y = (2/nfft) Σ_{k>0} X S* e^{...}; ifft divides by m
        self.scale = 2.0 * self.m / self.nfft
        self.guard = int(math.ceil(processing.cfar_guard_s / self.dt_s))
        self.window = max(1, int(math.ceil(processing.cfar_window_s / self.dt_s)))
        self.sep = max(1, int(round(processing.min_separation_s / self.dt_s)))
        self.sidelobe_span = int(math.ceil(self.template_len / fs / self.dt_s))
        delays = code_delays_s(signal)
        self.delay_s = np.array([delays.get(c, 0.0) for c in self.codes])  # firing delay of each code's emitter
        # the emissions (every emitter's drive) end here; ringing is looked for after that
        self.drive_len = int(math.ceil((len(signal.codes[0]) * signal.cycles_per_bit / fc + float(self.delay_s.max())) / self.dt_s))
        self.margin = int(math.ceil(processing.blind_margin_s / self.dt_s))
        self.n_out = int(math.ceil(self.n_samples / (self.dt_s * fs)))
        # spectrum of the all-ones record of n samples on the band bins (the DC offset's footprint)
        kb = np.arange(k_lo, k_lo + self.n_bins)
        w = np.exp(-2j * np.pi * kb / self.nfft)
        self.rect_band = ((1 - w**self.n_samples) / (1 - w)).astype(np.complex64)
        self.profile = self._explain_profile(spectra)
        self.last_lag = int((self.n_samples - self.template_len) / (self.dt_s * fs))
        # pulse compression: envelope of each code's autocorrelation at ±side lags (2 chips) relative
        # to its peak; a coded echo shows that narrow peak, an uncoded burst of another carrier not
        chip_s = signal.cycles_per_bit / fc
        self.side = max(1, int(round(2.0 * chip_s / self.dt_s)))
        auto = []
        for t in templates:
            env = _envelope(np.correlate(np.concatenate([t, np.zeros(len(t))]), t, "full"))
            k0 = int(np.argmax(env))
            lag = int(round(self.side * self.dt_s * fs))
            auto.append(0.5 * (env[k0 - lag] + env[k0 + lag]) / env[k0])
        self.side_ratio = np.array(auto)

    def _explain_profile(self, spectra: np.ndarray) -> np.ndarray:
        """profile[j, i, span + δ]: envelope of filter i at δ decimated lags from the peak of a unit
        echo of code j, relative to filter j's peak (the worst of four sub-sample positions). For
        i = j it is the code's range sidelobes (the main lobe, |δ| < min_separation, left out)."""
        span, n_c = self.sidelobe_span, len(self.codes)
        out = np.zeros((n_c, n_c, 2 * span + 1))
        fs = self.signal.fs_hz
        freqs = (self.k0 + np.arange(self.n_bins)) * fs / self.nfft
        mid = self.m // 2  # the transforms are circular over m lags
        for frac in (0.0, 0.25, 0.5, 0.75):
            t0 = (mid + frac) * self.dt_s
            for j in range(n_c):
                x = spectra[j] * np.exp(-2j * np.pi * freqs * t0)
                y = np.abs(sfft.ifft(x[None, :] * np.conj(spectra), self.m, axis=-1))
                mj = int(np.argmax(y[j]))
                seg = y[:, mj - span : mj + span + 1] / y[j, mj]
                out[j] = np.maximum(out[j], seg)
        for i in range(n_c):
            out[i, i, span - self.sep + 1 : span + self.sep] = 0.0
        return out

    # ------------------------------------------------------------ filter bank

    def spectra(self, x: np.ndarray) -> np.ndarray:
        """Band of the real FFT of every channel with its mean removed: complex64 (channels,
        n_bins). A DC offset (ADC counts) would otherwise leave, through the record's edges, the
        spectrum of a rectangle in the band; it is subtracted there (mean = DC bin / n), which
        costs no pass over the samples. A channel with NaN or inf samples is non-finite in every bin."""
        X = sfft.rfft(as_float32(x), self.nfft, axis=-1)
        mean = X[:, :1].real * np.float32(1.0 / self.n_samples)
        return X[:, self.k0 : self.k0 + self.n_bins] - mean * self.rect_band

    def filter_bank(self, band: np.ndarray) -> np.ndarray:
        """Decimated complex baseband matched-filter outputs: complex64 (channels, codes, n_out)."""
        z = band[:, None, :] * self.conj_spec[None, :, :]
        return sfft.ifft(z, None if self.n_bins == self.m else self.m, axis=-1, overwrite_x=True)[..., : self.n_out]

    def filter_rows(self, band: np.ndarray, channels: np.ndarray, codes: np.ndarray) -> np.ndarray:
        """The filter outputs of the (channel, code index) pairs only: complex64 (pairs, n_out), the
        rows :meth:`filter_bank` gives for them."""
        z = band[channels] * self.conj_spec[codes]
        return sfft.ifft(z, None if self.n_bins == self.m else self.m, axis=-1, overwrite_x=True)[..., : self.n_out]

    def _channel_filters(self, band: np.ndarray, chans: np.ndarray, rows: np.ndarray, yr: np.ndarray) -> np.ndarray:
        """Every code's filter output on the channels ``chans``: complex64 (len(chans), codes,
        n), the already computed rows ``yr`` (flat filter indices ``rows``) reused, the rest run."""
        n_codes = len(self.codes)
        pos = np.full(band.shape[0] * n_codes, -1)
        pos[rows] = np.arange(rows.size)
        want = (chans[:, None] * n_codes + np.arange(n_codes)[None, :]).reshape(-1)
        have = pos[want]
        y = np.empty((want.size, yr.shape[1]), dtype=yr.dtype)
        known = have >= 0
        y[known] = yr[have[known]]
        if not known.all():
            miss = want[~known]
            y[~known] = self.filter_rows(band, miss // n_codes, miss % n_codes)
        return y.reshape(chans.size, n_codes, yr.shape[1])

    @lru_cache(maxsize=8)
    def _wanted(self, n_ch: int, codes_per_channel: tuple[tuple[int, ...], ...] | None) -> np.ndarray:
        code_pos = {c: i for i, c in enumerate(self.codes)}
        wanted = np.zeros((n_ch, len(self.codes)), dtype=bool)
        if codes_per_channel is None:
            wanted[:] = True
        else:
            for ch, cs in enumerate(codes_per_channel):
                for c in cs:
                    wanted[ch, code_pos[c]] = True
        wanted.setflags(write=False)
        return wanted

    # ------------------------------------------------------------ blind zone

    def blind_rows(self, ratio: np.ndarray) -> np.ndarray:
        """First decimated lag after the emissions' ringing (and saturation) has decayed into the
        noise, per filter row, from the filter output power over its mean noise power: after the
        drives, the first lag below 12 dB (+ ``blind_margin_s``); 0 when the row shows no ringing
        (nothing 20 dB above the noise during the drives). The filter at lag τ integrates the
        record over [τ, τ + template], so once the ringing is gone from it the output is clean."""
        n = ratio.shape[1]
        head = max(1, min(n, self.drive_len + 2))
        peak0 = ratio[:, :head].max(axis=1)
        below = ratio[:, head:] < 16.0
        first = np.where(below.any(axis=1), head + below.argmax(axis=1) + self.margin, n)
        return np.where(peak0 > 100.0, first, 0).astype(int)

    # ------------------------------------------------------------ detection

    def process(self, x: np.ndarray, min_tof_s: float = 0.0, codes_per_channel: list[tuple[int, ...]] | None = None) -> DetectedEchoes:
        """Detect echoes in ``x`` (channels, n_samples). ``codes_per_channel[ch]`` lists the code
        indices (of the signal config) to report on channel ``ch`` (default: every code of the
        bank); all codes of the bank take part in rejecting other emitters' echoes."""
        x = np.asarray(x)
        if x.ndim == 1:
            x = x[None, :]
        if x.shape[1] != self.n_samples:
            raise ValueError(f"sweep of {x.shape[1]} samples, processor built for {self.n_samples}")
        reasons: list[str] = []
        band = self.spectra(x)
        finite = np.isfinite(band[:, 0])
        if not finite.all():
            bad = np.nonzero(~finite)[0]
            reasons.append(f"channels {bad.tolist()} hold NaN or infinite samples and were dropped")
            band = self.spectra(np.where(finite[:, None], x, 0.0))
        n_ch, n_codes = band.shape[0], len(self.codes)
        wanted = self._wanted(n_ch, None if codes_per_channel is None else tuple(tuple(c) for c in codes_per_channel)) & finite[:, None]
        rows = np.nonzero(wanted.reshape(-1))[0]
        # only the filters we report are run over the whole record; the others of a channel are
        # needed only around its candidates (the leakage test below) and run when there are some
        yr = self.filter_rows(band, rows // n_codes, rows % n_codes)
        n = yr.shape[1]
        pw = yr.real**2 + yr.imag**2

        # robust global noise: the power of complex Gaussian noise is exponential, median = ln2·mean;
        # taken over the later half of the record (echoes sparse, ringing gone), every 5th lag
        noise = _row_median(pw[:, n // 2 :: 5]) / math.log(2.0) + 1e-30
        # blind zone of a channel: the longest of its filters'
        blind = np.zeros(n_ch, dtype=int)
        if rows.size:
            np.maximum.at(blind, rows // n_codes, self.blind_rows(pw / noise[:, None]))
        blind[~finite] = self.n_out
        floor = noise * 0.5 * 10.0 ** (self.processing.min_snr_db / 10.0)
        # blind zone (ringing, saturation) and the minimum time of flight counted from each code's firing
        start = np.maximum(blind[rows // n_codes], np.ceil((min_tof_s + self.delay_s[rows % n_codes]) / self.dt_s).astype(int))
        r_idx, m_idx = peak_candidates(pw, floor, start, self.last_lag)
        if r_idx.size:
            # SO-CFAR at the candidates only: the smaller of the mean powers of the leading and the
            # lagging reference window beyond the guard cells, so that another echo in one window
            # (the other emitter's, 0.8 ms away) does not mask this one
            g, w = self.guard, self.window
            means = []
            for offs_ref in (np.arange(-g - w, -g), np.arange(g + 1, g + 1 + w)):
                pos = m_idx[:, None] + offs_ref[None, :]
                inside = (pos >= 0) & (pos < n)
                ref = np.where(inside, pw[r_idx[:, None], _clamp(pos, 0, n - 1)], 0.0)
                cnt = inside.sum(axis=1)
                means.append(np.where(cnt > w // 4, ref.sum(axis=1) / np.maximum(cnt, 1), np.inf))
            local = np.minimum(means[0], means[1])
            local = np.where(np.isfinite(local), local, noise[r_idx])
            ok = pw[r_idx, m_idx] > self.processing.cfar_factor**2 * local
            r_idx, m_idx = r_idx[ok], m_idx[ok]

        span = self.sidelobe_span
        if r_idx.size:
            # duplicates: a peak must be the strongest of its own filter within ±min_separation
            # (cheap, and it removes most of the sidelobe ripple before the wider tests)
            sep_off = np.arange(-self.sep, self.sep + 1)
            win = _clamp(m_idx[:, None] + sep_off[None, :], 0, n - 1)
            p = pw[r_idx, m_idx]
            keep = p >= pw[r_idx[:, None], win].max(axis=1)
            r_idx, m_idx, p = r_idx[keep], m_idx[keep], p[keep]
        if r_idx.size:
            # every filter's output within ±span (a template length) of each candidate
            ch_c, ci_c = np.divmod(rows[r_idx], n_codes)
            span_off = np.arange(-span, span + 1)
            win = _clamp(m_idx[:, None] + span_off[None, :], 0, n - 1)
            chans, slot = np.unique(ch_c, return_inverse=True)
            y = self._channel_filters(band, chans, rows, yr)
            # explained by a stronger echo nearby: an echo of code j δ lags away answers in our
            # filter with profile[j, ci, δ] of its amplitude (range sidelobes for j = ci, the other
            # emitters' leakage otherwise); a peak that this (× leakage_margin) plus a few noise
            # sigmas explains is not an echo of ours
            amp_near = np.abs(y[slot[:, None, None], np.arange(n_codes)[None, :, None], win[:, None, :]])  # (K, codes, 2span+1)
            prof = self.profile[:, ci_c, ::-1].transpose(1, 0, 2)  # (K, codes, 2span+1): index by m' - m = -δ
            explained = (amp_near * prof).reshape(p.size, -1).max(axis=1) * self.processing.leakage_margin
            sigma = np.sqrt(0.5 * noise[r_idx])
            keep = np.sqrt(p) > explained + self.processing.leakage_noise_sigmas * sigma
            # pulse compression test: the mean envelope at ±2 chips may exceed the code's own
            # autocorrelation there by at most compression_margin (noise, model mismatch)
            sides = 0.5 * (np.sqrt(pw[r_idx, _clamp(m_idx - self.side, 0, n - 1)]) + np.sqrt(pw[r_idx, _clamp(m_idx + self.side, 0, n - 1)]))
            keep &= sides <= (self.side_ratio[ci_c] + self.processing.compression_margin) * np.sqrt(p)
            r_idx, m_idx = r_idx[keep], m_idx[keep]
        # the first max_echoes of each filter (np.nonzero left them sorted by row, then lag)
        start = np.searchsorted(r_idx, r_idx, side="left")
        first = (np.arange(r_idx.size) - start) < self.processing.max_echoes
        sel_r, sel_m = r_idx[first], m_idx[first]
        ch_arr, ci_arr = np.divmod(rows[sel_r], n_codes) if sel_r.size else (np.zeros(0, int), np.zeros(0, int))
        if sel_r.size:
            tof, mag = self._refine(yr, pw, sel_r, sel_m, self.f_centroid[ci_arr])
            tof = tof - self.delay_s[ci_arr]
        else:
            tof, mag = np.zeros(0), np.zeros(0)
        return DetectedEchoes(
            channel=ch_arr.astype(int),
            code=np.array(self.codes, dtype=int)[ci_arr] if sel_r.size else np.zeros(0, int),
            tof_s=tof,
            amplitude=mag * self.scale / self.energy[ci_arr] if sel_r.size else np.zeros(0),
            snr_db=10.0 * np.log10(mag**2 / (0.5 * noise[sel_r])) if sel_r.size else np.zeros(0),
            blind_s=blind * self.dt_s,
            reasons=tuple(reasons),
        )

    # ------------------------------------------------------------ sub-sample time of flight

    def _interp(self, y: np.ndarray, rows: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Band-limited interpolation of the decimated baseband rows ``y[rows]`` at fractional
        indices ``t``, after re-centring the band on the carrier."""
        k = np.arange(-_INTERP_HALF + 1, _INTERP_HALF + 1)
        pos = np.floor(t).astype(int)[:, None] + k[None, :]
        u = t[:, None] - pos
        kern = np.sinc(u) * _kaiser_at(u, _INTERP_HALF)
        n = y.shape[1]
        ok = (pos >= 0) & (pos < n)
        vals = np.where(ok, y[rows[:, None], _clamp(pos, 0, n - 1)], 0.0)
        vals = vals * np.exp(2j * np.pi * (self.k0 - self.kc) * pos / self.m)
        return (vals * kern).sum(axis=1)

    def _refine(self, y: np.ndarray, power: np.ndarray, rows: np.ndarray, idx: np.ndarray, fbar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Times of flight [s] and filter-output magnitudes of the peaks ``(rows, idx)``."""
        n = power.shape[1]
        i = _clamp(idx, 1, n - 2)
        l, c, r = (np.log(power[rows, j] + 1e-30) for j in (i - 1, i, i + 1))
        den = l - 2 * c + r
        frac = np.where(den < 0, 0.5 * (l - r) / np.where(den < 0, den, -1.0), 0.0)
        t_env = i + _clamp(frac, -0.5, 0.5)  # decimated index of the envelope peak
        t = t_env.astype(float)
        for _ in range(2):
            z = self._interp(y, rows, t)
            # undo the band shift: y_true(τ) = z(τ) · e^{j2π f_shift τ}
            phase = np.angle(z) + 2.0 * np.pi * self.f_shift * t * self.dt_s
            phase = (phase + np.pi) % (2.0 * np.pi) - np.pi
            t = t - phase / (2.0 * np.pi * fbar) / self.dt_s
        half_cycle = 0.5 / self.signal.carrier_hz / self.dt_s
        t = np.where(np.abs(t - t_env) <= half_cycle, t, t_env)
        return t * self.dt_s, np.abs(self._interp(y, rows, t))


def peak_candidates(pw: np.ndarray, floor: np.ndarray, start: np.ndarray, last_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """(row, lag) of every local maximum of the power rows ``pw`` (>= the previous lag, > the
    next) above the row's ``floor``, at a lag >= the row's ``start`` and < ``last_lag`` (the
    template must fit inside the record), in row-major order.

    The floor test runs on every lag and leaves a few per cent of them (exponential noise power
    exceeds 5x its mean at e^-5 of the lags); the other tests run on those only, which gives the
    pairs, in the same order, of the same tests on the whole (rows, lags) mask at a third of its
    cost (``tests/sonar/test_echoes.py`` holds the whole-mask form as the reference)."""
    pw = np.ascontiguousarray(pw)
    n = pw.shape[1]
    flat = np.flatnonzero(pw > floor[:, None])
    r_idx, m_idx = np.divmod(flat, n)
    inside = (m_idx >= np.maximum(start.take(r_idx), 1)) & (m_idx <= n - 2) & (m_idx < max(0, last_lag))
    flat, r_idx, m_idx = flat[inside], r_idx[inside], m_idx[inside]
    pf = pw.reshape(-1)
    v = pf.take(flat)
    is_max = (v >= pf.take(flat - 1)) & (v > pf.take(flat + 1))
    return r_idx[is_max], m_idx[is_max]


def as_float32(x: np.ndarray) -> np.ndarray:
    """``x`` as float32 (the array itself when it already is). Sweeps travel as float16, and numpy
    widens float16 one element at a time (~0.6 ms for a 20 × 16000 sweep); OpenCV's SIMD
    conversion gives the same values (every finite and infinite float16 is exact in float32;
    NaNs stay NaN) about 20x faster."""
    a = np.asarray(x)
    if a.dtype == np.float32:
        return a
    if a.dtype == np.float16 and a.ndim == 2 and a.size:
        import cv2

        return cv2.multiply(np.ascontiguousarray(a), 1.0, dtype=cv2.CV_32F)
    return a.astype(np.float32)


def _row_median(x: np.ndarray) -> np.ndarray:
    """np.median(x, axis=-1) of a finite 2-D array, the same values at a third of the cost on a
    40 × 162 sample (numpy's SIMD sort of short rows beats its generic median): the middle
    element of each sorted row, or the mean of the two middle ones, computed as np.median does."""
    n = x.shape[-1]
    k = n // 2
    srt = np.sort(x, axis=-1)
    if n % 2:
        return srt[:, k]
    return (srt[:, k - 1] + srt[:, k]) / x.dtype.type(2)


def _clamp(a, lo, hi):
    # np.clip's Python wrapper costs more than the work on these small index arrays
    return np.minimum(np.maximum(a, lo), hi)


def _envelope(x: np.ndarray) -> np.ndarray:
    return analytic_envelope(np.concatenate([x, np.zeros(len(x))]))[: len(x)]


@lru_cache(maxsize=8)
def _kaiser_table(half: int, beta: float = 8.0, n: int = 4097) -> tuple[np.ndarray, np.ndarray]:
    u = np.linspace(-half, half, n)
    return u, np.i0(beta * np.sqrt(np.clip(1.0 - (u / half) ** 2, 0.0, 1.0))) / np.i0(beta)


def _kaiser_at(u: np.ndarray, half: int) -> np.ndarray:
    grid, vals = _kaiser_table(half)
    return np.interp(u, grid, vals, left=0.0, right=0.0)


@lru_cache(maxsize=16)
def processor_for(signal: SonarSignalConfig, processing: ProcessingConfig, n_samples: int) -> EchoProcessor:
    """A cached processor (the FFT sizes and template spectra are built once per sweep length)."""
    return EchoProcessor(signal, processing, n_samples)
