"""Acceptance 4: the streaming state and the vectorised batch give the same answers (to 1e-12).

The streaming side goes through a JSON round trip of its state between every two observations, as
the service does (the state lives in its database).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.exceptions import ModelInputError
from models.identification import INDICATORS, STAGES, Calibration, ClassifierState, assess_sequence
from models.identification.tables import observations_from_columns

# Both sides share the per-observation arithmetic (models.identification.kernels) but sequence it
# differently (state machine vs cumulative sums, sliding windows and a log-space prefix scan), so
# they differ by rounding only: a few ulp per step, well inside 1e-12 for these sequence lengths.
TOL = 1e-12


def _stream(
    cal: Calibration, method: str, t: np.ndarray, x: np.ndarray, resets: np.ndarray | None = None
) -> list[Any]:
    state = ClassifierState(cal, method)
    out = []
    for j in range(t.size):
        if resets is not None and resets[j]:
            state.reset()
        kw = {
            k: (None if math.isnan(v) else float(v))
            for k, v in zip(("oft_m", "wsr_m", "crf_hz", "crfa"), x[j], strict=True)
        }
        out.append(state.update(float(t[j]), **kw))
        saved = json.loads(json.dumps(state.to_dict()))
        state = ClassifierState.from_dict(saved, cal)
        assert state.to_dict() == saved  # exact round trip
    return out


def _assert_same(stream: list[Any], batch: Any) -> None:
    for j, (a, b) in enumerate(zip(stream, batch.assessments(), strict=True)):
        assert (a.status, a.stage, a.flags) == (b.status, b.stage, b.flags), j
        for s in STAGES:
            assert abs(a.probabilities[s] - b.probabilities[s]) <= TOL, (j, s)
        for i in INDICATORS:
            assert abs(a.weights[i] - b.weights[i]) <= TOL, (j, i)
            assert a.indicators[i] == b.indicators[i], (j, i)
            ma, mb = a.memberships[i], b.memberships[i]
            assert (ma is None) == (mb is None), (j, i)
            if ma is not None and mb is not None:
                assert max(abs(ma[s] - mb[s]) for s in STAGES) <= TOL, (j, i)


@pytest.mark.parametrize("method", ["paper", "default"])
def test_synthetic_runs_with_gaps_outliers_irregular_times_and_resets(
    calibration: Calibration, syn: Any, method: str
) -> None:
    obs = observations_from_columns(syn.paper_simulation(11, speed_steps=30, load_n=450.0))
    rng = np.random.default_rng(4)
    x = obs.indicators.copy()
    x[rng.random(x.shape) < 0.15] = np.nan
    empty = np.isnan(x).all(axis=1)
    x[empty, 1] = 1e-6
    x[10, 2] = 1e6  # far outside the CRF range
    x[30, 0] = 1e-3  # a 1 mm film
    t = np.cumsum(rng.uniform(0.0, 900.0, x.shape[0]))
    t[5] = t[4]  # two observations at the same time
    resets = np.zeros(x.shape[0], dtype=bool)
    resets[40] = True  # maintenance
    batch = assess_sequence(calibration, t, x, method=method, resets=resets)
    assert {"ok", "warming_up", "out_of_calibration"} <= set(batch.status)
    _assert_same(_stream(calibration, method, t, x, resets), batch)


def _finite_or_missing() -> st.SearchStrategy[float]:
    return st.one_of(
        st.just(math.nan),
        st.floats(0.0, 1.0),  # scaled into each indicator's range below
        st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False),
    )


@settings(max_examples=150, deadline=None)
@given(
    rows=st.lists(st.tuples(*[_finite_or_missing()] * 4), min_size=1, max_size=30),
    gaps=st.lists(st.floats(0.0, 1e5), min_size=30, max_size=30),
    reset_at=st.integers(0, 40),
    method=st.sampled_from(["paper", "default"]),
)
def test_random_sequences(
    calibration: Calibration, rows: list[tuple[float, ...]], gaps: list[float], reset_at: int, method: str
) -> None:
    lo, hi = calibration.range_arrays(("oft", "wsr", "crf", "crfa"))
    x = np.array(rows, dtype=float)
    small = (x >= 0) & (x <= 1)
    x = np.where(small, lo + x * (hi - lo), x)  # values in [0, 1] become in-range readings
    x[np.isnan(x).all(axis=1), 2] = 3100.0
    t = np.cumsum(gaps[: x.shape[0]])
    resets = np.arange(x.shape[0]) == reset_at
    _assert_same(
        _stream(calibration, method, t, x, resets),
        assess_sequence(calibration, t, x, method=method, resets=resets),
    )


def test_reset_equals_a_fresh_state(calibration: Calibration, standard_run: dict[str, Any]) -> None:
    obs = observations_from_columns(standard_run)
    state = ClassifierState(calibration)
    for j in range(10):
        state.update(float(obs.times_s[j]), oft_m=obs.indicators[j, 0], wsr_m=obs.indicators[j, 1])
    state.reset()
    assert state.to_dict() == ClassifierState(calibration).to_dict()


def test_state_errors_leave_the_state_unchanged(calibration: Calibration) -> None:
    state = ClassifierState(calibration)
    state.update(100.0, wsr_m=5e-7, crf_hz=3050.0)
    before = state.to_dict()
    with pytest.raises(ModelInputError, match="earlier than the previous"):
        state.update(50.0, wsr_m=5e-7)
    with pytest.raises(ModelInputError, match="at least one of"):
        state.update(200.0)
    with pytest.raises(ModelInputError, match="finite number or None"):
        state.update(200.0, crf_hz=math.inf)
    with pytest.raises(ModelInputError, match="finite number or None"):
        state.update(200.0, crfa=math.nan)
    assert state.to_dict() == before


def test_an_elapsed_time_that_overflows_is_refused_before_the_state_changes(calibration: Calibration) -> None:
    """1e308 s after -1e308 s is no finite time step: refused, as before, but it used to be refused after
    the warm-up count and the CRITIC window had taken the row, which the docstring says never happens."""
    state = ClassifierState(calibration)
    state.update(-1e308, oft_m=6e-7, wsr_m=5e-7, crf_hz=3300.0, crfa=0.01)
    before = state.to_dict()
    with pytest.raises(ModelInputError, match="not a finite number of seconds"):
        state.update(1e308, oft_m=6e-7, wsr_m=5e-7, crf_hz=3300.0, crfa=0.01)
    assert state.to_dict() == before


def test_state_refuses_another_calibration_or_garbage(calibration: Calibration, syn: Any) -> None:
    from models.identification import build_calibration
    from models.identification.tables import labelled_samples_from_columns

    other = build_calibration(labelled_samples_from_columns(syn.paper_simulation(1)))
    saved = ClassifierState(calibration).to_dict()
    with pytest.raises(ModelInputError, match="another calibration"):
        ClassifierState.from_dict(saved, other)
    with pytest.raises(ModelInputError, match="schema_version"):
        ClassifierState.from_dict({"schema_version": 99}, calibration)
    bad = dict(saved, log_alpha=[None, None, None])
    with pytest.raises(ModelInputError, match="malformed"):
        ClassifierState.from_dict(bad, calibration)
    with pytest.raises(ModelInputError, match="unknown method"):
        ClassifierState(calibration, "fuzzy")


def test_state_is_small(calibration: Calibration, standard_run: dict[str, Any]) -> None:
    obs = observations_from_columns(standard_run)
    state = ClassifierState(calibration, "paper")
    for j in range(20):
        state.update(
            float(obs.times_s[j]),
            **dict(zip(("oft_m", "wsr_m", "crf_hz", "crfa"), map(float, obs.indicators[j]), strict=True)),
        )
    # a window of 4 x 4 floats, the last OFT reading, the filter: well under a kilobyte
    assert len(json.dumps(state.to_dict())) < 1024


def test_docstrings_give_the_crfa_unit_of_the_features_module() -> None:
    # The CRFA is the smoothed PSD at the CRF in (m/s^2)^2/Hz (models.features.vibration); the
    # identification entry points called it dimensionless ("CRFA [-]", "amplitude [-]"), which invites
    # a caller to send a dB or normalised value the calibration ranges then misread.
    import inspect

    import models.identification.indicators as indicators
    from models.identification.calibration import LabelledSamples

    for obj in (ClassifierState.update, assess_sequence, LabelledSamples, indicators):
        doc = inspect.getdoc(obj) or ""
        assert "CRFA [-]" not in doc, obj
        assert "amplitude [-]" not in doc, obj
        assert "(m/s^2)^2/Hz" in doc, obj
