"""Per-phase ratings 1–3 (paper §IV-B), one per condition × rater × phase, blinded.

* A second rating of the same phase by the same rater is a **correction**: the value is
  overwritten, ``version`` increases by one, and the audit trail keeps before → after. Posting
  the value a rating already has changes nothing (no new version).
* **Blinding**: a rater sees the other raters' ratings of a condition only once they have rated
  all four phases of it themselves; researchers see everything.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from gaitloop.core.phases import PHASES
from gaitloop.db.base import utcnow
from gaitloop.db.models import Condition, Rating, StudySession, User
from gaitloop.services.audit import Actor, record
from gaitloop.services.errors import ServiceError

__all__ = [
    "PHASE_CODES",
    "RatingError",
    "RatingsView",
    "phases_rated",
    "rate",
    "rated_by_anyone",
    "ratings_view",
]

PHASE_CODES: tuple[str, ...] = tuple(p.value for p in PHASES)


class RatingError(ServiceError):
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


def _snapshot(r: Rating) -> dict[str, object]:
    return {"condition_id": r.condition_id, "rater_id": r.rater_id, "phase": r.phase,
            "value": r.value, "version": r.version}


def rate(db: Session, actor: Actor, condition_id: int, values: Mapping[str, int]) -> list[Rating]:
    """Store the caller's ratings ``{phase: value}`` of a condition (all in one unit of work).

    Reads the condition, its session's status and the caller's existing ratings of it in one
    query (a rating submission is the busiest write of a data-collection day).

    Raises RatingError for an unknown condition (404), an unknown phase, a value outside 1–3,
    or a closed session (409).
    """
    if actor.user_id is None:
        raise RatingError("only people rate gait", "rater", 403)
    rows = db.execute(
        select(Condition.id, StudySession.id, StudySession.status, Rating)
        .outerjoin(StudySession, StudySession.id == Condition.session_id)
        .outerjoin(Rating, (Rating.condition_id == Condition.id)
                   & (Rating.rater_id == actor.user_id))
        .where(Condition.id == condition_id)
    ).all()
    if not rows:
        raise RatingError(f"condition {condition_id} not found", "condition_id", 404)
    _, session_id, status, _ = rows[0]
    if session_id is not None and status != "open":
        raise RatingError(f"session {session_id} is {status}; ratings are closed",
                          "condition_id", 409)
    existing = {r.phase: r for *_, r in rows if r is not None}
    for phase, value in values.items():
        if phase not in PHASE_CODES:
            raise RatingError(f"unknown phase {phase!r}; phases are {', '.join(PHASE_CODES)}",
                              "phase")
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 3:
            raise RatingError(f"{phase}: rating must be 1, 2 or 3, got {value!r}", "value")
    out: list[Rating] = []
    audits: list[tuple[str, Rating, dict[str, object] | None]] = []
    for phase in PHASE_CODES:
        if phase not in values:
            continue
        value = values[phase]
        row = existing.get(phase)
        if row is None:
            row = Rating(condition_id=condition_id, rater_id=actor.user_id, phase=phase,
                         value=value, version=1)
            db.add(row)
            audits.append(("rating.create", row, None))
        elif row.value != value:
            before = _snapshot(row)
            row.value = value
            row.version += 1
            row.updated_at = utcnow()
            audits.append(("rating.correct", row, before))
        out.append(row)
    if audits:
        db.flush()  # one flush for every phase: new rows get their ids (audited below)
    for action, row, before in audits:
        record(db, actor, action, "rating", row.id, before=before, after=_snapshot(row))
    return out


def ratings_view(db: Session, actor: Actor, condition_id: int, see_all: bool) -> RatingsView:
    """The caller's own ratings and, unless blinded, everyone else's (with rater names)."""
    rows = db.execute(
        select(Rating, User.username).join(User, User.id == Rating.rater_id)
        .where(Rating.condition_id == condition_id).order_by(Rating.rater_id, Rating.id)
    ).all()
    mine = [r for r, _ in rows if r.rater_id == actor.user_id]
    order = {p: i for i, p in enumerate(PHASE_CODES)}
    mine.sort(key=lambda r: order[r.phase])
    complete = {r.phase for r in mine} >= set(PHASE_CODES)
    others = [(r, name) for r, name in rows if r.rater_id != actor.user_id]
    return RatingsView(mine=mine, others=others if (complete or see_all) else None,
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
