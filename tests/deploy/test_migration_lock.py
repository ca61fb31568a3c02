"""The migration lock: replicas that run ``lubmon db upgrade`` at the same moment take turns.

The race is made deterministic by holding the lock in the test while the upgrade processes start: each
says that it waits, and only then is the lock released, so they all reach for it at the same instant.
A control experiment runs the same migration SQL from two connections without any lock and shows the
failure the lock prevents (duplicate tables).
"""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import psycopg
import pytest
import sqlalchemy as sa
from alembic import command
from sqlalchemy.engine import make_url

from service.db import migrate
from service.db.engine import create_engine

WAITING = "waiting for the migration lock"
# Generous: a process start imports SQLAlchemy and Alembic (about 1 s here, more on a loaded machine).
START_TIMEOUT_S = 60.0


@dataclass
class UpgradeProcess:
    """A ``lubmon db upgrade`` subprocess whose stderr lines are collected by a thread."""

    process: subprocess.Popen[str]
    lines: queue.Queue[str] = field(default_factory=queue.Queue)
    stderr: list[str] = field(default_factory=list)

    def wait_for_line(self, needle: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                if self.process.poll() is not None:
                    break
                continue
            self.stderr.append(line)
            if needle in line:
                return line
        raise AssertionError(f"no line with {needle!r} within {timeout_s} s; stderr so far: {self.stderr}")

    def finish(self, timeout_s: float = 120.0) -> tuple[int, str, str]:
        code = self.process.wait(timeout=timeout_s)
        out = self.process.stdout.read() if self.process.stdout else ""
        while not self.lines.empty():
            self.stderr.append(self.lines.get())
        return code, out, "".join(self.stderr)


def start_upgrade(database_url: str, cwd: Path) -> UpgradeProcess:
    process = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "db", "--database-url", database_url, "upgrade"],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    upgrade = UpgradeProcess(process)

    def pump() -> None:
        assert process.stderr is not None
        for line in process.stderr:
            upgrade.lines.put(line)

    threading.Thread(target=pump, daemon=True).start()
    return upgrade


def version_rows(database_url: str) -> list[str]:
    engine = create_engine(database_url)
    try:
        with engine.connect() as connection:
            return [
                str(row[0]) for row in connection.execute(sa.text("SELECT version_num FROM alembic_version"))
            ]
    finally:
        engine.dispose()


@pytest.fixture
def processes() -> Iterator[list[UpgradeProcess]]:
    started: list[UpgradeProcess] = []
    yield started
    for upgrade in started:
        if upgrade.process.poll() is None:
            upgrade.process.kill()
            upgrade.process.wait()
        for stream in (upgrade.process.stdout, upgrade.process.stderr):
            if stream:
                stream.close()


@pytest.mark.slow
def test_two_upgrades_released_at_the_same_instant_migrate_once(
    database_url: str, tmp_path: Path, processes: list[UpgradeProcess]
) -> None:
    """Both exit 0, no duplicate-table error, one alembic_version row at head, no schema drift."""
    with migrate.migration_lock(database_url):
        for _ in range(2):
            processes.append(start_upgrade(database_url, tmp_path))
        for upgrade in processes:
            upgrade.wait_for_line(WAITING, START_TIMEOUT_S)
        # Both wait; nothing is migrated while the lock is held.
        assert migrate.status(database_url).current == ()
    outcomes = [upgrade.finish() for upgrade in processes]
    assert [code for code, _, _ in outcomes] == [0, 0], outcomes
    # Only the one that migrated says so; the other found the work done once it had the lock (a review
    # found both saying "migrated from empty to ...": the second had read the revision before waiting).
    migrated = [out for _, out, _ in outcomes if "migrated from empty to" in out]
    assert len(migrated) == 1, outcomes
    for _, _, stderr in outcomes:
        assert "already exists" not in stderr
        assert "duplicate" not in stderr.lower()
    assert version_rows(database_url) == list(migrate.head_revisions())
    assert migrate.schema_differences(database_url) == []


@pytest.mark.slow
def test_an_upgrade_waits_while_the_lock_is_held(
    database_url: str, tmp_path: Path, processes: list[UpgradeProcess]
) -> None:
    with migrate.migration_lock(database_url):
        upgrade = start_upgrade(database_url, tmp_path)
        processes.append(upgrade)
        line = upgrade.wait_for_line(WAITING, START_TIMEOUT_S)
        assert "another process is migrating" in line
        # Holding it a moment longer changes nothing: the process still waits, the database is empty.
        time.sleep(0.5)
        assert upgrade.process.poll() is None
        assert migrate.status(database_url).current == ()
    code, out, stderr = upgrade.finish()
    assert code == 0, stderr
    assert "at head" in out
    assert migrate.status(database_url).at_head


def test_an_uncontended_upgrade_does_not_say_it_waits(sqlite_database_url: str, tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "service.cli", "db", "--database-url", sqlite_database_url, "upgrade"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert WAITING not in result.stderr
    lock_file = Path(str(make_url(sqlite_database_url).database) + migrate.SQLITE_LOCK_SUFFIX)
    assert lock_file.exists()


def test_postgres_lock_key_differs_from_the_transaction_lock_of_env_py() -> None:
    """One key for both would make a migrating process wait for its own lock connection."""
    env_py = (migrate.migrations_dir() / "env.py").read_text()
    assert f"{migrate.MIGRATION_LOCK_KEY:#x}".upper()[2:] not in env_py.upper()
    assert "pg_advisory_xact_lock" in env_py


def migration_sql(database_url: str) -> str:
    """The upgrade to head as one SQL script (Alembic offline mode), without its BEGIN and COMMIT."""
    import contextlib
    import io

    buffer = io.StringIO()
    config = migrate.alembic_config(database_url)
    config.output_buffer = buffer
    with contextlib.redirect_stdout(buffer):
        command.upgrade(config, "head", sql=True)
    lines = [line for line in buffer.getvalue().splitlines() if line.strip() not in ("BEGIN;", "COMMIT;")]
    return "\n".join(lines)


def libpq_kwargs(database_url: str) -> dict[str, object]:
    url = make_url(database_url)
    return {
        "host": url.host,
        "port": url.port,
        "user": url.username,
        "dbname": url.database,
        **({"password": url.password} if url.password else {}),
    }


@pytest.mark.slow
def test_control_without_a_lock_two_migrations_collide(postgresql_database_url: str) -> None:
    """The same migration from two connections with no lock: the second fails on a duplicate table.

    Connection A runs the whole script in a transaction and keeps it open; B runs it too and blocks on A's
    new catalog rows; once PostgreSQL shows B waiting, A commits and B fails. This is what two replicas'
    entrypoints would do without the lock.
    """
    script = migration_sql(postgresql_database_url)
    assert "CREATE TABLE alembic_version" in script
    kwargs = libpq_kwargs(postgresql_database_url)
    errors: list[BaseException] = []
    with psycopg.connect(**kwargs, application_name="lubmon-test-a") as first:  # type: ignore[call-overload]
        first.execute(script)

        def second() -> None:
            try:
                with psycopg.connect(**kwargs, application_name="lubmon-test-b") as other:  # type: ignore[call-overload]
                    other.execute(script)
                    other.commit()
            except psycopg.Error as exc:
                errors.append(exc)

        thread = threading.Thread(target=second)
        thread.start()
        with psycopg.connect(**kwargs, autocommit=True) as observer:  # type: ignore[call-overload]
            deadline = time.monotonic() + START_TIMEOUT_S
            while time.monotonic() < deadline:
                row = observer.execute(
                    "SELECT wait_event_type FROM pg_stat_activity WHERE application_name = 'lubmon-test-b'"
                ).fetchone()
                if row is not None and row[0] == "Lock":
                    break
                time.sleep(0.05)
            else:
                raise AssertionError("the second migration never waited for the first")
        first.commit()
        thread.join(timeout=START_TIMEOUT_S)
    assert len(errors) == 1
    assert isinstance(errors[0], psycopg.errors.UniqueViolation | psycopg.errors.DuplicateTable), errors[0]
