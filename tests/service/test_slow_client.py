"""A client that trickles its body at one byte a second is cut off, while other clients are served.

uvicorn has no timeout for reading a request body; lubmon's ``RequestLimitsMiddleware`` gives the whole
body ``LUBMON_BODY_READ_TIMEOUT_S``. Here a real ``lubmon serve`` process runs with that set to 2 s.
Three slow clients open connections and send a JSON body one byte a second; each must get the 408
``request-timeout`` problem (or, at worst, a closed connection) soon after the timeout, while another
client's requests, reads and writes, all succeed in the meantime.

Bounded: about 10 s of wall time (the slow clients give up after SLOW_CLIENT_LIMIT_S); the pytest timeout
catches a hang.
"""

from __future__ import annotations

import json
import socket
import threading
import time
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pytest

BODY_TIMEOUT_S = 2.0
# How long a slow client keeps trickling before it gives up on being cut off. Generous because the
# machine is shared and loaded: the assertion is that the server cuts the client at all, long before
# the client would have finished (its body would take DECLARED_BYTES seconds).
SLOW_CLIENT_LIMIT_S = BODY_TIMEOUT_S + 20.0
DECLARED_BYTES = 200
SLOW_CLIENTS = 3

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]


@dataclass
class SlowResult:
    """What a slow client saw: the bytes it sent, when it was cut off [s after start], and the answer."""

    sent: int = 0
    cut_after_s: float | None = None
    response: bytes = b""
    closed: bool = False
    errors: list[str] = field(default_factory=list)


def trickle(port: int, result: SlowResult) -> None:
    """POST /v1/assets declaring DECLARED_BYTES of JSON, then send them one byte a second."""
    body = json.dumps({"asset_id": "slow", "name": "x" * DECLARED_BYTES})[:DECLARED_BYTES].encode()
    head = (
        "POST /v1/assets HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        f"Content-Length: {DECLARED_BYTES}\r\n\r\n"
    ).encode()
    start = time.monotonic()
    with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
        sock.sendall(head)
        sock.settimeout(1.0)  # the pause between bytes: one byte a second
        for byte in body:
            if time.monotonic() - start > SLOW_CLIENT_LIMIT_S:
                result.errors.append("never cut off")
                return
            try:
                chunk = sock.recv(65536)
            except TimeoutError:
                chunk = None  # nothing from the server yet: send the next byte
            except OSError as exc:  # reset by the server: cut off without an answer
                result.cut_after_s = time.monotonic() - start
                result.errors.append(f"connection reset: {exc}")
                return
            if chunk is not None:
                result.cut_after_s = time.monotonic() - start
                rest, result.closed = _rest(sock)
                result.response = chunk + rest
                return
            try:
                sock.sendall(bytes([byte]))
            except OSError:
                result.cut_after_s = time.monotonic() - start
                result.response, result.closed = _rest(sock)
                return
            result.sent += 1
        result.errors.append("the whole body was sent")


def _rest(sock: socket.socket) -> tuple[bytes, bool]:
    """What else the server sends, and whether it then closed the connection (within 10 s)."""
    data = b""
    sock.settimeout(10.0)
    try:
        while chunk := sock.recv(65536):
            data += chunk
    except TimeoutError:
        return data, False
    except OSError:
        pass  # reset: closed too
    return data, True


def request(base: str, method: str, path: str, body: Any = None) -> tuple[int, float]:
    """Status and duration [s] of one ordinary request."""
    data = None if body is None else json.dumps(body).encode()
    call = urllib.request.Request(
        base + path, data=data, method=method, headers={"Content-Type": "application/json"}
    )
    start = time.monotonic()
    with urllib.request.urlopen(call, timeout=30) as response:
        response.read()
        return response.status, time.monotonic() - start


def test_a_slow_body_is_cut_off_while_others_are_served(
    migrated_sqlite_url: str, free_port: int, start_server: Callable[..., Any]
) -> None:
    server = start_server(
        migrated_sqlite_url, free_port, env={"LUBMON_BODY_READ_TIMEOUT_S": str(BODY_TIMEOUT_S)}
    )
    results = [SlowResult() for _ in range(SLOW_CLIENTS)]
    threads = [threading.Thread(target=trickle, args=(free_port, r), daemon=True) for r in results]
    for thread in threads:
        thread.start()
    time.sleep(0.5)  # the slow clients are connected and trickling

    served: list[tuple[int, float]] = []
    n = 0
    while any(thread.is_alive() for thread in threads):
        n += 1
        served.append(request(server.base, "GET", "/healthz"))
        served.append(request(server.base, "POST", "/v1/assets", {"asset_id": f"fast-{n}", "name": "Fast"}))
        served.append(request(server.base, "GET", f"/v1/assets/fast-{n}"))
    for thread in threads:
        thread.join(timeout=30)

    for result in results:
        assert not result.errors or result.errors[0].startswith("connection reset"), result
        assert result.cut_after_s is not None
        # Cut after the timeout, and long before the body could have arrived (DECLARED_BYTES seconds).
        assert BODY_TIMEOUT_S <= result.cut_after_s < SLOW_CLIENT_LIMIT_S, result
        assert result.sent < DECLARED_BYTES
        if result.response:
            head, _, body = result.response.partition(b"\r\n\r\n")
            assert head.startswith(b"HTTP/1.1 408 "), result.response
            assert b"connection: close" in head.lower()
            assert json.loads(body)["type"] == "/problems/request-timeout"
            assert result.closed, "the server closed the connection after the 408"
    assert sum(1 for r in results if r.response) == SLOW_CLIENTS, "every slow client got its 408"
    # The other client was served throughout: every request succeeded. Its latency bound is generous
    # (a loaded, shared machine) and only says that no request waited for the slow clients' timeout
    # many times over.
    assert len(served) >= 3
    assert all(status in (200, 201) for status, _ in served), served
    assert max(seconds for _, seconds in served) < 10 * BODY_TIMEOUT_S, served
