"""service.protocol.HeadLimitedHttpToolsProtocol on a real socket (uvicorn in a thread, a tiny app)."""

from __future__ import annotations

import asyncio
import json
import re
import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
import uvicorn

from service.protocol import (
    MAX_HEAD_BYTES,
    MAX_LINGERING,
    HeadLimitedHttpToolsProtocol,
    head_timeout_s,
    max_connections,
)


async def _app(scope: dict[str, Any], receive: Any, send: Any) -> None:
    if scope["type"] != "http":
        return
    while (await receive()).get("more_body"):
        pass
    if scope["path"] == "/slow":
        await asyncio.sleep(1.0)
    body = scope["path"].encode()
    await send(
        {"type": "http.response.start", "status": 200, "headers": [(b"content-length", b"%d" % len(body))]}
    )
    await send({"type": "http.response.body", "body": body})


@pytest.fixture
def port(free_port: int) -> Iterator[int]:
    config = uvicorn.Config(
        _app, host="127.0.0.1", port=free_port, http=HeadLimitedHttpToolsProtocol, lifespan="off"
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.02)
    try:
        yield free_port
    finally:
        server.should_exit = True
        thread.join(10)


def _read_to_close(sock: socket.socket) -> bytes:
    answer = b""
    sock.settimeout(10)
    try:
        while chunk := sock.recv(65536):
            answer += chunk
    except OSError:
        pass
    return answer


@pytest.mark.timeout(60)
def test_a_huge_pipelined_head_is_refused_after_the_answer_before_it(port: int) -> None:
    """A 431 for a pipelined head was written at once, in the place of the answer to the request still
    being served before it (whose answer was then lost with the connection)."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(b"GET /slow HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        time.sleep(0.2)  # /slow is being served
        sock.sendall(b"GET /next HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Huge: " + b"a" * 70_000)
        answer = _read_to_close(sock)
    first, _, second = answer.partition(b"\r\n\r\n/slow")
    assert first.startswith(b"HTTP/1.1 200 "), answer[:400]
    assert second.startswith(b"HTTP/1.1 431 "), answer[:400]


def _headers(answer: bytes) -> dict[str, str]:
    lines = answer.partition(b"\r\n\r\n")[0].decode("latin-1").split("\r\n")
    return dict(line.lower().split(": ", 1) for line in lines[1:])


def _problem(answer: bytes) -> tuple[int, str, dict[str, Any]]:
    head, _, body = answer.partition(b"\r\n\r\n")
    status = int(head.split(b"\r\n", 1)[0].split()[1])
    return status, _headers(answer)["content-type"], json.loads(body)


@pytest.mark.timeout(60)
@pytest.mark.parametrize(
    ("request_bytes", "status", "slug"),
    [
        (b"GET /v1/assets/pump 7/stage HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 400, "bad-request"),
        (b"GET /next HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Huge: " + b"a" * 70_000, 431, "request-head-too-large"),
        (b"GET /next HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ", 408, "request-timeout"),
    ],
)
def test_a_refused_head_is_answered_with_a_problem(
    port: int, request_bytes: bytes, status: int, slug: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """uvicorn answered these in plain text ('Invalid HTTP request received.'), where every other error
    is an application/problem+json problem with a type a client can act on. Like every other problem,
    the answer carries a request_id, also in X-Request-ID and in the refusal's log line (they had none)."""
    monkeypatch.setenv("LUBMON_BODY_READ_TIMEOUT_S", "1")
    head_timeout_s.cache_clear()
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
            sock.sendall(request_bytes)
            answer = _read_to_close(sock)
    finally:
        head_timeout_s.cache_clear()
    got_status, content_type, problem = _problem(answer)
    assert (got_status, content_type) == (status, "application/problem+json"), answer[:400]
    assert (problem["type"], problem["status"]) == (f"/problems/{slug}", status)
    assert {"title", "detail", "instance"} <= set(problem)
    assert re.fullmatch(r"[0-9a-f]{16}", problem.get("request_id", "")), problem
    assert _headers(answer)["x-request-id"] == problem["request_id"]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("first_read", [None, 60_000], ids=["in-one-send", "completed-by-a-later-read"])
def test_a_head_over_the_limit_is_refused_when_its_last_read_completes_it(
    port: int, first_read: int | None
) -> None:
    """The size was counted only over reads that left the head incomplete, so a 70 KB head that arrived
    in one read, or whose last read brought it past 64 KiB and ended it, was served (200)."""
    head = b"GET /next HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Huge: " + b"a" * 70_000 + b"\r\n\r\n"
    assert len(head) > MAX_HEAD_BYTES
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        if first_read is None:
            sock.sendall(head)
        else:
            sock.sendall(head[:first_read])
            time.sleep(0.3)  # read on its own, within the limit
            sock.sendall(head[first_read:])
        answer = _read_to_close(sock)
    assert answer.startswith(b"HTTP/1.1 431 "), answer[:400]
    assert _problem(answer)[2]["type"] == "/problems/request-head-too-large"


def test_a_head_within_the_limit_is_served(port: int) -> None:
    head = b"GET /next HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Fine: " + b"a" * 60_000 + b"\r\n"
    head += b"".join(b"X-%d: v\r\n" % i for i in range(200)) + b"Connection: close\r\n\r\n"
    assert len(head) < MAX_HEAD_BYTES
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(head)
        answer = _read_to_close(sock)
    assert answer.startswith(b"HTTP/1.1 200 "), answer[:400]


@pytest.mark.timeout(60)
def test_an_unparsable_pipelined_request_is_refused_after_the_answer_before_it(port: int) -> None:
    """The 400 for a request httptools cannot parse was written at once, in the place of the answer to
    the request before it on the connection (still being served), whose answer was then lost with the
    connection; the 408 and 431 of a pipelined head already waited their turn. Both requests arrive in
    one read, so the first has not been answered when the second fails to parse."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(b"GET /slow HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\nGET /a b HTTP/1.1\r\n\r\n")
        answer = _read_to_close(sock)
    first, _, second = answer.partition(b"\r\n\r\n/slow")
    assert first.startswith(b"HTTP/1.1 200 "), answer[:400]
    status, content_type, problem = _problem(second)
    assert (status, content_type) == (400, "application/problem+json"), answer[:400]
    assert problem["type"] == "/problems/bad-request"


@pytest.mark.timeout(60)
def test_a_request_whose_own_body_cannot_be_parsed_is_refused_at_once(port: int) -> None:
    """A broken chunked body is the request's own fault, not a pipelined one: its 400 is its answer, at
    once (waiting for its answer to be sent first would wait for a body that never comes)."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(b"POST /slow HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n\r\n")
        sock.sendall(b"5\r\nhello\r\nzz\r\n")  # not a chunk size
        answer = _read_to_close(sock)
    assert answer.startswith(b"HTTP/1.1 400 "), answer[:400]
    assert _problem(answer)[2]["type"] == "/problems/bad-request"


@pytest.mark.timeout(60)
def test_a_connection_that_sends_nothing_is_closed_after_the_head_time(
    port: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """uvicorn's keep-alive timer starts only after a first answer and the head's time with its first
    byte, so a connection that never sent anything was held for ever (still open 20 s after a 3 s head
    timeout; 300 of them made a worker limited to 256 open files reset every other client). It now has
    the head's time from when it opens, and is closed without an answer: there was no request."""
    monkeypatch.setenv("LUBMON_BODY_READ_TIMEOUT_S", "1")
    head_timeout_s.cache_clear()
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
            sock.settimeout(20)  # far longer than the 1 s: the assertion is that it is closed at all
            assert sock.recv(1024) == b""
    finally:
        head_timeout_s.cache_clear()


@pytest.fixture
def three_connections(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.setenv("LUBMON_MAX_CONNECTIONS", "3")
    max_connections.cache_clear()
    try:
        yield
    finally:
        max_connections.cache_clear()


def _get(sock: socket.socket, path: str, *, close: bool = False) -> bytes:
    """One GET on an open connection; its answer (the tiny app's bodies are the path)."""
    sock.sendall(
        b"GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\n%s\r\n"
        % (path.encode(), b"Connection: close\r\n" if close else b"")
    )
    if close:
        return _read_to_close(sock)
    answer = b""
    sock.settimeout(10)
    while not answer.endswith(path.encode()):
        chunk = sock.recv(65536)
        if not chunk:
            break
        answer += chunk
    return answer


@pytest.mark.timeout(60)
def test_a_connection_over_the_cap_is_refused_with_a_problem_while_the_others_are_served(
    port: int, three_connections: None
) -> None:
    """A worker accepted as many connections as it had file descriptors, after which it could neither
    accept nor open its database. With LUBMON_MAX_CONNECTIONS=3, a fourth connection gets 503
    too-many-connections with Retry-After before its request is read, even when it sent the request
    at once (the refusal lingers, reading, so that its close does not reset the answer away), while the
    three are served; once one of them closes, a new connection is served again."""
    held = [socket.create_connection(("127.0.0.1", port), timeout=10) for _ in range(3)]
    try:
        for k, sock in enumerate(held):
            assert _get(sock, f"/held{k}").startswith(b"HTTP/1.1 200 ")
        with socket.create_connection(("127.0.0.1", port), timeout=10) as extra:
            extra.sendall(b"GET /extra HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            answer = _read_to_close(extra)
        status, content_type, problem = _problem(answer)
        assert (status, content_type) == (503, "application/problem+json"), answer[:400]
        assert problem["type"] == "/problems/too-many-connections"
        assert "LUBMON_MAX_CONNECTIONS=3" in problem["detail"]
        assert re.fullmatch(r"[0-9a-f]{16}", problem.get("request_id", "")), problem
        headers = _headers(answer)
        assert (headers["retry-after"], headers["connection"]) == ("1", "close")
        for k, sock in enumerate(held):  # still served
            assert _get(sock, f"/again{k}").startswith(b"HTTP/1.1 200 ")
        held.pop().close()
        deadline = time.monotonic() + 10
        while True:  # the server sees the close a moment later
            with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
                answer = _get(sock, "/after", close=True)
            if answer.startswith(b"HTTP/1.1 200 ") or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        assert answer.startswith(b"HTTP/1.1 200 "), answer[:400]
    finally:
        for sock in held:
            sock.close()


def _fit_in_a_child(soft: int, hard: int, cap: int) -> tuple[int, str | None, int]:
    """fit_open_files(cap) in a child process whose open-file limit is (soft, hard)."""
    import resource
    import subprocess
    import sys

    code = (
        "import json, resource; from service.cli.serve import fit_open_files; "
        f"resource.setrlimit(resource.RLIMIT_NOFILE, ({soft}, {hard})); "
        f"cap, warning = fit_open_files({cap}); "
        "print(json.dumps([cap, warning, resource.getrlimit(resource.RLIMIT_NOFILE)[0]]))"
    )
    if hard > resource.getrlimit(resource.RLIMIT_NOFILE)[1]:
        pytest.skip("this process's hard open-file limit is lower than the case needs")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    fitted, warning, after = json.loads(out)
    return fitted, warning, after


def test_serve_raises_the_open_file_limit_to_fit_the_connections() -> None:
    """A shell's soft limit (often 1024) is raised towards the hard one: 1000 connections need 1256
    files; a hard limit of 300 allows 225 connections (a quarter of the limit kept for the worker's
    own files), with a warning that names both."""
    assert _fit_in_a_child(300, 2000, 1000) == (1000, None, 1256)
    fitted, warning, after = _fit_in_a_child(300, 300, 1000)
    assert (fitted, after) == (225, 300)
    assert warning is not None
    assert "LUBMON_MAX_CONNECTIONS=1000 needs 1256" in warning
    assert _fit_in_a_child(4000, 4000, 1000) == (1000, None, 4000)  # never lowered


def test_a_small_open_file_limit_keeps_room_for_the_lingering_refusals() -> None:
    """Under a limit of 128 files the cap was 96 (a quarter kept), but the 16 refused connections that
    linger are open files too, and an idle worker holds about 20 of its own: a flood of connections took
    the worker to 128 open files, where it could not accept (hundreds of connections were closed
    without an answer) nor open its database. At least 48 files now stay free besides the lingering
    ones."""
    fitted, warning, after = _fit_in_a_child(128, 128, 1000)
    assert after == 128
    assert warning is not None
    assert after - fitted - MAX_LINGERING >= 48, fitted
