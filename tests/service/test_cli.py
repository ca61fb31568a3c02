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
    ("command", "phrase"),
    [
        ("serve", "While no API key exists"),
        ("db", "upgrade [REV]"),
        ("keys", "/problems, the API docs and the web page's own files (/ui/) needs one"),
    ],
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


def test_db_says_when_the_sqlite_file_cannot_be_made(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A SQLite path through a regular file (or on a read-only or missing mount): 'upgrade' and
    'downgrade', which create the database's directory and file under the migration lock, say so and
    exit 1 like any database they cannot use (they ended in an OSError traceback)."""
    (tmp_path / "afile").write_text("")
    url = f"sqlite:///{tmp_path / 'afile' / 'lubmon.db'}"
    for action in (["upgrade"], ["downgrade", "base"]):
        assert main(["db", "--database-url", url, *action]) == 1
        out, err = capsys.readouterr()
        assert out == ""
        assert err == f"lubmon db: cannot use {url}: {tmp_path / 'afile'} exists and is not a directory\n"
    url = "sqlite:////proc/lubmon.db"  # /proc takes no new files, not even for root
    assert main(["db", "--database-url", url, "upgrade"]) == 1
    assert capsys.readouterr().err == (
        f"lubmon db: cannot use {url}: cannot create /proc/lubmon.db: No such file or directory\n"
    )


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


@pytest.mark.parametrize("action", ["upgrade", "downgrade"])
def test_db_names_an_unknown_revision(
    action: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    head = migrate.head_revisions()[0]
    assert main(["db", action, "9999"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lubmon db: unknown revision '9999'; the revisions are 0001, ")
    assert f"{head} (head)" in err
    assert "'lubmon db current'" in err
    assert err.count("\n") == 1
    assert not (tmp_path / "data").exists()  # refused before the database file or its lock is made


def test_db_explains_a_relative_step_beyond_the_history(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["db", "upgrade", "+99"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lubmon db: Relative revision +99 didn't produce 99 migrations")
    assert err.count("\n") == 1


@pytest.mark.timeout(30)  # if validation failed, serve would start serving and block here
@pytest.mark.parametrize(
    ("argv", "name"),
    [
        (["serve"], "LUBMON_DATABASE_URL"),
        (["keys", "list"], "LUBMON_DATABASE_URL"),
        (["db", "current"], "LUBMON_DATABASE_URL"),
        (["db", "--database-url", "foo://bar", "current"], "--database-url"),
        (["keys", "--database-url", "foo://bar", "list"], "--database-url"),
    ],
)
def test_an_unsupported_database_url_is_a_setting_error(
    argv: list[str], name: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("LUBMON_DATABASE_URL", "foo://bar")
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        "lubmon: invalid configuration:\n"
        f"  {name}: unsupported database 'foo'; lubmon supports sqlite:///PATH and "
        "postgresql+psycopg://USER@HOST:PORT/DB\n"
    )


@pytest.mark.timeout(30)
def test_a_setting_error_names_the_option_that_gave_the_value(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    assert main(["serve", "--port", "99999"]) == 2
    assert "  --port: Input should be less than or equal to 65535\n" in capsys.readouterr().err
    monkeypatch.setenv("LUBMON_PORT", "99999")
    assert main(["serve"]) == 2
    assert "  LUBMON_PORT: Input should be less than or equal to 65535\n" in capsys.readouterr().err


def test_keys_list_keeps_its_columns_and_revoke_says_when_it_did_nothing(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["db", "upgrade"]) == 0
    assert main(["keys", "create", "--name", "revoked one", "--scope", "read"]) == 0
    revoked = capsys.readouterr().out.splitlines()[-1].split("_")[1]
    assert main(["keys", "create", "--name", "active one", "--scope", "ingest"]) == 0
    assert main(["keys", "revoke", revoked]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"revoked key {revoked}"
    assert main(["keys", "revoke", revoked]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"key {revoked} was already revoked (at ")
    assert out.endswith("); nothing changed\n")
    assert main(["keys", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3
    # every column starts where its header does, whether the key is revoked or not
    for column in ("scopes", "created", "revoked", "name"):
        start = lines[0].index(column)
        for line in lines[1:]:
            assert line[start - 2 : start] == "  ", (column, line)
            assert line[start] != " ", (column, line)
    assert {line[lines[0].index("name") :] for line in lines[1:]} == {"revoked one", "active one"}
    # 'lubmon keys --help' names the columns in the order 'list' prints them (it said id, name, ...)
    with pytest.raises(SystemExit):
        main(["keys", "--help"])
    help_lines = capsys.readouterr().out.splitlines()
    described = next(line for line in help_lines if line.lstrip().startswith("list "))
    columns = [column.strip() for column in described.split(" print ", 1)[1].split(",")]
    assert columns == ["id" if column == "key_id" else column for column in lines[0].split()], described


def test_the_key_commands_name_a_database_that_was_never_migrated_and_create_no_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Run in another directory than the service (so another ./var), a key command says that the
    database is not the service's and how to name that one, rather than a SQL error; it creates nothing."""
    url = f"sqlite:///{tmp_path / 'data' / 'lubmon.db'}"
    key_file = tmp_path / "key"
    key_file.write_text("lbm_0123456789ab_" + "a" * 43 + "\n")
    commands = (
        ["keys", "list"],
        ["keys", "create", "--name", "gateway", "--scope", "read"],
        ["keyfile", "--key-file", str(key_file), "--name", "prometheus", "--scope", "metrics"],
    )
    for directory_exists in (False, True):
        if directory_exists:
            (tmp_path / "data").mkdir()
        for command in commands:
            assert main(command) == 1
            out, err = capsys.readouterr()
            assert out == ""
            assert err == (
                f"lubmon {command[0]}: {url} is no lubmon database yet (at no revision (empty database), "
                f"head is {migrate.head_revisions()[0]}; run 'lubmon db upgrade'); if the service uses "
                "another one, give its LUBMON_DATA_DIR or LUBMON_DATABASE_URL (or --database-url)\n"
            )
            assert not (tmp_path / "data" / "lubmon.db").exists()
    assert main(["db", "upgrade"]) == 0
    assert main(["keys", "list"]) == 0


def test_the_key_commands_name_a_database_behind_the_head(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A database an older lubmon migrated (here to the first revision, which has no key table): the key
    commands say where it stands and to run 'lubmon db upgrade' (they said "cannot use ...: no such
    table: api_keys")."""
    first, head = migrate.revision_ids()[0], migrate.head_revisions()[0]
    assert first != head
    url = f"sqlite:///{tmp_path / 'data' / 'lubmon.db'}"
    key_file = tmp_path / "key"
    key_file.write_text("lbm_0123456789ab_" + "a" * 43 + "\n")
    assert main(["db", "upgrade", first]) == 0
    capsys.readouterr()
    for command in (
        ["keys", "list"],
        ["keys", "create", "--name", "gateway", "--scope", "read"],
        ["keys", "revoke", "0123456789ab"],
        ["keyfile", "--key-file", str(key_file), "--name", "prometheus", "--scope", "metrics"],
    ):
        assert main(command) == 1
        assert capsys.readouterr() == (
            "",
            f"lubmon {command[0]}: {url} is at {first}, head is {head}; run 'lubmon db upgrade'\n",
        )
    assert main(["db", "upgrade"]) == 0
    assert main(["keys", "list"]) == 0


def test_keys_revoke_takes_the_whole_key_and_never_prints_its_secret(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """An operator pasting the key itself (the thing they hold) got "no key with id 'lbm_<id>_<secret>'",
    exit 1: the key stayed active and its secret was printed to the terminal."""
    assert main(["db", "upgrade"]) == 0
    assert main(["keys", "create", "--name", "tablet", "--scope", "read"]) == 0
    key = capsys.readouterr().out.splitlines()[-1]
    key_id, secret = key.split("_", 2)[1:]
    assert main(["keys", "revoke", key]) == 0
    out, err = capsys.readouterr()
    assert (out, err) == (f"revoked key {key_id}\n", "")
    assert main(["keys", "revoke", f" {key_id}\n"]) == 0  # pasted with the white space around it
    assert capsys.readouterr().out.startswith(f"key {key_id} was already revoked (at ")
    assert main(["keys", "revoke", key[:-1]]) == 2  # a key cut short is neither, and is not echoed
    out, err = capsys.readouterr()
    assert out == ""
    assert err == (
        "lubmon keys: KEY_ID is the 12 hex digits after 'lbm_' ('lubmon keys list' shows them), or the "
        "whole key; this is neither\n"
    )
    assert main(["keys", "list"]) == 0
    assert secret not in capsys.readouterr().out


def test_keys_help_says_when_a_revocation_takes_effect(capsys: pytest.CaptureFixture[str]) -> None:
    from service.settings import Settings

    with pytest.raises(SystemExit):
        main(["keys", "--help"])
    out = capsys.readouterr().out
    assert "at once" not in out
    assert "within LUBMON_AUTH_CACHE_S (default 1 s)" in out
    assert Settings.model_fields["auth_cache_s"].default == 1.0  # the default the help states


@pytest.mark.parametrize("value", ["-2e-1", "-1E+3", "-.5e2", "-0.2", "-5"])
def test_negative_numbers_in_any_float_form_are_values(value: str) -> None:
    from service.cli import build_parser

    parser = build_parser()
    args = parser.parse_args(["ehl", "--speed", "2", "--slide-roll-ratio", value])
    assert args.slide_roll_ratio == float(value)
    args = parser.parse_args(["dynamics", "--mass", "1", "--load", value, "--radius", "1", "--modulus", "1"])
    assert args.load == float(value)


def test_every_lubmon_parser_reads_negative_numbers_alike() -> None:
    from service.cli import build_parser
    from service.cli._options import LubmonArgumentParser

    def parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
        found = [parser]
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for child in action.choices.values():
                    found += parsers(child)
        return found

    every = parsers(build_parser())
    assert len(every) > len(_commands())  # the commands and their actions (db upgrade, keys list, ...)
    assert all(isinstance(parser, LubmonArgumentParser) for parser in every)


def test_version_is_the_installed_packages(capsys: pytest.CaptureFixture[str]) -> None:
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out == f"lubmon {version('lubmon')}\n"


@pytest.mark.timeout(30)  # serve would start serving and block here if the settings validated
def test_feature_processes_out_of_range_is_one_message_under_its_variable(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Found by a review: the union's members were reported as LUBMON_FEATURE_PROCESSES.CONSTRAINED-INT
    and LUBMON_FEATURE_PROCESSES.LITERAL['AUTO']."""
    monkeypatch.setenv("LUBMON_FEATURE_PROCESSES", "-1")
    monkeypatch.setenv("LUBMON_PORT", "99999")  # serve stops at the settings whatever else is right
    assert main(["serve"]) == 2
    assert capsys.readouterr().err == (
        "lubmon: invalid configuration:\n"
        "  LUBMON_PORT: Input should be less than or equal to 65535\n"
        "  LUBMON_FEATURE_PROCESSES: must be 'auto' or a whole number from 0 to 64, not '-1'\n"
    )


def test_an_unknown_lubmon_variable_is_warned_about_and_ignored(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("LUBMON_WORKER", "4")
    monkeypatch.setenv("LUBMON_BOGUS", "1")
    assert main(["db", "current"]) == 0
    captured = capsys.readouterr()
    assert captured.err == (
        "lubmon: warning: LUBMON_BOGUS is not a lubmon setting and is ignored\n"
        "lubmon: warning: LUBMON_WORKER is not a lubmon setting and is ignored "
        "(did you mean LUBMON_WORKERS?)\n"
    )
    assert "at no revision" in captured.out


def test_db_upgrade_of_a_schema_newer_than_this_lubmon_says_what_to_do(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import sqlite3

    assert main(["db", "upgrade"]) == 0
    with sqlite3.connect(tmp_path / "data" / "lubmon.db") as connection:
        connection.execute("UPDATE alembic_version SET version_num = '0099'")
    connection.close()
    capsys.readouterr()
    head = migrate.head_revisions()[0]
    newer = (
        f"at 0099, a newer revision than this lubmon knows (its head is {head}): upgrade lubmon to a "
        f"version that knows 0099, or downgrade the database to {head} with that newer version "
        f"('lubmon db downgrade {head}')"
    )
    url = f"sqlite:///{tmp_path / 'data' / 'lubmon.db'}"
    assert main(["db", "upgrade"]) == 2
    assert capsys.readouterr().err == f"lubmon db: {url} is {newer}\n"
    assert main(["db", "check"]) == 1
    assert capsys.readouterr().out == f"{url}: {newer}\n"
