"""Recording uploads: CSV and JSON, every validation rule naming row/column, size limit,
storage (compressed, checksummed), features, CSV download round trip."""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import select

from gaitloop.db.models import AuditEntry, Recording
from tests.api.conftest import API, IPG, new_session, new_subject
from tests.api.recording_helpers import assert_same_features

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "recording.csv"
CSV = {"Content-Type": "text/csv"}


@pytest.fixture
def therapist(client_as):  # type: ignore[no-untyped-def]
    return client_as("therapist")


@pytest.fixture
def condition_id(therapist) -> int:  # type: ignore[no-untyped-def]
    session = new_session(therapist, new_subject(therapist)["id"])
    return int(therapist.post(f"{API}/sessions/{session['id']}/conditions",
                              json={"settings": IPG}).json()["id"])


def _example_lines() -> list[str]:
    return EXAMPLE.read_text().splitlines()


def _upload(client, cid: int, body: bytes | str, headers=CSV, **params):  # type: ignore[no-untyped-def]
    data = body.encode() if isinstance(body, str) else body
    return client.post(f"{API}/conditions/{cid}/recording", content=data, headers=headers,
                       params=params)


def _nothing_stored(db_session_factory, cid: int) -> bool:  # type: ignore[no-untyped-def]
    with db_session_factory() as db:
        return db.scalar(select(Recording.id).where(Recording.condition_id == cid)) is None


def test_example_csv_upload_stores_compressed_data_and_features(therapist, condition_id, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    res = _upload(therapist, condition_id, EXAMPLE.read_bytes())
    assert res.status_code == 201, res.text
    meta = res.json()
    assert meta["sample_rate"] == 100.0 and meta["n_samples"] == 2000
    assert meta["source"] == "upload" and meta["duration_s"] == 20.0
    assert set(meta["features"]["mean"]) == {"HS", "MS", "TO", "MSW"}
    assert set(meta["features"]["per_leg"]) == {"left", "right"}
    assert len(meta["features"]["mean"]["HS"]) == 12
    with db_session_factory() as db:
        row = db.scalar(select(Recording).where(Recording.condition_id == condition_id))
        audit = db.scalar(select(AuditEntry).where(AuditEntry.action == "recording.create"))
    raw = zlib.decompress(row.data)
    assert len(raw) == 4 * len(row.channels) * 2000
    import hashlib
    assert hashlib.sha256(raw).hexdigest() == row.sha256 == meta["sha256"]
    assert audit.after["file_sha256"] == hashlib.sha256(EXAMPLE.read_bytes()).hexdigest()
    got = therapist.get(f"{API}/conditions/{condition_id}/recording").json()
    assert got == meta
    again = _upload(therapist, condition_id, EXAMPLE.read_bytes())
    assert again.status_code == 409


def test_csv_download_round_trips(therapist, condition_id, client_as) -> None:  # type: ignore[no-untyped-def]
    _upload(therapist, condition_id, EXAMPLE.read_bytes())
    res = therapist.get(f"{API}/conditions/{condition_id}/recording", params={"download": "csv"})
    assert res.status_code == 200 and res.headers["content-type"].startswith("text/csv")
    lines = res.text.splitlines()
    assert lines[0].startswith("time,gait_index") and lines[1].startswith("s,%")
    original = np.loadtxt(EXAMPLE, delimiter=",", skiprows=2)
    back = np.loadtxt(lines[2:], delimiter=",")
    assert back.shape == original.shape
    np.testing.assert_allclose(back, original, rtol=1e-5, atol=1e-6)
    # the download is itself a valid upload
    other = client_as("therapist")
    session = new_session(other, new_subject(other)["id"])
    cid = other.post(f"{API}/sessions/{session['id']}/conditions", json={"settings": IPG}).json()["id"]
    assert _upload(other, cid, res.text).status_code == 201


def test_semicolon_decimal_comma_and_bracket_units(therapist, condition_id) -> None:  # type: ignore[no-untyped-def]
    lines = _example_lines()
    names, units = lines[0].split(","), lines[1].split(",")
    header = ";".join(f"{n} [{u}]" for n, u in zip(names, units, strict=True))
    body = [header] + [line.replace(",", ";").replace(".", ",") for line in lines[2:]]
    res = _upload(therapist, condition_id, "\n".join(body))
    assert res.status_code == 201, res.text


def test_sample_rate_parameter_without_time_column(therapist, condition_id) -> None:  # type: ignore[no-untyped-def]
    rows = [",".join(line.split(",")[1:]) for line in _example_lines()]
    assert _upload(therapist, condition_id, "\n".join(rows)).json()["error"]["field"] == "sample_rate"
    res = _upload(therapist, condition_id, "\n".join(rows), sample_rate=100)
    assert res.status_code == 201, res.text


def test_json_upload(therapist, condition_id) -> None:  # type: ignore[no-untyped-def]
    data = np.loadtxt(EXAMPLE, delimiter=",", skiprows=2)
    names = _example_lines()[0].split(",")
    doc = {"sample_rate": 100, "channels": {n: data[:, i].tolist() for i, n in enumerate(names)
                                            if n != "time"}}
    res = _upload(therapist, condition_id, json.dumps(doc), headers={"Content-Type": "application/json"})
    assert res.status_code == 201, res.text


def _bad(lines: list[str], row: int, col: int, value: str) -> str:
    """Replace the cell at file row ``row`` (1-based), column ``col`` (1-based)."""
    out = list(lines)
    cells = out[row - 1].split(",")
    cells[col - 1] = value
    out[row - 1] = ",".join(cells)
    return "\n".join(out)


@pytest.mark.parametrize(
    ("mutate", "field", "expected"),
    [
        (lambda ls: _bad(ls, 57, 3, "abc"), "hip_angle_left", ["row 57", "column 3", "not a number"]),
        (lambda ls: _bad(ls, 99, 5, ""), "hip_power_left", ["row 99", "column 5", "empty"]),
        (lambda ls: _bad(ls, 120, 2, "130"), "gait_index", ["row 120", "column 2", "[0, 100]"]),
        (lambda ls: _bad(ls, 300, 1, "2.5"), "time", ["row 30", "time"]),
        (lambda ls: _bad(ls, 1, 4, "hip_angel_right"), "hip_angel_right", ["row 1", "column 4", "unknown channel"]),
        (lambda ls: _bad(ls, 2, 3, "furlong"), "hip_angle_left", ["row 2", "column 3", "rad"]),
        (lambda ls: _bad(ls, 2, 7, "kg"), "hip_torque_left", ["row 2", "column 7", "N·m"]),
        (lambda ls: _bad(ls, 1, 3, "gait_index"), "gait_index", ["row 1", "column 3", "twice"]),
        (lambda ls: "\n".join(ls[:10] + [ls[10] + ",1.0"] + ls[11:]), "row", ["row 11", "15 values", "14 columns"]),
        (lambda ls: "\n".join(ls[:1502]), "transient_s", ["row 1502", "column 1 (time)", "transient_s = 15 s"]),
        (lambda ls: "\n".join(ls[:3]), "row", ["two rows"]),
        (lambda ls: "\n".join(",".join(c for i, c in enumerate(line.split(",")) if i != 9) for line in ls),
         "knee_angle_right", ["missing channel"]),
        (lambda ls: "time gait_index\n0 1\n", "header", ["separated by"]),
        (lambda ls: "", "header", ["empty"]),
    ],
    ids=["text-cell", "empty-cell", "gait-index-range", "time-step", "unknown-channel",
         "angle-unit", "torque-unit", "duplicate", "ragged-row", "too-short-for-features",
         "too-few-rows", "missing-channel", "no-delimiter", "empty-file"],
)
def test_bad_csv_is_422_naming_row_and_column(therapist, condition_id, db_session_factory, mutate, field, expected) -> None:  # type: ignore[no-untyped-def]
    res = _upload(therapist, condition_id, mutate(_example_lines()), filename="walk-17.csv")
    assert res.status_code == 422, res.text
    err = res.json()["error"]
    assert err["code"] == "invalid_recording" and err["field"] == field, err
    assert err["message"].startswith("walk-17.csv: row "), err["message"]
    for text in expected:
        assert text in err["message"], (text, err["message"])
    assert _nothing_stored(db_session_factory, condition_id)


def test_low_sample_rate_and_sawtooth_rules(therapist, condition_id) -> None:  # type: ignore[no-untyped-def]
    rows = [",".join(line.split(",")[1:]) for line in _example_lines()]
    res = _upload(therapist, condition_id, "\n".join(rows), sample_rate=50)
    assert res.status_code == 422 and "100 Hz" in res.json()["error"]["message"]
    lines = _example_lines()
    gi = float(lines[40].split(",")[1])
    res = _upload(therapist, condition_id, _bad(lines, 42, 2, f"{max(gi - 20, 0):g}"))
    assert res.status_code == 422
    assert "sawtooth" in res.json()["error"]["message"] and "row 42" in res.json()["error"]["message"]


@pytest.mark.parametrize(
    ("doc", "field", "text"),
    [
        ("{not json", "body", "invalid JSON"),
        ({"sample_rate": 100}, "channels", "channels"),
        ({"sample_rate": "fast", "channels": {}}, "sample_rate", "number"),
        ({"sample_rate": 100, "channels": {"gait_index": [1, "x"]}}, "channels.gait_index",
         "channels.gait_index[1]"),
        ({"sample_rate": 100, "channels": {"elbow": [1, 2]}}, "channels.elbow", "unknown channel"),
        ({"sample_rate": 100, "channels": {}, "units": {"hip_angle_left": "furlong"}}, "hip_angle_left",
         "rad"),
        ({"sample_rate": 100, "channels": {}, "extra": 1}, "extra", "unknown key"),
    ],
)
def test_bad_json_is_422(therapist, condition_id, doc, field, text) -> None:  # type: ignore[no-untyped-def]
    body = doc if isinstance(doc, str) else json.dumps(doc)
    res = _upload(therapist, condition_id, body, headers={"Content-Type": "application/json"})
    assert res.status_code == 422, res.text
    err = res.json()["error"]
    assert err["field"] == field and text in err["message"], err


def test_json_channel_lengths_must_agree(therapist, condition_id) -> None:  # type: ignore[no-untyped-def]
    data = np.loadtxt(EXAMPLE, delimiter=",", skiprows=2)
    names = _example_lines()[0].split(",")
    doc = {"sample_rate": 100, "channels": {n: data[:, i].tolist() for i, n in enumerate(names)
                                            if n != "time"}}
    doc["channels"]["knee_torque_left"] = doc["channels"]["knee_torque_left"][:-5]
    res = _upload(therapist, condition_id, json.dumps(doc), headers={"Content-Type": "application/json"})
    assert res.status_code == 422 and "knee_torque_left" in res.json()["error"]["message"]


def test_oversize_upload_is_413(api_app, therapist, condition_id, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    api_app.state.max_upload_bytes = 50_000
    res = _upload(therapist, condition_id, EXAMPLE.read_bytes())
    assert res.status_code == 413
    err = res.json()["error"]
    assert err["code"] == "too_large" and "50000 bytes" in err["message"]
    assert _nothing_stored(db_session_factory, condition_id)


def test_unsupported_content_type_is_415(therapist, condition_id) -> None:  # type: ignore[no-untyped-def]
    res = _upload(therapist, condition_id, b"\x00\x01", headers={"Content-Type": "application/zip"})
    assert res.status_code == 415
    assert _upload(therapist, condition_id, EXAMPLE.read_bytes(),
                   headers={"Content-Type": "application/octet-stream"}, format="csv").status_code == 201


def test_device_upload_is_marked_device(api_app, client_as, condition_id) -> None:  # type: ignore[no-untyped-def]
    from fastapi.testclient import TestClient

    token = client_as("admin").post(f"{API}/service-tokens", json={"name": "rig-up"}).json()["token"]
    device = TestClient(api_app, headers={"Authorization": f"Bearer {token}", **CSV})
    res = device.post(f"{API}/conditions/{condition_id}/recording", content=EXAMPLE.read_bytes())
    assert res.status_code == 201 and res.json()["source"] == "device"
    assert device.get(f"{API}/conditions/{condition_id}/recording").status_code == 403


def test_missing_recording_is_404(therapist, condition_id) -> None:  # type: ignore[no-untyped-def]
    res = therapist.get(f"{API}/conditions/{condition_id}/recording")
    assert res.status_code == 404


def _foreign(lines: list[str]) -> str:
    """The example as another system writes it: other names, degrees, N·mm, time in ms."""
    names = lines[0].split(",")
    data = np.loadtxt(lines[2:], delimiter=",")
    header, scale = [], []
    for n in names:
        if n == "time":
            header.append("Time [ms]"), scale.append(1e3)
        elif "angle" in n:
            header.append(n.replace("_left", "_l").replace("_right", "_r") + " [deg]")
            scale.append(180 / np.pi)
        elif "torque" in n:
            header.append(f"{n} [N·mm]"), scale.append(1e3)
        else:
            header.append("GI" if n == "gait_index" else n), scale.append(1.0)
    rows = [",".join(f"{v:.17g}" for v in row) for row in data * np.array(scale)]
    return "\n".join([",".join(header), *rows])


def test_foreign_names_and_units_store_si_and_the_same_features(therapist, client_as) -> None:  # type: ignore[no-untyped-def]
    def condition(client):  # type: ignore[no-untyped-def]
        session = new_session(client, new_subject(client)["id"])
        return client.post(f"{API}/sessions/{session['id']}/conditions",
                           json={"settings": IPG}).json()["id"]

    si = _upload(therapist, condition(therapist), EXAMPLE.read_bytes()).json()
    renamed = _foreign(_example_lines()).replace("knee_torque_right [N·mm]", "KTR [N·mm]")
    res = _upload(therapist, condition(therapist), renamed,
                  channel_map=json.dumps({"KTR": "knee_torque_right"}))
    assert res.status_code == 201, res.text
    got = res.json()
    assert got["channels"] == si["channels"]
    assert_same_features(got["features"], si["features"])


def test_transient_zero_vs_fifteen_changes_and_records_the_features(therapist, client_as, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    def condition():  # type: ignore[no-untyped-def]
        session = new_session(therapist, new_subject(therapist)["id"])
        return therapist.post(f"{API}/sessions/{session['id']}/conditions",
                              json={"settings": IPG}).json()["id"]

    default = _upload(therapist, condition(), EXAMPLE.read_bytes()).json()["features"]
    steady_id = condition()
    steady = _upload(therapist, steady_id, EXAMPLE.read_bytes(), transient_s=0).json()["features"]
    assert default["skip_s"] == 15.0 and steady["skip_s"] == 0.0
    assert therapist.get(f"{API}/conditions/{steady_id}/recording").json()["transient_s"] == 0.0
    assert steady["n_cycles"]["right"] > default["n_cycles"]["right"]
    assert steady["mean"] != default["mean"]
    with db_session_factory() as db:
        row = db.scalar(select(Recording).where(Recording.condition_id == steady_id))
        audit = db.scalar(select(AuditEntry).where(AuditEntry.action == "recording.create",
                                                   AuditEntry.entity_id == str(row.id)))
    assert row.features["skip_s"] == 0.0 and audit.after["transient_s"] == 0.0


@pytest.mark.parametrize(("transient", "text"), [
    (-1, "transient_s: -1.0 s; the transient is a number of seconds ≥ 0"),
    (20, "row 2002, column 1 (time): transient_s = 20 s is not shorter than the recording (20 s)"),
    (25, "transient_s = 25 s is not shorter"),
])
def test_bad_transient_is_refused_naming_the_parameter(therapist, condition_id, db_session_factory, transient, text) -> None:  # type: ignore[no-untyped-def]
    res = _upload(therapist, condition_id, EXAMPLE.read_bytes(), transient_s=transient,
                  filename="walk.csv")
    assert res.status_code == 422, res.text
    err = res.json()["error"]
    assert err["field"] == "transient_s" and err["message"].startswith("walk.csv: ")
    assert text in err["message"], err["message"]
    assert _nothing_stored(db_session_factory, condition_id)


def test_bad_channel_map_parameter_and_file_name_from_content_disposition(therapist, condition_id, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    res = _upload(therapist, condition_id, EXAMPLE.read_bytes(), channel_map="{oops")
    assert res.status_code == 422 and res.json()["error"]["field"] == "channel_map"
    res = _upload(therapist, condition_id, EXAMPLE.read_bytes(),
                  channel_map=json.dumps({"gait_index": "gait"}))
    assert res.status_code == 422
    assert "column 'gait_index' → 'gait': unknown channel" in res.json()["error"]["message"]
    headers = {**CSV, "Content-Disposition": 'attachment; filename="lokomat 3.csv"'}
    res = _upload(therapist, condition_id, _bad(_example_lines(), 57, 3, "abc"), headers=headers)
    assert res.json()["error"]["message"].startswith("lokomat 3.csv: row 57, column 3")
    assert _nothing_stored(db_session_factory, condition_id)
