"""End-to-end fixtures: a real server with a seeded demo study (and so an active model)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.conftest import DEMO_SUBJECTS, LiveServer


@pytest.fixture(scope="module")
def seeded_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """One server per test module, on its own copy of the run's seeded demo database (SQLite)."""
    server = LiveServer(tmp_path_factory.mktemp("trial"), seed_subjects=DEMO_SUBJECTS)
    try:
        yield server
    finally:
        server.stop()
