"""Helpers shared by the recording-upload API tests."""

from __future__ import annotations

from typing import Any

import pytest


def assert_same_features(got: dict[str, Any], expected: dict[str, Any], rel: float = 1e-6) -> None:
    """Stored features (``recordings.features``) agree per phase and feature within ``rel``."""
    assert set(got["mean"]) == set(expected["mean"])
    for phase, values in expected["mean"].items():
        for name, value in values.items():
            assert got["mean"][phase][name] == pytest.approx(value, rel=rel, abs=1e-9), (phase, name)
