"""Person codes are stored and stable (issue 21, item 1): exports made before and after someone
new takes part give everyone the same code, so they can be joined; a database migrated from the
schema before keeps the codes its exports showed."""

from __future__ import annotations

from sqlalchemy import create_engine, text

from gaitloop.db import migrate
from tests.api.conftest import API, IPG, new_session, new_subject


def _people(client) -> dict[str, str]:  # type: ignore[no-untyped-def]
    res = client.get(f"{API}/study/export", params={"format": "json"})
    assert res.status_code == 200, res.text
    body = res.json()
    tables = body.get("tables", body)
    return {p["person"]: p["role"] for p in tables["people"]}


def test_codes_do_not_change_when_someone_new_takes_part(client_as) -> None:  # type: ignore[no-untyped-def]
    clinician = client_as("clinician")  # an account older than the therapists
    t1, t2 = client_as("therapist"), client_as("therapist")
    researcher = client_as("researcher")
    session = new_session(t1, new_subject(t1)["id"])
    cond = t1.post(f"{API}/sessions/{session['id']}/conditions", json={"settings": IPG}).json()
    for t in (t1, t2):
        assert t.post(f"{API}/conditions/{cond['id']}/ratings",
                      json={"ratings": {"HS": 3, "MS": 2, "TO": 3, "MSW": 3}}).status_code == 200
    before = _people(researcher)
    assert sorted(before.values()) == ["therapist", "therapist"]
    new_session(clinician, new_subject(clinician)["id"])  # the clinician operates a session
    after = _people(researcher)
    assert {c: r for c, r in after.items() if r == "therapist"} == before
    assert len(after) == 3 and "clinician" in after.values()


def test_a_migrated_database_keeps_the_codes_its_exports_showed(blank_database_url: str) -> None:
    migrate.upgrade(blank_database_url, "a9d3c5e7f1b2")
    engine = create_engine(blank_database_url)
    with engine.begin() as conn:
        for uid, name, role in ((1, "admin1", "admin"), (2, "clin", "clinician"),
                                (3, "ther.a", "therapist"), (4, "ther.b", "therapist")):
            conn.execute(text("INSERT INTO users (id, username, display_name, role, "
                              "password_hash, active, created_at) VALUES (:i, :u, '', :r, 'x', "
                              "true, CURRENT_TIMESTAMP)"), {"i": uid, "u": name, "r": role})
        conn.execute(text("INSERT INTO subjects (id, code, height_cm, weight_kg, age_years, sex, "
                          "safety_bounds, created_at) VALUES (1, 'M-01', 170, 70, 40, 'unknown', "
                          "'{}', CURRENT_TIMESTAMP)"))
        conn.execute(text("INSERT INTO sessions (id, subject_id, kind, status, fixed_settings, "
                          "hardware_notes, source, started_at) VALUES (1, 1, 'data_collection', "
                          "'open', '{}', '', 'clinic', CURRENT_TIMESTAMP)"))
        conn.execute(text('INSERT INTO conditions (id, session_id, "index", settings, label, '
                          "created_at) VALUES (1, 1, 1, '{}', '', CURRENT_TIMESTAMP)"))
        for rid, rater in ((1, 3), (2, 4)):
            conn.execute(text("INSERT INTO ratings (id, condition_id, rater_id, phase, value, "
                              "version, created_at, updated_at) VALUES (:i, 1, :r, 'HS', 3, 1, "
                              "CURRENT_TIMESTAMP, CURRENT_TIMESTAMP)"), {"i": rid, "r": rater})
    migrate.upgrade(blank_database_url)
    with engine.connect() as conn:
        numbers = dict(conn.execute(text("SELECT username, person_number FROM users")).all())
    engine.dispose()
    # the raters were P01 / P02 in exports before; the others follow in id order
    assert numbers == {"ther.a": 1, "ther.b": 2, "admin1": 3, "clin": 4}


def test_users_added_in_one_flush_get_distinct_codes(db_session_factory) -> None:  # type: ignore[no-untyped-def]
    from gaitloop.db.models import User

    with db_session_factory() as db:
        users = [User(username=f"batch{i}", role="therapist", password_hash="x") for i in range(3)]
        db.add_all(users)
        db.flush()
        numbers = [u.person_number for u in users]
        later = User(username="batch-later", role="therapist", password_hash="x")
        db.add(later)
        db.flush()
        assert len(set(numbers)) == 3 and later.person_number == max(numbers) + 1
        assert [u.person_code for u in users] == [f"P{n:02d}" for n in numbers]
        db.rollback()
