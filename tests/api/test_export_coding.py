"""Exports are coded one way: ``set_group`` is a protocol set's group code whether the session
was seeded (the demo) or planned in the browser, and the demo's sessions and walks start before
they end (issue 21, item 6)."""

from __future__ import annotations

from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.protocol import TABLE_VIII
from gaitloop.demo.seed_study import seed_demo_study
from gaitloop.exports.table_rows import collect
from gaitloop.study.package_import import _condition_label
from tests.api.conftest import new_session, new_subject

GROUPS = {ps.group for ps in TABLE_VIII}


def test_demo_sessions_and_walks_start_before_they_end(
        db_session_factory: sessionmaker[Session]) -> None:
    seed_demo_study(db_session_factory, n_subjects=2, train=False)
    with db_session_factory() as db:
        tables = collect(db).rows
    sessions = tables["sessions"]
    assert len(sessions) == 2
    for s in sessions:
        assert s["started_at"] < s["ended_at"]
    for c in tables["conditions"]:
        assert c["started_at"] < c["steady_at"] < c["ended_at"]
    starts = sorted(c["started_at"] for c in tables["conditions"] if c["session"] == 1)
    assert len(starts) == 32 and len(set(starts)) == 32  # one walk after the other
    ends = {s["session"]: s["ended_at"] for s in sessions}
    assert max(c["ended_at"] for c in tables["conditions"] if c["session"] == 1) <= ends[1]


def test_set_group_is_the_group_code_for_seeded_and_browser_sessions(
        db_session_factory: sessionmaker[Session], client_as) -> None:
    seed_demo_study(db_session_factory, n_subjects=1, train=False)
    therapist = client_as("therapist")
    subject = new_subject(therapist)
    new_session(therapist, subject["id"], protocol="table8")
    with db_session_factory() as db:
        tables = collect(db).rows
    by_session: dict[int, list[dict]] = {}
    for c in tables["conditions"]:
        by_session.setdefault(c["session"], []).append(c)
    assert len(by_session) == 2
    for conditions in by_session.values():
        assert {c["set_group"] for c in conditions} == GROUPS
        # and the label a package import gives each is the one the browser shows
        for c in conditions:
            assert _condition_label(c).startswith(f"Set {c['set_index']} · ")
