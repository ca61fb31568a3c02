"""schemathesis against lubmon's own OpenAPI document: no 5xx, and every response is as documented.

The app runs in-process (schemathesis' ASGI transport, lifespan included) on a migrated SQLite
database with an admin key, so every protected operation is reached, and with one registered asset
(``pump-1``, holding a film, a roughness and a vibration reading) so the asset paths answer real data
as well as 404. Each generated case is checked for: no server error, a status the operation documents
explicitly (the catch-all ``default`` problem response does not count), the documented Content-Type, a
body that matches the documented schema, and documented response headers.

Bounded: ``MAX_EXAMPLES`` generated cases per operation plus schemathesis' explicit examples and
coverage cases, no per-example deadline (the machine is shared; a pytest timeout per operation catches
a hang instead). It takes about a
minute on two loaded cores. The number of cases is reported in the terminal summary ("Fuzzing").
"""

from __future__ import annotations

import shutil
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import hypothesis
import numpy as np
import pytest
import schemathesis
from fastapi import FastAPI
from fastapi.testclient import TestClient
from hypothesis import HealthCheck
from hypothesis import strategies as st
from schemathesis.checks import not_a_server_error
from schemathesis.python import asgi
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    unsupported_method,
)

from service.app import create_app
from service.db import repositories
from service.db.engine import create_engine
from service.db.session import session_factories
from service.security import generate_key
from service.settings import Settings

MAX_EXAMPLES = 30
ASSET_ID = "pump-1"
# Each operation takes a few seconds; the timeout only catches a hang.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]


def _admin_key(database_url: str) -> str:
    new = generate_key()
    engine = create_engine(database_url)
    try:
        with session_factories(engine).write() as session, session.begin():
            repositories.add_api_key(
                session, key_id=new.key_id, name="schemathesis", scopes=["admin"], key_sha256=new.key_sha256
            )
    finally:
        engine.dispose()
    return new.key


def _seed(settings: Settings, headers: dict[str, str]) -> None:
    """One asset with a film, a roughness profile and a vibration window, so its paths have data."""
    rng = np.random.default_rng(7)
    rate_hz = 25_600.0
    t_s = np.arange(25_600) / rate_hz
    window = np.sin(2 * np.pi * 3200.0 * t_s) + 0.1 * rng.standard_normal(t_s.size)  # [m/s^2]
    with TestClient(create_app(settings)) as client:
        steps = [
            client.post("/v1/assets", json={"asset_id": ASSET_ID, "name": "Pump 1"}, headers=headers),
            client.post(
                f"/v1/assets/{ASSET_ID}/film",
                json={"measured_at": "2025-06-01T00:00:00Z", "thickness_m": 2e-7},
                headers=headers,
            ),
            client.post(
                f"/v1/assets/{ASSET_ID}/roughness",
                json={
                    "measured_at": "2025-06-01T00:00:01Z",
                    "spacing_m": 1e-6,
                    "heights_m": list(2e-7 * rng.standard_normal(4000)),
                },
                headers=headers,
            ),
            client.post(
                f"/v1/assets/{ASSET_ID}/vibration",
                params={"sample_rate_hz": rate_hz, "dtype": "float64", "measured_at": "2025-06-01T00:00:02Z"},
                content=window.astype("<f8").tobytes(),
                headers={**headers, "content-type": "application/octet-stream"},
            ),
        ]
    for response in steps:
        assert response.status_code == 201, response.text


def _known_ids(context: Any, path_parameters: dict[str, Any] | None) -> Any:
    """Half the cases address the seeded asset and the shipped calibration instead of a random id."""
    if not path_parameters:
        return st.just(path_parameters)
    known = dict(path_parameters)
    if "asset_id" in known:
        known["asset_id"] = ASSET_ID
    if "name" in known:
        known["name"] = "default"
    return st.sampled_from([path_parameters, known])


@pytest.fixture(scope="module")
def fuzzed(
    tmp_path_factory: pytest.TempPathFactory, _migrated_sqlite_template: Path
) -> Iterator[tuple[FastAPI, dict[str, str]]]:
    """An app with an admin key and a seeded asset, and the headers that authorise calls to it."""
    directory = tmp_path_factory.mktemp("schemathesis")
    database = directory / "lubmon.db"
    shutil.copyfile(_migrated_sqlite_template, database)
    settings = Settings(database_url=f"sqlite:///{database}", data_dir=directory / "data")
    headers = {"Authorization": f"Bearer {_admin_key(settings.database_url)}"}
    _seed(settings, headers)
    yield create_app(settings), headers
    # schemathesis keeps every ASGI lifespan it started until the process ends; end this app's now.
    asgi.shutdown_lifespans()


def status_explicitly_documented(ctx: Any, response: Any, case: Any) -> bool | None:
    """The status is one the operation lists itself; the catch-all ``default`` problem does not count."""
    if case.method.upper() != case.operation.method.upper():
        return None  # a method the path does not have: ``unsupported_method`` wants 405 and Allow
    documented = set(case.operation.definition.raw.get("responses", {}))
    status = str(response.status_code)
    if status not in documented and f"{status[0]}XX" not in documented:
        raise AssertionError(
            f"{case.operation.label} answered {status}, which it does not document "
            f"(documented: {', '.join(sorted(documented))})"
        )
    return None


CHECKS = [
    not_a_server_error,
    status_explicitly_documented,
    content_type_conformance,
    response_schema_conformance,
    response_headers_conformance,
    unsupported_method,
]

# The document is the same for every app (it is built from the routes), so it is loaded from one that is
# never started; the cases are sent to the test's own app.
schema = schemathesis.openapi.from_dict(
    create_app(Settings(database_url="sqlite:///never-opened.db")).openapi()
)
schema.hook("flatmap_path_parameters")(_known_ids)
_statuses: Counter[tuple[str, int]] = Counter()


@schema.parametrize()
@hypothesis.settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    database=None,
)
def test_api_conforms_to_its_schema(
    case: Any, fuzzed: tuple[FastAPI, dict[str, str]], fuzz_report: Any
) -> None:
    app, headers = fuzzed
    # The document declares the bearer scheme, so schemathesis makes up Authorization headers of its
    # own; the cases are about everything but the key (tests/service/test_auth.py covers that).
    case.headers = {**(case.headers or {}), **headers}
    try:
        response = case.call_and_validate(app=app, headers=headers, checks=CHECKS)
    except BaseException:
        fuzz_report.count("schemathesis", case.operation.label, failed=True)
        raise
    fuzz_report.count("schemathesis", case.operation.label)
    _statuses[(case.operation.label, response.status_code)] += 1


def test_the_cases_got_past_the_key_check_and_reached_the_seeded_asset() -> None:
    """Runs after the cases above: no key was refused, and the seeded asset's paths answered data."""
    if not _statuses:
        pytest.skip("the schemathesis cases did not run in this session")
    refused = {label: status for (label, status) in _statuses if status in (401, 403)}
    assert not refused, refused
    for path in ("", "/history", "/stage", "/spectrum"):
        assert _statuses[(f"GET /v1/assets/{{asset_id}}{path}", 200)] > 0, path
