"""Per-phase ratings 1–3 (paper §IV-B), one per condition × rater × phase, blinded.

* A second rating of the same phase by the same rater is a **correction**: the value is
  overwritten, ``version`` increases by one, and the audit trail keeps before → after. Posting
  the value a rating already has changes nothing (no new version).
* **Blinding**: a rater sees the other raters' ratings of a condition only once its session is
  closed (finished or aborted), when no rating can change any more; researchers see everything.
  (Showing them once the rater had rated all four phases let a rater "correct" their own ratings
  to match the others'.)
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from datetime import datetime

from sqlalchemy import bindparam, func, insert, select, update
from sqlalchemy.orm import Session

from gaitloop.core.phases import PHASE_CODES
from gaitloop.db.base import utcnow
from gaitloop.db.models import Condition, Rating, StudySession, User
from gaitloop.errors import DomainError
from gaitloop.runtime.audit import Actor, Change, record_many

__all__ = [
    "PHASE_CODES",
    "RatingError",
    "RatingsView",
    "StoredRating",
    "phases_rated",
    "rate",
    "rated_by_anyone",
    "ratings_view",
]



class RatingError(DomainError):
    """A rating that cannot be stored (phase, value, closed session, not a person)."""


@dataclass(frozen=True)
class RatingsView:
    """What one caller may see of a condition's ratings."""

    mine: list[Rating]
    others: list[tuple[Rating, str]] | None  # (rating, rater username); None while blinded
    complete: bool  # the caller has rated all four phases

    @property
    def blinded(self) -> bool:
        return self.others is None


@dataclass(frozen=True)
class StoredRating:
    """A rating as :func:`rate` stored it (the same fields as a ``Rating`` row)."""

    id: int
    condition_id: int
    rater_id: int
    phase: str
    value: int
    version: int
    created_at: datetime
    updated_at: datetime


def _snapshot(r: Rating | StoredRating) -> dict[str, object]:
    return {"condition_id": r.condition_id, "rater_id": r.rater_id, "phase": r.phase,
            "value": r.value, "version": r.version}


_ratings = Rating.__table__
# Built once: the busiest write of a data-collection day runs these as plain Core statements
# (no ORM identity map, unit of work or flush; SQLite >= 3.35 and PostgreSQL both do RETURNING).
_READ = (
    select(Condition.id, StudySession.id, StudySession.status, Rating.id, Rating.phase,
           Rating.value, Rating.version, Rating.created_at, Rating.updated_at)
    .outerjoin(StudySession, StudySession.id == Condition.session_id)
    .outerjoin(Rating, (Rating.condition_id == Condition.id)
               & (Rating.rater_id == bindparam("rater_id")))
    .where(Condition.id == bindparam("condition_id"))
)
_INSERT = insert(_ratings).returning(_ratings.c.id, sort_by_parameter_order=True)
_CORRECT = (update(_ratings).where(_ratings.c.id == bindparam("rid"))
            .values(value=bindparam("value"), version=bindparam("version"),
                    updated_at=bindparam("updated_at")))


def rate(db: Session, actor: Actor, condition_id: int,
         values: Mapping[str, int]) -> list[StoredRating]:
    """Store the caller's ratings ``{phase: value}`` of a condition (all in one unit of work).

    Reads the condition, its session's status and the caller's existing ratings of it in one
    query, inserts the new ratings in one statement (ids by RETURNING), updates each corrected
    one and writes all audit entries in one more (a rating submission is the busiest write of a
    data-collection day).

    Raises RatingError for an unknown condition (404), an unknown phase, a value outside 1–3,
    or a closed session (409).
    """
    if actor.user_id is None:
        raise RatingError("forbidden", "only people rate gait", "rater", status=403)
    conn = db.connection()
    rows = conn.execute(_READ, {"condition_id": condition_id, "rater_id": actor.user_id}).all()
    if not rows:
        raise RatingError("not_found", f"condition {condition_id} not found", "condition_id",
                          status=404)
    _, session_id, status, *_ = rows[0]
    if session_id is not None and status != "open":
        raise RatingError("conflict", f"session {session_id} is {status}; ratings are closed",
                          "condition_id", status=409)
    for phase, value in values.items():
        if phase not in PHASE_CODES:
            raise RatingError("invalid",
                              f"unknown phase {phase!r}; phases are {', '.join(PHASE_CODES)}",
                              "phase")
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 3:
            raise RatingError("invalid", f"{phase}: rating must be 1, 2 or 3, got {value!r}",
                              "value")
    now = utcnow()
    existing = {r[4]: StoredRating(r[3], condition_id, actor.user_id, r[4], r[5], r[6], r[7],
                                   r[8]) for r in rows if r[3] is not None}
    asked = [p for p in PHASE_CODES if p in values]
    new = [p for p in asked if p not in existing]
    stored: dict[str, StoredRating] = {}
    if new:
        ids = conn.execute(_INSERT, [
            {"condition_id": condition_id, "rater_id": actor.user_id, "phase": p,
             "value": values[p], "version": 1, "created_at": now, "updated_at": now}
            for p in new]).scalars().all()
        for p, rid in zip(new, ids, strict=True):
            stored[p] = StoredRating(rid, condition_id, actor.user_id, p, values[p], 1, now, now)
    audits: list[Change] = []
    for phase in asked:
        old = existing.get(phase)
        if old is None:
            audits.append(("rating.create", "rating", stored[phase].id, None,
                           _snapshot(stored[phase])))
        elif old.value != values[phase]:
            row = replace(old, value=values[phase], version=old.version + 1, updated_at=now)
            conn.execute(_CORRECT, {"rid": row.id, "value": row.value, "version": row.version,
                                    "updated_at": now})
            audits.append(("rating.correct", "rating", row.id, _snapshot(old), _snapshot(row)))
            stored[phase] = row
        else:
            stored[phase] = old  # the same value again: no new version, no audit entry
    record_many(db, actor, audits)
    return [stored[p] for p in asked]


def ratings_view(db: Session, actor: Actor, condition_id: int, see_all: bool) -> RatingsView:
    """The caller's own ratings and, unless blinded, everyone else's (with rater names)."""
    status = db.scalar(select(StudySession.status).join(
        Condition, Condition.session_id == StudySession.id).where(Condition.id == condition_id))
    rows = db.execute(
        select(Rating, User.username).join(User, User.id == Rating.rater_id)
        .where(Rating.condition_id == condition_id).order_by(Rating.rater_id, Rating.id)
    ).all()
    mine = [r for r, _ in rows if r.rater_id == actor.user_id]
    order = {p: i for i, p in enumerate(PHASE_CODES)}
    mine.sort(key=lambda r: order[r.phase])
    complete = {r.phase for r in mine} >= set(PHASE_CODES)
    others = [(r, name) for r, name in rows if r.rater_id != actor.user_id]
    closed = status is not None and status != "open"
    return RatingsView(mine=mine, others=others if (closed or see_all) else None,
                       complete=complete)


def phases_rated(db: Session, condition_ids: Iterable[int], rater_id: int) -> dict[int, set[str]]:
    """Per condition, the phases ``rater_id`` has rated."""
    ids = list(condition_ids)
    out: dict[int, set[str]] = {i: set() for i in ids}
    if not ids:
        return out
    for cid, phase in db.execute(select(Rating.condition_id, Rating.phase).where(
            Rating.condition_id.in_(ids), Rating.rater_id == rater_id)):
        out[cid].add(phase)
    return out


def rated_by_anyone(db: Session, condition_ids: Iterable[int]) -> set[int]:
    """Conditions that at least one rater has rated in all four phases."""
    ids = list(condition_ids)
    if not ids:
        return set()
    q = (select(Rating.condition_id).where(Rating.condition_id.in_(ids))
         .group_by(Rating.condition_id, Rating.rater_id)
         .having(func.count(func.distinct(Rating.phase)) >= len(PHASE_CODES)))
    return set(db.scalars(q))
