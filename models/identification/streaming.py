"""The per-asset classifier state: one observation at a time, small, serialisable, resettable.

The service keeps one :class:`ClassifierState` per asset (in its database, as ``to_dict()``), feeds it
each observation in time order with :meth:`ClassifierState.update`, and calls :meth:`reset` when a
maintenance event happens. The state holds only what the next answer needs:

* the count of accepted observations since the reset (warm-up),
* the last ``window`` accepted normalised feature rows (CRITIC window, eqs 20-23),
* the time and value of the last OFT reading (the paper method's causal OFT slope),
* the time of the last observation and the log of the filtered stage probabilities (default method).

The same sequence through :func:`models.identification.batch.assess_sequence` gives the same answers
to 1e-12 (tests/models/identification/test_streaming_batch.py). An update computes one observation
with the one-row twins of the batch's kernels (:mod:`models.identification.row_kernels`,
:func:`models.identification.critic.critic_row_weights`), equal to them to the last bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final

import numpy as np

from models.exceptions import ModelInputError
from models.identification.assessment import Assessment, make_assessment, row_flags
from models.identification.calibration import Calibration
from models.identification.critic import critic_row_weights
from models.identification.indicators import INDICATORS, STAGES
from models.identification.kernels import (
    STATUS_OK,
    STATUS_OUT_OF_CALIBRATION,
    STATUS_WARMING_UP,
    method_features,
    method_window,
)
from models.identification.row_kernels import (
    argmax_row,
    default_fused_row,
    default_log_likelihoods_row,
    equal_weights_row,
    filter_update_row,
    log_transition_row,
    normalised_exp,
    paper_memberships_row,
    paper_probabilities_row,
    per_feature_evidence_row,
    row_features,
)

STATE_SCHEMA_VERSION: Final = 1


def _finite_or_none(name: str, v: float | None) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ModelInputError(f"{name} must be a finite number or None, got {v!r}")
    return float(v)


class ClassifierState:
    """Streaming stage classifier of one asset.

    Parameters
    ----------
    calibration : Calibration
        The artifact the asset uses (with the asset's filter prior, see ``with_prior``).
    method : {'default', 'paper'}
        The default method (likelihood fusion + left-to-right filter) or the paper's method.

    Examples
    --------
    >>> state = ClassifierState(load_default_calibration())          # doctest: +SKIP
    >>> a = state.update(0.0, oft_m=6e-7, wsr_m=5e-7, crf_hz=3300.0, crfa=0.01)  # doctest: +SKIP
    >>> saved = state.to_dict(); state = ClassifierState.from_dict(saved, calibration)  # doctest: +SKIP
    """

    def __init__(self, calibration: Calibration, method: str = "default") -> None:
        self._features = method_features(method)
        self.calibration = calibration
        self.method = method
        self._window_len = method_window(calibration, method)
        self._calibration_id = calibration.fingerprint
        self._tables = calibration.row_tables[method]
        self.reset()

    def reset(self) -> None:
        """Forget everything (a maintenance event, or a new calibration): back to the prior."""
        self.n_accepted = 0
        self.window: list[list[float]] = []
        self.last_time_s: float | None = None
        self.last_oft: tuple[float, float] | None = None
        with np.errstate(divide="ignore"):
            self.log_alpha = np.log(
                np.asarray(self.calibration.default.initial_probabilities, dtype=np.float64)
            )

    # -- one observation ------------------------------------------------------------------------

    def update(
        self,
        timestamp_s: float,
        *,
        oft_m: float | None = None,
        wsr_m: float | None = None,
        crf_hz: float | None = None,
        crfa: float | None = None,
    ) -> Assessment:
        """Advance by one observation and return its assessment.

        Parameters
        ----------
        timestamp_s : float
            Observation time [s] (e.g. POSIX seconds), not earlier than the previous observation's.
        oft_m, wsr_m, crf_hz, crfa : float or None
            Oil film thickness [m], wear surface roughness [m], contact resonance frequency [Hz] and
            its amplitude, a PSD value [(m/s^2)^2/Hz]; None when not measured. At least one is
            required.

        Returns
        -------
        Assessment

        Raises
        ------
        ModelInputError
            Non-finite value, no indicator at all, or a time earlier than the previous one. The state
            is unchanged when this is raised.
        """
        t = _finite_or_none("timestamp_s", timestamp_s)
        if math.isnan(t):
            raise ModelInputError("timestamp_s is required")
        raw = [
            _finite_or_none(n, v)
            for n, v in zip(("oft_m", "wsr_m", "crf_hz", "crfa"), (oft_m, wsr_m, crf_hz, crfa), strict=True)
        ]
        missing = [math.isnan(v) for v in raw]
        if all(missing):
            raise ModelInputError("an observation needs at least one of oft_m, wsr_m, crf_hz, crfa")
        if self.last_time_s is not None and t < self.last_time_s:
            raise ModelInputError(
                f"timestamp_s {t!r} is earlier than the previous observation's {self.last_time_s!r}"
            )

        tab = self._tables
        if self.method != "paper":
            # Before anything changes: an elapsed time that overflows (1e308 after -1e308) is refused
            # here, with the state as it was (it was refused after the window had taken the row).
            dt = 0.0 if self.last_time_s is None else t - self.last_time_s
            if not math.isfinite(dt):
                raise ModelInputError(
                    f"timestamp_s {t!r} is not a finite number of seconds after the previous "
                    f"observation's {self.last_time_s!r}"
                )
            log_p = log_transition_row(tab, dt)
        slope_unavailable = False
        row = raw
        if self.method == "paper":
            slope = math.nan
            if not missing[0] and self.last_oft is not None and t > self.last_oft[0]:
                # Python floats overflow to inf quietly, like the batch's errstate; then clipped
                slope = (raw[0] - self.last_oft[1]) / (t - self.last_oft[0])
                slope = min(max(slope, -1e300), 1e300)
            slope_unavailable = not missing[0] and math.isnan(slope)
            row = [slope, *raw[1:]]
        f = row_features(tab, row)
        usable, far = f.usable, f.far

        accepted = any(usable) and not any(far)
        if accepted:
            self.n_accepted += 1
            self.window.append(list(f.zc))
            del self.window[: -self._window_len]
        ok = accepted and self.n_accepted >= self._window_len
        status = STATUS_OK if ok else (STATUS_OUT_OF_CALIBRATION if any(far) else STATUS_WARMING_UP)

        constant: tuple[bool, ...] = (False,) * len(self._features)
        degenerate = False
        weights: Sequence[float]
        if ok:
            cr = critic_row_weights(self.window, usable)
            weights, constant, degenerate = cr.weights, cr.constant, cr.degenerate
        else:
            weights = equal_weights_row(usable)

        memberships: Sequence[Sequence[float]]
        probs: Sequence[float]
        if self.method == "paper":
            memberships = paper_memberships_row(tab, f.zc)
            probs = paper_probabilities_row(memberships, weights) if ok else [1.0 / 3.0] * 3
        else:
            log_lik = default_log_likelihoods_row(tab, f.zc)
            memberships = per_feature_evidence_row(log_lik)
            evidence = default_fused_row(tab, log_lik, weights, usable) if accepted else [0.0] * 3
            log_alpha = filter_update_row(self.log_alpha.tolist(), log_p, evidence)
            self.log_alpha = np.array(log_alpha)
            probs = normalised_exp(log_alpha)

        self.last_time_s = t
        if not missing[0]:
            self.last_oft = (t, raw[0])
        stage = argmax_row(probs) if ok else -1
        flags = row_flags(
            self._features,
            raw_missing=missing,
            slope_unavailable=slope_unavailable,
            outside=f.outside,
            far=far,
            usable=usable,
            ok=ok,
            degenerate=degenerate,
            constant=constant,
        )
        return make_assessment(self.method, status, stage, probs, weights, memberships, f.z, flags)

    # -- persistence ----------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The state as plain JSON types; floats round-trip exactly through json (shortest repr)."""
        return {
            "schema_version": STATE_SCHEMA_VERSION,
            "method": self.method,
            "calibration_id": self._calibration_id,
            "n_accepted": self.n_accepted,
            "window": [[None if math.isnan(v) else v for v in r] for r in self.window],
            "last_time_s": self.last_time_s,
            "last_oft": None if self.last_oft is None else list(self.last_oft),
            "log_alpha": [None if math.isinf(v) else float(v) for v in self.log_alpha],
        }

    @classmethod
    def from_dict(cls, data: Any, calibration: Calibration) -> ClassifierState:
        """Restore a state saved by :meth:`to_dict`; raises ModelInputError if it does not fit."""
        if not isinstance(data, dict) or data.get("schema_version") != STATE_SCHEMA_VERSION:
            raise ModelInputError(
                f"classifier state must be a dict with schema_version {STATE_SCHEMA_VERSION}"
            )
        state = cls(calibration, str(data.get("method")))
        if data.get("calibration_id") != state._calibration_id:
            raise ModelInputError("classifier state belongs to another calibration; start a new state")
        try:
            n_acc = int(data["n_accepted"])
            window = [[math.nan if v is None else float(v) for v in r] for r in data["window"]]
            last_t = None if data["last_time_s"] is None else float(data["last_time_s"])
            lo = data["last_oft"]
            last_oft = None if lo is None else (float(lo[0]), float(lo[1]))
            log_alpha = np.array([-math.inf if v is None else float(v) for v in data["log_alpha"]])
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ModelInputError(f"classifier state is malformed: {exc}") from None
        if (
            n_acc < 0
            or len(window) > state._window_len
            or any(len(r) != len(INDICATORS) for r in window)
            or log_alpha.shape != (len(STAGES),)
            or np.isnan(log_alpha).any()
            or not np.isfinite(log_alpha).any()
        ):
            raise ModelInputError("classifier state is malformed: wrong sizes or values")
        state.n_accepted, state.window, state.last_time_s = n_acc, window, last_t
        state.last_oft, state.log_alpha = last_oft, log_alpha
        return state
