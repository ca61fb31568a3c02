"""uvicorn's HTTP/1.1 protocol (httptools) with limits on the request head: its size and its time.

uvicorn's httptools protocol buffers a request line and headers of any size and waits for them for any
time: one client sending a 400 MB header grew a worker by 580 MB before any lubmon code ran, and a
client trickling a header a byte at a time held its connection for as long as it liked (uvicorn's
keep-alive timer stops with the first byte of a request). The body limits
(:class:`service.middleware.RequestLimitsMiddleware`) start only once the head is complete.

:class:`HeadLimitedHttpToolsProtocol` answers a head larger than :data:`MAX_HEAD_BYTES` with 431 and one
slower than ``LUBMON_BODY_READ_TIMEOUT_S`` (the body's own time, 30 s by default) with 408, and closes
the connection (a pipelined head refused while the request before it is still being answered gets its
refusal after that answer); ``lubmon serve`` runs uvicorn with it. The size is counted per
``data_received`` call while the head is incomplete, so a head is buffered at most one socket read
(256 KiB in asyncio) past the limit; a head that a read completes is measured once parsed (its request
line and header lines), so one that arrives whole in a single read is refused too. These refusals, and
uvicorn's 400 for a request it cannot parse (which waits behind a pipelined request as they do), are
problems (``application/problem+json``) like every other error, with a ``request_id`` (also in
``X-Request-ID`` and in the refusal's log line).

Connections are bounded too. uvicorn holds a connection that never sends a byte for ever (its keep-alive
timer starts only after a first answer), and accepts as many as the process has file descriptors: 300
idle connections to a worker limited to 256 open files made every other client's request fail with a
reset, and the idle ones stayed. Here a new connection has the head's time from when it opens, and one
that has sent nothing by then is closed without an answer (as an idle keep-alive connection is). And a
worker holding :func:`max_connections` connections (``LUBMON_MAX_CONNECTIONS``) answers the next one 503
``too-many-connections`` with ``Retry-After`` before reading anything, and closes it after a short
linger that reads and discards what the client sends (closing with unread data would reset the
connection and could lose the answer); ``lubmon serve`` raises the open-file limit to fit the cap.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import time
import uuid
from functools import cache
from typing import Any, Final

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from service.errors import (
    BAD_REQUEST,
    PROBLEM_MEDIA_TYPE,
    REQUEST_HEAD_TOO_LARGE,
    REQUEST_TIMEOUT,
    TOO_MANY_CONNECTIONS,
    ProblemType,
    problem_response,
)

#: The largest request line plus headers accepted [bytes] (uvicorn's own h11 limit is 16 KiB).
MAX_HEAD_BYTES: Final = 64 * 1024
_REASONS: Final = {
    400: b"Bad Request",
    408: b"Request Timeout",
    431: b"Request Header Fields Too Large",
    503: b"Service Unavailable",
}
#: How long a refused connection is read (and its data discarded) before it is closed [s].
REFUSED_LINGER_S: Final = 1.0
#: The most refused connections lingering at once in a worker; more are closed at once.
MAX_LINGERING: Final = 16
#: The Retry-After of a refused connection [s].
REFUSED_RETRY_AFTER_S: Final = 1
#: At most one log line per this many seconds about refused connections [s].
_REFUSAL_LOG_INTERVAL_S: Final = 10.0


class _HeadTooLargeError(Exception):
    """Raised in the parser's headers-complete callback to stop it at a head over the limit."""


@cache
def head_timeout_s() -> float:
    """The time allowed for a request's head from its first byte [s]: ``LUBMON_BODY_READ_TIMEOUT_S``.

    Read from the environment, as uvicorn's workers get their settings; ``lubmon serve`` has validated it.
    """
    from service.settings import ENV_PREFIX, Settings

    default = float(Settings.model_fields["body_read_timeout_s"].default)
    try:
        return float(os.environ.get(ENV_PREFIX + "BODY_READ_TIMEOUT_S") or default)
    except ValueError:
        return default


@cache
def max_connections() -> int:
    """The most connections a worker holds: ``LUBMON_MAX_CONNECTIONS`` (validated by ``lubmon serve``,
    which lowers it to what the open-file limit allows), else the setting's default."""
    from service.settings import ENV_PREFIX, Settings

    default = int(Settings.model_fields["max_connections"].default)
    try:
        return max(1, int(os.environ.get(ENV_PREFIX + "MAX_CONNECTIONS") or default))
    except ValueError:
        return default


class _RefusalLog:
    """Refused connections of this worker: logged at most once per :data:`_REFUSAL_LOG_INTERVAL_S` (a
    flood of them would otherwise flood the log), with the number refused since the last line, and the
    number lingering."""

    def __init__(self) -> None:
        self.unlogged = 0
        self.logged_at = -math.inf
        self.lingering = 0  # refused connections being read before their close

    def refused(self, logger: logging.Logger, open_connections: int, cap: int) -> None:
        self.unlogged += 1
        now = time.monotonic()
        if now - self.logged_at < _REFUSAL_LOG_INTERVAL_S:
            return
        logger.warning(
            "refused %d connection(s) with 503 too-many-connections: this worker holds %d open "
            "connections (LUBMON_MAX_CONNECTIONS=%d)",
            self.unlogged,
            open_connections,
            cap,
        )
        self.unlogged, self.logged_at = 0, now


_refusal_log = _RefusalLog()


class HeadLimitedHttpToolsProtocol(HttpToolsProtocol):
    """:class:`HttpToolsProtocol` refusing request heads over :data:`MAX_HEAD_BYTES` or slower than
    :func:`head_timeout_s` (see the module)."""

    max_head_bytes: int = MAX_HEAD_BYTES

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._in_head = True
        self._head_bytes = 0
        self._heads_completed = 0
        self._head_deadline: asyncio.TimerHandle | None = None
        self._pending_refusal: tuple[int, str | None] | None = None
        self._parsed_head_too_large = False
        self._head_started = False  # a byte of the head being read has arrived
        self._refused_connection: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        cap = max_connections()
        if len(self.connections) > cap:
            self._refuse_connection(cap)
            return
        # The first head's time runs from the connection's start: one that never sends is not held.
        self._head_deadline = self.loop.call_later(head_timeout_s(), self._head_too_slow)

    def data_received(self, data: bytes) -> None:
        if self._refused_connection is not None:
            return  # read and dropped until the linger ends
        if self._in_head:
            self._head_started = True
        if self._in_head and self._head_deadline is None:
            self._head_deadline = self.loop.call_later(head_timeout_s(), self._head_too_slow)
        reading_head, completed = self._in_head, self._heads_completed
        super().data_received(data)
        if self.transport.is_closing():
            return
        if completed != self._heads_completed:
            # A head ended in this data; what follows it (the start of a pipelined request) is counted
            # from the next read on.
            self._head_bytes = 0
        elif reading_head and self._in_head:
            self._head_bytes += len(data)
            if self._head_bytes > self.max_head_bytes:
                self._refuse(431)

    def on_headers_complete(self) -> None:
        self._in_head = False
        self._heads_completed += 1
        self._cancel_head_deadline()
        # A head that this read completed was not counted above: measure it as parsed (request line
        # and header lines). Raising stops the parser before the request reaches the app; uvicorn then
        # logs its "Invalid HTTP request received." and answers the parser error through
        # send_400_response, which refuses it with 431 instead.
        method = self.parser.get_method()
        size = len(method) + len(self.url) + len(b"  HTTP/1.1\r\n\r\n")
        size += sum(len(name) + len(value) + 4 for name, value in self.headers)
        if size > self.max_head_bytes:
            self._parsed_head_too_large = True
            raise _HeadTooLargeError
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        super().on_message_complete()
        self._in_head = True
        self._head_started = False
        self._head_bytes = 0

    def on_response_complete(self) -> None:
        if self._pending_refusal is None or self.pipeline:
            super().on_response_complete()
            if self._pending_refusal is not None:
                self.flow.pause_reading()  # super() resumed it; the refused head waits its turn
            return
        status, detail = self._pending_refusal
        self._pending_refusal = None
        self.server_state.total_requests += 1
        if not self.transport.is_closing():  # that answer closed the connection itself
            self._refuse(status, detail)

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_head_deadline()
        if self._refused_connection is not None:
            self._refused_connection.cancel()
            _refusal_log.lingering -= 1
        super().connection_lost(exc)

    def _refuse_connection(self, cap: int) -> None:
        """Answer 503 ``too-many-connections`` before reading anything, then stop writing and read (and
        drop) what the client sends for :data:`REFUSED_LINGER_S` before closing: a close with unread
        data resets the connection, and the client could lose the answer. While :data:`MAX_LINGERING`
        refused connections linger, it is closed at once instead: lingering must not use up the
        descriptors the cap keeps free."""
        open_connections = len(self.connections)
        _refusal_log.refused(self.logger, open_connections, cap)
        metrics = self.app_state.get("metrics")  # the lifespan's state (service.state.AppState)
        if metrics is not None:
            metrics.connections_refused.inc()
        detail = (
            f"this worker already holds {open_connections - 1} open connections, its limit "
            f"(LUBMON_MAX_CONNECTIONS={cap}); retry after {REFUSED_RETRY_AFTER_S} s and reuse connections"
        )
        self._write_problem(
            TOO_MANY_CONNECTIONS,
            detail,
            close=False,
            headers=[(b"retry-after", b"%d" % REFUSED_RETRY_AFTER_S)],
            log=False,
        )
        if _refusal_log.lingering >= MAX_LINGERING or not self.transport.can_write_eof():
            self.transport.close()
            return
        self.transport.write_eof()
        _refusal_log.lingering += 1
        self._refused_connection = self.loop.call_later(REFUSED_LINGER_S, self.transport.close)

    def _cancel_head_deadline(self) -> None:
        if self._head_deadline is not None:
            self._head_deadline.cancel()
            self._head_deadline = None

    def _head_too_slow(self) -> None:
        self._head_deadline = None
        if not self._in_head or self.transport.is_closing():
            return
        if self.cycle is not None and not self.cycle.response_complete:
            # A pipelined head waits (uvicorn stops reading) while the request before it is answered:
            # it gets another period for as long as that answer is still being sent.
            self._head_deadline = self.loop.call_later(head_timeout_s(), self._head_too_slow)
            return
        if not self._head_started:
            # A new connection that never sent a byte: closed without an answer, like an idle
            # keep-alive connection (a client sends its request on a fresh connection or retries it).
            self.transport.close()
            return
        self._refuse(408)

    def _refuse(self, status: int, detail: str | None = None) -> None:
        """Answer 400, 408 or 431 and close, once the answer to any request before it is written."""
        self._cancel_head_deadline()
        if self.cycle is not None and not self.cycle.response_complete:
            # A pipelined head behind a request still being answered: its refusal is the answer after
            # that one (written now, it would stand in the earlier request's place, whose answer would be
            # lost with the connection). Nothing more is read meanwhile.
            self._pending_refusal = (status, detail)
            self.flow.pause_reading()
            return
        problem, default = {
            400: (BAD_REQUEST, "the request line or headers are not valid HTTP/1.1"),
            408: (
                REQUEST_TIMEOUT,
                f"the request line and headers did not arrive within {head_timeout_s():g} s",
            ),
            431: (REQUEST_HEAD_TOO_LARGE, f"the request line and headers exceed {self.max_head_bytes} bytes"),
        }[status]
        self._write_problem(problem, detail or default)

    def send_400_response(self, msg: str) -> None:
        """uvicorn's answer to a request httptools cannot parse, as a problem instead of plain text; like
        the 408 and 431, after the answer to a request before it on the connection."""
        if self._parsed_head_too_large:  # the parser stopped at on_headers_complete's refusal
            self._parsed_head_too_large = False
            self._refuse(431)
            return
        detail = f"the request line or headers are not valid HTTP/1.1 ({msg})"
        if self.cycle is not None and self.cycle.more_body:  # its own body is broken: this is its answer
            self._write_problem(BAD_REQUEST, detail)
            return
        self._refuse(400, detail)

    def _write_problem(
        self,
        problem: ProblemType,
        detail: str,
        *,
        close: bool = True,
        headers: list[tuple[bytes, bytes]] | None = None,
        log: bool = True,
    ) -> None:
        """Answer ``problem`` and (unless ``close`` is false) close the connection: no request reached
        the app, so this writes it.

        It gets a request id as the app's answers do (the request log middleware never saw it), logged
        here since no access log line is written for it (unless ``log`` is false: refused connections
        are logged in summary).
        """
        request_id = uuid.uuid4().hex[:16]
        instance = self._instance()
        if log:
            self.logger.warning(
                "refused status=%d path=%s request_id=%s: %s; closing the connection",
                problem.status,
                instance or "-",
                request_id,
                detail,
            )
        body = problem_response(problem, detail, instance=instance, request_id=request_id).body
        head = [b"HTTP/1.1 %d %s\r\n" % (problem.status, _REASONS[problem.status])]
        head += [name + b": " + value + b"\r\n" for name, value in self.server_state.default_headers]
        head += [name + b": " + value + b"\r\n" for name, value in headers or ()]
        head.append(b"content-type: %s\r\n" % PROBLEM_MEDIA_TYPE.encode())
        head.append(b"content-length: %d\r\nx-content-type-options: nosniff\r\n" % len(body))
        head.append(b"x-request-id: %s\r\n" % request_id.encode())
        self.transport.write(b"".join([*head, b"connection: close\r\n\r\n", body]))
        if close:
            self.transport.close()

    def _instance(self) -> str:
        """The path of the refused request, as far as it was read (empty when unknown or over 1 KiB)."""
        url = bytes(getattr(self, "url", b"") or b"")
        path = url.split(b"?", 1)[0]
        if not path.startswith(b"/") or len(path) > 1024:
            return ""
        return path.decode("ascii", errors="replace")
