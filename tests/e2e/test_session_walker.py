"""Data collection with the virtual patient: live joint angles on the session's stream, then the
condition's recording (75 s of walking) stored with its features, as an upload would be."""

from __future__ import annotations

import httpx

from tests.conftest import DEMO_PASSWORD, LiveServer
from tests.sse_client import FROM_START, collect_until

API = "/api/v1"
IPG = {"hip_rom": 41, "hip_offset": 4, "knee_rom": 59, "knee_offset": 3, "speed": 2.2,
       "orthosis_speed": 0.58, "bws": 25}


def test_virtual_walk_streams_and_records(live_server: LiveServer) -> None:
    ther = httpx.Client(base_url=live_server.url, timeout=30)
    res = ther.post(f"{API}/auth/login", json={"username": "therapist", "password": DEMO_PASSWORD})
    ther.headers["X-CSRF-Token"] = res.json()["csrf_token"]
    subj = ther.post(f"{API}/subjects", json={"code": "W-01", "height_cm": 172, "weight_kg": 70,
                                             "age_years": 40, "sex": "female",
                                             "physiological_settings": IPG})
    assert subj.status_code == 201, subj.text
    sess = ther.post(f"{API}/sessions", json={"subject_id": subj.json()["id"],
                                             "kind": "data_collection", "protocol": "table8",
                                             "ipg_settings": IPG})
    assert sess.status_code == 201, sess.text
    sid = sess.json()["id"]
    protocol = ther.get(f"{API}/sessions/{sid}/protocol").json()
    cond = protocol["sets"][1]["condition_id"]  # set 2: IPG + 0.5 km/h
    walk = ther.post(f"{API}/sessions/{sid}/virtual-device",
                     json={"condition_id": cond, "speedup": 100})
    assert walk.status_code == 202, walk.text
    url = f"{API}/sessions/{sid}/events"
    evs = collect_until(ther, url, {"recording_stored"}, timeout_s=90, skip=set(),
                        last_event_id=FROM_START)
    # the walker walks on: if the walk was stored before this client connected, its plot
    # samples come after
    plots = [e for e in evs if e.event == "measurement"] or collect_until(
        ther, url, {"measurement"}, timeout_s=30, skip=set(), last_event_id=evs[-1].id)
    assert plots and all(e.data["condition_id"] == cond for e in plots)
    assert max(plots[-1].data["knee_angle_left"]) > 20  # degrees of a walking knee
    stored = evs[-1].data
    assert stored["condition_id"] == cond and stored["n_samples"] == 75 * 200
    rec = ther.get(f"{API}/conditions/{cond}/recording")
    assert rec.status_code == 200, rec.text
    body = rec.json()
    assert body["source"] == "simulator"
    assert set(body["features"]["mean"]) == {"HS", "MS", "TO", "MSW"}
    # retargeting to another condition and stopping work; a finished session cannot be walked
    assert ther.post(f"{API}/sessions/{sid}/virtual-device",
                     json={"condition_id": protocol["sets"][0]["condition_id"]}).status_code == 202
    assert ther.delete(f"{API}/sessions/{sid}/virtual-device").status_code == 204
    other = ther.post(f"{API}/sessions/{sid}/virtual-device", json={"condition_id": 999999})
    assert other.status_code == 404
    clin_blocked = httpx.Client(base_url=live_server.url).post(
        f"{API}/sessions/{sid}/virtual-device", json={"condition_id": cond})
    assert clin_blocked.status_code == 401
