"""Feature processes: reading features computed outside the worker's interpreter lock.

The features are pure CPU and hold the GIL most of the time, so in the request's thread they stall the
event loop and the database writes of every other request of the worker. With
``LUBMON_FEATURE_PROCESSES=N`` each worker starts N processes (``spawn``: the worker runs threads, and
forking a threaded process is unsafe); the default ``auto`` gives each worker one when there are at
least two CPUs per worker (:func:`service.settings.feature_processes_of`). They start with the first
computation, which therefore waits about a second for the interpreter, NumPy and SciPy to load; each
holds about 90 MB. A request's own thread sends its computation (a picklable
callable, such as ``functools.partial(window_features, samples, rate, unit)``) down an idle process's
pipe and blocks in ``recv`` for the answer, with the GIL released. No pool manager or feeder threads
sit between them: one send and one receive per computation.

A computation's own error (say :class:`models.exceptions.ModelInputError`) comes back and is raised in
the request's thread. A process that dies is replaced, and the computation runs once more in the
request's thread, so a crash of a feature process costs no reading.
"""

from __future__ import annotations

import functools
import logging
import multiprocessing
import pickle
import queue
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any, Final, TypeVar

logger = logging.getLogger("lubmon.features")
T = TypeVar("T")
_IDLE_POLL_S: Final = 0.5


def _serve(connection: Connection) -> None:
    """The loop of a feature process: receive a callable, send back ``(True, result)`` or
    ``(False, exception)``, until the pipe closes."""
    while True:
        try:
            task = connection.recv()
        except (EOFError, OSError):
            return
        except Exception as exc:  # the task did not unpickle here (the message was read whole)
            task = functools.partial(
                _raise, RuntimeError(f"a feature process could not load its task: {exc!r}")
            )
        try:
            answer: tuple[bool, Any] = (True, task())
        except Exception as exc:
            answer = (False, exc)
        try:
            connection.send(answer)
        except Exception as exc:  # the result or the error does not pickle: say so instead of dying
            connection.send((False, RuntimeError(f"a feature process could not send its answer: {exc!r}")))


def _raise(error: Exception) -> None:
    raise error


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
        """``task()`` computed in a feature process (in this thread if that process dies meanwhile, or
        once the processes are closed)."""
        if not self._all:
            self._start()
        while True:
            with self._lock:
                if self._closed:
                    return task()
            try:
                process = self._idle.get(timeout=_IDLE_POLL_S)  # all busy: wait, but notice close()
                break
            except queue.Empty:
                continue
        healthy = False
        try:
            ok, value, healthy = self._exchange(process, task)
        finally:
            # Every path gives the process back or replaces it: a task or an answer that does not
            # pickle leaves the pipe in step (nothing, or all of a message, was sent), anything else (a
            # death, an interrupt in the middle of a message) does not, so that process is replaced.
            if healthy:
                self._give_back(process)
            else:
                self._replace(process)
        if not healthy:
            return task()
        if not ok:
            raise value
        return value  # type: ignore[no-any-return]

    @staticmethod
    def _exchange(process: _Process, task: Callable[[], Any]) -> tuple[bool, Any, bool]:
        """(ok, result or error, whether the process is still usable) of one task."""
        try:
            payload = pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # nothing was sent
            return False, RuntimeError(f"a feature task could not be pickled: {exc!r}"), True
        try:
            process.connection.send_bytes(payload)
            answer = process.connection.recv_bytes()
        except (EOFError, OSError):
            logger.warning("a feature process died; starting a new one")
            return False, None, False
        try:
            ok, value = pickle.loads(answer)
        except Exception as exc:  # read whole, so the pipe is in step
            return False, RuntimeError(f"a feature process's answer could not be read here: {exc!r}"), True
        return ok, value, True

    def _give_back(self, process: _Process) -> None:
        with self._lock:
            if not self._closed:
                self._idle.put(process)
                return
            self._all = [p for p in self._all if p is not process]
        process.stop()  # closed while it computed: its holder stops it

    def _replace(self, dead: _Process) -> None:
        dead.stop()
        with self._lock:
            self._all = [process for process in self._all if process is not dead]
            if self._closed:
                return
            fresh = _Process(self._context)
            self._all.append(fresh)
        self._idle.put(fresh)

    def pids(self) -> list[int]:
        """The process ids of the running feature processes (empty before first use)."""
        with self._lock:
            return [p.process.pid for p in self._all if p.process.pid is not None]

    def close(self) -> None:
        """Stop the idle feature processes; one that is computing is stopped by its request's thread
        when it has answered. Later computations run in the calling thread."""
        with self._lock:
            self._closed = True
        idle = []
        while True:
            try:
                idle.append(self._idle.get_nowait())
            except queue.Empty:
                break
        for process in idle:
            process.stop()
        with self._lock:
            self._all = [process for process in self._all if process not in idle]
