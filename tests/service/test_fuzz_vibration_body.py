"""Fuzzing the binary vibration endpoint: hostile bodies and query strings get a 4xx problem, never a 5xx.

Hypothesis posts to ``POST /v1/assets/{asset_id}/vibration`` (an app on SQLite, one registered asset)
random bytes of any length, float32 and float64 arrays with NaN, infinities, denormals and huge values,
bodies whose length is not a whole number of samples, a dtype that does not match the bytes, and query
strings with bad, missing or extreme sample rates, units, times and ids; about a third of the examples
are plausible windows (2-4 kHz, enough samples) so the feature chain and the storage run too. Every
answer is a 2xx reading result or a 4xx RFC 9457 problem, and a refused window stores nothing.

Bounded: ``MAX_EXAMPLES`` examples, no per-example deadline (the machine is shared), and a pytest timeout;
about 30 s. The example count is reported in the terminal summary under "Fuzzing".
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from service.app import create_app
from service.errors import PROBLEM_MEDIA_TYPE
from service.settings import Settings

MAX_EXAMPLES = 300
MAX_SAMPLES = 8_192
pytestmark = pytest.mark.timeout(300)

SPECIALS = [math.nan, math.inf, -math.inf, 5e-324, 1.7976931348623157e308, 3.4e38, 1e-45, 0.0, -0.0]
any_float = st.one_of(st.sampled_from(SPECIALS), st.floats(allow_nan=True, allow_infinity=True))


def mostly(plausible: st.SearchStrategy[Any], hostile: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """``plausible`` three times in four, ``hostile`` otherwise."""
    return st.integers(0, 3).flatmap(lambda pick: hostile if pick == 3 else plausible)


@st.composite
def sample_bytes(draw: st.DrawFn, dtype: str | None) -> bytes:
    """Samples in the query's dtype (mostly), in another encoding, or raw bytes."""
    if draw(st.integers(0, 5)) == 5:
        return draw(st.binary(max_size=4_096))
    size = draw(mostly(st.integers(2_560, 6_000), st.integers(0, MAX_SAMPLES + 10)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    scale = draw(mostly(st.floats(1e-3, 1e3), any_float))
    with np.errstate(all="ignore"):
        x = rng.standard_normal(size) * scale
        for _ in range(draw(mostly(st.just(0), st.integers(1, 3)))):
            if size:
                start = draw(st.integers(0, size - 1))
                x[start : start + draw(st.integers(1, max(1, size // 4)))] = draw(any_float)
        encoding = {"float32": "<f4", "float64": "<f8"}.get(dtype or "", "<f8")
        data = x.astype(draw(mostly(st.just(encoding), st.sampled_from(["<f4", "<f8", ">f8"])))).tobytes()
    cut = draw(mostly(st.just(0), st.integers(1, 7)))  # a body that ends mid-sample
    return data[: len(data) - cut] if cut < len(data) else data


def query_value(plausible: st.SearchStrategy[Any], hostile: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """A query parameter: mostly plausible, sometimes hostile or left out (None)."""
    return st.integers(0, 9).flatmap(
        lambda pick: st.none() if pick == 9 else hostile if pick == 8 else plausible
    )


text = st.text(max_size=40)
queries = st.fixed_dictionaries(
    {
        "sample_rate_hz": query_value(
            st.floats(2_000.0, 4_000.0).map(repr), st.one_of(any_float.map(repr), text, st.just("1e400"))
        ),
        "dtype": query_value(st.sampled_from(["float32", "float64"]), st.one_of(text, st.just("int16"))),
        "measured_at": query_value(
            st.integers(0, 10**6).map(lambda s: f"2025-06-{1 + s // 86_400:02d}T00:00:00Z"),
            st.one_of(text, st.just("2025-13-45T25:61:61Z"), st.just("2025-06-01T00:00:00")),
        ),
        "unit": query_value(st.sampled_from(["m/s2", "g"]), text),
        "reading_id": query_value(st.from_regex(r"\A[a-z0-9][a-z0-9-]{0,19}\Z"), text),
        "speed_m_s": query_value(st.floats(0.1, 10.0).map(repr), any_float.map(repr)),
    }
).map(lambda q: {k: v for k, v in q.items() if v is not None})
content_types = mostly(
    st.just("application/octet-stream"),
    st.sampled_from(["application/json", "text/plain", "", "application/octet-stream; charset=utf-8"]),
)


@pytest.fixture(scope="module")
def fuzzed_client(
    tmp_path_factory: pytest.TempPathFactory, _migrated_sqlite_template: Path
) -> Iterator[tuple[TestClient, Path]]:
    """A client of an app on its own SQLite database, with asset ``pump-1`` registered."""
    directory = tmp_path_factory.mktemp("fuzz-vibration")
    database = directory / "lubmon.db"
    database.write_bytes(_migrated_sqlite_template.read_bytes())
    settings = Settings(
        database_url=f"sqlite:///{database}", data_dir=directory / "data", max_samples=MAX_SAMPLES
    )
    with TestClient(create_app(settings)) as client:
        assert client.post("/v1/assets", json={"asset_id": "pump-1", "name": "Pump 1"}).status_code == 201
        yield client, database


def stored_readings(database: Path) -> int:
    with sqlite3.connect(database) as connection:
        return int(connection.execute("SELECT count(*) FROM readings").fetchone()[0])


@settings(max_examples=MAX_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    request=queries.flatmap(lambda query: st.tuples(st.just(query), sample_bytes(query.get("dtype")))),
    content_type=content_types,
    asset=mostly(st.just("pump-1"), st.sampled_from(["pump-2", "x" * 200, "../etc", "pump 1"])),
)
def test_hostile_windows_get_a_problem_never_a_server_error(
    fuzzed_client: tuple[TestClient, Path],
    fuzz_report: Any,
    request: tuple[dict[str, str], bytes],
    content_type: str,
    asset: str,
) -> None:
    client, database = fuzzed_client
    query, body = request
    before = stored_readings(database)
    try:
        response = client.post(
            f"/v1/assets/{asset}/vibration",
            params=query,
            content=body,
            headers={"content-type": content_type},
        )
        assert response.status_code < 500, response.text
        if response.status_code >= 400:
            assert response.headers["content-type"] == PROBLEM_MEDIA_TYPE
            problem = json.loads(response.text)
            assert problem["status"] == response.status_code
            assert problem["type"].startswith("/problems/")
            assert stored_readings(database) == before  # a refused window stores nothing
            where = [error["loc"] for error in problem.get("errors", [])][:1]
            event(f"{response.status_code} {problem['type']} {where}")
        else:
            assert response.status_code in (200, 201)
            assert response.json()["kind"] == "vibration"
            event(f"{response.status_code}")
    except BaseException:
        fuzz_report.count(
            "hypothesis (binary vibration body)", "POST /v1/assets/{asset_id}/vibration", failed=True
        )
        raise
    fuzz_report.count("hypothesis (binary vibration body)", "POST /v1/assets/{asset_id}/vibration")
