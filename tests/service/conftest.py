"""Fixtures for the service tests: an API client with helpers, synthetic sensor data, table dumps.

``api`` wraps the ``client`` fixture (an app on SQLite and on PostgreSQL, see tests/conftest.py) with
one helper per endpoint. ``dump_tables`` reads every table of the app's database in primary-key order,
so a test can prove that a rejected request changed nothing stored.
"""

from __future__ import annotations

import contextlib
import http.client
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from httpx import Response
from scipy.signal import iirpeak, lfilter

from service.app import create_app
from service.db.engine import create_engine
from service.db.tables import Assessment, Asset, AssetState, Base, Reading
from service.settings import Settings

BASE_TIME = datetime(2025, 6, 1, tzinfo=UTC)
SAMPLE_RATE_HZ = 25_600.0
WINDOW_SAMPLES = 25_600


def at(seconds: float) -> str:
    """RFC 3339 text of BASE_TIME + seconds."""
    return (BASE_TIME + timedelta(seconds=seconds)).isoformat().replace("+00:00", "Z")


def resonance_window(
    rng: np.random.Generator, *, f0_hz: float = 3200.0, q: float = 30.0, n: int = WINDOW_SAMPLES
) -> np.ndarray[Any, np.dtype[np.float64]]:
    """White noise through a second-order resonator at ``f0_hz`` plus a little broadband noise [m/s^2]."""
    b, a = iirpeak(f0_hz, q, SAMPLE_RATE_HZ)
    return np.asarray(lfilter(b, a, rng.standard_normal(n)) + 0.05 * rng.standard_normal(n), dtype=np.float64)


@dataclass
class Api:
    """The test client with one helper per endpoint; every helper returns the raw response.

    :meth:`problem` checks that a response is a given problem and returns its body.
    """

    client: TestClient
    headers: dict[str, str]

    def create_asset(self, asset_id: str = "pump-1", **fields: Any) -> Response:
        body = {"asset_id": asset_id, "name": fields.pop("name", asset_id), **fields}
        return self.client.post("/v1/assets", json=body, headers=self.headers)

    def film(self, asset_id: str, body: Any) -> Response:
        return self.client.post(f"/v1/assets/{asset_id}/film", json=body, headers=self.headers)

    def roughness(self, asset_id: str, body: Any) -> Response:
        return self.client.post(f"/v1/assets/{asset_id}/roughness", json=body, headers=self.headers)

    def indicators(self, asset_id: str, body: Any) -> Response:
        return self.client.post(f"/v1/assets/{asset_id}/indicators", json=body, headers=self.headers)

    def event(self, asset_id: str, body: Any) -> Response:
        return self.client.post(f"/v1/assets/{asset_id}/events", json=body, headers=self.headers)

    def window(
        self,
        asset_id: str,
        samples: np.ndarray[Any, Any],
        measured_at: str,
        *,
        dtype: str = "float32",
        reading_id: str | None = None,
        **params: Any,
    ) -> Response:
        query = {"sample_rate_hz": SAMPLE_RATE_HZ, "dtype": dtype, "measured_at": measured_at, **params}
        if reading_id is not None:
            query["reading_id"] = reading_id
        data = np.asarray(samples, dtype="<f4" if dtype == "float32" else "<f8").tobytes()
        return self.client.post(
            f"/v1/assets/{asset_id}/vibration",
            params=query,
            content=data,
            headers={**self.headers, "content-type": "application/octet-stream"},
        )

    def window_json(self, asset_id: str, body: Any) -> Response:
        return self.client.post(f"/v1/assets/{asset_id}/vibration", json=body, headers=self.headers)

    def history(self, asset_id: str, **params: Any) -> Response:
        return self.client.get(f"/v1/assets/{asset_id}/history", params=params, headers=self.headers)

    def all_history(self, asset_id: str, page: int = 100) -> list[dict[str, Any]]:
        items: list[dict[str, Any]] = []
        cursor = None
        while True:
            params: dict[str, Any] = {"limit": page}
            if cursor:
                params["cursor"] = cursor
            body = self.history(asset_id, **params).json()
            items += body["items"]
            cursor = body["next_cursor"]
            if cursor is None:
                return items

    def get(self, path: str, **kwargs: Any) -> Response:
        return self.client.get(path, headers={**self.headers, **kwargs.pop("headers", {})}, **kwargs)

    @staticmethod
    def problem(response: Response, status: int, slug: str) -> dict[str, Any]:
        """The body of ``response``, which must have ``status`` and the problem type ``slug``."""
        assert response.status_code == status, response.text
        body = response.json()
        assert body["type"] == f"/problems/{slug}", body
        return dict(body)


@pytest.fixture
def api(client: TestClient) -> Api:
    """Helpers over the app's test client (open mode: no API key exists)."""
    return Api(client=client, headers={})


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator, so every run of a test sees the same data."""
    return np.random.default_rng(20260301)


def dump_database(url: str) -> dict[str, list[tuple[Any, ...]]]:
    """Every row of every lubmon table, in primary-key order."""
    engine = create_engine(url)
    try:
        with engine.connect() as connection:
            dump = {}
            for table in Base.metadata.sorted_tables:
                order = list(table.primary_key.columns)
                rows = connection.execute(sa.select(table).order_by(*order)).all()
                dump[table.name] = [tuple(row) for row in rows]
            return dump
    finally:
        engine.dispose()


@pytest.fixture
def make_window(rng: np.random.Generator) -> Callable[..., np.ndarray[Any, np.dtype[np.float64]]]:
    """Factory of accelerometer windows with one resonance (``resonance_window`` with the test's rng)."""
    return lambda **kwargs: resonance_window(rng, **kwargs)


@pytest.fixture
def dump_tables(app_settings: Settings) -> Callable[[], dict[str, list[tuple[Any, ...]]]]:
    """A function returning the full content of the app's database."""
    return lambda: dump_database(app_settings.database_url)


@pytest.fixture
def profile(rng: np.random.Generator) -> Callable[[float], list[float]]:
    """A random Gaussian profile of 4000 points 1 um apart with a given RMS [m] (as a JSON list)."""
    from models.surfaces import gaussian_profile

    def make(rq_m: float) -> list[float]:
        return [float(v) for v in gaussian_profile(4000, 1e-6, rq_m, 2e-5, rng)]

    return make


@dataclass
class Server:
    """A running 'lubmon serve' process, leading a process group of its own (uvicorn and its workers)."""

    process: subprocess.Popen[str]
    base: str
    log: Path

    def stop(self) -> str:
        """SIGTERM, as a service manager does; returns the log."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.kill()
        self._kill_group()  # workers a killed supervisor left behind
        return self.log.read_text()

    def kill(self) -> None:
        """SIGKILL the whole process group at once, as a crash or the kernel's OOM killer would."""
        self._kill_group()
        self.process.wait()

    def _kill_group(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signal.SIGKILL)

    def post(self, path: str, body: Any) -> tuple[int, Any]:
        """POST ``body`` as JSON; the status and the JSON answer (problems included)."""
        request = urllib.request.Request(
            self.base + path,
            data=json.dumps(body).encode(),
            method="POST",
            headers={"content-type": "application/json"},
        )
        try:
            with urllib.request.urlopen(request, timeout=30) as response:
                return response.status, json.loads(response.read())
        except urllib.error.HTTPError as error:
            return error.code, json.loads(error.read())

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Wait until ``/readyz`` answers 200 (the database is reachable and migrated)."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                with urllib.request.urlopen(self.base + "/readyz", timeout=5) as response:
                    if response.status == 200:
                        return
            except OSError:
                pass
            if self.process.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"lubmon serve is not ready:\n{self.log.read_text()[-4000:]}")
            time.sleep(0.05)


def _wait_until_serving(server: Server, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if server.process.poll() is not None:
            raise AssertionError(
                f"lubmon serve exited with {server.process.returncode}:\n{server.log.read_text()}"
            )
        try:
            with urllib.request.urlopen(server.base + "/healthz", timeout=2):
                return
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"lubmon serve did not answer within {timeout_s} s:\n{server.log.read_text()}")


@pytest.fixture
def start_server(tmp_path: Path) -> Iterator[Callable[..., Server]]:
    """Factory ``start_server(database_url, port, workers=1, env={})`` of real servers, stopped at the end.

    Each server leads a process group of its own, so :meth:`Server.kill` reaches its workers too. A server
    started again on the same port appends to the same log.
    """
    servers: list[Server] = []

    def start(database_url: str, port: int, *, workers: int = 1, env: dict[str, str] | None = None) -> Server:
        log = tmp_path / f"serve-{port}.log"
        environment = {k: v for k, v in os.environ.items() if not k.startswith(("LUBMON_", "PROMETHEUS_"))}
        environment.update(
            LUBMON_DATABASE_URL=database_url,
            LUBMON_DATA_DIR=str(tmp_path / f"data-{port}"),
            LUBMON_LOG_LEVEL="warning",
        )
        environment.update(env or {})
        with log.open("a") as out:
            process = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "service.cli",
                    "serve",
                    "--port",
                    str(port),
                    "--workers",
                    str(workers),
                ],
                cwd=tmp_path,
                env=environment,
                stdout=out,
                stderr=subprocess.STDOUT,
                text=True,
                start_new_session=True,
            )
        server = Server(process=process, base=f"http://127.0.0.1:{port}", log=log)
        servers.append(server)
        _wait_until_serving(server)
        return server

    yield start
    for server in servers:
        server.stop()


# --- reliability: the stored timelines are consistent, and equal to a clean replay -----------------


def audit_timelines(url: str) -> dict[str, dict[str, int]]:
    """Assert that a database's timelines are consistent; the counts of each asset.

    Checked on any engine, with queries rather than trusting the constraints: no two rows share a
    unique key (so no reading is stored twice under one (asset, reading_id)), every foreign key points
    at a row, every asset has its state row, and each asset's assessments are numbered 1..N without
    gaps in timeline order, with N the state's ``last_sequence`` and exactly one assessment per
    observation reading (vibration or indicators). On SQLite also ``PRAGMA integrity_check`` and
    ``PRAGMA foreign_key_check``.
    """
    engine = create_engine(url)
    try:
        with engine.connect() as connection:
            if engine.dialect.name == "sqlite":
                assert connection.exec_driver_sql("PRAGMA integrity_check").scalars().all() == ["ok"]
                assert connection.exec_driver_sql("PRAGMA foreign_key_check").all() == []
            for table in Base.metadata.sorted_tables:
                unique_keys = [
                    list(c.columns) for c in table.constraints if isinstance(c, sa.UniqueConstraint)
                ]
                unique_keys += [list(index.columns) for index in table.indexes if index.unique]
                for key in unique_keys:
                    repeated = connection.execute(
                        sa.select(*key, sa.func.count()).group_by(*key).having(sa.func.count() > 1)
                    ).all()
                    assert repeated == [], f"{table.name}: {[c.name for c in key]} repeated"
                for foreign_key in table.foreign_keys:
                    child, parent = foreign_key.parent, foreign_key.column
                    orphans = connection.execute(
                        sa.select(sa.func.count())
                        .select_from(table)
                        .where(child.is_not(None), ~sa.exists().where(parent == child))
                    ).scalar_one()
                    assert orphans == 0, f"{table.name}.{child.name}: {orphans} rows point at nothing"
            assets = connection.execute(sa.select(Asset.asset_id).order_by(Asset.asset_id)).scalars().all()
            states = dict(connection.execute(sa.select(AssetState.asset_id, AssetState.last_sequence)).all())
            assert sorted(states) == list(assets)
            counts = {}
            for asset_id in assets:
                sequences = (
                    connection.execute(
                        sa.select(Assessment.sequence)
                        .where(Assessment.asset_id == asset_id)
                        .order_by(Assessment.measured_at, Assessment.order_key)
                    )
                    .scalars()
                    .all()
                )
                assert sequences == list(range(1, len(sequences) + 1)), f"{asset_id}: {sequences}"
                assert states[asset_id] == len(sequences)
                observations = set(
                    connection.execute(
                        sa.select(Reading.id).where(
                            Reading.asset_id == asset_id, Reading.kind.in_(("vibration", "indicators"))
                        )
                    ).scalars()
                )
                assessed = connection.execute(
                    sa.select(Assessment.reading_pk).where(Assessment.asset_id == asset_id)
                ).scalars()
                assert sorted(assessed) == sorted(observations), (
                    f"{asset_id}: an observation without its assessment"
                )
                readings = connection.execute(
                    sa.select(sa.func.count()).where(Reading.asset_id == asset_id)
                ).scalar_one()
                counts[asset_id] = {"readings": readings, "assessments": len(sequences)}
            return counts
    finally:
        engine.dispose()


@pytest.fixture
def audit_database() -> Callable[[str], dict[str, dict[str, int]]]:
    """:func:`audit_timelines`: assert a database is consistent, return each asset's counts."""
    return audit_timelines


def stored_answers_of(url: str) -> dict[tuple[str, str], dict[str, Any]]:
    """Every stored reading's first answer (the body a repeat gets), by (asset_id, reading_id)."""
    engine = create_engine(url)
    try:
        with engine.connect() as connection:
            rows = connection.execute(sa.select(Reading.asset_id, Reading.reading_id, Reading.response))
            return {(row.asset_id, row.reading_id): dict(row.response) for row in rows}
    finally:
        engine.dispose()


@pytest.fixture
def stored_answers() -> Callable[[str], dict[tuple[str, str], dict[str, Any]]]:
    """:func:`stored_answers_of`: every stored reading's first answer, by (asset_id, reading_id)."""
    return stored_answers_of


def _without_arrival(value: Any) -> Any:
    """``value`` without its ``received_at`` fields, the only ones a replay changes."""
    if isinstance(value, dict):
        return {k: _without_arrival(v) for k, v in value.items() if k != "received_at"}
    if isinstance(value, list):
        return [_without_arrival(v) for v in value]
    return value


def timeline_snapshot(url: str, asset_ids: Iterable[str], data_dir: Path) -> dict[str, dict[str, Any]]:
    """What lubmon says and keeps about each asset: the whole history, the stage, the spectrum (through an
    app on the database) and the classifier's state row, without arrival times."""
    snapshot: dict[str, dict[str, Any]] = {}
    engine = create_engine(url)
    try:
        with TestClient(create_app(Settings(database_url=url, data_dir=data_dir))) as client:
            api = Api(client=client, headers={})
            for asset_id in asset_ids:
                spectrum = api.get(f"/v1/assets/{asset_id}/spectrum")
                with engine.connect() as connection:
                    state = connection.execute(
                        sa.select(
                            AssetState.state,
                            AssetState.last_sequence,
                            AssetState.head_measured_at,
                            AssetState.head_order_key,
                            AssetState.current_stage,
                        ).where(AssetState.asset_id == asset_id)
                    ).one()
                snapshot[asset_id] = {
                    "history": _without_arrival(api.all_history(asset_id)),
                    "stage": _without_arrival(api.get(f"/v1/assets/{asset_id}/stage").json()),
                    "spectrum": spectrum.json() if spectrum.status_code == 200 else spectrum.status_code,
                    "state": tuple(state),
                }
    finally:
        engine.dispose()
    return snapshot


Post = tuple[str, bytes, str]
"""An ingest request as a client sends it: path (with any query), body, Content-Type."""


@dataclass
class Gateway:
    """A plant gateway in front of a real server: it retries each request until it gets a 2xx.

    A connection error or a 5xx is retried after ``pause_s`` (a real gateway would wait Retry-After; the
    tests probe more often); a 4xx fails the test. What went wrong meanwhile is counted: connections
    refused (the server is down or starting), requests cut off (sent but never answered) and every 5xx
    with its Retry-After and problem type. :meth:`run` posts requests until they run out, keeping a
    failure in ``failure``, for a thread.
    """

    base: str
    pause_s: float = 0.05
    sent: dict[tuple[str, str], Post] = field(default_factory=dict)
    acknowledged: dict[tuple[str, str], tuple[int, Any]] = field(default_factory=dict)
    refused: int = 0
    cut_off: int = 0
    server_errors: list[tuple[int, str | None, str | None]] = field(default_factory=list)
    failure: str | None = None

    def run(self, requests: Iterable[tuple[tuple[str, str], Post]]) -> None:
        """Post each ((asset_id, reading_id), request) until it is acknowledged."""
        try:
            for key, post in requests:
                self.post_until_acknowledged(key, post)
        except BaseException as exc:
            self.failure = f"{type(exc).__name__}: {exc}"

    def post_until_acknowledged(
        self, key: tuple[str, str], post: Post, timeout_s: float = 120.0
    ) -> tuple[int, Any]:
        path, body, content_type = post
        self.sent[key] = post
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            request = urllib.request.Request(
                self.base + path, data=body, method="POST", headers={"content-type": content_type}
            )
            try:
                with urllib.request.urlopen(request, timeout=30) as response:
                    self.acknowledged[key] = (response.status, json.loads(response.read()))
                    return self.acknowledged[key]
            except urllib.error.HTTPError as error:
                answer = error.read()
                if error.code < 500:
                    raise AssertionError(f"{path}: {error.code} {answer!r}") from None
                problem_type = json.loads(answer).get("type") if answer.startswith(b"{") else None
                self.server_errors.append((error.code, error.headers.get("retry-after"), problem_type))
            except urllib.error.URLError as error:
                if isinstance(error.reason, ConnectionRefusedError):
                    self.refused += 1
                else:
                    self.cut_off += 1  # reset while sending
            except (OSError, http.client.HTTPException):
                self.cut_off += 1  # reset, or closed without an answer
            time.sleep(self.pause_s)
        raise AssertionError(f"{path} was not acknowledged within {timeout_s:g} s")


@pytest.fixture
def make_gateway() -> Callable[..., Gateway]:
    """Factory ``make_gateway(base, pause_s=0.05)`` of :class:`Gateway` clients."""
    return Gateway


@pytest.fixture
def snapshot_database(tmp_path: Path) -> Callable[[str, Iterable[str]], dict[str, dict[str, Any]]]:
    """:func:`timeline_snapshot` of a database, by URL and asset ids."""
    return lambda url, asset_ids: timeline_snapshot(url, asset_ids, tmp_path / "snapshot-data")


@pytest.fixture
def replay_in_order(
    _migrated_sqlite_template: Path, tmp_path: Path
) -> Callable[[dict[str, dict[str, Any]], Sequence[Post]], dict[str, dict[str, Any]]]:
    """Factory ``replay_in_order(assets, posts)``: a clean replay on a fresh database.

    Creates ``assets`` (asset id -> creation body) on a new SQLite database, sends ``posts`` in the
    order given (each must be stored, 201) through a TestClient, and returns :func:`timeline_snapshot`.
    """

    def replay(assets: dict[str, dict[str, Any]], posts: Sequence[Post]) -> dict[str, dict[str, Any]]:
        path = tmp_path / "replay" / "lubmon.db"
        path.parent.mkdir(exist_ok=False)
        shutil.copyfile(_migrated_sqlite_template, path)
        url = f"sqlite:///{path}"
        with TestClient(create_app(Settings(database_url=url, data_dir=path.parent))) as client:
            for body in assets.values():
                assert client.post("/v1/assets", json=body).status_code == 201
            for target, body, content_type in posts:
                response = client.post(target, content=body, headers={"content-type": content_type})
                assert response.status_code == 201, response.text
        return timeline_snapshot(url, assets, path.parent)

    return replay


def differences(left: Any, right: Any, path: str = "") -> list[str]:
    """Where two JSON-like values differ, as ``path: left != right`` lines (empty if equal)."""
    if isinstance(left, dict) and isinstance(right, dict):
        found = [f"{path}.{k}: only on one side" for k in sorted(set(left) ^ set(right), key=str)]
        for key in sorted(set(left) & set(right), key=str):
            found += differences(left[key], right[key], f"{path}.{key}")
        return found
    if isinstance(left, list | tuple) and isinstance(right, list | tuple) and len(left) == len(right):
        return [
            d
            for i, (a, b) in enumerate(zip(left, right, strict=True))
            for d in differences(a, b, f"{path}[{i}]")
        ]
    return [] if left == right else [f"{path}: {left!r} != {right!r}"]


@pytest.fixture
def json_differences() -> Callable[[Any, Any], list[str]]:
    """:func:`differences`, for an assertion message that says where two snapshots differ."""
    return differences
