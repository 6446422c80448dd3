"""The channel_maps revision: up from the previous head, its constraints, down again — per backend."""

from __future__ import annotations

import pytest
from sqlalchemy import inspect, text
from sqlalchemy.exc import IntegrityError

from gaitloop.db import make_engine, migrate

REVISION, PREVIOUS = "e4c1d2f3a5b6", "b3e5f0a1c2d4"


def _has_table(url: str) -> bool:
    engine = make_engine(url)
    try:
        return "channel_maps" in inspect(engine).get_table_names()
    finally:
        engine.dispose()


def test_channel_maps_up_constraints_and_down(blank_database_url: str) -> None:
    url = blank_database_url
    migrate.upgrade(url, PREVIOUS)
    assert not _has_table(url)
    migrate.upgrade(url, REVISION)
    assert _has_table(url) and migrate.current_revision(url) == REVISION
    engine = make_engine(url)
    insert = text("INSERT INTO channel_maps (name, scope, device_id, mapping, created_at) "
                  "VALUES (:n, :s, :d, :m, CURRENT_TIMESTAMP)")
    try:
        with engine.begin() as conn:
            conn.execute(insert, {"n": "site-a", "s": "site", "d": None, "m": '{"t": "time"}'})
        for bad in ({"n": "x", "s": "device", "d": None},  # a device map needs its device
                    {"n": "y", "s": "lab", "d": None},  # unknown scope
                    {"n": "site-a", "s": "site", "d": None}):  # the name is unique
            with pytest.raises(IntegrityError), engine.begin() as conn:
                conn.execute(insert, {**bad, "m": "{}"})
    finally:
        engine.dispose()
    migrate.downgrade(url, PREVIOUS)
    assert not _has_table(url) and migrate.current_revision(url) == PREVIOUS
