"""Acceptance 3 of the reliability issue: a history built from items that arrived shuffled is identical
to the history of the same items posted in time order.

One mixed run of an asset (film readings, roughness profiles, binary vibration windows, indicators
readings and maintenance events, with ties at one instant and a window that goes stale) is posted once
in time order and in several arrival orders, each to an asset of its own, on both engines. Every
asset's whole history (each assessment's sequence, status, stage, probabilities, weights,
memberships, indicators and flags, and the events in their places), its latest stage and spectrum,
and its stored classifier state must equal the sorted asset's, with only the arrival times
``received_at`` allowed to differ (no id in a history depends on arrival). The answers'
``recomputed_assessments`` add up to what ``lubmon_assessments_recomputed_total`` counted. A
hypothesis test then tries more arrival orders of a smaller run on SQLite.

Both are bounded (about 10 to 15 s each per engine on a loaded two-core machine).
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from prometheus_client.parser import text_string_to_metric_families

from service.settings import Settings

Api = Any  # tests/service/conftest.py's Api helper, as the ``api`` fixture gives it
Differences = Callable[[Any, Any], list[str]]

# Film older than this makes a window stale; the run below has one such window on purpose [s].
FILM_MAX_AGE_S = 300.0
ROUGHNESS_MAX_AGE_S = 3600.0
BASE_TIME = datetime(2025, 6, 1, tzinfo=UTC)


def at(seconds: float) -> str:
    """RFC 3339 text of the base time + ``seconds``."""
    return (BASE_TIME + timedelta(seconds=seconds)).isoformat()


@dataclass(frozen=True)
class Item:
    """One item of a run: what it is, its id, when it was measured [s after the base time], its body."""

    kind: str  # film, roughness, vibration, indicators or event
    ident: str
    seconds: float
    body: Any  # a JSON body, or the window's samples


def _film(ident: str, seconds: float, thickness_m: float) -> Item:
    body = {"reading_id": ident, "measured_at": at(seconds), "thickness_m": thickness_m}
    return Item("film", ident, seconds, body)


def _roughness(ident: str, seconds: float, heights_m: list[float]) -> Item:
    body = {"reading_id": ident, "measured_at": at(seconds), "spacing_m": 1e-6, "heights_m": heights_m}
    return Item("roughness", ident, seconds, body)


def _indicators(ident: str, seconds: float, **values: float) -> Item:
    return Item("indicators", ident, seconds, {"reading_id": ident, "measured_at": at(seconds), **values})


def _event(ident: str, seconds: float, action: str) -> Item:
    return Item("event", ident, seconds, {"event_id": ident, "occurred_at": at(seconds), "action": action})


def mixed_run(make_window: Callable[..., Any], profile: Callable[[float], list[float]]) -> list[Item]:
    """The run, in time order: 10 windows, 4 films, 2 roughness profiles, 3 indicators readings, 2 events.

    Ties at one instant are resolved by rank (event, then film and roughness, then observations) and
    then by id: the film ``f-tie`` and the window ``w05`` share 360 s, the indicators reading ``i1`` and
    the window ``w04`` share 300 s (``i1`` < ``w04``), the event ``e1`` and the window ``w03`` share
    240 s. The window at 900 s is stale: its film (500 s) is older than ``FILM_MAX_AGE_S``.
    """

    def window(k: int, seconds: float) -> Item:
        # The resonance drifts up as the lubricant film thins, so the stages have something to find.
        samples = make_window(f0_hz=3100.0 + 40.0 * k)  # 1 s at 25.6 kHz
        return Item("vibration", f"w{k:02d}", seconds, samples)

    items = [
        _roughness("r0", 0.0, profile(5e-7)),
        _film("f0", 0.0, 9e-7),
        window(0, 60.0),
        window(1, 120.0),
        _film("f1", 150.0, 8e-7),
        window(2, 180.0),
        _indicators("i0", 200.0, oft_m=7.5e-7, wsr_m=6e-7, crf_hz=3150.0, crfa=0.02),
        _event("e1", 240.0, "relubrication"),
        window(3, 240.0),
        _indicators("i1", 300.0, oft_m=7e-7, crf_hz=3180.0),  # wsr and crfa missing
        window(4, 300.0),
        _roughness("r1", 330.0, profile(8e-7)),
        _film("f-tie", 360.0, 7e-7),
        window(5, 360.0),
        window(6, 420.0),
        _film("f2", 500.0, 6e-7),
        window(7, 540.0),
        _event("e2", 600.0, "oil_change"),
        window(8, 660.0),
        window(9, 900.0),  # stale: f2 is 400 s old
        _indicators("i2", 960.0, oft_m=5e-7, wsr_m=9e-7, crf_hz=3300.0, crfa=0.2),
    ]
    assert [item.seconds for item in items] == sorted(item.seconds for item in items)
    return items


def post(api: Api, asset_id: str, item: Item) -> int:
    """Post ``item`` to ``asset_id`` (it must be stored: 201); the assessments it recomputed."""
    if item.kind == "vibration":
        response = api.window(asset_id, item.body, at(item.seconds), reading_id=item.ident)
    elif item.kind == "event":
        response = api.event(asset_id, item.body)
    else:
        response = getattr(api, item.kind)(asset_id, item.body)
    assert response.status_code == 201, f"{item.ident}: {response.text}"
    return int(response.json()["recomputed_assessments"])


def without_arrival(history: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A history without ``received_at``, the only field arrival order may change."""
    return [{k: v for k, v in item.items() if k != "received_at"} for item in history]


def recomputed_total(api: Api) -> float:
    """``lubmon_assessments_recomputed_total`` of the app, read from its ``/metrics``."""
    for family in text_string_to_metric_families(api.get("/metrics").text):
        if family.name == "lubmon_assessments_recomputed":
            return sum(s.value for s in family.samples if s.name.endswith("_total"))
    raise AssertionError("lubmon_assessments_recomputed_total is not exposed")


def create_run_asset(api: Api, asset_id: str) -> None:
    response = api.create_asset(
        asset_id, film_max_age_s=FILM_MAX_AGE_S, roughness_max_age_s=ROUGHNESS_MAX_AGE_S
    )
    assert response.status_code == 201, response.text


def arrival_orders(items: list[Item]) -> dict[str, list[Item]]:
    """Three seeded shuffles and the fully reversed order."""
    orders = {}
    for seed in (1, 2, 3):
        shuffled = items[:]
        random.Random(seed).shuffle(shuffled)
        orders[f"shuffled-{seed}"] = shuffled
    orders["reversed"] = items[::-1]
    return orders


@pytest.mark.timeout(180)
def test_a_mixed_run_in_any_arrival_order_gives_the_sorted_history(
    api: Api,
    app_settings: Settings,
    make_window: Callable[..., Any],
    profile: Callable[[float], list[float]],
    audit_database: Callable[[str], dict[str, dict[str, int]]],
    snapshot_database: Callable[[str, list[str]], dict[str, dict[str, Any]]],
    json_differences: Differences,
) -> None:
    """Bounded: 5 assets x 21 items, 10 of them windows of 25,600 samples."""
    items = mixed_run(make_window, profile)
    create_run_asset(api, "sorted")
    for item in items:
        assert post(api, "sorted", item) == 0  # in time order nothing is ever recomputed
    expected = without_arrival(api.all_history("sorted", page=7))
    assessments = [entry for entry in expected if entry["type"] == "assessment"]
    statuses = {entry["status"] for entry in assessments}
    # The run exercises what the comparison is about: assessed, warming-up and stale windows, two resets.
    assert {"ok", "warming_up", "stale"} <= statuses, statuses
    assert [entry["type"] for entry in expected].count("event") == 2
    assert len(assessments) == 13  # 10 windows and 3 indicators readings
    expected_stage = api.get("/v1/assets/sorted/stage").json()["assessment"]
    expected_spectrum = api.get("/v1/assets/sorted/spectrum").json()

    orders = arrival_orders(items)
    recomputed_before = recomputed_total(api)
    recomputed = 0
    for name, order in orders.items():
        create_run_asset(api, name)
        counts = [post(api, name, item) for item in order]
        assert sum(counts) > 0, name
        recomputed += sum(counts)
        got = without_arrival(api.all_history(name, page=5))
        assert [entry["sequence"] for entry in got if entry["type"] == "assessment"] == list(range(1, 14))
        assert got == expected, (name, json_differences(got, expected)[:10])
        assert api.get(f"/v1/assets/{name}/stage").json()["assessment"] == expected_stage, name
        spectrum = api.get(f"/v1/assets/{name}/spectrum").json()
        assert spectrum == {**expected_spectrum, "asset_id": name}, name
    # The metric counts each recomputed assessment once, as the answers do.
    assert recomputed_total(api) - recomputed_before == recomputed
    counts_by_asset = audit_database(app_settings.database_url)  # also: sequences 1..N, gap-free
    assert {asset: c["assessments"] for asset, c in counts_by_asset.items()} == dict.fromkeys(
        ["sorted", *orders], 13
    )
    # What is kept for the next reading is the same too: the classifier state, the head, the stage.
    kept = snapshot_database(app_settings.database_url, ["sorted", *orders])
    for name in orders:
        assert kept[name]["state"] == kept["sorted"]["state"], name


def small_run(make_window: Callable[..., Any]) -> list[Item]:
    """A run of 6 indicators readings, 3 films, 2 windows and 2 events, in time order."""
    return [
        _film("f0", 0.0, 9e-7),
        _indicators("i0", 30.0, oft_m=9e-7, wsr_m=5e-7, crf_hz=3050.0, crfa=0.001),
        Item("vibration", "w0", 60.0, make_window(f0_hz=3100.0)),
        _indicators("i1", 90.0, oft_m=8.5e-7, wsr_m=6e-7, crf_hz=3080.0, crfa=0.01),
        _film("f1", 100.0, 8e-7),
        _event("e0", 120.0, "relubrication"),
        _indicators("i2", 120.0, oft_m=8e-7, wsr_m=7e-7, crf_hz=3100.0, crfa=0.03),
        _indicators("i3", 150.0, oft_m=7.5e-7, wsr_m=8e-7, crf_hz=3140.0, crfa=0.06),
        _film("f2", 170.0, 7e-7),
        Item("vibration", "w1", 180.0, make_window(f0_hz=3200.0)),
        _indicators("i4", 210.0, oft_m=7e-7, crf_hz=3180.0),
        _event("e1", 240.0, "part_replaced"),
        _indicators("i5", 270.0, oft_m=6.5e-7, wsr_m=1e-6, crf_hz=3220.0, crfa=0.15),
    ]


@pytest.mark.timeout(180)
@pytest.mark.parametrize("migrated_database_url", ["sqlite"], indirect=True)
def test_any_permutation_of_a_small_run_gives_the_sorted_history(
    api: Api,
    app_settings: Settings,
    make_window: Callable[..., Any],
    audit_database: Callable[[str], dict[str, dict[str, int]]],
    json_differences: Differences,
) -> None:
    """Hypothesis over arrival orders, on SQLite only. Bounded: 15 orders of 13 items."""
    items = small_run(make_window)
    create_run_asset(api, "sorted")
    for item in items:
        post(api, "sorted", item)
    expected = without_arrival(api.all_history("sorted"))
    tries = iter(range(1_000_000))

    @settings(max_examples=15, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
    @given(order=st.permutations(items))
    def arrives_in(order: list[Item]) -> None:
        asset_id = f"try-{next(tries)}"  # hypothesis may try an order again: every try gets its own asset
        create_run_asset(api, asset_id)
        for item in order:
            post(api, asset_id, item)
        got = without_arrival(api.all_history(asset_id))
        assert got == expected, json_differences(got, expected)[:10]

    arrives_in()
    counts = audit_database(app_settings.database_url)
    assert len(counts) > 1, counts  # the sorted asset and at least one try
    assert {c["assessments"] for c in counts.values()} == {8}, counts  # 6 indicators readings, 2 windows
