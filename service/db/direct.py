"""Core statements run straight on the DB-API cursor: the write path's hot statements without SQLAlchemy's
per-execution machinery.

A cached Core statement still costs about 100 us of Python per execution in SQLAlchemy (execution
context, event dispatch, result wrapping), against under 10 us for the driver itself, and every vibration
window runs about eight of them. :class:`DirectStatement` compiles a statement once per dialect with
SQLAlchemy's own compiler and keeps, for each bound parameter and each result column, the type's own
bind or result processor (``TypeEngine.dialect_impl(dialect).bind_processor``), so values go in and come
back exactly as SQLAlchemy would convert them: UTC times as SQLite text, JSON through the engine's
serializer, and so on. It runs on the DB-API connection of the session's current transaction, so it
takes part in that transaction (savepoints, commit and rollback stay the session's).

Driver errors are raised as SQLAlchemy's own exception classes (``DBAPIError.instance``), so callers
catch :class:`sqlalchemy.exc.IntegrityError` as before; a lost connection is invalidated in the pool, as
SQLAlchemy does for its own statements.
"""

from __future__ import annotations

import functools
from collections import namedtuple
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, TypeVar, cast

import sqlalchemy as sa
from sqlalchemy.engine import Connection, Dialect, Engine
from sqlalchemy.orm import Session

Processor = Callable[[Any], Any] | None
_T = TypeVar("_T")


@dataclass(frozen=True, slots=True)
class _Plan:
    sql: str
    positional: bool
    order: tuple[str, ...]  # bind names in placeholder order (positional paramstyles)
    binds: tuple[tuple[str, Processor], ...]  # the caller's parameters
    fixed: tuple[tuple[str, Any], ...]  # literal values in the statement, converted already
    selected: tuple[sa.types.TypeEngine[Any], ...]  # result column types
    row: Callable[..., tuple[Any, ...]]  # a named tuple of the result columns
    defaults: tuple[tuple[str, Callable[[], Any]], ...]  # insert columns filled from Python defaults


def _bind_processor(type_: sa.types.TypeEngine[Any], dialect: Dialect) -> Processor:
    return type_.dialect_impl(dialect).bind_processor(dialect)


def _result_processor(type_: sa.types.TypeEngine[Any], dialect: Dialect, type_code: Any) -> Processor:
    return type_.dialect_impl(dialect).result_processor(dialect, type_code)


def _constant(value: Any) -> Any:
    return value


def _python_defaults(compiled: Any, given: Sequence[str]) -> tuple[tuple[str, Callable[[], Any]], ...]:
    """The Python-side defaults SQLAlchemy computes before it executes a statement (``default=`` of an
    INSERT's and ``onupdate=`` of an UPDATE's columns that were not given: the compiler's prefetch
    lists), as functions giving the value. SQL-side defaults are the database's own and need nothing.
    """
    found: list[tuple[str, Callable[[], Any]]] = []
    prefetch = [(column, column.default) for column in compiled.insert_prefetch] + [
        (column, column.onupdate) for column in compiled.update_prefetch
    ]
    for column, default in prefetch:
        if column.key in given or default is None:
            continue
        if default.is_callable:
            # SQLAlchemy wraps it to take an execution context, which ours ignore.
            found.append((column.key, functools.partial(default.arg, None)))
        elif default.is_scalar:
            found.append((column.key, functools.partial(_constant, default.arg)))
        else:
            raise ValueError(f"DirectStatement: the default of {column.key!r} is not a Python value; give it")
    return tuple(found)


class DirectStatement:
    """A Core statement compiled once per dialect (and, for an INSERT, per set of given columns) and
    executed on the raw DB-API cursor of a session's transaction.

    Parameters
    ----------
    statement : sqlalchemy.sql.Executable
        A statement with named ``bindparam`` parameters and no expanding (``IN``) ones.
    """

    def __init__(self, statement: Any) -> None:
        self.statement = statement
        # Keyed on the dialect object: two engines in one process may convert values differently
        # (their JSON serializers, say).
        self._plans: dict[tuple[Dialect, tuple[str, ...]], _Plan] = {}
        # Result processors depend on the driver's type codes (PostgreSQL numeric OIDs), so they are
        # made from the first result's cursor description.
        self._results: dict[Dialect, tuple[Processor, ...]] = {}

    def _plan(self, dialect: Dialect, keys: tuple[str, ...]) -> _Plan:
        cache_key = (dialect, keys)
        plan = self._plans.get(cache_key)
        if plan is not None:
            return plan
        column_keys = list(keys) if isinstance(self.statement, sa.Insert) else None
        compiled = self.statement.compile(dialect=dialect, column_keys=column_keys)
        defaults = _python_defaults(compiled, keys)
        binds, fixed = {}, {}
        for bind, name in compiled.bind_names.items():
            process = _bind_processor(bind.type, dialect)
            if bind.required or bind.callable is not None or bind.value is None:
                binds[name] = process
            else:  # a literal such as ``kind = 'film'`` or ``LIMIT 1``
                value = bind.effective_value
                fixed[name] = value if process is None else process(value)
        selected = getattr(self.statement, "selected_columns", None)
        if selected is None:
            selected = getattr(self.statement, "_returning", ()) or ()
        row = namedtuple("Row", [column.key for column in selected], rename=True)  # type: ignore[misc]
        plan = _Plan(
            sql=compiled.string,
            positional=bool(compiled.positional),
            order=tuple(compiled.positiontup or ()),
            binds=tuple(binds.items()),
            fixed=tuple(fixed.items()),
            selected=tuple(column.type for column in selected),
            row=row,
            defaults=defaults,
        )
        self._plans[cache_key] = plan
        return plan

    @staticmethod
    def _parameters(plan: _Plan, values: Mapping[str, Any]) -> Any:
        if plan.defaults:
            values = {**values, **{name: make() for name, make in plan.defaults if name not in values}}
        converted = dict(plan.fixed)
        for name, process in plan.binds:
            value = values[name]
            # None goes through the processor too: a JSON column's turns it into 'null', as in SQLAlchemy.
            converted[name] = value if process is None else process(value)
        if plan.positional:
            return tuple(converted[name] for name in plan.order)
        return converted

    def _rows(self, plan: _Plan, dialect: Dialect, cursor: Any) -> list[Any]:
        rows = cursor.fetchall()
        results = self._results.get(dialect)
        if results is None:
            results = tuple(
                _result_processor(type_, dialect, column[1])
                for type_, column in zip(plan.selected, cursor.description, strict=True)
            )
            self._results[dialect] = results
        return [
            plan.row(
                *(
                    value if process is None or value is None else process(value)
                    for process, value in zip(results, row, strict=True)
                )
            )
            for row in rows
        ]

    def execute(self, session: Session, values: Mapping[str, Any]) -> tuple[list[Any], int]:
        """Run once with ``values``: the rows it returned (converted, as named tuples) and its rowcount."""

        def run(cursor: Any, plan: _Plan, parameters: Any, dialect: Dialect) -> tuple[list[Any], int]:
            cursor.execute(plan.sql, parameters)
            rows = self._rows(plan, dialect, cursor) if cursor.description is not None else []
            return rows, int(cursor.rowcount)

        return self._in_session(session, values, lambda plan: self._parameters(plan, values), run)

    def query(self, engine: Engine, values: Mapping[str, Any]) -> list[Any]:
        """Run a read-only statement outside any session, on a connection taken from the engine's pool:
        one statement is one implicit transaction (a consistent snapshot), and the pool rolls it back
        when the connection returns. The rows, converted, as named tuples."""
        dialect = engine.dialect
        try:
            # Connect first: the first connection initialises the dialect, which the compiler reads.
            connection = engine.raw_connection()
        except dialect.loaded_dbapi.Error as exc:  # no connection (Engine.connect wraps this too)
            raise _translated(dialect, None, None, str(self.statement), values, exc) from exc
        try:
            plan = self._plan(dialect, ())
            parameters = self._parameters(plan, values)
            try:
                cursor = connection.cursor()
                try:
                    cursor.execute(plan.sql, parameters)
                    return self._rows(plan, dialect, cursor)
                finally:
                    cursor.close()
            except dialect.loaded_dbapi.Error as exc:
                raw = connection.dbapi_connection
                raise _translated(dialect, raw, connection.invalidate, plan.sql, parameters, exc) from exc
        finally:
            connection.close()

    def execute_many(self, session: Session, rows: Sequence[Mapping[str, Any]]) -> None:
        """Run once per row (``executemany``); every row has the same keys."""
        if not rows:
            return

        def run(cursor: Any, plan: _Plan, parameters: Any, dialect: Dialect) -> None:
            cursor.executemany(plan.sql, parameters)

        self._in_session(session, rows[0], lambda plan: [self._parameters(plan, row) for row in rows], run)

    def _in_session(
        self,
        session: Session,
        keys_from: Mapping[str, Any],
        parameters_of: Callable[[_Plan], Any],
        run: Callable[[Any, _Plan, Any, Dialect], _T],
    ) -> _T:
        """``run(cursor, plan, parameters, dialect)`` on a cursor of the session's transaction, with the
        plan for the columns of ``keys_from`` when the statement is an INSERT; driver errors are raised
        as SQLAlchemy's."""
        connection = _connection(session)
        dialect = connection.dialect
        keys = tuple(keys_from) if isinstance(self.statement, sa.Insert) else ()
        plan = self._plan(dialect, keys)
        parameters = parameters_of(plan)
        try:
            cursor = _cursor(connection)
            try:
                return run(cursor, plan, parameters, dialect)
            finally:
                cursor.close()
        except dialect.loaded_dbapi.Error as exc:  # anything else is raised as it is
            raw = connection.connection.dbapi_connection
            raise _translated(dialect, raw, connection.invalidate, plan.sql, parameters, exc) from exc


_CONNECTION_KEY: Final = "lubmon.direct.connection"


def _connection(session: Session) -> Connection:
    """The session's connection for its innermost transaction, remembered in ``session.info``:
    ``Session.connection()`` walks the transaction's state machine on every call.

    A transaction that is no longer active (a failed flush ends it) is asked again, so that the
    statement fails as SQLAlchemy's would instead of running outside any transaction. The key is the
    innermost transaction, savepoints included, because asking a new nested
    transaction for its connection is what emits its SAVEPOINT: with the root transaction as the key, a
    unit's statements would run outside its savepoint and survive its rollback.
    """
    found = session.info.get(_CONNECTION_KEY)
    current = _innermost(session)
    if current is not None and current.is_active and found is not None and found[0] is current:
        return cast(Connection, found[1])
    # Not remembered, or the transaction is no longer usable: ask the session, which raises what
    # SQLAlchemy raises for it (PendingRollbackError after a failed flush, say).
    connection = session.connection()
    session.info[_CONNECTION_KEY] = (_innermost(session), connection)
    return connection


def _innermost(session: Session) -> Any:
    return session.get_nested_transaction() or session.get_transaction()


def _cursor(connection: Connection) -> Any:
    return cast(Any, connection.connection.dbapi_connection).cursor()


def _translated(
    dialect: Dialect,
    raw: Any,
    invalidate: Callable[[BaseException], Any] | None,
    sql: str,
    parameters: Any,
    exc: Any,  # an instance of the driver's DB-API Error
) -> Exception:
    """The SQLAlchemy exception for the driver error ``exc`` on the DB-API connection ``raw`` (None
    before one existed), calling ``invalidate`` when the connection is lost."""
    lost = dialect.is_disconnect(exc, raw, None)
    if lost and invalidate is not None:
        invalidate(exc)
    return _wrapped(dialect, sql, parameters, exc, lost)


def _wrapped(dialect: Dialect, sql: str, parameters: Any, exc: Exception, lost: bool) -> Exception:
    return cast(
        Exception,
        sa.exc.DBAPIError.instance(
            sql, parameters, exc, dialect.loaded_dbapi.Error, connection_invalidated=lost, dialect=dialect
        ),
    )
