"""models.features.welch: the chain's own Welch estimate against scipy.signal.welch (an independent
implementation) and the default plan."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from models.features.vibration import DEFAULT_VIBRATION_SETTINGS, VibrationSettings
from models.features.welch import spectrum_plan, welch_density


@pytest.mark.parametrize(
    ("fs", "n_samples", "resolution"),
    [
        (25_600.0, 25_600, 3.125),  # 8192-point segments, the default
        (20_000.0, 20_001, 3.125),  # 6400 points, a trailing partial segment dropped
        (44_100.0, 44_100, 3.125),  # 14400 points (5-smooth above 14112)
        (50_000.0, 64_000, 6.25),
        (10_125.0, 20_000, 3.0),  # 3375 points: an odd segment, no Nyquist bin
    ],
)
def test_welch_matches_scipy(fs: float, n_samples: int, resolution: float) -> None:
    settings = VibrationSettings(version="t", frequency_resolution_hz=resolution, band_low_hz=200.0)
    plan = spectrum_plan(settings, fs)
    x = np.random.default_rng(1).standard_normal(n_samples) + 0.3  # an offset, removed per segment
    _, expected = scipy.signal.welch(
        x, fs=fs, window=plan.window, nperseg=plan.nperseg, noverlap=plan.noverlap, detrend="constant"
    )
    # Same arithmetic in another order: agreement to round-off.
    np.testing.assert_allclose(welch_density(x, plan, fs), expected, rtol=1e-12, atol=0)


def test_default_plan_is_8192_points_at_25k6() -> None:
    plan = spectrum_plan(DEFAULT_VIBRATION_SETTINGS, 25_600.0)
    assert (plan.nperseg, plan.noverlap, plan.df) == (8192, 4096, 3.125)
