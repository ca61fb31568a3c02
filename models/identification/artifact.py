"""The calibration artifact: versioned JSON, validated field by field on the way in.

Layout (schema_version 1)::

    kind, schema_version, calibration_id (sha256 of everything but the provenance),
    methods, stages, indicators, units,
    normalisation: {margin, ranges: {feature: {min, max}}}          raw units, OFT slope in m/s
    paper:   {features, window, membership_mu, membership_sigma}    {feature: {stage: value}}
    default: {features, window, likelihood, range_lower, range_upper, range_softness,
              gaussian_mean, gaussian_std, spread_floor, contamination, fusion,
              transition_rates_per_s: {"good_lubrication->normal_wear": a, ...},
              initial_probabilities: {stage: p}}
    feature_settings: {...}    the feature extraction settings (versions) the indicators assume
    provenance: {source, scenario, seed, physics_inputs, data_file, data_sha256, lubmon_version,
                 created_at, ...}

Floats are written by json (shortest repr that round-trips), so a load reproduces every bit.
:func:`calibration_from_dict` is the validation an upload goes through: it raises ModelInputError
naming the first offending field.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np

from models.exceptions import ModelInputError
from models.identification.calibration import (
    ARTIFACT_KIND,
    FUSIONS,
    LIKELIHOODS,
    METHODS,
    SCHEMA_VERSION,
    TRANSITIONS,
    Calibration,
    DefaultParameters,
    PaperParameters,
    _check_probabilities,
)
from models.identification.indicators import (
    DEFAULT_FEATURES,
    INDICATORS,
    PAPER_FEATURES,
    RANGE_FEATURES,
    STAGES,
    UNITS,
)

#: Bounds of the parameters in normalised units (0 and 1 are a feature's calibration min and max):
#: means, range limits and the margin within +-NORMALISED_MAX, spreads (sigma, std, softness, the
#: floor) within [SPREAD_MIN, NORMALISED_MAX]. A calibration built from data lies far inside them
#: (the shipped one: 0-1.02 and 0.005-0.38); outside them the Gaussians over- or underflow and an
#: assessment's probabilities come out NaN.
NORMALISED_MAX: Final = 1e3
SPREAD_MIN: Final = 1e-6
#: The fastest stage change a calibration may assume: once a second (the shipped one: once in 24 h).
RATE_MAX_PER_S: Final = 1.0


def _per_stage(rows: tuple[tuple[float, ...], ...], features: Sequence[str]) -> dict[str, dict[str, float]]:
    return {f: dict(zip(STAGES, row, strict=True)) for f, row in zip(features, rows, strict=True)}


def calibration_to_dict(cal: Calibration) -> dict[str, Any]:
    """The JSON-ready artifact (plain dicts, lists, floats and strings)."""
    d: dict[str, Any] = {
        "kind": ARTIFACT_KIND,
        "schema_version": cal.schema_version,
        "methods": list(METHODS),
        "stages": list(STAGES),
        "indicators": list(INDICATORS),
        "units": dict(UNITS),
        "normalisation": {
            "margin": cal.margin,
            "ranges": {
                f: {"min": lo, "max": hi} for f, (lo, hi) in zip(RANGE_FEATURES, cal.ranges, strict=True)
            },
        },
        "paper": {
            "features": list(PAPER_FEATURES),
            "window": cal.paper.window,
            "membership_mu": _per_stage(cal.paper.mu, PAPER_FEATURES),
            "membership_sigma": _per_stage(cal.paper.sigma, PAPER_FEATURES),
        },
        "default": {
            "features": list(DEFAULT_FEATURES),
            "window": cal.default.window,
            "likelihood": cal.default.likelihood,
            "range_lower": _per_stage(cal.default.range_lower, DEFAULT_FEATURES),
            "range_upper": _per_stage(cal.default.range_upper, DEFAULT_FEATURES),
            "range_softness": _per_stage(cal.default.range_softness, DEFAULT_FEATURES),
            "gaussian_mean": _per_stage(cal.default.mean, DEFAULT_FEATURES),
            "gaussian_std": _per_stage(cal.default.std, DEFAULT_FEATURES),
            "spread_floor": cal.default.spread_floor,
            "contamination": cal.default.contamination,
            "fusion": cal.default.fusion,
            "transition_rates_per_s": dict(zip(TRANSITIONS, cal.default.transition_rates_per_s, strict=True)),
            "initial_probabilities": dict(zip(STAGES, cal.default.initial_probabilities, strict=True)),
        },
        "feature_settings": dict(cal.feature_settings),
        "provenance": dict(cal.provenance),
    }
    return d


def calibration_fingerprint(artifact: Mapping[str, Any]) -> str:
    """sha256 (hex) of the canonical JSON of an artifact without its provenance and fingerprint."""
    body = {k: v for k, v in artifact.items() if k not in ("provenance", "calibration_id")}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def calibration_to_json(cal: Calibration) -> str:
    """The artifact as JSON text, with its ``calibration_id`` (fingerprint); floats round-trip exactly."""
    d = calibration_to_dict(cal)
    d["calibration_id"] = calibration_fingerprint(d)
    return json.dumps(d, indent=2, sort_keys=False, allow_nan=False) + "\n"


def calibration_from_json(text: str) -> Calibration:
    """Parse and validate an artifact (ModelInputError on any problem)."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelInputError(f"calibration is not valid JSON: {exc}") from None
    return calibration_from_dict(d)


def _get(d: Any, path: str) -> Any:
    cur = d
    for key in path.split("."):
        if not isinstance(cur, Mapping) or key not in cur:
            raise ModelInputError(f"calibration.{path} is missing")
        cur = cur[key]
    return cur


def _num(
    d: Any,
    path: str,
    *,
    positive: bool = False,
    nonneg: bool = False,
    at_least: float | None = None,
    at_most: float | None = None,
) -> float:
    v = _get(d, path)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ModelInputError(f"calibration.{path} must be a finite number, got {v!r}")
    if positive and not v > 0:
        raise ModelInputError(f"calibration.{path} must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ModelInputError(f"calibration.{path} must be >= 0, got {v!r}")
    if at_least is not None and v < at_least:
        raise ModelInputError(f"calibration.{path} must be >= {at_least:g}, got {v!r}")
    if at_most is not None and v > at_most:
        raise ModelInputError(f"calibration.{path} must be <= {at_most:g}, got {v!r}")
    return float(v)


def _int(d: Any, path: str, minimum: int) -> int:
    v = _get(d, path)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ModelInputError(f"calibration.{path} must be an integer >= {minimum}, got {v!r}")
    return v


def _table(d: Any, path: str, features: Sequence[str], *, positive: bool) -> tuple[tuple[float, ...], ...]:
    """A {feature: {stage: value}} table in normalised units: a spread (``positive``) within
    [SPREAD_MIN, NORMALISED_MAX], any other value within +-NORMALISED_MAX."""
    least = SPREAD_MIN if positive else -NORMALISED_MAX
    return tuple(
        tuple(
            _num(d, f"{path}.{f}.{s}", positive=positive, at_least=least, at_most=NORMALISED_MAX)
            for s in STAGES
        )
        for f in features
    )


def _names(d: Any, path: str, expected: Sequence[str] | Mapping[str, str]) -> None:
    value = _get(d, path)
    want: Any = dict(expected) if isinstance(expected, Mapping) else list(expected)
    if type(value) is not type(want) or value != want:
        raise ModelInputError(f"calibration.{path} must be {want}, got {value!r}")


def calibration_from_dict(d: Any) -> Calibration:
    """Validate an artifact (as parsed from JSON) and build the Calibration.

    Raises ModelInputError with the path of the first offending field: wrong kind or schema version,
    missing key, non-finite or out-of-domain number, a range with min >= max, probabilities that do not
    sum to 1, or a ``calibration_id`` that does not match the parameters.
    """
    if not isinstance(d, Mapping):
        raise ModelInputError("calibration must be a JSON object")
    if d.get("kind") != ARTIFACT_KIND:
        raise ModelInputError(f"calibration.kind must be {ARTIFACT_KIND!r}")
    if d.get("schema_version") != SCHEMA_VERSION:
        raise ModelInputError(
            f"calibration.schema_version {d.get('schema_version')!r} is not supported "
            f"(expected {SCHEMA_VERSION})"
        )
    _names(d, "methods", METHODS)
    _names(d, "stages", STAGES)
    _names(d, "units", UNITS)
    _names(d, "indicators", INDICATORS)
    _names(d, "paper.features", PAPER_FEATURES)
    _names(d, "default.features", DEFAULT_FEATURES)
    ranges = []
    for f in RANGE_FEATURES:
        lo = _num(d, f"normalisation.ranges.{f}.min")
        hi = _num(d, f"normalisation.ranges.{f}.max")
        if not hi > lo:
            raise ModelInputError(f"calibration.normalisation.ranges.{f}: max must be > min")
        if not math.isfinite(hi - lo):
            raise ModelInputError(f"calibration.normalisation.ranges.{f}: max - min must be finite")
        ranges.append((lo, hi))
    likelihood = str(_get(d, "default.likelihood"))
    if likelihood not in LIKELIHOODS:
        raise ModelInputError(f"calibration.default.likelihood must be one of {', '.join(LIKELIHOODS)}")
    lower = _table(d, "default.range_lower", DEFAULT_FEATURES, positive=False)
    upper = _table(d, "default.range_upper", DEFAULT_FEATURES, positive=False)
    if (np.asarray(upper) < np.asarray(lower)).any():
        raise ModelInputError("calibration.default.range_upper must be >= range_lower for every entry")
    fusion = _get(d, "default.fusion")
    if fusion not in FUSIONS:
        raise ModelInputError(f"calibration.default.fusion must be one of {', '.join(FUSIONS)}")
    contamination = _num(d, "default.contamination", nonneg=True)
    if contamination >= 1.0:
        raise ModelInputError("calibration.default.contamination must be < 1")
    init = tuple(_num(d, f"default.initial_probabilities.{s}", nonneg=True) for s in STAGES)
    _check_probabilities(init, "calibration.default.initial_probabilities")
    for key in ("feature_settings", "provenance"):
        if not isinstance(_get(d, key), Mapping):
            raise ModelInputError(f"calibration.{key} must be an object")
    cal = Calibration(
        ranges=tuple(ranges),
        margin=_num(d, "normalisation.margin", positive=True, at_most=NORMALISED_MAX),
        paper=PaperParameters(
            window=_int(d, "paper.window", 2),
            mu=_table(d, "paper.membership_mu", PAPER_FEATURES, positive=False),
            sigma=_table(d, "paper.membership_sigma", PAPER_FEATURES, positive=True),
        ),
        default=DefaultParameters(
            window=_int(d, "default.window", 2),
            likelihood=likelihood,
            mean=_table(d, "default.gaussian_mean", DEFAULT_FEATURES, positive=False),
            std=_table(d, "default.gaussian_std", DEFAULT_FEATURES, positive=True),
            range_lower=lower,
            range_upper=upper,
            range_softness=_table(d, "default.range_softness", DEFAULT_FEATURES, positive=True),
            spread_floor=_num(d, "default.spread_floor", at_least=SPREAD_MIN, at_most=NORMALISED_MAX),
            contamination=contamination,
            fusion=str(fusion),
            transition_rates_per_s=(
                _num(
                    d, f"default.transition_rates_per_s.{TRANSITIONS[0]}", nonneg=True, at_most=RATE_MAX_PER_S
                ),
                _num(
                    d, f"default.transition_rates_per_s.{TRANSITIONS[1]}", nonneg=True, at_most=RATE_MAX_PER_S
                ),
            ),
            initial_probabilities=init,  # type: ignore[arg-type]
        ),
        feature_settings=dict(_get(d, "feature_settings")),
        provenance=dict(_get(d, "provenance")),
    )
    if "calibration_id" in d and d["calibration_id"] != calibration_fingerprint(calibration_to_dict(cal)):
        raise ModelInputError(
            "calibration.calibration_id does not match its parameters (edited or corrupted)"
        )
    return cal


def load_default_calibration() -> Calibration:
    """The calibration shipped with lubmon (models/identification/data/default_calibration.json).

    This reads a package resource, the one read this package does; see its provenance for the data.
    """
    from importlib import resources

    text = resources.files("models.identification.data").joinpath("default_calibration.json").read_text()
    return calibration_from_json(text)
