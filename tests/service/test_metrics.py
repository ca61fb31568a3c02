"""Metrics: names and labels, promtool's lint, no series for unknown assets, several workers counted
together, and a real Prometheus server scraping a running lubmon with a metrics key."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.db import repositories
from service.db.engine import create_engine
from service.db.session import session_factories
from service.metrics import Metrics
from service.security import generate_key
from service.settings import Settings

INDICATORS = {"oft_m": 9e-7, "wsr_m": 6e-7, "crf_hz": 3100.0, "crfa": 0.01}
EXPECTED_NAMES = {
    "lubmon_readings_ingested_total",
    "lubmon_readings_repeated_total",
    "lubmon_readings_rejected_total",
    "lubmon_events_total",
    "lubmon_assessments_total",
    "lubmon_assessments_recomputed_total",
    "lubmon_stage_transitions_total",
    "lubmon_reading_processing_seconds",
    "lubmon_http_request_duration_seconds",
    "lubmon_http_connections_refused_total",
    "lubmon_asset_stage_probability",
    "lubmon_asset_status",
    "lubmon_asset_oil_film_thickness_meters",
    "lubmon_asset_wear_surface_roughness_meters",
    "lubmon_asset_contact_resonance_frequency_hertz",
    "lubmon_asset_contact_resonance_amplitude",
    "lubmon_asset_last_reading_timestamp_seconds",
}


def sample(text: str, name: str, **labels: str) -> float | None:
    """The value of one series in an exposition, or None."""
    for line in text.splitlines():
        if line.startswith(name + "{") or line.startswith(name + " "):
            series, value = line.rsplit(" ", 1)
            found = dict(re.findall(r'(\w+)="([^"]*)"', series))
            if series.split("{")[0] == name and all(found.get(k) == v for k, v in labels.items()):
                return float(value)
    return None


def reading(k: int) -> dict[str, Any]:
    return {"reading_id": f"r{k}", "measured_at": f"2025-06-01T00:{k // 60:02d}:{k % 60:02d}Z", **INDICATORS}


def test_exposition_names_labels_and_promtool(client: TestClient, tmp_path: Path) -> None:
    client.post("/v1/assets", json={"asset_id": "p", "name": "p"})
    for k in range(5):
        client.post("/v1/assets/p/indicators", json=reading(k))
    client.post("/v1/assets/p/indicators", json=reading(1))  # a repeat
    client.post("/v1/assets/p/indicators", json={**reading(1), "crfa": 0.5})  # a conflict
    client.post("/v1/assets/nope/indicators", json=reading(9))  # an unknown asset
    client.post("/v1/assets/p/events", json={"occurred_at": "2025-06-01T00:00:00.5Z", "action": "oil_change"})
    response = client.get("/metrics")
    assert response.headers["content-type"].startswith("text/plain; version=0.0.4")
    text = response.text
    assert set(re.findall(r"^# TYPE (lubmon_\S+) ", text, flags=re.M)) == EXPECTED_NAMES
    assert sample(text, "lubmon_readings_ingested_total", kind="indicators") == 5
    assert sample(text, "lubmon_readings_repeated_total", kind="indicators") == 1
    assert (
        sample(text, "lubmon_readings_rejected_total", kind="indicators", reason="idempotency-conflict") == 1
    )
    assert sample(text, "lubmon_readings_rejected_total", kind="indicators", reason="asset-not-found") == 1
    assert sample(text, "lubmon_events_total", kind="maintenance") == 1
    assert sample(text, "lubmon_assessments_recomputed_total") == 4  # the late event after the first reading
    assert sample(text, "lubmon_assessments_total", status="warming_up", stage="none") == 3
    assert sample(text, "lubmon_asset_oil_film_thickness_meters", asset_id="p") == 9e-7
    assert (
        sample(text, "lubmon_asset_last_reading_timestamp_seconds", asset_id="p", kind="indicators")
        == 1748736004.0
    )
    total = sum(
        sample(text, "lubmon_asset_stage_probability", asset_id="p", stage=s) or 0
        for s in ("good_lubrication", "normal_wear", "severe_wear")
    )
    assert total == pytest.approx(1.0, abs=1e-12)  # probabilities of one assessment
    assert (
        sample(
            text,
            "lubmon_http_request_duration_seconds_count",
            route="/v1/assets/{asset_id}/indicators",
            status="201",
            method="POST",
        )
        == 5
    )
    # Ids of unknown assets never make a series, and routes are templates, not paths.
    assert "nope" not in text
    assert 'route="/v1/assets/p/' not in text
    lint = subprocess.run(
        ["promtool", "check", "metrics"], input=text, capture_output=True, text=True, timeout=60
    )
    assert lint.returncode == 0, lint.stdout + lint.stderr
    assert lint.stdout.strip() == ""  # not even a warning


def test_the_last_reading_time_of_a_kind_is_its_newest_reading_whatever_the_arrival_order(
    client: TestClient,
) -> None:
    def last(kind: str) -> float | None:
        return sample(
            client.get("/metrics").text,
            "lubmon_asset_last_reading_timestamp_seconds",
            asset_id="p",
            kind=kind,
        )

    def at(minute: int) -> str:
        return f"2025-06-01T00:{minute:02d}:00Z"

    def film(minute: int) -> None:
        body = {"measured_at": at(minute), "thickness_m": 1e-6}
        assert client.post("/v1/assets/p/film", json=body).status_code == 201

    def indicators(minute: int) -> None:
        body = {"measured_at": at(minute), **INDICATORS}
        assert client.post("/v1/assets/p/indicators", json=body).status_code == 201

    def epoch(minute: int) -> float:
        return 1748736000.0 + 60 * minute

    client.post("/v1/assets", json={"asset_id": "p", "name": "p"})
    film(0)
    indicators(30)
    film(20)  # before the timeline's head (late), but the newest film reading
    assert last("film") == epoch(20)
    film(10)  # late and older than the newest film reading: the time stays
    assert last("film") == epoch(20)
    film(50)
    film(40)  # after the head, not late, but older than the newest film reading
    assert last("film") == epoch(50)
    client.post("/v1/assets", json={"asset_id": "q", "name": "q"})
    client.post("/v1/assets/q/events", json={"occurred_at": at(30), "action": "other"})
    body = {"measured_at": at(20), **INDICATORS}
    assert client.post("/v1/assets/q/indicators", json=body).status_code == 201  # late, the first of its kind
    assert sample(
        client.get("/metrics").text,
        "lubmon_asset_last_reading_timestamp_seconds",
        asset_id="q",
        kind="indicators",
    ) == epoch(20)
    indicators(25)  # late for p as well, older than its newest indicators reading
    assert last("indicators") == epoch(30)


_RECORD_READING_TIME = """
import sys
from service.metrics import Metrics

metrics = Metrics(multiprocess_dir=sys.argv[1])
for timestamp in sys.argv[2:]:
    metrics.record_ingest(asset_id="p", kinds=["film"], repeats=[], new_records=[], latest=None,
                          previous_stage=None, recomputed=0, reading_times={"film": float(timestamp)},
                          seconds=0.001)
"""


def test_a_last_reading_time_never_goes_back_in_one_worker_or_across_workers(tmp_path: Path) -> None:
    """Two requests committed in one group record their newest reading times after the commit in no
    fixed order, so the later write may carry the older time: in one process it is ignored, and across
    worker processes the merge takes the largest (it took the most recent write)."""
    metrics = Metrics()
    times = {"before": 1748736000.0, "newest": 1748736600.0}

    def record(timestamp: float, into: Metrics = metrics) -> None:
        into.record_ingest(
            asset_id="p",
            kinds=["film"],
            repeats=[],
            new_records=[],
            latest=None,
            previous_stage=None,
            recomputed=0,
            reading_times={"film": timestamp},
            seconds=0.001,
        )

    def last(text: str) -> float | None:
        return sample(text, "lubmon_asset_last_reading_timestamp_seconds", asset_id="p", kind="film")

    record(times["newest"])
    record(times["before"])
    assert last(metrics.exposition().decode()) == times["newest"]
    record(times["newest"] + 60)
    assert last(metrics.exposition().decode()) == times["newest"] + 60

    shared = tmp_path / "multiproc"
    shared.mkdir()
    # Worker 1 writes the newest time, then worker 2 the older one.
    for order in ([times["newest"]], [times["before"]]):
        run = subprocess.run(
            [sys.executable, "-c", _RECORD_READING_TIME, str(shared), *map(str, order)],
            env={**os.environ, "PROMETHEUS_MULTIPROC_DIR": str(shared)},
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert run.returncode == 0, run.stderr
    assert len(list(shared.glob("gauge_max_*.db"))) == 2
    assert last(Metrics(multiprocess_dir=str(shared)).exposition().decode()) == times["newest"]


ASSET_SERIES = tuple(sorted(name for name in EXPECTED_NAMES if name.startswith("lubmon_asset_")))


def asset_lines(text: str, asset_id: str) -> list[str]:
    """The per-asset series lines of one asset in an exposition, sorted."""
    return sorted(
        line
        for line in text.splitlines()
        if line.startswith(ASSET_SERIES) and f'asset_id="{asset_id}"' in line
    )


def test_a_started_app_exports_the_stored_assets_before_any_request(
    client: TestClient, app_settings: Settings
) -> None:
    """After a restart every stored asset has its series again, with the time of its newest reading."""
    client.post("/v1/assets", json={"asset_id": "never-1", "name": "n"})
    client.post("/v1/assets", json={"asset_id": "p", "name": "p"})
    for k in (0, 3, 1):  # the last one is late: the gauge says 3, the newest
        assert client.post("/v1/assets/p/indicators", json=reading(k)).status_code == 201
    before = client.get("/metrics").text
    assert asset_lines(before, "never-1")
    with TestClient(create_app(app_settings)) as restarted:
        # The lifespan has run; nothing but the scrape reaches the new app.
        after = restarted.get("/metrics").text
    assert sample(after, "lubmon_asset_status", asset_id="never-1", status="ok") == 0
    assert sample(after, "lubmon_asset_last_reading_timestamp_seconds", asset_id="never-1") is None
    assert (
        sample(after, "lubmon_asset_last_reading_timestamp_seconds", asset_id="p", kind="indicators")
        == 1748736003.0
    )
    # The latest assessment's gauges are those the first app exported, and the same series.
    assert asset_lines(after, "p") == asset_lines(before, "p")
    assert asset_lines(after, "never-1") == asset_lines(before, "never-1")


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_two_workers_export_a_stored_asset_after_a_restart(
    migrated_sqlite_url: str, start_server: Callable[..., Any], free_port: int
) -> None:
    """The operator's check: an asset registered before a restart of 'lubmon serve --workers 2' that never
    reported still has its series after it, so LubmonAssetNeverReported sees it."""
    server = start_server(migrated_sqlite_url, free_port, workers=2)
    assert post_json(server.base + "/v1/assets", {"asset_id": "never-1", "name": "n"}) == 201
    assert sample(get_text(server.base + "/metrics"), "lubmon_asset_status", asset_id="never-1") == 0
    server.stop()
    server = start_server(migrated_sqlite_url, free_port, workers=2)
    for _ in range(6):  # whichever worker answers, the merged exposition has the series
        text = get_text(server.base + "/metrics")
        assert sample(text, "lubmon_asset_status", asset_id="never-1", status="ok") == 0, text


def get_text(url: str, headers: dict[str, str] | None = None) -> str:
    request = urllib.request.Request(url, headers=headers or {})
    with urllib.request.urlopen(request, timeout=10) as response:
        return str(response.read().decode())


def post_json(url: str, body: Any, headers: dict[str, str] | None = None) -> int:
    request = urllib.request.Request(
        url,
        data=json.dumps(body).encode(),
        method="POST",
        headers={"content-type": "application/json", **(headers or {})},
    )
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            return int(response.status)
    except urllib.error.HTTPError as error:
        return int(error.code)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_two_workers_report_every_request_in_every_scrape(
    migrated_sqlite_url: str, start_server: Callable[..., Any], free_port: int
) -> None:
    """REFERENCE.md section 5: without multiprocess mode each scrape saw one worker's share (273 or 727)."""
    server = start_server(migrated_sqlite_url, free_port, workers=2, env={"LUBMON_LOG_LEVEL": "info"})
    deadline = time.monotonic() + 60  # the second worker may start well after the first answers
    while len(set(re.findall(r"pid=(\d+) no API key exists", server.log.read_text()))) < 2:
        assert time.monotonic() < deadline, server.log.read_text()
        time.sleep(0.2)
    assert post_json(server.base + "/v1/assets", {"asset_id": "p", "name": "p"}) == 201
    for k in range(40):
        assert post_json(server.base + "/v1/assets/p/indicators", reading(k)) == 201
    seen = {
        sample(get_text(server.base + "/metrics"), "lubmon_readings_ingested_total", kind="indicators")
        for _ in range(12)
    }
    assert seen == {40.0}
    served = re.findall(
        r"pid=(\d+) request method=(?:GET|POST) path=/(?:metrics|v1/assets/p/indicators)",
        server.log.read_text(),
    )
    assert len(set(served)) == 2  # both workers answered: the merged counts are not one worker's luck


def free_tcp_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_a_real_prometheus_scrapes_lubmon_with_a_metrics_key(
    migrated_sqlite_url: str, start_server: Callable[..., Any], free_port: int, tmp_path: Path
) -> None:
    prometheus = shutil.which("prometheus")
    assert prometheus is not None, "prometheus is installed by scripts/install-system-deps.sh"
    keys = {scope: generate_key() for scope in ("admin", "metrics")}
    engine = create_engine(migrated_sqlite_url)
    with session_factories(engine).write() as session, session.begin():
        for scope, key in keys.items():
            repositories.add_api_key(
                session, key_id=key.key_id, name=scope, scopes=[scope], key_sha256=key.key_sha256
            )
    engine.dispose()
    server = start_server(migrated_sqlite_url, free_port)
    admin = {"authorization": f"Bearer {keys['admin'].key}"}
    assert post_json(server.base + "/v1/assets", {"asset_id": "p", "name": "p"}, admin) == 201
    for k in range(7):
        assert post_json(server.base + "/v1/assets/p/indicators", reading(k), admin) == 201

    port = free_tcp_port()
    config = tmp_path / "prometheus.yml"
    config.write_text(
        "global:\n  scrape_interval: 1s\n  evaluation_interval: 1s\n"
        "scrape_configs:\n  - job_name: lubmon\n    metrics_path: /metrics\n"
        f"    authorization:\n      type: Bearer\n      credentials: {keys['metrics'].key}\n"
        f"    static_configs:\n      - targets: ['127.0.0.1:{free_port}']\n"
    )
    log = (tmp_path / "prometheus.log").open("w")
    process = subprocess.Popen(
        [
            prometheus,
            f"--config.file={config}",
            f"--storage.tsdb.path={tmp_path / 'tsdb'}",
            f"--web.listen-address=127.0.0.1:{port}",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    api = f"http://127.0.0.1:{port}/api/v1"
    try:
        deadline = time.monotonic() + 90
        value = health = None
        while time.monotonic() < deadline and value is None:
            time.sleep(1.0)
            try:
                targets = json.loads(get_text(api + "/targets"))["data"]["activeTargets"]
                health = targets[0]["health"] if targets else None
                query = urllib.parse.quote('lubmon_readings_ingested_total{kind="indicators"}')
                result = json.loads(get_text(f"{api}/query?query={query}"))["data"]["result"]
                value = float(result[0]["value"][1]) if result else None
            except (OSError, KeyError, IndexError, ValueError):
                continue
        assert health == "up", (tmp_path / "prometheus.log").read_text()[-2000:]
        assert value == 7.0
        assert targets[0]["lastError"] == ""
    finally:
        process.terminate()
        process.wait(timeout=30)
        log.close()


def test_every_metric_is_documented() -> None:
    operations = (Path(__file__).resolve().parents[2] / "docs" / "operations.md").read_text()
    assert [name for name in sorted(EXPECTED_NAMES) if f"`{name}`" not in operations] == []
