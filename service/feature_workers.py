"""Feature processes: reading features computed outside the worker's interpreter lock.

The features are pure CPU and hold the GIL most of the time, so in the request's thread they stall the
event loop and the database writes of every other request of the worker. With
``LUBMON_FEATURE_PROCESSES=N`` each worker starts N processes (``spawn``: the worker runs threads, and
forking a threaded process is unsafe). A request's own thread sends its computation (a picklable
callable, such as ``functools.partial(window_features, samples, rate, unit)``) down an idle process's
pipe and blocks in ``recv`` for the answer, with the GIL released. No pool manager or feeder threads
sit between them: one send and one receive per computation.

A computation's own error (say :class:`models.exceptions.ModelInputError`) comes back and is raised in
the request's thread. A process that dies is replaced, and the computation runs once more in the
request's thread, so a crash of a feature process costs no reading.
"""

from __future__ import annotations

import logging
import multiprocessing
import queue
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any, TypeVar

logger = logging.getLogger("lubmon.features")
T = TypeVar("T")


def _serve(connection: Connection) -> None:
    """The loop of a feature process: receive a callable, send back ``(True, result)`` or
    ``(False, exception)``, until the pipe closes."""
    while True:
        try:
            task = connection.recv()
        except (EOFError, OSError):
            return
        try:
            answer: tuple[bool, Any] = (True, task())
        except Exception as exc:
            answer = (False, exc)
        connection.send(answer)


class _Process:
    def __init__(self, context: Any) -> None:
        self.connection, child = context.Pipe(duplex=True)
        self.process: BaseProcess = context.Process(
            target=_serve, args=(child,), name="lubmon-features", daemon=True
        )
        self.process.start()
        child.close()

    def stop(self) -> None:
        self.connection.close()
        self.process.join(5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(5)


class FeatureProcesses:
    """``count`` feature processes, started on first use; each computation takes an idle one."""

    def __init__(self, count: int) -> None:
        self._count = count
        self._context = multiprocessing.get_context("spawn")
        self._idle: queue.SimpleQueue[_Process] = queue.SimpleQueue()
        self._all: list[_Process] = []
        self._lock = threading.Lock()
        self._closed = False

    def _start(self) -> None:
        with self._lock:
            if self._all or self._closed:
                return
            for _ in range(self._count):
                process = _Process(self._context)
                self._all.append(process)
                self._idle.put(process)

    def run(self, task: Callable[[], T]) -> T:
        """``task()`` computed in a feature process (in this thread if that process dies meanwhile)."""
        if not self._all:
            self._start()
        process = self._idle.get()
        try:
            process.connection.send(task)
            ok, value = process.connection.recv()
        except (EOFError, OSError, BrokenPipeError):
            logger.warning("a feature process died; starting a new one")
            self._replace(process)
            return task()
        self._idle.put(process)
        if not ok:
            raise value
        return value  # type: ignore[no-any-return]

    def _replace(self, dead: _Process) -> None:
        dead.stop()
        with self._lock:
            if self._closed:
                return
            fresh = _Process(self._context)
            self._all = [fresh if process is dead else process for process in self._all]
        self._idle.put(fresh)

    def pids(self) -> list[int]:
        """The process ids of the running feature processes (empty before first use)."""
        with self._lock:
            return [p.process.pid for p in self._all if p.process.pid is not None]

    def close(self) -> None:
        """Stop every feature process."""
        with self._lock:
            self._closed = True
            processes, self._all = self._all, []
        for process in processes:
            process.stop()
