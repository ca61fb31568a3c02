"""lubmon's Prometheus metrics: one :class:`Metrics` per app, so that tests build their own registry.

Names follow the Prometheus conventions (``lubmon_`` prefix, base units in the name, ``_total`` for
counters, ``_seconds`` histograms); ``docs/operations.md`` lists them, and they are the contract of the
dashboards and alert rules. Per-asset series carry only the ids of registered assets: they are set after
a successful write for an asset that exists, so a request naming an unknown asset creates no series, and
at start-up from the database for every stored asset (:meth:`Metrics.restore_assets`).

Several worker processes
    With ``PROMETHEUS_MULTIPROC_DIR`` set (``lubmon serve --workers N`` sets it), prometheus-client keeps
    each process's values in memory-mapped files there and ``/metrics`` merges them, so every scrape sees
    the counts of all workers (without it, a scrape sees only the worker that answers it). Counters and
    histograms are summed; per-asset gauges use ``mostrecent``, the value of the latest write by any
    worker, except the last-reading times, which only grow and use ``max``. The directory must be
    emptied before the workers start (``lubmon serve`` does it).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Final

from prometheus_client import (
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    disable_created_metrics,
    generate_latest,
)
from prometheus_client.multiprocess import MultiProcessCollector

if TYPE_CHECKING:
    from service.db.repositories import AssetMetricsRow
    from service.timeline import AssessmentRecord

MULTIPROC_ENV: Final = "PROMETHEUS_MULTIPROC_DIR"
# The classic text format, which generate_latest writes for ASCII names; every Prometheus parses it (the
# client's CONTENT_TYPE_LATEST now says version=1.0.0, which older servers do not know).
EXPOSITION_CONTENT_TYPE: Final = "text/plain; version=0.0.4; charset=utf-8"
LATENCY_BUCKETS_S: Final = (
    0.001,
    0.0025,
    0.005,
    0.01,
    0.025,
    0.05,
    0.1,
    0.25,
    0.5,
    1.0,
    2.5,
    5.0,
    10.0,
    30.0,
)
INDICATOR_GAUGES: Final = (
    ("oft_m", "lubmon_asset_oil_film_thickness_meters", "Oil film thickness of the latest assessment [m]."),
    (
        "wsr_m",
        "lubmon_asset_wear_surface_roughness_meters",
        "Wear surface roughness (RMS) of the latest assessment [m].",
    ),
    (
        "crf_hz",
        "lubmon_asset_contact_resonance_frequency_hertz",
        "Contact resonance frequency of the latest assessment [Hz].",
    ),
    (
        "crfa",
        "lubmon_asset_contact_resonance_amplitude",
        "Contact resonance amplitude of the latest assessment: the smoothed acceleration PSD at the CRF "
        "[(m/s^2)^2/Hz].",
    ),
)
NO_STAGE: Final = "none"


class Metrics:
    """The metrics of one lubmon app.

    Parameters
    ----------
    multiprocess_dir : str or None
        prometheus-client's multiprocess directory; default ``$PROMETHEUS_MULTIPROC_DIR``. In that mode the
        values live in files shared by the workers, and :meth:`exposition` merges them.
    """

    def __init__(self, *, multiprocess_dir: str | None = None) -> None:
        # The *_created series only mean something to OpenMetrics scrapers; they double the output.
        disable_created_metrics()  # type: ignore[no-untyped-call]
        self.multiprocess_dir = (
            multiprocess_dir if multiprocess_dir is not None else os.environ.get(MULTIPROC_ENV)
        )
        self.registry = CollectorRegistry()
        registry = None if self.multiprocess_dir else self.registry
        self.readings_ingested = Counter(
            "lubmon_readings_ingested_total", "Readings stored, by kind.", ["kind"], registry=registry
        )
        self.readings_repeated = Counter(
            "lubmon_readings_repeated_total",
            "Exact repeats of stored readings, answered with the original result, by kind.",
            ["kind"],
            registry=registry,
        )
        self.readings_rejected = Counter(
            "lubmon_readings_rejected_total",
            "Readings refused, by kind and reason (the problem type).",
            ["kind", "reason"],
            registry=registry,
        )
        self.connections_refused = Counter(
            "lubmon_http_connections_refused_total",
            "HTTP connections refused with 503: the worker held LUBMON_MAX_CONNECTIONS (lubmon serve).",
            registry=registry,
        )
        self.events = Counter(
            "lubmon_events_total",
            "Maintenance and reconfiguration events recorded, by kind.",
            ["kind"],
            registry=registry,
        )
        self.assessments = Counter(
            "lubmon_assessments_total",
            "Assessments of new observations, by status and stage ('none' when no stage is given).",
            ["status", "stage"],
            registry=registry,
        )
        self.recomputed = Counter(
            "lubmon_assessments_recomputed_total",
            "Stored assessments recomputed because a late reading or event was placed before them.",
            registry=registry,
        )
        self.transitions = Counter(
            "lubmon_stage_transitions_total",
            "Changes of an asset's current stage, by the stage left and the stage entered.",
            ["from_stage", "to_stage"],
            registry=registry,
        )
        self.processing = Histogram(
            "lubmon_reading_processing_seconds",
            "Time to process a reading request: features, transaction and commit [s].",
            ["kind"],
            buckets=LATENCY_BUCKETS_S,
            registry=registry,
        )
        self.requests = Histogram(
            "lubmon_http_request_duration_seconds",
            "Time to answer an HTTP request, by method, route template and status code [s].",
            ["method", "route", "status"],
            buckets=LATENCY_BUCKETS_S,
            registry=registry,
        )
        self.stage_probability = Gauge(
            "lubmon_asset_stage_probability",
            "Probability of each stage in the asset's latest assessment.",
            ["asset_id", "stage"],
            multiprocess_mode="mostrecent",
            registry=registry,
        )
        self.status = Gauge(
            "lubmon_asset_status",
            "1 for the status of the asset's latest assessment, 0 for the other statuses.",
            ["asset_id", "status"],
            multiprocess_mode="mostrecent",
            registry=registry,
        )
        self.indicators = {
            field: Gauge(name, text, ["asset_id"], multiprocess_mode="mostrecent", registry=registry)
            for field, name, text in INDICATOR_GAUGES
        }
        self.last_reading = Gauge(
            "lubmon_asset_last_reading_timestamp_seconds",
            "measured_at of the asset's latest reading of each kind, as Unix time [s].",
            ["asset_id", "kind"],
            # Only grows: two requests committed in one group record their newest times after the
            # commit in no fixed order, and the later write may be the older time, in one worker or
            # across workers.
            multiprocess_mode="max",
            registry=registry,
        )
        self._last_reading_at: dict[tuple[str, str], float] = {}
        self._last_reading_lock = threading.Lock()

    # -- exposition -----------------------------------------------------------------------------

    def exposition(self) -> bytes:
        """The text exposition format of every metric (merged over the workers in multiprocess mode)."""
        if not self.multiprocess_dir:
            return generate_latest(self.registry)
        merged = CollectorRegistry()
        MultiProcessCollector(merged, path=self.multiprocess_dir)  # type: ignore[no-untyped-call]
        return generate_latest(merged)

    # -- recording ------------------------------------------------------------------------------

    @contextmanager
    def rejections(self, kind: str) -> Iterator[None]:
        """Count an exception leaving the block as a rejected reading of ``kind``, by problem type."""
        try:
            yield
        except BaseException as exc:
            self.readings_rejected.labels(kind=kind, reason=rejection_reason(exc)).inc()
            raise

    def register_asset(self, asset_id: str) -> None:
        """A new asset: its status series start at 0, so dashboards list it before its first reading."""
        from service.db.tables import ASSESSMENT_STATUSES

        for status in ASSESSMENT_STATUSES:
            self.status.labels(asset_id=asset_id, status=status).set(0)

    def restore_assets(self, rows: Sequence[AssetMetricsRow]) -> None:
        """Set the per-asset gauges of stored assets at start-up, as the database has them.

        A restart starts with no series (the multiprocess files are removed); without this an asset that
        sends nothing after it would have no series at all, and the readings alerts would not see it. Each
        worker sets them: a ``mostrecent`` gauge shows the latest write, and these are the stored values.
        """
        for row in rows:
            self.register_asset(row.asset_id)
            if row.status is not None:
                self._set_asset_gauges(row.asset_id, row.status, row.probabilities, row.indicators)
            for kind, measured_at in row.last_reading_at.items():
                self._advance_last_reading(row.asset_id, kind, measured_at.timestamp())

    def record_repeats(self, kinds: Sequence[str]) -> None:
        for kind in kinds:
            self.readings_repeated.labels(kind=kind).inc()

    def record_event(
        self,
        *,
        asset_id: str,
        kind: str,
        recomputed: int,
        latest: AssessmentRecord | None = None,
        previous_stage: str | None = None,
        stages: Sequence[str | None] = (),
    ) -> None:
        """A committed event; ``latest`` is the asset's latest assessment when the event recomputed it
        (a late event), whose values the asset's gauges then take. ``stages`` are the stages the
        asset's current stage took in the recomputation (one, at the old head), each change from
        ``previous_stage`` on a transition, as for a late reading."""
        self.events.labels(kind=kind).inc()
        if recomputed:
            self.recomputed.inc(recomputed)
        # Until 22 December 2026 a late event that changed the current stage counted no transition, so
        # the next one seemed to start from a stage the asset was no longer in.
        self._count_transitions(previous_stage, stages)
        if latest is not None:
            self._set_asset_gauges(asset_id, latest.status, latest.probabilities, latest.indicators)

    def record_ingest(
        self,
        *,
        asset_id: str,
        kinds: Sequence[str],
        repeats: Sequence[str],
        new_records: Sequence[AssessmentRecord],
        latest: AssessmentRecord | None,
        previous_stage: str | None,
        recomputed: int,
        reading_times: dict[str, float],
        seconds: float,
        stages: Sequence[str | None] | None = None,
    ) -> None:
        """Everything one committed ingest request changes.

        ``stages`` are the stages the asset's latest assessment took, in order
        (:meth:`service.recompute.ReplayOutcome.latest_stages`), each change from ``previous_stage`` on
        a transition; by default those of ``new_records`` (readings appended after the head). A late
        reading's assessments lie inside the history: they change the latest stage only if the
        recomputation changes the stage at the old head.
        """
        for kind in kinds:
            self.readings_ingested.labels(kind=kind).inc()
        self.record_repeats(repeats)
        if kinds:
            self.processing.labels(kind=kinds[0]).observe(seconds)
        for record in new_records:
            self.assessments.labels(status=record.status, stage=record.stage or NO_STAGE).inc()
        if recomputed:
            self.recomputed.inc(recomputed)
        # Until 22 December 2026 a late reading's own stage was compared with the latest one, which
        # counted transitions the latest stage never made; and then, until a fix the same day, a late
        # batch that also extended the timeline counted only its last stage against the one before.
        self._count_transitions(previous_stage, [r.stage for r in new_records] if stages is None else stages)
        if latest is not None:
            self._set_asset_gauges(asset_id, latest.status, latest.probabilities, latest.indicators)
        for kind, timestamp in reading_times.items():
            self._advance_last_reading(asset_id, kind, timestamp)

    def _count_transitions(self, previous_stage: str | None, stages: Sequence[str | None]) -> None:
        """One transition for each change of stage along ``stages`` from ``previous_stage`` (no stage,
        None, changes nothing)."""
        stage = previous_stage
        for next_stage in stages:
            if next_stage is not None:
                if stage is not None and next_stage != stage:
                    self.transitions.labels(from_stage=stage, to_stage=next_stage).inc()
                stage = next_stage

    def _advance_last_reading(self, asset_id: str, kind: str, timestamp: float) -> None:
        """Set an asset's last-reading time of a kind unless this process has set a later one."""
        with self._last_reading_lock:
            key = (asset_id, kind)
            if timestamp <= self._last_reading_at.get(key, float("-inf")):
                return
            self._last_reading_at[key] = timestamp
            self.last_reading.labels(asset_id=asset_id, kind=kind).set(timestamp)

    def _set_asset_gauges(
        self,
        asset_id: str,
        status: str,
        probabilities: dict[str, float],
        indicators: dict[str, float | None],
    ) -> None:
        """The gauges of an asset's latest assessment."""
        from service.db.tables import ASSESSMENT_STATUSES

        for stage, probability in probabilities.items():
            self.stage_probability.labels(asset_id=asset_id, stage=stage).set(probability)
        for name in ASSESSMENT_STATUSES:
            self.status.labels(asset_id=asset_id, status=name).set(1.0 if name == status else 0.0)
        for field, gauge in self.indicators.items():
            value = indicators.get(field)
            if value is not None:
                gauge.labels(asset_id=asset_id).set(value)

    def observe_request(self, *, method: str, route: str, status: int, seconds: float) -> None:
        self.requests.labels(method=method, route=route, status=str(status)).observe(seconds)


def rejection_reason(exc: BaseException) -> str:
    """The problem type an exception is answered with (the ``reason`` label of rejections)."""
    from fastapi.exceptions import RequestValidationError
    from starlette.exceptions import HTTPException

    from models.exceptions import ModelInputError
    from service.db import repositories
    from service.errors import is_database_unavailable

    problem = getattr(exc, "problem", None)
    if problem is not None:
        return str(problem.slug)
    if isinstance(exc, RequestValidationError):
        return "validation-error"
    if isinstance(exc, ModelInputError):
        return "model-input-error"
    if isinstance(exc, repositories.AssetNotFoundError):
        return "asset-not-found"
    if isinstance(exc, HTTPException):
        return {408: "request-timeout", 413: "content-too-large", 415: "unsupported-media-type"}.get(
            exc.status_code, f"http-{exc.status_code}"
        )
    if is_database_unavailable(exc):
        return "database-unavailable"
    return "internal-error"
