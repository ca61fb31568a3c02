"""lubmon's configuration: one settings class, read from ``LUBMON_*`` environment variables.

Every process (``lubmon serve``, each uvicorn worker, ``lubmon db``) builds one :class:`Settings` and
validates it before doing anything else, so a bad value stops the start-up with a message that names
the variable instead of failing later inside a request.
"""

from __future__ import annotations

import ipaddress
import logging
import os
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, SecretStr, ValidationInfo, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError

ENV_PREFIX = "LUBMON_"
SQLITE_FILE_NAME = "lubmon.db"
MIB = 1024 * 1024
DAY_S = 86400.0
YEAR_S = 365.25 * DAY_S

#: A reverse proxy's path prefix: absolute, no trailing slash, nothing to escape in a URL or in HTML.
_ROOT_PATH = re.compile(r"(/(?!\.{1,2}(?:/|$))[A-Za-z0-9._~-]+)+")

LogLevel = Literal["debug", "info", "warning", "error", "critical"]


class UnsafeConfigurationError(RuntimeError):
    """The configuration is valid field by field but unsafe as a whole; the service refuses to start."""


class Settings(BaseSettings):
    """Runtime configuration of lubmon, one field per ``LUBMON_<FIELD>`` environment variable.

    Constructor keywords override the environment (the command line uses them for ``--host`` and
    friends); unknown keywords are an error.
    """

    # hide_input_in_errors: a ValidationError's text (a worker's traceback) would otherwise show the
    # values given, passwords in a database URL among them.
    model_config = SettingsConfigDict(
        env_prefix=ENV_PREFIX, extra="forbid", validate_default=True, frozen=True, hide_input_in_errors=True
    )

    data_dir: Path = Field(
        default=Path("var"),
        description="Directory for lubmon's files; the default SQLite database lives here.",
    )
    # The two password settings come before database_url, whose validator applies them.
    database_password: SecretStr | None = Field(
        default=None,
        description=(
            "Password of the PostgreSQL user, given as it is (no URL encoding): lubmon puts it into the "
            "database URL itself. For a URL without a password; empty means none."
        ),
    )
    database_password_file: Path | None = Field(
        default=None,
        description=(
            "A file holding the PostgreSQL password (a trailing newline is dropped), such as a Docker "
            "secret; instead of database_password."
        ),
    )
    database_url: str = Field(
        default="",
        description=(
            "SQLAlchemy URL of the database: sqlite:///PATH or postgresql+psycopg://USER@HOST:PORT/DB. "
            f"Empty means sqlite:///<data_dir>/{SQLITE_FILE_NAME}."
        ),
    )
    host: str = Field(default="127.0.0.1", min_length=1, description="Address the HTTP server binds to.")
    port: Annotated[int, Field(ge=1, le=65535)] = Field(default=8000, description="TCP port to bind.")
    workers: Annotated[int, Field(ge=1, le=64)] = Field(default=1, description="uvicorn worker processes.")
    log_level: LogLevel = Field(default="info", description="Level of lubmon's and uvicorn's logs.")

    max_body_bytes: Annotated[int, Field(ge=1024)] = Field(
        default=16 * MIB, description="Largest request body accepted [bytes]; larger bodies get 413."
    )
    body_read_timeout_s: Annotated[float, Field(gt=0, le=3600)] = Field(
        default=30.0,
        description="Time allowed to receive a whole request body [s]; slower clients get 408.",
    )
    max_connections: Annotated[int, Field(ge=1, le=1_000_000)] = Field(
        default=1000,
        description=(
            "Most open HTTP connections per worker process (lubmon serve); one more is answered 503 "
            "too-many-connections and closed. lubmon serve raises the open-file limit to fit it."
        ),
    )
    max_samples: Annotated[int, Field(ge=1)] = Field(
        default=2 * MIB,
        description="Most samples accepted in one vibration window (2 Mi float64 samples = 16 MiB).",
    )
    max_batch_items: Annotated[int, Field(ge=1)] = Field(
        default=1000, description="Most items accepted in one batch request."
    )

    db_connect_timeout_s: Annotated[int, Field(ge=1, le=60)] = Field(
        default=2,
        description="Time allowed to open a PostgreSQL connection [s] (libpq counts whole seconds).",
    )
    db_pool_size: Annotated[int, Field(ge=1, le=100)] = Field(
        default=5, description="Pooled PostgreSQL connections per process."
    )
    sqlite_busy_timeout_s: Annotated[float, Field(gt=0, le=600)] = Field(
        default=15.0,
        description="Time a SQLite writer waits for another writer's lock before giving up [s].",
    )
    retry_after_s: Annotated[int, Field(ge=1, le=3600)] = Field(
        default=5, description="Retry-After sent with 503 responses when the database is unavailable [s]."
    )

    default_film_max_age_s: Annotated[float, Field(gt=0, le=10 * YEAR_S)] = Field(
        default=3600.0,
        description=(
            "Staleness limit of film readings for assets created without one [s]: a vibration window "
            "uses the latest film reading at most this much older than itself."
        ),
    )
    default_roughness_max_age_s: Annotated[float, Field(gt=0, le=10 * YEAR_S)] = Field(
        default=7 * DAY_S,
        description="Staleness limit of roughness readings for assets created without one [s].",
    )
    max_lateness_s: Annotated[float, Field(ge=0, le=10 * YEAR_S)] = Field(
        default=7 * DAY_S,
        description=(
            "A reading or event measured more than this before the asset's latest vibration window, "
            "indicators reading or event (film and roughness readings do not count) is refused with "
            "409 reading-too-late [s]."
        ),
    )
    max_recompute: Annotated[int, Field(ge=0, le=1_000_000)] = Field(
        default=1000,
        description=(
            "Most stored assessments a late reading or event may recompute; beyond it the item is refused "
            "with 409 reading-too-late."
        ),
    )
    max_clock_skew_s: Annotated[float, Field(ge=0, le=YEAR_S)] = Field(
        default=300.0,
        description="Timestamps further than this in the future are refused (422 reading-in-future) [s].",
    )
    raw_retention_s: Annotated[float, Field(ge=0, le=10 * YEAR_S)] = Field(
        default=0.0,
        description=(
            "How long raw vibration windows are kept after they arrive [s]; 0 keeps none (only their "
            "features are stored)."
        ),
    )
    feature_processes: Annotated[int, Field(ge=0, le=64)] | Literal["auto"] = Field(
        default="auto",
        description=(
            "Processes per worker that compute reading features (0: in the request's thread). The features "
            "are pure CPU; in their own processes they do not hold the worker's GIL while it serves HTTP and "
            "writes to the database. 'auto' gives each worker one when the CPUs this process may use "
            "(its affinity, capped by its cgroup's CPU quota) are at least twice LUBMON_WORKERS, else 0."
        ),
    )
    auth_cache_s: Annotated[float, Field(ge=0, le=60)] = Field(
        default=1.0,
        description=(
            "How long an API key check is remembered [s]: a revoked key, or the first key created, takes "
            "effect within this time. 0 checks the database on every request."
        ),
    )
    history_max_limit: Annotated[int, Field(ge=1, le=100_000)] = Field(
        default=1000, description="Largest page of GET .../history (the limit parameter)."
    )
    root_path: str = Field(
        default="",
        description=(
            "The path prefix under which a reverse proxy serves lubmon and which it strips, e.g. /lubmon "
            "(uvicorn's root_path): /docs and /openapi.json name their URLs under it. Empty: none."
        ),
    )

    @field_validator("data_dir")
    @classmethod
    def _absolute_data_dir(cls, value: Path) -> Path:
        # Resolved once, so that workers started from another directory agree on the same files.
        return value.expanduser().resolve()

    @field_validator("root_path")
    @classmethod
    def _a_path_prefix(cls, value: str) -> str:
        prefix = value.strip().rstrip("/")
        if prefix and not _ROOT_PATH.fullmatch(prefix):
            raise ValueError(
                f"must be empty or a path such as /lubmon (segments of A-Z a-z 0-9 . _ ~ -), not {value!r}"
            )
        return prefix

    @field_validator("host")
    @classmethod
    def _strip_host(cls, value: str) -> str:
        return value.strip().strip("[]")

    @field_validator("feature_processes", mode="before")
    @classmethod
    def _auto_or_a_count(cls, value: object) -> object:
        # One message for both members of the union, instead of one per member ('constrained-int', ...).
        text = value.strip().lower() if isinstance(value, str) else value
        if text == "auto":
            return "auto"
        count: int | None = None
        if isinstance(text, int) and not isinstance(text, bool):
            count = text
        elif isinstance(text, str) and text.lstrip("+-").isdigit():
            count = int(text)
        if count is None or not 0 <= count <= 64:
            raise ValueError(f"must be 'auto' or a whole number from 0 to 64, not {value!r}")
        return count

    @field_validator("database_password")
    @classmethod
    def _empty_password_is_none(cls, value: SecretStr | None) -> SecretStr | None:
        return value if value is not None and value.get_secret_value() else None

    @field_validator("database_password_file")
    @classmethod
    def _readable_password_file(cls, value: Path | None, info: ValidationInfo) -> Path | None:
        if value is None:
            return None
        if info.data.get("database_password") is not None:
            raise ValueError(
                f"give the password in {ENV_PREFIX}DATABASE_PASSWORD or {ENV_PREFIX}DATABASE_PASSWORD_FILE, "
                "not both"
            )
        read_password_file(value)  # the error here names this setting; database_url reads it again
        return value

    @field_validator("database_url")
    @classmethod
    def _resolve_database_url(cls, value: str, info: ValidationInfo) -> str:
        # data_dir and the password settings are declared first, so they are validated (or have failed).
        data_dir = info.data.get("data_dir")
        if data_dir is None:
            raise ValueError("cannot resolve database_url without a valid data_dir")
        url = normalise_database_url(value, data_dir=data_dir)
        secret: SecretStr | None = info.data.get("database_password")
        password_file: Path | None = info.data.get("database_password_file")
        if secret is not None:
            return with_password(url, secret.get_secret_value(), source=f"{ENV_PREFIX}DATABASE_PASSWORD")
        if password_file is not None:
            return with_password(
                url, read_password_file(password_file), source=f"{ENV_PREFIX}DATABASE_PASSWORD_FILE"
            )
        return url

    @property
    def is_sqlite(self) -> bool:
        """True when the database is a SQLite file."""
        return self.database_url.startswith("sqlite")

    def sqlite_path(self) -> Path | None:
        """The SQLite database file, or None for PostgreSQL."""
        if not self.is_sqlite:
            return None
        database = make_url(self.database_url).database
        return Path(database) if database else None


def normalise_database_url(url: str, *, data_dir: Path) -> str:
    """Check a database URL and put it in the form lubmon's engine expects.

    An empty URL means the SQLite file under ``data_dir``. ``postgresql://`` and ``postgres://`` name
    the psycopg 3 driver, the only PostgreSQL driver lubmon installs. Relative SQLite paths are made
    absolute so that every process opens the same file.
    """
    url = url.strip()
    if not url:
        return f"sqlite:///{data_dir / SQLITE_FILE_NAME}"
    for alias in ("postgres://", "postgresql://"):
        if url.startswith(alias):
            url = "postgresql+psycopg://" + url[len(alias) :]
    try:
        parsed = make_url(url)
    except ArgumentError as exc:
        raise ValueError(f"database_url is not a database URL: {exc}") from None
    # The backend first: the driver name of a URL without one comes from loading its dialect, and
    # SQLAlchemy cannot load a dialect it does not know (NoSuchModuleError instead of a message).
    backend = parsed.get_backend_name()
    if backend not in ("sqlite", "postgresql"):
        raise ValueError(
            f"database_url: unsupported database {backend!r}; lubmon supports sqlite:///PATH and "
            "postgresql+psycopg://USER@HOST:PORT/DB"
        )
    driver = parsed.get_driver_name()
    if backend == "sqlite":
        if driver != "pysqlite":
            raise ValueError(f"database_url: SQLite is supported through the sqlite3 module, not {driver!r}")
        if not parsed.database or parsed.database == ":memory:":
            raise ValueError("database_url: SQLite needs a file path (an in-memory database is per process)")
        if parsed.database.startswith("file:"):
            raise ValueError("database_url: give the SQLite file as a path, not a file: URI")
        path = Path(parsed.database).expanduser()
        if not path.is_absolute():
            path = path.resolve()
        return parsed.set(database=str(path)).render_as_string(hide_password=False)
    if driver != "psycopg":
        raise ValueError(f"database_url: use postgresql+psycopg:// (psycopg 3), not the {driver!r} driver")
    if parsed.host and "@" in parsed.host:
        # A password with an unencoded '@': the URL splits at its first '@' after the password's colon,
        # so the rest of the password became the host, and masking hid only its start. Not echoed.
        raise ValueError(
            "database_url: the host part holds an '@'; an '@' in the password must be URL-encoded as %40 "
            f"(p%40ss for p@ss), or give the password in {ENV_PREFIX}DATABASE_PASSWORD"
        )
    return parsed.render_as_string(hide_password=False)


def read_password_file(path: Path) -> str:
    """The password in ``path``, without the trailing newline most editors and ``echo`` add."""
    try:
        password = path.expanduser().read_text(encoding="utf-8").rstrip("\r\n")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    if not password:
        raise ValueError(f"{path} is empty")
    return password


def with_password(url: str, password: str, *, source: str) -> str:
    """The PostgreSQL ``url`` with ``password`` set, encoded as the URL needs it.

    SQLAlchemy URL-decodes the password part of a URL string, so a password with ``@``, ``/``, ``:`` or
    ``%`` cannot be pasted into one; :meth:`sqlalchemy.engine.URL.set` takes it as it is and
    :meth:`~sqlalchemy.engine.URL.render_as_string` encodes it, so that ``make_url`` gives it back
    exactly. A URL that already holds the same password is accepted (``lubmon serve`` hands its
    workers the full URL), another password is refused. Messages never include the password.
    """
    parsed = make_url(url)
    if parsed.get_backend_name() != "postgresql":
        raise ValueError(f"database_url: {source} is for PostgreSQL; a SQLite database takes no password")
    if parsed.password is not None and parsed.password != password:
        raise ValueError(
            f"database_url holds a password and {source} gives another; give the password in one place"
        )
    return parsed.set(password=password).render_as_string(hide_password=False)


def available_cpus(
    proc_cgroup: Path = Path("/proc/self/cgroup"), cgroup_root: Path = Path("/sys/fs/cgroup")
) -> float:
    """CPUs this process may use: its affinity mask, capped by the tightest CPU quota on the way from its
    cgroup up to the root, in cgroup v2 (``cpu.max``) or v1 (``cpu.cfs_quota_us`` over
    ``cpu.cfs_period_us``). A quota can give a fraction: 1.5 for a container started with ``--cpus=1.5``.
    """
    try:
        count = float(len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        count = float(os.cpu_count() or 1)
    quota = _cgroup_cpu_quota(proc_cgroup, cgroup_root)
    return count if quota is None else min(count, quota)


def _cgroup_cpu_quota(proc_cgroup: Path, cgroup_root: Path) -> float | None:
    """The tightest CPU quota [CPUs] of this process's cgroups and their parents; None without one."""
    try:
        lines = proc_cgroup.read_text().splitlines()
    except OSError:
        lines = []
    places: list[tuple[Path, str, bool]] = []  # (mount, cgroup path, cgroup v2?)
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        hierarchy, controllers, path = parts
        if hierarchy == "0" and not controllers:
            places.append((cgroup_root, path, True))
        elif "cpu" in controllers.split(","):
            for mount in (cgroup_root / controllers, cgroup_root / "cpu", cgroup_root / "cpu,cpuacct"):
                if mount.is_dir():
                    places.append((mount, path, False))
                    break
    if not places:
        places = [(cgroup_root, "/", True)]
    quotas = []
    for mount, path, v2 in places:
        # From the cgroup up to the mount's root. Inside a container the path can name the host's
        # hierarchy, which is not mounted there: such directories do not exist and give nothing.
        steps = [part for part in path.split("/") if part]
        for depth in range(len(steps), -1, -1):
            directory = mount.joinpath(*steps[:depth])
            quota = _quota_v2(directory) if v2 else _quota_v1(directory)
            if quota is not None:
                quotas.append(quota)
    return min(quotas) if quotas else None


def _quota_v2(directory: Path) -> float | None:
    try:
        quota, period = (directory / "cpu.max").read_text().split()[:2]
        if quota == "max" or int(period) <= 0:
            return None
        return int(quota) / int(period)
    except (OSError, ValueError):
        return None


def _quota_v1(directory: Path) -> float | None:
    try:
        quota = int((directory / "cpu.cfs_quota_us").read_text())
        period = int((directory / "cpu.cfs_period_us").read_text())
    except (OSError, ValueError):
        return None
    return None if quota <= 0 or period <= 0 else quota / period


def feature_processes_of(settings: Settings, cpus: float | None = None) -> int:
    """The feature processes each worker runs: ``LUBMON_FEATURE_PROCESSES``, or for 'auto' one when the
    CPUs (default :func:`available_cpus`) are at least twice ``LUBMON_WORKERS``, so that every worker's
    features get a CPU of their own; with fewer, extra processes would only compete with the workers.

    'auto' knows the workers only from ``LUBMON_WORKERS`` (``lubmon serve --workers`` sets it): uvicorn
    run directly with ``--workers``, or several replicas on one host, need the number set explicitly.
    """
    if settings.feature_processes != "auto":
        return settings.feature_processes
    cpus = available_cpus() if cpus is None else cpus
    return 1 if cpus >= 2 * settings.workers else 0


OTHER_VARIABLES: frozenset[str] = frozenset(
    {
        ENV_PREFIX + "API_KEY_FILES",  # deploy/entrypoint.sh
        ENV_PREFIX + "MIGRATE",  # deploy/entrypoint.sh
        ENV_PREFIX + "DB_PASSWORD",  # docker-compose.yml, on the host that runs docker compose
        ENV_PREFIX + "KEY",  # the user guide's examples: a client's API key
        ENV_PREFIX + "TEST_POSTGRES_URL",  # the test suite and the benchmarks
    }
)
"""``LUBMON_`` variables that are not settings but are read by lubmon's scripts, tests or examples."""


def unknown_variables(environ: Mapping[str, str] | None = None) -> list[str]:
    """One warning per ``LUBMON_`` variable in ``environ`` (default ``os.environ``) that lubmon does not
    read, with the closest setting's name when one is close: a misspelt setting is otherwise ignored in
    silence. Names are compared without regard to case, as the settings are read."""
    import difflib

    environ = os.environ if environ is None else environ
    fields = [name.upper() for name in Settings.model_fields]
    known = {*(ENV_PREFIX + field for field in fields), *OTHER_VARIABLES}
    warnings = []
    for name in sorted(environ):
        upper = name.upper()
        if not upper.startswith(ENV_PREFIX) or upper in known:
            continue
        # Compared without the prefix, which every name shares and which would make any two look alike.
        close = difflib.get_close_matches(upper.removeprefix(ENV_PREFIX), fields, n=1, cutoff=0.7)
        hint = f" (did you mean {ENV_PREFIX}{close[0]}?)" if close else ""
        warnings.append(f"{name} is not a lubmon setting and is ignored{hint}")
    return warnings


def is_loopback_host(host: str) -> bool:
    """True when ``host`` names only this machine (127.0.0.0/8, ::1 or localhost)."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        # A host name other than localhost may resolve anywhere; treat it as exposed.
        return False


def check_bind_is_safe(host: str, *, api_keys_exist: Callable[[], bool | None]) -> None:
    """Refuse to serve beyond loopback while nobody can authenticate.

    Parameters
    ----------
    host : str
        The address the server is about to bind.
    api_keys_exist : callable
        Says whether at least one usable API key exists, or None when the database cannot be reached
        to tell. It is only called for a non-loopback bind, so a loopback start never touches the
        database.

    Raises
    ------
    UnsafeConfigurationError
        When ``host`` is not a loopback address and ``api_keys_exist()`` is false.

    Notes
    -----
    An unreachable database does not stop the start (the operations review found a worker restarted
    during a PostgreSQL outage refusing "no API key exists", which stopped the whole server): the open
    mode never applies to a non-loopback bind (:func:`service.security.authenticate`), so such a server
    answers nothing without a key, and ``/readyz`` says 503 until the database is back.
    """
    if is_loopback_host(host):
        return
    exists = api_keys_exist()
    if exists is None:
        logging.getLogger("lubmon.app").warning(
            "cannot tell whether an API key exists: the database cannot be reached; starting on %r "
            "anyway (every request needs a key there; /readyz says 503 until the database is back)",
            host,
        )
        return
    if not exists:
        raise UnsafeConfigurationError(
            f"refusing to bind {host!r}: no API key exists, so anyone who can reach this address could "
            "use the service. Bind to 127.0.0.1 (LUBMON_HOST), or create an API key first."
        )
