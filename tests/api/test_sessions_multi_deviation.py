"""Sessions from the optional multi_deviation protocol: 32 seeded multi-setting sets."""

from __future__ import annotations

import pytest

from gaitloop.core.settings import SETTING_KEYS, setting
from tests.api.conftest import API, IPG, new_session, new_subject

BOUNDS = {"knee_rom": [56, 62], "bws": [20, 30]}


@pytest.fixture
def therapist(client_as):  # type: ignore[no-untyped-def]
    return client_as("therapist")


def _conds(client, session_id: int) -> list[dict]:  # type: ignore[no-untyped-def]
    return client.get(f"{API}/sessions/{session_id}").json()["conditions"]


def test_multi_deviation_session_has_32_sets_of_2_to_4_small_moves(therapist) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist, safety_bounds=BOUNDS)
    session = new_session(therapist, subject["id"], protocol="multi_deviation")
    assert session["protocol"] == "multi_deviation"
    conds = _conds(therapist, session["id"])
    assert len(conds) == 32 and [c["protocol_set"] for c in conds] == list(range(1, 33))
    assert conds[0]["settings"] == {**IPG, "guidance_force": 100.0, "pelvic": 0.0}
    assert conds[0]["plan"]["group"] == "initial" and conds[0]["plan"]["deviation"] == {}
    n_moved = set()
    for c in conds:
        assert c["plan"]["protocol"] == "multi_deviation" and c["plan"]["seed"] == 0
    for c in conds[1:]:
        assert c["plan"]["group"] == "multi_deviation"
        assert not c["plan"]["clipped"] and not c["plan"]["no_change"]
        moved = [k for k in SETTING_KEYS if c["settings"][k] != IPG[k]]
        assert 2 <= len(moved) <= 4 and set(c["plan"]["deviation"]) == set(moved)
        n_moved.add(len(moved))
        for k in moved:
            spec = setting(k)
            steps = (c["settings"][k] - IPG[k]) / spec.step
            assert abs(steps - round(steps)) < 1e-6 and 1 <= abs(round(steps)) <= 3
            assert spec.lo <= c["settings"][k] <= spec.hi and abs(spec.snap(c["settings"][k]) - c["settings"][k]) < 1e-9
            if k in BOUNDS:
                assert BOUNDS[k][0] <= c["settings"][k] <= BOUNDS[k][1]
        if "bws" in moved:  # recorded as % of the 70-kg body weight, as for Table VIII
            assert c["plan"]["deviation"]["bws"] == pytest.approx(
                (c["settings"]["bws"] - IPG["bws"]) * 100 / 70)
    assert n_moved == {2, 3, 4}
    walk = therapist.get(f"{API}/sessions/{session['id']}/protocol").json()
    assert walk["protocol"] == "multi_deviation" and walk["total"] == 32
    assert walk["current"]["set"] == 1 and walk["sets"][5]["target"] == conds[5]["settings"]


def test_same_request_same_plan_and_seed_changes_it(therapist) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist)
    plans = [[c["settings"] for c in _conds(therapist, new_session(
        therapist, subject["id"], protocol="multi_deviation", **extra)["id"])]
        for extra in ({}, {}, {"seed": 0}, {"seed": 7}, {"seed": 7})]
    assert plans[0] == plans[1] == plans[2]
    assert plans[3] == plans[4] != plans[0]
    other = new_subject(therapist)  # another code, same IPG: another plan
    assert [c["settings"] for c in _conds(therapist, new_session(
        therapist, other["id"], protocol="multi_deviation")["id"])] != plans[0]


def test_explicit_ipg_and_table8_stays_default(therapist) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist)
    ipg = {**IPG, "hip_rom": 50.0, "speed": 1.5}
    conds = _conds(therapist, new_session(therapist, subject["id"], protocol="multi_deviation",
                                          ipg_settings=ipg)["id"])
    assert {k: conds[0]["settings"][k] for k in SETTING_KEYS} == ipg
    t8 = _conds(therapist, new_session(therapist, subject["id"], protocol="table8")["id"])
    assert all(c["plan"]["protocol"] == "table8" and "seed" not in c["plan"] for c in t8)
    plain = new_session(therapist, subject["id"])
    assert plain["protocol"] is None and plain["conditions"] == []


def test_bad_protocol_or_seed_is_422(therapist) -> None:  # type: ignore[no-untyped-def]
    subject = new_subject(therapist)
    post = lambda **b: therapist.post(
        f"{API}/sessions", json={"subject_id": subject["id"], "kind": "data_collection", **b})
    r = post(protocol="space_filling")
    assert r.status_code == 422, r.text
    assert "table8" in r.text and "multi_deviation" in r.text
    assert post(protocol="table8", seed=3).status_code == 422
    assert post(protocol="multi_deviation", seed=-1).status_code == 422
    r = post(protocol="multi_deviation", kind="closed_loop")
    assert r.status_code == 422 and r.json()["error"]["field"] == "protocol"


def test_study_export_names_each_sessions_protocol_and_plan(therapist, client_as) -> None:  # type: ignore[no-untyped-def]
    import csv
    import io
    import json
    import zipfile

    subject = new_subject(therapist)
    md = new_session(therapist, subject["id"], protocol="multi_deviation", seed=7)
    t8 = new_session(therapist, subject["id"], protocol="table8")
    res = client_as("researcher").get(f"{API}/study/export")
    assert res.status_code == 200, res.text
    with zipfile.ZipFile(io.BytesIO(res.content)) as zf:
        sessions = list(csv.DictReader(io.StringIO(zf.read("sessions.csv").decode())))
        conditions = list(csv.DictReader(io.StringIO(zf.read("conditions.csv").decode())))
    mine = [s for s in sessions if s["subject"] == subject["code"]]
    assert sorted(s["protocol"] for s in mine) == ["multi_deviation", "table8"]
    by_session = {s["protocol"]: s["session"] for s in mine}
    plans = {p: [json.loads(c["plan"]) for c in conditions if c["session"] == n]
             for p, n in by_session.items()}
    assert len(plans["multi_deviation"]) == len(plans["table8"]) == 32
    assert all(p["protocol"] == "multi_deviation" and p["seed"] == 7 for p in plans["multi_deviation"])
    assert all(p["protocol"] == "table8" and "seed" not in p for p in plans["table8"])
    # the exported plan is the stored one, set by set
    stored = [c["plan"] for c in _conds(therapist, md["id"])]
    assert plans["multi_deviation"] == stored
    assert [c["plan"] for c in _conds(therapist, t8["id"])] == plans["table8"]
