"""Stored safety bounds are read one way everywhere (gaitloop.study.subjects.parse_bounds)."""

from __future__ import annotations

import pytest

from gaitloop.study.subjects import check_bounds, parse_bounds


def test_both_stored_shapes_give_lo_hi_tuples() -> None:
    stored = {"hip_rom": [30, 50], "bws": {"lo": 10, "hi": 40.5}}
    assert parse_bounds(stored) == {"hip_rom": (30.0, 50.0), "bws": (10.0, 40.5)}
    assert parse_bounds(None) == {} and parse_bounds({}) == {}


def test_what_check_bounds_stores_reads_back() -> None:
    stored = check_bounds({"knee_rom": [40, 60]})
    assert parse_bounds(stored) == {"knee_rom": (40.0, 60.0)}


def test_a_malformed_entry_is_refused() -> None:
    with pytest.raises((KeyError, TypeError, ValueError, IndexError)):
        parse_bounds({"hip_rom": [30]})
