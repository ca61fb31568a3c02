"""The Welch spectrum of the vibration chain and the spline basis of a window length, both cached.

:func:`spectrum_plan` holds what depends only on the settings and the sample rate (segment, window, fit
range, search band); :func:`spline_basis` adds the window length: the Welch degrees of freedom, the bias
of the mean of a log Welch estimate, the noise-limited knot spacing and the factored normal matrix of
the global quintic fit. Steps 1 and 2 of :mod:`models.features.vibration`.

References
----------
Welch, P. D. (1967). The use of fast Fourier transform for the estimation of power spectra.
IEEE Trans. Audio Electroacoust. 15, 70-73 (overlap and degrees of freedom).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
import scipy.fft
import scipy.signal
from numpy.typing import NDArray
from scipy.linalg import cholesky_banded
from scipy.special import digamma, polygamma

from models.exceptions import ModelInputError
from models.features.spline import DEGREE, design_rows, normal_equations

if TYPE_CHECKING:
    from models.features.vibration import VibrationSettings

#: Variance of a quintic LSQ spline with uniform knots h bins apart, fitted to a Welch-Hann log PSD,
#: is about this times the per-bin variance over h (measured on white noise, h >= 8 bins).
QUINTIC_NOISE_GAIN = 1.9
#: Longest Welch segment [samples] a sample rate may ask for; beyond it the rate is refused before any
#: array is made (a 2**31-point segment alone would take 16 GiB).
MAX_SEGMENT_SAMPLES = 2**31


@dataclass(frozen=True, eq=False)
class SpectrumPlan:
    """Everything about the spectrum that depends only on the settings and the sample rate."""

    nperseg: int
    noverlap: int
    window: NDArray[np.float64]
    df: float
    fit: slice
    x: NDArray[np.float64]
    band: tuple[int, int]  # first and last index into x of the search band
    overlap_correlation: tuple[float, ...]


def segment_lengths(settings: VibrationSettings, fs: float) -> tuple[int, int]:
    """Welch segment length and overlap [samples] at ``fs`` [Hz], computed without making any array."""
    points = fs / settings.frequency_resolution_hz - 1e-9
    if points > MAX_SEGMENT_SAMPLES:
        raise ModelInputError(
            f"sample_rate_hz {fs:g} Hz is too high: a {settings.frequency_resolution_hz:g} Hz resolution "
            f"would need Welch segments of more than {MAX_SEGMENT_SAMPLES} samples"
        )
    nperseg = scipy.fft.next_fast_len(max(1, math.ceil(points)), real=True)
    return nperseg, round(settings.overlap_fraction * nperseg)


def samples_needed(settings: VibrationSettings, fs: float) -> tuple[int, int]:
    """Fewest samples for ``settings.min_segments`` segments at ``fs`` [Hz], and the segment length."""
    nperseg, noverlap = segment_lengths(settings, fs)
    return nperseg + (settings.min_segments - 1) * (nperseg - noverlap), nperseg


@lru_cache(maxsize=32)
def spectrum_plan(settings: VibrationSettings, fs: float) -> SpectrumPlan:
    """The Welch segment, window, fit range and search band for ``settings`` at ``fs`` [Hz]."""
    nperseg, noverlap = segment_lengths(settings, fs)
    try:
        window = np.asarray(scipy.signal.get_window(settings.window, nperseg), dtype=float)
    except ValueError as exc:
        raise ModelInputError(f"unknown window {settings.window!r}: {exc}") from exc
    df = fs / nperseg
    high = settings.band_high_fraction * fs
    if settings.band_high_hz is not None:
        high = min(high, settings.band_high_hz)
    if high - settings.band_low_hz < 20 * df:
        raise ModelInputError(
            f"sample rate {fs} Hz leaves no CRF band: {settings.band_low_hz} Hz to {high:.1f} Hz "
            f"is less than 20 bins of {df:.3f} Hz"
        )
    margin = 10  # bins beyond the band so that the spline's clamped ends stay out of it
    lo = max(1, math.floor(settings.band_low_hz / df) - margin)
    hi = min(nperseg // 2 - 1, math.ceil(high / df) + margin)
    x = np.arange(lo, hi + 1, dtype=np.float64) * df
    band = (int(np.searchsorted(x, settings.band_low_hz)), int(np.searchsorted(x, high, side="right")) - 1)
    step = nperseg - noverlap
    power = float(window @ window)
    corr = tuple(
        float((window[: nperseg - j * step] @ window[j * step :]) / power) ** 2
        for j in range(1, math.ceil(nperseg / step))
    )
    return SpectrumPlan(nperseg, noverlap, window, df, slice(lo, hi + 1), x, band, corr)


@dataclass(frozen=True, eq=False)
class SplineBasis:
    """The global spline of a window length: Welch statistics, knots and the factored normal matrix."""

    log_bias: float
    noise_spacing: float
    knots: NDArray[np.float64]
    rows: NDArray[np.float64]
    first: NDArray[np.intp]
    cholesky: NDArray[np.float64]


@lru_cache(maxsize=32)
def spline_basis(settings: VibrationSettings, fs: float, n_samples: int) -> SplineBasis:
    """The global spline of windows of ``n_samples`` samples at ``fs`` [Hz]."""
    plan = spectrum_plan(settings, fs)
    # Degrees of freedom of the Welch average (Welch 1967) and the bias of the mean of its log.
    k = 1 + (n_samples - plan.nperseg) // (plan.nperseg - plan.noverlap)
    overlap = sum((1.0 - (j + 1) / k) * c for j, c in enumerate(plan.overlap_correlation[: k - 1]))
    nu = 2.0 * k / (1.0 + 2.0 * overlap)
    log_bias = float(digamma(nu / 2.0) - math.log(nu / 2.0))
    # Smallest knot spacing at which a 3 dB drop stands `width_noise_sigmas` above the fit's noise.
    noise_var = QUINTIC_NOISE_GAIN * float(polygamma(1, nu / 2.0))
    noise_spacing = noise_var * (settings.width_noise_sigmas / math.log(2.0)) ** 2 * plan.df
    # Constant-Q knots: spacing max(a bins, q f, noise spacing), walked up from the lowest frequency.
    x = plan.x
    min_step = max(settings.knot_spacing_bins * plan.df, noise_spacing)
    interior = []
    pos = x[0]
    while True:
        pos += max(min_step, settings.knot_spacing_fraction * pos)
        if pos >= x[-1] - 0.5 * min_step:
            break
        interior.append(pos)
    knots = np.concatenate([np.full(DEGREE + 1, x[0]), interior, np.full(DEGREE + 1, x[-1])])
    rows, first = design_rows(x, knots)
    ab, _ = normal_equations(rows, first, None, knots.size - DEGREE - 1)
    return SplineBasis(log_bias, noise_spacing, knots, rows, first, cholesky_banded(ab))


def welch_density(x: NDArray[np.float64], plan: SpectrumPlan, fs: float) -> NDArray[np.float64]:
    """One-sided Welch density [(unit)^2/Hz]: mean-removed, windowed segments, averaged |FFT|^2.

    The same estimate as ``scipy.signal.welch(x, fs, window, nperseg, noverlap, detrend="constant")``
    (tested to 1e-12), in a few vectorised steps: scipy's general implementation costs ~4x more.
    """
    step = plan.nperseg - plan.noverlap
    frames = np.lib.stride_tricks.sliding_window_view(x, plan.nperseg)[::step]
    spectrum = scipy.fft.rfft((frames - frames.mean(axis=1, keepdims=True)) * plan.window, axis=1)
    density = np.mean(spectrum.real**2 + spectrum.imag**2, axis=0) * (
        2.0 / (fs * float(plan.window @ plan.window))
    )
    density[0] /= 2.0  # DC, and Nyquist for an even segment, appear once in a one-sided spectrum
    if plan.nperseg % 2 == 0:
        density[-1] /= 2.0
    return np.asarray(density, dtype=float)
