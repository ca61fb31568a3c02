"""Fixtures of the deployment tests: the repository's deploy files, parsed, and the PromQL reader."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"


def require_tool(name: str) -> str:
    """The path of a system tool that scripts/install-system-deps.sh installs; fails if it is missing."""
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"{name} is not installed; run scripts/install-system-deps.sh (make test does)")
    return path


@pytest.fixture(scope="session")
def promql(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The PromQL name reader (promql.py)."""
    return helper_module("deploy/promql.py")


@pytest.fixture(scope="session")
def live(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The entrypoint runner (live.py)."""
    return helper_module("deploy/live.py")


@pytest.fixture(scope="session")
def processes(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """Process helpers for the receiver and Alertmanager (processes.py)."""
    return helper_module("deploy/processes.py")


@pytest.fixture
def receiver(processes: ModuleType, tmp_path: Path) -> Iterator[tuple[Any, int, Path]]:
    """The example webhook receiver on a free port: (process, port, JSON-lines file of the alerts)."""
    port = processes.free_tcp_port()
    jsonl = tmp_path / "alerts.jsonl"
    process = processes.start_receiver(port, jsonl)
    yield process, port, jsonl
    process.stop()


@pytest.fixture
def alertmanager(processes: ModuleType, receiver: tuple[Any, int, Path], tmp_path: Path) -> Iterator[int]:
    """A real Alertmanager on the shipped configuration, delivering to ``receiver``; its port."""
    process, port = processes.start_alertmanager(receiver[1], tmp_path)
    yield port
    process.stop()


@pytest.fixture(scope="session")
def compose() -> dict[str, Any]:
    """docker-compose.yml, parsed (anchors and merge keys resolved)."""
    return yaml.safe_load((REPO / "docker-compose.yml").read_text())


@pytest.fixture(scope="session")
def prometheus_config() -> dict[str, Any]:
    return yaml.safe_load((DEPLOY / "prometheus" / "prometheus.yml").read_text())


@pytest.fixture(scope="session")
def rules() -> dict[str, Any]:
    """deploy/prometheus/rules/lubmon.yml, parsed."""
    return yaml.safe_load((DEPLOY / "prometheus" / "rules" / "lubmon.yml").read_text())


@pytest.fixture(scope="session")
def dashboard() -> dict[str, Any]:
    return json.loads((DEPLOY / "grafana" / "dashboards" / "lubmon.json").read_text())
