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

from gaitloop.accounts.users import hash_password
from gaitloop.core.settings import FIXED_DEFAULTS, SETTING_KEYS, SettingsError, validate
from gaitloop.db.base import utcnow
from gaitloop.db.models import Rating, StudyImport, StudySession, Subject, User
from gaitloop.errors import DomainError
from gaitloop.runtime.audit import Actor, record
from gaitloop.study.channel_maps import channel_map_by_name
from gaitloop.study.import_sources import StudySource
from gaitloop.study.manifest import (
    ManifestRow,
    Problem,
    StudyImportError,
    SubjectFacts,
    read_manifest,
)
from gaitloop.study.recordings import PreparedUpload, prepare_upload, store_prepared
from gaitloop.study.sessions import add_condition, create_session
from gaitloop.study.subjects import bounds_of, check_code, create_subject

__all__ = ["ImportPlan", "ImportSummary", "StudyImportError", "check_import", "import_study",
           "write_import"]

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
    write_seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class ImportPlan:
    """What :func:`check_import` found and prepared: everything :func:`write_import` needs."""

    source: StudySource
    digest: str
    rows: list[ManifestRow]
    subjects: dict[str, SubjectFacts]
    raters: dict[str, tuple[int | None, str]]
    prepared: dict[int, PreparedUpload]
    previous_import: int | None
    started: float


def import_study(
    db: Session,
    actor: Actor,
    source: StudySource,
    *,
    raters: Mapping[str, str] | None = None,
    progress: Progress | None = None,
    record_as: StudyImport | None = None,
) -> ImportSummary:
    """:func:`check_import` then :func:`write_import` in one session (see the module
    docstring)."""
    plan = check_import(db, source, raters=raters, progress=progress)
    return write_import(db, actor, plan, record_as=record_as, progress=progress)


def check_import(
    db: Session,
    source: StudySource,
    *,
    raters: Mapping[str, str] | None = None,
    progress: Progress | None = None,
) -> ImportPlan:
    """Pass 1: read and check everything, parse every recording; writes nothing.

    Args:
        raters: manifest rater name → username of an existing account.
        progress: called with (fraction 0..0.9, message) per recording checked.

    Raises:
        StudyImportError listing every problem found.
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
    bounds = _check_subjects(db, subjects, problems)
    previous = db.scalar(select(StudyImport.id).where(StudyImport.digest == digest))
    prepared: dict[int, PreparedUpload] = {}
    if previous is None:
        maps: dict[str, dict[str, str]] = {}
        for i, row in enumerate(rows):
            report(0.9 * i / max(1, len(rows)), f"checking recording {i + 1} of {len(rows)}")
            _check_settings(row, bounds.get(row.subject, {}), problems)
            if row.recording in files:
                got = _prepare(db, row, files[row.recording], maps, problems)
                if got is not None:
                    prepared[row.row] = got
    if problems:
        raise StudyImportError(source.name, problems)
    return ImportPlan(source, digest, rows, subjects, rater_ids, prepared, previous, t0)


def write_import(
    db: Session,
    actor: Actor,
    plan: ImportPlan,
    *,
    record_as: StudyImport | None = None,
    progress: Progress | None = None,
) -> ImportSummary:
    """Pass 2: write a checked plan through the services, one savepoint per row.

    ``progress`` is called once, before the first write (a job's progress rows cannot be written
    while SQLite's write lock is held).

    Raises:
        StudyImportError listing every problem the services found (the caller rolls back).
    """
    report = progress or (lambda _f, _m: None)
    source = plan.source
    if plan.previous_import is not None:
        summary = ImportSummary(plan.digest, unchanged=True, previous_import=plan.previous_import,
                                seconds=round(time.perf_counter() - plan.started, 3))
        report(1.0, "already imported")
        _finish_record(db, actor, source, record_as, "unchanged", None, summary)
        return summary
    report(0.9, f"writing {len(plan.rows)} conditions")
    t_write = time.perf_counter()
    summary = ImportSummary(plan.digest, notes=list(source.notes))
    summary.raters = {name: username for name, (_, username) in plan.raters.items()}
    problems: list[Problem] = []
    _write(db, actor, plan, summary, problems)
    if problems:
        raise StudyImportError(source.name, problems)
    summary.seconds = round(time.perf_counter() - plan.started, 3)
    summary.write_seconds = round(time.perf_counter() - t_write, 3)
    _finish_record(db, actor, source, record_as, "imported", plan.digest, summary)
    return summary


def _check_settings(row: ManifestRow, bounds: dict[str, tuple[float, float]],
                    problems: list[Problem]) -> None:
    try:
        validate({**FIXED_DEFAULTS, **row.settings}, bounds)
    except SettingsError as exc:
        problems.append(Problem(str(exc), row.row, exc.field))


def _prepare(db: Session, row: ManifestRow, raw: bytes, maps: dict[str, dict[str, str]],
             problems: list[Problem]) -> PreparedUpload | None:
    try:
        mapping = None
        if row.channel_map:
            if row.channel_map not in maps:
                maps[row.channel_map] = channel_map_by_name(db, row.channel_map)
            mapping = maps[row.channel_map]
        fmt = PurePosixPath(row.recording).suffix.lower().lstrip(".")
        extra: dict[str, Any] = {} if row.transient_s is None else {"transient_s": row.transient_s}
        return prepare_upload(raw, fmt, row.sample_rate, channel_map=mapping,
                              filename=row.recording, **extra)
    except DomainError as exc:
        column = "channel_map" if exc.field == "channel_map_name" else (
            "transient_s" if exc.field == "transient_s" else "recording")
        problems.append(Problem(str(exc), row.row, column))
        return None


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
        except DomainError as exc:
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
                    problems: list[Problem]) -> dict[str, dict[str, tuple[float, float]]]:
    """Check the manifest's subjects; returns the safety bounds of those already stored."""
    bounds: dict[str, dict[str, tuple[float, float]]] = {}
    for code, facts in subjects.items():
        try:
            check_code(code)
        except DomainError as exc:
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
        bounds[code] = bounds_of(stored)
        for col, value in facts.body.items():
            if getattr(stored, col) != value:
                problems.append(Problem(
                    f"subject {code!r} exists with {col} {getattr(stored, col)!r}, not "
                    f"{value!r}", facts.row, col))
    return bounds


def _write(db: Session, actor: Actor, plan: ImportPlan, summary: ImportSummary,
           problems: list[Problem]) -> None:
    subject_ids: dict[str, int] = {}
    for code, facts in plan.subjects.items():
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
        except DomainError as exc:
            problems.append(Problem(str(exc), facts.row, _column(exc.field)))
            continue
        subject_ids[code] = created.id
        summary.subjects_created += 1
    ids = {name: _rater_account(db, uid, code) for name, (uid, code) in plan.raters.items()}
    sessions: dict[tuple[str, str], StudySession] = {}
    for row in sorted(plan.rows, key=lambda r: (r.subject, r.session, r.order)):
        if row.subject not in subject_ids:
            continue
        key = (row.subject, row.session)
        if key not in sessions:
            subject = db.get(Subject, subject_ids[row.subject])
            assert subject is not None
            session = create_session(db, actor, subject, kind="data_collection",
                                     hardware_notes=f"Imported from {plan.source.name}, session "
                                                    f"{row.session}")
            session.source = "import"
            sessions[key] = session
            summary.sessions += 1
        try:
            with db.begin_nested():
                cond = add_condition(db, actor, sessions[key], row.settings, row.label)
                store_prepared(db, actor, cond, plan.prepared[row.row])
                for name, phases in row.ratings.items():
                    for phase, value in phases.items():
                        db.add(Rating(condition_id=cond.id, rater_id=ids[name], phase=phase,
                                      value=value))
                db.flush()
        except DomainError as exc:
            column = _column(exc.field) if (exc.field or "").startswith("settings") else "recording"
            problems.append(Problem(str(exc), row.row, column))
            continue
        summary.conditions += 1
        summary.recordings += 1
        summary.ratings += sum(len(r) for r in row.ratings.values())
    now = utcnow()
    for session in sessions.values():
        session.status, session.ended_at = "finished", now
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
