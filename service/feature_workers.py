"""Feature processes: reading features computed outside the worker's interpreter lock.

The features are pure CPU and hold the GIL most of the time, so in the request's thread they stall the
event loop and the database writes of every other request of the worker. With
``LUBMON_FEATURE_PROCESSES=N`` each worker starts N processes (``spawn``: the worker runs threads, and
forking a threaded process is unsafe); the default ``auto`` gives each worker one when there are at
least two CPUs per worker (:func:`service.settings.feature_processes_of`). They start with the first
computation, which therefore waits about a second for the interpreter, NumPy and SciPy to load; each
holds about 90 MB. A request's own thread sends its computation (a picklable callable, such as
``functools.partial(window_features, samples, rate, unit)``) down the pipe of the process with the
fewest tasks and blocks in ``recv`` for the answer, with the GIL released. No pool manager or feeder
threads sit between them: one send and one receive per computation. A process takes a second task while
it computes the first (``DEPTH``): that task waits in the pipe and starts as soon as the first answer is
out, instead of after the worker's threads have taken the GIL to collect the answer and send the next.
Measured with four clients on one worker (2 CPUs, the machine busy): the process waited a median 0.6-0.8
ms for its next task before, 0.13-0.17 ms with the second task queued; the throughput difference was
inside that machine's noise.

A computation's own error (say :class:`models.exceptions.ModelInputError`) comes back and is raised in
the request's thread. A process that dies is replaced, and the computation runs once more in the
request's thread, so a crash of a feature process costs no reading.
"""

from __future__ import annotations

import functools
import logging
import multiprocessing
import pickle
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any, Final, TypeVar

logger = logging.getLogger("lubmon.features")
T = TypeVar("T")
_IDLE_POLL_S: Final = 0.5
DEPTH: Final = 2  # tasks on one process at once: one computing, one waiting in its pipe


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
    """One feature process and its pipe, which carries up to ``DEPTH`` tasks at once.

    The process answers its tasks in the order they were sent, so each sender takes a ticket with its
    send and reads the answer of its own ticket when every earlier one has been read. A task sent
    while the process computes waits in the pipe and starts the moment the previous answer is out;
    the process does not sit idle while the worker's threads wait for the GIL to collect an answer
    and send the next task. Once anything goes wrong in the middle of a message (the process died, or
    an exception interrupted a send or a receive) the pipe is out of step: the process is ``broken``,
    and every task still on it is computed again by its own thread.
    """

    def __init__(self, context: Any) -> None:
        self.connection, child = context.Pipe(duplex=True)
        self.process: BaseProcess = context.Process(
            target=_serve, args=(child,), name="lubmon-features", daemon=True
        )
        self.process.start()
        child.close()
        self.outstanding = 0  # tasks given to it and not yet answered (FeatureProcesses._lock)
        self.broken = False
        self.sent = 0  # tickets: tasks written whole into the pipe
        self._send_lock = threading.Lock()
        self._turn = threading.Condition()
        self._received = 0  # answers read

    def exchange(self, payload: bytes) -> bytes | None:
        """The answer to ``payload``, or None once the pipe is out of step."""
        in_step = False
        try:
            with self._send_lock:
                if self.broken:
                    return None
                self.connection.send_bytes(payload)
                ticket = self.sent
                self.sent += 1
            with self._turn:
                self._turn.wait_for(lambda: self.broken or self._received == ticket)
                if self.broken:
                    return None
            answer: bytes = self.connection.recv_bytes()
            with self._turn:
                self._received += 1
                self._turn.notify_all()
            in_step = True
            return answer
        except (EOFError, OSError):
            return None
        finally:
            if not in_step:
                self.break_off()

    def break_off(self) -> None:
        """Mark the pipe out of step and wake every sender waiting for its answer."""
        with self._turn:
            self.broken = True
            self._turn.notify_all()

    def stop(self) -> None:
        self.break_off()
        self.connection.close()
        self.process.join(5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(5)


class FeatureProcesses:
    """``count`` feature processes, started on first use; each computation goes to the one with the
    fewest tasks, up to ``DEPTH`` tasks each (one computing, the next waiting in its pipe)."""

    def __init__(self, count: int) -> None:
        self._count = count
        self._context = multiprocessing.get_context("spawn")
        self._all: list[_Process] = []
        self._lock = threading.Lock()
        self._room = threading.Condition(self._lock)  # a process took back a task slot
        self._closed = False

    def _start(self) -> None:
        with self._lock:
            if self._all or self._closed:
                return
            for _ in range(self._count):
                self._all.append(_Process(self._context))

    def _take(self) -> _Process | None:
        """The process with the fewest tasks and room for one more (waiting for room), or None once
        the processes are closed."""
        with self._lock:
            while True:
                if self._closed:
                    return None
                open_ = [p for p in self._all if not p.broken and p.outstanding < DEPTH]
                if open_:
                    process = min(open_, key=lambda p: p.outstanding)
                    process.outstanding += 1
                    return process
                self._room.wait(_IDLE_POLL_S)

    def run(self, task: Callable[[], T]) -> T:
        """``task()`` computed in a feature process (in this thread if that process dies meanwhile, or
        once the processes are closed)."""
        if not self._all:
            self._start()
        process = self._take()
        if process is None:
            return task()
        healthy = False
        try:
            ok, value, healthy = self._exchange(process, task)
        finally:
            # Every path gives the task slot back; a process whose pipe is out of step (it died, or an
            # interrupt came in the middle of a message) is replaced. A task or an answer that does
            # not pickle leaves the pipe in step (nothing, or all of a message, was sent).
            self._give_back(process)
            if not healthy:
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
        answer = process.exchange(payload)
        if answer is None:
            logger.warning("a feature process died; starting a new one")
            return False, None, False
        try:
            ok, value = pickle.loads(answer)
        except Exception as exc:  # read whole, so the pipe is in step
            return False, RuntimeError(f"a feature process's answer could not be read here: {exc!r}"), True
        return ok, value, True

    def _give_back(self, process: _Process) -> None:
        with self._lock:
            process.outstanding -= 1
            self._room.notify()
            last = self._closed and process.outstanding == 0 and process in self._all
            if last:
                self._all.remove(process)
        if last:
            process.stop()  # closed while it computed: the holder of its last task stops it

    def _replace(self, broken: _Process) -> None:
        with self._lock:
            if broken not in self._all:  # another of its tasks' threads replaced it already
                return
            self._all.remove(broken)
            if not self._closed:
                self._all.append(_Process(self._context))
            self._room.notify_all()
        broken.stop()

    def pids(self) -> list[int]:
        """The process ids of the running feature processes (empty before first use)."""
        with self._lock:
            return [p.process.pid for p in self._all if p.process.pid is not None]

    def close(self) -> None:
        """Stop the idle feature processes; one that is computing is stopped by the thread of its last
        task when that has its answer. Later computations run in the calling thread."""
        with self._lock:
            self._closed = True
            idle = [p for p in self._all if p.outstanding == 0]
            self._all = [p for p in self._all if p.outstanding > 0]
            self._room.notify_all()
        for process in idle:
            process.stop()
