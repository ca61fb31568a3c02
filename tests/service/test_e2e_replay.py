"""Acceptance 1: a ``paper-simulation`` run replayed through the API gives the stage history that
``lubmon evaluate --predictions`` computes offline for the same data, on SQLite and on PostgreSQL.

The data are what lubmon's own tools write: ``lubmon calibrate --scenario paper-simulation --seed 1``
gives the calibration, and ``lubmon simulate --scenario paper-simulation --seed 2 --windows DIR`` gives
the replayed run: per sample, the accelerometer window (float32), the roughness profile (float32) and
the film thickness, with the indicators the simulation computed from them. The harness posts, for every
sample, the film reading, the roughness profile and the binary window to one asset (the service computes
the features), and the same run's indicator table through ``/indicators`` (one batch) to another asset.
A maintenance event sits in the middle of the run and starts the classifier afresh on both assets.

The stored histories must equal ``lubmon evaluate --predictions`` on the same table: statuses and
stages exactly, and the service's features must equal the simulation's (the simulation computes them
from the very float32 data it writes, with the same feature functions and settings).
"""

from __future__ import annotations

import csv
import json
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from models.identification import STAGES, assess_sequence, calibration_from_dict
from service.cli import main as lubmon

#: The maintenance event is placed just before this sample (0-based row of the run).
RESET_AT = 24
INDICATORS = ("oft_m", "wsr_m", "crf_hz", "crfa")


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The calibration artifact (seed 1) and the replayed run (seed 2) with its sidecars."""
    directory = tmp_path_factory.mktemp("paper-simulation")
    calibration = directory / "calibration.json"
    assert (
        lubmon(["calibrate", "--scenario", "paper-simulation", "--seed", "1", "--out", str(calibration)]) == 0
    )
    table, windows = directory / "run.csv", directory / "windows"
    command = ["simulate", "--scenario", "paper-simulation", "--seed", "2", "--out", str(table)]
    assert lubmon([*command, "--windows", str(windows)]) == 0
    index = json.loads((windows / "index.json").read_text())
    sidecars = [json.loads((windows / entry["sidecar"]).read_text()) for entry in index["samples"]]
    rows = read_csv(table)
    assert [int(row["sample"]) for row in rows] == [s["sample"] for s in sidecars]
    return {
        "artifact": json.loads(calibration.read_text()),
        "rows": rows,
        "sidecars": sidecars,
        "windows": windows,
        "directory": directory,
    }


def evaluate_predictions(
    directory: Path, artifact: dict[str, Any], rows: list[dict[str, str]], method: str
) -> Any:
    """``lubmon evaluate --predictions`` on the simulated table, the maintenance event starting run 1."""
    calibration = directory / f"calibration-{method}.json"
    calibration.write_text(json.dumps(artifact))
    data = directory / f"data-{method}.csv"
    with data.open("w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(["sample", "time_s", "run", "stage", *INDICATORS])
        for k, row in enumerate(rows):
            writer.writerow(
                [
                    row["sample"],
                    row["time_s"],
                    int(k >= RESET_AT),
                    row["stage"],
                    *(row[f] for f in INDICATORS),
                ]
            )
    predictions = directory / f"predictions-{method}.csv"
    command = ["evaluate", "--calibration", str(calibration), "--data", str(data), "--method", method]
    assert lubmon([*command, "--predictions", str(predictions)]) == 0
    return read_csv(predictions)


def post_raw_run(api: Any, asset: str, simulated: dict[str, Any]) -> None:
    """Film, roughness and the binary window of every sample, as a plant gateway would post them."""
    windows: Path = simulated["windows"]
    for k, sidecar in enumerate(simulated["sidecars"]):
        when = datetime.fromisoformat(sidecar["measured_at"])
        stamp = when.isoformat()
        if k == RESET_AT:
            event = {
                "event_id": "relube",
                "occurred_at": (when - timedelta(seconds=1)).isoformat(),
                "action": "relubrication",
            }
            assert api.event(asset, event).status_code == 201
        film = {
            "reading_id": f"f{k:03d}",
            "measured_at": stamp,
            "thickness_m": sidecar["film"]["thickness_m"],
        }
        assert api.film(asset, film).status_code == 201
        rough = sidecar["roughness"]
        heights = np.fromfile(windows / rough["file"], dtype="<f4")
        assert heights.size == rough["n_points"]
        body = {
            "reading_id": f"p{k:03d}",
            "measured_at": stamp,
            "spacing_m": rough["spacing_m"],
            "heights_m": heights.tolist(),
        }
        response = api.roughness(asset, body)
        assert response.status_code == 201, response.text
        vibration = sidecar["vibration"]
        window = np.fromfile(windows / vibration["file"], dtype="<f4")
        assert window.size == vibration["n_samples"]
        response = api.window(
            asset,
            window,
            stamp,
            reading_id=f"w{k:03d}",
            sample_rate_hz=vibration["sample_rate_hz"],
            unit=vibration["unit"],
        )
        assert response.status_code == 201, response.text


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_simulated_run_through_the_api_equals_lubmon_evaluate(api: Any, simulated: dict[str, Any]) -> None:
    artifact, rows = simulated["artifact"], simulated["rows"]
    assert api.client.put("/v1/calibrations/paper-sim", json=artifact).status_code == 201
    limits = {"film_max_age_s": 300, "roughness_max_age_s": 300}
    assert api.create_asset("raw", calibration="paper-sim", **limits).status_code == 201
    assert api.create_asset("ind", calibration="paper-sim", method="paper").status_code == 201
    post_raw_run(api, "raw", simulated)
    first = datetime.fromisoformat(simulated["sidecars"][RESET_AT]["measured_at"]) - timedelta(seconds=1)
    event = {"event_id": "relube", "occurred_at": first.isoformat(), "action": "relubrication"}
    assert api.event("ind", event).status_code == 201
    batch = [
        {
            "reading_id": f"i{k:03d}",
            "measured_at": sidecar["measured_at"],
            **{f: float(row[f]) for f in INDICATORS},
        }
        for k, (row, sidecar) in enumerate(zip(rows, simulated["sidecars"], strict=True))
    ]
    response = api.indicators("ind", batch)  # placed by time around the event posted before it
    assert response.status_code == 201, response.text

    table = np.array([[float(row[f]) for f in INDICATORS] for row in rows])
    for asset, method in (("raw", "default"), ("ind", "paper")):
        history = api.all_history(asset, page=16)
        assessments = [item for item in history if item["type"] == "assessment"]
        assert [item["type"] for item in history].index("event") == RESET_AT
        assert [a["sequence"] for a in assessments] == list(range(1, len(rows) + 1))
        stored = np.array([[a["indicators"][f] for f in INDICATORS] for a in assessments])
        # The service computed the simulation's features from the same float32 data with the same
        # functions and settings, and JSON carries float64 exactly: equal to the bit.
        np.testing.assert_array_equal(stored, table)
        evaluated = evaluate_predictions(simulated["directory"], artifact, rows, method)
        assert [a["status"] for a in assessments] == [row["status"] for row in evaluated]
        assert [a["stage"] for a in assessments] == [row["predicted_stage"] or None for row in evaluated]
        # The offline batch gives the probabilities too: streaming == batch to 1e-12 (proved in the
        # identification tests to 1e-16; JSON keeps floats exactly).
        times = np.array([float(row["time_s"]) for row in rows])
        resets = np.arange(len(rows)) == RESET_AT
        offline = assess_sequence(calibration_from_dict(artifact), times, table, method=method, resets=resets)
        probabilities = np.array([[a["probabilities"][s] for s in STAGES] for a in assessments])
        np.testing.assert_allclose(probabilities, offline.probabilities, rtol=0, atol=1e-12)
        assert {a["stage"] for a in assessments} >= set(STAGES)  # the run does cross all three stages
        truth = [row["stage"] for row in rows]
        named = [(a["stage"], t) for a, t in zip(assessments, truth, strict=True) if a["stage"]]
        hits = sum(found == true for found, true in named)
        print(f"{asset} ({method}): {hits} of {len(named)} assessed samples name the simulated stage")
        if method == "default":
            # The harness means something: the default method names the true stage of nearly every
            # assessed sample (study_identification.py: 100 % held-out on this scenario).
            assert hits >= 0.9 * len(named)
