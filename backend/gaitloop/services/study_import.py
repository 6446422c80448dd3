"""Bring a study collected elsewhere into the database from a manifest (docs/study-import.md).

All or nothing, in the caller's transaction:

1. **Check** the manifest (:mod:`.study_manifest`), the raters, the subjects and that every
   named file exists; compute the import's digest (SHA-256 over the manifest and each file).
   An import whose digest was imported before is a no-op.
2. **Write** subjects, sessions, conditions, recordings and ratings through the same services
   the API uses (so the same rules and audit entries), one savepoint per row, collecting every
   problem instead of stopping at the first.

If any problem was found :class:`StudyImportError` lists them all (row and column each) and the
caller's transaction rolls back, so nothing of the study is stored.

Raters are accounts: ``raters`` maps a manifest rater name to an existing account's username;
an unmapped name must be a pseudonymous code (the subject-code rules) and becomes an inactive
rater account of that name (reused by later imports), which nobody can sign in as.
"""

from __future__ import annotations

import hashlib
import secrets
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import PurePosixPath
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.core.settings import SETTING_KEYS
from gaitloop.db.base import utcnow
from gaitloop.db.models import Rating, StudyImport, StudySession, Subject, User
from gaitloop.services.accounts import hash_password
from gaitloop.services.audit import Actor, record
from gaitloop.services.channel_maps import channel_map_by_name
from gaitloop.services.errors import ServiceError
from gaitloop.services.recordings import store_upload
from gaitloop.services.sessions import add_condition, create_session
from gaitloop.services.study_manifest import (
    ManifestRow,
    Problem,
    StudyImportError,
    SubjectFacts,
    read_manifest,
)
from gaitloop.services.study_sources import StudySource
from gaitloop.services.subjects import check_code, create_subject

__all__ = ["ImportSummary", "StudyImportError", "import_study"]

Progress = Callable[[float, str], None]
_IMPORTED_RATER = "Imported rater"
_RATER_ROLES = ("therapist", "clinician")


@dataclass
class ImportSummary:
    """What an import did (or, with ``unchanged``, that it had been done before)."""

    digest: str
    unchanged: bool = False
    previous_import: int | None = None
    subjects_created: int = 0
    subjects_reused: int = 0
    sessions: int = 0
    conditions: int = 0
    recordings: int = 0
    ratings: int = 0
    raters: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def import_study(
    db: Session,
    actor: Actor,
    source: StudySource,
    *,
    raters: Mapping[str, str] | None = None,
    progress: Progress | None = None,
    record_as: StudyImport | None = None,
) -> ImportSummary:
    """Import ``source`` into ``db`` (see the module docstring).

    Args:
        raters: manifest rater name → username of an existing account.
        progress: called with (fraction 0..1, message) as rows are written.
        record_as: the :class:`StudyImport` row to complete (the UI's upload); without it a new
            row is added.

    Raises:
        StudyImportError listing every problem (the caller rolls back).
    """
    t0 = time.perf_counter()
    report = progress or (lambda _f, _m: None)
    report(0.0, "checking the manifest")
    try:
        text = source.manifest.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StudyImportError(source.name, [Problem(
            f"not UTF-8 text (byte {exc.start})")]) from None
    rows, subjects, problems = read_manifest(text)
    files, digest = _read_files(source, rows, problems)
    rater_ids = _raters(db, rows, dict(raters or {}), problems)
    _check_subjects(db, subjects, problems)
    if problems:
        raise StudyImportError(source.name, problems)
    previous = db.scalar(select(StudyImport).where(StudyImport.digest == digest))
    if previous is not None:
        summary = ImportSummary(digest, unchanged=True, previous_import=previous.id,
                                seconds=round(time.perf_counter() - t0, 3))
        _finish_record(db, actor, source, record_as, "unchanged", None, summary)
        report(1.0, "already imported")
        return summary
    summary = ImportSummary(digest, notes=list(source.notes))
    summary.raters = {name: username for name, (_, username) in rater_ids.items()}
    _write(db, actor, source, rows, subjects, files, rater_ids, summary, problems, report)
    if problems:
        raise StudyImportError(source.name, problems)
    summary.seconds = round(time.perf_counter() - t0, 3)
    _finish_record(db, actor, source, record_as, "imported", digest, summary)
    report(1.0, "imported")
    return summary


def _read_files(source: StudySource, rows: list[ManifestRow],
                problems: list[Problem]) -> tuple[dict[str, bytes], str]:
    h = hashlib.sha256(source.manifest)
    files: dict[str, bytes] = {}
    for row in rows:
        if row.recording in files:
            problems.append(Problem(f"{row.recording!r} is named by an earlier row too; one "
                                    "recording belongs to one condition", row.row, "recording"))
            continue
        suffix = PurePosixPath(row.recording).suffix.lower()
        if suffix not in (".csv", ".json"):
            problems.append(Problem(f"{row.recording!r}: a recording is a .csv or .json file",
                                    row.row, "recording"))
            continue
        data = source.read(row.recording)
        if data is None:
            problems.append(Problem(f"no file {row.recording!r} next to the manifest", row.row,
                                    "recording"))
            continue
        files[row.recording] = data
        h.update(row.recording.encode())
        h.update(hashlib.sha256(data).digest())
    return files, h.hexdigest()


def _raters(db: Session, rows: list[ManifestRow], mapping: dict[str, str],
            problems: list[Problem]) -> dict[str, tuple[int | None, str]]:
    """Manifest rater name → (account id or None if it is to be created, username)."""
    names = sorted({r for row in rows for r in row.ratings})
    out: dict[str, tuple[int | None, str]] = {}
    for name in sorted(set(mapping) - set(names)):
        problems.append(Problem(f"rater {name!r} is mapped but rates nothing in the manifest",
                                None, f"rating.{name}"))
    for name in names:
        column = f"rating.{name}.HS"
        if name in mapping:
            user = db.scalar(select(User).where(User.username == mapping[name]))
            if user is None:
                problems.append(Problem(f"rater {name!r} is mapped to {mapping[name]!r}, which "
                                        "is no account", 1, column))
            elif user.role not in _RATER_ROLES:
                problems.append(Problem(f"rater {name!r} is mapped to {user.username!r}, a "
                                        f"{user.role}; ratings belong to therapists or "
                                        "clinicians", 1, column))
            else:
                out[name] = (user.id, user.username)
            continue
        try:
            code = check_code(name)
        except ServiceError as exc:
            problems.append(Problem(f"rater {name!r} is not a pseudonymous code ({exc}); map it "
                                    "to an account instead", 1, column))
            continue
        user = db.scalar(select(User).where(User.username == code))
        if user is not None and (user.active or not user.display_name.startswith(_IMPORTED_RATER)):
            problems.append(Problem(f"rater {name!r} is also the username of an account; map it "
                                    f"explicitly ({name}=USERNAME) if that person rated", 1,
                                    column))
            continue
        out[name] = (user.id if user is not None else None, code)
    return out


def _check_subjects(db: Session, subjects: dict[str, SubjectFacts],
                    problems: list[Problem]) -> None:
    for code, facts in subjects.items():
        try:
            check_code(code)
        except ServiceError as exc:
            problems.append(Problem(str(exc), facts.row, "subject"))
            continue
        if facts.ipg and len(facts.ipg) != len(SETTING_KEYS):
            missing = [k for k in SETTING_KEYS if k not in facts.ipg]
            problems.append(Problem(f"the IPG of {code!r} needs all seven settings",
                                    facts.row, f"ipg.{missing[0]}"))
        stored = db.scalar(select(Subject).where(Subject.code == code))
        if stored is None:
            for col in ("height_cm", "weight_kg", "age_years"):
                if col not in facts.body:
                    problems.append(Problem(f"subject {code!r} is new, so its {col} is needed",
                                            facts.row, col))
            continue
        for col, value in facts.body.items():
            if getattr(stored, col) != value:
                problems.append(Problem(
                    f"subject {code!r} exists with {col} {getattr(stored, col)!r}, not "
                    f"{value!r}", facts.row, col))


def _write(db: Session, actor: Actor, source: StudySource, rows: list[ManifestRow],
           subjects: dict[str, SubjectFacts], files: dict[str, bytes],
           rater_ids: dict[str, tuple[int | None, str]], summary: ImportSummary,
           problems: list[Problem], report: Progress) -> None:
    subject_ids: dict[str, int] = {}
    for code, facts in subjects.items():
        stored = db.scalar(select(Subject).where(Subject.code == code))
        if stored is not None:
            subject_ids[code] = stored.id
            summary.subjects_reused += 1
            continue
        try:
            with db.begin_nested():
                created = create_subject(db, actor, {
                    "code": code, **facts.body,
                    "physiological_settings": dict(facts.ipg) if facts.ipg else None})
        except ServiceError as exc:
            problems.append(Problem(str(exc), facts.row, _column(exc.field)))
            continue
        subject_ids[code] = created.id
        summary.subjects_created += 1
    ids = {name: _rater_account(db, uid, code) for name, (uid, code) in rater_ids.items()}
    sessions: dict[tuple[str, str], StudySession] = {}
    maps: dict[str, dict[str, str]] = {}
    ordered = sorted(rows, key=lambda r: (r.subject, r.session, r.order))
    for i, row in enumerate(ordered):
        report(0.05 + 0.9 * i / len(ordered), f"condition {i + 1} of {len(ordered)}")
        if row.subject not in subject_ids:
            continue
        key = (row.subject, row.session)
        if key not in sessions:
            subject = db.get(Subject, subject_ids[row.subject])
            assert subject is not None
            session = create_session(db, actor, subject, kind="data_collection",
                                     hardware_notes=f"Imported from {source.name}, session "
                                                    f"{row.session}")
            session.source = "import"
            sessions[key] = session
            summary.sessions += 1
        try:
            with db.begin_nested():
                _write_row(db, actor, sessions[key], row, files[row.recording], ids, maps)
        except ServiceError as exc:
            column = "recording" if exc.field in (None, "condition_id") or not exc.field.startswith(
                "settings") else _column(exc.field)
            problems.append(Problem(str(exc), row.row, column))
            continue
        summary.conditions += 1
        summary.recordings += 1
        summary.ratings += sum(len(r) for r in row.ratings.values())
    now = utcnow()
    for session in sessions.values():
        session.status, session.ended_at = "finished", now
    db.flush()


def _write_row(db: Session, actor: Actor, session: StudySession, row: ManifestRow, raw: bytes,
               raters: dict[str, int], maps: dict[str, dict[str, str]]) -> None:
    cond = add_condition(db, actor, session, row.settings, row.label)
    mapping = None
    if row.channel_map:
        if row.channel_map not in maps:
            maps[row.channel_map] = channel_map_by_name(db, row.channel_map)
        mapping = maps[row.channel_map]
    fmt = PurePosixPath(row.recording).suffix.lower().lstrip(".")
    extra: dict[str, Any] = {} if row.transient_s is None else {"transient_s": row.transient_s}
    store_upload(db, actor, cond, raw, fmt, row.sample_rate, channel_map=mapping,
                 filename=row.recording, **extra)
    for name, phases in row.ratings.items():
        for phase, value in phases.items():
            db.add(Rating(condition_id=cond.id, rater_id=raters[name], phase=phase, value=value))
    db.flush()


def _rater_account(db: Session, user_id: int | None, code: str) -> int:
    if user_id is not None:
        return user_id
    user = User(username=code, role="therapist", active=False,
                display_name=f"{_IMPORTED_RATER} {code}",
                password_hash=hash_password(secrets.token_urlsafe(24)))
    db.add(user)
    db.flush()
    return user.id


def _column(field_name: str | None) -> str | None:
    """A service's field (``settings.bws``, ``physiological_settings.knee_rom``) as the
    manifest column that holds it."""
    if not field_name:
        return None
    head, _, key = field_name.partition(".")
    if head == "physiological_settings" and key:
        return f"ipg.{key}"
    return key or head


def _finish_record(db: Session, actor: Actor, source: StudySource, row: StudyImport | None,
                   status: str, digest: str | None, summary: ImportSummary) -> None:
    if row is None:
        row = StudyImport(filename=source.name[:255], created_by_id=actor.user_id)
        db.add(row)
    row.status, row.digest, row.summary, row.problems = status, digest, summary.to_json(), None
    row.upload, row.finished_at = None, utcnow()
    db.flush()
    record(db, actor, "study.import_manifest", "study_import", row.id,
           after={"source": source.name, "status": status, **summary.to_json()})
