"""The streaming state's one-row twins (row_kernels, critic_row_weights) against the vectorised kernels.

Each twin does the same IEEE operations as its vectorised kernel in the same order and calls the same
ufuncs for exp, log, expm1, logaddexp and log_ndtr, so the two agree to the last bit here (the largest
difference these tests find is 0, checked with the tolerances set to 0). The comparisons allow
RTOL = ATOL = 1e-15, a few units in the last place: that admits only a numpy that reduces these short
axes in another order (it sums them left to right from 0.0 today), while a mistake in a twin (a term
left out, a wrong branch, a wrong order of operations on ill-conditioned windows) shows up far above
it. The one known exception is a CRITIC window of a single column, which the streaming state never
has (it has 4): numpy then reduces along a contiguous axis and sums 8 or more rows pairwise, so the
two agree to rounding only (test_critic_row_single_column). The streaming state and the batch
computation, which add sequencing on top, are held to 1e-12 (test_streaming_batch.py).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from models.exceptions import ModelInputError
from models.identification import Calibration, load_default_calibration
from models.identification import row_kernels as rk
from models.identification.critic import CONSTANT_VARIANCE, critic_row_weights, critic_window_weights
from models.identification.kernels import (
    default_fused,
    default_log_likelihoods,
    equal_weights,
    features,
    filter_update,
    log_transition,
    paper_membership_table,
    paper_probabilities,
    per_feature_evidence,
)
from models.identification.transitions import transition_matrices

RTOL = ATOL = 1e-15


def _close(twin: Any, vectorised: Any, what: str) -> None:
    a = np.asarray(twin, dtype=np.float64)
    b = np.asarray(vectorised, dtype=np.float64)
    assert a.shape == b.shape, what
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=what)
    np.testing.assert_allclose(a, b, rtol=RTOL, atol=ATOL, err_msg=what)


def _windows(rng: np.random.Generator, count: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Random CRITIC windows with the awkward cases: NaNs, constant and near-constant columns, columns
    with fewer than 2 values, copies and mirror images of a column, all-constant windows, no usable
    column, one row, large values."""
    for _ in range(count):
        m, n = int(rng.integers(1, 13)), int(rng.integers(2, 7))
        x = rng.uniform(-0.5, 1.5, (m, n))
        for i in range(n):
            kind = rng.integers(8)
            if kind == 0:
                x[:, i] = x[0, i]  # constant
            elif kind == 1:
                x[:, i] = 0.3 + 1e-13 * rng.standard_normal(m)  # variance near CONSTANT_VARIANCE
            elif kind == 2:
                x[:, i] = x[:, 0]  # r = 1 with column 0
            elif kind == 3:
                x[:, i] = 1.0 - x[:, 0]  # r = -1
            elif kind == 4:
                x[:, i] *= 1e3
        nan_share = rng.choice([0.0, 0.0, 0.2, 0.6])
        x[rng.random((m, n)) < nan_share] = np.nan
        if rng.random() < 0.1:
            x[:, int(rng.integers(n))] = np.nan
        if rng.random() < 0.1:
            x[:] = 0.7  # every column constant: degenerate
        usable = rng.random(n) < 0.8
        if rng.random() < 0.05:
            usable[:] = False
        yield x, usable


def _check_critic(x: np.ndarray, usable: np.ndarray, atol: float = ATOL) -> None:
    row = critic_row_weights(x.tolist(), usable.tolist())
    vec = critic_window_weights(x[None], usable[None])
    for name in ("weights", "std", "conflict", "information"):
        a, b = np.asarray(getattr(row, name)), getattr(vec, name)[0]
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=atol, err_msg=name)
    assert row.constant == tuple(vec.constant[0].tolist())
    assert row.degenerate == bool(vec.degenerate[0])


def test_critic_row_matches_the_vectorised_windows() -> None:
    rng = np.random.default_rng(20)
    seen = {"degenerate": 0, "constant": 0, "nan": 0, "one_row": 0}
    for x, usable in _windows(rng, 3000):
        _check_critic(x, usable)
        row = critic_row_weights(x.tolist(), usable.tolist())
        seen["degenerate"] += row.degenerate
        seen["constant"] += any(row.constant)
        seen["nan"] += bool(np.isnan(x).any())
        seen["one_row"] += x.shape[0] == 1
    assert min(seen.values()) >= 50, seen  # every awkward case came up often


@settings(max_examples=300, deadline=None)
@given(
    arrays(
        np.float64,
        st.tuples(st.integers(1, 9), st.integers(2, 5)),
        elements=st.one_of(st.just(math.nan), st.floats(-1e3, 1e3), st.sampled_from([0.0, 0.5, 1.0])),
    ),
    st.lists(st.booleans(), min_size=5, max_size=5),
)
def test_critic_row_matches_the_vectorised_windows_hypothesis(x: np.ndarray, use: list[bool]) -> None:
    _check_critic(x, np.array(use[: x.shape[1]]))


def test_critic_row_single_column() -> None:
    # A (1, m, 1) stack is reduced along a contiguous axis, pairwise from 8 rows on, where the twin sums
    # row by row: the mean, and so every deviation, may differ by an ulp of the values (<= 1e3 here,
    # ulp 1.1e-13), which moves the std by as much; the weight of a single column is 1 either way.
    rng = np.random.default_rng(24)
    for _ in range(1000):
        m = int(rng.integers(1, 41))
        x = rng.uniform(-0.5, 1.5, (m, 1)) * rng.choice([1.0, 1e3])
        x[rng.random((m, 1)) < 0.2] = np.nan
        if rng.random() < 0.2:
            x[:] = 0.7
        _check_critic(x, np.array([rng.random() < 0.9]), atol=1e-12)


def test_critic_row_error_contracts() -> None:
    with pytest.raises(ModelInputError, match="infinite"):
        critic_row_weights([[0.1, math.inf], [0.2, 0.3]], [True, True])
    with pytest.raises(ModelInputError, match="rows of 2"):
        critic_row_weights([[0.1, 0.2], [0.3]], [True, True])
    with pytest.raises(ModelInputError, match="rows of 2"):
        critic_row_weights([], [True, True])
    assert CONSTANT_VARIANCE > 0.0


def _calibrations(calibration: Calibration) -> list[Calibration]:
    """The fixture's calibration and the shipped one, and variants of every likelihood/fusion branch."""
    base = load_default_calibration()
    d = base.default
    return [
        calibration,
        base,
        dataclasses.replace(base, default=dataclasses.replace(d, likelihood="gaussian")),
        dataclasses.replace(base, default=dataclasses.replace(d, fusion="critic", contamination=0.0)),
        dataclasses.replace(
            base, default=dataclasses.replace(d, likelihood="gaussian", fusion="critic", contamination=0.0)
        ),
    ]


def _raw_rows(rng: np.random.Generator, cal: Calibration, method: str, count: int) -> np.ndarray:
    """Raw feature rows around and far outside the calibration ranges, with missing values."""
    feats = ("oft_slope" if method == "paper" else "oft", "wsr", "crf", "crfa")
    lo, hi = cal.range_arrays(feats)
    x = lo + rng.uniform(-0.8, 1.8, (count, 4)) * (hi - lo)
    x[rng.random(x.shape) < 0.2] = np.nan
    extreme = rng.random(x.shape) < 0.03
    x[extreme] = rng.choice([1e300, -1e300, 5e-324, 0.0, 1e-300], size=int(extreme.sum()))
    x[:5] = lo + np.array([0.0, 1.0, -0.5, 1.5]) * (hi - lo)  # on the edges of the bands
    return x


@pytest.mark.parametrize("method", ["paper", "default"])
def test_feature_membership_likelihood_and_fusion_rows_match(calibration: Calibration, method: str) -> None:
    rng = np.random.default_rng(21)
    for cal in _calibrations(calibration):
        tab = rk.row_tables(cal, method)
        raw = _raw_rows(rng, cal, method, 400)
        f = features(cal, method, raw)
        if method == "paper":
            memberships = paper_membership_table(cal, f.zc)
        else:
            log_lik = default_log_likelihoods(cal, f.zc)
            evidence = per_feature_evidence(log_lik)
        for j in range(raw.shape[0]):
            fr = rk.row_features(tab, raw[j].tolist())
            _close(fr.z, f.z[j], "z")
            _close(fr.zc, f.zc[j], "zc")
            for name in ("usable", "outside", "far"):
                assert list(getattr(fr, name)) == getattr(f, name)[j].tolist(), name
            weights = rng.dirichlet(np.ones(4)) * f.usable[j]
            weights = weights / max(weights.sum(), 1e-300)
            _close(rk.equal_weights_row(fr.usable), equal_weights(f.usable[j : j + 1])[0], "equal")
            if method == "paper":
                mr = rk.paper_memberships_row(tab, fr.zc)
                _close(mr, memberships[j], "memberships")
                _close(
                    rk.paper_probabilities_row(mr, weights.tolist()),
                    paper_probabilities(memberships[j : j + 1], weights[None])[0],
                    "M_k",
                )
            else:
                lr = rk.default_log_likelihoods_row(tab, fr.zc)
                _close([(math.nan,) * 3 if r is None else r for r in lr], log_lik[j], "log-likelihoods")
                _close(rk.per_feature_evidence_row(lr), evidence[j], "evidence")
                _close(
                    rk.default_fused_row(tab, lr, weights.tolist(), fr.usable),
                    default_fused(cal, log_lik[j : j + 1], weights[None], f.usable[j : j + 1])[0],
                    "fused",
                )


RATES = [(1.1e-5, 1.2e-5), (1e-5, 1e-5), (1e-5, 1e-5 * (1 + 1e-13)), (0.0, 1e-5), (1e-5, 0.0), (0.0, 0.0)]


@pytest.mark.parametrize("rates", RATES)
def test_transition_and_filter_rows_match(rates: tuple[float, float]) -> None:
    rng = np.random.default_rng(22)
    base = load_default_calibration()
    cal = dataclasses.replace(base, default=dataclasses.replace(base.default, transition_rates_per_s=rates))
    tab = rk.row_tables(cal, "default")
    dts = [0.0, 5e-324, 1e-300, 300.0, 1e300, *rng.uniform(0.0, 1e6, 100), *10.0 ** rng.uniform(-9, 9, 100)]
    log_alpha = np.log(np.array([1 / 3, 1 / 3, 1 / 3]))
    for dt in dts:
        vec = log_transition(transition_matrices(rates, [dt]))[0]
        row = rk.log_transition_row(tab, float(dt))
        _close(row, vec, f"log P({dt})")
        assert rk.log_transition_row(tab, float(dt)) is row  # memoised
        evidence = np.minimum(rng.normal(0.0, 30.0, 3), 0.0)
        evidence[rng.integers(3)] = 0.0
        new = rk.filter_update_row(log_alpha.tolist(), row, evidence.tolist())
        expected = filter_update(log_alpha, vec, evidence)
        _close(new, expected, "filter")
        _close(rk.normalised_exp(new), np.exp(expected) / np.exp(expected).sum(), "probabilities")
        # now and then a state in which good lubrication is ruled out (log alpha = -inf)
        log_alpha = expected if rng.random() < 0.9 else np.array([-math.inf, math.log(0.5), math.log(0.5)])
    with pytest.raises(ModelInputError, match="dt_s"):
        rk.log_transition_row(tab, math.inf)


def test_filter_row_with_impossible_stages() -> None:
    # log alpha with -inf entries (a stage ruled out) and a column of log P that is all -inf
    log_p = log_transition(transition_matrices((1e-5, 2e-5), [600.0]))[0]
    for log_alpha in ([-math.inf, 0.0, -math.inf], [-math.inf, -math.inf, 0.0], [0.0, -math.inf, -math.inf]):
        _close(
            rk.filter_update_row(log_alpha, log_p.tolist(), [0.0, -3.0, -1.0]),
            filter_update(np.array(log_alpha), log_p, np.array([0.0, -3.0, -1.0])),
            str(log_alpha),
        )


def test_argmax_row_is_numpys() -> None:
    rng = np.random.default_rng(23)
    for _ in range(500):
        v = rng.choice([0.1, 0.2, 0.5, math.nan, 0.0], size=3)
        assert rk.argmax_row(v.tolist()) == int(np.argmax(v)), v
