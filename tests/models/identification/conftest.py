"""Fixtures of the identification tests: the synthetic trajectory generator and calibrations."""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType
from typing import Any

import pytest

from models.identification import Calibration, build_calibration
from models.identification.tables import labelled_samples_from_columns


@pytest.fixture(scope="session")
def syn(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The synthetic trajectory generator (synthetic.py)."""
    return helper_module("models/identification/synthetic.py")


@pytest.fixture(scope="session")
def ref(helper_module: Callable[[str], ModuleType]) -> ModuleType:
    """The independent reference implementations (reference.py)."""
    return helper_module("models/identification/reference.py")


@pytest.fixture(scope="session")
def standard_run(syn: ModuleType) -> dict[str, Any]:
    """The paper-simulation-shaped run of seed 0 (21 + 35 steps, 500 N)."""
    return dict(syn.paper_simulation(0))


@pytest.fixture(scope="session")
def calibration(standard_run: dict[str, Any]) -> Calibration:
    """Calibration of both methods on the seed-0 run, default settings."""
    return build_calibration(labelled_samples_from_columns(standard_run))


@pytest.fixture(scope="session")
def physics() -> Any:
    """Lazily simulated physics runs (models.degradation), each made once per session.

    ``physics(scenario, seed, **options)`` returns the run's table as columns.
    """
    from models.degradation import simulate

    cache: dict[tuple[Any, ...], dict[str, Any]] = {}

    def get(scenario: str, seed: int, **options: Any) -> dict[str, Any]:
        key = (scenario, seed, *sorted(options.items()))
        if key not in cache:
            cache[key] = simulate(scenario, seed=seed, **options).to_columns()
        return cache[key]

    return get
