"""Crash safety: SIGKILL the real server again and again while clients ingest; nothing acknowledged is lost.

Two client threads, one asset each, post a sequence of readings to a real ``lubmon serve`` process
(SQLite file, and PostgreSQL): film thicknesses, roughness profiles, binary float32 vibration windows and
indicator readings, every one with a ``reading_id``, some of them a little late (so recomputation is
among the work a kill interrupts). A client retries each reading on a connection error or a 5xx until it
gets a 2xx, as a plant gateway does. Meanwhile the test kills the server's whole process group with
SIGKILL after a random delay (seeded), starts it again on the same port and waits for ``/readyz``,
``KILLS`` times. The kills land anywhere: between requests, while a request's features are computed,
inside the group-commit transaction, between the commit and the answer (the retry is then answered 200
with the stored original).

Afterwards, on the database the crashes left:

* every reading that got a 2xx is stored exactly once, and nothing else is (no reading the client never
  sent); every acknowledgement is the answer stored with its reading;
* the database is consistent (``audit_database``: SQLite's ``integrity_check`` and ``foreign_key_check``;
  on both engines no repeated unique key, no dangling foreign key, a gap-free 1..N sequence per asset
  with one assessment per observation);
* the history, the stage, the spectrum and the classifier's state row equal those of a clean replay of
  the stored readings, posted in time order to a fresh database. The comparison is exact: both runs do the
  same floating-point operations in the same order on the same inputs, and stored floats (SQLite REAL,
  PostgreSQL double precision, JSON through orjson) round-trip exactly.

Bounded: ``KILLS`` restarts plus about 7 s of ingest between kills and a few seconds of replay. A restart
is the server's start-up, mostly imports: 2.5 s on a quiet two-core machine (about 60-70 s per engine
in all), four times that when the machine is loaded (measured 200-250 s per engine at a load average
of 8). The timeout is a safety net for such a machine.
"""

from __future__ import annotations

import functools
import json
import random
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from models.surfaces import gaussian_profile

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

KILLS = 20
SEED = 20261213
ASSETS = ("crash-a", "crash-b")
READING_INTERVAL_S = 60
PROFILE_POINTS = 1000
WINDOW_SAMPLES = 16_384  # the least the default vibration settings take at 25.6 kHz
SAMPLE_RATE_HZ = 25_600.0
START_S = 1_748_736_000  # 2025-06-01T00:00:00Z
AFTER_LAST_KILL = 10  # readings each client posts after the last restart, so the final server is exercised


def measured_at(k: int) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(START_S + READING_INTERVAL_S * k))


Post = tuple[str, bytes, str]  # path, body, Content-Type, as the fixtures take it


def reading(asset_id: str, k: int) -> Post:
    """Reading ``k`` of an asset as (path, body, Content-Type); the same for the same arguments.

    Every tenth is a film thickness, every 25th a roughness profile, every tenth (offset 5) a binary
    window; the rest are indicator readings drifting through the calibration's ranges.
    """
    rng = np.random.default_rng([SEED, k, ASSETS.index(asset_id)])
    base = f"/v1/assets/{asset_id}"
    reading_id = f"{asset_id}-{k:05d}"
    x = (k % 300) / 300.0
    if k % 10 == 0:
        body: dict[str, Any] = {"thickness_m": 1.4e-6 - 8e-7 * x + 1e-8 * rng.standard_normal()}
        return _json(f"{base}/film", reading_id, k, body)
    if k % 25 == 1:
        heights = gaussian_profile(PROFILE_POINTS, 1e-6, 5e-7 + 3e-6 * x, 2e-5, rng)
        return _json(f"{base}/roughness", reading_id, k, {"spacing_m": 1e-6, "heights_m": heights.tolist()})
    if k % 10 == 5:
        t = np.arange(WINDOW_SAMPLES) / SAMPLE_RATE_HZ
        samples = np.sin(2 * np.pi * (3000.0 + 300.0 * x) * t) + 0.3 * rng.standard_normal(WINDOW_SAMPLES)
        query = f"sample_rate_hz={SAMPLE_RATE_HZ:g}&dtype=float32&measured_at={measured_at(k)}"
        path = f"{base}/vibration?{query}&reading_id={reading_id}"
        return path, samples.astype("<f4").tobytes(), "application/octet-stream"
    body = {
        "oft_m": 1.4e-6 - 8e-7 * x,
        "wsr_m": 5e-7 + 3.5e-6 * x,
        "crf_hz": 3040.0 + 260.0 * x + rng.standard_normal(),
        "crfa": 1e-4 + 0.4 * x**2,
    }
    return _json(f"{base}/indicators", reading_id, k, body)


def _json(path: str, reading_id: str, k: int, body: dict[str, Any]) -> Post:
    full = {"reading_id": reading_id, "measured_at": measured_at(k), **body}
    return path, json.dumps(full).encode(), "application/json"


def posting_order() -> list[int]:
    """0, 1, 2, ... with every eighth pair swapped: reading 8j+3 arrives after 8j+4, one step late."""
    order = []
    for block in range(10_000):
        ks = [8 * block + i for i in range(8)]
        ks[3], ks[4] = ks[4], ks[3]
        order += ks
    return order


def readings_until(asset_id: str, done: Callable[[], bool]) -> Iterator[tuple[tuple[str, str], Post]]:
    """The asset's readings in posting order, until ``done()``."""
    for k in posting_order():
        if done():
            return
        yield (asset_id, f"{asset_id}-{k:05d}"), reading(asset_id, k)


def test_sigkill_at_random_points_loses_no_acknowledged_reading(
    migrated_database_url: str,
    start_server: Callable[..., Any],
    free_port: int,
    audit_database: Callable[[str], dict[str, dict[str, int]]],
    stored_answers: Callable[[str], dict[tuple[str, str], dict[str, Any]]],
    make_gateway: Callable[..., Any],
    snapshot_database: Callable[..., dict[str, dict[str, Any]]],
    replay_in_order: Callable[..., dict[str, dict[str, Any]]],
    json_differences: Callable[[Any, Any], list[str]],
) -> None:
    started = time.monotonic()
    server = start_server(migrated_database_url, free_port)
    server.wait_ready()
    assets = {asset_id: {"asset_id": asset_id, "name": asset_id} for asset_id in ASSETS}
    for body in assets.values():
        assert server.post("/v1/assets", body)[0] == 201

    clients = [make_gateway(server.base) for _ in ASSETS]
    kills_over = threading.Event()
    stop_at: dict[int, int] = {}

    def done(i: int) -> bool:
        """Once the kills are over, each client posts AFTER_LAST_KILL more readings and stops."""
        if kills_over.is_set():
            stop_at.setdefault(i, len(clients[i].acknowledged) + AFTER_LAST_KILL)
            return len(clients[i].acknowledged) >= stop_at[i]
        return False

    threads = [
        threading.Thread(target=client.run, args=(readings_until(asset_id, functools.partial(done, i)),))
        for i, (client, asset_id) in enumerate(zip(clients, ASSETS, strict=True))
    ]
    for thread in threads:
        thread.start()
    delays = random.Random(SEED)
    pids = {server.process.pid}
    try:
        for _ in range(KILLS):
            if any(client.failure for client in clients):
                break
            # Uniform over about 20-80 requests' time, so the kills fall at any point of a request.
            time.sleep(delays.uniform(0.05, 0.6))
            server.kill()
            server = start_server(migrated_database_url, free_port)
            server.wait_ready()
            pids.add(server.process.pid)
    finally:
        kills_over.set()
        for thread in threads:
            thread.join(timeout=180)
    assert [client.failure for client in clients] == [None, None]
    assert len(pids) == KILLS + 1  # every kill was followed by a new process
    server.stop()
    killed_s = time.monotonic() - started

    stored = audit_database(migrated_database_url)
    answers = stored_answers(migrated_database_url)
    acknowledged = {key: ack for client in clients for key, ack in client.acknowledged.items()}
    sent = {key for client in clients for key in client.sent}
    lost = set(acknowledged) - set(answers)
    unsent = set(answers) - sent
    assert lost == set()
    assert unsent == set()
    # Every request the clients sent was retried to a 2xx, so what is stored is exactly what was sent.
    assert set(answers) == set(acknowledged) == sent
    assert sum(counts["readings"] for counts in stored.values()) == len(acknowledged)
    for key, (_, body) in acknowledged.items():
        assert body == answers[key], key  # the client was told what was stored, repeats included

    posts = [post for client in clients for _, post in sorted(client.sent.items())]  # ids sort by time
    stored_timelines = snapshot_database(migrated_database_url, ASSETS)
    replayed = replay_in_order(assets, posts)
    assert stored_timelines == replayed, json_differences(stored_timelines, replayed)[:20]

    repeats = sum(status == 200 for status, _ in acknowledged.values())
    print(
        f"\n{migrated_database_url.split(':', 1)[0]}: {KILLS} kills, {len(acknowledged)} readings "
        f"acknowledged ({repeats} as repeats: killed after the commit, before the answer), "
        f"{sum(c['assessments'] for c in stored.values())} assessments, lost 0, duplicates 0, "
        f"{sum(c.cut_off for c in clients)} requests cut off by a kill, "
        f"{sum(c.refused for c in clients)} connections refused while down, "
        f"5xx {sum(len(c.server_errors) for c in clients)}, "
        f"{killed_s:.0f} s of ingest and kills, {time.monotonic() - started:.0f} s in all"
    )
    assert all(not client.server_errors for client in clients), [c.server_errors for c in clients]
