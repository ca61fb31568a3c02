"""Every error is an RFC 9457 problem: the exact status and type for each kind, and no leaked internals."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import anyio
import pytest
from fastapi import Depends, FastAPI, Request
from fastapi.testclient import TestClient
from sqlalchemy.exc import IntegrityError, OperationalError

from models.exceptions import ModelInputError
from service.app import create_app
from service.db import repositories
from service.dependencies import ReadSessionDep, require_media_type
from service.errors import PROBLEM_MEDIA_TYPE, PROBLEM_TYPES
from service.schemas.base import ApiModel
from service.settings import Settings

LIMIT_BYTES = 4096
# Short so the slow-body test is quick (its client is far slower), but long enough that the other
# tests' bodies, streamed through the test client on a loaded machine, never reach it (0.3 s did).
BODY_TIMEOUT_S = 2.0


class Window(ApiModel):
    sample_rate_hz: float
    samples: list[float]


def add_test_routes(app: FastAPI) -> None:
    @app.post("/t/window")
    def window(body: Window) -> dict[str, float]:
        return {"total": sum(body.samples)}

    @app.post("/t/raw")
    async def raw(request: Request) -> dict[str, int]:
        size = 0
        async for chunk in request.stream():
            size += len(chunk)
        return {"bytes": size}

    @app.post("/t/json-only", dependencies=[Depends(require_media_type("application/json"))])
    async def json_only() -> dict[str, bool]:
        return {"ok": True}

    @app.get("/t/model-input")
    def model_input() -> None:
        raise ModelInputError("thickness_m must be positive, got -1e-09")

    @app.get("/t/db-down")
    def db_down() -> None:
        raise OperationalError("SELECT 1", {}, Exception("could not connect to secret-host.internal"))

    @app.get("/t/integrity")
    def integrity() -> None:
        raise IntegrityError("INSERT", {}, Exception("duplicate key value violates pk_secret"))

    @app.get("/t/boom")
    def boom() -> None:
        raise RuntimeError("secret internal state 0xDEADBEEF")

    @app.get("/t/assets/{asset_id}")
    def asset(asset_id: str, session: ReadSessionDep) -> dict[str, str]:
        return {"name": repositories.get_asset(session, asset_id=asset_id).name}


@pytest.fixture
def error_app(migrated_sqlite_url: str, tmp_path: Path) -> FastAPI:
    settings = Settings(
        database_url=migrated_sqlite_url,
        data_dir=tmp_path,
        max_body_bytes=LIMIT_BYTES,
        body_read_timeout_s=BODY_TIMEOUT_S,
        retry_after_s=7,
    )
    app = create_app(settings)
    add_test_routes(app)
    return app


@pytest.fixture
def api(error_app: FastAPI) -> Iterator[TestClient]:
    with TestClient(error_app, raise_server_exceptions=True) as client:
        yield client


def strict_json(text: str) -> Any:
    """Parse JSON refusing NaN/Infinity, which are not JSON (RFC 8259)."""

    def refuse(constant: str) -> None:
        raise ValueError(f"non-JSON constant {constant} in a response")

    return json.loads(text, parse_constant=refuse)


def assert_problem(response: Any, status: int, slug: str) -> dict[str, Any]:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM_MEDIA_TYPE
    body = strict_json(response.text)
    assert body["type"] == f"/problems/{slug}"
    assert body["status"] == status
    assert body["title"] == PROBLEM_TYPES[slug].title
    assert isinstance(body["detail"], str)
    assert body["detail"]
    assert body["instance"] == response.request.url.path
    assert body["request_id"] == response.headers["x-request-id"]
    return dict(body)


def test_unknown_route_is_404(api: TestClient) -> None:
    body = assert_problem(api.get("/no/such/thing"), 404, "not-found")
    assert body["detail"] == "no resource at /no/such/thing"


@pytest.mark.parametrize(
    ("path", "location"),
    [
        ("/v1/assets/", "/v1/assets"),
        ("/v1/assets/?limit=3", "/v1/assets?limit=3"),
        ("/v1/assets/pump%207/history/", "/v1/assets/pump%207/history"),
        ("/healthz/", "/healthz"),
    ],
)
def test_a_path_with_a_stray_slash_is_redirected_by_path_not_by_the_host_header(
    api: TestClient, path: str, location: str
) -> None:
    """Starlette's redirect named the URL absolutely from the Host header: 'Host: evil.example' got
    'Location: http://evil.example/v1/assets' (which a cache in front could serve to everyone). The
    redirect now names the path and query only; a path without a route either way is still a 404."""
    response = api.get(path, headers={"host": "evil.example"}, follow_redirects=False)
    assert (response.status_code, response.headers["location"]) == (307, location)
    assert_problem(api.get("/v1/nothing/", headers={"host": "evil.example"}), 404, "not-found")


@pytest.mark.parametrize("path", ["/v1/assets%2F", "/v1/assets/%2F", "/docs%2F", "/v1/assets/abc%2F"])
def test_an_escaped_trailing_slash_is_a_404_not_a_redirect_to_itself(api: TestClient, path: str) -> None:
    """/v1/assets%2F decodes to /v1/assets/, whose toggled path has a route; the redirect stripped '/'
    from the raw path, which ends in '%2F', and named the same URL again: 307 Location /v1/assets%2F
    for ever (a client following it loops)."""
    response = api.get(path, follow_redirects=False)
    assert_problem(response, 404, "not-found")


def test_a_stray_slash_redirect_keeps_the_proxy_prefix(app_settings: Settings) -> None:
    """Behind a proxy that serves lubmon under /lubmon (LUBMON_ROOT_PATH), the path keeps the prefix."""
    with TestClient(create_app(app_settings), root_path="/lubmon") as client:
        response = client.get("/lubmon/v1/assets/", follow_redirects=False)
    assert (response.status_code, response.headers["location"]) == (307, "/lubmon/v1/assets")


def test_wrong_method_is_405_with_allow(api: TestClient) -> None:
    response = api.delete("/healthz")
    assert_problem(response, 405, "method-not-allowed")
    assert response.headers["allow"] == "GET"


def test_declared_oversized_body_is_413_before_the_app_runs(api: TestClient) -> None:
    response = api.post("/t/raw", content=b"x" * (LIMIT_BYTES + 1))
    body = assert_problem(response, 413, "content-too-large")
    assert str(LIMIT_BYTES) in body["detail"]


def test_body_at_the_limit_is_accepted(api: TestClient) -> None:
    assert api.post("/t/raw", content=b"x" * LIMIT_BYTES).json() == {"bytes": LIMIT_BYTES}


def chunks(total: int, size: int = 1000) -> Iterator[bytes]:
    """A chunked body without Content-Length, so the limit must be enforced while reading."""
    sent = 0
    while sent < total:
        part = min(size, total - sent)
        sent += part
        yield b"1" * part


@pytest.mark.parametrize("path", ["/t/raw", "/t/window"])
def test_streamed_oversized_body_is_413(api: TestClient, path: str) -> None:
    response = api.post(path, content=chunks(LIMIT_BYTES + 500), headers={"content-type": "application/json"})
    assert "content-length" not in response.request.headers
    assert_problem(response, 413, "content-too-large")
    assert response.headers["connection"] == "close"  # the unread rest cannot carry a request


def test_wrong_content_type_is_415(api: TestClient) -> None:
    body = assert_problem(
        api.post("/t/json-only", content=b"a,b", headers={"content-type": "text/csv"}),
        415,
        "unsupported-media-type",
    )
    assert "'text/csv' is not accepted" in body["detail"]
    assert api.post("/t/json-only", json={}).status_code == 200


@pytest.mark.parametrize(
    ("raw", "bad_locations"),
    [
        ('{"sample_rate_hz": NaN, "samples": [1.0]}', [["body", "sample_rate_hz"]]),
        (
            '{"sample_rate_hz": 1000.0, "samples": [1.0, Infinity, -Infinity]}',
            [["body", "samples", 1], ["body", "samples", 2]],
        ),
        ('{"sample_rate_hz": NaN, "samples": [NaN]}', [["body", "sample_rate_hz"], ["body", "samples", 0]]),
    ],
)
def test_non_finite_numbers_are_422_not_500(
    api: TestClient, raw: str, bad_locations: list[list[Any]]
) -> None:
    """REFERENCE.md section 5: FastAPI's default handler echoed the NaN input and failed with a 500."""
    response = api.post("/t/window", content=raw, headers={"content-type": "application/json"})
    body = assert_problem(response, 422, "validation-error")
    assert [error["loc"] for error in body["errors"]] == bad_locations
    assert all(error["type"] == "finite_number" for error in body["errors"])
    assert all(set(error) == {"loc", "msg", "type"} for error in body["errors"])  # no input echoed


def test_schema_violations_list_every_location(api: TestClient) -> None:
    response = api.post("/t/window", json={"samples": ["a"], "extra": 1})
    body = assert_problem(response, 422, "validation-error")
    assert sorted(tuple(error["loc"]) for error in body["errors"]) == [
        ("body", "extra"),
        ("body", "sample_rate_hz"),
        ("body", "samples", 0),
    ]
    assert body["detail"].startswith("3 invalid value(s): ")


def test_malformed_json_is_422(api: TestClient) -> None:
    response = api.post(
        "/t/window", content=b'{"sample_rate_hz": 1', headers={"content-type": "application/json"}
    )
    body = assert_problem(response, 422, "validation-error")
    assert body["errors"][0]["type"] == "json_invalid"


def test_model_input_error_is_422(api: TestClient) -> None:
    body = assert_problem(api.get("/t/model-input"), 422, "model-input-error")
    assert body["detail"] == "thickness_m must be positive, got -1e-09"


def test_database_outage_is_503_with_retry_after_and_no_driver_text(api: TestClient) -> None:
    response = api.get("/t/db-down")
    body = assert_problem(response, 503, "database-unavailable")
    assert response.headers["retry-after"] == "7"
    assert "secret-host" not in response.text
    assert "nothing was stored" in body["detail"]


def test_other_database_errors_are_500(api: TestClient) -> None:
    response = api.get("/t/integrity")
    assert_problem(response, 500, "internal-error")
    assert "pk_secret" not in response.text


def test_unexpected_exception_is_a_logged_500_without_traceback(
    api: TestClient, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.ERROR, logger="lubmon.errors"):
        response = api.get("/t/boom")
    body = assert_problem(response, 500, "internal-error")
    assert "DEADBEEF" not in response.text
    assert "Traceback" not in response.text
    (record,) = [r for r in caplog.records if r.name == "lubmon.errors"]
    assert f"request_id={body['request_id']}" in record.getMessage()
    assert record.exc_info is not None
    assert "DEADBEEF" in str(record.exc_info[1])


def test_repository_errors_map_to_problems(api: TestClient) -> None:
    body = assert_problem(api.get("/t/assets/nope"), 404, "asset-not-found")
    assert body["detail"] == "no asset with id 'nope'"


def test_request_id_is_echoed_when_safe(api: TestClient) -> None:
    assert (
        api.get("/healthz", headers={"x-request-id": "gateway-42.a_b"}).headers["x-request-id"]
        == "gateway-42.a_b"
    )
    generated = api.get("/healthz", headers={"x-request-id": "no spaces allowed"}).headers["x-request-id"]
    assert generated != "no spaces allowed"
    assert len(generated) == 16


def test_one_access_log_line_per_request(api: TestClient, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="lubmon.access"):
        api.get("/healthz")
        api.get("/missing")
    lines = [r.getMessage() for r in caplog.records if r.name == "lubmon.access"]
    assert len(lines) == 2
    assert lines[0].startswith("request method=GET path=/healthz status=200 duration_ms=")
    assert lines[1].startswith("request method=GET path=/missing status=404 duration_ms=")


def test_slow_body_is_cut_off_with_408(error_app: FastAPI) -> None:
    """A client trickling its body is answered 408 once the body timeout has passed."""
    sent: list[dict[str, Any]] = []

    async def scenario() -> None:
        chunks_left = [b'{"sample_rate_hz": 1', b"000.0}"]

        async def receive() -> dict[str, Any]:
            if len(chunks_left) == 2:
                return {"type": "http.request", "body": chunks_left.pop(0), "more_body": True}
            await anyio.sleep(BODY_TIMEOUT_S * 20)  # the rest comes far too late
            return {"type": "http.request", "body": chunks_left.pop(0), "more_body": False}

        async def send(message: dict[str, Any]) -> None:
            sent.append(message)

        scope = {
            "type": "http",
            "asgi": {"version": "3.0"},
            "http_version": "1.1",
            "method": "POST",
            "scheme": "http",
            "path": "/t/raw",
            "raw_path": b"/t/raw",
            "query_string": b"",
            "root_path": "",
            "headers": [(b"content-type", b"application/json")],
            "client": ("127.0.0.1", 5000),
            "server": ("127.0.0.1", 8000),
            "state": {},
        }
        with anyio.fail_after(BODY_TIMEOUT_S * 10):  # the 408 must come long before the slow chunk
            await error_app(scope, receive, send)

    anyio.run(scenario)
    start = next(m for m in sent if m["type"] == "http.response.start")
    body = b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
    assert start["status"] == 408
    assert (b"connection", b"close") in start["headers"]  # the unread rest cannot carry a request
    assert strict_json(body.decode())["type"] == "/problems/request-timeout"


def test_every_problem_type_is_documented() -> None:
    operations = (Path(__file__).resolve().parents[2] / "docs" / "operations.md").read_text()
    missing = [problem.uri for problem in PROBLEM_TYPES.values() if f"`{problem.uri}`" not in operations]
    assert missing == []


def test_problem_types_are_served_at_their_uris(api: TestClient) -> None:
    listed = api.get("/problems").json()
    assert [entry["type"] for entry in listed] == [problem.uri for problem in PROBLEM_TYPES.values()]
    for problem in PROBLEM_TYPES.values():
        entry = api.get(problem.uri).json()
        assert (entry["status"], entry["title"]) == (problem.status, problem.title)


def test_openapi_documents_problem_responses(api: TestClient) -> None:
    schema = api.get("/openapi.json").json()
    assert "ProblemDetails" in schema["components"]["schemas"]
    assert "HTTPValidationError" not in schema["components"]["schemas"]
    for path, item in schema["paths"].items():
        for method, operation in item.items():
            responses = operation["responses"]
            assert PROBLEM_MEDIA_TYPE in responses["default"]["content"], (method, path)
            if "422" in responses:
                assert list(responses["422"]["content"]) == [PROBLEM_MEDIA_TYPE], (method, path)


def test_every_response_forbids_type_sniffing_once(client: TestClient) -> None:
    """JSON, problems, CSV, metrics, the docs and the web page's own files (which set it themselves):
    each answer carries ``X-Content-Type-Options: nosniff`` exactly once."""
    assert client.post("/v1/assets", json={"asset_id": "n1", "name": "n"}).status_code == 201
    answers = [
        client.get("/healthz"),
        client.get("/v1/assets"),
        client.get("/v1/assets/nope"),
        client.get("/v1/assets/n1/history", headers={"accept": "text/csv"}),
        client.get("/metrics"),
        client.get("/docs"),
        client.get("/docs/swagger-ui.css"),
        client.get("/ui/"),
        client.post("/v1/assets/n1/vibration", content=b"abc", headers={"content-type": "text/plain"}),
    ]
    for answer in answers:
        values = [v for k, v in answer.headers.multi_items() if k.lower() == "x-content-type-options"]
        assert values == ["nosniff"], (answer.request.url, answer.status_code, values)
