"""docker-compose.yml: it parses, names the whole stack, and its parts point at each other correctly.

No Docker engine runs here, so these tests read the file the way Compose would (YAML with anchors and
merge keys, ``${VAR:-default}`` interpolation) and check what a ``docker compose up`` depends on.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest
import yaml
from sqlalchemy.engine import make_url

from service.settings import Settings

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"
SERVICES = {"postgres", "lubmon-1", "lubmon-2", "prometheus", "alertmanager", "webhook", "grafana"}
REPLICAS = ("lubmon-1", "lubmon-2")
KEY = re.compile(r"^lbm_[0-9a-f]{12}_[A-Za-z0-9_-]{43}$")
INTERPOLATION = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?:(:?)-([^}]*))?\}")


def interpolate(value: str, host: Mapping[str, str] | None = None) -> str:
    """A Compose value with every ``${VAR:-default}`` (or ``${VAR-default}``) replaced, as Compose does, by
    VAR of the ``host`` environment (default: an empty one) or else its default. The substituted text is
    taken literally: Compose does not interpolate it again."""
    host = host or {}

    def substitute(match: re.Match[str]) -> str:
        name, colon, default = match.group(1), match.group(2), match.group(3) or ""
        if name in host and (host[name] or not colon):
            return host[name]
        return default

    return INTERPOLATION.sub(substitute, value)


def environment(service: dict[str, Any], host: Mapping[str, str] | None = None) -> dict[str, str]:
    env = service.get("environment", {})
    if isinstance(env, list):
        env = dict(item.split("=", 1) for item in env)
    return {key: interpolate(str(value), host) for key, value in env.items()}


def mounts(service: dict[str, Any]) -> dict[str, str]:
    """Container path -> source (a named volume or a ./path) of a service's volumes."""
    result = {}
    for volume in service.get("volumes", []):
        source, target = volume.split(":")[:2]
        result[target] = source
    return result


def test_the_file_parses_and_names_every_service(compose: dict[str, Any]) -> None:
    assert compose["name"] == "lubmon"
    assert set(compose["services"]) == SERVICES


@pytest.mark.parametrize("name", sorted(SERVICES), ids=lambda name: f"service-{name}")
def test_every_service_has_a_pinned_image_a_healthcheck_and_a_restart_policy(
    compose: dict[str, Any], name: str
) -> None:
    service = compose["services"][name]
    image = service["image"]
    assert ":" in image
    assert not image.endswith(":latest")
    test = service["healthcheck"]["test"]
    assert test[0] in ("CMD", "CMD-SHELL")
    assert len(test) >= 2
    assert service["restart"] == "unless-stopped"


def test_the_replicas_are_one_image_behind_one_database(compose: dict[str, Any]) -> None:
    services = compose["services"]
    first, second = (services[name] for name in REPLICAS)
    assert first["build"] == second["build"] == "."
    assert first["image"] == second["image"]
    assert environment(first) == environment(second)
    postgres = environment(services["postgres"])
    for name in REPLICAS:
        replica = services[name]
        assert replica["depends_on"] == {"postgres": {"condition": "service_healthy"}}
        url = make_url(lubmon_settings(environment(replica)).database_url)
        assert url.drivername == "postgresql+psycopg"
        assert url.host == "postgres"
        assert (url.username, url.password, url.database) == (
            postgres["POSTGRES_USER"],
            postgres["POSTGRES_PASSWORD"],
            postgres["POSTGRES_DB"],
        )
        assert replica["init"] is True
    # Each replica is reachable on a port of its own, on loopback only.
    host_ports = [services[name]["ports"][0] for name in REPLICAS]
    assert len(set(host_ports)) == 2
    assert all(port.startswith("127.0.0.1:") and port.endswith(":8000") for port in host_ports)


def lubmon_settings(env: Mapping[str, str]) -> Settings:
    """The settings lubmon builds from a replica's environment (its LUBMON_ variables alone)."""
    lubmon = {key[len("LUBMON_") :].lower(): value for key, value in env.items() if key.startswith("LUBMON_")}
    known = {key: value for key, value in lubmon.items() if key in Settings.model_fields}
    return Settings(**known)


# Every character a URL gives a meaning to, a space, and what a shell or a .env file could mangle.
AWKWARD_PASSWORDS = [
    "p@ss",
    "p%40ss",
    "a/b:c@d%e",
    "with space#and?query&more=1",
    "$dollar\\back`tick'quote\"",
]


@pytest.mark.parametrize("password", AWKWARD_PASSWORDS)
def test_any_database_password_reaches_postgres_and_lubmon_unchanged(
    compose: dict[str, Any], password: str
) -> None:
    """LUBMON_DB_PASSWORD goes to PostgreSQL (POSTGRES_PASSWORD) and to lubmon as it is: lubmon's URL
    carries exactly that password, with no URL encoding asked of the operator (found by a review: in the
    URL, 'p%40ss' reached PostgreSQL as 'p%40ss' but lubmon sent 'p@ss', and 'p@ss' broke the URL)."""
    host = {"LUBMON_DB_PASSWORD": password}
    postgres = environment(compose["services"]["postgres"], host)
    assert postgres["POSTGRES_PASSWORD"] == password
    for name in REPLICAS:
        env = environment(compose["services"][name], host)
        assert password not in env["LUBMON_DATABASE_URL"]  # never pasted into a URL
        url = make_url(lubmon_settings(env).database_url)
        assert url.password == password
        assert (url.username, url.host, url.port, url.database) == ("lubmon", "postgres", 5432, "lubmon")


def test_the_lubmon_services_outlast_uvicorns_graceful_shutdown(compose: dict[str, Any]) -> None:
    """docker stop waits stop_grace_period (default 10 s) before SIGKILL; uvicorn lets in-flight requests
    finish for timeout_graceful_shutdown, and the workers then still have to exit (a review measured
    12.3 s for a SIGTERM during a slow request), so the grace period must exceed it with room to spare."""
    from service.cli.serve import GRACEFUL_SHUTDOWN_S

    graceful_s = float(GRACEFUL_SHUTDOWN_S)
    for name in REPLICAS:
        grace_s = compose_duration_s(compose["services"][name]["stop_grace_period"])
        assert grace_s >= graceful_s + 5, f"{name}: stop_grace_period {grace_s} s, graceful {graceful_s} s"


def test_the_lubmon_services_may_open_the_files_their_connections_need(compose: dict[str, Any]) -> None:
    """lubmon serve raises its soft open-file limit to LUBMON_MAX_CONNECTIONS plus its own reserve, but
    never past the hard limit, and a container's may be low: the compose file sets one that fits."""
    from service.cli.serve import RESERVED_FILES
    from service.settings import Settings

    needed = int(Settings.model_fields["max_connections"].default) + RESERVED_FILES
    for name in REPLICAS:
        nofile = compose["services"][name]["ulimits"]["nofile"]
        assert nofile["hard"] >= needed, f"{name}: nofile {nofile}, needs {needed}"
        assert nofile["soft"] <= nofile["hard"]


def compose_duration_s(value: str) -> float:
    """A Compose duration such as ``20s``, ``1m30s`` or ``1.5s`` in seconds."""
    parts = re.findall(r"(\d+(?:\.\d+)?)(ms|us|h|m|s)", value)
    assert "".join(number + unit for number, unit in parts) == value, value
    scale = {"h": 3600.0, "m": 60.0, "s": 1.0, "ms": 1e-3, "us": 1e-6}
    return sum(float(number) * scale[unit] for number, unit in parts)


def test_compose_durations_are_read_as_compose_reads_them() -> None:
    assert [compose_duration_s(text) for text in ("20s", "1m30s", "1.5s", "500ms")] == [20, 90, 1.5, 0.5]


def test_each_replica_has_its_own_multiprocess_metrics_directory(compose: dict[str, Any]) -> None:
    for name in REPLICAS:
        replica = compose["services"][name]
        env = environment(replica)
        directory = env["PROMETHEUS_MULTIPROC_DIR"]
        # On the container's own tmpfs: never shared with the other replica, empty after a restart.
        assert any(directory.startswith(mount.rstrip("/") + "/") for mount in replica["tmpfs"])
        assert int(env["LUBMON_WORKERS"]) >= 2
        assert env["LUBMON_HOST"] == "0.0.0.0"


def test_postgres_keeps_its_data_in_a_named_volume_and_reports_ready(compose: dict[str, Any]) -> None:
    postgres = compose["services"]["postgres"]
    assert mounts(postgres)["/var/lib/postgresql/data"] in compose["volumes"]
    assert "pg_isready" in " ".join(postgres["healthcheck"]["test"])
    assert postgres["image"].startswith("postgres:")


def test_volumes_and_depends_on_refer_to_things_that_exist(compose: dict[str, Any]) -> None:
    services = compose["services"]
    for name, service in services.items():
        for target, source in mounts(service).items():
            if source.startswith("./"):
                assert (REPO / source).exists(), f"{name}: {source} (for {target}) is missing"
            else:
                assert source in compose["volumes"], f"{name}: volume {source} is not declared"
        for dependency in service.get("depends_on", {}):
            assert dependency in services, f"{name} depends on unknown {dependency}"
        for secret in service.get("secrets", []):
            assert secret in compose["secrets"]
    # depends_on has no cycle: a start order exists.
    remaining = {name: set(service.get("depends_on", {})) for name, service in services.items()}
    while remaining:
        ready = [name for name, deps in remaining.items() if not deps]
        assert ready, f"depends_on has a cycle among {sorted(remaining)}"
        for name in ready:
            del remaining[name]
        for deps in remaining.values():
            deps.difference_update(ready)


def test_published_ports_are_on_loopback_only(compose: dict[str, Any]) -> None:
    for name, service in compose["services"].items():
        for port in service.get("ports", []):
            assert port.startswith("127.0.0.1:"), f"{name} publishes {port} beyond loopback"


def key_files(env: dict[str, str]) -> dict[str, tuple[str, set[str]]]:
    """LUBMON_API_KEY_FILES as file -> (name, scopes)."""
    result = {}
    for entry in env["LUBMON_API_KEY_FILES"].split():
        name, scopes, path = entry.split(":", 2)
        result[path] = (name, set(scopes.split(",")))
    return result


def test_prometheus_scrapes_both_replicas_with_the_metrics_key(
    compose: dict[str, Any], prometheus_config: dict[str, Any]
) -> None:
    services = compose["services"]
    (job,) = [job for job in prometheus_config["scrape_configs"] if job["job_name"] == "lubmon"]
    targets = job["static_configs"][0]["targets"]
    port = environment(services["lubmon-1"])["LUBMON_PORT"]
    assert sorted(targets) == [f"{name}:{port}" for name in REPLICAS]
    assert job["metrics_path"] == "/metrics"
    credentials = Path(job["authorization"]["credentials_file"])
    assert job["authorization"]["type"] == "Bearer"
    # The file is a compose secret of the Prometheus service ...
    assert credentials.parent == Path("/run/secrets")
    assert credentials.name in services["prometheus"]["secrets"]
    # ... which both replicas install as a key with the metrics scope (and only that scope).
    for name in REPLICAS:
        installed = key_files(environment(services[name]))
        assert installed[str(credentials)][1] == {"metrics"}
        assert credentials.name in services[name]["secrets"]
    # Prometheus reads its configuration and rules from deploy/prometheus.
    assert mounts(services["prometheus"])["/etc/prometheus"] == "./deploy/prometheus"
    assert "--config.file=/etc/prometheus/prometheus.yml" in services["prometheus"]["command"]


def test_the_secret_files_hold_well_formed_keys(compose: dict[str, Any]) -> None:
    for name, secret in compose["secrets"].items():
        text = (REPO / secret["file"]).read_text()
        assert KEY.match(text.strip()), f"{name} does not hold an lbm_ key"
        assert text.count("\n") <= 1
    installed = key_files(environment(compose["services"]["lubmon-1"]))
    assert {Path(path).name for path in installed} == set(compose["secrets"])
    assert {"admin"} in [scopes for _, scopes in installed.values()]


def test_alerts_flow_from_prometheus_to_alertmanager_to_the_webhook(
    compose: dict[str, Any], prometheus_config: dict[str, Any]
) -> None:
    services = compose["services"]
    (alertmanagers,) = prometheus_config["alerting"]["alertmanagers"]
    assert alertmanagers["static_configs"][0]["targets"] == ["alertmanager:9093"]
    assert "alertmanager" in services["prometheus"]["depends_on"]
    alertmanager = yaml.safe_load((DEPLOY / "alertmanager" / "alertmanager.yml").read_text())
    assert mounts(services["alertmanager"])["/etc/alertmanager"] == "./deploy/alertmanager"
    (receiver,) = alertmanager["receivers"]
    url = urlsplit(receiver["webhook_configs"][0]["url"])
    webhook = services["webhook"]
    command = webhook["command"]
    assert url.hostname == "webhook"
    assert url.port == int(command[command.index("--port") + 1])
    assert url.path == "/alerts"
    assert mounts(webhook)["/app"] == "./deploy/webhook"
    assert command[:2] == ["python", "/app/receiver.py"]
    assert webhook["image"].startswith("python:3.11-slim")


def test_grafana_is_provisioned_with_prometheus_and_the_dashboard(
    compose: dict[str, Any], dashboard: dict[str, Any]
) -> None:
    grafana = compose["services"]["grafana"]
    volumes = mounts(grafana)
    assert volumes["/etc/grafana/provisioning"] == "./deploy/grafana/provisioning"
    provisioning = DEPLOY / "grafana" / "provisioning"
    (source,) = yaml.safe_load((provisioning / "datasources" / "prometheus.yml").read_text())["datasources"]
    assert urlsplit(source["url"]).hostname == "prometheus"
    assert source["type"] == "prometheus"
    (provider,) = yaml.safe_load((provisioning / "dashboards" / "lubmon.yml").read_text())["providers"]
    dashboards_dir = provider["options"]["path"]
    assert volumes[dashboards_dir] == "./deploy/grafana/dashboards"
    home = environment(grafana)["GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH"]
    assert Path(home).parent == Path(dashboards_dir)
    assert (DEPLOY / "grafana" / "dashboards" / Path(home).name).exists()
    # Every panel uses the provisioned data source.
    for panel in dashboard["panels"]:
        assert panel["datasource"]["uid"] == source["uid"]
        for target in panel["targets"]:
            assert target["datasource"]["uid"] == source["uid"]


@pytest.mark.postgres
def test_lubmon_connects_to_postgresql_with_an_awkward_password(
    compose: dict[str, Any], postgres_server: Any
) -> None:
    """A real connection as a role whose password holds '@', '/', ':' and '%', configured the way the
    compose file configures a replica (only the server's address, user and database differ). The test
    server trusts local connections and checks no password, so the password the driver hands to libpq
    (``info.password``) is compared instead: it is exactly the role's."""
    from psycopg import sql

    from service.db.engine import create_engine

    password = "p@ss/w:rd%40 x"
    role = f"{postgres_server.prefix}user"
    database_url = make_url(postgres_server.create_database())
    with postgres_server._admin() as admin:
        admin.execute(
            sql.SQL("CREATE ROLE {} LOGIN PASSWORD {}").format(sql.Identifier(role), sql.Literal(password))
        )
    try:
        env = environment(compose["services"]["lubmon-1"], {"LUBMON_DB_PASSWORD": password})
        compose_url = make_url(env["LUBMON_DATABASE_URL"])
        env["LUBMON_DATABASE_URL"] = compose_url.set(
            host=database_url.host, port=database_url.port, username=role, database=database_url.database
        ).render_as_string(hide_password=False)
        settings = lubmon_settings(env)
        assert make_url(settings.database_url).password == password
        engine = create_engine(settings.database_url)
        try:
            with engine.connect() as connection:
                assert connection.exec_driver_sql("SELECT current_user").scalar() == role
                info = connection.connection.dbapi_connection.info  # type: ignore[union-attr]
                assert info.password == password
        finally:
            engine.dispose()
    finally:
        with postgres_server._admin() as admin:
            admin.execute(sql.SQL("DROP ROLE IF EXISTS {}").format(sql.Identifier(role)))
