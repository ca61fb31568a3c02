"""Surface roughness of a measured profile or height map: Rq/Sq, Ra/Sa, Rz/Sz, skewness, kurtosis.

The chain follows the ISO geometrical product specifications:

1. form removal: a least-squares polynomial of a stated degree (a line or a plane at degree 1, the
   mean alone at degree 0) is subtracted;
2. optional Gaussian filter (ISO 16610-21 for profiles, its separable areal form ISO 16610-61 for
   maps) at the cut-off lambda_c: the mean line (or mean surface) is the convolution with
   s(x) = exp(-pi (x / (alpha lambda_c))^2) / (alpha lambda_c), alpha = sqrt(ln 2 / pi), which transmits
   exp(-pi (alpha lambda_c / lambda)^2) of a wavelength lambda, hence 50 % at lambda = lambda_c; the
   roughness is the profile minus its mean line;
3. the parameters of ISO 4287 / ISO 21920-2 (profile) or ISO 25178-2 (areal) over the evaluation
   region, and the spectral moments m0, m2, m4 of the same data (models.surfaces) with McCool's
   asperity parameters, which the mixed-EHL model uses.

End effects: the weight function is truncated at one cut-off either side of its centre (the weight
there is 6.5e-7 of the peak and the mass beyond it 9.5e-8) and renormalised, and one cut-off is
discarded at each end of the profile (each edge of a map), so that every evaluated point sees the whole
weight function; no end correction is needed.

References
----------
ISO 4287:1997 / ISO 21920-2:2021, profile parameters Rq, Ra, Rz, Rsk, Rku.
ISO 4288:1996, rules and procedures, Table 1 (cut-off by Ra for non-periodic profiles).
ISO 25178-2:2021, areal parameters Sq, Sa, Sz, Ssk, Sku.
ISO 16610-21:2011, linear profile filters: Gaussian filters (weight function and transmission).
ISO 16610-61:2015, linear areal filters: Gaussian filters.
McCool, J. I. (1986). Comparison of models for the contact of rough surfaces. Wear 107, 37-60.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.polynomial import legendre
from numpy.typing import ArrayLike, NDArray
from scipy.signal import fftconvolve

from models.exceptions import ModelInputError
from models.surfaces import AsperityParameters, SpectralMoments, asperity_parameters, spectral_moments

#: alpha of the ISO 16610-21 Gaussian weight function, sqrt(ln 2 / pi) = 0.4697 (50 % at the cut-off).
GAUSSIAN_ALPHA = float(np.sqrt(np.log(2.0) / np.pi))
#: The sampled weight function must span at least this many samples per cut-off, so that its
#: discrete transmission equals the continuous one (aliasing term 2**-(lambda_c/dx)^2 at worst).
MIN_CUTOFF_SAMPLES = 10
#: Fewest evaluated points of a profile, and of a map along each axis.
MIN_PROFILE_POINTS = 16
MIN_MAP_POINTS_PER_AXIS = 5
#: Highest polynomial degree accepted for form removal.
MAX_FORM_DEGREE = 10
#: Accepted measurement scales [m]: heights at most MAX_ABS_HEIGHT_M (form and offset included) varying
#: by at least MIN_HEIGHT_SPREAD_M, on spacings from MIN_SPACING_M to MAX_SPACING_M. Far beyond any
#: profilometer either way; outside them the slopes, curvatures and moments overflow or underflow double
#: precision.
MAX_ABS_HEIGHT_M = 1e3
MIN_HEIGHT_SPREAD_M = 1e-15
MIN_SPACING_M = 1e-12
MAX_SPACING_M = 1.0
#: ISO 4288 Table 1: (largest Ra [m], cut-off [m]) for non-periodic profiles.
ISO4288_CUTOFFS: tuple[tuple[float, float], ...] = (
    (0.02e-6, 0.08e-3),
    (0.1e-6, 0.25e-3),
    (2.0e-6, 0.8e-3),
    (10.0e-6, 2.5e-3),
    (80.0e-6, 8.0e-3),
)


@dataclass(frozen=True)
class RoughnessSettings:
    """Versioned settings of the roughness feature; stored with every result.

    Attributes
    ----------
    version : str
        Identifier of these settings; change it whenever a value below changes meaning.
    form_degree : int
        Degree of the least-squares form removed: 0 the mean, 1 a line (profile) or plane (map),
        n a polynomial of total degree n.
    cutoff_m : float or None
        Gaussian filter cut-off lambda_c [m]; None evaluates the form-removed (primary) profile.
    n_sampling_lengths : int
        Without a filter, Rz is the mean peak-to-valley height over this many equal parts of the
        profile (ISO 4288's five sampling lengths); with a filter the sampling length is lambda_c.
    """

    version: str = "roughness-1"
    form_degree: int = 1
    cutoff_m: float | None = None
    n_sampling_lengths: int = 5

    def __post_init__(self) -> None:
        if isinstance(self.form_degree, bool) or not isinstance(self.form_degree, int):
            raise ModelInputError(f"form_degree must be an integer, got {self.form_degree!r}")
        if not 0 <= self.form_degree <= MAX_FORM_DEGREE:
            raise ModelInputError(
                f"form_degree must be between 0 and {MAX_FORM_DEGREE}, got {self.form_degree}"
            )
        if self.cutoff_m is not None and not (np.isfinite(self.cutoff_m) and self.cutoff_m > 0):
            raise ModelInputError(f"cutoff_m must be a positive length in m or None, got {self.cutoff_m!r}")
        if isinstance(self.n_sampling_lengths, bool) or not (
            isinstance(self.n_sampling_lengths, int) and self.n_sampling_lengths >= 1
        ):
            raise ModelInputError(
                f"n_sampling_lengths must be a positive integer, got {self.n_sampling_lengths!r}"
            )

    @property
    def filter(self) -> Literal["none", "gaussian"]:
        """The filter the settings apply."""
        return "none" if self.cutoff_m is None else "gaussian"


DEFAULT_ROUGHNESS_SETTINGS = RoughnessSettings()


@dataclass(frozen=True)
class RoughnessFeatures:
    """Roughness parameters of a profile (R-parameters) or a height map (S-parameters).

    Attributes
    ----------
    kind : {"profile", "areal"}
        What was measured.
    rq_m, sq_m : float or None
        RMS height of the roughness [m]: ``rq_m`` for a profile, ``sq_m`` for a map (the other is None).
    ra_m : float
        Arithmetic mean height, Ra or Sa [m].
    rz_m : float
        Profile: Rz, the mean over sampling lengths of the largest peak-to-valley height [m].
        Map: Sz, the largest peak-to-valley height of the evaluation area [m].
    skewness : float
        Rsk or Ssk [-]; 0 for a symmetric height distribution.
    kurtosis : float
        Rku or Sku [-] (not the excess); 3 for Gaussian heights, 1.5 for a sine.
    moments : SpectralMoments or None
        m0 [m^2], m2 [-], m4 [1/m^2] of the evaluated data (for a map, the mean of the x and y
        profile moments); None when a slope or curvature variance vanishes.
    asperity : AsperityParameters or None
        McCool's summit statistics from ``moments``; None when Nayak's alpha < 1.5 (a narrow-band
        surface such as a sine has no random-process summit statistics).
    moments_x, moments_y : SpectralMoments or None
        Map only: mean profile moments of the rows (along x) and the columns (along y); the asperity
        parameters assume they agree (an isotropic surface).
    n_points : int
        Number of evaluated heights.
    cutoff_m : float or None
        Cut-off of the Gaussian filter applied [m].
    settings : RoughnessSettings
        Settings the result was computed with.
    """

    kind: Literal["profile", "areal"]
    rq_m: float | None
    sq_m: float | None
    ra_m: float
    rz_m: float
    skewness: float
    kurtosis: float
    moments: SpectralMoments | None
    asperity: AsperityParameters | None
    moments_x: SpectralMoments | None
    moments_y: SpectralMoments | None
    n_points: int
    cutoff_m: float | None
    settings: RoughnessSettings

    @property
    def rms_height_m(self) -> float:
        """Rq of a profile or Sq of a map [m]."""
        value = self.rq_m if self.kind == "profile" else self.sq_m
        assert value is not None
        return value

    @property
    def settings_version(self) -> str:
        """Version of the settings the result was computed with."""
        return self.settings.version


def iso4288_cutoff_m(ra_m: float) -> float:
    """Default Gaussian cut-off for a non-periodic profile from its Ra (ISO 4288 Table 1).

    Parameters
    ----------
    ra_m : float
        Arithmetic mean roughness Ra [m]; 0 < Ra <= 80 um. Ra below the table's first row
        (0.006 um) gets its cut-off, 0.08 mm.

    Returns
    -------
    float
        Cut-off lambda_c [m]: 0.08, 0.25, 0.8, 2.5 or 8 mm for Ra up to 0.02, 0.1, 2, 10 or 80 um.

    References
    ----------
    ISO 4288:1996, Table 1. The standard then measures Ra with that cut-off and repeats the choice if
    the new Ra falls in another row.
    """
    if not (np.isfinite(ra_m) and ra_m > 0):
        raise ModelInputError(f"ra_m must be a positive length in m, got {ra_m!r}")
    for ra_max_m, cutoff_m in ISO4288_CUTOFFS:
        if ra_m <= ra_max_m * (1.0 + 1e-12):
            return cutoff_m
    raise ModelInputError(f"Ra = {ra_m!r} m is above ISO 4288's largest class (80 um)")


def gaussian_filter_transmission(wavelength_m: ArrayLike, cutoff_m: float) -> NDArray[np.float64]:
    """Amplitude transmission of the ISO 16610-21 Gaussian mean-line filter.

    Parameters
    ----------
    wavelength_m : array_like
        Wavelength of a sine component [m].
    cutoff_m : float
        Cut-off lambda_c [m].

    Returns
    -------
    numpy.ndarray
        exp(-pi (alpha lambda_c / lambda)^2) [-]; the roughness profile transmits one minus this.

    References
    ----------
    ISO 16610-21:2011, transmission characteristic of the long-wave component.
    """
    wavelength = np.asarray(wavelength_m, dtype=float)
    return np.asarray(np.exp(-np.pi * (GAUSSIAN_ALPHA * cutoff_m / wavelength) ** 2), dtype=float)


def _gaussian_weights(spacing_m: float, cutoff_m: float) -> NDArray[np.float64]:
    if cutoff_m < MIN_CUTOFF_SAMPLES * spacing_m * (1.0 - 1e-12):
        raise ModelInputError(
            f"cut-off {cutoff_m!r} m spans fewer than {MIN_CUTOFF_SAMPLES} samples of {spacing_m!r} m; "
            "sample more finely or choose a longer cut-off"
        )
    half_width = int(np.floor(cutoff_m / spacing_m * (1.0 + 1e-12)))
    x = np.arange(-half_width, half_width + 1) * spacing_m
    weights = np.exp(-np.pi * (x / (GAUSSIAN_ALPHA * cutoff_m)) ** 2)
    return np.asarray(weights / weights.sum(), dtype=float)


def _check_long_enough(n_points: int, spacing_m: float, cutoff_m: float, axis: str, minimum: int) -> int:
    half_width = int(np.floor(cutoff_m / spacing_m * (1.0 + 1e-12)))
    n_eval = n_points - 2 * half_width
    if n_eval < max(minimum, round(cutoff_m / spacing_m)):
        raise ModelInputError(
            f"{axis} of {n_points} points at {spacing_m!r} m is too short for the cut-off {cutoff_m!r} m: "
            "the filter discards one cut-off at each end and needs at least one more to evaluate "
            f"(here at least {2 * half_width + max(minimum, round(cutoff_m / spacing_m))} points)"
        )
    return half_width


def _embed(
    valid: NDArray[np.float64], shape: tuple[int, ...], margins: tuple[int, ...]
) -> NDArray[np.float64]:
    full = np.full(shape, np.nan)
    full[tuple(slice(m, n - m) for m, n in zip(margins, shape, strict=True))] = valid
    return full


def gaussian_mean_line(heights_m: ArrayLike, spacing_m: float, cutoff_m: float) -> NDArray[np.float64]:
    """ISO 16610-21 Gaussian mean line of a profile.

    Parameters
    ----------
    heights_m : array_like
        Profile heights on a uniform grid [m].
    spacing_m : float
        Sample spacing [m].
    cutoff_m : float
        Cut-off lambda_c [m], at least ``MIN_CUTOFF_SAMPLES`` spacings.

    Returns
    -------
    numpy.ndarray
        Mean line [m], the same length as the profile, NaN over the first and last
        floor(lambda_c / spacing) points where the weight function would overhang the data.

    References
    ----------
    ISO 16610-21:2011, Gaussian weight function for an open profile.
    """
    z = _as_profile(heights_m, spacing_m, MIN_PROFILE_POINTS)
    cutoff = _positive(cutoff_m, "cutoff_m")
    half_width = _check_long_enough(z.size, spacing_m, cutoff, "the profile", MIN_PROFILE_POINTS)
    weights = _gaussian_weights(spacing_m, cutoff)
    return _embed(fftconvolve(z, weights, mode="valid"), z.shape, (half_width,))


def gaussian_mean_surface(
    heights_m: ArrayLike, spacing_x_m: float, spacing_y_m: float, cutoff_m: float
) -> NDArray[np.float64]:
    """ISO 16610-61 areal Gaussian mean surface, by the separable weight function s(x) s(y).

    Parameters
    ----------
    heights_m : array_like
        Height map [m], ``heights_m[j, i]`` at x = i spacing_x, y = j spacing_y.
    spacing_x_m, spacing_y_m : float
        Sample spacings along x (axis 1) and y (axis 0) [m].
    cutoff_m : float
        Nesting index (cut-off) lambda_c [m], at least ``MIN_CUTOFF_SAMPLES`` spacings on each axis.

    Returns
    -------
    numpy.ndarray
        Mean surface [m], the same shape as the map, NaN in a band one cut-off wide along each edge.

    References
    ----------
    ISO 16610-61:2015, areal Gaussian weight function (the product of two profile weight functions).
    """
    z = _as_map(heights_m, spacing_x_m, spacing_y_m)
    cutoff = _positive(cutoff_m, "cutoff_m")
    margin_y = _check_long_enough(z.shape[0], spacing_y_m, cutoff, "the map along y", MIN_MAP_POINTS_PER_AXIS)
    margin_x = _check_long_enough(z.shape[1], spacing_x_m, cutoff, "the map along x", MIN_MAP_POINTS_PER_AXIS)
    along_x = fftconvolve(z, _gaussian_weights(spacing_x_m, cutoff)[None, :], mode="valid", axes=1)
    mean = fftconvolve(along_x, _gaussian_weights(spacing_y_m, cutoff)[:, None], mode="valid", axes=0)
    return _embed(mean, z.shape, (margin_y, margin_x))


def remove_form(heights_m: ArrayLike, degree: int) -> NDArray[np.float64]:
    """Subtract the least-squares polynomial form of a profile (1D) or height map (2D).

    Parameters
    ----------
    heights_m : array_like
        Heights on a uniform grid [m]; a map is indexed ``[y, x]``.
    degree : int
        0 removes the mean, 1 a line or plane, n a polynomial of total degree n in x and y.

    Returns
    -------
    numpy.ndarray
        Residual heights [m]. A uniform grid needs no spacing: the fit is the same in index units.
    """
    z = np.asarray(heights_m, dtype=float)
    if z.ndim not in (1, 2):
        raise ModelInputError(f"heights must be a profile (1D) or a map (2D), got shape {z.shape}")
    if z.size == 0 or not np.all(np.isfinite(z)):
        raise ModelInputError("heights must be a non-empty array of finite values")
    if isinstance(degree, bool) or not isinstance(degree, int) or not 0 <= degree <= MAX_FORM_DEGREE:
        raise ModelInputError(f"form degree must be an integer from 0 to {MAX_FORM_DEGREE}, got {degree!r}")
    if degree == 0:
        return np.asarray(z - z.mean(), dtype=float)
    # Legendre polynomials on [-1, 1] keep the least-squares problem well conditioned.
    axes = [np.linspace(-1.0, 1.0, n) for n in z.shape]
    if z.ndim == 1:
        basis = legendre.legvander(axes[0], degree)
    else:
        grid_y, grid_x = np.meshgrid(axes[0], axes[1], indexing="ij")
        full = legendre.legvander2d(grid_y.ravel(), grid_x.ravel(), [degree, degree])
        keep = [i * (degree + 1) + j for i in range(degree + 1) for j in range(degree + 1) if i + j <= degree]
        basis = full[:, keep]
    if basis.shape[1] >= z.size:
        raise ModelInputError(
            f"{z.size} points cannot fit a form of degree {degree} ({basis.shape[1]} terms)"
        )
    coefficients = np.linalg.lstsq(basis, z.ravel(), rcond=None)[0]
    return np.asarray(z - (basis @ coefficients).reshape(z.shape), dtype=float)


def _positive(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ModelInputError(f"{name} must be a number in m, got {type(value).__name__}")
    number = float(value)
    if not (np.isfinite(number) and number > 0):
        raise ModelInputError(f"{name} must be a positive length in m, got {value!r}")
    return number


def _spacing(value: object, name: str) -> float:
    number = _positive(value, name)
    if not MIN_SPACING_M <= number <= MAX_SPACING_M:
        raise ModelInputError(
            f"{name} = {number:g} m is outside the accepted {MIN_SPACING_M:g} m to {MAX_SPACING_M:g} m"
        )
    return number


def _as_heights(heights_m: ArrayLike, ndim: int, what: str) -> NDArray[np.float64]:
    try:
        z = np.asarray(heights_m, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelInputError(f"{what} heights must be numeric: {exc}") from exc
    if z.ndim != ndim:
        raise ModelInputError(f"a {what} must be a {ndim}D array of heights, got shape {z.shape}")
    if z.size == 0:
        raise ModelInputError(f"the {what} is empty")
    if not np.all(np.isfinite(z)):
        raise ModelInputError(f"{what} heights must be finite (found NaN or Inf)")
    peak = float(np.max(np.abs(z)))
    if peak > MAX_ABS_HEIGHT_M:
        raise ModelInputError(f"{what} heights reach {peak:.3g} m, above the {MAX_ABS_HEIGHT_M:g} m accepted")
    if float(np.max(z)) - float(np.min(z)) < MIN_HEIGHT_SPREAD_M:
        raise ModelInputError(
            f"the {what} varies by less than {MIN_HEIGHT_SPREAD_M:g} m: it is flat to measurement precision"
        )
    return z


def _as_profile(heights_m: ArrayLike, spacing_m: float, minimum: int) -> NDArray[np.float64]:
    z = _as_heights(heights_m, 1, "profile")
    _spacing(spacing_m, "spacing_m")
    if z.size < minimum:
        raise ModelInputError(f"a profile needs at least {minimum} points, got {z.size}")
    return z


def _as_map(heights_m: ArrayLike, spacing_x_m: float, spacing_y_m: float) -> NDArray[np.float64]:
    z = _as_heights(heights_m, 2, "height map")
    _spacing(spacing_x_m, "spacing_x_m")
    _spacing(spacing_y_m, "spacing_y_m")
    if min(z.shape) < MIN_MAP_POINTS_PER_AXIS:
        raise ModelInputError(
            f"a height map needs at least {MIN_MAP_POINTS_PER_AXIS} points per axis, got shape {z.shape}"
        )
    return z


def _height_statistics(r: NDArray[np.float64], scale: float) -> tuple[float, float, float, float]:
    rms = float(np.sqrt(np.mean(r**2)))
    # The form fit leaves rounding noise of order 1e-16 of the heights (offset included) on a surface it
    # explains fully.
    if not rms > 1e-12 * scale:
        raise ModelInputError(
            "the surface is flat after form removal: its roughness parameters are undefined"
        )
    return (
        rms,
        float(np.mean(np.abs(r))),
        float(np.mean(r**3) / rms**3),
        float(np.mean(r**4) / rms**4),
    )


def _moments_or_none(r: NDArray[np.float64], spacing_m: float) -> SpectralMoments | None:
    try:
        return spectral_moments(r, spacing_m)
    except ModelInputError:
        return None


def _asperity_or_none(moments: SpectralMoments | None) -> AsperityParameters | None:
    if moments is None:
        return None
    try:
        return asperity_parameters(moments)
    except ModelInputError:
        return None


def profile_roughness(
    heights_m: ArrayLike, spacing_m: float, *, settings: RoughnessSettings = DEFAULT_ROUGHNESS_SETTINGS
) -> RoughnessFeatures:
    """Roughness parameters and spectral moments of a measured profile.

    Parameters
    ----------
    heights_m : array_like
        Profile heights on a uniform grid [m], at least ``MIN_PROFILE_POINTS`` evaluated.
    spacing_m : float
        Sample spacing [m].
    settings : RoughnessSettings
        Form removal, filter cut-off and Rz sampling.

    Returns
    -------
    RoughnessFeatures
        ``kind="profile"``, ``rq_m`` set.

    Raises
    ------
    ModelInputError
        Non-finite, empty, not 1D or too short; heights or spacing outside the accepted scales
        (``MAX_ABS_HEIGHT_M``, ``MIN_HEIGHT_SPREAD_M``, ``MIN_SPACING_M``, ``MAX_SPACING_M``); a cut-off
        too long for the profile or too short for its sampling; a profile flat after form removal.

    References
    ----------
    ISO 4287 / ISO 21920-2 (Rq, Ra, Rz, Rsk, Rku); ISO 16610-21 (filter); McCool (1986) via
    models.surfaces (moments and asperity parameters).
    """
    z = _as_profile(heights_m, spacing_m, MIN_PROFILE_POINTS)
    scale = float(np.max(np.abs(z)))
    z = remove_form(z, settings.form_degree)
    if settings.cutoff_m is None:
        r = z
        segment = z.size // settings.n_sampling_lengths
        if segment < 2:
            raise ModelInputError(
                f"{z.size} points cannot make {settings.n_sampling_lengths} sampling lengths for Rz"
            )
    else:
        mean_line = gaussian_mean_line(z, spacing_m, settings.cutoff_m)
        valid = np.isfinite(mean_line)
        r = z[valid] - mean_line[valid]
        segment = round(settings.cutoff_m / spacing_m)
    n_segments = r.size // segment
    peak_to_valley = np.ptp(r[: n_segments * segment].reshape(n_segments, segment), axis=1)
    moments = _moments_or_none(r, spacing_m)
    return _features("profile", r, scale, float(np.mean(peak_to_valley)), moments, None, None, settings)


def _features(
    kind: Literal["profile", "areal"],
    r: NDArray[np.float64],
    scale: float,
    rz_m: float,
    moments: SpectralMoments | None,
    moments_x: SpectralMoments | None,
    moments_y: SpectralMoments | None,
    settings: RoughnessSettings,
) -> RoughnessFeatures:
    rms, ra, skewness, kurtosis = _height_statistics(r, scale)
    return RoughnessFeatures(
        kind=kind,
        rq_m=rms if kind == "profile" else None,
        sq_m=rms if kind == "areal" else None,
        ra_m=ra,
        rz_m=rz_m,
        skewness=skewness,
        kurtosis=kurtosis,
        moments=moments,
        asperity=_asperity_or_none(moments),
        moments_x=moments_x,
        moments_y=moments_y,
        n_points=int(r.size),
        cutoff_m=settings.cutoff_m,
        settings=settings,
    )


def _mean_moments(moments: list[SpectralMoments | None]) -> SpectralMoments | None:
    """Average of profile moments, or None if any is undefined."""
    known = [m for m in moments if m is not None]
    if len(known) < len(moments):
        return None
    return SpectralMoments(
        m0=float(np.mean([m.m0 for m in known])),
        m2=float(np.mean([m.m2 for m in known])),
        m4=float(np.mean([m.m4 for m in known])),
    )


def areal_roughness(
    heights_m: ArrayLike,
    spacing_x_m: float,
    spacing_y_m: float,
    *,
    settings: RoughnessSettings = DEFAULT_ROUGHNESS_SETTINGS,
) -> RoughnessFeatures:
    """Areal roughness parameters and spectral moments of a measured height map.

    Parameters
    ----------
    heights_m : array_like
        Height map [m], ``heights_m[j, i]`` at x = i spacing_x, y = j spacing_y.
    spacing_x_m, spacing_y_m : float
        Sample spacings along x (axis 1) and y (axis 0) [m].
    settings : RoughnessSettings
        Form removal (a plane at degree 1) and the areal Gaussian filter's cut-off.

    Returns
    -------
    RoughnessFeatures
        ``kind="areal"``, ``sq_m`` set; ``moments`` is the mean of the row (x) and column (y)
        profile moments, each averaged over its lines, and is None if a line is flat (a texture that
        does not vary along one axis).

    Raises
    ------
    ModelInputError
        Non-finite, empty, not 2D or too small; heights or spacings outside the accepted scales (as
        for :func:`profile_roughness`); a cut-off too long for the map;
        a map flat after form removal.

    References
    ----------
    ISO 25178-2 (Sq, Sa, Sz, Ssk, Sku); ISO 16610-61 (areal Gaussian filter); McCool (1986) via
    models.surfaces.
    """
    z = _as_map(heights_m, spacing_x_m, spacing_y_m)
    scale = float(np.max(np.abs(z)))
    z = remove_form(z, settings.form_degree)
    if settings.cutoff_m is None:
        r = z
    else:
        mean = gaussian_mean_surface(z, spacing_x_m, spacing_y_m, settings.cutoff_m)
        valid = np.isfinite(mean)
        shape = (int(valid.any(axis=1).sum()), int(valid.any(axis=0).sum()))
        r = (z - mean)[valid].reshape(shape)
    moments_x = _mean_moments([_moments_or_none(row, spacing_x_m) for row in r])
    moments_y = _mean_moments([_moments_or_none(column, spacing_y_m) for column in r.T])
    moments = _mean_moments([moments_x, moments_y])
    return _features("areal", r, scale, float(np.ptp(r)), moments, moments_x, moments_y, settings)
