"""Calibration: from labelled indicator samples to the versioned parameters of both methods.

A calibration is built from any labelled series (the bundled physics simulation, or a user's own rig
data as in the paper's section 4) by :func:`build_calibration`; it does not care where the samples came
from. It holds

* the min-max ranges of the raw indicators and of the OFT slope over the calibration series (eq 19);
* the paper method's membership parameters: per-stage means mu and the stage-share widths sigma (eq 24);
* the default method's per-stage likelihood tables (the extended range, noise softness, and the
  Gaussian alternative's mean and std of each stage's normalised values) and its filter prior: the
  rates at which stages are left [1/s] and the stage probabilities after a reset. The prior is *stated*
  (a setting), never estimated from the calibration run: the sample counts and dwell times of a
  calibration protocol say where that protocol put its boundaries, not how a plant degrades;
* the feature settings it assumes and its provenance.

It is stored as JSON by :mod:`models.identification.artifact`.

References
----------
Xu, C., Zhang, Q., Fan, Q., Tong, Y. (2025). Lubricants 13, 383, eqs 19 and 24, sections 3 and 4.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.exceptions import ModelInputError
from models.identification.indicators import (
    DEFAULT_FEATURES,
    DEFAULT_MARGIN,
    PAPER_FEATURES,
    RANGE_FEATURES,
    STAGES,
    as_indicator_matrix,
    as_times,
    causal_oft_slope,
    normalise,
    stage_index,
)

if TYPE_CHECKING:
    from models.identification.row_kernels import RowTables

#: Version of the artifact layout; bump on any incompatible change.
SCHEMA_VERSION: Final = 1
ARTIFACT_KIND: Final = "lubmon.identification.calibration"
METHODS: Final = ("paper", "default")
FUSIONS: Final = ("product", "critic")
LIKELIHOODS: Final = ("range", "gaussian")
TRANSITIONS: Final = ("good_lubrication->normal_wear", "normal_wear->severe_wear")

#: CRITIC window length [observations]; 4 as in the paper (section 3.1).
DEFAULT_WINDOW: Final = 4
#: Floor of the default method's per-stage spreads (range softness or Gaussian std) [normalised
#: units, i.e. a fraction of the calibration range]: 0.5 % of the range. Where the calibration data
#: are noisy the spread estimated from them is larger and the floor does not matter; where they are
#: noise-free (a simulation) the floor alone sets how sharp a stage's edges are. It must stay well
#: below one protocol step (0.1 um of WSR is 2.9 % of the paper's 3.5 um range), or the first sample
#: after a boundary cannot be told from the last one before it (measured: docs/science/identification.md).
DEFAULT_SPREAD_FLOOR: Final = 0.005
#: Probability that one reading is a gross error (outlier mixture of the default likelihood).
DEFAULT_CONTAMINATION: Final = 0.01
#: Prior mean time spent in good lubrication and in normal wear before moving on [s]. One day each: a
#: stated prior, not a property of the calibration run; the accuracy is flat over a wide range around
#: it (benchmarks/study_identification.py --sensitivity). Configure it per asset.
DEFAULT_MEAN_DWELL_S: Final = (86400.0, 86400.0)
#: Stage probabilities after a reset (a new asset or a maintenance event): nothing assumed.
DEFAULT_INITIAL_PROBABILITIES: Final = (1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0)


@dataclass(frozen=True)
class LabelledSamples:
    """A labelled calibration series.

    Attributes
    ----------
    times_s : ndarray, shape (n,)
        Observation times [s], non-decreasing within each run.
    indicators : ndarray, shape (n, 4)
        Raw OFT [m], WSR [m], CRF [Hz], CRFA [(m/s^2)^2/Hz]; NaN where missing.
    stages : ndarray of int, shape (n,)
        Index into STAGES of each sample's true stage.
    runs : ndarray of int, shape (n,)
        Run of each sample; the OFT slope is computed within a run only.
    """

    times_s: NDArray[np.float64]
    indicators: NDArray[np.float64]
    stages: NDArray[np.int64]
    runs: NDArray[np.int64]


def labelled_samples(
    times_s: ArrayLike,
    indicators: ArrayLike,
    stages: Sequence[str] | ArrayLike,
    runs: ArrayLike | None = None,
) -> LabelledSamples:
    """Validate and bundle a labelled series (stages as names or indices into STAGES)."""
    x = as_indicator_matrix(indicators)
    n = x.shape[0]
    st_raw = list(np.asarray(stages).tolist())
    if len(st_raw) != n:
        raise ModelInputError(f"stages has {len(st_raw)} entries for {n} samples")
    st = np.array([stage_index(s) if isinstance(s, str) else int(s) for s in st_raw], dtype=np.int64)
    if n and ((st < 0) | (st >= len(STAGES))).any():
        raise ModelInputError(f"stage indices must be 0..{len(STAGES) - 1}")
    run = np.zeros(n, dtype=np.int64) if runs is None else np.asarray(runs, dtype=np.int64)
    if run.shape != (n,):
        raise ModelInputError(f"runs must have shape ({n},), got {run.shape}")
    t = np.asarray(times_s, dtype=np.float64)
    if t.shape != (n,) or not np.isfinite(t).all():
        raise ModelInputError(f"times_s must be {n} finite times [s]")
    for r in np.unique(run):
        as_times(t[run == r], int((run == r).sum()))
    return LabelledSamples(times_s=t, indicators=x, stages=st, runs=run)


@dataclass(frozen=True)
class CalibrationSettings:
    """Choices that are not estimated from the calibration data (all documented priors)."""

    margin: float = DEFAULT_MARGIN
    paper_window: int = DEFAULT_WINDOW
    default_window: int = DEFAULT_WINDOW
    spread_floor: float = DEFAULT_SPREAD_FLOOR
    contamination: float = DEFAULT_CONTAMINATION
    likelihood: str = "range"
    fusion: str = "product"
    mean_dwell_s: tuple[float, float] = DEFAULT_MEAN_DWELL_S
    initial_probabilities: tuple[float, float, float] = DEFAULT_INITIAL_PROBABILITIES


@dataclass(frozen=True)
class PaperParameters:
    """Paper method: CRITIC window and eq 24's mu and sigma, shape (4 features, 3 stages)."""

    window: int
    mu: tuple[tuple[float, ...], ...]
    sigma: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class DefaultParameters:
    """Default method: per-stage likelihood tables (4 features x 3 stages), outlier mixture, filter prior.

    ``likelihood`` selects the stage density of a normalised feature: ``range`` (uniform on
    [range_lower, range_upper] blurred by N(0, range_softness^2)) or ``gaussian`` (N(mean, std)).
    """

    window: int
    likelihood: str
    mean: tuple[tuple[float, ...], ...]
    std: tuple[tuple[float, ...], ...]
    range_lower: tuple[tuple[float, ...], ...]
    range_upper: tuple[tuple[float, ...], ...]
    range_softness: tuple[tuple[float, ...], ...]
    spread_floor: float
    contamination: float
    fusion: str
    transition_rates_per_s: tuple[float, float]
    initial_probabilities: tuple[float, float, float]


@dataclass(frozen=True)
class Calibration:
    """Everything both methods need; see :func:`build_calibration` and :func:`calibration_to_dict`.

    ``ranges`` holds (min, max) per entry of RANGE_FEATURES in raw units (OFT slope in m/s).
    """

    ranges: tuple[tuple[float, float], ...]
    margin: float
    paper: PaperParameters
    default: DefaultParameters
    feature_settings: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION

    def range_arrays(self, features: Sequence[str]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(lo, hi) arrays of the normalisation ranges of the given features (fresh copies)."""
        idx = [RANGE_FEATURES.index(f) for f in features]
        r = np.asarray(self.ranges, dtype=np.float64)[idx]
        return r[:, 0].copy(), r[:, 1].copy()

    @cached_property
    def tables(self) -> dict[str, NDArray[np.float64]]:
        """The parameters as read-only numpy arrays, built once per calibration (hot-path speed)."""
        out = {
            "paper_lo": self.range_arrays(PAPER_FEATURES)[0],
            "paper_hi": self.range_arrays(PAPER_FEATURES)[1],
            "default_lo": self.range_arrays(DEFAULT_FEATURES)[0],
            "default_hi": self.range_arrays(DEFAULT_FEATURES)[1],
            "mu": np.asarray(self.paper.mu, dtype=np.float64),
            "sigma": np.asarray(self.paper.sigma, dtype=np.float64),
            "mean": np.asarray(self.default.mean, dtype=np.float64),
            "std": np.asarray(self.default.std, dtype=np.float64),
            "lower": np.asarray(self.default.range_lower, dtype=np.float64),
            "upper": np.asarray(self.default.range_upper, dtype=np.float64),
            "softness": np.asarray(self.default.range_softness, dtype=np.float64),
        }
        for a in out.values():
            a.setflags(write=False)
        return out

    @cached_property
    def row_tables(self) -> dict[str, RowTables]:
        """Each method's per-observation constants as Python floats (the streaming path), built once."""
        from models.identification.row_kernels import row_tables

        return {m: row_tables(self, m) for m in METHODS}

    @cached_property
    def fingerprint(self) -> str:
        """sha256 of the parameters (everything but the provenance): the identity a state checks."""
        from models.identification.artifact import calibration_fingerprint, calibration_to_dict

        return calibration_fingerprint(calibration_to_dict(self))


def _stage_stats(
    z: NDArray[np.float64], stages: NDArray[np.int64], features: Sequence[str]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per feature and stage: (count, mean, sample std) of the non-missing normalised values."""
    nf = z.shape[1]
    count = np.zeros((nf, len(STAGES)))
    mean = np.zeros((nf, len(STAGES)))
    std = np.zeros((nf, len(STAGES)))
    for k, stage in enumerate(STAGES):
        for i in range(nf):
            v = z[(stages == k) & ~np.isnan(z[:, i]), i]
            if v.size == 0:
                raise ModelInputError(
                    f"no calibration sample of stage {stage} has a value for {features[i]}; every stage "
                    "needs at least one"
                )
            count[i, k] = v.size
            mean[i, k] = float(v.mean())
            std[i, k] = float(v.std(ddof=1)) if v.size > 1 else 0.0
    return count, mean, std


def _range_stats(
    z: NDArray[np.float64], stages: NDArray[np.int64], runs: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per feature and stage: extended range (lower, upper) and noise of the values (see build)."""
    nf = z.shape[1]
    lower = np.zeros((nf, len(STAGES)))
    upper = np.zeros((nf, len(STAGES)))
    noise = np.zeros((nf, len(STAGES)))
    for k in range(len(STAGES)):
        for i in range(nf):
            steps: list[NDArray[np.float64]] = []
            second: list[NDArray[np.float64]] = []
            values: list[NDArray[np.float64]] = []
            for r in np.unique(runs):
                sel = (stages == k) & (runs == r)
                # consecutive runs of this stage within the run, in calibration order
                idx = np.flatnonzero(sel)
                for block in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
                    v = z[block, i]
                    v = v[~np.isnan(v)]
                    values.append(v)
                    steps.append(np.abs(np.diff(v)))
                    second.append(np.diff(v, 2))
            v_all = np.concatenate(values)
            st = np.concatenate(steps)
            d2 = np.concatenate(second)
            delta = float(np.median(st)) if st.size else 0.0
            lower[i, k] = float(v_all.min()) - 0.5 * delta
            upper[i, k] = float(v_all.max()) + 0.5 * delta
            noise[i, k] = float(np.sqrt(np.mean(d2 * d2) / 6.0)) if d2.size else 0.0
    return lower, upper, noise


def calibration_features(samples: LabelledSamples) -> NDArray[np.float64]:
    """Raw feature table (n, 5) in RANGE_FEATURES order: oft, oft_slope (within runs), wsr, crf, crfa."""
    x = samples.indicators
    slope = np.full(x.shape[0], np.nan)
    for r in np.unique(samples.runs):
        sel = samples.runs == r
        slope[sel] = causal_oft_slope(samples.times_s[sel], x[sel, 0])
    return np.column_stack([x[:, 0], slope, x[:, 1], x[:, 2], x[:, 3]])


def build_calibration(
    samples: LabelledSamples,
    *,
    settings: CalibrationSettings | None = None,
    feature_settings: Mapping[str, Any] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> Calibration:
    """Estimate both methods' parameters from a labelled series.

    Parameters
    ----------
    samples : LabelledSamples
        The labelled calibration series (every stage present, every indicator non-constant).
    settings : CalibrationSettings, optional
        The stated priors and numerical choices (window, margin, std floor, filter prior).
    feature_settings : mapping, optional
        The feature extraction settings the indicators were computed with (versions), stored as given.
    provenance : mapping, optional
        Where the samples came from (scenario, seed, physics inputs, file, lubmon version, created_at).

    Returns
    -------
    Calibration

    Notes
    -----
    Paper method (eq 24): mu_ik is the mean of normalised feature i over the stage-k samples, sigma_ik
    the share n_ik / n_i of the samples with a value of feature i that are in stage k (the OFT slope has
    no value at the first sample of a run, so its shares are over one sample fewer per run). Default
    method: per stage, the range [min - delta/2, max + delta/2] of the values, delta the median step
    between successive values of the stage (a sampled ramp covers its range up to half a step beyond
    its extreme samples), blurred by the stage's noise (from second differences of successive values,
    sqrt(mean(d2^2) / 6) for white noise on a straight line), floored at ``spread_floor``; and, for the
    Gaussian option, the mean and sample standard deviation (ddof = 1; 0 for one sample), floored.

    References
    ----------
    Xu et al. (2025), eqs 19 and 24.
    """
    s = settings or CalibrationSettings()
    _check_settings(s)
    raw = calibration_features(samples)
    ranges: list[tuple[float, float]] = []
    for j, name in enumerate(RANGE_FEATURES):
        col = raw[:, j][~np.isnan(raw[:, j])]
        if col.size == 0:
            raise ModelInputError(f"the calibration data have no value for {name}")
        lo, hi = float(col.min()), float(col.max())
        if not hi > lo:
            raise ModelInputError(f"{name} is constant over the calibration data; it cannot be normalised")
        ranges.append((lo, hi))
    rng = np.asarray(ranges)
    z = normalise(raw, rng[:, 0], rng[:, 1])
    pidx = [RANGE_FEATURES.index(f) for f in PAPER_FEATURES]
    didx = [RANGE_FEATURES.index(f) for f in DEFAULT_FEATURES]
    pcount, pmean, _ = _stage_stats(z[:, pidx], samples.stages, PAPER_FEATURES)
    psigma = pcount / pcount.sum(axis=1, keepdims=True)
    _, dmean, dstd = _stage_stats(z[:, didx], samples.stages, DEFAULT_FEATURES)
    dstd = np.maximum(dstd, s.spread_floor)
    lower, upper, noise = _range_stats(z[:, didx], samples.stages, samples.runs)
    softness = np.maximum(noise, s.spread_floor)
    rates = (1.0 / s.mean_dwell_s[0], 1.0 / s.mean_dwell_s[1])
    return Calibration(
        ranges=tuple(ranges),
        margin=s.margin,
        paper=PaperParameters(window=s.paper_window, mu=_tup(pmean), sigma=_tup(psigma)),
        default=DefaultParameters(
            window=s.default_window,
            likelihood=s.likelihood,
            mean=_tup(dmean),
            std=_tup(dstd),
            range_lower=_tup(lower),
            range_upper=_tup(upper),
            range_softness=_tup(softness),
            spread_floor=s.spread_floor,
            contamination=s.contamination,
            fusion=s.fusion,
            transition_rates_per_s=rates,
            initial_probabilities=tuple(float(p) for p in s.initial_probabilities),  # type: ignore[arg-type]
        ),
        feature_settings=dict(feature_settings or {}),
        provenance=dict(provenance or {}),
    )


def _tup(a: NDArray[np.float64]) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in a)


def _check_settings(s: CalibrationSettings) -> None:
    if not (math.isfinite(s.margin) and s.margin > 0):
        raise ModelInputError("margin must be a finite positive number")
    for name, w in (("paper_window", s.paper_window), ("default_window", s.default_window)):
        if int(w) != w or w < 2:
            raise ModelInputError(f"{name} must be an integer >= 2")
    if not (math.isfinite(s.spread_floor) and s.spread_floor > 0):
        raise ModelInputError("spread_floor must be a finite positive number")
    if s.likelihood not in LIKELIHOODS:
        raise ModelInputError(f"likelihood must be one of {', '.join(LIKELIHOODS)}")
    if not (0.0 <= s.contamination < 1.0):
        raise ModelInputError("contamination must be in [0, 1)")
    if s.fusion not in FUSIONS:
        raise ModelInputError(f"fusion must be one of {', '.join(FUSIONS)}")
    if len(s.mean_dwell_s) != 2 or not all(math.isfinite(d) and d > 0 for d in s.mean_dwell_s):
        raise ModelInputError("mean_dwell_s must be two finite positive times [s]")
    _check_probabilities(s.initial_probabilities, "initial_probabilities")


def _check_probabilities(p: Sequence[float], where: str) -> None:
    if len(p) != len(STAGES) or not all(isinstance(v, int | float) and math.isfinite(v) for v in p):
        raise ModelInputError(f"{where} must be {len(STAGES)} finite numbers")
    if min(p) < 0 or abs(sum(p) - 1.0) > 1e-9:
        raise ModelInputError(f"{where} must be non-negative and sum to 1")


def with_prior(
    cal: Calibration,
    *,
    mean_dwell_s: tuple[float, float] | None = None,
    initial_probabilities: tuple[float, float, float] | None = None,
) -> Calibration:
    """A copy of a calibration with another filter prior (a per-asset setting)."""
    from dataclasses import replace

    d = cal.default
    if mean_dwell_s is not None:
        if len(mean_dwell_s) != 2 or not all(math.isfinite(v) and v > 0 for v in mean_dwell_s):
            raise ModelInputError("mean_dwell_s must be two finite positive times [s]")
        d = replace(d, transition_rates_per_s=(1.0 / mean_dwell_s[0], 1.0 / mean_dwell_s[1]))
    if initial_probabilities is not None:
        _check_probabilities(initial_probabilities, "initial_probabilities")
        d = replace(d, initial_probabilities=tuple(float(p) for p in initial_probabilities))  # type: ignore[arg-type]
    return replace(cal, default=d)
