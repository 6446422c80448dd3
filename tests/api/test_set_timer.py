"""A set's timer lives on the server (issue 21, item 2): ``POST /conditions/{id}/timer`` records
when the walk started and when the rating window opened, in the server's clock; the protocol
returns them with the server's ``now`` so a reload or another tablet resumes the countdown."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import select

from gaitloop.db.models import AuditEntry
from tests.api.conftest import API, new_session, new_subject


def test_the_set_timer_is_kept_by_the_server(client_as, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    therapist = client_as("therapist")
    session = new_session(therapist, new_subject(therapist)["id"], protocol="table8")
    url = f"{API}/sessions/{session['id']}/protocol"
    first = therapist.get(url).json()
    assert first["sets"][0]["started_at"] is None and first["now"]
    cid = first["sets"][0]["condition_id"]
    started = therapist.post(f"{API}/conditions/{cid}/timer", json={"phase": "transient"}).json()
    assert started["started_at"] and started["steady_at"] is None
    rating = therapist.post(f"{API}/conditions/{cid}/timer", json={"phase": "rating"}).json()
    assert rating["started_at"] == started["started_at"] and rating["steady_at"]
    got = therapist.get(url).json()
    one = got["sets"][0]
    assert (one["started_at"], one["steady_at"]) == (rating["started_at"], rating["steady_at"])
    assert datetime.fromisoformat(got["now"]) >= datetime.fromisoformat(one["steady_at"])
    # a restart of the set starts its transient again
    again = therapist.post(f"{API}/conditions/{cid}/timer", json={"phase": "transient"}).json()
    assert again["steady_at"] is None and again["started_at"] >= rating["started_at"]
    assert therapist.post(f"{API}/conditions/{cid}/timer",
                          json={"phase": "later"}).status_code == 422
    with db_session_factory() as db:
        assert len(db.scalars(select(AuditEntry).where(
            AuditEntry.action == "condition.timer", AuditEntry.entity_id == str(cid))).all()) == 3
    assert therapist.patch(f"{API}/sessions/{session['id']}",
                           json={"status": "finished"}).status_code == 200
    closed = therapist.post(f"{API}/conditions/{cid}/timer", json={"phase": "transient"})
    assert closed.status_code == 409
    assert client_as("researcher").post(f"{API}/conditions/{cid}/timer",
                                        json={"phase": "rating"}).status_code == 403
