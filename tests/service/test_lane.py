"""The vibration lane (service.api.lane) answers as FastAPI's own routing does.

The same requests go to two apps on two copies of one migrated database, one with the lane and one
without it (``create_app(..., vibration_lane=False)``, which is FastAPI's routing, dependency solving and
exception middleware: the independent implementation here). For every request the two must give the
same status, the same headers (compared as a sorted list) and the same body byte for byte once the
server's clock is masked (when an asset or reading was stored, the limit for future timestamps). Each
request carries its own ``X-Request-ID``, so even the ids in problem bodies are the same. The two apps'
log records must match too (durations masked), and afterwards their metrics must hold the same samples
(rejections by kind and reason, request counts by route label, ingest counts, assessments), the latency
sums aside. The lane must have answered every vibration POST that reached it, so the comparison is not
FastAPI against itself.

The cases cover the happy path, the repeat and conflict paths, the route's refusals (query string,
Content-Type, body, asset, time, keys and scopes, body limits before and during the read), a bug (500)
and a database outage (503) inside the pipeline, and the requests the lane leaves to FastAPI (other
methods, a trailing slash, other paths). A body that arrives too slowly (408) is not among them: it
needs a client that stalls, and the limit that answers it sits outside the lane.

SQLite only: the lane is the HTTP layer, and every database-facing behaviour behind it is exercised on
both engines by the other service tests, which all go through the lane.
"""

from __future__ import annotations

import logging
import re
import shutil
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy.exc import OperationalError

from service.api.lane import VibrationLane
from service.app import create_app
from service.db import repositories
from service.db.engine import create_engine
from service.db.session import session_factories
from service.db.tables import utc_now
from service.errors import REQUEST_ID_SCOPE_KEY
from service.metrics import Metrics
from service.pipeline import Pipeline
from service.security import generate_key
from service.settings import Settings

RATE = 25600
BUG, OUTAGE = "raises-a-bug", "database-down"  # reading ids the patched pipeline fails on
LIMIT_BYTES = 150_000  # a float32 window of 25,600 samples (100 KiB) fits, a float64 one (200 KiB) not


@dataclass(frozen=True)
class Call:
    name: str
    method: str
    path: str
    key: str | None = "ingest"
    params: dict[str, Any] = field(default_factory=dict)
    content: bytes | None = None
    json: Any = None
    content_type: str | None = None
    stream: bool = False  # send the content chunked, without a Content-Length


def window(seed: int, dtype: str = "<f4") -> bytes:
    rng = np.random.default_rng(seed)
    t = np.arange(RATE) / RATE
    samples = np.sin(2 * np.pi * 3300.0 * t) * (1.0 + 0.1 * rng.standard_normal(RATE))
    return samples.astype(dtype).tobytes()


PATH = "/v1/assets/a/vibration"
OCTET = "application/octet-stream"


def raw(
    name: str,
    measured_at: str,
    body: bytes,
    *,
    path: str = PATH,
    key: str | None = "ingest",
    content_type: str | None = OCTET,
    stream: bool = False,
    **params: Any,
) -> Call:
    """A binary window posted with its query string (``params`` add to or override it)."""
    query = {"sample_rate_hz": RATE, "dtype": "float32", "measured_at": measured_at, **params}
    return Call(name, "POST", path, key, query, body, None, content_type, stream)


def calls() -> list[Call]:
    nan = np.frombuffer(window(9), dtype="<f4").copy()
    nan[77] = np.nan
    as_json = {
        "measured_at": "2025-06-01T00:00:20Z",
        "sample_rate_hz": RATE,
        # 16,384 samples (the least the settings take) of 3 decimals: the JSON stays within the body limit
        "samples": np.round(np.frombuffer(window(5), dtype="<f4")[:16384].astype(float), 3).tolist(),
    }
    t0, t1, t2 = "2025-06-01T00:00:30Z", "2025-06-01T00:00:50Z", "2025-06-01T00:01:00Z"
    film = {"measured_at": "2025-06-01T00:00:00Z", "thickness_m": 9e-7}
    return [
        Call("create asset", "POST", "/v1/assets", key="admin", json={"asset_id": "a", "name": "a"}),
        Call("film", "POST", "/v1/assets/a/film", json=film),
        raw("new window", "2025-06-01T00:00:10Z", window(1), reading_id="w1"),
        raw("exact repeat", "2025-06-01T00:00:10Z", window(1), reading_id="w1"),
        raw("conflict", "2025-06-01T00:00:10Z", window(2), reading_id="w1"),
        raw("no reading id", "2025-06-01T00:00:11Z", window(3), speed_m_s=2.5, load_n=900),
        raw(
            "content type with parameters",
            "2025-06-01T00:00:12Z",
            window(4),
            content_type="Application/Octet-Stream; q=1",
        ),
        Call("json window", "POST", PATH, json=as_json),
        Call("json with a query string", "POST", PATH, params={"dtype": "float32"}, json=as_json),
        raw("missing sample rate", t0, window(6), sample_rate_hz=None),
        raw("bad query", t0, window(6), sample_rate_hz="nan", dtype="int16"),
        raw("timestamp without zone", "2025-06-01T00:00:30", window(6)),
        raw("NaN sample", t0, nan.tobytes()),
        raw("odd byte count", t0, window(6)[:-3]),
        raw("empty body", t0, b""),
        raw("in the future", "2999-01-01T00:00:00Z", window(6)),
        raw("too late", "2025-05-01T00:00:00Z", window(6)),
        raw("unknown asset", t0, window(6), path="/v1/assets/nobody/vibration"),
        raw("encoded asset id", t0, window(6), path="/v1/assets/a%20b/vibration"),
        raw("wrong content type", t0, window(6), content_type="text/plain"),
        raw("no content type", t0, window(6), content_type=None),
        raw("declared body over the limit", t0, window(6, "<f8"), dtype="float64"),
        raw("streamed body over the limit", t0, window(6, "<f8"), dtype="float64", stream=True),
        raw("streamed body within the limit", "2025-06-01T00:00:40Z", window(7), stream=True),
        raw("no key", t1, window(8), key=None),
        raw("read scope", t1, window(8), key="read"),
        raw("revoked key", t1, window(8), key="revoked"),
        raw("basic scheme", t1, window(8), key="basic"),
        raw("admin scope", t1, window(8), key="admin"),
        raw("a bug in the pipeline", t2, window(8), reading_id=BUG),
        raw("the database is down", t2, window(8), reading_id=OUTAGE),
        Call("GET on the route", "GET", PATH, key="admin"),
        Call("PUT on the route", "PUT", PATH, content=window(8), content_type=OCTET),
        raw("trailing slash", t2, window(8), path=PATH + "/"),
        raw("longer path", t2, window(8), path=PATH + "/x"),
        Call("history", "GET", "/v1/assets/a/history", key="read"),
        Call("spectrum", "GET", "/v1/assets/a/spectrum", key="read"),
    ]


def add_key(url: str, key_id: str, key_sha256: str, scopes: list[str], *, revoked: bool = False) -> None:
    engine = create_engine(url)
    try:
        with session_factories(engine).write() as session, session.begin():
            row = repositories.add_api_key(
                session, key_id=key_id, name="test", scopes=scopes, key_sha256=key_sha256
            )
            if revoked:
                row.revoked_at = utc_now()
    finally:
        engine.dispose()


@pytest.fixture
def twin_apps(_migrated_sqlite_template: Path, tmp_path: Path) -> tuple[dict[str, str], list[Any]]:
    """Two apps, lane on and off, on two copies of one database holding the same keys."""
    keys: dict[str, str] = {}
    rows = []
    for name, scopes, revoked in (
        ("ingest", ["ingest"], False),
        ("read", ["read"], False),
        ("admin", ["admin"], False),
        ("revoked", ["ingest"], True),
    ):
        new = generate_key()
        keys[name] = new.key
        rows.append((new.key_id, new.key_sha256, scopes, revoked))
    apps = []
    for lane in (True, False):
        path = tmp_path / f"lane-{lane}" / "lubmon.db"
        path.parent.mkdir()
        shutil.copyfile(_migrated_sqlite_template, path)
        url = f"sqlite:///{path}"
        for key_id, key_sha256, scopes, revoked in rows:
            add_key(url, key_id, key_sha256, scopes, revoked=revoked)
        settings = Settings(database_url=url, data_dir=path.parent / "data", max_body_bytes=LIMIT_BYTES)
        apps.append(create_app(settings, metrics=Metrics(multiprocess_dir=""), vibration_lane=lane))
    return keys, apps


@pytest.fixture
def failing_pipeline(monkeypatch: pytest.MonkeyPatch) -> None:
    """The pipeline of both apps raises a bug for reading id BUG and an outage for OUTAGE."""
    ingest = Pipeline.ingest_readings

    def failing(self: Pipeline, asset_id: str, items: Any, **kwargs: Any) -> Any:
        ids = {item.reading_id for item in items}
        if BUG in ids:
            raise RuntimeError("a bug in the pipeline")
        if OUTAGE in ids:
            raise OperationalError("SELECT 1", None, sqlite3.OperationalError("unable to open database file"))
        return ingest(self, asset_id, items, **kwargs)

    monkeypatch.setattr(Pipeline, "ingest_readings", failing)


@pytest.fixture
def lane_answered(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The request ids of the requests the lane's endpoint answered."""
    answered: list[str] = []
    endpoint = VibrationLane._endpoint

    async def recording(self: VibrationLane, scope: Any, receive: Any, send: Any) -> None:
        answered.append(scope[REQUEST_ID_SCOPE_KEY])
        await endpoint(self, scope, receive, send)

    monkeypatch.setattr(VibrationLane, "_endpoint", recording)
    return answered


_DURATION = re.compile(r"duration_ms=[0-9.]+")
_DATABASE_DIR = re.compile(r"lane-(True|False)")


def log_lines(records: list[logging.LogRecord]) -> list[tuple[str, str, str]]:
    """lubmon's log records as (logger, level, message), durations and the databases' paths masked."""
    return [
        (r.name, r.levelname, _DATABASE_DIR.sub("lane-*", _DURATION.sub("duration_ms=<t>", r.getMessage())))
        for r in records
        if r.name.startswith("lubmon")
    ]


def chunks(data: bytes) -> Iterator[bytes]:
    for start in range(0, len(data), 16384):
        yield data[start : start + 16384]


def send(
    client: TestClient, call: Call, keys: dict[str, str], request_id: str
) -> tuple[int, list[Any], bytes]:
    headers = {"x-request-id": request_id}
    if call.key == "basic":
        headers["authorization"] = f"Basic {keys['ingest']}"
    elif call.key is not None:
        headers["authorization"] = f"Bearer {keys[call.key]}"
    if call.content_type is not None:
        headers["content-type"] = call.content_type
    content: Any = call.content
    if call.stream and content is not None:
        content = chunks(content)
    response = client.request(
        call.method,
        call.path,
        params={name: value for name, value in call.params.items() if value is not None},
        content=content,
        json=call.json,
        headers=headers,
        follow_redirects=False,
    )
    return (
        response.status_code,
        sorted(response.headers.multi_items()),
        _SERVER_TIME.sub(b"<now>", response.content),
    )


# The server's clock appears in answers (when an asset or reading was stored, the limit for future
# timestamps); it differs between the two apps by the time between their runs, and nothing else may.
_SERVER_TIME = re.compile(rb'(?<=(?:ted|ved)_at":")[^"]+|(?<=clock \()[^)]+')


_SAMPLE = re.compile(r"^(?P<name>[a-zA-Z_:][a-zA-Z0-9_:]*)(?P<labels>\{.*\})? (?P<value>\S+)$")


def samples(exposition: str) -> dict[str, str]:
    """The samples of a Prometheus exposition, latency sums and buckets left out (they are timings)."""
    found = {}
    for line in exposition.splitlines():
        match = _SAMPLE.match(line)
        if match is None or line.startswith("#"):
            continue
        name = match["name"]
        if "seconds" in name and not name.endswith("_count"):
            continue
        found[name + (match["labels"] or "")] = match["value"]
    return found


@pytest.mark.usefixtures("failing_pipeline")
def test_the_lane_answers_byte_for_byte_as_fastapi_routing_does(
    twin_apps: tuple[dict[str, str], list[Any]],
    lane_answered: list[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    keys, (with_lane, without_lane) = twin_apps
    answers: dict[bool, list[tuple[int, list[Any], bytes]]] = {True: [], False: []}
    metrics = {}
    logs = {}
    through_lane = {}
    for lane, app in ((True, with_lane), (False, without_lane)):
        caplog.clear()
        lane_answered.clear()
        with caplog.at_level(logging.INFO), TestClient(app) as client:
            for number, call in enumerate(calls()):
                answers[lane].append(send(client, call, keys, f"case-{number}"))
            metrics[lane] = samples(
                client.get(
                    "/metrics", headers={"authorization": f"Bearer {keys['admin']}", "x-request-id": "scrape"}
                ).text
            )
        logs[lane] = log_lines(caplog.records)
        through_lane[lane] = set(lane_answered)

    table = calls()
    differing = [
        (call.name, a[0], b[0])
        for call, a, b in zip(table, answers[True], answers[False], strict=True)
        if a != b
    ]
    assert differing == []
    statuses = {call.name: answer[0] for call, answer in zip(table, answers[True], strict=True)}
    # The cases reach what they are meant to: the lane's success, repeat and refusal paths, and FastAPI's.
    expected = {
        "new window": 201,
        "exact repeat": 200,
        "json window": 201,
        "conflict": 409,
        "unknown asset": 404,
        "no key": 401,
        "read scope": 403,
        "wrong content type": 415,
        "declared body over the limit": 413,
        "streamed body over the limit": 413,
        "NaN sample": 422,
        "GET on the route": 405,
        "streamed body within the limit": 201,
        "admin scope": 201,
        "a bug in the pipeline": 500,
        "the database is down": 503,
    }
    assert {name: statuses[name] for name in expected} == expected

    # Every POST on the route's path went through the lane (but the one whose declared length the body
    # limit refused before any app ran), and nothing else did; without the lane, nothing did.
    names = {f"case-{number}": call.name for number, call in enumerate(table)}
    lane_cases = {
        call.name
        for call in table
        if call.method == "POST"
        and re.fullmatch(r"/v1/assets/[^/]+/vibration", call.path)
        and call.name != "declared body over the limit"
    }
    assert {names[request_id] for request_id in through_lane[True]} == lane_cases
    assert through_lane[False] == set()

    assert logs[True] == logs[False]
    assert any("unhandled error request_id=case-" in message for _, _, message in logs[True])
    assert any("database unavailable" in message for _, _, message in logs[True])

    assert metrics[True] == metrics[False]
    rejected = {k: v for k, v in metrics[True].items() if k.startswith("lubmon_readings_rejected_total")}
    assert float(rejected['lubmon_readings_rejected_total{kind="vibration",reason="unauthorized"}']) == 3
    route = 'route="/v1/assets/{asset_id}/vibration"'
    counts = [
        k for k in metrics[True] if k.startswith("lubmon_http_request_duration_seconds_count") and route in k
    ]
    assert counts, "requests through the lane are labelled with the route template"


@pytest.mark.parametrize("reason", ["dependency override", "OpenTelemetry"])
def test_the_lane_steps_aside_where_fastapi_would_do_more(reason: str, tmp_path: Path) -> None:
    """With a dependency override, or FastAPI's telemetry on for the request, FastAPI answers the route."""
    import asyncio

    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'x.db'}", data_dir=tmp_path))
    passed_on: list[str] = []

    async def downstream(scope: Any, receive: Any, send: Any) -> None:
        passed_on.append(scope["path"])

    lane = VibrationLane(downstream, fastapi_app=app)
    scope: dict[str, Any] = {
        "type": "http",
        "method": "POST",
        "path": "/v1/assets/a/vibration",
        "root_path": "",
        "headers": [],
        "query_string": b"",
    }
    if reason == "dependency override":
        app.dependency_overrides[lane._require_ingest] = lambda: None
    else:
        scope["fastapi.telemetry"] = object()

    async def nothing() -> dict[str, Any]:
        return {"type": "http.disconnect"}

    async def ignore(message: Any) -> None:
        return None

    asyncio.run(lane(scope, nothing, ignore))
    assert passed_on == ["/v1/assets/a/vibration"]


def test_the_lane_refuses_to_start_when_the_route_has_other_dependencies(tmp_path: Path) -> None:
    from fastapi import Depends

    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'x.db'}", data_dir=tmp_path))
    app.router.dependencies.append(Depends(lambda: None))

    async def downstream(scope: Any, receive: Any, send: Any) -> None:
        return None

    with pytest.raises(RuntimeError, match=re.escape("update service/api/lane.py")):
        VibrationLane(downstream, fastapi_app=app)
