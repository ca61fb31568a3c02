"""Fixtures of the web page tests: the helper modules beside this file (tests are not a package)."""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType

import pytest


@pytest.fixture(scope="session")
def cdp(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The DevTools client (cdp.py)."""
    return helper_module("ui/cdp.py")


@pytest.fixture(scope="session")
def live_server(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The ``lubmon serve`` process helper (live_server.py)."""
    return helper_module("ui/live_server.py")


@pytest.fixture(scope="session")
def replay(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The simulation replayer (replay.py)."""
    return helper_module("ui/replay.py")
