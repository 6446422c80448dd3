"""A virtual trial whose app process stopped is walked again (issue 22, item 8): the next
process to start (or, with several processes, any live one) takes the trial's device lease,
walks it from its current settings, logs an audit entry and a ``device_resumed`` event, and the
recommendation follows. Only one process walks a trial at a time (PostgreSQL advisory locks).
Real migrated databases and real engine and device threads."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.db import migrate
from gaitloop.db.engine import make_engine, make_session_factory, read_only
from gaitloop.db.models import AuditEntry, Event, ModelVersion, Subject, Trial
from gaitloop.runtime import events
from gaitloop.trials.actions import StartRequest, start_trial
from gaitloop.trials.engine import TrialEngine

SETTINGS = {"hip_rom": 41, "hip_offset": 3, "knee_rom": 56, "knee_offset": 3, "speed": 2.0,
            "orthosis_speed": 0.55, "bws": 25}


@pytest.fixture
def factory(blank_database_url: str) -> Iterator[sessionmaker[Session]]:
    migrate.upgrade(blank_database_url)
    engine = make_engine(blank_database_url)
    yield make_session_factory(engine)
    engine.dispose()


@pytest.fixture
def pg_factory(postgres_only_url: str) -> Iterator[sessionmaker[Session]]:
    """PostgreSQL only: leases between processes exist only there."""
    engine = make_engine(postgres_only_url)
    with engine.begin() as conn:
        conn.exec_driver_sql("DROP SCHEMA public CASCADE")
        conn.exec_driver_sql("CREATE SCHEMA public")
    migrate.upgrade(postgres_only_url)
    yield make_session_factory(engine)
    engine.dispose()


def _orphaned_trial(factory: sessionmaker[Session], device: str = "virtual") -> int:
    """A running trial as a stopped process leaves it: in the database, walked by nobody."""
    with factory.begin() as s:
        n = s.scalar(select(func.count()).select_from(Subject))
        subject = Subject(code=f"R-{n:02d}", height_cm=175.0, weight_kg=70.0, age_years=40)
        s.add(subject)
        if s.scalar(select(ModelVersion.id)) is None:
            s.add(ModelVersion(version=1, status="ready", active=True, strategy="random",
                               training_snapshot={}))
        s.flush()
        return start_trial(s, "test", StartRequest(subject_id=subject.id, device=device,
                                                   strategy="random", speedup=200.0),
                           SETTINGS).id


def _kinds(factory: sessionmaker[Session], trial_id: int) -> list[str]:
    with read_only(factory) as s:
        return list(s.scalars(select(Event.kind).where(
            Event.stream == events.trial_stream(trial_id)).order_by(Event.id)))


def _wait_for_kind(factory: sessionmaker[Session], trial_id: int, kinds: set[str],
                   timeout_s: float = 90.0) -> list[str]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        seen = _kinds(factory, trial_id)
        if kinds & set(seen):
            return seen
        time.sleep(0.2)
    raise AssertionError(f"no {kinds} within {timeout_s} s; events: {_kinds(factory, trial_id)}")


def test_a_virtual_trial_nobody_walks_is_walked_again_and_recommends(factory) -> None:
    tid = _orphaned_trial(factory)
    external = _orphaned_trial(factory, device="external")
    engine = TrialEngine(factory)
    try:
        assert engine.resume_virtual() == [tid]  # not the external one: its robot resumes
        seen = _wait_for_kind(factory, tid, {"recommendation", "stop"})
        assert seen.index("device_resumed") < seen.index(
            next(k for k in seen if k in ("recommendation", "stop")))
        assert engine.resume_virtual() == []  # walked already: not a second device
    finally:
        engine.close()
    with read_only(factory) as s:
        entries = s.scalars(select(AuditEntry).where(
            AuditEntry.action == "trial.device_resumed")).all()
    assert [(e.entity, e.entity_id) for e in entries] == [("trial", str(tid))]
    assert "device_resumed" not in _kinds(factory, external)


def test_a_finished_trial_is_not_resumed(factory) -> None:
    tid = _orphaned_trial(factory)
    with factory.begin() as s:
        s.get(Trial, tid).state = "finished"
    engine = TrialEngine(factory)
    try:
        assert engine.resume_virtual() == []
    finally:
        engine.close()


def test_one_process_walks_a_trial_and_another_takes_over_when_it_stops(pg_factory) -> None:
    tid = _orphaned_trial(pg_factory)
    first, second = TrialEngine(pg_factory), TrialEngine(pg_factory)  # two processes' engines
    try:
        assert first.resume_virtual() == [tid]
        assert second.resume_virtual() == []  # the first holds the lease
        assert second.start_virtual(tid) is False
        first.stop(tid)  # it stops walking: the lease is free at once (its connection lives on)
        assert second.resume_virtual() == [tid]
        _wait_for_kind(pg_factory, tid, {"recommendation", "stop"})
    finally:
        first.close()
        second.close()
    assert _kinds(pg_factory, tid).count("device_resumed") == 2
