"""End-to-end fixtures: a real server with a seeded demo study (and so an active model)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.conftest import LiveServer


@pytest.fixture(scope="module")
def seeded_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """One server per test module, on its own SQLite file, with two seeded subjects."""
    server = LiveServer(tmp_path_factory.mktemp("trial"), seed_subjects=2)
    try:
        yield server
    finally:
        server.stop()
