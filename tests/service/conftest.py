"""Fixtures for the service tests: an API client with helpers, synthetic sensor data, table dumps.

``api`` wraps the ``client`` fixture (an app on SQLite and on PostgreSQL, see tests/conftest.py) with
one helper per endpoint. ``dump_tables`` reads every table of the app's database in primary-key order,
so a test can prove that a rejected request changed nothing stored.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from httpx import Response
from scipy.signal import iirpeak, lfilter

from service.db.engine import create_engine
from service.db.tables import Base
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
    """A running 'lubmon serve' process."""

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
                self.process.kill()
                self.process.wait()
        return self.log.read_text()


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
    """Factory ``start_server(database_url, port, workers=1, env={})`` of real servers, stopped at the end."""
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
        with log.open("w") as out:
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
            )
        server = Server(process=process, base=f"http://127.0.0.1:{port}", log=log)
        servers.append(server)
        _wait_until_serving(server)
        return server

    yield start
    for server in servers:
        server.stop()
