"""✓ / ✗ / ? answers are idempotent by client_id on both databases (issue 22, item 3): eight
identical answers sent at once log one; a retry of an answer that a newer one replaced changes
nothing; a client_id reused on another step is a 409, not a 500."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import pytest
from sqlalchemy import func, select

from gaitloop.db import migrate
from gaitloop.db.engine import make_engine, make_session_factory
from gaitloop.db.models import AuditEntry, StudySession, Subject, Trial, TrialStep, User
from gaitloop.trials.actions import TrialError, respond

SETTINGS = {"hip_rom": 41.0, "hip_offset": 3.0, "knee_rom": 50.0, "knee_offset": 2.0,
            "speed": 2.0, "orthosis_speed": 0.6, "bws": 25.0}


@dataclass(frozen=True)
class Clinician:
    user_id: int
    username: str = "clin.answers"
    kind: str = "user"


@pytest.fixture
def trial(blank_database_url: str):  # type: ignore[no-untyped-def]
    migrate.upgrade(blank_database_url)
    engine = make_engine(blank_database_url)
    factory = make_session_factory(engine)
    with factory.begin() as db:
        user = User(username="clin.answers", role="clinician", password_hash="x")
        subject = Subject(code="ANS-01", height_cm=170, weight_kg=70, age_years=40)
        db.add_all([user, subject])
        db.flush()
        visit = StudySession(subject_id=subject.id, kind="closed_loop")
        db.add(visit)
        db.flush()
        row = Trial(session_id=visit.id, device="external", initial_settings=SETTINGS,
                    current_settings=SETTINGS)
        db.add(row)
        db.flush()
        rec = {"setting": "knee_rom", "direction": 1, "stop": False}
        db.add_all([TrialStep(trial_id=row.id, index=i, recommendation=rec) for i in (0, 1)])
        ids = (row.id, user.id)
    yield factory, *ids
    engine.dispose()


def _audit_count(factory, trial_id: int) -> int:  # type: ignore[no-untyped-def]
    with factory() as db:
        steps = [str(i) for i in db.scalars(select(TrialStep.id).where(TrialStep.trial_id == trial_id))]
        return db.scalar(select(func.count()).select_from(AuditEntry).where(
            AuditEntry.action == "trial.response", AuditEntry.entity_id.in_(steps)))


def test_simultaneous_identical_answers_log_one(trial) -> None:  # type: ignore[no-untyped-def]
    factory, trial_id, user_id = trial
    barrier, created, errors = threading.Barrier(8), [], []

    def answer() -> None:
        barrier.wait()
        try:
            with factory.begin() as db:
                _, new = respond(db, Clinician(user_id), trial_id, 0, "agree", "same-key")
            created.append(new)
        except Exception as exc:  # noqa: BLE001 — the test reports every failure
            errors.append(repr(exc))

    threads = [threading.Thread(target=answer) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert errors == [] and sorted(created) == [False] * 7 + [True]
    assert _audit_count(factory, trial_id) == 1


def test_a_retry_of_a_replaced_answer_changes_nothing_and_keys_are_per_answer(trial) -> None:  # type: ignore[no-untyped-def]
    factory, trial_id, user_id = trial
    who = Clinician(user_id)
    for answer, key in (("agree", "key-a"), ("disagree", "key-b")):
        with factory.begin() as db:
            assert respond(db, who, trial_id, 0, answer, key)[1]
    with factory.begin() as db:
        step, created = respond(db, who, trial_id, 0, "agree", "key-a")
        assert not created and step.response == "disagree"
    with pytest.raises(TrialError) as err, factory.begin() as db:
        respond(db, who, trial_id, 1, "agree", "key-b")
    assert err.value.status == 409 and "already answered step 0" in str(err.value)
    assert _audit_count(factory, trial_id) == 2
