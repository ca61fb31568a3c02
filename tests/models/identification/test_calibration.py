"""Calibration estimates (eqs 19, 24 and the default's range tables) and the JSON artifact contract."""

from __future__ import annotations

import copy
import itertools
import json
import math
from typing import Any

import numpy as np
import pytest

from models.exceptions import ModelInputError
from models.identification import (
    Calibration,
    CalibrationSettings,
    artifact,
    build_calibration,
    calibration_from_dict,
    calibration_from_json,
    calibration_to_dict,
    calibration_to_json,
    labelled_samples,
    with_prior,
)
from models.identification.calibration import calibration_features
from models.identification.indicators import RANGE_FEATURES
from models.identification.streaming import ClassifierState
from models.identification.tables import labelled_samples_from_columns


def test_ranges_are_the_calibration_min_and_max(
    calibration: Calibration, standard_run: dict[str, Any]
) -> None:
    raw = calibration_features(labelled_samples_from_columns(standard_run))
    for j, name in enumerate(RANGE_FEATURES):
        col = raw[:, j][~np.isnan(raw[:, j])]
        assert calibration.ranges[j] == (col.min(), col.max()), name


def test_paper_mu_is_the_stage_mean(calibration: Calibration, standard_run: dict[str, Any]) -> None:
    samples = labelled_samples_from_columns(standard_run)
    wsr = samples.indicators[:, 1]
    lo, hi = calibration.ranges[RANGE_FEATURES.index("wsr")]
    for k in range(3):
        z = (wsr[samples.stages == k] - lo) / (hi - lo)
        assert calibration.paper.mu[1][k] == pytest.approx(z.mean(), rel=1e-13)  # mean of <= 21 values


def _ramp_samples(noise: float, n: int = 400, seed: int = 0) -> Any:
    """Three stages: a flat level, then a ramp, then a steeper ramp, on every indicator."""
    rng = np.random.default_rng(seed)
    level = np.concatenate([np.zeros(n), np.linspace(0.0, 1.0, n), np.linspace(1.0, 3.0, n)])
    x = np.column_stack(
        [level + 1.0, level + 2.0, 3000.0 + 100 * level, level]
    ) + noise * rng.standard_normal((3 * n, 4))
    x[:, 2] = 3000.0 + 100 * level + 100 * noise * rng.standard_normal(3 * n)
    stages = [0] * n + [1] * n + [2] * n
    return labelled_samples(np.arange(3 * n) * 300.0, x, stages)


def test_range_tables_of_noise_free_ramps() -> None:
    cal = build_calibration(_ramp_samples(0.0, n=101))
    d = cal.default
    # WSR normalised over [2, 5]: stage 2 spans [0, 1/3] in 100 steps of 1/300, extended by half a step
    step = 1.0 / 300.0
    assert d.range_lower[1][1] == pytest.approx(-step / 2, abs=1e-15)
    assert d.range_upper[1][1] == pytest.approx(1 / 3 + step / 2, rel=1e-13)
    # a flat stage has a point range; with no noise its softness is the floor
    assert d.range_lower[1][0] == d.range_upper[1][0] == 0.0
    assert d.range_softness[1][0] == CalibrationSettings().spread_floor


def test_range_softness_estimates_the_noise() -> None:
    # white noise of 0.05 on the raw WSR (range ~3.3) is ~0.015 normalised, above the floor; the
    # second-difference estimator sqrt(mean(d2^2) / 6) has a relative standard error of about 2.2 %
    # at n = 2000 (successive d2 are correlated), so 8 % is a 3.6-sigma bound
    cal = build_calibration(_ramp_samples(0.05, n=2000))
    lo, hi = cal.ranges[RANGE_FEATURES.index("wsr")]
    sigma = 0.05 / (hi - lo)
    for k in range(3):
        assert cal.default.range_softness[1][k] == pytest.approx(sigma, rel=0.08)


def test_json_round_trip_is_exact(calibration: Calibration) -> None:
    text = calibration_to_json(calibration)
    back = calibration_from_json(text)
    assert back == calibration
    assert calibration_to_json(back) == text
    assert json.loads(text)["calibration_id"] == calibration.fingerprint


def test_provenance_does_not_change_the_fingerprint(calibration: Calibration) -> None:
    import dataclasses

    other = dataclasses.replace(calibration, provenance={"source": "elsewhere"})
    assert other.fingerprint == calibration.fingerprint
    assert with_prior(calibration, mean_dwell_s=(10.0, 20.0)).fingerprint != calibration.fingerprint


def _mutated(cal: Calibration, path: str, value: Any) -> dict[str, Any]:
    d = copy.deepcopy(calibration_to_dict(cal))
    cur = d
    keys = path.split(".")
    for k in keys[:-1]:
        cur = cur[k]
    if value is KeyError:
        del cur[keys[-1]]
    else:
        cur[keys[-1]] = value
    return d


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("kind", "something", "kind must be"),
        ("schema_version", 2, "schema_version 2 is not supported"),
        ("normalisation.ranges.crf.max", KeyError, r"normalisation\.ranges\.crf\.max is missing"),
        ("normalisation.ranges.crf.max", 1.0, r"ranges\.crf: max must be > min"),
        ("normalisation.ranges.oft.min", float("nan"), r"ranges\.oft\.min must be a finite number"),
        ("normalisation.ranges.oft.min", "0.1", r"ranges\.oft\.min must be a finite number"),
        ("normalisation.margin", 0.0, r"margin must be > 0"),
        ("paper.window", 1, r"paper\.window must be an integer >= 2"),
        ("paper.membership_sigma.wsr.normal_wear", -0.1, r"membership_sigma\.wsr\.normal_wear must be > 0"),
        ("default.likelihood", "kde", "likelihood must be one of"),
        ("default.fusion", "max", "fusion must be one of"),
        ("default.contamination", 1.0, "contamination must be < 1"),
        ("default.range_softness.crf.severe_wear", 0.0, "must be > 0"),
        ("default.range_upper.oft.normal_wear", -5.0, "range_upper must be >= range_lower"),
        ("default.transition_rates_per_s.normal_wear->severe_wear", -1.0, "must be >= 0"),
        ("default.initial_probabilities.normal_wear", 0.5, "sum to 1"),
        ("stages", ["a", "b", "c"], "stages must be"),
        ("stages", None, "stages must be"),  # was a TypeError (a 500 on upload)
        ("indicators", 4, "indicators must be"),
        ("paper.features", True, r"paper\.features must be"),
        ("default.features", "oft", r"default\.features must be"),
        ("methods", "x", "methods must be"),
        ("units", None, "units must be"),
        ("units", {"oft": "m"}, "units must be"),
        # Bounds: beyond them an assessment's probabilities come out NaN (test below).
        ("default.transition_rates_per_s.good_lubrication->normal_wear", 1e308, "must be <= 1"),
        ("default.gaussian_std.crf.normal_wear", 1e-300, "must be >= 1e-06"),
        ("paper.membership_sigma.wsr.severe_wear", 1e308, "must be <= 1000"),
        ("default.gaussian_mean.wsr.good_lubrication", -1e308, "must be >= -1000"),
        ("default.spread_floor", 1e-9, "spread_floor must be >= 1e-06"),
        ("normalisation.margin", 1e308, "margin must be <= 1000"),
        ("provenance", [], "provenance must be an object"),
    ],
)
def test_validation_names_the_offending_field(
    calibration: Calibration, path: str, value: Any, message: str
) -> None:
    with pytest.raises(ModelInputError, match=message):
        calibration_from_dict(_mutated(calibration, path, value))


def _at(cal: Calibration, mean: float, spread: float, rate: float, margin: float) -> dict[str, Any]:
    """The artifact with every mean-like entry at ``mean``, every spread at ``spread``, both rates at
    ``rate`` and the margin at ``margin`` (range_upper kept >= range_lower)."""
    d = copy.deepcopy(calibration_to_dict(cal))
    tables = {
        ("paper", "membership_mu"): mean,
        ("default", "gaussian_mean"): mean,
        ("default", "range_lower"): mean,
        ("paper", "membership_sigma"): spread,
        ("default", "gaussian_std"): spread,
        ("default", "range_softness"): spread,
    }
    for (section, key), value in tables.items():
        for row in d[section][key].values():
            for stage in row:
                row[stage] = value
    for row in d["default"]["range_upper"].values():
        for stage in row:
            row[stage] = max(row[stage], mean)
    d["default"]["spread_floor"] = spread
    d["default"]["transition_rates_per_s"] = dict.fromkeys(d["default"]["transition_rates_per_s"], rate)
    d["normalisation"]["margin"] = margin
    return d


def test_every_calibration_within_the_bounds_gives_finite_assessments(calibration: Calibration) -> None:
    """The corners of the accepted parameter box, fed extreme indicators and gaps: every probability,
    membership and weight is finite. Unbounded, the same sweep gives NaN probabilities (1e308 rates,
    1e-300 spreads: 776 of 2560 assessments when this test was written), which the service stored as
    an assessment with status ok and no probabilities."""
    rng = np.random.default_rng(0)
    values = [1e-300, 1e-12, 6e-7, 1.0, 3300.0, 1e300]
    corners = itertools.product(
        (-artifact.NORMALISED_MAX, 0.5, artifact.NORMALISED_MAX),
        (artifact.SPREAD_MIN, artifact.NORMALISED_MAX),
        (0.0, artifact.RATE_MAX_PER_S),
        (1e-3, artifact.NORMALISED_MAX),
    )
    count = 0
    for mean, spread, rate, margin in corners:
        cal = calibration_from_dict(_at(calibration, mean, spread, rate, margin))
        for method in ("default", "paper"):
            state, t = ClassifierState(cal, method), 0.0
            for _ in range(20):
                t += float(rng.choice([0.0, 1.0, 300.0, 1e10]))
                a = state.update(
                    t, **{k: float(rng.choice(values)) for k in ("oft_m", "wsr_m", "crf_hz", "crfa")}
                )
                numbers = [*a.probabilities.values(), *(v for v in a.weights.values() if v is not None)]
                numbers += [v for row in a.memberships.values() for v in (row or {}).values()]
                assert all(math.isfinite(v) for v in numbers), (mean, spread, rate, margin, method, a)
                count += 1
    assert count == 48 * 20


def test_a_range_wider_than_a_float_is_refused(calibration: Calibration) -> None:
    d = _mutated(calibration, "normalisation.ranges.crf.min", -1e308)
    d["normalisation"]["ranges"]["crf"]["max"] = 1e308
    with pytest.raises(ModelInputError, match=r"ranges\.crf: max - min must be finite"):
        calibration_from_dict(d)


def test_tampered_artifact_is_refused(calibration: Calibration) -> None:
    d = json.loads(calibration_to_json(calibration))
    d["default"]["range_lower"]["crf"]["normal_wear"] += 1e-9
    with pytest.raises(ModelInputError, match="calibration_id does not match"):
        calibration_from_dict(d)
    with pytest.raises(ModelInputError, match="not valid JSON"):
        calibration_from_json("{")
    with pytest.raises(ModelInputError, match="JSON object"):
        calibration_from_dict([])


def test_build_error_contracts(standard_run: dict[str, Any]) -> None:
    samples = labelled_samples_from_columns(standard_run)
    x = samples.indicators.copy()
    x[:, 2] = 3000.0
    with pytest.raises(ModelInputError, match="crf is constant over the calibration data"):
        build_calibration(labelled_samples(samples.times_s, x, samples.stages))
    only_two = np.where(samples.stages == 2, 1, samples.stages)
    with pytest.raises(ModelInputError, match="no calibration sample of stage severe_wear"):
        build_calibration(labelled_samples(samples.times_s, samples.indicators, only_two))
    with pytest.raises(ModelInputError, match="unknown stage 'worn'"):
        labelled_samples([0.0], [[1e-6, 1e-6, 3000.0, 0.0]], ["worn"])
    with pytest.raises(ModelInputError, match="stages has 2 entries for 1 samples"):
        labelled_samples([0.0], [[1e-6, 1e-6, 3000.0, 0.0]], ["normal_wear", "normal_wear"])
    with pytest.raises(ModelInputError, match="non-decreasing"):
        labelled_samples([1.0, 0.0], [[1e-6, 1e-6, 3000.0, 0.0]] * 2, [0, 0])
    for bad, message in [
        (CalibrationSettings(spread_floor=0.0), "spread_floor"),
        (CalibrationSettings(paper_window=1), "paper_window"),
        (CalibrationSettings(fusion="max"), "fusion"),
        (CalibrationSettings(likelihood="kde"), "likelihood"),
        (CalibrationSettings(mean_dwell_s=(0.0, 1.0)), "mean_dwell_s"),
        (CalibrationSettings(initial_probabilities=(0.5, 0.5, 0.5)), "sum to 1"),
        (CalibrationSettings(contamination=1.0), "contamination"),
    ]:
        with pytest.raises(ModelInputError, match=message):
            build_calibration(samples, settings=bad)


def test_with_prior_error_contracts(calibration: Calibration) -> None:
    with pytest.raises(ModelInputError, match="mean_dwell_s"):
        with_prior(calibration, mean_dwell_s=(-1.0, 1.0))
    with pytest.raises(ModelInputError, match="sum to 1"):
        with_prior(calibration, initial_probabilities=(1.0, 1.0, 0.0))
    cal = with_prior(calibration, mean_dwell_s=(100.0, 400.0), initial_probabilities=(1.0, 0.0, 0.0))
    assert cal.default.transition_rates_per_s == (0.01, 0.0025)
    assert cal.default.initial_probabilities == (1.0, 0.0, 0.0)
