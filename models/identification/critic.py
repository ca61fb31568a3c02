"""CRITIC weights (Diakoulaki, Mavrotas & Papayannakis 1995) on a window of normalised indicators.

For a window of m observations of n indicators (already min-max normalised with the calibration
ranges, eq 19 of Xu et al. 2025), CRITIC gives indicator i the weight

    S_i = sqrt(1/m sum_j (X_ij - mean_i)^2)      population std, eq 20
    R_i = sum_k (1 - r_ik)                        conflict over the window's Pearson matrix, eq 21
    C_i = S_i R_i                                 information content, eq 22
    W_i = C_i / sum_k C_k                         normalised over the indicators, eq 23

Eq 23 as printed sums over samples (index 1..N-3); Fig. 9 of the paper shows weights that sum over
the four indicators, so the sum runs over indicators here.

Choices the paper leaves open, and what this module does:

* A constant column has no Pearson correlation (0/0). Its r with every other column is taken as 0,
  so it counts as fully conflicting, but its S = 0 gives it C = 0 anyway. The paper instead adds
  1e-3 noise to the raw data; that is not done.
* If every usable column is constant (or, more generally, sum C = 0), there is nothing to weigh by:
  the weights are equal over the usable columns and the result is flagged.
* A column is constant when its variance is at most CONSTANT_VARIANCE (normalised units), far below
  any real variation and far above the rounding left by computing the mean of equal numbers.
* A missing value (NaN) is handled pairwise: S_i uses the rows where i is present, r_ik the rows
  where both are present (r_ik = 0 with fewer than two such rows). Only the columns marked usable
  (present in the observation being classified) take part in R and receive a weight.

How library implementations differ from this one (and from the published method), which is why the
cross-check in tests/models/identification/test_critic.py uses printed numbers, not a library:

* pymcdm / pyrepo-mcda ``critic_weights`` min-max *re-normalise inside the call* with the matrix's own
  min and max. On a static matrix that was min-max normalised already this is the identity; on the
  paper's sliding window (normalised with the calibration ranges, eq 19) it stretches every column to
  [0, 1] within the window, which changes each S_i and so the weights. (CRITIC weights are invariant
  to shifting a column and to scaling all columns alike, not to scaling one column.)
* The same libraries divide by (max - min) and by the column std without a guard: a constant column
  gives NaN weights for every indicator (some snippets add 1e-9 to hide it).
* Snippets often use 1 - |r_ik|, which treats strong anti-correlation as redundancy; the published
  conflict is 1 - r_ik (anti-correlated criteria conflict most, up to 2).
* Using the sample std (ddof=1) instead of the population std scales every S_i by the same factor,
  so static weights do not change; it matters only if a window has missing values per column.

References
----------
Diakoulaki, D., Mavrotas, G., Papayannakis, L. (1995). Determining objective weights in multiple
criteria problems: the CRITIC method. Computers & Operations Research 22(7), 763-770.
Xu, C., Zhang, Q., Fan, Q., Tong, Y. (2025). Lubricants 13, 383, eqs 20-23.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.exceptions import ModelInputError

#: Variance [normalised units^2] at or below which a window column counts as constant.
CONSTANT_VARIANCE: Final = 1e-24


@dataclass(frozen=True)
class CriticResult:
    """CRITIC weights of a stack of k windows over n indicators.

    Attributes
    ----------
    weights : ndarray, shape (k, n)
        W_i, non-negative, summing to 1 over the usable indicators of each window (0 elsewhere).
    std : ndarray, shape (k, n)
        Population standard deviation S_i of each column [normalised units].
    conflict : ndarray, shape (k, n)
        R_i = sum over usable k of (1 - r_ik).
    information : ndarray, shape (k, n)
        C_i = S_i R_i (0 for unusable columns).
    constant : ndarray of bool, shape (k, n)
        Column constant within the window (variance <= CONSTANT_VARIANCE) or with fewer than 2 values.
    degenerate : ndarray of bool, shape (k,)
        sum C = 0: the weights fell back to equal weights over the usable columns.
    """

    weights: NDArray[np.float64]
    std: NDArray[np.float64]
    conflict: NDArray[np.float64]
    information: NDArray[np.float64]
    constant: NDArray[np.bool_]
    degenerate: NDArray[np.bool_]


def critic_window_weights(windows: ArrayLike, usable: ArrayLike | None = None) -> CriticResult:
    """CRITIC weights for each window of a stack (vectorised over windows).

    Parameters
    ----------
    windows : array_like, shape (k, m, n)
        k windows of m observations of n normalised indicators [-]; NaN marks a missing value.
    usable : array_like of bool, shape (k, n), optional
        Columns that take part (the indicators present in the observation being classified).
        Default: every column that has at least one value in the window.

    Returns
    -------
    CriticResult

    References
    ----------
    Diakoulaki et al. (1995); Xu et al. (2025) eqs 20-23.
    """
    x = np.asarray(windows, dtype=np.float64)
    if x.ndim != 3 or x.shape[1] < 1 or x.shape[2] < 1:
        raise ModelInputError(f"windows must have shape (k, m, n) with m, n >= 1, got {x.shape}")
    if np.isinf(x).any():
        raise ModelInputError("windows contain an infinite value")
    present = ~np.isnan(x)
    use = present.any(axis=1) if usable is None else np.asarray(usable, dtype=bool)
    if use.shape != (x.shape[0], x.shape[2]):
        raise ModelInputError(f"usable must have shape {(x.shape[0], x.shape[2])}, got {use.shape}")
    x0 = np.where(present, x, 0.0)
    pf = present.astype(np.float64)

    # Per-column population std over the rows where the column is present (eq 20).
    count = pf.sum(axis=1)
    mean = x0.sum(axis=1) / np.maximum(count, 1.0)
    dev = (x0 - mean[:, None, :]) * pf
    var = (dev * dev).sum(axis=1) / np.maximum(count, 1.0)
    std = np.sqrt(var)
    constant = (var <= CONSTANT_VARIANCE) | (count < 2)

    # Pairwise-complete Pearson r_ik (eq 21): means, deviations and sums over rows where both exist.
    both = pf[:, :, :, None] * pf[:, :, None, :]
    n_pair = both.sum(axis=1)
    safe_n = np.maximum(n_pair, 1.0)
    mean_i = (both * x0[:, :, :, None]).sum(axis=1) / safe_n
    mean_k = (both * x0[:, :, None, :]).sum(axis=1) / safe_n
    dx = (x0[:, :, :, None] - mean_i[:, None, :, :]) * both
    dy = (x0[:, :, None, :] - mean_k[:, None, :, :]) * both
    sxy = (dx * dy).sum(axis=1)
    sxx = (dx * dx).sum(axis=1)
    syy = (dy * dy).sum(axis=1)
    # Variance thresholds are per row, so scale the variance criterion by the pair count.
    defined = (n_pair >= 2) & (sxx > CONSTANT_VARIANCE * safe_n) & (syy > CONSTANT_VARIANCE * safe_n)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(defined, sxy / np.sqrt(np.where(defined, sxx * syy, 1.0)), 0.0)
    r = np.clip(r, -1.0, 1.0)
    n_ind = x.shape[2]
    eye = np.eye(n_ind, dtype=bool)
    r = np.where(eye[None, :, :], 1.0, r)

    usef = use.astype(np.float64)
    conflict = ((1.0 - r) * usef[:, None, :]).sum(axis=2)
    information = np.where(use, std * conflict, 0.0)
    total = information.sum(axis=1)
    degenerate = ~(total > 0.0)
    n_use = np.maximum(usef.sum(axis=1), 1.0)
    equal = usef / n_use[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        weights = np.where(
            degenerate[:, None], equal, information / np.where(degenerate, 1.0, total)[:, None]
        )
    return CriticResult(
        weights=weights,
        std=std,
        conflict=conflict,
        information=information,
        constant=constant,
        degenerate=degenerate,
    )


@dataclass(frozen=True, slots=True)
class CriticRow:
    """CRITIC weights of one window over n indicators (the fields of CriticResult for k = 1, as tuples)."""

    weights: tuple[float, ...]
    std: tuple[float, ...]
    conflict: tuple[float, ...]
    information: tuple[float, ...]
    constant: tuple[bool, ...]
    degenerate: bool


def critic_row_weights(window: Sequence[Sequence[float]], usable: Sequence[bool]) -> CriticRow:
    """CRITIC weights of one window, in Python floats: the streaming twin of critic_window_weights.

    The same arithmetic as ``critic_window_weights(window[None], usable[None])`` operation by
    operation, in the same order: numpy reduces over the rows one row at a time from 0.0, so for a
    window of two or more columns the two agree to the last bit (tests/models/identification/
    test_row_kernels.py). With a single column numpy sums 8 or more rows pairwise, and they agree to
    rounding. What the vectorised form multiplies by a 0/1 presence mask is skipped here, which
    changes no sum: adding a zero is exact. It avoids numpy's per-call overhead on a 4 x 4 window,
    which dominates a one-row call (the streaming state's).

    Parameters
    ----------
    window : sequence of m rows of n floats
        Normalised indicators [-], m, n >= 1; NaN marks a missing value.
    usable : sequence of n bool
        Columns that take part (the indicators present in the observation being classified).

    Returns
    -------
    CriticRow

    References
    ----------
    Diakoulaki et al. (1995); Xu et al. (2025) eqs 20-23.
    """
    n = len(usable)
    m = len(window)
    if m < 1 or n < 1 or any(len(r) != n for r in window):
        raise ModelInputError(f"window must be m >= 1 rows of {n} values, got {[len(r) for r in window]}")
    cols = list(zip(*window, strict=True))
    if any(math.inf in c or -math.inf in c for c in cols):
        raise ModelInputError("window contains an infinite value")
    use = [bool(u) for u in usable]

    # Per-column population std over the rows where the column is present (eq 20). Explicit loops, not
    # sum(): from Python 3.12 sum() of floats is compensated, which numpy's reduction is not.
    full, dev, ssq, std, constant = [], [], [], [], []
    for c in cols:
        values = [v for v in c if v == v]  # not NaN
        count = float(len(values))
        acc = 0.0
        for v in values:
            acc += v
        mu = acc / max(count, 1.0)
        d = [v - mu for v in values]
        acc = 0.0
        for e in d:
            acc += e * e
        var = acc / max(count, 1.0)
        full.append(len(values) == m)
        dev.append(d)
        ssq.append(acc)
        std.append(math.sqrt(var))
        constant.append(var <= CONSTANT_VARIANCE or count < 2)

    # Pairwise-complete Pearson r_ik (eq 21), 0 where undefined (r is symmetric bit for bit: products
    # commute), and R_i = sum of 1 - r_ik over the usable k != i (the diagonal's 1 - r_ii is 0). The
    # pairs come in the order (0, 1), (0, 2), ..., (1, 2), ...: each R_i receives its terms in
    # ascending k, the order of the vectorised sum.
    conflict = [0.0] * n
    for i in range(n):
        for k in range(i + 1, n):
            if full[i] and full[k]:
                # Both columns complete: the pair's means and deviations are the columns' own.
                n_pair = float(m)
                sxy = 0.0
                for a, b in zip(dev[i], dev[k], strict=True):
                    sxy += a * b
                sxx, syy = ssq[i], ssq[k]
            else:
                pairs = [(a, b) for a, b in zip(cols[i], cols[k], strict=True) if a == a and b == b]
                n_pair = float(len(pairs))
                safe = max(n_pair, 1.0)
                acc_i = acc_k = 0.0
                for a, b in pairs:
                    acc_i += a
                    acc_k += b
                mean_i, mean_k = acc_i / safe, acc_k / safe
                sxy = sxx = syy = 0.0
                for a, b in pairs:
                    dx = a - mean_i
                    dy = b - mean_k
                    sxy += dx * dy
                    sxx += dx * dx
                    syy += dy * dy
            limit = CONSTANT_VARIANCE * max(n_pair, 1.0)
            if n_pair >= 2 and sxx > limit and syy > limit:
                r = min(max(sxy / math.sqrt(sxx * syy), -1.0), 1.0)
            else:
                r = 0.0
            if use[k]:
                conflict[i] += 1.0 - r
            if use[i]:
                conflict[k] += 1.0 - r

    information = [s * c if u else 0.0 for s, c, u in zip(std, conflict, use, strict=True)]
    total = 0.0
    for info in information:
        total += info
    degenerate = not total > 0.0
    if degenerate:
        n_use = max(float(use.count(True)), 1.0)
        weights = tuple((1.0 if u else 0.0) / n_use for u in use)
    else:
        weights = tuple(c / total for c in information)
    return CriticRow(
        weights=weights,
        std=tuple(std),
        conflict=tuple(conflict),
        information=tuple(information),
        constant=tuple(constant),
        degenerate=degenerate,
    )


def critic_weights(matrix: ArrayLike) -> CriticResult:
    """Static CRITIC weights of one decision matrix (rows alternatives or samples, columns criteria).

    The matrix is used as given: normalise it first (Diakoulaki et al. 1995 use min-max per criterion,
    benefit orientation). Returns a CriticResult with k = 1.
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.ndim != 2:
        raise ModelInputError(f"matrix must be 2-D (alternatives x criteria), got shape {m.shape}")
    return critic_window_weights(m[None, :, :])
