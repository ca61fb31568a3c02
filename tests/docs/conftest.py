"""Fixtures of the documentation tests: a live lubmon server (the helper of tests/ui)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest


@pytest.fixture
def guide_server(helper_module: Callable[[str], ModuleType], tmp_path: Path) -> Iterator[Any]:
    """``lubmon serve`` on a free port with a fresh SQLite database, stopped at the end."""
    server = helper_module("ui/live_server.py").LiveServer(tmp_path / "server").start()
    try:
        yield server
    finally:
        server.stop()
