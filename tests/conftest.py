"""Fixtures shared by every test: databases on both engines, migrated databases, an app and its client.

Databases
    ``sqlite_database_url`` / ``postgresql_database_url``: an empty database, new for each test.
    ``database_url``: the same, parametrised over both engines (ids ``sqlite`` and ``postgresql``).
    ``migrated_sqlite_url`` / ``migrated_postgresql_url`` / ``migrated_database_url``: the same, already at
    the Alembic head (copied from a template migrated once per run, so they are cheap).

Service
    ``app_settings`` (Settings for ``migrated_database_url``), ``app`` (``create_app(app_settings)``) and
    ``client`` (a TestClient with the lifespan running). Override ``app_settings`` in a test module to
    change limits.

PostgreSQL
    The server is the machine's own at 127.0.0.1:5432 (``LUBMON_TEST_POSTGRES_URL`` overrides the admin
    URL, default ``postgresql+psycopg://postgres@127.0.0.1:5432/test``, trust auth). Each run creates its
    databases under its own prefix ``lubmon_test_<start time>_<random>`` and drops them at the end, so two
    runs never collide. Tests that use PostgreSQL carry the ``postgres`` marker. Under ``CI=true`` an
    unreachable server fails those tests and a skipped one fails the run; elsewhere they skip with the
    reason. The terminal summary says how many PostgreSQL tests passed.

Helpers
    ``tcp_proxy``: a factory of loopback TCP forwarders that a test can cut and restore, to make a database
    unreachable without touching the shared server.
    ``lubmon_wheel``: lubmon's wheel, built from this checkout once per run for the tests that check what
    a non-editable install carries.
    ``helper_module``: loads a helper module of the tests (``helper_module("ui/cdp.py")``) by its path.
    ``fuzz_report``: where fuzzing tests count the cases they ran; the terminal summary reports the counts
    under "Fuzzing".
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import os
import secrets
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import psycopg
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from psycopg import sql
from sqlalchemy.engine import URL, make_url

from service.app import create_app
from service.db import migrate
from service.db.engine import libpq_params
from service.settings import Settings

# In-process apps compute features in the request's thread. With the default ('auto') every app that
# posts a window would start a feature process of its own on this 2-core machine, hundreds per run.
# Servers started by the tests (tests/service/conftest.py start_server) drop LUBMON_* variables and run
# the default; tests of the feature processes ask for them explicitly.
os.environ.setdefault("LUBMON_FEATURE_PROCESSES", "0")

POSTGRES_ADMIN_URL_ENV = "LUBMON_TEST_POSTGRES_URL"
DEFAULT_POSTGRES_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
TEST_DATABASE_PREFIX = "lubmon_test_"
# Databases a killed run left behind are dropped by a later run once they are this old [s]; younger
# ones may belong to a run that is still going on.
STALE_DATABASE_AGE_S = 6 * 3600


def in_ci() -> bool:
    """True under CI=true, where PostgreSQL tests must run and never skip."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


@dataclass
class PostgresServer:
    """The test run's handle on the PostgreSQL server: creates and drops this run's databases."""

    admin_url: URL
    prefix: str
    created: list[str] = field(default_factory=list)
    counter: int = 0

    def _admin(self) -> psycopg.Connection[tuple[object, ...]]:
        return psycopg.connect(**libpq_params(self.admin_url), autocommit=True)  # type: ignore[arg-type]

    def url_of(self, name: str) -> str:
        return self.admin_url.set(database=name).render_as_string(hide_password=False)

    def create_database(self, *, template: str | None = None) -> str:
        """A new empty database (or a copy of ``template``); returns its SQLAlchemy URL."""
        self.counter += 1
        name = f"{self.prefix}{self.counter}"
        statement = sql.SQL("CREATE DATABASE {}").format(sql.Identifier(name))
        if template is not None:
            statement = sql.SQL("CREATE DATABASE {} TEMPLATE {}").format(
                sql.Identifier(name), sql.Identifier(template)
            )
        with self._admin() as connection:
            connection.execute(statement)
        self.created.append(name)
        return self.url_of(name)

    def drop_database(self, name: str) -> None:
        with self._admin() as connection:
            connection.execute(
                sql.SQL("DROP DATABASE IF EXISTS {} WITH (FORCE)").format(sql.Identifier(name))
            )
        if name in self.created:
            self.created.remove(name)

    def existing_test_databases(self) -> list[str]:
        with self._admin() as connection:
            rows = connection.execute(
                "SELECT datname FROM pg_database WHERE datname LIKE %s", (TEST_DATABASE_PREFIX + "%",)
            ).fetchall()
        return [str(row[0]) for row in rows]

    def drop_stale_databases(self, now: float) -> None:
        """Drop databases of earlier runs that were killed before they could clean up."""
        for name in self.existing_test_databases():
            stamp = name[len(TEST_DATABASE_PREFIX) :].split("_", 1)[0]
            if stamp.isdigit() and now - int(stamp) > STALE_DATABASE_AGE_S:
                self.drop_database(name)


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[PostgresServer]:
    """This run's PostgreSQL handle; fails under CI=true and skips elsewhere if the server is unreachable."""
    admin_url = make_url(os.environ.get(POSTGRES_ADMIN_URL_ENV, DEFAULT_POSTGRES_ADMIN_URL))
    try:
        psycopg.connect(**libpq_params(admin_url)).close()  # type: ignore[arg-type]
    except psycopg.OperationalError as exc:
        message = f"PostgreSQL at {admin_url.render_as_string(hide_password=True)} is unreachable: {exc}"
        if in_ci():
            pytest.fail(f"{message} (CI=true: PostgreSQL tests must run)", pytrace=False)
        pytest.skip(message)
    now = time.time()
    server = PostgresServer(
        admin_url=admin_url, prefix=f"{TEST_DATABASE_PREFIX}{int(now)}_{secrets.token_hex(3)}_"
    )
    server.drop_stale_databases(now)
    yield server
    for name in server.existing_test_databases():
        if name.startswith(server.prefix):
            server.drop_database(name)


@pytest.fixture
def postgresql_database_url(postgres_server: PostgresServer) -> Iterator[str]:
    """An empty PostgreSQL database of its own for one test, dropped afterwards."""
    url = postgres_server.create_database()
    yield url
    postgres_server.drop_database(str(make_url(url).database))


@pytest.fixture
def sqlite_database_url(tmp_path: Path) -> str:
    """An empty SQLite database of its own for one test (its directory exists, the file not yet)."""
    directory = tmp_path / "sqlite-empty"
    directory.mkdir(exist_ok=True)
    return f"sqlite:///{directory / 'lubmon.db'}"


ENGINE_PARAMS = [
    pytest.param("sqlite", id="sqlite"),
    pytest.param("postgresql", id="postgresql", marks=pytest.mark.postgres),
]


@pytest.fixture(params=ENGINE_PARAMS)
def database_url(request: pytest.FixtureRequest) -> str:
    """An empty database for one test, once on SQLite and once on PostgreSQL."""
    return str(request.getfixturevalue(f"{request.param}_database_url"))


@pytest.fixture(scope="session")
def _migrated_sqlite_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("template") / "lubmon.db"
    migrate.upgrade(f"sqlite:///{path}")
    return path


@pytest.fixture(scope="session")
def _migrated_postgresql_template(postgres_server: PostgresServer) -> str:
    url = postgres_server.create_database()
    migrate.upgrade(url)
    return str(make_url(url).database)


@pytest.fixture
def migrated_sqlite_url(_migrated_sqlite_template: Path, tmp_path: Path) -> str:
    """A SQLite database at the Alembic head, of its own for one test."""
    path = tmp_path / "sqlite-migrated" / "lubmon.db"
    path.parent.mkdir(parents=True, exist_ok=True)
    # The migrating engine was disposed, so the WAL was checkpointed into the main file.
    shutil.copyfile(_migrated_sqlite_template, path)
    return f"sqlite:///{path}"


@pytest.fixture
def migrated_postgresql_url(
    postgres_server: PostgresServer, _migrated_postgresql_template: str
) -> Iterator[str]:
    """A PostgreSQL database at the Alembic head, of its own for one test."""
    url = postgres_server.create_database(template=_migrated_postgresql_template)
    yield url
    postgres_server.drop_database(str(make_url(url).database))


@pytest.fixture(params=ENGINE_PARAMS)
def migrated_database_url(request: pytest.FixtureRequest) -> str:
    """A database at the Alembic head for one test, once on SQLite and once on PostgreSQL."""
    return str(request.getfixturevalue(f"migrated_{request.param}_url"))


@pytest.fixture
def app_settings(migrated_database_url: str, tmp_path: Path) -> Settings:
    """Settings for an app on ``migrated_database_url`` with its own data directory."""
    return Settings(database_url=migrated_database_url, data_dir=tmp_path / "data")


@pytest.fixture
def app(app_settings: Settings) -> FastAPI:
    """``create_app(app_settings)``; its lifespan runs when a client enters it."""
    return create_app(app_settings)


@pytest.fixture
def client(app: FastAPI) -> Iterator[TestClient]:
    """A TestClient for ``app`` with the lifespan running (engine open) for the whole test."""
    with TestClient(app) as test_client:
        yield test_client


class TcpProxy:
    """A loopback TCP forwarder to ``target``: :meth:`cut` drops it, :meth:`restore` reopens it.

    Cutting closes the listening socket (new connections are refused at once) and every forwarded
    connection (pooled database connections break), like a database host that went away.
    """

    def __init__(self, target_host: str, target_port: int) -> None:
        self.target = (target_host, target_port)
        self.port = _free_port()
        self._listener: socket.socket | None = None
        self._sockets: set[socket.socket] = set()
        self._lock = threading.Lock()
        self.restore()

    def restore(self) -> None:
        if self._listener is not None:
            return
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", self.port))
        listener.listen(64)
        self._listener = listener
        threading.Thread(target=self._accept, args=(listener,), daemon=True).start()

    def cut(self) -> None:
        listener, self._listener = self._listener, None
        if listener is not None:
            with contextlib.suppress(OSError):
                listener.shutdown(socket.SHUT_RDWR)
            listener.close()
        with self._lock:
            sockets, self._sockets = self._sockets, set()
        for sock in sockets:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()

    def _accept(self, listener: socket.socket) -> None:
        while True:
            try:
                client, _ = listener.accept()
            except OSError:
                return
            try:
                upstream = socket.create_connection(self.target, timeout=5)
            except OSError:
                client.close()
                continue
            upstream.settimeout(None)
            with self._lock:
                self._sockets.update((client, upstream))
            for source, sink in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pump, args=(source, sink), daemon=True).start()

    def _pump(self, source: socket.socket, sink: socket.socket) -> None:
        try:
            while data := source.recv(65536):
                sink.sendall(data)
        except OSError:
            pass
        finally:
            for sock in (source, sink):
                with contextlib.suppress(OSError):
                    sock.shutdown(socket.SHUT_RDWR)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    return _free_port()


@pytest.fixture
def free_port_factory() -> Callable[[], int]:
    """Factory of TCP ports on 127.0.0.1 that were free a moment ago, for a test that needs several."""
    return _free_port


@pytest.fixture
def tcp_proxy() -> Iterator[Callable[[str, int], TcpProxy]]:
    """Factory ``tcp_proxy(host, port)`` of :class:`TcpProxy` forwarders, all cut at the end of the test."""
    proxies: list[TcpProxy] = []

    def start(host: str, port: int) -> TcpProxy:
        proxy = TcpProxy(host, port)
        proxies.append(proxy)
        return proxy

    yield start
    for proxy in proxies:
        proxy.cut()


TESTS = Path(__file__).resolve().parent


@functools.cache
def _load_test_helper(relative: str) -> ModuleType:
    path = TESTS / relative
    name = "lubmon_tests_" + relative.removesuffix(".py").replace("/", "_")
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None, path
    assert spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # registered first: dataclasses look their module up while the class is made
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def helper_module() -> Callable[[str], ModuleType]:
    """``helper_module("ui/live_server.py")``: a helper module of the tests, by its path below tests/.

    The tests are not a package (pytest's importlib mode), so the helpers beside them are loaded by path,
    each once per run: every directory that asks for one gets the same module.
    """
    return _load_test_helper


@pytest.fixture(scope="session")
def lubmon_wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """lubmon's wheel, built once per run from this checkout (``pip wheel --no-deps --no-build-isolation``).

    The build takes up to a minute on a busy machine; it counts against the first test that asks for it
    (such tests carry ``slow`` and a timeout that allows for it). Tests must not change the file.
    """
    out = tmp_path_factory.mktemp("wheel")
    root = Path(__file__).resolve().parents[1]
    build = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(out),
            str(root),
        ],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert build.returncode == 0, build.stderr
    (wheel,) = out.glob("lubmon-*.whl")
    return wheel


@dataclass
class FuzzReport:
    """Cases run by each fuzzer in this session per target (an API operation, a feature function), and
    how many of them failed (a failing case is counted again each time Hypothesis replays or shrinks it)."""

    counts: dict[str, dict[str, int]] = field(default_factory=dict)
    failures: dict[str, int] = field(default_factory=dict)

    def count(self, fuzzer: str, target: str, *, failed: bool = False) -> None:
        targets = self.counts.setdefault(fuzzer, {})
        targets[target] = targets.get(target, 0) + 1
        self.failures[fuzzer] = self.failures.get(fuzzer, 0) + int(failed)

    def lines(self) -> list[str]:
        return [
            f"{fuzzer}: {sum(targets.values())} cases over {len(targets)} targets, "
            f"{self.failures.get(fuzzer, 0)} failed "
            f"(fewest: {min(targets.values())} for {min(targets, key=targets.__getitem__)})"
            for fuzzer, targets in sorted(self.counts.items())
        ]


_fuzz_report = FuzzReport()


@pytest.fixture(scope="session")
def fuzz_report() -> FuzzReport:
    """This run's :class:`FuzzReport`; what tests count in it is printed in the terminal summary."""
    return _fuzz_report


# --- reporting: show that the PostgreSQL tests ran, and never let them skip silently under CI ---------

_postgres_counts: dict[str, int] = {"passed": 0, "failed": 0, "skipped": 0}


def pytest_configure(config: pytest.Config) -> None:
    _postgres_counts.update(passed=0, failed=0, skipped=0)
    _fuzz_report.counts.clear()
    _fuzz_report.failures.clear()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test that reaches PostgreSQL through a fixture, so it is counted and never skipped in CI."""
    for item in items:
        if "postgres_server" in getattr(item, "fixturenames", ()) and "postgres" not in item.keywords:
            item.add_marker(pytest.mark.postgres)


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if "postgres" not in report.keywords:
        return
    if report.when == "call" and report.passed:
        _postgres_counts["passed"] += 1
    elif report.failed:
        _postgres_counts["failed"] += 1
    elif report.skipped:
        _postgres_counts["skipped"] += 1


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if in_ci() and _postgres_counts["skipped"] and exitstatus == 0:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(
    terminalreporter: pytest.TerminalReporter, exitstatus: int, config: pytest.Config
) -> None:
    counts = _postgres_counts
    url = make_url(os.environ.get(POSTGRES_ADMIN_URL_ENV, DEFAULT_POSTGRES_ADMIN_URL))
    terminalreporter.section("PostgreSQL")
    terminalreporter.write_line(
        f"PostgreSQL tests against {url.render_as_string(hide_password=True)}: "
        f"{counts['passed']} passed, {counts['failed']} failed, {counts['skipped']} skipped"
    )
    if in_ci() and counts["skipped"]:
        terminalreporter.write_line(
            "CI=true: skipped PostgreSQL tests count as a failure of the run", red=True
        )
    if _fuzz_report.counts:
        terminalreporter.section("Fuzzing")
        for line in _fuzz_report.lines():
            terminalreporter.write_line(line)
