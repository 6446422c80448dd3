"""Subjects: pseudonymous codes, anthropometrics, per-setting safety bounds and the IPG.

A subject code is a pseudonym such as ``S-07`` or ``LKM-2024-003``: upper-case letters, digits and
hyphens, starting with a letter or digit, 2–32 characters, with at least one digit. Codes that
look like a direct identifier are refused: a run of five or more letters (a name, e.g.
``MUELLER-1``) or a calendar date (``19850412``, ``12041985``, ``1985-04-12``, ``12-04-1985``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from datetime import date
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.core.settings import SETTING_KEYS, SettingsError, setting, validate
from gaitloop.db.models import Subject
from gaitloop.errors import DomainError
from gaitloop.runtime.audit import Actor, record

__all__ = [
    "CODE_PATTERN",
    "SubjectError",
    "bounds_of",
    "check_bounds",
    "check_code",
    "create_subject",
    "list_subjects",
    "parse_bounds",
    "subject_snapshot",
    "update_subject",
]

CODE_PATTERN = re.compile(r"^[A-Z0-9][A-Z0-9\-]{1,31}$")
#: The same rule for a browser's ``<input pattern>`` (matched whole, before upper-casing; valid
#: under the ``v`` flag that current browsers use, where a bare ``-`` in a class is an error).
CODE_INPUT_PATTERN = r"[A-Za-z0-9][A-Za-z0-9\-]{1,31}"
CODE_RULE = ("2–32 characters: letters A–Z, digits and '-', starting with a letter or digit, "
             "with at least one digit (a pseudonym such as S-07)")
_LETTER_RUN = re.compile(r"[A-Z]{5,}")
_DIGITS8 = re.compile(r"(?<!\d)\d{8}(?!\d)")
_DASHED = re.compile(r"(?<!\d)(\d{1,4})-(\d{1,2})-(\d{1,4})(?!\d)")


class SubjectError(DomainError):
    """Bad subject data, naming the field."""


def _is_date(y: int, m: int, d: int) -> bool:
    if not 1900 <= y <= 2100:
        return False
    try:
        date(y, m, d)
    except ValueError:
        return False
    return True


def _looks_like_date(code: str) -> bool:
    for run in _DIGITS8.findall(code):
        a, b = (int(run[:4]), int(run[4:6]), int(run[6:])), (int(run[4:]), int(run[2:4]), int(run[:2]))
        if _is_date(*a) or _is_date(*b):
            return True
    for first, mid, last in _DASHED.findall(code):
        if len(first) == 4 and _is_date(int(first), int(mid), int(last)):
            return True
        if len(last) == 4 and _is_date(int(last), int(mid), int(first)):
            return True
    return False


def check_code(code: str) -> str:
    """The code, upper-cased and stripped, or SubjectError explaining the rule it breaks."""
    code = code.strip().upper()
    if not CODE_PATTERN.match(code):
        raise SubjectError("invalid", f"code must be {CODE_RULE}", "code")
    if not any(ch.isdigit() for ch in code):
        raise SubjectError("invalid",
                           "code must contain a digit (a pseudonym such as S-07, not a name)",
                           "code")
    if _LETTER_RUN.search(code):
        raise SubjectError("invalid",
                           "code looks like a name (5 or more letters in a row); use a pseudonym",
                           "code")
    if _looks_like_date(code):
        raise SubjectError("invalid", "code looks like a date (of birth?); use a pseudonym", "code")
    return code


def check_bounds(bounds: Mapping[str, Any]) -> dict[str, list[float]]:
    """Safety bounds ``{key: [lo, hi]}`` for adapted settings, inside the device range."""
    out: dict[str, list[float]] = {}
    for key, pair in bounds.items():
        field = f"safety_bounds.{key}"
        if key not in SETTING_KEYS:
            raise SubjectError(
                "invalid",
                f"{key!r} is not an adapted setting; bounds apply to {', '.join(SETTING_KEYS)}",
                field)
        try:
            lo, hi = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise SubjectError("invalid", f"{key}: bounds must be [lo, hi] numbers",
                               field) from None
        spec = setting(key)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise SubjectError("invalid", f"{key}: bounds must be finite numbers", field)
        if lo > hi:
            raise SubjectError("invalid", f"{key}: lower bound {lo:g} is above upper bound {hi:g}",
                               field)
        if lo < spec.lo - 1e-9 or hi > spec.hi + 1e-9:
            raise SubjectError("invalid",
                               f"{key}: bounds {lo:g}–{hi:g} {spec.unit} leave the device range "
                               f"{spec.lo:g}–{spec.hi:g}", field)
        out[key] = [lo, hi]
    return out


def parse_bounds(stored: Mapping[str, Any] | None) -> dict[str, tuple[float, float]]:
    """Stored safety bounds (``{key: [lo, hi]}``, or ``{key: {lo, hi}}``) as ``{key: (lo, hi)}``
    for ``core.settings.validate`` and the strategies."""
    out: dict[str, tuple[float, float]] = {}
    for key, b in (stored or {}).items():
        out[key] = (float(b["lo"]), float(b["hi"])) if isinstance(b, dict) else (float(b[0]),
                                                                                 float(b[1]))
    return out


def bounds_of(subject: Subject) -> dict[str, tuple[float, float]]:
    """A subject's safety bounds as ``{key: (lo, hi)}`` (see :func:`parse_bounds`)."""
    return parse_bounds(subject.safety_bounds)


def check_ipg(values: Mapping[str, Any], bounds: Mapping[str, tuple[float, float]]) -> dict[str, float]:
    """The seven IPG settings validated against range, grid and the subject's bounds."""
    unknown = [k for k in values if k not in SETTING_KEYS]
    if unknown:
        raise SubjectError("invalid", f"{unknown[0]!r} is not an adapted setting",
                           f"physiological_settings.{unknown[0]}")
    try:
        return validate(values, bounds)
    except SettingsError as exc:
        raise SubjectError("invalid", str(exc), f"physiological_settings.{exc.field}" if exc.field
                                                else "physiological_settings") from None


def subject_snapshot(s: Subject) -> dict[str, Any]:
    return {"code": s.code, "height_cm": s.height_cm, "weight_kg": s.weight_kg,
            "age_years": s.age_years, "sex": s.sex, "safety_bounds": s.safety_bounds,
            "physiological_settings": s.physiological_settings}


def _unique(db: Session, code: str, own_id: int | None = None) -> None:
    other = db.scalar(select(Subject.id).where(Subject.code == code))
    if other is not None and other != own_id:
        raise SubjectError("conflict", f"subject code {code!r} is taken", "code", status=409)


def create_subject(db: Session, actor: Actor, data: Mapping[str, Any]) -> Subject:
    """Create a subject from validated schema data (code, body, sex, bounds, optional IPG)."""
    code = check_code(data["code"])
    _unique(db, code)
    bounds = check_bounds(data.get("safety_bounds") or {})
    ipg = data.get("physiological_settings")
    subject = Subject(
        code=code, height_cm=data["height_cm"], weight_kg=data["weight_kg"],
        age_years=data["age_years"], sex=data.get("sex") or "unknown", safety_bounds=bounds,
        physiological_settings=None if ipg is None else check_ipg(ipg, {
            k: (v[0], v[1]) for k, v in bounds.items()}),
        created_by_id=actor.user_id,
    )
    db.add(subject)
    db.flush()
    record(db, actor, "subject.create", "subject", subject.id, after=subject_snapshot(subject))
    return subject


def update_subject(db: Session, subject: Subject, actor: Actor, changes: Mapping[str, Any]) -> Subject:
    """Apply the given fields; the IPG (old or new) must satisfy the (old or new) bounds."""
    before = subject_snapshot(subject)
    if "code" in changes and changes["code"] is not None:
        code = check_code(changes["code"])
        _unique(db, code, subject.id)
        subject.code = code
    for key in ("height_cm", "weight_kg", "age_years", "sex"):
        if changes.get(key) is not None:
            setattr(subject, key, changes[key])
    if "safety_bounds" in changes:
        subject.safety_bounds = check_bounds(changes["safety_bounds"] or {})
    if "physiological_settings" in changes:
        subject.physiological_settings = changes["physiological_settings"]
    if subject.physiological_settings is not None:
        subject.physiological_settings = check_ipg(subject.physiological_settings,
                                                   bounds_of(subject))
    after = subject_snapshot(subject)
    if after != before:
        db.flush()
        record(db, actor, "subject.update", "subject", subject.id, before=before, after=after)
    return subject


def list_subjects(db: Session, limit: int, offset: int) -> list[Subject]:
    return list(db.scalars(select(Subject).order_by(Subject.code).limit(limit).offset(offset)))
