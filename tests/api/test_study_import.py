"""Study import from a manifest: all or nothing, every problem with its row and column, idempotent,
continuous BWS and foreign recordings accepted; the command line and the researcher's API job."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy import func, select
from typer.testing import CliRunner

from gaitloop.db.models import (
    Condition,
    Rating,
    Recording,
    StudyImport,
    StudySession,
    Subject,
    User,
)
from gaitloop.runtime.audit import NamedActor
from gaitloop.study.import_sources import source_from_path
from gaitloop.study.manifest_import import StudyImportError, import_study
from tests.api.conftest import API
from tests.api.study_manifest_helpers import (
    SETTINGS,
    ratings,
    si_recording,
    two_subject_study,
    write_study,
    zip_folder,
)
from tests.api.test_study import DeferredRunner

ACTOR = NamedActor("test-import")


def _counts(db) -> dict[str, int]:  # type: ignore[no-untyped-def]
    return {m.__tablename__: db.scalar(select(func.count()).select_from(m))
            for m in (Subject, StudySession, Condition, Recording, Rating, StudyImport)}


def test_a_manifest_imports_everything_and_again_changes_nothing(db_session_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    manifest = two_subject_study(tmp_path / "study")
    with db_session_factory.begin() as db:
        before = _counts(db)
        summary = import_study(db, ACTOR, source_from_path(manifest))
    assert (summary.subjects_created, summary.sessions, summary.conditions, summary.recordings,
            summary.ratings) == (2, 3, 5, 5, 36)
    assert summary.raters == {"T1": "T1", "T2": "T2"} and not summary.unchanged
    with db_session_factory() as db:
        after = _counts(db)
        assert {k: after[k] - before[k] for k in after} == {
            "subjects": 2, "sessions": 3, "conditions": 5, "recordings": 5, "ratings": 36,
            "study_imports": 1}
        ext01 = db.scalar(select(Subject).where(Subject.code == "EXT-01"))
        assert ext01.physiological_settings["bws"] == 27.3 and ext01.weight_kg == 68.5
        conds = db.scalars(select(Condition).join(StudySession)
                           .where(StudySession.subject_id == ext01.id)
                           .order_by(Condition.id)).all()
        assert [c.settings["bws"] for c in conds] == [27.3, 21.0, 27.0]
        assert all(c.settings["guidance_force"] == 100.0 for c in conds)
        recs = {r.condition_id: r for r in db.scalars(select(Recording).where(
            Recording.condition_id.in_([c.id for c in conds])))}
        assert [recs[c.id].features["skip_s"] for c in conds] == [2.0, 0.0, 2.0]
        # the degrees file was converted: its hip angles are radians like the SI file's
        assert recs[conds[1].id].channels == recs[conds[0].id].channels
        sessions = db.scalars(select(StudySession).where(StudySession.subject_id == ext01.id)).all()
        assert {s.status for s in sessions} == {"finished"} and {s.source for s in sessions} == {"import"}
        raters = db.scalars(select(User).where(User.username.in_(["T1", "T2"]))).all()
        assert len(raters) == 2 and not any(u.active for u in raters)
    with db_session_factory.begin() as db:
        again = import_study(db, ACTOR, source_from_path(manifest))
    assert again.unchanged and again.previous_import is not None
    with db_session_factory() as db:
        assert _counts(db) == {**after, "study_imports": after["study_imports"] + 1}


def test_every_problem_is_listed_with_row_and_column_and_nothing_is_stored(db_session_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rows = [
        {"subject": "BAD-01", "session": "v1", **SETTINGS, "bws": 27.35,
         "recording": "a.csv", "height_cm": 170, "weight_kg": 70, "age_years": 40,
         **ratings("T1", (3, 3, 4, 3))},
        {"subject": "BAD-01", "session": "v1", **SETTINGS, "bws": 20, "recording": "missing.csv",
         **ratings("T1", (3, 3, 3, 3))},
        {"subject": "BAD-02", "session": "v1", **SETTINGS, "bws": 20, "recording": "b.csv",
         **ratings("T1", (2, 2, 2, 2))},
        {"subject": "BAD-01", "session": "v1", **SETTINGS, "knee_rom": 58, "bws": 20,
         "recording": "c.csv", **ratings("T1", (2, 2, 2, 2))},
    ]
    files = {"a.csv": si_recording(2000), "b.csv": si_recording(2000),
             "c.csv": "time,gait_index\n0,1\n"}
    manifest = write_study(tmp_path / "bad", rows, files)
    with db_session_factory() as db:
        before = _counts(db)
    with pytest.raises(StudyImportError) as err, db_session_factory.begin() as db:
        import_study(db, ACTOR, source_from_path(manifest))
    found = {(p.row, p.column) for p in err.value.problems}
    assert {(2, "rating.T1.TO"), (3, "recording"), (4, "height_cm")} <= found
    messages = " | ".join(p.text("manifest.csv") for p in err.value.problems)
    assert "manifest.csv, row 2, column rating.T1.TO: '4': a rating is 1, 2 or 3" in messages
    assert "no file 'missing.csv'" in messages
    with db_session_factory() as db:
        assert _counts(db) == before


def test_write_pass_problems_are_all_reported_too(db_session_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Rules that the services check (device values, recordings) are collected row by row."""
    body = {"height_cm": 170, "weight_kg": 70, "age_years": 40}
    rows = [
        {"subject": "W-01", "session": "v1", **SETTINGS, "bws": 27.35, "recording": "a.csv",
         **body},
        {"subject": "W-01", "session": "v1", **SETTINGS, "knee_rom": 58, "bws": 20,
         "recording": "b.csv"},
        {"subject": "W-01", "session": "v1", **SETTINGS, "bws": 20, "recording": "c.csv"},
        {"subject": "W-01", "session": "v1", **SETTINGS, "bws": 25, "recording": "d.csv"},
    ]
    files = {"a.csv": si_recording(2000), "b.csv": si_recording(2000),
             "c.csv": "time,gait_index\n0,1\n0.01,2\n", "d.csv": si_recording(2000)}
    manifest = write_study(tmp_path / "w", rows, files)
    with db_session_factory() as db:
        before = _counts(db)
    with pytest.raises(StudyImportError) as err, db_session_factory.begin() as db:
        import_study(db, ACTOR, source_from_path(manifest))
    by_row = {p.row: p for p in err.value.problems}
    assert set(by_row) == {2, 3, 4}
    assert by_row[2].column == "bws" and "0.1 kg resolution" in by_row[2].message
    assert by_row[3].column == "knee_rom"
    assert by_row[4].column == "recording" and by_row[4].message.startswith("c.csv")
    with db_session_factory() as db:
        assert _counts(db) == before


def test_raters_map_to_accounts_or_must_be_codes(db_session_factory, make_user, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    username, _ = make_user("therapist")
    rows = [{"subject": "R-01", "session": "v1", **SETTINGS, "bws": 20, "recording": "a.csv",
             "height_cm": 170, "weight_kg": 70, "age_years": 40,
             **ratings("Anna Muster", (3, 3, 3, 3)), **ratings("T9", (2, 2, 2, 2))}]
    manifest = write_study(tmp_path / "r", rows, {"a.csv": si_recording(2000)})
    with pytest.raises(StudyImportError) as err, db_session_factory.begin() as db:
        import_study(db, ACTOR, source_from_path(manifest))
    assert [p.column for p in err.value.problems] == ["rating.Anna Muster.HS"]
    with db_session_factory.begin() as db:
        summary = import_study(db, ACTOR, source_from_path(manifest),
                               raters={"Anna Muster": username})
    assert summary.raters == {"Anna Muster": username, "T9": "T9"}


def test_cli_imports_a_manifest_and_reports_problems(blank_database_url: str, tmp_path: Path) -> None:
    from gaitloop.cli import app
    from gaitloop.db import migrate

    migrate.upgrade(blank_database_url)
    manifest = two_subject_study(tmp_path / "study")
    runner = CliRunner()
    args = ["import", "study", "--manifest", str(manifest), "--database", blank_database_url]
    first = runner.invoke(app, [*args, "--json"])
    assert first.exit_code == 0, first.output
    out = json.loads(first.output.strip().splitlines()[-1])
    assert out["imported"] and out["conditions"] == 5
    second = runner.invoke(app, args)
    assert second.exit_code == 0 and "already imported" in second.output
    (tmp_path / "study" / "rec" / "ext02_2.csv").unlink()
    (tmp_path / "study" / "rec" / "ext02_2.csv").write_text("time\n")
    third = runner.invoke(app, args)
    assert third.exit_code == 1
    assert "manifest.csv, row 6, column recording: rec/ext02_2.csv" in third.output


@pytest.fixture
def runner(api_app, db_session_factory):  # type: ignore[no-untyped-def]
    api_app.state.job_runner = DeferredRunner(db_session_factory)
    return api_app.state.job_runner


def test_researcher_uploads_a_zip_and_follows_the_job(client_as, runner, db_session_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    researcher = client_as("researcher")
    data = zip_folder(two_subject_study(tmp_path / "study").parent)
    assert client_as("therapist").post(f"{API}/study/imports", content=data, headers={
        "Content-Type": "application/zip"}).status_code == 403
    res = researcher.post(f"{API}/study/imports", content=data, params={"filename": "ext.zip"},
                          headers={"Content-Type": "application/zip"})
    assert res.status_code == 202, res.text
    import_id = res.json()["id"]
    assert res.json()["status"] == "queued"
    runner.run()
    state = _state(researcher, import_id)
    assert state["status"] == "imported", state
    assert state["summary"]["conditions"] == 5 and state["job"]["progress"] == 1.0
    again = researcher.post(f"{API}/study/imports", content=data,
                            headers={"Content-Type": "application/zip"})
    runner.run()
    assert _state(researcher, again.json()["id"])["status"] == "unchanged"
    listed = researcher.get(f"{API}/study/imports").json()
    assert [i["id"] for i in listed][:2] == [again.json()["id"], import_id]
    with db_session_factory() as db:
        assert db.get(StudyImport, import_id).upload is None


def test_a_refused_upload_lists_its_problems(client_as, runner, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    researcher = client_as("researcher")
    rows = [{"subject": "Z-01", "session": "v1", **SETTINGS, "bws": 85.5, "recording": "a.csv",
             "height_cm": 170, "weight_kg": 70, "age_years": 40}]
    folder = write_study(tmp_path / "z", rows, {"a.csv": si_recording(2000)}).parent
    res = researcher.post(f"{API}/study/imports", content=zip_folder(folder),
                          headers={"Content-Type": "application/zip"})
    runner.run()
    state = _state(researcher, res.json()["id"])
    assert state["status"] == "refused"
    assert state["problems"] == [{"row": 2, "column": "bws", "message": state["problems"][0]["message"]}]
    assert "outside the device range 0–85" in state["problems"][0]["message"]
    bad = researcher.post(f"{API}/study/imports", content=b"not a zip",
                          headers={"Content-Type": "application/zip"})
    runner.run()
    assert _state(researcher, bad.json()["id"])["status"] == "refused"


def _state(client, import_id: int) -> dict:  # type: ignore[no-untyped-def]
    res = client.get(f"{API}/study/imports/{import_id}")
    assert res.status_code == 200, res.text
    return res.json()


def test_a_gaitloop_data_package_is_a_valid_manifest(tmp_path: Path) -> None:
    """Import a manifest, export the study with signals, import that package with
    ``import study`` into an empty database: the same conditions, features and ratings."""
    from gaitloop.cli import app
    from gaitloop.db import migrate
    from gaitloop.db.engine import make_engine, make_session_factory

    runner_ = CliRunner()

    def cli(*args: str) -> dict:
        res = runner_.invoke(app, [*args, "--json"])
        assert res.exit_code == 0, res.output
        return json.loads(res.output.strip().splitlines()[-1])

    def collected(url: str) -> tuple[list[tuple], list[tuple]]:
        engine = make_engine(url)
        with make_session_factory(engine)() as db:
            rows = db.execute(
                select(Condition.index, Condition.settings, Recording.features, Recording.sha256)
                .join(Recording, Recording.condition_id == Condition.id)
                .order_by(Recording.sha256)).all()
            marks = sorted(db.execute(select(Rating.phase, Rating.value)).all())
        engine.dispose()
        return [tuple(r) for r in rows], [tuple(m) for m in marks]

    urls = []
    for name in ("source", "target"):
        urls.append(f"sqlite:///{tmp_path / f'{name}.db'}")
        migrate.upgrade(urls[-1])
    source_url, target_url = urls
    cli("import", "study", "--manifest", str(two_subject_study(tmp_path / "study")),
        "--database", source_url)
    pkg = tmp_path / "package.zip"
    cli("export", "--out", str(pkg), "--signals", "--database", source_url)
    out = cli("import", "study", "--manifest", str(pkg), "--database", target_url)
    assert out["imported"] and out["conditions"] == 5 and out["ratings"] == 36
    (src_rows, src_marks), (got_rows, got_marks) = collected(source_url), collected(target_url)
    assert got_marks == src_marks and len(got_rows) == len(src_rows) == 5
    for a, b in zip(src_rows, got_rows, strict=True):
        assert a[3] == b[3] and a[1] == b[1] and a[0] == b[0]  # same signals and settings
        assert b[2]["skip_s"] == a[2]["skip_s"]
        for phase, feats in a[2]["mean"].items():
            assert b[2]["mean"][phase] == pytest.approx(feats, rel=1e-6)
    assert cli("import", "study", "--manifest", str(pkg), "--database", target_url)["unchanged"]


def test_an_import_whose_job_fails_is_failed_and_drops_its_upload(client_as, runner, db_session_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """The job's failure clean-up (also run when its worker dies) marks the import failed."""
    researcher = client_as("researcher")
    data = zip_folder(two_subject_study(tmp_path / "study").parent)
    res = researcher.post(f"{API}/study/imports", content=data,
                          headers={"Content-Type": "application/zip"})
    with db_session_factory.begin() as db:  # the stored upload vanished: the job cannot run
        db.get(StudyImport, res.json()["id"]).upload = None
    runner.run()
    state = _state(researcher, res.json()["id"])
    assert state["status"] == "failed" and state["job"]["status"] == "failed"
    assert "no stored upload" in state["job"]["error"]
