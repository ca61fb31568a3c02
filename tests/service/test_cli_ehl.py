"""``lubmon ehl`` through the real command entry point."""

from __future__ import annotations

import json
from typing import Any

import pytest

from models.lubrication import LineContact, RoughnessModel, solve_line_contact
from service.cli import main

REQUIRED = {
    "h_central_m",
    "h_min_m",
    "h_mean_hertz_m",
    "contact_area_ratio",
    "contact_load_ratio",
    "friction_coefficient",
    "max_pressure_pa",
    "hertz_half_width_m",
    "iterations",
    "converged",
}


def run_json(argv: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, object]:
    assert main(["ehl", *argv, "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1  # one JSON object on one line
    result: dict[str, object] = json.loads(out)
    return result


def test_defaults_are_the_paper_contact(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_json(["--speed", "2.0", "--viscosity", "roelands"], capsys)
    assert result.keys() >= REQUIRED
    assert result["converged"] is True
    direct = solve_line_contact(LineContact.paper_table1(), 2.0, viscosity="roelands")
    # Same solver, same inputs: identical to the last digit.
    assert result["h_central_m"] == direct.h_central_m
    assert result["hertz_half_width_m"] == pytest.approx(55.93e-6, rel=1e-4)  # REFERENCE.md b
    assert result["contact_area_ratio"] == 0.0  # smooth surfaces


def test_rough_contact(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--speed", "0.5", "--sq", "0.5e-6", "--seed", "3", "--slide-roll-ratio", "0.2", "--nodes", "400"]
    result = run_json(argv, capsys)
    rough = RoughnessModel.from_seed(0.5e-6, None, seed=3)
    direct = solve_line_contact(
        LineContact.paper_table1(), 0.5, roughness=rough, slide_roll_ratio=0.2, nodes=400
    )
    assert result["contact_area_ratio"] == direct.contact_area_ratio
    assert result["friction_coefficient"] == direct.friction_coefficient
    assert 0.0 < float(result["contact_load_ratio"]) < 1.0  # type: ignore[arg-type]


def test_every_option_is_passed_through(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "--load", "800", "--length", "0.02", "--radius", "0.01", "--speed", "1.5",
        "--e-prime", "2.2e11", "--eta0", "0.05", "--alpha", "1.8e-8",
        "--density", "incompressible", "--viscosity", "barus",
    ]  # fmt: skip
    result = run_json(argv, capsys)
    contact = LineContact(
        load_n=800.0, length_m=0.02, radius_m=0.01, e_prime_pa=2.2e11, eta0_pa_s=0.05, alpha_pa_inv=1.8e-8
    )
    direct = solve_line_contact(contact, 1.5, viscosity="barus", density="incompressible")
    assert result["h_min_m"] == direct.h_min_m
    assert result["max_pressure_pa"] == direct.max_pressure_pa


def test_bad_input_exits_with_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ehl", "--speed", "2", "--load", "-5", "--json"]) == 2
    assert "load_n" in capsys.readouterr().err


def test_a_grid_beyond_the_solvers_own_largest_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    """--nodes 100000000 ran past 120 s, growing by about 7 kB a node, until it was killed (found by
    this session's operator review); now anything over MAX_NODES is bad input, refused before solving."""
    from models.lubrication.solver import MAX_NODES

    assert main(["ehl", "--speed", "2", "--nodes", str(MAX_NODES + 1), "--json"]) == 2
    assert f"more than {MAX_NODES}" in capsys.readouterr().err


def test_non_convergence_exits_with_1(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import models.lubrication as lubrication

    original = lubrication.solve_line_contact

    def one_iteration(*args: Any, **kwargs: Any) -> Any:
        return original(*args, **{**kwargs, "max_iterations": 1})

    # The handler imports the solver when it runs, so patching the package attribute reaches it.
    monkeypatch.setattr(lubrication, "solve_line_contact", one_iteration)
    assert main(["ehl", "--speed", "2", "--json"]) == 1
    assert "did not converge" in capsys.readouterr().err


def test_text_output_says_why_a_value_is_missing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ehl", "--speed", "2"]) == 0
    lines = dict(line.split(None, 1) for line in capsys.readouterr().out.splitlines())
    assert "None" not in lines.values()
    assert lines["min_film_ratio"] == "n/a (smooth surfaces: no --sq given)"
    assert lines["sq_m"] == "n/a (smooth surfaces: no --sq given)"


def test_a_negative_number_in_exponent_form_is_a_value(capsys: pytest.CaptureFixture[str]) -> None:
    result = run_json(["--speed", "2", "--slide-roll-ratio", "-2e-1"], capsys)
    assert result["slide_roll_ratio"] == -0.2


def test_the_help_states_the_grid_limit(capsys: pytest.CaptureFixture[str]) -> None:
    from models.lubrication.solver import MAX_NODES

    with pytest.raises(SystemExit):
        main(["ehl", "--help"])
    assert f"at most {MAX_NODES}" in capsys.readouterr().out
