"""The JSON bodies and rows the write path stores and answers, and the identities of incoming items."""

from __future__ import annotations

import hashlib
from datetime import datetime
from typing import TYPE_CHECKING, Any

from service.db.tables import Assessment, Asset, AssetEvent
from service.positions import MonitoringConfig, ident_of
from service.schemas.common import AUTO_ID_PREFIX, utc_text
from service.timeline import AssessmentRecord

if TYPE_CHECKING:
    from service.features import ComputedReading
    from service.pipeline import IncomingReading


def content_id(body_sha256: str) -> str:
    """The id of an item posted without one: derived from its content (fits the 64-character ids)."""
    return AUTO_ID_PREFIX + body_sha256[:56]


def body_hash(*parts: bytes) -> str:
    """SHA-256 (hex) of the canonical parts of an item, each length-prefixed so they cannot run together."""
    digest = hashlib.sha256()
    for part in parts:
        digest.update(len(part).to_bytes(8, "little"))
        digest.update(part)
    return digest.hexdigest()


def config_of(asset: Asset) -> MonitoringConfig:
    """The monitoring configuration stored on an asset row."""
    dwell = None
    if asset.mean_dwell_good_s is not None and asset.mean_dwell_normal_s is not None:
        dwell = (asset.mean_dwell_good_s, asset.mean_dwell_normal_s)
    return MonitoringConfig(
        calibration=asset.calibration,
        method=asset.method,
        film_max_age_s=asset.film_max_age_s,
        roughness_max_age_s=asset.roughness_max_age_s,
        mean_dwell_s=dwell,
    )


def assessment_body(record: AssessmentRecord | Assessment) -> dict[str, Any]:
    """The JSON of an assessment, from a fresh record or a stored row."""
    return {
        "sequence": record.sequence,
        "measured_at": utc_text(record.measured_at),
        "reading_id": ident_of(record.order_key),
        "status": record.status,
        "stage": record.stage,
        "probabilities": record.probabilities,
        "weights": record.weights,
        "memberships": record.memberships,
        "indicators": record.indicators,
        "normalised": record.normalised,
        "flags": list(record.flags),
        "method": record.method,
        "calibration": record.calibration,
        "calibration_id": record.calibration_id,
    }


def event_body(event: AssetEvent) -> dict[str, Any]:
    """The JSON of a stored event."""
    return {
        "event_id": event.event_id,
        "kind": event.kind,
        "occurred_at": utc_text(event.measured_at),
        "received_at": utc_text(event.received_at),
        "details": event.details,
    }


def reading_row(
    asset_id: str, item: IncomingReading, features: ComputedReading, received_at: datetime
) -> dict[str, Any]:
    """The ``readings`` row of a new reading (its answer is filled in once its assessment is known)."""
    return {
        "asset_id": asset_id,
        "reading_id": item.reading_id,
        "kind": item.kind,
        "measured_at": item.measured_at,
        "order_key": item.position.order_key,
        "received_at": received_at,
        "body_sha256": item.body_sha256,
        "speed_m_s": item.speed_m_s,
        "load_n": item.load_n,
        "temperature_c": item.temperature_c,
        "value": features.value,
        "settings_version": features.settings_version,
        "features": features.features,
        "response": {},
    }


def reading_response(row: dict[str, Any], record: AssessmentRecord | None, recomputed: int) -> dict[str, Any]:
    """The answer to a new reading: its features and the assessment it formed."""
    return {
        "asset_id": row["asset_id"],
        "reading_id": row["reading_id"],
        "kind": row["kind"],
        "measured_at": utc_text(row["measured_at"]),
        "received_at": utc_text(row["received_at"]),
        "features": row["features"],
        "assessment": None if record is None else assessment_body(record),
        "recomputed_assessments": recomputed,
    }
