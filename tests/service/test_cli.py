"""The lubmon command: help texts, exit statuses, db actions, and the refusals of 'serve' that happen
before binding."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from service.cli import EXIT_STATUS, main
from service.db import migrate


@pytest.fixture(autouse=True)
def _clean_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for name in list(os.environ):
        if name.startswith("LUBMON_"):
            monkeypatch.delenv(name)
    monkeypatch.setenv("LUBMON_DATA_DIR", str(tmp_path / "data"))


def test_top_level_help_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "db        migrate the database schema" in out
    assert "serve     run the HTTP service (uvicorn)" in out


@pytest.mark.parametrize(
    ("command", "phrase"), [("serve", "While no API key exists"), ("db", "upgrade [REV]")]
)
def test_command_help_explains_it(command: str, phrase: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main([command, "--help"])
    assert phrase in capsys.readouterr().out


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "usage: lubmon" in capsys.readouterr().out


def test_parser_building_imports_nothing_heavy() -> None:
    """'lubmon --help' stays fast: command modules import their heavy dependencies inside handlers."""
    heavy = (
        "fastapi",
        "sqlalchemy",
        "uvicorn",
        "alembic",
        "numpy",
        "scipy",
        "matplotlib",
        "pydantic_settings",
    )
    code = (
        "import sys; from service.cli import build_parser; build_parser(); "
        f"print(','.join(m for m in {heavy!r} if m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert result.stdout.strip() == ""


def test_the_key_commands_offer_exactly_the_services_scopes(capsys: pytest.CaptureFixture[str]) -> None:
    from service.cli._options import KEY_SCOPES
    from service.security import SCOPES

    assert KEY_SCOPES == SCOPES
    for command in (["keys", "create", "--name", "n"], ["keyfile", "--key-file", "k", "--name", "n"]):
        with pytest.raises(SystemExit) as exit_info:
            main([*command, "--scope", "write"])
        assert exit_info.value.code == 2
        assert "(choose from 'ingest', 'read', 'metrics', 'admin')" in capsys.readouterr().err


@pytest.mark.timeout(30)  # if the refusal failed, uvicorn would start serving and block here
def test_serve_refuses_a_non_loopback_bind_without_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["serve", "--host", "0.0.0.0"]) == 2
    assert "refusing to bind '0.0.0.0': no API key exists" in capsys.readouterr().err


@pytest.mark.timeout(30)
def test_serve_refuses_invalid_settings(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("LUBMON_MAX_BODY_BYTES", "-5")
    assert main(["serve"]) == 2
    assert "LUBMON_MAX_BODY_BYTES: Input should be greater than or equal to 1024" in capsys.readouterr().err


def test_db_actions(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = f"sqlite:///{tmp_path / 'data' / 'lubmon.db'}"
    head = migrate.head_revisions()[0]
    assert main(["db", "current"]) == 0
    assert not (tmp_path / "data").exists()  # 'current' does not create the database
    assert main(["db", "check"]) == 1
    assert main(["db", "upgrade"]) == 0
    assert main(["db", "check"]) == 0
    assert main(["db", "downgrade", "base"]) == 0
    assert main(["db", "--database-url", url, "upgrade", head]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == [
        f"{url}: at no revision (empty database), head is {head}; run 'lubmon db upgrade'",
        f"{url}: at no revision (empty database), head is {head}; run 'lubmon db upgrade'",
        f"{url}: migrated from empty to {head}",
        f"{url}: at head {head}",
        f"{url}: at head {head}",
        f"{url}: migrated from {head} to base",
        f"{url}: at no revision (empty database), head is {head}; run 'lubmon db upgrade'",
        f"{url}: migrated from empty to {head}",
        f"{url}: at head {head}",
    ]


def test_db_reports_an_unreachable_database(free_port: int, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["db", "--database-url", f"postgresql://postgres@127.0.0.1:{free_port}/x", "upgrade"]) == 1
    err = capsys.readouterr().err
    assert f"lubmon db: cannot use postgresql+psycopg://postgres@127.0.0.1:{free_port}/x:" in err
    assert "Connection refused" in err


def _commands() -> list[str]:
    from service.cli import build_parser

    parser = build_parser()
    (sub,) = (action for action in parser._actions if isinstance(action, argparse._SubParsersAction))
    return sorted(sub.choices)


@pytest.mark.parametrize("command", _commands())
def test_every_command_documents_its_exit_status_and_exits_2_on_bad_usage(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert " ".join(EXIT_STATUS.split()) in help_text
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--no-such-option"])
    assert exit_info.value.code == 2  # argparse's usage error, as for any other bad input
