"""Settings: defaults, the LUBMON_ environment, URL normalisation and the start-up bind check."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError
from sqlalchemy.engine import make_url

from service.db.engine import describe_url
from service.settings import (
    MIB,
    Settings,
    UnsafeConfigurationError,
    available_cpus,
    check_bind_is_safe,
    feature_processes_of,
    is_loopback_host,
    normalise_database_url,
    unknown_variables,
)


@pytest.fixture(autouse=True)
def _clean_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each test sees only the LUBMON_ variables it sets (make exports some)."""
    import os

    for name in list(os.environ):
        if name.startswith("LUBMON_"):
            monkeypatch.delenv(name)


def test_defaults_put_sqlite_under_the_data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    settings = Settings()
    assert settings.data_dir == tmp_path / "var"
    assert settings.database_url == f"sqlite:///{tmp_path / 'var' / 'lubmon.db'}"
    assert settings.sqlite_path() == tmp_path / "var" / "lubmon.db"
    assert (settings.host, settings.port, settings.workers, settings.log_level) == (
        "127.0.0.1",
        8000,
        1,
        "info",
    )
    assert settings.max_body_bytes == 16 * MIB
    assert settings.body_read_timeout_s == 30.0
    assert settings.is_sqlite


def test_environment_with_prefix_is_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LUBMON_DATA_DIR", str(tmp_path / "d"))
    monkeypatch.setenv("LUBMON_PORT", "8123")
    monkeypatch.setenv("LUBMON_WORKERS", "2")
    monkeypatch.setenv("LUBMON_MAX_BODY_BYTES", "2048")
    monkeypatch.setenv("LUBMON_LOG_LEVEL", "warning")
    settings = Settings()
    assert settings.port == 8123
    assert settings.workers == 2
    assert settings.max_body_bytes == 2048
    assert settings.log_level == "warning"
    assert settings.database_url == f"sqlite:///{tmp_path / 'd' / 'lubmon.db'}"


def test_keywords_override_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LUBMON_PORT", "8123")
    assert Settings(port=9000).port == 9000


@pytest.mark.parametrize(
    ("given", "expected"),
    [
        ("postgresql://u@db:5432/lubmon", "postgresql+psycopg://u@db:5432/lubmon"),
        ("postgres://u:p%40ss@db/lubmon", "postgresql+psycopg://u:p%40ss@db/lubmon"),
        ("postgresql+psycopg://u@db/lubmon", "postgresql+psycopg://u@db/lubmon"),
        ("sqlite:////abs/file.db", "sqlite:////abs/file.db"),
    ],
)
def test_database_urls_are_normalised(given: str, expected: str, tmp_path: Path) -> None:
    assert normalise_database_url(given, data_dir=tmp_path) == expected


def test_relative_sqlite_path_becomes_absolute(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert normalise_database_url("sqlite:///rel/x.db", data_dir=tmp_path) == f"sqlite:///{tmp_path}/rel/x.db"


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("mysql://root@localhost/x", "unsupported database 'mysql'"),
        # a dialect SQLAlchemy does not know: refused by name, not by failing to load its plugin
        ("foo://bar", "unsupported database 'foo'; lubmon supports sqlite:///PATH and postgresql"),
        ("sqlite+foo:///x.db", "through the sqlite3 module, not 'foo'"),
        ("postgresql+psycopg2://u@h/x", "not the 'psycopg2' driver"),
        ("sqlite://", "needs a file path"),
        ("sqlite:///:memory:", "needs a file path"),
        ("not a url", "not a database URL"),
    ],
)
def test_bad_database_urls_are_refused(url: str, message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        Settings(database_url=url)


def test_an_unencoded_at_sign_in_a_postgresql_password_is_refused_without_echoing_it(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The URL splits at the first '@', so the rest of the password ('ss') became the host: the command
    failed on resolving host 'ss@db.example', and the masked URL of the messages and the start-up log
    showed 'lubmon:***@ss@db.example', the password's tail in clear."""
    from service.cli._common import load_settings

    assert load_settings(database_url="postgresql://lubmon:p@ss@db.example:5432/lubmon") is None
    err = capsys.readouterr().err
    assert err == (
        "lubmon: invalid configuration:\n  --database-url: the host part holds an '@'; an '@' in the "
        "password must be URL-encoded as %40 (p%40ss for p@ss), or give the password in "
        "LUBMON_DATABASE_PASSWORD\n"
    )
    assert "ss@" not in err
    # an '@' in the user name alone is read right (as user@tenant), and the encoded password works
    assert load_settings(database_url="postgresql://user@tenant@db.example/lubmon") is not None
    settings = load_settings(database_url="postgresql://lubmon:p%40ss@db.example/lubmon")
    assert settings is not None
    assert make_url(settings.database_url).password == "p@ss"


@pytest.mark.parametrize(
    ("field", "value"),
    [("port", 0), ("port", 70000), ("workers", 0), ("max_body_bytes", 10), ("body_read_timeout_s", 0)],
)
def test_out_of_range_values_are_refused(field: str, value: int) -> None:
    with pytest.raises(ValidationError, match=field):
        Settings(**{field: value})


def test_unknown_keyword_is_refused() -> None:
    with pytest.raises(ValidationError, match="extra"):
        Settings(prot=8000)  # type: ignore[call-arg]


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.5.6.7", True),
        ("::1", True),
        ("localhost", True),
        ("0.0.0.0", False),
        ("::", False),
        ("192.0.2.10", False),
        ("example.org", False),
    ],
)
def test_loopback_detection(host: str, loopback: bool) -> None:
    assert is_loopback_host(host) is loopback


def test_bind_check_allows_loopback_without_asking_for_keys() -> None:
    def must_not_be_called() -> bool:
        raise AssertionError("a loopback bind must not look up keys")

    check_bind_is_safe("127.0.0.1", api_keys_exist=must_not_be_called)


def test_bind_check_refuses_exposed_bind_without_keys() -> None:
    with pytest.raises(UnsafeConfigurationError, match=r"refusing to bind '0\.0\.0\.0': no API key exists"):
        check_bind_is_safe("0.0.0.0", api_keys_exist=lambda: False)


def test_bind_check_allows_exposed_bind_once_keys_exist() -> None:
    check_bind_is_safe("0.0.0.0", api_keys_exist=lambda: True)


def test_settings_are_immutable() -> None:
    settings = Settings()
    with pytest.raises(ValidationError, match="frozen"):
        settings.port = 1  # type: ignore[misc]


def test_every_setting_is_documented() -> None:
    operations = (Path(__file__).resolve().parents[2] / "docs" / "operations.md").read_text()
    missing = [name for name in Settings.model_fields if f"`LUBMON_{name.upper()}`" not in operations]
    assert missing == []


def test_feature_processes_default_to_auto_one_per_worker_with_a_spare_cpu_each() -> None:
    assert Settings().feature_processes == "auto"
    cases = {  # (CPUs, workers): feature processes per worker
        (1, 1): 0,
        (2, 1): 1,
        (2, 2): 0,
        (3, 2): 0,
        (4, 2): 1,
        (16, 1): 1,  # one is enough: a worker's own Python bounds it long before its features do
    }
    got = {
        (cpus, workers): feature_processes_of(Settings(workers=workers), cpus=cpus) for cpus, workers in cases
    }
    assert got == cases
    assert feature_processes_of(Settings(feature_processes=3, workers=2), cpus=1) == 3  # a number is kept


def test_feature_processes_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LUBMON_FEATURE_PROCESSES", "2")
    assert Settings().feature_processes == 2
    monkeypatch.setenv("LUBMON_FEATURE_PROCESSES", "auto")
    assert Settings().feature_processes == "auto"
    for bad in ("many", "-1", "65", "1.5"):
        monkeypatch.setenv("LUBMON_FEATURE_PROCESSES", bad)
        with pytest.raises(ValidationError, match="feature_processes"):
            Settings()


def _cgroup_tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_available_cpus_takes_the_affinity_capped_by_the_tightest_cgroup_quota(tmp_path: Path) -> None:
    import os

    affinity = float(len(os.sched_getaffinity(0)))
    v2 = "0::/system.slice/lubmon.service\n"
    cases: dict[str, tuple[str, dict[str, str], float]] = {
        # name: (/proc/self/cgroup, files under the cgroup mount, expected CPUs)
        "no cgroup file, no quota": ("", {}, affinity),
        "v2 at the root, no quota": ("0::/\n", {"cpu.max": "max 100000\n"}, affinity),
        "v2 at the root, 1.5 CPUs": ("0::/\n", {"cpu.max": "150000 100000\n"}, min(affinity, 1.5)),
        "v2 at the root, half a CPU": ("0::/\n", {"cpu.max": "50000 100000\n"}, min(affinity, 0.5)),
        "v2 nested, the parent tighter": (
            v2,
            {
                "system.slice/lubmon.service/cpu.max": "300000 100000\n",
                "system.slice/cpu.max": "100000 100000\n",
            },
            min(affinity, 1.0),
        ),
        "v2 path of the host, not mounted here (container)": (
            "0::/docker/abc\n",
            {"cpu.max": "120000 100000\n"},
            min(affinity, 1.2),
        ),
        "v1 cpu,cpuacct": (
            "12:memory:/x\n4:cpu,cpuacct:/x\n",
            {"cpu,cpuacct/x/cpu.cfs_quota_us": "100000\n", "cpu,cpuacct/x/cpu.cfs_period_us": "100000\n"},
            min(affinity, 1.0),
        ),
        "v1 without a quota": (
            "4:cpu,cpuacct:/\n",
            {"cpu,cpuacct/cpu.cfs_quota_us": "-1\n", "cpu,cpuacct/cpu.cfs_period_us": "100000\n"},
            affinity,
        ),
        "garbage": ("not a cgroup line\n", {"cpu.max": "lots\n"}, affinity),
        "a zero period": ("0::/\n", {"cpu.max": "100000 0\n"}, affinity),
    }
    got = {}
    for number, (name, (proc_text, files, _)) in enumerate(cases.items()):
        root = _cgroup_tree(tmp_path / str(number) / "sys", files)
        proc = tmp_path / str(number) / "cgroup"
        if proc_text:
            proc.write_text(proc_text)
        got[name] = available_cpus(proc, root)
    assert got == {name: expected for name, (_, _, expected) in cases.items()}
    # 1.5 CPUs are not enough for a worker and a feature process each
    assert feature_processes_of(Settings(workers=1), cpus=1.5) == 0
    assert feature_processes_of(Settings(workers=1), cpus=2.0) == 1


AWKWARD_PASSWORD = "p@ss/w:rd%40 #?&x"


def test_the_database_password_is_set_into_the_url_exactly(monkeypatch: pytest.MonkeyPatch) -> None:
    """LUBMON_DATABASE_PASSWORD is taken as it is, whatever its characters; make_url gives it back."""
    monkeypatch.setenv("LUBMON_DATABASE_URL", "postgresql://lubmon@db:5432/lubmon")
    monkeypatch.setenv("LUBMON_DATABASE_PASSWORD", AWKWARD_PASSWORD)
    settings = Settings()
    url = make_url(settings.database_url)
    assert (url.username, url.password, url.host, url.port, url.database) == (
        "lubmon",
        AWKWARD_PASSWORD,
        "db",
        5432,
        "lubmon",
    )
    assert AWKWARD_PASSWORD not in repr(settings.database_password)
    assert AWKWARD_PASSWORD not in describe_url(settings.database_url)
    # lubmon serve hands its workers the whole URL, with the password variable still set: the same.
    monkeypatch.setenv("LUBMON_DATABASE_URL", settings.database_url)
    assert Settings().database_url == settings.database_url


def test_the_database_password_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    secret = tmp_path / "db_password"
    secret.write_text(AWKWARD_PASSWORD + "\n")
    monkeypatch.setenv("LUBMON_DATABASE_URL", "postgresql+psycopg://lubmon@db/lubmon")
    monkeypatch.setenv("LUBMON_DATABASE_PASSWORD_FILE", str(secret))
    assert make_url(Settings().database_url).password == AWKWARD_PASSWORD
    monkeypatch.setenv("LUBMON_DATABASE_PASSWORD_FILE", str(tmp_path / "missing"))
    with pytest.raises(ValidationError, match=r"database_password_file\n.*cannot read .*missing"):
        Settings()
    secret.write_text("\n")
    monkeypatch.setenv("LUBMON_DATABASE_PASSWORD_FILE", str(secret))
    with pytest.raises(ValidationError, match="is empty"):
        Settings()


@pytest.mark.parametrize(
    ("environment", "message"),
    [
        (
            {"LUBMON_DATABASE_PASSWORD": "a", "LUBMON_DATABASE_PASSWORD_FILE": "/dev/null"},
            "LUBMON_DATABASE_PASSWORD or LUBMON_DATABASE_PASSWORD_FILE, not both",
        ),
        (
            {"LUBMON_DATABASE_PASSWORD": "a", "LUBMON_DATABASE_URL": "postgresql://u:b@db/x"},
            "holds a password and LUBMON_DATABASE_PASSWORD gives another",
        ),
        ({"LUBMON_DATABASE_PASSWORD": "a"}, "a SQLite database takes no password"),
    ],
)
def test_conflicting_database_passwords_are_refused(
    environment: dict[str, str], message: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    for name, value in environment.items():
        monkeypatch.setenv(name, value)
    with pytest.raises(ValidationError, match=message) as caught:
        Settings()
    assert "u:b@" not in str(caught.value)  # the message shows no password


def test_an_empty_database_password_is_none(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LUBMON_DATABASE_PASSWORD", "")
    assert Settings().database_password is None


def test_feature_processes_errors_are_one_message_for_the_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LUBMON_FEATURE_PROCESSES", "-1")
    with pytest.raises(ValidationError) as caught:
        Settings()
    (error,) = caught.value.errors()
    assert error["loc"] == ("feature_processes",)
    assert "must be 'auto' or a whole number from 0 to 64, not '-1'" in error["msg"]
    for good, value in (("AUTO", "auto"), (" 3 ", 3), ("+2", 2), ("64", 64)):
        monkeypatch.setenv("LUBMON_FEATURE_PROCESSES", good)
        assert Settings().feature_processes == value


def test_unknown_lubmon_variables_are_named_with_the_closest_setting() -> None:
    environ = {
        "LUBMON_WORKER": "2",
        "LUBMON_BOGUS": "1",
        "lubmon_port": "8000",  # a setting: names are read without regard to case
        "LUBMON_API_KEY_FILES": "x",  # the entrypoint's
        "OTHER": "1",
    }
    assert unknown_variables(environ) == [
        "LUBMON_BOGUS is not a lubmon setting and is ignored",
        "LUBMON_WORKER is not a lubmon setting and is ignored (did you mean LUBMON_WORKERS?)",
    ]


def test_bind_check_lets_an_exposed_bind_start_when_the_database_cannot_tell(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """Found by the operations review: None (the database unreachable) was taken for 'no key', so a
    worker restarted during a PostgreSQL outage refused to start and stopped the whole server."""
    with caplog.at_level("WARNING", logger="lubmon.app"):
        check_bind_is_safe("0.0.0.0", api_keys_exist=lambda: None)
    assert "cannot tell whether an API key exists: the database cannot be reached" in caplog.text


def test_the_root_path_is_a_path_prefix_without_a_trailing_slash() -> None:
    """``LUBMON_ROOT_PATH`` goes into every URL /docs names and into /openapi.json's servers."""
    assert Settings().root_path == ""
    assert Settings(root_path="/plant/lubmon/").root_path == "/plant/lubmon"
    assert Settings(root_path="/").root_path == ""
    for bad in ["lubmon", "/a b", '/x"y', "/x?y", "/..", "/a/./b", "/a//b"]:
        with pytest.raises(ValidationError, match="must be empty or a path such as /lubmon"):
            Settings(root_path=bad)
