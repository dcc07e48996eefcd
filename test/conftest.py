"""Shared fixtures: ``harness`` makes detector node harnesses (test/node_harness.py)."""

from __future__ import annotations

import pytest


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
