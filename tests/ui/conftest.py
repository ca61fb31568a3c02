"""Fixtures of the web page tests: the helper modules beside this file (tests are not a package)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest


@pytest.fixture(scope="session")
def cdp(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The DevTools client (cdp.py)."""
    return helper_module("ui/cdp.py")


@pytest.fixture(scope="session")
def chromium_present(cdp: ModuleType) -> None:
    """Skip the test without Debian's chromium; fail it instead under CI=true, where it must run."""
    if Path(cdp.CHROMIUM).exists():
        return
    message = f"needs {cdp.CHROMIUM} (Debian's chromium; scripts/install-system-deps.sh, run by make test)"
    if os.environ.get("CI", "").strip().lower() in ("1", "true", "yes"):
        pytest.fail(f"{message}; CI=true: the browser test must run", pytrace=False)
    pytest.skip(message)


@pytest.fixture(scope="session")
def live_server(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The ``lubmon serve`` process helper (live_server.py)."""
    return helper_module("ui/live_server.py")


@pytest.fixture(scope="session")
def replay(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The simulation replayer (replay.py)."""
    return helper_module("ui/replay.py")
