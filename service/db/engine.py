"""Database engines for SQLite and PostgreSQL, configured for safe concurrent writes.

SQLite
    Each connection runs in WAL mode with ``synchronous=FULL`` (a committed transaction survives power
    loss), ``foreign_keys=ON`` and a busy timeout. Python's sqlite3 module (3.11) opens transactions
    lazily and only before DML, so a read-then-write transaction starts as a reader and fails with
    "database is locked" when another process writes first; the busy handler cannot help there. The
    engine therefore turns off the driver's transaction handling (``isolation_level = None``) and emits
    ``BEGIN IMMEDIATE`` itself on SQLAlchemy's "begin" event (SQLAlchemy's documented recipe for
    pysqlite, "Enabling Non-Legacy SQLite Transactional Modes"), so a writer takes the write lock up
    front and waits for it under the busy timeout. Read-only work can use :func:`read_only` connections,
    which begin with a plain deferred ``BEGIN`` and never block writers.

PostgreSQL
    psycopg 3 with a short ``connect_timeout`` so that an unreachable server fails fast, and pre-ping so
    that connections broken by a server restart are replaced instead of failing a request.
"""

from __future__ import annotations

import sqlite3
from typing import Any, Final

import orjson
import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.engine import URL, Connection, Engine, make_url
from sqlalchemy.pool import ConnectionPoolEntry

from service.settings import Settings

SQLITE_BEGIN_OPTION: Final = "lubmon_sqlite_begin"
"""Execution option naming the SQLite ``BEGIN`` mode of a connection; IMMEDIATE when absent."""


def create_engine(
    database_url: str,
    *,
    connect_timeout_s: int = 2,
    pool_size: int = 5,
    sqlite_busy_timeout_s: float = 15.0,
    sqlite_foreign_keys: bool = True,
    echo: bool = False,
) -> Engine:
    """An engine for ``database_url`` with lubmon's connection settings.

    Parameters
    ----------
    database_url : str
        ``sqlite:///PATH`` or ``postgresql+psycopg://...``, as
        :func:`service.settings.normalise_database_url` returns it.
    connect_timeout_s : int
        Time allowed to open a PostgreSQL connection [s].
    pool_size : int
        Pooled PostgreSQL connections, with as many again allowed as overflow.
    sqlite_busy_timeout_s : float
        Time a SQLite connection waits for another connection's lock [s].
    sqlite_foreign_keys : bool
        Enforce foreign keys on SQLite. Migrations switch it off, because batch mode rebuilds a table by
        dropping it, which would otherwise cascade into the tables that refer to it.
    echo : bool
        Log every statement (debugging only).
    """
    url = make_url(database_url)
    if url.get_backend_name() == "sqlite":
        return _create_sqlite_engine(
            url, busy_timeout_s=sqlite_busy_timeout_s, foreign_keys=sqlite_foreign_keys, echo=echo
        )
    return sa.create_engine(
        url,
        echo=echo,
        json_serializer=_json_text,
        json_deserializer=orjson.loads,
        pool_pre_ping=True,
        pool_size=pool_size,
        max_overflow=pool_size,
        pool_timeout=connect_timeout_s + 5,
        connect_args={"connect_timeout": connect_timeout_s, "application_name": "lubmon"},
    )


def _json_text(value: Any) -> str:
    """JSON columns through orjson: several times faster than json.dumps, and NaN can never be written
    (orjson writes it as null; lubmon stores finite numbers or null anyway)."""
    return orjson.dumps(value).decode()


def engine_from_settings(settings: Settings, *, sqlite_foreign_keys: bool = True) -> Engine:
    """The engine described by ``settings``."""
    return create_engine(
        settings.database_url,
        connect_timeout_s=settings.db_connect_timeout_s,
        pool_size=settings.db_pool_size,
        sqlite_busy_timeout_s=settings.sqlite_busy_timeout_s,
        sqlite_foreign_keys=sqlite_foreign_keys,
    )


def read_only(engine: Engine) -> Engine:
    """A view of ``engine`` whose SQLite transactions begin DEFERRED (shared pool, no write lock).

    On PostgreSQL it is the same engine. Writing through it on SQLite is possible but can fail with
    "database is locked" under contention, so use it only for reads.
    """
    if engine.dialect.name != "sqlite":
        return engine
    return engine.execution_options(**{SQLITE_BEGIN_OPTION: "DEFERRED"})


def describe_url(url: str | URL) -> str:
    """The URL with any password masked, for logs."""
    return make_url(url).render_as_string(hide_password=True)


def _create_sqlite_engine(url: URL, *, busy_timeout_s: float, foreign_keys: bool, echo: bool) -> Engine:
    engine = sa.create_engine(
        url,
        echo=echo,
        json_serializer=_json_text,
        json_deserializer=orjson.loads,
        pool_pre_ping=False,
        # sqlite3's own timeout is the busy handler's timeout; the PRAGMA below states it again.
        connect_args={"timeout": busy_timeout_s, "check_same_thread": False},
    )
    busy_timeout_ms = round(busy_timeout_s * 1000)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: sqlite3.Connection, _record: ConnectionPoolEntry) -> None:
        # Take transaction control away from the driver: it would BEGIN (deferred) only before DML.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            cursor.execute(f"PRAGMA busy_timeout = {busy_timeout_ms}")
            cursor.execute("PRAGMA journal_mode = WAL")
            cursor.execute("PRAGMA synchronous = FULL")
            cursor.execute(f"PRAGMA foreign_keys = {'ON' if foreign_keys else 'OFF'}")
        finally:
            cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Connection) -> None:
        mode: Any = connection.get_execution_options().get(SQLITE_BEGIN_OPTION, "IMMEDIATE")
        if mode not in ("IMMEDIATE", "DEFERRED", "EXCLUSIVE"):
            raise ValueError(f"{SQLITE_BEGIN_OPTION} must be IMMEDIATE, DEFERRED or EXCLUSIVE, not {mode!r}")
        connection.exec_driver_sql(f"BEGIN {mode}")

    return engine


def libpq_params(url: URL, *, connect_timeout_s: int = 3) -> dict[str, str | int]:
    """Keyword arguments of ``psycopg.connect`` for a PostgreSQL SQLAlchemy URL.

    For work on the server itself rather than through an engine: creating or dropping a database, which
    PostgreSQL refuses inside a transaction. The database defaults to ``postgres``; absent parts of the
    URL are left to libpq's defaults.
    """
    params: dict[str, str | int] = {
        "dbname": url.database or "postgres",
        "connect_timeout": connect_timeout_s,
    }
    for key, value in (
        ("host", url.host),
        ("port", url.port),
        ("user", url.username),
        ("password", url.password),
    ):
        if value is not None:
            params[key] = value
    return params
