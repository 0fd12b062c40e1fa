"""Shared fixtures: the bundled scenarios, each simulated once per test session."""

from functools import lru_cache

import pytest

from lmcore.analysis.experiment import run_scenario
from lmcore.scenarios.scenario import bundled_scenarios, load_scenario


@lru_cache(maxsize=None)
def scenario(name: str):
    return load_scenario(bundled_scenarios()[name])


@lru_cache(maxsize=None)
def episode(name: str):
    return run_scenario(scenario(name))


@pytest.fixture
def bundled():
    """``bundled(name) -> (scenario, episode)``, cached over the session."""
    return lambda name: (scenario(name), episode(name))
