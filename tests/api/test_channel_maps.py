"""Saved channel maps: researchers and admins save and delete them (audited), uploaders list
them and name one on upload; refusals name the map or the column, and nothing is stored."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import select

from gaitloop.db.models import AuditEntry, ChannelMap, Recording
from gaitloop.study.channel_maps import ChannelMapNotFound, channel_map_by_name
from tests.api.conftest import API, IPG, new_session, new_subject
from tests.api.recording_helpers import assert_same_features

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "recording.csv"
RIG = {"Zeit": "time", "Phase": "gait_index", "HueftL": "hip_angle_left",
       "HueftR": "hip_angle_right", "KnieL": "knee_angle_left", "KnieR": "knee_angle_right",
       "Kommentar": ""}


def _rig_file() -> str:
    """The example with the rig's own column names for some channels and a comment column."""
    lines = EXAMPLE.read_text().splitlines()
    names = lines[0].split(",")
    rename = {v: k for k, v in RIG.items() if v}
    header = [rename.get(n, n) + (" [deg]" if "angle" in n else "") for n in names]
    data = np.loadtxt(lines[2:], delimiter=",")
    data[:, [i for i, n in enumerate(names) if "angle" in n]] *= 180 / np.pi
    rows = [",".join(f"{v:.17g}" for v in row) + ",ok" for row in data]
    return "\n".join([",".join([*header, "Kommentar"]), *rows])


@pytest.fixture
def researcher(client_as):  # type: ignore[no-untyped-def]
    return client_as("researcher")


@pytest.fixture
def therapist(client_as):  # type: ignore[no-untyped-def]
    return client_as("therapist")


def _condition(client) -> int:  # type: ignore[no-untyped-def]
    session = new_session(client, new_subject(client)["id"])
    return int(client.post(f"{API}/sessions/{session['id']}/conditions",
                           json={"settings": IPG}).json()["id"])


def _upload(client, cid: int, body: str | bytes, **params):  # type: ignore[no-untyped-def]
    data = body.encode() if isinstance(body, str) else body
    return client.post(f"{API}/conditions/{cid}/recording", content=data,
                       headers={"Content-Type": "text/csv"}, params=params)


def test_a_saved_map_is_listed_and_used_by_name(researcher, therapist, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    res = researcher.post(f"{API}/channel-maps", json={"name": "rig-basel", "scope": "site",
                                                       "mapping": RIG})
    assert res.status_code == 201, res.text
    saved = res.json()
    assert saved["scope"] == "site" and saved["device_id"] is None and saved["mapping"] == RIG
    assert [m["name"] for m in therapist.get(f"{API}/channel-maps").json()] == ["rig-basel"]

    si = _upload(therapist, _condition(therapist), EXAMPLE.read_bytes()).json()
    cid = _condition(therapist)
    res = _upload(therapist, cid, _rig_file(), channel_map_name="rig-basel", filename="rig.csv")
    assert res.status_code == 201, res.text
    got = res.json()
    assert got["channels"] == si["channels"]
    assert_same_features(got["features"], si["features"])
    with db_session_factory() as db:
        assert channel_map_by_name(db, "rig-basel") == RIG
        with pytest.raises(ChannelMapNotFound, match="'nope'"):
            channel_map_by_name(db, "nope")
        audit = db.scalar(select(AuditEntry).where(AuditEntry.action == "channel_map.create"))
        assert audit.after["mapping"] == RIG and audit.entity_id == str(saved["id"])


def test_the_upload_map_goes_on_top_of_the_saved_one(researcher, therapist) -> None:  # type: ignore[no-untyped-def]
    researcher.post(f"{API}/channel-maps", json={"name": "partial", "scope": "site",
                                                 "mapping": {"Zeit": "time"}})
    body = _rig_file()
    res = _upload(therapist, _condition(therapist), body, channel_map_name="partial",
                  channel_map=json.dumps({k: v for k, v in RIG.items() if k != "Zeit"}))
    assert res.status_code == 201, res.text


def test_unknown_map_name_is_404_naming_file_and_map(therapist, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    cid = _condition(therapist)
    res = _upload(therapist, cid, _rig_file(), channel_map_name="ghost", filename="rig.csv")
    assert res.status_code == 404, res.text
    err = res.json()["error"]
    assert err["field"] == "channel_map_name"
    assert err["message"] == "rig.csv: channel_map_name: no saved channel map named 'ghost'"
    with db_session_factory() as db:
        assert db.scalar(select(Recording.id).where(Recording.condition_id == cid)) is None


@pytest.mark.parametrize(("body", "status", "field", "text"), [
    ({"name": "m", "scope": "site", "mapping": {"HipL": "hip_angel_left"}}, 422, "HipL",
     "column 'HipL' → 'hip_angel_left': unknown channel"),
    ({"name": "m", "scope": "site", "mapping": {"A": "time", "B": "time"}}, 422, "B",
     "columns 'A' and 'B' both map to time"),
    ({"name": "m", "scope": "device", "mapping": {"A": "time"}}, 422, "device_id", "device"),
    ({"name": "m", "scope": "device", "device_id": 999999, "mapping": {"A": "time"}}, 422,
     "device_id", "999999"),
    ({"name": "m", "scope": "site", "mapping": {}}, 422, "mapping", "columns"),
    ({"name": "taken", "scope": "site", "mapping": {"A": "time"}}, 409, "name", "exists"),
])
def test_bad_maps_are_refused_naming_the_column(researcher, db_session_factory, body, status, field, text) -> None:  # type: ignore[no-untyped-def]
    assert researcher.post(f"{API}/channel-maps", json={"name": "taken", "scope": "site",
                                                        "mapping": {"t": "time"}}).status_code == 201
    res = researcher.post(f"{API}/channel-maps", json=body)
    assert res.status_code == status, res.text
    err = res.json()["error"]
    assert err["field"] == field and text in err["message"], err
    with db_session_factory() as db:
        assert db.scalar(select(ChannelMap.id).where(ChannelMap.name == "m")) is None


def test_device_maps_roles_and_delete(client_as, researcher, therapist, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    admin = client_as("admin")
    token = admin.post(f"{API}/service-tokens", json={"name": "lokomat-2"}).json()
    res = admin.post(f"{API}/channel-maps", json={"name": "lokomat-2", "scope": "device",
                                                  "device_id": token["id"], "mapping": RIG})
    assert res.status_code == 201, res.text
    researcher.post(f"{API}/channel-maps", json={"name": "site", "scope": "site",
                                                 "mapping": {"t": "time"}})
    other = admin.post(f"{API}/service-tokens", json={"name": "other"}).json()
    listed = researcher.get(f"{API}/channel-maps", params={"device_id": other["id"]}).json()
    assert [m["name"] for m in listed] == ["site"]
    assert therapist.post(f"{API}/channel-maps", json={"name": "x", "scope": "site",
                                                       "mapping": {"t": "time"}}).status_code == 403
    map_id = res.json()["id"]
    assert therapist.delete(f"{API}/channel-maps/{map_id}").status_code == 403
    assert researcher.delete(f"{API}/channel-maps/{map_id}").status_code == 200
    assert researcher.delete(f"{API}/channel-maps/{map_id}").status_code == 404
    with db_session_factory() as db:
        audit = db.scalar(select(AuditEntry).where(AuditEntry.action == "channel_map.delete"))
        assert audit.before["name"] == "lokomat-2" and audit.before["device_id"] == token["id"]


def test_a_devices_own_map_applies_to_its_uploads(client_as, api_app, researcher, therapist, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    """A robot adapter's recordings in its own column names go in without naming the map;
    another uploader's file with those names is refused, naming the column."""
    from fastapi.testclient import TestClient

    admin = client_as("admin")
    token = admin.post(f"{API}/service-tokens", json={"name": "lokomat-3"}).json()
    assert admin.post(f"{API}/channel-maps", json={
        "name": "lokomat-3 columns", "scope": "device", "device_id": token["id"],
        "mapping": RIG}).status_code == 201
    device = TestClient(api_app, headers={"Authorization": f"Bearer {token['token']}"})
    res = _upload(device, _condition(therapist), _rig_file())
    assert res.status_code == 201, res.text
    refused = _upload(therapist, _condition(therapist), _rig_file())
    assert refused.status_code == 422 and refused.json()["error"]["field"] == "zeit"
