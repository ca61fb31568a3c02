"""The FastAPI application: :func:`create_app` builds one from settings; nothing is made at import time.

The lifespan owns the engine and session factories: it opens them at start-up, hands them to requests as
typed lifespan state (:class:`service.state.AppState`) and disposes of the engine at shutdown. uvicorn's
worker processes call :func:`create_app_from_env` (``--factory``), which reads the settings from the
``LUBMON_*`` environment.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import anyio.to_thread
from fastapi import FastAPI
from sqlalchemy.engine import Engine

from service import apidocs, package_version, ui
from service.api import assets, calibrations, health, history, problems, readings
from service.api import metrics as metrics_api
from service.api.lane import VibrationLane
from service.calibrations import ensure_builtin
from service.db import repositories
from service.db.engine import describe_url, engine_from_settings
from service.db.migrate import engine_status, head_revisions
from service.db.session import SessionFactories, session_factories
from service.errors import install_error_handlers, is_database_unavailable, is_database_unreachable
from service.metrics import Metrics
from service.middleware import (
    RequestLimitsMiddleware,
    RequestLogMiddleware,
    RequestMetricsMiddleware,
    UnhandledErrorMiddleware,
)
from service.openapi import RequestLimits, install_problem_openapi
from service.pipeline import Pipeline
from service.security import KeyCache, api_keys_exist
from service.settings import Settings, available_cpus, check_bind_is_safe, is_loopback_host
from service.state import AppState

logger = logging.getLogger("lubmon.app")

DESCRIPTION = (
    "Online lubrication condition monitoring (Xu et al., Lubricants 2025, 13, 383). Every error is an "
    "RFC 9457 problem (application/problem+json); GET /problems lists the problem types."
)


def database_report(engine: Engine, heads: tuple[str, ...]) -> str:
    """One phrase saying where the database stands, for the start-up log line; never raises for an outage."""
    try:
        return engine_status(engine, heads=heads).describe()
    except Exception as exc:
        if not is_database_unavailable(exc):
            raise
        # The driver's own first line: a database that does not exist, a refused password or a host
        # that does not resolve are fixed in the settings, where waiting would never end them.
        cause = getattr(exc, "orig", None) or exc
        why = next((line.strip() for line in str(cause).splitlines() if line.strip()), "")
        return f"unreachable for now ({type(cause).__name__}{': ' + why if why else ''}); /readyz says 503"


def prepare_database(sessions: SessionFactories) -> bool | None:
    """Store the shipped calibration and say whether any API key exists; best effort (False if not
    migrated, None if unreachable: then it cannot be told).

    Several workers may run this at once: storing the calibration tolerates losing that race.
    """
    try:
        with sessions.write() as session, session.begin():
            ensure_builtin(session)
        with sessions.read() as session:
            return repositories.active_api_key_exists(session)
    except Exception as exc:
        # An unmigrated or unreachable database: /readyz says so; the first asset stores the default later.
        logger.debug("database not prepared at start-up: %s", type(exc).__name__)
        return None if is_database_unreachable(exc) else False  # unreachable: nobody can tell


def restore_asset_metrics(sessions: SessionFactories, metrics: Metrics) -> int:
    """Set every stored asset's gauges from the database (one query); best effort, the count restored.

    An unreachable or unmigrated database restores nothing: the series then appear with each asset's next
    write, as they would without this.
    """
    try:
        with sessions.read() as session:
            rows = repositories.asset_metrics_rows(session)
    except Exception as exc:
        # Like prepare_database: an unmigrated or unreachable database; /readyz says so.
        logger.debug("asset metrics not restored at start-up: %s", type(exc).__name__)
        return 0
    metrics.restore_assets(rows)
    return len(rows)


def create_app(settings: Settings, *, metrics: Metrics | None = None, vibration_lane: bool = True) -> FastAPI:
    """A lubmon application for ``settings``. Tests build their own with their own database and metrics.

    ``vibration_lane`` answers ``POST /v1/assets/{asset_id}/vibration`` through
    :class:`service.api.lane.VibrationLane` instead of FastAPI's routing (the same endpoint, key check
    and handlers; tests and benchmarks turn it off to compare against FastAPI's own path).
    """
    app_metrics = metrics if metrics is not None else Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[AppState]:
        # The bind check for uvicorn run directly; 'lubmon serve' already checked before binding.
        check_bind_is_safe(settings.host, api_keys_exist=lambda: api_keys_exist(settings))
        engine = engine_from_settings(settings)
        heads = head_revisions()
        try:
            report = await anyio.to_thread.run_sync(database_report, engine, heads)
            logger.info(
                "started version=%s bind=%s:%d database=%s schema: %s",
                app.version,
                settings.host,
                settings.port,
                describe_url(engine.url),
                report,
            )
            sessions = session_factories(engine)
            keys_exist = await anyio.to_thread.run_sync(prepare_database, sessions)
            if keys_exist is False and is_loopback_host(settings.host):
                logger.warning(
                    "no API key exists: requests need no key while lubmon is bound to loopback (%s); "
                    "create one with 'lubmon keys create' before binding to another address",
                    settings.host,
                )
            await anyio.to_thread.run_sync(restore_asset_metrics, sessions, app_metrics)
            pipeline = Pipeline(settings=settings, sessions=sessions, metrics=app_metrics)
            logger.info(
                "features computed %s (LUBMON_FEATURE_PROCESSES=%s; %.3g CPUs, LUBMON_WORKERS=%d)",
                f"in {pipeline.feature_processes} feature process(es) per worker"
                if pipeline.feature_processes
                else "in the request threads",
                settings.feature_processes,
                available_cpus(),
                settings.workers,
            )
            try:
                yield AppState(
                    settings=settings,
                    engine=engine,
                    sessions=sessions,
                    head_revisions=heads,
                    metrics=app_metrics,
                    pipeline=pipeline,
                    key_cache=KeyCache(settings.auth_cache_s),
                )
            finally:
                await anyio.to_thread.run_sync(pipeline.close)
        finally:
            engine.dispose()
            logger.info("stopped")

    app = FastAPI(
        title="lubmon",
        version=package_version(),
        description=DESCRIPTION,
        lifespan=lifespan,
        docs_url=None,  # service.apidocs serves /docs without a CDN
        redoc_url=None,  # ReDoc would load from a CDN too
        # Starlette's redirect named the Host header's host; service.errors redirects by path instead.
        redirect_slashes=False,
    )
    install_error_handlers(app)
    # add_middleware wraps what is already there, so the last one added is the outermost.
    if vibration_lane:
        app.add_middleware(VibrationLane, fastapi_app=app)
    app.add_middleware(
        RequestLimitsMiddleware,
        max_body_bytes=settings.max_body_bytes,
        body_read_timeout_s=settings.body_read_timeout_s,
    )
    app.add_middleware(UnhandledErrorMiddleware)
    app.add_middleware(RequestMetricsMiddleware, metrics=app_metrics)
    app.add_middleware(RequestLogMiddleware)
    routers = [
        health.router,
        problems.router,
        assets.router,
        readings.router,
        history.router,
        history.fleet_router,
        calibrations.router,
        metrics_api.router,
        ui.router,
        apidocs.router,
    ]
    for router in routers:
        app.include_router(router)
    limits = RequestLimits(
        max_body_bytes=settings.max_body_bytes,
        max_batch_items=settings.max_batch_items,
        max_samples=settings.max_samples,
    )
    install_problem_openapi(app, routers, limits)
    return app


def create_app_from_env() -> FastAPI:
    """The factory uvicorn calls in each worker: settings from the ``LUBMON_*`` environment."""
    return create_app(Settings())
