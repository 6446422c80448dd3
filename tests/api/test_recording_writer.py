"""A live trial's recommendation is committed and pushed before its recording is stored; the
recording follows (retried, else reported), and a recording a stopped server never stored is
reported at the next start. Real migrated databases (SQLite, PostgreSQL), real engine threads."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from datetime import timedelta

import numpy as np
import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.signals import REQUIRED_CHANNELS, Recording
from gaitloop.db import migrate
from gaitloop.db.base import utcnow
from gaitloop.db.engine import make_engine, make_session_factory, read_only
from gaitloop.db.models import AuditEntry, Condition, Event, ModelVersion, Subject, TrialStep
from gaitloop.db.models import Recording as RecordingRow
from gaitloop.formats.recording_blob import decode_recording
from gaitloop.runtime import events
from gaitloop.runtime.recording_writer import RecordingWriter, report_lost_recordings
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


def _trial(factory: sessionmaker[Session]) -> int:
    """A running external trial of the random strategy (no trained model needed)."""
    with factory.begin() as s:
        subject = Subject(code=f"W-{s.scalar(select(func.count()).select_from(Subject))}",
                          height_cm=175.0, weight_kg=70.0, age_years=40)
        s.add(subject)
        if s.scalar(select(ModelVersion.id)) is None:
            s.add(ModelVersion(version=1, status="ready", active=True, strategy="random",
                               training_snapshot={}))
        s.flush()
        return start_trial(s, "test", StartRequest(subject_id=subject.id, device="external",
                                                   strategy="random"), SETTINGS).id


def _measurement(seconds: float = 45.0, fs: float = 200.0) -> Recording:
    """A plausible 45 s walk: a gait-index sawtooth and smooth joint curves."""
    t = np.arange(int(seconds * fs)) / fs
    gi = (t * 55.0) % 100
    phase = 2 * np.pi * gi / 100
    chans = {"gait_index": gi}
    for name in REQUIRED_CHANNELS[1:]:
        chans[name] = (0.4 * np.sin(phase) if "angle" in name else 10 * np.cos(phase)) \
            + 0.01 * np.sin(7 * phase)
    return Recording(fs, chans)


def _recordings(factory: sessionmaker[Session], condition_id: int) -> int:
    with read_only(factory) as s:
        return int(s.scalar(select(func.count()).select_from(RecordingRow)
                            .where(RecordingRow.condition_id == condition_id)))


def _condition(factory: sessionmaker[Session], trial_id: int) -> int:
    with read_only(factory) as s:
        return s.scalar(select(TrialStep.condition_id).where(TrialStep.trial_id == trial_id))


def test_the_recommendation_is_pushed_before_the_recording_is_stored(factory) -> None:
    tid = _trial(factory)
    cond = _condition(factory, tid)
    engine = TrialEngine(factory)
    at_event: list[int] = []
    got = threading.Event()

    def on_event(item: events.Wake | events.Ephemeral) -> None:
        if getattr(item, "kind", None) in ("recommendation", "stop"):
            at_event.append(_recordings(factory, cond))  # what a client could read then
            got.set()

    sub = events.subscribe_callback([events.trial_stream(tid)], on_event)
    try:
        rec = _measurement()
        rt = engine.runtime(tid)
        engine._measurement_complete(rt, 0, rec)
        assert got.wait(10) and at_event == [0]  # committed and pushed, nothing stored yet
        assert rt.store is not None and rt.store.result(30) is True
    finally:
        events.get_bus().registry.remove(sub)
        engine.close()
    assert _recordings(factory, cond) == 1
    with factory() as s:
        row = s.scalar(select(RecordingRow).where(RecordingRow.condition_id == cond))
        step = s.scalar(select(TrialStep).where(TrialStep.trial_id == tid))
        c = s.get(Condition, cond)
    stored = decode_recording(row.channels, row.n_samples, row.sample_rate, row.data, row.sha256)
    assert stored.n_samples == rec.n_samples and row.features["skip_s"] == 15.0
    np.testing.assert_allclose(stored["gait_index"], rec["gait_index"], atol=1e-4)
    assert step.recommendation is not None and step.condition_id == cond
    assert c.ended_at is not None and c.steady_at is not None


def test_a_failing_store_is_retried_then_reported_and_the_step_keeps_its_answer(factory) -> None:
    tid = _trial(factory)
    cond = _condition(factory, tid)
    # a real failure: another recording already occupies the condition (unique condition_id)
    with factory.begin() as s:
        s.add(RecordingRow(condition_id=cond, source="upload", sample_rate=200.0, n_samples=0,
                           channels=[], data=b"", sha256="0" * 64))
    engine = TrialEngine(factory)
    engine.recordings.close()
    engine.recordings = RecordingWriter(factory, retry_delays_s=(0.01, 0.01))
    try:
        rt = engine.runtime(tid)
        engine._measurement_complete(rt, 0, _measurement())
        assert rt.store is not None and rt.store.result(30) is False
    finally:
        engine.close()
    with factory() as s:
        step = s.scalar(select(TrialStep).where(TrialStep.trial_id == tid))
        kinds = list(s.scalars(select(Event.kind).where(Event.stream == events.trial_stream(tid))
                               .order_by(Event.id)))
        audit = s.scalar(select(AuditEntry).where(AuditEntry.action == "recording.store_failed"))
    assert step.recommendation is not None  # the clinician's answer is not undone
    assert kinds[-2:] == ["recommendation", "recording_failed"]  # visible, after the push
    assert audit.entity == "condition" and audit.entity_id == str(cond)
    assert audit.after["attempts"] == 3 and "IntegrityError" in audit.after["error"]


def test_a_recording_never_stored_is_reported_once_at_the_next_start(factory) -> None:
    tid = _trial(factory)
    cond = _condition(factory, tid)
    with factory.begin() as s:  # as a server that stopped after the recommendation leaves it
        s.scalar(select(TrialStep).where(TrialStep.trial_id == tid)).recommendation = {"stop": 1}
        s.get(Condition, cond).ended_at = utcnow() - timedelta(minutes=10)
    recent = _trial(factory)  # measured just now: its store may still be under way elsewhere
    recent_cond = _condition(factory, recent)
    with factory.begin() as s:
        s.scalar(select(TrialStep).where(TrialStep.trial_id == recent)).recommendation = {}
        s.get(Condition, recent_cond).ended_at = utcnow()
    assert report_lost_recordings(factory, grace_s=300) == 1
    assert report_lost_recordings(factory, grace_s=300) == 0  # reported once
    with factory() as s:
        audit = list(s.scalars(select(AuditEntry).where(AuditEntry.action == "recording.lost")))
        ev = s.scalar(select(Event).where(Event.kind == "recording_failed"))
    assert [(a.entity_id, a.after["trial_id"]) for a in audit] == [(str(cond), tid)]
    assert ev.stream == events.trial_stream(tid) and ev.payload["condition_id"] == cond
