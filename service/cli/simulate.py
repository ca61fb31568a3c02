"""``lubmon simulate``: run a degradation scenario and write its indicators, figure and raw data.

The science is ``models.degradation.simulate`` (imported only in the handler); this module writes
what it returns:

* ``--out FILE.csv``: one row per sample (``models.degradation.COLUMNS``), floats by their shortest
  round-trip repr, so a reader gets the simulated numbers bit for bit;
* ``--plot FILE.png``: the four indicators against the sample number with the stages shaded (cf.
  the paper's Fig. 6);
* ``--windows DIR``: the raw data the indicators were computed from, so that the service can be fed
  them and must give the same indicators. Per sample ``sample_NNN.f32`` (the accelerometer window,
  little-endian float32), ``sample_NNN_profile.f32`` (the measured roughness profile, little-endian
  float32 heights in m) and ``sample_NNN.json`` (sample rate, unit, spacing, film thickness, time,
  stage and the indicator values they give); ``index.json`` lists them with the run's provenance.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from service.cli._files import check_output_dir, check_output_file
from service.cli._plots import PLOT_SUFFIXES, STAGE_COLOURS, plot_indicators

SCENARIOS = ("paper-simulation", "paper-rig")
#: Nominal start of a simulated run: sample times are offsets from it in the sidecars.
DEFAULT_START = "2025-01-01T00:00:00+00:00"


def csv_cell(value: object) -> str:
    """A CSV cell that reads back to the same value (floats by their shortest round-trip repr)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_columns_csv(path: Path, columns: Mapping[str, Sequence[object]]) -> None:
    """Write columns of equal length as a CSV file with a header row."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(list(columns))
        writer.writerows(zip(*[[csv_cell(v) for v in col] for col in columns.values()], strict=True))


def write_windows(directory: Path, run: Any, start: datetime) -> list[Path]:
    """Each sample's raw data (float32 files) and sidecar JSON, plus ``index.json``; returns the sidecars."""
    from models.degradation import WINDOW_UNIT

    directory.mkdir(parents=True, exist_ok=True)
    settings = run.settings
    sidecars = []
    entries = []
    for s in run.samples:
        stem = f"sample_{s.sample:03d}"
        window_file, profile_file = f"{stem}.f32", f"{stem}_profile.f32"
        s.acceleration_m_s2.astype("<f4").tofile(directory / window_file)
        s.profile.heights_m.astype("<f4").tofile(directory / profile_file)
        sidecar = {
            "sample": s.sample,
            "time_s": s.time_s,
            "measured_at": (start + timedelta(seconds=s.time_s)).isoformat(),
            "stage": s.stage,
            "phase": s.phase,
            "vibration": {
                "file": window_file,
                "dtype": "float32",
                "byte_order": "little",
                "n_samples": int(s.acceleration_m_s2.size),
                "sample_rate_hz": settings.sample_rate_hz,
                "unit": WINDOW_UNIT,
                "settings_version": settings.vibration.version,
                "crf_hz": s.crf_hz,
                "crfa": s.crfa,
            },
            "roughness": {
                "file": profile_file,
                "dtype": "float32",
                "byte_order": "little",
                "kind": "profile",
                "n_points": int(s.profile.heights_m.size),
                "spacing_m": s.profile.spacing_m,
                "unit": "m",
                "settings_version": settings.roughness.version,
                "wsr_m": s.wsr_m,
            },
            "film": {"thickness_m": s.oft_m, "source": "thickness"},
        }
        path = directory / f"{stem}.json"
        path.write_text(json.dumps(sidecar, indent=2) + "\n")
        sidecars.append(path)
        entries.append({"sample": s.sample, "stage": s.stage, "sidecar": path.name})
    index = {
        "scenario": run.scenario.name,
        "seed": run.seed,
        "start": start.isoformat(),
        "physics_inputs": run.physics_inputs(),
        "feature_settings": settings.feature_settings(),
        "samples": entries,
    }
    (directory / "index.json").write_text(json.dumps(index, indent=2) + "\n")
    return sidecars


def run_scenario(args: argparse.Namespace) -> Any:
    """Run ``models.degradation.simulate`` for the parsed options with a tqdm bar on stderr."""
    from tqdm import tqdm

    from models.degradation import simulate

    # The bar starts with the first sample, after simulate has checked the scenario, its options and
    # the seed: an invalid option gives its message alone, without an empty bar drawn before it.
    bar: Any = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(desc=f"simulating {args.scenario}", unit="sample", file=sys.stderr)
        bar.total = total
        bar.n = done
        bar.refresh()

    try:
        return simulate(
            args.scenario,
            seed=seed_of(args),
            load_n=args.load,
            speed_steps=args.speed_steps,
            roughness_steps=args.roughness_steps,
            progress=progress,
        )
    finally:
        if bar is not None:
            bar.close()


def parse_start(text: str) -> datetime:
    """The ``--start`` time (UTC when it has no offset); ValueError in words a user understands."""
    try:
        start = datetime.fromisoformat(text)
    except ValueError:
        raise ValueError(
            f"--start: {text!r} is not an ISO 8601 / RFC 3339 time such as 2025-06-01T00:00:00Z"
        ) from None
    return start if start.tzinfo is not None else start.replace(tzinfo=UTC)


def _handle(args: argparse.Namespace) -> int:
    from models.exceptions import ConvergenceError, ModelInputError

    try:
        start = parse_start(args.start)
        # Every output is checked before the run, so a mistyped path costs no simulation and a failing
        # run writes nothing.
        out = Path(args.out)
        check_output_file(out, "--out")
        if args.plot:
            check_output_file(Path(args.plot), "--plot", suffixes=PLOT_SUFFIXES)
        if args.windows:
            check_output_dir(Path(args.windows), "--windows")
        run = run_scenario(args)
        write_columns_csv(out, run.to_columns())
        written = [str(out)]
        if args.plot:
            stages = run.stages()
            counts = ", ".join(f"{stages.count(s)} {s.replace('_', ' ')}" for s in STAGE_COLOURS)
            title = f"lubmon simulate --scenario {args.scenario} --seed {seed_of(args)}: {counts}"
            plot_indicators(run.to_columns(), Path(args.plot), title)
            written.append(args.plot)
        if args.windows:
            write_windows(Path(args.windows), run, start)
            written.append(f"{args.windows}/ (one window per sample)")
    except (ModelInputError, ValueError, OSError) as exc:
        print(f"lubmon simulate: {exc}", file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        print(f"lubmon simulate: the EHL solver did not converge: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {', '.join(written)} ({len(run.samples)} samples)")
    return 0


SCENARIO_OPTIONS = ("seed", "load", "speed_steps", "roughness_steps")


def seed_of(args: argparse.Namespace) -> int:
    """``--seed``, 0 when not given (None marks "not given", so that calibrate --data can tell)."""
    return 0 if args.seed is None else int(args.seed)


def scenario_options_given(args: argparse.Namespace) -> list[str]:
    """The scenario options given on the command line, as ``--name``."""
    return ["--" + name.replace("_", "-") for name in SCENARIO_OPTIONS if getattr(args, name) is not None]


def add_scenario_options(parser: argparse.ArgumentParser) -> None:
    """The scenario options shared by ``simulate`` and ``calibrate``."""
    parser.add_argument(
        "--seed", type=int, default=None, help="seed of the surfaces and vibration noise (default 0)"
    )
    parser.add_argument(
        "--load",
        type=float,
        default=None,
        metavar="N",
        help="normal load [N] (default 500; paper-rig: the wear-phase load and the end of the ramp)",
    )
    parser.add_argument(
        "--speed-steps",
        type=int,
        default=None,
        metavar="K",
        help="steps of the speed phase (paper-simulation only; default 21)",
    )
    parser.add_argument(
        "--roughness-steps",
        type=int,
        default=None,
        metavar="K",
        help="steps of the roughness phase (default 35; paper-rig: 11, Table 3, interpolated for others)",
    )


def register(subparsers: Any) -> None:
    """Add the ``simulate`` command."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "simulate",
        help="simulate a lubrication degradation scenario (mixed EHL + contact dynamics)",
        description=(
            "Run one of the paper's degradation protocols through lubmon's own physics (line-contact "
            "mixed EHL, contact dynamics, the feature chains) and write one row per sample: the stage, "
            "the operating point, the oil film thickness (OFT), wear surface roughness (WSR), contact "
            "ratios, friction, contact resonance frequency (CRF) and its amplitude (CRFA). "
            "paper-simulation is Table 2 (21 speed steps 4 -> 2 m/s at Sq 0.5 um, then 35 roughness steps "
            "0.6 -> 4 um at 2 m/s, 500 N); paper-rig is Table 3 (a load ramp 50 -> 500 N, then 11 ring "
            "samples of growing roughness). Stages come from each sample's physics (its phase and its "
            "film-thickness ratio against a stated threshold), so --load and the step counts move the "
            "boundaries. Documented in docs/science/degradation.md."
        ),
    )
    p.add_argument("--scenario", choices=SCENARIOS, required=True, help="the protocol to simulate")
    add_scenario_options(p)
    p.add_argument("--out", required=True, metavar="FILE.csv", help="where to write the table (CSV)")
    p.add_argument(
        "--plot", metavar="FILE.png", help="also write the indicator figure (cf. the paper's Fig. 6)"
    )
    p.add_argument(
        "--windows",
        metavar="DIR",
        help="also write each sample's accelerometer window and roughness profile (float32) with a sidecar",
    )
    p.add_argument(
        "--start",
        default=DEFAULT_START,
        metavar="ISO8601",
        help=f"nominal start time of the run for the sidecars' measured_at (default {DEFAULT_START})",
    )
    p.set_defaults(handler=_handle)
