"""Where a vibration window's CPU goes inside one lubmon process: the ASGI app called directly.

Run: ``.venv/bin/python benchmarks/bench_request_path.py`` (SQLite in a temporary directory; ``--windows``
and ``--repeats`` size it). No server, no sockets and no client processes: the app of
``service.app.create_app`` is called in this process, one request at a time, with the body delivered in
64 KiB chunks as uvicorn delivers it. The CPU time of this process per request (``time.process_time``)
is printed for:

1. **bare**: ``vibration_features`` on the same windows (what ``bench_ingest.py`` divides by);
2. **new window**: a binary window that is stored and assessed (routing, parsing, hashing, the early
   check, the features, the write transaction with its commit, the metrics and the answer);
3. **exact repeat**: the same request again, answered 200 from the stored result (routing, parsing,
   hashing and the early check only);
4. **unknown asset**: a window for an asset that does not exist (404 after the early check).

From these it prints the request path's cost besides the features (new window minus bare) and the
ratio bare / new window, the most one worker could reach if nothing else (uvicorn, the network, other
requests' threads) cost anything. The machine is shared, so the figures drift; compare them within
one run.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import orjson

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_ingest import (
    SAMPLE_RATE_HZ,
    Window,
    bare_rate,
    binary_request,
    make_windows,
    roughness_heights,
)

from service.app import create_app
from service.db import migrate
from service.settings import Settings

CHUNK = 65536


class Caller:
    """Calls an ASGI app with one HTTP request at a time, in this event loop."""

    def __init__(self, app: Any, state: dict[str, Any]) -> None:
        self.app = app
        self.state = state

    async def __call__(self, method: str, target: str, body: bytes, content_type: str) -> int:
        path, _, query = target.partition("?")
        scope = {
            "type": "http",
            "asgi": {"version": "3.0"},
            "http_version": "1.1",
            "method": method,
            "scheme": "http",
            "path": path,
            "raw_path": path.encode(),
            "query_string": query.encode(),
            "root_path": "",
            "headers": [
                (b"host", b"127.0.0.1"),
                (b"content-type", content_type.encode()),
                (b"content-length", str(len(body)).encode()),
            ],
            "client": ("127.0.0.1", 40000),
            "server": ("127.0.0.1", 8000),
            "state": dict(self.state),
        }
        chunks = [body[i : i + CHUNK] for i in range(0, len(body), CHUNK)] or [b""]
        sent = 0

        async def receive() -> dict[str, Any]:
            nonlocal sent
            if sent >= len(chunks):
                return {"type": "http.disconnect"}
            sent += 1
            return {"type": "http.request", "body": chunks[sent - 1], "more_body": sent < len(chunks)}

        status = 0

        async def send(message: dict[str, Any]) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])

        await self.app(scope, receive, send)
        return status


async def cpu_per_request(
    call: Caller, requests: list[tuple[str, bytes, str]], expected: int, repeats: int
) -> float:
    """CPU time [s] of this process per request, over ``repeats`` passes of ``requests``."""
    begin = time.process_time()
    for _ in range(repeats):
        for target, body, content_type in requests:
            status = await call("POST", target, body, content_type)
            if status != expected:
                raise RuntimeError(f"POST {target[:60]}: {status}, expected {expected}")
    return (time.process_time() - begin) / (repeats * len(requests))


async def measure(windows: list[Window], repeats: int, data_dir: Path, *, lane: bool) -> dict[str, float]:
    url = f"sqlite:///{data_dir / 'bench.db'}"
    migrate.upgrade(url)
    # Features in this process (no feature process), so that its CPU time is the whole request's.
    settings = Settings(database_url=url, data_dir=data_dir, feature_processes=0)
    app = create_app(settings, vibration_lane=lane)
    async with app.router.lifespan_context(app) as state:
        call = Caller(app, dict(state))
        # A film and a roughness reading first, so that every window forms a full observation.
        asset = {"asset_id": "a", "name": "a", "film_max_age_s": 86400, "roughness_max_age_s": 86400}
        start, heights = "2025-06-01T00:00:00Z", roughness_heights()
        for path, payload in (
            ("/v1/assets", asset),
            ("/v1/assets/a/film", {"measured_at": start, "thickness_m": 9e-7}),
            ("/v1/assets/a/roughness", {"measured_at": start, "spacing_m": 1e-6, "heights_m": heights}),
        ):
            if await call("POST", path, orjson.dumps(payload), "application/json") != 201:
                raise RuntimeError(f"POST {path} failed")
        new = [binary_request("a", k + 1, window) for k, window in enumerate(windows)]
        figures = {"new window": await cpu_per_request(call, new, 201, 1)}
        figures["exact repeat"] = await cpu_per_request(call, new, 200, repeats)
        unknown = [binary_request("nobody", k + 1, window) for k, window in enumerate(windows)]
        figures["unknown asset"] = await cpu_per_request(call, unknown, 404, repeats)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--windows", type=int, default=300, help="new windows stored (default 300)")
    parser.add_argument(
        "--repeats", type=int, default=3, help="passes over them for the 200/404 cases (default 3)"
    )
    args = parser.parse_args()
    windows = make_windows(args.windows)
    bare_before = bare_rate(windows)[1]
    # Both routes, twice each and interleaved, so that the machine's drift falls on both alike.
    runs: dict[bool, list[dict[str, float]]] = {True: [], False: []}
    for lane in (False, True, False, True):
        with tempfile.TemporaryDirectory() as directory:
            runs[lane].append(asyncio.run(measure(windows, args.repeats, Path(directory), lane=lane)))
    bare = (bare_before + bare_rate(windows)[1]) / 2

    def show(label: str, seconds: float) -> None:
        print(f"{label:<48} {seconds * 1e3:7.2f} ms CPU")

    size = windows[0].size
    print(f"{args.windows} windows of {size} float32 samples at {SAMPLE_RATE_HZ:g} Hz; SQLite; one at a time")
    show("bare vibration_features", bare)
    for lane, name in ((False, "FastAPI route"), (True, "vibration lane")):
        figures = {key: min(run[key] for run in runs[lane]) for key in runs[lane][0]}
        print(f"{name} (service.api.lane {'on' if lane else 'off'}; the lower of two runs):")
        for label, seconds in figures.items():
            show(f"  {label}", seconds)
        show("  request path besides the features (new - bare)", figures["new window"] - bare)
        print(f"{'  bare / new window (one worker, nothing else)':<48} {bare / figures['new window']:7.2f}")


if __name__ == "__main__":
    main()
