"""``lubmon calibrate``: from labelled data, from a scenario, and the shipped default artifact."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import pytest

from models.identification import calibration_from_json, load_default_calibration
from service.cli import main

ROOT = Path(__file__).resolve().parents[3]
DATA = ROOT / "tests" / "data" / "synthetic_paper_simulation_seed0.csv"
SHIPPED = ROOT / "models" / "identification" / "data" / "default_calibration.json"


def test_calibrate_from_labelled_data(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--data", str(DATA), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    cal = calibration_from_json(out.read_text())
    prov = cal.provenance
    assert prov["source"] == "data"
    assert prov["data_sha256"] == hashlib.sha256(DATA.read_bytes()).hexdigest()
    assert prov["n_samples"] == 56
    assert prov["sample_interval_s"] == 300.0
    assert {"lubmon_version", "created_at"} <= set(prov)


def _numbers_close(a: Any, b: Any, path: str = "") -> None:
    """Equal structure and strings, numbers equal to 1e-9 relative (see the regeneration test)."""
    if isinstance(a, dict):
        assert isinstance(b, dict), path
        assert set(a) == set(b), path
        for k in a:
            _numbers_close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list), path
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _numbers_close(x, y, f"{path}[{k}]")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert b == pytest.approx(a, rel=1e-9, abs=1e-300), path
    else:
        assert a == b, path


def test_regenerating_the_shipped_default_gives_the_same_parameters(tmp_path: Path) -> None:
    # The shipped artifact is `lubmon calibrate --scenario paper-simulation --seed 0`. On this machine a
    # regeneration reproduces it bit for bit (same calibration_id); the comparison allows 1e-9
    # relative so that another BLAS/FFT build, whose round-off moves the EHL and FFT results at the
    # 1e-15 level, still passes while any change of the physics (>= 1e-6) fails.
    shipped = json.loads(SHIPPED.read_text())
    prov = shipped["provenance"]
    assert prov["source"] == "scenario"
    assert prov["scenario"] == "paper-simulation"
    out = tmp_path / "regenerated.json"
    argv = ["calibrate", "--scenario", "paper-simulation", "--seed", str(prov["seed"]), "--out", str(out)]
    assert main(argv) == 0
    regenerated = json.loads(out.read_text())
    strip = {"provenance", "calibration_id"}
    _numbers_close(
        {k: v for k, v in shipped.items() if k not in strip},
        {k: v for k, v in regenerated.items() if k not in strip},
    )
    _numbers_close(prov["physics_inputs"], regenerated["provenance"]["physics_inputs"])
    # the feature settings (versions) the indicators assume travel with the artifact
    assert shipped["feature_settings"]["vibration"]["version"] == "vibration-1"
    assert shipped["feature_settings"]["roughness"]["version"] == "roughness-1"
    assert load_default_calibration().fingerprint == shipped["calibration_id"]


def test_scenario_without_the_simulation_fails_clearly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "models.degradation", None)  # import raises ModuleNotFoundError
    code = main(
        ["calibrate", "--scenario", "paper-simulation", "--seed", "3", "--out", str(tmp_path / "c.json")]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "models.degradation" in err
    assert "--data" in err
    assert not (tmp_path / "c.json").exists()


def test_scenario_with_a_simulation_lacking_simulate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "models.degradation", types.ModuleType("models.degradation"))
    assert main(["calibrate", "--scenario", "paper-rig", "--out", str(tmp_path / "c.json")]) == 2
    assert "has no simulate(" in capsys.readouterr().err


def test_scenario_runs_the_simulation_with_the_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "c.json"
    argv = ["calibrate", "--scenario", "paper-simulation", "--seed", "7", "--load", "300"]
    argv += ["--speed-steps", "4", "--roughness-steps", "6"]
    assert main([*argv, "--out", str(out)]) == 0
    assert "simulating paper-simulation" in capsys.readouterr().err  # the tqdm bar
    cal = calibration_from_json(out.read_text())
    prov = cal.provenance
    assert prov["source"] == "scenario"
    assert prov["seed"] == 7
    assert prov["n_samples"] == 10
    # the options as given (None: the scenario's default) and the physics they resolved to
    assert prov["options"] == {"load_n": 300.0, "speed_steps": 4, "roughness_steps": 6}
    physics = prov["physics_inputs"]
    assert physics["load_n"] == 300.0
    assert physics["speed_steps"] == 4
    assert physics["roughness_steps"] == 6
    assert physics["seed"] == 7
    assert physics["window_s"] == 4.0
    assert {"lubmon_version", "created_at"} <= set(prov)
    assert cal.feature_settings["vibration"]["sample_rate_hz"] == 25600.0
    # at 300 N the CRF of full contact is lower (F^(1/6)): the ranges are the load's own
    assert cal.fingerprint != load_default_calibration().fingerprint


def test_scenario_option_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["calibrate", "--scenario", "paper-rig", "--speed-steps", "4", "--out", str(tmp_path / "c.json")]
    assert main(argv) == 2
    assert "speed_steps does not apply" in capsys.readouterr().err
    assert not (tmp_path / "c.json").exists()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--seed", "0"], "--seed applies to --scenario only"),  # even the default, given on purpose
        (["--seed", "5", "--load", "300"], "--seed, --load apply to --scenario only"),
        (["--roughness-steps", "9"], "--roughness-steps applies to --scenario only"),
    ],
)
def test_scenario_options_with_data_are_refused_not_ignored(
    options: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "c.json"
    assert main(["calibrate", "--data", str(DATA), *options, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_bad_data_fails_with_a_message(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("sample,stage,oft_m\n1,good_lubrication,1e-6\n")
    assert main(["calibrate", "--data", str(bad), "--out", str(tmp_path / "c.json")]) == 2
    assert "lacks the indicator column(s) wsr_m, crf_hz, crfa" in capsys.readouterr().err


def test_cli_modules_import_no_numpy() -> None:
    # `lubmon --help` stays fast: the command modules import the science only in their handlers
    modules = "service.cli.calibrate, service.cli.evaluate, service.cli.simulate"
    code = f"import sys, {modules}; print('numpy' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert res.stdout.strip() == "False"


def test_feature_settings_are_stored_and_identify_the_calibration(tmp_path: Path) -> None:
    settings = tmp_path / "features.json"
    settings.write_text(json.dumps({"vibration": {"version": 2, "nperseg": 4096}}))
    out = tmp_path / "c.json"
    assert (
        main(["calibrate", "--data", str(DATA), "--out", str(out), "--feature-settings", str(settings)]) == 0
    )
    cal = calibration_from_json(out.read_text())
    assert cal.feature_settings == {"vibration": {"version": 2, "nperseg": 4096}}
    # the indicators mean something else under other feature settings: another calibration identity
    assert cal.fingerprint != load_default_calibration().fingerprint
    settings.write_text("[1, 2]")
    assert (
        main(["calibrate", "--data", str(DATA), "--out", str(out), "--feature-settings", str(settings)]) == 2
    )
