"""Queries, one keyword-only function each. Routes and the pipeline call these, never SQL directly.

No function here commits: the caller owns the transaction (``with session.begin(): ...``). Failures are
raised as the domain errors below, which :mod:`service.errors` turns into problem responses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session
from sqlalchemy.orm.exc import StaleDataError

from service.db.tables import (
    READING_KINDS,
    ApiKey,
    Assessment,
    Asset,
    AssetState,
    CalibrationRecord,
    Reading,
)


class RepositoryError(Exception):
    """Base of the storage layer's domain errors."""


class AssetNotFoundError(RepositoryError, LookupError):
    """No asset has the given id."""

    def __init__(self, asset_id: str) -> None:
        super().__init__(f"no asset with id {asset_id!r}")
        self.asset_id = asset_id


class AssetExistsError(RepositoryError):
    """An asset with the given id already exists."""

    def __init__(self, asset_id: str) -> None:
        super().__init__(f"an asset with id {asset_id!r} already exists")
        self.asset_id = asset_id


class CalibrationNotFoundError(RepositoryError, LookupError):
    """No calibration has the given name."""

    def __init__(self, name: str) -> None:
        super().__init__(f"no calibration named {name!r}; GET /v1/calibrations lists them")
        self.name = name


class CalibrationExistsError(RepositoryError):
    """A calibration with this name exists with other parameters (calibrations never change)."""

    def __init__(self, name: str, calibration_id: str) -> None:
        super().__init__(
            f"calibration {name!r} already exists with calibration_id {calibration_id}; calibrations are "
            "immutable, so upload the new artifact under a new name"
        )
        self.name = name
        self.calibration_id = calibration_id


class VersionConflictError(RepositoryError):
    """The row changed since the caller read it (optimistic concurrency)."""

    def __init__(self, asset_id: str, expected_version: int, actual_version: int | None) -> None:
        found = "it was changed concurrently" if actual_version is None else f"it is at {actual_version}"
        super().__init__(f"asset {asset_id!r}: expected version {expected_version}, but {found}")
        self.asset_id = asset_id
        self.expected_version = expected_version
        self.actual_version = actual_version


def create_asset(
    session: Session,
    *,
    asset_id: str,
    name: str,
    calibration: str,
    method: str = "default",
    film_max_age_s: float = 3600.0,
    roughness_max_age_s: float = 604800.0,
    mean_dwell_s: tuple[float, float] | None = None,
) -> Asset:
    """Insert a new asset at version 1, with an empty classifier state.

    Raises
    ------
    AssetExistsError
        If ``asset_id`` is taken, also when a concurrent transaction took it first.
    CalibrationNotFoundError
        If no calibration has the name ``calibration``.
    sqlalchemy.exc.IntegrityError
        If a value breaks a CHECK constraint (callers validate ids with ``IDENTIFIER_PATTERN`` first).
    """
    if session.get(Asset, asset_id) is not None:
        raise AssetExistsError(asset_id)
    if session.get(CalibrationRecord, calibration) is None:
        raise CalibrationNotFoundError(calibration)
    asset = Asset(
        asset_id=asset_id,
        name=name,
        calibration=calibration,
        method=method,
        film_max_age_s=film_max_age_s,
        roughness_max_age_s=roughness_max_age_s,
        mean_dwell_good_s=None if mean_dwell_s is None else mean_dwell_s[0],
        mean_dwell_normal_s=None if mean_dwell_s is None else mean_dwell_s[1],
    )
    try:
        # The savepoint keeps the caller's transaction usable if a concurrent insert won the race.
        with session.begin_nested():
            session.add(asset)
            session.flush()
            session.add(AssetState(asset_id=asset_id, state={}, last_sequence=0))
    except IntegrityError:
        if session.get(Asset, asset_id, populate_existing=True) is not None:
            raise AssetExistsError(asset_id) from None
        raise
    return asset


def get_asset(session: Session, *, asset_id: str) -> Asset:
    """The asset with ``asset_id``; raises :class:`AssetNotFoundError` if there is none."""
    asset = session.get(Asset, asset_id)
    if asset is None:
        raise AssetNotFoundError(asset_id)
    return asset


def list_assets(session: Session, *, limit: int, after: str | None = None) -> list[Asset]:
    """Up to ``limit`` assets in id order, starting after the id ``after`` (keyset pagination)."""
    query = sa.select(Asset).order_by(Asset.asset_id).limit(limit)
    if after is not None:
        query = query.where(Asset.asset_id > after)
    return list(session.scalars(query))


@dataclass(frozen=True, slots=True)
class AssetMetricsRow:
    """What the per-asset gauges of one asset show, as stored: its latest assessment and readings."""

    asset_id: str
    status: str | None
    """Status of the latest assessment (None before the first one); ``probabilities`` and ``indicators``
    are that assessment's, empty before it."""
    probabilities: dict[str, float]
    indicators: dict[str, float | None]
    last_reading_at: dict[str, datetime]
    """``measured_at`` of the newest reading of each kind the asset has."""


def asset_metrics_rows(session: Session) -> list[AssetMetricsRow]:
    """Every asset with its latest assessment and the time of its newest reading of each kind, in one query.

    The newest reading of a kind is a correlated ``max(measured_at)``, which both engines answer from the
    ``(asset_id, kind, measured_at, ...)`` index without reading the asset's other readings.
    """
    newest = [
        sa.select(sa.func.max(Reading.measured_at))
        .where(Reading.asset_id == Asset.asset_id, Reading.kind == kind)
        .scalar_subquery()
        .label(f"newest_{kind}")
        for kind in READING_KINDS
    ]
    query = (
        sa.select(Asset.asset_id, Assessment.status, Assessment.probabilities, Assessment.indicators, *newest)
        .outerjoin(AssetState, AssetState.asset_id == Asset.asset_id)
        .outerjoin(
            Assessment,
            sa.and_(Assessment.asset_id == Asset.asset_id, Assessment.sequence == AssetState.last_sequence),
        )
        .order_by(Asset.asset_id)
    )
    rows = []
    for row in session.execute(query):
        times = dict(zip(READING_KINDS, row[4:], strict=True))
        rows.append(
            AssetMetricsRow(
                asset_id=row.asset_id,
                status=row.status,
                probabilities=dict(row.probabilities or {}),
                indicators=dict(row.indicators or {}),
                last_reading_at={kind: at for kind, at in times.items() if at is not None},
            )
        )
    return rows


UNCHANGED: Any = object()
"""Marks an argument of :func:`update_asset` that is to stay as it is."""


def update_asset(
    session: Session,
    *,
    asset_id: str,
    expected_version: int,
    name: str | None = None,
    calibration: str | None = None,
    method: str | None = None,
    film_max_age_s: float | None = None,
    roughness_max_age_s: float | None = None,
    mean_dwell_s: tuple[float, float] | None = UNCHANGED,
) -> Asset:
    """Change an asset's name or configuration if it is still at ``expected_version``.

    The version goes up by one. The UPDATE itself also checks the version (SQLAlchemy's version
    counter), so a change committed by another transaction between the read and the write is caught.
    ``mean_dwell_s=None`` removes the asset's prior; leaving it out keeps it.

    Raises
    ------
    AssetNotFoundError
        If there is no such asset.
    CalibrationNotFoundError
        If ``calibration`` names no calibration.
    VersionConflictError
        If the stored version is not ``expected_version``.
    """
    asset = get_asset(session, asset_id=asset_id)
    if asset.version != expected_version:
        raise VersionConflictError(asset_id, expected_version, asset.version)
    if calibration is not None and session.get(CalibrationRecord, calibration) is None:
        raise CalibrationNotFoundError(calibration)
    for field, value in (
        ("name", name),
        ("calibration", calibration),
        ("method", method),
        ("film_max_age_s", film_max_age_s),
        ("roughness_max_age_s", roughness_max_age_s),
    ):
        if value is not None:
            setattr(asset, field, value)
    if mean_dwell_s is not UNCHANGED:
        asset.mean_dwell_good_s = None if mean_dwell_s is None else mean_dwell_s[0]
        asset.mean_dwell_normal_s = None if mean_dwell_s is None else mean_dwell_s[1]
    try:
        session.flush()
    except StaleDataError:
        raise VersionConflictError(asset_id, expected_version, None) from None
    return asset


# --- calibrations --------------------------------------------------------------------------------


def get_calibration(session: Session, *, name: str) -> CalibrationRecord:
    """The calibration named ``name``; raises :class:`CalibrationNotFoundError` if there is none."""
    record = session.get(CalibrationRecord, name)
    if record is None:
        raise CalibrationNotFoundError(name)
    return record


def calibration_id_of(session: Session, *, name: str) -> str | None:
    """The ``calibration_id`` of the calibration ``name``, without loading its artifact."""
    return session.scalar(sa.select(CalibrationRecord.calibration_id).where(CalibrationRecord.name == name))


def add_calibration(
    session: Session, *, name: str, artifact: dict[str, Any], calibration_id: str, builtin: bool = False
) -> tuple[CalibrationRecord, bool]:
    """Store a calibration; ``(record, created)``. Storing the same parameters again changes nothing.

    Raises
    ------
    CalibrationExistsError
        If ``name`` holds a calibration with another ``calibration_id``.
    """
    existing = session.get(CalibrationRecord, name)
    if existing is None:
        record = CalibrationRecord(
            name=name, calibration_id=calibration_id, artifact=artifact, builtin=builtin
        )
        try:
            with session.begin_nested():
                session.add(record)
            return record, True
        except IntegrityError:
            existing = session.get(CalibrationRecord, name, populate_existing=True)
            if existing is None:
                raise
    if existing.calibration_id != calibration_id:
        raise CalibrationExistsError(name, existing.calibration_id)
    return existing, False


def list_calibrations(session: Session, *, limit: int, after: str | None = None) -> list[CalibrationRecord]:
    """Up to ``limit`` calibrations in name order, after the name ``after``."""
    query = sa.select(CalibrationRecord).order_by(CalibrationRecord.name).limit(limit)
    if after is not None:
        query = query.where(CalibrationRecord.name > after)
    return list(session.scalars(query))


# --- API keys ------------------------------------------------------------------------------------


def add_api_key(
    session: Session, *, key_id: str, name: str, scopes: Sequence[str], key_sha256: str
) -> ApiKey:
    """Store a new key's id, scopes and hash."""
    key = ApiKey(key_id=key_id, name=name, scopes=list(scopes), key_sha256=key_sha256)
    session.add(key)
    session.flush()
    return key


def get_api_key(session: Session, *, key_id: str) -> ApiKey | None:
    """The key with ``key_id``, revoked or not."""
    return session.get(ApiKey, key_id)


def list_api_keys(session: Session) -> list[ApiKey]:
    """Every key, oldest first."""
    return list(session.scalars(sa.select(ApiKey).order_by(ApiKey.created_at, ApiKey.key_id)))


def active_api_key_exists(session: Session) -> bool:
    """Whether any key is not revoked."""
    return session.scalar(sa.select(ApiKey.key_id).where(ApiKey.revoked_at.is_(None)).limit(1)) is not None
