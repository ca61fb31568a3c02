"""Areal roughness: plane removal, ISO 16610-61 Gaussian filter, Sq/Sa/Sz/Ssk/Sku and moments."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import convolve2d

from models.exceptions import ModelInputError
from models.features.roughness import (
    GAUSSIAN_ALPHA,
    RoughnessSettings,
    areal_roughness,
    gaussian_filter_transmission,
    gaussian_mean_surface,
)

A = 0.8e-6  # amplitude [m]
DX, DY = 1e-6, 2e-6  # spacings along x (axis 1) and y (axis 0) [m]
# As for profiles: truncation at +-lambda_c bounds the transmission error by 2e-7.
TRANSMISSION_ATOL = 1e-6


def _grid(ny: int, nx: int) -> tuple[np.ndarray, np.ndarray]:
    return np.meshgrid(np.arange(ny) * DY, np.arange(nx) * DX, indexing="ij")


def _even_sine_map(ny: int = 60, nx: int = 200, wavelength_x: float = 50e-6) -> np.ndarray:
    """Whole periods along x, even about the centre, constant along y: orthogonal to any plane."""
    y, x = _grid(ny, nx)
    return A * np.cos(2.0 * np.pi * (x - x.mean()) / wavelength_x) + 0.0 * y


def test_sq_of_a_sine_is_amplitude_over_root_two():
    features = areal_roughness(_even_sine_map(), DX, DY)
    # Whole periods, orthogonal to the plane: exact to rounding.
    assert features.sq_m == pytest.approx(A / np.sqrt(2.0), rel=1e-12)
    assert features.kind == "areal"
    assert features.rq_m is None
    assert features.rms_height_m == features.sq_m
    assert features.skewness == pytest.approx(0.0, abs=1e-12)
    assert features.kurtosis == pytest.approx(1.5, rel=1e-12)
    # Sz: the nearest samples sit half a spacing from the crests and troughs (x - mean = (i - 99.5) dx).
    assert features.rz_m == pytest.approx(2.0 * A * np.cos(np.pi * DX / 50e-6), rel=1e-12)


@pytest.mark.parametrize("phase", [0.0, 0.9])
def test_tilted_plane_plus_sine_gives_the_sine_alone(phase):
    """Acceptance 3: plane removal makes Sq independent of the tilt, whatever the sine."""
    y, x = _grid(64, 180)
    sine = A * np.sin(2.0 * np.pi * (x / 45e-6 + y / 130e-6) + phase)
    plane = 3e-5 + 0.02 * x - 0.015 * y  # a 20 mrad / 15 mrad tilt, 4 um across the map
    tilted = areal_roughness(sine + plane, DX, DY)
    alone = areal_roughness(sine, DX, DY)
    # Plane removal is a linear projection that annihilates planes: equal to rounding of the 10 um form.
    assert tilted.sq_m == pytest.approx(alone.sq_m, rel=1e-9)
    assert tilted.ra_m == pytest.approx(alone.ra_m, rel=1e-9)
    assert tilted.rz_m == pytest.approx(alone.rz_m, rel=1e-9)
    filtered = RoughnessSettings(cutoff_m=40e-6)
    assert areal_roughness(sine + plane, DX, DY, settings=filtered).sq_m == pytest.approx(
        areal_roughness(sine, DX, DY, settings=filtered).sq_m, rel=1e-9
    )


def test_sa_of_a_sine_matches_the_profile_closed_form():
    samples_per_period = 400
    y, x = _grid(8, 4 * samples_per_period)
    z = A * np.sin(2.0 * np.pi * (x / DX + 0.5) / samples_per_period) + 0.0 * y
    features = areal_roughness(z, DX, DY, settings=RoughnessSettings(form_degree=0))
    # Midpoint sum of |sin| over whole periods: (2 / P) / sin(pi / P), exact to rounding.
    discrete = A * (2.0 / samples_per_period) / np.sin(np.pi / samples_per_period)
    assert features.ra_m == pytest.approx(discrete, rel=1e-12)


def test_quadratic_form_removed_by_degree_two():
    y, x = _grid(60, 200)
    sine = _even_sine_map()
    bowl = 1e-5 * ((x / x.max()) ** 2 + (y / y.max()) ** 2 - 0.5 * x * y / (x.max() * y.max()))
    with_bowl = areal_roughness(sine + bowl, DX, DY, settings=RoughnessSettings(form_degree=2))
    alone = areal_roughness(sine, DX, DY, settings=RoughnessSettings(form_degree=2))
    assert with_bowl.sq_m == pytest.approx(alone.sq_m, rel=1e-9)  # rounding of a 10 um form


# --- ISO 16610-61 areal Gaussian filter -----------------------------------------------------------


def test_separable_filter_equals_the_two_dimensional_weight_function():
    rng = np.random.default_rng(5)
    cutoff = 25e-6
    z = rng.standard_normal((50, 90))
    mean = gaussian_mean_surface(z, DX, DY, cutoff)
    hx, hy = int(cutoff / DX), int(cutoff / DY)
    yk, xk = np.meshgrid(np.arange(-hy, hy + 1) * DY, np.arange(-hx, hx + 1) * DX, indexing="ij")
    # ISO 16610-61: s(x, y) = exp(-pi (x^2 + y^2) / (alpha lambda_c)^2) / (alpha lambda_c)^2.
    kernel = np.exp(-np.pi * (xk**2 + yk**2) / (GAUSSIAN_ALPHA * cutoff) ** 2)
    direct = convolve2d(z, kernel / kernel.sum(), mode="valid")
    # The same normalised weights, summed directly against by FFT: rounding only.
    np.testing.assert_allclose(mean[hy:-hy, hx:-hx], direct, rtol=0, atol=1e-12)
    assert np.all(np.isnan(mean[:hy]))
    assert np.all(np.isnan(mean[:, -hx:]))


@pytest.mark.parametrize("direction", ["x", "y", "diagonal"])
def test_areal_filter_transmits_half_at_the_cutoff_in_every_direction(direction):
    cutoff = 60e-6
    y, x = _grid(200, 300)
    coordinate = {"x": x, "y": y, "diagonal": (x + y) / np.sqrt(2.0)}[direction]
    z = np.sin(2.0 * np.pi * coordinate / cutoff + 0.2)
    mean = gaussian_mean_surface(z, DX, DY, cutoff)
    valid = np.isfinite(mean)
    gain = float(mean[valid] @ z[valid] / (z[valid] @ z[valid]))
    # The Gaussian is isotropic: the same 50 % along the axes and across them.
    assert gain == pytest.approx(0.5, abs=TRANSMISSION_ATOL)


def test_areal_transmission_curve():
    cutoff = 60e-6
    y, x = _grid(120, 400)
    for ratio in (0.4, 0.7, 1.5, 2.5):
        z = np.cos(2.0 * np.pi * x / (ratio * cutoff)) + 0.0 * y
        mean = gaussian_mean_surface(z, DX, DY, cutoff)
        valid = np.isfinite(mean)
        gain = float(mean[valid] @ z[valid] / (z[valid] @ z[valid]))
        assert gain == pytest.approx(float(gaussian_filter_transmission(ratio * cutoff, cutoff)), abs=1e-6)


# --- statistics and moments -----------------------------------------------------------------------


def test_gaussian_random_map_statistics():
    rng = np.random.default_rng(42)
    z = 1e-6 * rng.standard_normal((300, 400))
    features = areal_roughness(z, DX, DY)
    n = z.size
    # Independent heights: standard errors sqrt(6/n) and sqrt(24/n); 5 of them.
    assert features.skewness == pytest.approx(0.0, abs=5 * np.sqrt(6.0 / n))
    assert features.kurtosis == pytest.approx(3.0, abs=5 * np.sqrt(24.0 / n))
    assert features.n_points == n
    assert features.moments is not None
    assert features.moments_x is not None
    assert features.moments_y is not None
    # White noise: the central-difference slope variance is m0 / (2 dx^2) along each axis; each is a
    # mean over ~1e5 differences, so 2 % (about 5 standard errors) bounds the scatter.
    assert features.moments_x.m2 == pytest.approx(features.moments_x.m0 / (2 * DX**2), rel=0.02)
    assert features.moments_y.m2 == pytest.approx(features.moments_y.m0 / (2 * DY**2), rel=0.02)
    expected_m2 = 0.5 * (features.moments_x.m2 + features.moments_y.m2)
    assert features.moments.m2 == pytest.approx(expected_m2, rel=1e-15)
    assert features.asperity is not None


def test_direction_moments_follow_the_axes_and_their_spacings():
    """z = a sin(kx x) + b sin(ky y): rows see only the x sine, columns only the y sine."""
    a, b = 1e-6, 0.4e-6
    y, x = _grid(400, 400)
    lx, ly = 40e-6, 100e-6  # 40 and 50 samples a period
    z = a * np.sin(2 * np.pi * x / lx) + b * np.sin(2 * np.pi * y / ly)
    features = areal_roughness(z, DX, DY, settings=RoughnessSettings(form_degree=0))
    mx, my = features.moments_x, features.moments_y
    assert mx is not None
    assert my is not None
    # Sampled moments of a sine: m0 = A^2/2, m2 = A^2/2 (sin(k d)/d)^2 (central differences). The
    # differences cover n - 2 points, not whole periods: O(1/n) = 0.3 %, so 1 %.
    kx, ky = 2 * np.pi / lx, 2 * np.pi / ly
    assert mx.m0 == pytest.approx(a**2 / 2, rel=0.01)
    assert my.m0 == pytest.approx(b**2 / 2, rel=0.01)
    assert mx.m2 == pytest.approx(a**2 / 2 * (np.sin(kx * DX) / DX) ** 2, rel=0.01)
    assert my.m2 == pytest.approx(b**2 / 2 * (np.sin(ky * DY) / DY) ** 2, rel=0.01)
    # Sq sees both: (a^2 + b^2) / 2 over whole periods of each, exact to rounding.
    assert features.sq_m == pytest.approx(np.sqrt((a**2 + b**2) / 2), rel=1e-12)


def test_a_texture_flat_along_one_axis_has_no_areal_moments():
    features = areal_roughness(_even_sine_map(), DX, DY)
    # Every column is constant: there is no slope along y, so no isotropic summit statistics.
    assert features.moments_x is not None
    assert features.moments_y is None
    assert features.moments is None
    assert features.asperity is None


# --- error contract -------------------------------------------------------------------------------

GOOD = np.sin(np.arange(40 * 50).reshape(40, 50) / 7.0) * 1e-6


@pytest.mark.parametrize(
    ("heights", "spacing_x", "spacing_y", "message"),
    [
        (np.where(np.arange(GOOD.size).reshape(GOOD.shape) == 7, np.nan, GOOD), DX, DY, "must be finite"),
        (np.where(np.arange(GOOD.size).reshape(GOOD.shape) == 7, np.inf, GOOD), DX, DY, "must be finite"),
        (np.zeros((0, 5)), DX, DY, "is empty"),
        (GOOD.ravel(), DX, DY, "must be a 2D array"),
        (GOOD[None], DX, DY, "must be a 2D array"),
        (GOOD[:4], DX, DY, "at least 5 points per axis"),
        (GOOD, 0.0, DY, "spacing_x_m must be a positive length"),
        (GOOD, DX, -DY, "spacing_y_m must be a positive length"),
        (GOOD, DX, np.inf, "spacing_y_m must be a positive length"),
        (np.full((10, 10), 1e-6), DX, DY, "flat to measurement precision"),
    ],
    ids=[
        "nan",
        "inf",
        "empty",
        "1d",
        "3d",
        "too-few-points",
        "zero-spacing-x",
        "negative-spacing-y",
        "inf-spacing-y",
        "constant",
    ],
)
def test_bad_map_raises(heights, spacing_x, spacing_y, message):
    with pytest.raises(ModelInputError, match=message):
        areal_roughness(heights, spacing_x, spacing_y)


def test_cutoff_longer_than_the_map_raises():
    # 50 points of 1 um along x: discarding 20 um at each side leaves 10 um, less than one cut-off;
    # along y (40 points of 2 um) the same cut-off fits.
    with pytest.raises(ModelInputError, match=r"map along x .* too short for the cut-off"):
        areal_roughness(GOOD, DX, DY, settings=RoughnessSettings(cutoff_m=20e-6))
    with pytest.raises(ModelInputError, match="too short for the cut-off"):
        areal_roughness(GOOD, DX, DY, settings=RoughnessSettings(cutoff_m=1e-3))


def test_form_degree_too_high_for_the_map_raises():
    with pytest.raises(ModelInputError, match="cannot fit a form of degree 10"):
        areal_roughness(GOOD[:5, :5], DX, DY, settings=RoughnessSettings(form_degree=10))
