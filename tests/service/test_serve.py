"""'lubmon serve' as an operator runs it: a real uvicorn process, its log lines, one and two workers."""

from __future__ import annotations

import contextlib
import http.client
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.db import migrate


def get(url: str) -> tuple[int, dict[str, object]]:
    try:
        with urllib.request.urlopen(url, timeout=5) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read())


def wait_until_serving(process: subprocess.Popen[str], base: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"lubmon serve exited with {process.returncode}")
        try:
            get(base + "/healthz")
            return
        except (urllib.error.URLError, ConnectionError):
            time.sleep(0.1)
    raise AssertionError(f"lubmon serve did not answer at {base} within {timeout_s} s")


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
    migrate.upgrade(f"sqlite:///{tmp_path / 'var' / 'lubmon.db'}")
    return tmp_path / "var"


def start(
    data_dir: Path, port: int, *extra: str, env_extra: dict[str, str] | None = None
) -> subprocess.Popen[str]:
    """Start 'lubmon serve' with its log going to ``<data_dir>/../serve.log``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("LUBMON_")}
    env["LUBMON_DATA_DIR"] = str(data_dir)
    env.update(env_extra or {})
    with (data_dir.parent / "serve.log").open("w") as log:
        return subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--port", str(port), *extra],
            cwd=data_dir.parent,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            text=True,
        )


def stop(process: subprocess.Popen[str], data_dir: Path) -> str:
    """SIGTERM, as a service manager stops it; returns the log."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=30)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
    return (data_dir.parent / "serve.log").read_text()


@pytest.fixture
def served(data_dir: Path, free_port: int) -> Iterator[tuple[subprocess.Popen[str], str]]:
    process = start(data_dir, free_port)
    try:
        wait_until_serving(process, f"http://127.0.0.1:{free_port}")
        yield process, f"http://127.0.0.1:{free_port}"
    finally:
        stop(process, data_dir)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_serve_answers_probes_and_logs_start_up_and_requests(
    served: tuple[subprocess.Popen[str], str], data_dir: Path, free_port: int
) -> None:
    process, base = served
    assert get(base + "/healthz") == (200, {"status": "alive"})
    assert get(base + "/readyz")[0] == 200
    status, body = get(base + "/nowhere")
    assert (status, body["type"]) == (404, "/problems/not-found")
    log = stop(process, data_dir)
    # uvicorn shuts down gracefully, then re-raises the SIGTERM it caught (exit status -15).
    assert process.returncode in (0, -signal.SIGTERM)
    assert re.search(r"lubmon\.app pid=\d+ stopped", log), log
    assert re.search(
        rf"INFO lubmon\.app pid=\d+ started version=\S+ bind=127\.0\.0\.1:{free_port} "
        rf"database=sqlite:///{re.escape(str(data_dir / 'lubmon.db'))} schema: at head \d{{4}}",
        log,
    ), log
    assert re.search(r"lubmon\.access pid=\d+ request method=GET path=/readyz status=200 duration_ms=\d", log)
    assert re.search(
        r"lubmon\.access pid=\d+ request method=GET path=/nowhere status=404 duration_ms=\d", log
    )
    assert "uvicorn.access" not in log  # one line per request, ours


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_serve_with_two_workers(data_dir: Path, free_port: int) -> None:
    process = start(data_dir, free_port, "--workers", "2")
    log_file = data_dir.parent / "serve.log"
    try:
        wait_until_serving(process, f"http://127.0.0.1:{free_port}")
        deadline = time.monotonic() + 60
        while len(set(re.findall(r"lubmon\.app pid=(\d+) started", log_file.read_text()))) < 2:
            assert time.monotonic() < deadline, log_file.read_text()
            time.sleep(0.2)
        statuses = {get(f"http://127.0.0.1:{free_port}/readyz")[0] for _ in range(20)}
    finally:
        log = stop(process, data_dir)
    assert statuses == {200}
    assert len(set(re.findall(r"lubmon\.app pid=(\d+) stopped", log))) == 2, log


def post_raw(port: int, body: bytes, *, chunked: bool) -> tuple[int, dict[str, object]]:
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        if chunked:
            connection.request("POST", "/healthz", body=iter([body[:1000], body[1000:]]), encode_chunked=True)
        else:
            connection.request("POST", "/healthz", body=body)
        response = connection.getresponse()
        return response.status, json.loads(response.read())
    finally:
        connection.close()


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_serve_enforces_the_body_limit_from_the_environment(data_dir: Path, free_port: int) -> None:
    process = start(data_dir, free_port, env_extra={"LUBMON_MAX_BODY_BYTES": "2048"})
    try:
        wait_until_serving(process, f"http://127.0.0.1:{free_port}")
        declared = post_raw(free_port, b"x" * 4096, chunked=False)
        streamed = post_raw(free_port, b"x" * 4096, chunked=True)
        small = post_raw(free_port, b"x" * 100, chunked=False)
    finally:
        stop(process, data_dir)
    assert (declared[0], declared[1]["type"]) == (413, "/problems/content-too-large")
    # The chunked body has no Content-Length; POST /healthz is 405, so the route never reads it, and
    # an unread body is not limited: the answer is the method problem, not a 413.
    assert (streamed[0], streamed[1]["type"]) == (405, "/problems/method-not-allowed")
    assert (small[0], small[1]["type"]) == (405, "/problems/method-not-allowed")


def test_serve_asks_one_math_thread_unless_told_otherwise(monkeypatch: pytest.MonkeyPatch) -> None:
    from service.cli.serve import MATH_THREAD_VARIABLES, one_math_thread

    for name in MATH_THREAD_VARIABLES:
        monkeypatch.setenv(name, "")  # recorded, so the teardown restores what was there before
        monkeypatch.delenv(name)
    monkeypatch.setenv("OMP_NUM_THREADS", "4")
    one_math_thread()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
    assert os.environ["MKL_NUM_THREADS"] == "1"
    assert os.environ["OMP_NUM_THREADS"] == "4"  # an operator's choice is kept


def test_serve_prepares_one_metrics_directory_for_several_workers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from service.cli.serve import prepare_multiprocess_metrics
    from service.settings import Settings

    monkeypatch.setenv("PROMETHEUS_MULTIPROC_DIR", "")  # recorded, so the teardown restores it
    monkeypatch.delenv("PROMETHEUS_MULTIPROC_DIR")
    assert prepare_multiprocess_metrics(Settings(data_dir=tmp_path, workers=1)) is None
    directory = tmp_path / "prometheus-multiproc"
    directory.mkdir()
    (directory / "counter_123.db").write_bytes(b"stale")
    (directory / "keep.txt").write_text("not ours")
    assert prepare_multiprocess_metrics(Settings(data_dir=tmp_path, workers=2)) == directory
    assert os.environ["PROMETHEUS_MULTIPROC_DIR"] == str(directory)
    assert sorted(p.name for p in directory.iterdir()) == ["keep.txt"]  # only prometheus-client's files go
    (directory / "gauge_livesum_77.db").write_bytes(b"stale")
    prepare_multiprocess_metrics(Settings(data_dir=tmp_path, workers=2))
    assert sorted(p.name for p in directory.iterdir()) == ["keep.txt"]


@pytest.mark.parametrize(
    ("layout", "message"),
    [
        ("data_dir", "is the data directory"),
        ("database_inside", "holds the SQLite database"),
        ("foreign_db", "holds other.db, which prometheus-client did not write"),
    ],
)
def test_a_metrics_directory_that_holds_other_files_is_refused_and_left_alone(
    layout: str, message: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Found by a review: PROMETHEUS_MULTIPROC_DIR set to the data directory made 'lubmon serve' delete
    the SQLite database (every *.db went), and the service then started on an empty one."""
    from service.cli.serve import MetricsDirectoryError, prepare_multiprocess_metrics
    from service.settings import Settings

    data = tmp_path / "var"
    metrics = {"data_dir": data, "database_inside": tmp_path / "shared", "foreign_db": tmp_path / "m"}[layout]
    metrics.mkdir(parents=True)
    data.mkdir(exist_ok=True)
    url = f"sqlite:///{metrics / 'lubmon.db'}" if layout == "database_inside" else ""
    (metrics / ("other.db" if layout == "foreign_db" else "lubmon.db")).write_bytes(b"precious")
    (metrics / "counter_1.db").write_bytes(b"stale")
    before = sorted(p.name for p in metrics.iterdir())
    monkeypatch.setenv("PROMETHEUS_MULTIPROC_DIR", str(metrics))
    with pytest.raises(MetricsDirectoryError, match=message):
        prepare_multiprocess_metrics(Settings(data_dir=data, database_url=url, workers=2))
    assert sorted(p.name for p in metrics.iterdir()) == before  # nothing deleted


@pytest.fixture
def serve_in_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """No LUBMON_ settings from the environment, for ``main(["serve", ...])`` called in this process;
    and since 'serve' writes its settings into the environment for the workers, those it writes are
    recorded, so the teardown removes them again."""
    for name in list(os.environ):
        if name.startswith("LUBMON_"):
            monkeypatch.delenv(name)
    for field in ("HOST", "PORT", "WORKERS", "LOG_LEVEL", "DATA_DIR", "DATABASE_URL", "MAX_CONNECTIONS"):
        monkeypatch.setenv(f"LUBMON_{field}", "")
        monkeypatch.delenv(f"LUBMON_{field}")


@pytest.mark.timeout(30)  # had the refusal failed, uvicorn would start serving and block here
def test_serve_refuses_a_metrics_directory_it_cannot_create(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    serve_in_process: None,
) -> None:
    """With several workers, a PROMETHEUS_MULTIPROC_DIR (or a data directory for its default) that
    cannot be made is a configuration error, exit 2 with one line; it was an OSError traceback, exit 1."""
    from service.cli import main

    monkeypatch.setenv("PROMETHEUS_MULTIPROC_DIR", "")
    (tmp_path / "afile").write_text("")
    cases = {
        str(tmp_path / "afile"): "exists and is not a directory; give the metrics a directory of their own",
        "/proc/lubmon-metrics": "cannot be created (No such file or directory: /proc/lubmon-metrics)",
    }
    for directory, why in cases.items():
        monkeypatch.setenv("PROMETHEUS_MULTIPROC_DIR", directory)
        assert main(["serve", "--workers", "2", "--port", "1"]) == 2
        assert capsys.readouterr().err == f"lubmon: PROMETHEUS_MULTIPROC_DIR={directory} {why}\n"
    monkeypatch.delenv("PROMETHEUS_MULTIPROC_DIR")
    monkeypatch.setenv("LUBMON_DATA_DIR", str(tmp_path / "afile"))
    assert main(["serve", "--workers", "2", "--port", "1"]) == 2
    directory = tmp_path / "afile" / "prometheus-multiproc"
    assert capsys.readouterr().err == (
        f"lubmon: PROMETHEUS_MULTIPROC_DIR={directory} cannot be created (Not a directory: {directory})\n"
    )


def test_serve_refuses_a_sqlite_file_that_is_not_a_database(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    serve_in_process: None,
) -> None:
    """A LUBMON_DATABASE_URL naming a text file or a directory started uvicorn, whose lifespan failed
    with two chained tracebacks ('file is not a database') and exit 1; it is a configuration error: exit
    2 and one line, with the file left as it was."""
    from service.cli import main

    monkeypatch.setenv("LUBMON_DATA_DIR", str(tmp_path))
    text = tmp_path / "notes.db"
    text.write_text("readings of 3 March\n")
    monkeypatch.setenv("LUBMON_DATABASE_URL", f"sqlite:///{text}")
    assert main(["serve", "--port", "1"]) == 2
    assert capsys.readouterr().err.startswith(f"lubmon: {text} is not a SQLite database")
    assert text.read_text() == "readings of 3 March\n"
    folder = tmp_path / "folder.db"
    folder.mkdir()
    monkeypatch.setenv("LUBMON_DATABASE_URL", f"sqlite:///{folder}")
    assert main(["serve", "--port", "1"]) == 2
    assert "is a directory" in capsys.readouterr().err


@pytest.mark.timeout(30)
def test_serve_refuses_a_sqlite_path_that_is_a_fifo_without_waiting_on_it(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    serve_in_process: None,
) -> None:
    """The header check opened a named pipe to read it, which waits for a writer: lubmon serve hung for
    ever without a line. It is refused like a directory."""
    from service.cli import main

    monkeypatch.setenv("LUBMON_DATA_DIR", str(tmp_path))
    fifo = tmp_path / "pipe.db"
    os.mkfifo(fifo)
    monkeypatch.setenv("LUBMON_DATABASE_URL", f"sqlite:///{fifo}")
    assert main(["serve", "--port", "1"]) == 2
    assert capsys.readouterr().err == (
        f"lubmon: the SQLite database {fifo} is not a regular file; LUBMON_DATABASE_URL must name a file\n"
    )


def test_serve_refuses_the_data_directory_as_metrics_directory_and_keeps_the_database(
    data_dir: Path, free_port: int
) -> None:
    process = start(
        data_dir, free_port, "--workers", "2", env_extra={"PROMETHEUS_MULTIPROC_DIR": str(data_dir)}
    )
    assert process.wait(timeout=60) == 2
    assert "is the data directory" in (data_dir.parent / "serve.log").read_text()
    assert migrate.status(f"sqlite:///{data_dir / 'lubmon.db'}").at_head  # the database is intact


@pytest.mark.slow
@pytest.mark.timeout(180)
@pytest.mark.parametrize("workers", ["1", "2"])
def test_serve_exits_1_when_its_workers_cannot_start(
    data_dir: Path, free_port: int, tmp_path: Path, workers: str
) -> None:
    """Found by a review: with 2 workers a start-up failure of every worker ended 'lubmon serve' with
    status 0 (a supervisor restarting on failure saw a clean stop), with 1 worker with uvicorn's 3."""
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(
        "import service.app\n\n\n"
        "def refuse(sessions):\n"
        "    raise RuntimeError('injected start-up failure')\n\n\n"
        "service.app.prepare_database = refuse\n"
    )
    path = os.pathsep.join(p for p in (str(hook), os.environ.get("PYTHONPATH", "")) if p)
    process = start(data_dir, free_port, "--workers", workers, env_extra={"PYTHONPATH": path})
    try:
        code = process.wait(timeout=120)
    finally:
        log = stop(process, data_dir)
    assert "injected start-up failure" in log
    assert code == 1, log


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("workers", ["1", "2"])
def test_serve_exits_1_and_names_the_address_when_the_port_is_taken(
    data_dir: Path, free_port: int, workers: str
) -> None:
    """Found by the operations review: with 2 workers a port already in use ended 'lubmon serve' with
    uvicorn's status 3 (documented: 0, 1 or 2) and a log line that named no address."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", free_port))
        taken.listen()
        process = start(data_dir, free_port, "--workers", workers)
        try:
            code = process.wait(timeout=90)
        finally:
            log = stop(process, data_dir)
    assert code == 1, log
    assert f"127.0.0.1:{free_port}" in log or f"('127.0.0.1', {free_port})" in log, log


def send_head(port: int, head: bytes, *, pause_s: float = 0.0) -> tuple[bytes, float]:
    """Send ``head`` (at once, or a byte every ``pause_s``); the server's answer and when it came [s]."""
    start = time.monotonic()
    answer = b""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        try:
            if pause_s:
                sock.settimeout(pause_s)
                for byte in head:
                    try:
                        answer = sock.recv(65536)
                    except TimeoutError:
                        sock.sendall(bytes([byte]))
                        continue
                    break
            else:
                # The server may close before all of it is sent: read what it answered.
                with contextlib.suppress(OSError):
                    sock.sendall(head)
            sock.settimeout(10)
            while chunk := sock.recv(65536):
                answer += chunk
        except OSError:
            pass  # reset by the server after its answer (which a reset may also have discarded)
    return answer, time.monotonic() - start


def refused_with(answer: bytes, status: int) -> bool:
    """Whether ``answer`` is the refusal ``status``, or nothing: a server closing with unread bytes
    resets the connection, and the reset may discard its answer before the client reads it."""
    return answer == b"" or answer.startswith(b"HTTP/1.1 %d " % status)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_serve_refuses_a_huge_or_slow_request_head(data_dir: Path, free_port: int) -> None:
    """uvicorn alone buffered a header of any size (400 MB grew the worker by 580 MB) and waited for a
    trickled one forever; lubmon serve refuses a head over 64 KiB (431) or slower than the body timeout."""
    process = start(data_dir, free_port, env_extra={"LUBMON_BODY_READ_TIMEOUT_S": "2"})
    try:
        wait_until_serving(process, f"http://127.0.0.1:{free_port}")
        start_line = b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        fine = start_line + b"X-Fine: " + b"a" * 30_000 + b"\r\nConnection: close\r\n\r\n"
        assert send_head(free_port, fine)[0].startswith(b"HTTP/1.1 200 ")
        huge = start_line + b"X-Huge: " + b"a" * (8 << 20) + b"\r\n\r\n"
        assert refused_with(send_head(free_port, huge)[0], 431)
        many = start_line + b"".join(b"X-%d: v\r\n" % i for i in range(20_000)) + b"\r\n"
        assert refused_with(send_head(free_port, many)[0], 431)
        answer, after_s = send_head(free_port, start_line + b"X-Slow: " + b"a" * 60, pause_s=0.5)
        assert answer.startswith(b"HTTP/1.1 408 "), answer
        assert after_s < 10
        # Pipelined requests whose heads add up to more than the limit are each within it.
        pipelined = b"".join(start_line + b"X-P: " + b"p" * 1000 + b"\r\n\r\n" for _ in range(150))
        answer, _ = send_head(free_port, pipelined + start_line + b"Connection: close\r\n\r\n")
        assert answer.count(b"HTTP/1.1 200 ") == 151, answer[:300]
        assert get(f"http://127.0.0.1:{free_port}/healthz")[0] == 200
    finally:
        stop(process, data_dir)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_request_answered_before_its_body_is_read_closes_its_connection(
    served: tuple[subprocess.Popen[str], str], free_port: int
) -> None:
    """A POST without a key gets its 401 before its body is read; the rest of the body was then read by
    uvicorn alone, and a client trickling it held the connection for ever (still open after 45 s). Now
    the answer says Connection: close and the server closes it."""
    with socket.create_connection(("127.0.0.1", free_port), timeout=5) as sock:
        sock.sendall(
            b"POST /v1/assets HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Authorization: Bearer not-a-key\r\nContent-Length: 1000000\r\n\r\n{"
        )
        answer = b""
        closed = False
        deadline = time.monotonic() + 10
        sock.settimeout(0.5)
        while time.monotonic() < deadline:
            try:
                chunk = sock.recv(65536)
            except TimeoutError:
                with contextlib.suppress(OSError):
                    sock.sendall(b" ")  # trickle the body
                continue
            except OSError:
                closed = True
                break
            if not chunk:
                closed = True
                break
            answer += chunk
    assert answer.startswith(b"HTTP/1.1 401 "), answer
    assert b"\r\nconnection: close\r\n" in answer.lower()
    assert closed
    # A request whose body was read keeps its connection.
    connection = http.client.HTTPConnection("127.0.0.1", free_port, timeout=5)
    try:
        for _ in range(2):
            connection.request(
                "POST",
                "/v1/assets",
                body=b'{"asset_id": "k", "name": "k"}',
                headers={"Content-Type": "application/json"},
            )
            response = connection.getresponse()
            response.read()
            assert response.status in (201, 409)
            assert response.getheader("connection") is None
    finally:
        connection.close()


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_serve_behind_a_proxy_prefix_names_it_in_the_api_reference_and_the_document(
    data_dir: Path, free_port: int
) -> None:
    """``LUBMON_ROOT_PATH`` is uvicorn's ``root_path``: behind a reverse proxy that serves lubmon under
    a prefix (and strips it), ``/docs`` names its files and ``/openapi.json`` under the prefix, and the
    document's server is the prefix, so that "Try it out" goes through the proxy too. Until 22 December
    2026 ``lubmon serve`` had no such setting (only uvicorn run by hand took ``--root-path``), so behind
    a prefix the reference's files were asked for at ``/docs/...`` outside it and the page was blank."""
    base = f"http://127.0.0.1:{free_port}"
    process = start(data_dir, free_port, env_extra={"LUBMON_ROOT_PATH": "/plant/lubmon/"})
    try:
        wait_until_serving(process, base)
        # As the proxy forwards them: the prefix stripped.
        with urllib.request.urlopen(base + "/docs", timeout=5) as response:
            page = response.read().decode()
        status, document = get(base + "/openapi.json")
        with urllib.request.urlopen(base + "/docs/start.js", timeout=5) as response:
            script_status = response.status
    finally:
        log = stop(process, data_dir)
    links = re.findall(r'(?:href|src|data-openapi-url)="([^"]+)"', page)
    assert len(links) == 5, page
    assert [link for link in links if not link.startswith("/plant/lubmon/")] == []
    assert 'data-openapi-url="/plant/lubmon/openapi.json"' in page
    assert (status, document["servers"]) == (200, [{"url": "/plant/lubmon"}])
    assert script_status == 200
    assert "ROOT_PATH" not in log  # read as a setting, not warned about as an unknown variable


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_serve_caps_the_connections_of_a_worker(data_dir: Path, free_port: int) -> None:
    """LUBMON_MAX_CONNECTIONS reaches the workers of lubmon serve (two here): with a cap of 2 per worker,
    5 idle connections leave at least one refused with the 503 problem, and once they are closed the
    service answers again; /metrics counts the refusals of both workers."""
    process = start(data_dir, free_port, "--workers", "2", env_extra={"LUBMON_MAX_CONNECTIONS": "2"})
    try:
        wait_until_serving(process, f"http://127.0.0.1:{free_port}")
        held = [socket.create_connection(("127.0.0.1", free_port), timeout=10) for _ in range(5)]
        answers = []
        for sock in held:
            sock.settimeout(3.0)  # a refused one is answered at once; a held one stays silent
            try:
                answers.append(sock.recv(65536))
            except TimeoutError:
                answers.append(b"")
        refused = [answer for answer in answers if answer.startswith(b"HTTP/1.1 503 ")]
        assert refused, answers
        assert b'"type":"/problems/too-many-connections"' in refused[0]
        assert b"retry-after: 1\r\n" in refused[0].lower()
        for sock in held:
            sock.close()
        deadline = time.monotonic() + 10
        while get(f"http://127.0.0.1:{free_port}/healthz")[0] != 200 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert get(f"http://127.0.0.1:{free_port}/healthz")[0] == 200
        with urllib.request.urlopen(f"http://127.0.0.1:{free_port}/metrics", timeout=5) as response:
            metrics = response.read().decode()
        [counted] = re.findall(r"^lubmon_http_connections_refused_total ([0-9.e+]+)$", metrics, re.M)
        assert float(counted) == len(refused), metrics[:300]  # both workers' counts, merged
    finally:
        log = stop(process, data_dir)
    assert "too-many-connections" in log
