"""Group commit: the write units of concurrent requests share one transaction and one commit.

A commit is the expensive part of a small write: SQLite in WAL mode with ``synchronous=FULL`` syncs the
log to disk on every commit (1.7 ms on this machine when it is quiet, several times that under load),
and it holds the database's only write lock meanwhile, so one commit per request caps the ingest rate
whatever the number of threads or workers. Here each request hands its database work to
:meth:`GroupCommitter.run` and waits; one writer thread per process takes every unit waiting, runs each
in its own SAVEPOINT inside one transaction (a unit alone in its group needs none), commits once, and
only then wakes the requests.

Each request's effect is still all or nothing: a unit that raises is rolled back to its savepoint and
gets its own error, the others go on. If the commit itself fails, every unit of the group gets that
error and nothing of the group is stored. A request is answered only after the commit that made it
durable, so an acknowledged reading is never lost.

Units lock their asset's state row (PostgreSQL ``FOR UPDATE``); a group applies its units in asset-id
order, so two processes' groups always take those locks in the same order and cannot deadlock. Units of
one asset keep their arrival order.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Final, Generic, TypeVar

from sqlalchemy.orm import Session, sessionmaker

logger = logging.getLogger("lubmon.db")
T = TypeVar("T")
DEFAULT_MAX_GROUP: Final = 64


@dataclass(eq=False)
class _Unit(Generic[T]):
    key: str
    work: Callable[[Session], T]
    done: threading.Event = field(default_factory=threading.Event)
    result: T | None = None
    error: BaseException | None = None


_STOP: Final = object()


class GroupCommitter:
    """Runs write units in shared transactions on one writer thread, started on first use.

    Parameters
    ----------
    write_sessions : sessionmaker
        Factory of write sessions (``BEGIN IMMEDIATE`` on SQLite).
    max_group : int
        Most units in one transaction.
    """

    def __init__(self, write_sessions: sessionmaker[Session], *, max_group: int = DEFAULT_MAX_GROUP) -> None:
        self._sessions = write_sessions
        self._max_group = max_group
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.groups = 0
        self.units = 0

    def run(self, key: str, work: Callable[[Session], T]) -> T:
        """Run ``work(session)`` in the next group transaction and return its result after the commit.

        ``key`` orders units within a group (the asset id). Exceptions raised by ``work``, or by the
        commit, are raised here.
        """
        unit: _Unit[T] = _Unit(key, work)
        self._ensure_started()
        self._queue.put(unit)
        unit.done.wait()
        if unit.error is not None:
            raise unit.error
        return unit.result  # type: ignore[return-value]

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop the writer thread after the units already queued."""
        with self._lock:
            thread, self._thread = self._thread, None
        if thread is not None:
            self._queue.put(_STOP)
            thread.join(timeout_s)

    def _ensure_started(self) -> None:
        if self._thread is not None:
            return
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name="lubmon-group-commit", daemon=True)
                self._thread.start()

    def _loop(self) -> None:
        while True:
            first = self._queue.get()
            if first is _STOP:
                return
            units: list[_Unit[Any]] = [first]
            stop = False
            while len(units) < self._max_group:
                try:
                    more = self._queue.get_nowait()
                except queue.Empty:
                    break
                if more is _STOP:
                    stop = True
                    break
                units.append(more)
            self._apply(sorted(units, key=lambda unit: unit.key))  # stable: arrival order per key
            if stop:
                return

    def _apply(self, units: list[_Unit[Any]]) -> None:
        try:
            with self._sessions() as session, session.begin():
                if len(units) == 1:
                    # Alone in its transaction, a unit needs no savepoint: if it raises, the whole
                    # transaction (only its own work) is rolled back below. Saves two statements, each
                    # compiled anew, on every request that arrives when no other is waiting.
                    units[0].result = units[0].work(session)
                    return
                for unit in units:
                    try:
                        with session.begin_nested():
                            unit.result = unit.work(session)
                    except Exception as exc:  # the unit's own failure: its savepoint is rolled back
                        unit.error = exc
        except BaseException as exc:  # the transaction or its commit failed: nothing of it is stored
            for unit in units:
                if unit.error is None:
                    unit.error = exc
            if not isinstance(exc, Exception):
                raise
        finally:
            self.groups += 1
            self.units += len(units)
            for unit in units:
                unit.done.set()
