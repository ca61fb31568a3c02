"""``lubmon calibrate``: build a calibration artifact for the stage classifier.

Two sources, one builder (models.identification.build_calibration):

* ``--scenario paper-simulation|paper-rig --seed S``: run lubmon's own degradation simulation
  (``models.degradation.simulate``, imported only when needed) with the scenario options
  ``--load``, ``--speed-steps`` and ``--roughness-steps``, as a user calibrates for their own
  operating point. The provenance records the scenario, seed, options and the run's full physics
  inputs; the artifact's ``feature_settings`` are the run's (vibration and roughness settings
  versions, window length and sample rate) unless ``--feature-settings`` gives others;
* ``--data LABELLED.csv``: a user's own labelled indicator data, as the paper does with its rig.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import importlib
import io
import json
import sys
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from service.cli._files import check_output_file, read_input_text
from service.cli.simulate import (
    SCENARIOS,
    add_scenario_options,
    run_scenario,
    scenario_options_given,
    seed_of,
)


class SimulationUnavailableError(RuntimeError):
    """models.degradation is missing or does not offer the interface calibrate needs."""


def read_csv_columns(path: Path, option: str = "--data") -> dict[str, list[str]]:
    """Read a CSV file with a header row into columns of strings (empty cells stay empty).

    Raises ValueError naming ``option`` and the path when the file cannot be read, is not UTF-8 text,
    is empty or has no row after the header: every command that reads samples refuses those alike.
    """
    reader = csv.reader(io.StringIO(read_input_text(path, option, "CSV"), newline=""))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise ValueError(f"{option} {path}: the file is empty") from None
    cols: dict[str, list[str]] = {h: [] for h in header}
    rows = 0
    for line, row in enumerate(reader, start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise ValueError(f"{path}:{line}: {len(row)} fields, the header has {len(header)}")
        for h, v in zip(header, row, strict=True):
            cols[h].append(v)
        rows += 1
    if rows == 0:
        raise ValueError(f"{option} {path}: no samples, only a header row")
    return cols


def resolve_simulate() -> Callable[..., Any]:
    """``models.degradation.simulate``, imported now; SimulationUnavailableError if it is missing."""
    try:
        degradation = importlib.import_module("models.degradation")
    except ModuleNotFoundError as exc:
        if exc.name not in ("models.degradation", "models"):
            raise
        raise SimulationUnavailableError(
            "lubmon calibrate --scenario needs the degradation simulation (models.degradation), which "
            "this installation does not have; calibrate from labelled data with --data LABELLED.csv"
        ) from None
    simulate = getattr(degradation, "simulate", None)
    if not callable(simulate):
        raise SimulationUnavailableError(
            "models.degradation has no simulate(scenario, seed=..., load_n=..., speed_steps=..., "
            "roughness_steps=..., progress=...) function, which lubmon calibrate --scenario calls"
        )
    return simulate  # type: ignore[no-any-return]


def simulate_run(
    scenario: str,
    *,
    seed: int,
    load_n: float | None = None,
    speed_steps: int | None = None,
    roughness_steps: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Any:
    """Run ``models.degradation.simulate`` and return its DegradationRun.

    Options left as None keep the scenario's own defaults (the paper's). The run offers
    ``to_columns()`` (the table), ``physics_inputs()`` and ``settings.feature_settings()``.
    """
    simulate = resolve_simulate()
    return simulate(
        scenario,
        seed=seed,
        load_n=load_n,
        speed_steps=speed_steps,
        roughness_steps=roughness_steps,
        progress=progress,
    )


def _lubmon_version() -> str:
    try:
        from importlib.metadata import version

        return version("lubmon")
    except Exception:  # not installed as a distribution: fall back to the package's own version
        import models

        return str(models.__version__)


def write_calibration(
    columns: Mapping[str, Sequence[object]],
    out: Path,
    *,
    provenance: dict[str, Any],
    sample_interval_s: float,
    feature_settings: Mapping[str, Any] | None = None,
    created_at: str | None = None,
) -> Any:
    """Build a calibration from labelled columns and write it as JSON; returns the Calibration."""
    from models.identification import build_calibration, calibration_to_json
    from models.identification.tables import labelled_samples_from_columns

    samples = labelled_samples_from_columns(columns, sample_interval_s=sample_interval_s)
    prov = dict(provenance)
    prov.setdefault("lubmon_version", _lubmon_version())
    prov["created_at"] = created_at or datetime.now(UTC).isoformat(timespec="seconds")
    prov["sample_interval_s"] = sample_interval_s
    prov["n_samples"] = int(samples.stages.size)
    cal = build_calibration(samples, feature_settings=feature_settings, provenance=prov)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(calibration_to_json(cal))
    return cal


def _handle(args: argparse.Namespace) -> int:
    from models.exceptions import ConvergenceError, ModelInputError

    out = Path(args.out)
    simulated_settings: dict[str, Any] | None = None
    try:
        # Everything the command line names is checked before the work, so a mistake costs no run.
        check_output_file(out, "--out")
        given_settings = None
        if args.feature_settings:
            settings_path = Path(args.feature_settings)
            try:
                given_settings = json.loads(read_input_text(settings_path, "--feature-settings", "JSON"))
            except json.JSONDecodeError as exc:
                raise ValueError(f"--feature-settings {settings_path}: not JSON ({exc})") from None
            if not isinstance(given_settings, dict):
                raise ValueError("--feature-settings must hold a JSON object")
        if args.data is not None:
            given = scenario_options_given(args)
            if given:
                what = f"{given[0]} applies" if len(given) == 1 else f"{', '.join(given)} apply"
                raise ValueError(f"{what} to --scenario only; --data gives the samples itself")
            path = Path(args.data)
            columns: Mapping[str, Sequence[object]] = read_csv_columns(path)
            provenance: dict[str, Any] = {
                "source": "data",
                "data_file": path.name,
                "data_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            }
        else:
            resolve_simulate()  # fail before drawing a progress bar
            run = run_scenario(args)
            columns = run.to_columns()
            provenance = {
                "source": "scenario",
                "scenario": args.scenario,
                "seed": seed_of(args),
                "options": {
                    "load_n": args.load,
                    "speed_steps": args.speed_steps,
                    "roughness_steps": args.roughness_steps,
                },
                "physics_inputs": run.physics_inputs(),
            }
            simulated_settings = run.settings.feature_settings()
        feature_settings = simulated_settings if given_settings is None else given_settings
        cal = write_calibration(
            columns,
            out,
            provenance=provenance,
            sample_interval_s=args.sample_interval_s,
            feature_settings=feature_settings,
        )
    except SimulationUnavailableError as exc:
        print(f"lubmon calibrate: {exc}", file=sys.stderr)
        return 2
    except (ModelInputError, ValueError, OSError) as exc:
        print(f"lubmon calibrate: {exc}", file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        print(f"lubmon calibrate: the EHL solver did not converge: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {out} (calibration_id {cal.fingerprint[:12]}, {cal.provenance['n_samples']} samples)")
    return 0


def register(subparsers: Any) -> None:
    """Add the ``calibrate`` command."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "calibrate",
        help="build a stage-classifier calibration artifact (JSON)",
        description=(
            "Build the calibration artifact of the stage classifier (both the paper's method and the "
            "default one): normalisation ranges, per-stage membership and likelihood parameters, the "
            "filter prior and provenance. From lubmon's own degradation simulation (--scenario, with "
            "the operating point of your asset: --load, step counts) or from your own labelled "
            "indicator data (--data CSV with columns stage, oft_m, wsr_m, crf_hz, crfa and optionally "
            "sample, time_s, run)."
        ),
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", choices=SCENARIOS, help="simulate this degradation scenario")
    src.add_argument("--data", metavar="LABELLED.csv", help="labelled indicator data (CSV)")
    p.add_argument("--out", required=True, metavar="FILE.json", help="where to write the artifact")
    add_scenario_options(p)
    p.add_argument(
        "--sample-interval-s",
        type=float,
        default=300.0,
        metavar="S",
        help="time between samples without a time_s column [s] (default 300, one rig test of the paper)",
    )
    p.add_argument(
        "--feature-settings",
        metavar="SETTINGS.json",
        help="JSON object of the feature settings (versions) the indicators assume; stored as given",
    )
    p.set_defaults(handler=_handle)
