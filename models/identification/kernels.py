"""Per-observation arithmetic shared by the streaming state and the batch computation.

Every function here is pure and vectorised over rows (observations). The two consumers differ in how
they *sequence* observations (a stateful one-at-a-time update versus whole-array computations with
cumulative sums, sliding windows and an associative scan); they share only this arithmetic, so that a
difference between them can only come from sequencing, which is what the equality test checks. The
streaming state calls it through its one-row twins (:mod:`models.identification.row_kernels`), the
same operations in Python floats without numpy's per-call overhead, which agree with these functions
to the last bit (tests/models/identification/test_row_kernels.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from models.exceptions import ModelInputError
from models.identification.calibration import Calibration
from models.identification.indicators import DEFAULT_FEATURES, PAPER_FEATURES, normalise, range_flags
from models.identification.membership import (
    fuse_log_likelihoods,
    mix_outliers,
    paper_memberships,
    range_log_density,
    softmax_last,
    stage_log_likelihoods,
)

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

#: Status values of an assessment (the service adds ``stale``).
STATUS_OK: Final = "ok"
STATUS_WARMING_UP: Final = "warming_up"
STATUS_OUT_OF_CALIBRATION: Final = "out_of_calibration"
STATUSES: Final = (STATUS_OK, STATUS_WARMING_UP, STATUS_OUT_OF_CALIBRATION)


def method_features(method: str) -> tuple[str, ...]:
    """Feature columns of a method; raises ModelInputError for an unknown method."""
    if method == "paper":
        return PAPER_FEATURES
    if method == "default":
        return DEFAULT_FEATURES
    raise ModelInputError(f"unknown method {method!r}; expected 'paper' or 'default'")


def method_window(cal: Calibration, method: str) -> int:
    """CRITIC window length (and warm-up) of a method [observations]."""
    return cal.paper.window if method == "paper" else cal.default.window


@dataclass(frozen=True)
class Features:
    """Normalised features of a block of observations (rows)."""

    z: Array  # normalised (reported), NaN where missing
    zc: Array  # clipped to [-margin, 1 + margin] for arithmetic
    usable: Mask  # present
    outside: Mask  # outside [0, 1]
    far: Mask  # outside [-margin, 1 + margin]


def features(cal: Calibration, method: str, raw: Array) -> Features:
    """Normalise raw feature rows (n, 4) of a method with the calibration ranges (eq 19)."""
    method_features(method)
    lo, hi = cal.tables[f"{method}_lo"], cal.tables[f"{method}_hi"]
    z = normalise(raw, lo, hi)
    outside, far = range_flags(z, cal.margin)
    zc = np.clip(z, -cal.margin, 1.0 + cal.margin)
    return Features(z=z, zc=zc, usable=~np.isnan(z), outside=outside, far=far)


def equal_weights(usable: Mask) -> Array:
    """1 / (number of usable features) on the usable ones (all four if none is usable)."""
    u = usable.astype(np.float64)
    none = u.sum(axis=-1, keepdims=True) == 0
    u = np.where(none, 1.0, u)
    out: Array = u / u.sum(axis=-1, keepdims=True)
    return out


def paper_membership_table(cal: Calibration, zc: Array) -> Array:
    """Normalised eq 24 memberships (n, 4, 3) of clipped paper features; NaN rows where missing."""
    return paper_memberships(zc, cal.tables["mu"], cal.tables["sigma"])


def paper_probabilities(memberships: Array, weights: Array) -> Array:
    """M_k = sum_i W_i P_ik (eq 25) over the present features; rows sum to 1 when weights do."""
    p = np.where(np.isnan(memberships), 0.0, memberships)
    out: Array = (p * weights[..., :, None]).sum(axis=-2)
    return out


def default_log_likelihoods(cal: Calibration, zc: Array) -> Array:
    """Per-feature, per-stage log-likelihoods (n, 4, 3) of the default method; NaN where missing."""
    d = cal.default
    if d.likelihood == "gaussian":
        return stage_log_likelihoods(zc, cal.tables["mean"], cal.tables["std"], d.contamination, cal.margin)
    dens = range_log_density(zc, cal.tables["lower"], cal.tables["upper"], cal.tables["softness"])
    return mix_outliers(dens, d.contamination, cal.margin)


def default_fused(cal: Calibration, log_lik: Array, weights: Array, usable: Mask) -> Array:
    """Fused log-likelihood of each stage (n, 3), shifted so that its maximum is 0.

    ``product`` fusion adds the per-feature log-likelihoods (independent evidence); ``critic``
    fusion weights them by n_usable * W_i, which equals the product when the weights are equal.
    """
    if cal.default.fusion == "critic":
        exps = weights * usable.sum(axis=-1, keepdims=True)
    else:
        exps = usable.astype(np.float64)
    fused = fuse_log_likelihoods(log_lik, exps)
    out: Array = fused - fused.max(axis=-1, keepdims=True)
    return out


def per_feature_evidence(log_lik: Array) -> Array:
    """Each feature's likelihoods scaled to sum 1 over the stages (its 'membership'); NaN if missing."""
    return softmax_last(log_lik)


def log_transition(p: Array) -> Array:
    """Elementwise log of transition matrices, with log 0 = -inf and no warning."""
    with np.errstate(divide="ignore"):
        return np.log(p)


def logsumexp(a: Array, axis: int) -> Array:
    """log(sum(exp(a))) along an axis; -inf where every term is -inf, never NaN for finite or -inf a."""
    top = np.max(a, axis=axis, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        out: Array = np.log(np.exp(a - top).sum(axis=axis, keepdims=True)) + top
    return np.squeeze(out, axis=axis)


def filter_update(log_alpha: Array, log_p: Array, log_lik: Array) -> Array:
    """One forward-filter step in log space: log alpha'_j = log l_j + logsumexp_i(log alpha_i + log P_ij).

    Normalised so that logsumexp(log alpha') = 0. Shapes: (3,), (3, 3), (3,).
    """
    pred = logsumexp(log_alpha[:, None] + log_p, axis=0)
    new = log_lik + pred
    out: Array = new - logsumexp(new, axis=0)
    return out
