"""Feed a ``lubmon simulate --windows DIR`` run to a live lubmon server through its public API.

For every sample, in time order: the film thickness (``POST .../film``), the roughness profile
(``POST .../roughness``, the float32 heights as JSON) and the accelerometer window (``POST
.../vibration``, the float32 file as the binary body). A maintenance event may be recorded before one
sample. Only the standard library talks to the server, as any plant system could.

Usable as a script too, for the user guide's screenshot:
``python tests/ui/replay.py BASE_URL ASSET_ID WINDOWS_DIR [--event-before N] [--key KEY]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import urllib.parse
import urllib.request
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Replayed:
    """What was posted: the number of samples, their true stages and the event's time (if any)."""

    samples: int
    true_stages: list[str]
    event_at: str | None


def request(
    base: str,
    method: str,
    path: str,
    *,
    body: bytes | None = None,
    content_type: str = "application/json",
    key: str | None = None,
) -> tuple[int, Any]:
    """One HTTP request; (status, decoded JSON body). Raises for any status >= 400."""
    headers = {"Content-Type": content_type, "Accept": "application/json"}
    if key:
        headers["Authorization"] = f"Bearer {key}"
    req = urllib.request.Request(base + path, data=body, method=method, headers=headers)
    with urllib.request.urlopen(req, timeout=60) as response:
        return response.status, json.loads(response.read() or b"null")


def post_json(base: str, path: str, value: Any, key: str | None = None) -> Any:
    """POST a JSON value; the decoded answer (a 2xx status)."""
    return request(base, "POST", path, body=json.dumps(value).encode(), key=key)[1]


@dataclass(frozen=True)
class SimulatedRun:
    """A ``lubmon simulate --scenario paper-simulation`` run on disk: its windows and its table."""

    windows: Path
    table: Path
    start: datetime  # the time of sample 0 (index.json's ``start``)


def simulated_run(root: Path, seed: int) -> SimulatedRun:
    """Simulate ``paper-simulation`` with ``seed`` into ``root`` (windows/ and run.csv)."""
    from service.cli import main as lubmon

    windows, table = root / "windows", root / "run.csv"
    argv = ["simulate", "--scenario", "paper-simulation", "--seed", str(seed), "--out", str(table)]
    if lubmon([*argv, "--windows", str(windows)]) != 0:
        raise RuntimeError(f"lubmon {' '.join(argv)} failed")
    start = datetime.fromisoformat(json.loads((windows / "index.json").read_text())["start"])
    return SimulatedRun(windows, table, start)


def replay_windows(
    base: str,
    asset_id: str,
    directory: Path,
    *,
    event_before: int | None = None,
    key: str | None = None,
    name: str | None = None,
) -> Replayed:
    """Create ``asset_id`` (default calibration) and post every sample of ``directory`` to it."""
    index = json.loads((directory / "index.json").read_text())
    post_json(base, "/v1/assets", {"asset_id": asset_id, "name": name or asset_id}, key)
    stages: list[str] = []
    event_at = None
    quoted = urllib.parse.quote(asset_id, safe="")
    for k, entry in enumerate(index["samples"]):
        sidecar = json.loads((directory / entry["sidecar"]).read_text())
        when = sidecar["measured_at"]
        if event_before is not None and k == event_before:
            event = {"event_id": "relube-1", "occurred_at": when, "action": "relubrication", "note": "replay"}
            post_json(base, f"/v1/assets/{quoted}/events", event, key)
            event_at = when
        film = {"reading_id": f"f{k:03d}", "measured_at": when, "thickness_m": sidecar["film"]["thickness_m"]}
        post_json(base, f"/v1/assets/{quoted}/film", film, key)
        rough = sidecar["roughness"]
        heights = np.fromfile(directory / rough["file"], dtype="<f4").astype(float)
        profile = {
            "reading_id": f"r{k:03d}",
            "measured_at": when,
            "spacing_m": rough["spacing_m"],
            "heights_m": heights.tolist(),
        }
        post_json(base, f"/v1/assets/{quoted}/roughness", profile, key)
        vib = sidecar["vibration"]
        query = urllib.parse.urlencode(
            {
                "sample_rate_hz": vib["sample_rate_hz"],
                "dtype": vib["dtype"],
                "unit": vib["unit"],
                "measured_at": when,
                "reading_id": f"v{k:03d}",
            }
        )
        window = (directory / vib["file"]).read_bytes()
        request(
            base,
            "POST",
            f"/v1/assets/{quoted}/vibration?{query}",
            body=window,
            content_type="application/octet-stream",
            key=key,
        )
        stages.append(sidecar["stage"])
    return Replayed(samples=len(stages), true_stages=stages, event_at=event_at)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base")
    parser.add_argument("asset_id")
    parser.add_argument("windows", type=Path)
    parser.add_argument("--event-before", type=int)
    parser.add_argument("--key")
    parser.add_argument("--name")
    args = parser.parse_args(argv)
    done = replay_windows(
        args.base, args.asset_id, args.windows, event_before=args.event_before, key=args.key, name=args.name
    )
    print(f"posted {done.samples} samples to {args.asset_id}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
