"""Liveness and readiness probes, for orchestrators and load balancers; no API key needed.

``/healthz`` answers 200 whenever the process serves HTTP. ``/readyz`` answers 200 only when the
database is reachable and migrated to the head revision this lubmon was built with, and 503 with the
reason otherwise. It re-checks on every call, so it turns 200 again by itself once the database is back
or migrated. It stays cheap: one short connection (a short connect timeout on PostgreSQL) and one read of
``alembic_version``; the head revision was read from the scripts at start-up.
"""

from __future__ import annotations

from fastapi import APIRouter, Request

from service.db.migrate import engine_status
from service.dependencies import EngineDep, HeadRevisionsDep
from service.errors import (
    DATABASE_NOT_MIGRATED,
    DATABASE_UNAVAILABLE,
    ProblemError,
    is_database_unavailable,
    problem_responses,
    retry_after_header,
)
from service.schemas.health import Liveness, Readiness

router = APIRouter(tags=["health"])


@router.get("/healthz", summary="Liveness: the process is up")
def healthz() -> Liveness:
    return Liveness()


@router.get(
    "/readyz",
    summary="Readiness: the database is reachable and migrated",
    responses=problem_responses(503),
)
def readyz(request: Request, engine: EngineDep, heads: HeadRevisionsDep) -> Readiness:
    try:
        status = engine_status(engine, heads=heads)
    except Exception as exc:
        if not is_database_unavailable(exc):
            raise
        reason = type(getattr(exc, "orig", None) or exc).__name__
        raise ProblemError(
            DATABASE_UNAVAILABLE,
            f"the database cannot be reached ({reason})",
            headers=retry_after_header(request),
        ) from exc
    if not status.at_head:
        raise ProblemError(
            DATABASE_NOT_MIGRATED, f"the database is {status.describe()}", headers=retry_after_header(request)
        )
    return Readiness(
        database="sqlite" if engine.dialect.name == "sqlite" else "postgresql",
        revision=",".join(status.current),
    )
