"""Lubricant film thickness from the ultrasonic reflection coefficient (quasi-static spring model).

A lubricant film much thinner than the ultrasonic wavelength behaves as a spring of stiffness per unit
area K = rho c^2 / h = B / h between the two solids (Tattersall 1973). A normally incident plane wave of
angular frequency omega is then reflected with the complex coefficient

    R = (z1 - z2 + i omega z1 z2 / K) / (z1 + z2 + i omega z1 z2 / K),

where z1 is the impedance of the solid the wave travels in and z2 that of the solid across the film.
Inverting |R| gives the thickness in closed form (Dwyer-Joyce, Drinkwater & Donohoe 2003):

    similar solids (z1 = z2 = z):  h = B / (pi f z) sqrt(R^2 / (1 - R^2))
    dissimilar solids:             h = B / (pi f z1 z2) sqrt((R^2 (z1+z2)^2 - (z1-z2)^2) / (4 (1 - R^2)))

The inversion is defined only for (z1 - z2)/(z1 + z2) < |R| < 1 (the zero-film and the infinitely thick
limits); in practice |R| is resolved between about 0.1 and 0.9. The spring model also needs the film to be
thin against the wavelength in the oil, lambda = c / f. Every reading is checked against these limits and
the result carries per-frequency flags instead of a silent number.

References
----------
Tattersall, H. G. (1973). The ultrasonic pulse-echo technique as applied to adhesion testing.
J. Phys. D: Appl. Phys. 6, 819-832.
Dwyer-Joyce, R. S., Drinkwater, B. W., Donohoe, C. J. (2003). The measurement of lubricant-film
thickness using ultrasound. Proc. R. Soc. Lond. A 459, 957-976.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.exceptions import ModelInputError

#: Practical band of reflection coefficients that a pulse-echo system resolves (Dwyer-Joyce et al. 2003).
DEFAULT_MIN_PRACTICAL_REFLECTION = 0.1
DEFAULT_MAX_PRACTICAL_REFLECTION = 0.9
#: Largest film thickness, as a fraction of the wavelength in the oil, at which the spring model is used.
#: Against the full three-layer (standing wave) model for steel/oil/steel the spring-model thickness is
#: 0.5 % low at 0.025, 1.7 % low at 0.05 and 6.5 % low at 0.1 (docs/science/ultrasonic.md).
DEFAULT_MAX_THICKNESS_TO_WAVELENGTH = 0.05
#: A passed-through thickness outside this range is treated as a unit or sensor error [m].
DEFAULT_MIN_PLAUSIBLE_THICKNESS_M = 1e-10
DEFAULT_MAX_PLAUSIBLE_THICKNESS_M = 1e-3

#: Accepted material properties and frequencies: far beyond real oils, metals and transducers either way
#: (density [kg/m^3], speed of sound [m/s], impedance [kg/(m^2 s)], frequency [Hz]). Outside them the
#: spring model's products and quotients overflow or underflow double precision.
DENSITY_RANGE_KG_M3 = (1e-3, 1e5)
SOUND_SPEED_RANGE_M_S = (1.0, 1e5)
IMPEDANCE_RANGE_KG_M2_S = (DENSITY_RANGE_KG_M3[0] * SOUND_SPEED_RANGE_M_S[0], 1e10)
FREQUENCY_RANGE_HZ = (1.0, 1e12)

SpectrumEstimate = Literal["least_squares", "median"]
_ScalarT = TypeVar("_ScalarT", bound=np.generic)


@dataclass(frozen=True)
class UltrasonicSettings:
    """Versioned settings of the ultrasonic film-thickness feature; stored with every result.

    Attributes
    ----------
    version : str
        Identifier of these settings; change it whenever a value below changes meaning.
    min_practical_reflection, max_practical_reflection : float
        Band of |R| [-] that the measurement resolves; values outside are flagged.
    max_thickness_to_wavelength : float
        Largest h / lambda_oil [-] accepted as a thin film; thicker values are flagged.
    spectrum_estimate : {"least_squares", "median"}
        How per-frequency thicknesses combine. ``"least_squares"`` fits the spring model's linear law
        q(f) = (pi z1 z2 h / B) f through the origin over the valid band, which gives
        h = sum(h_i f_i^2) / sum(f_i^2); ``"median"`` takes the median of the valid h_i.
    min_plausible_thickness_m, max_plausible_thickness_m : float
        Range accepted by :func:`film_thickness_passthrough` [m].
    """

    version: str = "ultrasonic-1"
    min_practical_reflection: float = DEFAULT_MIN_PRACTICAL_REFLECTION
    max_practical_reflection: float = DEFAULT_MAX_PRACTICAL_REFLECTION
    max_thickness_to_wavelength: float = DEFAULT_MAX_THICKNESS_TO_WAVELENGTH
    spectrum_estimate: SpectrumEstimate = "least_squares"
    min_plausible_thickness_m: float = DEFAULT_MIN_PLAUSIBLE_THICKNESS_M
    max_plausible_thickness_m: float = DEFAULT_MAX_PLAUSIBLE_THICKNESS_M

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_practical_reflection < self.max_practical_reflection <= 1.0:
            raise ModelInputError(
                "practical reflection band must satisfy 0 <= min < max <= 1, got "
                f"[{self.min_practical_reflection}, {self.max_practical_reflection}]"
            )
        if not (np.isfinite(self.max_thickness_to_wavelength) and self.max_thickness_to_wavelength > 0):
            raise ModelInputError("max_thickness_to_wavelength must be a positive fraction")
        if self.spectrum_estimate not in ("least_squares", "median"):
            raise ModelInputError(
                f"spectrum_estimate must be 'least_squares' or 'median', got {self.spectrum_estimate!r}"
            )
        if not 0.0 < self.min_plausible_thickness_m < self.max_plausible_thickness_m < np.inf:
            raise ModelInputError("plausible thickness range must satisfy 0 < min < max < inf [m]")


DEFAULT_ULTRASONIC_SETTINGS = UltrasonicSettings()


@dataclass(frozen=True)
class AcousticMedium:
    """Density and longitudinal speed of sound of a material.

    Attributes
    ----------
    density_kg_m3 : float
        Density [kg/m^3].
    sound_speed_m_s : float
        Longitudinal speed of sound [m/s].
    """

    density_kg_m3: float
    sound_speed_m_s: float

    def __post_init__(self) -> None:
        for name, limits in (
            ("density_kg_m3", DENSITY_RANGE_KG_M3),
            ("sound_speed_m_s", SOUND_SPEED_RANGE_M_S),
        ):
            object.__setattr__(self, name, _within(_positive_number(getattr(self, name), name), name, limits))

    @classmethod
    def from_bulk_modulus(cls, bulk_modulus_pa: float, density_kg_m3: float) -> AcousticMedium:
        """A fluid given by its bulk modulus B [Pa] and density [kg/m^3]: c = sqrt(B / rho).

        The density is needed beside B because the thin-film check uses the wavelength c / f.
        """
        modulus = _positive_number(bulk_modulus_pa, "bulk_modulus_pa")
        density = _positive_number(density_kg_m3, "density_kg_m3")
        return cls(density, float(np.sqrt(modulus / density)))

    @property
    def impedance_kg_m2_s(self) -> float:
        """Acoustic impedance z = rho c [kg/(m^2 s)]."""
        return self.density_kg_m3 * self.sound_speed_m_s

    @property
    def bulk_modulus_pa(self) -> float:
        """Bulk (longitudinal) modulus B = rho c^2 [Pa]."""
        return self.density_kg_m3 * self.sound_speed_m_s**2


Solid = AcousticMedium | float


@dataclass(frozen=True, eq=False)
class FilmThicknessResult:
    """Film thickness from one reflection coefficient or a spectrum, with validity flags.

    Per-frequency arrays have one entry per input frequency (one for a single value, none for a
    passed-through thickness).

    Attributes
    ----------
    thickness_m : float
        Combined thickness over the valid band [m]; NaN when no frequency is valid.
    valid : bool
        True when ``thickness_m`` rests on at least one frequency with no flag raised.
    passthrough : bool
        True when the thickness was measured elsewhere and only validated here.
    frequency_hz : numpy.ndarray
        Frequencies [Hz].
    reflection_magnitude : numpy.ndarray
        |R| as given [-].
    thickness_per_frequency_m : numpy.ndarray
        Spring-model thickness at each frequency [m]; NaN where |R| is out of range.
    reflection_out_of_range : numpy.ndarray of bool
        |R| <= |z1 - z2| / (z1 + z2) or |R| >= 1: no film thickness corresponds.
    reflection_outside_practical_range : numpy.ndarray of bool
        |R| outside the settings' practical band.
    film_not_thin : numpy.ndarray of bool
        h above ``max_thickness_to_wavelength`` times the wavelength in the oil at that frequency.
    used : numpy.ndarray of bool
        Frequencies that entered ``thickness_m``.
    thickness_scatter_m : float
        Standard deviation of the used per-frequency thicknesses [m] (0 for one, NaN for none); the
        spring model predicts a thickness independent of frequency, so a large scatter means a poor fit.
    settings : UltrasonicSettings
        Settings the result was computed with.
    """

    thickness_m: float
    valid: bool
    passthrough: bool
    frequency_hz: NDArray[np.float64]
    reflection_magnitude: NDArray[np.float64]
    thickness_per_frequency_m: NDArray[np.float64]
    reflection_out_of_range: NDArray[np.bool_]
    reflection_outside_practical_range: NDArray[np.bool_]
    film_not_thin: NDArray[np.bool_]
    used: NDArray[np.bool_]
    thickness_scatter_m: float
    settings: UltrasonicSettings = field(default=DEFAULT_ULTRASONIC_SETTINGS)

    @property
    def settings_version(self) -> str:
        """Version of the settings the result was computed with."""
        return self.settings.version

    @property
    def flags(self) -> tuple[str, ...]:
        """Names of the flags raised at any frequency, for storage beside the thickness."""
        names = ("reflection_out_of_range", "reflection_outside_practical_range", "film_not_thin")
        raised = [name for name in names if bool(np.any(getattr(self, name)))]
        if not self.valid:
            raised.append("no_valid_frequency")
        return tuple(raised)


def _positive_number(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ModelInputError(f"{name} must be a number, got {type(value).__name__}")
    number = float(value)
    if not (np.isfinite(number) and number > 0):
        raise ModelInputError(f"{name} must be a positive finite number, got {value!r}")
    return number


def _within(number: float, name: str, limits: tuple[float, float]) -> float:
    low, high = limits
    if not low <= number <= high:
        raise ModelInputError(f"{name} = {number:g} is outside the accepted range {low:g} to {high:g}")
    return number


def _impedance(solid: Solid, name: str) -> float:
    if isinstance(solid, AcousticMedium):
        return solid.impedance_kg_m2_s
    label = f"{name} impedance [kg/(m^2 s)]"
    return _within(_positive_number(solid, label), label, IMPEDANCE_RANGE_KG_M2_S)


def _impedances(solid_1: Solid, solid_2: Solid | None) -> tuple[float, float]:
    z1 = _impedance(solid_1, "solid_1")
    z2 = z1 if solid_2 is None else _impedance(solid_2, "solid_2")
    return z1, z2


def _as_vector(values: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelInputError(f"{name} must be numeric: {exc}") from exc
    if array.ndim > 1:
        raise ModelInputError(f"{name} must be a single value or a 1D spectrum, got shape {array.shape}")
    array = np.atleast_1d(array)
    if array.size == 0:
        raise ModelInputError(f"{name} is empty")
    if not np.all(np.isfinite(array)):
        raise ModelInputError(f"{name} must be finite (found NaN or Inf)")
    return array


def _check_lubricant(lubricant: AcousticMedium) -> None:
    if not isinstance(lubricant, AcousticMedium):
        raise ModelInputError("lubricant must be an AcousticMedium (density and speed of sound)")


def reflection_coefficient(
    thickness_m: ArrayLike,
    frequency_hz: ArrayLike,
    lubricant: AcousticMedium,
    solid_1: Solid,
    solid_2: Solid | None = None,
) -> NDArray[np.complex128]:
    """Complex reflection coefficient of a thin lubricant layer by the quasi-static spring model.

    Parameters
    ----------
    thickness_m : array_like
        Film thickness h >= 0 [m]; h = 0 gives the bare-interface value (z1 - z2) / (z1 + z2).
    frequency_hz : array_like
        Frequency f > 0 [Hz]; broadcasts against ``thickness_m``.
    lubricant : AcousticMedium
        The film's density [kg/m^3] and speed of sound [m/s]; K = rho c^2 / h [Pa/m].
    solid_1 : AcousticMedium or float
        Solid carrying the incident wave, or its impedance [kg/(m^2 s)].
    solid_2 : AcousticMedium or float, optional
        Solid across the film; None means the same as ``solid_1``.

    Returns
    -------
    numpy.ndarray of complex
        R = (z1 - z2 + i omega z1 z2 / K) / (z1 + z2 + i omega z1 z2 / K) [-].

    References
    ----------
    Tattersall (1973); Dwyer-Joyce, Drinkwater & Donohoe (2003), spring model of a thin layer.
    """
    _check_lubricant(lubricant)
    z1, z2 = _impedances(solid_1, solid_2)
    h = np.asarray(thickness_m, dtype=float)
    f = np.asarray(frequency_hz, dtype=float)
    if h.size == 0 or f.size == 0:
        raise ModelInputError("thickness_m and frequency_hz must not be empty")
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(f))):
        raise ModelInputError("thickness_m and frequency_hz must be finite (found NaN or Inf)")
    if np.any(h < 0):
        raise ModelInputError("film thickness must be non-negative [m]")
    if np.any(f <= 0):
        raise ModelInputError("frequency must be positive [Hz]")
    try:
        h, f = np.broadcast_arrays(h, f)
    except ValueError as exc:
        raise ModelInputError(f"thickness_m and frequency_hz do not broadcast: {exc}") from exc
    # omega z1 z2 / K with K = B / h, written so that h = 0 needs no division.
    coupling = 2.0 * np.pi * f * z1 * z2 * h / lubricant.bulk_modulus_pa
    return np.asarray((z1 - z2 + 1j * coupling) / (z1 + z2 + 1j * coupling), dtype=complex)


def reflection_from_film_thickness(
    thickness_m: ArrayLike,
    frequency_hz: ArrayLike,
    lubricant: AcousticMedium,
    solid_1: Solid,
    solid_2: Solid | None = None,
) -> NDArray[np.float64]:
    """Reflection coefficient magnitude |R| of a thin lubricant layer (spring model).

    Parameters and references as :func:`reflection_coefficient`, of which this is the modulus.

    Returns
    -------
    numpy.ndarray
        |R| [-], shaped as ``thickness_m`` and ``frequency_hz`` broadcast together.
    """
    return np.abs(reflection_coefficient(thickness_m, frequency_hz, lubricant, solid_1, solid_2))


def _thickness_per_frequency(
    r: NDArray[np.float64], f: NDArray[np.float64], bulk_modulus_pa: float, z1: float, z2: float
) -> NDArray[np.float64]:
    h = np.full(r.shape, np.nan)
    zero_film = abs(z1 - z2) / (z1 + z2)
    inside = (r > zero_film) & (r < 1.0)
    ri, fi = r[inside], f[inside]
    if z1 == z2:
        # Same law as the dissimilar one with z1 = z2, without the cancellation of its numerator.
        h[inside] = bulk_modulus_pa / (np.pi * fi * z1) * ri / np.sqrt(1.0 - ri**2)
    else:
        numerator = (ri * (z1 + z2)) ** 2 - (z1 - z2) ** 2
        h[inside] = bulk_modulus_pa / (np.pi * fi * z1 * z2) * np.sqrt(numerator / (4.0 * (1.0 - ri**2)))
    return h


def film_thickness_from_reflection(
    reflection_magnitude: ArrayLike,
    frequency_hz: ArrayLike,
    lubricant: AcousticMedium,
    solid_1: Solid,
    solid_2: Solid | None = None,
    *,
    settings: UltrasonicSettings = DEFAULT_ULTRASONIC_SETTINGS,
) -> FilmThicknessResult:
    """Lubricant film thickness from the measured reflection coefficient magnitude.

    Parameters
    ----------
    reflection_magnitude : float or array_like
        |R| [-], one value or one per frequency of a spectrum. A value outside the physical range is
        flagged, not rejected; a negative value is not a magnitude and is rejected.
    frequency_hz : float or array_like
        Frequency of each |R| [Hz]; same length as ``reflection_magnitude``.
    lubricant : AcousticMedium
        Film density [kg/m^3] and speed of sound [m/s] (or built from a bulk modulus [Pa]).
    solid_1 : AcousticMedium or float
        Solid carrying the incident wave, or its impedance [kg/(m^2 s)].
    solid_2 : AcousticMedium or float, optional
        Solid across the film; None for similar solids.
    settings : UltrasonicSettings
        Validity limits and the way a spectrum is combined.

    Returns
    -------
    FilmThicknessResult

    Raises
    ------
    ModelInputError
        Non-finite, empty, multi-dimensional or negative |R|; non-positive or non-finite frequency, or
        one outside ``FREQUENCY_RANGE_HZ``; mismatched lengths; non-positive material properties, or
        ones outside ``DENSITY_RANGE_KG_M3``, ``SOUND_SPEED_RANGE_M_S``, ``IMPEDANCE_RANGE_KG_M2_S``.

    References
    ----------
    Dwyer-Joyce, Drinkwater & Donohoe (2003): the spring-model inversion for similar and for
    dissimilar solids quoted in the module docstring.
    """
    _check_lubricant(lubricant)
    z1, z2 = _impedances(solid_1, solid_2)
    r = _as_vector(reflection_magnitude, "reflection_magnitude")
    f = _as_vector(frequency_hz, "frequency_hz")
    if r.shape != f.shape:
        raise ModelInputError(
            f"reflection_magnitude has {r.size} values but frequency_hz has {f.size}: give one frequency "
            "per reflection coefficient"
        )
    if np.any(r < 0):
        raise ModelInputError("reflection_magnitude is a magnitude and must be non-negative")
    if np.any(f <= 0):
        raise ModelInputError("frequency_hz must be positive [Hz]")
    low, high = FREQUENCY_RANGE_HZ
    if np.any((f < low) | (f > high)):
        raise ModelInputError(f"frequency_hz must lie in the accepted range {low:g} Hz to {high:g} Hz")

    h = _thickness_per_frequency(r, f, lubricant.bulk_modulus_pa, z1, z2)
    out_of_range = ~np.isfinite(h)
    outside_practical = (r < settings.min_practical_reflection) | (r > settings.max_practical_reflection)
    wavelength_m = lubricant.sound_speed_m_s / f
    not_thin = np.isfinite(h) & (h > settings.max_thickness_to_wavelength * wavelength_m)
    used = ~(out_of_range | outside_practical | not_thin)

    if np.any(used):
        hu, fu = h[used], f[used]
        if settings.spectrum_estimate == "median":
            thickness = float(np.median(hu))
        else:
            thickness = float(np.sum(hu * fu**2) / np.sum(fu**2))
        scatter = float(np.std(hu))
    else:
        thickness, scatter = float("nan"), float("nan")
    return FilmThicknessResult(
        thickness_m=thickness,
        valid=bool(np.any(used)),
        passthrough=False,
        frequency_hz=_frozen(f),
        reflection_magnitude=_frozen(r),
        thickness_per_frequency_m=_frozen(h),
        reflection_out_of_range=_frozen(out_of_range),
        reflection_outside_practical_range=_frozen(outside_practical),
        film_not_thin=_frozen(not_thin),
        used=_frozen(used),
        thickness_scatter_m=scatter,
        settings=settings,
    )


def film_thickness_passthrough(
    thickness_m: float, *, settings: UltrasonicSettings = DEFAULT_ULTRASONIC_SETTINGS
) -> FilmThicknessResult:
    """Validate a film thickness measured elsewhere and wrap it in the same result type.

    Parameters
    ----------
    thickness_m : float
        Film thickness [m].
    settings : UltrasonicSettings
        Supplies the plausible range.

    Returns
    -------
    FilmThicknessResult
        ``passthrough=True``, empty per-frequency arrays.

    Raises
    ------
    ModelInputError
        Not a finite positive number, or outside the plausible range (a unit error: micrometres or
        nanometres sent as metres).
    """
    value = _positive_number(thickness_m, "thickness_m")
    if not settings.min_plausible_thickness_m <= value <= settings.max_plausible_thickness_m:
        raise ModelInputError(
            f"thickness_m = {value!r} m is outside the plausible range "
            f"[{settings.min_plausible_thickness_m}, {settings.max_plausible_thickness_m}] m; "
            "is it in another unit?"
        )
    empty = _frozen(np.empty(0))
    no_flags = _frozen(np.zeros(0, dtype=bool))
    return FilmThicknessResult(
        thickness_m=value,
        valid=True,
        passthrough=True,
        frequency_hz=empty,
        reflection_magnitude=empty,
        thickness_per_frequency_m=empty,
        reflection_out_of_range=no_flags,
        reflection_outside_practical_range=no_flags,
        film_not_thin=no_flags,
        used=no_flags,
        thickness_scatter_m=0.0,
        settings=settings,
    )


def _frozen(array: NDArray[_ScalarT]) -> NDArray[_ScalarT]:
    copy = array.copy()
    copy.setflags(write=False)
    return copy
