"""One observation at a time: the streaming state's twins of the vectorised kernels.

:mod:`models.identification.kernels` (and the membership, indicator and CRITIC functions it calls) is
vectorised over rows for the batch computation. Called with one row, as the streaming state needs,
its cost is numpy's per-call overhead on arrays of 4 or 12 numbers, not arithmetic. The functions here
do the same arithmetic on one observation in Python floats, operation by operation in the same order:

* ``+ - * /``, sqrt and comparisons are IEEE operations on doubles in Python as in numpy, so they give
  the same bits;
* every transcendental function (exp, log, expm1, logaddexp, log_ndtr) is still numpy's or scipy's
  ufunc, called once per row on a list of the values, so that it is the same implementation on any
  machine (numpy may use its own SIMD exp and log rather than the C library's);
* sums run left to right from 0.0, as numpy reduces these axes (over 4 features, 3 stages, or a
  window's rows next to other columns), in explicit loops (``sum()`` of floats is compensated from
  Python 3.12 on);
* what the vectorised form multiplies by a 0/1 mask, or fills with NaN and masks out, is skipped:
  adding a zero changes no sum.

So a twin agrees with its vectorised kernel to the last bit; the tests
(tests/models/identification/test_row_kernels.py) check that on many random rows, with a 1e-15
tolerance that leaves room only for a platform whose numpy reduces in another order. The batch
computation keeps using the vectorised kernels; the streaming state uses these.

Per-calibration constants (the tables as Python floats, the logarithms of the fixed widths) are made
once per calibration by :func:`row_tables` (``Calibration.row_tables``), with a small memo of the log
transition matrices of the elapsed times seen.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from models.identification.calibration import Calibration
from models.identification.indicators import REPORT_CLIP
from models.identification.kernels import log_transition, method_features
from models.identification.transitions import transition_matrices

_HALF_LOG_2PI: Final = 0.5 * math.log(2.0 * math.pi)
_NAN3: Final = (math.nan, math.nan, math.nan)
#: Elapsed times whose log transition matrices a calibration keeps (cleared when full); a regular
#: sampling needs one or two.
LOG_TRANSITION_MEMO: Final = 64

Table = tuple[tuple[float, ...], ...]


def _nested(a: np.ndarray) -> Table:
    return tuple(tuple(r) for r in a.tolist())


@dataclass(frozen=True, slots=True)
class RowTables:
    """The constants a method needs per observation, as Python floats (features x stages tables).

    Built by :func:`row_tables` from a calibration's ``tables``; ``log_width``, ``log_softness``,
    ``log_std`` and ``point`` are computed with numpy from the same arrays as in
    :func:`models.identification.membership.range_log_density` and ``stage_log_likelihoods``.
    """

    method: str
    lo: tuple[float, ...]  # normalisation range per feature, raw units
    span: tuple[float, ...]  # hi - lo
    margin: float
    # paper: eq 24
    mu: Table
    sigma: Table
    # default: likelihood ('range' or 'gaussian'), outlier mixture, fusion
    likelihood: str
    lower: Table
    upper: Table
    softness: Table
    mid: Table  # (lower + upper) / 2
    log_width: Table  # log(upper - lower), log 1 where the width is 0
    log_softness: Table
    point: tuple[tuple[bool, ...], ...]  # width <= 1e-9 softness: a point density
    mean: Table
    std: Table
    log_std: Table
    range_stages: tuple[tuple[tuple[float, float, float, float, float, float, bool], ...], ...]
    # per feature, per stage: (lower, upper, softness, mid, log_width, log_softness, point)
    contamination: float
    log_keep: float  # log(1 - eps)
    log_outlier: float  # log(eps / (1 + 2 margin))
    critic_fusion: bool
    transition_rates_per_s: tuple[float, float]
    log_transition_memo: dict[float, list[list[float]]] = field(default_factory=dict, compare=False)


def row_tables(cal: Calibration, method: str) -> RowTables:
    """The per-observation constants of a method (raises ModelInputError for an unknown method)."""
    method_features(method)
    t = cal.tables
    lo, hi = t[f"{method}_lo"], t[f"{method}_hi"]
    lower, upper, softness = t["lower"], t["upper"], t["softness"]
    width = upper - lower
    d = cal.default
    eps = d.contamination
    mid = 0.5 * (lower + upper)
    log_width = np.log(np.where(width > 0, width, 1.0))
    log_softness = np.log(softness)
    point = width <= 1e-9 * softness
    columns = [a.tolist() for a in (lower, upper, softness, mid, log_width, log_softness, point)]
    range_stages = tuple(
        tuple(tuple(c[i][k] for c in columns) for k in range(lower.shape[1])) for i in range(lower.shape[0])
    )
    return RowTables(
        method=method,
        lo=tuple(lo.tolist()),
        span=tuple((hi - lo).tolist()),
        margin=cal.margin,
        mu=_nested(t["mu"]),
        sigma=_nested(t["sigma"]),
        likelihood=d.likelihood,
        lower=_nested(lower),
        upper=_nested(upper),
        softness=_nested(softness),
        mid=_nested(mid),
        log_width=_nested(log_width),
        log_softness=_nested(log_softness),
        point=tuple(tuple(r) for r in point.tolist()),
        mean=_nested(t["mean"]),
        std=_nested(t["std"]),
        log_std=_nested(np.log(t["std"])),
        range_stages=range_stages,
        contamination=eps,
        log_keep=math.log1p(-eps) if eps > 0.0 else 0.0,
        log_outlier=math.log(eps) - math.log(1.0 + 2.0 * cal.margin) if eps > 0.0 else -math.inf,
        critic_fusion=d.fusion == "critic",
        transition_rates_per_s=d.transition_rates_per_s,
    )


def log_transition_row(tab: RowTables, dt_s: float) -> list[list[float]]:
    """Twin of ``log_transition(transition_matrices(rates, [dt_s]))[0]`` (3 x 3), memoised per dt_s.

    The closed form of :mod:`models.identification.transitions`, term by term. A dt_s that is not a
    finite time >= 0 goes to the vectorised function, which raises its ModelInputError.
    """
    memo = tab.log_transition_memo
    found = memo.get(dt_s)
    if found is not None:
        return found
    if not 0.0 <= dt_s < math.inf:
        vectorised: list[list[float]] = log_transition(
            transition_matrices(tab.transition_rates_per_s, [dt_s])
        )[0].tolist()
        return vectorised
    a, b = tab.transition_rates_per_s
    x = abs(b - a) * dt_s  # _phi(x) = (1 - exp(-x)) / x, phi(0) = 1
    small = x < 1e-300
    xs = 1.0 if small else x
    p11, p22, e_min = np.exp([-a * dt_s, -b * dt_s, -min(a, b) * dt_s]).tolist()
    m_b, m_x, m_a = np.expm1([-b * dt_s, -xs, -a * dt_s]).tolist()
    p23 = -m_b
    p12 = a * dt_s * e_min * (1.0 if small else -m_x / xs)
    p13 = min(max(-m_a - p12, 0.0), 1.0)
    upper = [p11, p12, p13, p22, p23]
    # log 0 = -inf (a zero rate, or the lower triangle), as under log_transition's errstate
    logs = np.log([p if p > 0.0 else 1.0 for p in upper]).tolist()
    l11, l12, l13, l22, l23 = (lg if p > 0.0 else -math.inf for lg, p in zip(logs, upper, strict=True))
    found = [[l11, l12, l13], [-math.inf, l22, l23], [-math.inf, -math.inf, 0.0]]
    if len(memo) >= LOG_TRANSITION_MEMO:
        memo.clear()
    memo[dt_s] = found
    return found


@dataclass(frozen=True, slots=True)
class RowFeatures:
    """Normalised features of one observation (the fields of kernels.Features for one row)."""

    z: tuple[float, ...]  # normalised (reported), NaN where missing
    zc: tuple[float, ...]  # clipped to [-margin, 1 + margin] for arithmetic
    usable: tuple[bool, ...]
    outside: tuple[bool, ...]
    far: tuple[bool, ...]


def row_features(tab: RowTables, raw: Sequence[float]) -> RowFeatures:
    """Twin of ``kernels.features`` for one row of raw features (NaN where missing)."""
    band = 1.0 + tab.margin
    z, zc, usable, outside, far = [], [], [], [], []
    for v, lo, span in zip(raw, tab.lo, tab.span, strict=True):
        if math.isnan(v):
            z.append(math.nan)
            zc.append(math.nan)
            usable.append(False)
            outside.append(False)
            far.append(False)
            continue
        # finite inputs: an overflow is +-inf (quietly, like the batch's errstate), clipped here
        x = min(max((v - lo) / span, -REPORT_CLIP), REPORT_CLIP)
        z.append(x)
        zc.append(min(max(x, -tab.margin), band))
        usable.append(True)
        outside.append(x < 0.0 or x > 1.0)
        far.append(x < -tab.margin or x > band)
    return RowFeatures(tuple(z), tuple(zc), tuple(usable), tuple(outside), tuple(far))


def equal_weights_row(usable: Sequence[bool]) -> tuple[float, ...]:
    """Twin of ``kernels.equal_weights`` for one row."""
    n = float(list(usable).count(True))
    if n == 0.0:
        return tuple(1.0 / len(usable) for _ in usable)
    return tuple((1.0 if u else 0.0) / n for u in usable)


def _softmax3(log_rows: list[tuple[float, ...] | None]) -> list[tuple[float, ...]]:
    """Twin of ``membership.softmax_last`` over rows of 3 finite values (None: a missing row, NaN)."""
    shifted: list[float] = []
    for lv in log_rows:
        if lv is not None:
            top = max(lv)
            if not math.isfinite(top):
                top = 0.0
            shifted += [v - top for v in lv]
    e = np.exp(shifted).tolist()
    out: list[tuple[float, ...]] = []
    j = 0
    for lv in log_rows:
        if lv is None:
            out.append(_NAN3)
            continue
        e0, e1, e2 = e[j : j + 3]
        j += 3
        s = 0.0
        s += e0
        s += e1
        s += e2
        out.append((e0 / s, e1 / s, e2 / s))
    return out


def paper_memberships_row(tab: RowTables, zc: Sequence[float]) -> list[tuple[float, ...]]:
    """Twin of ``kernels.paper_membership_table`` for one row: (4 features) x (3 stages)."""
    logs: list[tuple[float, ...] | None] = []
    for x, mu, sigma in zip(zc, tab.mu, tab.sigma, strict=True):
        if math.isnan(x):
            logs.append(None)
            continue
        d = [(x - m) / s for m, s in zip(mu, sigma, strict=True)]
        logs.append(tuple(-(v * v) for v in d))
    return _softmax3(logs)


def paper_probabilities_row(memberships: Sequence[Sequence[float]], weights: Sequence[float]) -> list[float]:
    """Twin of ``kernels.paper_probabilities`` for one row (eq 25)."""
    out = [0.0, 0.0, 0.0]
    for p, w in zip(memberships, weights, strict=True):
        for k in range(3):
            v = p[k]
            out[k] += (0.0 if math.isnan(v) else v) * w
    return out


def default_log_likelihoods_row(tab: RowTables, zc: Sequence[float]) -> list[tuple[float, ...] | None]:
    """Twin of ``kernels.default_log_likelihoods`` for one row: 4 rows of 3, None where missing."""
    present = [i for i, x in enumerate(zc) if x == x]  # not NaN
    dens: list[float] = []
    if tab.likelihood == "gaussian":
        for i in present:
            x = zc[i]
            for mean, std, log_std in zip(tab.mean[i], tab.std[i], tab.log_std[i], strict=True):
                d = (x - mean) / std
                dens.append(-0.5 * d * d - log_std - _HALF_LOG_2PI)
    else:
        dens = _range_log_density_row(tab, zc, present)
    if tab.contamination > 0.0:  # mix_outliers
        dens = np.logaddexp([tab.log_keep + v for v in dens], tab.log_outlier).tolist()
    out: list[tuple[float, ...] | None] = [None] * len(zc)
    for j, i in enumerate(present):
        out[i] = tuple(dens[3 * j : 3 * j + 3])
    return out


def _range_log_density_row(tab: RowTables, zc: Sequence[float], present: list[int]) -> list[float]:
    """``membership.range_log_density`` of the present features, flattened (feature-major)."""
    from scipy.special import log_ndtr

    args: list[float] = []  # the hi arguments of log_ndtr, then the lo ones
    los: list[float] = []
    for i in present:
        x = zc[i]
        for a, b, s, *_ in tab.range_stages[i]:
            u = (x - a) / s
            v = (x - b) / s
            if v > 0.0:  # upper tail
                args.append(-v)
                los.append(-u)
            else:
                args.append(u)
                los.append(v)
    n = len(los)
    args += los
    lnd = log_ndtr(args)
    lnd_hi = lnd[:n]
    w = -np.expm1(lnd[n:] - lnd_hi)
    # log(w) only where w > 0: w = 0 makes log_box -inf, non-finite, so the point density is used there
    pos = w > 0.0
    log_diff = (lnd_hi + np.log(np.where(pos, w, 1.0))).tolist()
    pos_list = pos.tolist()
    out: list[float] = []
    j = 0
    for i in present:
        x = zc[i]
        for _, _, s, mid, log_width, log_s, point in tab.range_stages[i]:
            if not point and pos_list[j]:
                log_box = log_diff[j] - log_width
                if -math.inf < log_box < math.inf:
                    out.append(log_box)
                    j += 1
                    continue
            d = (x - mid) / s
            out.append(-0.5 * d * d - log_s - _HALF_LOG_2PI)
            j += 1
    return out


def per_feature_evidence_row(log_lik: list[tuple[float, ...] | None]) -> list[tuple[float, ...]]:
    """Twin of ``kernels.per_feature_evidence`` for one row: NaN rows where missing."""
    return _softmax3(log_lik)


def default_fused_row(
    tab: RowTables, log_lik: list[tuple[float, ...] | None], weights: Sequence[float], usable: Sequence[bool]
) -> list[float]:
    """Twin of ``kernels.default_fused`` for one row: fused log-likelihoods shifted to a maximum of 0."""
    n_usable = list(usable).count(True)
    fused = [0.0, 0.0, 0.0]
    for ll, w, u in zip(log_lik, weights, usable, strict=True):
        c = w * n_usable if tab.critic_fusion else (1.0 if u else 0.0)
        for k in range(3):
            fused[k] += (0.0 if ll is None else ll[k]) * c
    top = max(fused)
    return [v - top for v in fused]


def filter_update_row(
    log_alpha: Sequence[float], log_p: Sequence[Sequence[float]], log_lik: Sequence[float]
) -> list[float]:
    """Twin of ``kernels.filter_update``: one forward-filter step in log space, in Python floats."""
    n = len(log_alpha)
    # pred_j = logsumexp_i(log alpha_i + log P_ij): each column shifted by its maximum (0 if -inf)
    a = [[la + p for p in row] for la, row in zip(log_alpha, log_p, strict=True)]
    tops = [max(col) for col in zip(*a, strict=True)]
    tops = [t if t > -math.inf else 0.0 for t in tops]  # finite or -inf (no +inf: log P <= 0)
    e = np.exp([v - t for row in a for v, t in zip(row, tops, strict=True)]).tolist()
    sums = []
    for j in range(n):
        s = 0.0
        for i in range(n):
            s += e[i * n + j]
        sums.append(s)
    # log 0 = -inf (a column of -inf only), as under the vectorised errstate
    logs = np.log([s if s > 0.0 else 1.0 for s in sums]).tolist()
    new = [
        ev + ((lg if s > 0.0 else -math.inf) + t)
        for ev, lg, s, t in zip(log_lik, logs, sums, tops, strict=True)
    ]
    # minus logsumexp(new): its maximum term is exp(0) = 1, so the sum is >= 1
    top = max(new)
    if not -math.inf < top < math.inf:
        top = 0.0
    s = 0.0
    for v in np.exp([v - top for v in new]).tolist():
        s += v
    norm = (np.log([s]).tolist()[0] if s > 0.0 else -math.inf) + top
    return [v - norm for v in new]


def argmax_row(values: Sequence[float]) -> int:
    """Twin of ``np.argmax`` for a short list: the first maximum, or the first NaN if there is one."""
    best = 0
    for i, v in enumerate(values):
        if math.isnan(v):
            return i
        if v > values[best]:
            best = i
    return best


def normalised_exp(log_values: Sequence[float]) -> list[float]:
    """exp(log_values) / sum(exp(log_values)), as the streaming state turns log alpha into probabilities."""
    e = np.exp(list(log_values)).tolist()
    s = 0.0
    for v in e:
        s += v
    return [v / s for v in e]
