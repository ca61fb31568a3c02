"""The answer for one observation, and the flags both computations attach to it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from models.identification.indicators import INDICATORS, STAGES


@dataclass(frozen=True)
class Assessment:
    """The classifier's answer for one observation, with its evidence.

    Attributes
    ----------
    method : str
        ``paper`` or ``default``.
    status : str
        ``ok`` (a stage is given), ``warming_up`` (too little history: the CRITIC window is not full,
        or the only indicator is an OFT whose slope needs a second reading) or ``out_of_calibration``
        (a normalised feature lies beyond [-margin, 1 + margin]; no stage is forced).
    stage : str or None
        The identified stage when ``status == 'ok'``, else None.
    probabilities : dict
        Stage -> probability, finite, non-negative, summing to 1. Paper method: M_k (eq 25) when ok,
        1/3 each otherwise. Default method: the filtered stage probabilities (for an observation that
        is not used as evidence: the prediction to its time).
    weights : dict
        Indicator -> weight used (CRITIC on the window when ok, equal over the present features
        otherwise); 0 for a missing indicator. Sums to 1.
    memberships : dict
        Indicator -> (stage -> membership) or None when missing. Paper: eq 24 scaled per indicator.
        Default: the indicator's own stage likelihoods scaled to sum 1.
    indicators : dict
        Indicator -> normalised feature value (eq 19) or None when missing. For the paper method the
        ``oft`` entry is the normalised OFT *slope*.
    flags : tuple of str
        What was unusual (``missing:wsr``, ``outside_range:crf``, ``far_outside_range:crfa``,
        ``oft_slope_unavailable``, ``equal_weights``, ``constant_feature:wsr``, ``constant_window``,
        ``critic_degenerate``, ``no_usable_feature``).
    """

    method: str
    status: str
    stage: str | None
    probabilities: dict[str, float]
    weights: dict[str, float]
    memberships: dict[str, dict[str, float] | None]
    indicators: dict[str, float | None]
    flags: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {
            "method": self.method,
            "status": self.status,
            "stage": self.stage,
            "probabilities": dict(self.probabilities),
            "weights": dict(self.weights),
            "memberships": {k: (None if v is None else dict(v)) for k, v in self.memberships.items()},
            "indicators": dict(self.indicators),
            "flags": list(self.flags),
        }


MaskRow = NDArray[np.bool_] | Sequence[bool]
FloatRow = NDArray[np.float64] | Sequence[float]


def row_flags(
    features: tuple[str, ...],
    *,
    raw_missing: MaskRow,
    slope_unavailable: bool,
    outside: MaskRow,
    far: MaskRow,
    usable: MaskRow,
    ok: bool,
    degenerate: bool,
    constant: MaskRow,
) -> tuple[str, ...]:
    """Flags of one observation (see Assessment.flags); the masks are arrays or sequences of bool."""
    out = [f"missing:{INDICATORS[i]}" for i in range(len(INDICATORS)) if raw_missing[i]]
    if slope_unavailable:
        out.append("oft_slope_unavailable")
    out += [f"outside_range:{features[i]}" for i in range(len(features)) if outside[i] and not far[i]]
    out += [f"far_outside_range:{features[i]}" for i in range(len(features)) if far[i]]
    if not any(usable):
        out.append("no_usable_feature")
    if not ok:
        out.append("equal_weights")
    else:
        const_use = [bool(constant[i] and usable[i]) for i in range(len(features))]
        if degenerate:
            every = all(const_use[i] for i in range(len(features)) if usable[i])
            out.append("constant_window" if every else "critic_degenerate")
        out += [f"constant_feature:{features[i]}" for i in range(len(features)) if const_use[i]]
    return tuple(out)


def _floats(a: Any) -> Any:
    """A row as Python floats (nested lists for a table): an ndarray's tolist(), a sequence as is."""
    return a.tolist() if isinstance(a, np.ndarray) else a


def make_assessment(
    method: str,
    status: str,
    stage: int,
    probabilities: FloatRow,
    weights: FloatRow,
    memberships: NDArray[np.float64] | Sequence[Sequence[float]],
    normalised: FloatRow,
    flags: tuple[str, ...],
) -> Assessment:
    """Build an Assessment from one row of arrays or of Python floats (stage -1 means none)."""
    probabilities, weights = _floats(probabilities), _floats(weights)
    memberships, normalised = _floats(memberships), _floats(normalised)
    return Assessment(
        method=method,
        status=status,
        stage=None if stage < 0 else STAGES[stage],
        probabilities=dict(zip(STAGES, map(float, probabilities), strict=True)),
        weights=dict(zip(INDICATORS, map(float, weights), strict=True)),
        memberships={
            name: None if any(math.isnan(v) for v in row) else dict(zip(STAGES, map(float, row), strict=True))
            for name, row in zip(INDICATORS, memberships, strict=True)
        },
        indicators={
            name: None if math.isnan(v) else float(v) for name, v in zip(INDICATORS, normalised, strict=True)
        },
        flags=flags,
    )
