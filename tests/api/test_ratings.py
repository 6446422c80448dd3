"""Ratings: values and phases, corrections with versions and audit, blinding between raters."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from gaitloop.db.models import AuditEntry, Condition, Rating
from tests.api.conftest import API, IPG, new_session, new_subject


@pytest.fixture
def condition_id(client_as) -> int:  # type: ignore[no-untyped-def]
    c = client_as("clinician")
    session = new_session(c, new_subject(c)["id"])
    res = c.post(f"{API}/sessions/{session['id']}/conditions", json={"settings": IPG})
    return int(res.json()["id"])


ALL4 = {"HS": 3, "MS": 2, "TO": 3, "MSW": 1}


@pytest.mark.parametrize(
    "body",
    [
        {"phase": "HS", "value": 0},
        {"phase": "HS", "value": 4},
        {"phase": "HS", "value": 2.5},
        {"phase": "HO", "value": 2},
        {"phase": "hs", "value": 2},
        {"phase": "HS"},
        {"ratings": {}},
        {"ratings": {"HS": 3, "MS": 7}},
        {"ratings": {"HS": 3, "FF": 2}},
        {"phase": "HS", "value": 2, "ratings": {"MS": 2}},
    ],
)
def test_bad_ratings_are_422_and_store_nothing(client_as, condition_id, body, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    t = client_as("therapist")
    res = t.post(f"{API}/conditions/{condition_id}/ratings", json=body)
    assert res.status_code == 422, res.text
    assert res.json()["error"]["code"] == "invalid"
    with db_session_factory() as db:
        assert list(db.scalars(select(Rating.id).where(Rating.condition_id == condition_id))) == []


def test_bulk_rating_is_atomic(client_as, condition_id) -> None:  # type: ignore[no-untyped-def]
    t = client_as("therapist")
    res = t.post(f"{API}/conditions/{condition_id}/ratings", json={"ratings": ALL4})
    assert res.status_code == 200
    got = res.json()["ratings"]
    assert [(r["phase"], r["value"], r["version"]) for r in got] == [
        ("HS", 3, 1), ("MS", 2, 1), ("TO", 3, 1), ("MSW", 1, 1)]


def test_correction_bumps_version_and_is_audited(client_as, condition_id, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    t = client_as("therapist")
    url = f"{API}/conditions/{condition_id}/ratings"
    first = t.post(url, json={"phase": "TO", "value": 2}).json()["ratings"][0]
    again = t.post(url, json={"phase": "TO", "value": 2}).json()["ratings"][0]
    assert again["version"] == 1  # same value: nothing changes
    fixed = t.post(url, json={"phase": "TO", "value": 3}).json()["ratings"][0]
    assert fixed["id"] == first["id"] and fixed["version"] == 2 and fixed["value"] == 3
    with db_session_factory() as db:
        rows = list(db.scalars(select(Rating).where(Rating.condition_id == condition_id)))
        entries = list(db.scalars(
            select(AuditEntry).where(AuditEntry.entity == "rating").order_by(AuditEntry.id)))
    assert len(rows) == 1
    assert [e.action for e in entries] == ["rating.create", "rating.correct"]
    assert entries[1].before["value"] == 2 and entries[1].after["value"] == 3
    assert entries[1].after["version"] == 2 and entries[1].actor == t.principal.username


def test_blinding_until_the_session_is_closed(client_as, condition_id, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    a, b = client_as("therapist"), client_as("therapist")
    url = f"{API}/conditions/{condition_id}/ratings"
    a.post(url, json={"ratings": ALL4})
    view = b.get(url).json()
    assert view["blinded"] and view["others"] is None and view["mine"] == []
    b.post(url, json={"ratings": {"HS": 1, "MS": 1, "TO": 1}})
    view = b.get(url).json()
    assert view["blinded"] and not view["complete"] and len(view["mine"]) == 3
    b.post(url, json={"phase": "MSW", "value": 2})
    view = b.get(url).json()
    # all four rated, but the session is open: a's ratings stay hidden, so b cannot "correct"
    # towards them
    assert view["blinded"] and view["complete"] and view["others"] is None
    assert a.get(url).json()["blinded"]
    with db_session_factory() as db:
        session_id = db.get(Condition, condition_id).session_id
    assert a.patch(f"{API}/sessions/{session_id}", json={"status": "finished"}).status_code == 200
    view = b.get(url).json()
    assert not view["blinded"]
    assert {(r["rater"], r["phase"], r["value"]) for r in view["others"]} == {
        (a.principal.username, p, v) for p, v in ALL4.items()}
    assert len(a.get(url).json()["others"]) == 4
    assert b.post(url, json={"phase": "MSW", "value": 3}).status_code == 409  # closed: final


def test_researchers_see_everything_but_cannot_rate(client_as, condition_id) -> None:  # type: ignore[no-untyped-def]
    a = client_as("therapist")
    url = f"{API}/conditions/{condition_id}/ratings"
    a.post(url, json={"phase": "HS", "value": 2})
    r = client_as("researcher")
    view = r.get(url).json()
    assert not view["blinded"] and [x["value"] for x in view["others"]] == [2]
    assert r.post(url, json={"phase": "HS", "value": 2}).status_code == 403


@pytest.mark.parametrize("role", ["clinician", "admin"])
def test_only_therapists_rate(client_as, condition_id, role) -> None:  # type: ignore[no-untyped-def]
    res = client_as(role).post(f"{API}/conditions/{condition_id}/ratings",
                               json={"phase": "HS", "value": 2})
    assert res.status_code == 403


def test_rating_unknown_condition_is_404(client_as) -> None:  # type: ignore[no-untyped-def]
    res = client_as("therapist").post(f"{API}/conditions/999999/ratings",
                                      json={"phase": "HS", "value": 2})
    assert res.status_code == 404
