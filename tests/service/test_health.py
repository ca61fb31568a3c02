"""/healthz and /readyz: 503 while the database is unreachable or not migrated, then 200, no restart."""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy.engine import make_url

from service.app import create_app
from service.db import migrate
from service.dependencies import ReadSessionDep
from service.metrics import Metrics
from service.settings import Settings

PROBLEM = "application/problem+json"


def assert_unready(response: object, slug: str) -> str:
    assert response.status_code == 503, response.text  # type: ignore[attr-defined]
    assert response.headers["content-type"] == PROBLEM  # type: ignore[attr-defined]
    assert response.headers["retry-after"] == "5"  # type: ignore[attr-defined]
    body = response.json()  # type: ignore[attr-defined]
    assert body["type"] == f"/problems/{slug}"
    return str(body["detail"])


def test_healthz_and_readyz_on_a_migrated_database(client: TestClient, migrated_database_url: str) -> None:
    assert client.get("/healthz").json() == {"status": "alive"}
    ready = client.get("/readyz")
    assert ready.status_code == 200
    assert ready.json() == {
        "status": "ready",
        "database": make_url(migrated_database_url).get_backend_name(),
        "revision": migrate.head_revisions()[0],
    }


def test_head_is_answered_wherever_get_is(client: TestClient) -> None:
    """RFC 9110 section 9.3.2 (found by a review: every GET resource answered HEAD with 405): the same
    status and headers as GET, Content-Length included, and no body; a path without GET still 405."""
    for path in ("/healthz", "/readyz", "/v1/assets", "/ui/", "/openapi.json", "/v1/assets/nope"):
        got, head = client.get(path), client.head(path)
        assert (head.status_code, head.content) == (got.status_code, b""), path
        assert head.headers["content-type"] == got.headers["content-type"], path
        assert head.headers["content-length"] == got.headers["content-length"] == str(len(got.content)), path
    refused = client.head("/v1/assets/p/vibration")
    assert (refused.status_code, refused.headers["allow"], refused.content) == (405, "POST", b"")


def test_readyz_turns_ready_once_migrated_without_restart(database_url: str, tmp_path: Path) -> None:
    app = create_app(Settings(database_url=database_url, data_dir=tmp_path))
    with TestClient(app) as client:
        detail = assert_unready(client.get("/readyz"), "database-not-migrated")
        assert detail == (
            f"the database is at no revision (empty database), head is {migrate.head_revisions()[0]}; "
            "run 'lubmon db upgrade'"
        )
        assert client.get("/healthz").status_code == 200  # alive all the same

        migrate.upgrade(database_url)
        assert client.get("/readyz").status_code == 200

        migrate.downgrade(database_url, "base")
        assert_unready(client.get("/readyz"), "database-not-migrated")


def test_readyz_on_a_missing_sqlite_directory_then_created(tmp_path: Path) -> None:
    """A fresh install's data directory does not exist until 'lubmon db upgrade' makes it: the database
    is not migrated yet, as docs/operations.md says, rather than unreachable (which waiting would end)."""
    path = tmp_path / "not-yet" / "lubmon.db"
    app = create_app(Settings(database_url=f"sqlite:///{path}", data_dir=tmp_path))
    with TestClient(app) as client:
        detail = assert_unready(client.get("/readyz"), "database-not-migrated")
        assert detail.endswith("run 'lubmon db upgrade'")
        assert not path.parent.exists()  # asking created nothing
        migrate.upgrade(f"sqlite:///{path}")  # creates the directory and the schema
        assert client.get("/readyz").status_code == 200


def test_readyz_on_a_schema_newer_than_this_lubmon(
    migrated_sqlite_url: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """'lubmon db upgrade' cannot help with a revision this lubmon has no script for: say what can."""
    engine = sa.create_engine(migrated_sqlite_url)
    with engine.begin() as connection:
        connection.execute(sa.text("UPDATE alembic_version SET version_num = '0099'"))
    engine.dispose()
    head = migrate.head_revisions()[0]
    expected = (
        f"at 0099, a newer revision than this lubmon knows (its head is {head}): upgrade lubmon to a "
        f"version that knows 0099, or downgrade the database to {head} with that newer version "
        f"('lubmon db downgrade {head}')"
    )
    app = create_app(Settings(database_url=migrated_sqlite_url, data_dir=tmp_path))
    with caplog.at_level("INFO", logger="lubmon.app"), TestClient(app) as client:
        detail = assert_unready(client.get("/readyz"), "database-not-migrated")
    assert detail == f"the database is {expected}"
    assert "run 'lubmon db upgrade'" not in detail
    (started,) = [
        record.getMessage() for record in caplog.records if "started version" in record.getMessage()
    ]
    assert started.endswith(f"schema: {expected}")


@pytest.mark.postgres
def test_the_start_up_line_says_why_a_postgresql_database_cannot_be_used(
    postgres_server: Any, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A database name that does not exist (a typo in LUBMON_DATABASE_URL) is fixed in the settings, not
    by waiting: the start-up line names the server's reason. It said only "unreachable for now
    (OperationalError)", and the reason showed first with the first request that was not /readyz."""
    name = f"{postgres_server.prefix}never_created"
    url = postgres_server.url_of(name)
    app = create_app(Settings(database_url=url, data_dir=tmp_path))
    with caplog.at_level("INFO", logger="lubmon.app"), TestClient(app) as client:
        assert_unready(client.get("/readyz"), "database-unavailable")
    (started,) = [
        record.getMessage() for record in caplog.records if "started version" in record.getMessage()
    ]
    assert started.endswith(
        f"schema: unreachable for now (OperationalError: connection failed: connection to server at "
        f'"{make_url(url).host}", port {make_url(url).port or 5432} failed: FATAL:  database "{name}" '
        "does not exist); /readyz says 503"
    )


def add_count_route(app: FastAPI) -> None:
    @app.get("/t/count")
    def count(session: ReadSessionDep) -> dict[str, int]:
        return {"assets": session.execute(sa.text("SELECT count(*) FROM assets")).scalar_one()}


@pytest.mark.postgres
def test_postgresql_outage_through_a_cut_proxy_and_recovery(
    migrated_postgresql_url: str, tcp_proxy: Callable[[str, int], object], tmp_path: Path
) -> None:
    url = make_url(migrated_postgresql_url)
    proxy = tcp_proxy(url.host or "127.0.0.1", url.port or 5432)
    proxied = url.set(host="127.0.0.1", port=proxy.port).render_as_string(hide_password=False)  # type: ignore[attr-defined]
    app = create_app(Settings(database_url=proxied, data_dir=tmp_path))
    add_count_route(app)
    with TestClient(app) as client:
        assert client.get("/readyz").status_code == 200
        assert client.get("/t/count").json() == {"assets": 0}  # a pooled connection now exists

        proxy.cut()  # type: ignore[attr-defined]
        detail = assert_unready(client.get("/readyz"), "database-unavailable")
        assert detail == "the database cannot be reached (OperationalError)"
        outage = client.get("/t/count")
        assert outage.status_code == 503
        assert outage.json()["type"] == "/problems/database-unavailable"
        assert outage.headers["retry-after"] == "5"
        assert client.get("/healthz").status_code == 200

        proxy.restore()  # type: ignore[attr-defined]
        assert client.get("/readyz").status_code == 200
        assert client.get("/t/count").json() == {"assets": 0}


def test_readyz_on_a_closed_port_is_503(free_port: int, tmp_path: Path) -> None:
    app = create_app(
        Settings(database_url=f"postgresql+psycopg://postgres@127.0.0.1:{free_port}/x", data_dir=tmp_path)
    )
    with TestClient(app) as client:
        assert_unready(client.get("/readyz"), "database-unavailable")


@pytest.fixture
def silent_server() -> Iterator[int]:
    """A TCP server that accepts connections and never says a word (a hung database host)."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(16)
    accepted: list[socket.socket] = []

    def accept() -> None:
        while True:
            try:
                accepted.append(listener.accept()[0])
            except OSError:
                return

    threading.Thread(target=accept, daemon=True).start()
    yield int(listener.getsockname()[1])
    listener.close()
    for sock in accepted:
        sock.close()


@pytest.mark.timeout(60)  # without the connect timeout, readyz would hang here until this fires
def test_readyz_gives_up_on_a_hung_host_after_the_connect_timeout(silent_server: int, tmp_path: Path) -> None:
    settings = Settings(
        database_url=f"postgresql+psycopg://postgres@127.0.0.1:{silent_server}/x",
        data_dir=tmp_path,
        db_connect_timeout_s=2,
    )
    with TestClient(create_app(settings)) as client:
        assert_unready(client.get("/readyz"), "database-unavailable")


@pytest.mark.parametrize("revision", ["0001", None])
def test_requests_on_a_database_behind_the_head_are_503_not_migrated_not_500(
    database_url: str, tmp_path: Path, revision: str | None
) -> None:
    """Found by the operations review: with the schema behind (0001, or never migrated) every API
    request answered 500 internal-error ("a fault in lubmon: report the request_id") while /readyz
    said database-not-migrated; the user guide promises that problem for it."""
    url = database_url
    if revision is not None:
        migrate.upgrade(url, revision)
    with TestClient(create_app(Settings(database_url=url, data_dir=tmp_path, retry_after_s=7))) as client:
        for answer in (
            client.get("/v1/assets"),
            client.post(
                "/v1/assets/p/indicators", json={"measured_at": "2025-06-01T00:00:00Z", "oft_m": 1e-6}
            ),
        ):
            assert answer.status_code == 503, answer.text
            assert answer.json()["type"] == "/problems/database-not-migrated"
            assert answer.headers["retry-after"] == "7"
            assert "run 'lubmon db upgrade'" in answer.json()["detail"]


@pytest.mark.parametrize("revision", ["0001", None])
def test_a_reading_refused_as_not_migrated_is_counted_under_that_problem_type(
    database_url: str, tmp_path: Path, revision: str | None
) -> None:
    """Found by the integrator review: the 503 said database-not-migrated, but
    lubmon_readings_rejected_total counted it under the exception's class, database-unavailable on
    SQLite and internal-error on PostgreSQL, so an alert on rejected readings named the wrong cause.
    Both ways in are counted: the vibration lane and a FastAPI route (indicators)."""
    url = database_url
    if revision is not None:
        migrate.upgrade(url, revision)
    metrics = Metrics()
    with TestClient(create_app(Settings(database_url=url, data_dir=tmp_path), metrics=metrics)) as client:
        answers = {
            "indicators": client.post(
                "/v1/assets/p/indicators", json={"measured_at": "2025-06-01T00:00:00Z", "oft_m": 1e-6}
            ),
            "vibration": client.post(
                "/v1/assets/p/vibration",
                json={"measured_at": "2025-06-01T00:00:00Z", "sample_rate_hz": 25600.0, "samples": [0.1] * 8},
            ),
        }
    for answer in answers.values():
        assert answer.status_code == 503, answer.text
        assert answer.json()["type"] == "/problems/database-not-migrated"
    rejected = {
        line.rsplit(" ", 1)[0]: float(line.rsplit(" ", 1)[1])
        for line in metrics.exposition().decode().splitlines()
        if line.startswith("lubmon_readings_rejected_total{")
    }
    series = 'lubmon_readings_rejected_total{{kind="{}",reason="database-not-migrated"}}'
    assert rejected == {series.format(kind): 1.0 for kind in answers}
