"""Sessions, conditions (settings validation) and the Table VIII protocol walk-through."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from gaitloop.db.models import AuditEntry, Condition
from tests.api.conftest import API, IPG, new_session, new_subject


@pytest.fixture
def therapist(client_as):  # type: ignore[no-untyped-def]
    return client_as("therapist")


def test_session_and_condition_store_all_nine_settings(therapist, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist)
    session = new_session(therapist, subject["id"], fixed_settings={"guidance_force": 80})
    assert session["fixed_settings"] == {"guidance_force": 80.0, "pelvic": 0.0}
    assert session["conditions"] == []
    res = therapist.post(f"{API}/sessions/{session['id']}/conditions", json={"settings": IPG})
    assert res.status_code == 201, res.text
    cond = res.json()
    assert cond["index"] == 1 and cond["settings"] == {**IPG, "guidance_force": 80.0, "pelvic": 0.0}
    second = therapist.post(f"{API}/sessions/{session['id']}/conditions",
                            json={"settings": {**IPG, "knee_rom": 62, "pelvic": 2}}).json()
    assert second["index"] == 2 and second["settings"]["pelvic"] == 2.0
    got = therapist.get(f"{API}/sessions/{session['id']}").json()
    assert [c["id"] for c in got["conditions"]] == [cond["id"], second["id"]]
    assert therapist.get(f"{API}/conditions/{cond['id']}").json()["has_recording"] is False
    listed = therapist.get(f"{API}/sessions", params={"subject_id": subject["id"]}).json()
    assert [s["id"] for s in listed] == [session["id"]] and listed[0]["conditions"] is None
    with db_session_factory() as db:
        actions = [a for a in db.scalars(select(AuditEntry.action).order_by(AuditEntry.id))]
    assert actions.count("condition.create") == 2 and "session.create" in actions


@pytest.mark.parametrize(
    ("settings", "field", "rule"),
    [
        ({**IPG, "knee_rom": 80}, "settings.knee_rom", "device range"),
        ({**IPG, "knee_rom": 58}, "settings.knee_rom", "not a device value (the 3 deg increments"),
        ({**IPG, "orthosis_speed": 0.605}, "settings.orthosis_speed", "not a device value"),
        ({**IPG, "bws": 27.35}, "settings.bws", "not a device value (0.1 kg resolution)"),
        ({**IPG, "bws": 85.1}, "settings.bws", "outside the device range 0–85"),
        ({**IPG, "hip_offset": -6}, "settings.hip_offset", "device range"),
        ({**IPG, "knee_rom": 71}, "settings.knee_rom", "safety bounds"),
        ({**IPG, "guidance_force": 102}, "settings.guidance_force", "device range"),
        ({k: v for k, v in IPG.items() if k != "speed"}, "settings.speed", "missing"),
        ({**IPG, "warp": 9}, "settings.warp", "unknown"),
    ],
)
def test_condition_settings_rules(therapist, settings, field, rule) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist, safety_bounds={"knee_rom": [44, 65]})
    session = new_session(therapist, subject["id"])
    res = therapist.post(f"{API}/sessions/{session['id']}/conditions", json={"settings": settings})
    assert res.status_code == 422, res.text
    err = res.json()["error"]
    assert err["field"] == field and rule in err["message"], err
    assert therapist.get(f"{API}/sessions/{session['id']}").json()["conditions"] == []


def test_body_weight_support_is_continuous_at_0_1_kg(therapist) -> None:  # type: ignore[no-untyped-def]
    """Table I: BWS is continuous; any 0.1-kg value in range is a current setting, an IPG and a
    safety bound, and Table VIII's BWS sets keep the IPG's offset from the 5-kg grid."""
    subject = new_subject(therapist, weight_kg=70, physiological_settings=None,
                          safety_bounds={"bws": [12.3, 60.0]})
    session = new_session(therapist, subject["id"])
    for bws in (27.0, 27.3, 12.3):
        res = therapist.post(f"{API}/sessions/{session['id']}/conditions",
                             json={"settings": {**IPG, "bws": bws}})
        assert res.status_code == 201, res.text
        assert res.json()["settings"]["bws"] == bws
    res = therapist.post(f"{API}/sessions/{session['id']}/conditions",
                         json={"settings": {**IPG, "bws": 12.2}})
    assert res.status_code == 422 and "safety bounds 12.3–60" in res.json()["error"]["message"]
    planned = new_session(therapist, subject["id"], protocol="table8",
                          ipg_settings={**IPG, "bws": 27.3})
    bws = {c["protocol_set"]: c["settings"]["bws"] for c in planned["conditions"]}
    # ±15 / ±30 % of 70 kg = ±10.5 / ±21 kg → ±2 / ±4 steps of 5 kg from 27.3; −21 clips to 12.3
    assert (bws[1], bws[10], bws[11], bws[12]) == (27.3, 37.3, 47.3, 17.3)
    assert bws[13] == 12.3 and planned["conditions"][12]["plan"]["clipped"]


def test_session_input_rules(therapist) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist, physiological_settings=None)
    post = lambda **b: therapist.post(f"{API}/sessions", json={"subject_id": subject["id"], **b})
    assert post(kind="walk").status_code == 422
    r = post(kind="data_collection", protocol="table8")
    assert r.status_code == 422 and r.json()["error"]["field"] == "ipg_settings"
    r = post(kind="closed_loop", protocol="table8", ipg_settings=IPG)
    assert r.status_code == 422 and r.json()["error"]["field"] == "protocol"
    r = post(kind="data_collection", fixed_settings={"guidance_force": 33})
    assert r.status_code == 422 and r.json()["error"]["field"] == "fixed_settings.guidance_force"
    r = post(kind="data_collection", ipg_settings={**IPG, "hip_rom": 40})
    assert r.status_code == 422 and r.json()["error"]["field"] == "ipg_settings.hip_rom"
    r = therapist.post(f"{API}/sessions", json={"subject_id": 999999, "kind": "closed_loop"})
    assert r.status_code == 404


def test_table8_protocol_has_32_sets_with_paper_values(therapist) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist, weight_kg=70)  # IPG from the subject
    session = new_session(therapist, subject["id"], protocol="table8")
    conds = session["conditions"]
    assert len(conds) == 32
    assert [c["protocol_set"] for c in conds] == list(range(1, 33))
    by_set = {c["protocol_set"]: c["settings"] for c in conds}

    def delta(n: int) -> dict[str, float]:
        return {k: round(by_set[n][k] - IPG[k], 4) for k in IPG if by_set[n][k] != IPG[k]}

    assert delta(1) == {}
    assert delta(2) == {"speed": 0.5} and delta(5) == {"speed": -1.0}
    assert delta(6) == {"orthosis_speed": 0.03} and delta(9) == {"orthosis_speed": -0.05}
    # BWS ± 15 % / 30 % of 70 kg body weight = ±10.5 / ±21 kg, snapped to the 5-kg grid.
    assert delta(10) == {"bws": 10.0} and delta(11) == {"bws": 20.0}
    assert delta(12) == {"bws": -10.0} and delta(13) == {"bws": -20.0}
    assert delta(14) == {"hip_rom": 6.0} and delta(17) == {"hip_rom": -12.0}
    assert delta(18) == {"hip_rom": 12.0, "hip_offset": -3.0}
    assert delta(21) == {"hip_rom": -12.0, "hip_offset": 3.0}
    assert delta(22) == {"hip_offset": 4.0} and delta(24) == {"hip_offset": -5.0}
    assert delta(25) == {"knee_rom": 6.0} and delta(28) == {"knee_rom": -15.0}
    assert delta(29) == {"knee_rom": 15.0, "knee_offset": 6.0}
    assert delta(30) == {"knee_rom": 18.0, "knee_offset": 6.0}  # 59 + 21 = 80 > 77: clipped
    assert delta(31) == {"knee_offset": 4.0}
    assert delta(32) == {"knee_offset": 6.0}  # 2 + 8 = 10 > 8: clipped
    assert all(c["settings"]["guidance_force"] == 100 and c["settings"]["pelvic"] == 0
               for c in conds)
    plan30 = conds[29]["plan"]
    assert plan30["clipped"] and plan30["adjusted"] == [
        {"key": "knee_rom", "requested": 80.0, "applied": 77.0, "reason": "device range"}]
    assert conds[9]["plan"]["adjusted"][0]["reason"] == "grid"
    assert not conds[9]["plan"]["clipped"]


def test_protocol_respects_safety_bounds_and_flags(therapist) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist, safety_bounds={"speed": [1.5, 2.5]})
    session = new_session(therapist, subject["id"], protocol="table8")
    plan = therapist.get(f"{API}/sessions/{session['id']}/protocol").json()
    s3 = plan["sets"][2]
    assert s3["target"]["speed"] == 2.5 and s3["clipped"] and not s3["no_change"]
    assert s3["adjusted"][0]["reason"] == "safety bounds"
    assert plan["sets"][4]["target"]["speed"] == 1.5
    # clipped to the bounds, sets 3 and 5 walk what sets 2 and 4 walk: flagged on both sides
    same = {s["set"]: s["same_target_as"] for s in plan["sets"] if s["same_target_as"]}
    assert same == {2: [3], 3: [2], 4: [5], 5: [4]}


def test_protocol_with_explicit_ipg_and_no_change_flag(therapist) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist, physiological_settings=None)
    ipg = {**IPG, "knee_offset": 8.0}
    session = new_session(therapist, subject["id"], protocol="table8", ipg_settings=ipg)
    assert session["ipg_settings"] == ipg
    sets = therapist.get(f"{API}/sessions/{session['id']}/protocol").json()["sets"]
    assert sets[30]["no_change"] and sets[31]["no_change"]  # knee offset already at 8


def test_protocol_walkthrough_follows_the_callers_ratings(client_as) -> None:  # type: ignore[no-untyped-def]
    a, b = client_as("therapist"), client_as("therapist")
    subject = new_subject(a)
    session = new_session(a, subject["id"], protocol="table8")
    url = f"{API}/sessions/{session['id']}/protocol"
    start = a.get(url).json()
    assert start["total"] == 32 and start["done"] == 0 and start["current"]["set"] == 1
    assert start["bws_basis"] == "body_weight"
    first = start["current"]["condition_id"]
    a.post(f"{API}/conditions/{first}/ratings", json={"ratings": {"HS": 3, "MS": 3, "TO": 2}})
    partial = a.get(url).json()
    assert partial["current"]["set"] == 1 and partial["current"]["phases_rated"] == ["HS", "MS", "TO"]
    a.post(f"{API}/conditions/{first}/ratings", json={"phase": "MSW", "value": 3})
    after = a.get(url).json()
    assert after["done"] == 1 and after["current"]["set"] == 2
    assert after["current"]["target"]["speed"] == IPG["speed"] + 0.5
    assert b.get(url).json()["current"]["set"] == 1  # b has not rated yet
    researcher = client_as("researcher")
    assert researcher.get(url).json()["current"]["set"] == 2  # nobody completed set 2


def test_protocol_of_plain_session_is_404(therapist) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist)
    session = new_session(therapist, subject["id"])
    assert therapist.get(f"{API}/sessions/{session['id']}/protocol").status_code == 404


def test_planned_conditions_are_rows(therapist, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist)
    session = new_session(therapist, subject["id"], protocol="table8")
    with db_session_factory() as db:
        n = len(list(db.scalars(select(Condition.id).where(Condition.session_id == session["id"]))))
    assert n == 32


def test_finished_session_takes_no_conditions_or_ratings(therapist, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist)
    session = new_session(therapist, subject["id"], protocol="table8")
    cid = session["conditions"][0]["id"]
    res = therapist.patch(f"{API}/sessions/{session['id']}", json={"status": "finished",
                                                                   "hardware_notes": "belt 2"})
    assert res.status_code == 200 and res.json()["status"] == "finished"
    assert res.json()["ended_at"] is not None
    r = therapist.post(f"{API}/sessions/{session['id']}/conditions", json={"settings": IPG})
    assert r.status_code == 409
    r = therapist.post(f"{API}/conditions/{cid}/ratings", json={"phase": "HS", "value": 3})
    assert r.status_code == 409
    r = therapist.patch(f"{API}/sessions/{session['id']}", json={"status": "aborted"})
    assert r.status_code == 409
    with db_session_factory() as db:
        entry = db.scalar(select(AuditEntry).where(AuditEntry.action == "session.update"))
    assert entry.before["status"] == "open" and entry.after["status"] == "finished"
