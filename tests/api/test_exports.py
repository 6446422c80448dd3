"""Study exports as jobs, on SQLite and PostgreSQL: the stored zip has the members and bytes of
the in-request export of the same filter, progress counts signal files up to 1, downloads stream
with their checksum and are audited, a failing job stores nothing, expiry, GET's size limit."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import zipfile
from datetime import UTC, datetime

import pytest
from fastapi import FastAPI
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.db.models import AuditEntry, Job, Recording, StudyExport, StudyExportChunk
from gaitloop.exports import export_store
from gaitloop.exports import study_endpoints as study_routes
from gaitloop.exports.export_job import run_export_job
from tests.api.conftest import API
from tests.api.test_study import DeferredRunner
from tests.research.builders import build_study


@pytest.fixture
def study(api_app: FastAPI, db_session_factory: sessionmaker[Session]) -> dict:
    info = build_study(db_session_factory, n_subjects=3, seed=11, trials_per_subject=1)
    api_app.state.job_runner = DeferredRunner(db_session_factory)
    return info


def _members(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _without_created(raw: bytes) -> dict:
    meta = json.loads(raw)
    assert meta.pop("created")  # the build time: the only part that differs
    return meta


def _chunks(factory: sessionmaker[Session], export_id: int) -> int:
    with factory() as db:
        return db.scalar(select(func.count()).select_from(StudyExportChunk)
                         .where(StudyExportChunk.export_id == export_id))


def test_job_zip_equals_the_in_request_export(study, client_as, api_app: FastAPI,
                                              db_session_factory) -> None:
    client = client_as("researcher")
    flt = {"subject": study["subjects"][:2], "kind": "data_collection"}
    res = client.post(f"{API}/study/exports", json={"signals": True, **flt})
    assert res.status_code == 202, res.text
    job, export_id = res.json(), res.json()["export_id"]
    assert job["kind"] == "study_export" and job["status"] == "queued"
    assert client.get(f"{API}/study/exports/{export_id}").json()["status"] == "queued"
    assert client.get(f"{API}/study/exports/{export_id}/download").status_code == 409

    api_app.state.job_runner.run()
    state = client.get(f"{API}/jobs/{job['id']}").json()
    assert state["status"] == "succeeded" and state["progress"] == 1.0, state
    result = state["result"]
    assert result["download"] == f"/api/v1/study/exports/{export_id}/download"

    res = client.get(result["download"])
    assert res.status_code == 200 and res.headers["content-type"] == "application/zip"
    body = res.content
    assert hashlib.sha256(body).hexdigest() == res.headers["x-content-sha256"] == result["sha256"]
    assert len(body) == result["size_bytes"] == int(res.headers["content-length"])
    assert res.headers["content-disposition"] == \
        f'attachment; filename="gaitloop-study-signals-{export_id}.zip"'
    assert _chunks(db_session_factory, export_id) == -(-len(body) // export_store.CHUNK_BYTES)

    old = client.get(f"{API}/study/export", params={"signals": "true", **flt})
    assert old.status_code == 200, old.text
    new_m, old_m = _members(body), _members(old.content)
    assert list(new_m) == list(old_m)
    signals = [n for n in new_m if n.startswith("signals/")]
    assert len(signals) == result["n_signals"] > 0
    for name in new_m:
        if name == "datapackage.json":
            assert _without_created(new_m[name]) == _without_created(old_m[name])
        else:
            assert new_m[name] == old_m[name], name
    conditions = csv.DictReader(io.StringIO(new_m["conditions.csv"].decode()))
    assert {row["subject"] for row in conditions} == set(flt["subject"])

    listed = client.get(f"{API}/study/exports").json()
    mine = next(e for e in listed if e["id"] == export_id)
    assert mine["status"] == "ready" and mine["sha256"] == result["sha256"]
    assert mine["created_by"] == client.principal.username
    assert mine["filter"]["subjects"] == flt["subject"] and mine["filter"]["kind"] == flt["kind"]
    assert mine["expires_at"] > mine["ready_at"] > mine["created_at"]
    with db_session_factory() as db:
        entry = db.scalars(select(AuditEntry).where(
            AuditEntry.action == "study.export_download")).one()
    assert entry.user_id == client.principal.user_id and entry.entity_id == str(export_id)
    assert entry.after["sha256"] == result["sha256"] and entry.after["signals"] is True


def test_progress_counts_signal_files(study, client_as, api_app: FastAPI,
                                      db_session_factory) -> None:
    client = client_as("researcher")
    res = client.post(f"{API}/study/exports", json={"subject": [study["subjects"][0]]})
    assert res.status_code == 202, res.text
    with db_session_factory() as db:
        job = db.get(Job, res.json()["id"])
        db.expunge(job)
    seen: list[tuple[float, str]] = []
    result = run_export_job(db_session_factory, job, lambda f, m="": seen.append((f, m)))
    n = result["n_signals"]
    assert n > 1
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[-1] < 1.0
    written = [m for _, m in seen if m.endswith("signal files written")]
    assert written == [f"{k} of {n} signal files written" for k in range(1, n + 1)]
    assert seen[-1][1].startswith("storing")


def test_a_failing_job_stores_nothing(study, client_as, api_app: FastAPI,
                                      db_session_factory) -> None:
    client = client_as("researcher")
    with db_session_factory.begin() as db:
        rec = db.scalars(select(Recording).where(Recording.n_samples > 0)
                         .order_by(Recording.id.desc())).first()
        db.execute(update(Recording).where(Recording.id == rec.id).values(sha256="0" * 64))
    res = client.post(f"{API}/study/exports", json={"signals": True})
    export_id = res.json()["export_id"]
    api_app.state.job_runner.run()
    state = client.get(f"{API}/jobs/{res.json()['id']}").json()
    assert state["status"] == "failed" and "checksum" in state["error"].lower(), state
    export = client.get(f"{API}/study/exports/{export_id}").json()
    assert export["status"] == "failed" and export["sha256"] is None
    assert export["job"]["error"] == state["error"] and export["download"] is None
    assert _chunks(db_session_factory, export_id) == 0
    res = client.get(f"{API}/study/exports/{export_id}/download")
    assert res.status_code == 409 and res.json()["error"]["code"] == "not_ready"


def test_a_copy_failing_midway_removes_its_chunks(study, client_as, db_session_factory,
                                                   monkeypatch) -> None:
    """Chunks go in over several transactions; an error after some committed removes them."""
    monkeypatch.setattr(export_store, "CHUNK_BYTES", 16)
    monkeypatch.setattr(export_store, "BATCH_CHUNKS", 2)
    client = client_as("researcher")
    export_id = client.post(f"{API}/study/exports", json={"signals": False}).json()["export_id"]

    class Breaks(io.BytesIO):
        def read(self, n: int = -1) -> bytes:
            if self.tell() >= 80:
                raise OSError("disk went away")
            return super().read(n)

    with pytest.raises(OSError):
        export_store.store_file(db_session_factory, export_id, Breaks(b"x" * 200), None)
    assert _chunks(db_session_factory, export_id) == 0
    with db_session_factory() as db:
        assert db.get(StudyExport, export_id).sha256 is None
    stored = export_store.store_file(db_session_factory, export_id, io.BytesIO(b"y" * 40), 0)
    assert stored.n_chunks == 3 and stored.size_bytes == 40
    assert stored.sha256 == hashlib.sha256(b"y" * 40).hexdigest()


def test_json_job_validation_and_expiry(study, client_as, api_app: FastAPI,
                                        db_session_factory) -> None:
    client = client_as("researcher")
    bad = client.post(f"{API}/study/exports", json={"format": "json", "signals": True})
    assert bad.status_code == 422 and bad.json()["error"]["field"] == "signals"
    bad = client.post(f"{API}/study/exports", json={"kind": "walk"})
    assert bad.status_code == 422 and bad.json()["error"]["field"] == "kind"
    res = client.post(f"{API}/study/exports", json={"format": "json", "signals": False})
    export_id = res.json()["export_id"]
    api_app.state.job_runner.run()
    got = client.get(f"{API}/study/exports/{export_id}/download")
    assert got.status_code == 200 and got.headers["content-type"] == "application/json"
    assert got.content == client.get(f"{API}/study/export", params={"format": "json"}).content

    with db_session_factory.begin() as db:
        db.execute(update(StudyExport).where(StudyExport.id == export_id)
                   .values(expires_at=datetime(2026, 1, 1, tzinfo=UTC)))
    res = client.get(f"{API}/study/exports/{export_id}/download")
    assert res.status_code == 410 and res.json()["error"]["code"] == "expired"
    assert export_store.purge(db_session_factory) == 1
    assert _chunks(db_session_factory, export_id) == 0
    assert client.get(f"{API}/study/exports/{export_id}").status_code == 404


def test_get_with_signals_is_limited(study, client_as, monkeypatch) -> None:
    client = client_as("researcher")
    monkeypatch.setattr(study_routes, "GET_SIGNALS_LIMIT", 150)  # samples (1-s files)
    res = client.get(f"{API}/study/export", params={"signals": "true"})
    assert res.status_code == 413, res.text
    assert "POST /api/v1/study/exports" in res.json()["error"]["message"]
    one = client.get(f"{API}/study/export",
                     params={"signals": "true", "subject": "no-such-subject"})
    assert one.status_code == 200  # nothing recorded under that filter: within the limit
    assert client.get(f"{API}/study/export").status_code == 200  # tables only: no limit
