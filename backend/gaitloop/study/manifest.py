"""The study manifest: a CSV with one row per condition walked, read and checked row by row.

Columns (names as written here, any order; docs/study-import.md is the user's guide):

* ``subject`` (a pseudonymous code), ``session`` (a label grouping the subject's conditions into
  one visit), ``recording`` (the file's path relative to the manifest, ``.csv`` or ``.json``) and
  the seven adapted settings by key (``hip_rom`` … ``bws``, physical units of Table I).
* Optional per condition: ``condition`` (its order in the session, an integer; default the row
  order), ``label``, ``guidance_force``, ``pelvic``, ``transient_s`` (default 15 s),
  ``channel_map`` (a saved channel map's name), ``sample_rate`` (Hz, CSV without a time column).
* Optional per subject (repeated on its rows, or given on its first row only): ``height_cm``,
  ``weight_kg``, ``age_years``, ``sex`` and the initial physiological gait ``ipg.<setting>``.
* Ratings: ``rating.<rater>.<phase>`` with phase ``HS`` / ``MS`` / ``TO`` / ``MSW`` and a value
  1–3; a rater who did not rate a condition leaves all four cells empty.

Nothing here touches the database: :func:`read_manifest` returns the rows it could read and a
:class:`Problem` for every cell it could not, each with its file line and column.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

from gaitloop.core.settings import FIXED_SETTINGS, SETTING_KEYS
from gaitloop.errors import DomainError

__all__ = ["PHASE_CODES", "ManifestRow", "Problem", "StudyImportError", "SubjectFacts",
           "read_manifest"]

PHASE_CODES = ("HS", "MS", "TO", "MSW")
_FIXED_KEYS = tuple(s.key for s in FIXED_SETTINGS)
_REQUIRED = ("subject", "session", "recording", *SETTING_KEYS)
_CONDITION_OPTIONAL = ("condition", "label", *_FIXED_KEYS, "transient_s", "channel_map",
                       "sample_rate")
_BODY = ("height_cm", "weight_kg", "age_years", "sex")
_IPG = tuple(f"ipg.{k}" for k in SETTING_KEYS)
_SEXES = ("female", "male", "other", "unknown")
# The API's subject body ranges (study/subject_schemas.py): height and weight lo < v ≤ hi, age lo ≤ v ≤ hi
_BODY_RANGES = {"height_cm": (100.0, 230.0), "weight_kg": (20.0, 200.0), "age_years": (1.0, 120.0)}


@dataclass(frozen=True, slots=True)
class Problem:
    """One reason the import is refused: the manifest line (1 = header) and column at fault."""

    message: str
    row: int | None = None
    column: str | None = None

    def text(self, source: str) -> str:
        where = [source]
        if self.row is not None:
            where.append(f"row {self.row}")
        if self.column:
            where.append(f"column {self.column}")
        return f"{', '.join(where)}: {self.message}"

    def to_json(self) -> dict[str, object]:
        return {"row": self.row, "column": self.column, "message": self.message}


class StudyImportError(DomainError):
    """The import is refused; ``problems`` lists every reason with its row and column."""

    def __init__(self, source: str, problems: list[Problem]) -> None:
        head = problems[0].text(source)
        more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
        super().__init__("invalid", head + more, "manifest")
        self.source = source
        self.problems = problems


@dataclass
class SubjectFacts:
    """What the manifest says about one subject, merged over its rows (first row that gives a
    value wins; a later different value is a problem)."""

    code: str
    row: int
    body: dict[str, float | str] = field(default_factory=dict)
    ipg: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ManifestRow:
    """One condition of the manifest.

    Attributes:
        row: file line (the header is line 1).
        settings: the adapted settings (seven keys) plus any fixed ones given, physical units.
        ratings: rater name → {phase code: rating 1..3} (raters who rated this condition).
    """

    row: int
    subject: str
    session: str
    order: int
    recording: str
    settings: dict[str, float]
    label: str = ""
    transient_s: float | None = None
    channel_map: str | None = None
    sample_rate: float | None = None
    ratings: dict[str, dict[str, int]] = field(default_factory=dict)


def _number(text: str, row: int, column: str, problems: list[Problem]) -> float | None:
    try:
        v = float(text.replace(",", ".") if text.count(",") == 1 and "." not in text else text)
    except ValueError:
        problems.append(Problem(f"{text!r} is not a number", row, column))
        return None
    if not math.isfinite(v):
        problems.append(Problem(f"{text!r} is not a finite number", row, column))
        return None
    return v


def _rating_columns(header: list[str], problems: list[Problem]) -> dict[str, tuple[str, str]]:
    out: dict[str, tuple[str, str]] = {}
    for col in header:
        if not col.startswith("rating."):
            continue
        parts = col.split(".")
        if len(parts) != 3 or not parts[1] or parts[2].upper() not in PHASE_CODES:
            problems.append(Problem(f"a rating column is rating.<rater>.<phase> with phase "
                                    f"{' / '.join(PHASE_CODES)}", 1, col))
            continue
        out[col] = (parts[1], parts[2].upper())
    raters = {r for r, _ in out.values()}
    for rater in sorted(raters):
        missing = [p for p in PHASE_CODES if (rater, p) not in out.values()]
        if missing:
            problems.append(Problem(f"rater {rater!r} has no column for phase "
                                    f"{', '.join(missing)}", 1, f"rating.{rater}.{missing[0]}"))
    return out


def read_manifest(text: str) -> tuple[list[ManifestRow], dict[str, SubjectFacts], list[Problem]]:
    """Parse a manifest's text.

    Returns:
        the readable rows (file order), the subjects' facts by code, and every problem found
        (empty when the manifest is usable as far as this file alone can tell).
    """
    problems: list[Problem] = []
    reader = csv.reader(io.StringIO(text.lstrip("\ufeff")))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        return [], {}, [Problem("the manifest is empty", 1)]
    known = set(_REQUIRED + _CONDITION_OPTIONAL + _BODY + _IPG)
    ratings = _rating_columns(header, problems)
    for col in header:
        if col not in known and col not in ratings and not col.startswith("rating."):
            problems.append(Problem(f"unknown column {col!r}", 1, col or "(empty)"))
    seen: set[str] = set()
    for col in header:
        if col in seen:
            problems.append(Problem("the column appears twice", 1, col))
        seen.add(col)
    missing = [c for c in _REQUIRED if c not in header]
    for col in missing:
        problems.append(Problem("required column is missing", 1, col))
    if missing:
        return [], {}, problems
    rows: list[ManifestRow] = []
    subjects: dict[str, SubjectFacts] = {}
    orders: dict[tuple[str, str], dict[int, int]] = {}
    for line, cells in enumerate(reader, start=2):
        if not any(c.strip() for c in cells):
            continue
        if len(cells) != len(header):
            problems.append(Problem(f"{len(cells)} cells, the header has {len(header)}", line))
            continue
        rec = {h: c.strip() for h, c in zip(header, cells, strict=True)}
        row = _read_row(line, rec, ratings, subjects, problems)
        if row is None:
            continue
        taken = orders.setdefault((row.subject, row.session), {})
        if row.order in taken:
            problems.append(Problem(f"condition {row.order} of session {row.session!r} is also "
                                    f"on row {taken[row.order]}", line, "condition"))
            continue
        taken[row.order] = line
        rows.append(row)
    if not rows and not problems:
        problems.append(Problem("the manifest has no condition rows", 2))
    return rows, subjects, problems


def _read_row(line: int, rec: dict[str, str], rating_cols: dict[str, tuple[str, str]],
              subjects: dict[str, SubjectFacts], problems: list[Problem]) -> ManifestRow | None:
    before = len(problems)
    for col in ("subject", "session", "recording"):
        if not rec[col]:
            problems.append(Problem("is empty", line, col))
    settings: dict[str, float] = {}
    for key in SETTING_KEYS + _FIXED_KEYS:
        if key in rec and (rec[key] or key in SETTING_KEYS):
            if not rec[key]:
                problems.append(Problem("is empty", line, key))
                continue
            v = _number(rec[key], line, key, problems)
            if v is not None:
                settings[key] = v
    order = line
    if rec.get("condition"):
        v = _number(rec["condition"], line, "condition", problems)
        if v is not None and (v != int(v) or v < 1):
            problems.append(Problem(f"{rec['condition']!r} is not a whole number ≥ 1", line,
                                    "condition"))
        elif v is not None:
            order = int(v)
    optional: dict[str, float | None] = {}
    for col in ("transient_s", "sample_rate"):
        optional[col] = _number(rec[col], line, col, problems) if rec.get(col) else None
    by_rater: dict[str, dict[str, str]] = {}
    for col, (rater, phase) in rating_cols.items():
        by_rater.setdefault(rater, {})[phase] = rec[col]
    ratings: dict[str, dict[str, int]] = {}
    for rater, cells in by_rater.items():
        filled = {p: c for p, c in cells.items() if c}
        if not filled:
            continue
        for phase in PHASE_CODES:
            col = f"rating.{rater}.{phase}"
            cell = cells.get(phase, "")
            if not cell:
                problems.append(Problem(f"rater {rater!r} rated other phases of this condition "
                                        "but not this one", line, col))
            elif cell not in ("1", "2", "3"):
                problems.append(Problem(f"{cell!r}: a rating is 1, 2 or 3", line, col))
        if len(filled) == len(PHASE_CODES) and all(c in ("1", "2", "3") for c in filled.values()):
            ratings[rater] = {p: int(c) for p, c in filled.items()}
    if rec["subject"]:
        _merge_subject(line, rec, subjects, problems)
    if len(problems) > before:
        return None
    return ManifestRow(
        row=line, subject=rec["subject"], session=rec["session"], order=order,
        recording=rec["recording"], settings=settings, label=rec.get("label", ""),
        transient_s=optional["transient_s"], channel_map=rec.get("channel_map") or None,
        sample_rate=optional["sample_rate"], ratings=ratings)


def _merge_subject(line: int, rec: dict[str, str], subjects: dict[str, SubjectFacts],
                   problems: list[Problem]) -> None:
    facts = subjects.setdefault(rec["subject"], SubjectFacts(rec["subject"], line))
    given: dict[str, float | str] = {}
    for col in _BODY:
        if not rec.get(col):
            continue
        if col == "sex":
            if rec[col] not in _SEXES:
                problems.append(Problem(f"{rec[col]!r}; sex is one of {', '.join(_SEXES)}", line,
                                        col))
                continue
            given[col] = rec[col]
            continue
        v = _number(rec[col], line, col, problems)
        if v is None:
            continue
        lo, hi = _BODY_RANGES[col]
        if not (lo < v <= hi if col != "age_years" else lo <= v <= hi):
            problems.append(Problem(f"{v:g} is outside {lo:g}–{hi:g}", line, col))
        elif col == "age_years" and v != int(v):
            problems.append(Problem(f"{v:g} is not a whole number of years", line, col))
        else:
            given[col] = int(v) if col == "age_years" else v
    for key in SETTING_KEYS:
        col = f"ipg.{key}"
        if rec.get(col):
            v = _number(rec[col], line, col, problems)
            if v is not None:
                given[col] = v
    for col, value in given.items():
        target: dict = facts.ipg if col.startswith("ipg.") else facts.body
        key = col.removeprefix("ipg.")
        if key in target and target[key] != value:
            problems.append(Problem(f"{value!r} differs from {target[key]!r} on an earlier row of "
                                    f"subject {facts.code!r}", line, col))
        else:
            target[key] = value
