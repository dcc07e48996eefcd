"""Shared fixtures: ``harness`` makes detector node harnesses (test/node_harness.py).

``require_tool`` skips a check whose test tool is missing, except in CI.
"""

from __future__ import annotations

from collections.abc import Callable
import importlib.util
import os

import pytest


@pytest.fixture
def require_tool() -> Callable[[str, str], None]:
    """Skip where a test tool (``module``) is missing; in CI (``CI=true``) fail instead."""
    def need(module: str, what: str) -> None:
        if importlib.util.find_spec(module) is None:
            if os.environ.get('CI', '').lower() == 'true':
                pytest.fail(f'{module} is not installed, and CI must run {what} '
                            '(bash scripts/setup.sh --test installs it)')
            pytest.skip(f'{module} is not installed (bash scripts/setup.sh --test installs it)')
    return need


@pytest.fixture
def harness():
    """Make detector node harnesses from detector parameters; all are closed after."""
    from node_harness import Harness

    made: list[Harness] = []

    def make(**params: object) -> Harness:
        made.append(Harness(**params))
        return made[-1]

    yield make
    for h in made:
        h.close()
