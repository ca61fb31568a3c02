"""``lubmon simulate`` through service.cli.main: CSV, figure, raw-data windows and their replay."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from models.features.ultrasonic import film_thickness_passthrough
from service.cli import main
from service.cli.calibrate import read_csv_columns

SHORT = ["--speed-steps", "3", "--roughness-steps", "4"]


def _simulate(tmp_path: Path, *extra: str) -> Path:
    out = tmp_path / "run.csv"
    assert main(["simulate", "--scenario", "paper-simulation", "--seed", "3", "--out", str(out), *extra]) == 0
    return out


def test_csv_has_the_issue_columns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cols = read_csv_columns(_simulate(tmp_path, *SHORT))
    required = [
        "sample",
        "stage",
        "speed_m_s",
        "load_n",
        "sq_m",
        "oft_m",
        "wsr_m",
        "contact_area_ratio",
        "contact_load_ratio",
        "friction_coefficient",
        "crf_hz",
        "crfa",
    ]
    assert set(required) <= set(cols)
    assert "time_s" in cols
    assert cols["sample"] == ["1", "2", "3", "4", "5", "6", "7"]
    assert cols["stage"] == ["good_lubrication"] * 3 + ["normal_wear"] * 2 + ["severe_wear"] * 2
    captured = capsys.readouterr()
    assert "simulating paper-simulation" in captured.err  # the tqdm bar
    assert "7 samples" in captured.out


def test_options_move_the_stage_boundaries(tmp_path: Path) -> None:
    # 2 speed steps and 6 roughness steps of 0.68 um: 0.6, 1.28, 1.96 normal; 2.64, 3.32, 4.0 severe
    base = read_csv_columns(_simulate(tmp_path, "--speed-steps", "2", "--roughness-steps", "6"))
    assert base["stage"] == ["good_lubrication"] * 2 + ["normal_wear"] * 3 + ["severe_wear"] * 3
    # at 300 N the film is 7 % thicker and 2.64 um (lambda 0.287) is still normal wear
    low = read_csv_columns(
        _simulate(tmp_path, "--speed-steps", "2", "--roughness-steps", "6", "--load", "300")
    )
    assert low["stage"] == ["good_lubrication"] * 2 + ["normal_wear"] * 4 + ["severe_wear"] * 2
    assert set(low["load_n"]) == {"300.0"}


def test_windows_replay_gives_the_csv_values_exactly(tmp_path: Path) -> None:
    from models.features.roughness import profile_roughness
    from models.features.vibration import vibration_features

    out = _simulate(tmp_path, *SHORT, "--windows", str(tmp_path / "w"))
    cols = read_csv_columns(out)
    index = json.loads((tmp_path / "w" / "index.json").read_text())
    assert index["scenario"] == "paper-simulation"
    assert index["seed"] == 3
    assert index["feature_settings"]["vibration"]["version"] == "vibration-1"
    assert len(index["samples"]) == 7
    for j, entry in enumerate(index["samples"]):
        side = json.loads((tmp_path / "w" / entry["sidecar"]).read_text())
        assert side["sample"] == j + 1
        assert side["stage"] == cols["stage"][j]
        assert side["time_s"] == float(cols["time_s"][j])
        assert side["measured_at"].startswith("2025-01-01T")
        vib, rough, film = side["vibration"], side["roughness"], side["film"]
        assert vib["unit"] == "m/s2"
        assert vib["sample_rate_hz"] == 25600.0
        window = np.fromfile(tmp_path / "w" / vib["file"], dtype="<f4")
        assert window.size == vib["n_samples"] == 4 * 25600
        features = vibration_features(window, vib["sample_rate_hz"], unit=vib["unit"])
        # the service fed these bytes computes the CSV's numbers bit for bit (repr round trip)
        assert features.crf_hz == float(cols["crf_hz"][j])
        assert features.crfa == float(cols["crfa"][j])
        profile = np.fromfile(tmp_path / "w" / rough["file"], dtype="<f4")
        assert profile.size == rough["n_points"]
        assert profile_roughness(profile, rough["spacing_m"]).rq_m == float(cols["wsr_m"][j])
        assert film_thickness_passthrough(film["thickness_m"]).thickness_m == float(cols["oft_m"][j])


def test_plot_is_a_png(tmp_path: Path) -> None:
    png = tmp_path / "fig6.png"
    _simulate(tmp_path, *SHORT, "--plot", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 10_000


def test_rig_scenario(tmp_path: Path) -> None:
    out = tmp_path / "rig.csv"
    assert main(["simulate", "--scenario", "paper-rig", "--out", str(out)]) == 0
    stages = read_csv_columns(out)["stage"]
    assert (stages.count("good_lubrication"), stages.count("normal_wear"), stages.count("severe_wear")) == (
        10,
        5,
        6,
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--scenario", "paper-rig", "--speed-steps", "5"], "speed_steps does not apply"),
        (["--scenario", "paper-simulation", "--roughness-steps", "1"], "roughness_steps must be an integer"),
        (["--scenario", "paper-simulation", "--seed", "-2"], "seed must be a non-negative integer"),
        (
            ["--scenario", "paper-simulation", "--start", "yesterday"],
            "--start: 'yesterday' is not an ISO 8601 / RFC 3339 time such as 2025-06-01T00:00:00Z",
        ),
    ],
)
def test_bad_options_exit_2_with_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    out = tmp_path / "x.csv"
    assert main(["simulate", *argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def _unusable_outputs(tmp_path: Path) -> list[tuple[list[str], str]]:
    a_file = tmp_path / "sim.csv"
    a_file.write_text("not a directory\n")
    return [
        (["--out", str(a_file / "s.csv")], f"--out {a_file / 's.csv'}: {a_file} is not a directory"),
        (["--out", str(tmp_path)], f"--out {tmp_path}: is a directory, not a file"),
        (
            ["--out", str(tmp_path / "s.csv"), "--plot", str(tmp_path / "s2.xyz")],
            "unsupported file type '.xyz'",
        ),
        (
            ["--out", str(tmp_path / "s.csv"), "--windows", str(a_file)],
            f"--windows {a_file}: exists and is not a directory",
        ),
    ]


def test_outputs_are_checked_before_simulating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import models.degradation

    def must_not_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("simulated although an output cannot be written")

    monkeypatch.setattr(models.degradation, "simulate", must_not_run)
    for outputs, message in _unusable_outputs(tmp_path):
        before = sorted(tmp_path.rglob("*"))
        assert main(["simulate", "--scenario", "paper-simulation", *outputs]) == 2, outputs
        err = capsys.readouterr().err
        assert message in err
        assert err.count("\n") == 1  # the message alone: no progress bar, no traceback
        assert sorted(tmp_path.rglob("*")) == before  # a failing run writes nothing


def test_an_invalid_option_prints_no_progress_bar(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("simulate", "calibrate"):
        argv = [command, "--scenario", "paper-simulation", "--load", "-5", "--out", str(tmp_path / "x")]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err == f"lubmon {command}: load_n must be a positive finite number, got -5.0\n"
    assert not (tmp_path / "x").exists()
