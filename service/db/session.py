"""Session factories bound to an engine.

Write sessions begin with ``BEGIN IMMEDIATE`` on SQLite (see :mod:`service.db.engine`); read sessions
begin deferred and are meant for queries only. On PostgreSQL both are ordinary sessions.

Repositories do not commit. The caller owns the transaction, usually as ``with session.begin(): ...``,
so one request's changes are stored together or not at all.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from service.db.engine import read_only


@dataclass(frozen=True, slots=True)
class SessionFactories:
    """The two session factories the service uses, over one engine and one pool."""

    write: sessionmaker[Session]
    read: sessionmaker[Session]
    read_engine: Engine  # the engine of ``read``, for statements run without a session


def session_factories(engine: Engine) -> SessionFactories:
    """Write and read session factories for ``engine``.

    ``expire_on_commit=False`` keeps loaded objects usable after the commit, for building the response.
    """
    reader = read_only(engine)
    return SessionFactories(
        write=sessionmaker(bind=engine, expire_on_commit=False),
        read=sessionmaker(bind=reader, expire_on_commit=False),
        read_engine=reader,
    )
