"""Fuzzing the feature functions with hostile arrays: they answer or raise ModelInputError, nothing else.

Hypothesis feeds ``vibration_features``, ``profile_roughness``, ``areal_roughness`` and the ultrasonic
film functions arrays of any length with NaN, infinities, denormals, huge and tiny magnitudes,
constant runs and wrong shapes, and sample rates, spacings and material properties over the whole
float range. A function may refuse with :class:`ModelInputError` (the service answers it with a 422
problem); any other exception, a hang (pytest-timeout) or a non-finite number in a result it calls
valid is a failure.

Bounded: ``MAX_EXAMPLES`` examples per function, no per-example deadline (the machine is shared), and a
timeout per test; about 30 s in all. The example counts are reported in the terminal summary under
"Fuzzing". benchmarks/fuzz_features.py runs the same targets for longer under atheris.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from models.exceptions import ModelInputError
from models.features.roughness import areal_roughness, profile_roughness
from models.features.ultrasonic import (
    AcousticMedium,
    film_thickness_from_reflection,
    film_thickness_passthrough,
)
from models.features.vibration import vibration_features

MAX_EXAMPLES = 150
pytestmark = pytest.mark.timeout(300)
FUZZ = settings(max_examples=MAX_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Values that break naive numerics: non-finite, denormal, the float limits, and exact zeros.
SPECIALS = [
    math.nan,
    math.inf,
    -math.inf,
    5e-324,
    -5e-324,
    2.2250738585072014e-308,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    0.0,
    -0.0,
    1e-300,
    1e300,
]
any_float = st.one_of(st.sampled_from(SPECIALS), st.floats(allow_nan=True, allow_infinity=True))


def mostly(plausible: st.SearchStrategy[Any], hostile: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """``plausible`` three times in four, so most examples get past validation into the numerics."""
    return st.integers(0, 3).flatmap(lambda pick: hostile if pick == 3 else plausible)


# At 2-4 kHz a window of 2560 samples or more has the three Welch segments the CRF band needs.
rate_hz = mostly(st.floats(2_000.0, 4_000.0), any_float)
spacing_m = mostly(st.floats(1e-7, 1e-5), any_float)


@st.composite
def hostile_arrays(draw: st.DrawFn, *, min_size: int, max_size: int) -> NDArray[np.float64]:
    """Gaussian noise (seeded by Hypothesis) at any scale, with specials, runs and spikes put in."""
    size = draw(mostly(st.integers(min_size, max_size), st.integers(0, max_size)))
    if min_size == max_size:
        size = min_size
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    scale = draw(mostly(st.floats(1e-9, 1e3), any_float))
    with np.errstate(all="ignore"):
        x = rng.standard_normal(size) * scale
    for _ in range(draw(mostly(st.just(0), st.integers(1, 4)))):
        if size == 0:
            break
        start = draw(st.integers(0, size - 1))
        length = draw(st.integers(1, max(1, size // 4)))
        x[start : start + length] = draw(any_float)
    return x


def _reason(exc: ModelInputError) -> str:
    """The refusal's message without its numbers, so Hypothesis' statistics group refusals by kind."""
    return re.sub(r"[-+]?\d[\d.e+-]*|'[^']*'|\([^)]*\)", "#", str(exc))[:60]


def _all_finite(*values: Any) -> bool:
    return all(np.isfinite(np.asarray(value, dtype=float)).all() for value in values)


@FUZZ
@given(
    samples=hostile_arrays(min_size=2_560, max_size=6_000),
    rate=rate_hz,
    unit=mostly(st.sampled_from(["m/s2", "g", "m/s^2"]), st.just("mm/s")),
)
def test_vibration_features_answer_or_refuse(
    samples: NDArray[np.float64], rate: float, unit: str, fuzz_report: Any
) -> None:
    fuzz_report.count("hypothesis (features)", "vibration_features")
    try:
        result = vibration_features(samples, rate, unit=unit)
    except ModelInputError as exc:
        event(f"refused: {_reason(exc)}")
        return
    event("answered")
    assert 0.0 < result.crf_hz < rate / 2.0, result.crf_hz
    assert _all_finite(result.crfa, result.band_power, result.rms_m_s2, result.prominence_db)
    assert result.crfa > 0.0
    assert _all_finite(result.frequencies_hz, result.psd)


@FUZZ
@given(heights=hostile_arrays(min_size=16, max_size=3_000), spacing=spacing_m)
def test_profile_roughness_answers_or_refuses(
    heights: NDArray[np.float64], spacing: float, fuzz_report: Any
) -> None:
    fuzz_report.count("hypothesis (features)", "profile_roughness")
    try:
        result = profile_roughness(heights, spacing)
    except ModelInputError as exc:
        event(f"refused: {_reason(exc)}")
        return
    event("answered")
    assert result.rq_m is not None
    assert _all_finite(result.rq_m, result.ra_m, result.rz_m)
    assert result.rq_m > 0.0


@FUZZ
@given(
    heights=hostile_arrays(min_size=25, max_size=2_500),
    columns=st.integers(1, 60),
    spacing_x=spacing_m,
    spacing_y=spacing_m,
)
def test_areal_roughness_answers_or_refuses(
    heights: NDArray[np.float64], columns: int, spacing_x: float, spacing_y: float, fuzz_report: Any
) -> None:
    fuzz_report.count("hypothesis (features)", "areal_roughness")
    rows = heights.size // columns
    surface = heights[: rows * columns].reshape(rows, columns) if rows else heights
    try:
        result = areal_roughness(surface, spacing_x, spacing_y)
    except ModelInputError as exc:
        event(f"refused: {_reason(exc)}")
        return
    event("answered")
    assert result.sq_m is not None
    assert _all_finite(result.sq_m, result.ra_m, result.rz_m)
    assert result.sq_m > 0.0


property_value = mostly(st.floats(1.0, 1e4), any_float)


@st.composite
def reflection_spectra(draw: st.DrawFn) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """|R| (mostly inside [0, 1)) and frequencies [Hz] (mostly 1-50 MHz), of one length or two."""
    n = draw(st.integers(1, 64))
    with np.errstate(all="ignore"):
        magnitude = np.abs(draw(hostile_arrays(min_size=n, max_size=n))) % 1.0  # NaN and inf stay
        frequency = np.abs(draw(hostile_arrays(min_size=n, max_size=n)))
        frequency *= draw(mostly(st.floats(1e6, 5e7), any_float))
    return magnitude, frequency


@FUZZ
@given(
    spectrum=reflection_spectra(),
    lubricant=st.tuples(property_value, property_value),
    solid_1=st.one_of(property_value.map(lambda z: z * 1e3), st.tuples(property_value, property_value)),
    solid_2=st.one_of(st.none(), property_value.map(lambda z: z * 1e3)),
)
def test_film_thickness_answers_or_refuses(
    spectrum: tuple[NDArray[np.float64], NDArray[np.float64]],
    lubricant: tuple[float, float],
    solid_1: float | tuple[float, float],
    solid_2: float | None,
    fuzz_report: Any,
) -> None:
    fuzz_report.count("hypothesis (features)", "film_thickness_from_reflection")
    try:
        oil = AcousticMedium(*lubricant)
        solid = AcousticMedium(*solid_1) if isinstance(solid_1, tuple) else solid_1
        result = film_thickness_from_reflection(*spectrum, oil, solid, solid_2)
    except ModelInputError as exc:
        event(f"refused: {_reason(exc)}")
        return
    event("answered" if result.valid else "answered, not valid")
    if result.valid:
        assert _all_finite(result.thickness_m, result.thickness_scatter_m)
        assert result.thickness_m > 0.0


@FUZZ
@given(thickness=mostly(st.floats(1e-9, 1e-4), any_float))
def test_film_passthrough_answers_or_refuses(thickness: float, fuzz_report: Any) -> None:
    fuzz_report.count("hypothesis (features)", "film_thickness_passthrough")
    try:
        result = film_thickness_passthrough(thickness)
    except ModelInputError as exc:
        event(f"refused: {_reason(exc)}")
        return
    event("answered")
    assert result.valid
    assert result.thickness_m == thickness
