"""Acceptance 3 (issue 8): the web page, driven in headless Chromium against a real lubmon server.

A ``paper-simulation`` run (``lubmon simulate --windows``) is replayed through the API: asset
``gear-7`` gets every sample's film thickness, roughness profile and binary accelerometer window, with
a relubrication before sample 41; asset ``rig-2`` gets the same run's indicators through
``/indicators`` and uses the paper method; ``pump-3`` has no reading at all. The page must show what the
API stores: each asset's latest stage in the list, one timeline dot per stored assessment in the row of
its stage (counts per stage equal to the history's), the event between the right two samples, the
latest weights and memberships, and the spectrum with its CRF. Then keys are created: the page must
ask for one, refuse a wrong one and one without the read scope, and work with a read key kept in
sessionStorage only. Screenshots go to tests/artifacts/ (git-ignored).

Every wait is on a DOM condition (``Page.wait_for``) with a generous deadline; nothing sleeps to
synchronise. Needs /usr/bin/chromium (scripts/install-system-deps.sh installs it).
"""

from __future__ import annotations

import csv
import json
import struct
import urllib.request
from collections import Counter
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"
SEED = 7
EVENT_BEFORE = 40  # the relubrication is recorded before the 41st sample (index 40)
TIMEOUT_S = 45.0  # page waits: generous, since two cores are shared with other test processes


def get(base: str, path: str, key: str | None = None) -> Any:
    headers = {"Accept": "application/json"}
    if key:
        headers["Authorization"] = f"Bearer {key}"
    with urllib.request.urlopen(urllib.request.Request(base + path, headers=headers), timeout=30) as r:
        return json.loads(r.read())


def full_history(base: str, asset_id: str, key: str | None = None) -> list[dict[str, Any]]:
    items: list[dict[str, Any]] = []
    cursor = ""
    while True:
        page = get(base, f"/v1/assets/{asset_id}/history?limit=7{cursor}", key)  # small pages: the cursor
        items += page["items"]
        if page["next_cursor"] is None:
            return items
        cursor = f"&cursor={page['next_cursor']}"


def stage_key(assessment: dict[str, Any] | None) -> str:
    if assessment is None or assessment["status"] != "ok":
        return "none"
    return str(assessment["stage"])


@pytest.fixture(scope="module")
def served(
    tmp_path_factory: pytest.TempPathFactory, live_server: ModuleType, replay: ModuleType
) -> Iterator[dict[str, Any]]:
    """The server with five assets, and what was posted."""
    root = tmp_path_factory.mktemp("ui-e2e")
    run = replay.simulated_run(root, SEED)
    windows, table, start = run.windows, run.table, run.start
    server = live_server.LiveServer(root / "server").start()
    try:
        base = server.base
        done = replay.replay_windows(
            base, "gear-7", windows, event_before=EVENT_BEFORE, name="Gearbox 7, mesh"
        )
        with table.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
        replay.post_json(base, "/v1/assets", {"asset_id": "rig-2", "name": "Rig 2", "method": "paper"})
        batch = [
            {
                "reading_id": f"i{row['sample']}",
                "measured_at": (start + timedelta(seconds=float(row["time_s"]))).isoformat(),
                **{field: float(row[field]) for field in ("oft_m", "wsr_m", "crf_hz", "crfa")},
            }
            for row in rows
        ]
        replay.post_json(base, "/v1/assets/rig-2/indicators", batch)
        replay.post_json(base, "/v1/assets", {"asset_id": "pump-3", "name": "Pump 3 (new)"})
        # A window without film or roughness readings: stale, never assessed.
        replay.post_json(base, "/v1/assets", {"asset_id": "fan-4", "name": "Fan 4"})
        query = "sample_rate_hz=25600&dtype=float32&measured_at=2025-01-01T05:00:00Z"
        window = (windows / "sample_010.f32").read_bytes()
        replay.request(
            base,
            "POST",
            f"/v1/assets/fan-4/vibration?{query}",
            body=window,
            content_type="application/octet-stream",
        )
        # A CRF of 90 kHz lies far outside the calibration: out of calibration, no stage.
        replay.post_json(base, "/v1/assets", {"asset_id": "mill-5", "name": "Mill 5"})
        reading = {
            "measured_at": "2025-01-01T05:00:00Z",
            "oft_m": 1e-6,
            "wsr_m": 5e-7,
            "crf_hz": 9e4,
            "crfa": 1e-3,
        }
        replay.post_json(base, "/v1/assets/mill-5/indicators", reading)
        yield {"server": server, "base": base, "replayed": done, "root": root}
    finally:
        server.stop()


@pytest.fixture(scope="module")
def page(cdp: ModuleType, chromium_present: None, served: dict[str, Any]) -> Iterator[Any]:
    with cdp.chromium(served["root"] / "chromium-profile") as tab:
        yield tab


def no_browser_errors(page: Any) -> None:
    assert page.exceptions() == []
    assert page.console_errors() == []
    # Failed loads of the page's files, CSP violations; an API answer of 401 or 404 is the page's to handle.
    answered = "Failed to load resource: the server responded with a status of"
    assert [e for e in page.log_errors() if not (e.startswith(answered) and "/v1/" in e)] == []


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def showing(asset_id: str) -> str:
    """A condition: the page is ready and shows ``asset_id``."""
    return (
        f"document.getElementById('detail-body').dataset.asset === {json.dumps(asset_id)} "
        "&& document.body.dataset.state === 'ready'"
    )


def open_asset(page: Any, asset_id: str) -> None:
    """Click the asset in the list and wait until the page shows it."""
    page.click(f"tr[data-asset-id={json.dumps(asset_id)}] a")
    page.wait_for(showing(asset_id), timeout_s=TIMEOUT_S, what=f"{asset_id} opened")


INDICATOR_DIGITS = 4  # the page writes every indicator value with 4 significant digits


def significant(value: float, digits: int = INDICATOR_DIGITS) -> str:
    """A number to ``digits`` significant digits as the page writes it: plain in [1e-3, 1e5), else as
    ``<mantissa>e<exponent>`` with trailing zeros dropped (``9.86e-8``)."""
    if value != 0 and not 1e-3 <= abs(value) < 1e5:
        mantissa, exponent = f"{value:.{digits - 1}e}".split("e")
        return f"{float(mantissa):g}e{int(exponent)}"
    return f"{float(f'{value:.{digits}g}'):g}"


def dom(page: Any, expression: str) -> Any:
    return page.evaluate(f"(() => {{ {expression} }})()")


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_the_page_shows_the_replayed_simulation(page: Any, served: dict[str, Any]) -> None:
    base = served["base"]
    page.navigate(base + "/ui/")
    page.wait_for("document.body.dataset.state === 'ready'", timeout_s=TIMEOUT_S, what="the asset list")

    # The list: one row per asset, each with the API's latest stage (worst first).
    assets = [a["asset_id"] for a in get(base, "/v1/assets")["items"]]
    latest = {a: get(base, f"/v1/assets/{a}/stage")["assessment"] for a in assets}
    rows = dom(
        page,
        "return [...document.querySelectorAll('#asset-rows tr')].map(r => ({id: r.dataset.assetId, "
        "stage: r.dataset.stage, status: r.dataset.status, badge: r.querySelector('.badge').textContent}));",
    )
    assert sorted(r["id"] for r in rows) == sorted(assets) == ["fan-4", "gear-7", "mill-5", "pump-3", "rig-2"]
    for row in rows:
        assert row["stage"] == stage_key(latest[row["id"]])
        assert row["status"] == (latest[row["id"]] or {"status": "none"})["status"]
    by_id = {r["id"]: r for r in rows}
    assert by_id["gear-7"]["badge"] == "Severe wear"  # the run ends in severe wear
    assert by_id["pump-3"]["badge"] == "No assessment yet"
    assert by_id["fan-4"]["badge"] == "No stage (stale)"
    assert by_id["mill-5"]["badge"] == "No stage (out of calibration)"
    assert [r["id"] for r in rows[-3:]] == ["fan-4", "mill-5", "pump-3"]  # no stage sorts last, by id
    # The colours: the badges' computed backgrounds are the stage colours (grey without a stage).
    colours = dom(
        page,
        "return Object.fromEntries([...document.querySelectorAll('#asset-rows tr')].map(r => "
        "[r.dataset.assetId, getComputedStyle(r.querySelector('.badge')).backgroundColor]));",
    )
    assert colours["gear-7"] == "rgb(198, 40, 40)"  # red #c62828
    assert colours["fan-4"] == colours["mill-5"] == colours["pump-3"] == "rgb(107, 114, 128)"  # grey #6b7280
    texts = dom(
        page, "return [...document.querySelectorAll('#asset-rows .status-text')].map(e => e.textContent);"
    )
    assert any(t.startswith("stale:") for t in texts)
    assert any(t.startswith("out of calibration:") for t in texts)

    # Open the replayed asset from the list, with a real click.
    open_asset(page, "gear-7")
    assert page.evaluate("location.hash") == "#asset=gear-7"
    history = full_history(base, "gear-7")
    assessments = [i for i in history if i["type"] == "assessment"]
    events = [i for i in history if i["type"] == "event"]
    assert len(assessments) == served["replayed"].samples == 56
    assert [e["event_id"] for e in events] == ["relube-1"]

    # The timeline: one dot per stored assessment, in order, each in the row of its stage.
    dots = dom(
        page,
        "return [...document.querySelectorAll('#timeline .stage-point')].map(c => ({stage: c.dataset.stage, "
        "sequence: Number(c.dataset.sequence), x: Number(c.getAttribute('cx')), "
        "y: Number(c.getAttribute('cy'))}));",
    )
    assert [d["sequence"] for d in dots] == [a["sequence"] for a in assessments]
    assert [d["stage"] for d in dots] == [stage_key(a) for a in assessments]
    shown = Counter(d["stage"] for d in dots)
    stored = Counter(stage_key(a) for a in assessments)
    assert shown == stored
    print(f"timeline dots per stage (page = history): {dict(shown)}")
    assert set(stored) == {"none", "good_lubrication", "normal_wear", "severe_wear"}  # all four rows used
    row_y = {stage: {d["y"] for d in dots if d["stage"] == stage} for stage in stored}
    assert all(len(ys) == 1 for ys in row_y.values())  # one row per stage
    order = sorted(row_y, key=lambda s: row_y[s].pop())  # top to bottom on the screen
    assert order == ["severe_wear", "normal_wear", "good_lubrication", "none"]
    xs = [d["x"] for d in dots]
    assert xs == sorted(xs)
    assert len(set(xs)) == len(xs)  # 5 min apart: distinct positions in time
    # The page agrees with the simulation's own labels where it names a stage: the replay means something.
    true = served["replayed"].true_stages
    named = [(d["stage"], true[k]) for k, d in enumerate(dots) if d["stage"] != "none"]
    agree = sum(found == label for found, label in named)
    # Measured: 50 of 50 named stages agree (seed 7, the shipped calibration); the bound leaves room for a
    # change of the calibration but fails a page that shuffled or mislabelled the rows.
    print(f"page vs simulation labels: {agree} of {len(named)} named stages agree")
    assert agree >= 0.85 * len(named), (agree, len(named))

    # The event: drawn between the samples it separates, and listed.
    line_x = dom(
        page,
        "return [...document.querySelectorAll('#timeline .stage-strip .event-line line')]"
        ".map(l => Number(l.getAttribute('x1')));",
    )
    assert len(line_x) == 1
    assert dots[EVENT_BEFORE - 1]["x"] < line_x[0] <= dots[EVENT_BEFORE]["x"]
    assert (
        dom(
            page,
            "return document.querySelectorAll('#events tr.event-row[data-event-id=\"relube-1\"]').length",
        )
        == 1
    )
    # Warm-up after the reset: the samples right after the event have no stage, as stored.
    assert [d["stage"] for d in dots[EVENT_BEFORE : EVENT_BEFORE + 3]] == ["none"] * 3

    # The indicator trends: four charts, one dot per stored value.
    trends = dom(
        page,
        "return [...document.querySelectorAll('#trends figure')].map(f => ({key: f.dataset.indicator, "
        "dots: f.querySelectorAll('circle.dot').length, "
        "last: [...f.querySelectorAll('circle.dot title')].pop().textContent, "
        "caption: f.querySelector('figcaption').textContent}));",
    )
    assert [t["key"] for t in trends] == ["oft", "wsr", "crf", "crfa"]
    for trend, field in zip(trends, ("oft_m", "wsr_m", "crf_hz", "crfa"), strict=True):
        assert trend["dots"] == sum(a["indicators"][field] is not None for a in assessments)
    assert [t["caption"][-6:] for t in trends[:3]] == [") [µm]", ") [µm]", ") [Hz]"]
    assert trends[3]["caption"].endswith("[(m/s²)²/Hz]")

    # Why: the latest weights (exactly the API's numbers) and the memberships grid.
    last = latest["gear-7"]
    assert last["sequence"] == assessments[-1]["sequence"]
    weights = dom(
        page,
        "return Object.fromEntries([...document.querySelectorAll('#weights [data-indicator]')]"
        ".map(b => [b.dataset.indicator, Number(b.dataset.weight)]));",
    )
    assert weights == last["weights"]  # JavaScript numbers print and parse back exactly
    assert dom(page, "return document.querySelectorAll('#memberships g.cell').length") == 12
    table = dom(
        page,
        "return [...document.querySelectorAll('#latest-assessment tbody tr')].map(r => "
        "[...r.children].map(c => c.textContent));",
    )
    assert [r[0] for r in table] == [
        "Oil film thickness (OFT)",
        "Wear surface roughness (WSR)",
        "Contact resonance frequency (CRF)",
        "Contact resonance amplitude (CRFA)",
        "Stage probability",
    ]
    # One formatter for every indicator value: the table, the trend tooltips and the spectrum agree.
    shown = {
        "oft_m": f"{significant(last['indicators']['oft_m'] * 1e6)} µm",
        "wsr_m": f"{significant(last['indicators']['wsr_m'] * 1e6)} µm",
        "crf_hz": f"{significant(last['indicators']['crf_hz'])} Hz",
        "crfa": f"{significant(last['indicators']['crfa'])} (m/s²)²/Hz",
    }
    assert [r[1] for r in table[:4]] == list(shown.values())
    for trend, (field, text) in zip(trends, shown.items(), strict=True):
        assert trend["last"].endswith(f": {trend['key'].upper()} {text}"), (field, trend["last"])
    assert table[-1][-1] == "100.0%"  # p(severe wear) rounds to 1 in the last sample

    # The spectrum, with the API's CRF marked and written out.
    spectrum = get(base, "/v1/assets/gear-7/spectrum")
    assert spectrum["reading_id"] == last["reading_id"]
    marked = dom(
        page,
        "const s = document.getElementById('spectrum'); const l = s.querySelector('.crf-line'); "
        "return {crf: Number(s.dataset.crfHz), line: l && Number(l.dataset.crfHz), "
        "label: l && l.textContent, "
        "path: s.querySelector('.series path').getAttribute('d').split('L').length, "
        "text: s.querySelector('.crf-value').textContent};",
    )
    assert marked["crf"] == marked["line"] == spectrum["crf_hz"]
    assert marked["path"] == len(spectrum["psd"])  # every PSD point drawn
    crf_text = f"CRF {significant(spectrum['crf_hz'])} Hz"
    assert marked["label"] == crf_text
    assert marked["text"] == f"{crf_text}; CRFA {significant(spectrum['crfa'])} (m/s²)²/Hz"
    # The latest window formed the latest assessment, so the spectrum writes the table's numbers.
    assert marked["text"] == f"CRF {shown['crf_hz']}; CRFA {shown['crfa']}"

    # The paper-method asset explains itself with memberships rather than evidence.
    open_asset(page, "rig-2")
    rig = [i for i in full_history(base, "rig-2") if i["type"] == "assessment"]
    rig_dots = dom(
        page, "return [...document.querySelectorAll('#timeline .stage-point')].map(c => c.dataset.stage);"
    )
    assert rig_dots == [stage_key(a) for a in rig]
    assert "OFT membership" in page.evaluate("document.getElementById('memberships').textContent")
    assert (
        page.evaluate("document.getElementById('spectrum-note').textContent")
        == "No vibration window received yet."
    )

    # Back to gear-7 for the screenshot; nothing came from another origin, and no script failed.
    open_asset(page, "gear-7")
    shot = page.screenshot(ARTIFACTS / "ui.png")
    width, height = png_size(shot)
    assert width == 1440
    assert height > 1500  # the whole page: list, timeline, trends, explanation, table, events
    assert all(url.startswith(base + "/") for url in page.requested_urls()), page.requested_urls()
    no_browser_errors(page)


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_with_keys_the_page_asks_for_one_and_keeps_it_for_the_session(
    page: Any, served: dict[str, Any]
) -> None:
    server, base = served["server"], served["base"]
    read_key = server.lubmon("keys", "create", "--name", "ui read", "--scope", "read").stdout.strip()
    ingest_key = server.lubmon("keys", "create", "--name", "ui ingest", "--scope", "ingest").stdout.strip()
    page.navigate(base + "/ui/#asset=gear-7")
    page.reload()
    page.wait_for("document.body.dataset.state === 'needs-key'", timeout_s=TIMEOUT_S, what="the key prompt")
    assert page.evaluate("document.getElementById('main').hidden") is True
    assert page.evaluate("document.getElementById('key-error').hidden") is True
    # The page's own files loaded without a key; only the data asked for one.
    statuses = {
        e["response"]["url"].split("?")[0].removeprefix(base): e["response"]["status"]
        for e in page.events("Network.responseReceived")
    }
    for name in ("/ui/", "/ui/app.js", "/ui/charts.js", "/ui/style.css"):
        assert statuses[name] in (200, 304), (name, statuses)
    assert statuses["/v1/assets"] == 401

    page.type_into("#key-input", "lbm_000000000000_" + "A" * 43)
    page.press_enter()
    page.wait_for(
        "!document.getElementById('key-error').hidden && document.body.dataset.state === 'needs-key'",
        timeout_s=TIMEOUT_S,
        what="a wrong key refused",
    )
    assert "not accepted" in page.evaluate("document.getElementById('key-error').textContent")
    assert page.evaluate("sessionStorage.length") == 0  # a refused key is not kept

    page.type_into("#key-input", ingest_key)
    page.click("#key-submit")
    page.wait_for(
        "document.getElementById('key-error').textContent.includes('read scope')",
        timeout_s=TIMEOUT_S,
        what="a key without the read scope refused",
    )
    page.screenshot(ARTIFACTS / "ui-key-prompt.png")

    page.type_into("#key-input", read_key)
    page.click("#key-submit")
    page.wait_for(showing("gear-7"), timeout_s=TIMEOUT_S, what="the page with the read key")
    assert page.evaluate("sessionStorage.getItem('lubmon.apiKey')") == read_key
    assert page.evaluate("localStorage.length") == 0
    assert page.evaluate("document.cookie") == ""
    sent = [
        e["request"]
        for e in page.events("Network.requestWillBeSent")
        if "/v1/" in e["request"]["url"] and e["request"]["headers"].get("Authorization")
    ]
    assert sent
    assert {r["headers"]["Authorization"] for r in sent} >= {f"Bearer {read_key}"}
    history = [i for i in full_history(base, "gear-7", read_key) if i["type"] == "assessment"]
    assert dom(page, "return document.querySelectorAll('#timeline .stage-point').length") == len(history)

    # A reload in the same tab keeps the key (sessionStorage lives as long as the tab) ...
    page.reload()
    page.wait_for("document.body.dataset.state === 'ready'", timeout_s=TIMEOUT_S, what="ready after reload")
    # ... and "Forget key" drops it.
    page.click("#forget-key")
    page.wait_for(
        "document.body.dataset.state === 'needs-key'", timeout_s=TIMEOUT_S, what="prompt after forget"
    )
    assert page.evaluate("sessionStorage.length") == 0
    no_browser_errors(page)
