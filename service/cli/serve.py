"""``lubmon serve``: run the HTTP service with uvicorn."""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from service.settings import Settings

DESCRIPTION = """\
Serve lubmon's HTTP API with uvicorn. Configuration comes from LUBMON_* environment variables
(LUBMON_DATABASE_URL, LUBMON_DATA_DIR, LUBMON_HOST, LUBMON_PORT, LUBMON_WORKERS, LUBMON_LOG_LEVEL,
LUBMON_ROOT_PATH behind a reverse proxy's path prefix, request limits); the options below override them.
The database must be migrated first ('lubmon db upgrade'); until it is, GET /readyz answers 503.
While no API key exists, lubmon binds only to a loopback address and refuses any other ('lubmon keys
create' makes one). With several workers the Prometheus metrics of all of them are merged through
PROMETHEUS_MULTIPROC_DIR (default <data_dir>/prometheus-multiproc): its prometheus-client files are
deleted at start, and a directory that holds anything else ending in .db (the data directory, a
database) is refused. Exit status: 0 after a clean stop, 1 when the workers failed to start, 2 for a
configuration error."""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="run the HTTP service (uvicorn)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--host", help="address to bind (LUBMON_HOST, default 127.0.0.1)")
    parser.add_argument("--port", type=int, help="TCP port (LUBMON_PORT, default 8000)")
    parser.add_argument("--workers", type=int, help="worker processes (LUBMON_WORKERS, default 1)")
    parser.add_argument(
        "--log-level",
        choices=["debug", "info", "warning", "error", "critical"],
        help="log level (LUBMON_LOG_LEVEL, default info)",
    )
    parser.set_defaults(handler=run)


#: The files prometheus-client writes in PROMETHEUS_MULTIPROC_DIR: <type>_<pid>.db.
METRICS_FILE = re.compile(r"^(counter|gauge|histogram|summary)_[a-z_]*\d+\.db$")


_OWN_DIRECTORY = "give the metrics a directory of their own"


class MetricsDirectoryError(ValueError):
    """PROMETHEUS_MULTIPROC_DIR is not a directory of prometheus-client's own files."""


def prepare_multiprocess_metrics(settings: Settings) -> Path | None:
    """Give several workers one metrics directory (PROMETHEUS_MULTIPROC_DIR), emptied before they start.

    Without it each worker counts alone and a scrape sees only the worker that answers it. With one
    worker and no directory configured, metrics stay in memory. Only prometheus-client's own files are
    deleted (values of an earlier run's workers). A directory that is the data directory, holds the
    SQLite database or holds any other ``.db`` file is refused (MetricsDirectoryError): emptying it
    deleted the database once (a review found it).
    """
    from service.metrics import MULTIPROC_ENV

    configured = os.environ.get(MULTIPROC_ENV)
    if not configured and settings.workers == 1:
        return None
    directory = Path(configured) if configured else settings.data_dir / "prometheus-multiproc"
    where = f"{MULTIPROC_ENV}={directory}"
    if directory.resolve() == settings.data_dir.resolve():
        raise MetricsDirectoryError(
            f"{where} is the data directory; give the metrics a directory of their own"
        )
    database = settings.sqlite_path()
    if database is not None and database.resolve().parent == directory.resolve():
        raise MetricsDirectoryError(
            f"{where} holds the SQLite database {database}; give the metrics their own"
        )
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except FileExistsError:  # a file where the directory should be
        raise MetricsDirectoryError(f"{where} exists and is not a directory; {_OWN_DIRECTORY}") from None
    except OSError as exc:
        raise MetricsDirectoryError(f"{where} cannot be created ({exc.strerror}: {exc.filename})") from None
    files = sorted(directory.glob("*.db"))
    foreign = [f.name for f in files if not METRICS_FILE.match(f.name)]
    if foreign:
        raise MetricsDirectoryError(
            f"{where} holds {', '.join(foreign)}, which prometheus-client did not write; {_OWN_DIRECTORY}"
        )
    for stale in files:
        stale.unlink()
    os.environ[MULTIPROC_ENV] = str(directory)
    return directory


MATH_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_math_thread() -> None:
    """One BLAS/OpenMP thread per process unless the environment says otherwise.

    The service runs requests in parallel already (threads, workers, feature processes); the small
    banded solves of a window gain nothing from BLAS threads, whose spinning workers then compete with
    the request threads for the cores (measured: 10.5 against 7.5 ms of server CPU per window). Set
    before the workers import numpy, which reads it once.
    """
    for name in MATH_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


#: File descriptors a worker needs besides its connections: database connections, the feature
#: processes' pipes, logs, the metrics files, the event loop's own (a quarter of a smaller limit).
RESERVED_FILES = 256
#: The fewest files kept for a worker itself under a smaller limit: the refused connections lingering
#: before their close (service.protocol.MAX_LINGERING, 16) are open files too, and the worker's own are
#: about 20 when idle on SQLite (a quarter of a 128-file limit, 32, left it none to spare).
MIN_RESERVED_FILES = 64


def fit_open_files(max_connections: int) -> tuple[int, str | None]:
    """Raise this process's soft open-file limit (inherited by the workers) to fit ``max_connections``
    plus :data:`RESERVED_FILES`, up to the hard limit; the connection cap that fits, and a warning when
    that is less than asked.

    Without it a worker out of descriptors cannot accept a connection, open the database or answer: a
    shell's soft limit is often 1024 while its hard limit is far higher.
    """
    import resource

    needed = max_connections + RESERVED_FILES
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft != resource.RLIM_INFINITY and soft < needed:
        target = needed if hard == resource.RLIM_INFINITY else min(needed, hard)
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):
            pass
    if soft == resource.RLIM_INFINITY or soft >= needed:
        return max_connections, None
    fitted = max(1, soft - max(min(RESERVED_FILES, soft // 4), MIN_RESERVED_FILES))
    return fitted, (
        f"LUBMON_MAX_CONNECTIONS={max_connections} needs {needed} open files, and the limit is {soft} "
        f"(hard {hard}); each worker holds at most {fitted} connections (raise the limit, 'ulimit -n')"
    )


#: The first 16 bytes of every SQLite 3 database file (an empty file is an empty database too).
SQLITE_HEADER = b"SQLite format 3\x00"


def foreign_sqlite_file(path: Path | None) -> str | None:
    """Why the SQLite database ``path`` cannot be served (a file that is not a SQLite database, or a
    directory), or None (no such file yet, an empty one, a database, or PostgreSQL).

    Such a file made the lifespan fail with two chained tracebacks ('file is not a database') and exit 1,
    'the workers failed to start', for what is a wrong LUBMON_DATABASE_URL.
    """
    if path is None or not path.exists():
        return None
    if path.is_dir():
        return f"the SQLite database {path} is a directory; LUBMON_DATABASE_URL must name a file"
    if not path.is_file():
        # A FIFO: opening it to read the header waited for a writer, so serve hung without a word.
        return f"the SQLite database {path} is not a regular file; LUBMON_DATABASE_URL must name a file"
    try:
        with path.open("rb") as handle:
            head = handle.read(len(SQLITE_HEADER))
    except OSError as exc:
        return f"the SQLite database {path} cannot be read ({exc.strerror})"
    if head and head != SQLITE_HEADER:
        return (
            f"{path} is not a SQLite database (it does not start with SQLite's header); check "
            "LUBMON_DATABASE_URL, or give lubmon a new file and run 'lubmon db upgrade'"
        )
    return None


def run(args: argparse.Namespace) -> int:
    from service.cli._common import load_settings
    from service.security import api_keys_exist
    from service.settings import ENV_PREFIX, UnsafeConfigurationError, check_bind_is_safe

    settings = load_settings(host=args.host, port=args.port, workers=args.workers, log_level=args.log_level)
    if settings is None:
        return 2
    not_sqlite = foreign_sqlite_file(settings.sqlite_path())
    if not_sqlite is not None:
        print(f"lubmon: {not_sqlite}", file=sys.stderr)
        return 2
    try:
        check_bind_is_safe(settings.host, api_keys_exist=lambda: api_keys_exist(settings))
    except UnsafeConfigurationError as exc:
        print(f"lubmon: {exc}", file=sys.stderr)
        return 2

    import uvicorn

    from service.logs import configure_logging, logging_config
    from service.protocol import HeadLimitedHttpToolsProtocol

    # Worker processes build their settings from the environment; give them exactly these.
    for field in ("host", "port", "workers", "log_level", "data_dir", "database_url"):
        os.environ[ENV_PREFIX + field.upper()] = str(getattr(settings, field))
    configure_logging(settings.log_level)
    connections, warning = fit_open_files(settings.max_connections)
    os.environ[ENV_PREFIX + "MAX_CONNECTIONS"] = str(connections)
    if warning is not None:
        logging.getLogger("lubmon.serve").warning("%s", warning)
    try:
        prepare_multiprocess_metrics(settings)
    except MetricsDirectoryError as exc:
        print(f"lubmon: {exc}", file=sys.stderr)
        return 2
    one_math_thread()
    config = uvicorn.Config(
        "service.app:create_app_from_env",
        factory=True,
        http=HeadLimitedHttpToolsProtocol,
        host=settings.host,
        port=settings.port,
        workers=settings.workers,
        log_config=logging_config(settings.log_level),
        log_level=settings.log_level,
        access_log=False,
        server_header=False,
        proxy_headers=False,
        root_path=settings.root_path,  # a reverse proxy's prefix (LUBMON_ROOT_PATH)
        timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
    )
    return 0 if serve_until_stopped(config) else 1


#: How long a stop waits for requests in flight [s] (a container's stop grace period must exceed it).
GRACEFUL_SHUTDOWN_S = 10


def serve_until_stopped(config: Any) -> bool:
    """Run uvicorn (one process, or a supervisor of ``config.workers``) until it stops; whether it
    started. ``uvicorn.run`` itself exits 3 when its one worker fails to start, and returns normally
    when a supervised worker does, so a supervisor restarting on failure saw a clean stop. With several
    workers the supervisor binds the socket itself, and uvicorn exits 3 when it cannot, logging only the
    OS error ('Address already in use'): here that is a failed start too, and the address is named."""
    import uvicorn
    from uvicorn.config import STARTUP_FAILURE
    from uvicorn.supervisors import Multiprocess

    if config.workers <= 1:
        server = uvicorn.Server(config)
        try:
            server.run()
        except SystemExit as exc:  # uvicorn's own exit when the application does not start
            if exc.code != STARTUP_FAILURE:
                raise
            return False
        return bool(server.started)
    try:
        socket = config.bind_socket()
    except SystemExit as exc:  # uvicorn's own exit when the address cannot be bound
        if exc.code != STARTUP_FAILURE:
            raise
        print(f"lubmon: cannot bind {config.host}:{config.port}; no worker was started", file=sys.stderr)
        return False
    supervisor = Multiprocess(config, sockets=[socket])
    supervisor.run()
    return not any(process.exitcode == STARTUP_FAILURE for process in supervisor.processes)
